//! Closed-loop acceptance tests: the MPC drives the exact nonlinear model through obstacle
//! courses, seeing only points within 10 m; collision is checked independently with parry2d.
//! Paths are coarse polylines, as a grid planner would give: they keep a point robot off the
//! obstacles but leave the footprint, the kinematics and the clearance to the MPC.

mod common;
#[path = "support/xorshift.rs"]
mod xorshift;

use common::*;
use xorshift::XorShift;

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

/// Runs a scene whose straight reference path runs into an obstacle: the robot must leave
/// the path, pass beside it without contact and reach the goal within the scene's step cap
/// (which bounds the time: a stall before the obstacle ends the run unreached).
fn drives_past(name: &str, text: &str) {
    let s = serp_core::scene::parse(text).unwrap();
    let w = World {
        points: s.obstacles.clone(),
    };
    let summary = assert_drives(&s, &w);
    eprintln!(
        "{name}: {} steps, min clearance {:.3} m",
        summary.steps, summary.min_clearance
    );
    assert_eq!(summary.failed_ticks, 0, "{name}: {summary:?}");
}

// The reference runs into the obstacle: the MPC's detour (core/src/mpc/detour.rs) must take
// it round on the side with room, and the clearance constraint keep the footprint off it.
macro_rules! overlap_scene {
    ($($test:ident => $file:literal,)*) => {$(
        #[test]
        fn $test() {
            drives_past($file, include_str!(concat!("../scenes/", $file)));
        }
    )*};
}

overlap_scene! {
    hunter_passes_a_box_0_1_m_into_its_path => "overlap_hunter_10.json",
    hunter_passes_a_box_0_2_m_into_its_path => "overlap_hunter_20.json",
    hunter_passes_a_box_0_3_m_into_its_path => "overlap_hunter_30.json",
    diff_drive_passes_a_box_0_1_m_into_its_path => "overlap_diff_10.json",
    diff_drive_passes_a_box_0_2_m_into_its_path => "overlap_diff_20.json",
    diff_drive_passes_a_box_0_3_m_into_its_path => "overlap_diff_30.json",
    hunter_slaloms_through_posts_on_its_path => "slalom_hunter.json",
    diff_drive_crosses_a_field_of_thin_posts => "post_field_diff.json",
}

/// Random overlap scenes: a straight reference in a random direction, a box or a round post
/// of random size reaching 2–30 cm into the footprint swept along it from a random side, and a
/// wall on the other side leaving a gap 0.3–1.2 m wider than the robot (at least 0.15 m each
/// side, d_min = 0.1 m). Returns the lines of the scenes passed untouched and of those not.
fn random_overlaps(seed: u64, count: usize) -> (Vec<String>, Vec<String>) {
    let mut rng = XorShift(seed);
    let (mut passed, mut failed) = (Vec::new(), Vec::new());
    for n in 0..count {
        let (robot, name) = if n % 2 == 0 {
            (hunter(), "hunter")
        } else {
            (diff_drive(), "diff")
        };
        let half = 0.5 * width(&robot);
        let side = if rng.below(2) == 0 { 1.0 } else { -1.0 };
        let depth = rng.uniform(0.02, 0.3);
        let x0 = rng.uniform(3.5, 7.0);
        let edge = side * (half - depth);
        let mut w = World::default();
        let kind = if rng.below(2) == 0 {
            let (along, across) = (rng.uniform(0.3, 1.5), rng.uniform(0.3, 1.0));
            let far = edge + side * across;
            w.rect((x0, edge.min(far)), (x0 + along, edge.max(far)));
            format!("box {along:.2}×{across:.2}")
        } else {
            let r = rng.uniform(0.05, 0.3);
            post(&mut w, (x0, edge + side * r), r);
            format!("post r {r:.2}")
        };
        let gap = 2.0 * half + rng.uniform(0.3, 1.2);
        let wall_y = edge - side * gap;
        w.wall((-2.0, wall_y), (14.0, wall_y));
        let heading = rng.uniform(-std::f64::consts::PI, std::f64::consts::PI);
        let w = rotated(&w, heading);
        let end = (12.0 * heading.cos(), 12.0 * heading.sin());
        let s = scenario(
            robot,
            &w,
            &[(0.0, 0.0), end],
            (0.0, 0.0, heading),
            (end.0, end.1, heading),
        );
        let line =
            format!("#{n} {name} {kind} {depth:.2} m in, gap {gap:.2} m, heading {heading:.2}");
        match std::panic::catch_unwind(|| assert_drives(&s, &w)) {
            Ok(summary) if summary.failed_ticks == 0 => passed.push(format!(
                "{line}: {} steps, clearance {:.3} m",
                summary.steps, summary.min_clearance
            )),
            Ok(summary) => failed.push(format!("{line}: {summary:?}")),
            Err(_) => failed.push(line),
        }
    }
    eprintln!(
        "passed:\n{}\nfailed:\n{}",
        passed.join("\n"),
        failed.join("\n")
    );
    (passed, failed)
}

/// The split the detour's constants were chosen on: every scene is passed.
#[test]
fn random_overlaps_tuning_split_are_all_passed() {
    let (_, failed) = random_overlaps(0x1234_5678_9abc, 24);
    assert!(failed.is_empty(), "{failed:#?}");
}

/// A split no constant was chosen on (run once the detour was final): 23 of 24 were passed
/// then (a diff-drive robot in a gap 0.33 m wider than itself stopped); fewer than 22 means
/// the detour got worse.
#[test]
fn random_overlaps_held_out_split_are_nearly_all_passed() {
    let (passed, failed) = random_overlaps(0x0dd_ba11_2026, 24);
    assert!(passed.len() >= 22, "{failed:#?}");
}

/// Width of the robot's footprint [m].
fn width(robot: &serp_core::mpc::RobotModel) -> f64 {
    let ys = robot.footprint.vertices().iter().map(|v| v.y);
    ys.clone().fold(f64::MIN, f64::max) - ys.fold(f64::MAX, f64::min)
}

/// Adds the outline of a round post, points 5 cm apart.
fn post(w: &mut World, centre: (f64, f64), r: f64) {
    let n = ((std::f64::consts::TAU * r / 0.05).ceil() as usize).max(8);
    for i in 0..n {
        let a = std::f64::consts::TAU * i as f64 / n as f64;
        w.points.push(nalgebra::Vector2::new(
            centre.0 + r * a.cos(),
            centre.1 + r * a.sin(),
        ));
    }
}

/// `w` turned by `angle` [rad] about the origin.
fn rotated(w: &World, angle: f64) -> World {
    let rotation = nalgebra::Rotation2::new(angle);
    World {
        points: w.points.iter().map(|p| rotation * p).collect(),
    }
}
