//! Vehicle profiles: geometry and actuator limits of a base, shared by the daemon's config,
//! the MPC's [`RobotModel`] and the simulator's plant.
//!
//! In TOML (a daemon config's `[vehicle]` table, a scenario's inline `robot.profile`):
//!
//! ```toml
//! kinematics = "bicycle"   # "bicycle" (car-like, reference point = rear axle) or "diff"
//! wheelbase = 0.65         # [m], bicycle only
//! track = 0.605            # left–right wheel distance [m] (odometry, inner-wheel steering)
//! length = 0.98            # body [m]
//! width = 0.745            # body [m]
//! rear_overhang = 0.165    # body behind the reference point [m] (diff: length / 2)
//! max_speed = 1.5          # [m/s]
//! max_accel = 1.0          # acceleration and braking [m/s²]
//! max_steer = 0.461        # centre steering angle [rad] (bicycle) or yaw rate [rad/s] (diff)
//! max_steer_rate = 1.0     # [rad/s] (bicycle) or yaw acceleration [rad/s²] (diff)
//! ```

use crate::footprint::Footprint;
use crate::kinematics::Kinematics;
use crate::mpc::RobotModel;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Physical limits and geometry of a vehicle.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawProfile", into = "RawProfile")]
pub struct VehicleProfile {
    /// Motion model (bicycle with wheelbase [m], or diff-drive).
    pub kinematics: Kinematics,
    /// Distance between the left and right wheels [m] (odometry, inner-wheel steering).
    pub track: f64,
    /// Body length [m] (collision footprint).
    pub length: f64,
    /// Body width [m].
    pub width: f64,
    /// Body length behind the reference point (rear axle; length/2 for diff-drive) [m].
    pub rear_overhang: f64,
    /// Speed limit [m/s].
    pub max_speed: f64,
    /// Acceleration and braking limit [m/s²].
    pub max_accel: f64,
    /// Steering limit: centre angle [rad] (bicycle) or yaw rate [rad/s] (diff-drive).
    pub max_steer: f64,
    /// Steering-rate limit [rad/s] (bicycle) or yaw acceleration [rad/s²] (diff-drive).
    pub max_steer_rate: f64,
}

/// Names accepted by [`VehicleProfile::named`].
pub const PROFILE_NAMES: [&str; 2] = ["hunter2", "scout-mini"];

impl VehicleProfile {
    /// The vehicle grown by `margin` [m] (negative counts as 0) on every side — front, back
    /// and both flanks: the footprint a planner keeps clear so that paths keep that much
    /// clearance from what the perception saw.
    pub fn grown(&self, margin: f64) -> VehicleProfile {
        let margin = margin.max(0.0);
        VehicleProfile {
            length: self.length + 2.0 * margin,
            width: self.width + 2.0 * margin,
            rear_overhang: self.rear_overhang + margin,
            ..*self
        }
    }

    /// The vehicle less `by` [m] (negative counts as 0) on every side, down to at most half
    /// of its width: the footprint an occupancy grid cannot tell from the real one, with `by`
    /// its quantisation (half a cell's diagonal), when the robot stands within a cell of an
    /// obstacle.
    pub fn shrunk(&self, by: f64) -> VehicleProfile {
        let by = by.clamp(0.0, 0.25 * self.width);
        VehicleProfile {
            length: self.length - 2.0 * by,
            width: self.width - 2.0 * by,
            rear_overhang: (self.rear_overhang - by).max(0.0),
            ..*self
        }
    }

    /// AgileX Hunter 2.0: 0.98 × 0.745 m, wheelbase 0.650 m, track 0.605 m, 1.5 m/s, centre
    /// steering 0.461 rad.
    pub fn hunter2() -> Self {
        VehicleProfile {
            kinematics: Kinematics::Bicycle { wheelbase: 0.65 },
            track: 0.605,
            length: 0.98,
            width: 0.745,
            rear_overhang: 0.165,
            max_speed: 1.5,
            max_accel: 1.0,
            max_steer: 0.461,
            max_steer_rate: 1.0,
        }
    }

    /// AgileX Scout Mini (skid steer driven as a diff-drive): 0.612 × 0.580 m, track
    /// 0.490 m; speed limited to 2 m/s and yaw rate to 1.5 rad/s for indoor work (the base
    /// does 2.7 m/s).
    pub fn scout_mini() -> Self {
        VehicleProfile {
            kinematics: Kinematics::DiffDrive,
            track: 0.49,
            length: 0.612,
            width: 0.58,
            rear_overhang: 0.306,
            max_speed: 2.0,
            max_accel: 1.5,
            max_steer: 1.5,
            max_steer_rate: 3.0,
        }
    }

    /// A built-in profile by name (see [`PROFILE_NAMES`]).
    pub fn named(name: &str) -> Option<Self> {
        match name {
            "hunter2" => Some(Self::hunter2()),
            "scout-mini" => Some(Self::scout_mini()),
            _ => None,
        }
    }

    /// The body outline for collision checks.
    pub fn footprint(&self) -> Result<Footprint, ProfileError> {
        Footprint::rectangle(self.length, self.width, self.rear_overhang).map_err(|_| {
            ProfileError {
                field: "rear_overhang",
                value: self.rear_overhang,
            }
        })
    }

    /// What the MPC needs of this vehicle.
    pub fn robot_model(&self) -> Result<RobotModel, ProfileError> {
        self.validate()?;
        Ok(RobotModel {
            kinematics: self.kinematics,
            footprint: self.footprint()?,
            max_speed: self.max_speed,
            max_steer: self.max_steer,
            max_accel: self.max_accel,
            max_steer_rate: self.max_steer_rate,
        })
    }

    /// Checks that every limit is a positive finite number (and δ_max < π/2).
    pub fn validate(&self) -> Result<(), ProfileError> {
        let wheelbase = match self.kinematics {
            Kinematics::Bicycle { wheelbase } => {
                if self.max_steer >= std::f64::consts::FRAC_PI_2 {
                    return Err(ProfileError {
                        field: "max_steer",
                        value: self.max_steer,
                    });
                }
                wheelbase
            }
            Kinematics::DiffDrive => 1.0,
        };
        let values = [
            ("wheelbase", wheelbase),
            ("track", self.track),
            ("length", self.length),
            ("width", self.width),
            ("max_speed", self.max_speed),
            ("max_accel", self.max_accel),
            ("max_steer", self.max_steer),
            ("max_steer_rate", self.max_steer_rate),
        ];
        match values.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
            Some(&(field, value)) => Err(ProfileError { field, value }),
            None => self.footprint().map(|_| ()),
        }
    }
}

/// A vehicle limit that is not a positive finite number, or a key that does not fit the
/// kinematics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProfileError {
    /// Which field.
    pub field: &'static str,
    /// Its value (NaN when the field is missing or misplaced).
    pub value: f64,
}

impl fmt::Display for ProfileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.value.is_nan() && self.field == "wheelbase" {
            write!(
                f,
                "wheelbase: required for kinematics = \"bicycle\", not allowed for \"diff\""
            )
        } else {
            write!(f, "vehicle {} = {} is invalid", self.field, self.value)
        }
    }
}

impl std::error::Error for ProfileError {}

/// The kinematics as written in a profile.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
enum KinematicsKind {
    Bicycle,
    Diff,
}

/// A profile as written: flat, `wheelbase` only for a bicycle.
#[derive(Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawProfile {
    kinematics: KinematicsKind,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    wheelbase: Option<f64>,
    track: f64,
    length: f64,
    width: f64,
    rear_overhang: f64,
    max_speed: f64,
    max_accel: f64,
    max_steer: f64,
    max_steer_rate: f64,
}

impl TryFrom<RawProfile> for VehicleProfile {
    type Error = ProfileError;

    fn try_from(r: RawProfile) -> Result<Self, ProfileError> {
        let misplaced = ProfileError {
            field: "wheelbase",
            value: f64::NAN,
        };
        let kinematics = match (r.kinematics, r.wheelbase) {
            (KinematicsKind::Bicycle, Some(wheelbase)) => Kinematics::Bicycle { wheelbase },
            (KinematicsKind::Diff, None) => Kinematics::DiffDrive,
            _ => return Err(misplaced),
        };
        let profile = VehicleProfile {
            kinematics,
            track: r.track,
            length: r.length,
            width: r.width,
            rear_overhang: r.rear_overhang,
            max_speed: r.max_speed,
            max_accel: r.max_accel,
            max_steer: r.max_steer,
            max_steer_rate: r.max_steer_rate,
        };
        profile.validate()?;
        Ok(profile)
    }
}

impl From<VehicleProfile> for RawProfile {
    fn from(p: VehicleProfile) -> Self {
        let (kinematics, wheelbase) = match p.kinematics {
            Kinematics::Bicycle { wheelbase } => (KinematicsKind::Bicycle, Some(wheelbase)),
            Kinematics::DiffDrive => (KinematicsKind::Diff, None),
        };
        RawProfile {
            kinematics,
            wheelbase,
            track: p.track,
            length: p.length,
            width: p.width,
            rear_overhang: p.rear_overhang,
            max_speed: p.max_speed,
            max_accel: p.max_accel,
            max_steer: p.max_steer,
            max_steer_rate: p.max_steer_rate,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grown_adds_the_margin_on_every_side() {
        let hunter = VehicleProfile::hunter2();
        let grown = hunter.grown(0.1);
        assert!((grown.width - (hunter.width + 0.2)).abs() < 1e-12);
        assert!((grown.length - (hunter.length + 0.2)).abs() < 1e-12);
        assert!((grown.rear_overhang - (hunter.rear_overhang + 0.1)).abs() < 1e-12);
        assert_eq!(grown.kinematics, hunter.kinematics);
        assert_eq!(hunter.grown(0.0), hunter);
        assert_eq!(hunter.grown(-1.0), hunter);
    }

    #[test]
    fn built_in_profiles_are_valid_and_round_trip_through_toml() {
        for name in PROFILE_NAMES {
            let p = VehicleProfile::named(name).expect("known");
            p.validate().expect("valid");
            let text = toml::to_string(&p).expect("serialises");
            let back: VehicleProfile = toml::from_str(&text).expect("parses");
            assert_eq!(back, p, "{name}:\n{text}");
        }
        assert_eq!(VehicleProfile::named("hunter3"), None);
    }

    #[test]
    fn misplaced_wheelbase_and_bad_limits_are_refused() {
        let text = toml::to_string(&VehicleProfile::scout_mini()).expect("serialises");
        let with_wheelbase = format!("wheelbase = 0.5\n{text}");
        let e = toml::from_str::<VehicleProfile>(&with_wheelbase).unwrap_err();
        assert!(e.to_string().contains("not allowed for \"diff\""), "{e}");
        let negative = text.replace("max_accel = 1.5", "max_accel = -1.5");
        let e = toml::from_str::<VehicleProfile>(&negative).unwrap_err();
        assert!(e.to_string().contains("max_accel = -1.5"), "{e}");
        let typo = text.replace("track", "trak");
        assert!(toml::from_str::<VehicleProfile>(&typo).is_err());
        let mut p = VehicleProfile::hunter2();
        p.max_steer = 1.6;
        assert_eq!(p.robot_model().unwrap_err().field, "max_steer");
    }

    #[test]
    fn robot_model_carries_the_limits_and_the_body() {
        let p = VehicleProfile::hunter2();
        let m = p.robot_model().expect("valid");
        assert_eq!((m.max_speed, m.max_steer), (1.5, 0.461));
        assert_eq!(m.kinematics, p.kinematics);
        assert_eq!(m.footprint, p.footprint().expect("valid"));
    }
}
