//! Throughput of a CAN transport: the cannelloni UDP transport on loopback, or SocketCAN on
//! an interface (two sockets on the same vcan0/can0).
//!
//! ```text
//! cargo run --release -p serp-hal --example can_throughput -- [--frames N] [--socketcan IFACE]
//! ```
//!
//! Two transports (on 127.0.0.1, or two sockets on IFACE); one sends N (default 100 000)
//! 8-byte classic frames to the other in three modes:
//! - `packed`: as fast as it can, packed into datagrams (`send_batch`, ≤ 1472 bytes each);
//! - `single`: as fast as it can, one frame per datagram (`send`);
//! - `windowed`: packed, but never more than [`WINDOW`] frames ahead of the receiver, which
//!   measures the loss-free rate (cannelloni itself has no flow control: a sender faster than
//!   the receiver overflows the kernel's socket buffer, 208 KiB by default, and frames are lost).
//!
//! For each mode it prints frames/s sent and received, loss and sequence breaks (jumps in the
//! frame counter: a lost run or a reordering), then the same as one JSON line. On SocketCAN a
//! "batch" is written frame by frame (the kernel has no multi-frame write), and the receive
//! queue of a vcan socket, not a datagram buffer, is what overflows.

use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use serp_hal::can::{
    AnyTransport, CanError, CanFrame, CanId, CanTransport, SocketCanTransport, UdpTransport,
};

/// The receiver gives up after this long without a frame (the rest counts as lost).
const IDLE: Duration = Duration::from_millis(500);
/// Frames per `send_batch` call in windowed mode (4 full 1472-byte datagrams).
const CHUNK: usize = 4 * 112;
/// Most frames in flight in windowed mode (≈37 datagrams, well inside the socket buffer).
const WINDOW: u64 = 4096;

/// How frames are handed to the sender.
#[derive(Clone, Copy, Debug)]
enum Mode {
    Packed,
    Single,
    Windowed,
}

/// What one run measured.
struct Report {
    mode: Mode,
    frames: usize,
    send_secs: f64,
    recv_secs: f64,
    received: u64,
    sequence_breaks: u64,
    /// Datagrams (UDP) or frames written (SocketCAN).
    datagrams: u64,
}

/// Frame `i`: id 0x111, data = `i` as u32 big-endian then 4 bytes of pattern.
fn frame(i: u32) -> Result<CanFrame, CanError> {
    let id = CanId::Standard(0x111);
    let mut data = [0xA5u8; 8];
    data[..4].copy_from_slice(&i.to_be_bytes());
    CanFrame::new(id, &data).map_err(|e| CanError::Unsupported {
        link: "throughput".to_owned(),
        what: e.to_string(),
    })
}

/// Receives until `expected` frames arrived or the link stays idle for [`IDLE`]; returns
/// (frames received, counter jumps (a lost or reordered frame), seconds until the last frame).
/// `progress` is updated with the count as frames arrive.
async fn receive(
    rx: Arc<AnyTransport>,
    expected: u64,
    start: Instant,
    progress: Arc<AtomicU64>,
) -> (u64, u64, f64) {
    let (mut got, mut sequence_breaks, mut next) = (0u64, 0u64, 0u32);
    let mut last = start;
    while got < expected {
        let Ok(Ok(f)) = tokio::time::timeout(IDLE, rx.recv()).await else {
            break;
        };
        let counter = f.data().get(..4).and_then(|b| <[u8; 4]>::try_from(b).ok());
        let n = counter.map(u32::from_be_bytes);
        sequence_breaks += u64::from(n != Some(next));
        next = n.unwrap_or(next).wrapping_add(1);
        got += 1;
        progress.store(got, Ordering::Relaxed);
        last = Instant::now();
    }
    (got, sequence_breaks, (last - start).as_secs_f64())
}

/// Sends `frames` in `mode` (`progress`: frames received so far); returns the seconds it took.
async fn send(
    tx: &AnyTransport,
    frames: &[CanFrame],
    mode: Mode,
    progress: &AtomicU64,
) -> Result<f64, CanError> {
    let start = Instant::now();
    match mode {
        Mode::Packed => tx.send_batch(frames).await?,
        Mode::Windowed => {
            let mut sent = 0u64;
            for chunk in frames.chunks(CHUNK) {
                while sent.saturating_sub(progress.load(Ordering::Relaxed)) > WINDOW {
                    tokio::task::yield_now().await;
                }
                tx.send_batch(chunk).await?;
                sent += chunk.len() as u64;
            }
        }
        Mode::Single => {
            for f in frames {
                tx.send(f).await?;
            }
        }
    }
    Ok(start.elapsed().as_secs_f64())
}

/// A sender and a receiver on `link`: UDP loopback (`None`) or SocketCAN on an interface.
async fn pair(link: Option<&str>) -> Result<(AnyTransport, AnyTransport), CanError> {
    match link {
        None => UdpTransport::loopback_pair()
            .await
            .map(|(a, b)| (AnyTransport::Udp(a), AnyTransport::Udp(b))),
        Some(iface) => Ok((
            AnyTransport::SocketCan(SocketCanTransport::open(iface)?),
            AnyTransport::SocketCan(SocketCanTransport::open(iface)?),
        )),
    }
}

/// One measurement with a fresh transport pair.
async fn run(link: Option<&str>, mode: Mode, n: usize) -> Result<Report, CanError> {
    let (tx, rx) = pair(link).await?;
    let frames = (0..n as u32).map(frame).collect::<Result<Vec<_>, _>>()?;
    let rx = Arc::new(rx);
    let start = Instant::now();
    let progress = Arc::new(AtomicU64::new(0));
    let receiver = tokio::spawn(receive(
        Arc::clone(&rx),
        n as u64,
        start,
        Arc::clone(&progress),
    ));
    let send_secs = send(&tx, &frames, mode, &progress).await?;
    let (received, sequence_breaks, recv_secs) = receiver.await.unwrap_or((0, 0, 0.0));
    Ok(Report {
        mode,
        frames: n,
        send_secs,
        recv_secs,
        received,
        sequence_breaks,
        // SocketCAN writes one frame per syscall; its stats count no datagrams.
        datagrams: if link.is_some() {
            n as u64
        } else {
            tx.stats().packets_sent
        },
    })
}

/// Prints a report as text and as one JSON line.
fn print(link: Option<&str>, r: &Report) {
    let rate = |count: f64, secs: f64| if secs > 0.0 { count / secs } else { 0.0 };
    let sent_fps = rate(r.frames as f64, r.send_secs);
    let recv_fps = rate(r.received as f64, r.recv_secs);
    let lost = r.frames as u64 - r.received.min(r.frames as u64);
    println!(
        "{} {:?}: {} frames in {} writes; sent {:.0} frames/s, received {} ({:.0} frames/s), \
         lost {} ({:.2}%), sequence breaks {}",
        link.unwrap_or("udp"),
        r.mode,
        r.frames,
        r.datagrams,
        sent_fps,
        r.received,
        recv_fps,
        lost,
        100.0 * lost as f64 / r.frames.max(1) as f64,
        r.sequence_breaks
    );
    let json = serde_json::json!({
        "bench": "can_throughput",
        "link": link.unwrap_or("udp"),
        "mode": format!("{:?}", r.mode).to_lowercase(),
        "frames": r.frames,
        "writes": r.datagrams,
        "sent_fps": sent_fps.round(),
        "recv_fps": recv_fps.round(),
        "received": r.received,
        "lost": lost,
        "sequence_breaks": r.sequence_breaks,
    });
    println!("{json}");
}

/// Command line: frame count (default 100 000) and the SocketCAN interface, if any.
struct Args {
    frames: usize,
    socketcan: Option<String>,
}

/// Reads `[--frames N] [--socketcan IFACE]`.
fn args() -> Result<Args, String> {
    let usage = || "usage: can_throughput [--frames N] [--socketcan IFACE]".to_owned();
    let mut out = Args {
        frames: 100_000,
        socketcan: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let value = it.next().ok_or_else(usage)?;
        match flag.as_str() {
            "--frames" => {
                out.frames = value
                    .parse()
                    .ok()
                    .filter(|&n: &usize| n > 0 && n <= u32::MAX as usize)
                    .ok_or_else(|| format!("--frames `{value}` is not a positive number"))?;
            }
            "--socketcan" => out.socketcan = Some(value),
            _ => return Err(usage()),
        }
    }
    Ok(out)
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> ExitCode {
    let args = match args() {
        Ok(a) => a,
        Err(msg) => {
            eprintln!("{msg}");
            return ExitCode::from(2);
        }
    };
    for mode in [Mode::Packed, Mode::Single, Mode::Windowed] {
        let link = args.socketcan.as_deref();
        match run(link, mode, args.frames).await {
            Ok(report) => print(link, &report),
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    ExitCode::SUCCESS
}
