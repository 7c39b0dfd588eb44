//! Reference generation: turns a global path (polyline) and the current pose into the MPC's T
//! reference samples s*_h, v*_h.
//!
//! The pose is projected onto the path: the first time over the whole path, then forward from
//! the last projection only (so a path that loops back near itself is not short-cut). Samples are spaced `v_ref·dt` along the
//! path from the projection; their heading is the path tangent; the speed tapers to zero at
//! the end of the path as `min(v_ref, √(2·a·remaining))`, so the robot stops on the goal.

use crate::kinematics::Pose;
use crate::mpc::RefPoint;
use nalgebra::Vector2;
use std::fmt;

/// How far ahead of the last projection the next one may jump [m].
const SEARCH_AHEAD: f64 = 3.0;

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

/// Follows one global path; build once per path (allocates then), query every tick (no
/// allocation).
#[derive(Clone, Debug)]
pub struct PathTracker {
    points: Vec<Vector2<f64>>,
    /// Arc length at each point [m].
    arc: Vec<f64>,
    /// Arc length of the last projection [m].
    progress: f64,
    /// Whether a projection has been made (the first one searches the whole path).
    tracking: bool,
}

impl PathTracker {
    /// Tracker for a polyline in the world frame [m]; repeated points are dropped.
    pub fn new(path: &[Vector2<f64>]) -> Result<Self, PathError> {
        let mut points: Vec<Vector2<f64>> = Vec::with_capacity(path.len());
        for (i, p) in path.iter().enumerate() {
            if !(p.x.is_finite() && p.y.is_finite()) {
                return Err(PathError::NonFinite(i));
            }
            if points.last().is_none_or(|q| (p - q).norm() > 1e-9) {
                points.push(*p);
            }
        }
        if points.len() < 2 {
            return Err(PathError::TooShort);
        }
        let mut arc = Vec::with_capacity(points.len());
        arc.push(0.0);
        for w in points.windows(2) {
            let last = arc[arc.len() - 1];
            arc.push(last + (w[1] - w[0]).norm());
        }
        Ok(PathTracker {
            points,
            arc,
            progress: 0.0,
            tracking: false,
        })
    }

    /// Total path length [m].
    pub fn length(&self) -> f64 {
        self.arc[self.arc.len() - 1]
    }

    /// Path length left after the last projection [m].
    pub fn remaining(&self) -> f64 {
        self.length() - self.progress
    }

    /// End point of the path.
    pub fn end(&self) -> Vector2<f64> {
        self.points[self.points.len() - 1]
    }

    /// Projects `pose` onto the path and writes `out.len()` reference samples spaced
    /// `v_ref·dt` [m/s·s] ahead, with speed tapering at deceleration `decel` [m/s²].
    pub fn reference(&mut self, pose: Pose, v_ref: f64, decel: f64, dt: f64, out: &mut [RefPoint]) {
        self.progress = self.project(Vector2::new(pose.x, pose.y));
        self.tracking = true;
        let total = self.length();
        for (h, r) in out.iter_mut().enumerate() {
            let at = (self.progress + v_ref.abs() * dt * (h + 1) as f64).min(total);
            let (position, heading) = self.sample(at);
            let v = v_ref.min((2.0 * decel * (total - at)).max(0.0).sqrt());
            *r = RefPoint {
                pose: Pose::new(position.x, position.y, heading),
                v,
            };
        }
    }

    /// Arc length of the point of the path nearest to p, searching from the last projection
    /// to `SEARCH_AHEAD` metres ahead of it (the whole path the first time).
    fn project(&self, p: Vector2<f64>) -> f64 {
        let first = self.segment_at(self.progress);
        let horizon = if self.tracking {
            self.progress + SEARCH_AHEAD
        } else {
            f64::INFINITY
        };
        let mut best = (f64::INFINITY, self.progress);
        for i in first..self.points.len() - 1 {
            if self.arc[i] > horizon {
                break;
            }
            let (a, b) = (self.points[i], self.points[i + 1]);
            let len = self.arc[i + 1] - self.arc[i];
            let t = ((p - a).dot(&(b - a)) / (len * len)).clamp(0.0, 1.0);
            let distance = (a + (b - a) * t - p).norm();
            let at = self.arc[i] + t * len;
            if distance < best.0 && at >= self.progress {
                best = (distance, at);
            }
        }
        best.1
    }

    /// Index of the segment containing arc length `at`.
    fn segment_at(&self, at: f64) -> usize {
        let i = self.arc.partition_point(|&s| s <= at);
        i.saturating_sub(1).min(self.points.len() - 2)
    }

    /// Point and tangent heading at arc length `at`.
    fn sample(&self, at: f64) -> (Vector2<f64>, f64) {
        let i = self.segment_at(at);
        let (a, b) = (self.points[i], self.points[i + 1]);
        let t = ((at - self.arc[i]) / (self.arc[i + 1] - self.arc[i])).clamp(0.0, 1.0);
        let d = b - a;
        (a + d * t, d.y.atan2(d.x))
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
}
