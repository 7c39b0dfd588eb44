//! Shared helpers of the integration tests.

// Each test crate compiles this module and uses a subset of it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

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
