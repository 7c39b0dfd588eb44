//! Shared helpers of the integration tests.

// Each test crate compiles this module and uses a subset of it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

pub mod binary;
pub mod wire;

/// Path of a file or directory under `gcot/graphs/`.
pub fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("graphs")
        .join(name)
}

/// A change made to a fixture's JSON before it is loaded, to provoke one error.
pub type Edit = Box<dyn FnOnce(&mut serde_json::Value)>;

/// A copy of the `hovsg-mini` export in `dir`; returns the copy's `graph/` path.
pub fn copy_mini(dir: &Path) -> PathBuf {
    let graph = dir.join("graph");
    for sub in ["floors", "rooms", "objects"] {
        std::fs::create_dir_all(graph.join(sub)).unwrap();
        for entry in std::fs::read_dir(fixture("hovsg-mini/graph").join(sub)).unwrap() {
            let path = entry.unwrap().path();
            std::fs::copy(&path, graph.join(sub).join(path.file_name().unwrap())).unwrap();
        }
    }
    graph
}

/// `serve` on its own runtime and thread, on a free port of 127.0.0.1; shut down
/// gracefully by [`stop`](Running::stop) or when dropped.
pub struct Running {
    /// Where it listens.
    pub address: std::net::SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<std::io::Result<()>>>,
}

impl Running {
    /// Serves `handler` with `settings`.
    pub fn start(
        handler: std::sync::Arc<dyn serp_gcot::PlanHandler>,
        settings: serp_gcot::ServiceSettings,
    ) -> Self {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .unwrap();
        let listener = runtime
            .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
            .unwrap();
        let address = listener.local_addr().unwrap();
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let thread = std::thread::spawn(move || {
            let served = runtime.block_on(serp_gcot::serve(listener, handler, settings, async {
                let _ = stopped.await;
            }));
            // A test that failed with a planner blocked must not wait for it.
            runtime.shutdown_background();
            served
        });
        Self {
            address,
            stop: Some(stop),
            thread: Some(thread),
        }
    }

    /// Asks for a graceful shutdown and waits until `serve` returns.
    pub fn stop(mut self) -> std::io::Result<()> {
        self.shut_down()
    }

    fn shut_down(&mut self) -> std::io::Result<()> {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        match self.thread.take() {
            Some(thread) => thread.join().unwrap_or(Ok(())),
            None => Ok(()),
        }
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.shut_down();
    }
}
