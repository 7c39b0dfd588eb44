//! Footprint-aware global planning: Hybrid-A* for car-like robots, grid A* for diff-drive.
//!
//! [`FootprintPlanner`] turns "go to this pose" into a path of poses with a heading and a
//! direction of travel per point, written into a caller-provided buffer, in the manner of
//! Nav2's Smac Hybrid-A* planner:
//!
//! - **Car-like** ([`Kinematics::Bicycle`]): a search over (x, y, θ) with `heading_bins`
//!   heading bins and one node per (cell, bin). From each node six motion primitives are
//!   tried: left arc, straight and right arc, each forward and in reverse, the arcs at the
//!   minimum turning radius and turning by a whole number of bins, at least √2 cells long.
//!   Every sample along a primitive (at most a cell apart) is checked with the exact
//!   oriented footprint ([`footprint_check`]). The cost and heuristic are described on
//!   [`HybridConfig`]; every so often (see [`HybridConfig::analytic_ratio`]) the node being
//!   expanded is joined to the goal by the shortest [Reeds–Shepp](reeds_shepp) path, which is
//!   accepted when all its samples are collision-free.
//! - **Diff-drive** ([`Kinematics::DiffDrive`]): the robot turns in place, so the
//!   [`GridPlanner`] is used on the grid inflated by half the width plus
//!   [`HybridConfig::diff_margin`], its soft band `1 / cost_decay` wide (at most 1 m) and
//!   weighted `cost_penalty` (a linear fall-off standing in for the exponential one); its
//!   polyline is sampled at the grid resolution with the heading along each segment, all
//!   forward. The footprint's corners may still touch
//!   obstacles at corners of the path (the MPC keeps the exact footprint clear); the summary's
//!   [`PathSummary::min_clearance`] reports it (0 then).
//!
//! [`segments`] splits a path at its cusps into stretches of one direction.
//!
//! Everything is sized at construction from the grid and the configuration;
//! [`FootprintPlanner::plan`] does not allocate (see [`FootprintPlanner::new`] for the
//! memory).

pub mod footprint_check;
mod obstacle_heuristic;
pub mod reeds_shepp;
mod search;

use crate::distance_field::DistanceField;
use crate::footprint::Footprint;
use crate::global_path::{ConfigError, GridPlanner, OccupancyGrid, PlanError, PlannerConfig};
use crate::kinematics::{Kinematics, Pose};
use crate::vehicle::VehicleProfile;
use footprint_check::{CLEARANCE_HORIZON, FootprintChecker};
use nalgebra::Vector2;
use search::{HybridSearch, Query};
use std::fmt;

/// Direction of travel along a path.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Driving forward (along the heading).
    Forward,
    /// Driving in reverse.
    Reverse,
}

/// One point of a planned path: the pose of the reference point (rear axle for a car) and
/// the direction the robot drives in to reach it (the start point: the first motion's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathPoint {
    /// Pose [m, rad]; the heading is continuous along the path (not wrapped).
    pub pose: Pose,
    /// Direction of travel on the stretch ending at this point.
    pub direction: Direction,
}

/// Where to go: a world position [m] and optionally a heading [rad].
///
/// Without a heading, any final heading is accepted: the search ends at the first pose
/// within the goal tolerance, and its Reeds–Shepp shortcuts try two goal headings (the
/// bearing from the node to the goal, and the node's own heading), keeping the shorter
/// collision-free one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Goal {
    /// Target position of the reference point [m].
    pub position: Vector2<f64>,
    /// Target heading [rad], or None for any.
    pub heading: Option<f64>,
}

/// Settings of a [`FootprintPlanner`].
///
/// **Cost** of a primitive of length `l` [m] ending at a pose whose centre has clearance
/// estimate `c` [m] (the distance field at the footprint's centre, minus half a cell and the
/// inscribed radius): `l · (1 + cost_penalty · exp(−cost_decay · max(c, 0)))`, times
/// `non_straight_penalty` for arcs and `reverse_penalty` in reverse, plus `cusp_penalty` when
/// it changes direction. So paths keep clear of obstacles where there is room (the factor
/// decays with clearance like Nav2's inflation layer) but still pass where there is little.
///
/// **Heuristic**: the larger of the obstacle-free Reeds–Shepp length to the goal (within 4
/// turning radii of a goal with heading; elsewhere, and for a goal without heading, the
/// straight-line distance) and a grid cost: an 8-connected Dijkstra from the goal, for the
/// reference point, with obstacles inflated by the largest disc about that point inside
/// the footprint, each step weighted by the obstacle-cost factor above read at the cell
/// (as if the footprint's centre were there), like Nav2's cost-aware obstacle heuristic.
/// The grid cost is an estimate, not a bound (cells are measured centre to centre, and the
/// factor is read at the reference point), so the search is not strictly optimal; Hybrid-A*
/// is not anyway, and the estimate keeps expansions low. A start the grid cost cannot reach
/// has no way through (the inflation never closes a passage a collision-free pose uses).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HybridConfig {
    /// Heading bins of the search lattice (e.g. 72: 5° each), in 4..=1024.
    pub heading_bins: usize,
    /// Minimum turning radius of the reference point [m], > 0 (car-like only).
    pub turning_radius: f64,
    /// Cost multiplier of driving in reverse, ≥ 1.
    pub reverse_penalty: f64,
    /// Cost added at each change of direction [m], ≥ 0.
    pub cusp_penalty: f64,
    /// Cost multiplier of arcs, ≥ 1 (prefers straight driving).
    pub non_straight_penalty: f64,
    /// Weight of the obstacle cost (dimensionless), ≥ 0.
    pub cost_penalty: f64,
    /// Decay rate of the obstacle cost with clearance [1/m], ≥ 0.
    pub cost_decay: f64,
    /// A Reeds–Shepp shot at the goal is tried every `max(1, h / (analytic_ratio · cell))`
    /// expansions, with h the heuristic of the node just expanded: every expansion near the
    /// goal, rarely far from it. > 0.
    pub analytic_ratio: f64,
    /// Longest Reeds–Shepp shot accepted [m], > 0: a shot ignores the obstacle cost (it only
    /// has to be collision-free), so a long one could graze a door frame the search would
    /// have passed through the middle of; like Nav2's `analytic_expansion_max_length`.
    pub analytic_max_length: f64,
    /// Most search nodes (distinct (cell, heading bin) states reached) per plan, ≥ 1.
    pub max_nodes: usize,
    /// A node this close to the goal position ends the search [m], ≥ 0.
    pub goal_tolerance: f64,
    /// ... and this close to the goal heading, when given [rad], ≥ 0.
    pub heading_tolerance: f64,
    /// Diff-drive only: inflation beyond half the robot's width [m], ≥ 0.
    pub diff_margin: f64,
}

impl HybridConfig {
    /// Defaults for `profile`: 72 bins, its turning radius (wheelbase / tan(max_steer) for a
    /// car; 1 m, unused, for diff-drive), reverse ×2, 1 m per cusp, arcs ×1.1, obstacle cost
    /// 2 decaying at 5 /m, analytic ratio 3.5, 200 000 nodes, goal within 0.1 m and 5°,
    /// 0.05 m diff-drive margin.
    pub fn for_profile(profile: &VehicleProfile) -> Self {
        let turning_radius = match profile.kinematics {
            Kinematics::Bicycle { wheelbase } => wheelbase / profile.max_steer.tan(),
            Kinematics::DiffDrive => 1.0,
        };
        HybridConfig {
            heading_bins: 72,
            turning_radius,
            reverse_penalty: 2.0,
            cusp_penalty: 1.0,
            non_straight_penalty: 1.1,
            cost_penalty: 2.0,
            cost_decay: 5.0,
            analytic_ratio: 3.5,
            analytic_max_length: 3.0,
            max_nodes: 200_000,
            goal_tolerance: 0.1,
            heading_tolerance: 5f64.to_radians(),
            diff_margin: 0.05,
        }
    }

    fn validate(&self) -> Result<(), ConfigError> {
        let bad = |what, value: f64, expected| {
            Err(ConfigError {
                what,
                value,
                expected,
            })
        };
        if !(4..=1024).contains(&self.heading_bins) {
            return bad("heading_bins", self.heading_bins as f64, "in 4..=1024");
        }
        if self.max_nodes == 0 || self.max_nodes >= u32::MAX as usize {
            return bad("max_nodes", self.max_nodes as f64, "in 1..2^32-1");
        }
        let positive = [
            ("turning_radius", self.turning_radius),
            ("analytic_ratio", self.analytic_ratio),
            ("analytic_max_length", self.analytic_max_length),
        ];
        for (what, value) in positive {
            if !(value > 0.0 && value.is_finite()) {
                return bad(what, value, "positive and finite");
            }
        }
        for (what, value) in [
            ("reverse_penalty", self.reverse_penalty),
            ("non_straight_penalty", self.non_straight_penalty),
        ] {
            if !(value >= 1.0 && value.is_finite()) {
                return bad(what, value, "finite and at least 1");
            }
        }
        for (what, value) in [
            ("cusp_penalty", self.cusp_penalty),
            ("cost_penalty", self.cost_penalty),
            ("cost_decay", self.cost_decay),
            ("goal_tolerance", self.goal_tolerance),
            ("heading_tolerance", self.heading_tolerance),
            ("diff_margin", self.diff_margin),
        ] {
            if !(value >= 0.0 && value.is_finite()) {
                return bad(what, value, "finite and non-negative");
            }
        }
        Ok(())
    }
}

/// Figures of a successful plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathSummary {
    /// Length driven along the path, forward and reverse [m].
    pub length: f64,
    /// Nodes expanded (car-like: search states; diff-drive: grid cells).
    pub expanded: usize,
    /// Nodes created (car-like; the grid search's expanded cells for diff-drive).
    pub nodes: usize,
    /// Changes of direction along the path.
    pub cusps: usize,
    /// Least exact distance from the footprint, at any path point, to an occupied cell [m],
    /// capped at [`footprint_check::CLEARANCE_HORIZON`]; 0 where it touches one.
    pub min_clearance: f64,
    /// Points written.
    pub points: usize,
    /// The path ends with a Reeds–Shepp shot that reaches the goal exactly (else it ends at
    /// a node within the goal tolerance, or is a diff-drive path).
    pub analytic: bool,
}

/// Why [`FootprintPlanner::plan`] found no path.
#[derive(Clone, Debug, PartialEq)]
pub enum HybridError {
    /// The grid's size, resolution or origin differs from the one the planner was built for.
    GridMismatch,
    /// The start position is outside the grid (or not finite).
    StartOutside,
    /// The goal position is outside the grid (or not finite).
    GoalOutside,
    /// The footprint at the start pose touches an obstacle or leaves the grid (diff-drive:
    /// the start is inflated and no escape reaches free space).
    StartInCollision,
    /// The footprint at the goal touches an obstacle or leaves the grid: at the goal
    /// heading, or at every heading bin when the goal has none (`any_heading`).
    GoalInCollision {
        /// The goal had no heading, and every heading bin collides.
        any_heading: bool,
    },
    /// Every reachable state was searched and none reaches the goal.
    NoWayThrough {
        /// Nodes expanded before the open list ran out (0 when the grid heuristic proves it
        /// at once, and for diff-drive, whose grid search does not report it).
        expanded: usize,
    },
    /// The node budget ran out before the goal was reached.
    BudgetExhausted {
        /// Nodes created (the budget).
        nodes: usize,
        /// Nodes expanded.
        expanded: usize,
    },
    /// The path has more points than the output buffer can hold.
    PathTooLong {
        /// Points of the path.
        needed: usize,
        /// Capacity of the buffer.
        capacity: usize,
    },
}

impl fmt::Display for HybridError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            HybridError::GridMismatch => {
                write!(
                    f,
                    "grid size, resolution or origin differs from the planner's"
                )
            }
            HybridError::StartOutside => write!(f, "start is outside the grid"),
            HybridError::GoalOutside => write!(f, "goal is outside the grid"),
            HybridError::StartInCollision => {
                write!(f, "the robot's footprint at the start touches an obstacle")
            }
            HybridError::GoalInCollision { any_heading: false } => write!(
                f,
                "the robot's footprint at the goal pose touches an obstacle or leaves the map"
            ),
            HybridError::GoalInCollision { any_heading: true } => write!(
                f,
                "the robot's footprint at the goal touches an obstacle at every heading"
            ),
            HybridError::NoWayThrough { expanded } => write!(
                f,
                "no way through for the robot's footprint ({expanded} nodes searched)"
            ),
            HybridError::BudgetExhausted { nodes, expanded } => write!(
                f,
                "node budget of {nodes} exhausted after {expanded} expansions"
            ),
            HybridError::PathTooLong { needed, capacity } => write!(
                f,
                "path has {needed} points but the output holds {capacity}"
            ),
        }
    }
}

impl std::error::Error for HybridError {}

/// The search used for the robot's kinematics.
#[derive(Clone, Debug)]
enum Engine {
    Hybrid(Box<HybridSearch>),
    Grid {
        planner: Box<GridPlanner>,
        /// The grid path's polyline (capacity: one point per cell).
        polyline: Vec<Vector2<f64>>,
    },
}

/// The stretches of constant direction of `path`, in order: consecutive stretches share
/// the cusp point (the last point of one is the first of the next), so each can be handed
/// to a path tracker on its own. A path without cusps is one stretch; an empty path has
/// none.
pub fn segments(path: &[PathPoint]) -> impl Iterator<Item = &[PathPoint]> {
    let mut from = 0;
    core::iter::from_fn(move || {
        if from >= path.len() {
            return None;
        }
        let Some(next) = path.get(from + 1) else {
            from = path.len();
            return Some(path);
        };
        let mut end = from + 1;
        while end + 1 < path.len() && path[end + 1].direction == next.direction {
            end += 1;
        }
        let stretch = &path[from..=end];
        from = if end + 1 < path.len() {
            end
        } else {
            path.len()
        };
        Some(stretch)
    })
}

/// Footprint-aware global planner (see the module documentation).
#[derive(Clone, Debug)]
pub struct FootprintPlanner {
    field: DistanceField,
    checker: FootprintChecker,
    config: HybridConfig,
    engine: Engine,
}

impl FootprintPlanner {
    /// A planner for grids of the size, resolution and origin of `grid`, for the robot
    /// `profile`.
    ///
    /// Memory: car-like, 4 bytes per cell and heading bin (the state index: 288 bytes per
    /// cell with 72 bins, 17.3 MB for 300 × 200 cells), 52 bytes more per cell (distance
    /// field and grid heuristic), and 80 bytes per node of `max_nodes` (16 MB for 200 000).
    /// Diff-drive: the [`GridPlanner`]'s 65 bytes per cell, 24 more for the polyline and the
    /// distance field.
    pub fn new(
        grid: &OccupancyGrid,
        profile: &VehicleProfile,
        config: HybridConfig,
    ) -> Result<Self, ConfigError> {
        config.validate()?;
        let footprint = footprint_of(profile)?;
        let checker = FootprintChecker::new(footprint);
        let engine = match profile.kinematics {
            Kinematics::Bicycle { .. } => {
                Engine::Hybrid(Box::new(HybridSearch::new(grid, &config)?))
            }
            Kinematics::DiffDrive => {
                let mut grid_config = PlannerConfig::new(0.5 * profile.width + config.diff_margin);
                grid_config.soft_band = (1.0 / config.cost_decay.max(1e-3)).min(1.0);
                grid_config.soft_weight = config.cost_penalty;
                Engine::Grid {
                    planner: Box::new(GridPlanner::new(grid, grid_config)?),
                    polyline: Vec::with_capacity(grid.width() * grid.height()),
                }
            }
        };
        Ok(FootprintPlanner {
            field: DistanceField::new(grid),
            checker,
            config,
            engine,
        })
    }

    /// Plans for `profile` from the next plan on — the same robot grown by another
    /// clearance margin (the kinematics and the grid must not change): a new footprint for
    /// the checker, a new inflation radius for the diff-drive grid search. Nothing is
    /// reallocated. On error the planner is unchanged.
    pub fn set_profile(&mut self, profile: &VehicleProfile) -> Result<(), ConfigError> {
        let footprint = footprint_of(profile)?;
        if let Engine::Grid { planner, .. } = &mut self.engine {
            planner.set_inflation_radius(0.5 * profile.width + self.config.diff_margin)?;
        }
        self.checker = FootprintChecker::new(footprint);
        Ok(())
    }

    /// The footprint queries this planner uses (for checking its paths).
    pub fn checker(&self) -> &FootprintChecker {
        &self.checker
    }

    /// The distance field of the grid as of the last plan.
    pub fn distance_field(&self) -> &DistanceField {
        &self.field
    }

    /// Plans from `start` (reference point pose) to `goal` on the current `grid`, writing
    /// the path into `out`: the start pose first, then poses at most a cell apart, the last
    /// at the goal (exactly, after a Reeds–Shepp shot; else within the goal tolerance).
    ///
    /// The distance field is recomputed from `grid` first, so every call sees the latest
    /// scans. `out` is cleared and never grown: reserve its capacity beforehand (about
    /// `length / resolution + 10` points; a few thousand are plenty); when the path does not
    /// fit, [`HybridError::PathTooLong`] is returned. On any error `out` is left empty. The
    /// search always ends: each state is expanded at most once and at most `max_nodes` are
    /// created.
    pub fn plan(
        &mut self,
        grid: &OccupancyGrid,
        start: Pose,
        goal: Goal,
        out: &mut Vec<PathPoint>,
    ) -> Result<PathSummary, HybridError> {
        out.clear();
        if !self.field.update(grid) {
            return Err(HybridError::GridMismatch);
        }
        let start_xy = Vector2::new(start.x, start.y);
        if grid.world_to_cell(start_xy).is_none() || !start.theta.is_finite() {
            return Err(HybridError::StartOutside);
        }
        let heading_ok = goal.heading.is_none_or(f64::is_finite);
        if grid.world_to_cell(goal.position).is_none() || !heading_ok {
            return Err(HybridError::GoalOutside);
        }
        let result = match &mut self.engine {
            Engine::Hybrid(search) => {
                let query = Query {
                    grid,
                    field: &self.field,
                    checker: &self.checker,
                    config: &self.config,
                    goal,
                };
                search.plan(&query, start, out)
            }
            Engine::Grid { planner, polyline } => {
                grid_path(planner, polyline, grid, start, goal, grid.resolution(), out)
            }
        };
        let mut summary = result.inspect_err(|_| out.clear())?;
        summary.min_clearance = out.iter().fold(CLEARANCE_HORIZON, |best, p| {
            self.checker
                .clearance_within(grid, &self.field, p.pose, best)
        });
        summary.cusps = out
            .windows(2)
            .filter(|w| w[0].direction != w[1].direction)
            .count();
        summary.points = out.len();
        Ok(summary)
    }
}

/// The footprint of `profile`, or the dimension that makes it invalid.
fn footprint_of(profile: &VehicleProfile) -> Result<Footprint, ConfigError> {
    profile.footprint().map_err(|e| ConfigError {
        what: e.field,
        value: e.value,
        expected: "a valid footprint dimension",
    })
}

/// Diff-drive: the grid planner's polyline sampled every `step` metres with the heading
/// along each segment (a final turn in place to the goal heading, when given).
fn grid_path(
    planner: &mut GridPlanner,
    polyline: &mut Vec<Vector2<f64>>,
    grid: &OccupancyGrid,
    start: Pose,
    goal: Goal,
    step: f64,
    out: &mut Vec<PathPoint>,
) -> Result<PathSummary, HybridError> {
    let from = Vector2::new(start.x, start.y);
    let summary = planner
        .plan(grid, from, goal.position, polyline)
        .map_err(|e| match e {
            PlanError::GridMismatch => HybridError::GridMismatch,
            PlanError::StartOutside => HybridError::StartOutside,
            PlanError::GoalOutside => HybridError::GoalOutside,
            PlanError::GoalBlocked => HybridError::GoalInCollision { any_heading: true },
            PlanError::StartBlocked => HybridError::StartInCollision,
            PlanError::NoPath => HybridError::NoWayThrough { expanded: 0 },
            PlanError::PathTooLong { needed, capacity } => {
                HybridError::PathTooLong { needed, capacity }
            }
        })?;
    let pieces =
        |a: Vector2<f64>, b: Vector2<f64>| ((b - a).norm() / step).ceil().max(1.0) as usize;
    let needed = 2 + polyline
        .windows(2)
        .map(|w| pieces(w[0], w[1]))
        .sum::<usize>();
    if needed > out.capacity() {
        return Err(HybridError::PathTooLong {
            needed,
            capacity: out.capacity(),
        });
    }
    let forward = |pose| PathPoint {
        pose,
        direction: Direction::Forward,
    };
    out.push(forward(start));
    let mut theta = start.theta;
    let mut length = 0.0;
    for w in polyline.windows(2) {
        let d = w[1] - w[0];
        if d.norm() == 0.0 {
            continue;
        }
        theta += crate::kinematics::wrap_angle(d.y.atan2(d.x) - theta);
        let n = pieces(w[0], w[1]);
        for k in 1..=n {
            let p = w[0] + d * (k as f64 / n as f64);
            out.push(forward(Pose::new(p.x, p.y, theta)));
        }
        length += d.norm();
    }
    if let Some(heading) = goal.heading {
        theta += crate::kinematics::wrap_angle(heading - theta);
        out.push(forward(Pose::new(goal.position.x, goal.position.y, theta)));
    }
    Ok(PathSummary {
        length,
        expanded: summary.expanded,
        nodes: summary.expanded,
        cusps: 0,
        min_clearance: 0.0,
        points: 0,
        analytic: false,
    })
}
