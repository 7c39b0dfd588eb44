//! Closed-loop acceptance tests: the MPC drives the exact nonlinear model through obstacle
//! courses, seeing only points within 10 m; collision is checked independently with parry2d.
//! Paths are coarse polylines, as a grid planner would give: they keep a point robot off the
//! obstacles but leave the footprint, the kinematics and the clearance to the MPC.

mod common;

use common::*;

#[test]
fn hunter_corridor_with_staggered_boxes() {
    let mut w = World::default();
    w.wall((-1.0, -1.25), (22.0, -1.25));
    w.wall((-1.0, 1.25), (22.0, 1.25));
    w.rect((4.0, 0.2), (5.0, 1.25));
    w.rect((8.0, -1.25), (9.0, -0.2));
    w.rect((12.0, 0.2), (13.0, 1.25));
    let path = [
        (0.0, 0.0),
        (3.0, -0.55),
        (6.0, -0.55),
        (7.0, 0.55),
        (10.0, 0.55),
        (11.0, -0.55),
        (14.0, -0.55),
        (15.0, 0.0),
        (20.0, 0.0),
    ];
    let s = hunter_scenario(&w, &path, (0.0, 0.0, 0.0), (20.0, 0.0, 0.0));
    assert_drives(&s, &w);
}

#[test]
fn hunter_l_turn_with_a_box_at_the_corner() {
    let mut w = World::default();
    // Corridor 2.4 m wide along +x to x = 8, then up along +y.
    w.wall((-1.0, -1.2), (9.2, -1.2));
    w.wall((9.2, -1.2), (9.2, 10.0));
    w.wall((-1.0, 1.2), (6.8, 1.2));
    w.wall((6.8, 1.2), (6.8, 10.0));
    w.rect((8.4, -1.2), (9.2, -0.4));
    let path = [(0.0, 0.0), (7.6, 0.0), (8.0, 0.6), (8.0, 9.0)];
    let s = hunter_scenario(
        &w,
        &path,
        (0.0, 0.0, 0.0),
        (8.0, 9.0, std::f64::consts::FRAC_PI_2),
    );
    assert_drives(&s, &w);
}

#[test]
fn hunter_through_a_1_3_m_gap() {
    let mut w = World::default();
    w.wall((5.0, -4.0), (5.0, -0.65));
    w.wall((5.0, 0.65), (5.0, 4.0));
    w.wall((5.0, -0.65), (5.3, -0.65));
    w.wall((5.0, 0.65), (5.3, 0.65));
    w.wall((5.3, -4.0), (5.3, -0.65));
    w.wall((5.3, 0.65), (5.3, 4.0));
    let path = [(0.0, 0.8), (3.0, 0.0), (10.0, 0.0)];
    let s = hunter_scenario(&w, &path, (0.0, 0.8, 0.0), (10.0, 0.0, 0.0));
    assert_drives(&s, &w);
}

#[test]
fn diff_drive_crosses_a_cluttered_field() {
    let mut w = World::default();
    let mut seed = 99u64;
    let mut placed = 0;
    while placed < 25 {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let x = 1.5 + (seed >> 40) as f64 / (1u64 << 24) as f64 * 9.0;
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let y = -3.0 + (seed >> 40) as f64 / (1u64 << 24) as f64 * 6.0;
        // Keep the straight line y = 0 free for a point robot, as a coarse planner would.
        if y.abs() < 0.45 {
            continue;
        }
        w.rect((x - 0.15, y - 0.15), (x + 0.15, y + 0.15));
        placed += 1;
    }
    let s = scenario(
        diff_drive(),
        &w,
        &[(0.0, 0.0), (12.0, 0.0)],
        (0.0, 0.0, 0.0),
        (12.0, 0.0, 0.0),
    );
    assert_drives(&s, &w);
}
