//! Runs `serpd demo` as a user does: the `serpd` binary, finding `serp-sim` on PATH.

use crate::binary;
use std::path::Path;
use std::process::{Command, Output};
use std::time::Instant;

/// `serpd demo ARGS --report REPORT`, with serp-sim's directory first on PATH (the demo
/// looks next to `serpd` first; prebuilt binaries from `SERP_*_BIN` may live apart).
/// Returns its output and how long it ran [s].
pub fn demo(args: &[&str], report: &Path) -> (Output, f64) {
    let sim = binary("serp-sim", "serp-sim");
    let serpd = binary("serpd", "serpd");
    let dirs = sim.parent().map(Path::to_path_buf).into_iter();
    let path = std::env::var_os("PATH").unwrap_or_default();
    let path =
        std::env::join_paths(dirs.chain(std::env::split_paths(&path))).expect("PATH entries");
    let began = Instant::now();
    let out = Command::new(serpd)
        .arg("demo")
        .args(args)
        .arg("--report")
        .arg(report)
        .env("PATH", path)
        .output()
        .expect("run serpd demo");
    (out, began.elapsed().as_secs_f64())
}

/// The last 4000 bytes of a child's output, for failure messages.
pub fn tail(bytes: &[u8]) -> String {
    let text = String::from_utf8_lossy(bytes);
    let start = text.len().saturating_sub(4000);
    let start = (start..text.len())
        .find(|&i| text.is_char_boundary(i))
        .unwrap_or(0);
    text[start..].to_owned()
}
