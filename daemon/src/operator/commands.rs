//! What an authorised message does: commands, modes, goals, missions, parameters, signing.

use super::Link;
use super::authority::MODE_GUIDED;
use super::geo::from_e7;
use super::goals::{self, Frame, Refused, Request};
use super::telemetry;
use crate::events::Severity;
use crate::param_protocol::ParamEvent;
use crate::state::{Goal, NavKind, lock};
use mavlink::MavHeader;
use mavlink::dialects::ardupilotmega::{
    COMMAND_ACK_DATA, COMMAND_INT_DATA, COMMAND_LONG_DATA, MISSION_ACK_DATA, MISSION_COUNT_DATA,
    MavCmd, MavFrame, MavMessage, MavMissionResult, MavResult, SETUP_SIGNING_DATA,
};
use serp_hal::base::Base;
use serp_mavlink::{Encoder, FrameRef, SecretKey, Signer, Verifier, key_file};

/// A COMMAND_LONG or COMMAND_INT, with positions in degrees.
struct Command {
    command: MavCmd,
    params: [f32; 4],
    /// Latitude and longitude [deg] (COMMAND_LONG params 5, 6; COMMAND_INT x, y).
    lat_lon: (f64, f64),
    frame: MavFrame,
}

impl Command {
    fn long(c: &COMMAND_LONG_DATA) -> Self {
        Command {
            command: c.command,
            params: [c.param1, c.param2, c.param3, c.param4],
            lat_lon: (f64::from(c.param5), f64::from(c.param6)),
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        }
    }

    fn int(c: &COMMAND_INT_DATA) -> Self {
        Command {
            command: c.command,
            params: [c.param1, c.param2, c.param3, c.param4],
            lat_lon: (from_e7(c.x), from_e7(c.y)),
            frame: c.frame,
        }
    }
}

impl<B: Base> Link<B> {
    /// Acts on an authorised message that is not a stop; returns the replies to its sender.
    pub(super) fn obey(&self, message: &MavMessage, frame: &FrameRef<'_>) -> Vec<MavMessage> {
        let mut out = Vec::new();
        let sender = (frame.system_id(), frame.component_id());
        match message {
            MavMessage::COMMAND_LONG(c) => self.command(Command::long(c), &mut out),
            MavMessage::COMMAND_INT(c) => self.command(Command::int(c), &mut out),
            #[allow(deprecated)]
            MavMessage::SET_MODE(m) => {
                self.set_mode(m.custom_mode);
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(t) => {
                out.extend(self.goal(goals::local_ned(t)).ok().map(|g| self.echo(&g)));
            }
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(t) => {
                out.extend(self.goal(goals::global_int(t)).ok().map(|g| self.echo(&g)));
            }
            MavMessage::MISSION_ITEM_INT(m) => {
                let request = guided(m.current, m.command)
                    .and_then(|()| goals::global(m.frame, from_e7(m.x), from_e7(m.y), None));
                out.push(mission_ack(sender, self.goal(request)));
            }
            #[allow(deprecated)]
            MavMessage::MISSION_ITEM(m) => {
                let request = guided(m.current, m.command)
                    .and_then(|()| goals::global(m.frame, f64::from(m.x), f64::from(m.y), None));
                out.push(mission_ack(sender, self.goal(request)));
            }
            MavMessage::MISSION_REQUEST_LIST(_) => {
                out.push(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                    count: 0,
                    target_system: sender.0,
                    target_component: sender.1,
                }));
            }
            MavMessage::MISSION_COUNT(_) => {
                out.push(mission_ack(sender, Err::<(), _>(Refused::NotGuided)));
            }
            MavMessage::MISSION_CLEAR_ALL(_) => {
                out.push(mission_ack(sender, Ok::<(), Refused>(())))
            }
            other => self.param_message(frame, other, &mut out),
        }
        out
    }

    /// Runs one COMMAND_LONG / COMMAND_INT and pushes its COMMAND_ACK (after any reply).
    /// Superseded commands that ground stations still send are answered too.
    #[allow(deprecated)]
    fn command(&self, c: Command, out: &mut Vec<MavMessage>) {
        let result = match c.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM if c.params[0] == 1.0 => self.arm(),
            MavCmd::MAV_CMD_DO_SET_MODE if c.params[1].is_finite() => {
                self.set_mode(c.params[1] as u32)
            }
            MavCmd::MAV_CMD_DO_REPOSITION => {
                let (lat, lon) = c.lat_lon;
                match self.goal(goals::global(c.frame, lat, lon, None)) {
                    Ok(_) => MavResult::MAV_RESULT_ACCEPTED,
                    Err(_) => MavResult::MAV_RESULT_DENIED,
                }
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE => self.request_message(c.params[0], out),
            MavCmd::MAV_CMD_GET_HOME_POSITION => self.request_message(242.0, out),
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => self.request_message(148.0, out),
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM | MavCmd::MAV_CMD_DO_FLIGHTTERMINATION => {
                self.report(
                    "bad param1",
                    Severity::Warning,
                    format_args!("{:?} param1 {} refused", c.command, c.params[0]),
                );
                MavResult::MAV_RESULT_DENIED
            }
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        };
        out.push(MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: c.command,
            result,
        }));
    }

    /// MAV_CMD_REQUEST_MESSAGE: the messages serpd can send on request.
    fn request_message(&self, id: f32, out: &mut Vec<MavMessage>) -> MavResult {
        let origin = self.config.origin.as_ref();
        match (id as u32, origin) {
            (148, _) => out.push(telemetry::autopilot_version(&self.config.identity)),
            (242 | 49, Some(o)) => {
                let mut both = Vec::new();
                telemetry::origin_messages(o, &mut both);
                let wanted = |m: &MavMessage| {
                    matches!(
                        (id as u32, m),
                        (242, MavMessage::HOME_POSITION(_))
                            | (49, MavMessage::GPS_GLOBAL_ORIGIN(_))
                    )
                };
                out.extend(both.into_iter().filter(wanted));
            }
            (242 | 49, None) => return MavResult::MAV_RESULT_DENIED,
            _ => return MavResult::MAV_RESULT_UNSUPPORTED,
        }
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn arm(&self) -> MavResult {
        let health = *self.base.health().borrow();
        match self.shared.safety.arm(health) {
            Ok(()) => {
                self.shared.events.emit(
                    Severity::Notice,
                    format_args!("armed: send a goal to drive"),
                );
                MavResult::MAV_RESULT_ACCEPTED
            }
            Err(why) => {
                self.report(
                    "arm refused",
                    Severity::Warning,
                    format_args!("arm refused: {why}"),
                );
                MavResult::MAV_RESULT_TEMPORARILY_REJECTED
            }
        }
    }

    /// A mode change that is not HOLD (HOLD is a stop, handled first).
    fn set_mode(&self, custom_mode: u32) -> MavResult {
        if custom_mode == MODE_GUIDED {
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        self.report(
            "mode unsupported",
            Severity::Warning,
            format_args!("mode {custom_mode} unsupported (HOLD 4, GUIDED 15)"),
        );
        MavResult::MAV_RESULT_UNSUPPORTED
    }

    /// Places `request` and makes it the goal; a refusal is counted and said.
    fn goal(&self, request: Result<Request, Refused>) -> Result<Goal, Refused> {
        let placed = request.and_then(|request| {
            if !self.shared.safety.arming().is_armed() {
                return Err(Refused::NotArmed);
            }
            let status = self.shared.status();
            if !status.localised {
                return Err(Refused::NotLocalised);
            }
            let at = Frame {
                pose: Some(status.pose),
                origin: self.config.origin.as_ref(),
                map: self.config.map,
            };
            goals::place(request, &at)
        });
        match &placed {
            Ok(goal) => {
                self.shared.request(NavKind::Goal(*goal));
                self.shared.events.emit(
                    Severity::Info,
                    format_args!("goal {:.2} {:.2} accepted", goal.x, goal.y),
                );
            }
            Err(why) => {
                self.shared.link.stats.goals_refused.inc();
                self.report(
                    "goal refused",
                    Severity::Warning,
                    format_args!("goal refused: {why}"),
                );
            }
        }
        placed
    }

    fn echo(&self, goal: &Goal) -> MavMessage {
        MavMessage::POSITION_TARGET_LOCAL_NED(goals::echo(goal, self.boot_ms()))
    }

    /// PARAM_* and FILE_TRANSFER_PROTOCOL.
    fn param_message(&self, frame: &FrameRef<'_>, message: &MavMessage, out: &mut Vec<MavMessage>) {
        let from = MavHeader {
            system_id: u32::from(frame.system_id()),
            component_id: frame.component_id(),
            sequence: frame.sequence(),
        };
        let mut params = self.shared.params.get();
        let event =
            lock(&self.params).handle(&from, message, std::time::Instant::now(), &mut params, out);
        match event {
            Some(ParamEvent::Applied { id, value }) => {
                match self.shared.params.update(|p| p.set(id, value)) {
                    Ok(()) => self.shared.events.emit(
                        Severity::Notice,
                        format_args!("{} = {value} applied", id.spec().name),
                    ),
                    Err(e) => self.report("param refused", Severity::Warning, format_args!("{e}")),
                }
            }
            Some(ParamEvent::Rejected(why)) => {
                self.report("param refused", Severity::Warning, format_args!("{why}"));
            }
            None => {}
        }
    }

    /// SETUP_SIGNING: a new key, accepted only signed with the current one.
    pub(super) async fn setup_signing(
        &self,
        s: &SETUP_SIGNING_DATA,
        auth: super::authority::Auth,
        frame: &FrameRef<'_>,
    ) {
        let current = lock(&self.inbound)
            .verifier
            .as_ref()
            .map(|v| v.key().clone());
        let offered = SecretKey::from_bytes(s.secret_key);
        let refuse = |why: &str| {
            self.report(
                "setup signing",
                Severity::Warning,
                format_args!("SETUP_SIGNING from {} refused: {why}", frame.system_id()),
            );
        };
        match current {
            None => refuse("no key here; run `serpd keys gen` on the robot"),
            Some(key) if key == offered => self.report(
                "setup signing",
                Severity::Notice,
                format_args!("SETUP_SIGNING: that key is already in use"),
            ),
            Some(_) if !auth.is_valid() => refuse("not signed with the current key"),
            Some(_) if s.secret_key == [0; 32] => {
                refuse("signing is not switched off over the link")
            }
            Some(_) => self.rotate(offered).await,
        }
    }

    /// Writes `key` to the key file, then checks and signs with it.
    async fn rotate(&self, key: SecretKey) {
        let Some(file) = lock(&self.inbound).signing_file.clone() else {
            return;
        };
        let written = {
            let (file, key) = (file.clone(), key.clone());
            tokio::task::spawn_blocking(move || key_file::create(&file, &key, true)).await
        };
        match written
            .map_err(|e| e.to_string())
            .and_then(|w| w.map_err(|e| e.to_string()))
        {
            Ok(()) => {
                let mut inbound = lock(&self.inbound);
                let newest = inbound.verifier.as_ref().map_or(0, Verifier::newest);
                inbound.verifier = Some(Verifier::new(key.clone(), newest));
                drop(inbound);
                *lock(&self.encoder) = Encoder::signing(
                    self.config.identity.sender(),
                    Signer::new(key.clone(), super::LINK_ID),
                );
                *lock(&self.shared.link.signing) = Some(key.fingerprint());
                self.shared.events.emit(
                    Severity::Notice,
                    format_args!("signing key changed to {}", key.fingerprint()),
                );
            }
            Err(e) => self.shared.events.emit(
                Severity::Warning,
                format_args!("SETUP_SIGNING not applied: {e}"),
            ),
        }
    }
}

/// A mission item is a guided goto when `current` is 2 and it is a NAV_WAYPOINT.
fn guided(current: u8, command: MavCmd) -> Result<(), Refused> {
    if current == 2 && command == MavCmd::MAV_CMD_NAV_WAYPOINT {
        Ok(())
    } else {
        Err(Refused::NotGuided)
    }
}

/// The MISSION_ACK for a mission item from `sender`.
fn mission_ack<T>((system, component): (u8, u8), outcome: Result<T, Refused>) -> MavMessage {
    let mavtype = match outcome {
        Ok(_) => MavMissionResult::MAV_MISSION_ACCEPTED,
        Err(Refused::Frame(_)) => MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
        Err(Refused::NotGuided) => MavMissionResult::MAV_MISSION_UNSUPPORTED,
        Err(Refused::NotArmed) => MavMissionResult::MAV_MISSION_DENIED,
        Err(_) => MavMissionResult::MAV_MISSION_INVALID,
    };
    MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: system,
        target_component: component,
        mavtype,
    })
}
