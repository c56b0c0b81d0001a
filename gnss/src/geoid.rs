//! The geoid: the height of mean sea level above the WGS-84 ellipsoid, N, by the EGM96 model
//! (NGA, degree and order 360), so that H_MSL = h − N. The spherical-harmonic coefficients
//! ship inside the `egm96` crate (no grid file to fetch, no network at build time).

/// The EGM96 geoid undulation N (m) at a latitude and longitude (deg; any longitude, wrapped).
/// About 2 ms a call (the full harmonic sum): callers that ask often cache it by place.
pub fn egm96_undulation_m(lat_deg: f64, lon_deg: f64) -> f64 {
    egm96::egm96_compute_altitude_offset(lat_deg, lon_deg)
}
