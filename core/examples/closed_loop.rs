//! Drives the MPC in closed loop through a SCENE.json and prints the run as JSON lines.
//!
//! ```text
//! cargo run --release -p serp-core --example closed_loop -- SCENE.json
//! ```
//!
//! One line per step, `{"t":…, "state":[x,y,θ], "control":[v, δ or ω], "solve_ms":…}`, then
//! a final `{"summary":{"reached":…, "collided":…, "steps":…, "min_clearance":…,
//! "path_length":…, "solve_ms":{"median":…, "p99":…, "max":…}, "failed_ticks":…}}`.
//! Exit codes: 0 after a run (whatever its outcome), 1 if the run could not start or stdout
//! failed, 2 for a bad command line, an unreadable file or an invalid scene.

use serde::Serialize;
use serp_core::closed_loop::{self, StepRecord, Summary};
use serp_core::scene;
use std::io::{self, BufWriter, Write};
use std::process::ExitCode;

const USAGE: &str = "usage: closed_loop SCENE.json";

/// The last line of the output.
#[derive(Serialize)]
struct Final<'a> {
    summary: &'a Summary,
}

fn main() -> ExitCode {
    let path = match scene_path() {
        Ok(path) => path,
        Err(message) => return fail(&message, 2),
    };
    let scenario = match read_scene(&path) {
        Ok(s) => s,
        Err(message) => return fail(&message, 2),
    };
    match drive(&scenario) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => fail(&message, 1),
    }
}

/// The one positional argument.
fn scene_path() -> Result<String, String> {
    let mut args = std::env::args().skip(1);
    match (args.next(), args.next()) {
        (Some(path), None) if !path.starts_with('-') => Ok(path),
        _ => Err(USAGE.to_string()),
    }
}

/// Reads and parses the scene file; the message names the file.
fn read_scene(path: &str) -> Result<closed_loop::Scenario, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    scene::parse(&text).map_err(|e| format!("{path}: {e}"))
}

/// Runs the scenario, streaming one JSON line per step and the summary last.
fn drive(scenario: &closed_loop::Scenario) -> Result<(), String> {
    let mut out = BufWriter::new(io::stdout().lock());
    let mut write_error = None;
    let summary = closed_loop::run(scenario, |record: &StepRecord| {
        if write_error.is_none() {
            write_error = write_line(&mut out, record).err();
        }
    })
    .map_err(|e| format!("cannot run the scene: {e}"))?;
    if let Some(e) = write_error {
        return Err(format!("writing to stdout: {e}"));
    }
    write_line(&mut out, &Final { summary: &summary })
        .and_then(|()| out.flush())
        .map_err(|e| format!("writing to stdout: {e}"))
}

fn write_line(out: &mut impl Write, value: &impl Serialize) -> io::Result<()> {
    serde_json::to_writer(&mut *out, value)?;
    out.write_all(b"\n")
}

fn fail(message: &str, code: u8) -> ExitCode {
    eprintln!("closed_loop: {message}");
    ExitCode::from(code)
}
