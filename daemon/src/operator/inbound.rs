//! The receiving side: datagrams (or serial bytes) → frames → stops first → the rest within
//! the sender's budget.
//!
//! Per datagram, in two passes over its frames:
//! 1. frames that may be a stop or a termination (SET_MODE, COMMAND_INT, COMMAND_LONG) are
//!    checked and, if they are one, acted on — whatever the sender's budget;
//! 2. every other frame is charged to its sender's budget and, within it, handled.
//!
//! Signatures are checked once per frame (a second check would see a replay). At most
//! [`MAX_FRAMES`] frames of one datagram are looked at; the rest are counted and dropped.

use super::Link;
use super::authority::{self, Auth, Class, Decision, Refusal, Stop};
use super::budget::Payer;
use super::peer::Source;
use crate::events::Severity;
use crate::safety::StopReason;
use crate::state::lock;
use mavlink::Message;
use mavlink::dialects::ardupilotmega::{COMMAND_ACK_DATA, MavCmd, MavMessage, MavResult, MavType};
use serp_hal::base::Base;
use serp_mavlink::{Check, FrameRef, StreamDecoder, frames};
use std::io;
use std::sync::Arc;
use std::time::SystemTime;
use tokio::io::AsyncReadExt;

/// Most frames of one datagram looked at.
pub const MAX_FRAMES: usize = 32;
/// Datagrams taken from the socket before other tasks get a turn.
const DRAIN: usize = 256;
/// Largest datagram read whole [bytes].
const MAX_DATAGRAM: usize = 65_536;

/// Receives until the link fails.
pub async fn run<B: Base>(link: Arc<Link<B>>) -> io::Result<()> {
    match &link.transport {
        super::Transport::Udp(socket) => receive_udp(&link, socket).await,
        super::Transport::Serial { .. } => receive_serial(&link).await,
    }
}

async fn receive_udp<B: Base>(
    link: &Link<B>,
    socket: &serp_mavlink::DatagramSocket,
) -> io::Result<()> {
    let mut buf = vec![0u8; MAX_DATAGRAM];
    loop {
        match socket.recv(&mut buf).await {
            Ok(got) => {
                link.datagram(&buf[..got.len], Source::Net(got.from), got.arrived)
                    .await
            }
            Err(e) => {
                link.receive_failed(&e);
                tokio::time::sleep(std::time::Duration::from_millis(10)).await;
                continue;
            }
        }
        for _ in 0..DRAIN {
            match socket.try_recv(&mut buf) {
                Ok(got) => {
                    link.datagram(&buf[..got.len], Source::Net(got.from), got.arrived)
                        .await
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) => {
                    link.receive_failed(&e);
                    break;
                }
            }
        }
        tokio::task::yield_now().await;
    }
}

async fn receive_serial<B: Base>(link: &Link<B>) -> io::Result<()> {
    let Some(mut reader) = link.transport.take_serial_reader() else {
        return Err(io::Error::other("the serial reader is already taken"));
    };
    let mut decoder = StreamDecoder::new();
    let mut buf = [0u8; 512];
    loop {
        let n = reader.read(&mut buf).await?;
        if n == 0 {
            return Err(io::Error::new(
                io::ErrorKind::UnexpectedEof,
                "serial line closed",
            ));
        }
        link.shared.link.stats.datagrams.inc();
        let skipped = decoder.skipped();
        let mut rest = &buf[..n];
        while !rest.is_empty() {
            let taken = decoder.push(rest);
            rest = &rest[taken..];
            while let Some(frame) = decoder.next_frame() {
                let mut copy = [0u8; serp_mavlink::frame::MAX_FRAME];
                let bytes = &mut copy[..frame.bytes().len()];
                bytes.copy_from_slice(frame.bytes());
                link.frames_of(bytes, Source::Wire, SystemTime::now()).await;
            }
        }
        let stats = &link.shared.link.stats;
        stats.skipped_bytes.add(decoder.skipped() - skipped);
    }
}

/// One frame's standing after pass 1.
#[derive(Clone, Copy)]
struct Seen {
    auth: Auth,
    handled: bool,
}

impl<B: Base> Link<B> {
    /// Handles one datagram.
    async fn datagram(&self, bytes: &[u8], from: Source, arrived: SystemTime) {
        self.shared.link.stats.datagrams.inc();
        if self.frames_of(bytes, from, arrived).await == 0 {
            // Garbage still costs its sender: a flood of it must not crowd the others out.
            let payer = self.payer(from);
            lock(&self.inbound)
                .budgets
                .take(payer, std::time::Instant::now());
        }
    }

    /// The two passes over the frames of `bytes` (one datagram, or one frame of a stream);
    /// returns how many valid frames it held.
    async fn frames_of(&self, bytes: &[u8], from: Source, arrived: SystemTime) -> usize {
        let stats = &self.shared.link.stats;
        let mut seen = [None::<Seen>; MAX_FRAMES];
        let mut it = frames(bytes);
        let mut count = 0;
        for (i, frame) in it.by_ref().enumerate() {
            count += 1;
            let Some(slot) = seen.get_mut(i) else {
                stats.excess_frames.inc();
                continue;
            };
            if !authority::may_stop(frame.message_id()) {
                continue;
            }
            let auth = self.authenticate(&frame);
            let handled = self.try_stop(&frame, auth, from, arrived).await;
            *slot = Some(Seen { auth, handled });
        }
        let left = it.leftovers();
        stats.frames.add(count as u64);
        stats.skipped_bytes.add(left.skipped as u64);
        stats.bad_crc.add(left.bad_crc as u64);
        for (i, frame) in frames(bytes).take(MAX_FRAMES).enumerate() {
            if seen[i].is_some_and(|s| s.handled) {
                continue;
            }
            if !lock(&self.inbound)
                .budgets
                .take(self.payer(from), std::time::Instant::now())
            {
                stats.rate_limited.inc();
                continue;
            }
            let auth = match seen[i] {
                Some(s) => s.auth,
                None => self.authenticate(&frame),
            };
            self.message(&frame, auth, from).await;
        }
        count
    }

    fn payer(&self, from: Source) -> Payer {
        match from {
            Source::Net(address) if !lock(&self.peer).is_gcs(from) => Payer::Other(address),
            _ => Payer::Gcs,
        }
    }

    /// The frame's standing with respect to the key (checked once: the check advances the
    /// sender's stream).
    fn authenticate(&self, frame: &FrameRef<'_>) -> Auth {
        match &mut lock(&self.inbound).verifier {
            Some(verifier) => Auth::Keyed(verifier.check(frame)),
            None => Auth::Unkeyed,
        }
    }

    /// Acts on `frame` if it is a stop or a termination for us; `true` if it was one.
    async fn try_stop(
        &self,
        frame: &FrameRef<'_>,
        auth: Auth,
        from: Source,
        arrived: SystemTime,
    ) -> bool {
        let Ok(message) = frame.decode() else {
            return false;
        };
        let class = authority::classify(&message);
        if !matches!(class, Class::Stop(_) | Class::Terminate) || !self.for_us(&message) {
            return false;
        }
        let is_gcs = lock(&self.peer).is_gcs(from);
        let decision = authority::decide(class, auth, is_gcs, self.config.policy);
        let result = match (class, decision) {
            (Class::Stop(Stop::Disarm { forced }), Decision::Obey) => {
                self.kill(StopReason::OperatorKill, forced, arrived).await;
                MavResult::MAV_RESULT_ACCEPTED
            }
            (Class::Stop(Stop::Hold), Decision::Obey) => {
                self.hold().await;
                MavResult::MAV_RESULT_ACCEPTED
            }
            (_, Decision::Obey) => {
                self.kill(StopReason::Terminated, false, arrived).await;
                MavResult::MAV_RESULT_ACCEPTED
            }
            (_, Decision::StopInstead(why)) => {
                self.kill(StopReason::OperatorKill, false, arrived).await;
                self.refused(why, &message, frame, " (stopped instead)");
                MavResult::MAV_RESULT_DENIED
            }
            (_, Decision::Refuse(why)) => {
                self.refused(why, &message, frame, "");
                MavResult::MAV_RESULT_DENIED
            }
        };
        if let Some(command) = command_of(&message) {
            self.acknowledge(from, is_gcs, command, result).await;
        }
        true
    }

    /// Acknowledges a command to its sender (to a sender other than the ground station only
    /// within its budget: a flood of kills must not become a flood of answers).
    async fn acknowledge(&self, to: Source, is_gcs: bool, command: MavCmd, result: MavResult) {
        if !is_gcs
            && !lock(&self.inbound)
                .budgets
                .take(self.payer(to), std::time::Instant::now())
        {
            return;
        }
        let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA { command, result });
        self.send(to, &ack).await;
    }

    /// Counts and reports a refusal.
    fn refused(&self, why: Refusal, message: &MavMessage, frame: &FrameRef<'_>, note: &str) {
        let stats = &self.shared.link.stats;
        match why {
            Refusal::Unsigned => stats.unsigned.inc(),
            Refusal::BadSignature => stats.bad_signature.inc(),
            Refusal::Replayed | Refusal::Stale => stats.replayed.inc(),
            Refusal::NotGcs => stats.not_gcs.inc(),
        }
        self.report(
            why.cause(),
            Severity::Warning,
            format_args!(
                "{} from {}/{} refused: {}{note}",
                name_of(message),
                frame.system_id(),
                frame.component_id(),
                why.cause()
            ),
        );
    }

    /// Whether a targeted message is for us (untargeted ones are).
    fn for_us(&self, message: &MavMessage) -> bool {
        let (system, component) = (message.target_system_id(), message.target_component_id());
        match (system, component) {
            (Some(s), Some(c)) => self.config.identity.addressed(s, c),
            (Some(s), None) => s == 0 || s == self.config.identity.system_id,
            _ => true,
        }
    }

    /// Pass 2: any message but a stop.
    async fn message(&self, frame: &FrameRef<'_>, auth: Auth, from: Source) {
        let message = match frame.decode() {
            Ok(m) => m,
            Err(_) => {
                self.shared.link.stats.undecodable.inc();
                return;
            }
        };
        let is_gcs = self.offer(from, auth, &message);
        if !is_gcs {
            self.shared.link.stats.strangers.inc();
        }
        if !self.for_us(&message) {
            return;
        }
        let class = authority::classify(&message);
        if let MavMessage::SETUP_SIGNING(s) = &message {
            return self.setup_signing(s, auth, frame).await;
        }
        match authority::decide(class, auth, is_gcs, self.config.policy) {
            Decision::Obey => {}
            Decision::Refuse(why) | Decision::StopInstead(why) => {
                if class == Class::Heartbeat {
                    return;
                }
                self.refused(why, &message, frame, "");
                if let Some(command) = command_of(&message) {
                    self.acknowledge(from, is_gcs, command, MavResult::MAV_RESULT_DENIED)
                        .await;
                }
                return;
            }
        }
        if class == Class::Heartbeat {
            if is_gcs && is_gcs_heartbeat(&message) {
                self.gcs_beat();
            }
            return;
        }
        let replies = self.obey(&message, frame);
        for reply in &replies {
            self.send(from, reply).await;
        }
    }

    /// Notes the frame for the choice of ground station; returns whether its sender is it.
    fn offer(&self, from: Source, auth: Auth, message: &MavMessage) -> bool {
        let qualifies = match auth {
            Auth::Keyed(check) => check == Check::Valid,
            Auth::Unkeyed => is_gcs_heartbeat(message),
        };
        let mut peer = lock(&self.peer);
        let accepted = peer.offer(from, qualifies, std::time::Instant::now());
        let is_gcs = peer.is_gcs(from);
        drop(peer);
        if let Some(change) = accepted {
            *lock(&self.shared.link.gcs) = Some(change.address);
            match change.replaced {
                Some(old) => self.shared.events.emit(
                    Severity::Notice,
                    format_args!("ground station now {} (was {old}, silent)", change.address),
                ),
                None => self.shared.events.emit(
                    Severity::Notice,
                    format_args!("ground station {}", change.address),
                ),
            }
        }
        is_gcs
    }
}

fn is_gcs_heartbeat(message: &MavMessage) -> bool {
    matches!(message, MavMessage::HEARTBEAT(h) if h.mavtype == MavType::MAV_TYPE_GCS)
}

/// The command a COMMAND_LONG or COMMAND_INT carries.
pub fn command_of(message: &MavMessage) -> Option<MavCmd> {
    match message {
        MavMessage::COMMAND_LONG(c) => Some(c.command),
        MavMessage::COMMAND_INT(c) => Some(c.command),
        _ => None,
    }
}

/// A short name of a message for reports: the command for COMMAND_*, else the message.
pub fn name_of(message: &MavMessage) -> String {
    match command_of(message) {
        Some(command) => format!("{command:?}")
            .trim_start_matches("MAV_CMD_")
            .to_owned(),
        None => message.message_name().to_owned(),
    }
}
