//! Who may do what on the operator link.
//!
//! Every received message falls in one [`Class`]:
//! - **stop** — ARM_DISARM with param1 = 0 (forced or not), DO_SET_MODE or SET_MODE to HOLD:
//!   stopping is the safe direction;
//! - **terminate** — DO_FLIGHTTERMINATION: it latches until a restart, so it is a command
//!   (refusable) that still stops the robot when refused ([`Decision::StopInstead`]);
//! - **command** — anything that changes what the robot does or knows: arm, goals, modes,
//!   PARAM_SET, MAVLink-FTP, missions, SETUP_SIGNING, other COMMAND_LONG/INT;
//! - **read** — PARAM_REQUEST_*, MISSION_REQUEST_LIST: answers only;
//! - **heartbeat** and everything else (**ignored**).
//!
//! The rules ([`decide`]):
//!
//! | | no key | key, validly signed | key, unsigned | key, bad signature / replay / stale |
//! |---|---|---|---|---|
//! | stop | obeyed | obeyed | per `accept_unsigned_kill` (default: obeyed) | as unsigned |
//! | terminate | ground station only; others: stop instead | obeyed | stop instead (if stops are obeyed) | as unsigned |
//! | command | ground station only | obeyed | refused | refused |
//! | read | answered | answered | refused | refused |
//! | heartbeat | feeds the GCS failsafe if from the ground station | feeds it if from the ground station | ignored | ignored |
//!
//! Without a key the sender's address is all there is to go by, and any host that can reach
//! the port can claim it; with a key the signature decides, whatever the address.

use mavlink::dialects::ardupilotmega::{MavCmd, MavMessage};
use serp_mavlink::Check;

/// Rover custom mode HOLD.
pub const MODE_HOLD: u32 = 4;
/// Rover custom mode GUIDED.
pub const MODE_GUIDED: u32 = 15;
/// MAV_CMD_COMPONENT_ARM_DISARM param2 that MAVProxy sends for a forced disarm.
pub const FORCE_DISARM: f32 = 21196.0;

/// What a message asks for, as far as authority goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Class {
    /// Stop the robot now.
    Stop(Stop),
    /// Flight termination.
    Terminate,
    /// Changes what the robot does.
    Command,
    /// Asks for information only.
    Read,
    /// A HEARTBEAT.
    Heartbeat,
    /// Nothing serpd acts on.
    Ignored,
}

/// Which stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stop {
    /// ARM_DISARM param1 = 0; `forced` with param2 = 21196.
    Disarm {
        /// Sent as a forced disarm.
        forced: bool,
    },
    /// Mode HOLD.
    Hold,
}

/// The message ids that can be a stop or a termination: the only ones decoded for a sender
/// whose budget is spent.
pub fn may_stop(message_id: u32) -> bool {
    matches!(message_id, 11 | 75 | 76)
}

/// The class of `message`.
pub fn classify(message: &MavMessage) -> Class {
    use MavMessage as M;
    match message {
        M::COMMAND_LONG(c) => command_class(c.command, c.param1, c.param2),
        M::COMMAND_INT(c) => command_class(c.command, c.param1, c.param2),
        #[allow(deprecated)]
        M::SET_MODE(m) if m.custom_mode == MODE_HOLD => Class::Stop(Stop::Hold),
        M::HEARTBEAT(_) => Class::Heartbeat,
        M::PARAM_REQUEST_LIST(_) | M::PARAM_REQUEST_READ(_) | M::MISSION_REQUEST_LIST(_) => {
            Class::Read
        }
        #[allow(deprecated)]
        M::SET_MODE(_)
        | M::SET_POSITION_TARGET_LOCAL_NED(_)
        | M::SET_POSITION_TARGET_GLOBAL_INT(_)
        | M::MISSION_ITEM(_)
        | M::MISSION_ITEM_INT(_)
        | M::MISSION_COUNT(_)
        | M::MISSION_CLEAR_ALL(_)
        | M::MISSION_SET_CURRENT(_)
        | M::PARAM_SET(_)
        | M::FILE_TRANSFER_PROTOCOL(_)
        | M::SETUP_SIGNING(_)
        | M::MANUAL_CONTROL(_)
        | M::RC_CHANNELS_OVERRIDE(_) => Class::Command,
        _ => Class::Ignored,
    }
}

// Superseded commands that ground stations still send are classified too.
#[allow(deprecated)]
fn command_class(command: MavCmd, param1: f32, param2: f32) -> Class {
    match command {
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM if param1 == 0.0 => Class::Stop(Stop::Disarm {
            forced: param2 == FORCE_DISARM,
        }),
        MavCmd::MAV_CMD_DO_SET_MODE if param2 == MODE_HOLD as f32 => Class::Stop(Stop::Hold),
        MavCmd::MAV_CMD_DO_FLIGHTTERMINATION if param1 > 0.5 => Class::Terminate,
        MavCmd::MAV_CMD_REQUEST_MESSAGE
        | MavCmd::MAV_CMD_GET_HOME_POSITION
        | MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
        | MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION => Class::Read,
        _ => Class::Command,
    }
}

/// How a frame stands with respect to the link's key.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Auth {
    /// The link has no key.
    Unkeyed,
    /// The key's verdict.
    Keyed(Check),
}

impl Auth {
    /// Signed with the key and new.
    pub fn is_valid(self) -> bool {
        self == Auth::Keyed(Check::Valid)
    }
}

/// What to do with a message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decision {
    /// Act on it.
    Obey,
    /// A refused termination: stop and latch like a disarm, but do not terminate.
    StopInstead(Refusal),
    /// Do not act on it.
    Refuse(Refusal),
}

/// Why a message was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refusal {
    /// The link has a key and the frame is not signed.
    Unsigned,
    /// Signed, but not with the key (or altered).
    BadSignature,
    /// A signed frame seen before (or older than its stream's last).
    Replayed,
    /// A signed frame of a new stream more than a minute old.
    Stale,
    /// No key, and the sender is not the ground station.
    NotGcs,
}

impl Refusal {
    /// A short cause name (also the throttle's key for its reports).
    pub fn cause(self) -> &'static str {
        match self {
            Refusal::Unsigned => "unsigned",
            Refusal::BadSignature => "bad signature",
            Refusal::Replayed => "replayed",
            Refusal::Stale => "stale signature",
            Refusal::NotGcs => "not the ground station",
        }
    }
}

/// The link's policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Policy {
    /// With a key: obey unsigned (or badly signed) stops.
    pub accept_unsigned_kill: bool,
}

/// What to do with a message of `class` with `auth` from a sender that `is_gcs` (or not).
pub fn decide(class: Class, auth: Auth, is_gcs: bool, policy: Policy) -> Decision {
    let refused = match auth {
        Auth::Unkeyed => None,
        Auth::Keyed(Check::Valid) => return Decision::Obey,
        Auth::Keyed(check) => Some(refusal(check)),
    };
    let stops = policy.accept_unsigned_kill;
    match (class, refused) {
        (Class::Stop(_), Some(why)) if !stops => Decision::Refuse(why),
        (Class::Stop(_), _) => Decision::Obey,
        (Class::Terminate, None) if is_gcs => Decision::Obey,
        (Class::Terminate, None) => Decision::StopInstead(Refusal::NotGcs),
        (Class::Terminate, Some(why)) if stops => Decision::StopInstead(why),
        (Class::Command, None) if !is_gcs => Decision::Refuse(Refusal::NotGcs),
        (_, None) => Decision::Obey,
        (_, Some(why)) => Decision::Refuse(why),
    }
}

fn refusal(check: Check) -> Refusal {
    match check {
        Check::Valid | Check::Unsigned => Refusal::Unsigned,
        Check::BadSignature => Refusal::BadSignature,
        Check::Replayed => Refusal::Replayed,
        Check::Stale => Refusal::Stale,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{COMMAND_LONG_DATA, PARAM_SET_DATA};

    const OPEN: Policy = Policy {
        accept_unsigned_kill: true,
    };
    const STRICT: Policy = Policy {
        accept_unsigned_kill: false,
    };
    const UNSIGNED: Auth = Auth::Keyed(Check::Unsigned);
    const SIGNED: Auth = Auth::Keyed(Check::Valid);
    const REPLAY: Auth = Auth::Keyed(Check::Replayed);
    const DISARM: Class = Class::Stop(Stop::Disarm { forced: false });

    fn long(command: MavCmd, param1: f32, param2: f32) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command,
            param1,
            param2,
            ..Default::default()
        })
    }

    #[test]
    fn messages_fall_in_their_class() {
        let disarm = long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, FORCE_DISARM);
        assert_eq!(
            classify(&disarm),
            Class::Stop(Stop::Disarm { forced: true })
        );
        let arm = long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0);
        assert_eq!(classify(&arm), Class::Command);
        let hold = long(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 4.0);
        assert_eq!(classify(&hold), Class::Stop(Stop::Hold));
        let guided = long(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 15.0);
        assert_eq!(classify(&guided), Class::Command);
        let end = long(MavCmd::MAV_CMD_DO_FLIGHTTERMINATION, 1.0, 0.0);
        assert_eq!(classify(&end), Class::Terminate);
        let set = MavMessage::PARAM_SET(PARAM_SET_DATA::default());
        assert_eq!(classify(&set), Class::Command);
        for m in [&disarm, &arm, &hold, &end] {
            assert!(may_stop(mavlink::Message::message_id(m)));
        }
    }

    #[test]
    fn without_a_key_only_the_gcs_commands_but_anyone_stops() {
        for gcs in [true, false] {
            assert_eq!(decide(DISARM, Auth::Unkeyed, gcs, STRICT), Decision::Obey);
            assert_eq!(
                decide(Class::Read, Auth::Unkeyed, gcs, OPEN),
                Decision::Obey
            );
        }
        assert_eq!(
            decide(Class::Command, Auth::Unkeyed, true, OPEN),
            Decision::Obey
        );
        assert_eq!(
            decide(Class::Command, Auth::Unkeyed, false, OPEN),
            Decision::Refuse(Refusal::NotGcs)
        );
        assert_eq!(
            decide(Class::Terminate, Auth::Unkeyed, false, OPEN),
            Decision::StopInstead(Refusal::NotGcs)
        );
    }

    #[test]
    fn with_a_key_the_signature_decides_and_stops_follow_the_policy() {
        for gcs in [true, false] {
            assert_eq!(decide(Class::Command, SIGNED, gcs, STRICT), Decision::Obey);
            assert_eq!(
                decide(Class::Command, UNSIGNED, gcs, OPEN),
                Decision::Refuse(Refusal::Unsigned)
            );
            assert_eq!(
                decide(Class::Command, REPLAY, gcs, OPEN),
                Decision::Refuse(Refusal::Replayed)
            );
            assert_eq!(
                decide(Class::Read, UNSIGNED, gcs, OPEN),
                Decision::Refuse(Refusal::Unsigned)
            );
        }
        assert_eq!(decide(DISARM, UNSIGNED, false, OPEN), Decision::Obey);
        assert_eq!(decide(DISARM, REPLAY, false, OPEN), Decision::Obey);
        assert_eq!(
            decide(DISARM, UNSIGNED, true, STRICT),
            Decision::Refuse(Refusal::Unsigned)
        );
        assert_eq!(
            decide(Class::Terminate, UNSIGNED, true, OPEN),
            Decision::StopInstead(Refusal::Unsigned)
        );
        assert_eq!(
            decide(Class::Terminate, UNSIGNED, true, STRICT),
            Decision::Refuse(Refusal::Unsigned)
        );
        assert_eq!(
            decide(Class::Terminate, SIGNED, false, STRICT),
            Decision::Obey
        );
    }
}
