//! A serp-sim scenario as an in-process closed loop (`serp_core::closed_loop`), for
//! `serpd memory memorize`: the robot of a daemon config drives the scenario's world much
//! faster than real time, without serp-sim, the buses or the daemon's tasks.
//!
//! - **World**: the scenario's world with every scripted event applied up front (memorize
//!   learns the world as it ends up, not its changes), its solid segments and objects sampled
//!   every [`POINT_SPACING`] as the closed loop's obstacle points.
//! - **Global path**: A* on an occupancy grid holding all those points, the config's `[map]`
//!   grid (grown to cover the scenario, as `serpd demo` does) inflated by half the vehicle's
//!   width plus `[mpc] plan_margin`,
//!   with the whole world known from the start. This is the diff-drive flavour of the
//!   navigator's planner; car-like robots drive Hybrid-A* paths with reverse stretches in the
//!   daemon, but the closed loop follows a forward polyline, so memorize stays on A*.
//! - **Scans**: what the perception feed would carry at a pose — the scenario's lidar cast
//!   into the world, the points in the world frame, as the control loop holds them when the
//!   daemon captions a failure's scene. Every scan starts the lidar's noise from its seed, so
//!   a pose always gives the same scan.
//! - **Drives**: core [`Scenario`]s from a pose (at rest) along a path, with the config's
//!   vehicle, cruise speed, goal tolerance and perception range.

use crate::config::{Config, MapConfig};
use crate::state::Goal;
use nalgebra::Vector2;
use serp_core::closed_loop::Scenario;
use serp_core::global_path::{GridPlanner, OccupancyGrid, PlannerConfig};
use serp_core::kinematics::Pose;
use serp_core::mpc::RobotModel;
use serp_core::params::PlannerParams;
use serp_core::world::{POINT_SPACING, World as Points};
use serp_sim::lidar::Lidar;
use serp_sim::scenario::Scenario as SimScenario;
use serp_sim::world::World;

/// Free space kept around the scenario's walls, start and goal in the planning grid [m].
const MAP_MARGIN: f64 = 2.0;
/// The planning grid's cells are the config's `map.resolution` divided by this. Every point
/// of a wall marks its cell, up to the tip of a door jamb, while the navigator's grid holds
/// lidar returns, which seldom land there; at the config's resolution that quantisation alone
/// closes the corridor's 1.2 m door to A* with the Hunter's 0.45 m inflation.
const GRID_REFINEMENT: f64 = 2.0;
/// Most points of one planned path.
const MAX_PATH_POINTS: usize = 4096;

/// A scenario's world, ready for in-process drives of a config's robot.
pub struct Course {
    /// The world after every scripted event.
    world: World,
    /// Its solid outlines as points [m].
    points: Vec<Vector2<f64>>,
    lidar: Lidar,
    grid: OccupancyGrid,
    planner: GridPlanner,
    robot: RobotModel,
    /// Where the scenario starts the robot.
    pub start: Pose,
    /// Cruise speed along the path [m/s] (`control.ref_speed`).
    ref_speed: f64,
    /// Goal radius [m] (`control.goal_tolerance`).
    goal_tolerance: f64,
    /// Points beyond this are not seen [m] (`perception.range`).
    sensing_range: f64,
}

impl Course {
    /// The course of `scenario` (named `file` in errors) for the robot of `config`, with a
    /// planning grid that also covers `goal`.
    pub fn new(
        scenario: &SimScenario,
        file: &str,
        config: &Config,
        goal: Goal,
    ) -> Result<Course, String> {
        let mut world = scenario.world.clone();
        for e in &scenario.events {
            e.event
                .apply(&mut world)
                .map_err(|why| format!("{file}: event at {} s: {why}", e.at))?;
        }
        let points = sample(&world);
        let lidar = Lidar::new(scenario.lidar).map_err(|e| format!("{file}: lidar: {e}"))?;
        let map = covering(config.map, scenario, Some(goal));
        let inflation = 0.5 * config.vehicle.width + config.mpc.plan_margin;
        let (grid, planner) = planning_grid(&map, inflation, &points)?;
        let robot = config
            .vehicle
            .robot_model()
            .map_err(|e| format!("config vehicle: {e}"))?;
        Ok(Course {
            world,
            points,
            lidar,
            grid,
            planner,
            robot,
            start: scenario.start,
            ref_speed: config.control.ref_speed,
            goal_tolerance: config.control.goal_tolerance,
            sensing_range: config.perception.range,
        })
    }

    /// The robot driven on this course.
    pub fn robot(&self) -> &RobotModel {
        &self.robot
    }

    /// The global path from `from` to `to` [m]: starts at `from`, ends at `to`.
    pub fn route(
        &mut self,
        from: Vector2<f64>,
        to: Vector2<f64>,
    ) -> Result<Vec<Vector2<f64>>, String> {
        let mut path = Vec::with_capacity(MAX_PATH_POINTS);
        self.planner
            .plan(&self.grid, from, to, &mut path)
            .map_err(|e| {
                format!(
                    "no global path from ({:.2}, {:.2}) to ({:.2}, {:.2}) in the world after \
                     the scenario's events: {e}",
                    from.x, from.y, to.x, to.y
                )
            })?;
        Ok(path)
    }

    /// Time to drive `path` at the cruise speed [s].
    pub fn cruise_time(&self, path: &[Vector2<f64>]) -> f64 {
        length(path) / self.ref_speed
    }

    /// The lidar scan at `pose`, in the world frame [m] (what the control loop holds).
    pub fn scan(&self, pose: Pose) -> Vec<Vector2<f64>> {
        let mut lidar = self.lidar.clone();
        let mut scan = lidar.new_scan();
        lidar.scan(&self.world, pose, &mut scan);
        let mut body = Vec::with_capacity(scan.ranges.len());
        lidar.points(&scan, &mut body);
        let (s, c) = pose.theta.sin_cos();
        body.iter()
            .map(|p| Vector2::new(pose.x + c * p.x - s * p.y, pose.y + s * p.x + c * p.y))
            .collect()
    }

    /// A drive from `start` (at rest) along `path` to its last point with `params`; the step
    /// cap lets the failure detector's goal timeout (`params.ase.goal_time`) fire first.
    pub fn drive(&self, start: Pose, path: &[Vector2<f64>], params: PlannerParams) -> Scenario {
        let end = path
            .last()
            .copied()
            .unwrap_or(Vector2::new(start.x, start.y));
        let before = path.len().checked_sub(2).map_or(end, |i| path[i]);
        let heading = (end.y - before.y).atan2(end.x - before.x);
        Scenario {
            robot: self.robot.clone(),
            start,
            goal: Pose::new(end.x, end.y, heading),
            path: path.to_vec(),
            ref_speed: self.ref_speed,
            obstacles: self.points.clone(),
            params,
            max_steps: (params.ase.goal_time / params.dt).ceil() as usize + 10,
            goal_tolerance: self.goal_tolerance,
            sensing_range: self.sensing_range,
        }
    }
}

/// Length of the polyline `path` [m].
pub fn length(path: &[Vector2<f64>]) -> f64 {
    path.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// The first `length` [m] of the polyline `path` (all of it if shorter).
pub fn truncate(path: &[Vector2<f64>], length: f64) -> Vec<Vector2<f64>> {
    let mut out = path.first().copied().into_iter().collect::<Vec<_>>();
    let mut left = length;
    for w in path.windows(2) {
        let step = (w[1] - w[0]).norm();
        if step >= left {
            out.push(w[0] + (w[1] - w[0]) * (left / step));
            break;
        }
        out.push(w[1]);
        left -= step;
    }
    out
}

/// The solid segments and objects of `world` as points every [`POINT_SPACING`] [m].
fn sample(world: &World) -> Vec<Vector2<f64>> {
    let mut points = Points::default();
    for s in world.segments() {
        points.wall((s.a.x, s.a.y), (s.b.x, s.b.y));
    }
    for o in world.objects().iter().filter(|o| o.solid) {
        let n = (std::f64::consts::TAU * o.radius / POINT_SPACING)
            .ceil()
            .max(3.0) as usize;
        points.points.extend((0..n).map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            o.position + o.radius * Vector2::new(a.cos(), a.sin())
        }));
    }
    points.points
}

/// An occupancy grid over `map` with `points` occupied, and its A* planner.
fn planning_grid(
    map: &MapConfig,
    inflation: f64,
    points: &[Vector2<f64>],
) -> Result<(OccupancyGrid, GridPlanner), String> {
    let resolution = map.resolution / GRID_REFINEMENT;
    let cells = |extent: f64| (extent / resolution).ceil() as usize;
    let origin = Vector2::new(map.origin[0], map.origin[1]);
    let mut grid = OccupancyGrid::new(origin, resolution, cells(map.size[0]), cells(map.size[1]))
        .map_err(|e| format!("planning grid: {e}"))?;
    for p in points {
        grid.mark_occupied(*p);
    }
    let planner = GridPlanner::new(&grid, PlannerConfig::new(inflation))
        .map_err(|e| format!("planning grid: {e}"))?;
    Ok((grid, planner))
}

/// `map` grown to hold the scenario's walls, start and goal with [`MAP_MARGIN`] around them.
pub(crate) fn covering(map: MapConfig, scenario: &SimScenario, goal: Option<Goal>) -> MapConfig {
    let (mut lo, mut hi) = (map.origin, [0, 1].map(|i| map.origin[i] + map.size[i]));
    let walls = scenario.world.segments().iter().flat_map(|s| [s.a, s.b]);
    let start = Vector2::new(scenario.start.x, scenario.start.y);
    let goal = goal.map(|g| Vector2::new(g.x, g.y));
    for p in walls.chain([start]).chain(goal) {
        for i in 0..2 {
            lo[i] = lo[i].min(p[i] - MAP_MARGIN);
            hi[i] = hi[i].max(p[i] + MAP_MARGIN);
        }
    }
    MapConfig {
        origin: lo,
        size: [hi[0] - lo[0], hi[1] - lo[1]],
        ..map
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::demo::{SIM_CONFIG, Setup};

    /// The corridor course for `config/sim.toml`'s Hunter, to the demo's goal.
    fn corridor() -> Course {
        let config = Config::parse(SIM_CONFIG, "sim.toml").unwrap();
        let setup = Setup::new(None, None, false).unwrap();
        let goal = setup.goal.unwrap();
        Course::new(&setup.scenario, &setup.file, &config, goal).unwrap()
    }

    #[test]
    fn the_corridor_holds_its_spawned_box_and_routes_through_the_door() {
        let mut course = corridor();
        let near = |x: f64, y: f64| {
            let p = Vector2::new(x, y);
            course.points.iter().any(|q| (q - p).norm() < POINT_SPACING)
        };
        assert!(
            near(9.25, -0.6),
            "the box spawned at t = 4 s is there from the start"
        );
        assert!(
            near(12.0, -0.61) && !near(12.0, 0.0),
            "door jamb, and its opening"
        );
        let path = course
            .route(Vector2::new(1.0, 0.0), Vector2::new(16.0, 0.0))
            .unwrap();
        assert_eq!(path[0], Vector2::new(1.0, 0.0));
        assert_eq!(path.last(), Some(&Vector2::new(16.0, 0.0)));
        let at_door = path
            .windows(2)
            .find(|w| w[0].x <= 12.0 && w[1].x >= 12.0)
            .unwrap();
        let t = (12.0 - at_door[0].x) / (at_door[1].x - at_door[0].x);
        let y = at_door[0].y + t * (at_door[1].y - at_door[0].y);
        assert!(y.abs() < 0.2, "through the 1.2 m door: y = {y}");
    }

    #[test]
    fn a_path_is_cut_at_a_length_along_it() {
        let path = [(0.0, 0.0), (3.0, 0.0), (3.0, 4.0)].map(|(x, y)| Vector2::new(x, y));
        assert_eq!(length(&path), 7.0);
        assert_eq!(
            truncate(&path, 5.0),
            [path[0], path[1], Vector2::new(3.0, 2.0)]
        );
        assert_eq!(truncate(&path, 9.0), path);
        assert_eq!(truncate(&path, 3.0), path[..2]);
    }

    #[test]
    fn a_scan_is_the_lidar_s_in_the_world_frame_and_the_same_at_the_same_pose() {
        let course = corridor();
        let pose = Pose::new(4.0, 0.2, 0.3);
        let scan = course.scan(pose);
        assert_eq!(scan, course.scan(pose));
        assert!(
            scan.len() > 300,
            "360 rays, most of them hit: {}",
            scan.len()
        );
        // Every return lies on a wall (|y| = 1.2), a box, or an end wall (x = 0 or 20).
        let on_wall = scan
            .iter()
            .filter(|p| (p.y.abs() - 1.2).abs() < 0.05)
            .count();
        assert!(on_wall > scan.len() / 2, "{on_wall} of {}", scan.len());
        assert!(
            scan.iter()
                .all(|p| p.x > -0.05 && p.x < 20.05 && p.y.abs() < 1.25)
        );
    }
}
