//! What `serp-experiments barn` writes into its output folder:
//!
//! - `results.txt`: one `world success collided timeout time_s metric` line per run (the
//!   format of the published DWA runs; metric = the run's score), after a `#` header;
//! - `traj/world_<n>_<run>.txt`: `t x y theta` per line [s, m, m, rad], at 25 Hz;
//! - `summary.md` and `summary.json`: mean score, success, collision and timeout rates over
//!   every world run and over the test worlds among them, next to DWA's;
//! - `barn.png` ([`super::plot`]).

use super::Benchmark;
use super::plot;
use super::runs::{Results, Side};
use super::score::Summary;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

/// File names inside the output folder.
pub const RESULTS: &str = "results.txt";
/// See [`RESULTS`].
pub const TRAJECTORIES: &str = "traj";
/// See [`RESULTS`].
pub const MARKDOWN: &str = "summary.md";
/// See [`RESULTS`].
pub const JSON: &str = "summary.json";
/// See [`RESULTS`].
pub const PLOT: &str = "barn.png";

/// Writes every output of `results` into `dir` (created if missing); returns the markdown.
pub fn write(results: &Results, bench: &Benchmark, dir: &Path) -> Result<String, String> {
    let at = |name: &str| dir.join(name);
    std::fs::create_dir_all(at(TRAJECTORIES)).map_err(io(&at(TRAJECTORIES)))?;
    std::fs::write(at(RESULTS), results_text(results)).map_err(io(&at(RESULTS)))?;
    for o in &results.outcomes {
        let path = at(TRAJECTORIES).join(format!("world_{}_{}.txt", o.run.world, o.index));
        write_trajectory(&path, &o.trajectory).map_err(io(&path))?;
    }
    let md = markdown(results);
    std::fs::write(at(MARKDOWN), &md).map_err(io(&at(MARKDOWN)))?;
    let json = serde_json::to_string_pretty(results).map_err(|e| format!("{JSON}: {e}"))?;
    std::fs::write(at(JSON), json).map_err(io(&at(JSON)))?;
    plot::write(results, bench, &at(PLOT)).map_err(|e| format!("{}: {e}", at(PLOT).display()))?;
    Ok(md)
}

/// An I/O error's message naming `path`.
fn io(path: &Path) -> impl Fn(std::io::Error) -> String + '_ {
    move |e| format!("{}: {e}", path.display())
}

/// `results.txt`: the header, then one line per run.
pub fn results_text(results: &Results) -> String {
    let mut text = String::from(
        "# serp-experiments barn: world success collided timeout time_s metric (metric = score)\n",
    );
    for run in results.lines() {
        let _ = writeln!(text, "{run}");
    }
    text
}

fn write_trajectory(path: &Path, points: &[[f64; 4]]) -> std::io::Result<()> {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    for [t, x, y, theta] in points {
        writeln!(out, "{t:.3} {x:.4} {y:.4} {theta:.4}")?;
    }
    out.flush()
}

fn percent(x: f64) -> String {
    format!("{:.1} %", 100.0 * x)
}

/// One table row: `label`, then the summary's figures (dashes for none).
fn row(md: &mut String, label: &str, s: Option<&Summary>) {
    let _ = match s {
        Some(s) => writeln!(
            md,
            "| {label} | {} | {:.4} | {} | {} | {} |",
            s.runs,
            s.score,
            percent(s.success),
            percent(s.collision),
            percent(s.timeout)
        ),
        None => writeln!(md, "| {label} | 0 | — | — | — | — |"),
    };
}

fn table(md: &mut String, title: &str, side: &Side) {
    let _ = writeln!(md, "### {title}\n");
    let _ = writeln!(
        md,
        "| method | runs | score | success | collision | timeout |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    row(md, "serp (MPC + Hybrid-A* + ASE)", side.serp.as_ref());
    row(md, "DWA (published runs)", side.dwa.as_ref());
    md.push('\n');
}

/// The markdown summary.
pub fn markdown(r: &Results) -> String {
    let mut md = String::from("# BARN\n\n");
    let test = r
        .worlds
        .iter()
        .filter(|&&w| super::score::is_test_world(w))
        .count();
    let _ = writeln!(
        md,
        "{} worlds ({test} of them test worlds), {} run(s) each, seed {}, {} jobs, {:.0} s wall.\n",
        r.worlds.len(),
        r.runs,
        r.seed,
        r.jobs,
        r.wall_s
    );
    table(&mut md, "All worlds run", &r.all);
    table(&mut md, "Test worlds (0, 6, …, 294) among them", &r.test);
    let (failures, epochs, verified) = r.outcomes.iter().fold((0, 0, 0), |(f, e, v), o| {
        (f + o.ase.failures, e + o.ase.epochs, v + o.ase.verified)
    });
    let gave_up = r.outcomes.iter().filter(|o| o.gave_up.is_some()).count();
    let _ = writeln!(
        md,
        "ASE: {failures} failures, {epochs} epochs, {verified} episodes verified; the stack gave up in {gave_up} run(s) (counted as timeouts).\n"
    );
    let failed: Vec<String> = r
        .outcomes
        .iter()
        .filter(|o| !o.run.success)
        .map(|o| format!("{}/{}", o.run.world, o.index))
        .collect();
    if !failed.is_empty() {
        let _ = writeln!(md, "Failed runs (world/run): {}.\n", failed.join(", "));
    }
    md
}
