//! The GCOT HTTP service over real TCP: a scripted planner behind `serve` on 127.0.0.1,
//! spoken to with raw HTTP/1.1 so malformed and oversized requests can be sent as they
//! are.
//!
//! The planner takes its cue from the task: `"panic"` panics, `"fail:<code>"` returns that
//! [`ErrorCode`], `"wait"` blocks until the test opens its gate, anything else answers a
//! fixed valid plan. Nothing here asserts a duration: the timeouts are provoked by gates
//! that stay closed until the reply has arrived.

mod common;

use std::io::{Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use common::Running;
use common::wire::{HANG, Reply, exchange, read_head, read_to_close};
use proptest::collection::vec;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use serp_gcot::{PlanHandler, ServiceSettings};
use serp_gcot_api::client::{ClientError, ClientSettings, GcotClient};
use serp_gcot_api::{
    ApiError, ErrorCode, Feedback, HEALTH_PATH, Health, Method, PLAN_PATH, PlanRequest,
    PlanResponse, PlanStep, Pose, TargetKind, TokenFigures,
};

/// What the gated planner has seen.
#[derive(Default)]
struct Gate {
    open: bool,
    /// `"wait"` calls that have started.
    entered: usize,
    /// `"wait"` calls running now, and the most ever at once.
    active: usize,
    peak: usize,
}

/// The scripted planner: records every request it is called with.
#[derive(Default)]
struct Planner {
    seen: Mutex<Vec<PlanRequest>>,
    gate: Mutex<Gate>,
    changed: Condvar,
}

impl Planner {
    fn seen(&self) -> Vec<PlanRequest> {
        self.seen.lock().unwrap().clone()
    }

    fn open_gate(&self) {
        self.gate.lock().unwrap().open = true;
        self.changed.notify_all();
    }

    /// Blocks until `count` `"wait"` calls have started.
    fn await_entered(&self, count: usize) {
        let gate = self.gate.lock().unwrap();
        let (gate, waited) = self
            .changed
            .wait_timeout_while(gate, HANG, |gate| gate.entered < count)
            .unwrap();
        assert!(!waited.timed_out(), "only {} calls entered", gate.entered);
    }

    fn peak(&self) -> usize {
        self.gate.lock().unwrap().peak
    }

    /// A `"wait"` call: counts itself in, waits for the gate, counts itself out.
    fn pass_gate(&self) {
        let mut gate = self.gate.lock().unwrap();
        gate.entered += 1;
        gate.active += 1;
        gate.peak = gate.peak.max(gate.active);
        self.changed.notify_all();
        let mut gate = self.changed.wait_while(gate, |gate| !gate.open).unwrap();
        gate.active -= 1;
    }
}

impl PlanHandler for Planner {
    fn plan(&self, request: PlanRequest) -> Result<PlanResponse, ApiError> {
        self.seen.lock().unwrap().push(request.clone());
        match request.task.as_str() {
            "panic" => panic!("cued panic"),
            "wait" => self.pass_gate(),
            task => {
                if let Some(code) = task.strip_prefix("fail:") {
                    let code: ErrorCode = serde_json::from_str(&format!("\"{code}\"")).unwrap();
                    return Err(ApiError::new(code, format!("cued {code:?}")));
                }
            }
        }
        Ok(answer(&request))
    }

    fn health(&self) -> Health {
        health()
    }
}

fn health() -> Health {
    Health {
        status: "ok".into(),
        scene: "test_scene".into(),
        nodes: 42,
        embedder: "hashing".into(),
        reasoner: "offline".into(),
    }
}

/// The fixed plan: to the kitchen sink.
fn answer(request: &PlanRequest) -> PlanResponse {
    PlanResponse {
        session: request.session.clone(),
        method: request.method,
        reasoner: "offline".into(),
        subtasks: vec![request.task.clone()],
        plan: vec![PlanStep {
            action: "goto".into(),
            id: "object_0_6_52".into(),
            tag: "sink".into(),
            kind: TargetKind::Object,
            position: [1.0, 2.0, 0.9],
            via: vec![[0.5, 1.0, 0.0]],
            subtask: 0,
        }],
        plan_text: "[goto(object_0_6_52[sink])]".into(),
        graph_ids: vec!["room_6".into(), "object_0_6_52".into()],
        graph_text: "room_6[kitchen]: object_0_6_52[sink]".into(),
        graph_updates: vec![],
        tokens: TokenFigures {
            encoding: "o200k_base".into(),
            graph_tokens: 12,
            full_graph_tokens: 1200,
            calls: 2,
            rgtr: 0.99,
            prompt_tokens: 0,
            completion_tokens: 0,
        },
        iterations: 1,
        selected: Vec::new(),
        latency_ms: 3.5,
    }
}

/// The service over `planner`.
fn running(planner: &Arc<Planner>, settings: ServiceSettings) -> Running {
    let handler: Arc<dyn PlanHandler> = planner.clone();
    Running::start(handler, settings)
}

/// `POST /v1/plan` with a JSON body and these extra header lines.
fn post_plan(address: SocketAddr, extra: &[&str], body: &[u8]) -> Reply {
    let mut head = format!(
        "POST {PLAN_PATH} HTTP/1.1\r\nContent-Type: application/json\r\nContent-Length: {}",
        body.len()
    );
    for line in extra {
        head.push_str("\r\n");
        head.push_str(line);
    }
    exchange(address, &head, body)
}

fn post_task(address: SocketAddr, task: &str) -> Reply {
    post_plan(address, &[], format!(r#"{{"task":"{task}"}}"#).as_bytes())
}

fn get(address: SocketAddr, path: &str) -> Reply {
    exchange(address, &format!("GET {path} HTTP/1.1"), b"")
}

fn request() -> PlanRequest {
    PlanRequest {
        task: "wash the cup, then go to bed".into(),
        pose: Some(Pose {
            position: [1.0, 2.0, 0.0],
            yaw: 0.5,
        }),
        feedback: vec![
            Feedback::ObjectMissing { id: "cup_1".into() },
            Feedback::PassageBlocked {
                from: "room_1".into(),
                to: "room_2".into(),
            },
        ],
        session: Some("session-7".into()),
        method: Method::Sayplan,
    }
}

fn started(settings: ServiceSettings) -> (Arc<Planner>, Running) {
    let planner = Arc::new(Planner::default());
    let running = running(&planner, settings);
    (planner, running)
}

fn with_token() -> ServiceSettings {
    ServiceSettings {
        token: Some("s3cret-token".into()),
        ..ServiceSettings::default()
    }
}

#[test]
fn a_plan_request_round_trips() {
    let (planner, service) = started(ServiceSettings::default());
    let sent = request();
    let reply = post_plan(service.address, &[], &serde_json::to_vec(&sent).unwrap());
    let plan = reply.plan();
    assert_eq!(plan, answer(&sent));
    assert_eq!(plan.session.as_deref(), Some("session-7"));
    assert_eq!(planner.seen(), vec![sent]);
}

#[test]
fn a_content_type_with_parameters_is_json() {
    let (_, service) = started(ServiceSettings::default());
    let reply = exchange(
        service.address,
        &format!(
            "POST {PLAN_PATH} HTTP/1.1\r\nContent-Type: Application/JSON; charset=utf-8\r\nContent-Length: 15"
        ),
        br#"{"task":"find"}"#,
    );
    assert_eq!(reply.plan().subtasks, vec!["find".to_string()]);
}

#[test]
fn healthz_reports_the_planners_health_without_a_token() {
    let (_, service) = started(with_token());
    let reply = get(service.address, HEALTH_PATH);
    assert_eq!(reply.status, 200, "{reply:?}");
    assert_eq!(reply.header("content-type"), Some("application/json"));
    let reported: Health = serde_json::from_slice(&reply.body).unwrap();
    assert_eq!(reported, health());
}

#[test]
fn plans_need_the_right_bearer_token_when_one_is_set() {
    let (planner, service) = started(with_token());
    let body = br#"{"task":"find the cup"}"#;

    let missing = post_plan(service.address, &[], body);
    assert_eq!(missing.status, 401);
    assert_eq!(missing.error().code, ErrorCode::Unauthorized);
    assert!(
        missing
            .header("www-authenticate")
            .unwrap()
            .starts_with("Bearer")
    );

    for wrong in [
        "Authorization: Bearer s3cret-tokeN",
        "Authorization: Bearer s3cret-token-and-more",
        "Authorization: Basic s3cret-token",
        "Authorization: s3cret-token",
    ] {
        let reply = post_plan(service.address, &[wrong], body);
        assert_eq!(reply.status, 401, "{wrong}");
        assert_eq!(reply.error().code, ErrorCode::Unauthorized);
        assert!(reply.header("www-authenticate").is_some(), "{wrong}");
    }
    assert!(
        planner.seen().is_empty(),
        "the planner was called unauthorised"
    );

    let right = post_plan(
        service.address,
        &["Authorization: Bearer s3cret-token"],
        body,
    );
    assert_eq!(right.plan().subtasks, vec!["find the cup".to_string()]);
    assert_eq!(planner.seen().len(), 1);
}

#[test]
fn an_oversized_body_is_refused_with_413() {
    let (planner, service) = started(ServiceSettings {
        max_body_bytes: 1024,
        ..ServiceSettings::default()
    });
    // A valid request, only too long.
    let long = format!(r#"{{"task":"{}"}}"#, "a".repeat(2000));
    let reply = post_plan(service.address, &[], long.as_bytes());
    assert_eq!(reply.status, 413, "{reply:?}");
    let error = reply.error();
    assert_eq!(error.code, ErrorCode::PayloadTooLarge);
    assert!(error.message.contains("1024"), "{}", error.message);

    // Without a declared length, refused once the limit is read.
    let chunked = exchange(
        service.address,
        &format!(
            "POST {PLAN_PATH} HTTP/1.1\r\nContent-Type: application/json\r\nTransfer-Encoding: chunked"
        ),
        format!("{:x}\r\n{long}\r\n0\r\n\r\n", long.len()).as_bytes(),
    );
    assert_eq!(chunked.status, 413, "{chunked:?}");
    assert_eq!(chunked.error().code, ErrorCode::PayloadTooLarge);

    // Refused from the declared length alone, before any body is sent.
    let declared = exchange(
        service.address,
        &format!(
            "POST {PLAN_PATH} HTTP/1.1\r\nContent-Type: application/json\r\nContent-Length: 5000"
        ),
        b"",
    );
    assert_eq!(declared.status, 413, "{declared:?}");
    assert_eq!(declared.error().code, ErrorCode::PayloadTooLarge);

    let fits = format!(r#"{{"task":"{}"}}"#, "a".repeat(1000));
    assert_eq!(post_plan(service.address, &[], fits.as_bytes()).status, 200);
    assert_eq!(planner.seen().len(), 1);
}

/// The 400 message for `body`.
fn bad_request_message(address: SocketAddr, body: &str) -> String {
    let reply = post_plan(address, &[], body.as_bytes());
    assert_eq!(reply.status, 400, "{body}: {reply:?}");
    let error = reply.error();
    assert_eq!(error.code, ErrorCode::BadRequest);
    error.message
}

#[test]
fn invalid_bodies_are_refused_naming_what_is_wrong() {
    let (planner, service) = started(ServiceSettings::default());
    let address = service.address;
    let malformed = bad_request_message(address, r#"{"task": "find"#);
    assert!(malformed.contains("EOF"), "{malformed}");

    let unknown = bad_request_message(address, r#"{"task":"find","tsak":"x"}"#);
    assert!(unknown.contains("unknown field `tsak`"), "{unknown}");

    let wrong_type = bad_request_message(address, r#"{"task":5}"#);
    assert!(
        wrong_type.contains("`task`") && wrong_type.contains("integer"),
        "{wrong_type}"
    );

    let nested = bad_request_message(
        address,
        r#"{"task":"find","feedback":[{"kind":"object_missing","id":"a"},{"kind":"object_missing"}]}"#,
    );
    assert!(
        nested.contains("feedback[1]") && nested.contains("`id`"),
        "{nested}"
    );

    let missing = bad_request_message(address, r#"{"session":"s"}"#);
    assert!(missing.contains("missing field `task`"), "{missing}");

    for wordless in ["", "  ", "?!.", "- , ;", "\\u2014", "🙂 ✓"] {
        let message = bad_request_message(address, &format!(r#"{{"task":"{wordless}"}}"#));
        assert!(
            message.contains("`task`") && message.contains("no words"),
            "{wordless:?}: {message}"
        );
    }

    let trailing = bad_request_message(address, r#"{"task":"find"} {}"#);
    assert!(trailing.contains("after the request"), "{trailing}");

    assert!(planner.seen().is_empty());
}

#[test]
fn a_body_not_declared_as_json_is_refused() {
    let (planner, service) = started(ServiceSettings::default());
    let body = br#"{"task":"find"}"#;
    let plain = exchange(
        service.address,
        &format!(
            "POST {PLAN_PATH} HTTP/1.1\r\nContent-Type: text/plain\r\nContent-Length: {}",
            body.len()
        ),
        body,
    );
    assert_eq!(plain.status, 400);
    assert!(plain.error().message.contains("text/plain"));
    let undeclared = exchange(
        service.address,
        &format!(
            "POST {PLAN_PATH} HTTP/1.1\r\nContent-Length: {}",
            body.len()
        ),
        body,
    );
    assert_eq!(undeclared.status, 400);
    assert!(undeclared.error().message.contains("Content-Type"));
    assert!(planner.seen().is_empty());
}

#[test]
fn unknown_paths_and_wrong_methods_answer_json() {
    let (_, service) = started(ServiceSettings::default());
    let unknown = get(service.address, "/v2/plan");
    assert_eq!(unknown.status, 404);
    let error = unknown.error();
    assert_eq!(error.code, ErrorCode::NotFound);
    assert!(error.message.contains("/v2/plan"), "{}", error.message);

    let wrong = get(service.address, PLAN_PATH);
    assert_eq!(wrong.status, 405);
    assert_eq!(wrong.error().code, ErrorCode::NotFound);
    assert_eq!(wrong.header("allow"), Some("POST"));

    let delete = exchange(
        service.address,
        &format!("DELETE {HEALTH_PATH} HTTP/1.1"),
        b"",
    );
    assert_eq!(delete.status, 405);
    assert_eq!(delete.error().code, ErrorCode::NotFound);
    assert!(delete.header("allow").unwrap().contains("GET"));
}

#[test]
fn a_plan_slower_than_the_timeout_answers_504() {
    let (planner, service) = started(ServiceSettings {
        plan_timeout: Duration::from_millis(100),
        ..ServiceSettings::default()
    });
    let reply = post_task(service.address, "wait");
    planner.open_gate();
    assert_eq!(reply.status, 504, "{reply:?}");
    let error = reply.error();
    assert_eq!(error.code, ErrorCode::Timeout);
    assert!(error.code.retryable());
}

#[test]
fn waiting_for_a_slot_counts_in_the_timeout() {
    let (planner, service) = started(ServiceSettings {
        plan_timeout: Duration::from_millis(200),
        max_concurrent: 1,
        ..ServiceSettings::default()
    });
    let address = service.address;
    let first = std::thread::spawn(move || post_task(address, "wait"));
    planner.await_entered(1);
    // The one slot is held by the gated plan until the gate opens, even after its own
    // request has timed out.
    let second = post_task(address, "find the cup");
    planner.open_gate();
    assert_eq!(second.status, 504, "{second:?}");
    assert_eq!(second.error().code, ErrorCode::Timeout);
    assert_eq!(first.join().unwrap().status, 504);
    assert_eq!(
        planner.seen().len(),
        1,
        "the waiting request reached the planner"
    );
}

#[test]
fn a_panicking_planner_costs_one_500_and_the_service_goes_on() {
    let (planner, service) = started(ServiceSettings::default());
    let reply = post_task(service.address, "panic");
    assert_eq!(reply.status, 500, "{reply:?}");
    let error = reply.error();
    assert_eq!(error.code, ErrorCode::Internal);
    assert!(error.message.contains("panicked"), "{}", error.message);

    assert_eq!(
        post_task(service.address, "find the cup")
            .plan()
            .subtasks
            .len(),
        1
    );
    assert_eq!(get(service.address, HEALTH_PATH).status, 200);
    assert_eq!(planner.seen().len(), 2);
}

#[test]
fn the_planners_errors_answer_with_their_codes_statuses() {
    let (_, service) = started(ServiceSettings::default());
    let codes = [
        ErrorCode::BadRequest,
        ErrorCode::Unauthorized,
        ErrorCode::NotFound,
        ErrorCode::RequestTimeout,
        ErrorCode::PayloadTooLarge,
        ErrorCode::UnknownNode,
        ErrorCode::NotPlannable,
        ErrorCode::ModelError,
        ErrorCode::Timeout,
        ErrorCode::Internal,
    ];
    for code in codes {
        let name = serde_json::to_string(&code).unwrap();
        let reply = post_task(service.address, &format!("fail:{}", name.trim_matches('"')));
        assert_eq!(reply.status, code.status(), "{code:?}");
        let error = reply.error();
        assert_eq!(error, ApiError::new(code, format!("cued {code:?}")));
    }
}

/// `count` plan requests that wait in the planner until its gate opens, each on a thread
/// of its own, once `entered` of them are in the planner.
fn gated(
    planner: &Planner,
    address: SocketAddr,
    count: usize,
    entered: usize,
) -> Vec<std::thread::JoinHandle<Reply>> {
    let clients = (0..count)
        .map(|_| std::thread::spawn(move || post_task(address, "wait")))
        .collect();
    planner.await_entered(entered);
    clients
}

#[test]
fn requests_beyond_max_concurrent_wait_for_a_slot() {
    let (planner, service) = started(ServiceSettings {
        max_concurrent: 2,
        ..ServiceSettings::default()
    });
    let clients = gated(&planner, service.address, 5, 2);
    assert!(
        clients.iter().all(|client| !client.is_finished()),
        "a request was answered while every plan was gated"
    );
    planner.open_gate();
    for client in clients {
        let reply = client.join().unwrap();
        assert_eq!(reply.status, 200, "{reply:?}");
    }
    assert_eq!(planner.peak(), 2);
    assert_eq!(planner.seen().len(), 5);
}

#[test]
fn connections_busy_with_a_request_are_never_evicted() {
    let (planner, service) = started(ServiceSettings {
        max_connections: 4,
        // A slot for the request whose body comes late, besides the two gated plans.
        max_concurrent: 3,
        ..ServiceSettings::default()
    });
    let address = service.address;
    let planning = gated(&planner, address, 2, 2);
    // Headers complete, the service reading the body (it said "100 Continue"), half of
    // which is sent.
    let body = br#"{"task":"find the cup"}"#;
    let mut reading = TcpStream::connect(address).unwrap();
    reading.set_read_timeout(Some(HANG)).unwrap();
    let head = format!(
        "POST {PLAN_PATH} HTTP/1.1\r\nHost: {address}\r\nConnection: close\r\n\
         Content-Type: application/json\r\nContent-Length: {}\r\n\
         Expect: 100-continue\r\n\r\n",
        body.len()
    );
    reading.write_all(head.as_bytes()).unwrap();
    let continued = read_head(&mut reading);
    assert!(continued.starts_with(b"HTTP/1.1 100"), "{continued:?}");
    reading.write_all(&body[..5]).unwrap();
    // Ten times the cap of connections that send nothing: each one that comes evicts one
    // of those before it, never a busy one.
    let held: Vec<TcpStream> = (0..40)
        .map(|_| TcpStream::connect(address).unwrap())
        .collect();
    assert_eq!(get(address, HEALTH_PATH).status, 200);

    reading.write_all(&body[5..]).unwrap();
    assert_eq!(
        read_to_close(&mut reading).plan().subtasks,
        ["find the cup"]
    );
    planner.open_gate();
    for client in planning {
        assert_eq!(client.join().unwrap().status, 200);
    }
    drop(held);
}

#[test]
fn when_every_connection_is_busy_a_newcomer_waits_for_one() {
    let (planner, service) = started(ServiceSettings {
        max_connections: 2,
        ..ServiceSettings::default()
    });
    let address = service.address;
    let planning = gated(&planner, address, 2, 2);
    let mut newcomer = TcpStream::connect(address).unwrap();
    let request =
        format!("GET {HEALTH_PATH} HTTP/1.1\r\nHost: {address}\r\nConnection: close\r\n\r\n");
    newcomer.write_all(request.as_bytes()).unwrap();
    // Health needs no plan slot: admitted, it would be answered at once.
    newcomer
        .set_read_timeout(Some(Duration::from_millis(300)))
        .unwrap();
    let early = newcomer.read(&mut [0; 64]);
    assert!(
        early.as_ref().is_err_and(|e| matches!(
            e.kind(),
            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
        )),
        "answered or closed while every connection was busy: {early:?}"
    );
    planner.open_gate();
    newcomer.set_read_timeout(Some(HANG)).unwrap();
    assert_eq!(read_to_close(&mut newcomer).status, 200);
    for client in planning {
        assert_eq!(client.join().unwrap().status, 200);
    }
}

#[test]
fn shutdown_lets_the_request_in_flight_finish() {
    let (planner, service) = started(ServiceSettings::default());
    let address = service.address;
    let in_flight = std::thread::spawn(move || post_task(address, "wait"));
    planner.await_entered(1);
    let stopping = std::thread::spawn(move || service.stop());
    planner.open_gate();
    assert_eq!(in_flight.join().unwrap().status, 200);
    stopping.join().unwrap().unwrap();
    assert!(
        TcpStream::connect(address).is_err(),
        "still accepting after shutdown"
    );
}

/// Arbitrary bytes, and arbitrary bytes after the start of a valid request.
fn bodies() -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        vec(any::<u8>(), 0..512),
        vec(any::<u8>(), 0..512).prop_map(|tail| {
            let mut body = br#"{"task":"find the cup","#.to_vec();
            body.extend(tail);
            body
        }),
    ]
}

#[test]
fn random_bodies_always_get_a_json_reply() {
    let (_, service) = started(ServiceSettings::default());
    let mut runner = TestRunner::new(Config::with_cases(128));
    runner
        .run(&bodies(), |body| {
            let reply = post_plan(service.address, &[], &body);
            // Only a body that happens to be a valid request may be planned.
            if reply.status == 200 {
                reply.plan();
            } else {
                prop_assert_eq!(reply.status, 400);
                prop_assert_eq!(reply.error().code, ErrorCode::BadRequest);
            }
            Ok(())
        })
        .unwrap();
    assert_eq!(get(service.address, HEALTH_PATH).status, 200);
}

/// A TCP forwarder in front of the service that counts the plan requests passing through
/// it (their request lines), so a test sees how often a client really asked.
struct CountingProxy {
    address: SocketAddr,
    requests: Arc<AtomicUsize>,
}

impl CountingProxy {
    /// Forwards every connection to `upstream`, on threads that end with their connection
    /// (the accepting one with the test process).
    fn start(upstream: SocketAddr) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let address = listener.local_addr().unwrap();
        let requests = Arc::new(AtomicUsize::new(0));
        let counter = Arc::clone(&requests);
        std::thread::spawn(move || {
            for client in listener.incoming() {
                let client = client.unwrap();
                let server = TcpStream::connect(upstream).unwrap();
                let (reply_from, reply_to) =
                    (server.try_clone().unwrap(), client.try_clone().unwrap());
                std::thread::spawn(move || forward(reply_from, reply_to, None));
                let counter = Arc::clone(&counter);
                std::thread::spawn(move || forward(client, server, Some(&counter)));
            }
        });
        Self { address, requests }
    }

    fn requests(&self) -> usize {
        self.requests.load(Ordering::SeqCst)
    }
}

/// Copies `from` to `to` until `from` ends, counting plan request lines into `counter`
/// before forwarding them.
fn forward(mut from: TcpStream, mut to: TcpStream, counter: Option<&AtomicUsize>) {
    let line = format!("POST {PLAN_PATH} HTTP/1.1\r\n").into_bytes();
    let mut unmatched = Vec::new();
    let mut buffer = [0; 4096];
    while let Ok(read @ 1..) = from.read(&mut buffer) {
        unmatched.extend_from_slice(&buffer[..read]);
        let found = unmatched.windows(line.len()).filter(|w| *w == line).count();
        if let Some(counter) = counter {
            counter.fetch_add(found, Ordering::SeqCst);
        }
        // Keep what may be the start of a line split across reads.
        let keep = unmatched.len().min(line.len() - 1);
        unmatched.drain(..unmatched.len() - keep);
        if to.write_all(&buffer[..read]).is_err() {
            break;
        }
    }
    let _ = to.shutdown(Shutdown::Write);
}

#[test]
fn the_daemons_client_asks_once_for_a_task_without_words() {
    let (planner, service) = started(ServiceSettings::default());
    let proxy = CountingProxy::start(service.address);
    let client = GcotClient::new(ClientSettings {
        base_url: format!("http://{}", proxy.address),
        token: None,
        timeout: HANG,
        retries: 3,
        backoff: Duration::from_millis(10),
    })
    .unwrap();
    let ask = |task: &str| {
        let mut sent = request();
        sent.task = task.into();
        match client.plan(&sent) {
            Err(ClientError::Service {
                error, attempts, ..
            }) => (error.code, attempts),
            other => panic!("{task:?}: {other:?}"),
        }
    };
    for (asked, task) in (1..).zip(["", " \t\n ", "?!...", "— ;"]) {
        assert_eq!(ask(task), (ErrorCode::BadRequest, 1), "{task:?}");
        assert_eq!(proxy.requests(), asked, "{task:?} was asked again");
    }
    assert!(planner.seen().is_empty());
    // The count sees retries: a model error is asked 1 + 3 times.
    assert_eq!(ask("fail:model_error"), (ErrorCode::ModelError, 4));
    assert_eq!(proxy.requests(), 4 + 4);
}
