//! Runs the `closed_loop` and `ase_gradient` examples on the sample scenes and checks their
//! output format and exit codes, as the tools that consume them rely on.
//!
//! The examples are run through `cargo run` (cargo builds examples for `cargo test` only when
//! no test filter is given, so their binaries may be missing or stale otherwise), with
//! `--release` when this test is an optimised build — or straight from `$SERP_<NAME>_BIN`
//! when set (the test script points it at the examples its one workspace build made).

use serde_json::{Map, Value};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scene(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(name)
}

fn run_example(name: &str, args: &[&str]) -> Output {
    let prebuilt = std::env::var_os(format!("SERP_{}_BIN", name.to_uppercase()));
    let mut cmd = match prebuilt {
        Some(path) => Command::new(path),
        None => cargo_run(name),
    };
    let output = cmd.args(args).output();
    output.unwrap_or_else(|e| panic!("cannot start cargo for {name}: {e}"))
}

/// `cargo run --example name --` in this crate, in this test's profile.
fn cargo_run(name: &str) -> Command {
    let mut cmd = Command::new(env!("CARGO"));
    cmd.current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["run", "--quiet", "--example", name]);
    if !cfg!(debug_assertions) {
        cmd.arg("--release");
    }
    cmd.arg("--");
    cmd
}

fn stdout_lines(output: &Output) -> Vec<Value> {
    let text = String::from_utf8_lossy(&output.stdout);
    text.lines()
        .enumerate()
        .map(|(i, line)| {
            serde_json::from_str(line)
                .unwrap_or_else(|e| panic!("line {}: not JSON ({e}): {line}", i + 1))
        })
        .collect()
}

fn object<'a>(value: &'a Value, what: &str) -> &'a Map<String, Value> {
    value
        .as_object()
        .unwrap_or_else(|| panic!("{what} is not an object: {value}"))
}

fn keys(map: &Map<String, Value>) -> Vec<&str> {
    let mut keys: Vec<&str> = map.keys().map(String::as_str).collect();
    keys.sort_unstable();
    keys
}

fn finite(value: &Value, what: &str) -> f64 {
    let x = value
        .as_f64()
        .unwrap_or_else(|| panic!("{what} is not a number: {value}"));
    assert!(x.is_finite(), "{what} is not finite: {x}");
    x
}

fn numbers(value: &Value, len: usize, what: &str) {
    let items = value
        .as_array()
        .unwrap_or_else(|| panic!("{what} is not an array: {value}"));
    assert_eq!(items.len(), len, "{what}: {value}");
    for (i, x) in items.iter().enumerate() {
        finite(x, &format!("{what}[{i}]"));
    }
}

fn check_step(line: &Value, index: usize, dt: f64) {
    let step = object(line, &format!("step line {index}"));
    assert_eq!(
        keys(step),
        ["control", "detour", "solve_ms", "state", "t"],
        "{line}"
    );
    finite(&step["detour"], "detour");
    let t = finite(&step["t"], "t");
    assert!(
        (t - index as f64 * dt).abs() < 1e-9,
        "step {index} at t = {t}"
    );
    numbers(&step["state"], 3, "state");
    numbers(&step["control"], 2, "control");
    assert!(finite(&step["solve_ms"], "solve_ms") >= 0.0);
}

fn check_summary(line: &Value, steps: usize) {
    let outer = object(line, "last line");
    assert_eq!(
        keys(outer),
        ["summary"],
        "the summary must come last: {line}"
    );
    let s = object(&outer["summary"], "summary");
    for key in ["reached", "collided"] {
        assert!(s.get(key).is_some_and(Value::is_boolean), "{key}: {line}");
    }
    assert_eq!(s.get("steps").and_then(Value::as_u64), Some(steps as u64));
    finite(&s["min_clearance"], "min_clearance");
    assert!(finite(&s["path_length"], "path_length") >= 0.0);
    let timing = object(&s["solve_ms"], "summary.solve_ms");
    for key in ["median", "p99", "max"] {
        finite(&timing[key], key);
    }
    assert!(timing["median"].as_f64() <= timing["max"].as_f64());
}

fn check_closed_loop(scene_file: &str, dt: f64) {
    let out = run_example("closed_loop", &[scene(scene_file).to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{scene_file}: {stderr}");
    let lines = stdout_lines(&out);
    let (summary, steps) = lines.split_last().expect("closed_loop printed nothing");
    assert!(!steps.is_empty(), "{scene_file}: no step lines");
    for (i, line) in steps.iter().enumerate() {
        check_step(line, i, dt);
    }
    check_summary(summary, steps.len());
}

#[test]
fn closed_loop_prints_one_line_per_step_then_the_summary() {
    check_closed_loop("corridor_hunter.json", 0.1);
    check_closed_loop("field_diff.json", 0.1);
}

fn gradient(args: &[&str]) -> Map<String, Value> {
    let out = run_example("ase_gradient", args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{args:?}: {stderr}");
    let lines = stdout_lines(&out);
    assert_eq!(lines.len(), 1, "one line expected: {lines:?}");
    let top = object(&lines[0], "output").clone();
    assert_eq!(keys(&top), ["grad", "loss"]);
    finite(&top["loss"], "loss");
    let grad = object(&top["grad"], "grad");
    assert_eq!(keys(grad), ["d_max", "d_min", "eta", "p_v", "q_s"]);
    for (key, value) in grad {
        finite(value, key);
    }
    top
}

#[test]
fn ase_gradient_prints_finite_loss_and_gradient() {
    for file in ["corridor_hunter.json", "field_diff.json"] {
        gradient(&[scene(file).to_str().unwrap()]);
    }
}

#[test]
fn ase_gradient_flags_override_the_scene() {
    let file = scene("field_diff.json");
    let file = file.to_str().unwrap();
    let base = gradient(&[file]);
    let changed = gradient(&[
        file, "--eta", "0", "--q_s", "5", "--p_v", "2", "--d_max", "0.5",
    ]);
    assert_ne!(base["loss"], changed["loss"], "flags had no effect");
    let out = run_example("ase_gradient", &[file, "--eta", "1e9"]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("--eta: 1e9 is outside [0, 100]"),
        "{stderr}"
    );
    let out = run_example("ase_gradient", &[file, "--rho", "1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--rho"));
}

/// Writes the corridor scene with one change to a file of its own.
fn broken_scene(name: &str, edit: impl FnOnce(&mut Value)) -> PathBuf {
    let text = std::fs::read_to_string(scene("corridor_hunter.json")).expect("sample scene");
    let mut value: Value = serde_json::from_str(&text).expect("sample scene is JSON");
    edit(&mut value);
    let path = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    std::fs::write(&path, value.to_string()).expect("write temporary scene");
    path
}

fn assert_rejected(example: &str, path: &Path, field: &str) {
    let out = run_example(example, &[path.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{example}: {stderr}");
    assert!(
        stderr.contains(field),
        "{example}: `{field}` not named in: {stderr}"
    );
    assert!(
        out.stdout.is_empty(),
        "{example} printed output for a bad scene"
    );
}

#[test]
fn malformed_scenes_exit_2_naming_the_field() {
    let no_wheelbase = broken_scene("no_wheelbase.json", |s| {
        s["robot"].as_object_mut().unwrap().remove("wheelbase");
    });
    let bad_point = broken_scene("bad_point.json", |s| s["obstacles"][3] = "near".into());
    let bad_type = broken_scene("bad_type.json", |s| s["dt"] = "fast".into());
    for example in ["closed_loop", "ase_gradient"] {
        assert_rejected(
            example,
            &no_wheelbase,
            "robot.wheelbase: missing for ackermann",
        );
        assert_rejected(example, &bad_point, "obstacles[3]");
        assert_rejected(example, &bad_type, "dt: invalid type");
        assert_rejected(
            example,
            Path::new("no/such/scene.json"),
            "no/such/scene.json",
        );
    }
}
