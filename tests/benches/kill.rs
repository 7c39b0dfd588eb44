//! Kill latency on the operator link, quiet and under a flood.
//!
//! ```text
//! cargo bench -p serp-tests --bench kill -- [--kills N]
//! ```
//!
//! Two runs of `serp-sim` (corridor, AgileX firmware on a UDP CAN link) and `serpd run`
//! (operator link `udpout` to this binary, which plays the ground station with its own
//! MAVLink 2 encoder). Each run arms and kills N times (default 200), 10 ms apart:
//! 1. **quiet**: nothing else on the link;
//! 2. **flooded**: meanwhile a second socket sends datagrams to serpd's operator port as fast
//!    as this machine's loopback takes them — a third each of garbage starting with a MAVLink
//!    magic byte, PARAM_SETs of an unknown name and GCS heartbeats of another system.
//!
//! serpd times each kill from the kernel's arrival stamp of the kill datagram (`SO_TIMESTAMPNS`,
//! so time spent queued behind the flood counts) to the stop frame written to the CAN link,
//! and reports them as `kill_latency_us` on its control socket (targets: p99 ≤ 1 ms quiet,
//! ≤ 25 ms flooded). The bench also times kill sent → COMMAND_ACK received. Prints a table
//! and one JSON line (also in `<target>/kill-bench.json`).

use clap::Parser;
use mavlink::dialects::ardupilotmega::{COMMAND_LONG_DATA, MavCmd, MavMessage, MavResult};
use serde_json::{Value, json};
use serp_mavlink::{Encoder, Sender, frames};
use serp_tests::serpd::{Setup, Sil};
use serp_tests::{JsonChild, flood, target_dir};
use std::net::{SocketAddr, UdpSocket};
use std::process::{Child, ExitCode};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Our MAVLink identity: a ground station.
const GCS: Sender = Sender {
    system_id: 255,
    component_id: 190,
};
/// How long to wait for an answer [s].
const ANSWER: Duration = Duration::from_secs(2);

/// Command line (cargo bench adds `--bench`).
#[derive(Parser)]
#[command(name = "kill-bench", about = "serpd kill latency, quiet and flooded")]
struct Args {
    /// Kills per run (serpd keeps the last 1024).
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u32).range(10..=1000))]
    kills: u32,
    #[arg(long, hide = true)]
    bench: bool,
}

type Result<T> = std::result::Result<T, String>;

fn main() -> ExitCode {
    let args = Args::parse();
    let run = |flood| measure(args.kills, flood);
    match run(false).and_then(|quiet| Ok((quiet, run(true)?))) {
        Ok((quiet, flooded)) => {
            let report = json!({"kills": args.kills, "quiet": quiet, "flooded": flooded});
            print!("{}", table(&report));
            println!("{report}");
            let path = target_dir().join("kill-bench.json");
            if let Err(e) = std::fs::write(&path, format!("{report}\n")) {
                eprintln!("cannot write {}: {e}", path.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("kill bench: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The simulator and the daemon of one run; killed when dropped.
struct Run {
    _sim: JsonChild,
    daemon: Child,
    sil: Sil,
}

impl Drop for Run {
    fn drop(&mut self) {
        let _ = self.daemon.kill();
        let _ = self.daemon.wait();
    }
}

/// One run of `kills` arm/kill pairs; `flood` floods the link meanwhile.
fn measure(kills: u32, flood: bool) -> Result<Value> {
    let sil = Sil::prepare(&Setup::default());
    let gcs = UdpSocket::bind(("127.0.0.1", sil.operator_port)).map_err(|e| e.to_string())?;
    gcs.set_read_timeout(Some(Duration::from_millis(50)))
        .map_err(|e| e.to_string())?;
    let sim = JsonChild::spawn(sil.simulator());
    let daemon = sil.daemon().spawn().map_err(|e| format!("serpd: {e}"))?;
    let run = Run {
        _sim: sim,
        daemon,
        sil,
    };
    let serpd = first_heartbeat(&gcs)?;
    let (stop, sent) = (
        Arc::new(AtomicBool::new(false)),
        Arc::new(AtomicU64::new(0)),
    );
    let flooder = flood.then(|| {
        let (stop, sent) = (stop.clone(), sent.clone());
        std::thread::spawn(move || flood::flood_until(serpd, &stop, &sent))
    });
    let mut encoder = Encoder::new(GCS);
    let started = Instant::now();
    let mut rtts = Vec::with_capacity(kills as usize);
    for _ in 0..kills {
        std::thread::sleep(Duration::from_millis(10));
        command(&gcs, serpd, &mut encoder, 1.0)?;
        rtts.push(command(&gcs, serpd, &mut encoder, 0.0)?);
    }
    let seconds = started.elapsed().as_secs_f64();
    stop.store(true, Ordering::Relaxed);
    if let Some(f) = flooder {
        let _ = f.join();
    }
    let status = run.sil.status();
    rtts.sort_by(f64::total_cmp);
    Ok(json!({
        "kill_to_stop_frame_us": status["kill_latency_us"],
        "ack_rtt_ms": {"p50": pick(&rtts, 0.5), "p99": pick(&rtts, 0.99), "max": rtts.last()},
        "flood_datagrams_per_s": sent.load(Ordering::Relaxed) as f64 / seconds,
        "link": status["operator_link"],
    }))
}

fn pick(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() as f64 * q).ceil() as usize).clamp(1, sorted.len()) - 1]
}

/// Waits for serpd's first HEARTBEAT; returns where it came from.
fn first_heartbeat(gcs: &UdpSocket) -> Result<SocketAddr> {
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut buf = [0u8; 2048];
    while Instant::now() < deadline {
        if let Ok((n, from)) = gcs.recv_from(&mut buf)
            && frames(&buf[..n]).any(|f| f.message_id() == 0)
        {
            return Ok(from);
        }
    }
    Err("no heartbeat from serpd in 30 s".into())
}

/// Sends ARM_DISARM with `param1` and waits for its ACCEPTED; returns the round trip [ms].
fn command(gcs: &UdpSocket, to: SocketAddr, encoder: &mut Encoder, param1: f32) -> Result<f64> {
    let message = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1,
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    let sent = Instant::now();
    gcs.send_to(encoder.encode(&message).as_slice(), to)
        .map_err(|e| e.to_string())?;
    let mut buf = [0u8; 2048];
    while sent.elapsed() < ANSWER {
        let Ok((n, _)) = gcs.recv_from(&mut buf) else {
            continue;
        };
        for frame in frames(&buf[..n]).filter(|f| f.message_id() == 77) {
            if let Ok(MavMessage::COMMAND_ACK(ack)) = frame.decode() {
                return match ack.result {
                    MavResult::MAV_RESULT_ACCEPTED => Ok(sent.elapsed().as_secs_f64() * 1e3),
                    other => Err(format!("ARM_DISARM {param1}: {other:?}")),
                };
            }
        }
    }
    Err(format!("ARM_DISARM {param1}: no COMMAND_ACK in {ANSWER:?}"))
}

fn table(report: &Value) -> String {
    let mut out = String::from(
        "| run | flood [datagrams/s] | datagram → stop frame p50 / p99 / max [µs] | kill → ACK p50 / p99 [ms] |\n|---|---|---|---|\n",
    );
    for name in ["quiet", "flooded"] {
        let r = &report[name];
        let k = &r["kill_to_stop_frame_us"];
        let f = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
        out.push_str(&format!(
            "| {name} | {:.0} | {:.0} / {:.0} / {:.0} | {:.2} / {:.2} |\n",
            f(&r["flood_datagrams_per_s"]),
            f(&k["p50"]),
            f(&k["p99"]),
            f(&k["max"]),
            f(&r["ack_rtt_ms"]["p50"]),
            f(&r["ack_rtt_ms"]["p99"]),
        ));
    }
    out
}
