//! LU solve of a banded square system held in dense row-major storage.
//!
//! The sensitivity system of the MPC is block-banded when its unknowns are ordered by horizon
//! step, so Gaussian elimination with partial pivoting only touches entries within the band:
//! O(N·w²) work for half-bandwidth w instead of O(N³). Storage is dense (sized once at
//! construction by the caller) so the routine allocates nothing.

/// The system is singular to working precision at this elimination step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Singular {
    /// Elimination step (column) at which no usable pivot was found.
    pub column: usize,
}

/// Solves `A x = rhs` in place for an `n × n` matrix stored row-major in `a[..n*n]` with
/// lower and upper half-bandwidth at most `w` (entries with |i − j| > w are zero).
/// On return `rhs` holds x and `a` holds the U factor (the L multipliers are applied to `rhs`
/// on the fly and not kept).
pub fn solve(a: &mut [f64], n: usize, w: usize, rhs: &mut [f64]) -> Result<(), Singular> {
    debug_assert!(a.len() >= n * n && rhs.len() >= n);
    let scale = a[..n * n].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let tiny = scale * 1e-14;
    for k in 0..n {
        let last_row = (k + w).min(n - 1);
        // Row swaps move rows of width up to 2w+1 right of the diagonal (LAPACK's gbtrf fill).
        let last_col = (k + 2 * w).min(n - 1);
        let pivot = (k..=last_row)
            .max_by(|&i, &j| a[i * n + k].abs().total_cmp(&a[j * n + k].abs()))
            .unwrap_or(k);
        let magnitude = a[pivot * n + k].abs();
        if magnitude.is_nan() || magnitude <= tiny {
            return Err(Singular { column: k });
        }
        if pivot != k {
            for j in k..=last_col {
                a.swap(k * n + j, pivot * n + j);
            }
            rhs.swap(k, pivot);
        }
        let diag = a[k * n + k];
        for i in k + 1..=last_row {
            let factor = a[i * n + k] / diag;
            if factor == 0.0 {
                continue;
            }
            a[i * n + k] = 0.0;
            for j in k + 1..=last_col {
                a[i * n + j] -= factor * a[k * n + j];
            }
            rhs[i] -= factor * rhs[k];
        }
    }
    for k in (0..n).rev() {
        let last_col = (k + 2 * w).min(n - 1);
        let mut sum = rhs[k];
        for j in k + 1..=last_col {
            sum -= a[k * n + j] * rhs[j];
        }
        rhs[k] = sum / a[k * n + k];
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    use crate::test_rng::Rng;

    #[test]
    fn matches_dense_lu_on_random_banded_saddle_systems() {
        let mut rng = Rng(7);
        for (n, w) in [(1, 0), (5, 1), (40, 6), (120, 14)] {
            let mut a = vec![0.0; n * n];
            for i in 0..n {
                for j in i.saturating_sub(w)..=(i + w).min(n - 1) {
                    // Every third diagonal zero, as for the multiplier rows of a KKT system.
                    a[i * n + j] = if i == j && i % 3 == 2 {
                        0.0
                    } else {
                        rng.uniform(-1.0, 1.0)
                    };
                }
            }
            let rhs: Vec<f64> = (0..n).map(|_| rng.uniform(-1.0, 1.0)).collect();
            let dense = DMatrix::from_row_slice(n, n, &a);
            let want = dense
                .clone()
                .lu()
                .solve(&DVector::from_vec(rhs.clone()))
                .unwrap();
            let mut x = rhs.clone();
            solve(&mut a, n, w, &mut x).unwrap();
            let residual = &dense * DVector::from_vec(x.clone()) - DVector::from_vec(rhs);
            assert!(residual.amax() < 1e-9, "n={n} residual {}", residual.amax());
            for (got, want) in x.iter().zip(want.iter()) {
                assert!((got - want).abs() < 1e-8 * (1.0 + want.abs()));
            }
        }
    }

    #[test]
    fn reports_a_singular_system() {
        let mut a = vec![1.0, 2.0, 2.0, 4.0];
        let mut rhs = vec![1.0, 1.0];
        assert_eq!(solve(&mut a, 2, 1, &mut rhs), Err(Singular { column: 1 }));
    }
}
