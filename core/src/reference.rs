//! Reference generation: turns a global path and the current pose into the MPC's T
//! reference samples s*_h, v*_h.
//!
//! Two trackers share the projection:
//!
//! - [`PathTracker`] follows a polyline, forward. The pose is projected onto the path: the
//!   first time over the whole path, then forward from the last projection only (so a path
//!   that loops back near itself is not short-cut). Samples are spaced `v_ref·dt` along the
//!   path from the projection; their heading is the path tangent; the speed tapers to zero at
//!   the end of the path as `min(v_ref, √(2·a·remaining))`, so the robot stops on the goal.
//! - [`SegmentTracker`] follows a planned path of [`PathPoint`]s whose direction of travel
//!   changes at cusps (Hybrid-A*'s forward and reverse stretches). It tracks one stretch at a
//!   time, projecting only onto it (a later stretch that passes nearby is never jumped to);
//!   the samples carry the path's poses' heading (the robot's: in reverse it faces away from
//!   its motion) and a signed speed (−v_ref in reverse) tapering to zero at the stretch's end.
//!   Once the robot stands at the cusp — within [`CUSP_TOLERANCE`] of it along the path and
//!   slower than [`STOPPED_SPEED`] — the next stretch is tracked. The last stretch ends at the
//!   goal, with the goal heading.

use crate::hybrid_astar::{Direction, PathPoint};
use crate::kinematics::{Pose, wrap_angle};
use crate::mpc::RefPoint;
use nalgebra::Vector2;
use std::fmt;
use std::ops::Range;

/// How far ahead of the last projection the next one may jump [m].
const SEARCH_AHEAD: f64 = 3.0;

/// A stretch counts as driven when the projection is this close to its end [m].
pub const CUSP_TOLERANCE: f64 = 0.25;

/// The robot counts as stopped at a cusp below this speed [m/s].
pub const STOPPED_SPEED: f64 = 0.1;

/// The path cannot be followed.
#[derive(Clone, Debug, PartialEq)]
pub enum PathError {
    /// Fewer than two distinct points.
    TooShort,
    /// A coordinate is NaN or infinite (index of the point).
    NonFinite(usize),
}

impl fmt::Display for PathError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PathError::TooShort => write!(f, "path needs at least two distinct points"),
            PathError::NonFinite(i) => write!(f, "path point {i} is not finite"),
        }
    }
}

impl std::error::Error for PathError {}

/// Points of a path and the arc length at each: what the trackers project onto.
#[derive(Clone, Debug)]
struct Polyline {
    points: Vec<Vector2<f64>>,
    /// Arc length at each point [m].
    arc: Vec<f64>,
}

impl Polyline {
    fn with_capacity(n: usize) -> Self {
        Polyline {
            points: Vec::with_capacity(n),
            arc: Vec::with_capacity(n),
        }
    }

    /// Appends `p` (the `i`-th input point) unless it repeats the last point; returns
    /// whether it was appended.
    fn push(&mut self, p: Vector2<f64>, i: usize) -> Result<bool, PathError> {
        if !(p.x.is_finite() && p.y.is_finite()) {
            return Err(PathError::NonFinite(i));
        }
        let Some(last) = self.points.last() else {
            self.points.push(p);
            self.arc.push(0.0);
            return Ok(true);
        };
        let step = (p - last).norm();
        if step <= 1e-9 {
            return Ok(false);
        }
        self.arc.push(self.length() + step);
        self.points.push(p);
        Ok(true)
    }

    /// Total length [m].
    fn length(&self) -> f64 {
        self.arc.last().copied().unwrap_or(0.0)
    }

    /// Last point [m] (a polyline holds at least two: the trackers refuse shorter paths).
    fn end(&self) -> Vector2<f64> {
        self.points[self.points.len() - 1]
    }

    /// Arc length of the point of the pieces `pieces` (piece i joins points i and i + 1)
    /// nearest to `p`, at or after `from` and starting at most `ahead` metres after it.
    fn project(&self, p: Vector2<f64>, pieces: Range<usize>, from: f64, ahead: f64) -> f64 {
        let first = self.piece_at(from, pieces.clone());
        let mut best = (f64::INFINITY, from);
        for i in first..pieces.end {
            if self.arc[i] > from + ahead {
                break;
            }
            let (a, b) = (self.points[i], self.points[i + 1]);
            let len = self.arc[i + 1] - self.arc[i];
            let t = ((p - a).dot(&(b - a)) / (len * len)).clamp(0.0, 1.0);
            let distance = (a + (b - a) * t - p).norm();
            let at = self.arc[i] + t * len;
            if distance < best.0 && at >= from {
                best = (distance, at);
            }
        }
        best.1
    }

    /// Index of the piece among `pieces` containing arc length `at`.
    fn piece_at(&self, at: f64, pieces: Range<usize>) -> usize {
        let i = self.arc.partition_point(|&s| s <= at);
        i.saturating_sub(1).clamp(pieces.start, pieces.end - 1)
    }

    /// Piece index and fraction along it at arc length `at`, within `pieces`.
    fn locate(&self, at: f64, pieces: Range<usize>) -> (usize, f64) {
        let i = self.piece_at(at, pieces);
        let t = (at - self.arc[i]) / (self.arc[i + 1] - self.arc[i]);
        (i, t.clamp(0.0, 1.0))
    }

    /// Point at fraction `t` of piece `i`.
    fn point(&self, i: usize, t: f64) -> Vector2<f64> {
        self.points[i] + (self.points[i + 1] - self.points[i]) * t
    }

    /// Tangent heading of piece `i` [rad].
    fn tangent(&self, i: usize) -> f64 {
        let d = self.points[i + 1] - self.points[i];
        d.y.atan2(d.x)
    }

    /// All pieces.
    fn pieces(&self) -> Range<usize> {
        0..self.points.len() - 1
    }
}

/// Speed at arc length `at` of a stretch ending at `end` [m]: `v_ref` [m/s] tapering at
/// `decel` [m/s²] to stop there.
fn tapered(v_ref: f64, decel: f64, at: f64, end: f64) -> f64 {
    v_ref.min((2.0 * decel * (end - at)).max(0.0).sqrt())
}

/// Follows one global path; build once per path (allocates then), query every tick (no
/// allocation).
#[derive(Clone, Debug)]
pub struct PathTracker {
    line: Polyline,
    /// Arc length of the last projection [m].
    progress: f64,
    /// Whether a projection has been made (the first one searches the whole path).
    tracking: bool,
}

impl PathTracker {
    /// Tracker for a polyline in the world frame [m]; repeated points are dropped.
    pub fn new(path: &[Vector2<f64>]) -> Result<Self, PathError> {
        let mut line = Polyline::with_capacity(path.len());
        for (i, p) in path.iter().enumerate() {
            line.push(*p, i)?;
        }
        if line.points.len() < 2 {
            return Err(PathError::TooShort);
        }
        Ok(PathTracker {
            line,
            progress: 0.0,
            tracking: false,
        })
    }

    /// Total path length [m].
    pub fn length(&self) -> f64 {
        self.line.length()
    }

    /// Path length left after the last projection [m].
    pub fn remaining(&self) -> f64 {
        self.length() - self.progress
    }

    /// End point of the path.
    pub fn end(&self) -> Vector2<f64> {
        self.line.end()
    }

    /// Projects `pose` onto the path and writes `out.len()` reference samples spaced
    /// `v_ref·dt` [m/s·s] ahead, with speed tapering at deceleration `decel` [m/s²].
    pub fn reference(&mut self, pose: Pose, v_ref: f64, decel: f64, dt: f64, out: &mut [RefPoint]) {
        let ahead = if self.tracking {
            SEARCH_AHEAD
        } else {
            f64::INFINITY
        };
        let position = Vector2::new(pose.x, pose.y);
        let pieces = self.line.pieces();
        self.progress = self
            .line
            .project(position, pieces.clone(), self.progress, ahead);
        self.tracking = true;
        let total = self.length();
        for (h, r) in out.iter_mut().enumerate() {
            let at = (self.progress + v_ref.abs() * dt * (h + 1) as f64).min(total);
            let (i, t) = self.line.locate(at, pieces.clone());
            let p = self.line.point(i, t);
            *r = RefPoint {
                pose: Pose::new(p.x, p.y, self.line.tangent(i)),
                v: tapered(v_ref, decel, at, total),
            };
        }
    }
}

/// One stretch of constant direction of a [`SegmentTracker`]'s path.
#[derive(Clone, Copy, Debug)]
struct Stretch {
    /// Its pieces (piece i joins points i and i + 1).
    pieces: (usize, usize),
    /// +1 forward, −1 in reverse.
    sign: f64,
}

impl Stretch {
    fn pieces(self) -> Range<usize> {
        self.pieces.0..self.pieces.1
    }
}

/// Follows a planned path with forward and reverse stretches (see the module
/// documentation); build once per path (allocates then), query every tick (no allocation).
#[derive(Clone, Debug)]
pub struct SegmentTracker {
    line: Polyline,
    /// The robot's heading at each point [rad], continuous along the path.
    headings: Vec<f64>,
    stretches: Vec<Stretch>,
    /// The stretch being tracked.
    current: usize,
    /// Arc length of the last projection [m].
    progress: f64,
    /// Whether a projection has been made (the first one searches the whole first stretch).
    tracking: bool,
}

impl SegmentTracker {
    /// Tracker for `path` (world frame [m, rad]), split at its cusps
    /// (as [`segments`](crate::hybrid_astar::segments) splits it). Points repeating the last position only update its heading (a turn in
    /// place); stretches of no length are dropped.
    pub fn new(path: &[PathPoint]) -> Result<Self, PathError> {
        let mut tracker = SegmentTracker {
            line: Polyline::with_capacity(path.len()),
            headings: Vec::with_capacity(path.len()),
            stretches: Vec::new(),
            current: 0,
            progress: 0.0,
            tracking: false,
        };
        let mut open: Option<(usize, Direction)> = None;
        for (i, p) in path.iter().enumerate() {
            if i > 0 && open.is_none_or(|(_, d)| d != p.direction) {
                tracker.close(open);
                open = Some((tracker.line.points.len() - 1, p.direction));
            }
            tracker.push(p.pose, i)?;
        }
        tracker.close(open);
        if tracker.stretches.is_empty() {
            return Err(PathError::TooShort);
        }
        Ok(tracker)
    }

    /// Ends the stretch `open` (its first point and direction) at the last point: dropped
    /// when of no length, merged into the previous one when of its direction.
    fn close(&mut self, open: Option<(usize, Direction)>) {
        let Some((first, direction)) = open else {
            return;
        };
        let last = self.line.points.len() - 1;
        if last == first {
            return;
        }
        let sign = if direction == Direction::Reverse {
            -1.0
        } else {
            1.0
        };
        match self.stretches.last_mut() {
            Some(previous) if previous.sign == sign => previous.pieces.1 = last,
            _ => self.stretches.push(Stretch {
                pieces: (first, last),
                sign,
            }),
        }
    }

    /// Appends the `i`-th point's pose; one repeating the last position replaces its heading.
    fn push(&mut self, pose: Pose, i: usize) -> Result<(), PathError> {
        if !pose.theta.is_finite() {
            return Err(PathError::NonFinite(i));
        }
        if self.line.push(Vector2::new(pose.x, pose.y), i)? {
            self.headings.push(pose.theta);
        } else if let Some(last) = self.headings.last_mut() {
            *last = pose.theta;
        }
        Ok(())
    }

    /// Total path length, all stretches [m].
    pub fn length(&self) -> f64 {
        self.line.length()
    }

    /// Path length left after the last projection, all stretches [m].
    pub fn remaining(&self) -> f64 {
        self.length() - self.progress
    }

    /// End point of the path (the goal).
    pub fn end(&self) -> Vector2<f64> {
        self.line.end()
    }

    /// Number of stretches of constant direction.
    pub fn stretch_count(&self) -> usize {
        self.stretches.len()
    }

    /// Index of the stretch being tracked (0 first).
    pub fn stretch(&self) -> usize {
        self.current
    }

    /// Whether the stretch being tracked is the last (the one ending at the goal).
    pub fn on_last_stretch(&self) -> bool {
        self.current + 1 == self.stretches.len()
    }

    /// Direction of the stretch being tracked.
    pub fn direction(&self) -> Direction {
        if self.stretches[self.current].sign < 0.0 {
            Direction::Reverse
        } else {
            Direction::Forward
        }
    }

    /// Projects `pose` (driving at `speed` [m/s]) onto the current stretch — moving on to
    /// the next one when the robot stands at the cusp — and writes `out.len()` reference
    /// samples spaced `|v_ref|·dt` [m/s·s] ahead along the stretch, at speed ±`|v_ref|` (−
    /// in reverse) tapering at deceleration `decel` [m/s²] to 0 at its end.
    pub fn reference(
        &mut self,
        pose: Pose,
        speed: f64,
        v_ref: f64,
        decel: f64,
        dt: f64,
        out: &mut [RefPoint],
    ) {
        let position = Vector2::new(pose.x, pose.y);
        self.project(position);
        let end = self.stretch_end();
        let at_cusp = end - self.progress <= CUSP_TOLERANCE && speed.abs() < STOPPED_SPEED;
        if at_cusp && !self.on_last_stretch() {
            self.current += 1;
            self.progress = end;
            self.project(position);
        }
        let stretch = self.stretches[self.current];
        let end = self.stretch_end();
        for (h, r) in out.iter_mut().enumerate() {
            let at = (self.progress + v_ref.abs() * dt * (h + 1) as f64).min(end);
            let (i, t) = self.line.locate(at, stretch.pieces());
            let p = self.line.point(i, t);
            let turn = wrap_angle(self.headings[i + 1] - self.headings[i]);
            let heading = wrap_angle(self.headings[i] + turn * t);
            *r = RefPoint {
                pose: Pose::new(p.x, p.y, heading),
                v: stretch.sign * tapered(v_ref.abs(), decel, at, end),
            };
        }
    }

    /// Moves the projection along the current stretch to the point nearest `position`
    /// (searching the whole first stretch the first time, else [`SEARCH_AHEAD`] metres
    /// ahead of the last projection or the cusp).
    fn project(&mut self, position: Vector2<f64>) {
        let pieces = self.stretches[self.current].pieces();
        let from = self.line.arc[pieces.start].max(self.progress);
        let ahead = if self.tracking {
            SEARCH_AHEAD
        } else {
            f64::INFINITY
        };
        self.progress = self.line.project(position, pieces, from, ahead);
        self.tracking = true;
    }

    /// The point `back` [m] behind the path's point `ahead` [m] on from the last projection
    /// (at most the current stretch's end), along the robot's heading there: the path's line
    /// where it leads next, extended back past the robot. A robot backing up before a retry
    /// rejoins that line; a path replanned from where the robot stalled starts at its stalled
    /// heading, so the line is taken where the path has left that heading behind.
    pub fn line_behind(&self, ahead: f64, back: f64) -> Vector2<f64> {
        let pieces = self.stretches[self.current].pieces();
        let (i, t) = self
            .line
            .locate((self.progress + ahead).min(self.stretch_end()), pieces);
        let turn = wrap_angle(self.headings[i + 1] - self.headings[i]);
        let (s, c) = (self.headings[i] + turn * t).sin_cos();
        self.line.point(i, t) - Vector2::new(c, s) * back
    }

    /// Arc length at the end of the current stretch [m].
    fn stretch_end(&self) -> f64 {
        self.line.arc[self.stretches[self.current].pieces.1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn l_path() -> PathTracker {
        let pts = [
            Vector2::new(0.0, 0.0),
            Vector2::new(4.0, 0.0),
            Vector2::new(4.0, 0.0),
            Vector2::new(4.0, 3.0),
        ];
        PathTracker::new(&pts).unwrap()
    }

    #[test]
    fn samples_are_spaced_along_the_path_with_tangent_headings() {
        let mut tracker = l_path();
        assert_eq!(tracker.length(), 7.0);
        let mut out = [RefPoint::default(); 10];
        tracker.reference(Pose::new(3.0, 0.2, 0.0), 1.0, 100.0, 0.2, &mut out);
        assert!((out[0].pose.x - 3.2).abs() < 1e-12 && out[0].pose.y.abs() < 1e-12);
        assert_eq!(out[0].pose.theta, 0.0);
        // 3.0 + 1.0 m along = 4.0 (corner), then up the second leg.
        assert!((out[9].pose.x - 4.0).abs() < 1e-12 && (out[9].pose.y - 1.0).abs() < 1e-12);
        assert!((out[9].pose.theta - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!(out.iter().all(|r| r.v == 1.0));
    }

    #[test]
    fn speed_tapers_to_zero_at_the_end() {
        let mut tracker = l_path();
        let mut out = [RefPoint::default(); 10];
        tracker.reference(Pose::new(4.0, 2.5, 1.57), 1.0, 0.5, 0.1, &mut out);
        assert!((tracker.remaining() - 0.5).abs() < 1e-12);
        assert!(out[0].v < 1.0 && out[0].v > 0.0);
        assert_eq!(out[9].v, 0.0);
        assert_eq!(out[9].pose.y, 3.0);
    }

    #[test]
    fn projection_never_moves_backwards() {
        let mut tracker = l_path();
        let mut out = [RefPoint::default(); 1];
        tracker.reference(Pose::new(4.0, 1.0, 0.0), 1.0, 1.0, 0.1, &mut out);
        let progress = 7.0 - tracker.remaining();
        tracker.reference(Pose::new(0.5, 0.0, 0.0), 1.0, 1.0, 0.1, &mut out);
        assert!(7.0 - tracker.remaining() >= progress);
    }

    #[test]
    fn rejects_degenerate_paths() {
        let p = Vector2::new(1.0, 1.0);
        assert_eq!(PathTracker::new(&[p, p]).unwrap_err(), PathError::TooShort);
        let bad = Vector2::new(f64::NAN, 0.0);
        assert_eq!(
            PathTracker::new(&[p, bad]).unwrap_err(),
            PathError::NonFinite(1)
        );
    }

    /// Forward from (0, 0) to (3, 0) facing +x, then in reverse to (0, 0.3) still facing
    /// about +x (away from the motion): the reverse stretch passes 0.2 m from the first.
    fn forward_then_reverse() -> Vec<PathPoint> {
        let point = |x: f64, y: f64, theta: f64, direction| PathPoint {
            pose: Pose::new(x, y, theta),
            direction,
        };
        let facing = wrap_angle(0.3f64.atan2(-3.0) + std::f64::consts::PI);
        let mut path: Vec<_> = (0..=30)
            .map(|i| point(0.1 * f64::from(i), 0.0, 0.0, Direction::Forward))
            .collect();
        path.extend((1..=30).map(|i| {
            let s = f64::from(i) / 30.0;
            point(3.0 - 3.0 * s, 0.3 * s, facing, Direction::Reverse)
        }));
        path
    }

    #[test]
    fn forward_then_reverse_references_carry_sign_heading_and_taper() {
        let mut tracker = SegmentTracker::new(&forward_then_reverse()).unwrap();
        assert_eq!(tracker.stretch_count(), 2);
        assert!((tracker.length() - (3.0 + 3.0f64.hypot(0.3))).abs() < 1e-9);
        let mut out = [RefPoint::default(); 10];
        tracker.reference(Pose::new(1.0, 0.0, 0.0), 0.8, 0.8, 0.5, 0.1, &mut out);
        assert_eq!(tracker.direction(), Direction::Forward);
        assert!(
            out.iter().all(|r| r.v == 0.8 && r.pose.theta == 0.0),
            "{out:?}"
        );
        assert!((out[9].pose.x - 1.8).abs() < 1e-9);
        // Near the cusp, still moving: tapering to a stop on it, never reversing yet.
        tracker.reference(Pose::new(2.8, 0.0, 0.0), 0.3, 0.8, 0.5, 0.1, &mut out);
        assert_eq!(tracker.stretch(), 0);
        assert!(out[0].v > 0.0 && out[0].v < 0.8, "{out:?}");
        assert!(out.windows(2).all(|w| w[1].v <= w[0].v));
        assert_eq!((out[9].v, out[9].pose.x, out[9].pose.y), (0.0, 3.0, 0.0));
        // Stopped at the cusp: the reverse stretch, at −v_ref, facing away from the motion.
        tracker.reference(Pose::new(2.9, 0.01, 0.0), 0.02, 0.8, 0.5, 0.1, &mut out);
        assert_eq!(tracker.direction(), Direction::Reverse);
        let facing = 0.3f64.atan2(-3.0) + std::f64::consts::PI;
        for r in &out {
            assert_eq!(r.v, -0.8);
            assert!((wrap_angle(r.pose.theta - facing)).abs() < 1e-9, "{r:?}");
        }
        assert!(out[0].pose.x < 2.9 && out[9].pose.x < out[0].pose.x);
        // The goal: the end of the reverse stretch, tapering to 0 there.
        tracker.reference(Pose::new(0.3, 0.27, facing), -0.3, 0.8, 0.5, 0.1, &mut out);
        assert!(out[0].v < 0.0 && out[0].v > -0.8, "{out:?}");
        assert_eq!(out[9].v, 0.0);
        assert!(out[9].pose.x.abs() < 1e-9 && (out[9].pose.y - 0.3).abs() < 1e-9);
        assert!(tracker.on_last_stretch() && tracker.remaining() < 0.31);
    }

    #[test]
    fn the_line_behind_extends_the_path_where_it_leads() {
        let mut tracker = SegmentTracker::new(&forward_then_reverse()).unwrap();
        let mut out = [RefPoint::default(); 10];
        tracker.reference(Pose::new(1.0, 0.05, 0.0), 0.8, 0.8, 0.5, 0.1, &mut out);
        let near = |p: Vector2<f64>, x: f64, y: f64| (p.x - x).abs() + (p.y - y).abs() < 1e-9;
        assert!(near(tracker.line_behind(1.0, 3.0), -1.0, 0.0));
        // Ahead is clamped at the cusp; back may pass the path's start.
        assert!(near(tracker.line_behind(9.0, 4.0), -1.0, 0.0));
        // On the reverse stretch the robot faces away from the motion: "behind" is along
        // the motion, ahead of the reverse's start point.
        tracker.reference(Pose::new(2.9, 0.01, 0.0), 0.0, 0.8, 0.5, 0.1, &mut out);
        assert_eq!(tracker.direction(), Direction::Reverse);
        let facing = 0.3f64.atan2(-3.0) + std::f64::consts::PI;
        let p = tracker.line_behind(0.0, 1.0);
        let from_cusp = (p - Vector2::new(3.0, 0.0)).norm();
        let away = wrap_angle(p.y.atan2(p.x - 3.0) - facing - std::f64::consts::PI);
        assert!(away.abs() < 0.05, "{p:?}");
        assert!((from_cusp - 1.1).abs() < 0.15, "{p:?}");
    }

    #[test]
    fn the_next_stretch_starts_only_when_stopped_at_the_cusp() {
        let mut tracker = SegmentTracker::new(&forward_then_reverse()).unwrap();
        let total = tracker.length();
        let mut out = [RefPoint::default(); 5];
        // Stopped mid-stretch (an obstacle, a stall): still forward.
        tracker.reference(Pose::new(1.0, 0.0, 0.0), 0.0, 0.8, 0.5, 0.1, &mut out);
        assert_eq!(tracker.stretch(), 0);
        assert!(
            (tracker.remaining() - (total - 1.0)).abs() < 1e-9,
            "counts both"
        );
        // Stopped short of the cusp, beyond the tolerance: forward.
        let short = 3.0 - CUSP_TOLERANCE - 0.05;
        tracker.reference(Pose::new(short, 0.0, 0.0), 0.0, 0.8, 0.5, 0.1, &mut out);
        assert_eq!(tracker.stretch(), 0);
        // At the cusp but still rolling: forward, to stop on it.
        tracker.reference(Pose::new(2.9, 0.0, 0.0), 0.2, 0.8, 0.5, 0.1, &mut out);
        assert_eq!(tracker.stretch(), 0);
        // Stopped within the tolerance: reverse.
        let near = 3.0 - CUSP_TOLERANCE + 0.05;
        tracker.reference(Pose::new(near, 0.0, 0.0), 0.0, 0.8, 0.5, 0.1, &mut out);
        assert_eq!(tracker.stretch(), 1);
        assert!(out.iter().all(|r| r.v < 0.0));
        assert!(tracker.remaining() < total - 3.0 + 1e-9);
    }

    #[test]
    fn projection_stays_on_its_stretch_when_a_later_one_passes_nearby() {
        let mut tracker = SegmentTracker::new(&forward_then_reverse()).unwrap();
        let mut out = [RefPoint::default(); 5];
        // (1, 0.2) lies on the reverse stretch, 0.2 m off the forward one.
        tracker.reference(Pose::new(1.0, 0.2, 0.0), 0.0, 0.8, 0.5, 0.1, &mut out);
        assert_eq!(tracker.stretch(), 0);
        assert!((tracker.length() - tracker.remaining() - 1.0).abs() < 1e-9);
        assert!(out.iter().all(|r| r.v > 0.0 && r.pose.y == 0.0), "{out:?}");
        // Drifted further towards it while tracking: still the forward stretch.
        tracker.reference(Pose::new(1.5, 0.16, 0.0), 0.5, 0.8, 0.5, 0.1, &mut out);
        assert_eq!(tracker.stretch(), 0);
        assert!((tracker.length() - tracker.remaining() - 1.5).abs() < 1e-9);
    }

    #[test]
    fn the_last_stretch_ends_at_the_goal_heading() {
        // Straight to (2, 0), then a turn in place to face +y (a repeated position).
        let mut path: Vec<_> = (0..=20)
            .map(|i| PathPoint {
                pose: Pose::new(0.1 * f64::from(i), 0.0, 0.0),
                direction: Direction::Forward,
            })
            .collect();
        path.push(PathPoint {
            pose: Pose::new(2.0, 0.0, std::f64::consts::FRAC_PI_2),
            direction: Direction::Forward,
        });
        let mut tracker = SegmentTracker::new(&path).unwrap();
        assert_eq!(tracker.stretch_count(), 1);
        assert_eq!(tracker.end(), Vector2::new(2.0, 0.0));
        let mut out = [RefPoint::default(); 10];
        tracker.reference(Pose::new(1.5, 0.0, 0.0), 0.5, 0.8, 0.5, 0.1, &mut out);
        let last = out[9];
        assert_eq!((last.pose.x, last.v), (2.0, 0.0));
        assert!((last.pose.theta - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    }

    #[test]
    fn segment_tracker_rejects_degenerate_paths() {
        let at = |x: f64, theta: f64| PathPoint {
            pose: Pose::new(x, 0.0, theta),
            direction: Direction::Reverse,
        };
        let e = SegmentTracker::new(&[at(1.0, 0.0), at(1.0, 1.0)]).unwrap_err();
        assert_eq!(e, PathError::TooShort);
        let e = SegmentTracker::new(&[at(1.0, 0.0), at(2.0, f64::NAN)]).unwrap_err();
        assert_eq!(e, PathError::NonFinite(1));
        assert_eq!(SegmentTracker::new(&[]).unwrap_err(), PathError::TooShort);
    }
}
