//! serpd in the loop: kill latency, control-loop jitter and memory over a SIL run.
//!
//! ```text
//! cargo bench -p serp-tests --bench serpd -- [--kills N] [--minutes M]
//! ```
//!
//! Three processes on loopback: `serp-sim` (AgileX firmware, vehicle and lidar on the
//! corridor scenario, ground truth on stdout), `serpd run` (armed at start, GCS failsafe
//! off) on a UDP CAN link to it, and this binary as the ground station on serpd's MAVLink
//! link (serpd sends `udpout` to the port the bench listens on with `udpin`).
//!
//! 1. **Kill latency**, N kills (default 300): arm (COMMAND_LONG ARM_DISARM param1 = 1, wait
//!    for the ACK), send a goal so that the vehicle drives, wait 150–300 ms (varied), kill
//!    (param1 = 0). serpd times each kill itself, from the moment its operator task has the
//!    parsed datagram to the moment the stop frame is written to the CAN transport, and
//!    reports the window as `kill_latency_us` on its control socket (target p99 ≤ 1 ms).
//!    The bench times kill sent → COMMAND_ACK received, an outer bound that also holds the
//!    time the datagram waited for serpd's operator task. Every [`CHECK_EVERY`]th kill is
//!    made at speed and checked on the simulator's ground truth: the vehicle must stop
//!    within its braking time (v / `max_accel`) plus [`STOP_SLACK`].
//! 2. **Control-loop jitter**: while driving, serpd's status every second gives the 99th
//!    percentiles over its last 512 ticks of the tick's compute time (`tick_p99_ms`) and its
//!    wake-up lateness (`late_p99_ms`), and the count of ticks longer than the period.
//! 3. **RSS**: M minutes (default 10) of driving back and forth in the corridor, a new goal
//!    (x = 16 m, then 3 m, …) each time serpd says "goal reached"; serpd's `VmRSS` every
//!    second. Reported: RSS after [`WARM_UP`], its maximum, its last value and the growth per
//!    minute from a least-squares line through the second half (target ≤ 32 MiB, no growth).
//!
//! Prints a table and one JSON line, which also goes to `<target>/serpd-bench.json`; the
//! children's logs go to `<target>/serpd-bench.serpd.log` and `…sim.log`.

use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use mavlink::dialects::ardupilotmega::{
    COMMAND_LONG_DATA, MavCmd, MavFrame, MavMessage, MavResult, PositionTargetTypemask,
    SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use mavlink::error::MessageReadError;
use mavlink::{AsyncConnection, AsyncMavConnection, MavHeader};
use serde_json::{Value, json};
use serp_tests::serpd::{Setup, Sil};
use serp_tests::{JsonChild, field, target_dir};
use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::process::{Command, ExitCode};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// Braking limit of the simulated Hunter 2.0 [m/s²] (config/sim.toml, `vehicle.max_accel`).
const MAX_ACCEL: f64 = 1.0;
/// Every this many kills, one is made at speed and checked on the ground truth.
const CHECK_EVERY: usize = 25;
/// Speed the vehicle must reach before a checked kill [m/s].
const CHECK_SPEED: f64 = 0.3;
/// Allowed on top of the braking time: the kill's way to the base, the firmware's 20 ms
/// command period, and the simulator's 50 ms ground-truth period [s].
const STOP_SLACK: f64 = 0.35;
/// Below this the vehicle counts as stopped [m/s].
const STOPPED: f64 = 1e-3;
/// The corridor's two goals along x [m] (y = 0).
const GOALS: [f64; 2] = [16.0, 3.0];
/// The kill loop turns to the other goal this close to the current one [m].
const NEAR_GOAL: f64 = 2.0;
/// Driving before the first RSS sample counts (at most a fifth of the run).
const WARM_UP: Duration = Duration::from_secs(30);
/// A goal not reached in this long is given up for the other one.
const LEG_LIMIT: Duration = Duration::from_secs(90);
/// How long to wait for an answer on the MAVLink link or the control socket.
const ANSWER_LIMIT: Duration = Duration::from_secs(2);
/// Our MAVLink identity: a ground station.
const GCS: MavHeader = MavHeader {
    system_id: 255,
    component_id: 190,
    sequence: 0,
};
/// SET_POSITION_TARGET_LOCAL_NED type_mask that uses x and y only.
const POSITION_XY: u16 = 3580;

/// Command line (cargo bench adds `--bench`).
#[derive(Parser)]
#[command(
    name = "serpd-bench",
    about = "serpd kill latency, control-loop jitter and RSS over a SIL run"
)]
struct Args {
    /// Kills to time (serpd keeps the last 1024).
    #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u32).range(200..=1024))]
    kills: u32,
    /// Minutes of driving for jitter and RSS.
    #[arg(long, default_value_t = 10.0, value_parser = positive)]
    minutes: f64,
    #[arg(long, hide = true)]
    bench: bool,
}

fn positive(s: &str) -> Result<f64> {
    match s.parse::<f64>() {
        Ok(m) if m.is_finite() && m > 0.0 => Ok(m),
        _ => Err(format!("`{s}` is not a positive number of minutes")),
    }
}

type Result<T> = std::result::Result<T, String>;

fn main() -> ExitCode {
    let args = Args::parse();
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("tokio runtime");
    match runtime.block_on(bench(&args)) {
        Ok(report) => {
            print!("{}", table(&report));
            println!("{report}");
            let path = target_dir().join("serpd-bench.json");
            std::fs::write(&path, format!("{report}\n")).expect("write serpd-bench.json");
            eprintln!("written to {}", path.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("serpd bench: {e}");
            ExitCode::FAILURE
        }
    }
}

async fn bench(args: &Args) -> Result<Value> {
    let mut rig = Rig::start().await?;
    let kills = kill_loop(&mut rig, args.kills as usize).await?;
    let drive = drive(&mut rig, Duration::from_secs_f64(args.minutes * 60.0)).await?;
    Ok(json!({"kills": kills, "drive": drive, "minutes": args.minutes}))
}

/// The three processes of a run (dropped in this order: the children first).
struct Rig {
    daemon: JsonChild,
    sim: JsonChild,
    gcs: Gcs,
    sil: Sil,
    /// The last ground-truth line seen.
    truth: Option<Value>,
}

impl Rig {
    async fn start() -> Result<Rig> {
        let sil = Sil::prepare(&Setup {
            armed: true,
            ..Setup::default()
        });
        let mut gcs = Gcs::listen(sil.operator_port).await?;
        let sim = JsonChild::spawn(logged(sil.simulator(), "sim"));
        let daemon = JsonChild::spawn(logged(sil.daemon(), "serpd"));
        gcs.next(Duration::from_secs(20), |m| {
            matches!(m, MavMessage::HEARTBEAT(_)).then_some(())
        })
        .await
        .ok_or("no HEARTBEAT from serpd within 20 s (see serpd-bench.serpd.log)")?;
        Ok(Rig {
            daemon,
            sim,
            gcs,
            sil,
            truth: None,
        })
    }

    async fn arm(&mut self) -> Result<()> {
        match self.gcs.command(1.0).await? {
            (MavResult::MAV_RESULT_ACCEPTED, _) => Ok(()),
            (other, _) => Err(format!("arm refused: {other:?}; {}", self.describe())),
        }
    }

    /// Kills; returns the time from sending to the ACK.
    async fn kill(&mut self) -> Result<Duration> {
        match self.gcs.command(0.0).await? {
            (MavResult::MAV_RESULT_ACCEPTED, rtt) => Ok(rtt),
            (other, _) => Err(format!("kill refused: {other:?}")),
        }
    }

    async fn goal(&mut self, x: f64) -> Result<()> {
        if self.gcs.goal(x, 0.0).await? {
            Ok(())
        } else {
            Err(format!("goal x = {x} not echoed; {}", self.describe()))
        }
    }

    /// The latest ground truth (drains what came before).
    fn truth(&mut self) -> Result<Value> {
        if let Some(latest) = self.sim.latest() {
            self.truth = Some(latest);
        }
        self.truth
            .clone()
            .ok_or_else(|| "no ground truth from the simulator".to_string())
    }

    /// When the first ground-truth line satisfying `want` within `limit` came, looked for without
    /// holding up the ground station's receive task for more than a millisecond at a time.
    async fn truth_until(
        &mut self,
        limit: Duration,
        mut want: impl FnMut(&Value) -> bool,
    ) -> Option<Instant> {
        let deadline = Instant::now() + limit;
        while Instant::now() < deadline {
            if let Some((at, hit)) = self.sim.wait_for(Duration::from_millis(1), &mut want) {
                self.truth = Some(hit);
                return Some(at);
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        None
    }

    fn status(&self) -> Result<Value> {
        status(&self.sil.socket)
    }

    /// serpd's arming and base health, for error messages.
    fn describe(&self) -> String {
        match self.status() {
            Ok(s) => format!("serpd: {} / base {}", s["arming"], s["base"]),
            Err(e) => e,
        }
    }
}

/// `command` with its stderr going to `<target>/serpd-bench.<name>.log`.
fn logged(mut command: Command, name: &str) -> Command {
    let path = target_dir().join(format!("serpd-bench.{name}.log"));
    let log = std::fs::File::create(&path)
        .unwrap_or_else(|e| panic!("cannot create {}: {e}", path.display()));
    command.stderr(log);
    command
}

/// One request to serpd's control socket, one reply line.
fn status(socket: &Path) -> Result<Value> {
    let fail = |e: std::io::Error| format!("control socket {}: {e}", socket.display());
    let mut stream = UnixStream::connect(socket).map_err(fail)?;
    stream.set_read_timeout(Some(ANSWER_LIMIT)).map_err(fail)?;
    stream.write_all(b"{\"cmd\":\"status\"}\n").map_err(fail)?;
    let mut line = String::new();
    BufReader::new(stream).read_line(&mut line).map_err(fail)?;
    let reply: Value =
        serde_json::from_str(&line).map_err(|e| format!("status reply {line:?}: {e}"))?;
    match reply.get("error") {
        Some(why) => Err(format!("status refused: {why}")),
        None => Ok(reply),
    }
}

/// The bench's end of serpd's operator link; a task forwards every message it receives,
/// stamped with its arrival, to `inbox`.
struct Gcs {
    link: Arc<AsyncConnection<MavMessage>>,
    inbox: mpsc::UnboundedReceiver<(Instant, MavMessage)>,
}

impl Gcs {
    async fn listen(port: u16) -> Result<Gcs> {
        let address = format!("udpin:127.0.0.1:{port}");
        let link = mavlink::connect_async::<MavMessage>(&address)
            .await
            .map(Arc::new)
            .map_err(|e| format!("{address}: {e}"))?;
        let (tx, inbox) = mpsc::unbounded_channel();
        tokio::spawn(receive(link.clone(), tx));
        Ok(Gcs { link, inbox })
    }

    async fn send(&self, message: &MavMessage) -> Result<()> {
        self.link
            .send(&GCS, message)
            .await
            .map(drop)
            .map_err(|e| format!("MAVLink send: {e}"))
    }

    /// The first message within `limit` that `pick` makes something of, with its arrival.
    async fn next<T>(
        &mut self,
        limit: Duration,
        mut pick: impl FnMut(&MavMessage) -> Option<T>,
    ) -> Option<(Instant, T)> {
        let deadline = tokio::time::Instant::now() + limit;
        loop {
            let (at, message) = tokio::time::timeout_at(deadline, self.inbox.recv())
                .await
                .ok()??;
            if let Some(t) = pick(&message) {
                return Some((at, t));
            }
        }
    }

    /// Sends COMMAND_LONG ARM_DISARM with `param1` to serpd; its result and the time from
    /// sending to the ACK.
    async fn command(&mut self, param1: f32) -> Result<(MavResult, Duration)> {
        while self.inbox.try_recv().is_ok() {}
        let command = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM;
        let sent = Instant::now();
        self.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: 1,
            target_component: 1,
            command,
            param1,
            ..Default::default()
        }))
        .await?;
        let (at, result) = self
            .next(ANSWER_LIMIT, |m| match m {
                MavMessage::COMMAND_ACK(a) if a.command == command => Some(a.result),
                _ => None,
            })
            .await
            .ok_or(format!("no COMMAND_ACK to ARM_DISARM {param1}"))?;
        Ok((result, at - sent))
    }

    /// Sends the goal (world frame: LOCAL_NED north = x, east = −y); whether serpd echoed it.
    async fn goal(&mut self, x: f64, y: f64) -> Result<bool> {
        self.send(&MavMessage::SET_POSITION_TARGET_LOCAL_NED(
            SET_POSITION_TARGET_LOCAL_NED_DATA {
                target_system: 1,
                target_component: 1,
                coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
                type_mask: PositionTargetTypemask::from_bits_truncate(POSITION_XY),
                x: x as f32,
                y: -y as f32,
                ..Default::default()
            },
        ))
        .await?;
        let echo = self
            .next(ANSWER_LIMIT, |m| {
                matches!(m, MavMessage::POSITION_TARGET_LOCAL_NED(_)).then_some(())
            })
            .await;
        Ok(echo.is_some())
    }
}

async fn receive(
    link: Arc<AsyncConnection<MavMessage>>,
    tx: mpsc::UnboundedSender<(Instant, MavMessage)>,
) {
    loop {
        match link.try_recv().await {
            Ok((_, message)) => {
                if tx.send((Instant::now(), message)).is_err() {
                    return;
                }
            }
            Err(MessageReadError::Parse(_)) => {}
            Err(MessageReadError::Io(e)) => {
                eprintln!("serpd bench: MAVLink receive: {e}");
                return;
            }
        }
    }
}

/// Nearest-rank percentiles [µs] (as serpd computes its own).
fn summary(mut samples: Vec<f64>) -> Value {
    samples.sort_by(f64::total_cmp);
    let n = samples.len();
    let at = |q: f64| samples[((n as f64 * q).ceil() as usize).clamp(1, n) - 1];
    json!({"n": n, "p50": at(0.5), "p99": at(0.99), "max": at(1.0)})
}

/// A ground-truth check of one kill.
struct Stop {
    speed: f64,
    took: f64,
}

impl Stop {
    fn bound(&self) -> f64 {
        self.speed / MAX_ACCEL + STOP_SLACK
    }
}

fn speed(truth: &Value) -> f64 {
    field(truth, "speed")
}

/// Back and forth between the corridor's [`GOALS`].
struct Shuttle {
    leg: usize,
}

impl Shuttle {
    /// Starting with the goal farther from `x`.
    fn from(x: f64) -> Shuttle {
        let leg = usize::from((x - GOALS[0]).abs() < (x - GOALS[1]).abs());
        Shuttle { leg }
    }

    fn goal(&self) -> f64 {
        GOALS[self.leg % 2]
    }

    /// The other goal.
    fn turn(&mut self) -> f64 {
        self.leg += 1;
        self.goal()
    }
}

/// How long the vehicle drives before kill `i` [ms]: 150 to 300, spread over the range.
fn drive_ms(i: usize) -> u64 {
    150 + (i as u64 * 37) % 151
}

fn progress(len: u64, template: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    if let Ok(style) = ProgressStyle::with_template(template) {
        bar.set_style(style);
    }
    bar
}

async fn kill_loop(rig: &mut Rig, n: usize) -> Result<Value> {
    let before = rig.status()?["kill_latency_us"]["n"].as_u64().unwrap_or(0);
    let bar = progress(n as u64, "kills {bar:40} {pos}/{len} {msg} {elapsed}");
    let mut acks = Vec::with_capacity(n);
    let mut stops = Vec::new();
    let mut shuttle = Shuttle::from(pose_x(&rig.truth()?));
    for i in 0..n {
        rig.arm().await?;
        if (pose_x(&rig.truth()?) - shuttle.goal()).abs() < NEAR_GOAL {
            shuttle.turn();
        }
        rig.goal(shuttle.goal()).await?;
        if i % CHECK_EVERY == 0 {
            let (rtt, stop) = checked_kill(rig).await?;
            acks.push(rtt);
            stops.push(stop);
        } else {
            tokio::time::sleep(Duration::from_millis(drive_ms(i))).await;
            acks.push(rig.kill().await?);
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let status = rig.status()?;
    let daemon = &status["kill_latency_us"];
    let counted = daemon["n"].as_u64().unwrap_or(0).saturating_sub(before);
    if counted != n as u64 {
        return Err(format!("serpd counted {counted} kills, the bench sent {n}"));
    }
    let us = acks.iter().map(|d| d.as_secs_f64() * 1e6).collect();
    Ok(json!({
        "daemon_us": daemon,
        "ack_us": summary(us),
        "stops": stops_json(&stops),
    }))
}

fn pose_x(truth: &Value) -> f64 {
    truth["pose"][0].as_f64().unwrap_or(f64::NAN)
}

/// Drives until the ground truth shows [`CHECK_SPEED`], kills, and times the stop on the
/// ground truth.
async fn checked_kill(rig: &mut Rig) -> Result<(Duration, Stop)> {
    rig.truth()?;
    rig.truth_until(Duration::from_secs(10), |t| speed(t) > CHECK_SPEED)
        .await
        .ok_or_else(|| format!("the vehicle never reached {CHECK_SPEED} m/s"))?;
    let at_kill = speed(&rig.truth()?);
    let sent = Instant::now();
    let rtt = rig.kill().await?;
    let limit = Duration::from_secs_f64(at_kill / MAX_ACCEL + 2.0);
    let stopped = rig
        .truth_until(limit, |t| speed(t).abs() < STOPPED)
        .await
        .ok_or_else(|| format!("the vehicle did not stop within {limit:?} of a kill"))?;
    let stop = Stop {
        speed: at_kill,
        took: (stopped - sent).as_secs_f64(),
    };
    if stop.took > stop.bound() {
        return Err(format!(
            "stopped {:.2} s after a kill at {:.2} m/s; allowed {:.2} s",
            stop.took,
            stop.speed,
            stop.bound()
        ));
    }
    Ok((rtt, stop))
}

fn stops_json(stops: &[Stop]) -> Value {
    let slowest = stops.iter().max_by(|a, b| a.took.total_cmp(&b.took));
    json!({
        "checked": stops.len(),
        "slowest_s": slowest.map(|s| s.took),
        "slowest_bound_s": slowest.map(Stop::bound),
    })
}

/// What one second of driving showed.
struct Sample {
    /// Since the warm-up ended [min].
    minute: f64,
    rss_mib: f64,
    tick_p99_ms: f64,
    late_p99_ms: f64,
}

/// Drives back and forth for `length`, sampling serpd every second.
async fn drive(rig: &mut Rig, length: Duration) -> Result<Value> {
    let warm_up = WARM_UP.min(length / 5);
    let bar = progress(length.as_secs(), "drive {bar:40} {pos}/{len} s {msg}");
    rig.arm().await?;
    let mut shuttle = Shuttle::from(pose_x(&rig.truth()?));
    let mut legs = Legs::default();
    rig.goal(shuttle.goal()).await?;
    let start = Instant::now();
    let mut samples = Vec::new();
    let mut first = None;
    let mut next = start;
    while next < start + length {
        next += Duration::from_secs(1);
        legs.follow(rig, &mut shuttle, next).await?;
        let status = rig.status()?;
        if next - start < warm_up {
            continue;
        }
        let since = next - start - warm_up;
        let sample = sample(rig.daemon.id(), &status, since)?;
        bar.set_position((next - start).as_secs());
        bar.set_message(format!(
            "RSS {:.1} MiB, {} goals",
            sample.rss_mib, legs.reached
        ));
        first.get_or_insert(status);
        samples.push(sample);
    }
    bar.finish_and_clear();
    let last = rig.status()?;
    let first = first.ok_or("no sample after the warm-up")?;
    Ok(json!({
        "goals_reached": legs.reached,
        "goals_given_up": legs.given_up,
        "jitter": jitter(&samples, &first, &last),
        "rss": rss(&samples),
    }))
}

/// The drive's goals: how many were reached, how many given up after [`LEG_LIMIT`].
#[derive(Default)]
struct Legs {
    reached: u32,
    given_up: u32,
    since: Option<Instant>,
}

impl Legs {
    /// Until `until`, sends the next goal whenever serpd reports one reached or the current
    /// one takes too long.
    async fn follow(&mut self, rig: &mut Rig, shuttle: &mut Shuttle, until: Instant) -> Result<()> {
        let since = *self.since.get_or_insert_with(Instant::now);
        let left = until.saturating_duration_since(Instant::now());
        if rig.gcs.next(left, reached).await.is_some() {
            self.reached += 1;
        } else if since.elapsed() > LEG_LIMIT {
            self.given_up += 1;
        } else {
            return Ok(());
        }
        rig.goal(shuttle.turn()).await?;
        self.since = Some(Instant::now());
        let left = until.saturating_duration_since(Instant::now());
        tokio::time::sleep(left).await;
        Ok(())
    }
}

fn reached(m: &MavMessage) -> Option<()> {
    match m {
        MavMessage::STATUSTEXT(t) => t
            .text
            .to_str()
            .is_ok_and(|s| s.starts_with("goal reached"))
            .then_some(()),
        _ => None,
    }
}

fn sample(pid: u32, status: &Value, since: Duration) -> Result<Sample> {
    Ok(Sample {
        minute: since.as_secs_f64() / 60.0,
        rss_mib: rss_kib(pid)? / 1024.0,
        tick_p99_ms: field(&status["status"], "tick_p99_ms"),
        late_p99_ms: field(&status["status"], "late_p99_ms"),
    })
}

/// `VmRSS` of process `pid` [KiB].
fn rss_kib(pid: u32) -> Result<f64> {
    let path = format!("/proc/{pid}/status");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{path}: {e}"))?;
    text.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .ok_or(format!("{path}: no VmRSS line"))
}

/// The 512-tick windows' p99s over the drive (median and worst), and the overruns.
fn jitter(samples: &[Sample], first: &Value, last: &Value) -> Value {
    let spread = |pick: fn(&Sample) -> f64| {
        let mut v: Vec<f64> = samples.iter().map(pick).collect();
        v.sort_by(f64::total_cmp);
        json!({"median": v[v.len() / 2], "worst": v[v.len() - 1]})
    };
    let count = |key| {
        last["status"][key].as_u64().unwrap_or(0) - first["status"][key].as_u64().unwrap_or(0)
    };
    json!({
        "tick_p99_ms": spread(|s| s.tick_p99_ms),
        "late_p99_ms": spread(|s| s.late_p99_ms),
        "overruns": count("overruns"),
        "ticks": count("ticks"),
        "failed_solves": count("failed_solves"),
    })
}

/// RSS at the start, its maximum, at the end, and the least-squares slope over the second
/// half [MiB/min].
fn rss(samples: &[Sample]) -> Value {
    let half = &samples[samples.len() / 2..];
    let n = half.len() as f64;
    let (mt, mr) = half.iter().fold((0.0, 0.0), |(t, r), s| {
        (t + s.minute / n, r + s.rss_mib / n)
    });
    let (sxy, sxx) = half.iter().fold((0.0, 0.0), |(xy, xx), s| {
        let dt = s.minute - mt;
        (xy + dt * (s.rss_mib - mr), xx + dt * dt)
    });
    json!({
        "start_mib": samples[0].rss_mib,
        "max_mib": samples.iter().map(|s| s.rss_mib).fold(0.0, f64::max),
        "end_mib": samples[samples.len() - 1].rss_mib,
        "growth_mib_per_min": if sxx > 0.0 { sxy / sxx } else { 0.0 },
        "samples": samples.len(),
    })
}

/// The report as a table.
fn table(r: &Value) -> String {
    let k = &r["kills"];
    let d = &r["drive"];
    let (j, m) = (&d["jitter"], &d["rss"]);
    let row = |name: &str, s: &Value, target: &str| {
        format!(
            "{name:<34} {:>6} {:>9.1} {:>9.1} {:>9.1}  {target}\n",
            s["n"],
            num(&s["p50"]),
            num(&s["p99"]),
            num(&s["max"])
        )
    };
    let mut t = format!(
        "{:<34} {:>6} {:>9} {:>9} {:>9}  target\n",
        "", "n", "p50", "p99", "max"
    );
    t += &row(
        "kill → stop frame, in serpd [µs]",
        &k["daemon_us"],
        "p99 ≤ 1000",
    );
    t += &row("kill → COMMAND_ACK, bench [µs]", &k["ack_us"], "");
    t += &format!(
        "stops on ground truth: {} checked, slowest {:.2} s (allowed {:.2} s)\n",
        k["stops"]["checked"],
        num(&k["stops"]["slowest_s"]),
        num(&k["stops"]["slowest_bound_s"]),
    );
    t += &format!(
        "driving {} min: {} goals reached, {} given up\n",
        r["minutes"], d["goals_reached"], d["goals_given_up"]
    );
    for (name, key) in [
        ("tick compute p99 [ms]", "tick_p99_ms"),
        ("wake-up lateness p99 [ms]", "late_p99_ms"),
    ] {
        t += &format!(
            "{name:<34} median {:.2}, worst {:.2} (512-tick windows)\n",
            num(&j[key]["median"]),
            num(&j[key]["worst"])
        );
    }
    t += &format!(
        "{:<34} {} of {} ticks, {} failed solves\n",
        "overruns (tick > 20 ms)", j["overruns"], j["ticks"], j["failed_solves"]
    );
    t += &format!(
        "{:<34} start {:.1}, max {:.1}, end {:.1}, growth {:+.3}/min  (≤ 32, no growth)\n",
        "RSS [MiB]",
        num(&m["start_mib"]),
        num(&m["max_mib"]),
        num(&m["end_mib"]),
        num(&m["growth_mib_per_min"])
    );
    t
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}
