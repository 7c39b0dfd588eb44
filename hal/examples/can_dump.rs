//! candump equivalent over any serp CAN transport.
//!
//! ```text
//! cargo run -p serp-hal --example can_dump -- SPEC [--count N]
//! cargo run -p serp-hal --example can_dump -- vcan0
//! cargo run -p serp-hal --example can_dump -- udp://0.0.0.0:20000,192.0.2.10:20000 --count 100
//! ```
//!
//! Prints one line per received frame, `(UNIX_SECONDS.MICROS) LINK FRAME` like `candump -t a`,
//! followed by the decoded AgileX v2 message when the frame is one, until N frames were
//! printed or Ctrl-C; then the link's counters on stderr.

use std::io::Write;
use std::process::ExitCode;
use std::time::{SystemTime, UNIX_EPOCH};

use serp_hal::agilex;
use serp_hal::can::{AnyTransport, CanFrame, CanId, CanTransport, open};

const USAGE: &str =
    "usage: can_dump SPEC [--count N]   (SPEC: can0 | vcan0 | udp://LOCAL_IP:PORT,REMOTE_IP:PORT)";

/// Command-line options.
struct Args {
    spec: String,
    count: Option<u64>,
}

/// Parses `SPEC [--count N]`.
fn parse_args(mut args: impl Iterator<Item = String>) -> Result<Args, String> {
    let mut spec = None;
    let mut count = None;
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--count" | "-n" => {
                let value = args.next().ok_or("--count needs a number")?;
                let n = value
                    .parse()
                    .map_err(|_| format!("--count `{value}` is not a whole number"))?;
                count = Some(n);
            }
            "-h" | "--help" => return Err(USAGE.to_owned()),
            _ if spec.is_none() => spec = Some(arg),
            _ => return Err(format!("unexpected argument `{arg}`\n{USAGE}")),
        }
    }
    let spec = spec.ok_or_else(|| USAGE.to_owned())?;
    Ok(Args { spec, count })
}

/// Wall-clock time as `SECONDS.MICROS` since the UNIX epoch.
fn timestamp() -> String {
    let now = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default();
    format!("{}.{:06}", now.as_secs(), now.subsec_micros())
}

/// `  MESSAGE` for an AgileX v2 frame, empty otherwise.
fn decoded(frame: &CanFrame) -> String {
    match frame.id() {
        CanId::Standard(id) => match agilex::decode(id, frame.data()) {
            Ok(message) => format!("  {message:?}"),
            Err(_) => String::new(),
        },
        CanId::Extended(_) => String::new(),
    }
}

/// Prints frames until `count` is reached or the link fails.
async fn dump(link: &AnyTransport, count: Option<u64>) -> Result<(), String> {
    let mut printed = 0u64;
    let stdout = std::io::stdout();
    while count.is_none_or(|n| printed < n) {
        let frame = link.recv().await.map_err(|e| e.to_string())?;
        let line = format!(
            "({}) {} {frame}{}",
            timestamp(),
            link.name(),
            decoded(&frame)
        );
        // A closed pipe (e.g. `| head`) ends the dump quietly.
        if writeln!(stdout.lock(), "{line}").is_err() {
            return Ok(());
        }
        printed += 1;
    }
    Ok(())
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> ExitCode {
    let args = match parse_args(std::env::args().skip(1)) {
        Ok(args) => args,
        Err(msg) => {
            eprintln!("{msg}");
            return ExitCode::from(2);
        }
    };
    let link = match open(&args.spec).await {
        Ok(link) => link,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    eprintln!("listening on {}", link.name());
    let result = tokio::select! {
        r = dump(&link, args.count) => r,
        _ = tokio::signal::ctrl_c() => Ok(()),
    };
    eprintln!("{}: {:?}", link.name(), link.stats());
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
