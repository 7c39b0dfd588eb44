//! Fixed layout of the MPC's quadratic program: where each variable and constraint row lives,
//! and where each changing coefficient sits in the CSC value arrays.
//!
//! Variables are grouped by stage h = 0..T−1: `[v_h, δ_h, x_{h+1}, y_{h+1}, θ_{h+1}, d_{h+1},
//! σ_{h+1}]`, so stage h holds the control applied at step h and the state, clearance and
//! clearance shortfall (the exact-penalty slack) of the pose it leads to. Rows follow
//! clarabel's `Ax + s = b`: 3T dynamics equalities (zero cone), then the nonnegative cone:
//! control bounds (4T), rate limits (4T), clearance bounds (2T), slack signs (T) and one
//! obstacle row per (step, point) (TK). The sparsity never changes, so one solver is built
//! once and updated in place.

use clarabel::algebra::CscMatrix;

/// Indices of the QP's variables and rows for horizon `t` and `k` points per step.
#[derive(Clone, Debug)]
pub struct Layout {
    /// Horizon T.
    pub t: usize,
    /// Obstacle points per step K.
    pub k: usize,
}

/// Control components.
pub const V: usize = 0;
/// Steering (δ or ω) component.
pub const STEER: usize = 1;

impl Layout {
    /// Variables per stage.
    pub fn stage(&self) -> usize {
        7
    }
    /// Number of variables n.
    pub fn n(&self) -> usize {
        self.t * self.stage()
    }
    /// Number of equality rows.
    pub fn m_eq(&self) -> usize {
        3 * self.t
    }
    /// Number of rows m.
    pub fn m(&self) -> usize {
        14 * self.t + self.t * self.k
    }
    /// Control component `c` applied at step h (0..T).
    pub fn u(&self, h: usize, c: usize) -> usize {
        h * self.stage() + c
    }
    /// State component `j` (x, y, θ) of pose h (1..=T).
    pub fn s(&self, h: usize, j: usize) -> usize {
        (h - 1) * self.stage() + 2 + j
    }
    /// Claimed clearance d_h of pose h (1..=T).
    pub fn d(&self, h: usize) -> usize {
        (h - 1) * self.stage() + 5
    }
    /// Clearance shortfall σ_h of pose h (1..=T): how far the clearance d_h is below d_min.
    pub fn sigma(&self, h: usize) -> usize {
        (h - 1) * self.stage() + 6
    }
    /// Dynamics row of state component j reached by step h (0..T).
    pub fn row_dyn(&self, h: usize, j: usize) -> usize {
        3 * h + j
    }
    /// Bound row `±u_{h,c} ≤ max` (`neg` selects the lower bound).
    pub fn row_ubox(&self, h: usize, c: usize, neg: bool) -> usize {
        self.m_eq() + 4 * h + 2 * c + neg as usize
    }
    /// Rate row `±(u_{h,c} − u_{h−1,c}) ≤ rate·dt`.
    pub fn row_rate(&self, h: usize, c: usize, neg: bool) -> usize {
        self.m_eq() + 4 * self.t + 4 * h + 2 * c + neg as usize
    }
    /// Clearance row of pose h: `d_h ≤ d_max`, or with `neg` `−d_h − σ_h ≤ −d_min`.
    pub fn row_dbox(&self, h: usize, neg: bool) -> usize {
        self.m_eq() + 8 * self.t + 2 * (h - 1) + neg as usize
    }
    /// Sign row of the shortfall of pose h: `−σ_h ≤ 0`.
    pub fn row_sigma(&self, h: usize) -> usize {
        self.m_eq() + 10 * self.t + h - 1
    }
    /// Obstacle row of point i at pose h: `d_h − gᵀs_h ≤ sd − gᵀs̄_h` (the clearance is at
    /// most the linearised distance of every point chosen for the step).
    pub fn row_obs(&self, h: usize, i: usize) -> usize {
        self.m_eq() + 11 * self.t + (h - 1) * self.k + i
    }
}

/// Positions in the CSC value array of the coefficients that change every tick.
#[derive(Clone, Debug)]
pub struct Slots {
    /// `−A_h[j][l]` of the dynamics row (h ≥ 1), index `((h−1)·3 + j)·3 + l`.
    pub dyn_state: Vec<usize>,
    /// `−B_h[j][c]`, index `(h·3 + j)·2 + c`.
    pub dyn_control: Vec<usize>,
    /// `−g_l` of obstacle row (h, i), index `((h−1)·K + i)·3 + l`.
    pub obs_grad: Vec<usize>,
}

/// Builds the constraint matrix pattern (placeholder values for the changing entries) and the
/// positions of the changing entries.
pub fn constraint_matrix(l: &Layout) -> (CscMatrix<f64>, Slots) {
    let mut tri = Triplets::default();
    let mut dyn_state = Vec::with_capacity(9 * l.t);
    let mut dyn_control = Vec::with_capacity(6 * l.t);
    let mut obs_grad = Vec::with_capacity(3 * l.t * l.k);
    for h in 0..l.t {
        for j in 0..3 {
            let row = l.row_dyn(h, j);
            tri.push(row, l.s(h + 1, j), 1.0);
            if h >= 1 {
                for c in 0..3 {
                    dyn_state.push(tri.push(row, l.s(h, c), if c == j { -1.0 } else { 0.0 }));
                }
            }
            for c in 0..2 {
                dyn_control.push(tri.push(row, l.u(h, c), -0.1));
            }
        }
        for c in 0..2 {
            for neg in [false, true] {
                let sign = if neg { -1.0 } else { 1.0 };
                tri.push(l.row_ubox(h, c, neg), l.u(h, c), sign);
                tri.push(l.row_rate(h, c, neg), l.u(h, c), sign);
                if h >= 1 {
                    tri.push(l.row_rate(h, c, neg), l.u(h - 1, c), -sign);
                }
            }
        }
        let p = h + 1;
        tri.push(l.row_dbox(p, false), l.d(p), 1.0);
        tri.push(l.row_dbox(p, true), l.d(p), -1.0);
        tri.push(l.row_dbox(p, true), l.sigma(p), -1.0);
        tri.push(l.row_sigma(p), l.sigma(p), -1.0);
        for i in 0..l.k {
            let row = l.row_obs(p, i);
            tri.push(row, l.d(p), 1.0);
            for j in 0..3 {
                obs_grad.push(tri.push(row, l.s(p, j), -0.5));
            }
        }
    }
    let (a, position) = tri.into_csc(l.m(), l.n());
    let remap = |v: Vec<usize>| v.into_iter().map(|i| position[i]).collect();
    let slots = Slots {
        dyn_state: remap(dyn_state),
        dyn_control: remap(dyn_control),
        obs_grad: remap(obs_grad),
    };
    (a, slots)
}

/// The cost matrix pattern: the diagonal, upper triangular as clarabel wants it.
pub fn cost_matrix(n: usize) -> CscMatrix<f64> {
    CscMatrix::new(n, n, (0..=n).collect(), (0..n).collect(), vec![1.0; n])
}

#[derive(Default)]
struct Triplets {
    entries: Vec<(usize, usize, f64)>,
}

impl Triplets {
    /// Adds an entry and returns its insertion index.
    fn push(&mut self, row: usize, col: usize, value: f64) -> usize {
        self.entries.push((row, col, value));
        self.entries.len() - 1
    }

    /// Column-major CSC with explicit zeros kept, and each entry's position in `nzval`.
    fn into_csc(self, m: usize, n: usize) -> (CscMatrix<f64>, Vec<usize>) {
        let mut order: Vec<usize> = (0..self.entries.len()).collect();
        order.sort_by_key(|&i| (self.entries[i].1, self.entries[i].0));
        let mut position = vec![0; self.entries.len()];
        let mut colptr = vec![0; n + 1];
        let mut rowval = Vec::with_capacity(order.len());
        let mut nzval = Vec::with_capacity(order.len());
        for (pos, &i) in order.iter().enumerate() {
            let (row, col, value) = self.entries[i];
            position[i] = pos;
            colptr[col + 1] += 1;
            rowval.push(row);
            nzval.push(value);
        }
        for c in 0..n {
            colptr[c + 1] += colptr[c];
        }
        (CscMatrix::new(m, n, colptr, rowval, nzval), position)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_cover_each_variable_and_row_once() {
        let l = Layout { t: 4, k: 3 };
        let mut vars = vec![0; l.n()];
        for h in 0..l.t {
            vars[l.u(h, V)] += 1;
            vars[l.u(h, STEER)] += 1;
            let p = h + 1;
            (0..3).for_each(|j| vars[l.s(p, j)] += 1);
            vars[l.d(p)] += 1;
            vars[l.sigma(p)] += 1;
        }
        assert!(vars.iter().all(|&c| c == 1));
        let mut rows = vec![0; l.m()];
        for h in 0..l.t {
            (0..3).for_each(|j| rows[l.row_dyn(h, j)] += 1);
            for c in 0..2 {
                for neg in [false, true] {
                    rows[l.row_ubox(h, c, neg)] += 1;
                    rows[l.row_rate(h, c, neg)] += 1;
                }
            }
            rows[l.row_dbox(h + 1, false)] += 1;
            rows[l.row_dbox(h + 1, true)] += 1;
            rows[l.row_sigma(h + 1)] += 1;
            (0..l.k).for_each(|i| rows[l.row_obs(h + 1, i)] += 1);
        }
        assert!(rows.iter().all(|&c| c == 1));
    }

    #[test]
    fn slots_point_at_their_entries() {
        let l = Layout { t: 3, k: 2 };
        let (a, slots) = constraint_matrix(&l);
        a.check_format().unwrap();
        let row_of = |pos: usize| a.rowval[pos];
        let col_of = |pos: usize| (0..a.n).find(|&c| a.colptr[c + 1] > pos).unwrap();
        // Stage index (h − 1)·K + i for pose h = 2, point i = 1.
        let pos = slots.obs_grad[(l.k + 1) * 3 + 2];
        assert_eq!((row_of(pos), col_of(pos)), (l.row_obs(2, 1), l.s(2, 2)));
        // ((h − 1)·3 + j)·3 + l for h = 2, j = 1, l = 0.
        let pos = slots.dyn_state[(3 + 1) * 3];
        assert_eq!((row_of(pos), col_of(pos)), (l.row_dyn(2, 1), l.s(2, 0)));
        let pos = slots.dyn_control[(3 + 2) * 2 + 1];
        assert_eq!((row_of(pos), col_of(pos)), (l.row_dyn(1, 2), l.u(1, STEER)));
    }
}
