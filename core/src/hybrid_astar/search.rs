//! The Hybrid-A* search over (x, y, θ) for car-like robots (see the parent module).

use super::footprint_check::FootprintChecker;
use super::obstacle_heuristic::ObstacleHeuristic;
use super::reeds_shepp::{self, ReedsSheppPath, Steer, advance};
use super::{Direction, Goal, HybridConfig, HybridError, PathPoint, PathSummary};
use crate::distance_field::DistanceField;
use crate::global_path::{ConfigError, OccupancyGrid};
use crate::indexed_heap::IndexedHeap;
use crate::kinematics::{Pose, wrap_angle};
use core::f64::consts::{SQRT_2, TAU};
use nalgebra::Vector2;

/// "No node" in the state index.
const NONE: u32 = u32::MAX;
/// Motion of the start node (it has no primitive).
const START: u8 = u8::MAX;
/// Beyond this many turning radii from the goal, the free-space heuristic is the
/// straight-line distance instead of the Reeds–Shepp length: they differ by a bounded
/// heading term that the grid distance mostly covers there, and the Reeds–Shepp length
/// costs about as much as the rest of an expansion.
const REEDS_SHEPP_RANGE: f64 = 4.0;

/// A motion primitive: an arc at the minimum radius or a straight, of signed length [m].
#[derive(Clone, Copy, Debug)]
struct Primitive {
    steer: Steer,
    length: f64,
}

impl Primitive {
    fn direction(self) -> Direction {
        if self.length < 0.0 {
            Direction::Reverse
        } else {
            Direction::Forward
        }
    }
}

/// A search node: the continuous pose reached in one (cell, heading bin) state.
#[derive(Clone, Copy, Debug)]
struct Node {
    pose: Pose,
    /// Cost from the start [m].
    g: f64,
    parent: u32,
    state: u32,
    /// Index of the primitive that reached it from its parent, or START.
    motion: u8,
    closed: bool,
}

/// How a search ended successfully: at a node, maybe followed by a Reeds–Shepp shot.
struct Found {
    node: usize,
    shot: Option<ReedsSheppPath>,
    expanded: usize,
}

/// Hybrid-A* buffers, sized at construction.
#[derive(Clone, Debug)]
pub(crate) struct HybridSearch {
    width: usize,
    height: usize,
    resolution: f64,
    origin: Vector2<f64>,
    bins: usize,
    radius: f64,
    primitives: [Primitive; 6],
    /// Samples checked (and written) per primitive, at most a cell apart.
    substeps: usize,
    /// Body-frame pose of sample k (1-based) of primitive m, at `m·substeps + k − 1`.
    offsets: Vec<Pose>,
    /// Node of each (cell, heading bin) state, or NONE.
    state_node: Vec<u32>,
    nodes: Vec<Node>,
    open: IndexedHeap,
    heuristic: ObstacleHeuristic,
    /// Node indices of the path, start first.
    chain: Vec<u32>,
}

/// One plan's fixed inputs: the grid, its distance field, the footprint, the settings and
/// the goal.
pub(crate) struct Query<'a> {
    pub(crate) grid: &'a OccupancyGrid,
    pub(crate) field: &'a DistanceField,
    pub(crate) checker: &'a FootprintChecker,
    pub(crate) config: &'a HybridConfig,
    pub(crate) goal: Goal,
}

impl Query<'_> {
    fn collides(&self, pose: Pose) -> bool {
        self.checker.collides(self.grid, self.field, pose)
    }

    fn goal_pose(&self, heading: f64) -> Pose {
        Pose::new(self.goal.position.x, self.goal.position.y, heading)
    }
}

impl HybridSearch {
    /// Buffers for `grid`'s geometry; fails when the state count does not fit in 32 bits.
    pub(crate) fn new(grid: &OccupancyGrid, config: &HybridConfig) -> Result<Self, ConfigError> {
        let (width, height, res) = (grid.width(), grid.height(), grid.resolution());
        let states = width as u64 * height as u64 * config.heading_bins as u64;
        if states >= u64::from(NONE) {
            return Err(ConfigError {
                what: "cells × heading_bins",
                value: states as f64,
                expected: "below 2^32",
            });
        }
        let bin = TAU / config.heading_bins as f64;
        let radius = config.turning_radius;
        let turn_bins = (SQRT_2 * res / (radius * bin)).ceil().max(1.0);
        let arc = radius * bin * turn_bins;
        let mut primitives = [Primitive {
            steer: Steer::Straight,
            length: 0.0,
        }; 6];
        let motions = [1.0, -1.0]
            .into_iter()
            .flat_map(|sign| [Steer::Left, Steer::Straight, Steer::Right].map(|s| (s, sign)));
        for (p, (steer, sign)) in primitives.iter_mut().zip(motions) {
            *p = Primitive {
                steer,
                length: sign * arc,
            };
        }
        let substeps = (arc / res).ceil() as usize;
        let offsets = primitives
            .iter()
            .flat_map(|p| {
                (1..=substeps).map(move |k| {
                    let l = p.length * (k as f64 / substeps as f64);
                    advance(Pose::default(), p.steer, l, radius)
                })
            })
            .collect();
        Ok(HybridSearch {
            width,
            height,
            resolution: res,
            origin: grid.origin(),
            bins: config.heading_bins,
            radius,
            primitives,
            substeps,
            offsets,
            state_node: vec![NONE; states as usize],
            nodes: Vec::with_capacity(config.max_nodes),
            open: IndexedHeap::new(config.max_nodes),
            heuristic: ObstacleHeuristic::new(width, height),
            chain: Vec::with_capacity(config.max_nodes),
        })
    }

    /// Plans query `q` (start and goal inside the grid) from `start`; writes the path into
    /// `out` (cleared by the caller). Fills every summary field but the clearance, the
    /// cusps and the point count.
    pub(crate) fn plan(
        &mut self,
        q: &Query,
        start: Pose,
        out: &mut Vec<PathPoint>,
    ) -> Result<PathSummary, HybridError> {
        if q.collides(start) {
            return Err(HybridError::StartInCollision);
        }
        self.check_goal(q)?;
        self.reset();
        let goal_cell = self
            .cell_index(q.goal.position)
            .ok_or(HybridError::GoalOutside)?;
        let inner = q.checker.inscribed_radius();
        let factor = |d: f64| obstacle_factor(q.config, d - 0.5 * self.resolution - inner);
        let radius = q.checker.inscribed_radius_at_origin();
        self.heuristic.compute(q.field, goal_cell, radius, factor);
        let found = self.search(q, start)?;
        self.write(found, out)
    }

    /// GoalInCollision when no allowed goal heading is collision-free.
    fn check_goal(&self, q: &Query) -> Result<(), HybridError> {
        let free = match q.goal.heading {
            Some(h) => !q.collides(q.goal_pose(h)),
            None => (0..self.bins).any(|b| !q.collides(q.goal_pose(b as f64 * self.bin()))),
        };
        if free {
            Ok(())
        } else {
            Err(HybridError::GoalInCollision {
                any_heading: q.goal.heading.is_none(),
            })
        }
    }

    fn bin(&self) -> f64 {
        TAU / self.bins as f64
    }

    fn reset(&mut self) {
        for n in &self.nodes {
            self.state_node[n.state as usize] = NONE;
        }
        self.nodes.clear();
        self.open.clear();
    }

    /// Index of the cell containing world point `p`, or None outside the grid.
    fn cell_index(&self, p: Vector2<f64>) -> Option<usize> {
        let g = (p - self.origin) / self.resolution;
        let inside =
            (0.0..self.width as f64).contains(&g.x) && (0.0..self.height as f64).contains(&g.y);
        inside.then(|| g.y as usize * self.width + g.x as usize)
    }

    /// State (cell, nearest heading bin) of `pose`, or None outside the grid.
    fn state(&self, pose: Pose) -> Option<u32> {
        let cell = self.cell_index(Vector2::new(pose.x, pose.y))?;
        let bin = (pose.theta.rem_euclid(TAU) / self.bin()).round() as usize % self.bins;
        Some((cell * self.bins + bin) as u32)
    }

    /// The search heuristic at `pose` [m] (∞ where the grid distance is).
    fn h(&self, q: &Query, pose: Pose) -> f64 {
        let Some(cell) = self.cell_index(Vector2::new(pose.x, pose.y)) else {
            return f64::INFINITY;
        };
        let straight = (q.goal.position - Vector2::new(pose.x, pose.y)).norm();
        let free_space = match q.goal.heading {
            Some(heading) if straight <= REEDS_SHEPP_RANGE * self.radius => {
                reeds_shepp::shortest(pose, q.goal_pose(heading), self.radius)
                    .map_or(straight, |p| p.length())
            }
            _ => straight,
        };
        free_space.max(self.heuristic.at(cell))
    }

    fn reached(&self, q: &Query, pose: Pose) -> bool {
        let near =
            (q.goal.position - Vector2::new(pose.x, pose.y)).norm() <= q.config.goal_tolerance;
        let aligned = q
            .goal
            .heading
            .is_none_or(|h| wrap_angle(pose.theta - h).abs() <= q.config.heading_tolerance);
        near && aligned
    }

    /// A* over the lattice from `start` until the goal is reached or a shot hits it.
    fn search(&mut self, q: &Query, start: Pose) -> Result<Found, HybridError> {
        let h = self.h(q, start);
        let state = self.state(start).ok_or(HybridError::StartOutside)?;
        if h.is_infinite() {
            return Err(HybridError::NoWayThrough { expanded: 0 });
        }
        let node = Node {
            pose: start,
            g: 0.0,
            parent: NONE,
            state,
            motion: START,
            closed: false,
        };
        self.add(q, node, h)
            .map_err(|nodes| HybridError::BudgetExhausted { nodes, expanded: 0 })?;
        let (mut expanded, mut until_shot) = (0, 0usize);
        while let Some(u) = self.open.pop() {
            self.nodes[u].closed = true;
            expanded += 1;
            let pose = self.nodes[u].pose;
            if self.reached(q, pose) {
                return Ok(Found {
                    node: u,
                    shot: None,
                    expanded,
                });
            }
            if until_shot == 0 {
                if let Some(shot) = self.shoot(q, pose) {
                    return Ok(Found {
                        node: u,
                        shot: Some(shot),
                        expanded,
                    });
                }
                let h = self.h(q, pose);
                until_shot = (h / (q.config.analytic_ratio * self.resolution)) as usize;
            } else {
                until_shot -= 1;
            }
            self.expand(q, u)
                .map_err(|nodes| HybridError::BudgetExhausted { nodes, expanded })?;
        }
        Err(HybridError::NoWayThrough { expanded })
    }

    /// The shortest collision-free Reeds–Shepp path from `pose` to the goal, if any (for a
    /// goal without heading: to the goal at the bearing from `pose`, or at `pose`'s
    /// heading).
    fn shoot(&self, q: &Query, pose: Pose) -> Option<ReedsSheppPath> {
        let d = q.goal.position - Vector2::new(pose.x, pose.y);
        if d.norm() > q.config.analytic_max_length {
            return None; // a Reeds–Shepp path is never shorter than the straight line
        }
        let bearing = if d.norm() > 0.0 {
            d.y.atan2(d.x)
        } else {
            pose.theta
        };
        let headings = match q.goal.heading {
            Some(h) => [Some(h), None],
            None => [Some(bearing), Some(pose.theta)],
        };
        let mut paths = headings.map(|h| {
            let goal = q.goal_pose(h?);
            if q.goal.heading.is_none() && q.collides(goal) {
                return None;
            }
            reeds_shepp::shortest(pose, goal, self.radius)
        });
        if let [Some(a), Some(b)] = &paths
            && b.length() < a.length()
        {
            paths.swap(0, 1);
        }
        paths
            .into_iter()
            .flatten()
            .filter(|p| p.length() <= q.config.analytic_max_length)
            .find(|p| p.sample(pose, self.resolution, |s, _| !q.collides(s)))
    }

    /// Opens every collision-free primitive from node `u`; Err(nodes) when the node budget
    /// runs out.
    fn expand(&mut self, q: &Query, u: usize) -> Result<(), usize> {
        let node = self.nodes[u];
        for (m, prim) in self.primitives.into_iter().enumerate() {
            let Some(end) = self.follow(q, node.pose, m) else {
                continue;
            };
            let Some(state) = self.state(end) else {
                continue;
            };
            if state == node.state {
                continue;
            }
            let g = node.g + self.step_cost(q, &node, prim, end);
            match self.state_node[state as usize] {
                NONE => {
                    let h = self.h(q, end);
                    if h.is_finite() {
                        let child = Node {
                            pose: end,
                            g,
                            parent: u as u32,
                            state,
                            motion: m as u8,
                            closed: false,
                        };
                        self.add(q, child, h)?;
                    }
                }
                id => {
                    let other = &mut self.nodes[id as usize];
                    if other.closed || g >= other.g {
                        continue;
                    }
                    *other = Node {
                        pose: end,
                        g,
                        parent: u as u32,
                        motion: m as u8,
                        ..*other
                    };
                    let h = self.h(q, end);
                    self.open.push(id as usize, g + h, g);
                }
            }
        }
        Ok(())
    }

    /// Stores `node` (not yet closed) and opens it with heuristic `h`; Err(nodes) when the
    /// budget is full.
    fn add(&mut self, q: &Query, node: Node, h: f64) -> Result<(), usize> {
        if self.nodes.len() >= q.config.max_nodes {
            return Err(self.nodes.len());
        }
        let id = self.nodes.len();
        self.state_node[node.state as usize] = id as u32;
        self.open.push(id, node.g + h, node.g);
        self.nodes.push(node);
        Ok(())
    }

    /// The end pose of primitive `m` from `pose`, or None when a sample along it collides.
    fn follow(&self, q: &Query, pose: Pose, m: usize) -> Option<Pose> {
        let mut end = pose;
        for k in 1..=self.substeps {
            end = self.sample(pose, m, k);
            if q.collides(end) {
                return None;
            }
        }
        Some(end)
    }

    /// Sample `k` of `substeps` along primitive `m` from `pose`.
    fn sample(&self, pose: Pose, m: usize, k: usize) -> Pose {
        let d = self.offsets[m * self.substeps + k - 1];
        let (sin, cos) = pose.theta.sin_cos();
        Pose::new(
            pose.x + cos * d.x - sin * d.y,
            pose.y + sin * d.x + cos * d.y,
            pose.theta + d.theta,
        )
    }

    /// Cost [m] of driving `prim` from `from` to `end` (see `HybridConfig`).
    fn step_cost(&self, q: &Query, from: &Node, prim: Primitive, end: Pose) -> f64 {
        let c = q.config;
        let clearance = self.cell_index(q.checker.centre(end)).map_or(0.0, |i| {
            q.field.at(i) - 0.5 * self.resolution - q.checker.inscribed_radius()
        });
        let obstacle = obstacle_factor(c, clearance);
        let turn = if prim.steer == Steer::Straight {
            1.0
        } else {
            c.non_straight_penalty
        };
        let reverse = if prim.length < 0.0 {
            c.reverse_penalty
        } else {
            1.0
        };
        let cusp = from.motion != START
            && self.primitives[from.motion as usize].direction() != prim.direction();
        prim.length.abs() * obstacle * turn * reverse + if cusp { c.cusp_penalty } else { 0.0 }
    }

    /// Writes the path ending at `found` into `out`.
    fn write(
        &mut self,
        found: Found,
        out: &mut Vec<PathPoint>,
    ) -> Result<PathSummary, HybridError> {
        self.chain.clear();
        let mut at = found.node;
        loop {
            self.chain.push(at as u32);
            if self.nodes[at].motion == START {
                break;
            }
            at = self.nodes[at].parent as usize;
        }
        self.chain.reverse();
        let last = self.nodes[found.node].pose;
        let mut shot_points = 0;
        if let Some(shot) = &found.shot {
            shot.sample(last, self.resolution, |_, _| {
                shot_points += 1;
                true
            });
        }
        let needed = 1 + (self.chain.len() - 1) * self.substeps + shot_points;
        if needed > out.capacity() {
            return Err(HybridError::PathTooLong {
                needed,
                capacity: out.capacity(),
            });
        }
        let first = match (self.chain.get(1), &found.shot) {
            (Some(&n), _) => self.primitives[self.nodes[n as usize].motion as usize].direction(),
            (None, Some(shot)) => shot.pose_at(last, 0.0).1,
            (None, None) => Direction::Forward,
        };
        let start = self.nodes[self.chain[0] as usize].pose;
        out.push(PathPoint {
            pose: start,
            direction: first,
        });
        for &n in &self.chain[1..] {
            let node = self.nodes[n as usize];
            let m = node.motion as usize;
            let from = self.nodes[node.parent as usize].pose;
            for k in 1..=self.substeps {
                out.push(PathPoint {
                    pose: self.sample(from, m, k),
                    direction: self.primitives[m].direction(),
                });
            }
        }
        let arc = self.primitives[0].length;
        let mut length = (self.chain.len() - 1) as f64 * arc;
        if let Some(shot) = &found.shot {
            shot.sample(last, self.resolution, |pose, direction| {
                out.push(PathPoint { pose, direction });
                true
            });
            length += shot.length();
        }
        Ok(PathSummary {
            length,
            expanded: found.expanded,
            nodes: self.nodes.len(),
            cusps: 0,
            min_clearance: 0.0,
            points: 0,
            analytic: found.shot.is_some(),
        })
    }
}

/// The obstacle-cost factor on a step's length at clearance estimate `clearance` [m] (see
/// `HybridConfig`).
fn obstacle_factor(c: &HybridConfig, clearance: f64) -> f64 {
    1.0 + c.cost_penalty * (-c.cost_decay * clearance.max(0.0)).exp()
}
