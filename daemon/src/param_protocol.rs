//! The MAVLink PARAM protocol over [`TABLE`], as a pure state machine.
//!
//! No sockets, no runtime, no clock reads: the operator-link task feeds every received
//! message to [`ParamServer::handle`] with the current time, calls [`ParamServer::poll`] when
//! [`ParamServer::next_due`] says so, and sends whatever lands in `out` (times are
//! `std::time::Instant`; from tokio, `tokio::time::Instant::into_std`).
//!
//! - PARAM_REQUEST_LIST starts a paced list of every row of [`TABLE`] in table order
//!   (`param_index` = row, `param_count` = `TABLE.len()`); a second request restarts it.
//! - PARAM_REQUEST_READ answers one row, by name (`param_index` = -1) or by index; an unknown
//!   name or an index out of range gets no answer, as ArduPilot and PX4 do.
//! - PARAM_SET looks the name up, checks it against the table and applies it through
//!   [`PlannerParams::set`]; the PARAM_VALUE echo always carries the value in force afterwards
//!   (the new one, or the old one on rejection). [`Scope::Restart`] rows are refused on the
//!   running planner ([`ParamError::NeedsRestart`]) unless the value is unchanged.
//! - FILE_TRANSFER_PROTOCOL requests get a NAK FileNotFound, so MAVProxy gives up on
//!   MAVLink-FTP `@PARAM/param.pck` at once instead of after ≈ 12 s of retries.
//!
//! Every value travels as `MAV_PARAM_TYPE_REAL32`, whole numbers included. An incoming f32 is
//! read as the shortest decimal that rounds to it (so `0.02` typed at a ground station is
//! 0.02 here, not 0.0199999995529651641845703125, and a bound like `MPC_TOL`'s 0.001 can be
//! set exactly); values with more than about 7 significant digits cannot cross MAVLink
//! exactly.
//!
//! Messages are accepted when `target_system` is ours or 0 and `target_component` is ours or
//! 0; anything else is ignored without an answer.

use mavlink::dialects::ardupilotmega::{
    FILE_TRANSFER_PROTOCOL_DATA, MavFtpErr, MavFtpOpcode, MavMessage, MavParamType,
    PARAM_REQUEST_READ_DATA, PARAM_SET_DATA, PARAM_VALUE_DATA,
};
use mavlink::types::CharArray;
use mavlink::{MavHeader, Message};
use serp_core::params::{ParamError, ParamId, ParamSpec, PlannerParams, Scope, TABLE};
use std::borrow::Cow;
use std::fmt;
use std::time::{Duration, Instant};

/// PARAM_VALUEs a running list sends per burst.
pub const LIST_BURST: usize = 2;
/// Least time between two bursts of a running list. With [`LIST_BURST`] this caps the list at
/// 100 PARAM_VALUE/s (≈ 3.7 kB/s of MAVLink 2, inside a 57600-baud telemetry radio); the 24
/// rows take ≈ 240 ms.
pub const LIST_PERIOD: Duration = Duration::from_millis(20);

/// Every value is announced and accepted as this type.
const PARAM_TYPE: MavParamType = MavParamType::MAV_PARAM_TYPE_REAL32;
/// `param_count` of every PARAM_VALUE.
const PARAM_COUNT: u16 = TABLE.len() as u16;
// PARAM_REQUEST_READ addresses rows with an i16.
const _: () = assert!(TABLE.len() <= i16::MAX as usize);

/// Length of the MAVLink-FTP header in FILE_TRANSFER_PROTOCOL's payload: seq u16, session u8,
/// opcode u8, size u8, req_opcode u8, burst_complete u8, padding u8, offset u32 (all LE).
const FTP_HEADER_LEN: usize = 12;

/// What a PARAM_SET did, for the caller to act on (push to the planner, or tell the operator).
#[derive(Clone, Debug, PartialEq)]
pub enum ParamEvent {
    /// The value was applied to the `PlannerParams` passed in; the running planner should take
    /// it at its next tick.
    Applied {
        /// Which parameter changed.
        id: ParamId,
        /// Its new value (whole numbers as f64).
        value: f64,
    },
    /// The set was refused and nothing changed; send the reason as a STATUSTEXT.
    Rejected(Rejection),
}

/// Why a PARAM_SET was refused.
#[derive(Clone, Debug, PartialEq)]
pub enum Rejection {
    /// The table refused the value (unknown name, bounds, not finite, not whole,
    /// inconsistent, or a restart-scope parameter).
    Param(ParamError),
    /// The value was not sent as REAL32, the only type this server announces; reading the
    /// bits as a float would set a meaningless value.
    WrongType {
        /// The parameter's MAVLink name.
        name: &'static str,
        /// The type the PARAM_SET claimed.
        param_type: MavParamType,
    },
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Rejection::Param(e) => e.fmt(f),
            Rejection::WrongType { name, param_type } => {
                write!(f, "{name}: sent as {param_type:?}, expected REAL32")
            }
        }
    }
}

impl std::error::Error for Rejection {}

impl From<ParamError> for Rejection {
    fn from(e: ParamError) -> Self {
        Rejection::Param(e)
    }
}

/// The PARAM protocol endpoint of one MAVLink identity.
#[derive(Clone, Debug)]
pub struct ParamServer {
    /// Our MAVLink system id.
    system_id: u8,
    /// Our MAVLink component id.
    component_id: u8,
    /// Row of [`TABLE`] the running list sends next; `None` when no list runs.
    list_next: Option<usize>,
    /// When the last list burst went out; the next may follow [`LIST_PERIOD`] later.
    last_burst: Option<Instant>,
}

impl ParamServer {
    /// A server answering for `(system_id, component_id)`, with no list running.
    pub fn new((system_id, component_id): (u8, u8)) -> Self {
        ParamServer {
            system_id,
            component_id,
            list_next: None,
            last_burst: None,
        }
    }

    /// Handles one received message from `from` at time `now`, pushing any answer to `out`.
    ///
    /// A PARAM_SET that passes is applied to `params`. Returns what a PARAM_SET did; `None`
    /// for every other message, for messages not addressed to us, and for a PARAM_SET that
    /// repeats the value in force (it is echoed, nothing changes).
    pub fn handle(
        &mut self,
        from: &MavHeader,
        msg: &MavMessage,
        now: Instant,
        params: &mut PlannerParams,
        out: &mut Vec<MavMessage>,
    ) -> Option<ParamEvent> {
        if !self.is_for_us(msg) {
            return None;
        }
        match msg {
            MavMessage::PARAM_REQUEST_LIST(_) => {
                self.list_next = Some(0);
                self.poll(now, params, out);
                None
            }
            MavMessage::PARAM_REQUEST_READ(m) => {
                out.extend(read_row(m).map(|spec| param_value(spec, params)));
                None
            }
            MavMessage::PARAM_SET(m) => set(m, params, out),
            MavMessage::FILE_TRANSFER_PROTOCOL(m) => {
                out.extend(ftp_nak(from, m));
                None
            }
            _ => None,
        }
    }

    /// Sends the next burst of a running list if [`LIST_PERIOD`] has passed since the last one:
    /// at most [`LIST_BURST`] PARAM_VALUEs, carrying the values in `params` now.
    pub fn poll(&mut self, now: Instant, params: &PlannerParams, out: &mut Vec<MavMessage>) {
        let Some(start) = self.list_next else {
            return;
        };
        if self
            .last_burst
            .is_some_and(|t| now.saturating_duration_since(t) < LIST_PERIOD)
        {
            return;
        }
        let end = (start + LIST_BURST).min(TABLE.len());
        out.extend(TABLE[start..end].iter().map(|s| param_value(s, params)));
        self.last_burst = Some(now);
        self.list_next = (end < TABLE.len()).then_some(end);
    }

    /// When [`poll`](Self::poll) next has something to send; `None` while no list runs.
    pub fn next_due(&self) -> Option<Instant> {
        self.list_next.and(self.last_burst).map(|t| t + LIST_PERIOD)
    }

    /// Whether `msg` is addressed to us: target system ours or 0 (broadcast), and target
    /// component ours or 0. Messages without a target are not.
    fn is_for_us(&self, msg: &MavMessage) -> bool {
        let matches = |target: Option<u8>, own: u8| target.is_some_and(|t| t == own || t == 0);
        matches(msg.target_system_id(), self.system_id)
            && matches(msg.target_component_id(), self.component_id)
    }
}

/// The row a PARAM_REQUEST_READ asks for, if it exists.
fn read_row(m: &PARAM_REQUEST_READ_DATA) -> Option<&'static ParamSpec> {
    match m.param_index {
        -1 => by_name(&field_name(&m.param_id)),
        i => usize::try_from(i).ok().and_then(|i| TABLE.get(i)),
    }
}

/// Handles a PARAM_SET addressed to us: decide, then echo the value in force.
fn set(
    m: &PARAM_SET_DATA,
    params: &mut PlannerParams,
    out: &mut Vec<MavMessage>,
) -> Option<ParamEvent> {
    let name = field_name(&m.param_id);
    let Some(spec) = by_name(&name) else {
        let unknown = ParamError::Unknown(name.into_owned());
        return Some(ParamEvent::Rejected(unknown.into()));
    };
    let event = apply_set(spec, m, params);
    out.push(param_value(spec, params));
    event
}

/// Checks and applies one PARAM_SET to a known row; `None` when the value is already in force.
fn apply_set(
    spec: &'static ParamSpec,
    m: &PARAM_SET_DATA,
    params: &mut PlannerParams,
) -> Option<ParamEvent> {
    let rejected = |r: Rejection| Some(ParamEvent::Rejected(r));
    if m.param_type != PARAM_TYPE {
        return rejected(Rejection::WrongType {
            name: spec.name,
            param_type: m.param_type,
        });
    }
    if !m.param_value.is_finite() {
        return rejected(ParamError::NonFinite { name: spec.name }.into());
    }
    // The value we announce, sent back (e.g. by `param load` of a file saved from us).
    if m.param_value == params.get(spec.id) as f32 {
        return None;
    }
    if spec.scope == Scope::Restart {
        return rejected(ParamError::NeedsRestart { name: spec.name }.into());
    }
    let value = widen(m.param_value);
    match params.set(spec.id, value) {
        Ok(()) => Some(ParamEvent::Applied { id: spec.id, value }),
        Err(e) => rejected(e.into()),
    }
}

/// The row with this MAVLink name (exact, case-sensitive; config keys are not MAVLink names).
pub fn by_name(name: &str) -> Option<&'static ParamSpec> {
    TABLE.iter().find(|s| s.name == name)
}

/// A MAVLink `param_id`: up to 16 bytes, NUL-terminated only when shorter than 16.
fn field_name(field: &CharArray<16>) -> Cow<'_, str> {
    let bytes = field.split(|&b| b == 0).next().unwrap_or_default();
    String::from_utf8_lossy(bytes)
}

/// The decimal a ground station most likely sent: the shortest one that rounds to `v` in
/// f32, read as f64. Parsing a finite f32's decimal cannot fail; the fallback only keeps
/// this total.
fn widen(v: f32) -> f64 {
    v.to_string().parse().unwrap_or(f64::from(v))
}

/// PARAM_VALUE for one row with its current value.
fn param_value(spec: &ParamSpec, params: &PlannerParams) -> MavMessage {
    MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
        param_value: params.get(spec.id) as f32,
        param_count: PARAM_COUNT,
        param_index: spec.id as u16,
        param_id: CharArray::from(spec.name),
        param_type: PARAM_TYPE,
    })
}

/// NAK FileNotFound to a MAVLink-FTP request (replies, opcode ≥ ACK, are not answered):
/// seq + 1, the request's session, size 1, req_opcode = the request's opcode, offset 0,
/// data[0] = the error code; addressed to the sender.
fn ftp_nak(from: &MavHeader, req: &FILE_TRANSFER_PROTOCOL_DATA) -> Option<MavMessage> {
    let p = &req.payload;
    let opcode = p[3];
    if opcode >= MavFtpOpcode::MAV_FTP_OPCODE_ACK as u8 {
        return None;
    }
    let target_system = u8::try_from(from.system_id).ok()?;
    let seq = u16::from_le_bytes([p[0], p[1]]).wrapping_add(1);
    let mut payload = [0u8; 251];
    payload[..2].copy_from_slice(&seq.to_le_bytes());
    payload[2] = p[2];
    payload[3] = MavFtpOpcode::MAV_FTP_OPCODE_NAK as u8;
    payload[4] = 1;
    payload[5] = opcode;
    payload[FTP_HEADER_LEN] = MavFtpErr::MAV_FTP_ERR_FILENOTFOUND as u8;
    Some(MavMessage::FILE_TRANSFER_PROTOCOL(
        FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system,
            target_component: from.component_id,
            payload,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::PARAM_REQUEST_LIST_DATA;

    const US: (u8, u8) = (1, 191);

    fn gcs() -> MavHeader {
        MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        }
    }

    /// Feeds one message from the ground station to `server` at `now`: (event, answers).
    fn exchange(
        server: &mut ParamServer,
        params: &mut PlannerParams,
        msg: MavMessage,
        now: Instant,
    ) -> (Option<ParamEvent>, Vec<MavMessage>) {
        let mut out = Vec::new();
        let event = server.handle(&gcs(), &msg, now, params, &mut out);
        (event, out)
    }

    fn values(out: &[MavMessage]) -> Vec<PARAM_VALUE_DATA> {
        out.iter()
            .map(|m| match m {
                MavMessage::PARAM_VALUE(v) => v.clone(),
                other => panic!("expected PARAM_VALUE, got {other:?}"),
            })
            .collect()
    }

    fn list(target: (u8, u8)) -> MavMessage {
        MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: target.0,
            target_component: target.1,
        })
    }

    fn read(name: &str, index: i16) -> MavMessage {
        MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: index,
            target_system: US.0,
            target_component: US.1,
            param_id: CharArray::from(name),
        })
    }

    fn set_msg(name: &str, value: f32, target: (u8, u8)) -> MavMessage {
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: value,
            target_system: target.0,
            target_component: target.1,
            param_id: CharArray::from(name),
            param_type: PARAM_TYPE,
        })
    }

    /// Sends a PARAM_SET to `target` on default params; returns event, echoes, resulting params.
    fn try_set_to(
        name: &str,
        value: f32,
        target: (u8, u8),
    ) -> (Option<ParamEvent>, Vec<PARAM_VALUE_DATA>, PlannerParams) {
        let mut params = PlannerParams::default();
        let mut server = ParamServer::new(US);
        let msg = set_msg(name, value, target);
        let (event, out) = exchange(&mut server, &mut params, msg, Instant::now());
        (event, values(&out), params)
    }

    /// [`try_set_to`] addressed to us.
    fn try_set(
        name: &str,
        value: f32,
    ) -> (Option<ParamEvent>, Vec<PARAM_VALUE_DATA>, PlannerParams) {
        try_set_to(name, value, US)
    }

    fn rejected_with(event: Option<ParamEvent>) -> ParamError {
        match event {
            Some(ParamEvent::Rejected(Rejection::Param(e))) => e,
            other => panic!("expected a table rejection, got {other:?}"),
        }
    }

    #[test]
    fn whole_list_is_paced_and_complete() {
        let mut params = PlannerParams::default();
        let mut server = ParamServer::new(US);
        let t0 = Instant::now();
        let (_, mut out) = exchange(&mut server, &mut params, list((0, 0)), t0);
        assert_eq!(out.len(), LIST_BURST, "first burst goes out at once");
        let mut now = t0;
        // Polling faster than the period sends nothing extra.
        server.poll(t0 + LIST_PERIOD / 2, &params, &mut out);
        assert_eq!(out.len(), LIST_BURST);
        while let Some(due) = server.next_due() {
            assert_eq!(due, now + LIST_PERIOD);
            now = due;
            let before = out.len();
            server.poll(now, &params, &mut out);
            assert!((1..=LIST_BURST).contains(&(out.len() - before)));
        }
        let got = values(&out);
        assert_eq!(got.len(), TABLE.len());
        for (row, (v, spec)) in got.iter().zip(&TABLE).enumerate() {
            assert_eq!(v.param_index as usize, row);
            assert_eq!(v.param_count as usize, TABLE.len());
            assert_eq!(field_name(&v.param_id), spec.name);
            assert_eq!(v.param_value, spec.default as f32);
            assert_eq!(v.param_type, PARAM_TYPE);
        }
        let mut names: Vec<_> = got.iter().map(|v| field_name(&v.param_id)).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), TABLE.len(), "every name exactly once");
        server.poll(now + LIST_PERIOD * 10, &params, &mut out);
        assert_eq!(out.len(), TABLE.len(), "a finished list sends nothing more");
    }

    #[test]
    fn second_request_restarts_the_list_without_breaking_the_pace() {
        let mut params = PlannerParams::default();
        let mut server = ParamServer::new(US);
        let t0 = Instant::now();
        let (_, mut out) = exchange(&mut server, &mut params, list(US), t0);
        server.poll(t0 + LIST_PERIOD, &params, &mut out);
        assert_eq!(out.len(), 2 * LIST_BURST);
        let t1 = t0 + LIST_PERIOD + Duration::from_millis(1);
        server.handle(&gcs(), &list(US), t1, &mut params, &mut out);
        assert_eq!(out.len(), 2 * LIST_BURST, "restart waits for the period");
        let t2 = t0 + 2 * LIST_PERIOD;
        server.poll(t2, &params, &mut out);
        let restarted = values(&out[2 * LIST_BURST..]);
        assert_eq!(restarted[0].param_index, 0);
        assert_eq!(restarted.len(), LIST_BURST);
    }

    #[test]
    fn read_by_name_and_by_index() {
        let mut params = PlannerParams::default();
        params.set(ParamId::Eta, 2.5).unwrap();
        let mut server = ParamServer::new(US);
        let now = Instant::now();
        let (_, out) = exchange(&mut server, &mut params, read("MPC_ETA", -1), now);
        let got = values(&out);
        assert_eq!(got.len(), 1);
        assert_eq!(field_name(&got[0].param_id), "MPC_ETA");
        assert_eq!(got[0].param_index, ParamId::Eta as u16);
        assert_eq!(got[0].param_value, 2.5);
        // By index the name is ignored.
        let (_, out) = exchange(&mut server, &mut params, read("MPC_ETA", 7), now);
        assert_eq!(field_name(&values(&out)[0].param_id), "MPC_HORIZON");
        for ignored in [
            read("MPC_NOPE", -1),
            read("", TABLE.len() as i16),
            read("", -2),
            read("q_s", -1),
        ] {
            let (event, out) = exchange(&mut server, &mut params, ignored, now);
            assert_eq!(event, None);
            assert!(out.is_empty(), "{out:?}");
        }
    }

    #[test]
    fn set_accepted_is_applied_and_echoed() {
        let (event, echo, params) = try_set("MPC_ETA", 2.5);
        assert_eq!(
            event,
            Some(ParamEvent::Applied {
                id: ParamId::Eta,
                value: 2.5
            })
        );
        assert_eq!(params.eta, 2.5);
        assert_eq!(echo.len(), 1);
        assert_eq!(echo[0].param_value, 2.5);
        assert_eq!(echo[0].param_index, ParamId::Eta as u16);
    }

    #[test]
    fn set_reads_the_decimal_the_operator_typed() {
        // f32(0.001) lies above MPC_TOL's upper bound; the typed 0.001 does not.
        let (event, _, params) = try_set("MPC_TOL", 0.001);
        assert!(
            matches!(event, Some(ParamEvent::Applied { .. })),
            "{event:?}"
        );
        assert_eq!(params.tolerance, 0.001);
        let (_, _, params) = try_set("MPC_RELIN_TOL", 0.03);
        assert_eq!(params.relin_tol, 0.03);
    }

    #[test]
    fn rejected_set_echoes_the_old_value() {
        let default = PlannerParams::default();
        let cases = [
            (
                "MPC_ETA",
                1e9,
                ParamError::OutOfBounds {
                    name: "MPC_ETA",
                    value: 1e9,
                    min: 0.0,
                    max: 100.0,
                },
            ),
            (
                "MPC_ETA",
                f32::NAN,
                ParamError::NonFinite { name: "MPC_ETA" },
            ),
            (
                "MPC_ETA",
                f32::NEG_INFINITY,
                ParamError::NonFinite { name: "MPC_ETA" },
            ),
            (
                "MPC_MAX_ITER",
                10.5,
                ParamError::NotInteger {
                    name: "MPC_MAX_ITER",
                    value: 10.5,
                },
            ),
            (
                "MPC_D_MIN",
                0.8,
                ParamError::Inconsistent("d_min must be below d_max"),
            ),
        ];
        for (name, value, expected) in cases {
            let (event, echo, params) = try_set(name, value);
            assert_eq!(rejected_with(event), expected, "{name} = {value}");
            assert_eq!(params, default, "{name} = {value} changed something");
            let spec = by_name(name).unwrap();
            assert_eq!(echo.len(), 1);
            assert_eq!(
                echo[0].param_value, spec.default as f32,
                "{name}: old value echoed"
            );
        }
    }

    #[test]
    fn restart_scope_is_refused_unless_unchanged() {
        let (event, echo, params) = try_set("MPC_HORIZON", 20.0);
        let e = rejected_with(event);
        assert_eq!(
            e,
            ParamError::NeedsRestart {
                name: "MPC_HORIZON"
            }
        );
        assert!(e.to_string().contains("rebuild the planner"), "{e}");
        assert_eq!(params.horizon, 10);
        assert_eq!(echo[0].param_value, 10.0);
        // Sending back the announced value (a `param load` of our own dump) is no change.
        let (event, echo, _) = try_set("MPC_DT", 0.1);
        assert_eq!(event, None);
        assert_eq!(echo[0].param_value, 0.1);
    }

    #[test]
    fn unknown_name_is_rejected_without_echo() {
        for name in ["MPC_NOPE", "q_s", "mpc_q_s"] {
            let (event, echo, _) = try_set(name, 1.0);
            assert_eq!(rejected_with(event), ParamError::Unknown(name.into()));
            assert!(echo.is_empty());
        }
    }

    #[test]
    fn non_real32_set_is_rejected() {
        let mut params = PlannerParams::default();
        let mut server = ParamServer::new(US);
        let mut msg = set_msg("MPC_ETA", 2.0, US);
        if let MavMessage::PARAM_SET(m) = &mut msg {
            m.param_type = MavParamType::MAV_PARAM_TYPE_INT32;
        }
        let (event, out) = exchange(&mut server, &mut params, msg, Instant::now());
        assert!(matches!(
            event,
            Some(ParamEvent::Rejected(Rejection::WrongType {
                name: "MPC_ETA",
                ..
            }))
        ));
        assert_eq!(values(&out)[0].param_value, 1.0);
        assert_eq!(params.eta, 1.0);
    }

    #[test]
    fn messages_for_others_are_ignored() {
        let now = Instant::now();
        for target in [(2, 191), (1, 1), (2, 0), (0, 1)] {
            let mut params = PlannerParams::default();
            let mut server = ParamServer::new(US);
            for msg in [
                set_msg("MPC_ETA", 2.0, target),
                list(target),
                ftp_request(target, 4),
            ] {
                let (event, out) = exchange(&mut server, &mut params, msg, now);
                assert_eq!(event, None, "{target:?}");
                assert!(out.is_empty(), "{target:?}: {out:?}");
            }
            assert_eq!(params, PlannerParams::default());
            assert_eq!(server.next_due(), None);
        }
        for target in [(0, 0), (1, 0), (0, 191), US] {
            let (event, _, _) = try_set_to("MPC_ETA", 2.0, target);
            assert!(
                matches!(event, Some(ParamEvent::Applied { .. })),
                "{target:?}"
            );
        }
    }

    /// An FTP OpenFileRO of `@PARAM/param.pck`, seq 0x1234, session 3.
    fn ftp_request(target: (u8, u8), opcode: u8) -> MavMessage {
        let path = b"@PARAM/param.pck";
        let mut payload = [0u8; 251];
        payload[..2].copy_from_slice(&0x1234u16.to_le_bytes());
        payload[2] = 3;
        payload[3] = opcode;
        payload[4] = path.len() as u8;
        payload[8..12].copy_from_slice(&7u32.to_le_bytes());
        payload[12..12 + path.len()].copy_from_slice(path);
        MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system: target.0,
            target_component: target.1,
            payload,
        })
    }

    #[test]
    fn ftp_gets_a_file_not_found_nak() {
        let mut params = PlannerParams::default();
        let mut server = ParamServer::new(US);
        let (event, out) = exchange(&mut server, &mut params, ftp_request(US, 4), Instant::now());
        assert_eq!(event, None);
        let [MavMessage::FILE_TRANSFER_PROTOCOL(nak)] = out.as_slice() else {
            panic!("expected one FILE_TRANSFER_PROTOCOL, got {out:?}");
        };
        assert_eq!(
            (nak.target_network, nak.target_system, nak.target_component),
            (0, 255, 190)
        );
        let mut expected = [0u8; 251];
        expected[..13].copy_from_slice(&[0x35, 0x12, 3, 129, 1, 4, 0, 0, 0, 0, 0, 0, 10]);
        assert_eq!(nak.payload, expected);
        // A reply (ACK/NAK) from some other FTP server is not answered.
        let (_, out) = exchange(
            &mut server,
            &mut params,
            ftp_request(US, 128),
            Instant::now(),
        );
        assert!(out.is_empty());
    }

    #[test]
    fn sixteen_char_names_have_no_nul() {
        let field = CharArray::<16>::from("ABCDEFGHIJKLMNOP");
        assert!(!field.contains(&0));
        assert_eq!(field_name(&field), "ABCDEFGHIJKLMNOP");
        let (event, _, _) = try_set("ABCDEFGHIJKLMNOP", 1.0);
        assert_eq!(
            rejected_with(event),
            ParamError::Unknown("ABCDEFGHIJKLMNOP".into())
        );
        // Shorter names are NUL-padded.
        let MavMessage::PARAM_VALUE(v) = param_value(&TABLE[0], &PlannerParams::default()) else {
            unreachable!()
        };
        let name = TABLE[0].name.as_bytes();
        assert_eq!(&v.param_id[..name.len()], name);
        assert!(v.param_id[name.len()..].iter().all(|&b| b == 0));
    }
}
