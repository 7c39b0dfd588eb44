//! Hand-built occupancy maps and robot profiles shared by the planner tests and the
//! planning benchmark.

use nalgebra::Vector2;
use serp_core::global_path::{Cell, OccupancyGrid};
use serp_core::kinematics::Kinematics;
use serp_core::vehicle::VehicleProfile;

/// An axis-aligned box (x0, y0, x1, y1) [m].
#[derive(Clone, Copy)]
pub struct Rect(pub f64, pub f64, pub f64, pub f64);

impl Rect {
    fn contains(&self, p: Vector2<f64>) -> bool {
        (self.0..self.2).contains(&p.x) && (self.1..self.3).contains(&p.y)
    }
}

/// A `w` × `h` m map of `res`-metre cells with its corner at the origin: every cell whose
/// centre is outside all `free` boxes, or inside a `walls` box, is occupied. None when the
/// size is invalid.
pub fn map(w: f64, h: f64, res: f64, free: &[Rect], walls: &[Rect]) -> Option<OccupancyGrid> {
    let cells = |m: f64| (m / res).round() as usize;
    let mut grid = OccupancyGrid::new(Vector2::zeros(), res, cells(w), cells(h)).ok()?;
    for y in 0..grid.height() {
        for x in 0..grid.width() {
            let c = grid.cell_to_world(Cell { x, y });
            let open = free.iter().any(|r| r.contains(c)) && !walls.iter().any(|r| r.contains(c));
            if !open {
                grid.mark_occupied(c);
            }
        }
    }
    Some(grid)
}

/// A 0.508 × 0.430 m diff-drive base (the Scout Mini's limits).
pub fn small_diff() -> VehicleProfile {
    VehicleProfile {
        kinematics: Kinematics::DiffDrive,
        length: 0.508,
        width: 0.43,
        rear_overhang: 0.254,
        ..VehicleProfile::scout_mini()
    }
}
