//! Live parameters across a restart (`[params]`), with the whole daemon in this process
//! against serp-sim: a parameter set over the control socket and saved (`save_params`) is
//! in force after a restart; with `persist = true` it is saved without the command; a
//! damaged state file stops the start (exit code 2) naming the file and the line.
//!
//! The tests share a lock: each runs a real-time simulator and daemon.

#[path = "support/sim_rig.rs"]
mod sim_rig;

use serde_json::Value;
use serp_core::params::PlannerParams;
use serpd::config::{Config, ParamsConfig};
use serpd::control_socket::{self, Request};
use serpd::daemon::{Daemon, RunError};
use serpd::dump::{self, EndCheck};
use sim_rig::{checked, free_ports, sim_config, simulator};
use std::path::Path;
use std::time::Duration;
use tokio::sync::Mutex;
use tokio::time::{Instant, sleep};

static ONE_AT_A_TIME: Mutex<()> = Mutex::const_new(());

/// config/sim.toml on fresh ports, its control socket in `dir`, the parameters kept in
/// `state` (every change saved if `persist`).
fn config(dir: &Path, state: &Path, persist: bool) -> (Config, [std::net::SocketAddr; 5]) {
    let ports = free_ports::<5>();
    let mut config = sim_config(&ports, &dir.join("serpd.sock"));
    config.params = ParamsConfig {
        state_file: Some(state.to_path_buf()),
        persist,
    };
    (checked(config), ports)
}

/// Runs a daemon with `config` (and the simulator on `ports`) until `body`, given the
/// control socket, returns.
async fn life<F: Future<Output = ()>>(
    (config, ports): (Config, [std::net::SocketAddr; 5]),
    body: impl FnOnce(std::path::PathBuf) -> F,
) {
    let socket = config.control_socket.clone();
    let sim = simulator(&ports);
    let daemon = Daemon::start(config).await.unwrap();
    daemon.run_until(body(socket)).await.unwrap();
    sim.abort();
}

async fn ask(socket: &Path, request: Request) -> Value {
    control_socket::request(socket, &request).await.unwrap()
}

async fn eta(socket: &Path) -> f64 {
    ask(socket, Request::Params).await["params"]["eta"]
        .as_f64()
        .unwrap()
}

async fn set_eta(socket: &Path, value: f64) {
    let values = vec![("MPC_ETA".to_string(), value)];
    ask(socket, Request::SetParams { values }).await;
}

/// MPC_ETA of a daemon started again with its parameters kept in `state`.
async fn restarted_eta(dir: &Path, state: &Path) -> f64 {
    let mut seen = None;
    let seen_here = &mut seen;
    life(config(dir, state, false), |socket| async move {
        *seen_here = Some(eta(&socket).await);
    })
    .await;
    seen.unwrap()
}

/// The state file's values, checked as a start reads them.
fn saved_eta(state: &Path) -> f64 {
    let values = dump::load(state, &PlannerParams::default(), EndCheck::Required).unwrap();
    dump::apply(&PlannerParams::default(), &values).unwrap().eta
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_saved_parameter_is_in_force_after_a_restart() {
    let _one = ONE_AT_A_TIME.lock().await;
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("params.parm");
    let file = state.display().to_string();
    life(config(dir.path(), &state, false), |socket| async move {
        assert_eq!(eta(&socket).await, 1.0, "sim.toml's value");
        set_eta(&socket, 1.75).await;
        let saved = ask(&socket, Request::SaveParams).await;
        assert_eq!(saved["version"], 1, "{saved}");
        assert_eq!(saved["file"], file, "{saved}");
        let status = ask(&socket, Request::Status).await;
        assert_eq!(status["params_state"]["saves"], 1, "{status}");
        assert_eq!(status["params_state"]["persist"], false, "{status}");
        // Not persisting: a later change stays unsaved.
        set_eta(&socket, 1.5).await;
    })
    .await;
    assert_eq!(
        saved_eta(&state),
        1.75,
        "what was saved, not the later change"
    );
    assert_eq!(
        restarted_eta(dir.path(), &state).await,
        1.75,
        "restored over sim.toml's 1.0"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_persist_every_change_is_saved_without_the_command() {
    let _one = ONE_AT_A_TIME.lock().await;
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("params.parm");
    let watched = state.clone();
    life(config(dir.path(), &state, true), |socket| async move {
        set_eta(&socket, 2.25).await;
        let deadline = Instant::now() + Duration::from_secs(10);
        while !watched.exists() || saved_eta(&watched) != 2.25 {
            assert!(Instant::now() < deadline, "not saved within 10 s");
            sleep(Duration::from_millis(50)).await;
        }
        // Changed just before the stop: saved on the way out.
        set_eta(&socket, 2.5).await;
    })
    .await;
    assert_eq!(saved_eta(&state), 2.5);
    assert_eq!(restarted_eta(dir.path(), &state).await, 2.5);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_damaged_state_file_stops_the_start_naming_the_file_and_the_line() {
    let _one = ONE_AT_A_TIME.lock().await;
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("params.parm");
    let body = "MPC_ETA 2\nMPC_RHO 4";
    std::fs::write(&state, body).unwrap();
    let (config, _) = config(dir.path(), &state, false);
    let Err(e) = Daemon::start(config.clone()).await else {
        panic!("a state file cut short must stop the start");
    };
    assert!(matches!(e, RunError::State(_)), "{e}");
    assert_eq!(e.exit_code(), 2);
    let message = e.to_string();
    assert!(message.contains(&state.display().to_string()), "{message}");
    assert!(message.contains("no end line"), "{message}");
    let crc = crc32fast::hash(b"MPC_ETA 2\nMPC_RHO 1e9\n");
    std::fs::write(
        &state,
        format!("MPC_ETA 2\nMPC_RHO 1e9\n# end crc32 {crc:08x}\n"),
    )
    .unwrap();
    let Err(e) = Daemon::start(config).await else {
        panic!("an invalid value must stop the start");
    };
    assert!(e.to_string().contains("params.parm:2: MPC_RHO"), "{e}");
}
