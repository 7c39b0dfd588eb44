//! Every setting of the navigation stack that BARN's Jackal needs, in one place: the robot,
//! its lidar, the map and global planner, the control loop and the MPC's weights. The same
//! profile drives every world (nothing is set per world); it was tuned on the 250 worlds
//! outside the test protocol.

use serde::Serialize;
use serp_core::kinematics::Kinematics;
use serp_core::params::{AseParams, PlannerParams};
use serp_core::vehicle::VehicleProfile;
use serp_sim::lidar::LidarConfig;

/// The Jackal and how the stack is set up for it.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct JackalProfile {
    /// Clearpath Jackal: diff-drive, 0.508 × 0.430 m (length × width), reference point at
    /// the body's centre, track 0.376 m, 2 m/s; acceleration 2 m/s², yaw rate 2 rad/s and
    /// yaw acceleration 6 rad/s² (limits the MPC and the simulated actuators share).
    #[serde(skip)]
    pub vehicle: VehicleProfile,
    /// The lidar: 360°, 0.5° between rays (720), 0.1–30 m, σ = 1 cm range noise, at the
    /// robot's reference point; scanned at `scan_rate`.
    #[serde(skip)]
    pub lidar: LidarConfig,
    /// Scans folded into the map and handed to the MPC per second [Hz] (the navigator's).
    pub scan_rate: f64,
    /// Scan points farther than this are ignored by the map and the MPC [m].
    pub range: f64,
    /// Occupancy-grid cell side [m].
    pub resolution: f64,
    /// Global replanning period [s] (the daemon's `control.replan_period`); a path that
    /// the map blocks is replanned at the next scan.
    pub replan_period: f64,
    /// Control-loop rate [Hz] (the daemon's `control.rate`).
    pub control_rate: f64,
    /// Cruise speed along the path [m/s] (the daemon's `control.ref_speed`).
    pub ref_speed: f64,
    /// The MPC's parameters and ASE's thresholds.
    #[serde(skip)]
    pub params: PlannerParams,
}

impl Default for JackalProfile {
    fn default() -> Self {
        JackalProfile {
            vehicle: VehicleProfile {
                kinematics: Kinematics::DiffDrive,
                track: 0.376,
                length: 0.508,
                width: 0.43,
                rear_overhang: 0.254,
                max_speed: 2.0,
                max_accel: 2.0,
                max_steer: 2.0,
                max_steer_rate: 6.0,
            },
            lidar: LidarConfig {
                rays: 720,
                fov: std::f64::consts::TAU,
                range_min: 0.1,
                range_max: 30.0,
                noise: 0.01,
                rate: 10.0,
                mount_x: 0.0,
                seed: 1,
            },
            scan_rate: 10.0,
            range: 8.0,
            resolution: 0.05,
            replan_period: 1.0,
            control_rate: 50.0,
            ref_speed: 1.5,
            params: params(),
        }
    }
}

/// The table's defaults with the Jackal's changes: the MPC takes the 20 nearest obstacle
/// points per horizon step of at most 128 (a post 0.3 m away returns a dozen rays, so 10
/// covered only the nearest post of a gap); it keeps d_min = 5 cm and the global path 1.5 cm
/// beyond the footprint (`NAV_MARGIN`), which BARN's narrowest gaps leave; a stall is 2 s
/// (a run lasts 5–15 s); a near collision is a clearance under 1 cm (at 5 cm the failure's
/// stop fired at speed in gaps the MPC was steering through, and braking straight from
/// 1.5 m/s ran into the post).
fn params() -> PlannerParams {
    let defaults = PlannerParams::default();
    PlannerParams {
        points_per_step: 20,
        max_points: 128,
        d_min: 0.05,
        plan_margin: 0.015,
        ase: AseParams {
            stall_time: 2.0,
            clear_min: 0.01,
            ..defaults.ase
        },
        ..defaults
    }
}
