//! Shared scene building and independent collision checking for the closed-loop tests.
#![allow(dead_code)]

use nalgebra::Vector2;
use parry2d_f64::math::Vector;
use parry2d_f64::query::PointQuery;
use serp_core::closed_loop::{self, Scenario, Summary};
use serp_core::footprint::Footprint;
use serp_core::kinematics::{Kinematics, Pose};
use serp_core::mpc::RobotModel;
use serp_core::params::PlannerParams;

/// Obstacle points sampled every 5 cm along walls and box outlines.
#[derive(Default)]
pub struct World {
    pub points: Vec<Vector2<f64>>,
}

impl World {
    pub fn wall(&mut self, a: (f64, f64), b: (f64, f64)) {
        let (a, b) = (Vector2::new(a.0, a.1), Vector2::new(b.0, b.1));
        let n = ((b - a).norm() / 0.05).ceil().max(1.0) as usize;
        for i in 0..=n {
            self.points.push(a + (b - a) * (i as f64 / n as f64));
        }
    }
    pub fn rect(&mut self, lo: (f64, f64), hi: (f64, f64)) {
        self.wall(lo, (hi.0, lo.1));
        self.wall((hi.0, lo.1), hi);
        self.wall(hi, (lo.0, hi.1));
        self.wall((lo.0, hi.1), lo);
    }
}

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
    Scenario {
        robot,
        start: Pose::new(start.0, start.1, start.2),
        goal: Pose::new(goal.0, goal.1, goal.2),
        path: path.iter().map(|p| Vector2::new(p.0, p.1)).collect(),
        ref_speed: 1.0,
        obstacles: w.points.clone(),
        params: PlannerParams::default(),
        max_steps: 600,
        goal_tolerance: 0.3,
        sensing_range: 10.0,
    }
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
