//! The local control socket: a Unix stream socket (mode 0600, so only serpd's user and root
//! can use it) through which `serpd status`, `serpd goal` and `serpd params dump|load|save` talk
//! to the running daemon.
//!
//! Protocol: one JSON request per line, one JSON reply per line.
//!
//! | request | reply |
//! |---|---|
//! | `{"cmd":"status"}` | `{"robot_id", "arming", "base", "status":{…}, "nav":{…}, "kill_latency_us":{…}, "operator_link":{…}, "ase":{last episode}, "task":{…}, "params_state":{…}, "events":[…], "perception":{…}}` |
//! | `{"cmd":"params"}` | `{"robot_id", "config_hash", "params":{key: value, …}, "ase_history":[episodes]}` |
//! | `{"cmd":"set_params","values":[["MPC_ETA", 1.5], …]}` | `{"ok":true}` — all or nothing |
//! | `{"cmd":"save_params"}` | `{"ok":true,"file":"…","version":N}` — the live parameters written to `[params] state_file` ([`crate::param_state`]) |
//! | `{"cmd":"goal","x":…,"y":…,"yaw":…}` | `{"ok":true,"id":n}` — refused unless armed and localised |
//! | `{"cmd":"nav","id":n}` (`id` optional: the newest goal) | `{"nav":{…} or null, "task":{…}}` — goal `n`'s outcome and the task |
//! | `{"cmd":"task","instruction":"…"}` | `{"ok":true,"session":"…"}` — GCOT plans it ([`crate::global_plan`]) |
//!
//! `status`'s `nav` (and `nav`'s) is the newest goal's outcome record ([`crate::nav_outcome`]),
//! `null` before the first goal: `{"state", "reason", "goal":{"x","y","yaw"}, "since_s", "id"}`
//! with `state` one of `pending`, `planning`, `driving` (in progress), `reached`, `refused`,
//! `abandoned`, `no_perception`, `no_pose`, `cancelled`; `reason` says why it did not end
//! reached (`"off the map"`, `"in an obstacle or too near one"`, `"no way through"`,
//! `"superseded by a newer goal"`, `"ASE exhausted"`, `"operator hold"`, …), else `null`;
//! `since_s` is the time in this state [s]; `id` the goal's number, as `goal` answered it.
//! The last 16 goals are kept; `nav` for an older one is an error.
//!
//! `status`'s `perception` counts the perception feed's datagrams: `received`, and the
//! dropped ones — `foreign` (not from `perception.source`), `malformed`, `out_of_sequence`
//! ([`crate::perception_feed`]).
//!
//! `status`'s `events` are the last 16 events, oldest first, as `{severity, text}` with the
//! whole text (a STATUSTEXT carries its first 50 bytes).
//!
//! `status`'s `params_state` is `null` without `[params] state_file`, else `{file, persist,
//! version, saves, last_error}`: the version last saved and how many saves were made.
//!
//! `status`'s `task` is the [`TaskReport`](crate::global_plan::TaskReport): `instruction`,
//! `session`, `state` (`idle`, `planning`, `driving`, `done`, `failed`, `cancelled`), `step`
//! of `steps`, `target`, `goal`, `plan_text`, `replans` and `last_error`.
//!
//! Every failure is `{"error": "…"}`; a malformed line gets one too and the connection stays
//! usable. Lines longer than [`MAX_LINE`] close the connection.
//!
//! Limits ([`Limits`]): at most [`MAX_CONNECTIONS`] connections at once — one more gets an
//! `{"error": "too many connections …"}` line and is closed —, and a connection that sends no
//! whole request line for [`IDLE_TIMEOUT`] gets `{"error": "idle …"}` and is closed. A failed
//! `accept` (out of file descriptors: EMFILE, ENFILE; a connection aborted: ECONNABORTED; any
//! other) does not end the daemon: the server waits [`ACCEPT_BACKOFF`] and accepts again,
//! logging at most once a second how many failed meanwhile.

use crate::global_plan;
use crate::param_state::ParamState;
use crate::state::{Goal, NavKind, Shared};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use serp_core::params::ParamId;
use serp_hal::base::Health;
use std::io;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
use tokio::net::{UnixListener, UnixStream};
use tokio::sync::{Semaphore, watch};
use tokio::time::Instant;
use tracing::warn;

/// Longest request line accepted [bytes].
pub const MAX_LINE: usize = 64 * 1024;
/// Most connections served at once.
pub const MAX_CONNECTIONS: usize = 16;
/// A connection without a whole request line for this long is closed.
pub const IDLE_TIMEOUT: Duration = Duration::from_secs(30);
/// Wait after a failed `accept` before the next one.
pub const ACCEPT_BACKOFF: Duration = Duration::from_millis(100);
/// Failed `accept`s are logged at most once in this period.
const ACCEPT_LOG_PERIOD: Duration = Duration::from_secs(1);

/// How much of the daemon one local client can hold.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Most connections served at once.
    pub max_connections: usize,
    /// A connection without a whole request line for this long is closed.
    pub idle_timeout: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_connections: MAX_CONNECTIONS,
            idle_timeout: IDLE_TIMEOUT,
        }
    }
}

/// A request on the control socket.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "cmd", rename_all = "snake_case", deny_unknown_fields)]
pub enum Request {
    /// The daemon's status.
    Status,
    /// The planner parameters in force.
    Params,
    /// Sets parameters (MAVLink names or config keys), all or nothing.
    SetParams {
        /// (name, value) pairs.
        values: Vec<(String, f64)>,
    },
    /// Writes the live parameters to `[params] state_file`, so a restart starts with them.
    SaveParams,
    /// Sets the navigation goal (world frame, [m] and [rad]).
    Goal {
        /// x [m].
        x: f64,
        /// y [m].
        y: f64,
        /// Final heading [rad], if wanted.
        #[serde(default)]
        yaw: Option<f64>,
    },
    /// A goal's outcome record (the newest goal's without `id`) and the task's report.
    Nav {
        /// The goal's number, as the `goal` reply gave it.
        #[serde(default)]
        id: Option<u64>,
    },
    /// Starts a task: GCOT plans `instruction` from the robot's pose and the robot drives
    /// the plan (needs `[gcot]` and an armed robot).
    Task {
        /// The instruction, in plain language.
        instruction: String,
    },
}

/// Binds `path` (replacing a stale socket file, refusing if a daemon answers there) with
/// mode 0600.
pub async fn bind(path: &Path) -> io::Result<UnixListener> {
    if UnixStream::connect(path).await.is_ok() {
        return Err(io::Error::new(
            io::ErrorKind::AddrInUse,
            format!("{}: another serpd answers there", path.display()),
        ));
    }
    match std::fs::remove_file(path) {
        Ok(()) => {}
        Err(e) if e.kind() == io::ErrorKind::NotFound => {}
        Err(e) => return Err(e),
    }
    let listener = UnixListener::bind(path)?;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600))?;
    Ok(listener)
}

/// Serves connections for good with the default [`Limits`]; each connection in its own task.
pub async fn serve(listener: UnixListener, shared: Arc<Shared>, health: watch::Receiver<Health>) {
    serve_with(listener, shared, health, Limits::default()).await;
}

/// Serves connections for good within `limits` (see the module doc).
pub async fn serve_with(
    listener: UnixListener,
    shared: Arc<Shared>,
    health: watch::Receiver<Health>,
    limits: Limits,
) {
    let slots = Arc::new(Semaphore::new(limits.max_connections));
    let mut failures = AcceptFailures::default();
    loop {
        match listener.accept().await {
            Ok((stream, _)) => match slots.clone().try_acquire_owned() {
                Ok(slot) => {
                    let (s, h) = (shared.clone(), health.clone());
                    tokio::spawn(async move {
                        connection(stream, s, h, limits.idle_timeout).await;
                        drop(slot);
                    });
                }
                Err(_) => {
                    let why = format!(
                        "too many connections (at most {}): try again later",
                        limits.max_connections
                    );
                    // A fresh socket's buffer takes one line; nothing waits on this client.
                    let _ = stream.try_write(error_line(&why).as_bytes());
                }
            },
            Err(e) => {
                failures.note(&e);
                tokio::time::sleep(ACCEPT_BACKOFF).await;
            }
        }
    }
}

/// Failed `accept`s not yet logged, and when the last log line was.
#[derive(Default)]
struct AcceptFailures {
    unlogged: u64,
    logged_at: Option<Instant>,
}

impl AcceptFailures {
    /// Counts failure `e`; logs it with the count if nothing was logged for a period.
    fn note(&mut self, e: &io::Error) {
        self.unlogged += 1;
        if self
            .logged_at
            .is_none_or(|at| at.elapsed() >= ACCEPT_LOG_PERIOD)
        {
            warn!(
                error = %e,
                failures = self.unlogged,
                "control socket: accept failed; accepting again every {} ms",
                ACCEPT_BACKOFF.as_millis()
            );
            self.unlogged = 0;
            self.logged_at = Some(Instant::now());
        }
    }
}

/// `{"error": why}` and a newline.
fn error_line(why: &str) -> String {
    let mut line = json!({ "error": why }).to_string();
    line.push('\n');
    line
}

async fn connection(
    stream: UnixStream,
    shared: Arc<Shared>,
    health: watch::Receiver<Health>,
    idle_timeout: Duration,
) {
    let (read, mut write) = stream.into_split();
    let mut lines = BufReader::new(read);
    let mut line = String::new();
    loop {
        line.clear();
        let mut limited = (&mut lines).take(MAX_LINE as u64);
        match tokio::time::timeout(idle_timeout, limited.read_line(&mut line)).await {
            Err(_) => {
                let why = format!(
                    "idle: no whole request line for {} s; closed",
                    idle_timeout.as_secs_f64()
                );
                let _ = write.try_write(error_line(&why).as_bytes());
                return;
            }
            Ok(Ok(0) | Err(_)) => return,
            Ok(Ok(_)) if !line.ends_with('\n') && line.len() >= MAX_LINE => return,
            Ok(Ok(_)) => {}
        }
        let reply = match serde_json::from_str::<Request>(line.trim()) {
            // A save waits for the disk: on the blocking pool, not on this worker.
            Ok(Request::SaveParams) => {
                let s = shared.clone();
                tokio::task::spawn_blocking(move || save_params(&s))
                    .await
                    .unwrap_or_else(|e| json!({"error": format!("the save failed: {e}")}))
            }
            Ok(request) => answer(&request, &shared, *health.borrow()),
            Err(e) => json!({"error": format!("bad request: {e}")}),
        };
        let mut text = reply.to_string();
        text.push('\n');
        if write.write_all(text.as_bytes()).await.is_err() {
            return;
        }
    }
}

/// The reply to one request (`save_params` blocks for the write and its fsyncs).
pub fn answer(request: &Request, shared: &Shared, health: Health) -> Value {
    match request {
        Request::Status => json!({
            "robot_id": shared.robot_id,
            "arming": format!("{:?}", shared.safety.arming()),
            "base": health.to_string(),
            "status": shared.status(),
            "nav": shared.goals.latest(),
            "params_version": shared.params.version(),
            "kill_latency_us": shared.kill_latency.summary(),
            "operator_link": shared.link.summary(),
            "ase": shared.ase.episodes().last(),
            "task": shared.task.report(),
            "params_state": shared.param_state.as_ref().map(ParamState::report),
            "events": shared.events.recent(),
            "perception": shared.feed.counters(),
        }),
        Request::Params => json!({
            "robot_id": shared.robot_id,
            "config_hash": shared.config_hash,
            "params": shared.params.get(),
            "ase_history": shared.ase.episodes(),
        }),
        Request::SetParams { values } => set_params(shared, values),
        Request::SaveParams => save_params(shared),
        Request::Goal { x, y, yaw } => goal(
            shared,
            Goal {
                x: *x,
                y: *y,
                yaw: *yaw,
            },
        ),
        Request::Nav { id } => nav(shared, *id),
        Request::Task { instruction } => match global_plan::start_task(shared, instruction) {
            Ok(session) => json!({"ok": true, "session": session}),
            Err(why) => json!({"error": why}),
        },
    }
}

fn set_params(shared: &Shared, values: &[(String, f64)]) -> Value {
    let mut resolved = Vec::with_capacity(values.len());
    for (name, value) in values {
        match ParamId::find(name) {
            Some(id) => resolved.push((id, *value)),
            None => return json!({"error": format!("unknown parameter `{name}`")}),
        }
    }
    match shared
        .params
        .update(|p| crate::dump::apply(p, &resolved).map(|next| *p = next))
    {
        Ok(()) => {
            shared.events.emit(
                crate::events::Severity::Notice,
                format_args!("{} params loaded", resolved.len()),
            );
            json!({"ok": true})
        }
        Err(e) => json!({"error": e.to_string()}),
    }
}

fn save_params(shared: &Shared) -> Value {
    let Some(state) = &shared.param_state else {
        return json!({"error": "no parameter state file: set [params] state_file = \
            \"/var/lib/serpd/params.parm\" in the config (and persist = true to save every change)"});
    };
    match state.save(shared) {
        Ok(version) => {
            shared.events.emit(
                crate::events::Severity::Notice,
                format_args!("params v{version} saved"),
            );
            json!({"ok": true, "file": state.file(), "version": version})
        }
        Err(e) => json!({"error": e.to_string()}),
    }
}

fn goal(shared: &Shared, goal: Goal) -> Value {
    if !(goal.x.is_finite() && goal.y.is_finite() && goal.yaw.is_none_or(f64::is_finite)) {
        return json!({"error": "goal must be finite"});
    }
    if !shared.safety.arming().is_armed() {
        return json!({"error": "not armed: arm over MAVLink first"});
    }
    if !shared.status().localised {
        return json!({"error": NOT_LOCALISED});
    }
    let id = shared.request(NavKind::Goal(goal));
    json!({"ok": true, "id": id})
}

/// Why a goal is refused before perception gave a fresh pose.
const NOT_LOCALISED: &str =
    "not localised: no fresh pose from perception (is the perception feed running?)";

/// Goal `id`'s record (the newest without `id`) and the task's report.
fn nav(shared: &Shared, id: Option<u64>) -> Value {
    let record = match id {
        None => shared.goals.latest(),
        Some(id) => match shared.goals.report(id) {
            Some(record) => Some(record),
            None => {
                return json!({"error": format!(
                    "goal #{id} is unknown or no longer kept (the last {} are)",
                    crate::nav_outcome::KEPT
                )});
            }
        },
    };
    json!({"nav": record, "task": shared.task.report()})
}

/// Why a client request failed.
#[derive(Debug)]
pub enum ClientError {
    /// No daemon listens at the path (not running, or another config).
    NotRunning(PathBuf, io::Error),
    /// The exchange failed.
    Io(io::Error),
    /// The daemon answered with an error.
    Refused(String),
}

impl std::fmt::Display for ClientError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ClientError::NotRunning(path, e) => {
                write!(f, "no serpd answers on {}: {e}", path.display())
            }
            ClientError::Io(e) => write!(f, "control socket: {e}"),
            ClientError::Refused(why) => write!(f, "serpd refused: {why}"),
        }
    }
}

impl std::error::Error for ClientError {}

/// Sends one request to the daemon at `path` and returns its reply.
pub async fn request(path: &Path, request: &Request) -> Result<Value, ClientError> {
    let stream = UnixStream::connect(path)
        .await
        .map_err(|e| ClientError::NotRunning(path.to_path_buf(), e))?;
    let (read, mut write) = stream.into_split();
    let mut text = serde_json::to_string(request).map_err(|e| ClientError::Io(e.into()))?;
    text.push('\n');
    write
        .write_all(text.as_bytes())
        .await
        .map_err(ClientError::Io)?;
    let mut line = String::new();
    BufReader::new(read.take(MAX_LINE as u64 * 16))
        .read_line(&mut line)
        .await
        .map_err(ClientError::Io)?;
    let reply: Value = serde_json::from_str(&line).map_err(|e| ClientError::Io(e.into()))?;
    match reply.get("error").and_then(Value::as_str) {
        Some(why) => Err(ClientError::Refused(why.to_string())),
        None => Ok(reply),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::{Events, Severity};
    use serp_core::params::PlannerParams;
    use tokio::io::AsyncBufReadExt;

    fn shared() -> Shared {
        let (events, _rx) = Events::new(16);
        Shared::new("r".into(), 0, PlannerParams::default(), false, events)
    }

    /// A control socket in `dir` served within `limits` for a daemon at rest.
    async fn serving(dir: &Path, limits: Limits) -> PathBuf {
        let path = dir.join("serpd.sock");
        let listener = bind(&path).await.unwrap();
        let health = watch::channel(Health::Ready).1;
        tokio::spawn(serve_with(listener, Arc::new(shared()), health, limits));
        path
    }

    /// Reads lines from `stream` until it closes (within 5 s).
    async fn rest_of(stream: UnixStream) -> Vec<String> {
        let mut lines = BufReader::new(stream).lines();
        let mut seen = Vec::new();
        let until_closed = async {
            while let Ok(Some(line)) = lines.next_line().await {
                seen.push(line);
            }
        };
        tokio::time::timeout(Duration::from_secs(5), until_closed)
            .await
            .expect("the server closed the connection");
        seen
    }

    /// Sends a status request on `stream` and reads the reply line.
    async fn status_on(stream: &mut BufReader<UnixStream>) -> Value {
        stream
            .get_mut()
            .write_all(b"{\"cmd\":\"status\"}\n")
            .await
            .unwrap();
        let mut line = String::new();
        stream.read_line(&mut line).await.unwrap();
        serde_json::from_str(&line).unwrap()
    }

    #[tokio::test]
    async fn one_connection_over_the_cap_gets_an_error_line_and_is_closed() {
        let dir = tempfile::tempdir().unwrap();
        let limits = Limits {
            max_connections: 2,
            ..Limits::default()
        };
        let path = serving(dir.path(), limits).await;
        let mut held = Vec::new();
        for _ in 0..2 {
            let mut stream = BufReader::new(UnixStream::connect(&path).await.unwrap());
            assert_eq!(status_on(&mut stream).await["robot_id"], "r");
            held.push(stream);
        }
        let over = UnixStream::connect(&path).await.unwrap();
        let lines = rest_of(over).await;
        assert_eq!(lines.len(), 1, "{lines:?}");
        assert!(
            lines[0].contains("too many connections (at most 2)"),
            "{lines:?}"
        );
        // The two held are still served; once one goes, its slot is free again.
        assert_eq!(status_on(&mut held[1]).await["robot_id"], "r");
        drop(held.remove(0));
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            let reply = request(&path, &Request::Status).await;
            if reply.is_ok() {
                break;
            }
            assert!(Instant::now() < deadline, "no slot freed: {reply:?}");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    #[tokio::test]
    async fn a_connection_without_a_whole_line_for_the_idle_timeout_is_closed() {
        let dir = tempfile::tempdir().unwrap();
        let idle_timeout = Duration::from_millis(300);
        let limits = Limits {
            idle_timeout,
            ..Limits::default()
        };
        let path = serving(dir.path(), limits).await;
        let silent = UnixStream::connect(&path).await.unwrap();
        let mut partial = UnixStream::connect(&path).await.unwrap();
        partial.write_all(b"{\"cmd\":").await.unwrap();
        // Requests more often than the timeout keep a connection open past it.
        let mut busy = BufReader::new(UnixStream::connect(&path).await.unwrap());
        let started = Instant::now();
        while started.elapsed() < 3 * idle_timeout {
            assert_eq!(status_on(&mut busy).await["robot_id"], "r");
            tokio::time::sleep(idle_timeout / 4).await;
        }
        for stream in [silent, partial] {
            let lines = rest_of(stream).await;
            assert_eq!(lines.len(), 1, "{lines:?}");
            assert!(
                lines[0].contains("idle: no whole request line for 0.3 s"),
                "{lines:?}"
            );
        }
    }

    #[test]
    fn status_shows_the_last_events_with_their_whole_text() {
        let shared = shared();
        let long = format!(
            "GCOT plan failed: {}",
            "no route to the kitchen; ".repeat(4)
        );
        shared
            .events
            .emit(Severity::Warning, format_args!("{long}"));
        let status = answer(&Request::Status, &shared, Health::Ready);
        assert_eq!(
            status["events"],
            json!([{"severity": "warning", "text": long.as_str()}])
        );
        assert!(long.len() > crate::events::STATUSTEXT_LEN);
    }

    #[test]
    fn a_goal_needs_a_fresh_pose_and_gets_an_id_whose_outcome_nav_answers() {
        let (events, _rx) = Events::new(16);
        let shared = Shared::new("r".into(), 0, PlannerParams::default(), true, events);
        let goal = Request::Goal {
            x: 1.0,
            y: 2.0,
            yaw: None,
        };
        let reply = answer(&goal, &shared, Health::Ready);
        assert!(
            reply["error"]
                .as_str()
                .unwrap()
                .starts_with("not localised"),
            "{reply}"
        );
        assert!(answer(&Request::Status, &shared, Health::Ready)["nav"].is_null());
        crate::state::lock(&shared.status).localised = true;
        assert_eq!(
            answer(&goal, &shared, Health::Ready),
            json!({"ok": true, "id": 1})
        );
        let nav = answer(&Request::Nav { id: Some(1) }, &shared, Health::Ready);
        assert_eq!(nav["nav"]["state"], "pending", "{nav}");
        assert_eq!(nav["nav"]["goal"], json!({"x": 1.0, "y": 2.0, "yaw": null}));
        assert_eq!(nav["task"]["state"], "idle", "{nav}");
        let status = answer(&Request::Status, &shared, Health::Ready);
        assert_eq!(status["nav"]["id"], 1, "{status}");
        let unknown = answer(&Request::Nav { id: Some(9) }, &shared, Health::Ready);
        assert!(
            unknown["error"]
                .as_str()
                .unwrap()
                .contains("goal #9 is unknown"),
            "{unknown}"
        );
        let wire: Request = serde_json::from_str(r#"{"cmd":"nav"}"#).unwrap();
        assert_eq!(wire, Request::Nav { id: None });
    }

    #[test]
    fn save_params_without_a_state_file_says_how_to_configure_one() {
        let reply = answer(&Request::SaveParams, &shared(), Health::Ready);
        let why = reply["error"].as_str().unwrap();
        assert!(why.contains("[params] state_file = "), "{why}");
        let status = answer(&Request::Status, &shared(), Health::Ready);
        assert!(status["params_state"].is_null(), "{status}");
        assert_eq!(status["events"], json!([]), "{status}");
        let counters = json!({"received": 0, "foreign": 0, "malformed": 0, "out_of_sequence": 0});
        assert_eq!(status["perception"], counters, "{status}");
        let wire: Request = serde_json::from_str(r#"{"cmd":"save_params"}"#).unwrap();
        assert_eq!(wire, Request::SaveParams);
    }
}
