//! Problem storage: [`QpProblem`], one QP instance in fixed-capacity arrays, and what every
//! solve derives from its rows once per problem revision ([`Derived`]: 1/h, row norms, Schur
//! pivot scales and the data checks), filled by [`QpProblem::precompute`] or by a solver that
//! finds it missing or stale.
//!
//! Owns the capacities ([`MAX_VARS`], [`MAX_EQ`], [`MAX_IN`], [`MAX_ROWS`]), the data checks
//! ([`QpProblem::validate`], whose conditions `Derived::compute` folds into one flag so that a
//! solve needs no separate pass) and the revision counter: every mutable accessor that can
//! change h, a row or a bound takes a fresh revision, so derived data is never used with data
//! it was not computed from. g and b change without a new revision, because nothing derived
//! depends on them; a solve checks them itself.
//!
//! Assumes nothing about the values stored: any f64 may be written, and `validate` (or the
//! derived flag) says whether the problem can be solved. The fields are visible to the rest of
//! `qp` (and only to it), as they were when the solver shared this file, so the solver's and
//! the KKT check's loops index the fixed arrays directly.

use super::QpError;
use super::kernels::squares_and_weighted_squares;

/// Most variables (muscles + reserve actuators) a problem may have.
pub const MAX_VARS: usize = 80;
/// Most equality rows (joint-moment balance).
pub const MAX_EQ: usize = 8;
/// Most inequality rows (contact forces).
pub const MAX_IN: usize = 4;
/// Most general rows, equality and inequality together: the Schur system's largest size.
pub const MAX_ROWS: usize = MAX_EQ + MAX_IN;

/// One QP instance in fixed-capacity storage (no heap).
///
/// Only the leading `n` columns and `m_eq` / `m_in` rows are part of the problem; accessors
/// return slices of exactly that size. A new problem has h = 1, g = 0, zero rows and
/// right-hand sides, and unbounded variables.
#[derive(Debug, Clone)]
pub struct QpProblem {
    pub(super) n: usize,
    pub(super) m_eq: usize,
    pub(super) m_in: usize,
    pub(super) hessian_diag: [f64; MAX_VARS],
    pub(super) linear: [f64; MAX_VARS],
    pub(super) a_eq: [[f64; MAX_VARS]; MAX_EQ],
    pub(super) b_eq: [f64; MAX_EQ],
    pub(super) a_in: [[f64; MAX_VARS]; MAX_IN],
    pub(super) b_in: [f64; MAX_IN],
    pub(super) lower: [f64; MAX_VARS],
    pub(super) upper: [f64; MAX_VARS],
    /// Changes whenever h, a row or a bound may have changed (those mutable accessors take a
    /// fresh value; [`linear_mut`](Self::linear_mut), [`b_eq_mut`](Self::b_eq_mut) and
    /// [`b_in_mut`](Self::b_in_mut) do not), so a solver can keep its per-problem data (row
    /// norms, pivot scales, checks) across solves that differ only in g or b: the envelope's,
    /// and frames whose joint angles did not change.
    pub(super) revision: u64,
    /// Data derived from everything but g, valid while `derived.revision == revision`
    /// ([`QpProblem::precompute`]).
    pub(super) derived: Derived,
}

/// What a solve needs from a problem besides its entries, and does not change with g: 1/hᵢ,
/// row norms and Schur pivot scales, and whether the data is usable. Computed once per
/// problem revision, by [`QpProblem::precompute`] (then shared by every solver of that
/// problem) or by the solver itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Derived {
    /// The problem revision this was computed for (0: none).
    pub(super) revision: u64,
    /// The scalar conditions of [`QpProblem::validate`] hold for h and the bounds, and every
    /// row is finite (checked through the pivot scales, which are not finite if any entry is,
    /// or if an entry's square overflows). g and b are checked on every solve.
    pub(super) usable: bool,
    pub(super) inverse_hessian: [f64; MAX_VARS],
    /// ‖aⱼ‖₂ of each general row.
    pub(super) row_norm: [f64; MAX_ROWS],
    /// Σᵢ aⱼᵢ²/hᵢ over all variables: the scale of row j's Schur pivot.
    pub(super) row_scale_sq: [f64; MAX_ROWS],
}

impl Derived {
    pub(super) const NONE: Derived = Derived {
        revision: 0,
        usable: false,
        inverse_hessian: [0.0; MAX_VARS],
        row_norm: [0.0; MAX_ROWS],
        row_scale_sq: [0.0; MAX_ROWS],
    };

    pub(super) fn compute(&mut self, p: &QpProblem) {
        let n = p.n;
        let mut usable = true;
        for i in 0..n {
            let (h, lower, upper) = (p.hessian_diag[i], p.lower[i], p.upper[i]);
            usable &= (h > 0.0)
                & h.is_finite()
                & (lower <= upper)
                & (lower < f64::INFINITY)
                & (upper > f64::NEG_INFINITY);
            self.inverse_hessian[i] = 1.0 / h;
        }
        for j in 0..p.m_eq + p.m_in {
            let (squares, weighted) =
                squares_and_weighted_squares(p.row(j), &self.inverse_hessian[..n]);
            usable &= weighted.is_finite();
            self.row_norm[j] = squares.sqrt();
            self.row_scale_sq[j] = weighted;
        }
        self.usable = usable;
        self.revision = p.revision;
    }
}

/// Two problems are equal when their data are: the revision and the derived data are
/// bookkeeping, not part of the problem.
impl PartialEq for QpProblem {
    fn eq(&self, other: &Self) -> bool {
        (self.n, self.m_eq, self.m_in) == (other.n, other.m_eq, other.m_in)
            && self.hessian_diag() == other.hessian_diag()
            && self.linear() == other.linear()
            && (0..self.m_eq).all(|j| self.eq_row(j) == other.eq_row(j))
            && self.b_eq() == other.b_eq()
            && (0..self.m_in).all(|j| self.in_row(j) == other.in_row(j))
            && self.b_in() == other.b_in()
            && self.lower() == other.lower()
            && self.upper() == other.upper()
    }
}

/// A process-wide fresh [`QpProblem`] revision (never 0).
fn next_revision() -> u64 {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

impl QpProblem {
    /// A problem with `n` variables, `m_eq` equality and `m_in` inequality rows.
    pub fn new(n: usize, m_eq: usize, m_in: usize) -> Result<Self, QpError> {
        if n == 0 {
            return Err(QpError::NoVariables);
        }
        for (what, value, max) in [
            ("n", n, MAX_VARS),
            ("m_eq", m_eq, MAX_EQ),
            ("m_in", m_in, MAX_IN),
        ] {
            if value > max {
                return Err(QpError::TooLarge { what, value, max });
            }
        }
        Ok(Self {
            n,
            m_eq,
            m_in,
            hessian_diag: [1.0; MAX_VARS],
            linear: [0.0; MAX_VARS],
            a_eq: [[0.0; MAX_VARS]; MAX_EQ],
            b_eq: [0.0; MAX_EQ],
            a_in: [[0.0; MAX_VARS]; MAX_IN],
            b_in: [0.0; MAX_IN],
            lower: [f64::NEG_INFINITY; MAX_VARS],
            upper: [f64::INFINITY; MAX_VARS],
            revision: next_revision(),
            derived: Derived::NONE,
        })
    }

    /// Number of variables.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Number of equality rows.
    pub fn m_eq(&self) -> usize {
        self.m_eq
    }

    /// Number of inequality rows.
    pub fn m_in(&self) -> usize {
        self.m_in
    }

    /// The Hessian diagonal h (length n).
    pub fn hessian_diag(&self) -> &[f64] {
        &self.hessian_diag[..self.n]
    }

    /// Mutable Hessian diagonal h (length n).
    pub fn hessian_diag_mut(&mut self) -> &mut [f64] {
        self.revision = next_revision();
        &mut self.hessian_diag[..self.n]
    }

    /// The linear cost g (length n).
    pub fn linear(&self) -> &[f64] {
        &self.linear[..self.n]
    }

    /// Mutable linear cost g (length n).
    pub fn linear_mut(&mut self) -> &mut [f64] {
        &mut self.linear[..self.n]
    }

    /// Equality row `j` of A_eq (length n).
    ///
    /// # Panics
    /// If `j ≥ m_eq`.
    pub fn eq_row(&self, j: usize) -> &[f64] {
        assert!(j < self.m_eq, "equality row {j} of {}", self.m_eq);
        &self.a_eq[j][..self.n]
    }

    /// Mutable equality row `j` of A_eq (length n).
    ///
    /// # Panics
    /// If `j ≥ m_eq`.
    pub fn eq_row_mut(&mut self, j: usize) -> &mut [f64] {
        assert!(j < self.m_eq, "equality row {j} of {}", self.m_eq);
        self.revision = next_revision();
        &mut self.a_eq[j][..self.n]
    }

    /// The equality right-hand side b_eq (length m_eq).
    pub fn b_eq(&self) -> &[f64] {
        &self.b_eq[..self.m_eq]
    }

    /// Mutable equality right-hand side b_eq (length m_eq).
    pub fn b_eq_mut(&mut self) -> &mut [f64] {
        &mut self.b_eq[..self.m_eq]
    }

    /// Inequality row `j` of A_in (length n).
    ///
    /// # Panics
    /// If `j ≥ m_in`.
    pub fn in_row(&self, j: usize) -> &[f64] {
        assert!(j < self.m_in, "inequality row {j} of {}", self.m_in);
        &self.a_in[j][..self.n]
    }

    /// Mutable inequality row `j` of A_in (length n).
    ///
    /// # Panics
    /// If `j ≥ m_in`.
    pub fn in_row_mut(&mut self, j: usize) -> &mut [f64] {
        assert!(j < self.m_in, "inequality row {j} of {}", self.m_in);
        self.revision = next_revision();
        &mut self.a_in[j][..self.n]
    }

    /// The inequality right-hand side b_in (length m_in).
    pub fn b_in(&self) -> &[f64] {
        &self.b_in[..self.m_in]
    }

    /// Mutable inequality right-hand side b_in (length m_in).
    pub fn b_in_mut(&mut self) -> &mut [f64] {
        &mut self.b_in[..self.m_in]
    }

    /// Lower bounds (length n; −∞ for none).
    pub fn lower(&self) -> &[f64] {
        &self.lower[..self.n]
    }

    /// Mutable lower bounds (length n; −∞ for none).
    pub fn lower_mut(&mut self) -> &mut [f64] {
        self.revision = next_revision();
        &mut self.lower[..self.n]
    }

    /// Upper bounds (length n; +∞ for none).
    pub fn upper(&self) -> &[f64] {
        &self.upper[..self.n]
    }

    /// Mutable upper bounds (length n; +∞ for none).
    pub fn upper_mut(&mut self) -> &mut [f64] {
        self.revision = next_revision();
        &mut self.upper[..self.n]
    }

    /// Sets both bounds of variable `i`.
    ///
    /// # Panics
    /// If `i ≥ n`.
    pub fn set_bounds(&mut self, i: usize, lower: f64, upper: f64) {
        assert!(i < self.n, "variable {i} of {}", self.n);
        self.revision = next_revision();
        self.lower[i] = lower;
        self.upper[i] = upper;
    }

    /// Computes once what every solve of this problem needs and that does not depend on g or b
    /// (1/h, row norms and scales, the data checks), for all solvers to share until h, a row
    /// or a bound next changes. Optional: a solver computes it for itself when it is missing
    /// or stale. Worth calling when several solvers solve the same rows with different g, as
    /// the static optimisation and its envelope do on every frame.
    pub fn precompute(&mut self) {
        if self.derived.revision == self.revision {
            return;
        }
        let mut derived = self.derived;
        derived.compute(self);
        self.derived = derived;
    }

    /// The objective Σ ½·hᵢ·xᵢ² + gᵢ·xᵢ at `x` (its first n entries).
    pub fn objective(&self, x: &[f64]) -> f64 {
        let n = x.len().min(self.n);
        let (x, h, g) = (&x[..n], &self.hessian_diag[..n], &self.linear[..n]);
        let mut lanes = [0.0; 4];
        let (x4, h4, g4) = (x.chunks_exact(4), h.chunks_exact(4), g.chunks_exact(4));
        let rest = (x4.remainder(), h4.remainder(), g4.remainder());
        for ((x, h), g) in x4.zip(h4).zip(g4) {
            for lane in 0..4 {
                lanes[lane] += (0.5 * h[lane] * x[lane] + g[lane]) * x[lane];
            }
        }
        let mut sum = (lanes[0] + lanes[2]) + (lanes[1] + lanes[3]);
        for ((x, h), g) in rest.0.iter().zip(rest.1).zip(rest.2) {
            sum += (0.5 * h * x + g) * x;
        }
        sum
    }

    /// Checks that every entry in use is finite, every hᵢ > 0 and every bound pair usable
    /// (lower < +∞, upper > −∞, lower ≤ upper, neither NaN). Returns the first problem found.
    pub fn validate(&self) -> Result<(), QpError> {
        for (index, &value) in self.hessian_diag().iter().enumerate() {
            if !(value > 0.0 && value.is_finite()) {
                return Err(QpError::NonPositiveHessian { index, value });
            }
        }
        finite_vector("linear", self.linear())?;
        finite_vector("b_eq", self.b_eq())?;
        finite_vector("b_in", self.b_in())?;
        for row in 0..self.m_eq {
            finite_matrix_row("a_eq", row, self.eq_row(row))?;
        }
        for row in 0..self.m_in {
            finite_matrix_row("a_in", row, self.in_row(row))?;
        }
        for (index, (&lower, &upper)) in self.lower().iter().zip(self.upper()).enumerate() {
            // `lower <= upper` is false for NaN, so this also rejects NaN bounds.
            if !(lower <= upper && lower < f64::INFINITY && upper > f64::NEG_INFINITY) {
                return Err(QpError::BadBounds {
                    index,
                    lower,
                    upper,
                });
            }
        }
        Ok(())
    }

    /// General row `j` of the stacked matrix [A_eq; A_in] (length n).
    pub(super) fn row(&self, j: usize) -> &[f64] {
        if j < self.m_eq {
            &self.a_eq[j][..self.n]
        } else {
            &self.a_in[j - self.m_eq][..self.n]
        }
    }

    /// Right-hand side of general row `j` of [A_eq; A_in].
    pub(super) fn row_rhs(&self, j: usize) -> f64 {
        if j < self.m_eq {
            self.b_eq[j]
        } else {
            self.b_in[j - self.m_eq]
        }
    }

    /// Entry (j, i) of [A_eq; A_in].
    pub(super) fn entry(&self, j: usize, i: usize) -> f64 {
        if j < self.m_eq {
            self.a_eq[j][i]
        } else {
            self.a_in[j - self.m_eq][i]
        }
    }
}

fn finite_vector(what: &'static str, values: &[f64]) -> Result<(), QpError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(QpError::NonFinite {
            what,
            index,
            value: values[index],
        }),
        None => Ok(()),
    }
}

fn finite_matrix_row(what: &'static str, row: usize, values: &[f64]) -> Result<(), QpError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(column) => Err(QpError::NonFiniteMatrix {
            what,
            row,
            column,
            value: values[column],
        }),
        None => Ok(()),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::qp::test_support::{Shape, never, random_instance};
    use crate::qp::{ActiveSetSolver, QpStatus, Start};

    #[test]
    fn unusable_data_is_singular_and_validate_says_why() {
        let good = random_instance(
            10,
            Shape {
                muscles: 40,
                reserves: 4,
                m_eq: 4,
                m_in: 1,
            },
        );
        assert_eq!(good.validate(), Ok(()));
        let mut solver = ActiveSetSolver::new();
        let mut p = good.clone();
        p.eq_row_mut(2)[7] = f64::NAN;
        assert!(matches!(
            p.validate(),
            Err(QpError::NonFiniteMatrix {
                what: "a_eq",
                row: 2,
                column: 7,
                ..
            })
        ));
        assert_eq!(
            solver.solve(&p, Start::Warm, &mut never()),
            QpStatus::Singular
        );
        let mut p = good.clone();
        p.in_row_mut(0)[3] = f64::INFINITY;
        assert_eq!(
            solver.solve(&p, Start::Warm, &mut never()),
            QpStatus::Singular
        );
        let mut p = good.clone();
        p.hessian_diag_mut()[0] = 0.0;
        assert!(matches!(
            p.validate(),
            Err(QpError::NonPositiveHessian { index: 0, .. })
        ));
        assert_eq!(
            solver.solve(&p, Start::Warm, &mut never()),
            QpStatus::Singular
        );
        let mut p = good.clone();
        p.set_bounds(4, 1.0, 0.0);
        assert!(matches!(
            p.validate(),
            Err(QpError::BadBounds { index: 4, .. })
        ));
        assert_eq!(
            solver.solve(&p, Start::Warm, &mut never()),
            QpStatus::Singular
        );
        let mut p = good.clone();
        p.b_eq_mut()[1] = f64::NAN;
        assert!(matches!(
            p.validate(),
            Err(QpError::NonFinite {
                what: "b_eq",
                index: 1,
                ..
            })
        ));
        assert_eq!(
            solver.solve(&p, Start::Warm, &mut never()),
            QpStatus::Singular
        );
        // And back to normal.
        assert_eq!(
            solver.solve(&good, Start::Warm, &mut never()),
            QpStatus::Optimal
        );
    }

    #[test]
    fn problem_shapes_are_checked() {
        assert_eq!(QpProblem::new(0, 1, 0), Err(QpError::NoVariables));
        assert!(matches!(
            QpProblem::new(MAX_VARS + 1, 1, 0),
            Err(QpError::TooLarge { what: "n", .. })
        ));
        assert!(matches!(
            QpProblem::new(3, MAX_EQ + 1, 0),
            Err(QpError::TooLarge { what: "m_eq", .. })
        ));
        assert!(matches!(
            QpProblem::new(3, 0, MAX_IN + 1),
            Err(QpError::TooLarge { what: "m_in", .. })
        ));
        let p = QpProblem::new(MAX_VARS, MAX_EQ, MAX_IN).unwrap();
        assert_eq!((p.n(), p.m_eq(), p.m_in()), (MAX_VARS, MAX_EQ, MAX_IN));
        // An unconstrained problem: x = −g/h.
        let mut p = QpProblem::new(2, 0, 0).unwrap();
        p.linear_mut().copy_from_slice(&[1.0, -4.0]);
        p.hessian_diag_mut().copy_from_slice(&[2.0, 4.0]);
        let mut solver = ActiveSetSolver::new();
        assert_eq!(
            solver.solve(&p, Start::Cold, &mut never()),
            QpStatus::Optimal
        );
        assert_eq!(solver.x(), &[-0.5, 1.0]);
    }
}
