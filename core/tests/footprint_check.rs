//! The exact footprint collision test and clearance against brute force (separating axes
//! and vertex-to-edge distances over every occupied cell) on random grids and poses.

#[path = "support/brute_footprint.rs"]
mod brute_footprint;

use brute_footprint::{collides, corners, occupied_squares, polygon_distance};
use nalgebra::Vector2;
use serp_core::distance_field::DistanceField;
use serp_core::footprint::Footprint;
use serp_core::global_path::{Cell, OccupancyGrid};
use serp_core::hybrid_astar::footprint_check::{CLEARANCE_HORIZON, FootprintChecker};
use serp_core::kinematics::Pose;
#[path = "support/xorshift.rs"]
#[allow(dead_code)] // `below` serves the grid planner tests
mod xorshift;
use xorshift::XorShift as Rng;

/// A 4 × 3 m grid of 0.1 m cells at a random origin, each cell occupied with `density`.
fn random_grid(rng: &mut Rng, density: f64) -> OccupancyGrid {
    let origin = Vector2::new(rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0));
    let mut grid = OccupancyGrid::new(origin, 0.1, 40, 30).unwrap();
    for y in 0..30 {
        for x in 0..40 {
            if rng.uniform(0.0, 1.0) < density {
                grid.mark_occupied(grid.cell_to_world(Cell { x, y }));
            }
        }
    }
    grid
}

/// A pose anywhere over the grid and a little beyond it.
fn random_pose(rng: &mut Rng, grid: &OccupancyGrid) -> Pose {
    let o = grid.origin();
    Pose::new(
        o.x + rng.uniform(-0.3, 4.3),
        o.y + rng.uniform(-0.3, 3.3),
        rng.uniform(-4.0, 4.0),
    )
}

#[test]
fn collision_test_matches_separating_axes_on_random_grids() {
    let mut rng = Rng(21);
    let footprints = [
        Footprint::rectangle(0.98, 0.745, 0.165).unwrap(),
        Footprint::rectangle(0.508, 0.43, 0.254).unwrap(),
        Footprint::rectangle(0.33, 0.12, -0.4).unwrap(),
        Footprint::polygon(&[
            Vector2::new(-0.2, -0.3),
            Vector2::new(0.6, -0.2),
            Vector2::new(0.8, 0.0),
            Vector2::new(0.5, 0.3),
            Vector2::new(-0.2, 0.25),
        ])
        .unwrap(),
    ];
    let (mut hits, mut misses) = (0, 0);
    for density in [0.0, 0.003, 0.02, 0.1] {
        for _ in 0..10 {
            let grid = random_grid(&mut rng, density);
            let squares = occupied_squares(&grid);
            let field = DistanceField::new(&grid);
            for fp in &footprints {
                let checker = FootprintChecker::new(fp.clone());
                for _ in 0..300 {
                    let pose = random_pose(&mut rng, &grid);
                    let brute = collides(&grid, &squares, fp, pose);
                    let got = checker.collides(&grid, &field, pose);
                    assert_eq!(got, brute, "{pose:?}, density {density}");
                    if brute {
                        hits += 1;
                    } else {
                        misses += 1;
                    }
                }
            }
        }
    }
    assert!(hits > 1000 && misses > 1000, "{hits} hits, {misses} misses");
}

#[test]
fn clearance_matches_brute_force_polygon_distance() {
    let mut rng = Rng(22);
    let fp = Footprint::rectangle(0.98, 0.745, 0.165).unwrap();
    let checker = FootprintChecker::new(fp.clone());
    let mut between = 0;
    for density in [0.003, 0.02] {
        for _ in 0..10 {
            let grid = random_grid(&mut rng, density);
            let squares = occupied_squares(&grid);
            let field = DistanceField::new(&grid);
            for _ in 0..100 {
                let pose = random_pose(&mut rng, &grid);
                let c = corners(&fp, pose);
                let brute = squares
                    .iter()
                    .map(|s| polygon_distance(&c, s))
                    .fold(CLEARANCE_HORIZON, f64::min);
                let got = checker.clearance(&grid, &field, pose);
                assert!((got - brute).abs() < 1e-9, "{pose:?}: {got} vs {brute}");
                let limit = rng.uniform(0.0, CLEARANCE_HORIZON);
                let within = checker.clearance_within(&grid, &field, pose, limit);
                assert!(
                    (within - brute.min(limit)).abs() < 1e-9,
                    "{pose:?} within {limit}"
                );
                between += usize::from(got > 0.0 && got < CLEARANCE_HORIZON);
            }
        }
    }
    assert!(
        between > 200,
        "only {between} clearances strictly inside the horizon"
    );
}

#[test]
fn radii_of_the_hunter_rectangle() {
    let checker = FootprintChecker::new(Footprint::rectangle(0.98, 0.745, 0.165).unwrap());
    assert!((checker.inscribed_radius() - 0.3725).abs() < 1e-12);
    assert!((checker.circumscribed_radius() - 0.49_f64.hypot(0.3725)).abs() < 1e-12);
    assert!((checker.inscribed_radius_at_origin() - 0.165).abs() < 1e-12);
    let c = checker.centre(Pose::new(1.0, 2.0, core::f64::consts::FRAC_PI_2));
    assert!((c - Vector2::new(1.0, 2.0 + 0.325)).norm() < 1e-12);
}

/// The Hybrid-A* grid heuristic closes a cell only when its distance-field value is at most
/// `r − (1/√2 − 1/2)·resolution` (r: the largest disc about the reference point inside the
/// footprint): no collision-free pose may have its reference point in such a cell.
#[test]
fn no_free_pose_has_its_reference_point_in_a_cell_the_heuristic_closes() {
    let mut rng = Rng(23);
    let fp = Footprint::rectangle(0.98, 0.745, 0.165).unwrap();
    let checker = FootprintChecker::new(fp.clone());
    let closed_below =
        checker.inscribed_radius_at_origin() - (core::f64::consts::FRAC_1_SQRT_2 - 0.5) * 0.1;
    let mut tight = 0;
    for _ in 0..40 {
        let grid = random_grid(&mut rng, 0.01);
        let squares = occupied_squares(&grid);
        let field = DistanceField::new(&grid);
        for _ in 0..1000 {
            let pose = random_pose(&mut rng, &grid);
            if collides(&grid, &squares, &fp, pose) {
                continue;
            }
            let cell = grid.world_to_cell(Vector2::new(pose.x, pose.y)).unwrap();
            let d = field.distance(cell).unwrap();
            assert!(d > closed_below, "{pose:?}: field {d} in a closed cell");
            tight += usize::from(d < closed_below + 0.1);
        }
    }
    assert!(tight > 10, "only {tight} free poses near the bound");
}
