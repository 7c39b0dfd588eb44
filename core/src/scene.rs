//! The SCENE.json format: one navigation problem (robot, start, goal, global path, obstacle
//! points, planner parameters), as other tools write it, parsed into a
//! [`closed_loop::Scenario`](crate::closed_loop::Scenario).
//!
//! ```text
//! { "robot": { "kinematics": "ackermann" | "diff",
//!              "length": m, "width": m,
//!              "wheelbase": m,            (ackermann only)
//!              "rear_overhang": m,        (ackermann only; diff is centred: length/2)
//!              "max_speed": m/s,
//!              "max_steer": rad,          (ackermann)   | "max_omega": rad/s (diff)
//!              "max_accel": m/s²,
//!              "max_steer_rate": rad/s    (diff: the ω rate, rad/s²) },
//!   "start": [x, y, θ], "goal": [x, y, θ], "path": [[x, y], …], "ref_speed": m/s,
//!   "obstacles": [[x, y], …],
//!   "params": { "q_s", "p_v", "eta", "d_max", "d_min" },   (optional, each optional)
//!   "dt": s, "horizon": steps, "max_steps": n, "goal_tolerance": m }
//! ```
//!
//! Every key except `params` and its members is required; unknown keys are errors. Planner
//! values (`params.*`, `dt`, `horizon`) go through [`PlannerParams::set`], so the parameter
//! table's bounds apply; all other parameters keep their table defaults. Every error names
//! the field it is about (`robot.wheelbase: missing for ackermann`, `obstacles[3]: expected
//! [x, y] at line 9 column 14`, `params.eta: 1e9 is outside [0, 100]`). Parsing only: this
//! module reads a `&str` and does no file I/O.

use crate::closed_loop::Scenario;
use crate::footprint::Footprint;
use crate::kinematics::{Kinematics, Pose};
use crate::mpc::RobotModel;
use crate::params::{ParamError, ParamId, PlannerParams};
use crate::reference::{PathError, PathTracker};
use nalgebra::Vector2;
use serde::de::{self, Deserialize, Deserializer, IgnoredAny, SeqAccess, Visitor};
use serde_path_to_error::Segment;
use std::fmt;

/// Range within which obstacle points are seen by the closed-loop sensor, in metres.
pub const SENSING_RANGE: f64 = 10.0;

/// A scene that could not be read: which field, and what is wrong with it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SceneError {
    /// Field path, e.g. `robot.wheelbase` or `obstacles[3]`; empty for JSON syntax errors
    /// outside any field.
    pub path: String,
    /// What is wrong.
    pub message: String,
}

impl SceneError {
    /// A parameter refused by [`PlannerParams::set`], reported at `path` (a scene field or a
    /// command-line flag) instead of under its MAVLink name.
    pub fn param(path: impl Into<String>, e: &ParamError) -> Self {
        SceneError::new(path, param_message(e))
    }

    fn new(path: impl Into<String>, message: impl Into<String>) -> Self {
        SceneError {
            path: path.into(),
            message: message.into(),
        }
    }
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.path.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "{}: {}", self.path, self.message)
        }
    }
}

impl std::error::Error for SceneError {}

/// Parses SCENE.json text into a closed-loop scenario (sensing range [`SENSING_RANGE`]).
pub fn parse(text: &str) -> Result<Scenario, SceneError> {
    deserialize(text)?.into_scenario()
}

/// JSON → raw fields, with the path of any syntax or type error.
fn deserialize(text: &str) -> Result<RawScene, SceneError> {
    let mut de = serde_json::Deserializer::from_str(text);
    let raw: RawScene = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let located = e.path().iter().any(|s| !matches!(s, Segment::Unknown));
        let path = if located {
            e.path().to_string()
        } else {
            String::new()
        };
        SceneError::new(path, e.inner().to_string())
    })?;
    de.end().map_err(|e| SceneError::new("", e.to_string()))?;
    Ok(raw)
}

/// The top level as written, before the cross-field checks.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScene {
    robot: Option<RawRobot>,
    start: Option<Coords<3>>,
    goal: Option<Coords<3>>,
    path: Option<Vec<Coords<2>>>,
    ref_speed: Option<f64>,
    obstacles: Option<Vec<Coords<2>>>,
    params: Option<RawParams>,
    dt: Option<f64>,
    horizon: Option<f64>,
    max_steps: Option<usize>,
    goal_tolerance: Option<f64>,
}

/// `robot` as written; which keys are required depends on `kinematics`.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    kinematics: Option<KinematicsName>,
    length: Option<f64>,
    width: Option<f64>,
    wheelbase: Option<f64>,
    rear_overhang: Option<f64>,
    max_speed: Option<f64>,
    max_steer: Option<f64>,
    max_omega: Option<f64>,
    max_accel: Option<f64>,
    max_steer_rate: Option<f64>,
}

#[derive(Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
enum KinematicsName {
    Ackermann,
    Diff,
}

/// `params` as written: each one optional, the table default otherwise.
#[derive(Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawParams {
    q_s: Option<f64>,
    p_v: Option<f64>,
    eta: Option<f64>,
    d_max: Option<f64>,
    d_min: Option<f64>,
}

/// A JSON array of exactly N numbers (`[x, y]` or `[x, y, θ]`).
struct Coords<const N: usize>([f64; N]);

impl<'de, const N: usize> Deserialize<'de> for Coords<N> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_seq(CoordsVisitor::<N>)
    }
}

struct CoordsVisitor<const N: usize>;

impl<const N: usize> CoordsVisitor<N> {
    fn shape() -> &'static str {
        if N == 3 { "[x, y, θ]" } else { "[x, y]" }
    }
}

impl<'de, const N: usize> Visitor<'de> for CoordsVisitor<N> {
    type Value = Coords<N>;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", Self::shape())
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Coords<N>, A::Error> {
        let wrong = || de::Error::custom(format_args!("expected {}", Self::shape()));
        let mut out = [0.0; N];
        for slot in &mut out {
            *slot = seq.next_element::<f64>()?.ok_or_else(wrong)?;
        }
        if seq.next_element::<IgnoredAny>()?.is_some() {
            return Err(wrong());
        }
        Ok(Coords(out))
    }
}

impl Coords<3> {
    fn pose(&self) -> Pose {
        Pose::new(self.0[0], self.0[1], self.0[2])
    }
}

impl Coords<2> {
    fn point(&self) -> Vector2<f64> {
        Vector2::new(self.0[0], self.0[1])
    }
}

/// The value of a required key, or `PATH: missing`.
fn required<T>(value: Option<T>, path: &str) -> Result<T, SceneError> {
    value.ok_or_else(|| SceneError::new(path, "missing"))
}

/// A required key whose value must be a positive number.
fn positive(value: Option<f64>, path: &str) -> Result<f64, SceneError> {
    let v = required(value, path)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(SceneError::new(
            path,
            format!("must be positive, got {}", number(v)),
        ))
    }
}

/// A key that this kind of robot does not use must be absent.
fn absent(value: Option<f64>, path: &str, why: &str) -> Result<(), SceneError> {
    match value {
        Some(_) => Err(SceneError::new(path, why)),
        None => Ok(()),
    }
}

/// A number as a person writes it: `1e9` rather than `1000000000`.
fn number(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-4..1e6).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

impl RawScene {
    fn into_scenario(self) -> Result<Scenario, SceneError> {
        let robot = required(self.robot, "robot")?.into_model()?;
        let path = points(required(self.path, "path")?);
        check_path(&path)?;
        let params = planner_params(
            self.params.unwrap_or_default(),
            required(self.dt, "dt")?,
            required(self.horizon, "horizon")?,
        )?;
        let max_steps = required(self.max_steps, "max_steps")?;
        if max_steps == 0 {
            return Err(SceneError::new("max_steps", "must be at least 1"));
        }
        Ok(Scenario {
            robot,
            start: required(self.start, "start")?.pose(),
            goal: required(self.goal, "goal")?.pose(),
            path,
            ref_speed: positive(self.ref_speed, "ref_speed")?,
            obstacles: points(required(self.obstacles, "obstacles")?),
            params,
            max_steps,
            goal_tolerance: positive(self.goal_tolerance, "goal_tolerance")?,
            sensing_range: SENSING_RANGE,
        })
    }
}

fn points(raw: Vec<Coords<2>>) -> Vec<Vector2<f64>> {
    raw.iter().map(Coords::point).collect()
}

/// The path must be followable; checked by the tracker that will follow it.
fn check_path(path: &[Vector2<f64>]) -> Result<(), SceneError> {
    PathTracker::new(path).map(|_| ()).map_err(|e| match e {
        PathError::TooShort => SceneError::new("path", "needs at least two distinct points"),
        PathError::NonFinite(i) => SceneError::new(format!("path[{i}]"), "not finite"),
    })
}

impl RawRobot {
    fn into_model(self) -> Result<RobotModel, SceneError> {
        let kind = required(self.kinematics, "robot.kinematics")?;
        let length = positive(self.length, "robot.length")?;
        let width = positive(self.width, "robot.width")?;
        let (kinematics, rear_overhang, max_steer) = match kind {
            KinematicsName::Ackermann => self.ackermann(length)?,
            KinematicsName::Diff => self.diff(length)?,
        };
        let footprint = Footprint::rectangle(length, width, rear_overhang)
            .map_err(|e| SceneError::new("robot", e.to_string()))?;
        Ok(RobotModel {
            kinematics,
            footprint,
            max_speed: positive(self.max_speed, "robot.max_speed")?,
            max_steer,
            max_accel: positive(self.max_accel, "robot.max_accel")?,
            max_steer_rate: positive(self.max_steer_rate, "robot.max_steer_rate")?,
        })
    }

    /// Bicycle model: wheelbase, rear overhang and steering limit (< π/2) are required.
    fn ackermann(&self, length: f64) -> Result<(Kinematics, f64, f64), SceneError> {
        absent(
            self.max_omega,
            "robot.max_omega",
            "only for diff (ackermann uses max_steer)",
        )?;
        let missing = |v: Option<f64>, path: &str| {
            v.ok_or_else(|| SceneError::new(path, "missing for ackermann"))
                .and_then(|v| positive(Some(v), path))
        };
        let wheelbase = missing(self.wheelbase, "robot.wheelbase")?;
        let max_steer = missing(self.max_steer, "robot.max_steer")?;
        if max_steer >= std::f64::consts::FRAC_PI_2 {
            let msg = format!("{} rad must be below π/2", number(max_steer));
            return Err(SceneError::new("robot.max_steer", msg));
        }
        let overhang = self
            .rear_overhang
            .ok_or_else(|| SceneError::new("robot.rear_overhang", "missing for ackermann"))?;
        if !(0.0..=length).contains(&overhang) {
            let msg = format!("{} m is outside [0, length]", number(overhang));
            return Err(SceneError::new("robot.rear_overhang", msg));
        }
        Ok((Kinematics::Bicycle { wheelbase }, overhang, max_steer))
    }

    /// Differential drive: centred footprint, yaw-rate limit `max_omega`.
    fn diff(&self, length: f64) -> Result<(Kinematics, f64, f64), SceneError> {
        let only_ackermann = "only for ackermann";
        absent(self.wheelbase, "robot.wheelbase", only_ackermann)?;
        absent(
            self.rear_overhang,
            "robot.rear_overhang",
            "only for ackermann (diff is centred)",
        )?;
        absent(
            self.max_steer,
            "robot.max_steer",
            "only for ackermann (diff uses max_omega)",
        )?;
        let max_omega = self
            .max_omega
            .ok_or_else(|| SceneError::new("robot.max_omega", "missing for diff"))
            .and_then(|v| positive(Some(v), "robot.max_omega"))?;
        Ok((Kinematics::DiffDrive, 0.5 * length, max_omega))
    }
}

/// Table defaults with the scene's values applied through [`PlannerParams::set`].
fn planner_params(raw: RawParams, dt: f64, horizon: f64) -> Result<PlannerParams, SceneError> {
    let mut p = PlannerParams::default();
    set(&mut p, "dt", ParamId::Dt, Some(dt))?;
    set(&mut p, "horizon", ParamId::Horizon, Some(horizon))?;
    set(&mut p, "params.q_s", ParamId::QS, raw.q_s)?;
    set(&mut p, "params.p_v", ParamId::PV, raw.p_v)?;
    set(&mut p, "params.eta", ParamId::Eta, raw.eta)?;
    // d_min < d_max must hold after each set: lower d_min first when d_max comes down to it.
    let d_min = (ParamId::DMin, raw.d_min, "params.d_min");
    let d_max = (ParamId::DMax, raw.d_max, "params.d_max");
    let lower_first = raw.d_max.is_some_and(|v| v <= p.d_min);
    let order = if lower_first {
        [d_min, d_max]
    } else {
        [d_max, d_min]
    };
    for (id, value, path) in order {
        set(&mut p, path, id, value)?;
    }
    Ok(p)
}

/// Sets one parameter if given, naming `path` in the error.
fn set(
    p: &mut PlannerParams,
    path: &str,
    id: ParamId,
    value: Option<f64>,
) -> Result<(), SceneError> {
    let Some(value) = value else { return Ok(()) };
    p.set(id, value).map_err(|e| SceneError::param(path, &e))
}

/// A parameter error without the MAVLink name (the scene's field path replaces it).
fn param_message(e: &ParamError) -> String {
    match e {
        ParamError::OutOfBounds {
            value, min, max, ..
        } => format!(
            "{} is outside [{}, {}]",
            number(*value),
            number(*min),
            number(*max)
        ),
        ParamError::NotInteger { value, .. } => {
            format!("{} is not a whole number", number(*value))
        }
        ParamError::NonFinite { .. } => "not finite".to_string(),
        ParamError::Inconsistent(why) => (*why).to_string(),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::{Value, json};

    fn hunter() -> Value {
        json!({
            "robot": {"kinematics": "ackermann", "length": 0.98, "width": 0.745,
                      "wheelbase": 0.65, "rear_overhang": 0.165, "max_speed": 1.5,
                      "max_steer": 0.461, "max_accel": 1.0, "max_steer_rate": 1.0},
            "start": [0.0, 0.0, 0.0], "goal": [20.0, 0.0, 0.0],
            "path": [[0.0, 0.0], [10.0, 1.0], [20.0, 0.0]], "ref_speed": 1.0,
            "obstacles": [[5.0, 1.3], [5.0, -1.3], [6.0, 1.3], [6.0, -1.3]],
            "params": {"q_s": 2.0, "eta": 5.0},
            "dt": 0.1, "horizon": 12, "max_steps": 400, "goal_tolerance": 0.3
        })
    }

    fn diff() -> Value {
        let mut s = hunter();
        s["robot"] = json!({"kinematics": "diff", "length": 0.5, "width": 0.43,
            "max_speed": 1.0, "max_omega": 2.0, "max_accel": 1.5, "max_steer_rate": 4.0});
        s
    }

    fn error(scene: &Value) -> String {
        match parse(&scene.to_string()) {
            Ok(_) => panic!("scene accepted: {scene}"),
            Err(e) => e.to_string(),
        }
    }

    fn assert_error(scene: &Value, expected: &str) {
        let e = error(scene);
        assert!(e.starts_with(expected), "got `{e}`, expected `{expected}…`");
    }

    #[test]
    fn ackermann_scene_becomes_a_scenario() {
        let s = parse(&hunter().to_string()).unwrap();
        assert_eq!(s.robot.kinematics, Kinematics::Bicycle { wheelbase: 0.65 });
        let fp = Footprint::rectangle(0.98, 0.745, 0.165).unwrap();
        assert_eq!(s.robot.footprint, fp);
        assert_eq!(
            (s.robot.max_speed, s.robot.max_steer, s.robot.max_accel),
            (1.5, 0.461, 1.0)
        );
        assert_eq!(s.robot.max_steer_rate, 1.0);
        assert_eq!(s.start, Pose::new(0.0, 0.0, 0.0));
        assert_eq!(s.goal, Pose::new(20.0, 0.0, 0.0));
        assert_eq!(s.path[1], Vector2::new(10.0, 1.0));
        assert_eq!(s.obstacles.len(), 4);
        assert_eq!(s.obstacles[3], Vector2::new(6.0, -1.3));
        assert_eq!(
            (s.ref_speed, s.max_steps, s.goal_tolerance),
            (1.0, 400, 0.3)
        );
        assert_eq!(s.sensing_range, SENSING_RANGE);
        let want = PlannerParams {
            q_s: 2.0,
            eta: 5.0,
            horizon: 12,
            ..PlannerParams::default()
        };
        assert_eq!(s.params, want);
    }

    #[test]
    fn diff_scene_is_centred_and_uses_max_omega() {
        let s = parse(&diff().to_string()).unwrap();
        assert_eq!(s.robot.kinematics, Kinematics::DiffDrive);
        let fp = Footprint::rectangle(0.5, 0.43, 0.25).unwrap();
        assert_eq!(s.robot.footprint, fp);
        assert_eq!((s.robot.max_steer, s.robot.max_steer_rate), (2.0, 4.0));
    }

    #[test]
    fn params_are_optional_and_default_from_the_table() {
        let mut scene = hunter();
        scene.as_object_mut().unwrap().remove("params");
        let s = parse(&scene.to_string()).unwrap();
        assert_eq!(s.params.q_s, PlannerParams::default().q_s);
        assert_eq!(s.params.eta, PlannerParams::default().eta);
    }

    #[test]
    fn d_min_and_d_max_can_move_together_in_either_direction() {
        let mut scene = hunter();
        scene["params"] = json!({"d_min": 0.02, "d_max": 0.1});
        let s = parse(&scene.to_string()).unwrap();
        assert_eq!((s.params.d_min, s.params.d_max), (0.02, 0.1));
        scene["params"] = json!({"d_min": 0.9, "d_max": 3.0});
        let s = parse(&scene.to_string()).unwrap();
        assert_eq!((s.params.d_min, s.params.d_max), (0.9, 3.0));
        scene["params"] = json!({"d_min": 0.5, "d_max": 0.3});
        assert_error(&scene, "params.d_min: d_min must be below d_max");
    }

    #[test]
    fn parameter_bounds_name_the_field() {
        let mut scene = hunter();
        scene["params"]["eta"] = json!(1e9);
        assert_eq!(error(&scene), "params.eta: 1e9 is outside [0, 100]");
        let mut scene = hunter();
        scene["horizon"] = json!(10.5);
        assert_eq!(error(&scene), "horizon: 10.5 is not a whole number");
        let mut scene = hunter();
        scene["dt"] = json!(2.0);
        assert_eq!(error(&scene), "dt: 2 is outside [0.02, 0.5]");
    }

    #[test]
    fn kinematics_specific_keys_are_required_or_refused() {
        let mut scene = hunter();
        scene["robot"].as_object_mut().unwrap().remove("wheelbase");
        assert_eq!(error(&scene), "robot.wheelbase: missing for ackermann");
        let mut scene = hunter();
        scene["robot"]
            .as_object_mut()
            .unwrap()
            .remove("rear_overhang");
        assert_eq!(error(&scene), "robot.rear_overhang: missing for ackermann");
        let mut scene = hunter();
        scene["robot"]["max_omega"] = json!(1.0);
        assert_error(&scene, "robot.max_omega: only for diff");
        let mut scene = diff();
        scene["robot"]["wheelbase"] = json!(0.4);
        assert_error(&scene, "robot.wheelbase: only for ackermann");
        let mut scene = diff();
        scene["robot"].as_object_mut().unwrap().remove("max_omega");
        assert_eq!(error(&scene), "robot.max_omega: missing for diff");
        let mut scene = hunter();
        scene["robot"]["kinematics"] = json!("tank");
        assert_error(&scene, "robot.kinematics: unknown variant `tank`");
    }

    #[test]
    fn robot_values_must_be_physical() {
        let mut scene = hunter();
        scene["robot"]["width"] = json!(-0.7);
        assert_eq!(error(&scene), "robot.width: must be positive, got -0.7");
        let mut scene = hunter();
        scene["robot"]["max_steer"] = json!(1.6);
        assert_error(&scene, "robot.max_steer: 1.6 rad must be below π/2");
        let mut scene = hunter();
        scene["robot"]["rear_overhang"] = json!(1.5);
        assert_error(&scene, "robot.rear_overhang: 1.5 m is outside [0, length]");
        let mut scene = hunter();
        scene["robot"]["max_accel"] = json!(0.0);
        assert_error(&scene, "robot.max_accel: must be positive");
    }

    #[test]
    fn coordinates_must_have_their_arity() {
        let mut scene = hunter();
        scene["obstacles"][3] = json!([1.0, 2.0, 3.0]);
        assert_error(&scene, "obstacles[3]: expected [x, y]");
        let mut scene = hunter();
        scene["obstacles"][1] = json!([1.0]);
        assert_error(&scene, "obstacles[1]: expected [x, y]");
        let mut scene = hunter();
        scene["start"] = json!([0.0, 0.0]);
        assert_error(&scene, "start: expected [x, y, θ]");
        let mut scene = hunter();
        scene["path"][0] = json!({"x": 1.0});
        assert_error(&scene, "path[0]: invalid type: map, expected [x, y]");
        let mut scene = hunter();
        scene["path"][2][1] = json!("north");
        assert_error(&scene, "path[2][1]: invalid type: string");
    }

    #[test]
    fn type_errors_and_unknown_keys_name_the_path() {
        let mut scene = hunter();
        scene["robot"]["length"] = json!("long");
        assert_error(&scene, "robot.length: invalid type: string");
        let mut scene = hunter();
        scene["max_steps"] = json!(-3);
        assert_error(&scene, "max_steps: invalid value: integer `-3`");
        let mut scene = hunter();
        scene["robot"]["colour"] = json!("red");
        assert_error(&scene, "robot.colour: unknown field `colour`");
        let mut scene = hunter();
        scene["params"]["rho"] = json!(10.0);
        assert_error(&scene, "params.rho: unknown field `rho`");
        let mut scene = hunter();
        scene["speed"] = json!(1.0);
        assert_error(&scene, "speed: unknown field `speed`");
    }

    #[test]
    fn missing_keys_and_bad_paths_are_named() {
        for key in [
            "robot",
            "start",
            "goal",
            "path",
            "obstacles",
            "dt",
            "max_steps",
        ] {
            let mut scene = hunter();
            scene.as_object_mut().unwrap().remove(key);
            assert_eq!(error(&scene), format!("{key}: missing"));
        }
        let mut scene = hunter();
        scene["path"] = json!([[1.0, 1.0], [1.0, 1.0]]);
        assert_eq!(error(&scene), "path: needs at least two distinct points");
        let mut scene = hunter();
        scene["max_steps"] = json!(0);
        assert_eq!(error(&scene), "max_steps: must be at least 1");
    }

    #[test]
    fn syntax_errors_are_reported() {
        let text = hunter().to_string();
        assert!(parse(&text[..text.len() - 1]).is_err());
        let e = parse(&format!("{text} trailing")).unwrap_err();
        assert!(e.message.contains("trailing"), "{e}");
    }

    #[test]
    fn numbers_print_as_written() {
        assert_eq!(number(1e9), "1e9");
        assert_eq!(number(100.0), "100");
        assert_eq!(number(1e-10), "1e-10");
        assert_eq!(number(0.0), "0");
        assert_eq!(number(-0.25), "-0.25");
    }

    #[test]
    fn sample_scenes_parse() {
        let corridor = parse(include_str!("../scenes/corridor_hunter.json")).unwrap();
        assert!(matches!(
            corridor.robot.kinematics,
            Kinematics::Bicycle { .. }
        ));
        assert!(corridor.obstacles.len() > 500);
        let field = parse(include_str!("../scenes/field_diff.json")).unwrap();
        assert_eq!(field.robot.kinematics, Kinematics::DiffDrive);
        assert!(field.obstacles.len() > 100);
    }
}
