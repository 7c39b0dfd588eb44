//! The footprint-aware planner on hand-built maps of realistic geometry: an L-shaped
//! corridor with a door, gates of 1.0 m and 0.70 m, a dead end that needs reversing, a
//! U-turn in a corridor, bad goals and starts, a tiny budget, a diff-drive robot; every
//! returned pose is checked with a brute-force footprint test (separating axes against
//! every occupied cell) and car paths against the minimum turning radius. A counting
//! allocator checks that planning does not allocate.

#[path = "support/brute_footprint.rs"]
#[allow(dead_code)] // polygon_distance serves the footprint_check tests
mod brute_footprint;
#[path = "support/counting_alloc.rs"]
mod counting_alloc;
#[path = "support/maps.rs"]
mod maps;

use brute_footprint::{collides, occupied_squares};
use core::f64::consts::{FRAC_PI_2, PI};
use counting_alloc::counted;
use maps::{Rect, small_diff};
use nalgebra::Vector2;
use serp_core::global_path::{Cell, OccupancyGrid};
use serp_core::hybrid_astar::{
    Direction, FootprintPlanner, Goal, HybridConfig, HybridError, PathPoint, PathSummary, segments,
};
use serp_core::kinematics::{Kinematics, Pose, wrap_angle};
use serp_core::vehicle::VehicleProfile;

const RES: f64 = 0.1;

/// A `w` × `h` m map of 0.1 m cells (see `maps::map`).
fn map(w: f64, h: f64, free: &[Rect], walls: &[Rect]) -> OccupancyGrid {
    maps::map(w, h, RES, free, walls).unwrap()
}

fn hunter() -> VehicleProfile {
    VehicleProfile::hunter2()
}

fn plan_with(
    grid: &OccupancyGrid,
    profile: &VehicleProfile,
    config: HybridConfig,
    start: Pose,
    goal: Goal,
) -> (Result<PathSummary, HybridError>, Vec<PathPoint>) {
    let mut planner = FootprintPlanner::new(grid, profile, config).unwrap();
    let mut out = Vec::with_capacity(4000);
    let result = planner.plan(grid, start, goal, &mut out);
    (result, out)
}

fn plan(
    grid: &OccupancyGrid,
    profile: &VehicleProfile,
    start: Pose,
    goal: Goal,
) -> (Result<PathSummary, HybridError>, Vec<PathPoint>) {
    plan_with(
        grid,
        profile,
        HybridConfig::for_profile(profile),
        start,
        goal,
    )
}

fn to(x: f64, y: f64, heading: Option<f64>) -> Goal {
    Goal {
        position: Vector2::new(x, y),
        heading,
    }
}

/// Asserts what every path must satisfy: it starts at `start`, ends at the goal, every
/// pose is collision-free by brute force, points are at most a cell apart, and (for a car)
/// the heading never turns faster than the minimum radius allows.
fn assert_sound(
    grid: &OccupancyGrid,
    profile: &VehicleProfile,
    start: Pose,
    goal: Goal,
    summary: &PathSummary,
    path: &[PathPoint],
) {
    let fp = profile.footprint().unwrap();
    let squares = occupied_squares(grid);
    assert_eq!(path[0].pose, start);
    let last = path[path.len() - 1].pose;
    let config = HybridConfig::for_profile(profile);
    let miss = (Vector2::new(last.x, last.y) - goal.position).norm();
    assert!(
        miss <= config.goal_tolerance + 1e-9,
        "ends {miss} m from the goal"
    );
    if let Some(h) = goal.heading {
        assert!(wrap_angle(last.theta - h).abs() <= config.heading_tolerance + 1e-9);
    }
    for p in path {
        assert!(
            !collides(grid, &squares, &fp, p.pose),
            "collides at {:?}",
            p.pose
        );
    }
    assert!(summary.min_clearance >= 0.0);
    assert_eq!(summary.points, path.len());
    let car = matches!(profile.kinematics, Kinematics::Bicycle { .. });
    let mut length = 0.0;
    for w in path.windows(2) {
        let ds = (w[1].pose.x - w[0].pose.x).hypot(w[1].pose.y - w[0].pose.y);
        assert!(ds <= RES + 1e-9, "points {ds} m apart");
        length += ds;
        if car && ds > 1e-9 {
            let curvature = (w[1].pose.theta - w[0].pose.theta).abs() / ds;
            assert!(
                curvature <= 1.0 / config.turning_radius + 1e-3,
                "curvature {curvature}"
            );
        }
    }
    assert!(
        length <= summary.length + 1e-6 && length >= summary.length - 0.05 * summary.length - 0.01
    );
    let cusps = path
        .windows(2)
        .filter(|w| w[0].direction != w[1].direction)
        .count();
    assert_eq!(cusps, summary.cusps);
}

/// A 2.8 m-wide L-shaped corridor: along +x from x = 1 to 12 at y ∈ [1, 3.8], then up +y
/// at x ∈ [9.2, 12] to y = 15, with a 0.2 m wall across the second leg at y = 9 pierced
/// by a 1.1 m door (x ∈ [10.0, 11.1]).
fn l_corridor() -> OccupancyGrid {
    let free = [Rect(1.0, 1.0, 12.0, 3.8), Rect(9.2, 1.0, 12.0, 15.0)];
    let walls = [Rect(9.2, 9.0, 10.0, 9.2), Rect(11.1, 9.0, 12.0, 9.2)];
    map(13.0, 16.0, &free, &walls)
}

#[test]
fn hunter_turns_the_l_corridor_and_passes_the_door() {
    let grid = l_corridor();
    let start = Pose::new(2.5, 2.4, 0.0);
    let goal = to(10.55, 13.0, Some(FRAC_PI_2));
    let (result, path) = plan(&grid, &hunter(), start, goal);
    let summary = result.expect("a path through the door");
    assert_sound(&grid, &hunter(), start, goal, &summary, &path);
    assert!(path.iter().any(|p| p.pose.y > 9.2) && path.iter().any(|p| p.pose.x < 9.0));
    // Through a door 0.355 m wider than the robot, the clearance there is at most 0.18 m.
    assert!(summary.min_clearance < 0.2, "{summary:?}");
}

/// A 2.8 m-wide straight corridor 16 m long along +x, crossed at x = 8 by a 0.2 m wall with
/// a centred gate `gate` metres wide.
fn gated_corridor(gate: f64) -> OccupancyGrid {
    let free = [Rect(1.0, 1.0, 17.0, 3.8)];
    // The gate's edges on cell boundaries, so that it is exactly `gate` wide.
    let lo = ((2.4 - 0.5 * gate) / RES).round() * RES;
    let hi = lo + gate;
    let walls = [Rect(8.0, 1.0, 8.2, lo), Rect(8.0, hi, 8.2, 3.8)];
    let grid = map(18.0, 5.0, &free, &walls);
    let column = (8.1 / RES) as usize;
    let open = (0..grid.height())
        .filter(|&y| !grid.is_occupied(Cell { x: column, y }))
        .count();
    assert_eq!(
        open,
        (gate / RES).round() as usize,
        "the gate is {open} cells wide"
    );
    grid
}

#[test]
fn hunter_passes_a_one_metre_gate() {
    let grid = gated_corridor(1.0);
    let start = Pose::new(3.0, 1.8, 0.3);
    let goal = to(14.0, 2.4, Some(0.0));
    let (result, path) = plan(&grid, &hunter(), start, goal);
    let summary = result.expect("a path through the gate");
    assert_sound(&grid, &hunter(), start, goal, &summary, &path);
}

#[test]
fn hunter_is_refused_a_seventy_centimetre_gate() {
    let grid = gated_corridor(0.7);
    let start = Pose::new(3.0, 2.4, 0.0);
    let goal = to(14.0, 2.4, Some(0.0));
    // Every (cell, heading) state before the gate is searched within the default budget.
    let (result, path) = plan(&grid, &hunter(), start, goal);
    match result {
        Err(HybridError::NoWayThrough { expanded }) => assert!(expanded > 1000),
        other => panic!("expected no way through, got {other:?}"),
    }
    assert!(path.is_empty());
}

#[test]
fn hunter_reverses_out_of_a_dead_end() {
    // A 1.6 m-wide dead end (x from 5 to 12, closed at 12) off a 6 × 6 m room.
    let free = [Rect(0.5, 0.5, 6.5, 6.5), Rect(6.0, 2.7, 12.0, 4.3)];
    let grid = map(13.0, 7.0, &free, &[]);
    let start = Pose::new(10.5, 3.5, 0.0);
    let goal = to(3.0, 3.5, None);
    let (result, path) = plan(&grid, &hunter(), start, goal);
    let summary = result.expect("a way out");
    assert_sound(&grid, &hunter(), start, goal, &summary, &path);
    assert!(path.iter().any(|p| p.direction == Direction::Reverse));
}

#[test]
fn hunter_turns_round_in_a_corridor_with_cusps() {
    // A 2.6 m-wide corridor, 14 m long, closed at both ends.
    let grid = map(16.0, 5.0, &[Rect(1.0, 1.0, 15.0, 3.6)], &[]);
    let start = Pose::new(6.0, 2.3, 0.0);
    let goal = to(6.0, 2.3, Some(PI));
    let (result, path) = plan(&grid, &hunter(), start, goal);
    let summary = result.expect("a U-turn");
    assert_sound(&grid, &hunter(), start, goal, &summary, &path);
    assert!(summary.cusps >= 1, "{summary:?}");
    let stretches: Vec<&[PathPoint]> = segments(&path).collect();
    assert_eq!(stretches.len(), summary.cusps + 1);
    assert_eq!(
        stretches.iter().map(|s| s.len() - 1).sum::<usize>(),
        path.len() - 1
    );
    for pair in stretches.windows(2) {
        assert_eq!(
            pair[0][pair[0].len() - 1],
            pair[1][0],
            "stretches share the cusp"
        );
    }
    for s in &stretches {
        assert!(s[1..].iter().all(|p| p.direction == s[1].direction));
    }
}

#[test]
fn segments_of_short_paths() {
    let point = |direction| PathPoint {
        pose: Pose::default(),
        direction,
    };
    assert_eq!(segments(&[]).count(), 0);
    let one = [point(Direction::Forward)];
    assert_eq!(segments(&one).collect::<Vec<_>>(), [&one[..]]);
    let (f, r) = (Direction::Forward, Direction::Reverse);
    let path = [point(r), point(r), point(f), point(f), point(r)];
    let lengths: Vec<usize> = segments(&path).map(<[PathPoint]>::len).collect();
    assert_eq!(lengths, [2, 3, 2]);
}

#[test]
fn bad_starts_and_goals_are_named() {
    let grid = l_corridor();
    let start = Pose::new(2.5, 2.4, 0.0);
    let run = |start, goal| plan(&grid, &hunter(), start, goal).0;
    // Inside the wall beside the door, and a goal whose footprint sticks into a wall.
    assert_eq!(
        run(start, to(9.5, 9.1, Some(0.0))),
        Err(HybridError::GoalInCollision { any_heading: false })
    );
    assert_eq!(
        run(start, to(5.0, 3.3, Some(FRAC_PI_2))),
        Err(HybridError::GoalInCollision { any_heading: false })
    );
    assert_eq!(
        run(start, to(9.5, 9.1, None)),
        Err(HybridError::GoalInCollision { any_heading: true })
    );
    assert_eq!(
        run(start, to(30.0, 2.0, None)),
        Err(HybridError::GoalOutside)
    );
    assert_eq!(
        run(Pose::new(-1.0, 2.0, 0.0), to(5.0, 2.4, None)),
        Err(HybridError::StartOutside)
    );
    assert_eq!(
        run(Pose::new(1.1, 2.4, 0.0), to(5.0, 2.4, None)),
        Err(HybridError::StartInCollision)
    );
    assert_eq!(
        run(Pose::new(f64::NAN, 2.4, 0.0), to(5.0, 2.4, None)),
        Err(HybridError::StartOutside)
    );
}

#[test]
fn a_tiny_budget_is_reported_with_its_count() {
    let grid = l_corridor();
    let mut config = HybridConfig::for_profile(&hunter());
    config.max_nodes = 50;
    let start = Pose::new(2.5, 2.4, 0.0);
    let (result, path) = plan_with(
        &grid,
        &hunter(),
        config,
        start,
        to(10.55, 13.0, Some(FRAC_PI_2)),
    );
    match result {
        Err(HybridError::BudgetExhausted { nodes, expanded }) => {
            assert_eq!(nodes, 50);
            assert!(expanded > 0 && expanded <= 50);
        }
        other => panic!("expected the budget error, got {other:?}"),
    }
    assert!(path.is_empty());
}

#[test]
fn a_short_buffer_is_reported_and_left_empty() {
    let grid = gated_corridor(1.0);
    let mut planner =
        FootprintPlanner::new(&grid, &hunter(), HybridConfig::for_profile(&hunter())).unwrap();
    let mut out = Vec::with_capacity(10);
    let result = planner.plan(
        &grid,
        Pose::new(3.0, 2.4, 0.0),
        to(14.0, 2.4, Some(0.0)),
        &mut out,
    );
    match result {
        Err(HybridError::PathTooLong { needed, capacity }) => {
            assert!(needed > 100);
            assert_eq!(capacity, 10);
        }
        other => panic!("expected PathTooLong, got {other:?}"),
    }
    assert!(out.is_empty());
}

#[test]
fn a_goal_without_heading_accepts_any_final_heading() {
    let grid = l_corridor();
    let start = Pose::new(2.5, 2.4, 0.0);
    let goal = to(10.55, 6.0, None);
    let (result, path) = plan(&grid, &hunter(), start, goal);
    let summary = result.expect("a path");
    assert_sound(&grid, &hunter(), start, goal, &summary, &path);
}

#[test]
fn diff_drive_paths_follow_the_grid_with_headings_along_them() {
    let profile = small_diff();
    let grid = gated_corridor(1.0);
    let start = Pose::new(3.0, 1.8, 0.0);
    let goal = to(14.0, 2.4, Some(FRAC_PI_2));
    let (result, path) = plan(&grid, &profile, start, goal);
    let summary = result.expect("a path through the gate");
    assert_sound(&grid, &profile, start, goal, &summary, &path);
    assert!(path.iter().all(|p| p.direction == Direction::Forward));
    for w in path.windows(2) {
        let d = Vector2::new(w[1].pose.x - w[0].pose.x, w[1].pose.y - w[0].pose.y);
        if d.norm() > 1e-9 {
            assert!(wrap_angle(w[1].pose.theta - d.y.atan2(d.x)).abs() < 1e-9);
        }
    }
    let (narrow, _) = plan(&gated_corridor(0.5), &profile, start, goal);
    assert!(
        matches!(narrow, Err(HybridError::NoWayThrough { .. })),
        "{narrow:?}"
    );
}

#[test]
fn planning_does_not_allocate() {
    let grid = l_corridor();
    let profile = hunter();
    let mut planner =
        FootprintPlanner::new(&grid, &profile, HybridConfig::for_profile(&profile)).unwrap();
    let mut out = Vec::with_capacity(4000);
    let start = Pose::new(2.5, 2.4, 0.0);
    for goal in [to(10.55, 13.0, Some(FRAC_PI_2)), to(5.0, 2.4, None)] {
        let (result, allocations) = counted(|| planner.plan(&grid, start, goal, &mut out));
        result.expect("a path");
        assert_eq!(allocations, 0, "plan allocated");
    }
}

/// ASE's global layer on a 0.85 m door: the Hunter grown by the default 8 cm margin
/// (0.905 m) finds no way through the door's cells; walking down the margin ladder,
/// `set_profile` regrows the same planner until one fits, and that path clears the door with
/// the exact footprint; setting the nominal margin back refuses the door again. The
/// diff-drive robot's grid search changes its inflation radius the same way: the exact
/// footprint passes, grown by 25 cm (0.93 m) it does not.
#[test]
fn lowering_the_margin_down_the_ladder_opens_a_door_the_nominal_margin_closes() {
    use serp_core::ase::MarginLadder;
    use serp_core::params::ParamId;
    let grid = map(
        12.0,
        6.0,
        &[Rect(0.5, 1.6, 11.5, 4.4)],
        &[Rect(6.0, 1.6, 6.2, 2.575), Rect(6.0, 3.425, 6.2, 4.4)],
    );
    let (start, goal) = (Pose::new(2.0, 3.0, 0.0), to(10.0, 3.0, Some(0.0)));
    let nominal = ParamId::PlanMargin.spec().default;
    let mut out = Vec::with_capacity(4000);
    let robot = hunter();
    let config = HybridConfig::for_profile(&robot);
    let mut planner = FootprintPlanner::new(&grid, &robot.grown(nominal), config).unwrap();
    let first = planner.plan(&grid, start, goal, &mut out);
    assert!(
        matches!(first, Err(HybridError::NoWayThrough { .. })),
        "{first:?}"
    );
    let found = MarginLadder::below(nominal).find(|&m| {
        planner.set_profile(&robot.grown(m)).unwrap();
        planner.plan(&grid, start, goal, &mut out).is_ok()
    });
    let m = found.expect("a margin down to the floor fits");
    assert!(m < nominal && m >= ParamId::PlanMargin.spec().min, "{m}");
    let squares = occupied_squares(&grid);
    let fp = robot.footprint().unwrap();
    assert!(out.iter().all(|p| !collides(&grid, &squares, &fp, p.pose)));
    planner.set_profile(&robot.grown(nominal)).unwrap();
    assert!(planner.plan(&grid, start, goal, &mut out).is_err());

    let diff = small_diff();
    let mut config = HybridConfig::for_profile(&diff);
    config.diff_margin = 0.0;
    let mut planner = FootprintPlanner::new(&grid, &diff, config).unwrap();
    assert!(planner.plan(&grid, start, goal, &mut out).is_ok());
    planner.set_profile(&diff.grown(0.25)).unwrap();
    assert!(planner.plan(&grid, start, goal, &mut out).is_err());
    planner.set_profile(&diff).unwrap();
    assert!(planner.plan(&grid, start, goal, &mut out).is_ok());
}
