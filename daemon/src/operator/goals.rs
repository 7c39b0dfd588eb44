//! Goals as ground stations send them, turned into a world-frame [`Goal`].
//!
//! | message | frames | position |
//! |---|---|---|
//! | SET_POSITION_TARGET_LOCAL_NED | LOCAL_NED | x north, y east of the world origin |
//! | | LOCAL_OFFSET_NED | north/east offset from the robot |
//! | | BODY_NED, BODY_OFFSET_NED, BODY_FRD | x forward, y right of the robot (as ArduPilot reads them; MAVProxy's `position` and `guided forward` send BODY_NED) |
//! | SET_POSITION_TARGET_GLOBAL_INT | GLOBAL(_INT), GLOBAL_RELATIVE_ALT(_INT), GLOBAL_TERRAIN_ALT(_INT) | latitude, longitude (1e7 deg) |
//! | MISSION_ITEM_INT / MISSION_ITEM with current = 2 (a "guided" goto: MAVProxy's `guided LAT LON ALT`, QGC's "go to location") | global frames | latitude, longitude |
//! | COMMAND_INT / COMMAND_LONG MAV_CMD_DO_REPOSITION | global frames | latitude, longitude |
//!
//! Position targets must use x and y (type_mask bits 0 and 1 clear); velocity-only targets are
//! refused (serpd drives to positions). Altitude is ignored. A position target's yaw is taken
//! when given (type_mask bit 10 clear): NED yaw (0 north, clockwise) for earth frames,
//! relative to the robot's heading for body frames. Guided gotos (the mission item and
//! DO_REPOSITION) are positions only, as ArduPilot Rover reads them: their param4 is ignored
//! (MAVProxy's `guided` sends 0 there, which by the message's definition would be "face
//! north").
//! Global positions need `[operator] origin`. Every refusal says why ([`Refused`]).

use super::geo::{Origin, from_e7};
use crate::state::Goal;
use mavlink::dialects::ardupilotmega::{
    MavFrame, POSITION_TARGET_LOCAL_NED_DATA, PositionTargetTypemask,
    SET_POSITION_TARGET_GLOBAL_INT_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use serp_core::kinematics::Pose;
use std::fmt;

/// Where a goal is, before it is placed in the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Target {
    /// North and east of the world origin [m].
    Local {
        /// [m]
        north: f64,
        /// [m]
        east: f64,
    },
    /// North and east of the robot [m].
    Offset {
        /// [m]
        north: f64,
        /// [m]
        east: f64,
    },
    /// Ahead and to the right of the robot [m].
    Body {
        /// [m]
        forward: f64,
        /// [m]
        right: f64,
    },
    /// Latitude and longitude [deg].
    Global {
        /// [deg]
        lat: f64,
        /// [deg]
        lon: f64,
    },
}

/// A goal as received: where, and the heading wanted there if any [rad] (NED yaw for earth
/// frames, relative to the robot's heading for body frames).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Request {
    /// Where.
    pub target: Target,
    /// Heading wanted at the goal.
    pub yaw: Option<f64>,
}

/// Why a goal was not taken.
#[derive(Clone, Debug, PartialEq)]
pub enum Refused {
    /// A coordinate frame serpd does not place goals in.
    Frame(MavFrame),
    /// The type_mask ignores x or y: not a position target.
    NotPosition,
    /// NaN or infinite coordinates.
    NotFinite,
    /// A global goal, but no `[operator] origin`.
    NoOrigin,
    /// No fresh pose from perception (any goal), or none yet (a relative one).
    NotLocalised,
    /// Outside the map the global path is planned on.
    OffMap {
        /// World x [m].
        x: f64,
        /// World y [m].
        y: f64,
    },
    /// The robot is not armed.
    NotArmed,
    /// A mission item that is not a guided goto (current ≠ 2, or not NAV_WAYPOINT).
    NotGuided,
}

impl fmt::Display for Refused {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Refused::Frame(frame) => write!(
                f,
                "frame {} not supported (LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, \
                 BODY_OFFSET_NED or a global frame)",
                frame_name(*frame)
            ),
            Refused::NotPosition => f.write_str("type_mask ignores x,y: send a position"),
            Refused::NotFinite => f.write_str("coordinates not finite"),
            Refused::NoOrigin => f.write_str("lat/lon goal but no [operator] origin"),
            Refused::NotLocalised => f.write_str("not localised: no fresh pose"),
            Refused::OffMap { x, y } => write!(f, "({x:.1}, {y:.1}) is off the map"),
            Refused::NotArmed => f.write_str("not armed"),
            Refused::NotGuided => f.write_str("missions unsupported: send a guided goto"),
        }
    }
}

fn frame_name(frame: MavFrame) -> String {
    format!("{frame:?}")
        .trim_start_matches("MAV_FRAME_")
        .to_owned()
}

/// The part of the world the global path is searched on [m]: lower-left corner and size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapBounds {
    /// World position of the lower-left corner [m].
    pub origin: [f64; 2],
    /// Extent [m].
    pub size: [f64; 2],
}

impl MapBounds {
    fn contains(&self, x: f64, y: f64) -> bool {
        let [x0, y0] = self.origin;
        let [w, h] = self.size;
        (x0..=x0 + w).contains(&x) && (y0..=y0 + h).contains(&y)
    }
}

/// What a goal is placed against.
#[derive(Clone, Copy, Debug)]
pub struct Frame<'a> {
    /// The robot's pose, if known.
    pub pose: Option<Pose>,
    /// The map origin on the Earth, if configured.
    pub origin: Option<&'a Origin>,
    /// The map.
    pub map: MapBounds,
}

/// The world-frame goal `request` stands for.
pub fn place(request: Request, at: &Frame<'_>) -> Result<Goal, Refused> {
    let pose = || at.pose.ok_or(Refused::NotLocalised);
    let (x, y, heading) = match request.target {
        Target::Local { north, east } => (north, -east, None),
        Target::Offset { north, east } => {
            let p = pose()?;
            (p.x + north, p.y - east, None)
        }
        Target::Body { forward, right } => {
            let p = pose()?;
            let (s, c) = p.theta.sin_cos();
            (
                p.x + forward * c + right * s,
                p.y + forward * s - right * c,
                Some(p.theta),
            )
        }
        Target::Global { lat, lon } => {
            let origin = at.origin.ok_or(Refused::NoOrigin)?;
            let (x, y) = origin.to_world(lat, lon);
            (x, y, None)
        }
    };
    if !(x.is_finite() && y.is_finite()) {
        return Err(Refused::NotFinite);
    }
    if !at.map.contains(x, y) {
        return Err(Refused::OffMap { x, y });
    }
    let yaw = request
        .yaw
        .filter(|y| y.is_finite())
        .map(|yaw| match heading {
            Some(theta) => theta - yaw,
            None => -yaw,
        });
    Ok(Goal {
        // `+ 0.0` turns a negated zero into 0.0 (it shows in STATUSTEXT).
        x: x + 0.0,
        y: y + 0.0,
        yaw,
    })
}

fn uses_position(mask: PositionTargetTypemask) -> bool {
    !mask.intersects(
        PositionTargetTypemask::POSITION_TARGET_TYPEMASK_X_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Y_IGNORE,
    )
}

fn yaw_of(mask: PositionTargetTypemask, yaw: f32) -> Option<f64> {
    let ignored = mask.contains(PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_IGNORE);
    (!ignored).then_some(f64::from(yaw))
}

/// A SET_POSITION_TARGET_LOCAL_NED as a request. (BODY_NED and BODY_OFFSET_NED are
/// superseded, but MAVProxy still sends them.)
#[allow(deprecated)]
pub fn local_ned(t: &SET_POSITION_TARGET_LOCAL_NED_DATA) -> Result<Request, Refused> {
    if !uses_position(t.type_mask) {
        return Err(Refused::NotPosition);
    }
    let (a, b) = (f64::from(t.x), f64::from(t.y));
    let target = match t.coordinate_frame {
        MavFrame::MAV_FRAME_LOCAL_NED => Target::Local { north: a, east: b },
        MavFrame::MAV_FRAME_LOCAL_OFFSET_NED => Target::Offset { north: a, east: b },
        MavFrame::MAV_FRAME_BODY_NED
        | MavFrame::MAV_FRAME_BODY_OFFSET_NED
        | MavFrame::MAV_FRAME_BODY_FRD => Target::Body {
            forward: a,
            right: b,
        },
        other => return Err(Refused::Frame(other)),
    };
    Ok(Request {
        target,
        yaw: yaw_of(t.type_mask, t.yaw),
    })
}

/// Whether `frame` gives latitude and longitude (the `_INT` synonyms are superseded, but
/// ground stations still send them).
#[allow(deprecated)]
pub fn is_global(frame: MavFrame) -> bool {
    matches!(
        frame,
        MavFrame::MAV_FRAME_GLOBAL
            | MavFrame::MAV_FRAME_GLOBAL_INT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT
            | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
    )
}

/// A request for latitude and longitude [deg] in `frame`, with an optional NED yaw [rad].
pub fn global(frame: MavFrame, lat: f64, lon: f64, yaw: Option<f64>) -> Result<Request, Refused> {
    if !is_global(frame) {
        return Err(Refused::Frame(frame));
    }
    Ok(Request {
        target: Target::Global { lat, lon },
        yaw,
    })
}

/// A SET_POSITION_TARGET_GLOBAL_INT as a request.
pub fn global_int(t: &SET_POSITION_TARGET_GLOBAL_INT_DATA) -> Result<Request, Refused> {
    if !uses_position(t.type_mask) {
        return Err(Refused::NotPosition);
    }
    global(
        t.coordinate_frame,
        from_e7(t.lat_int),
        from_e7(t.lon_int),
        yaw_of(t.type_mask, t.yaw),
    )
}

/// The POSITION_TARGET_LOCAL_NED echo of a goal taken (LOCAL_NED, position and yaw as used).
pub fn echo(goal: &Goal, time_boot_ms: u32) -> POSITION_TARGET_LOCAL_NED_DATA {
    let mut mask = PositionTargetTypemask::from_bits_truncate(0x09F8);
    if goal.yaw.is_none() {
        mask |= PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_IGNORE;
    }
    POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms,
        x: goal.x as f32,
        y: -goal.y as f32,
        yaw: goal.yaw.map_or(0.0, |t| -t as f32),
        type_mask: mask,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    const MAP: MapBounds = MapBounds {
        origin: [-50.0, -50.0],
        size: [100.0, 100.0],
    };

    fn frame(pose: Option<Pose>, origin: Option<&Origin>) -> Frame<'_> {
        Frame {
            pose,
            origin,
            map: MAP,
        }
    }

    fn target(frame: MavFrame, mask: u16, x: f32, y: f32) -> SET_POSITION_TARGET_LOCAL_NED_DATA {
        SET_POSITION_TARGET_LOCAL_NED_DATA {
            coordinate_frame: frame,
            type_mask: PositionTargetTypemask::from_bits_truncate(mask),
            x,
            y,
            ..Default::default()
        }
    }

    fn close(goal: Goal, x: f64, y: f64) -> bool {
        (goal.x - x).abs() < 1e-9 && (goal.y - y).abs() < 1e-9
    }

    #[test]
    fn local_ned_is_north_and_east_of_the_origin() {
        let r = local_ned(&target(MavFrame::MAV_FRAME_LOCAL_NED, 3580, 4.0, 1.0)).unwrap();
        let g = place(r, &frame(None, None)).unwrap();
        assert!(close(g, 4.0, -1.0), "{g:?}");
        assert_eq!(g.yaw, None);
    }

    #[test]
    #[allow(deprecated)] // BODY_NED: what MAVProxy sends
    fn body_frames_are_ahead_and_right_of_the_robot_as_mavproxy_sends_them() {
        // MAVProxy `position 3 1 0`: BODY_NED, mask 3576.
        let r = local_ned(&target(MavFrame::MAV_FRAME_BODY_NED, 3576, 3.0, 1.0)).unwrap();
        let facing_west = Pose {
            x: 1.0,
            y: 2.0,
            theta: FRAC_PI_2,
        };
        let g = place(r, &frame(Some(facing_west), None)).unwrap();
        // Ahead is +y (west), right is +x (north) when facing west.
        assert!(close(g, 2.0, 5.0), "{g:?}");
        let r = local_ned(&target(
            MavFrame::MAV_FRAME_LOCAL_OFFSET_NED,
            3580,
            3.0,
            1.0,
        ))
        .unwrap();
        assert!(close(
            place(r, &frame(Some(facing_west), None)).unwrap(),
            4.0,
            1.0
        ));
        assert_eq!(place(r, &frame(None, None)), Err(Refused::NotLocalised));
    }

    #[test]
    fn global_goals_need_the_origin_and_come_back_to_the_same_metres() {
        let origin = Origin::new([47.0, 8.0, 400.0]).unwrap();
        let (lat, lon) = origin.to_geo(12.0, -7.0);
        let r = global(MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT, lat, lon, None).unwrap();
        assert!((place(r, &frame(None, Some(&origin))).unwrap().x - 12.0).abs() < 1e-6);
        assert_eq!(place(r, &frame(None, None)), Err(Refused::NoOrigin));
        assert_eq!(
            global(MavFrame::MAV_FRAME_LOCAL_NED, lat, lon, None),
            Err(Refused::Frame(MavFrame::MAV_FRAME_LOCAL_NED))
        );
    }

    #[test]
    fn refusals_say_why() {
        let velocity_only = target(MavFrame::MAV_FRAME_LOCAL_NED, 0x0DC7, 1.0, 1.0);
        assert_eq!(local_ned(&velocity_only), Err(Refused::NotPosition));
        let odd = target(MavFrame::MAV_FRAME_MISSION, 3580, 1.0, 1.0);
        let why = local_ned(&odd).unwrap_err();
        assert!(why.to_string().contains("MISSION"), "{why}");
        let far = local_ned(&target(MavFrame::MAV_FRAME_LOCAL_NED, 3580, 500.0, 0.0)).unwrap();
        assert!(matches!(
            place(far, &frame(None, None)),
            Err(Refused::OffMap { .. })
        ));
        let nan = local_ned(&target(MavFrame::MAV_FRAME_LOCAL_NED, 3580, f32::NAN, 0.0)).unwrap();
        assert_eq!(place(nan, &frame(None, None)), Err(Refused::NotFinite));
        for refusal in [Refused::NoOrigin, Refused::NotArmed, Refused::NotGuided] {
            assert!(
                refusal.to_string().len() <= 45,
                "fits a STATUSTEXT: {refusal}"
            );
        }
    }

    #[test]
    #[allow(deprecated)] // BODY_NED: what MAVProxy sends
    fn a_yaw_is_ned_in_earth_frames_and_relative_in_body_frames() {
        let mut t = target(MavFrame::MAV_FRAME_LOCAL_NED, 0x09F8, 1.0, 0.0);
        t.yaw = 0.5;
        let g = place(local_ned(&t).unwrap(), &frame(None, None)).unwrap();
        assert_eq!(g.yaw, Some(-0.5));
        t.coordinate_frame = MavFrame::MAV_FRAME_BODY_NED;
        let pose = Pose {
            x: 0.0,
            y: 0.0,
            theta: 1.0,
        };
        let g = place(local_ned(&t).unwrap(), &frame(Some(pose), None)).unwrap();
        assert_eq!(g.yaw, Some(0.5));
        let e = echo(&g, 7);
        assert_eq!((e.time_boot_ms, e.yaw), (7, -0.5));
    }
}
