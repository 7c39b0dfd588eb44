//! The operator link: MAVLink 2 to a ground station (QGC, MAVProxy, pymavlink) — a safety
//! system first, a telemetry link second.
//!
//! Identity ([`Identity::for_base`]): with an AgileX base on CAN serpd *is* the vehicle
//! (system 1, component 1, GROUND_ROVER, autopilot GENERIC) so ground stations connect
//! unchanged; behind an ArduPilot flight controller it is the companion computer (component
//! 191, ONBOARD_CONTROLLER).
//!
//! **Kill first.** Each UDP datagram is read on its own ([`serp_mavlink::datagram`]): nothing
//! of one is kept for the next, so no partial frame can hold back the one behind it; a serial
//! line resynchronises on the next magic byte ([`serp_mavlink::stream`]). In each datagram
//! the stops — ARM_DISARM param1 = 0 (forced or not), DO_SET_MODE / SET_MODE to HOLD — and
//! DO_FLIGHTTERMINATION are found and acted on before anything else in it, and they are never
//! charged to a budget: a flooding sender is held to its message rate
//! ([`budget`]), but its kill still stops the robot. A disarm latches ([`Safety::kill`]) and
//! puts a stop frame on the bus before the COMMAND_ACK goes out; the time from the kernel's
//! arrival stamp to the stop frame is the kill latency in `serpd status`. Only an explicit arm
//! clears the latch; a termination never clears until restart.
//!
//! **Who may command** ([`authority`]): with `[operator] signing_key` every frame is checked
//! against MAVLink 2 signing ([`serp_mavlink::signing`]: SHA-256, per-stream timestamps,
//! replays refused) and only signed frames command — arm, goals, modes, PARAM_SET, FTP,
//! missions, termination; unsigned stops follow `accept_unsigned_kill` (default: obeyed).
//! Without a key only the accepted ground station commands ([`peer`]), anyone may stop, and
//! the daemon warns at start that any peer on the link's network can command the robot.
//! Refusals are counted and reported, a few lines a second per cause at most
//! ([`crate::throttle`]).
//!
//! **What it understands**: goals in local, body and global frames ([`goals`]); the PARAM
//! protocol and the MAVLink-FTP refusal ([`ParamServer`]); REQUEST_MESSAGE for HOME_POSITION,
//! GPS_GLOBAL_ORIGIN and AUTOPILOT_VERSION; an empty mission list; SETUP_SIGNING to rotate the
//! key (signed with the current key only). It sends ([`telemetry`]) HEARTBEAT, SYS_STATUS,
//! LOCAL_POSITION_NED, ATTITUDE, VFR_HUD, with an origin GLOBAL_POSITION_INT, HOME_POSITION
//! and GPS_GLOBAL_ORIGIN, STATUSTEXT for events, and the paced parameter list — signed when
//! the link has a key.
//!
//! HEARTBEATs of the accepted ground station (signed, with a key) feed the `fs_gcs_timeout`
//! failsafe: when they stop, the robot holds.

pub mod authority;
mod budget;
mod commands;
pub mod geo;
pub mod goals;
mod inbound;
pub mod peer;
pub mod stats;
pub mod telemetry;
mod transport;

use crate::events::{Event, Severity};
use crate::param_protocol::ParamServer;
use crate::safety::StopReason;
use crate::state::{HoldReason, NavKind, Shared, lock};
use crate::throttle::{Throttle, more};
use authority::Policy;
use budget::{Budgets, Rate};
use geo::Origin;
use goals::MapBounds;
use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavMessage, MavSeverity, MavType, STATUSTEXT_DATA,
};
use peer::GcsPin;
use peer::{GcsPeer, GcsWatch, Source, Watch};
use serp_hal::base::Base;
use serp_mavlink::address::LinkAddress;
use serp_mavlink::{Encoder, SecretKey, Sender, Signer, Verifier};
use std::io;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime};
use tokio::sync::mpsc;
use tokio::time::{Instant, MissedTickBehavior, interval};
use transport::Transport;

/// Telemetry period (5 Hz).
const TELEMETRY_PERIOD: Duration = Duration::from_millis(200);
/// Heartbeat period.
const HEARTBEAT_PERIOD: Duration = Duration::from_secs(1);
/// HOME_POSITION and GPS_GLOBAL_ORIGIN period.
const ORIGIN_PERIOD: Duration = Duration::from_secs(5);
/// How often the outbound task looks for parameter-list work.
const SERVICE_PERIOD: Duration = Duration::from_millis(10);
/// The link id serpd's signatures carry.
const LINK_ID: u8 = 0;
/// Budget of the ground station [messages/s, burst].
const GCS_RATE: Rate = Rate {
    per_second: 500.0,
    burst: 1000.0,
};
/// Budget of any other sender.
const PEER_RATE: Rate = Rate {
    per_second: 50.0,
    burst: 100.0,
};

/// Who serpd is on the operator link.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Identity {
    /// MAVLink system id.
    pub system_id: u8,
    /// MAVLink component id.
    pub component_id: u8,
    /// HEARTBEAT type.
    pub mavtype: MavType,
    /// HEARTBEAT autopilot.
    pub autopilot: MavAutopilot,
}

impl Identity {
    /// The vehicle itself (AgileX on CAN: nothing else speaks MAVLink for it) or the
    /// companion computer behind a flight controller.
    pub fn for_base(system_id: u8, is_vehicle: bool) -> Self {
        if is_vehicle {
            Identity {
                system_id,
                component_id: 1,
                mavtype: MavType::MAV_TYPE_GROUND_ROVER,
                autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
            }
        } else {
            Identity {
                system_id,
                component_id: 191,
                mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            }
        }
    }

    /// Whether a message for `(system, component)` is for us (0 is everyone).
    fn addressed(&self, system: u8, component: u8) -> bool {
        (system == self.system_id || system == 0)
            && (component == self.component_id || component == 0)
    }

    fn sender(&self) -> Sender {
        Sender {
            system_id: self.system_id,
            component_id: self.component_id,
        }
    }
}

/// The signing key of a link and where it is kept (SETUP_SIGNING rewrites the file).
#[derive(Clone, Debug)]
pub struct Signing {
    /// The key.
    pub key: SecretKey,
    /// Its file.
    pub file: PathBuf,
}

/// How to run the link.
#[derive(Clone, Debug)]
pub struct LinkConfig {
    /// Where to listen or send.
    pub address: LinkAddress,
    /// With `udpin`: the only ground station accepted.
    pub gcs_address: Option<GcsPin>,
    /// Who we are.
    pub identity: Identity,
    /// GCS heartbeat lost this long → hold [s]; 0 switches the failsafe off.
    pub fs_gcs_timeout: f64,
    /// Telemetry scales.
    pub scales: telemetry::Scales,
    /// The signing key; `None` for an unsigned link.
    pub signing: Option<Signing>,
    /// Stops without a valid signature (with a key).
    pub policy: Policy,
    /// The map origin on the Earth, for global goals and positions.
    pub origin: Option<Origin>,
    /// The map goals must fall in.
    pub map: MapBounds,
}

/// What only the inbound path touches (behind a lock for `Sync`; never contended).
struct InboundState {
    verifier: Option<Verifier>,
    budgets: Budgets,
    signing_file: Option<PathBuf>,
}

/// One operator link; run with [`run`].
pub struct Link<B: Base> {
    shared: Arc<Shared>,
    base: Arc<B>,
    transport: Transport,
    config: LinkConfig,
    encoder: Mutex<Encoder>,
    inbound: Mutex<InboundState>,
    peer: Mutex<GcsPeer>,
    watch: Mutex<GcsWatch>,
    params: Mutex<ParamServer>,
    throttle: Mutex<Throttle>,
    fs_gcs_timeout: Option<Duration>,
    boot: Instant,
}

impl<B: Base> Link<B> {
    /// Opens the link's socket or serial line.
    pub async fn open(config: LinkConfig, shared: Arc<Shared>, base: Arc<B>) -> io::Result<Self> {
        let (transport, rule) = Transport::open(&config.address, config.gcs_address).await?;
        let identity = config.identity;
        let (encoder, verifier) = match &config.signing {
            Some(s) => (
                Encoder::signing(identity.sender(), Signer::new(s.key.clone(), LINK_ID)),
                Some(Verifier::new(s.key.clone(), 0)),
            ),
            None => (Encoder::new(identity.sender()), None),
        };
        *lock(&shared.link.signing) = config.signing.as_ref().map(|s| s.key.fingerprint());
        if let peer::PeerRule::Fixed(address) = rule {
            *lock(&shared.link.gcs) = Some(address);
        }
        let fs = config.fs_gcs_timeout;
        let now = Instant::now();
        Ok(Link {
            shared,
            base,
            transport,
            encoder: Mutex::new(encoder),
            inbound: Mutex::new(InboundState {
                verifier,
                budgets: Budgets::new(GCS_RATE, PEER_RATE, now.into_std()),
                signing_file: config.signing.as_ref().map(|s| s.file.clone()),
            }),
            peer: Mutex::new(GcsPeer::new(rule)),
            watch: Mutex::new(GcsWatch::default()),
            params: Mutex::new(ParamServer::new((
                identity.system_id,
                identity.component_id,
            ))),
            throttle: Mutex::new(Throttle::new()),
            fs_gcs_timeout: (fs > 0.0).then(|| Duration::from_secs_f64(fs)),
            boot: now,
            config,
        })
    }

    /// Encodes and sends `message` to `to`; a send that fails is counted in the log, not fatal
    /// (a ground station that went away must not end the link).
    async fn send(&self, to: Source, message: &MavMessage) {
        let frame = lock(&self.encoder).encode(message);
        if let Err(e) = self.transport.send(to, frame.as_slice()).await {
            self.report(
                "send failed",
                Severity::Warning,
                format_args!("operator link send: {e}"),
            );
        }
    }

    /// Sends `messages` to the ground station, if there is one.
    async fn send_gcs(&self, messages: &[MavMessage]) {
        let to = match &self.transport {
            Transport::Serial { .. } => Some(Source::Wire),
            Transport::Udp(_) => lock(&self.peer).address().map(Source::Net),
        };
        if let Some(to) = to {
            for m in messages {
                self.send(to, m).await;
            }
        }
    }

    /// Emits an event for `cause` unless that cause already spoke twice this second; the
    /// next one that goes out counts those held back.
    fn report(&self, cause: &'static str, severity: Severity, args: std::fmt::Arguments<'_>) {
        let admitted = lock(&self.throttle).admit(cause, std::time::Instant::now());
        if let Some(held) = admitted {
            self.shared
                .events
                .emit(severity, format_args!("{args}{}", more(held)));
        }
    }

    /// A failed receive: reported (a few times a second at most), the link goes on.
    fn receive_failed(&self, e: &io::Error) {
        self.report(
            "receive failed",
            Severity::Warning,
            format_args!("operator link receive: {e}"),
        );
    }

    fn boot_ms(&self) -> u32 {
        u32::try_from(self.boot.elapsed().as_millis()).unwrap_or(u32::MAX)
    }

    /// Latches and stops; records the latency from the datagram's arrival to the stop frame.
    async fn kill(&self, reason: StopReason, forced: bool, arrived: SystemTime) {
        let (newly, sent) = self.shared.safety.kill(&*self.base, reason).await;
        let latency = SystemTime::now()
            .duration_since(arrived)
            .unwrap_or_default();
        self.shared.kill_latency.record(latency.as_secs_f64() * 1e6);
        self.shared.link.stats.stops.inc();
        if let Err(e) = &sent {
            self.shared
                .events
                .emit(Severity::Critical, format_args!("stop frame failed: {e}"));
        }
        let force = if forced { " forced" } else { "" };
        if newly {
            self.shared
                .events
                .emit(Severity::Critical, format_args!("KILL{force}: {reason}"));
        } else {
            self.report(
                "kill again",
                Severity::Critical,
                format_args!("KILL{force}: {reason} (again)"),
            );
        }
    }

    /// Holds: the navigation stops at its next tick, and a stop frame goes out now.
    async fn hold(&self) {
        self.shared.request(NavKind::Hold(HoldReason::Operator));
        self.shared.link.stats.stops.inc();
        if self.shared.safety.arming().is_armed()
            && let Err(e) = self.base.stop_now().await
        {
            self.shared
                .events
                .emit(Severity::Critical, format_args!("stop frame failed: {e}"));
        }
        self.report(
            "hold",
            Severity::Notice,
            format_args!("HOLD by the operator"),
        );
    }
}

/// Runs the link's inbound and outbound tasks until the link fails.
pub async fn run<B: Base + 'static>(
    link: Arc<Link<B>>,
    events: mpsc::Receiver<Event>,
) -> io::Result<()> {
    if link.config.signing.is_none() {
        link.shared.events.emit(
            Severity::Warning,
            format_args!(
                "operator link {} is unsigned: any peer that reaches it can command the robot \
                 (set [operator] signing_key)",
                link.config.address
            ),
        );
    }
    tokio::select! {
        r = inbound::run(link.clone()) => r,
        r = outbound(link, events) => r,
    }
}

async fn outbound<B: Base>(
    link: Arc<Link<B>>,
    mut events: mpsc::Receiver<Event>,
) -> io::Result<()> {
    let mut heartbeat = interval(HEARTBEAT_PERIOD);
    let mut telemetry = interval(TELEMETRY_PERIOD);
    let mut origin = interval(ORIGIN_PERIOD);
    let mut service = interval(SERVICE_PERIOD);
    for t in [&mut heartbeat, &mut telemetry, &mut origin, &mut service] {
        t.set_missed_tick_behavior(MissedTickBehavior::Skip);
    }
    let mut out = Vec::new();
    loop {
        tokio::select! {
            _ = heartbeat.tick() => {
                link.check_gcs();
                out.push(link.heartbeat());
            }
            _ = telemetry.tick() => {
                let status = link.shared.status();
                let origin = link.config.origin.as_ref();
                telemetry::periodic(&status, link.boot_ms(), link.config.scales, origin, &mut out);
            }
            _ = origin.tick() => {
                if let Some(o) = &link.config.origin {
                    telemetry::origin_messages(o, &mut out);
                }
            }
            _ = service.tick() => link.poll_params(&mut out),
            Some(event) = events.recv() => out.push(statustext(&event)),
        }
        link.send_gcs(&out).await;
        out.clear();
    }
}

impl<B: Base> Link<B> {
    fn heartbeat(&self) -> MavMessage {
        let health = *self.base.health().borrow();
        telemetry::heartbeat(
            &self.config.identity,
            &self.shared.status(),
            self.shared.safety.arming(),
            health,
        )
    }

    fn poll_params(&self, out: &mut Vec<MavMessage>) {
        let params = self.shared.params.get();
        lock(&self.params).poll(std::time::Instant::now(), &params, out);
    }

    /// Holds once when the accepted ground station's heartbeats stop for `fs_gcs_timeout`.
    fn check_gcs(&self) {
        let Some(timeout) = self.fs_gcs_timeout else {
            return;
        };
        if lock(&self.watch).check(timeout, std::time::Instant::now()) == Watch::Lost {
            self.shared.request(NavKind::Hold(HoldReason::GcsLost));
            self.shared.events.emit(
                Severity::Critical,
                format_args!("GCS lost {:.1} s: HOLD", timeout.as_secs_f64()),
            );
        }
    }

    /// A heartbeat of the accepted ground station.
    fn gcs_beat(&self) {
        if lock(&self.watch).beat(std::time::Instant::now()) == Watch::Back {
            self.shared.events.emit(
                Severity::Notice,
                format_args!("GCS heartbeat back; still holding"),
            );
        }
    }
}

/// The STATUSTEXT of an event (its first 50 bytes).
fn statustext(event: &Event) -> MavMessage {
    let severity = match event.severity {
        Severity::Info => MavSeverity::MAV_SEVERITY_INFO,
        Severity::Notice => MavSeverity::MAV_SEVERITY_NOTICE,
        Severity::Warning => MavSeverity::MAV_SEVERITY_WARNING,
        Severity::Critical => MavSeverity::MAV_SEVERITY_CRITICAL,
    };
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity,
        text: event.statustext().into(),
    })
}
