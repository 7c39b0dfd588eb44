//! Log set-up shared by serp's binaries: tracing to stderr, filtered by `RUST_LOG` (default
//! `info`), as text or as one JSON object per line.
//!
//! Text is journald-friendly by itself: ANSI colours only on a terminal, and no timestamp
//! when stderr is the journal (systemd sets `JOURNAL_STREAM`), which stamps every line itself.

use std::io::IsTerminal;

/// Installs the global tracing subscriber; `json` picks JSON lines over text.
pub fn init(json: bool) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr);
    match (json, std::env::var_os("JOURNAL_STREAM").is_some()) {
        (true, _) => builder.json().init(),
        (false, true) => builder.without_time().init(),
        (false, false) => builder.init(),
    }
}
