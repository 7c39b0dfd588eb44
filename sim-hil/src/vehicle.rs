//! The simulated vehicle: first-order actuators with rate limits feeding the exact kinematic
//! model, plus wheel odometry. Integrate it at ≥ 100 Hz.

use serp_core::kinematics::{Control, Pose};
pub use serp_core::vehicle::{ProfileError, VehicleProfile};

/// The simulated vehicle's state.
#[derive(Clone, Debug)]
pub struct Vehicle {
    profile: VehicleProfile,
    pose: Pose,
    actual: Control,
    odometry: [f64; 2],
}

impl Vehicle {
    /// A vehicle at rest at `pose`.
    pub fn new(profile: VehicleProfile, pose: Pose) -> Self {
        Vehicle {
            profile,
            pose,
            actual: Control::default(),
            odometry: [0.0; 2],
        }
    }

    /// Advances by `dt` [s] towards `setpoint` (speed [m/s], steering [rad] or yaw rate
    /// [rad/s]): each actuator moves at most its rate limit and stays within its range; the
    /// pose follows the exact arc of the resulting constant control over `dt`.
    pub fn step(&mut self, setpoint: Control, dt: f64) {
        let p = &self.profile;
        let target = Control {
            v: clamp_finite(setpoint.v, p.max_speed),
            steer: clamp_finite(setpoint.steer, p.max_steer),
        };
        self.actual = Control {
            v: approach(self.actual.v, target.v, p.max_accel * dt),
            steer: approach(self.actual.steer, target.steer, p.max_steer_rate * dt),
        };
        let yaw_rate = p.kinematics.yaw_rate(self.actual);
        let half_track = 0.5 * p.track;
        self.odometry[0] += (self.actual.v - yaw_rate * half_track) * dt;
        self.odometry[1] += (self.actual.v + yaw_rate * half_track) * dt;
        self.pose = p.kinematics.step(self.pose, self.actual, dt);
    }

    /// Ground-truth pose (θ continuous).
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// Moves the vehicle (scripted teleport, test set-up).
    pub fn set_pose(&mut self, pose: Pose) {
        self.pose = pose;
    }

    /// Actual speed [m/s] and steering (centre angle [rad] or yaw rate [rad/s]).
    pub fn actual(&self) -> Control {
        self.actual
    }

    /// Yaw rate [rad/s].
    pub fn yaw_rate(&self) -> f64 {
        self.profile.kinematics.yaw_rate(self.actual)
    }

    /// Distance travelled by the left and right (rear) wheels since start [m].
    pub fn odometry(&self) -> [f64; 2] {
        self.odometry
    }

    /// The vehicle's limits.
    pub fn profile(&self) -> &VehicleProfile {
        &self.profile
    }
}

/// `v` clamped to ±limit; a non-finite setpoint means stop.
fn clamp_finite(v: f64, limit: f64) -> f64 {
    if v.is_finite() {
        v.clamp(-limit, limit)
    } else {
        0.0
    }
}

/// One rate-limited move from `current` towards `target` by at most `step`.
fn approach(current: f64, target: f64, step: f64) -> f64 {
    current + (target - current).clamp(-step, step)
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.005;

    fn run(vehicle: &mut Vehicle, setpoint: Control, seconds: f64) {
        for _ in 0..(seconds / DT).round() as usize {
            vehicle.step(setpoint, DT);
        }
    }

    #[test]
    fn actuators_obey_their_rate_limits() {
        let mut v = Vehicle::new(VehicleProfile::hunter2(), Pose::default());
        let goal = Control { v: 5.0, steer: 1.0 };
        let mut last = v.actual();
        for _ in 0..400 {
            v.step(goal, DT);
            let now = v.actual();
            assert!((now.v - last.v).abs() <= 1.0 * DT + 1e-12);
            assert!((now.steer - last.steer).abs() <= 1.0 * DT + 1e-12);
            last = now;
        }
        assert_eq!(
            v.actual(),
            Control {
                v: 1.5,
                steer: 0.461
            },
            "clamped to the limits"
        );
    }

    #[test]
    fn straight_drive_matches_the_commanded_distance_and_odometry() {
        let mut v = Vehicle::new(VehicleProfile::hunter2(), Pose::default());
        run(&mut v, Control { v: 1.0, steer: 0.0 }, 3.0);
        // 1 s ramp at 1 m/s² covers 0.5 m, then 2 s at 1 m/s.
        assert!((v.pose().x - 2.5).abs() < 0.01, "{:?}", v.pose());
        let [l, r] = v.odometry();
        assert!((l - v.pose().x).abs() < 1e-9 && (r - v.pose().x).abs() < 1e-9);
    }

    #[test]
    fn turning_splits_odometry_by_the_track() {
        let mut v = Vehicle::new(VehicleProfile::hunter2(), Pose::default());
        run(&mut v, Control { v: 0.5, steer: 0.3 }, 4.0);
        let [l, r] = v.odometry();
        let heading = v.pose().theta;
        assert!(heading > 0.5, "turned left: {heading}");
        assert!(((r - l) / 0.605 - heading).abs() < 1e-9, "odometry heading");
    }

    #[test]
    fn bad_setpoints_stop_and_bad_profiles_are_refused() {
        let mut v = Vehicle::new(VehicleProfile::hunter2(), Pose::default());
        run(&mut v, Control { v: 1.0, steer: 0.0 }, 2.0);
        run(
            &mut v,
            Control {
                v: f64::NAN,
                steer: 0.0,
            },
            2.0,
        );
        assert_eq!(v.actual().v, 0.0);
        let mut p = VehicleProfile::hunter2();
        p.max_accel = -1.0;
        assert_eq!(p.validate().unwrap_err().field, "max_accel");
        VehicleProfile::hunter2().validate().unwrap();
    }
}
