//! The `serp-gcot` binary as a child process, and clients of it.

use std::net::TcpListener;
use std::process::Child;
use std::time::Duration;

use serp_gcot_api::client::{ClientSettings, GcotClient};

/// The binary cargo built for these tests.
pub const BIN: &str = env!("CARGO_BIN_EXE_serp-gcot");

/// A port nothing listens on right now.
pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// Kills the service (SIGKILL) when the test ends, passing or not.
pub struct Service(pub Child);

impl Drop for Service {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A client of the service on `port` of 127.0.0.1, sending `token`.
pub fn client(port: u16, token: Option<&str>) -> GcotClient {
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
