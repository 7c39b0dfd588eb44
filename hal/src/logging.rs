//! Log set-up shared by serp's binaries: tracing to stderr, filtered by `RUST_LOG` (default
//! `info`), as text (ANSI colours only on a terminal, so journald and CI logs stay clean) or
//! as one JSON object per line.

use std::io::IsTerminal;

/// Installs the global tracing subscriber; `json` picks JSON lines over text.
pub fn init(json: bool) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr);
    if json {
        builder.json().init();
    } else {
        builder.init();
    }
}
