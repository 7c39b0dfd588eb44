//! The footprint-aware navigation over the real processes: `serpd demo` (the `serpd` binary
//! running serp-sim) drives a Hunter 2.0 through the scenarios of `sim-hil/scenarios/` that
//! need its footprint and its reverse gear — an L-turn with a door, a gate that narrows on
//! the way, a slalom of posts on the straight line to the goal, a dead end to back out of, a
//! U-turn in a corridor, the paper's almost-closed 0.98 m door (Table III) — to the goal,
//! with no contact by the simulator's own geometry.

use serde_json::Value;
use serp_tests::demo::{demo, tail};
use serp_tests::{free_udp_ports, repo};
use std::f64::consts::{FRAC_PI_2, PI};

/// The demo's `--timeout` [s]: each of these runs is under a minute of sim time when it goes
/// well; the bound leaves room for ASE's repairs (each epoch 5 s of stall and a reverse).
const TIMEOUT: f64 = 150.0;

/// Largest difference between the final and the goal heading [rad]: serpd counts the goal
/// reached within 0.25 rad of its heading, or stopped at the path's end short of it (a car
/// cannot turn on the spot); the report's final pose is a few ticks later.
const HEADING_SLACK: f64 = 0.5;

/// What a run showed.
struct Run {
    report: Value,
    stdout: String,
    context: String,
}

/// Runs `scenario` (a file of `sim-hil/scenarios/`) to `goal` (x, y [m], yaw [rad]) and
/// checks it ended at the goal without a contact, facing the goal's way.
fn drive(scenario: &str, goal: [f64; 3]) -> Run {
    let dir = tempfile::tempdir().expect("temp dir");
    let report = dir.path().join("report.json");
    let file = repo().join("sim-hil/scenarios").join(scenario);
    let file = file.to_str().expect("UTF-8 path");
    let gcs = format!("udpout:127.0.0.1:{}", free_udp_ports(1)[0]);
    let [x, y, yaw] = goal.map(|v| v.to_string());
    let timeout = TIMEOUT.to_string();
    let args = [
        "--scenario",
        file,
        "--goal",
        &x,
        &y,
        &yaw,
        "--gcs",
        &gcs,
        "--timeout",
        &timeout,
    ];
    let (out, _) = demo(&args, &report);
    let (stdout, stderr) = (tail(&out.stdout), tail(&out.stderr));
    let context = format!("stdout:\n{stdout}\nstderr:\n{stderr}");
    let text = std::fs::read_to_string(&report).unwrap_or_else(|e| panic!("{e}\n{context}"));
    let r: Value = serde_json::from_str(&text).expect("the report is JSON");
    eprintln!(
        "{scenario}: reached {} in {} s, {} m driven, min clearance {} m, collided {}, final {}",
        r["reached"],
        r["time_to_goal_s"],
        r["path_length_m"],
        r["min_clearance_m"],
        r["collided"],
        r["final_pose"]
    );
    assert_eq!(r["collided"], false, "{r}\n{context}");
    assert_eq!(r["reached"], true, "{r}\n{context}");
    assert_eq!(out.status.code(), Some(0), "{context}");
    assert!(r["min_clearance_m"].as_f64() > Some(0.0), "{r}");
    let heading = r["final_pose"][2].as_f64().unwrap_or(f64::NAN);
    let off = (heading - goal[2] + PI).rem_euclid(2.0 * PI) - PI;
    assert!(off.abs() < HEADING_SLACK, "final heading {heading}: {r}");
    Run {
        report: r,
        stdout,
        context,
    }
}

/// Whether a once-a-second line of the run shows the robot driving in reverse.
fn reversed(stdout: &str) -> bool {
    stdout.lines().any(|l| {
        l.split_whitespace()
            .find_map(|w| w.strip_prefix("v="))
            .and_then(|v| v.parse::<f64>().ok())
            .is_some_and(|v| v < -0.1)
    })
}

#[test]
fn the_l_turn_goes_round_the_corner_and_through_the_door() {
    let run = drive("l_turn_door.toml", [6.6, 8.5, FRAC_PI_2]);
    let driven = run.report["path_length_m"].as_f64().unwrap_or(f64::NAN);
    assert!(driven > 12.0, "5.6 m, the corner, 7 m: {}", run.context);
}

#[test]
fn the_gate_is_passed_after_it_narrows() {
    drive("narrowing_gate.toml", [11.0, 0.0, 0.0]);
}

#[test]
fn the_slalom_weaves_past_every_post() {
    let run = drive("slalom.toml", [15.5, 0.0, 0.0]);
    // 14.5 m in a straight line, through all four posts; past them, at least ≈ 15 m.
    let driven = run.report["path_length_m"].as_f64().unwrap_or(f64::NAN);
    assert!(driven > 14.8, "{}", run.context);
}

#[test]
fn the_dead_end_is_backed_out_of() {
    let run = drive("dead_end.toml", [-3.0, 0.0, PI]);
    assert!(reversed(&run.stdout), "{}", run.context);
}

#[test]
fn the_u_turn_turns_round_in_the_corridor() {
    let run = drive("u_turn.toml", [3.0, 0.0, PI]);
    assert!(reversed(&run.stdout), "{}", run.context);
}

#[test]
fn the_almost_closed_door_of_table_iii_is_passed() {
    drive("almost_closed_door.toml", [6.5, 0.0, 0.0]);
}
