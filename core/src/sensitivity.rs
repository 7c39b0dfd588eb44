//! Exact gradient of the SERP self-evolution loss through the MPC (paper eq. `loss`):
//!
//! ```text
//! L(P) = Σ_h α‖s_h − s*_h‖² + β(v_h − v*_h)² − γ|d_h|  +  ω‖s_T − s_goal‖
//! ```
//!
//! with respect to P = {q_s, p_v, η} and the clearance bounds d_max and d_min, by implicit
//! differentiation of the KKT conditions of the last tick's final QP (OptNet; Amos & Kolter
//! 2017). The active set is read from clarabel's primal–dual solution (a row is active when
//! its dual exceeds its slack): active obstacle rows `d_h ≤ dist_{h,i}`, the clearance bounds
//! and the shortfall's sign row enter as equality constraints. One factorisation of the
//! reduced system
//!
//! ```text
//! [ H    G_𝒜ᵀ ] [d_x]     [∇ₓL]
//! [ G_𝒜  −δI  ] [d_λ] = − [ 0 ]      ∂L/∂θ = d_xᵀ(∂P/∂θ x* + ∂q/∂θ),  ∂L/∂b_j = −d_λj
//! ```
//!
//! gives all five derivatives (δ = 1e-10 regularises dependent active rows). Unknowns are
//! ordered by horizon step, so the system is banded and solved in O(T·w²) by [`crate::banded`].
//! The gradient is that of the final QP at its fixed linearisation point and obstacle choice;
//! [`crate::mpc::Mpc::resolve`] re-solves exactly that QP, so finite differences can check it.

use crate::banded;
use crate::kinematics::{Pose, wrap_angle};
use crate::mpc::Mpc;
use crate::mpc::layout::{Layout, STEER, V};
use serde::{Deserialize, Serialize};
use std::fmt;

/// Regularisation of the multiplier block.
const DELTA: f64 = 1e-10;

/// Loss weights (α, β, γ, ω) of the self-evolution loss; ASE's advisor may change them.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LossWeights {
    /// Path-tracking weight α [1/m²].
    pub alpha: f64,
    /// Speed-tracking weight β [s²/m²].
    pub beta: f64,
    /// Clearance reward γ [1/m].
    pub gamma: f64,
    /// Terminal goal-distance weight ω [1/m].
    pub omega: f64,
}

impl Default for LossWeights {
    fn default() -> Self {
        LossWeights {
            alpha: 1.0,
            beta: 1.0,
            gamma: 1.0,
            omega: 1.0,
        }
    }
}

/// ∂L/∂(q_s, p_v, η, d_max, d_min).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ParamGradient {
    /// ∂L/∂q_s.
    pub q_s: f64,
    /// ∂L/∂p_v.
    pub p_v: f64,
    /// ∂L/∂η.
    pub eta: f64,
    /// ∂L/∂d_max.
    pub d_max: f64,
    /// ∂L/∂d_min.
    #[serde(default)]
    pub d_min: f64,
}

/// Loss value and gradient at the last plan.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LossGradient {
    /// L at the last plan.
    pub loss: f64,
    /// Its gradient.
    pub grad: ParamGradient,
}

/// Why no gradient could be computed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SensitivityError {
    /// The MPC has no solved tick.
    NoPlan,
    /// The sensitivity was built for another horizon / point count.
    LayoutMismatch,
    /// The reduced KKT system is singular (degenerate active set).
    Singular { column: usize },
    /// Goal pose or weights not finite.
    NonFinite,
}

impl fmt::Display for SensitivityError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SensitivityError::NoPlan => write!(f, "no solved MPC tick to differentiate"),
            SensitivityError::LayoutMismatch => write!(f, "sensitivity built for another MPC"),
            SensitivityError::Singular { column } => {
                write!(
                    f,
                    "KKT system singular at column {column} (degenerate active set)"
                )
            }
            SensitivityError::NonFinite => write!(f, "goal or loss weights not finite"),
        }
    }
}

impl std::error::Error for SensitivityError {}

/// Workspace for the gradient, sized once for an MPC's layout. Allocates nothing per call.
pub struct Sensitivity {
    t: usize,
    k: usize,
    capacity: usize,
    matrix: Vec<f64>,
    rhs: Vec<f64>,
    /// Reduced index of each primal variable of the QP (`usize::MAX` for eliminated slacks).
    index: Vec<usize>,
    /// Active `d ≤ d_max` rows: reduced index of their multiplier.
    dmax_rows: Vec<usize>,
    /// Active `d + σ ≥ d_min` rows: reduced index of their multiplier.
    dmin_rows: Vec<usize>,
    /// The active rows of one step with their reduced index.
    rows: Vec<(usize, usize)>,
    size: usize,
    band: usize,
    /// Leading part of `matrix` written by the last call (cleared by the next).
    used: usize,
    /// Kinks of the last call's solution (see [`Sensitivity::kinks`]).
    kinks: usize,
}

/// Loss value of the MPC's current plan.
pub fn loss(mpc: &Mpc, w: &LossWeights, goal: Pose) -> Result<f64, SensitivityError> {
    check_finite(mpc, w, goal)?;
    let v = mpc.internals();
    Ok(loss_terms(v.layout, v.x, v.reference, w, goal))
}

/// Whether a row with multiplier `z` and slack `s` is neither clearly active nor inactive.
fn ambiguous(z: f64, s: f64) -> bool {
    let (small, large) = (z.min(s), z.max(s));
    small > 1e-9 && small > 1e-2 * large
}

fn check_finite(mpc: &Mpc, w: &LossWeights, goal: Pose) -> Result<(), SensitivityError> {
    if !mpc.internals().solved {
        return Err(SensitivityError::NoPlan);
    }
    let values = [
        w.alpha, w.beta, w.gamma, w.omega, goal.x, goal.y, goal.theta,
    ];
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(SensitivityError::NonFinite)
    }
}

fn loss_terms(
    l: &Layout,
    x: &[f64],
    reference: &[crate::mpc::RefPoint],
    w: &LossWeights,
    goal: Pose,
) -> f64 {
    let mut total = 0.0;
    for h in 0..l.t {
        let r = reference[h];
        let target = [r.pose.x, r.pose.y, r.pose.theta];
        for (j, want) in target.iter().enumerate() {
            total += w.alpha * (x[l.s(h + 1, j)] - want).powi(2);
        }
        total += w.beta * (x[l.u(h, V)] - r.v).powi(2);
        total -= w.gamma * x[l.d(h + 1)].abs();
    }
    total + w.omega * goal_error(l, x, goal).norm()
}

/// s_T − s_goal with the heading difference wrapped.
fn goal_error(l: &Layout, x: &[f64], goal: Pose) -> nalgebra::Vector3<f64> {
    nalgebra::Vector3::new(
        x[l.s(l.t, 0)] - goal.x,
        x[l.s(l.t, 1)] - goal.y,
        wrap_angle(x[l.s(l.t, 2)] - goal.theta),
    )
}

impl Sensitivity {
    /// Workspace for `mpc`'s layout.
    pub fn new(mpc: &Mpc) -> Self {
        let l = mpc.layout();
        let capacity = l.t * (l.stage() + Self::rows_per_step(l));
        Sensitivity {
            t: l.t,
            k: l.k,
            capacity,
            matrix: vec![0.0; capacity * capacity],
            rhs: vec![0.0; capacity],
            index: vec![usize::MAX; l.n()],
            dmax_rows: Vec::with_capacity(l.t),
            dmin_rows: Vec::with_capacity(l.t),
            rows: Vec::with_capacity(Self::rows_per_step(l)),
            size: 0,
            band: 0,
            used: 0,
            kinks: 0,
        }
    }

    /// How far the last gradient's solution is from a smooth point of the QP's solution map:
    /// rows whose multiplier and slack are within a factor 100 of each other (neither
    /// clearly active nor inactive), plus active obstacle rows beyond two in a step (points tied for the nearest,
    /// e.g. a wall parallel to the robot's side: dependent rows). At a kink the loss is not
    /// differentiable and the gradient is one element of its generalised gradient; ASE's line
    /// search still only accepts steps that lower the loss.
    pub fn kinks(&self) -> usize {
        self.kinks
    }

    /// Most rows of one step that can be active: 8 control bounds and rates, 3 dynamics,
    /// 2 clearance bounds, the shortfall's sign, K obstacle rows.
    fn rows_per_step(l: &Layout) -> usize {
        14 + l.k
    }

    /// Loss and its exact gradient at `mpc`'s last plan.
    pub fn gradient(
        &mut self,
        mpc: &Mpc,
        w: &LossWeights,
        goal: Pose,
    ) -> Result<LossGradient, SensitivityError> {
        check_finite(mpc, w, goal)?;
        let v = mpc.internals();
        if v.layout.t != self.t || v.layout.k != self.k {
            return Err(SensitivityError::LayoutMismatch);
        }
        self.assemble(mpc);
        self.write_loss_gradient(mpc, w, goal);
        let n = self.size;
        banded::solve(&mut self.matrix[..n * n], n, self.band, &mut self.rhs[..n])
            .map_err(|e| SensitivityError::Singular { column: e.column })?;
        Ok(LossGradient {
            loss: loss_terms(v.layout, v.x, v.reference, w, goal),
            grad: self.param_gradient(mpc),
        })
    }

    /// Orders unknowns by step and fills the reduced KKT matrix.
    fn assemble(&mut self, mpc: &Mpc) {
        let v = mpc.internals();
        let l = v.layout;
        let active = |row: usize| v.z[row] > v.s[row];
        self.matrix[..self.used].iter_mut().for_each(|m| *m = 0.0);
        self.size = 0;
        self.band = 0;
        self.dmax_rows.clear();
        self.dmin_rows.clear();
        self.kinks = (l.m_eq()..l.m())
            .filter(|&row| ambiguous(v.z[row], v.s[row]))
            .count();
        // Pass 1 numbers a step's unknowns; its rows need every index of step h and h−1.
        for h in 0..l.t {
            let p = h + 1;
            self.rows.clear();
            for c in [V, STEER] {
                self.index[l.u(h, c)] = self.next();
            }
            for c in [V, STEER] {
                for neg in [false, true] {
                    for row in [l.row_ubox(h, c, neg), l.row_rate(h, c, neg)] {
                        self.push_row_if(active(row), row);
                    }
                }
            }
            for j in 0..3 {
                self.push_row_if(true, l.row_dyn(h, j));
            }
            for j in 0..3 {
                self.index[l.s(p, j)] = self.next();
            }
            self.index[l.d(p)] = self.next();
            self.index[l.sigma(p)] = self.next();
            let bounds = [l.row_dbox(p, false), l.row_dbox(p, true), l.row_sigma(p)];
            let obstacles = (0..l.k).map(|i| l.row_obs(p, i));
            for row in bounds.into_iter().chain(obstacles) {
                self.push_row_if(active(row), row);
            }
            let tied = self.rows.iter().filter(|&&(row, _)| row >= l.row_obs(p, 0));
            self.kinks += tied.count().saturating_sub(2);
            for n in 0..self.rows.len() {
                let (row, r) = self.rows[n];
                if row == l.row_dbox(p, false) {
                    self.dmax_rows.push(r);
                } else if row == l.row_dbox(p, true) {
                    self.dmin_rows.push(r);
                }
                self.add(r, r, -DELTA);
                self.constraint_row(mpc, h, row, r);
            }
            self.hessian_block(mpc, p);
        }
        self.used = self.size * self.capacity;
    }

    /// Numbers `row` as a multiplier of the current step when it is active.
    fn push_row_if(&mut self, active: bool, row: usize) {
        if active {
            let r = self.next();
            self.rows.push((row, r));
        }
    }

    fn next(&mut self) -> usize {
        self.size += 1;
        debug_assert!(self.size <= self.capacity);
        self.size - 1
    }

    /// Adds to entry (i, j), stored at the capacity stride until [`Self::pack`] (the size is
    /// only known once every unknown is numbered).
    fn add(&mut self, i: usize, j: usize, value: f64) {
        self.matrix[i * self.capacity + j] += value;
        self.band = self.band.max(i.abs_diff(j));
    }

    /// Writes the symmetric pair of entries for one constraint row with reduced index r.
    fn constraint_row(&mut self, mpc: &Mpc, h: usize, row: usize, r: usize) {
        let v = mpc.internals();
        let l = v.layout;
        let put = |s: &mut Self, var: usize, value: f64| {
            let c = s.index[var];
            s.add(r, c, value);
            s.add(c, r, value);
        };
        if row < l.m_eq() {
            let j = row - 3 * h;
            put(self, l.s(h + 1, j), 1.0);
            for c in [V, STEER] {
                put(
                    self,
                    l.u(h, c),
                    v.a[v.slots.dyn_control[(h * 3 + j) * 2 + c]],
                );
            }
            if h >= 1 {
                for c in 0..3 {
                    put(
                        self,
                        l.s(h, c),
                        v.a[v.slots.dyn_state[((h - 1) * 3 + j) * 3 + c]],
                    );
                }
            }
            return;
        }
        for c in [V, STEER] {
            for neg in [false, true] {
                let sign = if neg { -1.0 } else { 1.0 };
                if row == l.row_ubox(h, c, neg) {
                    put(self, l.u(h, c), sign);
                } else if row == l.row_rate(h, c, neg) {
                    put(self, l.u(h, c), sign);
                    if h >= 1 {
                        put(self, l.u(h - 1, c), -sign);
                    }
                }
            }
        }
        let p = h + 1;
        if row == l.row_dbox(p, false) {
            put(self, l.d(p), 1.0);
        } else if row == l.row_dbox(p, true) {
            put(self, l.d(p), -1.0);
            put(self, l.sigma(p), -1.0);
        } else if row == l.row_sigma(p) {
            put(self, l.sigma(p), -1.0);
        } else if row >= l.row_obs(p, 0) {
            let i = row - l.row_obs(p, 0);
            put(self, l.d(p), 1.0);
            for j in 0..3 {
                put(
                    self,
                    l.s(p, j),
                    v.a[v.slots.obs_grad[((p - 1) * l.k + i) * 3 + j]],
                );
            }
        }
    }

    /// Diagonal of P for u_{p−1}, s_p, d_p and σ_p (P is diagonal).
    fn hessian_block(&mut self, mpc: &Mpc, p: usize) {
        let v = mpc.internals();
        let l = v.layout;
        let vars = [
            l.s(p, 0),
            l.s(p, 1),
            l.s(p, 2),
            l.d(p),
            l.sigma(p),
            l.u(p - 1, V),
            l.u(p - 1, STEER),
        ];
        for var in vars {
            let i = self.index[var];
            self.add(i, i, v.p[var]);
        }
    }

    /// Right-hand side −∇ₓL in the primal positions, then packs the matrix densely.
    fn write_loss_gradient(&mut self, mpc: &Mpc, w: &LossWeights, goal: Pose) {
        let v = mpc.internals();
        let (l, x) = (v.layout, v.x);
        self.rhs[..self.size].iter_mut().for_each(|r| *r = 0.0);
        for h in 0..l.t {
            let r = v.reference[h];
            let target = [r.pose.x, r.pose.y, r.pose.theta];
            for (j, want) in target.iter().enumerate() {
                self.rhs[self.index[l.s(h + 1, j)]] -= 2.0 * w.alpha * (x[l.s(h + 1, j)] - want);
            }
            self.rhs[self.index[l.u(h, V)]] -= 2.0 * w.beta * (x[l.u(h, V)] - r.v);
            let d = x[l.d(h + 1)];
            if d != 0.0 {
                self.rhs[self.index[l.d(h + 1)]] += w.gamma * d.signum();
            }
        }
        let e = goal_error(l, x, goal);
        let norm = e.norm();
        if norm > 0.0 {
            for j in 0..3 {
                self.rhs[self.index[l.s(l.t, j)]] -= w.omega * e[j] / norm;
            }
        }
        self.pack();
    }

    /// Moves the `size × size` leading block from capacity stride to a packed row-major array.
    fn pack(&mut self) {
        let (n, cap) = (self.size, self.capacity);
        for i in 1..n {
            self.matrix.copy_within(i * cap..i * cap + n, i * n);
        }
    }

    fn param_gradient(&self, mpc: &Mpc) -> ParamGradient {
        let v = mpc.internals();
        let (l, x, dx) = (v.layout, v.x, &self.rhs);
        let mut g = ParamGradient::default();
        for h in 0..l.t {
            let r = v.reference[h];
            let target = [r.pose.x, r.pose.y, r.pose.theta];
            for (j, want) in target.iter().enumerate() {
                let var = l.s(h + 1, j);
                g.q_s += dx[self.index[var]] * 2.0 * (x[var] - want);
            }
            let var = l.u(h, V);
            g.p_v += dx[self.index[var]] * 2.0 * (x[var] - r.v);
            g.eta -= dx[self.index[l.d(h + 1)]];
        }
        // b of the d_max row is +d_max, of the d_min row −d_min.
        g.d_max = -self.dmax_rows.iter().map(|&r| dx[r]).sum::<f64>();
        g.d_min = self.dmin_rows.iter().map(|&r| dx[r]).sum::<f64>();
        g
    }
}
