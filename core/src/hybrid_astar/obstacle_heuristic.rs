//! The obstacle-aware half of the Hybrid-A* heuristic: an 8-connected Dijkstra cost from
//! the goal over the grid, for the pose's reference point, with obstacles inflated by the
//! largest disc about that point that fits in the footprint, and each step weighted by an
//! obstacle-cost factor read at the cell (as Nav2's cost-aware obstacle heuristic does).
//!
//! A cell is passable unless its distance-field value proves that no collision-free pose
//! can put the reference point anywhere in it, so the relaxation never closes a way the
//! robot has: a cell whose value is at most `r − (1/√2 − 1/2)·resolution` is closed (for a
//! point p in the cell and an occupied square Q with centre q, `|p − q| ≥ dist(p, Q) +
//! resolution/2` and `|p − c| ≤ resolution/√2` for the cell centre c). An unreachable start
//! therefore proves there is no way through.

use crate::distance_field::DistanceField;
use crate::global_path::NEIGHBOURS;
use crate::indexed_heap::IndexedHeap;
use core::f64::consts::{FRAC_1_SQRT_2, SQRT_2};

/// Dijkstra costs [m] from the goal's cell, ∞ where unreachable. 24 bytes per cell
/// plus the open list's 28.
#[derive(Clone, Debug)]
pub(crate) struct ObstacleHeuristic {
    width: usize,
    height: usize,
    distance: Vec<f64>,
    /// Step-length factor of entering each cell; ∞ for closed cells.
    factor: Vec<f64>,
    open: IndexedHeap,
}

impl ObstacleHeuristic {
    pub(crate) fn new(width: usize, height: usize) -> Self {
        let n = width * height;
        ObstacleHeuristic {
            width,
            height,
            distance: vec![f64::INFINITY; n],
            factor: vec![f64::INFINITY; n],
            open: IndexedHeap::new(n),
        }
    }

    /// Recomputes the costs from cell index `goal` with inflation radius `radius` [m]; a
    /// step into cell v costs its length times `factor(distance field at v)` (≥ 1).
    pub(crate) fn compute(
        &mut self,
        field: &DistanceField,
        goal: usize,
        radius: f64,
        factor: impl Fn(f64) -> f64,
    ) {
        let res = field.resolution();
        let closed_below = radius - (FRAC_1_SQRT_2 - 0.5) * res;
        for (i, f) in self.factor.iter_mut().enumerate() {
            let d = field.at(i);
            *f = if d <= closed_below {
                f64::INFINITY
            } else {
                factor(d)
            };
        }
        self.distance.fill(f64::INFINITY);
        self.open.clear();
        self.distance[goal] = 0.0;
        self.open.push(goal, 0.0, 0.0);
        let w = self.width as i64;
        while let Some(u) = self.open.pop() {
            let (x, y) = ((u % self.width) as i64, (u / self.width) as i64);
            for (dx, dy) in NEIGHBOURS {
                let (nx, ny) = (x + dx, y + dy);
                if !((0..w).contains(&nx) && (0..self.height as i64).contains(&ny)) {
                    continue;
                }
                let v = (ny * w + nx) as usize;
                let length = if dx != 0 && dy != 0 { SQRT_2 } else { 1.0 } * res;
                let d = self.distance[u] + length * self.factor[v];
                if d < self.distance[v] {
                    self.distance[v] = d;
                    self.open.push(v, d, 0.0);
                }
            }
        }
    }

    /// Cost [m] from cell index `i` to the goal (∞ if unreachable).
    pub(crate) fn at(&self, i: usize) -> f64 {
        self.distance[i]
    }
}
