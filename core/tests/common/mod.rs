//! Shared scene building and independent collision checking for the closed-loop tests.
#![allow(dead_code)]

use parry2d_f64::math::Vector;
use parry2d_f64::query::PointQuery;
use serp_core::closed_loop::{self, Scenario, Summary};
use serp_core::footprint::Footprint;
use serp_core::kinematics::Kinematics;
use serp_core::mpc::RobotModel;
pub use serp_core::world::World;

pub fn hunter() -> RobotModel {
    RobotModel {
        kinematics: Kinematics::Bicycle { wheelbase: 0.65 },
        footprint: Footprint::rectangle(0.98, 0.745, 0.165).unwrap(),
        max_speed: 1.5,
        max_steer: 0.461,
        max_accel: 1.0,
        max_steer_rate: 1.0,
    }
}

/// A Jackal-sized diff-drive robot (0.508 × 0.430 m), centred footprint.
pub fn diff_drive() -> RobotModel {
    RobotModel {
        kinematics: Kinematics::DiffDrive,
        footprint: Footprint::rectangle(0.508, 0.43, 0.254).unwrap(),
        max_speed: 1.5,
        max_steer: 2.0,
        max_accel: 1.5,
        max_steer_rate: 4.0,
    }
}

pub fn scenario(
    robot: RobotModel,
    w: &World,
    path: &[(f64, f64)],
    start: (f64, f64, f64),
    goal: (f64, f64, f64),
) -> Scenario {
    w.scenario(robot, path, start, goal)
}

pub fn hunter_scenario(
    w: &World,
    path: &[(f64, f64)],
    start: (f64, f64, f64),
    goal: (f64, f64, f64),
) -> Scenario {
    scenario(hunter(), w, path, start, goal)
}

/// Runs the scenario and checks every visited pose against the obstacles with parry2d's
/// cuboid, independent of serp's footprint code.
pub fn assert_drives(s: &Scenario, w: &World) -> Summary {
    let mut poses = Vec::new();
    let summary = closed_loop::run(s, |r| poses.push(r.state)).unwrap();
    eprintln!("{summary:?}");
    assert!(summary.reached, "goal not reached: {summary:?}");
    assert!(
        !summary.collided && summary.min_clearance > 0.0,
        "{summary:?}"
    );
    let verts = s.robot.footprint.vertices();
    let (lo, hi) = (
        verts
            .iter()
            .fold((f64::MAX, f64::MAX), |m, v| (m.0.min(v.x), m.1.min(v.y))),
        verts
            .iter()
            .fold((f64::MIN, f64::MIN), |m, v| (m.0.max(v.x), m.1.max(v.y))),
    );
    let half = Vector::new((hi.0 - lo.0) / 2.0, (hi.1 - lo.1) / 2.0);
    let centre = ((hi.0 + lo.0) / 2.0, (hi.1 + lo.1) / 2.0);
    let cuboid = parry2d_f64::shape::Cuboid::new(half);
    let mut min_parry = f64::INFINITY;
    for st in &poses {
        let (c, sn) = (st[2].cos(), st[2].sin());
        let iso = parry2d_f64::math::Pose::new(
            Vector::new(
                st[0] + c * centre.0 - sn * centre.1,
                st[1] + sn * centre.0 + c * centre.1,
            ),
            st[2],
        );
        for p in &w.points {
            let d = cuboid.distance_to_point(&iso, Vector::new(p.x, p.y), true);
            min_parry = min_parry.min(d);
        }
    }
    assert!(
        min_parry > 0.0,
        "parry finds a collision: clearance {min_parry}"
    );
    summary
}
