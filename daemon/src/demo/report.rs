//! What the demo tells: the banner before the run, the summary after it, and the JSON report
//! with the PNG of the run next to it.

use super::events::EventRecord;
use super::plot::plot;
use super::setup::Setup;
use super::track::Tracker;
use super::wiring::Wires;
use super::{DemoError, Outcome, say};
use crate::dump::write_atomic;
use crate::perception_feed::FeedCounters;
use crate::state::Status;
use serde::Serialize;
use std::fmt;
use std::path::{Path, PathBuf};
use tracing::info;

/// Creates the report's directory; returns the plot's path (the report's, with `.png`).
pub(super) fn prepare_report(report: &Path) -> Result<PathBuf, DemoError> {
    let plot = report.with_extension("png");
    if plot == report {
        return Err(DemoError::Usage(format!(
            "--report {}: the plot goes there; name the report *.json",
            report.display()
        )));
    }
    match report.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) => std::fs::create_dir_all(dir)
            .map(|()| plot)
            .map_err(|e| DemoError::Usage(format!("--report {}: {e}", report.display()))),
        None => Ok(plot),
    }
}

pub(super) fn banner(setup: &Setup, wires: &Wires, gcs: &str) {
    let name = &setup.scenario.name;
    say(format_args!(
        "serpd demo: scenario {name:?} from {}",
        setup.file
    ));
    let bus = wires.describe_bus();
    info!(transport = wires.transport(), "CAN bus: {bus}");
    say(format_args!(
        "CAN bus: {bus}; perception feed {} -> {}",
        wires.feed_sim, wires.feed_daemon
    ));
    say(format_args!(
        "operator link: {gcs} (a ground station there can watch and kill)"
    ));
    match setup.goal {
        Some(g) => say(format_args!("goal: ({:.2}, {:.2}) m", g.x, g.y)),
        None => say(format_args!(
            "goal: none yet; send one over MAVLink (SET_POSITION_TARGET_LOCAL_NED)"
        )),
    }
}

pub(super) fn summary(report: &Report, path: &Path, plot: &Path) {
    let time = report
        .time_to_goal_s
        .map_or(String::new(), |t| format!(" in {t:.1} s"));
    let clearance = report
        .min_clearance_m
        .map_or(String::new(), |c| format!(", min clearance {c:.2} m"));
    let collided = if report.collided {
        "collided"
    } else {
        "no collision"
    };
    say(format_args!(
        "result: {}{time}; {:.1} m driven{clearance}; {collided}",
        report.outcome, report.path_length_m
    ));
    say(format_args!(
        "wrote {} and {}",
        path.display(),
        plot.display()
    ));
}

/// `demo-report.json`.
#[derive(Debug, Serialize)]
pub(super) struct Report {
    scenario: ScenarioInfo,
    /// CAN transport: `udp` or `vcan0`.
    transport: &'static str,
    /// [x, y] [m]; `null` if no goal was ever set.
    goal: Option<[f64; 2]>,
    /// How the run ended ([`Outcome`]'s text).
    outcome: String,
    /// Judged on serp-sim's ground truth (see `Tracker::at_goal`).
    reached: bool,
    collided: bool,
    /// From the daemon taking the goal to the vehicle standing at it [s].
    #[serde(skip_serializing_if = "Option::is_none")]
    time_to_goal_s: Option<f64>,
    /// Sim time at the end [s].
    duration_s: f64,
    /// Driven, from the ground truth [m].
    path_length_m: f64,
    /// Closest approach of the footprint to the world [m].
    #[serde(skip_serializing_if = "Option::is_none")]
    min_clearance_m: Option<f64>,
    /// Ground truth at the end: x, y [m], θ [rad].
    final_pose: Option<[f64; 3]>,
    daemon: DaemonFigures,
    events: Vec<EventRecord>,
    /// The PNG of the run.
    plot: String,
}

#[derive(Debug, Serialize)]
struct ScenarioInfo {
    name: String,
    file: String,
}

/// The daemon's status figures at the end.
#[derive(Debug, Serialize)]
struct DaemonFigures {
    ticks: u64,
    overruns: u64,
    failed_solves: u64,
    /// Ticks whose command the motion guard refused (a stop was sent instead).
    guard_stops: u64,
    tick_p99_ms: f64,
    jitter_p99_ms: f64,
    /// The perception feed's datagrams: received, and dropped as foreign, malformed or out
    /// of sequence.
    perception: FeedCounters,
}

impl Report {
    pub(super) fn new(
        setup: &Setup,
        wires: &Wires,
        tracker: &Tracker,
        outcome: &Outcome,
        (status, perception): (&Status, FeedCounters),
        plot: &Path,
    ) -> Report {
        Report {
            scenario: ScenarioInfo {
                name: setup.scenario.name.clone(),
                file: setup.file.clone(),
            },
            transport: wires.transport(),
            goal: tracker.goal.map(|g| [g.x, g.y]),
            outcome: outcome.to_string(),
            reached: *outcome == Outcome::Reached,
            collided: tracker.last.is_some_and(|l| l.collided),
            time_to_goal_s: tracker.time_to_goal().map(milli),
            duration_s: milli(tracker.last.map_or(0.0, |l| l.t)),
            path_length_m: milli(tracker.path_length),
            min_clearance_m: tracker.min_clearance().map(milli),
            final_pose: tracker.last.map(|l| l.pose.map(milli)),
            daemon: DaemonFigures {
                ticks: status.ticks,
                overruns: status.overruns,
                failed_solves: status.failed_solves,
                guard_stops: status.guard_stops,
                tick_p99_ms: milli(status.tick_p99_ms),
                jitter_p99_ms: milli(status.late_p99_ms),
                perception,
            },
            events: tracker.events.clone(),
            plot: plot.display().to_string(),
        }
    }
}

/// `v` rounded to 3 decimals: ms and mm are all a report's reader needs.
pub(super) fn milli(v: f64) -> f64 {
    (v * 1e3).round() / 1e3
}

pub(super) fn write_outputs(
    path: &Path,
    plot_path: &Path,
    report: &Report,
    tracker: &Tracker,
) -> Result<(), DemoError> {
    let failed = |e: &dyn fmt::Display| DemoError::Report(e.to_string());
    let json = serde_json::to_vec_pretty(report).map_err(|e| failed(&e))?;
    write_atomic(path, &json).map_err(|e| failed(&e))?;
    let png = plot(tracker, report.collided).map_err(|e| failed(&e))?;
    write_atomic(plot_path, &png).map_err(|e| failed(&e))
}
