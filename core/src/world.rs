//! Point-obstacle worlds for closed-loop runs: walls and box outlines sampled as points, the
//! way a lidar sees them, and the [`Scenario`] that drives a robot through such a world.

use crate::closed_loop::Scenario;
use crate::kinematics::Pose;
use crate::mpc::RobotModel;
use crate::params::PlannerParams;
use nalgebra::Vector2;

/// Spacing of the points sampled along a wall or box edge [m].
pub const POINT_SPACING: f64 = 0.05;

/// Obstacle points sampled every [`POINT_SPACING`] along walls and box outlines [m].
#[derive(Clone, Debug, Default)]
pub struct World {
    /// The obstacle points in the world frame [m].
    pub points: Vec<Vector2<f64>>,
}

impl World {
    /// Adds a straight wall from `a` to `b` [m] (both ends included).
    pub fn wall(&mut self, a: (f64, f64), b: (f64, f64)) {
        let (a, b) = (Vector2::new(a.0, a.1), Vector2::new(b.0, b.1));
        let n = ((b - a).norm() / POINT_SPACING).ceil().max(1.0) as usize;
        for i in 0..=n {
            self.points.push(a + (b - a) * (i as f64 / n as f64));
        }
    }

    /// Adds the outline of the axis-aligned box with corners `lo` and `hi` [m].
    pub fn rect(&mut self, lo: (f64, f64), hi: (f64, f64)) {
        self.wall(lo, (hi.0, lo.1));
        self.wall((hi.0, lo.1), hi);
        self.wall(hi, (lo.0, hi.1));
        self.wall((lo.0, hi.1), lo);
    }

    /// `robot` driving `path` [m] from `start` to `goal` (x m, y m, θ rad) among this
    /// world's points: cruise 1 m/s, goal radius 0.3 m, sensing range 10 m, at most 600
    /// steps, the table's planner defaults.
    pub fn scenario(
        &self,
        robot: RobotModel,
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
            obstacles: self.points.clone(),
            params: PlannerParams::default(),
            max_steps: 600,
            goal_tolerance: 0.3,
            sensing_range: 10.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn walls_are_sampled_at_the_spacing_with_both_ends() {
        let mut w = World::default();
        w.wall((0.0, 0.0), (1.0, 0.0));
        assert_eq!(w.points.len(), 21);
        assert_eq!(w.points[20], Vector2::new(1.0, 0.0));
        w.rect((0.0, 0.0), (1.0, 1.0));
        assert_eq!(w.points.len(), 21 + 4 * 21);
    }
}
