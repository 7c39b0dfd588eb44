//! Brute-force footprint geometry for tests: separating-axis overlap and vertex-to-edge
//! distances between convex polygons, and a check of a footprint against every occupied
//! cell of a grid.

use nalgebra::Vector2;
use serp_core::footprint::Footprint;
use serp_core::global_path::{Cell, OccupancyGrid};
use serp_core::kinematics::Pose;

/// Whether convex polygons `a` and `b` (closed) overlap, by separating axes.
pub fn sat_overlap(a: &[Vector2<f64>], b: &[Vector2<f64>]) -> bool {
    let separated_by = |poly: &[Vector2<f64>]| {
        (0..poly.len()).any(|i| {
            let e = poly[(i + 1) % poly.len()] - poly[i];
            let axis = Vector2::new(-e.y, e.x);
            let span = |v: &[Vector2<f64>]| {
                v.iter()
                    .map(|p| axis.dot(p))
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                        (lo.min(x), hi.max(x))
                    })
            };
            let (pa, pb) = (span(a), span(b));
            pa.1 < pb.0 || pb.1 < pa.0
        })
    };
    !separated_by(a) && !separated_by(b)
}

fn point_segment(p: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    let e = b - a;
    let t = ((p - a).dot(&e) / e.norm_squared()).clamp(0.0, 1.0);
    (a + e * t - p).norm()
}

/// Distance between convex polygons: 0 when they overlap, else the least vertex-to-edge
/// distance.
pub fn polygon_distance(a: &[Vector2<f64>], b: &[Vector2<f64>]) -> f64 {
    if sat_overlap(a, b) {
        return 0.0;
    }
    let one_way = |p: &[Vector2<f64>], q: &[Vector2<f64>]| {
        p.iter()
            .flat_map(|v| (0..q.len()).map(move |i| point_segment(*v, q[i], q[(i + 1) % q.len()])))
            .fold(f64::INFINITY, f64::min)
    };
    one_way(a, b).min(one_way(b, a))
}

/// The squares of the occupied cells of `grid`.
pub fn occupied_squares(grid: &OccupancyGrid) -> Vec<[Vector2<f64>; 4]> {
    let res = grid.resolution();
    let mut squares = Vec::new();
    for y in 0..grid.height() {
        for x in 0..grid.width() {
            if grid.is_occupied(Cell { x, y }) {
                let lo = grid.origin() + Vector2::new(x as f64, y as f64) * res;
                squares.push([
                    lo,
                    lo + Vector2::new(res, 0.0),
                    lo + Vector2::new(res, res),
                    lo + Vector2::new(0.0, res),
                ]);
            }
        }
    }
    squares
}

/// The footprint's world corners at `pose`.
pub fn corners(fp: &Footprint, pose: Pose) -> Vec<Vector2<f64>> {
    let mut out = vec![Vector2::zeros(); fp.vertices().len()];
    fp.world_vertices(pose, &mut out);
    out
}

/// Whether all `corners` lie in the grid's rectangle.
pub fn inside_grid(grid: &OccupancyGrid, corners: &[Vector2<f64>]) -> bool {
    let o = grid.origin();
    let size = Vector2::new(grid.width() as f64, grid.height() as f64) * grid.resolution();
    corners
        .iter()
        .all(|p| p.x >= o.x && p.y >= o.y && p.x <= o.x + size.x && p.y <= o.y + size.y)
}

/// Brute-force collision: the footprint leaves the grid or overlaps an occupied square.
pub fn collides(
    grid: &OccupancyGrid,
    squares: &[[Vector2<f64>; 4]],
    fp: &Footprint,
    pose: Pose,
) -> bool {
    let c = corners(fp, pose);
    !inside_grid(grid, &c) || squares.iter().any(|s| sat_overlap(&c, s))
}
