//! Planar robot kinematics: poses, controls, the exact zero-order-hold step, its Jacobians
//! and rollouts.
//!
//! Both supported models share the unicycle ODE `ẋ = v cos θ`, `ẏ = v sin θ`, `θ̇ = ω(u)`
//! and differ only in how the control produces the yaw rate `ω`. With the control held
//! constant over a step the ODE integrates to a circular arc, so [`Kinematics::step`] is exact
//! (no Euler error) and [`Kinematics::linearize`] differentiates that closed form exactly.
//! Nothing here allocates, and no finite (or even non-finite) input panics.

use core::f64::consts::{PI, TAU};

use nalgebra::{Matrix3, Matrix3x2, Vector3};

/// Half-arc angle [rad] below which `sin(a)/a` and its derivative are evaluated by their
/// Taylor series, avoiding `0/0` and the cancellation in `a cos a - sin a`.
const SERIES_THRESHOLD: f64 = 1e-2;

/// Pose of the robot's reference point in the world frame: x, y [m], theta [rad] (CCW from +x).
///
/// `theta` is a continuous angle: it is never wrapped by this module, so headings along a
/// trajectory can be compared and differentiated without 2π jumps.
#[derive(Clone, Copy, Debug, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Pose {
    /// World x coordinate of the reference point [m].
    pub x: f64,
    /// World y coordinate of the reference point [m].
    pub y: f64,
    /// Heading [rad], counter-clockwise from the world +x axis; not wrapped.
    pub theta: f64,
}

/// Control: v [m/s] forward speed and `steer` = centre (bicycle) steering angle δ [rad] for
/// Ackermann, or yaw rate ω [rad/s] for diff-drive.
#[derive(Clone, Copy, Debug, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Control {
    /// Forward speed of the reference point [m/s]; negative drives backwards.
    pub v: f64,
    /// Bicycle steering angle δ [rad] (`Bicycle`) or yaw rate ω [rad/s] (`DiffDrive`).
    pub steer: f64,
}

/// Kinematic model of the robot: how a [`Control`] turns into a yaw rate.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Kinematics {
    /// Car-like (Ackermann, as an equivalent bicycle); reference point = rear-axle centre.
    Bicycle {
        /// Distance between the rear and front axles [m].
        wheelbase: f64,
    },
    /// Differential drive; `steer` is the commanded yaw rate ω [rad/s].
    DiffDrive,
}

impl Pose {
    /// Pose from world position x, y [m] and heading theta [rad].
    pub const fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta }
    }

    /// The pose as the MPC state vector `(x, y, theta)`.
    pub fn to_vector(&self) -> Vector3<f64> {
        Vector3::new(self.x, self.y, self.theta)
    }

    /// The pose from an MPC state vector `(x, y, theta)`.
    pub fn from_vector(v: &Vector3<f64>) -> Self {
        Self::new(v.x, v.y, v.z)
    }
}

impl Kinematics {
    /// Yaw rate [rad/s] produced by control `u` (bicycle: `v·tan(δ)/L`; diff-drive: `ω`).
    pub fn yaw_rate(&self, u: Control) -> f64 {
        match *self {
            Self::Bicycle { wheelbase } => u.v * u.steer.tan() / wheelbase,
            Self::DiffDrive => u.steer,
        }
    }

    /// Gradient of [`Self::yaw_rate`] w.r.t. `(v, steer)` [rad/m, rad/s per control unit].
    fn yaw_rate_grad(&self, u: Control) -> (f64, f64) {
        match *self {
            Self::Bicycle { wheelbase } => {
                let tan = u.steer.tan();
                (tan / wheelbase, u.v * (1.0 + tan * tan) / wheelbase)
            }
            Self::DiffDrive => (0.0, 1.0),
        }
    }

    /// Exact discrete step: pose after holding `u` constant for `dt` [s] from `s`.
    ///
    /// Closed-form arc: with `Δ = ω·dt` and `φ = θ + Δ/2` the robot moves the chord
    /// `v·dt·sin(Δ/2)/(Δ/2)` along `φ`; stable at zero yaw rate. `theta` is not wrapped.
    pub fn step(&self, s: Pose, u: Control, dt: f64) -> Pose {
        let delta = self.yaw_rate(u) * dt;
        let half = 0.5 * delta;
        let chord = u.v * dt * sinc(half);
        let (sin_phi, cos_phi) = (s.theta + half).sin_cos();
        Pose::new(
            s.x + chord * cos_phi,
            s.y + chord * sin_phi,
            s.theta + delta,
        )
    }

    /// Jacobians of [`Self::step`] at `(s, u)`: `A = ∂s'/∂s` (3×3) and `B = ∂s'/∂(v, steer)`
    /// (3×2), the exact derivatives of the closed form (used by the MPC's linearisation).
    pub fn linearize(&self, s: Pose, u: Control, dt: f64) -> (Matrix3<f64>, Matrix3x2<f64>) {
        let delta = self.yaw_rate(u) * dt;
        let half = 0.5 * delta;
        let sinc_half = sinc(half);
        let chord = u.v * dt * sinc_half;
        let (sin_phi, cos_phi) = (s.theta + half).sin_cos();
        let a = Matrix3::from_columns(&[
            Vector3::x(),
            Vector3::y(),
            Vector3::new(-chord * sin_phi, chord * cos_phi, 1.0),
        ]);
        // Column for one control input, given ∂chord/∂u and ∂Δ/∂u (φ and Δ/2 move by ∂Δ/2).
        let column = |d_chord: f64, d_delta: f64| {
            let d_phi = 0.5 * d_delta;
            Vector3::new(
                d_chord * cos_phi - chord * sin_phi * d_phi,
                d_chord * sin_phi + chord * cos_phi * d_phi,
                d_delta,
            )
        };
        let (dw_dv, dw_dsteer) = self.yaw_rate_grad(u);
        let (d_delta_dv, d_delta_dsteer) = (dw_dv * dt, dw_dsteer * dt);
        // chord = v·dt·S(Δ/2), so ∂chord/∂u = [u = v]·dt·S + v·dt·S'(Δ/2)·(∂Δ/∂u)/2.
        let d_chord_d_delta = 0.5 * u.v * dt * sinc_deriv(half);
        let b = Matrix3x2::from_columns(&[
            column(dt * sinc_half + d_chord_d_delta * d_delta_dv, d_delta_dv),
            column(d_chord_d_delta * d_delta_dsteer, d_delta_dsteer),
        ]);
        (a, b)
    }

    /// Rolls out `controls` from `s0` with step `dt` [s]: `out[i]` = pose after
    /// `controls[0..=i]`. `out.len()` must equal `controls.len()` (checked in debug builds;
    /// in release only the common prefix is written). No allocation.
    pub fn rollout(&self, s0: Pose, controls: &[Control], dt: f64, out: &mut [Pose]) {
        debug_assert_eq!(
            out.len(),
            controls.len(),
            "rollout: output length must equal the number of controls"
        );
        let mut s = s0;
        for (slot, &u) in out.iter_mut().zip(controls) {
            s = self.step(s, u, dt);
            *slot = s;
        }
    }
}

/// Wraps angle `a` [rad] to `(-π, π]` (for comparing headings; the dynamics never wrap).
///
/// Uses the exact floating-point remainder, so the result is always inside the interval;
/// non-finite input gives NaN.
pub fn wrap_angle(a: f64) -> f64 {
    let r = a % TAU;
    if r > PI {
        r - TAU
    } else if r <= -PI {
        r + TAU
    } else {
        r
    }
}

/// `sin(a)/a`, with its Taylor series near 0 (value 1 at 0).
fn sinc(a: f64) -> f64 {
    if a.abs() < SERIES_THRESHOLD {
        let a2 = a * a;
        1.0 - a2 / 6.0 * (1.0 - a2 / 20.0 * (1.0 - a2 / 42.0))
    } else {
        a.sin() / a
    }
}

/// Derivative of [`sinc`]: `(a cos a − sin a)/a²`, with its Taylor series near 0.
fn sinc_deriv(a: f64) -> f64 {
    if a.abs() < SERIES_THRESHOLD {
        let a2 = a * a;
        -a / 3.0 * (1.0 - a2 / 10.0 * (1.0 - a2 / 28.0 * (1.0 - a2 / 54.0)))
    } else {
        let (sin, cos) = a.sin_cos();
        (a * cos - sin) / (a * a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::test_rng::Rng;

    const MODELS: [Kinematics; 2] = [
        Kinematics::Bicycle { wheelbase: 0.65 },
        Kinematics::DiffDrive,
    ];

    fn random_pose(rng: &mut Rng) -> Pose {
        Pose::new(
            rng.uniform(-10.0, 10.0),
            rng.uniform(-10.0, 10.0),
            rng.uniform(-7.0, 7.0),
        )
    }

    /// Random control: one in four steers by 1e-12..3e-2 (half-arc angles on both sides of the
    /// series threshold), one in four goes straight, the rest steer up to ±0.6 rad (rad/s).
    fn random_control(rng: &mut Rng, i: usize) -> Control {
        let v = rng.uniform(-2.0, 2.0);
        let steer = match i % 4 {
            0 => rng.uniform(-1.0, 1.0) * 10f64.powf(rng.uniform(-12.0, -1.5)),
            1 => 0.0,
            _ => rng.uniform(-0.6, 0.6),
        };
        Control { v, steer }
    }

    /// Central finite-difference Jacobians of `step` (step size `h`).
    fn numeric_jacobians(
        k: &Kinematics,
        s: Pose,
        u: Control,
        dt: f64,
        h: f64,
    ) -> (Matrix3<f64>, Matrix3x2<f64>) {
        let mut a = Matrix3::zeros();
        for j in 0..3 {
            let mut e = Vector3::zeros();
            e[j] = h;
            let plus = k.step(Pose::from_vector(&(s.to_vector() + e)), u, dt);
            let minus = k.step(Pose::from_vector(&(s.to_vector() - e)), u, dt);
            a.set_column(j, &((plus.to_vector() - minus.to_vector()) / (2.0 * h)));
        }
        let mut b = Matrix3x2::zeros();
        let bumps = [Control { v: h, steer: 0.0 }, Control { v: 0.0, steer: h }];
        for (j, d) in bumps.iter().enumerate() {
            let plus = Control {
                v: u.v + d.v,
                steer: u.steer + d.steer,
            };
            let minus = Control {
                v: u.v - d.v,
                steer: u.steer - d.steer,
            };
            let diff = k.step(s, plus, dt).to_vector() - k.step(s, minus, dt).to_vector();
            b.set_column(j, &(diff / (2.0 * h)));
        }
        (a, b)
    }

    #[test]
    fn jacobians_match_central_differences() {
        let mut rng = Rng(1);
        for k in &MODELS {
            for i in 0..2000 {
                let (s, u) = (random_pose(&mut rng), random_control(&mut rng, i));
                let dt = rng.uniform(0.01, 0.5);
                let (a, b) = k.linearize(s, u, dt);
                let (an, bn) = numeric_jacobians(k, s, u, dt, 1e-6);
                let (ea, eb) = ((a - an).amax(), (b - bn).amax());
                assert!(
                    ea <= 1e-6 && eb <= 1e-6,
                    "{k:?} {s:?} {u:?} dt={dt}: {ea} {eb}"
                );
            }
        }
    }

    #[test]
    fn series_branch_is_continuous_at_threshold() {
        for a in [SERIES_THRESHOLD, -SERIES_THRESHOLD] {
            let (below, above) = (a * (1.0 - 1e-12), a * (1.0 + 1e-12));
            assert!((sinc(below) - sinc(above)).abs() < 1e-15);
            assert!((sinc_deriv(below) - sinc_deriv(above)).abs() < 1e-13);
        }
        assert_eq!(sinc(0.0), 1.0);
        assert_eq!(sinc_deriv(0.0), 0.0);
    }

    /// Independent reference: classic RK4 on the ODE with `n` sub-steps.
    fn rk4(k: &Kinematics, s: Pose, u: Control, dt: f64, n: usize) -> Pose {
        let w = k.yaw_rate(u);
        let f = |x: Vector3<f64>| Vector3::new(u.v * x.z.cos(), u.v * x.z.sin(), w);
        let h = dt / n as f64;
        let mut x = s.to_vector();
        for _ in 0..n {
            let k1 = f(x);
            let k2 = f(x + k1 * (h / 2.0));
            let k3 = f(x + k2 * (h / 2.0));
            let k4 = f(x + k3 * h);
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        Pose::from_vector(&x)
    }

    #[test]
    fn step_matches_fine_rk4_integration() {
        let mut rng = Rng(2);
        for k in &MODELS {
            for i in 0..300 {
                let (s, u) = (random_pose(&mut rng), random_control(&mut rng, i));
                let dt = rng.uniform(0.01, 1.0);
                let err =
                    (k.step(s, u, dt).to_vector() - rk4(k, s, u, dt, 2000).to_vector()).amax();
                assert!(err <= 1e-9, "{k:?} {s:?} {u:?} dt={dt}: {err}");
            }
        }
    }

    #[test]
    fn bicycle_full_circle_closes() {
        let (wheelbase, delta, v) = (0.65, 0.3, 1.2);
        let k = Kinematics::Bicycle { wheelbase };
        let u = Control { v, steer: delta };
        let period = TAU / (v * delta.tan() / wheelbase);
        let radius = wheelbase / delta.tan();
        let s0 = Pose::new(1.0, -2.0, 0.4);
        let n = 37;
        let mut path = [Pose::default(); 37];
        k.rollout(s0, &[u; 37], period / n as f64, &mut path);
        let end = path[n - 1];
        assert!(
            (end.x - s0.x).abs() < 1e-9 && (end.y - s0.y).abs() < 1e-9,
            "{end:?}"
        );
        assert!(
            (end.theta - (s0.theta + TAU)).abs() < 1e-9,
            "theta must not wrap"
        );
        // Half a period later the robot is diametrically opposite, on the left (CCW turn).
        let half = k.step(s0, u, period / 2.0);
        let left = Vector3::new(-s0.theta.sin(), s0.theta.cos(), 0.0) * (2.0 * radius);
        assert!((half.to_vector() - s0.to_vector() - left - Vector3::z() * PI).amax() < 1e-9);
    }

    #[test]
    fn straight_line_and_spin_in_place() {
        let s = Pose::new(1.0, 2.0, PI / 2.0);
        let bike = Kinematics::Bicycle { wheelbase: 0.5 };
        let straight = bike.step(
            s,
            Control {
                v: -1.5,
                steer: 0.0,
            },
            2.0,
        );
        assert!((straight.to_vector() - Vector3::new(1.0, -1.0, PI / 2.0)).amax() < 1e-12);
        let spin = Kinematics::DiffDrive.step(s, Control { v: 0.0, steer: 4.0 }, 1.0);
        assert_eq!((spin.x, spin.y, spin.theta), (1.0, 2.0, PI / 2.0 + 4.0));
        assert_eq!(bike.yaw_rate(Control { v: 0.0, steer: 0.4 }), 0.0);
    }

    #[test]
    fn rollout_matches_repeated_steps() {
        let mut rng = Rng(3);
        for k in &MODELS {
            let controls: [Control; 12] = core::array::from_fn(|i| random_control(&mut rng, i));
            let s0 = random_pose(&mut rng);
            let mut out = [Pose::default(); 12];
            k.rollout(s0, &controls, 0.1, &mut out);
            let mut s = s0;
            for (u, got) in controls.iter().zip(&out) {
                s = k.step(s, *u, 0.1);
                assert_eq!(*got, s);
            }
        }
    }

    #[test]
    fn wrap_angle_properties() {
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(-PI), PI);
        assert_eq!(wrap_angle(0.0), 0.0);
        assert_eq!(wrap_angle(3.0 * PI), PI);
        assert!((wrap_angle(TAU + 0.5) - 0.5).abs() < 1e-15);
        assert!((wrap_angle(-TAU - 0.5) + 0.5).abs() < 1e-15);
        assert!(wrap_angle(f64::NAN).is_nan() && wrap_angle(f64::INFINITY).is_nan());
        let mut rng = Rng(4);
        for _ in 0..10_000 {
            let a = rng.uniform(-1e4, 1e4);
            let w = wrap_angle(a);
            assert!(w > -PI && w <= PI, "{a} -> {w}");
            assert_eq!(wrap_angle(w), w, "idempotent");
            assert!((w.sin() - a.sin()).abs() < 1e-11 && (w.cos() - a.cos()).abs() < 1e-11);
            let small = rng.uniform(-PI, PI);
            assert_eq!(wrap_angle(small), small, "identity on (-π, π)");
        }
    }

    #[test]
    fn pose_vector_round_trip() {
        let p = Pose::new(1.5, -2.25, 7.0);
        assert_eq!(p.to_vector(), Vector3::new(1.5, -2.25, 7.0));
        assert_eq!(Pose::from_vector(&p.to_vector()), p);
    }

    #[test]
    fn non_finite_inputs_do_not_panic() {
        let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 0.0, 1e308];
        for k in [
            Kinematics::Bicycle { wheelbase: 0.0 },
            Kinematics::DiffDrive,
        ] {
            for &x in &bad {
                let s = Pose::new(x, 0.0, x);
                let u = Control { v: x, steer: x };
                let _ = (k.step(s, u, x), k.linearize(s, u, x), k.yaw_rate(u));
            }
        }
    }
}
