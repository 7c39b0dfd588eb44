//! Global replanning end to end, in one process: serp-sim (the corridor scenario, AgileX
//! firmware on loopback UDP CAN, the perception feed), the daemon built from
//! `config/sim.toml` with a `[gcot]` table, and as the GCOT service either serp-llm's
//! loopback server scripted with replies, or the real service (serp-gcot's engine with the
//! offline reasoner behind its axum server) over `gcot/graphs/corridor.json`, the
//! scenario's first metres. Tasks go in through the real control socket.
//!
//! The tests share a lock: each runs a real-time simulator and daemon.

#[path = "support/sim_rig.rs"]
mod sim_rig;

use serde_json::{Value, json};
use serp_llm::loopback::{LoopbackServer, ScriptedResponse};
use serpd::config::{Config, GcotConfig};
use serpd::control_socket::{self, Request};
use serpd::daemon::Daemon;
use serpd::global_plan::TaskState;
use serpd::nav_wait;
use serpd::state::Shared;
use sim_rig::{checked, free_ports, repo, sim_config, simulator};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::Mutex;
use tokio::time::{Instant, sleep};

static ONE_AT_A_TIME: Mutex<()> = Mutex::const_new(());

/// How close the robot must come to each of the plan's goals [m]: `control.goal_tolerance`
/// of config/sim.toml (0.3) and the pose estimate's slack.
const NEAR: f64 = 0.4;

/// config/sim.toml on fresh ports with GCOT at `gcot_url`.
fn config(ports: &[SocketAddr; 5], socket: &Path, gcot_url: String, retries: u32) -> Config {
    let mut config = sim_config(ports, socket);
    config.gcot = Some(GcotConfig {
        url: gcot_url,
        token_env: None,
        timeout_s: 2.0,
        retries,
    });
    checked(config)
}

/// Runs `body` against a simulator and a daemon whose GCOT service is `server`.
async fn with_daemon<F>(
    server: &LoopbackServer,
    retries: u32,
    body: impl FnOnce(Arc<Shared>, PathBuf) -> F,
) where
    F: Future<Output = ()>,
{
    let _one = ONE_AT_A_TIME.lock().await;
    let dir = tempfile::tempdir().unwrap();
    let socket = dir.path().join("serpd.sock");
    let ports = free_ports::<5>();
    let root = server.base_url().trim_end_matches("/v1").to_string();
    let sim = simulator(&ports);
    let daemon = Daemon::start(config(&ports, &socket, root, retries))
        .await
        .unwrap();
    let shared = daemon.shared().clone();
    daemon.run_until(body(shared, socket)).await.unwrap();
    sim.abort();
}

/// Waits until `done` holds for the daemon's state, sampling every 50 ms for at most
/// `seconds`; returns the (x, y) poses seen.
async fn until(
    shared: &Shared,
    seconds: f64,
    mut done: impl FnMut(&Shared) -> bool,
) -> Vec<(f64, f64)> {
    let deadline = Instant::now() + Duration::from_secs_f64(seconds);
    let mut seen = Vec::new();
    while !done(shared) {
        assert!(
            Instant::now() < deadline,
            "timed out; task: {:?}, status: {:?}",
            shared.task.report(),
            shared.status()
        );
        let s = shared.status();
        seen.push((s.pose.x, s.pose.y));
        sleep(Duration::from_millis(50)).await;
    }
    seen
}

/// Asserts that the poses `seen` came within [`NEAR`] of each of `goals`, in order.
fn assert_reached_in_order(seen: &[(f64, f64)], goals: &[(f64, f64)]) {
    let mut reached = 0;
    for (x, y) in seen {
        if reached < goals.len() && (x - goals[reached].0).hypot(y - goals[reached].1) < NEAR {
            reached += 1;
        }
    }
    assert_eq!(
        reached,
        goals.len(),
        "each goal in order; poses seen: {seen:?}"
    );
}

async fn ask(socket: &Path, request: Request) -> Value {
    control_socket::request(socket, &request).await.unwrap()
}

fn step(id: &str, position: [f64; 2], via: &[[f64; 2]]) -> Value {
    json!({"action": "goto", "id": id, "tag": "spot", "kind": "room",
           "position": [position[0], position[1], 0.0],
           "via": via.iter().map(|v| json!([v[0], v[1], 0.0])).collect::<Vec<_>>(),
           "subtask": 0})
}

fn plan_reply(steps: Vec<Value>) -> Value {
    json!({
        "session": null, "method": "gcot", "reasoner": "offline",
        "subtasks": ["reach the door"], "plan": steps,
        "plan_text": "[goto(hall[spot]), goto(door[spot])]",
        "graph_ids": [], "graph_text": "", "graph_updates": [],
        "tokens": {"encoding": "o200k_base", "graph_tokens": 1, "full_graph_tokens": 2,
                   "calls": 1, "rgtr": 0.5, "prompt_tokens": 0, "completion_tokens": 0},
        "iterations": 1, "latency_ms": 1.0
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_task_drives_the_plans_passages_and_targets_in_order() {
    let goals = [(2.4, 0.0), (3.3, -0.2), (4.3, 0.0)];
    let reply = plan_reply(vec![
        step("hall", [2.4, 0.0], &[]),
        step("door", [4.3, 0.0], &[[3.3, -0.2]]),
    ]);
    let server = &LoopbackServer::start(vec![ScriptedResponse::json(200, &reply)]).unwrap();
    with_daemon(server, 1, |shared, socket| async move {
        until(&shared, 30.0, |s| s.status().localised).await;
        // `serpd task … --wait`, beside the test's own watch of the robot.
        let path = socket.clone();
        let waiter = tokio::spawn(async move {
            let instruction = "go to the door".to_string();
            nav_wait::task(&path, instruction, Duration::from_secs(120)).await
        });
        // Done, or the waiter gave up first (then its ending says why, at once).
        let seen = until(&shared, 120.0, |s| {
            s.task.report().state == TaskState::Done || waiter.is_finished()
        })
        .await;
        let ending = waiter.await.unwrap();
        assert_eq!(shared.task.report().state, TaskState::Done, "{ending:?}");
        assert_reached_in_order(&seen, &goals);
        assert_eq!(ending.code, 0, "{ending:?}");
        let session = ending.record["session"].as_str().unwrap().to_string();
        assert_eq!(ending.message, format!("task {session} done"));
        let status = ask(&socket, Request::Status).await;
        let task = &status["task"];
        assert_eq!(task["state"], "done", "{status}");
        assert_eq!(
            (task["step"].as_u64(), task["steps"].as_u64()),
            (Some(2), Some(2))
        );
        assert_eq!(task["plan_text"], "[goto(hall[spot]), goto(door[spot])]");
        assert_eq!(task["session"], session.as_str());
        assert!(status["status"]["goal"].is_null(), "done: no goal left");
        let requests = server.requests();
        assert_eq!(requests.len(), 1);
        let body = &requests[0].body;
        assert_eq!(requests[0].path, "/v1/plan");
        assert_eq!(body["task"], "go to the door");
        assert_eq!(body["session"], session.as_str());
        assert_eq!(body["feedback"], json!([]));
        let at = &body["pose"]["position"];
        let (x, y) = (at[0].as_f64().unwrap(), at[1].as_f64().unwrap());
        assert!(
            (x - 1.0).hypot(y) < 0.2,
            "planned from the start pose: {body}"
        );
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failing_service_leaves_the_robot_holding_and_says_why() {
    // An empty script: the loopback server answers every request with a 500.
    let server = &LoopbackServer::start(Vec::new()).unwrap();
    with_daemon(server, 1, |shared, socket| async move {
        until(&shared, 30.0, |s| s.status().localised).await;
        let before = shared.status().pose;
        let instruction = "go to the door".to_string();
        let ending = nav_wait::task(&socket, instruction, Duration::from_secs(30)).await;
        assert_eq!(ending.code, nav_wait::EXIT_REFUSED, "{ending:?}");
        assert!(
            ending.message.contains(" failed: ") && ending.message.contains("500"),
            "--wait says why: {ending:?}"
        );
        sleep(Duration::from_secs(1)).await;
        let status = ask(&socket, Request::Status).await;
        let task = &status["task"];
        assert_eq!(task["state"], "failed", "{status}");
        let why = task["last_error"].as_str().unwrap_or_default();
        assert!(why.contains("500") && why.contains("2 attempts"), "{why}");
        assert_eq!(status["status"]["mode"], "Hold", "{status}");
        assert!(status["status"]["goal"].is_null());
        let after = shared.status();
        let moved = (after.pose.x - before.x).hypot(after.pose.y - before.y);
        assert!(
            moved < 0.05 && after.speed.abs() < 0.05,
            "moved {moved} m: {after:?}"
        );
        assert_eq!(server.requests().len(), 2, "one try and one retry");
        let refused = control_socket::request(
            &socket,
            &Request::Goal {
                x: f64::NAN,
                y: 0.0,
                yaw: None,
            },
        )
        .await;
        assert!(refused.is_err(), "the socket still answers");
    })
    .await;
}

/// The real GCOT service over `gcot/graphs/corridor.json` on 127.0.0.1, on this runtime.
async fn real_service() -> String {
    use serp_embed::HashEmbedder;
    use serp_gcot::service::{ServiceSettings, serve};
    use serp_gcot::{Encoding, Engine, EngineSettings, OfflineReasoner, TokenCounter, load_json};
    let graph = load_json(&repo().join("gcot/graphs/corridor.json")).unwrap();
    let embedder = Arc::new(HashEmbedder::default());
    let engine = Engine::new(
        graph,
        embedder.clone(),
        Arc::new(OfflineReasoner::new(embedder, Some(0.8))),
        TokenCounter::new(Encoding::O200kBase),
        EngineSettings::default(),
    )
    .unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    tokio::spawn(serve(
        listener,
        Arc::new(engine),
        ServiceSettings::default(),
        std::future::pending(),
    ));
    url
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_task_planned_by_the_real_service_is_driven_to_its_object() {
    let _one = ONE_AT_A_TIME.lock().await;
    let url = real_service().await;
    let dir = tempfile::tempdir().unwrap();
    let socket = dir.path().join("serpd.sock");
    let ports = free_ports::<5>();
    let sim = simulator(&ports);
    let daemon = Daemon::start(config(&ports, &socket, url, 1))
        .await
        .unwrap();
    let shared = daemon.shared().clone();
    daemon
        .run_until(async move {
            until(&shared, 30.0, |s| s.status().localised).await;
            ask(
                &socket,
                Request::Task {
                    instruction: "go to the notice board".into(),
                },
            )
            .await;
            // Through the opening at x = 3 m, the hall's centre, then the board.
            let goals = [(3.0, 0.0), (4.25, 0.0), (4.6, 0.3)];
            let seen = until(&shared, 120.0, |s| s.task.report().state == TaskState::Done).await;
            assert_reached_in_order(&seen, &goals);
            let status = ask(&socket, Request::Status).await;
            assert_eq!(
                status["task"]["plan_text"], "[goto(hall[hall]), goto(notice_board[notice board])]",
                "{status}"
            );
        })
        .await
        .unwrap();
    sim.abort();
}
