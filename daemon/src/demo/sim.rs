//! serp-sim: where it is, the child process the demo runs, and its ground-truth lines.

use super::DemoError;
use super::wiring::Wires;
use crate::config::Config;
use crate::daemon::Daemon;
use crate::state::Goal;
use serde::Deserialize;
use serp_core::kinematics::Pose;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use tokio::io::{AsyncBufReadExt, BufReader, Lines};
use tokio::process::{Child, ChildStdout};

/// Period of serp-sim's ground-truth lines [s].
const STATE_PERIOD: &str = "0.1";

/// serp-sim: next to this executable, else on `PATH`.
pub(super) fn find_sim() -> Result<PathBuf, DemoError> {
    let name = format!("serp-sim{}", std::env::consts::EXE_SUFFIX);
    let exe = std::env::current_exe().ok();
    let beside = exe.as_deref().and_then(Path::parent).map(|d| d.join(&name));
    let path = std::env::var_os("PATH").unwrap_or_default();
    let on_path = std::env::split_paths(&path).map(|d| d.join(&name));
    beside
        .into_iter()
        .chain(on_path)
        .find(|p| p.is_file())
        .ok_or_else(|| {
            let dir = exe
                .as_deref()
                .and_then(Path::parent)
                .map_or("this executable's directory".into(), |d| {
                    d.display().to_string()
                });
            DemoError::Setup(format!(
                "serp-sim is not in {dir} nor on PATH: build both binaries with \
             `cargo build --release -p serp-sim -p serpd`, then run ./target/release/serpd demo"
            ))
        })
}

/// One ground-truth line of serp-sim (other fields are ignored).
#[derive(Clone, Copy, Debug, Deserialize)]
pub(super) struct Truth {
    /// Sim time [s].
    pub(super) t: f64,
    /// x, y [m], θ [rad].
    pub(super) pose: [f64; 3],
    /// [m/s].
    pub(super) speed: f64,
    pub(super) collided: bool,
}

impl Truth {
    pub(super) fn pose(&self) -> Pose {
        Pose::new(self.pose[0], self.pose[1], self.pose[2])
    }

    pub(super) fn distance_to(&self, goal: Goal) -> f64 {
        (self.pose[0] - goal.x).hypot(self.pose[1] - goal.y)
    }
}

/// serp-sim running as a child (killed when dropped), and its stdout.
pub(super) struct SimProcess {
    child: Child,
    lines: Lines<BufReader<ChildStdout>>,
}

impl SimProcess {
    pub(super) fn spawn(
        binary: &Path,
        scenario: &Path,
        wires: &Wires,
    ) -> Result<SimProcess, DemoError> {
        let mut command = tokio::process::Command::new(binary);
        command
            .arg("--scenario")
            .arg(scenario)
            .args(["--bus", &wires.sim_bus(), "--feed", &wires.sim_feed()])
            .args(["--state-period", STATE_PERIOD, "--no-stdin"])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .kill_on_drop(true);
        // Its own process group: Ctrl-C in the terminal reaches the demo only, which then
        // ends the run in order (base stopped, report written) and kills serp-sim itself.
        #[cfg(unix)]
        command.process_group(0);
        let mut child = command
            .spawn()
            .map_err(|e| DemoError::Setup(format!("cannot start {}: {e}", binary.display())))?;
        let stdout = child
            .stdout
            .take()
            .ok_or_else(|| DemoError::Setup("serp-sim's stdout is not piped".into()))?;
        Ok(SimProcess {
            child,
            lines: BufReader::new(stdout).lines(),
        })
    }

    /// Starts the daemon, unless serp-sim exits first.
    pub(super) async fn start_daemon(&mut self, config: Config) -> Result<Daemon, DemoError> {
        tokio::select! {
            started = Daemon::start(config) => started.map_err(DemoError::Daemon),
            status = self.child.wait() => Err(DemoError::Setup(format!(
                "serp-sim exited before the daemon was up ({}); its log above says why",
                status.map_or_else(|e| e.to_string(), |s| s.to_string())
            ))),
        }
    }

    /// The next ground-truth line; `None` once serp-sim's stdout has closed. Cancel-safe.
    pub(super) async fn next_truth(&mut self) -> Option<Truth> {
        loop {
            match self.lines.next_line().await {
                Ok(Some(line)) => {
                    if let Ok(truth) = serde_json::from_str(&line) {
                        return Some(truth);
                    }
                }
                Ok(None) | Err(_) => return None,
            }
        }
    }

    pub(super) async fn stop(mut self) {
        let _ = self.child.start_kill();
        let _ = self.child.wait().await;
    }
}
