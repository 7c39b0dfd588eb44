//! The `serp-gcot` binary: `serve` over a real socket with the daemon's client, and
//! clear failures on bad arguments.

mod common;

use std::net::TcpListener;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use serp_gcot_api::client::{ClientSettings, GcotClient};
use serp_gcot_api::{Method, PlanRequest};

const BIN: &str = env!("CARGO_BIN_EXE_serp-gcot");

/// A port nothing listens on right now.
fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// Kills the service when the test ends, passing or not.
struct Service(Child);

impl Drop for Service {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn client(port: u16, token: Option<&str>) -> GcotClient {
    GcotClient::new(ClientSettings {
        base_url: format!("http://127.0.0.1:{port}"),
        token: token.map(str::to_owned),
        timeout: Duration::from_secs(5),
        // The service needs a moment to embed the graph and bind: connection refused is
        // retried with backoff.
        retries: 8,
        backoff: Duration::from_millis(100),
    })
    .unwrap()
}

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
