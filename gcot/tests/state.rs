//! `serp-gcot serve --state FILE` end to end: the real binary over real HTTP, killed with
//! SIGKILL and started again over the same file; a torn last record and garbage in the
//! middle of the file; updates that no longer fit the graph; feedback that cannot be
//! written (a file size limit), which is then not applied either; `state list` and
//! `state clear`, refused while a server holds the file.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use common::binary::{BIN, Service, client, free_port};
use serp_gcot::{Change, StateFile, Update};
use serp_gcot_api::client::{ClientError, ClientSettings, GcotClient};
use serp_gcot_api::{Feedback, Method, PlanRequest, PlanResponse, Pose};
use serp_journal::Journal;

/// The paper's example instruction: a sink, then a bed.
const EXAMPLE: &str = "wash hands since hands are dirty, then rest because I lack sleep";
/// A pose in the living room, metres.
const LIVING_ROOM: [f64; 3] = [2.0, 8.0, 0.0];
/// The door between the living room and the corridor (home.json), metres.
const LIVING_CORRIDOR_DOOR: [f64; 3] = [4.0, 7.0, 1.0];

/// `serp-gcot serve` over the home graph, keeping its state in a file, its log in another.
struct Server {
    service: Service,
    port: u16,
    log: PathBuf,
}

impl Server {
    /// Starts the binary and waits until it answers health.
    fn start(state: &Path, log: &Path) -> Self {
        let port = free_port();
        let child = Command::new(BIN)
            .args(["serve", "--graph"])
            .arg(common::fixture("home.json"))
            .args(["--listen", &format!("127.0.0.1:{port}")])
            .arg("--state")
            .arg(state)
            .env("RUST_LOG", "info")
            .env("NO_COLOR", "1")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(log).unwrap())
            .spawn()
            .unwrap();
        let server = Self {
            service: Service(child),
            port,
            log: log.to_path_buf(),
        };
        assert_eq!(client(port, None).health().unwrap().status, "ok");
        server
    }

    /// Plans `request`; the answer without its latency (the one field that varies).
    fn plan(&self, request: &PlanRequest) -> PlanResponse {
        let mut response = client(self.port, None).plan(request).unwrap();
        response.latency_ms = 0.0;
        response
    }

    /// Rooms and objects the server's graph has now.
    fn nodes(&self) -> u64 {
        client(self.port, None).health().unwrap().nodes
    }

    /// What it has logged so far.
    fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap()
    }

    /// SIGKILL: no shutdown, nothing flushed that was not already.
    fn kill(mut self) {
        self.service.0.kill().unwrap();
        self.service.0.wait().unwrap();
    }
}

/// The example task from the living room after `feedback`, in `session`.
fn request(feedback: Vec<Feedback>, session: Option<&str>) -> PlanRequest {
    PlanRequest {
        task: EXAMPLE.to_owned(),
        pose: Some(Pose {
            position: LIVING_ROOM,
            yaw: 0.0,
        }),
        feedback,
        session: session.map(str::to_owned),
        method: Method::Gcot,
    }
}

/// The example task without feedback or session: the request compared across restarts.
fn probe() -> PlanRequest {
    request(vec![], None)
}

fn missing(id: &str) -> Feedback {
    Feedback::ObjectMissing { id: id.to_owned() }
}

fn blocked(from: &str, to: &str) -> Feedback {
    Feedback::PassageBlocked {
        from: from.to_owned(),
        to: to.to_owned(),
    }
}

/// Asserts the plan goes to `expected` (ids), in order.
fn assert_goes_to(r: &PlanResponse, expected: &[&str]) {
    let ids: Vec<&str> = r.plan.iter().map(|s| s.id.as_str()).collect();
    assert_eq!(ids, expected, "{}", r.plan_text);
}

/// Whether a plan passes through the door at `door`.
fn passes(r: &PlanResponse, door: [f64; 3]) -> bool {
    r.plan.iter().any(|s| s.via.contains(&door))
}

/// `serp-gcot state <action> --state <state>`.
fn state_command(action: &str, state: &Path) -> Output {
    Command::new(BIN)
        .args(["state", action, "--state"])
        .arg(state)
        .output()
        .unwrap()
}

/// The lines of `state list`.
fn listed(state: &Path) -> Vec<String> {
    let out = state_command("list", state);
    assert!(out.status.success(), "{out:?}");
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(str::to_owned)
        .collect()
}

/// Each line with its leading unix time cut off.
fn without_time(lines: &[String]) -> Vec<&str> {
    lines
        .iter()
        .map(|l| {
            let (time, rest) = l.split_once(' ').unwrap();
            assert!(time.parse::<u64>().is_ok(), "{l}");
            rest
        })
        .collect()
}

/// The byte ranges of the intact records of a state file.
fn record_ranges(state: &Path) -> Vec<(usize, usize)> {
    Journal::read(state, serp_gcot::state::FORMAT)
        .unwrap()
        .records
        .iter()
        .map(|r| (r.start as usize, r.end as usize))
        .collect()
}

#[test]
fn feedback_survives_kill_9_and_the_same_request_gets_the_same_plan() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("gcot.state");
    let server = Server::start(&state, &dir.path().join("first.log"));
    assert!(server.log().contains("replayed 0 of 0"), "{}", server.log());
    let all_nodes = server.nodes();

    let baseline = server.plan(&probe());
    assert_goes_to(
        &baseline,
        &["kitchen", "kitchen_sink", "bedroom_1", "bed_1"],
    );

    // The kitchen sink is gone, the door to the corridor is shut, and the robot got
    // stuck by the door of bedroom 2 (which blocks that door).
    let feedback = vec![
        missing("kitchen_sink"),
        blocked("living_room", "corridor"),
        Feedback::StuckAt {
            position: [6.0, 8.0, 0.0],
        },
    ];
    let replanned = server.plan(&request(feedback, Some("robot-1")));
    assert_eq!(
        replanned.graph_updates.len(),
        3,
        "{:?}",
        replanned.graph_updates
    );
    let before = server.plan(&probe());
    assert_goes_to(
        &before,
        &["bathroom", "bathroom_sink", "bedroom_1", "bed_1"],
    );
    assert!(!passes(&before, LIVING_CORRIDOR_DOOR), "{:?}", before.plan);
    assert_eq!(
        without_time(&listed(&state)),
        [
            "object_removed kitchen_sink session=robot-1",
            "passage_blocked living_room~corridor session=robot-1",
            "passage_blocked corridor~bedroom_2 stuck_at=(6, 8, 0) session=robot-1",
        ]
    );
    server.kill();

    let server = Server::start(&state, &dir.path().join("second.log"));
    assert!(
        server
            .log()
            .contains("GCOT state: replayed 3 of 3 kept updates"),
        "{}",
        server.log()
    );
    assert_eq!(server.plan(&probe()), before);
    assert_eq!(server.nodes(), all_nodes - 1);
    // The removed sink is remembered as removed: reporting it again is no error.
    let again = server.plan(&request(vec![missing("kitchen_sink")], None));
    assert_eq!(again.graph_updates, ["kitchen_sink was already removed"]);
    assert_eq!(
        listed(&state).len(),
        3,
        "a report that changed nothing is not kept"
    );
}

#[test]
fn a_torn_last_record_loses_only_the_last_update_and_garbage_in_the_middle_is_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("gcot.state");
    let server = Server::start(&state, &dir.path().join("first.log"));
    let all_nodes = server.nodes();
    server.plan(&request(vec![blocked("living_room", "corridor")], None));
    let blocked_only = server.plan(&probe());
    server.plan(&request(vec![missing("kitchen_sink")], None));
    let both = server.plan(&probe());
    assert_ne!(blocked_only, both);
    server.kill();
    let bytes = std::fs::read(&state).unwrap();
    let ranges = record_ranges(&state);
    assert_eq!(ranges.len(), 2);
    assert_eq!(ranges[1].1, bytes.len());

    // Torn: the last record loses its last 3 bytes, as a crash mid-write leaves it.
    std::fs::write(&state, &bytes[..bytes.len() - 3]).unwrap();
    let server = Server::start(&state, &dir.path().join("torn.log"));
    let log = server.log();
    assert!(log.contains("WARN") && log.contains("torn"), "{log}");
    assert!(log.contains("replayed 1 of 1"), "{log}");
    assert_eq!(server.plan(&probe()), blocked_only);
    assert_eq!(server.nodes(), all_nodes, "the sink is back");
    let listing = listed(&state);
    assert_eq!(listing.len(), 2, "{listing:?}");
    assert!(listing[1].starts_with("skipped bytes") && listing[1].contains("torn"));
    // The next update goes after the intact record, the torn bytes cut off first.
    server.plan(&request(vec![missing("kitchen_sink")], None));
    assert_eq!(server.plan(&probe()), both);
    server.kill();
    assert_eq!(
        without_time(&listed(&state)),
        [
            "passage_blocked living_room~corridor",
            "object_removed kitchen_sink"
        ]
    );

    // Garbage between the two records: skipped with a warning, both updates kept.
    let (_, first_end) = ranges[0];
    let mut damaged = bytes[..first_end].to_vec();
    damaged.extend_from_slice(b"\xFF\x00 not a record \xFFGCS");
    damaged.extend_from_slice(&bytes[first_end..]);
    std::fs::write(&state, &damaged).unwrap();
    let server = Server::start(&state, &dir.path().join("garbage.log"));
    let log = server.log();
    assert!(
        log.contains("WARN") && log.contains("corrupt record"),
        "{log}"
    );
    assert!(log.contains("replayed 2 of 2"), "{log}");
    assert_eq!(server.plan(&probe()), both);
    server.plan(&request(vec![blocked("corridor", "bedroom_2")], None));
    server.kill();
    let listing = listed(&state);
    assert_eq!(listing.len(), 4, "{listing:?}");
    assert!(listing[3].starts_with("skipped bytes") && listing[3].contains("corrupt"));
    assert_eq!(
        std::fs::read(&state).unwrap()[..damaged.len()],
        damaged[..],
        "nothing before the new record was rewritten"
    );
}

#[test]
fn an_update_that_no_longer_fits_the_graph_is_skipped_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("gcot.state");
    let (mut file, kept) = StateFile::open(&state).unwrap();
    assert!(kept.updates.is_empty());
    let update = |change| Update {
        time_unix_s: 1_700_000_000,
        session: None,
        change,
    };
    file.append(&[
        update(Change::ObjectRemoved {
            id: "unicorn".into(),
        }),
        update(Change::PassageBlocked {
            from: "living_room".into(),
            to: "corridor".into(),
            stuck_at: None,
        }),
        update(Change::PassageBlocked {
            from: "kitchen".into(),
            to: "study".into(),
            stuck_at: None,
        }),
    ])
    .unwrap();
    drop(file);

    let server = Server::start(&state, &dir.path().join("serve.log"));
    let log = server.log();
    let warned = |what: &str| {
        log.lines()
            .any(|l| l.contains("WARN") && l.contains("no longer fits") && l.contains(what))
    };
    assert!(warned("object_removed unicorn"), "{log}");
    assert!(warned("passage_blocked kitchen~study"), "{log}");
    assert!(log.contains("replayed 1 of 3"), "{log}");
    assert!(!passes(&server.plan(&probe()), LIVING_CORRIDOR_DOOR));
    server.kill();
    assert_eq!(listed(&state).len(), 3, "skipped updates stay in the file");
}

#[test]
fn feedback_that_cannot_be_kept_is_not_applied() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("gcot.state");
    let port = free_port();
    // Files the server writes may grow to 512 bytes (`ulimit -f 1`); a write beyond fails
    // with EFBIG (SIGXFSZ ignored, as it stays across exec). The log goes to a pipe.
    let service = Service(
        Command::new("sh")
            .arg("-c")
            .arg("trap '' XFSZ && ulimit -f 1 && exec \"$0\" \"$@\"")
            .arg(BIN)
            .args(["serve", "--graph"])
            .arg(common::fixture("home.json"))
            .args(["--listen", &format!("127.0.0.1:{port}")])
            .arg("--state")
            .arg(&state)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let client = client(port, None);
    let nodes = client.health().unwrap().nodes;
    // Eight objects of the kitchen in one request: ≈ 100 bytes a record, over the limit.
    let kitchen = [
        "kitchen_sink",
        "fridge",
        "stove",
        "microwave",
        "kettle",
        "kitchen_table",
        "kitchen_chair_1",
        "kitchen_chair_2",
    ];
    let many = request(kitchen.iter().map(|id| missing(id)).collect(), None);
    // Asked once: a 500 is retryable, and every retry would fail alike.
    let once = GcotClient::new(ClientSettings {
        base_url: format!("http://127.0.0.1:{port}"),
        token: None,
        timeout: Duration::from_secs(5),
        retries: 0,
        backoff: Duration::ZERO,
    })
    .unwrap();
    match once.plan(&many) {
        Err(ClientError::Service { status, error, .. }) => {
            assert_eq!(status, 500);
            assert!(error.message.contains("not applied"), "{}", error.message);
            assert!(error.message.contains("gcot.state"), "{}", error.message);
        }
        other => panic!("expected a 500, got {other:?}"),
    }
    assert_eq!(
        client.health().unwrap().nodes,
        nodes,
        "the graph is unchanged"
    );
    assert_eq!(std::fs::metadata(&state).unwrap().len(), 0, "cut back");
    // One that fits is kept and applied.
    let one = client
        .plan(&request(vec![missing("kettle")], None))
        .unwrap();
    assert_eq!(one.graph_updates.len(), 1);
    assert_eq!(client.health().unwrap().nodes, nodes - 1);
    assert_eq!(without_time(&listed(&state)), ["object_removed kettle"]);
    drop(service);
}

#[test]
fn state_list_and_clear_and_clear_is_refused_while_a_server_holds_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("gcot.state");
    let server = Server::start(&state, &dir.path().join("serve.log"));
    let baseline = server.plan(&probe());
    server.plan(&request(vec![missing("kitchen_sink")], Some("s")));

    // Listing works beside the running server; clearing does not.
    assert_eq!(
        without_time(&listed(&state)),
        ["object_removed kitchen_sink session=s"]
    );
    let refused = state_command("clear", &state);
    assert!(!refused.status.success());
    let why = String::from_utf8_lossy(&refused.stderr);
    assert!(
        why.contains("gcot.state") && why.contains("in use by a running `serp-gcot serve"),
        "{why}"
    );
    assert_eq!(listed(&state).len(), 1, "left as it was");
    // Nor can a second server keep its state in the same file.
    let second = Command::new(BIN)
        .args(["serve", "--graph"])
        .arg(common::fixture("home.json"))
        .args(["--listen", &format!("127.0.0.1:{}", free_port())])
        .arg("--state")
        .arg(&state)
        .output()
        .unwrap();
    assert!(!second.status.success());
    assert!(String::from_utf8_lossy(&second.stderr).contains("in use by a running"));
    server.kill();

    let cleared = state_command("clear", &state);
    assert!(cleared.status.success(), "{cleared:?}");
    assert!(String::from_utf8_lossy(&cleared.stderr).contains("cleared 1 kept updates"));
    assert!(listed(&state).is_empty());
    assert_eq!(std::fs::metadata(&state).unwrap().len(), 0);
    let server = Server::start(&state, &dir.path().join("again.log"));
    assert_eq!(server.plan(&probe()), baseline, "the graph as loaded");
    server.kill();

    let missing_file = dir.path().join("none.state");
    for action in ["list", "clear"] {
        let out = state_command(action, &missing_file);
        assert!(!out.status.success(), "{action}");
        assert!(
            String::from_utf8_lossy(&out.stderr).contains("none.state"),
            "{action}"
        );
    }
    assert!(!missing_file.exists(), "neither creates the file");
}
