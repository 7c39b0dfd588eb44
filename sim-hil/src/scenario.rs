//! Simulation scenarios in TOML: the vehicle, its start pose, the lidar, the world and a
//! script of timed events; and vehicle files ([`load_vehicle`]), whose `[vehicle]` table
//! replaces a scenario's profile.
//!
//! # Format
//!
//! ```toml
//! name = "two rooms"               # required
//!
//! [robot]                          # required
//! profile = "hunter2"              # a built-in profile ("hunter2", "scout-mini"), or an
//!                                  # inline table (serp_core::vehicle's format):
//! # profile = { kinematics = "bicycle", wheelbase = 0.65, track = 0.605,
//! #             length = 0.98, width = 0.745, rear_overhang = 0.165,
//! #             max_speed = 1.5, max_accel = 1.0, max_steer = 0.461, max_steer_rate = 1.0 }
//! # (diff-drive: kinematics = "diff", no wheelbase)
//! start = [0.0, 0.0, 0.0]          # x [m], y [m], heading [rad]
//!
//! [lidar]                          # optional, and so is each key (defaults shown)
//! rays = 360                       # 1 ..= 100000
//! fov = 6.2832                     # [rad], (0, 2π]; within 0.001 of 2π is a full circle
//! range_min = 0.05                 # [m]
//! range_max = 10.0                 # [m]
//! noise = 0.0                      # σ of the Gaussian range noise [m]
//! rate = 10.0                      # [Hz]
//! mount_x = 0.0                    # forward offset from the robot's reference point [m]
//! seed = 1                         # noise generator seed
//!
//! [[wall]]                         # any number; a segment [m]
//! from = [-1.0, -2.0]
//! to = [10.0, -2.0]
//!
//! [[door]]                         # any number; a frame [m] with an opening centred in it
//! id = "kitchen"                   # unique among doors
//! from = [5.0, -2.0]
//! to = [5.0, 2.0]
//! width = 1.0                      # opening [m], 0 (closed) ..= frame length
//!
//! [[box]]                          # any number
//! centre = [3.0, 0.5]              # [m]
//! size = [0.5, 0.5]                # along the box's own x and y axes [m], positive
//! yaw = 0.0                        # [rad], optional (0)
//!
//! [[object]]                       # any number; found by detection
//! id = "ball1"                     # unique among objects
//! tag = "basketball"               # class label
//! at = [8.0, 1.0]                  # centre [m]
//! radius = 0.12                    # [m], positive
//! solid = true                     # optional (true): a circle the lidar sees and the
//!                                  # robot can hit
//!
//! [[event]]                        # any number; `at` plus exactly one action
//! at = 5.0                         # sim time [s], ≥ 0
//! spawn_box = { centre = [6.0, 0.0], size = [0.6, 0.6], yaw = 0.0 }
//! [[event]]
//! at = 8.0
//! narrow_door = { id = "kitchen", width = 0.5 }   # sets the opening; 0 closes the door
//! [[event]]
//! at = 9.0
//! remove_object = "ball1"
//! ```
//!
//! Unknown keys are errors. Events run in time order, ties in file order; parsing replays
//! them on a copy of the world, so an event that could not apply (an unknown door, a width
//! wider than the frame, an object removed twice) is refused up front.
//!
//! # Errors
//!
//! Every [`ScenarioError`] names the file, the line when known, and the field or element:
//! `two_rooms.toml: line 12: door "kitchen": width 3.0 exceeds the frame length 2.0`,
//! `corridor.toml: line 7: lidar.rays: invalid type: string "many", expected usize`,
//! `x.toml: line 20: event[1]: needs exactly one of spawn_box, narrow_door, remove_object`.

use core::fmt;
use std::collections::VecDeque;
use std::path::Path;

use nalgebra::Vector2;
use serde::Deserialize;
use serde::de::{self, Deserializer, IgnoredAny, MapAccess, SeqAccess, Visitor};
use serp_core::kinematics::Pose;
use toml::Spanned;

use crate::lidar::LidarConfig;
use crate::vehicle::VehicleProfile;
use crate::world::{BoxObstacle, Door, Object, Segment, World, WorldError};
use serp_core::toml_source::{Source, SourceError};
use serp_core::vehicle::PROFILE_NAMES;

/// A parsed, checked scenario.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// Human-readable name.
    pub name: String,
    /// Vehicle limits and geometry (validated).
    pub profile: VehicleProfile,
    /// Start pose of the vehicle [m, m, rad].
    pub start: Pose,
    /// Lidar parameters (validated).
    pub lidar: LidarConfig,
    /// The world at time 0.
    pub world: World,
    /// The scripted events, in the order they fire.
    pub events: Vec<TimedEvent>,
}

/// A change to the world made by the script.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// Adds a box.
    SpawnBox(BoxObstacle),
    /// Sets a door's opening [m] (0 closes it).
    NarrowDoor {
        /// The door.
        id: String,
        /// New opening [m].
        width: f64,
    },
    /// Removes an object.
    RemoveObject(String),
}

/// An event and the sim time [s] at which it fires.
#[derive(Clone, Debug, PartialEq)]
pub struct TimedEvent {
    /// Sim time [s].
    pub at: f64,
    /// What happens.
    pub event: Event,
}

/// An event that has fired, and whether the world accepted it.
#[derive(Clone, Debug, PartialEq)]
pub struct Applied {
    /// The event.
    pub event: TimedEvent,
    /// `Err` if the world refused it (it is not retried).
    pub outcome: Result<(), WorldError>,
}

/// The events still to fire, and a log of those that have.
#[derive(Clone, Debug, Default)]
pub struct EventQueue {
    /// Events to come, in firing order.
    pending: VecDeque<TimedEvent>,
    /// Events fired so far, in firing order (capacity reserved up front).
    applied: Vec<Applied>,
}

/// A scenario that could not be read: file, line, field and what is wrong.
pub type ScenarioError = SourceError;

impl Scenario {
    /// Parses and checks scenario `text`; `file_name` is only used in error messages.
    pub fn from_toml(text: &str, file_name: &str) -> Result<Self, ScenarioError> {
        let src = Source {
            text,
            file: file_name,
        };
        src.deserialize::<RawScenario>()?.build(&src)
    }

    /// Reads and parses the scenario file at `path`.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let (text, file) = read(path.as_ref())?;
        Self::from_toml(&text, &file)
    }

    /// A queue of this scenario's events, none fired yet.
    pub fn event_queue(&self) -> EventQueue {
        EventQueue::new(self.events.clone())
    }
}

/// Reads the `[vehicle]` table of the TOML file at `path`: a [`VehicleProfile`] in
/// `serp_core::vehicle`'s format. Other tables are ignored (a daemon config file carries this
/// table among others). Errors name the file, the line when known and the field.
pub fn load_vehicle(path: impl AsRef<Path>) -> Result<VehicleProfile, ScenarioError> {
    let (text, file) = read(path.as_ref())?;
    let src = Source {
        text: &text,
        file: &file,
    };
    src.deserialize::<VehicleFile>().map(|f| f.vehicle)
}

/// The text of the file at `path` and its name for error messages.
fn read(path: &Path) -> Result<(String, String), ScenarioError> {
    let file = path.display().to_string();
    match std::fs::read_to_string(path) {
        Ok(text) => Ok((text, file)),
        Err(e) => Err(ScenarioError {
            file,
            line: None,
            field: String::new(),
            message: e.to_string(),
        }),
    }
}

impl Event {
    /// Applies the event to `world`.
    pub fn apply(&self, world: &mut World) -> Result<(), WorldError> {
        match self {
            Event::SpawnBox(b) => world.spawn_box(*b),
            Event::NarrowDoor { id, width } => world.set_door_width(id, *width),
            Event::RemoveObject(id) => world.remove_object(id).map(|_| ()),
        }
    }
}

impl fmt::Display for Event {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Event::SpawnBox(b) => write!(
                f,
                "spawn box at ({:.2}, {:.2}), {:.2} × {:.2} m, yaw {:.2} rad",
                b.centre.x, b.centre.y, b.size.x, b.size.y, b.yaw
            ),
            Event::NarrowDoor { id, width } => write!(f, "set door \"{id}\" to {width:.2} m"),
            Event::RemoveObject(id) => write!(f, "remove object \"{id}\""),
        }
    }
}

impl fmt::Display for TimedEvent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "t = {:.3} s: {}", self.at, self.event)
    }
}

impl fmt::Display for Applied {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.outcome {
            Ok(()) => write!(f, "{}", self.event),
            Err(e) => write!(f, "{}: failed: {e}", self.event),
        }
    }
}

impl EventQueue {
    /// A queue firing `events` in time order (ties in the given order).
    pub fn new(mut events: Vec<TimedEvent>) -> Self {
        // Stable: ties keep the given order.
        events.sort_by(|a, b| a.at.total_cmp(&b.at));
        let applied = Vec::with_capacity(events.len());
        EventQueue {
            pending: events.into(),
            applied,
        }
    }

    /// Applies, in order, every pending event due at sim time `now` [s] (`at ≤ now`), each
    /// exactly once, and returns them with their outcomes (empty if none was due).
    pub fn apply_due(&mut self, now: f64, world: &mut World) -> &[Applied] {
        let first = self.applied.len();
        while self.pending.front().is_some_and(|e| e.at <= now) {
            if let Some(event) = self.pending.pop_front() {
                let outcome = event.event.apply(world);
                self.applied.push(Applied { event, outcome });
            }
        }
        &self.applied[first..]
    }

    /// Sim time [s] of the next event, if any remain.
    pub fn next_time(&self) -> Option<f64> {
        self.pending.front().map(|e| e.at)
    }

    /// Number of events still to fire.
    pub fn remaining(&self) -> usize {
        self.pending.len()
    }

    /// Every event fired so far, in firing order.
    pub fn applied(&self) -> &[Applied] {
        &self.applied
    }
}

/// A vehicle file: its `[vehicle]` table; other tables are not read.
#[derive(Deserialize)]
struct VehicleFile {
    vehicle: VehicleProfile,
}

/// The file as written, before the semantic checks.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: String,
    robot: RawRobot,
    lidar: Option<Spanned<LidarConfig>>,
    #[serde(default)]
    wall: Vec<Spanned<RawWall>>,
    #[serde(default)]
    door: Vec<Spanned<RawDoor>>,
    #[serde(default, rename = "box")]
    boxes: Vec<Spanned<RawBox>>,
    #[serde(default)]
    object: Vec<Spanned<RawObject>>,
    #[serde(default)]
    event: Vec<Spanned<RawEvent>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    profile: Spanned<ProfileSpec>,
    start: Spanned<Coords<3>>,
}

/// A vehicle profile given by name or inline.
struct ProfileSpec(VehicleProfile);

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWall {
    from: Coords<2>,
    to: Coords<2>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDoor {
    id: Spanned<String>,
    from: Coords<2>,
    to: Coords<2>,
    width: Spanned<f64>,
}

#[derive(Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBox {
    centre: Coords<2>,
    size: Coords<2>,
    #[serde(default)]
    yaw: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObject {
    id: Spanned<String>,
    tag: String,
    at: Coords<2>,
    radius: f64,
    #[serde(default = "solid_default")]
    solid: bool,
}

fn solid_default() -> bool {
    true
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEvent {
    at: f64,
    spawn_box: Option<RawBox>,
    narrow_door: Option<RawNarrowDoor>,
    remove_object: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNarrowDoor {
    id: String,
    width: f64,
}

impl<'de> Deserialize<'de> for ProfileSpec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(ProfileVisitor)
    }
}

struct ProfileVisitor;

impl<'de> Visitor<'de> for ProfileVisitor {
    type Value = ProfileSpec;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a vehicle profile name or a table of vehicle profile fields")
    }

    fn visit_str<E: de::Error>(self, name: &str) -> Result<ProfileSpec, E> {
        VehicleProfile::named(name).map(ProfileSpec).ok_or_else(|| {
            E::custom(format!(
                "unknown vehicle profile \"{name}\" (known: {})",
                PROFILE_NAMES.map(|n| format!("\"{n}\"")).join(", ")
            ))
        })
    }

    fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<ProfileSpec, A::Error> {
        VehicleProfile::deserialize(de::value::MapAccessDeserializer::new(map)).map(ProfileSpec)
    }
}

/// A fixed-length array of numbers (`[x, y]` or `[x, y, θ]`): unlike `[f64; N]`, extra
/// elements are an error rather than ignored.
#[derive(Clone, Copy)]
struct Coords<const N: usize>([f64; N]);

impl<'de, const N: usize> Deserialize<'de> for Coords<N> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_seq(CoordsVisitor::<N>)
    }
}

struct CoordsVisitor<const N: usize>;

impl<'de, const N: usize> Visitor<'de> for CoordsVisitor<N> {
    type Value = Coords<N>;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(if N == 3 { "[x, y, θ]" } else { "[x, y]" })
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Coords<N>, A::Error> {
        let mut out = [0.0; N];
        for (i, slot) in out.iter_mut().enumerate() {
            *slot = seq
                .next_element::<f64>()?
                .ok_or_else(|| de::Error::invalid_length(i, &self))?;
        }
        let mut len = N;
        while seq.next_element::<IgnoredAny>()?.is_some() {
            len += 1;
        }
        if len > N {
            return Err(de::Error::invalid_length(len, &self));
        }
        Ok(Coords(out))
    }
}

fn vector(Coords([x, y]): Coords<2>) -> Vector2<f64> {
    Vector2::new(x, y)
}

impl RawBox {
    fn to_box(self) -> BoxObstacle {
        BoxObstacle {
            centre: vector(self.centre),
            size: vector(self.size),
            yaw: self.yaw,
        }
    }
}

impl RawEvent {
    /// The event, or why it is not one.
    fn to_event(&self) -> Result<TimedEvent, String> {
        if !(self.at.is_finite() && self.at >= 0.0) {
            return Err(format!("at = {:?} must be a finite time ≥ 0 s", self.at));
        }
        let event = match (&self.spawn_box, &self.narrow_door, &self.remove_object) {
            (Some(b), None, None) => Event::SpawnBox(b.to_box()),
            (None, Some(n), None) => Event::NarrowDoor {
                id: n.id.clone(),
                width: n.width,
            },
            (None, None, Some(id)) => Event::RemoveObject(id.clone()),
            _ => return Err("needs exactly one of spawn_box, narrow_door, remove_object".into()),
        };
        Ok(TimedEvent { at: self.at, event })
    }
}

impl RawScenario {
    /// The semantic checks, building the world on the way.
    fn build(self, src: &Source) -> Result<Scenario, ScenarioError> {
        let profile = self.robot.profile.get_ref().0;
        profile
            .validate()
            .map_err(|e| src.error(Some(self.robot.profile.span()), "robot.profile".into(), e))?;
        let start = start_pose(&self.robot.start, src)?;
        let lidar = lidar_config(self.lidar, src)?;
        let mut world = World::new();
        add_walls(&mut world, &self.wall, src)?;
        add_doors(&mut world, &self.door, src)?;
        add_boxes(&mut world, &self.boxes, src)?;
        add_objects(&mut world, &self.object, src)?;
        let events = check_events(&world, &self.event, src)?;
        Ok(Scenario {
            name: self.name,
            profile,
            start,
            lidar,
            world,
            events,
        })
    }
}

fn start_pose(start: &Spanned<Coords<3>>, src: &Source) -> Result<Pose, ScenarioError> {
    let Coords([x, y, theta]) = *start.get_ref();
    if [x, y, theta].iter().all(|v| v.is_finite()) {
        Ok(Pose::new(x, y, theta))
    } else {
        let message = "x, y and heading must be finite";
        Err(src.error(Some(start.span()), "robot.start".into(), message))
    }
}

fn lidar_config(
    raw: Option<Spanned<LidarConfig>>,
    src: &Source,
) -> Result<LidarConfig, ScenarioError> {
    let Some(raw) = raw else {
        return Ok(LidarConfig::default());
    };
    let config = *raw.get_ref();
    config.validate().map_err(|e| {
        let span = src.key_span(raw.span(), e.field).unwrap_or(raw.span());
        let message = format!("{} must be {}", e.value, e.expected);
        src.error(Some(span), format!("lidar.{}", e.field), message)
    })?;
    Ok(config)
}

fn add_walls(
    world: &mut World,
    walls: &[Spanned<RawWall>],
    src: &Source,
) -> Result<(), ScenarioError> {
    for (i, w) in walls.iter().enumerate() {
        let wall = Segment::new(vector(w.get_ref().from), vector(w.get_ref().to));
        world
            .add_wall(wall)
            .map_err(|e| src.error(Some(w.span()), format!("wall[{i}]"), e))?;
    }
    Ok(())
}

fn add_doors(
    world: &mut World,
    doors: &[Spanned<RawDoor>],
    src: &Source,
) -> Result<(), ScenarioError> {
    for d in doors {
        let raw = d.get_ref();
        let door = Door {
            id: raw.id.get_ref().clone(),
            from: vector(raw.from),
            to: vector(raw.to),
            width: *raw.width.get_ref(),
        };
        let label = format!("door \"{}\"", door.id);
        world.add_door(door).map_err(|e| {
            let span = match e {
                WorldError::DoorWidth { .. } | WorldError::NonFinite { what: "door width" } => {
                    raw.width.span()
                }
                WorldError::DuplicateId { .. } | WorldError::Empty { .. } => raw.id.span(),
                _ => d.span(),
            };
            src.error(Some(span), label, e)
        })?;
    }
    Ok(())
}

fn add_boxes(
    world: &mut World,
    boxes: &[Spanned<RawBox>],
    src: &Source,
) -> Result<(), ScenarioError> {
    for (i, b) in boxes.iter().enumerate() {
        world
            .spawn_box(b.get_ref().to_box())
            .map_err(|e| src.error(Some(b.span()), format!("box[{i}]"), e))?;
    }
    Ok(())
}

fn add_objects(
    world: &mut World,
    objects: &[Spanned<RawObject>],
    src: &Source,
) -> Result<(), ScenarioError> {
    for o in objects {
        let raw = o.get_ref();
        let object = Object {
            id: raw.id.get_ref().clone(),
            tag: raw.tag.clone(),
            position: vector(raw.at),
            radius: raw.radius,
            solid: raw.solid,
        };
        let label = format!("object \"{}\"", object.id);
        world.add_object(object).map_err(|e| {
            let span = match e {
                WorldError::DuplicateId { .. } | WorldError::Empty { what: "object id" } => {
                    raw.id.span()
                }
                _ => o.span(),
            };
            src.error(Some(span), label, e)
        })?;
    }
    Ok(())
}

/// Converts the events and replays them in firing order on a copy of `world`, so that each
/// one is known to apply; returns them in firing order.
fn check_events(
    world: &World,
    raw: &[Spanned<RawEvent>],
    src: &Source,
) -> Result<Vec<TimedEvent>, ScenarioError> {
    let mut indexed = Vec::with_capacity(raw.len());
    for (i, r) in raw.iter().enumerate() {
        let event = r
            .get_ref()
            .to_event()
            .map_err(|m| src.error(Some(r.span()), format!("event[{i}]"), m))?;
        indexed.push((i, event));
    }
    // Stable: events at the same time keep their file order.
    indexed.sort_by(|(_, a), (_, b)| a.at.total_cmp(&b.at));
    let mut replay = world.clone();
    for (i, e) in &indexed {
        e.event.apply(&mut replay).map_err(|err| {
            let field = format!("event[{i}] ({})", e.event);
            src.error(Some(raw[*i].span()), field, err)
        })?;
    }
    Ok(indexed.into_iter().map(|(_, e)| e).collect())
}
