//! `serpd demo` end to end, as a new user runs it: the `serpd` binary starts `serp-sim` (found
//! next to it), drives the built-in corridor to its goal, and writes the JSON report and the
//! PNG of the run.

use serde_json::Value;
use serp_tests::demo::{demo, tail};
use serp_tests::free_udp_ports;
use std::path::PathBuf;

/// The demo's `--timeout` here [s] (its default): the corridor takes ≈ 20 s, and up to a
/// minute more if the robot stalls (under load, now and then, before the 1.2 m door) and
/// ASE repairs it (each epoch: a 5 s stall window, a 1 m reverse, the approach again).
const TIMEOUT: f64 = 90.0;

fn report_path(dir: &tempfile::TempDir) -> PathBuf {
    dir.path().join("out").join("demo-report.json")
}

#[test]
fn the_demo_drives_the_corridor_to_its_goal_and_writes_a_report_and_a_plot() {
    let dir = tempfile::tempdir().expect("temp dir");
    let report = report_path(&dir);
    // A free port for the operator link: nothing listens, as on a machine without a GCS.
    let gcs = format!("udpout:127.0.0.1:{}", free_udp_ports(1)[0]);
    let (out, took) = demo(&["--gcs", &gcs, "--timeout", &TIMEOUT.to_string()], &report);
    let (stdout, stderr) = (tail(&out.stdout), tail(&out.stderr));
    let context = format!("stdout:\n{stdout}\nstderr:\n{stderr}");
    assert_eq!(out.status.code(), Some(0), "{context}");
    assert!(took < TIMEOUT + 10.0, "took {took:.1} s\n{context}");

    let text = std::fs::read_to_string(&report).unwrap_or_else(|e| panic!("{e}\n{context}"));
    let r: Value = serde_json::from_str(&text).expect("the report is JSON");
    assert_eq!(r["reached"], true, "{r}");
    assert_eq!(r["collided"], false, "{r}");
    assert_eq!(r["transport"], "udp", "this machine has no vcan0: {r}");
    assert_eq!(r["scenario"]["name"], "corridor", "{r}");
    let time = r["time_to_goal_s"].as_f64().unwrap_or(f64::NAN);
    assert!(time > 0.0 && time < TIMEOUT, "time to goal {time}: {r}");
    let driven = r["path_length_m"].as_f64().unwrap_or(f64::NAN);
    let events = r["events"].to_string();
    // Each retry's reverse adds its way back and forth (ASE_BACKUP_DIST = 1 m).
    let reverses = events.matches("ASE retry after reversing").count() as f64;
    assert!(
        (14.0..20.0 + 2.0 * reverses).contains(&driven),
        "15 m from start to goal, {reverses} reverses: {r}"
    );
    assert!(r["min_clearance_m"].as_f64() > Some(0.0), "{r}");
    assert!(r["daemon"]["ticks"].as_u64() > Some(500), "{r}");
    assert!(events.contains("goal reached"), "{r}");

    let png = std::fs::read(report.with_extension("png")).expect("the PNG next to the report");
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "PNG signature");
    assert!(png.len() > 4096, "{} bytes", png.len());

    let lines = stdout.lines().filter(|l| l.contains(" m/s ")).count();
    assert!(lines as f64 >= time - 2.0, "one line a second:\n{stdout}");
    assert!(stdout.contains("event [info] goal reached"), "{stdout}");
}

#[test]
fn a_missing_scenario_file_is_a_usage_error_that_names_it() {
    let dir = tempfile::tempdir().expect("temp dir");
    let missing = dir.path().join("no-such-scenario.toml");
    let missing = missing.to_str().expect("UTF-8 temp path");
    let (out, _) = demo(&["--scenario", missing], &report_path(&dir));
    let stderr = tail(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains(missing), "{stderr}");
    assert!(
        !report_path(&dir).exists(),
        "no report for a run that never started"
    );
}
