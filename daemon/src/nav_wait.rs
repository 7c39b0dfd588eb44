//! `serpd goal … --wait` and `serpd task … --wait`: send the goal (or task), then ask the
//! daemon for its outcome ([`Request::Nav`]) every [`POLL`] until it ended, the time limit
//! passed or the daemon went away. Never waits for ever: the limit defaults to
//! [`DEFAULT_TIMEOUT_S`].
//!
//! | exit code | outcome |
//! |---|---|
//! | 0 | reached (a task: done) |
//! | 1 | the daemon could not be asked, or went away while waiting |
//! | 3 | refused: by the daemon at once (not armed, not localised), by the planner (off the map, in an obstacle, no way through), or superseded by a newer goal or task; a task that failed |
//! | 4 | abandoned (local recovery gave up, the way closed) |
//! | 5 | no_perception or no_pose: the robot stopped for lack of perception |
//! | 6 | cancelled (hold, kill) |
//! | 7 | the time limit passed; the goal goes on |

use crate::control_socket::{self, ClientError, Request};
use crate::global_plan::TaskState;
use crate::nav_outcome::NavState;
use serde::de::DeserializeOwned;
use serde_json::Value;
use std::path::Path;
use std::time::Duration;
use tokio::time::Instant;

/// The time limit of a wait unless `--timeout` says otherwise [s].
pub const DEFAULT_TIMEOUT_S: f64 = 300.0;
/// How often the daemon is asked.
pub const POLL: Duration = Duration::from_millis(100);

/// Exit code: the daemon could not be asked or went away.
pub const EXIT_GONE: u8 = 1;
/// Exit code: refused (or superseded, or a failed task).
pub const EXIT_REFUSED: u8 = 3;
/// Exit code: abandoned.
pub const EXIT_ABANDONED: u8 = 4;
/// Exit code: stopped for lack of perception.
pub const EXIT_NO_PERCEPTION: u8 = 5;
/// Exit code: cancelled.
pub const EXIT_CANCELLED: u8 = 6;
/// Exit code: the time limit passed.
pub const EXIT_TIMEOUT: u8 = 7;

/// How a wait ended.
#[derive(Clone, Debug, PartialEq)]
pub struct Ending {
    /// The process exit code (see the module doc).
    pub code: u8,
    /// What happened, in a line.
    pub message: String,
    /// The last record seen (`nav`'s goal record, or the task report), `null` if none.
    pub record: Value,
}

impl Ending {
    fn new(code: u8, message: String, record: Value) -> Ending {
        Ending {
            code,
            message,
            record,
        }
    }
}

/// The exit code of a goal that ended in `state`; `None` while in progress.
pub fn goal_code(state: NavState) -> Option<u8> {
    match state {
        NavState::Pending | NavState::Planning | NavState::Driving => None,
        NavState::Reached => Some(0),
        NavState::Refused => Some(EXIT_REFUSED),
        NavState::Abandoned => Some(EXIT_ABANDONED),
        NavState::NoPerception | NavState::NoPose => Some(EXIT_NO_PERCEPTION),
        NavState::Cancelled => Some(EXIT_CANCELLED),
    }
}

/// The exit code of a task that ended in `state`; `None` while in progress.
pub fn task_code(state: TaskState) -> Option<u8> {
    match state {
        TaskState::Idle | TaskState::Planning | TaskState::Driving => None,
        TaskState::Done => Some(0),
        TaskState::Failed => Some(EXIT_REFUSED),
        TaskState::Cancelled => Some(EXIT_CANCELLED),
    }
}

/// Sends `goal` (a [`Request::Goal`]) to the daemon at `path` and waits up to `limit` for
/// its outcome.
pub async fn goal(path: &Path, goal: &Request, limit: Duration) -> Ending {
    let reply = match control_socket::request(path, goal).await {
        Ok(reply) => reply,
        Err(e) => return refused_at_once("goal", e),
    };
    let Some(id) = reply["id"].as_u64() else {
        return Ending::new(EXIT_GONE, format!("no goal id in {reply}"), Value::Null);
    };
    let what = format!("goal #{id}");
    let request = Request::Nav { id: Some(id) };
    poll(path, &request, "nav", limit, &what, |record| {
        ended(record, goal_code, "reason", &what)
    })
    .await
}

/// Starts task `instruction` on the daemon at `path` and waits up to `limit` for it to end.
pub async fn task(path: &Path, instruction: String, limit: Duration) -> Ending {
    let reply = match control_socket::request(path, &Request::Task { instruction }).await {
        Ok(reply) => reply,
        Err(e) => return refused_at_once("task", e),
    };
    let Some(session) = reply["session"].as_str().map(str::to_owned) else {
        return Ending::new(EXIT_GONE, format!("no session in {reply}"), Value::Null);
    };
    let what = format!("task {session}");
    let request = Request::Nav { id: None };
    poll(path, &request, "task", limit, &what, |report| {
        if report["session"].as_str() != Some(session.as_str()) {
            let message = format!("{what} refused: superseded by a newer task");
            return Some(Ending::new(EXIT_REFUSED, message, report.clone()));
        }
        ended(report, task_code, "last_error", &what)
    })
    .await
}

/// The ending of `what` if its `record` is in a final state, which `code` tells by its
/// `state` field; the message adds the record's `why` field.
fn ended<S: DeserializeOwned>(
    record: &Value,
    code: fn(S) -> Option<u8>,
    why: &str,
    what: &str,
) -> Option<Ending> {
    let code = code(serde_json::from_value(record["state"].clone()).ok()?)?;
    let state = record["state"].as_str().unwrap_or_default();
    let why = record[why]
        .as_str()
        .map_or(String::new(), |why| format!(": {why}"));
    let message = format!("{what} {state}{why}");
    Some(Ending::new(code, message, record.clone()))
}

/// The ending of a request the daemon refused (exit code 3) or could not take (1).
fn refused_at_once(what: &str, e: ClientError) -> Ending {
    let code = match e {
        ClientError::Refused(_) => EXIT_REFUSED,
        _ => EXIT_GONE,
    };
    Ending::new(code, format!("{what} not sent: {e}"), Value::Null)
}

/// Asks `request` every [`POLL`] until `ended` makes an ending of the reply's `key` (the
/// record), `limit` passed (exit code 7) or the daemon does not answer (1). `what` names the
/// goal or task.
async fn poll(
    path: &Path,
    request: &Request,
    key: &str,
    limit: Duration,
    what: &str,
    mut ended: impl FnMut(&Value) -> Option<Ending>,
) -> Ending {
    let deadline = Instant::now() + limit;
    let mut last = Value::Null;
    loop {
        match control_socket::request(path, request).await {
            Ok(mut reply) => {
                let record = reply[key].take();
                if let Some(ending) = ended(&record) {
                    return ending;
                }
                last = record;
            }
            Err(e) => {
                let message = format!("serpd went away while waiting for {what}: {e}");
                return Ending::new(EXIT_GONE, message, last);
            }
        }
        if Instant::now() >= deadline {
            let message = format!(
                "{what}: no outcome within {} s; it goes on (serpd status shows it)",
                limit.as_secs_f64()
            );
            return Ending::new(EXIT_TIMEOUT, message, last);
        }
        tokio::time::sleep(POLL).await;
    }
}

/// A `--timeout` value [s] as a time limit: positive and finite.
pub fn limit(seconds: f64) -> Result<Duration, String> {
    if seconds > 0.0 {
        Duration::try_from_secs_f64(seconds).map_err(|e| format!("--timeout {seconds}: {e}"))
    } else {
        Err(format!(
            "--timeout {seconds}: must be a positive number of seconds"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::Events;
    use crate::state::{Goal, NavKind, Shared};
    use serp_core::params::PlannerParams;
    use serp_hal::base::Health;
    use std::sync::Arc;
    use tokio::sync::watch;
    use tokio::task::JoinHandle;

    /// An armed, localised daemon's shared state serving a control socket in `dir`.
    async fn daemon(dir: &Path) -> (Arc<Shared>, std::path::PathBuf, JoinHandle<()>) {
        let (events, _rx) = Events::new(64);
        let shared = Arc::new(Shared::new(
            "r".into(),
            0,
            PlannerParams::default(),
            true,
            events,
        ));
        crate::state::lock(&shared.status).localised = true;
        let path = dir.join("serpd.sock");
        let listener = control_socket::bind(&path).await.unwrap();
        let health = watch::channel(Health::Ready).1;
        let server = tokio::spawn(control_socket::serve(listener, shared.clone(), health));
        (shared, path, server)
    }

    fn goal_request(x: f64) -> Request {
        Request::Goal {
            x,
            y: 0.0,
            yaw: None,
        }
    }

    #[tokio::test]
    async fn a_wait_ends_with_its_goals_outcome_a_newer_goal_or_the_time_limit() {
        let dir = tempfile::tempdir().unwrap();
        let (shared, path, _server) = daemon(dir.path()).await;
        // The "control loop": reaches goal 1, then refuses nothing until told.
        let s = shared.clone();
        let reach = tokio::spawn(async move {
            tokio::time::sleep(Duration::from_millis(300)).await;
            s.goals.finish(1, crate::nav_outcome::Outcome::REACHED);
        });
        let ending = goal(&path, &goal_request(2.0), Duration::from_secs(5)).await;
        reach.await.unwrap();
        assert_eq!(ending.code, 0, "{ending:?}");
        assert_eq!(ending.message, "goal #1 reached");
        assert_eq!(ending.record["goal"]["x"], 2.0);

        let s = shared.clone();
        let newer = tokio::spawn(async move {
            tokio::time::sleep(Duration::from_millis(300)).await;
            s.request(NavKind::Goal(Goal {
                x: 5.0,
                y: 0.0,
                yaw: None,
            }))
        });
        let ending = goal(&path, &goal_request(3.0), Duration::from_secs(5)).await;
        assert_eq!(newer.await.unwrap(), 3);
        assert_eq!(
            (ending.code, ending.message.as_str()),
            (EXIT_REFUSED, "goal #2 refused: superseded by a newer goal")
        );

        let began = Instant::now();
        let ending = goal(&path, &goal_request(4.0), Duration::from_millis(400)).await;
        assert_eq!(ending.code, EXIT_TIMEOUT, "{ending:?}");
        assert!(
            ending.message.contains("no outcome within 0.4 s"),
            "{ending:?}"
        );
        assert_eq!(ending.record["state"], "pending");
        // Generous: the limit is 0.4 s; this guards against a wait that ignores it.
        assert!(began.elapsed() < Duration::from_secs(5));
    }

    #[tokio::test]
    async fn a_refused_goal_a_missing_daemon_and_a_bad_limit_end_the_wait_at_once() {
        let dir = tempfile::tempdir().unwrap();
        let (shared, path, _server) = daemon(dir.path()).await;
        crate::state::lock(&shared.status).localised = false;
        let ending = goal(&path, &goal_request(1.0), Duration::from_secs(5)).await;
        assert_eq!(ending.code, EXIT_REFUSED, "{ending:?}");
        assert!(ending.message.contains("not localised"), "{ending:?}");
        assert!(
            shared.goals.latest().is_none(),
            "a refused goal is not queued"
        );

        let nowhere = dir.path().join("none.sock");
        let ending = goal(&nowhere, &goal_request(1.0), Duration::from_secs(5)).await;
        assert_eq!(ending.code, EXIT_GONE, "{ending:?}");
        assert!(ending.message.contains("no serpd answers"), "{ending:?}");

        assert!(limit(0.0).is_err() && limit(-1.0).is_err() && limit(f64::NAN).is_err());
        assert!(limit(f64::INFINITY).is_err());
        assert_eq!(limit(2.5), Ok(Duration::from_millis(2500)));
    }

    #[tokio::test]
    async fn a_daemon_that_goes_away_ends_the_wait_saying_so() {
        let dir = tempfile::tempdir().unwrap();
        let (_shared, path, server) = daemon(dir.path()).await;
        let gone = tokio::spawn(async move {
            tokio::time::sleep(Duration::from_millis(300)).await;
            server.abort();
        });
        let ending = goal(&path, &goal_request(1.0), Duration::from_secs(30)).await;
        gone.await.unwrap();
        assert_eq!(ending.code, EXIT_GONE, "{ending:?}");
        assert!(
            ending
                .message
                .starts_with("serpd went away while waiting for goal #1: "),
            "{ending:?}"
        );
        assert_eq!(ending.record["state"], "pending", "the last record seen");
    }

    #[test]
    fn every_final_state_has_its_exit_code_and_only_reached_is_zero() {
        use NavState::*;
        let cases = [
            (Pending, None),
            (Planning, None),
            (Driving, None),
            (Reached, Some(0)),
            (Refused, Some(EXIT_REFUSED)),
            (Abandoned, Some(EXIT_ABANDONED)),
            (NoPerception, Some(EXIT_NO_PERCEPTION)),
            (NoPose, Some(EXIT_NO_PERCEPTION)),
            (Cancelled, Some(EXIT_CANCELLED)),
        ];
        for (state, code) in cases {
            assert_eq!(goal_code(state), code, "{state:?}");
        }
        assert_eq!(task_code(TaskState::Driving), None);
        assert_eq!(task_code(TaskState::Done), Some(0));
        assert_eq!(task_code(TaskState::Failed), Some(EXIT_REFUSED));
        assert_eq!(task_code(TaskState::Cancelled), Some(EXIT_CANCELLED));
    }
}
