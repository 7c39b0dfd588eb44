//! The `serp-gcot` binary: `serve` over a real socket with the daemon's client, running
//! out of file descriptors without stopping, and clear failures on bad arguments.

mod common;

use std::net::TcpStream;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::binary::{BIN, Service, client, free_port};
use serp_gcot_api::{Method, PlanRequest};

#[test]
fn serve_answers_health_and_plans_over_http() {
    let port = free_port();
    let _service = Service(
        Command::new(BIN)
            .args(["serve", "--graph"])
            .arg(common::fixture("home.json"))
            .args(["--listen", &format!("127.0.0.1:{port}")])
            .args(["--token-env", "SERP_GCOT_TEST_TOKEN"])
            .env("SERP_GCOT_TEST_TOKEN", "s3cret")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let health = client(port, None).health().unwrap();
    assert_eq!(
        (health.scene.as_str(), health.reasoner.as_str()),
        ("home", "offline")
    );
    assert!(
        health.embedder.contains("not a language model"),
        "{}",
        health.embedder
    );

    let request = PlanRequest {
        task: "go to the study and then water the plant".into(),
        pose: None,
        feedback: vec![],
        session: Some("cli".into()),
        method: Method::Gcot,
    };
    let denied = client(port, None).plan(&request).unwrap_err();
    assert_eq!(denied.code(), Some(serp_gcot_api::ErrorCode::Unauthorized));
    let plan = client(port, Some("s3cret")).plan(&request).unwrap();
    assert_eq!(plan.plan[0].id, "study");
    assert_eq!(plan.plan.last().map(|s| s.id.as_str()), Some("plant"));
    assert_eq!(plan.session.as_deref(), Some("cli"));
}

/// The open-file limit the service runs under in the descriptor test.
const FEW_FDS: usize = 64;

/// The `count` values of the service's "accept failed" log lines, in order.
fn accept_failure_counts(log: &std::path::Path) -> Vec<u64> {
    let text = std::fs::read_to_string(log).unwrap();
    text.lines()
        .filter(|line| line.contains("accept failed"))
        .map(|line| {
            assert!(line.contains("Too many open files"), "{line}");
            let count = line
                .split("count=")
                .nth(1)
                .unwrap_or_else(|| panic!("{line}"));
            count.split(' ').next().unwrap().parse().unwrap()
        })
        .collect()
}

#[test]
fn serve_outlives_running_out_of_file_descriptors() {
    let port = free_port();
    let log = tempfile::NamedTempFile::new().unwrap();
    let mut service = Service(
        Command::new("sh")
            .arg("-c")
            .arg(format!("ulimit -n {FEW_FDS} && exec \"$0\" \"$@\""))
            .arg(BIN)
            .args(["serve", "--graph"])
            .arg(common::fixture("home.json"))
            .args(["--listen", &format!("127.0.0.1:{port}")])
            // Only running out of descriptors limits the connections here.
            .args(["--header-timeout-s", "60", "--idle-timeout-s", "60"])
            .env("NO_COLOR", "1")
            .stdout(Stdio::null())
            .stderr(log.reopen().unwrap())
            .spawn()
            .unwrap(),
    );
    assert_eq!(client(port, None).health().unwrap().status, "ok");

    // More connections than the service has descriptors: the rest wait in the listen
    // backlog while accepting them fails with EMFILE.
    let held: Vec<TcpStream> = (0..2 * FEW_FDS)
        .map(|_| TcpStream::connect(("127.0.0.1", port)).unwrap())
        .collect();
    let started = Instant::now();
    let counts = loop {
        let counts = accept_failure_counts(log.path());
        if counts.len() >= 2 {
            break counts;
        }
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "logged {counts:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    // Lines a second apart, each counting the failures since the last: with 100 ms
    // between tries about 10 (a loop that did not back off would count thousands).
    assert_eq!(counts[0], 1, "{counts:?}");
    assert!((2..=30).contains(&counts[1]), "{counts:?}");
    assert!(
        service.0.try_wait().unwrap().is_none(),
        "the service exited"
    );

    drop(held);
    assert_eq!(client(port, None).health().unwrap().status, "ok");
}

#[test]
fn bad_arguments_fail_with_a_message_naming_the_problem() {
    let missing = Command::new(BIN)
        .args(["serve", "--graph", "/nonexistent/graph.json"])
        .output()
        .unwrap();
    assert!(!missing.status.success());
    let text = String::from_utf8_lossy(&missing.stderr);
    assert!(text.contains("/nonexistent/graph.json"), "{text}");

    let unset = Command::new(BIN)
        .args(["serve", "--graph"])
        .arg(common::fixture("home.json"))
        .args(["--token-env", "SERP_GCOT_SURELY_UNSET"])
        .env_remove("SERP_GCOT_SURELY_UNSET")
        .output()
        .unwrap();
    assert!(!unset.status.success());
    assert!(String::from_utf8_lossy(&unset.stderr).contains("SERP_GCOT_SURELY_UNSET"));

    let minilm = Command::new(BIN)
        .args([
            "bench",
            "--embedder",
            "minilm",
            "--minilm-dir",
            "/nonexistent",
        ])
        .output()
        .unwrap();
    assert!(!minilm.status.success());
    assert!(
        String::from_utf8_lossy(&minilm.stderr)
            .to_lowercase()
            .contains("minilm")
    );
}
