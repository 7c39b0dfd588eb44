//! Detours: when the reference runs through an obstacle, the MPC tracks a reference shifted
//! sideways far enough for the footprint to pass, instead of stalling in front of it.
//!
//! Why: the clearance constraint is linearised around a plan that follows the reference. In
//! front of an obstacle the nearest points lie on its face ahead, whose distance grows only
//! when the robot backs off; a sideways move gains nothing until the footprint's side has
//! cleared the obstacle's edge. A QP sees no reason to leave the reference and the robot
//! stops for good before an overlap of a few centimetres. A global replan would route round
//! the obstacle, but only once it is mapped and only at the next replanning.
//!
//! How, on the reference window (the horizon and the look-ahead beyond it):
//! 1. A sample whose footprint keeps less than d_min from a point is *blocked*. Consecutive
//!    blocked samples form a group: one obstacle (or a cluster) to pass.
//! 2. For each blocked sample and side, the free gap of lateral offsets at which the
//!    footprint's bounding box, grown by d_min + [`MARGIN`], holds no point, found by sweeping
//!    the offsets each point blocks. The sweep may leave the obstacles the sample stands in
//!    but never jumps another: no passing on the far side of a wall. The sample's offset is
//!    the gap's near end moved towards its middle by up to [`CENTRING`].
//! 3. Each group passes on the side whose largest offset is smaller (the first group keeps
//!    last tick's side unless the other needs less than half: no flip-flopping).
//! 4. Each sample's offset is reached by an S-shaped ramp (smoothstep: level where it starts
//!    and where it arrives, so a car is straight again beside the obstacle) of a mean slope
//!    from [`SLOPES`], gentlest first: a gentle ramp turns a long footprint less. The profile
//!    is the largest left ramp minus the largest right one, so a slalom changes sides
//!    smoothly. The first slope whose shifted samples all keep d_min is taken.
//! 5. Each sample moves by its offset, its heading turned along the ramp.
//!
//! When no group can be passed the reference is left as it is: the robot stops before the
//! obstacle and failure detection (ASE, then the global layer) takes over. The exact
//! footprint is the MPC's business (its clearance constraint); the detour only has to lead
//! it to the side where there is room. Allocation-free after construction; when nothing is
//! in the way the cost is one clearance test per sample.

use super::RefPoint;
use crate::footprint::Footprint;
use crate::kinematics::Pose;
use nalgebra::Vector2;

/// Largest lateral offset considered [m].
const MAX_OFFSET: f64 = 1.5;
/// Mean ramp slopes tried, gentlest first: metres sideways per metre along the reference (an
/// S-shaped ramp is steepest, 1.5 times this, half-way: 13°, 24° and 42°).
const SLOPES: [f64; 3] = [0.3, 0.15, 0.6];
/// Clearance above d_min the offsets aim at [m].
const MARGIN: f64 = 0.05;
/// How far past the smallest clearing offset a detour may move towards the middle of the
/// free gap [m]: room for the heading swings of a car that turns back onto the reference.
const CENTRING: f64 = 0.15;
/// How much smaller the other side's offset must be for the first group to switch to it.
const SWITCH_RATIO: f64 = 0.5;

/// Which side of the reference a detour passes on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// Left of the reference heading (+ lateral).
    Left,
    /// Right of it.
    Right,
}

impl Side {
    fn index(self) -> usize {
        self as usize
    }

    fn sign(self) -> f64 {
        match self {
            Side::Left => 1.0,
            Side::Right => -1.0,
        }
    }
}

/// The footprint's bounding box in the body frame [m].
#[derive(Clone, Copy, Debug)]
struct Extent {
    rear: f64,
    front: f64,
    right: f64,
    left: f64,
}

impl Extent {
    fn of(footprint: &Footprint) -> Self {
        footprint.vertices().iter().fold(
            Extent {
                rear: f64::MAX,
                front: f64::MIN,
                right: f64::MAX,
                left: f64::MIN,
            },
            |e, v| Extent {
                rear: e.rear.min(v.x),
                front: e.front.max(v.x),
                right: e.right.min(v.y),
                left: e.left.max(v.y),
            },
        )
    }
}

/// Buffers of the detour search, sized for the longest reference window.
pub struct Detour {
    arc: Vec<f64>,
    /// Offset magnitude each sample needs on each side (0: clear; NaN: none works).
    need: [Vec<f64>; 2],
    /// Side each sample's group passes on (`None`: the sample is clear).
    side: Vec<Option<Side>>,
    profile: Vec<f64>,
    last: Option<Side>,
}

impl Detour {
    /// Buffers for windows of up to `capacity` samples.
    pub fn new(capacity: usize) -> Self {
        Detour {
            arc: vec![0.0; capacity],
            need: [vec![0.0; capacity], vec![0.0; capacity]],
            side: vec![None; capacity],
            profile: vec![0.0; capacity],
            last: None,
        }
    }

    /// Forgets the side taken last.
    pub fn reset(&mut self) {
        self.last = None;
    }

    /// Shifts `window` in place round the obstacles `points` when a sample's footprint keeps
    /// less than `d_min` [m] from one. Returns the signed largest offset applied [m] (+ left,
    /// 0 when the window is left as it is).
    pub fn apply(
        &mut self,
        footprint: &Footprint,
        window: &mut [RefPoint],
        points: &[Vector2<f64>],
        d_min: f64,
    ) -> f64 {
        let n = window.len().min(self.arc.len());
        let window = &mut window[..n];
        let mut blocked = false;
        for (k, r) in window.iter().enumerate() {
            let clear = is_clear(footprint, r.pose, points, d_min);
            self.side[k] = if clear { None } else { Some(Side::Left) };
            blocked |= !clear;
        }
        if !blocked {
            self.last = None;
            return 0.0;
        }
        self.measure_arc(window);
        self.measure_needs(footprint, window, points, d_min);
        if !self.choose_sides(n) {
            self.last = None;
            return 0.0;
        }
        let Some(slope) = SLOPES
            .into_iter()
            .find(|&slope| self.fits(footprint, window, points, d_min, slope))
        else {
            self.last = None;
            return 0.0;
        };
        self.build_profile(n, slope);
        self.last = self.side[..n].iter().flatten().next().copied();
        let mut largest = 0.0f64;
        for k in 0..n {
            if self.profile[k].abs() > largest.abs() {
                largest = self.profile[k];
            }
        }
        for k in 0..n {
            window[k].pose = self.shifted(window, k);
        }
        largest
    }

    /// Arc length of each sample from the first [m].
    fn measure_arc(&mut self, window: &[RefPoint]) {
        self.arc[0] = 0.0;
        for k in 1..window.len() {
            let (a, b) = (window[k - 1].pose, window[k].pose);
            self.arc[k] = self.arc[k - 1] + (b.x - a.x).hypot(b.y - a.y);
        }
    }

    /// The offset each blocked sample needs on each side (NaN where none works).
    fn measure_needs(
        &mut self,
        footprint: &Footprint,
        window: &[RefPoint],
        points: &[Vector2<f64>],
        d_min: f64,
    ) {
        let extent = Extent::of(footprint);
        for (k, r) in window.iter().enumerate() {
            for side in [Side::Left, Side::Right] {
                self.need[side.index()][k] = match self.side[k] {
                    None => 0.0,
                    Some(_) => {
                        sweep(&extent, r.pose, points, d_min + MARGIN, side).unwrap_or(f64::NAN)
                    }
                };
            }
        }
    }

    /// Gives each group of consecutive blocked samples its side; false when some group has
    /// none that works.
    fn choose_sides(&mut self, n: usize) -> bool {
        let mut k = 0;
        let mut first = true;
        while k < n {
            if self.side[k].is_none() {
                k += 1;
                continue;
            }
            let end = (k..n).find(|&j| self.side[j].is_none()).unwrap_or(n);
            // The largest need of the group; NaN (no offset works) wins over any number.
            let worst = |need: &[f64]| {
                need[k..end].iter().fold(0.0f64, |a, &b| {
                    if a.is_nan() || b.is_nan() {
                        f64::NAN
                    } else {
                        a.max(b)
                    }
                })
            };
            let (left, right) = (worst(&self.need[0]), worst(&self.need[1]));
            let prefer = if first { self.last } else { None };
            let Some(side) = pick(left, right, prefer) else {
                return false;
            };
            self.side[k..end].iter_mut().for_each(|s| *s = Some(side));
            first = false;
            k = end;
        }
        true
    }

    /// Whether every sample, shifted by the profile of mean `slope`, keeps `d_min`.
    fn fits(
        &mut self,
        footprint: &Footprint,
        window: &[RefPoint],
        points: &[Vector2<f64>],
        d_min: f64,
        slope: f64,
    ) -> bool {
        self.build_profile(window.len(), slope);
        window.iter().zip(&self.profile).all(|(r, &offset)| {
            is_clear(
                footprint,
                lateral(r.pose, offset, r.pose.theta),
                points,
                d_min,
            )
        })
    }

    /// `profile[k]` = the largest left ramp at k minus the largest right one, where blocked
    /// sample j with offset o on its side contributes `o·S(1 − |arc_k − arc_j|·slope / o)`, S
    /// the smoothstep `3t² − 2t³` on [0, 1] (0 below).
    fn build_profile(&mut self, n: usize, slope: f64) {
        for k in 0..n {
            let mut parts = [0.0f64; 2];
            for j in 0..n {
                let Some(side) = self.side[j] else { continue };
                let need = self.need[side.index()][j];
                let t = 1.0 - (self.arc[k] - self.arc[j]).abs() * slope / need;
                parts[side.index()] = parts[side.index()].max(need * smoothstep(t));
            }
            self.profile[k] = parts[Side::Left.index()] - parts[Side::Right.index()];
        }
    }

    /// Sample k moved by its offset, its heading turned along the ramp (the travel direction
    /// is the heading's, or its opposite on a reverse stretch).
    fn shifted(&self, window: &[RefPoint], k: usize) -> Pose {
        let n = window.len();
        let (lo, hi) = (k.saturating_sub(1), (k + 1).min(n - 1));
        let run = self.arc[hi] - self.arc[lo];
        let rise = if run > 1e-9 {
            (self.profile[hi] - self.profile[lo]) / run
        } else {
            0.0
        };
        let travel = if window[k].v < 0.0 { -1.0 } else { 1.0 };
        let base = window[k].pose;
        lateral(base, self.profile[k], base.theta + (travel * rise).atan())
    }
}

/// The side with the smaller needed offset (NaN: impossible), `prefer` kept unless the other
/// needs less than [`SWITCH_RATIO`] of it.
fn pick(left: f64, right: f64, prefer: Option<Side>) -> Option<Side> {
    let need = |side: Side| if side == Side::Left { left } else { right };
    let other = |side: Side| {
        if side == Side::Left {
            Side::Right
        } else {
            Side::Left
        }
    };
    let ratio = if prefer.is_some() { SWITCH_RATIO } else { 1.0 };
    let first = prefer.unwrap_or(if right < left {
        Side::Right
    } else {
        Side::Left
    });
    match (need(first).is_nan(), need(other(first)).is_nan()) {
        (true, true) => None,
        (true, false) => Some(other(first)),
        (false, true) => Some(first),
        (false, false) if need(other(first)) < ratio * need(first) => Some(other(first)),
        (false, false) => Some(first),
    }
}

/// Offset to `side` at which the footprint's bounding box at `pose`, grown by `clear` [m],
/// holds no point: the smallest one moved towards the middle of its free gap by up to
/// [`CENTRING`]; `None` beyond [`MAX_OFFSET`] or behind another obstacle.
///
/// Each point beside the (grown) box blocks an interval of offsets. The sweep starts at 0 and
/// jumps past the intervals that hold 0 (points the grown box holds now: the obstacle the
/// sample stands in, or a thin one it passes on the far side); landing in an interval that
/// does not hold 0 means more of an obstacle lies that way (a wall: crossing it is refused).
fn sweep(
    extent: &Extent,
    pose: Pose,
    points: &[Vector2<f64>],
    clear: f64,
    side: Side,
) -> Option<f64> {
    let (s, c) = pose.theta.sin_cos();
    let sign = side.sign();
    // Interval of offsets (along `side`, magnitudes) blocked by a point, if any.
    let blocked = |p: &Vector2<f64>| {
        let (dx, dy) = (p.x - pose.x, p.y - pose.y);
        let (u, w) = (c * dx + s * dy, c * dy - s * dx);
        if u < extent.rear - clear || u > extent.front + clear {
            return None;
        }
        // Offset o (signed) is blocked when w − o lies within [right − clear, left + clear].
        let (lo, hi) = (w - extent.left - clear, w - extent.right + clear);
        Some(if sign > 0.0 { (lo, hi) } else { (-hi, -lo) })
    };
    let mut offset = 0.0f64;
    loop {
        let mut moved = false;
        for (lo, hi) in points.iter().filter_map(blocked) {
            if lo < offset && offset < hi {
                if lo >= 0.0 {
                    return None;
                }
                offset = hi;
                moved = true;
            }
        }
        if !moved {
            break;
        }
        if offset > MAX_OFFSET {
            return None;
        }
    }
    if offset <= 0.0 {
        return None;
    }
    let far = points
        .iter()
        .filter_map(blocked)
        .filter(|&(lo, _)| lo >= offset)
        .fold(MAX_OFFSET, |end, (lo, _)| end.min(lo));
    Some(offset + (0.5 * (far - offset)).clamp(0.0, CENTRING))
}

/// `3t² − 2t³` for t in [0, 1], 0 below and 1 above.
fn smoothstep(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// `pose` moved `offset` [m] to the left of its heading, with heading `theta`.
fn lateral(pose: Pose, offset: f64, theta: f64) -> Pose {
    let (s, c) = pose.theta.sin_cos();
    Pose::new(pose.x - s * offset, pose.y + c * offset, theta)
}

/// Whether the footprint at `pose` keeps at least `clear` [m] from every point; points
/// beyond the circumradius plus `clear` are skipped without the exact distance.
fn is_clear(footprint: &Footprint, pose: Pose, points: &[Vector2<f64>], clear: f64) -> bool {
    let centre = Vector2::new(pose.x, pose.y);
    let reach = footprint.circumradius() + clear;
    points.iter().all(|p| {
        (p - centre).norm_squared() > reach * reach || footprint.signed_distance(pose, *p) >= clear
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight(n: usize) -> Vec<RefPoint> {
        (0..n)
            .map(|k| RefPoint {
                pose: Pose::new(0.1 * (k + 1) as f64, 0.0, 0.0),
                v: 1.0,
            })
            .collect()
    }

    fn outline(x0: f64, x1: f64, y0: f64, y1: f64) -> Vec<Vector2<f64>> {
        let mut pts = Vec::new();
        let steps = |a: f64, b: f64| ((b - a) / 0.05).round() as usize;
        for i in 0..=steps(x0, x1) {
            let x = x0 + 0.05 * i as f64;
            pts.extend([Vector2::new(x, y0), Vector2::new(x, y1)]);
        }
        for i in 0..=steps(y0, y1) {
            let y = y0 + 0.05 * i as f64;
            pts.extend([Vector2::new(x0, y), Vector2::new(x1, y)]);
        }
        pts
    }

    fn min_clearance(fp: &Footprint, pose: Pose, pts: &[Vector2<f64>]) -> f64 {
        pts.iter()
            .map(|p| fp.signed_distance(pose, *p))
            .fold(f64::INFINITY, f64::min)
    }

    fn hunter() -> Footprint {
        Footprint::rectangle(0.98, 0.745, 0.165).unwrap()
    }

    #[test]
    fn a_clear_window_is_left_as_it_is() {
        let mut window = straight(30);
        let before = window.clone();
        let pts = outline(1.0, 2.0, 0.9, 1.5);
        let mut d = Detour::new(30);
        assert_eq!(d.apply(&hunter(), &mut window, &pts, 0.1), 0.0);
        assert_eq!(window, before);
    }

    #[test]
    fn a_box_into_the_reference_is_passed_on_its_free_side_with_d_min() {
        let fp = hunter();
        let mut window = straight(30);
        // A box from y = 0.0725 upwards: 0.3 m into the footprint on the reference; a wall
        // 1.5 m to the right.
        let mut pts = outline(1.5, 2.5, 0.0725, 1.0725);
        pts.extend((0..80).map(|i| Vector2::new(-1.0 + 0.05 * i as f64, -1.5)));
        let mut d = Detour::new(30);
        let offset = d.apply(&fp, &mut window, &pts, 0.1);
        // 0.3 m overlap + 0.1 m d_min + 0.05 m margin, to the right, then 0.15 m towards the
        // middle of the 0.53 m free gap before the wall.
        assert!((offset + 0.6).abs() < 1e-6, "{offset}");
        for r in &window {
            let level = Pose::new(r.pose.x, r.pose.y, 0.0);
            assert!(min_clearance(&fp, level, &pts) >= 0.1 - 1e-9, "{r:?}");
        }
    }

    #[test]
    fn the_sweep_agrees_with_brute_force_over_offsets() {
        let fp = hunter();
        let extent = Extent::of(&fp);
        let pts = outline(0.5, 1.2, 0.2, 0.6);
        let pose = Pose::new(0.0, 0.0, 0.0);
        let got = sweep(&extent, pose, &pts, 0.15, Side::Right).unwrap();
        // Brute force: the box grown by 0.15 must hold no point; y-extent rules here.
        let want = (0..3000)
            .map(|i| i as f64 * 1e-3)
            .find(|&o| {
                pts.iter().all(|p| {
                    let w = p.y + o;
                    !(p.x > extent.rear - 0.15
                        && p.x < extent.front + 0.15
                        && w > extent.right - 0.15
                        && w < extent.left + 0.15)
                })
            })
            .unwrap();
        // Nothing else is in the way: moved the full CENTRING towards the open side.
        assert!(
            (got - want - CENTRING).abs() < 2e-3,
            "{got} vs {want} + {CENTRING}"
        );
        // Left is behind the box itself: not a way.
        assert_eq!(sweep(&extent, pose, &pts, 0.15, Side::Left), None);
    }

    #[test]
    fn a_wall_beyond_a_too_narrow_gap_is_not_jumped() {
        let fp = hunter();
        let mut window = straight(30);
        let before = window.clone();
        // Box 0.2 m into the path on the left, a wall 0.8 m to the right: 0.6 m of room
        // for a 0.745 m robot.
        let mut pts = outline(1.5, 2.5, 0.1725, 1.1725);
        pts.extend((0..80).map(|i| Vector2::new(-1.0 + 0.05 * i as f64, -0.6275)));
        let mut d = Detour::new(30);
        assert_eq!(d.apply(&fp, &mut window, &pts, 0.1), 0.0);
        assert_eq!(window, before);
    }

    #[test]
    fn posts_on_alternate_sides_are_passed_each_on_its_own_side() {
        let fp = hunter();
        let mut window = straight(60);
        let mut pts = outline(1.4, 1.6, 0.1, 0.3);
        pts.extend(outline(4.4, 4.6, -0.3, -0.1));
        let mut d = Detour::new(60);
        d.apply(&fp, &mut window, &pts, 0.1);
        let at = |x: f64| {
            window
                .iter()
                .min_by(|a, b| (a.pose.x - x).abs().total_cmp(&(b.pose.x - x).abs()))
                .unwrap()
                .pose
                .y
        };
        assert!(at(1.5) < -0.3, "right of the first post: {}", at(1.5));
        assert!(at(4.5) > 0.3, "left of the second: {}", at(4.5));
    }
}
