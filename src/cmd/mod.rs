//! One module per `gins` subcommand: its clap arguments and its `run`.

pub mod bench;
pub mod budget;
pub mod calibrate;
pub mod dataset;
pub mod echo;
pub mod gnss;
pub mod peer;
pub mod replay;
pub mod run;
pub mod sensors;
pub mod sim;
pub mod spin;
