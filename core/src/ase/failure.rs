//! Failure detection, the paper's `verify_plan`: fed one [`Sample`] per control tick, a
//! [`FailureDetector`] reports the first [`Failure`] of an attempt:
//!
//! - **collision**: the footprint touches a perceived obstacle (clearance ≤ 0);
//! - **clearance**: clearance below `clear_min` (a near collision);
//! - **target missing**: the caller reports, after arrival, that the target object is not
//!   where the plan expected it;
//! - **stationary**: with a goal active, the robot stays within `stall_dist` of where it
//!   was for `stall_time` and its mean (signed) speed over that time is below `stall_speed`
//!   — a robot dithering back and forth in front of a gap gets nowhere even though its
//!   speed is never zero for long;
//! - **no progress** (oscillation): with a goal active, the robot gets less than
//!   `progress_dist` closer to it than its best so far within `progress_time` — it moves
//!   (so it is not stationary) but back and forth, or round, getting nowhere;
//! - **goal timeout**: a local goal is not reached within `goal_time`.
//!
//! One more kind is not detected here but reported by the global layer: **no global path**,
//! when the planner finds no way to the goal for the footprint and its clearance margin.
//!
//! An attempt that begins too close to an obstacle (a retry from where the last one stopped
//! in contact) is given the chance to get clear: until its clearance first reaches
//! `clear_min`, the clearance tests fire only if it gets worse than at the start by more
//! than `clear_min`. The stall and timeout tests judge whether it gets out.
//!
//! When several fire at one tick the first of that list is reported. The history of recent
//! ticks is a ring buffer sized at construction, and the stall test needs only the tick
//! where the robot last moved and a running speed sum, so [`FailureDetector::observe`] allocates nothing; the
//! [`FailureContext`] is built (and allocates) only when a failure fires.

use super::Tunables;
use crate::kinematics::{Control, Pose};
use crate::params::AseParams;
use nalgebra::Vector2;
use serde::Serialize;
use std::fmt;

/// Most obstacle points a [`FailureContext`] keeps (the nearest to the robot).
pub const NEAREST_POINTS: usize = 8;

/// The thresholds of the failure tests; defaults are the parameter table's ASE rows.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FailureThresholds {
    /// Time limit for reaching a local goal [s].
    pub goal_time: f64,
    /// How long the robot must stand still to be stationary [s].
    pub stall_time: f64,
    /// Speed below which the robot may be standing still [m/s].
    pub stall_speed: f64,
    /// Displacement below which the robot is standing still [m].
    pub stall_dist: f64,
    /// Clearance below which a tick is a near collision [m].
    pub clear_min: f64,
    /// Window within which the goal must be approached by `progress_dist` [s].
    pub progress_time: f64,
    /// Progress towards the goal required within `progress_time` [m].
    pub progress_dist: f64,
}

impl From<&AseParams> for FailureThresholds {
    fn from(p: &AseParams) -> Self {
        FailureThresholds {
            goal_time: p.goal_time,
            stall_time: p.stall_time,
            stall_speed: p.stall_speed,
            stall_dist: p.stall_dist,
            clear_min: p.clear_min,
            progress_time: p.progress_time,
            progress_dist: p.progress_dist,
        }
    }
}

impl Default for FailureThresholds {
    fn default() -> Self {
        FailureThresholds::from(&AseParams::default())
    }
}

/// What one control tick reports to the detector.
#[derive(Clone, Copy, Debug)]
pub struct Sample<'a> {
    /// Time of the tick [s]; never decreasing.
    pub time: f64,
    /// Pose of the robot.
    pub pose: Pose,
    /// Measured forward speed [m/s].
    pub speed: f64,
    /// Command sent this tick.
    pub command: Control,
    /// Smallest signed distance from the footprint to the perceived obstacles [m];
    /// `f64::INFINITY` when nothing is perceived.
    pub clearance: f64,
    /// The perceived obstacle points [m] (only read when a failure fires, for its context).
    pub obstacles: &'a [Vector2<f64>],
    /// Distance to the local goal [m]; `None` while no goal is active (none given yet, or
    /// reached: the caller decides arrival).
    pub goal_distance: Option<f64>,
    /// After arrival: whether the target object was detected where the plan expected it;
    /// `None` when not checked (yet).
    pub target_seen: Option<bool>,
    /// Self-evolution loss of this tick's plan, if the caller computes it.
    pub loss: Option<f64>,
}

/// The kinds of failure, in the order they are tested.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureKind {
    /// The footprint touched a perceived obstacle.
    Collision,
    /// Clearance below the minimum.
    Clearance,
    /// The target object was not detected at the planned position.
    TargetMissing,
    /// Prolonged standing still with a goal active.
    Stationary,
    /// Moving without getting closer to the goal (oscillation).
    NoProgress,
    /// The local goal was not reached within its time limit.
    GoalTimeout,
    /// The global planner found no way to the goal (reported by the global layer).
    NoGlobalPath,
}

impl FailureKind {
    /// Short name, for logs and STATUSTEXT.
    pub fn name(self) -> &'static str {
        match self {
            FailureKind::Collision => "collision",
            FailureKind::Clearance => "clearance",
            FailureKind::TargetMissing => "target missing",
            FailureKind::Stationary => "stationary",
            FailureKind::NoProgress => "no progress",
            FailureKind::GoalTimeout => "goal timeout",
            FailureKind::NoGlobalPath => "no global path",
        }
    }
}

/// One past tick, as the context reports it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Tick {
    /// Time [s].
    pub time: f64,
    /// Pose.
    pub pose: Pose,
    /// Measured speed [m/s].
    pub speed: f64,
    /// Command sent.
    pub command: Control,
}

/// What the robot was doing when a failure fired: for the advisor, dumps and logs.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FailureContext {
    /// The tick that failed.
    pub tick: Tick,
    /// Its clearance [m] (infinite when nothing was perceived).
    pub clearance: f64,
    /// Distance to the local goal [m], if one was active.
    pub goal_distance: Option<f64>,
    /// Time since the goal became active [s] (0 without a goal).
    pub goal_elapsed: f64,
    /// Time since the robot last moved [s].
    pub still_for: f64,
    /// The perceived points nearest to the robot, nearest first (at most
    /// [`NEAREST_POINTS`]) [x, y] m.
    pub nearest: Vec<[f64; 2]>,
    /// The recent ticks, oldest first (the detector's history).
    pub trajectory: Vec<Tick>,
    /// The parameters in force.
    pub params: Tunables,
    /// The loss of the failing tick's plan, if the caller computed it.
    pub loss: Option<f64>,
}

/// A detected failure: what and in which situation.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Failure {
    /// Which test fired.
    pub kind: FailureKind,
    /// The situation.
    pub context: FailureContext,
}

impl Failure {
    /// One-line summary: kind, time, pose, clearance, goal distance.
    pub fn summary(&self) -> String {
        let c = &self.context;
        let p = c.tick.pose;
        let goal = c
            .goal_distance
            .map_or("no goal".to_string(), |d| format!("goal {d:.2} m away"));
        format!(
            "{} at t = {:.1} s, pose ({:.2}, {:.2}, {:.2}), speed {:.2} m/s, clearance {:.2} m, \
             {goal}, still for {:.1} s",
            self.kind.name(),
            c.tick.time,
            p.x,
            p.y,
            p.theta,
            c.tick.speed,
            c.clearance,
            c.still_for
        )
    }
}

/// A sample or setting the detector refuses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DetectorError {
    /// A NaN or infinite value (names which).
    NonFinite(&'static str),
    /// The sample is older than the previous one.
    TimeReversed { previous: f64, time: f64 },
    /// A threshold is negative or not finite (names which).
    Threshold(&'static str),
    /// The history must hold at least one tick.
    NoHistory,
}

impl fmt::Display for DetectorError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DetectorError::NonFinite(what) => write!(f, "non-finite {what} in failure sample"),
            DetectorError::TimeReversed { previous, time } => {
                write!(
                    f,
                    "sample time {time} s is before the previous {previous} s"
                )
            }
            DetectorError::Threshold(what) => write!(f, "failure threshold {what} is invalid"),
            DetectorError::NoHistory => write!(f, "failure history needs at least one tick"),
        }
    }
}

impl std::error::Error for DetectorError {}

/// `verify_plan`: watches one attempt at a local goal and reports its first failure.
pub struct FailureDetector {
    thresholds: FailureThresholds,
    params: Tunables,
    /// Ring of the recent ticks; `next` is where the next one goes.
    ring: Vec<Tick>,
    next: usize,
    len: usize,
    /// When the current goal became active.
    goal_since: Option<f64>,
    /// The closest the robot has come to the goal by `progress_dist` steps [m], and when.
    best: Option<(f64, f64)>,
    /// The tick at which the robot last moved (left the `stall_dist` disc around the
    /// previous such tick).
    moved: Option<Tick>,
    /// Sum and count of the speeds since `moved` [m/s].
    speed_sum: (f64, u32),
    /// Clearance at the attempt's first sample [m]; `None` before it.
    entry_clearance: Option<f64>,
    /// Whether the clearance has reached `clear_min` during this attempt.
    got_clear: bool,
    failure: Option<Failure>,
}

impl FailureDetector {
    /// A detector keeping the last `history` ticks for failure contexts (e.g. 5 s of a
    /// 20 Hz loop = 100). All memory is allocated here.
    pub fn new(thresholds: FailureThresholds, history: usize) -> Result<Self, DetectorError> {
        check_thresholds(&thresholds)?;
        if history == 0 {
            return Err(DetectorError::NoHistory);
        }
        Ok(FailureDetector {
            thresholds,
            params: Tunables::default(),
            ring: vec![Tick::default(); history],
            next: 0,
            len: 0,
            goal_since: None,
            best: None,
            moved: None,
            speed_sum: (0.0, 0),
            entry_clearance: None,
            got_clear: false,
            failure: None,
        })
    }

    /// The thresholds in force.
    pub fn thresholds(&self) -> &FailureThresholds {
        &self.thresholds
    }

    /// Replaces the thresholds (e.g. after a PARAM_SET); the history is kept.
    pub fn set_thresholds(&mut self, thresholds: FailureThresholds) -> Result<(), DetectorError> {
        check_thresholds(&thresholds)?;
        self.thresholds = thresholds;
        Ok(())
    }

    /// Starts watching a new attempt run with `params`: clears the history, the goal timer
    /// and any reported failure.
    pub fn begin(&mut self, params: Tunables) {
        self.params = params;
        self.next = 0;
        self.len = 0;
        self.goal_since = None;
        self.best = None;
        self.moved = None;
        self.speed_sum = (0.0, 0);
        self.entry_clearance = None;
        self.got_clear = false;
        self.failure = None;
    }

    /// The failure of this attempt, once one has fired.
    pub fn failure(&self) -> Option<&Failure> {
        self.failure.as_ref()
    }

    /// Takes one tick's sample. Returns the failure the first time one fires; after that the
    /// attempt is over and samples are ignored (`Ok(None)`) until [`FailureDetector::begin`].
    pub fn observe(&mut self, sample: &Sample) -> Result<Option<&Failure>, DetectorError> {
        self.check_sample(sample)?;
        if self.failure.is_some() {
            return Ok(None);
        }
        let tick = Tick {
            time: sample.time,
            pose: sample.pose,
            speed: sample.speed,
            command: sample.command,
        };
        self.push(tick);
        self.track_goal(sample);
        self.track_motion(tick, sample.goal_distance.is_some());
        self.entry_clearance.get_or_insert(sample.clearance);
        self.got_clear |= sample.clearance >= self.thresholds.clear_min;
        let Some(kind) = self.test(sample) else {
            return Ok(None);
        };
        self.failure = Some(Failure {
            kind,
            context: self.context(tick, sample),
        });
        Ok(self.failure.as_ref())
    }

    fn check_sample(&self, s: &Sample) -> Result<(), DetectorError> {
        let finite = [
            ("time", s.time),
            ("pose", s.pose.x),
            ("pose", s.pose.y),
            ("pose", s.pose.theta),
            ("speed", s.speed),
            ("command", s.command.v),
            ("command", s.command.steer),
            ("goal distance", s.goal_distance.unwrap_or(0.0)),
            ("loss", s.loss.unwrap_or(0.0)),
        ];
        if let Some((what, _)) = finite.iter().find(|(_, v)| !v.is_finite()) {
            return Err(DetectorError::NonFinite(what));
        }
        // +∞ clearance means nothing perceived; NaN and −∞ are broken input.
        if s.clearance.is_nan() || s.clearance == f64::NEG_INFINITY {
            return Err(DetectorError::NonFinite("clearance"));
        }
        match self.last() {
            Some(last) if s.time < last.time => Err(DetectorError::TimeReversed {
                previous: last.time,
                time: s.time,
            }),
            _ => Ok(()),
        }
    }

    fn push(&mut self, tick: Tick) {
        self.ring[self.next] = tick;
        self.next = (self.next + 1) % self.ring.len();
        self.len = (self.len + 1).min(self.ring.len());
    }

    fn last(&self) -> Option<&Tick> {
        (self.len > 0).then(|| &self.ring[(self.next + self.ring.len() - 1) % self.ring.len()])
    }

    fn track_goal(&mut self, s: &Sample) {
        self.goal_since = match (s.goal_distance, self.goal_since) {
            (None, _) => None,
            (Some(_), None) => Some(s.time),
            (Some(_), since) => since,
        };
        let step = self.thresholds.progress_dist;
        self.best = match (s.goal_distance, self.best) {
            (None, _) => None,
            (Some(d), Some((best, _))) if d <= best - step => Some((d, s.time)),
            (Some(d), None) => Some((d, s.time)),
            (Some(_), kept) => kept,
        };
    }

    /// Time since the robot last came `progress_dist` closer to the goal [s].
    fn without_progress(&self, now: f64) -> f64 {
        self.best.map_or(0.0, |(_, since)| now - since)
    }

    /// Restarts the stall clock and the speed sum whenever the robot has left the spot
    /// where it last moved, or has no goal (standing still is then no failure).
    fn track_motion(&mut self, tick: Tick, goal_active: bool) {
        let t = &self.thresholds;
        let moving = |from: &Tick| {
            let d = (tick.pose.x - from.pose.x).hypot(tick.pose.y - from.pose.y);
            d >= t.stall_dist
        };
        if !goal_active || self.moved.as_ref().is_none_or(moving) {
            self.moved = Some(tick);
            self.speed_sum = (0.0, 0);
        }
        self.speed_sum.0 += tick.speed;
        self.speed_sum.1 += 1;
    }

    /// Mean signed speed since the robot last moved [m/s].
    fn mean_speed(&self) -> f64 {
        let (sum, n) = self.speed_sum;
        if n == 0 { 0.0 } else { sum / f64::from(n) }
    }

    fn still_for(&self, now: f64) -> f64 {
        self.moved.map_or(0.0, |m| now - m.time)
    }

    fn goal_elapsed(&self, now: f64) -> f64 {
        self.goal_since.map_or(0.0, |since| now - since)
    }

    fn test(&self, s: &Sample) -> Option<FailureKind> {
        let t = &self.thresholds;
        let goal = s.goal_distance.is_some();
        let worse = self
            .entry_clearance
            .is_some_and(|entry| s.clearance < entry - t.clear_min);
        let judged = self.got_clear || worse;
        if judged && s.clearance <= 0.0 {
            Some(FailureKind::Collision)
        } else if judged && s.clearance < t.clear_min {
            Some(FailureKind::Clearance)
        } else if s.target_seen == Some(false) {
            Some(FailureKind::TargetMissing)
        } else if goal
            && self.still_for(s.time) >= t.stall_time
            && self.mean_speed().abs() < t.stall_speed
        {
            Some(FailureKind::Stationary)
        } else if goal && self.without_progress(s.time) > t.progress_time {
            Some(FailureKind::NoProgress)
        } else if goal && self.goal_elapsed(s.time) > t.goal_time {
            Some(FailureKind::GoalTimeout)
        } else {
            None
        }
    }

    /// The context of a failure at `tick`, sample `s` (allocates).
    fn context(&self, tick: Tick, s: &Sample) -> FailureContext {
        let n = self.ring.len();
        let start = (self.next + n - self.len) % n;
        let trajectory = (0..self.len).map(|i| self.ring[(start + i) % n]).collect();
        FailureContext {
            tick,
            clearance: s.clearance,
            goal_distance: s.goal_distance,
            goal_elapsed: self.goal_elapsed(s.time),
            still_for: self.still_for(s.time),
            nearest: nearest_points(s.pose, s.obstacles),
            trajectory,
            params: self.params,
            loss: s.loss,
        }
    }
}

fn check_thresholds(t: &FailureThresholds) -> Result<(), DetectorError> {
    let values = [
        ("goal_time", t.goal_time),
        ("stall_time", t.stall_time),
        ("stall_speed", t.stall_speed),
        ("stall_dist", t.stall_dist),
        ("clear_min", t.clear_min),
        ("progress_time", t.progress_time),
        ("progress_dist", t.progress_dist),
    ];
    match values.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
        Some((name, _)) => Err(DetectorError::Threshold(name)),
        None => Ok(()),
    }
}

/// The [`NEAREST_POINTS`] finite points nearest to the pose's reference point, nearest first.
fn nearest_points(pose: Pose, obstacles: &[Vector2<f64>]) -> Vec<[f64; 2]> {
    let distance = |p: &Vector2<f64>| (p.x - pose.x).hypot(p.y - pose.y);
    let mut points: Vec<_> = obstacles
        .iter()
        .filter(|p| distance(p).is_finite())
        .collect();
    points.sort_by(|a, b| distance(a).total_cmp(&distance(b)));
    points
        .iter()
        .take(NEAREST_POINTS)
        .map(|p| [p.x, p.y])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.1;

    /// A sample at tick `i` of a robot at `x` moving at `speed`, goal active.
    fn sample(i: usize, x: f64, speed: f64) -> Sample<'static> {
        Sample {
            time: i as f64 * DT,
            pose: Pose::new(x, 0.0, 0.0),
            speed,
            command: Control {
                v: speed,
                steer: 0.0,
            },
            clearance: 1.0,
            obstacles: &[],
            goal_distance: Some(10.0 - x),
            target_seen: None,
            loss: None,
        }
    }

    fn detector() -> FailureDetector {
        FailureDetector::new(FailureThresholds::default(), 32).unwrap()
    }

    /// A detector with an 8 s goal time limit.
    fn eight_second_goals() -> FailureDetector {
        let thresholds = FailureThresholds {
            goal_time: 8.0,
            ..FailureThresholds::default()
        };
        FailureDetector::new(thresholds, 8).unwrap()
    }

    /// Feeds `samples`; the kind of the first failure, if any.
    fn run<'a>(
        d: &mut FailureDetector,
        samples: impl Iterator<Item = Sample<'a>>,
    ) -> Option<FailureKind> {
        for s in samples {
            if let Some(f) = d.observe(&s).unwrap() {
                return Some(f.kind);
            }
        }
        None
    }

    #[test]
    fn dithering_back_and_forth_is_no_progress_and_slow_progress_is_not() {
        // ±0.4 m around x = 2 at 0.5 m/s: never stationary (it leaves the 0.15 m disc every
        // ~0.3 s), never closer to the goal than at the start by 0.5 m.
        let mut d = FailureDetector::new(FailureThresholds::default(), 32).unwrap();
        let t = FailureThresholds::default();
        let swing =
            |i: usize| 2.0 + 0.4 * (i as f64 * DT * 0.5 / 0.4 * std::f64::consts::FRAC_PI_2).sin();
        let dither = (0..600).map(|i| sample(i, swing(i), 0.5));
        let mut kind = None;
        let mut at = 0.0;
        for s in dither {
            if let Some(f) = d.observe(&s).unwrap() {
                (kind, at) = (Some(f.kind), s.time);
                break;
            }
        }
        assert_eq!(kind, Some(FailureKind::NoProgress));
        assert!(at > t.progress_time && at < t.progress_time + 2.0, "{at}");
        // 0.1 m/s straight at the goal: 3 m per 30 s window.
        let mut d = FailureDetector::new(FailureThresholds::default(), 32).unwrap();
        let slow = (0..900).map(|i| sample(i, i as f64 * DT * 0.1, 0.1));
        assert_eq!(run(&mut d, slow), None);
    }

    #[test]
    fn a_clean_drive_reports_nothing() {
        let mut d = detector();
        // 9 m at 0.9 m/s in 10 s, then the goal is reached and the robot stands for 20 s.
        let drive = (0..100).map(|i| sample(i, i as f64 * 0.09, 0.9));
        let parked = (100..300).map(|i| Sample {
            goal_distance: None,
            target_seen: Some(true),
            ..sample(i, 9.0, 0.0)
        });
        assert_eq!(run(&mut d, drive.chain(parked)), None);
    }

    #[test]
    fn standing_still_with_a_goal_is_stationary_after_stall_time() {
        let mut d = detector();
        let drive = (0..20).map(|i| sample(i, i as f64 * 0.1, 1.0));
        // Creeping 1 cm per tick at 0.02 m/s: within stall_dist for a while, then not.
        let creep = (20..200).map(|i| sample(i, 2.0 + (i - 20) as f64 * 0.0005, 0.02));
        assert_eq!(
            run(&mut d, drive.chain(creep)),
            Some(FailureKind::Stationary)
        );
        let f = d.failure().unwrap();
        assert!(
            (f.context.still_for - 5.0).abs() < DT + 1e-9,
            "{}",
            f.summary()
        );
        assert_eq!(f.context.trajectory.len(), 32);
        let times: Vec<f64> = f.context.trajectory.iter().map(|t| t.time).collect();
        assert!(times.windows(2).all(|w| w[0] < w[1]), "oldest first");
        assert_eq!(f.context.tick.time, *times.last().unwrap());
    }

    #[test]
    fn an_attempt_starting_in_contact_may_get_clear_but_not_deeper() {
        let mut d = detector();
        // Starts 2 cm from a box, backs off to 0.3 m: no failure.
        let away = (0..20).map(|i| Sample {
            clearance: 0.02 + i as f64 * 0.015,
            ..sample(i, -(i as f64) * 0.015, -0.75)
        });
        assert_eq!(run(&mut d, away), None);
        // Starting at 2 cm and pushing in: a collision once 5 cm deeper.
        d.begin(Tunables::default());
        let deeper = (0..20).map(|i| Sample {
            clearance: 0.02 - i as f64 * 0.01,
            ..sample(i, i as f64 * 0.01, 0.5)
        });
        assert_eq!(run(&mut d, deeper), Some(FailureKind::Collision));
        assert!(d.failure().unwrap().context.clearance < -0.03);
        // Once clear, closing in again is judged as usual.
        d.begin(Tunables::default());
        let back = (0..40).map(|i| Sample {
            clearance: if i < 20 {
                0.3
            } else {
                0.3 - (i - 20) as f64 * 0.02
            },
            ..sample(i, i as f64 * 0.02, 1.0)
        });
        assert_eq!(run(&mut d, back), Some(FailureKind::Clearance));
    }

    #[test]
    fn dithering_back_and_forth_in_place_is_stationary() {
        let mut d = detector();
        let drive = (0..20).map(|i| sample(i, i as f64 * 0.1, 1.0));
        // ±0.1 m/s, never slower than 0.05 m/s for long, 2 cm either way of x = 2.
        let dither = (20..200).map(|i| {
            let phase = (i - 20) as f64 * 0.5;
            sample(i, 2.0 + 0.02 * phase.sin(), 0.1 * phase.cos())
        });
        assert_eq!(
            run(&mut d, drive.chain(dither)),
            Some(FailureKind::Stationary)
        );
    }

    #[test]
    fn a_fast_wobble_and_slow_progress_are_not_stationary() {
        let mut d = detector();
        let wobble = (0..100).map(|i| sample(i, 0.05 * (i % 2) as f64, 0.5));
        assert_eq!(run(&mut d, wobble), None, "fast wobble is motion");
        d.begin(Tunables::default());
        let slow = (0..300).map(|i| sample(i, i as f64 * 0.004, 0.04));
        // 0.04 m/s < stall_speed, but 0.15 m are covered every 3.75 s < stall_time.
        assert_eq!(run(&mut d, slow), None);
    }

    #[test]
    fn goal_not_reached_in_time_is_a_timeout() {
        let mut d = eight_second_goals();
        let circling = (0..200).map(|i| sample(i, (i as f64 * 0.1).sin(), 1.0));
        assert_eq!(run(&mut d, circling), Some(FailureKind::GoalTimeout));
        assert!(d.failure().unwrap().context.goal_elapsed > 8.0);
    }

    #[test]
    fn the_goal_clock_starts_when_the_goal_does() {
        let mut d = eight_second_goals();
        let idle = (0..200).map(|i| Sample {
            goal_distance: None,
            ..sample(i, 0.0, 0.0)
        });
        let drive = (200..270).map(|i| sample(i, (i - 200) as f64 * 0.1, 1.0));
        assert_eq!(run(&mut d, idle.chain(drive)), None);
    }

    #[test]
    fn missing_target_and_clearance_fire_with_context() {
        let mut d = detector();
        let points = [Vector2::new(5.0, 1.0), Vector2::new(1.2, 0.3)];
        let missing = Sample {
            target_seen: Some(false),
            obstacles: &points,
            ..sample(3, 1.0, 0.0)
        };
        assert_eq!(
            run(&mut d, [missing].into_iter()),
            Some(FailureKind::TargetMissing)
        );
        let ctx = &d.failure().unwrap().context;
        assert_eq!(ctx.nearest, vec![[1.2, 0.3], [5.0, 1.0]]);
        for (clearance, kind) in [
            (0.02, FailureKind::Clearance),
            (0.0, FailureKind::Collision),
        ] {
            d.begin(Tunables::default());
            let close = Sample {
                clearance,
                ..sample(1, 0.1, 1.0)
            };
            assert_eq!(
                run(&mut d, [sample(0, 0.0, 1.0), close].into_iter()),
                Some(kind)
            );
        }
    }

    #[test]
    fn after_a_failure_samples_are_ignored_until_begin() {
        let mut d = detector();
        let hit = Sample {
            clearance: -0.1,
            ..sample(1, 0.1, 1.0)
        };
        assert!(d.observe(&sample(0, 0.0, 1.0)).unwrap().is_none());
        assert!(d.observe(&hit).unwrap().is_some());
        assert!(d.observe(&sample(2, 0.2, 1.0)).unwrap().is_none());
        assert_eq!(d.failure().unwrap().kind, FailureKind::Collision);
        d.begin(Tunables::default());
        assert!(d.failure().is_none());
        assert!(d.observe(&sample(0, 0.0, 1.0)).unwrap().is_none());
    }

    #[test]
    fn bad_samples_and_thresholds_are_errors() {
        let mut d = detector();
        let nan = Sample {
            speed: f64::NAN,
            ..sample(0, 0.0, 1.0)
        };
        assert_eq!(
            d.observe(&nan).unwrap_err(),
            DetectorError::NonFinite("speed")
        );
        let nan_clearance = Sample {
            clearance: f64::NAN,
            ..sample(0, 0.0, 1.0)
        };
        assert!(d.observe(&nan_clearance).is_err());
        let open = Sample {
            clearance: f64::INFINITY,
            ..sample(1, 0.0, 1.0)
        };
        assert!(d.observe(&open).unwrap().is_none(), "nothing perceived");
        assert!(matches!(
            d.observe(&sample(0, 0.0, 1.0)),
            Err(DetectorError::TimeReversed { .. })
        ));
        let bad = FailureThresholds {
            stall_time: -1.0,
            ..FailureThresholds::default()
        };
        assert!(FailureDetector::new(bad, 4).is_err());
        assert_eq!(
            d.set_thresholds(bad),
            Err(DetectorError::Threshold("stall_time"))
        );
        assert_eq!(d.thresholds(), &FailureThresholds::default());
        assert!(FailureDetector::new(FailureThresholds::default(), 0).is_err());
    }

    #[test]
    fn thresholds_default_to_the_table() {
        let t = FailureThresholds::default();
        let ase = AseParams::default();
        assert_eq!((t.goal_time, t.stall_time), (ase.goal_time, ase.stall_time));
        assert_eq!(t.clear_min, crate::params::ParamId::ClearMin.spec().default);
    }
}
