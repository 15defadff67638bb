//! The working-set subproblem and its linear algebra.
//!
//! With B the fixed and F the free variables and R the working rows, the working-set
//! subproblem is an equality QP, solved by the Schur-complement ("range-space") method of
//! Nocedal & Wright (2006, *Numerical Optimization*, §16.2) with H = diag(h) inverted
//! explicitly:
//!
//! ```text
//! S·λ_R = b_R − A_RB·x_B + A_RF·H_F⁻¹·g_F,     S = A_RF·H_F⁻¹·A_RFᵀ      (|R| ≤ 12)
//! x_F   = H_F⁻¹·(A_RFᵀ·λ_R − g_F),             ν_B = H_B·x_B + g_B − A_RBᵀ·λ_R
//! ```
//!
//! `S` is a principal submatrix of the Gram matrix `G = A·H_F⁻¹·Aᵀ` of the general rows. `G`
//! is rebuilt once per solve for the working rows (a row that is not working gets its entries
//! when it is added), and kept current by rank-one updates when a variable is fixed or freed
//! (`G ∓= a_{·i}·a_{·i}ᵀ/hᵢ`), so adding or dropping a bound costs O(m²), not O(n·m²). `S` is
//! factorised by a fixed-size Cholesky with a relative pivot test; a row whose pivot falls
//! below [`Tolerances::dependence`] is linearly dependent on the rows before it (equality rows
//! come first) and is left out of the working set. A left-out equality row stays a
//! constraint: if it is violated it is added later by the dual step like any other, and if it
//! is inconsistent the dual step proves infeasibility.
//!
//! Owns G (its rebuild and rank-one updates), the Cholesky factor of S with its pivot tests,
//! the Schur solve, and the subproblem solve that yields λ_R, x_F and ν_B. Assumes what the GI
//! iteration in the parent file guarantees: the per-revision data is current (`prepare`), every
//! fixed variable's x is at its bound, and G matches the working set, because every refresh
//! starts with `rebuild_gram`, fixing or freeing a variable goes through
//! `update_gram_for_variable` and an added row through `ensure_gram_row` (a dropped row needs
//! nothing: its entries stay valid for when it comes back).
//!
//! [`Tolerances::dependence`]: super::Tolerances::dependence

use super::super::kernels::{axpy, dot, max_abs_and_gradient};
use super::super::{MAX_ROWS, QpProblem, VariableStatus};
use super::{ActiveSetSolver, QpStatus};

/// Pivot test used when refactorising a working set that is independent in exact arithmetic
/// (after a drop, or an add that passed the curvature test): only a numerically zero pivot,
/// relative to the row's scale, is a breakdown.
const BREAKDOWN_PIVOT: f64 = 1e-14;

impl ActiveSetSolver {
    /// G = A·H_F⁻¹·Aᵀ from scratch among the working rows (a scaled row and one dot product
    /// per pair); other rows are computed if and when they are added.
    pub(super) fn rebuild_gram(&mut self, p: &QpProblem) {
        let n = p.n;
        for i in 0..n {
            let free = self.working.variable_status[i] == VariableStatus::Free;
            self.free_weight[i] = if free {
                self.derived.inverse_hessian[i]
            } else {
                0.0
            };
            self.fixed_mask[i] = if free { 0.0 } else { 1.0 };
        }
        let m = p.m_eq + p.m_in;
        self.gram_rows[..m].copy_from_slice(&self.working.row_in_working_set[..m]);
        for j in 0..m {
            if !self.gram_rows[j] {
                continue;
            }
            let row_j = p.row(j);
            for (s, (a, w)) in self
                .scratch
                .iter_mut()
                .zip(row_j.iter().zip(&self.free_weight))
            {
                *s = a * w;
            }
            for k in j..m {
                if self.gram_rows[k] {
                    let value = dot(&self.scratch[..n], p.row(k));
                    self.gram[j][k] = value;
                    self.gram[k][j] = value;
                }
            }
        }
        self.gram_updated = false;
    }

    /// Computes G's entries between row `q` and the rows already computed, if not done yet.
    pub(super) fn ensure_gram_row(&mut self, p: &QpProblem, q: usize) {
        if self.gram_rows[q] {
            return;
        }
        let n = p.n;
        for (s, (a, w)) in self
            .scratch
            .iter_mut()
            .zip(p.row(q).iter().zip(&self.free_weight))
        {
            *s = a * w;
        }
        self.gram_rows[q] = true;
        for k in 0..p.m_eq + p.m_in {
            if self.gram_rows[k] {
                let value = dot(&self.scratch[..n], p.row(k));
                self.gram[q][k] = value;
                self.gram[k][q] = value;
            }
        }
    }

    /// Fixes (`freeing == false`) or frees variable `i`: G ∓= a_{·i}·a_{·i}ᵀ/hᵢ.
    pub(super) fn update_gram_for_variable(&mut self, p: &QpProblem, i: usize, freeing: bool) {
        let weight = if freeing {
            self.derived.inverse_hessian[i]
        } else {
            -self.derived.inverse_hessian[i]
        };
        self.free_weight[i] = if freeing {
            self.derived.inverse_hessian[i]
        } else {
            0.0
        };
        self.fixed_mask[i] = if freeing { 0.0 } else { 1.0 };
        let m = p.m_eq + p.m_in;
        let mut column = [0.0; MAX_ROWS];
        for (j, c) in column.iter_mut().enumerate().take(m) {
            *c = p.entry(j, i);
        }
        for (gram_row, &c) in self.gram.iter_mut().zip(&column).take(m) {
            let scaled = weight * c;
            for (g, &d) in gram_row.iter_mut().zip(&column).take(m) {
                *g += scaled * d;
            }
        }
        self.gram_updated = true;
    }

    /// Cholesky factorisation of S (the working rows of G) in row order, equality rows first.
    /// A row whose pivot is not above the dependence test is linearly dependent on the rows
    /// before it: with `leave_out_dependent` it is taken out of the working set, otherwise the
    /// factorisation has broken down and the solve ends `Singular`.
    pub(super) fn factorise(
        &mut self,
        p: &QpProblem,
        leave_out_dependent: bool,
    ) -> Result<(), QpStatus> {
        let pivot_tolerance = if leave_out_dependent {
            self.tolerances.dependence
        } else {
            BREAKDOWN_PIVOT
        };
        let mut count = 0;
        for j in 0..p.m_eq + p.m_in {
            if !self.working.row_in_working_set[j] {
                continue;
            }
            for l in 0..count {
                let mut value = self.gram[j][self.working_rows[l]];
                for q in 0..l {
                    value -= self.cholesky[count][q] * self.cholesky[l][q];
                }
                self.cholesky[count][l] = value / self.cholesky[l][l];
            }
            let mut pivot = self.gram[j][j];
            for q in 0..count {
                pivot -= self.cholesky[count][q] * self.cholesky[count][q];
            }
            if pivot > pivot_tolerance * self.derived.row_scale_sq[j] && pivot > 0.0 {
                self.cholesky[count][count] = pivot.sqrt();
                self.working_rows[count] = j;
                count += 1;
            } else if leave_out_dependent {
                self.working.row_in_working_set[j] = false;
                self.row_multipliers[j] = 0.0;
            } else {
                self.working_row_count = count;
                return Err(QpStatus::Singular);
            }
        }
        self.working_row_count = count;
        Ok(())
    }

    /// Solves S·y = v in place (v in `working_rows` order) with the Cholesky factor.
    pub(super) fn solve_schur(&self, v: &mut [f64; MAX_ROWS]) {
        let count = self.working_row_count;
        // Forward substitution L·w = v, then back substitution Lᵀ·y = w.
        for k in 0..count {
            let row = &self.cholesky[k];
            let value = v[k] - dot(&row[..k], &v[..k]);
            v[k] = value / row[k];
        }
        for k in (0..count).rev() {
            let mut value = v[k];
            for (factor_row, &solved) in self.cholesky[k + 1..count].iter().zip(&v[k + 1..count]) {
                value -= factor_row[k] * solved;
            }
            v[k] = value / self.cholesky[k][k];
        }
    }

    /// The working-set subproblem (module docs): λ_R from the Schur system, then x_F and ν_B.
    pub(super) fn solve_subproblem(&mut self, p: &QpProblem) {
        let n = p.n;
        // y = H_F⁻¹·g_F on free variables and −x_B on fixed ones, so that the Schur
        // right-hand side b_R − A_RB·x_B + A_RF·H_F⁻¹·g_F is b_R + A_R·y.
        for i in 0..n {
            self.scratch[i] = self.free_weight[i] * p.linear[i] - self.fixed_mask[i] * self.x[i];
        }
        let mut rhs = [0.0; MAX_ROWS];
        for (k, value) in rhs.iter_mut().enumerate().take(self.working_row_count) {
            let j = self.working_rows[k];
            *value = p.row_rhs(j) + dot(p.row(j), &self.scratch[..n]);
        }
        self.solve_schur(&mut rhs);
        self.row_multipliers.fill(0.0);
        self.combination[..n].fill(0.0);
        for (k, &lambda) in rhs.iter().enumerate().take(self.working_row_count) {
            let j = self.working_rows[k];
            self.row_multipliers[j] = lambda;
            axpy(&mut self.combination[..n], lambda, p.row(j));
        }
        // Free: x = H⁻¹·(A_Rᵀλ − g), ν = 0. Fixed: x unchanged, ν = H·x + g − A_Rᵀλ.
        for i in 0..n {
            let mask = self.fixed_mask[i];
            let x = self.x[i] * mask + (self.combination[i] - p.linear[i]) * self.free_weight[i];
            self.x[i] = x;
            self.bound_multipliers[i] =
                mask * (p.hessian_diag[i] * x + p.linear[i] - self.combination[i]);
        }
        let (x_max, gradient_max) =
            max_abs_and_gradient(&self.x[..n], p.hessian_diag(), p.linear());
        self.x_max = x_max;
        self.gradient_scale = gradient_max.max(1.0);
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use crate::qp::test_support::{
        KKT_TOLERANCE, Shape, kkt_worst, max_abs_diff, never, oracle, random_instance,
        with_extra_row,
    };
    use crate::qp::{ActiveSetSolver, QpStatus, Start, kkt_residual};

    #[test]
    fn dependent_equality_rows_are_left_out() {
        let base = random_instance(
            5,
            Shape {
                muscles: 50,
                reserves: 5,
                m_eq: 5,
                m_in: 2,
            },
        );
        let expected = oracle(&base);
        for (scale, what) in [
            (1.0, "duplicate"),
            (-2.5, "scaled copy"),
            (0.0, "zero row, zero rhs"),
        ] {
            let p = with_extra_row(&base, 1, scale, 0.0);
            let mut solver = ActiveSetSolver::new();
            for start in [Start::Cold, Start::Warm, Start::Warm] {
                assert_eq!(
                    solver.solve(&p, start, &mut never()),
                    QpStatus::Optimal,
                    "{what}"
                );
                let dx = max_abs_diff(solver.x(), expected.x());
                assert!(dx <= 1e-6, "{what}: differs from the oracle by {dx:e}");
                let kkt = kkt_worst(&kkt_residual(&p, solver.x(), solver.multipliers()));
                assert!(kkt <= KKT_TOLERANCE, "{what}: KKT {kkt:e}");
                // The dependent copy is the row left out, with a zero multiplier.
                assert_eq!(solver.equality_multipliers()[base.m_eq()], 0.0, "{what}");
            }
        }
    }
}
