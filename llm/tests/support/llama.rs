//! One real OpenAI-compatible server per test binary: llama.cpp's own HTTP server serving
//! gemma-3-270m, started by `scripts/llama-server` (what it needs is installed by
//! `scripts/fetch-llama`). Included by the `llama_server` tests of serp-llm, serp-gcot and
//! serp-advisor.
//!
//! [`server`] starts it on first use and every test of the binary shares it; it serves one
//! request at a time, so requests queue there. The script runs with a piped stdin that stays
//! open while the test binary lives and exits when it closes, so no server outlives the
//! tests, however they end. llama.cpp's log goes to `llama-server.<package>.log` in cargo's
//! temporary directory for tests. Without the script's Python packages or the model the tests
//! fail, naming `scripts/fetch-llama`; `SERP_SKIP_LLAMA=1` skips them instead.

use serp_llm::OpenAiSettings;
use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{ChildStdin, Command, Stdio};
use std::sync::OnceLock;
use std::sync::mpsc::{self, RecvTimeoutError};
use std::time::{Duration, Instant};

/// Longest wait for the `listening` line (the script itself gives up after 60 s).
const START_WAIT: Duration = Duration::from_secs(90);

/// What to do when the server cannot start.
const REMEDY: &str = "install the server and its model with scripts/fetch-llama, or set \
SERP_SKIP_LLAMA=1 to skip the tests against llama.cpp";

/// The running server.
pub struct Llama {
    /// OpenAI API base, `http://127.0.0.1:PORT/v1`.
    pub base_url: String,
    /// The script's stdin, open as long as the test binary runs: the server stops when it
    /// closes.
    _stdin: ChildStdin,
}

impl Llama {
    /// Client settings for this server: no API key, no retries, and a request timeout long
    /// enough for a request queued behind the other tests' (one at a time, seconds each).
    pub fn settings(&self) -> OpenAiSettings {
        OpenAiSettings {
            base_url: self.base_url.clone(),
            model: "gemma-3-270m".to_owned(),
            api_key_env: "SERP_LLAMA_TEST_UNSET_KEY".to_owned(),
            connect_timeout: 2.0,
            request_timeout: 120.0,
            max_retries: 0,
            ..OpenAiSettings::default()
        }
    }
}

static SERVER: OnceLock<Result<Llama, String>> = OnceLock::new();

/// The shared server, started by the first call. `None` when `SERP_SKIP_LLAMA=1` (the test
/// returns without checking anything, and says so on stderr). Panics, saying why and what to
/// do, when the server cannot start.
pub fn server() -> Option<&'static Llama> {
    if std::env::var_os("SERP_SKIP_LLAMA").is_some_and(|v| v == "1") {
        eprintln!("SERP_SKIP_LLAMA=1: not testing against llama.cpp");
        return None;
    }
    match SERVER.get_or_init(start) {
        Ok(server) => Some(server),
        Err(why) => panic!("{why}"),
    }
}

/// Spawns the script and waits for its `listening` line.
fn start() -> Result<Llama, String> {
    let script = std::env::var_os("SERP_LLAMA_SERVER").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scripts/llama-server"),
        PathBuf::from,
    );
    let log_path = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(concat!(
        "llama-server.",
        env!("CARGO_PKG_NAME"),
        ".log"
    ));
    let log = File::create(&log_path).map_err(|e| format!("{}: {e}", log_path.display()))?;
    let began = Instant::now();
    let mut child = Command::new(&script)
        .arg("0")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(log)
        .spawn()
        .map_err(|e| format!("cannot run {}: {e}; {REMEDY}", script.display()))?;
    let (stdin, stdout) = match (child.stdin.take(), child.stdout.take()) {
        (Some(stdin), Some(stdout)) => (stdin, stdout),
        _ => return Err("the script's stdin or stdout is not piped".to_owned()),
    };
    // Lines arrive on a thread, so the wait has a deadline; it reads on to the end, so the
    // script never writes to a closed pipe.
    let (lines, arrived) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = lines.send(line);
        }
    });
    let line = arrived.recv_timeout(START_WAIT);
    if let Some(url) = line
        .as_deref()
        .ok()
        .and_then(|l| l.strip_prefix("listening "))
    {
        eprintln!(
            "llama-server: listening at {url} after {:.1} s",
            began.elapsed().as_secs_f64()
        );
        return Ok(Llama {
            base_url: format!("{}/v1", url.trim()),
            _stdin: stdin,
        });
    }
    let said = match &line {
        Ok(line) => format!("its first line was {line:?}"),
        Err(RecvTimeoutError::Timeout) => {
            format!("it said nothing within {} s", START_WAIT.as_secs())
        }
        Err(RecvTimeoutError::Disconnected) => "it said nothing".to_owned(),
    };
    let _ = child.kill();
    let status = child
        .wait()
        .map_or_else(|e| e.to_string(), |s| s.to_string());
    let log = std::fs::read_to_string(&log_path).unwrap_or_default();
    let tail: Vec<&str> = log.lines().rev().take(12).collect();
    let tail: Vec<&str> = tail.into_iter().rev().collect();
    Err(format!(
        "{} did not start: {said}, {status}; the end of {}:\n{}\n=> {REMEDY}",
        script.display(),
        log_path.display(),
        tail.join("\n"),
    ))
}
