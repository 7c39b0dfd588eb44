//! Ackermann steering geometry: inner front wheel angle ↔ centre (bicycle-model) angle.
//!
//! The AgileX protocol (Hunter) carries the steering angle of the **inner** front wheel, while
//! the planner reasons with the angle φ of a virtual wheel at the centre of the front axle. With
//! wheelbase l and track w, the turning centre lies l / tan φ from the rear axle's midpoint and
//! the inner wheel w/2 closer, so
//!
//! - cot φ_i = cot φ − w / (2l), i.e. φ_i = atan(2l·sin φ / (2l·cos φ − w·sin φ)), and
//! - cot φ = cot φ_i + w / (2l), i.e. tan φ = 2l·tan φ_i / (2l + w·tan φ_i),
//!
//! for positive (left) angles; both maps are odd (a right turn mirrors a left one). The
//! implementation uses `atan2`, so it stays continuous past the (physically unreachable) point
//! where the inner wheel would stand at 90°. Both functions map (−π, π) onto itself and are
//! exact inverses of each other there (to f64 rounding); the inner angle always has the larger
//! magnitude.

/// Hunter 2.0 wheelbase, m.
pub const HUNTER2_WHEELBASE_M: f64 = 0.650;
/// Hunter 2.0 track (distance between the front wheels' contact points), m.
pub const HUNTER2_TRACK_M: f64 = 0.605;
/// Hunter steering limit on the bus: the inner wheel's maximum angle, rad (±576 counts).
pub const HUNTER_MAX_INNER_STEER_RAD: f64 = 0.576;

/// Inner front wheel angle (rad, sign of `centre_rad`) for a centre/bicycle angle `centre_rad`
/// (rad, positive left), given `wheelbase_m` > 0 and `track_m` ≥ 0 in metres. A non-finite angle
/// gives NaN.
pub fn inner_from_centre(centre_rad: f64, wheelbase_m: f64, track_m: f64) -> f64 {
    let (s, c) = centre_rad.abs().sin_cos();
    let two_l = 2.0 * wheelbase_m;
    (two_l * s)
        .atan2(two_l * c - track_m * s)
        .copysign(centre_rad)
}

/// Centre/bicycle angle (rad, sign of `inner_rad`) for an inner front wheel angle `inner_rad`
/// (rad, positive left), given `wheelbase_m` > 0 and `track_m` ≥ 0 in metres: the exact inverse
/// of [`inner_from_centre`]. A non-finite angle gives NaN.
pub fn centre_from_inner(inner_rad: f64, wheelbase_m: f64, track_m: f64) -> f64 {
    let (s, c) = inner_rad.abs().sin_cos();
    let two_l = 2.0 * wheelbase_m;
    (two_l * s)
        .atan2(two_l * c + track_m * s)
        .copysign(inner_rad)
}
