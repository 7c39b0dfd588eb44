//! Global path search: an occupancy grid fed by range scans, and A* over it.
//!
//! The daemon keeps one [`OccupancyGrid`] of the area it drives in, marks the static map into
//! it once ([`OccupancyGrid::mark_occupied`]) and integrates every range scan
//! ([`OccupancyGrid::integrate_scan`]); at 1–2 Hz a [`GridPlanner`] turns "go to (x, y)" into
//! a polyline of waypoints for [`PathTracker`](crate::reference::PathTracker). Both are sized
//! at construction and never allocate afterwards.
//!
//! Coordinates: the grid is axis-aligned in the world frame. Cell `(x, y)` covers the square
//! `origin + resolution·[x, x + 1) × [y, y + 1)` [m]; `x` counts along world +x, `y` along
//! world +y.

use crate::distance_field::{Edt, FAR, column_distances};
use crate::indexed_heap::IndexedHeap;
use crate::kinematics::Pose;
use core::f64::consts::SQRT_2;
use nalgebra::Vector2;
use std::fmt;

/// Log-odds added to a cell a scan point falls in, in units of 0.05 nat (1.0 nat: a hit
/// means occupied with probability ≈ 0.73).
pub const LOG_ODDS_HIT: i8 = 20;
/// Log-odds removed from a cell a scan ray passes through, in units of 0.05 nat (0.5 nat).
pub const LOG_ODDS_MISS: i8 = 10;
/// Upper clamp of a cell's log-odds (2.0 nat, p ≈ 0.88): a confirmed obstacle that is no
/// longer seen is cleared by `LOG_ODDS_MAX / LOG_ODDS_MISS` = 4 scans that see through it.
pub const LOG_ODDS_MAX: i8 = 40;
/// Lower clamp of a cell's log-odds (−1.0 nat, p ≈ 0.27): a cell seen free for a long time
/// becomes occupied again after 2 scans that hit it.
pub const LOG_ODDS_MIN: i8 = -20;
/// Largest grid side [cells] (keeps every index and squared distance exact).
pub const MAX_SIDE: usize = 1 << 15;

/// Where a corner-to-corner tie is assumed when walking a segment through cells (in units
/// of the segment's parameter, 0..1).
const TIE: f64 = 1e-9;
/// The 8 neighbour offsets; the first four are the orthogonal ones.
pub(crate) const NEIGHBOURS: [(i64, i64); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (1, -1),
    (-1, 1),
    (-1, -1),
];

/// Integer coordinates of a grid cell: `x` along world +x, `y` along world +y.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Cell {
    /// Column (world +x).
    pub x: usize,
    /// Row (world +y).
    pub y: usize,
}

/// A grid or planner parameter is out of range.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigError {
    /// Name of the parameter.
    pub what: &'static str,
    /// Its value (sizes converted to `f64`).
    pub value: f64,
    /// What it must be.
    pub expected: &'static str,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let ConfigError {
            what,
            value,
            expected,
        } = self;
        write!(f, "{what} = {value} must be {expected}")
    }
}

impl std::error::Error for ConfigError {}

/// Grid dimensions and the cell ↔ index mapping (`index = y·width + x`).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Dims {
    width: usize,
    height: usize,
}

impl Dims {
    fn len(self) -> usize {
        self.width * self.height
    }

    /// Index of cell (x, y), or None outside the grid.
    fn index(self, x: i64, y: i64) -> Option<usize> {
        let inside = (0..self.width as i64).contains(&x) && (0..self.height as i64).contains(&y);
        inside.then(|| y as usize * self.width + x as usize)
    }

    fn cell(self, i: usize) -> Cell {
        Cell {
            x: i % self.width,
            y: i / self.width,
        }
    }

    /// Centre of cell `i` in grid coordinates [cells].
    fn centre(self, i: usize) -> Vector2<f64> {
        let c = self.cell(i);
        Vector2::new(c.x as f64 + 0.5, c.y as f64 + 0.5)
    }
}

/// Fixed-size occupancy grid in the world frame, holding a clamped log-odds value per cell.
///
/// A cell is occupied when its log-odds is positive. Cells never observed (log-odds 0) count
/// as free: the global planner is optimistic about unknown space and re-plans as scans come
/// in. The storage is allocated once by [`OccupancyGrid::new`] and never resized.
#[derive(Clone, Debug)]
pub struct OccupancyGrid {
    /// World position of the outer corner of cell (0, 0) [m].
    origin: Vector2<f64>,
    /// Cell side [m].
    resolution: f64,
    dims: Dims,
    /// Log-odds per cell, in units of 0.05 nat, within [LOG_ODDS_MIN, LOG_ODDS_MAX].
    log_odds: Vec<i8>,
    /// Number of the scan that last updated each cell (one update per cell per scan).
    updated_in: Vec<u32>,
    /// Number of the scan being integrated (never 0 once a scan has started).
    scan: u32,
}

impl OccupancyGrid {
    /// An all-unknown grid of `width` × `height` cells of side `resolution` [m], whose cell
    /// (0, 0) has its outer corner at `origin` (world frame) [m].
    ///
    /// Fails unless `resolution` is positive and finite, `origin` is finite and both sides
    /// are in `1..=MAX_SIDE`. Allocates 5 bytes per cell.
    pub fn new(
        origin: Vector2<f64>,
        resolution: f64,
        width: usize,
        height: usize,
    ) -> Result<Self, ConfigError> {
        let invalid = |what, value, expected| ConfigError {
            what,
            value,
            expected,
        };
        if !(resolution > 0.0 && resolution.is_finite()) {
            return Err(invalid("resolution", resolution, "positive and finite"));
        }
        for (what, value) in [("origin.x", origin.x), ("origin.y", origin.y)] {
            if !value.is_finite() {
                return Err(invalid(what, value, "finite"));
            }
        }
        for (what, side) in [("width", width), ("height", height)] {
            if !(1..=MAX_SIDE).contains(&side) {
                return Err(invalid(what, side as f64, "in 1..=32768 cells"));
            }
        }
        let dims = Dims { width, height };
        Ok(OccupancyGrid {
            origin,
            resolution,
            dims,
            log_odds: vec![0; dims.len()],
            updated_in: vec![0; dims.len()],
            scan: 0,
        })
    }

    /// Number of cells along world x.
    pub fn width(&self) -> usize {
        self.dims.width
    }

    /// Number of cells along world y.
    pub fn height(&self) -> usize {
        self.dims.height
    }

    /// Cell side [m].
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// World position of the outer corner of cell (0, 0) [m].
    pub fn origin(&self) -> Vector2<f64> {
        self.origin
    }

    /// The cell containing world point `p` [m]; None outside the grid or for a non-finite
    /// `p`.
    pub fn world_to_cell(&self, p: Vector2<f64>) -> Option<Cell> {
        let g = self.to_grid(p);
        let inside = (0.0..self.dims.width as f64).contains(&g.x)
            && (0.0..self.dims.height as f64).contains(&g.y);
        inside.then(|| Cell {
            x: g.x as usize,
            y: g.y as usize,
        })
    }

    /// World position of the centre of `cell` [m] (computed for any indices, in the grid or
    /// not).
    pub fn cell_to_world(&self, cell: Cell) -> Vector2<f64> {
        let centre = Vector2::new(cell.x as f64 + 0.5, cell.y as f64 + 0.5);
        self.origin + centre * self.resolution
    }

    /// Whether `cell` is occupied (log-odds > 0); false outside the grid, where nothing is
    /// known.
    pub fn is_occupied(&self, cell: Cell) -> bool {
        self.cell_index(cell).is_some_and(|i| self.occupied(i))
    }

    /// Marks the cell containing world point `p` [m] as occupied with the highest confidence
    /// (log-odds `LOG_ODDS_MAX`), for points of a static map. Scans that later see through
    /// the cell clear it like any other (in 4 scans). Returns false, changing nothing, when
    /// `p` is outside the grid or not finite.
    pub fn mark_occupied(&mut self, p: Vector2<f64>) -> bool {
        match self.world_to_cell(p).and_then(|c| self.cell_index(c)) {
            Some(i) => {
                self.log_odds[i] = LOG_ODDS_MAX;
                true
            }
            None => false,
        }
    }

    /// Integrates one range scan taken from `pose` (the sensor sits at the pose's reference
    /// point); `points` are the returns in the robot frame [m] (x forward, y left).
    ///
    /// Every cell is updated at most once per scan: each cell holding a return gains
    /// `LOG_ODDS_HIT`, then every other cell that a ray from the sensor to a return passes
    /// through loses `LOG_ODDS_MISS` (rays are walked cell by cell, Amanatides–Woo). So
    /// returns of this scan are never erased by its own rays, and an obstacle that is gone is
    /// cleared by the scans that see through it. A return farther than `max_range` [m] is
    /// taken as "nothing up to `max_range`": its ray is cleared to that range and nothing is
    /// marked. Returns and ray parts outside the grid are ignored (only the part of a ray
    /// inside the grid is cleared). Non-finite points are ignored; a non-finite pose, or a
    /// `max_range` that is not positive (NaN included), makes the whole scan a no-op.
    /// `max_range` may be infinite. Does not allocate.
    pub fn integrate_scan(&mut self, pose: Pose, points: &[Vector2<f64>], max_range: f64) {
        let finite = pose.x.is_finite() && pose.y.is_finite() && pose.theta.is_finite();
        if !(finite && max_range > 0.0) {
            return;
        }
        self.begin_scan();
        let sensor = Vector2::new(pose.x, pose.y);
        let (sin, cos) = pose.theta.sin_cos();
        let to_world =
            |p: Vector2<f64>| sensor + Vector2::new(cos * p.x - sin * p.y, sin * p.x + cos * p.y);
        for (end, hit) in points.iter().filter_map(|p| beam(*p, max_range)) {
            if hit {
                self.hit(to_world(end));
            }
        }
        let from = self.to_grid(sensor);
        for (end, _) in points.iter().filter_map(|p| beam(*p, max_range)) {
            self.clear_ray(from, self.to_grid(to_world(end)));
        }
    }

    /// World point [m] in grid coordinates [cells].
    fn to_grid(&self, p: Vector2<f64>) -> Vector2<f64> {
        (p - self.origin) / self.resolution
    }

    fn cell_index(&self, cell: Cell) -> Option<usize> {
        let (x, y) = (i64::try_from(cell.x).ok()?, i64::try_from(cell.y).ok()?);
        self.dims.index(x, y)
    }

    /// Whether the cell with linear index `i = y·width + x` is occupied.
    pub(crate) fn occupied(&self, i: usize) -> bool {
        self.log_odds[i] > 0
    }

    /// Starts a new scan number; on wrap-around the per-cell scan numbers are reset.
    fn begin_scan(&mut self) {
        self.scan = self.scan.wrapping_add(1);
        if self.scan == 0 {
            self.updated_in.fill(0);
            self.scan = 1;
        }
    }

    /// Applies `delta` to cell `i` unless this scan already updated it.
    fn update(&mut self, i: usize, delta: i8) {
        if self.updated_in[i] != self.scan {
            self.updated_in[i] = self.scan;
            let value = self.log_odds[i].saturating_add(delta);
            self.log_odds[i] = value.clamp(LOG_ODDS_MIN, LOG_ODDS_MAX);
        }
    }

    /// A return at world point `p` [m].
    fn hit(&mut self, p: Vector2<f64>) {
        if let Some(i) = self.world_to_cell(p).and_then(|c| self.cell_index(c)) {
            self.update(i, LOG_ODDS_HIT);
        }
    }

    /// Lowers every in-grid cell the segment a → b (grid coordinates) passes through.
    fn clear_ray(&mut self, a: Vector2<f64>, b: Vector2<f64>) {
        let size = Vector2::new(self.dims.width as f64, self.dims.height as f64);
        let Some((a, b)) = clip(a, b, size) else {
            return;
        };
        let dims = self.dims;
        traverse(a, b, |x, y| {
            if let Some(i) = dims.index(x, y) {
                self.update(i, -LOG_ODDS_MISS);
            }
            true
        });
    }
}

/// End of the ray of robot-frame return `p` and whether it is a hit (within `max_range`);
/// None for a non-finite point.
fn beam(p: Vector2<f64>, max_range: f64) -> Option<(Vector2<f64>, bool)> {
    if !(p.x.is_finite() && p.y.is_finite()) {
        return None;
    }
    let range = p.norm();
    if range <= max_range {
        Some((p, true))
    } else {
        Some((p * (max_range / range), false))
    }
}

/// The part of segment a → b inside the box [0, size.x] × [0, size.y] (Liang–Barsky), or
/// None if it misses the box or an end is not finite.
fn clip(
    a: Vector2<f64>,
    b: Vector2<f64>,
    size: Vector2<f64>,
) -> Option<(Vector2<f64>, Vector2<f64>)> {
    if !(a.iter().chain(b.iter()).all(|v| v.is_finite())) {
        return None;
    }
    let d = b - a;
    let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
    for (p, q) in [
        (-d.x, a.x),
        (d.x, size.x - a.x),
        (-d.y, a.y),
        (d.y, size.y - a.y),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else if p < 0.0 {
            t0 = t0.max(q / p);
        } else {
            t1 = t1.min(q / p);
        }
    }
    (t0 <= t1).then(|| (a + d * t0, a + d * t1))
}

/// One axis of a cell walk along a segment.
struct Axis {
    cell: i64,
    end: i64,
    step: i64,
    /// Segment parameter at which the next cell boundary on this axis is crossed.
    t_next: f64,
    /// Parameter increment between boundaries.
    t_delta: f64,
}

impl Axis {
    fn new(a: f64, b: f64) -> Self {
        let (cell, end, d) = (a.floor() as i64, b.floor() as i64, b - a);
        let (step, t_next, t_delta) = if d > 0.0 {
            (1, (cell as f64 + 1.0 - a) / d, 1.0 / d)
        } else if d < 0.0 {
            (-1, (a - cell as f64) / -d, -1.0 / d)
        } else {
            (0, f64::INFINITY, f64::INFINITY)
        };
        Axis {
            cell,
            end,
            step,
            t_next,
            t_delta,
        }
    }

    fn done(&self) -> bool {
        self.cell == self.end
    }

    fn advance(&mut self) {
        self.cell += self.step;
        self.t_next += self.t_delta;
    }
}

/// Calls `visit` on every cell (x, y) the closed segment a → b touches, in order from a's
/// cell to b's (Amanatides–Woo); where the segment passes through a cell corner, both cells
/// beside the corner are visited too. `a` and `b` are finite grid coordinates of moderate
/// size. Stops and returns false as soon as `visit` does.
fn traverse(a: Vector2<f64>, b: Vector2<f64>, mut visit: impl FnMut(i64, i64) -> bool) -> bool {
    let (mut x, mut y) = (Axis::new(a.x, b.x), Axis::new(a.y, b.y));
    if !visit(x.cell, y.cell) {
        return false;
    }
    while !(x.done() && y.done()) {
        if !x.done() && !y.done() && (x.t_next - y.t_next).abs() <= TIE {
            if !visit(x.cell + x.step, y.cell) || !visit(x.cell, y.cell + y.step) {
                return false;
            }
            x.advance();
            y.advance();
        } else if !x.done() && (y.done() || x.t_next < y.t_next) {
            x.advance();
        } else {
            y.advance();
        }
        if !visit(x.cell, y.cell) {
            return false;
        }
    }
    true
}

/// Settings of a [`GridPlanner`].
///
/// **Inflation.** A cell is blocked when it is occupied or when some point of it lies closer
/// than `inflation_radius` to some point of an occupied cell (the exact square-to-square
/// distance). Every point of a free cell is therefore at least `inflation_radius` from every
/// obstacle return integrated into the grid, and so is every point of a planned path (outside
/// an escape, see [`GridPlanner::plan`]). Which radius to use is the caller's choice: the
/// robot's circumscribed radius (plus a margin) makes the path collision-free for any heading
/// but closes passages narrower than its diagonal; the inscribed radius keeps the path as
/// open as possible and leaves the heading-dependent clearance to the MPC, which uses the
/// exact footprint.
///
/// **Soft cost.** Moving into a free cell whose distance `d` to the nearest occupied cell (the
/// same square-to-square distance) is below `inflation_radius + soft_band` costs the step length times
/// `1 + soft_weight · (1 − (d − inflation_radius) / soft_band)` instead of the step length:
/// up to `1 + soft_weight` at the edge of the inflation, falling linearly to 1 at the outer
/// edge of the band. So paths keep off walls when there is room, at the price of a longer
/// path. `soft_band = 0` or `soft_weight = 0` makes the cost purely the path length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlannerConfig {
    /// Obstacle inflation radius [m], finite and ≥ 0.
    pub inflation_radius: f64,
    /// Width of the soft-cost band beyond the inflation [m], finite and ≥ 0.
    pub soft_band: f64,
    /// Extra relative cost at the inner edge of the band (dimensionless), finite and ≥ 0.
    pub soft_weight: f64,
}

impl PlannerConfig {
    /// Inflation by `inflation_radius` [m] with a 0.25 m soft band of weight 1 (cells right
    /// outside the inflation cost twice their length).
    pub fn new(inflation_radius: f64) -> Self {
        PlannerConfig {
            inflation_radius,
            soft_band: 0.25,
            soft_weight: 1.0,
        }
    }

    fn validate(&self) -> Result<(), ConfigError> {
        for (what, value) in [
            ("inflation_radius", self.inflation_radius),
            ("soft_band", self.soft_band),
            ("soft_weight", self.soft_weight),
        ] {
            if !(value >= 0.0 && value.is_finite()) {
                return Err(ConfigError {
                    what,
                    value,
                    expected: "finite and non-negative",
                });
            }
        }
        Ok(())
    }
}

/// Why [`GridPlanner::plan`] found no path.
#[derive(Clone, Debug, PartialEq)]
pub enum PlanError {
    /// The grid's size or resolution differs from the one the planner was built for.
    GridMismatch,
    /// The start is outside the grid (or not finite).
    StartOutside,
    /// The goal is outside the grid (or not finite).
    GoalOutside,
    /// The goal cell is occupied or inflated.
    GoalBlocked,
    /// The start is inside inflated cells and no escape from it reaches a free cell.
    StartBlocked,
    /// The goal cannot be reached from the start.
    NoPath,
    /// The simplified path has more points than `out` can hold.
    PathTooLong {
        /// Points of the path.
        needed: usize,
        /// Capacity of `out`.
        capacity: usize,
    },
}

impl fmt::Display for PlanError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PlanError::GridMismatch => {
                write!(f, "grid size or resolution differs from the planner's")
            }
            PlanError::StartOutside => write!(f, "start is outside the grid"),
            PlanError::GoalOutside => write!(f, "goal is outside the grid"),
            PlanError::GoalBlocked => write!(f, "goal occupied or too near an obstacle"),
            PlanError::StartBlocked => {
                write!(f, "start is too close to obstacles and cannot escape")
            }
            PlanError::NoPath => write!(f, "no path from start to goal"),
            PlanError::PathTooLong { needed, capacity } => write!(
                f,
                "path has {needed} points but the output holds {capacity}"
            ),
        }
    }
}

impl std::error::Error for PlanError {}

/// Figures of a successful plan, about the raw A* cell path (before simplification).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanSummary {
    /// Cells of the raw path, start and goal cells included.
    pub cells: usize,
    /// Cost of the raw path from the start cell's centre to the goal cell's [m]: the sum of
    /// step lengths (one cell or √2 cells) times the soft-cost factor of the cell entered
    /// (see [`PlannerConfig`]); the quantity A* minimises.
    pub cost: f64,
    /// Geometric length of the raw path, centre to centre [m].
    pub length: f64,
    /// Cells A* expanded.
    pub expanded: usize,
    /// The start was blocked and the path begins with an escape.
    pub escaped: bool,
}

/// Inflated costmap: clearance and step-cost factor of every cell.
#[derive(Clone, Debug)]
struct Costmap {
    /// Distance from the cell to the nearest occupied cell (square to square) [cells]; −1
    /// for occupied cells, 0 for cells touching one.
    clearance: Vec<f64>,
    /// Factor on the step length when entering the cell; infinite when blocked.
    factor: Vec<f64>,
    /// Blocked below this clearance [cells].
    radius: f64,
    /// Soft band width [cells].
    band: f64,
    soft_weight: f64,
    edt: Edt,
}

impl Costmap {
    fn new(dims: Dims, resolution: f64, config: &PlannerConfig) -> Self {
        Costmap {
            clearance: vec![0.0; dims.len()],
            factor: vec![0.0; dims.len()],
            radius: config.inflation_radius / resolution,
            band: config.soft_band / resolution,
            soft_weight: config.soft_weight,
            edt: Edt::new(dims.width),
        }
    }

    /// Recomputes clearance and factors from the grid: for each column, the distance to
    /// its nearest occupied cell (two linear sweeps), then along each row the exact 2-D
    /// square-to-square distance (one lower-envelope pass).
    fn update(&mut self, grid: &OccupancyGrid) {
        column_distances(grid.dims.width, |i| grid.occupied(i), &mut self.clearance);
        let w = grid.dims.width;
        for y in 0..grid.dims.height {
            let row = y * w..(y + 1) * w;
            self.row_distances(row.clone());
            for i in row {
                if grid.occupied(i) {
                    self.clearance[i] = -1.0;
                }
                self.factor[i] = self.factor_at(self.clearance[i]);
            }
        }
    }

    /// Turns the column distances of one row into square-to-square clearances [cells]. With
    /// g(x) the column distance, the squared clearance is
    /// min over x' of max(|x − x'| − 1, 0)² + max(g(x') − 1, 0)², which equals
    /// min over x'' of (x − x'')² + min over |x' − x''| ≤ 1 of max(g(x') − 1, 0)²:
    /// a plain 1-D squared distance transform of that 3-wide minimum.
    fn row_distances(&mut self, row: std::ops::Range<usize>) {
        let g = &self.clearance[row.clone()];
        for (x, f) in self.edt.f[..g.len()].iter_mut().enumerate() {
            let near = g[x.saturating_sub(1)..(x + 2).min(g.len())]
                .iter()
                .fold(f64::INFINITY, |a, &b| a.min(b));
            *f = if near.is_finite() {
                (near - 1.0).max(0.0).powi(2)
            } else {
                FAR
            };
        }
        self.edt.transform(g.len());
        for (c, d) in self.clearance[row].iter_mut().zip(&self.edt.d) {
            *c = d.sqrt();
        }
    }

    fn factor_at(&self, clearance: f64) -> f64 {
        if clearance < self.radius {
            f64::INFINITY
        } else if clearance < self.radius + self.band {
            1.0 + self.soft_weight * (1.0 - (clearance - self.radius) / self.band)
        } else {
            1.0
        }
    }

    fn free(&self, i: usize) -> bool {
        self.factor[i].is_finite()
    }

    /// Step-cost factor of the move u → v (neighbours; `sides` are the two cells beside a
    /// diagonal move), or None if the move is not allowed. From a free cell, v and both sides
    /// must be free (no corner cutting). From a blocked cell (an escape), v must be farther
    /// from obstacles than u and neither v nor a side may be occupied; entering a blocked
    /// cell then costs the highest soft factor.
    fn step(&self, u: usize, v: usize, sides: Option<(usize, usize)>) -> Option<f64> {
        if self.free(u) {
            let sides_free = sides.is_none_or(|(a, b)| self.free(a) && self.free(b));
            (self.free(v) && sides_free).then(|| self.factor[v])
        } else {
            let occupied = |i: usize| self.clearance[i] < 0.0;
            let sides_open = sides.is_none_or(|(a, b)| !occupied(a) && !occupied(b));
            let outward = self.clearance[v] > self.clearance[u];
            let factor = self.factor[v].min(1.0 + self.soft_weight);
            (outward && sides_open).then_some(factor)
        }
    }

    /// Whether the segment a → b (grid coordinates) touches only free cells whose factor is
    /// at most `worst`.
    fn line_clear(&self, dims: Dims, a: Vector2<f64>, b: Vector2<f64>, worst: f64) -> bool {
        traverse(a, b, |x, y| {
            dims.index(x, y)
                .is_some_and(|i| self.free(i) && self.factor[i] <= worst)
        })
    }
}

/// A* state: costs, parents, closed flags and the open list (an [`IndexedHeap`] of cells).
#[derive(Clone, Debug)]
struct Search {
    /// Cost from the start [cells].
    g: Vec<f64>,
    parent: Vec<u32>,
    closed: Vec<bool>,
    open: IndexedHeap,
}

impl Search {
    fn new(n: usize) -> Self {
        Search {
            g: vec![f64::INFINITY; n],
            parent: vec![0; n],
            closed: vec![false; n],
            open: IndexedHeap::new(n),
        }
    }

    /// A* from `start` to `goal`, 8-connected with the octile heuristic (admissible and
    /// consistent since every step costs at least its length). Ok(cells expanded) when the
    /// goal is reached, else Err(whether any free cell was reached).
    fn run(&mut self, map: &Costmap, dims: Dims, start: usize, goal: usize) -> Result<usize, bool> {
        self.reset();
        let target = dims.centre(goal);
        let h = |i: usize| {
            let d = dims.centre(i) - target;
            let (a, b) = (d.x.abs(), d.y.abs());
            a + b + (SQRT_2 - 2.0) * a.min(b)
        };
        self.g[start] = 0.0;
        self.open.push(start, h(start), 0.0);
        let (mut expanded, mut reached_free) = (0, false);
        while let Some(u) = self.open.pop() {
            if u == goal {
                return Ok(expanded);
            }
            self.closed[u] = true;
            expanded += 1;
            reached_free |= map.free(u);
            let c = dims.cell(u);
            for (dx, dy) in NEIGHBOURS {
                let (x, y) = (c.x as i64 + dx, c.y as i64 + dy);
                let Some(v) = dims.index(x, y) else { continue };
                if self.closed[v] {
                    continue;
                }
                let diagonal = dx != 0 && dy != 0;
                // Both beside cells are in the grid when v is.
                let sides = diagonal.then(|| {
                    let row = dims.width as isize;
                    let beside = |d: isize| u.wrapping_add_signed(d);
                    (beside(dx as isize), beside(dy as isize * row))
                });
                let Some(factor) = map.step(u, v, sides) else {
                    continue;
                };
                let length = if diagonal { SQRT_2 } else { 1.0 };
                let g = self.g[u] + length * factor;
                if g < self.g[v] {
                    self.g[v] = g;
                    self.parent[v] = u as u32;
                    self.open.push(v, g + h(v), g);
                }
            }
        }
        Err(reached_free)
    }

    fn reset(&mut self) {
        self.g.fill(f64::INFINITY);
        self.closed.fill(false);
        self.open.clear();
    }
}

/// A* global planner over an [`OccupancyGrid`], with obstacle inflation and a soft cost near
/// obstacles (see [`PlannerConfig`]).
///
/// Every buffer (costmap, g-costs, parents, closed flags, open list, raw path) is sized from
/// the grid at construction, 65 bytes per cell (10.4 MB for 400 × 400 cells), and reused:
/// [`GridPlanner::plan`] does not allocate.
#[derive(Clone, Debug)]
pub struct GridPlanner {
    dims: Dims,
    resolution: f64,
    costmap: Costmap,
    search: Search,
    /// Raw path, as cell indices from start to goal.
    cells: Vec<u32>,
    /// Positions in `cells` of the points kept by simplification.
    keep: Vec<u32>,
}

impl GridPlanner {
    /// A planner for grids of the size and resolution of `grid`.
    pub fn new(grid: &OccupancyGrid, config: PlannerConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let n = grid.dims.len();
        Ok(GridPlanner {
            dims: grid.dims,
            resolution: grid.resolution,
            costmap: Costmap::new(grid.dims, grid.resolution, &config),
            search: Search::new(n),
            cells: Vec::with_capacity(n),
            keep: Vec::with_capacity(n),
        })
    }

    /// Plans from world point `start` to world point `goal` [m] on the current `grid`,
    /// writing the path into `out`: `start`, then waypoints at cell centres, then exactly
    /// `goal`, ready for [`PathTracker::new`](crate::reference::PathTracker::new).
    ///
    /// The grid is inflated afresh (so every call sees the latest scans), then A* finds the
    /// cheapest 8-connected cell path (see [`PlannerConfig`] for the cost). The path is then
    /// simplified: it is shortcut greedily (from each kept point, scanning the raw path
    /// forward, to the last point still in line of sight; a shortcut may only touch free
    /// cells no costlier than the costliest cell of the stretch it replaces, so it never
    /// crosses an inflated cell and keeps the soft band's clearance), then collinear points
    /// are removed.
    ///
    /// If the start is blocked (the robot is inside the inflation, or even in an occupied
    /// cell), the search still starts there but may leave a blocked cell only for a
    /// neighbour strictly farther from obstacles that is not occupied (entering a blocked
    /// cell costs the highest soft-cost factor). So the path first climbs out of the
    /// inflation, always away from the obstacles, then continues normally; A* returns the
    /// cheapest such path. That escape part is not shortcut and does cross inflated cells;
    /// [`PlanSummary::escaped`] reports it. [`PlanError::StartBlocked`] means no escape
    /// reaches a free cell.
    ///
    /// `out` is cleared and never grown: reserve its capacity beforehand (the path has at
    /// most one point per raw cell, far fewer in practice; a few hundred are plenty). When
    /// the path would not fit, [`PlanError::PathTooLong`] is returned. On any error `out` is
    /// left empty. If start and goal share a cell, the path is `[start, goal]`. Non-finite
    /// coordinates are reported as outside the grid.
    pub fn plan(
        &mut self,
        grid: &OccupancyGrid,
        start: Vector2<f64>,
        goal: Vector2<f64>,
        out: &mut Vec<Vector2<f64>>,
    ) -> Result<PlanSummary, PlanError> {
        out.clear();
        if grid.dims != self.dims || grid.resolution != self.resolution {
            return Err(PlanError::GridMismatch);
        }
        let s = grid.world_to_cell(start).ok_or(PlanError::StartOutside)?;
        let t = grid.world_to_cell(goal).ok_or(PlanError::GoalOutside)?;
        let (s, t) = (s.y * self.dims.width + s.x, t.y * self.dims.width + t.x);
        self.costmap.update(grid);
        if !self.costmap.free(t) {
            return Err(PlanError::GoalBlocked);
        }
        let escaped = !self.costmap.free(s);
        let expanded = self
            .search
            .run(&self.costmap, self.dims, s, t)
            .map_err(|reached_free| {
                if reached_free {
                    PlanError::NoPath
                } else {
                    PlanError::StartBlocked
                }
            })?;
        let summary = self.trace(s, t, expanded, escaped);
        self.simplify(grid.to_grid(start), grid.to_grid(goal));
        self.write(grid, start, goal, out)?;
        Ok(summary)
    }

    /// Changes the inflation radius [m] from the next plan on (no allocation): the global
    /// layer's ASE lowers it when no path is found.
    pub fn set_inflation_radius(&mut self, radius: f64) -> Result<(), ConfigError> {
        PlannerConfig::new(radius).validate()?;
        self.costmap.radius = radius / self.resolution;
        Ok(())
    }

    /// Whether `cell` is blocked (occupied or inflated) in the costmap last computed by
    /// [`GridPlanner::plan`] (every plan whose start and goal are in the grid recomputes
    /// it); false before the first plan and outside the grid.
    pub fn is_blocked(&self, cell: Cell) -> bool {
        let (Ok(x), Ok(y)) = (i64::try_from(cell.x), i64::try_from(cell.y)) else {
            return false;
        };
        self.dims
            .index(x, y)
            .is_some_and(|i| self.costmap.factor[i].is_infinite())
    }

    /// Fills `cells` with the raw path by following parents back from the goal.
    fn trace(&mut self, start: usize, goal: usize, expanded: usize, escaped: bool) -> PlanSummary {
        self.cells.clear();
        let mut at = goal;
        self.cells.push(at as u32);
        while at != start {
            at = self.search.parent[at] as usize;
            self.cells.push(at as u32);
        }
        self.cells.reverse();
        let steps = self.cells.windows(2).map(|w| {
            let (a, b) = (self.dims.cell(w[0] as usize), self.dims.cell(w[1] as usize));
            if a.x != b.x && a.y != b.y {
                SQRT_2
            } else {
                1.0
            }
        });
        PlanSummary {
            cells: self.cells.len(),
            cost: self.search.g[goal] * self.resolution,
            length: steps.sum::<f64>() * self.resolution,
            expanded,
            escaped,
        }
    }

    /// Point k of the raw path in grid coordinates: the exact start and goal at the ends,
    /// cell centres between.
    fn point(&self, k: usize, start: Vector2<f64>, goal: Vector2<f64>) -> Vector2<f64> {
        match k {
            0 => start,
            k if k + 1 == self.cells.len() => goal,
            k => self.dims.centre(self.cells[k] as usize),
        }
    }

    /// Fills `keep` with the raw path points that survive shortcutting and collinear
    /// removal (`start` and `goal` in grid coordinates).
    fn simplify(&mut self, start: Vector2<f64>, goal: Vector2<f64>) {
        self.keep.clear();
        self.keep.push(0);
        let last = self.cells.len() - 1;
        let mut anchor = 0;
        while anchor < last {
            anchor = self.farthest_visible(anchor, start, goal);
            self.keep.push(anchor as u32);
        }
        self.drop_collinear(start, goal);
    }

    /// The raw point after `anchor` to shortcut to: scanning forward, the last one in line
    /// of sight before the first that is not (at least `anchor + 1`, the next raw point,
    /// which needs no check: the move between them was allowed).
    fn farthest_visible(&self, anchor: usize, start: Vector2<f64>, goal: Vector2<f64>) -> usize {
        let factor = |k: usize| self.costmap.factor[self.cells[k] as usize];
        let from = self.point(anchor, start, goal);
        let mut worst = factor(anchor).max(factor(anchor + 1));
        let mut best = anchor + 1;
        for k in anchor + 2..self.cells.len() {
            worst = worst.max(factor(k));
            let to = self.point(k, start, goal);
            if !self.costmap.line_clear(self.dims, from, to, worst) {
                break;
            }
            best = k;
        }
        best
    }

    /// Removes kept points lying on the straight segment between their neighbours.
    fn drop_collinear(&mut self, start: Vector2<f64>, goal: Vector2<f64>) {
        let mut kept = 1;
        for r in 1..self.keep.len().saturating_sub(1) {
            let p = self.point(self.keep[kept - 1] as usize, start, goal);
            let q = self.point(self.keep[r] as usize, start, goal);
            let s = self.point(self.keep[r + 1] as usize, start, goal);
            let (u, v) = (q - p, s - q);
            let cross = u.x * v.y - u.y * v.x;
            let collinear = cross.abs() <= 1e-9 * u.norm() * v.norm() && u.dot(&v) > 0.0;
            if !collinear {
                self.keep[kept] = self.keep[r];
                kept += 1;
            }
        }
        let end = self.keep[self.keep.len() - 1];
        self.keep.truncate(kept);
        self.keep.push(end);
    }

    /// Writes the kept points as world positions into `out`, within its capacity.
    fn write(
        &self,
        grid: &OccupancyGrid,
        start: Vector2<f64>,
        goal: Vector2<f64>,
        out: &mut Vec<Vector2<f64>>,
    ) -> Result<(), PlanError> {
        let needed = self.keep.len();
        if needed > out.capacity() {
            return Err(PlanError::PathTooLong {
                needed,
                capacity: out.capacity(),
            });
        }
        out.push(start);
        for &k in &self.keep[1..self.keep.len() - 1] {
            out.push(grid.cell_to_world(self.dims.cell(self.cells[k as usize] as usize)));
        }
        out.push(goal);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_rng::Rng;

    fn cells_of(a: (f64, f64), b: (f64, f64)) -> Vec<(i64, i64)> {
        let mut seen = Vec::new();
        traverse(Vector2::new(a.0, a.1), Vector2::new(b.0, b.1), |x, y| {
            seen.push((x, y));
            true
        });
        seen
    }

    #[test]
    fn traverse_visits_the_cells_a_segment_crosses_in_order() {
        assert_eq!(
            cells_of((0.5, 0.5), (3.5, 0.5)),
            [(0, 0), (1, 0), (2, 0), (3, 0)]
        );
        assert_eq!(
            cells_of((0.2, 0.5), (2.2, 1.5)),
            [(0, 0), (1, 0), (1, 1), (2, 1)]
        );
        // An exact diagonal passes through corners: both side cells are visited.
        assert_eq!(
            cells_of((0.5, 0.5), (2.5, 2.5)),
            [(0, 0), (1, 0), (0, 1), (1, 1), (2, 1), (1, 2), (2, 2)]
        );
        assert_eq!(cells_of((1.5, 1.5), (1.7, 1.2)), [(1, 1)]);
        assert_eq!(cells_of((2.5, 0.5), (0.5, 0.5)), [(2, 0), (1, 0), (0, 0)]);
    }

    #[test]
    fn traverse_touches_every_cell_a_dense_sampling_finds() {
        let mut rng = Rng(7);
        for _ in 0..500 {
            let mut p = || Vector2::new(rng.uniform(0.0, 20.0), rng.uniform(0.0, 20.0));
            let (a, b) = (p(), p());
            let mut seen = Vec::new();
            traverse(a, b, |x, y| {
                seen.push((x, y));
                true
            });
            for i in 0..=2000 {
                let q = a + (b - a) * (i as f64 / 2000.0);
                let cell = (q.x.floor() as i64, q.y.floor() as i64);
                assert!(seen.contains(&cell), "{a:?} → {b:?} misses {cell:?}");
            }
            assert!(seen.len() <= 3 + 2 * 40, "{a:?} → {b:?}: {seen:?}");
        }
    }

    #[test]
    fn clip_keeps_the_part_inside_the_box() {
        let size = Vector2::new(10.0, 5.0);
        let (a, b) = clip(Vector2::new(-5.0, 2.0), Vector2::new(15.0, 2.0), size).unwrap();
        assert_eq!((a, b), (Vector2::new(0.0, 2.0), Vector2::new(10.0, 2.0)));
        assert!(clip(Vector2::new(-5.0, 6.0), Vector2::new(15.0, 7.0), size).is_none());
        let inf = Vector2::new(f64::INFINITY, 0.0);
        assert!(clip(Vector2::new(1.0, 1.0), inf, size).is_none());
    }
}
