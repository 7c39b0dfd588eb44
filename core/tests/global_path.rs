//! The occupancy grid and the A* global planner against independent methods: a brute-force
//! inflation and Dijkstra on random grids, a flood fill for reachability, dense sampling of
//! the simplified path, a scan-clearing scenario, a corridor with a box, and a counting
//! global allocator for `integrate_scan` and `plan`.
//!
//! Only allocations made on the measuring thread while it measures are counted (a
//! thread-local flag), and measurements are serialised (a mutex), as in `allocations.rs`.

use nalgebra::Vector2;
use serp_core::global_path::{
    Cell, GridPlanner, LOG_ODDS_MAX, LOG_ODDS_MISS, OccupancyGrid, PlanError, PlannerConfig,
};
use serp_core::kinematics::Pose;
use serp_core::reference::PathTracker;
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashSet, VecDeque};
use std::time::Instant;

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::counted;
#[path = "support/xorshift.rs"]
mod xorshift;
use xorshift::XorShift;

/// Points every `step` metres from a to b.
fn line(a: Vector2<f64>, b: Vector2<f64>, step: f64, out: &mut Vec<Vector2<f64>>) {
    let n = ((b - a).norm() / step).ceil().max(1.0) as usize;
    out.extend((0..=n).map(|i| a + (b - a) * (i as f64 / n as f64)));
}

/// Outline of the axis-aligned rectangle lo–hi, a point every 2 cm.
fn outline(lo: Vector2<f64>, hi: Vector2<f64>, out: &mut Vec<Vector2<f64>>) {
    let corners = [
        lo,
        Vector2::new(hi.x, lo.y),
        hi,
        Vector2::new(lo.x, hi.y),
        lo,
    ];
    for w in corners.windows(2) {
        line(w[0], w[1], 0.02, out);
    }
}

/// Brute-force inflation of a grid, from its occupied cells, following the documented
/// rules of `PlannerConfig`.
struct Reference {
    width: usize,
    height: usize,
    resolution: f64,
    blocked: Vec<bool>,
    /// Step-cost factor of entering each free cell.
    factor: Vec<f64>,
}

impl Reference {
    fn new(grid: &OccupancyGrid, config: &PlannerConfig) -> Self {
        let (width, height, res) = (grid.width(), grid.height(), grid.resolution());
        let cells: Vec<Cell> = (0..height)
            .flat_map(|y| (0..width).map(move |x| Cell { x, y }))
            .collect();
        let occupied: Vec<Cell> = cells
            .iter()
            .copied()
            .filter(|&c| grid.is_occupied(c))
            .collect();
        let mut blocked = vec![false; cells.len()];
        let mut factor = vec![1.0; cells.len()];
        for (i, c) in cells.iter().enumerate() {
            // Distance between the squares of the cells [m].
            let gap = |o: &Cell| {
                let dx = c.x.abs_diff(o.x).saturating_sub(1) as f64;
                let dy = c.y.abs_diff(o.y).saturating_sub(1) as f64;
                dx.hypot(dy) * res
            };
            let d = occupied.iter().map(gap).fold(f64::INFINITY, f64::min);
            blocked[i] = grid.is_occupied(*c) || d < config.inflation_radius;
            let into_band = d - config.inflation_radius;
            if !blocked[i] && into_band < config.soft_band {
                factor[i] = 1.0 + config.soft_weight * (1.0 - into_band / config.soft_band);
            }
        }
        Reference {
            width,
            height,
            resolution: res,
            blocked,
            factor,
        }
    }

    fn blocked_at(&self, x: i64, y: i64) -> bool {
        let inside = x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height;
        !inside || self.blocked[y as usize * self.width + x as usize]
    }

    /// Cheapest 8-connected path cost from cell s to cell t [m] (no diagonal move past a
    /// blocked cell), by Dijkstra; None if unreachable.
    fn dijkstra(&self, s: Cell, t: Cell) -> Option<f64> {
        let w = self.width;
        let mut dist = vec![f64::INFINITY; w * self.height];
        let mut heap = BinaryHeap::new();
        dist[s.y * w + s.x] = 0.0;
        // Non-negative floats order like their bit patterns.
        heap.push(Reverse((0.0f64.to_bits(), s.y * w + s.x)));
        while let Some(Reverse((bits, u))) = heap.pop() {
            let d = f64::from_bits(bits);
            if d > dist[u] {
                continue;
            }
            if u == t.y * w + t.x {
                return Some(d);
            }
            let (ux, uy) = ((u % w) as i64, (u / w) as i64);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    let (vx, vy) = (ux + dx, uy + dy);
                    if (dx, dy) == (0, 0) || self.blocked_at(vx, vy) {
                        continue;
                    }
                    let diagonal = dx != 0 && dy != 0;
                    if diagonal && (self.blocked_at(vx, uy) || self.blocked_at(ux, vy)) {
                        continue;
                    }
                    let v = vy as usize * w + vx as usize;
                    let length = if diagonal { 2f64.sqrt() } else { 1.0 };
                    let nd = d + length * self.factor[v] * self.resolution;
                    if nd < dist[v] {
                        dist[v] = nd;
                        heap.push(Reverse((nd.to_bits(), v)));
                    }
                }
            }
        }
        None
    }

    /// Whether t can be reached from s through free cells, by a 4-connected flood fill
    /// (without corner cutting, diagonal moves add no connectivity).
    fn reachable(&self, s: Cell, t: Cell) -> bool {
        let w = self.width;
        let mut seen = vec![false; w * self.height];
        let mut queue = VecDeque::from([(s.x as i64, s.y as i64)]);
        seen[s.y * w + s.x] = true;
        while let Some((x, y)) = queue.pop_front() {
            if (x as usize, y as usize) == (t.x, t.y) {
                return true;
            }
            for (nx, ny) in [(x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)] {
                if !self.blocked_at(nx, ny) && !seen[ny as usize * w + nx as usize] {
                    seen[ny as usize * w + nx as usize] = true;
                    queue.push_back((nx, ny));
                }
            }
        }
        false
    }
}

/// A random planning problem: grid, settings, and start and goal points in free cells.
struct Case {
    grid: OccupancyGrid,
    config: PlannerConfig,
    reference: Reference,
    start: Vector2<f64>,
    goal: Vector2<f64>,
}

impl Case {
    /// A random grid with rectangles and scattered cells occupied (about `density` of the
    /// cells scattered), a random inflation and soft cost; None if it has no free cell.
    fn random(rng: &mut XorShift, density: f64) -> Option<Case> {
        let res = [0.05, 0.1, 0.2][rng.below(3)];
        let (w, h) = (20 + rng.below(25), 15 + rng.below(25));
        let origin = Vector2::new(rng.uniform(-10.0, 10.0), rng.uniform(-10.0, 10.0));
        let mut grid = OccupancyGrid::new(origin, res, w, h).expect("valid grid");
        let mut occupy = |x: usize, y: usize| {
            let at = grid.cell_to_world(Cell { x, y });
            grid.mark_occupied(at)
        };
        for _ in 0..rng.below(6) {
            let (x0, y0, dx, dy) = (rng.below(w), rng.below(h), rng.below(6), rng.below(6));
            for x in x0..(x0 + dx).min(w) {
                for y in y0..(y0 + dy).min(h) {
                    occupy(x, y);
                }
            }
        }
        for _ in 0..(density * (w * h) as f64) as usize {
            occupy(rng.below(w), rng.below(h));
        }
        let soft = rng.below(2) == 0;
        let config = PlannerConfig {
            inflation_radius: rng.uniform(0.0, 2.5 * res),
            soft_band: if soft {
                rng.uniform(0.0, 4.0 * res)
            } else {
                0.0
            },
            soft_weight: if soft { rng.uniform(0.0, 2.0) } else { 0.0 },
        };
        let reference = Reference::new(&grid, &config);
        let free: Vec<usize> = (0..w * h).filter(|&i| !reference.blocked[i]).collect();
        if free.is_empty() {
            return None;
        }
        let point = |rng: &mut XorShift| {
            let i = free[rng.below(free.len())];
            let (x, y) = ((i % w) as f64, (i / w) as f64);
            origin + Vector2::new(x + rng.uniform(0.01, 0.99), y + rng.uniform(0.01, 0.99)) * res
        };
        let (start, goal) = (point(rng), point(rng));
        Some(Case {
            grid,
            config,
            reference,
            start,
            goal,
        })
    }

    fn cell(&self, p: Vector2<f64>) -> Cell {
        self.grid.world_to_cell(p).expect("point in the grid")
    }

    fn planner(&self) -> GridPlanner {
        GridPlanner::new(&self.grid, self.config).expect("valid planner settings")
    }
}

/// Path points every `step` metres along every segment, ends included.
fn samples(path: &[Vector2<f64>], step: f64) -> Vec<Vector2<f64>> {
    let mut out = Vec::new();
    for w in path.windows(2) {
        line(w[0], w[1], step, &mut out);
    }
    out
}

#[test]
fn astar_cost_equals_dijkstra_on_random_grids() {
    let mut rng = XorShift(0x5EED_0001);
    let (mut compared, mut soft) = (0, 0);
    while compared < 300 {
        let Some(case) = Case::random(&mut rng, 0.15) else {
            continue;
        };
        let (s, t) = (case.cell(case.start), case.cell(case.goal));
        let Some(expected) = case.reference.dijkstra(s, t) else {
            continue;
        };
        let mut planner = case.planner();
        let mut out = Vec::with_capacity(4096);
        let summary = planner
            .plan(&case.grid, case.start, case.goal, &mut out)
            .unwrap_or_else(|e| panic!("reachable case failed: {e}"));
        assert!(
            (summary.cost - expected).abs() <= 1e-9 * expected.max(1.0),
            "A* cost {} ≠ Dijkstra {expected} ({:?})",
            summary.cost,
            case.config
        );
        assert!(summary.length <= summary.cost + 1e-9 && !summary.escaped);
        if case.config.soft_weight == 0.0 {
            assert!((summary.length - summary.cost).abs() <= 1e-9);
        }
        for y in 0..case.grid.height() {
            for x in 0..case.grid.width() {
                let blocked = case.reference.blocked[y * case.grid.width() + x];
                assert_eq!(planner.is_blocked(Cell { x, y }), blocked, "cell {x}, {y}");
            }
        }
        soft += usize::from(summary.cost > summary.length + 1e-9);
        compared += 1;
    }
    assert!(soft > 30, "only {soft} cases exercised the soft cost");
}

#[test]
fn simplified_paths_never_touch_blocked_cells() {
    let mut rng = XorShift(0x5EED_0002);
    let mut checked = 0;
    while checked < 300 {
        let Some(case) = Case::random(&mut rng, 0.1) else {
            continue;
        };
        let mut out = Vec::with_capacity(4096);
        if case
            .planner()
            .plan(&case.grid, case.start, case.goal, &mut out)
            .is_err()
        {
            continue;
        }
        assert_eq!((out[0], out[out.len() - 1]), (case.start, case.goal));
        for p in samples(&out, case.grid.resolution() / 50.0) {
            let c = case.cell(p);
            let i = c.y * case.grid.width() + c.x;
            assert!(
                !case.reference.blocked[i],
                "{p:?} in blocked {c:?}: {out:?}"
            );
        }
        if case.start != case.goal {
            PathTracker::new(&out).expect("the tracker accepts the path");
        }
        checked += 1;
    }
}

#[test]
fn no_path_exactly_when_flood_fill_says_unreachable() {
    let mut rng = XorShift(0x5EED_0003);
    let (mut reachable, mut unreachable) = (0, 0);
    while reachable + unreachable < 400 {
        let Some(case) = Case::random(&mut rng, 0.3) else {
            continue;
        };
        let (s, t) = (case.cell(case.start), case.cell(case.goal));
        let mut out = Vec::with_capacity(4096);
        let result = case
            .planner()
            .plan(&case.grid, case.start, case.goal, &mut out);
        if case.reference.reachable(s, t) {
            assert!(result.is_ok(), "reachable but {result:?}");
            reachable += 1;
        } else {
            assert_eq!(result, Err(PlanError::NoPath));
            assert!(out.is_empty());
            unreachable += 1;
        }
    }
    assert!(
        reachable > 50 && unreachable > 50,
        "{reachable} / {unreachable}"
    );
}

/// World position of robot-frame point p seen from pose.
fn to_world(pose: Pose, p: Vector2<f64>) -> Vector2<f64> {
    let (s, c) = pose.theta.sin_cos();
    Vector2::new(pose.x + c * p.x - s * p.y, pose.y + s * p.x + c * p.y)
}

#[test]
fn a_removed_wall_is_cleared_by_the_scans_that_see_through_it() {
    let mut grid = OccupancyGrid::new(Vector2::new(-3.0, -5.0), 0.05, 200, 200).expect("grid");
    let pose = Pose::new(0.3, -0.2, 0.3);
    let (mut wall, mut beyond) = (Vec::new(), Vec::new());
    line(
        Vector2::new(3.0, -1.0),
        Vector2::new(3.0, 1.0),
        0.02,
        &mut wall,
    );
    line(
        Vector2::new(5.0, -1.8),
        Vector2::new(5.0, 1.8),
        0.005,
        &mut beyond,
    );
    let cell = |grid: &OccupancyGrid, p| grid_cell(grid, to_world(pose, p));
    let wall_cells: HashSet<Cell> = wall.iter().map(|&p| cell(&grid, p)).collect();
    for _ in 0..3 {
        grid.integrate_scan(pose, &wall, 10.0);
        assert!(wall_cells.iter().all(|&c| grid.is_occupied(c)));
    }
    // The wall cells some ray to the farther points passes through (dense sampling).
    let mut seen_through = HashSet::new();
    for &p in &beyond {
        for q in samples(&[Vector2::zeros(), p], 0.001) {
            seen_through.insert(cell(&grid, q));
        }
    }
    let cleared: Vec<Cell> = wall_cells.intersection(&seen_through).copied().collect();
    assert!(
        cleared.len() * 100 >= wall_cells.len() * 95,
        "rays miss the wall"
    );
    let scans = (LOG_ODDS_MAX / LOG_ODDS_MISS) as usize;
    for scan in 1..=scans {
        grid.integrate_scan(pose, &beyond, 10.0);
        let left = cleared.iter().filter(|&&c| grid.is_occupied(c)).count();
        if scan < scans {
            assert_eq!(
                left,
                cleared.len(),
                "one scan less than {scans} clears nothing"
            );
        } else {
            assert_eq!(
                left, 0,
                "{left} wall cells still occupied after {scans} scans"
            );
        }
        assert!(beyond.iter().all(|&p| grid.is_occupied(cell(&grid, p))));
    }
}

fn grid_cell(grid: &OccupancyGrid, p: Vector2<f64>) -> Cell {
    grid.world_to_cell(p).expect("point in the grid")
}

#[test]
fn scans_ignore_bad_input_and_clear_only_inside_the_grid_and_range() {
    let mut grid = OccupancyGrid::new(Vector2::zeros(), 0.1, 100, 100).expect("grid");
    let v = Vector2::new;
    // East of the sensor, 1.5 m north of it, and 2.5 m north of it.
    let statics = [v(9.05, 5.05), v(5.05, 6.55), v(5.05, 7.55)];
    for p in statics {
        assert!(grid.mark_occupied(p));
    }
    assert!(!grid.mark_occupied(v(-0.1, 5.0)) && !grid.mark_occupied(v(f64::NAN, 1.0)));
    let occupied = |grid: &OccupancyGrid| {
        let all = (0..100).flat_map(|y| (0..100).map(move |x| Cell { x, y }));
        all.filter(|&c| grid.is_occupied(c)).collect::<Vec<_>>()
    };
    let before = occupied(&grid);
    let pose = Pose::new(5.05, 5.05, 0.0);
    let bad = [v(f64::NAN, 0.0), v(0.0, f64::INFINITY)];
    grid.integrate_scan(pose, &bad, 10.0);
    grid.integrate_scan(Pose::new(f64::NAN, 0.0, 0.0), &[v(4.0, 0.0)], 10.0);
    grid.integrate_scan(pose, &[v(3.0, 0.0)], f64::NAN);
    grid.integrate_scan(pose, &[v(3.0, 0.0)], 0.0);
    assert_eq!(occupied(&grid), before);
    // A return outside the grid (east), and one beyond the range (north, 3 m for a 2 m
    // range): neither is marked, but their rays clear the static cells on their way, inside
    // the grid and up to the range only.
    let far_north = Cell { x: 50, y: 75 };
    for _ in 0..4 {
        grid.integrate_scan(pose, &[v(20.0, 0.0)], f64::INFINITY);
        grid.integrate_scan(pose, &[v(0.0, 3.0)], 2.0);
    }
    assert_eq!(occupied(&grid), [far_north]);
    // Cells seen free (at LOG_ODDS_MIN) need two hits; a return in the sensor's own cell is
    // not cleared by the other ray of its scan.
    let hits = [v(1.0, 0.0), v(0.0, 0.0)];
    grid.integrate_scan(pose, &hits, 2.0);
    assert_eq!(occupied(&grid), [far_north]);
    grid.integrate_scan(pose, &hits, 2.0);
    let marked = [Cell { x: 50, y: 50 }, Cell { x: 60, y: 50 }, far_north];
    assert_eq!(occupied(&grid), marked);
}

/// A 2.4 m corridor along x (walls at y = ±1.2) on a 0.05 m grid, with a 0.8 × 1.0 m box
/// against the left wall at x = 7…7.8 that the robot at `pose` sees in one scan. Returns the
/// grid and every obstacle point.
fn corridor_with_box(pose: Pose) -> (OccupancyGrid, Vec<Vector2<f64>>) {
    let v = Vector2::new;
    let mut grid = OccupancyGrid::new(v(-1.0, -2.0), 0.05, 360, 80).expect("grid");
    let mut points = Vec::new();
    for y in [-1.2, 1.2] {
        line(v(-0.9, y), v(16.9, y), 0.02, &mut points);
    }
    for &p in &points {
        assert!(grid.mark_occupied(p));
    }
    let mut box_points = Vec::new();
    outline(v(7.0, 0.2), v(7.8, 1.2), &mut box_points);
    let (s, c) = pose.theta.sin_cos();
    let in_robot_frame: Vec<_> = box_points
        .iter()
        .map(|p| {
            let d = p - v(pose.x, pose.y);
            v(c * d.x + s * d.y, -s * d.x + c * d.y)
        })
        .collect();
    grid.integrate_scan(pose, &in_robot_frame, 20.0);
    for &p in &box_points {
        assert!(
            grid.is_occupied(grid_cell(&grid, p)),
            "box point {p:?} not marked"
        );
    }
    points.extend(box_points);
    (grid, points)
}

#[test]
fn plans_around_a_box_in_a_corridor_keeping_the_inflation_radius() {
    let pose = Pose::new(1.0, 0.0, 0.1);
    let (grid, obstacles) = corridor_with_box(pose);
    let config = PlannerConfig::new(0.45);
    let mut planner = GridPlanner::new(&grid, config).expect("planner");
    let mut out = Vec::with_capacity(256);
    let (start, goal) = (Vector2::new(1.0, 0.0), Vector2::new(14.0, 0.3));
    let summary = planner
        .plan(&grid, start, goal, &mut out)
        .expect("a path around the box");
    let clearance = samples(&out, 0.005)
        .iter()
        .map(|p| {
            let d = obstacles.iter().map(|q| (p - q).norm());
            d.fold(f64::INFINITY, f64::min)
        })
        .fold(f64::INFINITY, f64::min);
    println!(
        "corridor: {} points, raw {} cells, length {:.2} m, cost {:.2}, clearance {clearance:.3} m",
        out.len(),
        summary.cells,
        summary.length,
        summary.cost
    );
    assert!(
        clearance >= config.inflation_radius,
        "clearance {clearance}"
    );
    let by_box: Vec<_> = samples(&out, 0.01)
        .into_iter()
        .filter(|p| (7.0..=7.8).contains(&p.x))
        .collect();
    assert!(!by_box.is_empty() && by_box.iter().all(|p| p.y < -0.25));
    assert!(out.len() >= 3 && out.len() < 12, "{out:?}");
    PathTracker::new(&out).expect("the tracker accepts the path");
}

#[test]
fn a_start_inside_the_inflation_escapes_then_stays_clear() {
    let (grid, _) = corridor_with_box(Pose::new(1.0, 0.0, 0.0));
    let mut planner = GridPlanner::new(&grid, PlannerConfig::new(0.45)).expect("planner");
    let mut out = Vec::with_capacity(256);
    let start = Vector2::new(3.0, 1.0);
    let summary = planner
        .plan(&grid, start, Vector2::new(12.0, 0.0), &mut out)
        .expect("escape and path");
    assert!(summary.escaped);
    let blocked: Vec<bool> = samples(&out, 0.005)
        .iter()
        .map(|&p| planner.is_blocked(grid_cell(&grid, p)))
        .collect();
    let first_free = blocked
        .iter()
        .position(|&b| !b)
        .expect("leaves the inflation");
    assert!(blocked[..first_free].iter().all(|&b| b));
    assert!(blocked[first_free..].iter().all(|&b| !b), "{out:?}");
    assert!(out[1].y < start.y, "escapes away from the wall: {out:?}");

    let v = Vector2::new;
    let mut cage = OccupancyGrid::new(v(0.0, 0.0), 0.05, 60, 60).expect("grid");
    let mut walls = Vec::new();
    outline(v(1.3, 1.3), v(1.8, 1.8), &mut walls);
    for p in walls {
        cage.mark_occupied(p);
    }
    let mut planner = GridPlanner::new(&cage, PlannerConfig::new(0.3)).expect("planner");
    let result = planner.plan(&cage, v(1.55, 1.55), v(0.2, 0.2), &mut out);
    assert_eq!(result, Err(PlanError::StartBlocked));
}

#[test]
fn reports_each_error() {
    let (grid, _) = corridor_with_box(Pose::new(1.0, 0.0, 0.0));
    let mut planner = GridPlanner::new(&grid, PlannerConfig::new(0.45)).expect("planner");
    let v = Vector2::new;
    let mut out = Vec::with_capacity(256);
    let (start, goal) = (v(1.0, 0.0), v(14.0, 0.0));
    let mut plan = |grid: &OccupancyGrid, s, g, out: &mut Vec<_>| {
        let result = planner.plan(grid, s, g, out);
        assert!(result.is_ok() || out.is_empty());
        result.map(|_| out.len())
    };
    let cases = [
        (v(-2.0, 0.0), goal, PlanError::StartOutside),
        (v(f64::NAN, 0.0), goal, PlanError::StartOutside),
        (start, v(0.0, 2.5), PlanError::GoalOutside),
        (start, v(14.0, 1.2), PlanError::GoalBlocked),
        (start, v(7.4, 0.0), PlanError::GoalBlocked),
    ];
    for (s, g, expected) in cases {
        assert_eq!(plan(&grid, s, g, &mut out), Err(expected.clone()));
        assert!(!expected.to_string().is_empty());
    }
    let mut short = Vec::with_capacity(2);
    let too_long = plan(&grid, start, goal, &mut short);
    assert!(
        matches!(too_long, Err(PlanError::PathTooLong { needed, capacity: 2 }) if needed > 2),
        "{too_long:?}"
    );
    assert_eq!(short.capacity(), 2);
    let same_cell = (v(1.0, 0.0), v(1.02, 0.03));
    assert_eq!(plan(&grid, same_cell.0, same_cell.1, &mut short), Ok(2));
    assert_eq!(short, [same_cell.0, same_cell.1]);
    let other = OccupancyGrid::new(grid.origin(), 0.05, 100, 80).expect("grid");
    assert_eq!(
        plan(&other, start, goal, &mut out),
        Err(PlanError::GridMismatch)
    );
    let mut closed = grid.clone();
    let mut door = Vec::new();
    line(v(10.0, -1.2), v(10.0, 1.2), 0.02, &mut door);
    for p in door {
        closed.mark_occupied(p);
    }
    assert_eq!(plan(&closed, start, goal, &mut out), Err(PlanError::NoPath));
}

#[test]
fn rejects_bad_settings() {
    let v = Vector2::new;
    assert!(OccupancyGrid::new(v(0.0, 0.0), 0.0, 10, 10).is_err());
    assert!(OccupancyGrid::new(v(0.0, 0.0), f64::NAN, 10, 10).is_err());
    assert!(OccupancyGrid::new(v(f64::INFINITY, 0.0), 0.1, 10, 10).is_err());
    assert!(OccupancyGrid::new(v(0.0, 0.0), 0.1, 0, 10).is_err());
    let e = OccupancyGrid::new(v(0.0, 0.0), 0.1, 10, 40_000).expect_err("too high");
    assert_eq!(e.what, "height");
    assert!(!e.to_string().is_empty());
    let grid = OccupancyGrid::new(v(0.0, 0.0), 0.1, 10, 10).expect("grid");
    for config in [
        PlannerConfig::new(-0.1),
        PlannerConfig::new(f64::NAN),
        PlannerConfig {
            soft_band: f64::INFINITY,
            ..PlannerConfig::new(0.3)
        },
        PlannerConfig {
            soft_weight: -1.0,
            ..PlannerConfig::new(0.3)
        },
    ] {
        assert!(GridPlanner::new(&grid, config).is_err(), "{config:?}");
    }
}

#[test]
fn integrate_scan_and_plan_do_not_allocate() {
    let pose = Pose::new(1.0, 0.0, 0.0);
    let (mut grid, _) = corridor_with_box(pose);
    let mut planner = GridPlanner::new(&grid, PlannerConfig::new(0.45)).expect("planner");
    let mut out = Vec::with_capacity(256);
    let goals = [Vector2::new(14.0, 0.0), Vector2::new(5.0, -0.5)];
    for k in 0..10 {
        let at = Pose::new(1.0 + 0.3 * k as f64, 0.1, 0.05 * k as f64);
        let scan = corridor_scan(at);
        let ((), scans) = counted(|| grid.integrate_scan(at, &scan, 8.0));
        assert_eq!(scans, 0, "integrate_scan allocated");
        let goal = goals[k % 2];
        let (result, plans) =
            counted(|| planner.plan(&grid, Vector2::new(1.0, 0.0), goal, &mut out));
        result.expect("path");
        assert_eq!(plans, 0, "plan allocated");
        assert_eq!(out.capacity(), 256);
    }
}

/// A 720-beam scan of the corridor walls (y = ±1.2) from `pose`, in the robot frame; beams
/// that see no wall within 10 m return at 10 m.
fn corridor_scan(pose: Pose) -> Vec<Vector2<f64>> {
    (0..720)
        .map(|i| {
            let a = (i as f64 / 720.0) * std::f64::consts::TAU;
            let up = (pose.theta + a).sin();
            let range = if up.abs() < 1e-3 {
                10.0
            } else {
                (up.signum() * 1.2 - pose.y) / up
            };
            Vector2::new(a.cos(), a.sin()) * range.min(10.0)
        })
        .collect()
}

/// 20 × 20 m at 5 cm with clutter (four walls across the room, each with a 1.5 m gap at
/// alternating ends, and 60 random boxes), and empty: times corner-to-corner plans with a
/// 0.3 m inflation, printed (run with `--nocapture`), not asserted.
#[test]
fn plan_time_on_400_by_400_cells() {
    let v = Vector2::new;
    let mut grid = OccupancyGrid::new(v(0.0, 0.0), 0.05, 400, 400).expect("grid");
    let mut points = Vec::new();
    for (i, x) in [4.0, 8.0, 12.0, 16.0].into_iter().enumerate() {
        // Walls across the room, each with a 1.5 m gap, alternating ends.
        let (a, b) = if i % 2 == 0 { (0.0, 18.5) } else { (1.5, 20.0) };
        line(v(x, a), v(x, b), 0.02, &mut points);
    }
    let mut rng = XorShift(0x5EED_0400);
    for _ in 0..60 {
        let lo = v(rng.uniform(1.0, 17.5), rng.uniform(2.0, 17.5));
        outline(
            lo,
            lo + v(rng.uniform(0.2, 1.0), rng.uniform(0.2, 1.0)),
            &mut points,
        );
    }
    for p in points {
        grid.mark_occupied(p);
    }
    let soft = PlannerConfig::new(0.3);
    let hard = PlannerConfig {
        soft_band: 0.0,
        ..soft
    };
    let mut out = Vec::with_capacity(1024);
    let empty = OccupancyGrid::new(v(0.0, 0.0), 0.05, 400, 400).expect("grid");
    let cases = [
        ("cluttered, soft cost", &grid, soft),
        ("cluttered, length only", &grid, hard),
        ("empty, soft cost", &empty, soft),
    ];
    for (name, grid, config) in cases {
        let mut planner = GridPlanner::new(grid, config).expect("planner");
        let mut times = Vec::new();
        let mut summary = None;
        for _ in 0..10 {
            let began = Instant::now();
            summary = Some(planner.plan(grid, v(0.5, 0.5), v(19.5, 19.5), &mut out));
            times.push(began.elapsed().as_secs_f64() * 1e3);
        }
        let summary = summary.expect("ran").expect("corner-to-corner path");
        times.sort_by(f64::total_cmp);
        println!(
            "400×400 {name}: plan median {:.2} ms, max {:.2} ms; {} expanded, raw {} cells, \
             {:.2} m, {} points",
            times[times.len() / 2],
            times[times.len() - 1],
            summary.expanded,
            summary.cells,
            summary.length,
            out.len()
        );
    }
}
