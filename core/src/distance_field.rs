//! Exact Euclidean distance transform of an [`OccupancyGrid`]: how far every cell is from
//! the nearest occupied cell.
//!
//! [`DistanceField`] is what footprint collision checks and obstacle costs read; the
//! building blocks (a per-column sweep and Felzenszwalb–Huttenlocher's exact 1-D squared
//! transform, `Edt`) are shared with the [`GridPlanner`](crate::global_path::GridPlanner)'s
//! square-to-square costmap. Everything is sized at construction; updates do not allocate.

use crate::global_path::{Cell, OccupancyGrid};
use nalgebra::Vector2;

/// "No obstacle" seed of the distance transform [cells²]: larger than any squared distance
/// in a grid of `MAX_SIDE` × `MAX_SIDE` cells, small enough for exact integer arithmetic.
pub(crate) const FAR: f64 = 1e12;

/// Fills `out[i]` with the distance [cells] from cell `i` to the nearest occupied cell of
/// its column, centre to centre (∞ if none), by a downward then an upward sweep; cells are
/// indexed `y·width + x` and `occupied(i)` says whether cell `i` is occupied.
pub(crate) fn column_distances(width: usize, occupied: impl Fn(usize) -> bool, out: &mut [f64]) {
    let n = out.len();
    for i in 0..n {
        out[i] = if occupied(i) {
            0.0
        } else if i < width {
            f64::INFINITY
        } else {
            out[i - width] + 1.0
        };
    }
    for i in (0..n.saturating_sub(width)).rev() {
        out[i] = out[i].min(out[i + width] + 1.0);
    }
}

/// Exact 1-D squared Euclidean distance transform (Felzenszwalb–Huttenlocher's lower
/// envelope of parabolas) with its scratch buffers, run along each row of a grid.
#[derive(Clone, Debug)]
pub(crate) struct Edt {
    /// Input: squared distance at each position (0 on seeds, at most [`FAR`]).
    pub(crate) f: Vec<f64>,
    /// Output: min over q of (p − q)² + f[q].
    pub(crate) d: Vec<f64>,
    /// Positions of the parabolas of the lower envelope.
    v: Vec<usize>,
    /// Boundaries between the envelope's parabolas.
    z: Vec<f64>,
}

impl Edt {
    /// Buffers for rows of up to `n` positions.
    pub(crate) fn new(n: usize) -> Self {
        Edt {
            f: vec![0.0; n],
            d: vec![0.0; n],
            v: vec![0; n],
            z: vec![0.0; n + 1],
        }
    }

    /// Transforms `f[..n]` into `d[..n]`.
    pub(crate) fn transform(&mut self, n: usize) {
        let (f, v, z) = (&self.f, &mut self.v, &mut self.z);
        let parabola = |q: usize| f[q] + (q * q) as f64;
        let mut k = 0;
        v[0] = 0;
        z[0] = f64::NEG_INFINITY;
        z[1] = f64::INFINITY;
        for q in 1..n {
            // z[0] = −∞, so k stays ≥ 0: every parabola is finite (seeds are at most FAR).
            let mut s = (parabola(q) - parabola(v[k])) / (2 * (q - v[k])) as f64;
            while s <= z[k] {
                k -= 1;
                s = (parabola(q) - parabola(v[k])) / (2 * (q - v[k])) as f64;
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f64::INFINITY;
        }
        k = 0;
        for q in 0..n {
            while z[k + 1] < q as f64 {
                k += 1;
            }
            let dq = q.abs_diff(v[k]);
            self.d[q] = (dq * dq) as f64 + f[v[k]];
        }
    }
}

/// Exact Euclidean distance [m] from the centre of every cell to the centre of the nearest
/// occupied cell of an [`OccupancyGrid`] (0 on occupied cells, ∞ when the grid holds no
/// occupied cell).
///
/// Bounds for points rather than centres: with `h = resolution / √2` (half a cell diagonal),
/// the distance from any point of a cell with value `d` to the nearest point of any occupied
/// cell is at least `d − 2h`, and the distance from the cell's centre to the nearest occupied
/// point is in `[d − h, d]`. Allocates 8 bytes per cell plus 40 bytes per column at
/// construction; [`DistanceField::update`] does not allocate.
#[derive(Clone, Debug)]
pub struct DistanceField {
    width: usize,
    height: usize,
    resolution: f64,
    origin: Vector2<f64>,
    /// Distance per cell [m], indexed `y·width + x`.
    distance: Vec<f64>,
    edt: Edt,
}

impl DistanceField {
    /// A field sized for `grid`, computed from its current occupancy.
    pub fn new(grid: &OccupancyGrid) -> Self {
        let mut field = DistanceField {
            width: grid.width(),
            height: grid.height(),
            resolution: grid.resolution(),
            origin: grid.origin(),
            distance: vec![0.0; grid.width() * grid.height()],
            edt: Edt::new(grid.width()),
        };
        field.recompute(grid);
        field
    }

    /// Whether `grid` has the size, resolution and origin this field was built for.
    pub fn matches(&self, grid: &OccupancyGrid) -> bool {
        (grid.width(), grid.height()) == (self.width, self.height)
            && grid.resolution() == self.resolution
            && grid.origin() == self.origin
    }

    /// Recomputes the field from `grid`'s current occupancy; returns false, changing
    /// nothing, when `grid` does not [`match`](DistanceField::matches) the field.
    pub fn update(&mut self, grid: &OccupancyGrid) -> bool {
        let ok = self.matches(grid);
        if ok {
            self.recompute(grid);
        }
        ok
    }

    /// Distance [m] at `cell` (see the type's documentation); None outside the grid.
    pub fn distance(&self, cell: Cell) -> Option<f64> {
        (cell.x < self.width && cell.y < self.height)
            .then(|| self.distance[cell.y * self.width + cell.x])
    }

    /// Distance [m] at the cell with linear index `i = y·width + x` (in the grid).
    pub(crate) fn at(&self, i: usize) -> f64 {
        self.distance[i]
    }

    /// Cell side [m].
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// Column pass, then along each row the exact 1-D squared transform of the squared
    /// column distances.
    fn recompute(&mut self, grid: &OccupancyGrid) {
        let w = self.width;
        column_distances(w, |i| grid.occupied(i), &mut self.distance);
        for row in self.distance.chunks_exact_mut(w) {
            for (f, g) in self.edt.f.iter_mut().zip(row.iter()) {
                *f = if g.is_finite() { g * g } else { FAR };
            }
            self.edt.transform(w);
            for (c, d) in row.iter_mut().zip(&self.edt.d) {
                *c = if *d >= FAR {
                    f64::INFINITY
                } else {
                    d.sqrt() * self.resolution
                };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_rng::Rng;

    #[test]
    fn distance_transform_matches_brute_force() {
        let mut rng = Rng(11);
        for n in [1, 2, 7, 40] {
            let mut edt = Edt::new(n);
            for _ in 0..50 {
                for q in 0..n {
                    let seeded = rng.uniform(0.0, 1.0) < 0.2;
                    edt.f[q] = if seeded {
                        rng.uniform(0.0, 30.0).floor()
                    } else {
                        FAR
                    };
                }
                edt.transform(n);
                for p in 0..n {
                    let brute = (0..n)
                        .map(|q| (p.abs_diff(q).pow(2)) as f64 + edt.f[q])
                        .fold(f64::INFINITY, f64::min);
                    assert_eq!(edt.d[p], brute, "n = {n}, p = {p}, f = {:?}", edt.f);
                }
            }
        }
    }

    #[test]
    fn field_matches_brute_force_on_random_grids() {
        let mut rng = Rng(5);
        for (w, h, density) in [(1, 1, 0.5), (13, 7, 0.1), (30, 41, 0.02), (20, 20, 0.0)] {
            let mut grid = OccupancyGrid::new(Vector2::new(-1.0, 2.0), 0.1, w, h).unwrap();
            let mut occupied = Vec::new();
            for y in 0..h {
                for x in 0..w {
                    if rng.uniform(0.0, 1.0) < density {
                        let cell = Cell { x, y };
                        grid.mark_occupied(grid.cell_to_world(cell));
                        occupied.push(cell);
                    }
                }
            }
            let field = DistanceField::new(&grid);
            for y in 0..h {
                for x in 0..w {
                    let brute = occupied
                        .iter()
                        .map(|o| {
                            let (dx, dy) = (o.x as f64 - x as f64, o.y as f64 - y as f64);
                            (dx * dx + dy * dy).sqrt() * 0.1
                        })
                        .fold(f64::INFINITY, f64::min);
                    let d = field.distance(Cell { x, y }).unwrap();
                    assert!(
                        d == brute || (d - brute).abs() < 1e-12,
                        "{x},{y}: {d} vs {brute}"
                    );
                }
            }
            assert_eq!(field.distance(Cell { x: w, y: 0 }), None);
        }
    }
}
