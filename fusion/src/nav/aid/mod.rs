//! The aiding of each source, in the manner of PX4 EKF2's `aid_sources/`: when to fuse, the
//! checks, the resets — the filter ([`crate::eskf`]) does the algebra.
//!
//! - [`gnss`]: GNSS position and velocity fixes.
//! - [`zupt`]: zero-velocity updates at rest.
//! - [`nhc`]: the non-holonomic constraint of ground vehicles.

pub mod gnss;
pub mod nhc;
pub mod zupt;
