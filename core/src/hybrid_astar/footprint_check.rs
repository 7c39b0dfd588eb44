//! Exact collision test of a convex footprint against an occupancy grid, accelerated by the
//! grid's [`DistanceField`].
//!
//! A footprint at a pose collides when its polygon (closed) touches an occupied cell (a
//! closed square) or leaves the grid's rectangle (the planner never drives off its map).
//! The test first reads the distance field at the footprint's centre: far enough from every
//! obstacle for the circumscribed circle → free; an occupied cell's centre inside the
//! inscribed circle → collision. Only in between does it walk the rows of cells the polygon
//! overlaps and look each one up, which is exact: a cell is tested if and only if its square
//! meets the polygon. So the answer has no discretisation error at all (only floating-point
//! rounding at exact contact).

use crate::distance_field::DistanceField;
use crate::footprint::Footprint;
use crate::global_path::OccupancyGrid;
use crate::kinematics::Pose;
use core::f64::consts::FRAC_1_SQRT_2;
use nalgebra::Vector2;

/// How far [m] [`FootprintChecker::clearance`] looks for obstacles: clearances are reported
/// up to this value.
pub const CLEARANCE_HORIZON: f64 = 1.0;

/// Collision and clearance queries of one footprint on one grid geometry.
#[derive(Clone, Debug)]
pub struct FootprintChecker {
    footprint: Footprint,
    /// Centre of the footprint's bounding box in the body frame [m].
    centre: Vector2<f64>,
    /// Largest distance from `centre` to a vertex [m].
    outer: f64,
    /// Smallest distance from `centre` to an edge line [m] (the largest disc about the
    /// centre inside the footprint).
    inner: f64,
    /// Smallest distance from the body origin (the pose's reference point) to an edge line
    /// [m]; 0 when the origin is outside the footprint.
    inner_at_origin: f64,
}

impl FootprintChecker {
    /// Queries for `footprint` (body frame, origin = the pose's reference point).
    pub fn new(footprint: Footprint) -> Self {
        let v = footprint.vertices();
        let (lo, hi) = v.iter().fold(
            (
                Vector2::repeat(f64::INFINITY),
                Vector2::repeat(f64::NEG_INFINITY),
            ),
            |(lo, hi), p| (lo.inf(p), hi.sup(p)),
        );
        let centre = (lo + hi) * 0.5;
        let outer = v.iter().map(|p| (p - centre).norm()).fold(0.0, f64::max);
        let inner = edge_distance(v, centre);
        let inner_at_origin = edge_distance(v, Vector2::zeros()).max(0.0);
        FootprintChecker {
            footprint,
            centre,
            outer,
            inner,
            inner_at_origin,
        }
    }

    /// The footprint checked.
    pub fn footprint(&self) -> &Footprint {
        &self.footprint
    }

    /// Radius [m] of the largest disc about the footprint's centre (of its bounding box)
    /// inside it: half the width for a rectangle.
    pub fn inscribed_radius(&self) -> f64 {
        self.inner
    }

    /// Radius [m] of the smallest disc about the footprint's centre containing it: half the
    /// diagonal for a rectangle.
    pub fn circumscribed_radius(&self) -> f64 {
        self.outer
    }

    /// Radius [m] of the largest disc about the reference point (the pose's origin) inside
    /// the footprint (the rear overhang for a car's rectangle, unless it is wider).
    pub fn inscribed_radius_at_origin(&self) -> f64 {
        self.inner_at_origin
    }

    /// World position [m] of the footprint's centre at `pose`.
    pub fn centre(&self, pose: Pose) -> Vector2<f64> {
        let (s, c) = pose.theta.sin_cos();
        let b = self.centre;
        Vector2::new(pose.x + c * b.x - s * b.y, pose.y + s * b.x + c * b.y)
    }

    /// Whether the footprint at `pose` touches an occupied cell of `grid` or leaves it
    /// (exact; see the module documentation). `field` must be computed from `grid`'s
    /// current occupancy (it is only used to skip the exact test). A non-finite pose
    /// collides.
    pub fn collides(&self, grid: &OccupancyGrid, field: &DistanceField, pose: Pose) -> bool {
        let res = grid.resolution();
        let c = (self.centre(pose) - grid.origin()) / res;
        let (w, h) = (grid.width() as f64, grid.height() as f64);
        if !(c.x >= 0.0 && c.x < w && c.y >= 0.0 && c.y < h) {
            return true;
        }
        let (cx, cy) = (c.x.floor(), c.y.floor());
        let off = (c - Vector2::new(cx + 0.5, cy + 0.5)).norm();
        let d = field.at(cy as usize * grid.width() + cx as usize) / res;
        if d + off < self.inner / res {
            return true;
        }
        let border = c.x.min(c.y).min(w - c.x).min(h - c.y);
        let outer = self.outer / res;
        if d - off - FRAC_1_SQRT_2 > outer && border > outer {
            return false;
        }
        self.collides_exactly(grid, pose)
    }

    /// The exact test: every cell in every row the polygon overlaps.
    fn collides_exactly(&self, grid: &OccupancyGrid, pose: Pose) -> bool {
        let mut corners = [Vector2::zeros(); crate::footprint::MAX_VERTICES];
        let n = self.footprint.world_vertices(pose, &mut corners);
        let corners = &mut corners[..n];
        let (w, h) = (grid.width() as f64, grid.height() as f64);
        for p in corners.iter_mut() {
            *p = (*p - grid.origin()) / grid.resolution();
            if !(p.x >= 0.0 && p.x <= w && p.y >= 0.0 && p.y <= h) {
                return true;
            }
        }
        let (y_lo, y_hi) = corners
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(p.y), b.max(p.y))
            });
        let last_row = grid.height() - 1;
        let last_column = grid.width() - 1;
        for row in (y_lo.floor() as usize)..=(y_hi.floor() as usize).min(last_row) {
            let (a, b) = row_extent(corners, row as f64, row as f64 + 1.0);
            let first = a.floor() as usize;
            let last = (b.floor() as usize).min(last_column);
            let base = row * grid.width();
            if (first..=last).any(|x| grid.occupied(base + x)) {
                return true;
            }
        }
        false
    }

    /// Exact distance [m] from the footprint at `pose` to the nearest occupied cell of
    /// `grid` (its square), up to [`CLEARANCE_HORIZON`] (returned when nothing is nearer);
    /// 0 when the footprint touches an occupied cell. Leaving the grid is not an obstacle
    /// here. `field` must be computed from `grid`.
    pub fn clearance(&self, grid: &OccupancyGrid, field: &DistanceField, pose: Pose) -> f64 {
        self.clearance_within(grid, field, pose, CLEARANCE_HORIZON)
    }

    /// [`FootprintChecker::clearance`] up to `limit` [m] instead of the horizon: the exact
    /// distance when it is below `limit`, else `limit`. The smaller `limit`, the fewer cells
    /// are looked at (the minimum over a path passes the best so far).
    pub fn clearance_within(
        &self,
        grid: &OccupancyGrid,
        field: &DistanceField,
        pose: Pose,
        limit: f64,
    ) -> f64 {
        let res = grid.resolution();
        let c = self.centre(pose);
        let Some(cell) = grid.world_to_cell(c) else {
            return self.clearance_exactly(grid, pose, limit);
        };
        let off = (c - grid.cell_to_world(cell)).norm();
        let d = field.distance(cell).unwrap_or(0.0);
        if d - off - res * FRAC_1_SQRT_2 - self.outer >= limit {
            return limit;
        }
        self.clearance_exactly(grid, pose, limit)
    }

    /// Polygon-to-square distance to every occupied cell within `limit` of the footprint's
    /// bounding box, at most `limit`.
    fn clearance_exactly(&self, grid: &OccupancyGrid, pose: Pose, limit: f64) -> f64 {
        let mut corners = [Vector2::zeros(); crate::footprint::MAX_VERTICES];
        let n = self.footprint.world_vertices(pose, &mut corners);
        let corners = &corners[..n];
        let res = grid.resolution();
        let (lo, hi) = corners.iter().fold(
            (
                Vector2::repeat(f64::INFINITY),
                Vector2::repeat(f64::NEG_INFINITY),
            ),
            |(lo, hi), p| (lo.inf(p), hi.sup(p)),
        );
        let to_cell = |v: f64, origin: f64, side: usize| {
            ((v - origin) / res).floor().clamp(0.0, side as f64 - 1.0) as usize
        };
        let o = grid.origin();
        let reach = limit;
        let (x0, x1) = (
            to_cell(lo.x - reach, o.x, grid.width()),
            to_cell(hi.x + reach, o.x, grid.width()),
        );
        let (y0, y1) = (
            to_cell(lo.y - reach, o.y, grid.height()),
            to_cell(hi.y + reach, o.y, grid.height()),
        );
        let mut best = limit;
        for y in y0..=y1 {
            for x in x0..=x1 {
                if grid.occupied(y * grid.width() + x) {
                    let lo = o + Vector2::new(x as f64, y as f64) * res;
                    best = best.min(self.square_distance(pose, corners, lo, res));
                }
            }
        }
        best
    }

    /// Distance [m] between the footprint (world `corners` at `pose`) and the square
    /// `lo + [0, side]²`: 0 when they meet, else the least vertex-to-shape distance.
    fn square_distance(
        &self,
        pose: Pose,
        corners: &[Vector2<f64>],
        lo: Vector2<f64>,
        side: f64,
    ) -> f64 {
        let hi = lo + Vector2::repeat(side);
        let from_square = corners
            .iter()
            .map(|p| (p.sup(&lo).inf(&hi) - p).norm())
            .fold(f64::INFINITY, f64::min);
        let square = [lo, Vector2::new(hi.x, lo.y), hi, Vector2::new(lo.x, hi.y)];
        let from_polygon = square
            .iter()
            .map(|q| self.footprint.signed_distance(pose, *q))
            .fold(f64::INFINITY, f64::min);
        if from_square == 0.0 || from_polygon <= 0.0 || crosses(corners, &square) {
            0.0
        } else {
            from_square.min(from_polygon)
        }
    }
}

/// Whether two convex polygons overlap though neither has a vertex inside the other (they
/// cross like a plus sign): then some edge pair intersects.
fn crosses(a: &[Vector2<f64>], b: &[Vector2<f64>]) -> bool {
    let cross = |o: Vector2<f64>, p: Vector2<f64>, q: Vector2<f64>| {
        (p - o).x * (q - o).y - (p - o).y * (q - o).x
    };
    let edges = |v: &[Vector2<f64>]| {
        let n = v.len();
        (0..n)
            .map(move |i| (v[i], v[(i + 1) % n]))
            .collect::<heapless::Vec<_, 8>>()
    };
    let (ea, eb) = (edges(a), edges(b));
    ea.iter().any(|&(p, q)| {
        eb.iter().any(|&(r, s)| {
            cross(p, q, r) * cross(p, q, s) < 0.0 && cross(r, s, p) * cross(r, s, q) < 0.0
        })
    })
}

/// Smallest distance [m] from body point `p` to the lines of the CCW polygon's edges
/// (negative when `p` is outside).
fn edge_distance(v: &[Vector2<f64>], p: Vector2<f64>) -> f64 {
    let n = v.len();
    (0..n)
        .map(|i| {
            let (a, b) = (v[i], v[(i + 1) % n]);
            let e = b - a;
            let normal = Vector2::new(e.y, -e.x) / e.norm();
            normal.dot(&(a - p))
        })
        .fold(f64::INFINITY, f64::min)
}

/// x-extent [a, b] of the convex polygon `v` (grid coordinates) within the strip
/// `y0 ≤ y ≤ y1`: the union of its edges clipped to the strip (the polygon's boundary in
/// the strip, whose x-extent is the region's). Empty strips give (∞, −∞).
fn row_extent(v: &[Vector2<f64>], y0: f64, y1: f64) -> (f64, f64) {
    let n = v.len();
    let (mut a, mut b) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..n {
        let (p, q) = (v[i], v[(i + 1) % n]);
        let (lo, hi) = (p.y.min(q.y), p.y.max(q.y));
        if hi < y0 || lo > y1 {
            continue;
        }
        let xs = if hi == lo {
            [p.x, q.x]
        } else {
            let x_at = |y: f64| p.x + (q.x - p.x) * (y - p.y) / (q.y - p.y);
            [x_at(y0.max(lo)), x_at(y1.min(hi))]
        };
        for x in xs {
            a = a.min(x);
            b = b.max(x);
        }
    }
    (a, b)
}
