//! A BARN world as the simulator's world: a post of radius [`POST_RADIUS`] at the centre of
//! every occupied cell, and nothing else. The data's README names no walls, so the area
//! around the grid is free.

use super::data::{CELL, Grid};
use serp_sim::world::{Post, World, WorldError};

/// Radius of a post [m]: half a cell, as the benchmark's cylinders.
pub const POST_RADIUS: f64 = 0.5 * CELL;

/// The simulated world of `grid`.
pub fn world(grid: &Grid) -> Result<World, WorldError> {
    let mut world = World::new();
    for centre in grid.occupied_centres() {
        world.add_post(Post {
            centre,
            radius: POST_RADIUS,
        })?;
    }
    Ok(world)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::barn::data::{SIDE, cell_centre, parse_grids};

    #[test]
    fn every_occupied_cell_is_a_post_and_nothing_else() {
        let mut text = String::new();
        for w in 0..300 {
            let mut row = vec![b'0'; SIDE * SIDE];
            row[w % (SIDE * SIDE)] = b'1';
            row[SIDE * 3 + 4] = b'1';
            text.push_str(std::str::from_utf8(&row).unwrap());
            text.push('\n');
        }
        let grids = parse_grids("g", &text).unwrap();
        let world = world(&grids[0]).unwrap();
        assert_eq!(world.posts().len(), 2);
        assert!(world.segments().is_empty() && world.objects().is_empty());
        let centre = cell_centre(3, 4);
        assert!(world.posts().iter().any(|p| p.centre == centre));
        assert!((world.clearance(centre) - 0.0).abs() < 1e-12);
        let beside = centre + nalgebra::Vector2::new(0.075 + 0.1, 0.0);
        assert!((world.clearance(beside) - 0.1).abs() < 1e-12);
    }
}
