//! Reeds–Shepp curves: the shortest path between two poses for a car that drives forward
//! and backward with a bounded turning radius (Reeds & Shepp 1990).
//!
//! The optimal path is one of 48 words of at most five segments (arcs at the minimum
//! radius, L or R, and straights, S, each driven forward or in reverse). They come in the
//! families CSC, CCC, CCCC, CCSC and CCSCC; each family's base formulas (in the frame of the
//! start, lengths in units of the radius) give one or two words, and the time-flip
//! (x, y, φ) → (−x, y, −φ), reflection (x, y, φ) → (x, −y, −φ) and backwards
//! (x, y, φ) → (x cos φ + y sin φ, x sin φ − y cos φ, φ) symmetries give the others. The
//! formulas follow Reeds & Shepp's section 8, with the corrections OMPL's implementation
//! made to its typos (8.3/8.4 and 8.11).

use super::Direction;
use crate::kinematics::Pose;
use core::f64::consts::{FRAC_PI_2, PI, TAU};

/// Slack [radius units] allowed on sign conditions, so that boundary cases (a zero-length
/// segment) are not lost to rounding.
const ZERO: f64 = 1e-10;

/// Curvature of one segment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Steer {
    /// Arc turning left (counter-clockwise when driven forward) at the minimum radius.
    Left,
    /// Straight line.
    Straight,
    /// Arc turning right at the minimum radius.
    Right,
}

impl Steer {
    /// Signed curvature in units of 1/radius: +1 left, 0 straight, −1 right.
    pub fn curvature(self) -> f64 {
        match self {
            Steer::Left => 1.0,
            Steer::Straight => 0.0,
            Steer::Right => -1.0,
        }
    }
}

/// One segment of a Reeds–Shepp path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// Curvature of the segment.
    pub steer: Steer,
    /// Signed length [m]: positive driven forward, negative in reverse.
    pub length: f64,
}

impl Segment {
    /// Forward or reverse (a zero-length segment counts as forward).
    pub fn direction(self) -> Direction {
        if self.length < 0.0 {
            Direction::Reverse
        } else {
            Direction::Forward
        }
    }
}

/// A Reeds–Shepp path: up to five segments at a fixed turning radius.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReedsSheppPath {
    segments: [Segment; 5],
    count: usize,
    radius: f64,
}

use Steer::{Left as L, Right as R, Straight as S};

impl ReedsSheppPath {
    /// The segments in driving order (zero-length ones included).
    pub fn segments(&self) -> &[Segment] {
        &self.segments[..self.count]
    }

    /// Total length [m]: the sum of the segments' absolute lengths.
    pub fn length(&self) -> f64 {
        self.segments().iter().map(|s| s.length.abs()).sum()
    }

    /// Turning radius of the arcs [m].
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Number of direction changes (cusps) between non-empty segments.
    pub fn cusps(&self) -> usize {
        let mut last = None;
        let mut cusps = 0;
        for s in self.segments().iter().filter(|s| s.length != 0.0) {
            let d = s.direction();
            cusps += usize::from(last.is_some_and(|l| l != d));
            last = Some(d);
        }
        cusps
    }

    /// Pose reached from `start` after driving `s` metres along the path (clamped to
    /// `[0, length]`), with the direction of travel there (of the segment `s` falls in; at a
    /// segment boundary, the segment that ends there).
    pub fn pose_at(&self, start: Pose, s: f64) -> (Pose, Direction) {
        let mut pose = start;
        let mut left = s.max(0.0);
        let mut direction = Direction::Forward;
        for seg in self.segments() {
            let part = left.min(seg.length.abs());
            if seg.length != 0.0 {
                direction = seg.direction();
            }
            pose = advance(pose, seg.steer, part.copysign(seg.length), self.radius);
            left -= part;
            if left <= 0.0 {
                break;
            }
        }
        (pose, direction)
    }

    /// Calls `visit` with poses along the path from `start`, every `step` metres or less
    /// (`step` > 0) and at every segment end, the last being the path's end; stops early,
    /// returning false, when `visit` does. Each segment is sampled from its own start pose in
    /// closed form, so errors do not accumulate.
    pub fn sample(
        &self,
        start: Pose,
        step: f64,
        mut visit: impl FnMut(Pose, Direction) -> bool,
    ) -> bool {
        let mut from = start;
        for seg in self.segments().iter().filter(|s| s.length != 0.0) {
            let n = (seg.length.abs() / step).ceil().max(1.0) as usize;
            for k in 1..=n {
                let part = seg.length * (k as f64 / n as f64);
                if !visit(advance(from, seg.steer, part, self.radius), seg.direction()) {
                    return false;
                }
            }
            from = advance(from, seg.steer, seg.length, self.radius);
        }
        true
    }
}

/// Pose after driving signed length `l` [m] from `pose` with curvature `steer` at `radius`
/// [m] (heading not wrapped).
pub fn advance(pose: Pose, steer: Steer, l: f64, radius: f64) -> Pose {
    let (sin, cos) = pose.theta.sin_cos();
    match steer {
        Steer::Straight => Pose::new(pose.x + l * cos, pose.y + l * sin, pose.theta),
        _ => {
            let k = steer.curvature();
            let theta = pose.theta + k * l / radius;
            let (s1, c1) = theta.sin_cos();
            Pose::new(
                pose.x + k * radius * (s1 - sin),
                pose.y - k * radius * (c1 - cos),
                theta,
            )
        }
    }
}

/// The shortest Reeds–Shepp path from `start` to `goal` with turning radius `radius` [m];
/// None when `radius` is not positive and finite or a pose is not finite.
pub fn shortest(start: Pose, goal: Pose, radius: f64) -> Option<ReedsSheppPath> {
    let mut best: Option<ReedsSheppPath> = None;
    candidates(start, goal, radius, |p| {
        if best.is_none_or(|b| p.length() < b.length()) {
            best = Some(p);
        }
    });
    best
}

/// Calls `found` with every candidate path of every family (each reaches `goal` exactly,
/// up to rounding); nothing when the input is invalid.
pub(crate) fn candidates(
    start: Pose,
    goal: Pose,
    radius: f64,
    mut found: impl FnMut(ReedsSheppPath),
) {
    let finite = [start.x, start.y, start.theta, goal.x, goal.y, goal.theta]
        .iter()
        .all(|v| v.is_finite());
    if !(finite && radius > 0.0 && radius.is_finite()) {
        return;
    }
    let (dx, dy) = (goal.x - start.x, goal.y - start.y);
    let (sin, cos) = start.theta.sin_cos();
    let x = (cos * dx + sin * dy) / radius;
    let y = (-sin * dx + cos * dy) / radius;
    let phi = mod2pi(goal.theta - start.theta);
    let mut emit = |steers: &[Steer], lengths: &[f64]| {
        let mut segments = [Segment {
            steer: S,
            length: 0.0,
        }; 5];
        for (slot, (&steer, &l)) in segments.iter_mut().zip(steers.iter().zip(lengths)) {
            *slot = Segment {
                steer,
                length: l * radius,
            };
        }
        found(ReedsSheppPath {
            segments,
            count: steers.len(),
            radius,
        });
    };
    csc(x, y, phi, &mut emit);
    ccc(x, y, phi, &mut emit);
    cccc(x, y, phi, &mut emit);
    ccsc(x, y, phi, &mut emit);
    ccscc(x, y, phi, &mut emit);
}

/// Angle wrapped to [−π, π].
fn mod2pi(a: f64) -> f64 {
    let v = a % TAU;
    if v < -PI {
        v + TAU
    } else if v > PI {
        v - TAU
    } else {
        v
    }
}

fn polar(x: f64, y: f64) -> (f64, f64) {
    (x.hypot(y), y.atan2(x))
}

/// Helper of the CCCC formulas (Reeds & Shepp's τ and ω).
fn tau_omega(u: f64, v: f64, xi: f64, eta: f64, phi: f64) -> (f64, f64) {
    let delta = mod2pi(u - v);
    let a = u.sin() - delta.sin();
    let b = u.cos() - delta.cos() - 1.0;
    let t1 = (eta * a - xi * b).atan2(xi * a + eta * b);
    let t2 = 2.0 * (delta.cos() - v.cos() - u.cos()) + 3.0;
    let tau = if t2 < 0.0 {
        mod2pi(t1 + PI)
    } else {
        mod2pi(t1)
    };
    (tau, mod2pi(tau - u + v - phi))
}

type Formula = fn(f64, f64, f64) -> Option<(f64, f64, f64)>;

/// The 4 variants of a base formula: itself, time-flipped, reflected, both. `emit` gets
/// the word (reflected when needed) and the (t, u, v) lengths, negated when time-flipped.
fn symmetric(
    x: f64,
    y: f64,
    phi: f64,
    formula: Formula,
    word: &[Steer],
    mut emit: impl FnMut(&[Steer], bool, (f64, f64, f64)),
) {
    let mut reflected = [S; 5];
    for (r, s) in reflected.iter_mut().zip(word) {
        *r = match s {
            L => R,
            R => L,
            S => S,
        };
    }
    let reflected = &reflected[..word.len()];
    let flip = |(t, u, v): (f64, f64, f64)| (-t, -u, -v);
    if let Some(tuv) = formula(x, y, phi) {
        emit(word, false, tuv);
    }
    if let Some(tuv) = formula(-x, y, -phi) {
        emit(word, true, flip(tuv));
    }
    if let Some(tuv) = formula(x, -y, -phi) {
        emit(reflected, false, tuv);
    }
    if let Some(tuv) = formula(-x, -y, phi) {
        emit(reflected, true, flip(tuv));
    }
}

/// The start-frame goal seen from the goal driving backwards (the "backwards" symmetry).
fn backwards(x: f64, y: f64, phi: f64) -> (f64, f64) {
    let (s, c) = phi.sin_cos();
    (x * c + y * s, x * s - y * c)
}

/// Formula 8.1: L+ S+ L+.
fn lp_sp_lp(x: f64, y: f64, phi: f64) -> Option<(f64, f64, f64)> {
    let (u, t) = polar(x - phi.sin(), y - 1.0 + phi.cos());
    if t < -ZERO {
        return None;
    }
    let v = mod2pi(phi - t);
    (v >= -ZERO).then_some((t, u, v))
}

/// Formula 8.2: L+ S+ R+.
fn lp_sp_rp(x: f64, y: f64, phi: f64) -> Option<(f64, f64, f64)> {
    let (u1, t1) = polar(x + phi.sin(), y - 1.0 - phi.cos());
    let u1 = u1 * u1;
    if u1 < 4.0 {
        return None;
    }
    let u = (u1 - 4.0).sqrt();
    let t = mod2pi(t1 + 2.0_f64.atan2(u));
    let v = mod2pi(t - phi);
    (t >= -ZERO && v >= -ZERO).then_some((t, u, v))
}

fn csc(x: f64, y: f64, phi: f64, emit: &mut impl FnMut(&[Steer], &[f64])) {
    for (formula, word) in [(lp_sp_lp as Formula, [L, S, L]), (lp_sp_rp, [L, S, R])] {
        symmetric(x, y, phi, formula, &word, |w, _, (t, u, v)| {
            emit(w, &[t, u, v])
        });
    }
}

/// Formulas 8.3/8.4 (corrected): L+ R− L.
fn lp_rm_l(x: f64, y: f64, phi: f64) -> Option<(f64, f64, f64)> {
    let (u1, theta) = polar(x - phi.sin(), y - 1.0 + phi.cos());
    if u1 > 4.0 {
        return None;
    }
    let u = -2.0 * (0.25 * u1).asin();
    let t = mod2pi(theta + 0.5 * u + PI);
    let v = mod2pi(phi - t + u);
    (t >= -ZERO && u <= ZERO).then_some((t, u, v))
}

fn ccc(x: f64, y: f64, phi: f64, emit: &mut impl FnMut(&[Steer], &[f64])) {
    let word = [L, R, L];
    symmetric(x, y, phi, lp_rm_l, &word, |w, _, (t, u, v)| {
        emit(w, &[t, u, v])
    });
    let (xb, yb) = backwards(x, y, phi);
    symmetric(xb, yb, phi, lp_rm_l, &word, |w, _, (t, u, v)| {
        emit(w, &[v, u, t])
    });
}

/// Formula 8.7: L+ R+ L− R−.
fn lp_rup_lum_rm(x: f64, y: f64, phi: f64) -> Option<(f64, f64, f64)> {
    let (xi, eta) = (x + phi.sin(), y - 1.0 - phi.cos());
    let rho = 0.25 * (2.0 + xi.hypot(eta));
    if rho > 1.0 {
        return None;
    }
    let u = rho.acos();
    let (t, v) = tau_omega(u, -u, xi, eta, phi);
    (t >= -ZERO && v <= ZERO).then_some((t, u, v))
}

/// Formula 8.8: L+ R− L− R+.
fn lp_rum_lum_rp(x: f64, y: f64, phi: f64) -> Option<(f64, f64, f64)> {
    let (xi, eta) = (x + phi.sin(), y - 1.0 - phi.cos());
    let rho = (20.0 - xi * xi - eta * eta) / 16.0;
    if !(0.0..=1.0).contains(&rho) {
        return None;
    }
    let u = -rho.acos();
    if u < -0.5 * PI {
        return None;
    }
    let (t, v) = tau_omega(u, u, xi, eta, phi);
    (t >= -ZERO && v >= -ZERO).then_some((t, u, v))
}

fn cccc(x: f64, y: f64, phi: f64, emit: &mut impl FnMut(&[Steer], &[f64])) {
    let word = [L, R, L, R];
    symmetric(x, y, phi, lp_rup_lum_rm, &word, |w, _, (t, u, v)| {
        emit(w, &[t, u, -u, v])
    });
    symmetric(x, y, phi, lp_rum_lum_rp, &word, |w, _, (t, u, v)| {
        emit(w, &[t, u, u, v])
    });
}

/// Formula 8.9: L+ R−(π/2) S− L−.
fn lp_rm_sm_lm(x: f64, y: f64, phi: f64) -> Option<(f64, f64, f64)> {
    let (rho, theta) = polar(x - phi.sin(), y - 1.0 + phi.cos());
    if rho < 2.0 {
        return None;
    }
    let r = (rho * rho - 4.0).sqrt();
    let u = 2.0 - r;
    let t = mod2pi(theta + r.atan2(-2.0));
    let v = mod2pi(phi - 0.5 * PI - t);
    (t >= -ZERO && u <= ZERO && v <= ZERO).then_some((t, u, v))
}

/// Formula 8.10: L+ R−(π/2) S− R−.
fn lp_rm_sm_rm(x: f64, y: f64, phi: f64) -> Option<(f64, f64, f64)> {
    let (rho, theta) = polar(-(y - 1.0 - phi.cos()), x + phi.sin());
    if rho < 2.0 {
        return None;
    }
    let t = theta;
    let u = 2.0 - rho;
    let v = mod2pi(t + 0.5 * PI - phi);
    (t >= -ZERO && u <= ZERO && v <= ZERO).then_some((t, u, v))
}

fn ccsc(x: f64, y: f64, phi: f64, emit: &mut impl FnMut(&[Steer], &[f64])) {
    let quarter = |flipped: bool| if flipped { FRAC_PI_2 } else { -FRAC_PI_2 };
    let (xb, yb) = backwards(x, y, phi);
    for (formula, last) in [(lp_rm_sm_lm as Formula, L), (lp_rm_sm_rm, R)] {
        symmetric(x, y, phi, formula, &[L, R, S, last], |w, f, (t, u, v)| {
            emit(w, &[t, quarter(f), u, v])
        });
        symmetric(xb, yb, phi, formula, &[last, S, R, L], |w, f, (t, u, v)| {
            emit(w, &[v, u, quarter(f), t])
        });
    }
}

/// Formula 8.11 (corrected): L+ R−(π/2) S− L−(π/2) R+.
fn lp_rm_s_lm_rp(x: f64, y: f64, phi: f64) -> Option<(f64, f64, f64)> {
    let (xi, eta) = (x + phi.sin(), y - 1.0 - phi.cos());
    let (rho, _) = polar(xi, eta);
    if rho < 2.0 {
        return None;
    }
    let u = 4.0 - (rho * rho - 4.0).sqrt();
    if u > ZERO {
        return None;
    }
    let t = mod2pi(((4.0 - u) * xi - 2.0 * eta).atan2(-2.0 * xi + (u - 4.0) * eta));
    let v = mod2pi(t - phi);
    (t >= -ZERO && v >= -ZERO).then_some((t, u, v))
}

fn ccscc(x: f64, y: f64, phi: f64, emit: &mut impl FnMut(&[Steer], &[f64])) {
    let quarter = |flipped: bool| if flipped { FRAC_PI_2 } else { -FRAC_PI_2 };
    symmetric(
        x,
        y,
        phi,
        lp_rm_s_lm_rp,
        &[L, R, S, L, R],
        |w, f, (t, u, v)| emit(w, &[t, quarter(f), u, quarter(f), v]),
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_rng::Rng;

    const RADIUS: f64 = 1.31;

    fn random_pose(rng: &mut Rng, span: f64) -> Pose {
        Pose::new(
            rng.uniform(-span, span),
            rng.uniform(-span, span),
            rng.uniform(-PI, PI),
        )
    }

    fn end(path: &ReedsSheppPath, start: Pose) -> Pose {
        let mut last = start;
        path.sample(start, 0.05, |p, _| {
            last = p;
            true
        });
        last
    }

    fn assert_reaches(path: &ReedsSheppPath, start: Pose, goal: Pose) {
        let e = end(path, start);
        let heading = mod2pi(e.theta - goal.theta).abs();
        let far = (e.x - goal.x).hypot(e.y - goal.y);
        assert!(
            far < 1e-6 && heading < 1e-6,
            "{path:?} from {start:?} ends at {e:?}, not {goal:?}"
        );
    }

    fn left_centre(p: Pose, r: f64) -> (f64, f64) {
        (p.x - r * p.theta.sin(), p.y + r * p.theta.cos())
    }

    fn right_centre(p: Pose, r: f64) -> (f64, f64) {
        (p.x + r * p.theta.sin(), p.y - r * p.theta.cos())
    }

    fn positive(a: f64) -> f64 {
        a.rem_euclid(TAU)
    }

    /// Lengths of the four forward-only Dubins CSC paths, from circle tangents.
    fn dubins_csc(a: Pose, b: Pose, r: f64) -> f64 {
        let mut best = f64::INFINITY;
        let (la, ra, lb, rb) = (
            left_centre(a, r),
            right_centre(a, r),
            left_centre(b, r),
            right_centre(b, r),
        );
        let between = |c0: (f64, f64), c1: (f64, f64)| {
            let (dx, dy) = (c1.0 - c0.0, c1.1 - c0.1);
            (dx.hypot(dy), dy.atan2(dx))
        };
        let (d, psi) = between(la, lb);
        best = best.min(r * (positive(psi - a.theta) + positive(b.theta - psi)) + d);
        let (d, psi) = between(ra, rb);
        best = best.min(r * (positive(a.theta - psi) + positive(psi - b.theta)) + d);
        let (d, angle) = between(la, rb);
        if d >= 2.0 * r {
            let l = (d * d - 4.0 * r * r).sqrt();
            let psi = angle + (2.0 * r).atan2(l);
            best = best.min(r * (positive(psi - a.theta) + positive(psi - b.theta)) + l);
        }
        let (d, angle) = between(ra, lb);
        if d >= 2.0 * r {
            let l = (d * d - 4.0 * r * r).sqrt();
            let psi = angle - (2.0 * r).atan2(l);
            best = best.min(r * (positive(a.theta - psi) + positive(b.theta - psi)) + l);
        }
        best
    }

    #[test]
    fn every_candidate_of_every_family_reaches_the_goal() {
        let mut rng = Rng(1);
        let mut count = 0;
        for _ in 0..2000 {
            let (a, b) = (random_pose(&mut rng, 4.0), random_pose(&mut rng, 4.0));
            candidates(a, b, RADIUS, |p| {
                assert_reaches(&p, a, b);
                count += 1;
            });
        }
        assert!(count > 2000 * 5, "only {count} candidates");
    }

    #[test]
    fn shortest_path_reaches_the_goal_and_its_length_is_the_sum_of_its_segments() {
        let mut rng = Rng(2);
        for _ in 0..2000 {
            let (a, b) = (random_pose(&mut rng, 6.0), random_pose(&mut rng, 6.0));
            let path = shortest(a, b, RADIUS).unwrap();
            assert_reaches(&path, a, b);
            let (at_end, _) = path.pose_at(a, path.length());
            assert!((at_end.x - b.x).hypot(at_end.y - b.y) < 1e-6);
            let sum: f64 = path.segments().iter().map(|s| s.length.abs()).sum();
            assert!((path.length() - sum).abs() < 1e-12);
            let mut walked = 0.0;
            let mut last = a;
            path.sample(a, 0.01, |p, _| {
                walked += (p.x - last.x).hypot(p.y - last.y);
                last = p;
                true
            });
            assert!(walked <= path.length() + 1e-9 && walked > path.length() - 1e-3);
        }
    }

    #[test]
    fn straight_lines_and_short_arcs_have_their_closed_form_lengths() {
        let a = Pose::new(1.0, -2.0, 0.7);
        for d in [0.1, 1.0, 5.0, -0.5, -3.0] {
            let b = Pose::new(a.x + d * a.theta.cos(), a.y + d * a.theta.sin(), a.theta);
            let path = shortest(a, b, RADIUS).unwrap();
            assert!((path.length() - d.abs()).abs() < 1e-9, "{d}: {path:?}");
            assert_eq!(path.cusps(), 0);
            let (_, dir) = path.pose_at(a, 0.5 * d.abs());
            let want = if d > 0.0 {
                Direction::Forward
            } else {
                Direction::Reverse
            };
            assert_eq!(dir, want);
        }
        for alpha in [0.1, 0.8, 1.5] {
            for steer in [L, R] {
                for l in [alpha * RADIUS, -alpha * RADIUS] {
                    let b = advance(a, steer, l, RADIUS);
                    let path = shortest(a, b, RADIUS).unwrap();
                    assert!((path.length() - l.abs()).abs() < 1e-9, "{steer:?} {l}");
                }
            }
        }
        let same = shortest(a, a, RADIUS).unwrap();
        assert!(same.length() < 1e-9);
    }

    #[test]
    fn never_longer_than_forward_or_backward_dubins() {
        let mut rng = Rng(3);
        let flip = |p: Pose| Pose::new(p.x, p.y, p.theta + PI);
        for _ in 0..3000 {
            let (a, b) = (random_pose(&mut rng, 5.0), random_pose(&mut rng, 5.0));
            let rs = shortest(a, b, RADIUS).unwrap().length();
            let forward = dubins_csc(a, b, RADIUS);
            // Driving backwards is driving forwards with both headings turned by π.
            let backward = dubins_csc(flip(a), flip(b), RADIUS);
            assert!(
                rs <= forward + 1e-9,
                "{a:?} → {b:?}: {rs} > Dubins {forward}"
            );
            assert!(
                rs <= backward + 1e-9,
                "{a:?} → {b:?}: {rs} > Dubins {backward}"
            );
        }
    }

    #[test]
    fn never_longer_than_any_random_path_of_arcs_and_straights() {
        let mut rng = Rng(4);
        for _ in 0..5000 {
            let a = random_pose(&mut rng, 3.0);
            let mut b = a;
            let mut length = 0.0;
            let pieces = 1 + (rng.uniform(0.0, 5.0) as usize);
            for _ in 0..pieces {
                let steer = [L, S, R][rng.uniform(0.0, 3.0) as usize];
                let l = rng.uniform(-2.5, 2.5);
                b = advance(b, steer, l, RADIUS);
                length += l.abs();
            }
            let rs = shortest(a, b, RADIUS).unwrap();
            assert!(
                rs.length() <= length + 1e-9,
                "{a:?} → {b:?}: {rs:?} > {length}"
            );
        }
    }

    #[test]
    fn length_is_symmetric_under_reversal_and_reflection() {
        let mut rng = Rng(5);
        let mirror = |p: Pose| Pose::new(p.x, -p.y, -p.theta);
        for _ in 0..2000 {
            let (a, b) = (random_pose(&mut rng, 5.0), random_pose(&mut rng, 5.0));
            let l = shortest(a, b, RADIUS).unwrap().length();
            let back = shortest(b, a, RADIUS).unwrap().length();
            let mirrored = shortest(mirror(a), mirror(b), RADIUS).unwrap().length();
            assert!((l - back).abs() < 1e-9, "{l} vs reversed {back}");
            assert!((l - mirrored).abs() < 1e-9, "{l} vs mirrored {mirrored}");
        }
    }

    #[test]
    fn invalid_input_has_no_path() {
        let a = Pose::new(0.0, 0.0, 0.0);
        assert!(shortest(a, Pose::new(f64::NAN, 0.0, 0.0), RADIUS).is_none());
        assert!(shortest(a, a, 0.0).is_none());
        assert!(shortest(a, a, f64::INFINITY).is_none());
    }
}
