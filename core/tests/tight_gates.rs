//! ASE at gates a few centimetres wider than a Hunter 2.0 plus 2·d_min: a frame across a
//! corridor whose opening is 0.95–1.0 m (the robot is 0.745 m wide, d_min 0.1 m), the path
//! 0 or 2 cm off the opening's centre, every wall point shifted by up to ±1.5 cm (a lidar's
//! noise). With the table's defaults (η = 1) the clearance reward turns the plan's last steps
//! across the gap and the robot stalls turned in front of it; ASE (AD + the offline advisor,
//! each retry from the start, verified by driving on) must get it through.
//!
//! The advisor's stall test (wedged below 1.5·d_min) was chosen on a probe of these widths
//! and offsets with other noise draws. Here the noise seeds 1–3 are the split looked at while
//! the bound below was set; seeds 4–6 are held out (run once, after) and reported beside.

mod common;
#[path = "support/xorshift.rs"]
#[allow(dead_code)] // `below` serves the grid planner tests
mod xorshift;

use common::*;
use serp_core::ase::{
    AseSettings, FailureDetector, FailureThresholds, OfflineAdvisor, Tunables, episode,
};
use serp_core::closed_loop::Scenario;
use serp_core::sensitivity::LossWeights;
use xorshift::XorShift;

/// Openings of the gate [m].
const WIDTHS: [f64; 3] = [1.0, 0.97, 0.95];
/// How far the path runs beside the opening's centre [m].
const OFFSETS: [f64; 2] = [0.0, 0.02];
/// Largest shift of a wall point along each axis [m].
const NOISE: f64 = 0.015;

/// A 2.4 m corridor along +x with a frame across it at x = 6 m leaving a centred opening of
/// `width` [m]; every point shifted by a uniform ±[`NOISE`] in x and y (seeded).
fn gate(width: f64, seed: u64) -> World {
    let mut w = World::default();
    w.wall((-1.0, -1.2), (14.0, -1.2));
    w.wall((-1.0, 1.2), (14.0, 1.2));
    w.wall((6.0, -1.2), (6.0, -width / 2.0));
    w.wall((6.0, width / 2.0), (6.0, 1.2));
    let mut rng = XorShift(seed);
    for p in &mut w.points {
        p.x += rng.uniform(-NOISE, NOISE);
        p.y += rng.uniform(-NOISE, NOISE);
    }
    w
}

/// The Hunter from x = 1 m to 11 m along y = `offset`, at 0.8 m/s (serpd's cruise speed).
fn scenario(w: &World, offset: f64) -> Scenario {
    let path = [(1.0, offset), (11.0, offset)];
    let mut s = hunter_scenario(w, &path, (1.0, 0.0, 0.0), (11.0, 0.0, 0.0));
    s.ref_speed = 0.8;
    s
}

/// What the cases of one split gave: passed with P⁽⁰⁾, passed after ASE, epochs used.
#[derive(Debug, Default)]
struct Tally {
    cases: usize,
    frozen: usize,
    verified: usize,
    epochs: Vec<usize>,
}

/// Runs every gate of `seeds` from the table defaults with ASE's default settings.
fn run(seeds: &[u64]) -> Tally {
    let thresholds = FailureThresholds {
        goal_time: 30.0,
        ..FailureThresholds::default()
    };
    let mut detector = FailureDetector::new(thresholds, 50).unwrap();
    let mut tally = Tally::default();
    for &seed in seeds {
        for width in WIDTHS {
            for offset in OFFSETS {
                let s = scenario(&gate(width, seed), offset);
                let episode = episode::run_episode(
                    &s,
                    Tunables::of(&s.params),
                    LossWeights::default(),
                    AseSettings::default(),
                    &mut detector,
                    &OfflineAdvisor,
                )
                .unwrap();
                let verified = episode.verified.is_some();
                eprintln!(
                    "gate {width} m, path {offset} m off, seed {seed}: first {}, verified \
                     {verified} after {} epochs",
                    episode.first.verified(),
                    episode.epochs()
                );
                tally.cases += 1;
                tally.frozen += usize::from(episode.first.verified());
                tally.verified += usize::from(verified);
                if verified {
                    tally.epochs.push(episode.epochs());
                }
            }
        }
    }
    tally
}

#[test]
fn ase_gets_a_hunter_through_gates_barely_wider_than_d_min_allows() {
    let tuning = run(&[1, 2, 3]);
    let held_out = run(&[4, 5, 6]);
    eprintln!("tuning split: {tuning:?}\nheld-out split: {held_out:?}");
    for (name, t) in [("tuning", &tuning), ("held-out", &held_out)] {
        assert!(
            t.frozen * 2 < t.cases,
            "{name}: the defaults should mostly stall here: {t:?}"
        );
        assert!(t.verified + 2 >= t.cases, "{name}: {t:?}");
        let mean = t.epochs.iter().sum::<usize>() as f64 / t.epochs.len().max(1) as f64;
        assert!(mean <= 5.0, "{name}: {mean} epochs on average: {t:?}");
    }
}
