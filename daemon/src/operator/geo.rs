//! The map origin on the Earth: `[operator] origin = [lat, lon, alt]`, the geographic position
//! of serpd's world (0, 0), so ground stations can show the robot on a map and send goals as
//! latitude and longitude.
//!
//! serpd's world frame is taken as x = north, y = west (z up): north = x and east = −y, as for
//! LOCAL_NED. Positions near the origin map to latitude and longitude on the WGS-84 ellipsoid's
//! local tangent plane: one metre north is 1/M(φ₀) radians of latitude and one metre east
//! 1/(N(φ₀)·cos φ₀) radians of longitude, with M and N the meridian and prime-vertical radii of
//! curvature at the origin's latitude φ₀. Both directions use the same two radii, so a
//! position sent out as GLOBAL_POSITION_INT and a goal clicked on that spot come back to the
//! same metres. The plane keeps the longitude scale of the origin's latitude, so a point n
//! metres north and e metres east is off by about |n·e|·tan φ₀ / R (R ≈ 6,371 km): 16 cm at
//! (700 m, 700 m) and 64° latitude, 8 mm at (100 m, 100 m) and 47° — a map of a site, not of a
//! country.

/// WGS-84 semi-major axis [m].
const A: f64 = 6_378_137.0;
/// WGS-84 first eccentricity squared.
const E2: f64 = 6.694_379_990_14e-3;

/// A validated origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Origin {
    /// Latitude [deg], −90 < lat < 90.
    pub lat: f64,
    /// Longitude [deg], −180 ≤ lon ≤ 180.
    pub lon: f64,
    /// Altitude above mean sea level [m].
    pub alt: f64,
    /// Metres per radian of latitude at the origin.
    north_radius: f64,
    /// Metres per radian of longitude at the origin.
    east_radius: f64,
}

impl Origin {
    /// The origin `[lat, lon, alt]` (degrees, degrees, metres); the error says what is wrong.
    pub fn new([lat, lon, alt]: [f64; 3]) -> Result<Origin, String> {
        if !(lat.is_finite() && lat.abs() < 89.0) {
            return Err(format!("latitude {lat} must be within ±89°"));
        }
        if !(lon.is_finite() && lon.abs() <= 180.0) {
            return Err(format!("longitude {lon} must be within ±180°"));
        }
        if !(alt.is_finite() && alt.abs() < 1.0e5) {
            return Err(format!("altitude {alt} m is not a place on the Earth"));
        }
        let phi = lat.to_radians();
        let w = (1.0 - E2 * phi.sin().powi(2)).sqrt();
        Ok(Origin {
            lat,
            lon,
            alt,
            north_radius: A * (1.0 - E2) / w.powi(3),
            east_radius: A / w * phi.cos(),
        })
    }

    /// Latitude and longitude [deg] of the world position (x, y) [m].
    pub fn to_geo(&self, x: f64, y: f64) -> (f64, f64) {
        let (north, east) = (x, -y);
        let lat = self.lat + (north / self.north_radius).to_degrees();
        let lon = self.lon + (east / self.east_radius).to_degrees();
        (lat, wrap_lon(lon))
    }

    /// The world position (x, y) [m] of a latitude and longitude [deg].
    pub fn to_world(&self, lat: f64, lon: f64) -> (f64, f64) {
        let north = (lat - self.lat).to_radians() * self.north_radius;
        let east = wrap_lon(lon - self.lon).to_radians() * self.east_radius;
        (north, -east)
    }
}

/// A longitude (difference) folded into (−180, 180].
fn wrap_lon(lon: f64) -> f64 {
    let folded = (lon + 180.0).rem_euclid(360.0) - 180.0;
    if folded == -180.0 { 180.0 } else { folded }
}

/// Degrees as MAVLink's 1e7-scaled integers (GLOBAL_POSITION_INT, HOME_POSITION…).
pub fn to_e7(deg: f64) -> i32 {
    (deg * 1e7)
        .round()
        .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
}

/// MAVLink's 1e7-scaled degrees as degrees.
pub fn from_e7(e7: i32) -> f64 {
    f64::from(e7) * 1e-7
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Geodesic distance on the WGS-84 ellipsoid by Vincenty's inverse formula, an independent
    /// method to check the tangent plane against [m].
    fn vincenty(lat1: f64, lon1: f64, lat2: f64, lon2: f64) -> f64 {
        let f = 1.0 / 298.257_223_563;
        let b = A * (1.0 - f);
        let u1 = ((1.0 - f) * lat1.to_radians().tan()).atan();
        let u2 = ((1.0 - f) * lat2.to_radians().tan()).atan();
        let l = (lon2 - lon1).to_radians();
        let (mut lambda, mut result) = (l, 0.0);
        for _ in 0..200 {
            let (sl, cl) = lambda.sin_cos();
            let sin_sigma = ((u2.cos() * sl).powi(2)
                + (u1.cos() * u2.sin() - u1.sin() * u2.cos() * cl).powi(2))
            .sqrt();
            if sin_sigma == 0.0 {
                return 0.0; // the same point
            }
            let cos_sigma = u1.sin() * u2.sin() + u1.cos() * u2.cos() * cl;
            let sigma = sin_sigma.atan2(cos_sigma);
            let sin_alpha = u1.cos() * u2.cos() * sl / sin_sigma;
            let cos2_alpha = 1.0 - sin_alpha.powi(2);
            let cos_2sm = cos_sigma - 2.0 * u1.sin() * u2.sin() / cos2_alpha;
            let c = f / 16.0 * cos2_alpha * (4.0 + f * (4.0 - 3.0 * cos2_alpha));
            let next = l
                + (1.0 - c)
                    * f
                    * sin_alpha
                    * (sigma
                        + c * sin_sigma
                            * (cos_2sm + c * cos_sigma * (-1.0 + 2.0 * cos_2sm.powi(2))));
            let u_sq = cos2_alpha * (A * A - b * b) / (b * b);
            let big_a =
                1.0 + u_sq / 16384.0 * (4096.0 + u_sq * (-768.0 + u_sq * (320.0 - 175.0 * u_sq)));
            let big_b = u_sq / 1024.0 * (256.0 + u_sq * (-128.0 + u_sq * (74.0 - 47.0 * u_sq)));
            let delta = big_b
                * sin_sigma
                * (cos_2sm
                    + big_b / 4.0
                        * (cos_sigma * (-1.0 + 2.0 * cos_2sm.powi(2))
                            - big_b / 6.0
                                * cos_2sm
                                * (-3.0 + 4.0 * sin_sigma.powi(2))
                                * (-3.0 + 4.0 * cos_2sm.powi(2))));
            result = b * big_a * (sigma - delta);
            if (next - lambda).abs() < 1e-13 {
                break;
            }
            lambda = next;
        }
        result
    }

    #[test]
    fn positions_round_trip_and_match_vincenty_near_the_origin() {
        for origin in [
            [47.397742, 8.545594, 488.0],
            [-33.9, 151.2, 5.0],
            [64.1, -21.9, 0.0],
        ] {
            let o = Origin::new(origin).unwrap();
            for (x, y) in [(0.0, 0.0), (10.0, -3.0), (-250.0, 400.0), (700.0, 700.0)] {
                let (lat, lon) = o.to_geo(x, y);
                let (bx, by) = o.to_world(lat, lon);
                assert!(
                    (bx - x).abs() < 1e-6 && (by - y).abs() < 1e-6,
                    "{origin:?} {x} {y}"
                );
                let planar = f64::hypot(x, y);
                let geodesic = vincenty(o.lat, o.lon, lat, lon);
                // The plane's first-order error (module docs) plus a centimetre.
                let bound = 0.01 + (x * y).abs() * o.lat.to_radians().tan().abs() / 6.371e6;
                assert!(
                    (planar - geodesic).abs() < bound,
                    "{origin:?} ({x}, {y}): plane {planar} m, Vincenty {geodesic} m"
                );
            }
            let (lat, lon) = o.to_geo(100.0, 0.0);
            assert!(lat > o.lat && (lon - o.lon).abs() < 1e-12, "x is north");
            let (lat, lon) = o.to_geo(0.0, 100.0);
            assert!(lon < o.lon && (lat - o.lat).abs() < 1e-12, "y is west");
        }
    }

    #[test]
    fn origins_off_the_earth_are_refused_and_the_dateline_wraps() {
        assert!(Origin::new([91.0, 0.0, 0.0]).is_err());
        assert!(Origin::new([0.0, 181.0, 0.0]).is_err());
        assert!(Origin::new([0.0, 0.0, f64::NAN]).is_err());
        let o = Origin::new([0.0, 179.9999, 0.0]).unwrap();
        let (_, lon) = o.to_geo(0.0, -100.0);
        assert!(lon < -179.0, "east across the date line: {lon}");
        let (x, y) = o.to_world(0.0, lon);
        assert!(x.abs() < 1e-6 && (y + 100.0).abs() < 1e-6, "{x} {y}");
        assert_eq!(to_e7(47.3977421), 473_977_421);
        assert!((from_e7(473_977_421) - 47.3977421).abs() < 1e-9);
    }
}
