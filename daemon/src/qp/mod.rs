//! The static-optimisation QP (DESIGN §5 steps 7–8): problem storage, the warm-started dual
//! active-set solver that runs in the hot path, its KKT check, and (in [`clarabel`]) the
//! persistent Clarabel solver used as fallback and test oracle.
//!
//! # The problem
//!
//! ```text
//! minimise   Σᵢ ½·hᵢ·xᵢ² + gᵢ·xᵢ        hᵢ > 0 (diagonal Hessian)
//! subject to A_eq·x = b_eq               m_eq ≤ MAX_EQ rows (joint-moment balance)
//!            A_in·x ≥ b_in               m_in ≤ MAX_IN rows (contact force ≥ 0)
//!            loᵢ ≤ xᵢ ≤ hiᵢ              bounds may be ±∞ (reserve actuators)
//! ```
//!
//! with n ≤ [`MAX_VARS`]. Everything is stored in fixed-capacity arrays: building a
//! [`QpProblem`] or an [`ActiveSetSolver`] is the only place this module touches the heap
//! allocator, and [`ActiveSetSolver::solve`] never does.
//!
//! # Multiplier sign convention
//!
//! Stationarity is written `H·x + g = A_eqᵀ·λ + A_inᵀ·μ + ν`, with `λ` free (equality
//! multipliers), `μ ≥ 0` (inequality multipliers) and `ν` the signed bound multipliers:
//! `νᵢ ≥ 0` when xᵢ is at its lower bound, `νᵢ ≤ 0` at its upper bound, `νᵢ = 0` when free.
//! [`kkt_residual`] checks exactly these conditions; [`clarabel::ClarabelQp`] reports its
//! duals in the same convention.
//!
//! # Why a dual active-set method (Goldfarb–Idnani)
//!
//! The solver is the dual method of Goldfarb & Idnani (1983, "A numerically stable dual method
//! for solving strictly convex quadratic programs", Math. Programming 27:1–33), specialised to
//! this structure. Reasons:
//!
//! - The Hessian is diagonal and positive, so the unconstrained minimiser and every
//!   working-set subproblem are explicit; the method needs no feasible starting point (a primal
//!   active set would need a phase 1, Nocedal & Wright 2006 §16.5), and adding constraints
//!   only when they are violated keeps the working set linearly independent by construction.
//! - Infeasibility is detected by the method itself: a violated constraint whose normal lies
//!   in the span of the working set, and whose dual step no working inequality limits, makes
//!   the dual objective grow without bound along that step, which proves the primal
//!   infeasible. So [`QpStatus::Infeasible`] is a certificate, not a guess.
//! - Warm starting is cheap: the previous frame's working set is re-solved on the new data,
//!   and constraints whose multiplier has the wrong sign are dropped one at a time. That gives
//!   a dual-feasible "S-pair" (GI's term: x minimises f on the working set's manifold with
//!   non-negative inequality multipliers), from which the ordinary GI iteration continues. On a
//!   1 kHz gait stream the working set rarely changes, so a typical warm solve is one
//!   working-set solve and one feasibility scan (see `shared/notes/qp-solvers.md` §3.4).
//!
//! # How the structure is exploited
//!
//! The working set is a per-variable status ([`VariableStatus`]: free, at lower, at upper)
//! plus a flag per general row (equality rows are in it unless found linearly dependent;
//! inequality rows when active). With B the fixed and F the free variables and R the working
//! rows, the working-set subproblem is an equality QP, solved by the Schur-complement
//! ("range-space") method of Nocedal & Wright (2006, *Numerical Optimization*, §16.2) with
//! H = diag(h) inverted explicitly:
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
//! is inconsistent the dual step proves infeasibility. GI's step directions for adding a
//! constraint with normal `n` (z, the primal step, and r, the rate at which the working
//! multipliers fall) become
//!
//! ```text
//! r = S⁻¹·A_RF·H_F⁻¹·n_F,   z_F = H_F⁻¹·(n_F − A_RFᵀ·r),   z_B = 0,   curvature = n_Fᵀ·z_F
//! ```
//!
//! and the rate of change of each fixed variable's bound multiplier is `A_RBᵀ·r − n_B`.
//! When a solve ends after rank-one updates and a working row's residual is above rounding
//! level, `G` is rebuilt from scratch and the final working set re-solved. Otherwise the
//! updated data is kept: the solution is then exact for the working set up to rounding, and
//! warm and cold solves that end on the same working set agree to rounding, not bit for bit.
//!
//! # Assumptions and limits
//!
//! - Strict convexity (every hᵢ > 0) is required; [`QpProblem::validate`] enforces it.
//! - The tolerances ([`Tolerances`]) are relative to each constraint's own scale, so rows in
//!   N·m and bounds in activation units are treated alike; see their docs.
//! - The solver reads no clock: the caller's `should_stop` is polled once before every
//!   working-set change (add, drop or repair). A solve that needs no change never calls it.
//! - `Stopped`, `IterationLimit`, `Infeasible` and `Singular` leave the current iterate in
//!   [`ActiveSetSolver::x`]; it is not a usable solution. The working set is kept, so the next
//!   `Start::Warm` repairs it, and `Start::Cold` discards it.

#![warn(missing_docs)]

pub mod clarabel;

/// Relative residual of a working row below which rank-one-updated data is accepted without
/// a rebuild: a hundred times the rounding of an n-term dot product in f64, and a decade
/// below [`Tolerances::feasibility`]'s default, so an accepted solution is feasible by the
/// solver's own test with room to spare.
const ROUNDING_RESIDUAL: f64 = 1e-11;

/// Most variables (muscles + reserve actuators) a problem may have.
pub const MAX_VARS: usize = 80;
/// Most equality rows (joint-moment balance).
pub const MAX_EQ: usize = 8;
/// Most inequality rows (contact forces).
pub const MAX_IN: usize = 4;
/// Most general rows, equality and inequality together: the Schur system's largest size.
pub const MAX_ROWS: usize = MAX_EQ + MAX_IN;
/// Default cap on working-set changes per solve. A cold solve of the genu-shaped test problems
/// takes about 24 changes on average (n ≈ 54) and at most 84 in the 1000 random instances of
/// up to 66 variables, so 150 stops only a solve that is going wrong; a warm solve needs 0.17
/// on average and at most 26 (a joint moment crossing zero) on the gait test sequence.
pub const DEFAULT_ITERATION_LIMIT: usize = 150;

/// Pivot test used when refactorising a working set that is independent in exact arithmetic
/// (after a drop, or an add that passed the curvature test): only a numerically zero pivot,
/// relative to the row's scale, is a breakdown.
const BREAKDOWN_PIVOT: f64 = 1e-14;

/// Why a [`QpProblem`] is not usable.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum QpError {
    /// A dimension exceeds its fixed capacity.
    #[error("{what} = {value} exceeds the capacity {max}")]
    TooLarge {
        /// Which dimension.
        what: &'static str,
        /// The requested size.
        value: usize,
        /// The capacity.
        max: usize,
    },
    /// A problem needs at least one variable.
    #[error("a QP needs at least one variable")]
    NoVariables,
    /// A vector entry is NaN or infinite.
    #[error("{what}[{index}] is not finite ({value})")]
    NonFinite {
        /// Which vector.
        what: &'static str,
        /// The entry.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// A matrix entry is NaN or infinite.
    #[error("{what}[{row}][{column}] is not finite ({value})")]
    NonFiniteMatrix {
        /// Which matrix.
        what: &'static str,
        /// The row.
        row: usize,
        /// The column.
        column: usize,
        /// Its value.
        value: f64,
    },
    /// A Hessian entry is not strictly positive.
    #[error("hessian_diag[{index}] = {value} must be positive and finite")]
    NonPositiveHessian {
        /// The entry.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// A bound is NaN, the lower bound is +∞, the upper is −∞, or lower > upper.
    #[error("bounds of variable {index} are unusable: lower {lower}, upper {upper}")]
    BadBounds {
        /// The variable.
        index: usize,
        /// Its lower bound.
        lower: f64,
        /// Its upper bound.
        upper: f64,
    },
}

/// One QP instance in fixed-capacity storage (no heap).
///
/// Only the leading `n` columns and `m_eq` / `m_in` rows are part of the problem; accessors
/// return slices of exactly that size. A new problem has h = 1, g = 0, zero rows and
/// right-hand sides, and unbounded variables.
#[derive(Debug, Clone)]
pub struct QpProblem {
    n: usize,
    m_eq: usize,
    m_in: usize,
    hessian_diag: [f64; MAX_VARS],
    linear: [f64; MAX_VARS],
    a_eq: [[f64; MAX_VARS]; MAX_EQ],
    b_eq: [f64; MAX_EQ],
    a_in: [[f64; MAX_VARS]; MAX_IN],
    b_in: [f64; MAX_IN],
    lower: [f64; MAX_VARS],
    upper: [f64; MAX_VARS],
    /// Changes whenever h, a row or a bound may have changed (those mutable accessors take a
    /// fresh value; [`linear_mut`](Self::linear_mut), [`b_eq_mut`](Self::b_eq_mut) and
    /// [`b_in_mut`](Self::b_in_mut) do not), so a solver can keep its per-problem data (row
    /// norms, pivot scales, checks) across solves that differ only in g or b: the envelope's,
    /// and frames whose joint angles did not change.
    revision: u64,
    /// Data derived from everything but g, valid while `derived.revision == revision`
    /// ([`QpProblem::precompute`]).
    derived: Derived,
}

/// What a solve needs from a problem besides its entries, and does not change with g: 1/hᵢ,
/// row norms and Schur pivot scales, and whether the data is usable. Computed once per
/// problem revision, by [`QpProblem::precompute`] (then shared by every solver of that
/// problem) or by the solver itself.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Derived {
    /// The problem revision this was computed for (0: none).
    revision: u64,
    /// The scalar conditions of [`QpProblem::validate`] hold for h and the bounds, and every
    /// row is finite (checked through the pivot scales, which are not finite if any entry is,
    /// or if an entry's square overflows). g and b are checked on every solve.
    usable: bool,
    inverse_hessian: [f64; MAX_VARS],
    /// ‖aⱼ‖₂ of each general row.
    row_norm: [f64; MAX_ROWS],
    /// Σᵢ aⱼᵢ²/hᵢ over all variables: the scale of row j's Schur pivot.
    row_scale_sq: [f64; MAX_ROWS],
}

impl Derived {
    const NONE: Derived = Derived {
        revision: 0,
        usable: false,
        inverse_hessian: [0.0; MAX_VARS],
        row_norm: [0.0; MAX_ROWS],
        row_scale_sq: [0.0; MAX_ROWS],
    };

    fn compute(&mut self, p: &QpProblem) {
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
    fn row(&self, j: usize) -> &[f64] {
        if j < self.m_eq {
            &self.a_eq[j][..self.n]
        } else {
            &self.a_in[j - self.m_eq][..self.n]
        }
    }

    /// Right-hand side of general row `j` of [A_eq; A_in].
    fn row_rhs(&self, j: usize) -> f64 {
        if j < self.m_eq {
            self.b_eq[j]
        } else {
            self.b_in[j - self.m_eq]
        }
    }

    /// Entry (j, i) of [A_eq; A_in].
    fn entry(&self, j: usize, i: usize) -> f64 {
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

/// How [`ActiveSetSolver::solve`] chooses its starting working set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// Reuse the previous solve's working set, repaired on the new data. Falls back to
    /// [`Start::Cold`] when there was no previous solve or the problem's shape changed.
    Warm,
    /// Start from the equality rows alone: every variable free, no inequality row active.
    Cold,
}

/// The outcome of a solve. A status, not an error: every variant leaves the solver usable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpStatus {
    /// The KKT conditions hold within the tolerances; [`ActiveSetSolver::x`] is the optimum.
    Optimal,
    /// No point satisfies the constraints: a violated constraint cannot be added (its normal
    /// is in the span of the working set and no working constraint can be dropped).
    Infeasible,
    /// The iteration cap was reached first.
    IterationLimit,
    /// The caller's `should_stop` returned true.
    Stopped,
    /// The working-set factorisation broke down numerically, or the problem data is unusable
    /// (non-finite, hᵢ ≤ 0, crossed bounds; [`QpProblem::validate`] says which).
    Singular,
}

/// A snapshot of an [`ActiveSetSolver`]'s working set ([`ActiveSetSolver::working_set`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorkingSet {
    shape: Option<(usize, usize, usize)>,
    variable_status: [VariableStatus; MAX_VARS],
    row_in_working_set: [bool; MAX_ROWS],
}

/// Where a variable is in the working set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum VariableStatus {
    /// Not fixed: determined by the working-set subproblem.
    #[default]
    Free,
    /// Fixed at its (finite) lower bound.
    AtLower,
    /// Fixed at its (finite) upper bound.
    AtUpper,
}

/// Relative tolerances of the active-set solver. The defaults suit the genu problem (rows of
/// O(10–100) N·m per unit activation, activations in [0, 1]) and any similarly scaled QP.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// A row is violated when its residual exceeds `feasibility · (‖a‖₂·(1 + ‖x‖∞) + |b|)`, a
    /// bound when `x` passes it by more than `feasibility · (1 + |bound|)`. Both scales bound
    /// the rounding error of evaluating the constraint, so the test never chases rounding.
    pub feasibility: f64,
    /// A constraint is linearly dependent on the working set when its Schur pivot (the
    /// curvature `nᵀ·z`) is at most `dependence` times its own squared H⁻¹-norm.
    pub dependence: f64,
    /// A working constraint's multiplier has the wrong sign when it is below
    /// `−dual · max(1, maxᵢ |hᵢ·xᵢ + gᵢ|)`; row multipliers are first scaled by `‖a‖₂` so they
    /// are in the same units (objective per unit of x) as bound multipliers.
    pub dual: f64,
}

impl Default for Tolerances {
    fn default() -> Self {
        Self {
            feasibility: 1e-10,
            dependence: 1e-10,
            dual: 1e-11,
        }
    }
}

/// A borrowed view of a solution's multipliers, in the sign convention of the module docs.
#[derive(Debug, Clone, Copy)]
pub struct Multipliers<'a> {
    /// λ, one per equality row (free sign).
    pub equality: &'a [f64],
    /// μ, one per inequality row (≥ 0).
    pub inequality: &'a [f64],
    /// ν, one per variable (≥ 0 at lower, ≤ 0 at upper, 0 when free).
    pub bound: &'a [f64],
}

/// A constraint the dual step may add.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Constraint {
    /// General row `row` of [A_eq; A_in], oriented so that the constraint reads
    /// `sign·(a·x − b) ≥ 0` (inequality rows always have sign +1).
    Row { row: usize, sign: f64 },
    /// A bound of variable `var`: `side` is `AtLower` or `AtUpper`.
    Bound { var: usize, side: VariableStatus },
}

/// A working constraint that limits a GI step (only inequalities ever block).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Blocking {
    Row(usize),
    Bound(usize),
}

/// `+1` for a variable at its lower bound, `−1` at its upper bound: the orientation that makes
/// the bound constraint `sign·(xᵢ − bound) ≥ 0` and its multiplier `sign·νᵢ ≥ 0`.
fn bound_sign(status: VariableStatus) -> f64 {
    match status {
        VariableStatus::AtUpper => -1.0,
        _ => 1.0,
    }
}

/// Dot product with four independent accumulators: lets the compiler use SIMD and hides the
/// add latency, with a fixed summation order (so results are reproducible).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut lanes = [0.0; 4];
    let (a4, b4) = (a.chunks_exact(4), b.chunks_exact(4));
    let (a_rest, b_rest) = (a4.remainder(), b4.remainder());
    for (x, y) in a4.zip(b4) {
        for lane in 0..4 {
            lanes[lane] += x[lane] * y[lane];
        }
    }
    let mut sum = (lanes[0] + lanes[2]) + (lanes[1] + lanes[3]);
    for (x, y) in a_rest.iter().zip(b_rest) {
        sum += x * y;
    }
    sum
}

/// `y += alpha·x`.
#[inline]
fn axpy(y: &mut [f64], alpha: f64, x: &[f64]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += alpha * x;
    }
}

/// (maxᵢ |xᵢ|, maxᵢ |hᵢxᵢ + gᵢ|) in one pass, four lanes each (see [`dot`]).
#[inline]
fn max_abs_and_gradient(x: &[f64], h: &[f64], g: &[f64]) -> (f64, f64) {
    let n = x.len().min(h.len()).min(g.len());
    let (x, h, g) = (&x[..n], &h[..n], &g[..n]);
    let (mut x_max, mut gradient_max) = ([0.0_f64; 4], [0.0_f64; 4]);
    let (x4, h4, g4) = (x.chunks_exact(4), h.chunks_exact(4), g.chunks_exact(4));
    let rest = (x4.remainder(), h4.remainder(), g4.remainder());
    for ((x, h), g) in x4.zip(h4).zip(g4) {
        for lane in 0..4 {
            x_max[lane] = x_max[lane].max(x[lane].abs());
            gradient_max[lane] = gradient_max[lane].max((h[lane] * x[lane] + g[lane]).abs());
        }
    }
    let mut result = (
        x_max[0].max(x_max[1]).max(x_max[2].max(x_max[3])),
        gradient_max[0]
            .max(gradient_max[1])
            .max(gradient_max[2].max(gradient_max[3])),
    );
    for ((x, h), g) in rest.0.iter().zip(rest.1).zip(rest.2) {
        result.0 = result.0.max(x.abs());
        result.1 = result.1.max((h * x + g).abs());
    }
    result
}

/// (Σ aᵢ², Σ aᵢ²·wᵢ) in one pass, four lanes each (see [`dot`]).
#[inline]
fn squares_and_weighted_squares(a: &[f64], w: &[f64]) -> (f64, f64) {
    let n = a.len().min(w.len());
    let (a, w) = (&a[..n], &w[..n]);
    let (mut plain, mut weighted) = ([0.0; 4], [0.0; 4]);
    let (a4, w4) = (a.chunks_exact(4), w.chunks_exact(4));
    let (a_rest, w_rest) = (a4.remainder(), w4.remainder());
    for (x, y) in a4.zip(w4) {
        for lane in 0..4 {
            let square = x[lane] * x[lane];
            plain[lane] += square;
            weighted[lane] += square * y[lane];
        }
    }
    let mut sums = (
        (plain[0] + plain[2]) + (plain[1] + plain[3]),
        (weighted[0] + weighted[2]) + (weighted[1] + weighted[3]),
    );
    for (x, y) in a_rest.iter().zip(w_rest) {
        sums.0 += x * x;
        sums.1 += x * x * y;
    }
    sums
}

/// Warm-started dual active-set (Goldfarb–Idnani) solver with fixed-capacity workspace.
///
/// ```
/// # use genu_daemon::qp::{ActiveSetSolver, QpProblem, QpStatus, Start};
/// // minimise a₀² + a₁² subject to 2·a₀ + a₁ = 1, 0 ≤ a ≤ 1
/// let mut p = QpProblem::new(2, 1, 0).unwrap();
/// p.hessian_diag_mut().copy_from_slice(&[2.0, 2.0]);
/// p.eq_row_mut(0).copy_from_slice(&[2.0, 1.0]);
/// p.b_eq_mut()[0] = 1.0;
/// for i in 0..2 { p.set_bounds(i, 0.0, 1.0); }
/// let mut solver = ActiveSetSolver::new();
/// let status = solver.solve(&p, Start::Warm, &mut || false);
/// assert_eq!(status, QpStatus::Optimal);
/// assert!((solver.x()[0] - 0.4).abs() < 1e-12 && (solver.x()[1] - 0.2).abs() < 1e-12);
/// ```
#[derive(Debug, Clone)]
pub struct ActiveSetSolver {
    iteration_limit: usize,
    tolerances: Tolerances,
    /// (n, m_eq, m_in) of the last solve; a warm start needs the same shape.
    shape: Option<(usize, usize, usize)>,

    // The working set, kept between solves.
    variable_status: [VariableStatus; MAX_VARS],
    /// Per general row of [A_eq; A_in]: in the working set. For an equality row `false` means
    /// "left out as linearly dependent"; for an inequality row it means inactive.
    row_in_working_set: [bool; MAX_ROWS],

    // The iterate and its multipliers.
    x: [f64; MAX_VARS],
    row_multipliers: [f64; MAX_ROWS],
    bound_multipliers: [f64; MAX_VARS],
    status: QpStatus,
    iterations: usize,
    objective: f64,

    // Per-solve data derived from the problem.
    /// 1/h, row norms and scales for the problem revision being solved.
    derived: Derived,
    /// 1/hᵢ for free variables, 0 for fixed ones: the diagonal of H_F⁻¹ padded with zeros.
    free_weight: [f64; MAX_VARS],
    /// 1 for fixed variables, 0 for free ones (with `free_weight`, makes the per-variable
    /// loops of the subproblem solve branch-free).
    fixed_mask: [f64; MAX_VARS],

    // The Schur system.
    /// G = A·H_F⁻¹·Aᵀ; entry (j, k) is valid when rows j and k are both in `gram_rows`.
    gram: [[f64; MAX_ROWS]; MAX_ROWS],
    /// Rows whose G entries are computed: every working row, and rows that have been working
    /// since the last rebuild. Others are computed when they are added (`ensure_gram_row`).
    gram_rows: [bool; MAX_ROWS],
    /// G has had rank-one updates since it was last built from scratch.
    gram_updated: bool,
    /// Lower Cholesky factor of S = G restricted to the working rows, in `working_rows` order.
    cholesky: [[f64; MAX_ROWS]; MAX_ROWS],
    working_rows: [usize; MAX_ROWS],
    working_row_count: usize,

    /// ‖x‖∞ and max(1, maxᵢ |hᵢxᵢ + gᵢ|) at the last subproblem solve: the scales of the
    /// feasibility and dual-sign tests, which always follow one.
    x_max: f64,
    gradient_scale: f64,

    // Scratch vectors.
    scratch: [f64; MAX_VARS],
    /// A_Rᵀ·λ_R in the subproblem solve; A_Rᵀ·r − n in a GI step.
    combination: [f64; MAX_VARS],
    schur_step: [f64; MAX_ROWS],
}

impl Default for ActiveSetSolver {
    fn default() -> Self {
        Self::new()
    }
}

impl ActiveSetSolver {
    /// A solver with all workspace in place, the default tolerances and
    /// [`DEFAULT_ITERATION_LIMIT`].
    pub fn new() -> Self {
        Self {
            iteration_limit: DEFAULT_ITERATION_LIMIT,
            tolerances: Tolerances::default(),
            shape: None,
            variable_status: [VariableStatus::Free; MAX_VARS],
            row_in_working_set: [false; MAX_ROWS],
            x: [0.0; MAX_VARS],
            row_multipliers: [0.0; MAX_ROWS],
            bound_multipliers: [0.0; MAX_VARS],
            status: QpStatus::Singular,
            iterations: 0,
            objective: 0.0,
            derived: Derived::NONE,
            free_weight: [0.0; MAX_VARS],
            fixed_mask: [0.0; MAX_VARS],
            gram: [[0.0; MAX_ROWS]; MAX_ROWS],
            gram_rows: [false; MAX_ROWS],
            gram_updated: false,
            cholesky: [[0.0; MAX_ROWS]; MAX_ROWS],
            working_rows: [0; MAX_ROWS],
            working_row_count: 0,
            x_max: 0.0,
            gradient_scale: 1.0,
            scratch: [0.0; MAX_VARS],
            combination: [0.0; MAX_VARS],
            schur_step: [0.0; MAX_ROWS],
        }
    }

    /// Sets the cap on working-set changes (adds, drops, repairs) per solve.
    pub fn set_iteration_limit(&mut self, limit: usize) {
        self.iteration_limit = limit;
    }

    /// The cap on working-set changes per solve.
    pub fn iteration_limit(&self) -> usize {
        self.iteration_limit
    }

    /// Replaces the tolerances.
    pub fn set_tolerances(&mut self, tolerances: Tolerances) {
        self.tolerances = tolerances;
    }

    /// The tolerances in use.
    pub fn tolerances(&self) -> Tolerances {
        self.tolerances
    }

    /// The solution (or, unless the last status was `Optimal`, the last iterate); length n.
    pub fn x(&self) -> &[f64] {
        &self.x[..self.n()]
    }

    /// Objective value at [`x`](Self::x).
    pub fn objective(&self) -> f64 {
        self.objective
    }

    /// Status of the last solve (`Singular` before the first).
    pub fn status(&self) -> QpStatus {
        self.status
    }

    /// Working-set changes made by the last solve (the quantity the cap limits).
    pub fn iterations(&self) -> usize {
        self.iterations
    }

    /// λ: one multiplier per equality row (0 for a row left out as dependent).
    pub fn equality_multipliers(&self) -> &[f64] {
        let (_, m_eq, _) = self.shape.unwrap_or_default();
        &self.row_multipliers[..m_eq]
    }

    /// μ: one multiplier per inequality row (0 when inactive).
    pub fn inequality_multipliers(&self) -> &[f64] {
        let (_, m_eq, m_in) = self.shape.unwrap_or_default();
        &self.row_multipliers[m_eq..m_eq + m_in]
    }

    /// ν: the signed bound multipliers, one per variable.
    pub fn bound_multipliers(&self) -> &[f64] {
        &self.bound_multipliers[..self.n()]
    }

    /// All multipliers, ready for [`kkt_residual`].
    pub fn multipliers(&self) -> Multipliers<'_> {
        Multipliers {
            equality: self.equality_multipliers(),
            inequality: self.inequality_multipliers(),
            bound: self.bound_multipliers(),
        }
    }

    /// Each variable's place in the working set; length n.
    pub fn variable_status(&self) -> &[VariableStatus] {
        &self.variable_status[..self.n()]
    }

    /// Whether inequality row `j` is in the working set (active).
    pub fn inequality_active(&self, j: usize) -> bool {
        let (_, m_eq, m_in) = self.shape.unwrap_or_default();
        j < m_in && self.row_in_working_set[m_eq + j]
    }

    /// A copy of the working set (which variables are fixed, which rows work), to restore
    /// later with [`restore_working_set`](Self::restore_working_set). Plain data: copying it
    /// allocates nothing.
    pub fn working_set(&self) -> WorkingSet {
        WorkingSet {
            shape: self.shape,
            variable_status: self.variable_status,
            row_in_working_set: self.row_in_working_set,
        }
    }

    /// Makes `set` the working set the next [`Start::Warm`] solve starts from. For a periodic
    /// stream, restoring the working set of the same phase one period ago (a heel strike's at
    /// the next heel strike) warm-starts the solve where the previous frame's set would be far
    /// off. The iterate is untouched; the next solve recomputes it from the working set.
    pub fn restore_working_set(&mut self, set: &WorkingSet) {
        self.shape = set.shape;
        self.variable_status = set.variable_status;
        self.row_in_working_set = set.row_in_working_set;
    }

    /// Constraints in the working set: fixed variables plus working rows (equality rows not
    /// found dependent, and active inequality rows).
    pub fn working_set_size(&self) -> usize {
        let (n, m_eq, m_in) = self.shape.unwrap_or_default();
        let fixed = self.variable_status[..n]
            .iter()
            .filter(|s| **s != VariableStatus::Free)
            .count();
        fixed
            + self.row_in_working_set[..m_eq + m_in]
                .iter()
                .filter(|w| **w)
                .count()
    }

    fn n(&self) -> usize {
        self.shape.map_or(0, |(n, _, _)| n)
    }

    /// Solves `p`. `should_stop` is polled once before every working-set change; when it
    /// returns true the solve ends with [`QpStatus::Stopped`]. Never allocates.
    pub fn solve(
        &mut self,
        p: &QpProblem,
        start: Start,
        should_stop: &mut dyn FnMut() -> bool,
    ) -> QpStatus {
        self.iterations = 0;
        let status = self.run(p, start, should_stop);
        self.status = status;
        self.objective = p.objective(&self.x[..p.n]);
        status
    }

    fn run(
        &mut self,
        p: &QpProblem,
        start: Start,
        should_stop: &mut dyn FnMut() -> bool,
    ) -> QpStatus {
        let shape = (p.n, p.m_eq, p.m_in);
        let warm = start == Start::Warm && self.shape == Some(shape);
        self.shape = Some(shape);
        if !self.prepare(p) {
            self.reset_working_set(p);
            self.x[..p.n].fill(0.0);
            self.row_multipliers.fill(0.0);
            self.bound_multipliers.fill(0.0);
            return QpStatus::Singular;
        }
        if warm {
            self.repair_working_set(p);
        } else {
            self.reset_working_set(p);
        }
        match self.iterate(p, should_stop) {
            Ok(()) => QpStatus::Optimal,
            Err(status) => status,
        }
    }

    /// The cold working set: all variables free, all equality rows, no inequality rows.
    fn reset_working_set(&mut self, p: &QpProblem) {
        self.variable_status.fill(VariableStatus::Free);
        self.row_in_working_set.fill(false);
        self.row_in_working_set[..p.m_eq].fill(true);
    }

    /// Makes the previous working set structurally valid on new data: a variable cannot be
    /// fixed at an infinite bound, and every equality row is offered again (the factorisation
    /// decides afresh which are dependent). Multiplier signs are checked after the first
    /// subproblem solve, in [`restore_dual_feasibility`](Self::restore_dual_feasibility).
    fn repair_working_set(&mut self, p: &QpProblem) {
        for i in 0..p.n {
            let fixed_at_infinity = match self.variable_status[i] {
                VariableStatus::Free => false,
                VariableStatus::AtLower => !p.lower[i].is_finite(),
                VariableStatus::AtUpper => !p.upper[i].is_finite(),
            };
            if fixed_at_infinity {
                self.variable_status[i] = VariableStatus::Free;
            }
        }
        self.row_in_working_set[..p.m_eq].fill(true);
        self.row_in_working_set[p.m_eq + p.m_in..].fill(false);
    }

    /// Makes the per-problem data current (the problem's own [`QpProblem::precompute`]d copy
    /// when it has one, else computed here) and says whether the data is usable: the
    /// conditions of [`QpProblem::validate`], without a separate pass.
    fn prepare(&mut self, p: &QpProblem) -> bool {
        if self.derived.revision != p.revision {
            if p.derived.revision == p.revision {
                self.derived = p.derived;
            } else {
                self.derived.compute(p);
            }
        }
        self.derived.usable
            && p.linear[..p.n].iter().all(|g| g.is_finite())
            && p.b_eq[..p.m_eq].iter().all(|b| b.is_finite())
            && p.b_in[..p.m_in].iter().all(|b| b.is_finite())
    }

    /// The GI iteration from the current working set, ending at an optimum or with
    /// the status that stopped it.
    fn iterate(
        &mut self,
        p: &QpProblem,
        should_stop: &mut dyn FnMut() -> bool,
    ) -> Result<(), QpStatus> {
        self.refresh_from_scratch(p, should_stop)?;
        loop {
            match self.most_violated(p) {
                Some(constraint) => self.add_constraint(p, constraint, should_stop)?,
                // Rank-one updates leave rounding in G. It can only show in the working rows'
                // residuals (x_F, ν and the multiplier signs are computed from the data, not
                // from G), so the final working set is re-solved from freshly built data only
                // when those residuals are above rounding level. Skipping the rebuild saved
                // about 1 µs, half the solve, on a frame with one working-set change.
                None if self.gram_updated && !self.working_rows_exact(p) => {
                    self.refresh_from_scratch(p, should_stop)?
                }
                None => return Ok(()),
            }
        }
    }

    /// Whether every working row holds to rounding level at the current iterate:
    /// |aⱼ·x − bⱼ| ≤ [`ROUNDING_RESIDUAL`]·(‖aⱼ‖₂·(1 + ‖x‖∞) + |bⱼ|).
    fn working_rows_exact(&self, p: &QpProblem) -> bool {
        let x = &self.x[..p.n];
        self.working_rows[..self.working_row_count]
            .iter()
            .all(|&j| {
                let rhs = p.row_rhs(j);
                let residual = dot(p.row(j), x) - rhs;
                residual.abs()
                    <= ROUNDING_RESIDUAL
                        * (self.derived.row_norm[j] * (1.0 + self.x_max) + rhs.abs())
            })
    }

    /// Rebuilds G from the problem, refactorises the working rows (leaving out dependent ones),
    /// solves the subproblem and restores dual feasibility: afterwards (x, working set) is an
    /// S-pair (module docs).
    fn refresh_from_scratch(
        &mut self,
        p: &QpProblem,
        should_stop: &mut dyn FnMut() -> bool,
    ) -> Result<(), QpStatus> {
        for i in 0..p.n {
            match self.variable_status[i] {
                VariableStatus::Free => {}
                VariableStatus::AtLower => self.x[i] = p.lower[i],
                VariableStatus::AtUpper => self.x[i] = p.upper[i],
            }
        }
        self.rebuild_gram(p);
        self.factorise(p, true)?;
        self.solve_subproblem(p);
        self.restore_dual_feasibility(p, should_stop)
    }

    /// G = A·H_F⁻¹·Aᵀ from scratch among the working rows (a scaled row and one dot product
    /// per pair); other rows are computed if and when they are added.
    fn rebuild_gram(&mut self, p: &QpProblem) {
        let n = p.n;
        for i in 0..n {
            let free = self.variable_status[i] == VariableStatus::Free;
            self.free_weight[i] = if free {
                self.derived.inverse_hessian[i]
            } else {
                0.0
            };
            self.fixed_mask[i] = if free { 0.0 } else { 1.0 };
        }
        let m = p.m_eq + p.m_in;
        self.gram_rows[..m].copy_from_slice(&self.row_in_working_set[..m]);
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
    fn ensure_gram_row(&mut self, p: &QpProblem, q: usize) {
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
    fn update_gram_for_variable(&mut self, p: &QpProblem, i: usize, freeing: bool) {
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
    fn factorise(&mut self, p: &QpProblem, leave_out_dependent: bool) -> Result<(), QpStatus> {
        let pivot_tolerance = if leave_out_dependent {
            self.tolerances.dependence
        } else {
            BREAKDOWN_PIVOT
        };
        let mut count = 0;
        for j in 0..p.m_eq + p.m_in {
            if !self.row_in_working_set[j] {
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
                self.row_in_working_set[j] = false;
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
    fn solve_schur(&self, v: &mut [f64; MAX_ROWS]) {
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
    fn solve_subproblem(&mut self, p: &QpProblem) {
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

    /// Counts one working-set change, or ends the solve if the cap is reached or the caller
    /// asks to stop.
    fn begin_iteration(&mut self, should_stop: &mut dyn FnMut() -> bool) -> Result<(), QpStatus> {
        if self.iterations >= self.iteration_limit {
            return Err(QpStatus::IterationLimit);
        }
        if should_stop() {
            return Err(QpStatus::Stopped);
        }
        self.iterations += 1;
        Ok(())
    }

    /// Drops working inequalities whose multiplier has the wrong sign, most negative first and
    /// one at a time, re-solving after each, until the pair is dual feasible. Dropping only
    /// shrinks the working set, so this ends; the empty inequality set is dual feasible.
    fn restore_dual_feasibility(
        &mut self,
        p: &QpProblem,
        should_stop: &mut dyn FnMut() -> bool,
    ) -> Result<(), QpStatus> {
        loop {
            let mut worst = -self.tolerances.dual * self.gradient_scale;
            let mut wrong_sign = None;
            for j in p.m_eq..p.m_eq + p.m_in {
                if self.row_in_working_set[j] {
                    let scaled = self.row_multipliers[j] * self.derived.row_norm[j];
                    if scaled < worst {
                        worst = scaled;
                        wrong_sign = Some(Blocking::Row(j));
                    }
                }
            }
            for i in 0..p.n {
                let status = self.variable_status[i];
                if status != VariableStatus::Free {
                    let oriented = bound_sign(status) * self.bound_multipliers[i];
                    if oriented < worst {
                        worst = oriented;
                        wrong_sign = Some(Blocking::Bound(i));
                    }
                }
            }
            let Some(constraint) = wrong_sign else {
                return Ok(());
            };
            self.begin_iteration(should_stop)?;
            self.drop_constraint(p, constraint);
            self.factorise(p, false)?;
            self.solve_subproblem(p);
        }
    }

    /// The most violated constraint, relative to its own scale (see
    /// [`Tolerances::feasibility`]); violated equality rows left out as dependent come first.
    fn most_violated(&self, p: &QpProblem) -> Option<Constraint> {
        let n = p.n;
        let x = &self.x[..n];
        let x_max = self.x_max;
        let mut best_ratio = self.tolerances.feasibility;
        let mut best = None;
        for j in 0..p.m_eq {
            if !self.row_in_working_set[j] {
                let residual = dot(p.row(j), x) - p.b_eq[j];
                let scale = self.derived.row_norm[j] * (1.0 + x_max) + p.b_eq[j].abs();
                if residual.abs() > best_ratio * scale {
                    best_ratio = residual.abs() / scale;
                    let sign = if residual < 0.0 { 1.0 } else { -1.0 };
                    best = Some(Constraint::Row { row: j, sign });
                }
            }
        }
        if best.is_some() {
            return best;
        }
        for j in p.m_eq..p.m_eq + p.m_in {
            if !self.row_in_working_set[j] {
                let rhs = p.row_rhs(j);
                let violation = rhs - dot(p.row(j), x);
                let scale = self.derived.row_norm[j] * (1.0 + x_max) + rhs.abs();
                if violation > best_ratio * scale {
                    best_ratio = violation / scale;
                    best = Some(Constraint::Row { row: j, sign: 1.0 });
                }
            }
        }
        for (i, &value) in x.iter().enumerate() {
            if self.variable_status[i] != VariableStatus::Free {
                continue;
            }
            let (lower, upper) = (p.lower[i], p.upper[i]);
            let below = lower - value;
            if below > best_ratio * (1.0 + lower.abs()) {
                best_ratio = below / (1.0 + lower.abs());
                best = Some(Constraint::Bound {
                    var: i,
                    side: VariableStatus::AtLower,
                });
            }
            let above = value - upper;
            if above > best_ratio * (1.0 + upper.abs()) {
                best_ratio = above / (1.0 + upper.abs());
                best = Some(Constraint::Bound {
                    var: i,
                    side: VariableStatus::AtUpper,
                });
            }
        }
        best
    }

    /// The GI step for one violated constraint: partial steps (each dropping the working
    /// inequality that blocks) until the constraint can be added with a full step, or the
    /// problem is proved infeasible.
    fn add_constraint(
        &mut self,
        p: &QpProblem,
        constraint: Constraint,
        should_stop: &mut dyn FnMut() -> bool,
    ) -> Result<(), QpStatus> {
        let n = p.n;
        if let Constraint::Row { row, .. } = constraint {
            self.ensure_gram_row(p, row);
        }
        loop {
            self.begin_iteration(should_stop)?;
            let count = self.working_row_count;

            // v = A_RF·H_F⁻¹·n_F; `own` = n_Fᵀ·H_F⁻¹·n_F (its squared H⁻¹-norm on F).
            let mut v = [0.0; MAX_ROWS];
            let (own, own_scale) = match constraint {
                Constraint::Row { row, sign } => {
                    for (k, value) in v.iter_mut().enumerate().take(count) {
                        *value = sign * self.gram[self.working_rows[k]][row];
                    }
                    (self.gram[row][row], self.derived.row_scale_sq[row])
                }
                Constraint::Bound { var, side } => {
                    let scaled = bound_sign(side) * self.derived.inverse_hessian[var];
                    for (k, value) in v.iter_mut().enumerate().take(count) {
                        *value = scaled * p.entry(self.working_rows[k], var);
                    }
                    (
                        self.derived.inverse_hessian[var],
                        self.derived.inverse_hessian[var],
                    )
                }
            };
            // r = S⁻¹·v: the rate at which the working multipliers fall per unit of dual step;
            // curvature = own − vᵀ·S⁻¹·v is the Schur complement of S in the working set
            // extended by this constraint, so it is also the pivot the constraint would get.
            let mut r = v;
            self.solve_schur(&mut r);
            let curvature = own - dot(&v[..count], &r[..count]);
            self.schur_step = r;

            // combination = A_Rᵀ·r − n: −H·z on free variables (z = step direction), and the
            // rate of change of ν on fixed ones.
            self.combination[..n].fill(0.0);
            for (k, &rate) in r.iter().enumerate().take(count) {
                axpy(
                    &mut self.combination[..n],
                    rate,
                    p.row(self.working_rows[k]),
                );
            }
            match constraint {
                Constraint::Row { row, sign } => {
                    axpy(&mut self.combination[..n], -sign, p.row(row));
                }
                Constraint::Bound { var, side } => self.combination[var] -= bound_sign(side),
            }

            // Largest dual step that keeps every working inequality multiplier ≥ 0.
            let mut dual_limit = f64::INFINITY;
            let mut blocking = None;
            for (k, &rate) in r.iter().enumerate().take(count) {
                let j = self.working_rows[k];
                if j >= p.m_eq && rate > 0.0 {
                    let ratio = self.row_multipliers[j].max(0.0) / rate;
                    if ratio < dual_limit {
                        dual_limit = ratio;
                        blocking = Some(Blocking::Row(j));
                    }
                }
            }
            for i in 0..n {
                let status = self.variable_status[i];
                if status == VariableStatus::Free {
                    continue;
                }
                let sign = bound_sign(status);
                let rate = sign * self.combination[i];
                if rate < 0.0 {
                    let ratio = (sign * self.bound_multipliers[i]).max(0.0) / -rate;
                    if ratio < dual_limit {
                        dual_limit = ratio;
                        blocking = Some(Blocking::Bound(i));
                    }
                }
            }

            if curvature <= self.tolerances.dependence * own_scale {
                // n is in the span of the working normals: no primal step exists (z = 0). If
                // nothing can be dropped the dual is unbounded, i.e. the QP is infeasible
                // (module docs); otherwise take the pure dual step and drop the blocker.
                let Some(blocker) = blocking else {
                    return Err(QpStatus::Infeasible);
                };
                self.step_multipliers(p, dual_limit);
                self.drop_constraint(p, blocker);
                self.factorise(p, false)?;
                continue;
            }

            let value = self.constraint_value(p, constraint);
            let full_step = -value / curvature; // the step that makes the constraint active
            if full_step <= dual_limit {
                self.enter_constraint(p, constraint);
                self.factorise(p, false)?;
                self.solve_subproblem(p);
                return self.restore_dual_feasibility(p, should_stop);
            }
            // Partial step: x += t·z with z_F = −H_F⁻¹·combination_F, z_B = 0.
            for i in 0..n {
                self.x[i] -= dual_limit * self.combination[i] * self.free_weight[i];
            }
            self.step_multipliers(p, dual_limit);
            if let Some(blocker) = blocking {
                self.drop_constraint(p, blocker);
            }
            self.factorise(p, false)?;
        }
    }

    /// Moves the working multipliers by a dual step of length `step`: λ_R −= step·r and, on
    /// fixed variables, ν += step·(A_Rᵀ·r − n).
    fn step_multipliers(&mut self, p: &QpProblem, step: f64) {
        for k in 0..self.working_row_count {
            let j = self.working_rows[k];
            self.row_multipliers[j] -= step * self.schur_step[k];
        }
        for i in 0..p.n {
            if self.variable_status[i] != VariableStatus::Free {
                self.bound_multipliers[i] += step * self.combination[i];
            }
        }
    }

    /// The oriented constraint value (negative when violated).
    fn constraint_value(&self, p: &QpProblem, constraint: Constraint) -> f64 {
        match constraint {
            Constraint::Row { row, sign } => {
                sign * (dot(p.row(row), &self.x[..p.n]) - p.row_rhs(row))
            }
            Constraint::Bound { var, side } => match side {
                VariableStatus::AtUpper => p.upper[var] - self.x[var],
                _ => self.x[var] - p.lower[var],
            },
        }
    }

    fn enter_constraint(&mut self, p: &QpProblem, constraint: Constraint) {
        match constraint {
            Constraint::Row { row, .. } => self.row_in_working_set[row] = true,
            Constraint::Bound { var, side } => {
                self.variable_status[var] = side;
                self.x[var] = if side == VariableStatus::AtUpper {
                    p.upper[var]
                } else {
                    p.lower[var]
                };
                self.update_gram_for_variable(p, var, false);
            }
        }
    }

    fn drop_constraint(&mut self, p: &QpProblem, constraint: Blocking) {
        match constraint {
            Blocking::Row(j) => {
                self.row_in_working_set[j] = false;
                self.row_multipliers[j] = 0.0;
            }
            Blocking::Bound(i) => {
                self.variable_status[i] = VariableStatus::Free;
                self.bound_multipliers[i] = 0.0;
                self.update_gram_for_variable(p, i, true);
            }
        }
    }
}

/// Scale-aware KKT residuals of a candidate solution (all are 0 at an exact optimum).
///
/// Each residual is divided by the magnitude of the terms it is computed from, so that a
/// value near machine precision means "exact up to rounding" whatever the units (rows in
/// N·m, bounds in activation units). The fields say how each is normalised.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct KktReport {
    /// maxᵢ |hᵢxᵢ + gᵢ − (A_eqᵀλ)ᵢ − (A_inᵀμ)ᵢ − νᵢ| / (1 + |hᵢxᵢ| + |gᵢ| + Σⱼ|aⱼᵢλⱼ| +
    /// Σⱼ|aⱼᵢμⱼ| + |νᵢ|).
    pub stationarity: f64,
    /// Largest constraint violation: rows `|a·x − b|` (equality) or `max(0, b − a·x)` over
    /// `1 + |b| + Σᵢ|aᵢxᵢ|`; bounds `max(0, lo − x, x − hi)` over `1 + |bound|`.
    pub primal_violation: f64,
    /// Largest |multiplier × slack|, each factor normalised as above: for an inequality row
    /// `|μⱼ|·|aⱼ·x − bⱼ| / ((1 + max|mult|)·(1 + |bⱼ| + Σᵢ|aⱼᵢxᵢ|))`; for a bound, |νᵢ| times
    /// the distance to the bound its sign says it is at (over `(1 + max|mult|)·(1+|bound|)`),
    /// or |νᵢ| alone if that bound is infinite.
    pub complementarity: f64,
    /// Largest wrong-sign multiplier over `1 + max|mult|`: an inequality multiplier μⱼ < 0
    /// (scaled by ‖aⱼ‖∞), or a bound multiplier pointing at an infinite bound (νᵢ > 0 with
    /// loᵢ = −∞, νᵢ < 0 with hiᵢ = +∞). "max|mult|" is the largest |λ|, |μ| (both scaled by
    /// their row's ‖a‖∞) or |ν|.
    pub dual_sign_violation: f64,
}

/// Computes the [`KktReport`] of `x` with `multipliers` for `p` (sign convention in the module
/// docs). Slices shorter than the problem's dimensions are treated as zero-padded.
pub fn kkt_residual(p: &QpProblem, x: &[f64], multipliers: Multipliers<'_>) -> KktReport {
    let n = p.n;
    let get = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(0.0);
    let xi = |i: usize| get(x, i);
    let mut report = KktReport::default();

    let mut multiplier_scale = 0.0_f64;
    for j in 0..p.m_eq {
        let norm = p.eq_row(j).iter().fold(0.0_f64, |m, a| m.max(a.abs()));
        multiplier_scale = multiplier_scale.max(get(multipliers.equality, j).abs() * norm);
    }
    for j in 0..p.m_in {
        let norm = p.in_row(j).iter().fold(0.0_f64, |m, a| m.max(a.abs()));
        multiplier_scale = multiplier_scale.max(get(multipliers.inequality, j).abs() * norm);
    }
    for i in 0..n {
        multiplier_scale = multiplier_scale.max(get(multipliers.bound, i).abs());
    }
    let multiplier_scale = 1.0 + multiplier_scale;

    for i in 0..n {
        let (h, g, nu) = (p.hessian_diag[i], p.linear[i], get(multipliers.bound, i));
        let mut residual = h * xi(i) + g - nu;
        let mut magnitude = 1.0 + (h * xi(i)).abs() + g.abs() + nu.abs();
        for j in 0..p.m_eq {
            let term = p.a_eq[j][i] * get(multipliers.equality, j);
            residual -= term;
            magnitude += term.abs();
        }
        for j in 0..p.m_in {
            let term = p.a_in[j][i] * get(multipliers.inequality, j);
            residual -= term;
            magnitude += term.abs();
        }
        report.stationarity = report.stationarity.max(residual.abs() / magnitude);
    }

    let row_scale = |row: &[f64], b: f64| {
        1.0 + b.abs()
            + row
                .iter()
                .enumerate()
                .map(|(i, a)| (a * xi(i)).abs())
                .sum::<f64>()
    };
    for j in 0..p.m_eq {
        let row = p.eq_row(j);
        let residual = (0..n).map(|i| row[i] * xi(i)).sum::<f64>() - p.b_eq[j];
        report.primal_violation = report
            .primal_violation
            .max(residual.abs() / row_scale(row, p.b_eq[j]));
    }
    for j in 0..p.m_in {
        let row = p.in_row(j);
        let scale = row_scale(row, p.b_in[j]);
        let slack = (0..n).map(|i| row[i] * xi(i)).sum::<f64>() - p.b_in[j];
        let mu = get(multipliers.inequality, j);
        report.primal_violation = report.primal_violation.max((-slack).max(0.0) / scale);
        report.complementarity = report
            .complementarity
            .max(mu.abs() * slack.abs() / (multiplier_scale * scale));
        report.dual_sign_violation = report.dual_sign_violation.max(
            (-mu * p.in_row(j).iter().fold(0.0_f64, |m, a| m.max(a.abs()))).max(0.0)
                / multiplier_scale,
        );
    }
    for i in 0..n {
        let (lower, upper, value) = (p.lower[i], p.upper[i], xi(i));
        let below = (lower - value).max(0.0) / (1.0 + lower.abs());
        let above = (value - upper).max(0.0) / (1.0 + upper.abs());
        report.primal_violation = report.primal_violation.max(below).max(above);
        let nu = get(multipliers.bound, i);
        if nu == 0.0 {
            continue;
        }
        // ν > 0 claims "at lower", ν < 0 "at upper".
        let bound = if nu > 0.0 { lower } else { upper };
        let gap = if bound.is_finite() {
            (value - bound).abs() / (1.0 + bound.abs())
        } else {
            report.dual_sign_violation =
                report.dual_sign_violation.max(nu.abs() / multiplier_scale);
            1.0
        };
        report.complementarity = report
            .complementarity
            .max(nu.abs() * gap / multiplier_scale);
    }
    report
}

/// Deterministic test instances shaped like genu's static optimisation, shared by this
/// module's and [`clarabel`]'s tests.
#[cfg(test)]
pub(crate) mod test_support {
    use super::{MAX_EQ, MAX_IN, MAX_VARS, QpProblem};

    /// splitmix64: a tiny, seedable generator, so every instance is reproducible from its seed.
    pub(crate) struct Rng(u64);

    impl Rng {
        pub(crate) fn new(seed: u64) -> Self {
            Self(seed)
        }

        pub(crate) fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }

        /// Uniform in [0, 1).
        pub(crate) fn uniform(&mut self) -> f64 {
            (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
        }

        pub(crate) fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.uniform()
        }

        pub(crate) fn chance(&mut self, probability: f64) -> bool {
            self.uniform() < probability
        }

        /// A cost weight from {1, 1.5, 2}.
        pub(crate) fn weight(&mut self) -> f64 {
            [1.0, 1.5, 2.0][(self.next_u64() % 3) as usize]
        }

        /// A moment arm of ±[0.005, 0.06] m.
        pub(crate) fn moment_arm(&mut self) -> f64 {
            let magnitude = self.range(0.005, 0.06);
            if self.chance(0.5) {
                magnitude
            } else {
                -magnitude
            }
        }
    }

    /// Problem dimensions: `muscles` bounded activations then `reserves` unbounded reserves.
    #[derive(Debug, Clone, Copy)]
    pub(crate) struct Shape {
        pub(crate) muscles: usize,
        pub(crate) reserves: usize,
        pub(crate) m_eq: usize,
        pub(crate) m_in: usize,
    }

    /// A lower-limb-like muscle set: forces, moment arms, contact gains, weights, reserves.
    pub(crate) struct Model {
        pub(crate) shape: Shape,
        max_force: [f64; MAX_VARS],
        weight: [f64; MAX_VARS],
        moment_arm: [[f64; MAX_VARS]; MAX_EQ],
        arm_phase: [[f64; MAX_VARS]; MAX_EQ],
        /// Contact force per unit activation, N (the kᵢ of c₀ + Σ kᵢaᵢ ≥ 0).
        contact_gain: [[f64; MAX_VARS]; MAX_IN],
        reserve_row: [usize; MAX_VARS],
        reserve_strength: [f64; MAX_VARS],
    }

    impl Model {
        pub(crate) fn random(rng: &mut Rng, shape: Shape) -> Self {
            let mut model = Self {
                shape,
                max_force: [0.0; MAX_VARS],
                weight: [1.0; MAX_VARS],
                moment_arm: [[0.0; MAX_VARS]; MAX_EQ],
                arm_phase: [[0.0; MAX_VARS]; MAX_EQ],
                contact_gain: [[0.0; MAX_VARS]; MAX_IN],
                reserve_row: [0; MAX_VARS],
                reserve_strength: [0.0; MAX_VARS],
            };
            for i in 0..shape.muscles {
                model.max_force[i] = rng.range(200f64.ln(), 3500f64.ln()).exp();
                model.weight[i] = rng.weight();
                // Every muscle crosses at least one joint (a muscle with no moment arm is
                // outside the model family, and makes a degenerate bound whose zero
                // multiplier the interior-point oracle can only resolve to about √μ ≈ 1e-6).
                let home = (rng.next_u64() % shape.m_eq.max(1) as u64) as usize;
                for j in 0..shape.m_eq {
                    if j == home || rng.chance(0.4) {
                        model.moment_arm[j][i] = rng.moment_arm();
                        model.arm_phase[j][i] = rng.range(0.0, std::f64::consts::TAU);
                    }
                }
                for j in 0..shape.m_in {
                    if rng.chance(0.35) {
                        model.contact_gain[j][i] = model.max_force[i] * rng.range(-0.3, 1.0);
                    }
                }
            }
            for k in 0..shape.reserves {
                model.reserve_row[k] = k % shape.m_eq.max(1);
                model.reserve_strength[k] = rng.range(1.0, 10.0);
            }
            model
        }

        pub(crate) fn n(&self) -> usize {
            self.shape.muscles + self.shape.reserves
        }

        /// An empty problem with this model's costs and bounds.
        pub(crate) fn problem(&self) -> QpProblem {
            let s = self.shape;
            let mut p = QpProblem::new(self.n(), s.m_eq, s.m_in).unwrap_or_else(|e| panic!("{e}"));
            for i in 0..s.muscles {
                p.hessian_diag_mut()[i] = 2.0 * self.weight[i];
                p.set_bounds(i, 0.0, 1.0);
            }
            for k in 0..s.reserves {
                p.hessian_diag_mut()[s.muscles + k] = 2.0;
            }
            p
        }

        /// Writes A_eq for moment-arm modulation `arm_scale(j, i)` and the reserve columns.
        pub(crate) fn write_moment_rows(
            &self,
            p: &mut QpProblem,
            arm_scale: impl Fn(usize, usize, f64) -> f64,
        ) {
            let s = self.shape;
            for j in 0..s.m_eq {
                let row = p.eq_row_mut(j);
                for (i, entry) in row.iter_mut().enumerate().take(s.muscles) {
                    *entry = self.max_force[i]
                        * self.moment_arm[j][i]
                        * arm_scale(j, i, self.arm_phase[j][i]);
                }
                for k in 0..s.reserves {
                    row[s.muscles + k] = if self.reserve_row[k] == j {
                        self.reserve_strength[k]
                    } else {
                        0.0
                    };
                }
            }
        }

        pub(crate) fn row_has_reserve(&self, j: usize) -> bool {
            (0..self.shape.reserves).any(|k| self.reserve_row[k] == j)
        }
    }

    /// A random feasible instance: moments ±150 N·m on rows with a reserve, moments of a
    /// random activation pattern a₀ on rows without; contact rows feasible at a₀ with a
    /// random margin, so that they are active in a fair share of instances.
    pub(crate) fn random_instance(seed: u64, shape: Shape) -> QpProblem {
        let mut rng = Rng::new(seed);
        let model = Model::random(&mut rng, shape);
        let mut p = model.problem();
        model.write_moment_rows(&mut p, |_, _, _| 1.0);
        let mut a0 = [0.0; MAX_VARS];
        for value in a0.iter_mut().take(shape.muscles) {
            *value = rng.range(0.0, 0.6);
        }
        for j in 0..shape.m_eq {
            p.b_eq_mut()[j] = if model.row_has_reserve(j) {
                rng.range(-150.0, 150.0)
            } else {
                (0..shape.muscles).map(|i| p.eq_row(j)[i] * a0[i]).sum()
            };
        }
        for j in 0..shape.m_in {
            let gains = &model.contact_gain[j];
            p.in_row_mut(j)[..shape.muscles].copy_from_slice(&gains[..shape.muscles]);
            let at_a0: f64 = (0..shape.muscles).map(|i| gains[i] * a0[i]).sum();
            // c₀ = margin − k·a₀, so c₀ + k·a₀ = margin ≥ 0; the constraint reads k·a ≥ −c₀.
            let margin = rng.range(0.0, 0.8) * at_a0.abs();
            p.b_in_mut()[j] = at_a0 - margin;
        }
        p
    }

    /// A smooth gait-like sequence at 1 kHz: moment arms modulated ±25 %, joint moments that
    /// are sinusoids crossing zero, and contact rows whose external term swings negative so
    /// that they bind in part of the cycle.
    pub(crate) struct GaitSequence {
        model: Model,
        amplitude: [f64; MAX_EQ],
        harmonic: [f64; MAX_EQ],
        moment_phase: [f64; MAX_EQ],
        contact_phase: [f64; MAX_IN],
        contact_scale: [f64; MAX_IN],
    }

    impl GaitSequence {
        pub(crate) fn new(seed: u64) -> Self {
            let mut rng = Rng::new(seed);
            let shape = Shape {
                muscles: 50,
                reserves: 4,
                m_eq: 4,
                m_in: 2,
            };
            let model = Model::random(&mut rng, shape);
            let mut sequence = Self {
                model,
                amplitude: [0.0; MAX_EQ],
                harmonic: [1.0; MAX_EQ],
                moment_phase: [0.0; MAX_EQ],
                contact_phase: [0.0; MAX_IN],
                contact_scale: [0.0; MAX_IN],
            };
            for j in 0..shape.m_eq {
                sequence.amplitude[j] = rng.range(40.0, 120.0);
                sequence.harmonic[j] = if rng.chance(0.5) { 1.0 } else { 2.0 };
                sequence.moment_phase[j] = rng.range(0.0, std::f64::consts::TAU);
            }
            for j in 0..shape.m_in {
                sequence.contact_phase[j] = rng.range(0.0, std::f64::consts::TAU);
                let positive: f64 = sequence.model.contact_gain[j]
                    .iter()
                    .map(|k| k.max(0.0))
                    .sum();
                sequence.contact_scale[j] = 0.15 * positive;
            }
            sequence
        }

        pub(crate) fn problem(&self) -> QpProblem {
            let mut p = self.model.problem();
            self.write_frame(0, &mut p);
            p
        }

        /// Writes frame `t` (1 ms per frame, 1 s cycle) into `p` (from [`problem`](Self::problem)).
        pub(crate) fn write_frame(&self, t: usize, p: &mut QpProblem) {
            let s = self.model.shape;
            let omega = std::f64::consts::TAU * t as f64 / 1000.0;
            self.model
                .write_moment_rows(p, |_, _, phase| 1.0 + 0.25 * (omega + phase).sin());
            for j in 0..s.m_eq {
                p.b_eq_mut()[j] =
                    self.amplitude[j] * (self.harmonic[j] * omega + self.moment_phase[j]).sin();
            }
            for j in 0..s.m_in {
                let modulation = 1.0 + 0.2 * (omega + self.contact_phase[j]).cos();
                for i in 0..s.muscles {
                    p.in_row_mut(j)[i] = self.model.contact_gain[j][i] * modulation;
                }
                // External contact term c₀(t) = scale·(sin + 0.5): negative for a third of
                // the cycle, when muscles must hold the contact force at zero or above.
                let external =
                    self.contact_scale[j] * ((omega + self.contact_phase[j]).sin() + 0.5);
                p.b_in_mut()[j] = -external;
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::clarabel::ClarabelQp;
    use super::test_support::{GaitSequence, Shape, random_instance};
    use super::*;
    use ::clarabel::solver::SolverStatus;
    use proptest::test_runner::{Config, RngSeed, TestCaseError, TestRunner};

    const KKT_TOLERANCE: f64 = 1e-9;

    fn never() -> impl FnMut() -> bool {
        || false
    }

    fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()))
    }

    fn kkt_worst(report: &KktReport) -> f64 {
        report
            .stationarity
            .max(report.primal_violation)
            .max(report.complementarity)
            .max(report.dual_sign_violation)
    }

    fn oracle(p: &QpProblem) -> ClarabelQp {
        let mut oracle = ClarabelQp::new_oracle(p).unwrap();
        let status = oracle.solve(p, &mut never()).unwrap();
        assert_eq!(status, QpStatus::Optimal);
        assert_eq!(oracle.clarabel_status(), SolverStatus::Solved);
        oracle
    }

    /// Two-variable problem: min a₀² + a₁² s.t. w·a = b, 0 ≤ a ≤ 1.
    fn two_muscles(w: [f64; 2], b: f64) -> QpProblem {
        let mut p = QpProblem::new(2, 1, 0).unwrap();
        p.hessian_diag_mut().copy_from_slice(&[2.0, 2.0]);
        p.eq_row_mut(0).copy_from_slice(&w);
        p.b_eq_mut()[0] = b;
        p.set_bounds(0, 0.0, 1.0);
        p.set_bounds(1, 0.0, 1.0);
        p
    }

    #[test]
    fn matches_clarabel_oracle_on_random_instances() {
        // Fixed seed: CI runs the same 1000 instances every time (a failure prints its
        // seed and shape, which reproduce it exactly).
        let config = Config {
            cases: 1000,
            failure_persistence: None,
            rng_seed: RngSeed::Fixed(0x6E75_5F71_7000_0001),
            ..Config::default()
        };
        let mut runner = TestRunner::new(config);
        let strategy = (
            proptest::num::u64::ANY,
            40usize..=60,
            4usize..=6,
            4usize..=6,
            0usize..=2,
        );
        let stats =
            std::cell::RefCell::new((0usize, 0usize, 0usize, 0.0_f64, 0.0_f64, 0.0_f64, 0usize));
        let result = runner.run(&strategy, |(seed, muscles, reserves, m_eq, m_in)| {
            let shape = Shape {
                muscles,
                reserves,
                m_eq,
                m_in,
            };
            let p = random_instance(seed, shape);
            let mut cold = ActiveSetSolver::new();
            let status = cold.solve(&p, Start::Cold, &mut never());
            if status != QpStatus::Optimal {
                return Err(TestCaseError::fail(format!("cold status {status:?}")));
            }
            let kkt = kkt_residual(&p, cold.x(), cold.multipliers());
            if kkt_worst(&kkt) > KKT_TOLERANCE {
                return Err(TestCaseError::fail(format!("KKT {kkt:?}")));
            }
            let reference = oracle(&p);
            let dx = max_abs_diff(cold.x(), reference.x());
            let df = (cold.objective() - reference.objective()).abs();
            if dx > 1e-6 || df > 1e-7 * reference.objective().abs() + 1e-12 {
                return Err(TestCaseError::fail(format!(
                    "x differs by {dx:e}, objective by {df:e} of {}",
                    reference.objective()
                )));
            }
            // Warm start from the working set of a different instance of the same shape:
            // exercises the repair of a badly wrong working set.
            let mut warm = ActiveSetSolver::new();
            let other = random_instance(seed ^ 0x5DEE_CE66_D1CE_4E5B, shape);
            warm.solve(&other, Start::Cold, &mut never());
            let status = warm.solve(&p, Start::Warm, &mut never());
            let dx_warm = max_abs_diff(warm.x(), cold.x());
            if status != QpStatus::Optimal || dx_warm > 1e-9 {
                return Err(TestCaseError::fail(format!(
                    "warm from another instance: {status:?}, differs by {dx_warm:e}"
                )));
            }
            let mut s = stats.borrow_mut();
            s.0 += 1;
            s.1 += usize::from((0..m_in).any(|j| cold.inequality_active(j)));
            s.2 += usize::from(m_in > 0);
            s.3 = s.3.max(dx);
            s.4 = s.4.max(df / reference.objective().abs().max(1e-300));
            s.5 = s.5.max(kkt_worst(&kkt));
            s.6 = s.6.max(cold.iterations());
            Ok(())
        });
        if let Err(e) = result {
            panic!("{e}");
        }
        let s = stats.borrow();
        eprintln!(
            "oracle: {} cases, inequality active in {} of {} with rows; max |Δx| {:e}, max rel \
             Δf {:e}, max KKT {:e}, max cold iterations {}",
            s.0, s.1, s.2, s.3, s.4, s.5, s.6
        );
        assert!(
            s.1 * 10 >= s.2,
            "inequality rows should bind in ≥ 10 % of instances"
        );
    }

    #[test]
    fn gait_sequence_warm_equals_cold_and_matches_oracle() {
        let sequence = GaitSequence::new(2024);
        let mut p = sequence.problem();
        let mut warm = ActiveSetSolver::new();
        let mut cold = ActiveSetSolver::new();
        let mut reference = ClarabelQp::new_oracle(&p).unwrap();
        let (mut warm_iterations, mut changed_frames, mut binding_frames) = (0, 0, 0);
        let (mut oracle_frames, mut worst_oracle, mut worst_kkt) = (0, 0.0_f64, 0.0_f64);
        let (mut cold_iterations, mut max_warm, mut worst_warm_cold) = (0, 0, 0.0_f64);
        for t in 0..2000 {
            sequence.write_frame(t, &mut p);
            assert_eq!(
                warm.solve(&p, Start::Warm, &mut never()),
                QpStatus::Optimal,
                "frame {t}"
            );
            assert_eq!(
                cold.solve(&p, Start::Cold, &mut never()),
                QpStatus::Optimal,
                "frame {t}"
            );
            let dx = max_abs_diff(warm.x(), cold.x());
            assert!(dx <= 1e-12, "frame {t}: warm and cold differ by {dx:e}");
            worst_warm_cold = worst_warm_cold.max(dx);
            let kkt = kkt_worst(&kkt_residual(&p, warm.x(), warm.multipliers()));
            assert!(kkt <= KKT_TOLERANCE, "frame {t}: KKT {kkt:e}");
            worst_kkt = worst_kkt.max(kkt);
            warm_iterations += warm.iterations();
            max_warm = max_warm.max(warm.iterations());
            cold_iterations += cold.iterations();
            let changed = warm.iterations() > 0;
            changed_frames += usize::from(changed);
            binding_frames += usize::from((0..p.m_in()).any(|j| warm.inequality_active(j)));
            // The oracle (about 10 ms a solve in a debug build) checks every frame whose
            // working set changed and every 20th frame; the KKT check above certifies all.
            if changed || t % 20 == 0 {
                assert_eq!(
                    reference.solve(&p, &mut never()).unwrap(),
                    QpStatus::Optimal
                );
                let dx = max_abs_diff(warm.x(), reference.x());
                let df = (warm.objective() - reference.objective()).abs();
                assert!(dx <= 1e-6, "frame {t}: oracle differs by {dx:e}");
                assert!(
                    df <= 1e-7 * reference.objective().abs() + 1e-12,
                    "frame {t}: Δf {df:e}"
                );
                worst_oracle = worst_oracle.max(dx);
                oracle_frames += 1;
            }
        }
        eprintln!(
            "gait: warm mean iterations {:.3} (max {max_warm}), cold mean {:.2}; {changed_frames} \
             frames changed the working set, inequality bound in {binding_frames}; oracle on \
             {oracle_frames} frames, max |Δx| {worst_oracle:e}; max KKT {worst_kkt:e}; max \
             |x_warm − x_cold| {worst_warm_cold:e}",
            warm_iterations as f64 / 2000.0,
            cold_iterations as f64 / 2000.0
        );
        assert!(
            changed_frames >= 20,
            "the working set must change now and then"
        );
        assert!(
            binding_frames > 100 && binding_frames < 1900,
            "{binding_frames}"
        );
    }

    #[test]
    fn moment_no_bounded_muscles_can_produce_is_infeasible() {
        // 100·a₀ + 50·a₁ = 500 needs a₀ = a₁ = 3.3 at best, with a ≤ 1 and no reserve.
        let p = two_muscles([100.0, 50.0], 500.0);
        let mut solver = ActiveSetSolver::new();
        assert_eq!(
            solver.solve(&p, Start::Cold, &mut never()),
            QpStatus::Infeasible
        );
        assert_eq!(
            solver.solve(&p, Start::Warm, &mut never()),
            QpStatus::Infeasible
        );
        let mut reference = ClarabelQp::new_oracle(&p).unwrap();
        assert_eq!(
            reference.solve(&p, &mut never()).unwrap(),
            QpStatus::Infeasible
        );
        // The solver recovers on the next feasible frame, warm.
        let p = two_muscles([100.0, 50.0], 100.0);
        assert_eq!(
            solver.solve(&p, Start::Warm, &mut never()),
            QpStatus::Optimal
        );
        assert!((solver.x()[0] - 0.8).abs() < 1e-12 && (solver.x()[1] - 0.4).abs() < 1e-12);
    }

    #[test]
    fn contact_force_muscles_cannot_reach_is_infeasible() {
        let mut p = random_instance(
            11,
            Shape {
                muscles: 40,
                reserves: 4,
                m_eq: 4,
                m_in: 1,
            },
        );
        let reachable: f64 = p.in_row(0).iter().map(|k| k.max(0.0)).sum();
        p.b_in_mut()[0] = 1.01 * reachable;
        let mut solver = ActiveSetSolver::new();
        assert_eq!(
            solver.solve(&p, Start::Cold, &mut never()),
            QpStatus::Infeasible
        );
        p.b_in_mut()[0] = 0.99 * reachable;
        assert_eq!(
            solver.solve(&p, Start::Warm, &mut never()),
            QpStatus::Optimal
        );
        assert!(kkt_worst(&kkt_residual(&p, solver.x(), solver.multipliers())) <= KKT_TOLERANCE);
    }

    /// `base` with one more equality row: `scale` × row `source`, rhs `scale·b + rhs_offset`.
    fn with_extra_row(base: &QpProblem, source: usize, scale: f64, rhs_offset: f64) -> QpProblem {
        let mut p = QpProblem::new(base.n(), base.m_eq() + 1, base.m_in()).unwrap();
        p.hessian_diag_mut().copy_from_slice(base.hessian_diag());
        p.lower_mut().copy_from_slice(base.lower());
        p.upper_mut().copy_from_slice(base.upper());
        for j in 0..base.m_eq() {
            p.eq_row_mut(j).copy_from_slice(base.eq_row(j));
            p.b_eq_mut()[j] = base.b_eq()[j];
        }
        for j in 0..base.m_in() {
            p.in_row_mut(j).copy_from_slice(base.in_row(j));
            p.b_in_mut()[j] = base.b_in()[j];
        }
        let extra = base.m_eq();
        for i in 0..base.n() {
            p.eq_row_mut(extra)[i] = scale * base.eq_row(source)[i];
        }
        p.b_eq_mut()[extra] = scale * base.b_eq()[source] + rhs_offset;
        p
    }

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

    #[test]
    fn inconsistent_dependent_rows_are_infeasible() {
        let base = random_instance(
            6,
            Shape {
                muscles: 45,
                reserves: 4,
                m_eq: 4,
                m_in: 0,
            },
        );
        let mut solver = ActiveSetSolver::new();
        // Same row, different moment.
        let p = with_extra_row(&base, 2, 1.0, 5.0);
        assert_eq!(
            solver.solve(&p, Start::Cold, &mut never()),
            QpStatus::Infeasible
        );
        // 0·x = 1.
        let p = with_extra_row(&base, 2, 0.0, 1.0);
        assert_eq!(
            solver.solve(&p, Start::Cold, &mut never()),
            QpStatus::Infeasible
        );
        assert_eq!(
            solver.solve(&p, Start::Warm, &mut never()),
            QpStatus::Infeasible
        );
    }

    #[test]
    fn zero_external_load_gives_zero_activations() {
        let sequence = GaitSequence::new(3);
        let mut p = sequence.problem();
        let mut solver = ActiveSetSolver::new();
        sequence.write_frame(150, &mut p);
        assert_eq!(
            solver.solve(&p, Start::Cold, &mut never()),
            QpStatus::Optimal
        );
        assert!(solver.x().iter().any(|x| *x > 0.01));
        p.b_eq_mut().fill(0.0);
        p.b_in_mut().fill(0.0); // contact ≥ 0 with no external term
        for start in [Start::Warm, Start::Cold] {
            assert_eq!(solver.solve(&p, start, &mut never()), QpStatus::Optimal);
            assert!(solver.x().iter().all(|x| *x == 0.0), "{:?}", solver.x());
            assert_eq!(solver.objective(), 0.0);
        }
    }

    #[test]
    fn moment_crossing_zero_flips_the_active_set_warm() {
        // Flexor (+50 N·m per unit), extensor (−50), reserve (1 N·m); all weights 1.
        let mut p = QpProblem::new(3, 1, 0).unwrap();
        p.hessian_diag_mut().fill(2.0);
        p.eq_row_mut(0).copy_from_slice(&[50.0, -50.0, 1.0]);
        p.set_bounds(0, 0.0, 1.0);
        p.set_bounds(1, 0.0, 1.0);
        let mut solver = ActiveSetSolver::new();
        // λ from (50²/2 + 1/2)·λ = b; the agonist takes 25·λ, the antagonist rests at 0.
        let agonist = |b: f64| 25.0 * b / 1250.5;
        p.b_eq_mut()[0] = 20.0;
        assert_eq!(
            solver.solve(&p, Start::Cold, &mut never()),
            QpStatus::Optimal
        );
        assert!((solver.x()[0] - agonist(20.0)).abs() < 1e-14 && solver.x()[1] == 0.0);
        assert_eq!(solver.variable_status()[1], VariableStatus::AtLower);
        p.b_eq_mut()[0] = -20.0;
        assert_eq!(
            solver.solve(&p, Start::Warm, &mut never()),
            QpStatus::Optimal
        );
        assert!((solver.x()[1] - agonist(20.0)).abs() < 1e-14 && solver.x()[0] == 0.0);
        assert_eq!(solver.variable_status()[0], VariableStatus::AtLower);
        assert_eq!(solver.variable_status()[1], VariableStatus::Free);
        // The old fixing had the wrong multiplier sign and was dropped, then the new one added.
        assert!(solver.iterations() >= 2, "{}", solver.iterations());
        assert!(kkt_worst(&kkt_residual(&p, solver.x(), solver.multipliers())) <= 1e-15);
    }

    #[test]
    fn should_stop_ends_the_solve_and_the_next_warm_solve_recovers() {
        let p = random_instance(
            8,
            Shape {
                muscles: 50,
                reserves: 4,
                m_eq: 4,
                m_in: 2,
            },
        );
        let mut solver = ActiveSetSolver::new();
        assert_eq!(
            solver.solve(&p, Start::Cold, &mut || true),
            QpStatus::Stopped
        );
        assert_eq!(solver.iterations(), 0);
        let mut polls = 0;
        let mut stop_after_three = || {
            polls += 1;
            polls > 3
        };
        assert_eq!(
            solver.solve(&p, Start::Cold, &mut stop_after_three),
            QpStatus::Stopped
        );
        assert_eq!(solver.iterations(), 3);
        assert_eq!(
            solver.solve(&p, Start::Warm, &mut never()),
            QpStatus::Optimal
        );
        let mut polled = false;
        // Solved already: a warm solve needs no working-set change, so it never polls.
        assert_eq!(
            solver.solve(&p, Start::Warm, &mut || {
                polled = true;
                true
            }),
            QpStatus::Optimal
        );
        assert!(!polled);
    }

    #[test]
    fn iteration_cap_gives_iteration_limit() {
        let p = random_instance(
            9,
            Shape {
                muscles: 50,
                reserves: 4,
                m_eq: 4,
                m_in: 2,
            },
        );
        let mut solver = ActiveSetSolver::new();
        assert_eq!(solver.iteration_limit(), DEFAULT_ITERATION_LIMIT);
        solver.set_iteration_limit(2);
        assert_eq!(
            solver.solve(&p, Start::Cold, &mut never()),
            QpStatus::IterationLimit
        );
        assert_eq!(solver.iterations(), 2);
        solver.set_iteration_limit(DEFAULT_ITERATION_LIMIT);
        assert_eq!(
            solver.solve(&p, Start::Warm, &mut never()),
            QpStatus::Optimal
        );
        let expected = oracle(&p);
        assert!(max_abs_diff(solver.x(), expected.x()) <= 1e-6);
    }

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

    #[test]
    fn warm_start_survives_shape_and_bound_changes() {
        let a = random_instance(
            12,
            Shape {
                muscles: 50,
                reserves: 4,
                m_eq: 4,
                m_in: 2,
            },
        );
        let b = random_instance(
            13,
            Shape {
                muscles: 44,
                reserves: 5,
                m_eq: 5,
                m_in: 1,
            },
        );
        let mut solver = ActiveSetSolver::new();
        let mut cold = ActiveSetSolver::new();
        assert_eq!(
            solver.solve(&a, Start::Warm, &mut never()),
            QpStatus::Optimal
        );
        assert_eq!(
            solver.solve(&b, Start::Warm, &mut never()),
            QpStatus::Optimal
        );
        assert_eq!(cold.solve(&b, Start::Cold, &mut never()), QpStatus::Optimal);
        assert!(max_abs_diff(solver.x(), cold.x()) <= 1e-12);
        // A variable fixed at its lower bound loses that bound: the warm start frees it.
        let fixed = solver
            .variable_status()
            .iter()
            .position(|s| *s == VariableStatus::AtLower);
        let fixed = fixed.expect("some muscle rests at 0");
        let mut c = b.clone();
        c.lower_mut()[fixed] = f64::NEG_INFINITY;
        assert_eq!(
            solver.solve(&c, Start::Warm, &mut never()),
            QpStatus::Optimal
        );
        assert_eq!(cold.solve(&c, Start::Cold, &mut never()), QpStatus::Optimal);
        assert!(max_abs_diff(solver.x(), cold.x()) <= 1e-12);
        assert!(
            solver.x()[fixed] < 0.0,
            "an unbounded muscle with pull may go negative"
        );
    }

    #[test]
    fn saturated_muscles_and_fixed_variables_match_the_oracle() {
        let mut at_upper = 0;
        for seed in 0..40 {
            // Five reserves on four rows: reserves 0 and 4 share row 0.
            let shape = Shape {
                muscles: 45,
                reserves: 5,
                m_eq: 4,
                m_in: 2,
            };
            let mut p = random_instance(1000 + seed, shape);
            // Moments far beyond what the cheap muscles give: many saturate at 1.
            for b in p.b_eq_mut() {
                *b *= 6.0;
            }
            // Two variables pinned (lo = hi): muscle 3 at 0.3 (taken out of the contact rows,
            // which the generator made feasible for a different value), and the second reserve
            // of row 0 at 0 (row 0 keeps reserve 0, so the problem stays feasible).
            p.set_bounds(3, 0.3, 0.3);
            for j in 0..shape.m_in {
                p.in_row_mut(j)[3] = 0.0;
            }
            p.set_bounds(shape.muscles + 4, 0.0, 0.0);
            let expected = oracle(&p);
            let mut solver = ActiveSetSolver::new();
            for start in [Start::Cold, Start::Warm] {
                assert_eq!(
                    solver.solve(&p, start, &mut never()),
                    QpStatus::Optimal,
                    "seed {seed}"
                );
                let dx = max_abs_diff(solver.x(), expected.x());
                assert!(dx <= 1e-6, "seed {seed}: differs from the oracle by {dx:e}");
                let kkt = kkt_worst(&kkt_residual(&p, solver.x(), solver.multipliers()));
                assert!(kkt <= KKT_TOLERANCE, "seed {seed}: KKT {kkt:e}");
                assert_eq!(solver.x()[3], 0.3);
                assert_eq!(solver.x()[shape.muscles + 4], 0.0);
            }
            at_upper += solver
                .variable_status()
                .iter()
                .filter(|s| **s == VariableStatus::AtUpper)
                .count();
        }
        assert!(at_upper >= 40, "upper bounds must be exercised: {at_upper}");
    }

    #[test]
    fn kkt_residual_flags_wrong_multipliers() {
        let p = random_instance(
            14,
            Shape {
                muscles: 40,
                reserves: 4,
                m_eq: 4,
                m_in: 2,
            },
        );
        let mut solver = ActiveSetSolver::new();
        assert_eq!(
            solver.solve(&p, Start::Cold, &mut never()),
            QpStatus::Optimal
        );
        let good = kkt_residual(&p, solver.x(), solver.multipliers());
        assert!(kkt_worst(&good) <= 1e-13, "{good:?}");
        let zeros = [0.0; MAX_VARS];
        let bad = kkt_residual(
            &p,
            solver.x(),
            Multipliers {
                equality: &zeros,
                inequality: &zeros,
                bound: &zeros,
            },
        );
        assert!(bad.stationarity > 1e-3, "{bad:?}");
        let negative = [-1.0; MAX_IN];
        let bad = kkt_residual(
            &p,
            solver.x(),
            Multipliers {
                inequality: &negative,
                ..solver.multipliers()
            },
        );
        assert!(bad.dual_sign_violation > 1e-3, "{bad:?}");
        let mut shifted = [0.0; MAX_VARS];
        shifted[..p.n()].copy_from_slice(solver.x());
        shifted[0] -= 0.5; // below its lower bound of 0
        assert!(kkt_residual(&p, &shifted[..p.n()], solver.multipliers()).primal_violation > 0.1);
        assert!(solver.working_set_size() >= p.m_eq());
    }

    #[test]
    fn a_restored_working_set_warm_starts_a_distant_frame_in_few_changes() {
        // The onset warm start of static_opt: a frame one gait period later is solved from
        // the working set saved at the same phase, not from the one the solver ended on.
        let sequence = GaitSequence::new(5);
        let mut p = sequence.problem();
        let mut solver = ActiveSetSolver::new();
        sequence.write_frame(100, &mut p);
        assert_eq!(
            solver.solve(&p, Start::Cold, &mut || false),
            QpStatus::Optimal
        );
        let saved = solver.working_set();
        let at_phase = solver.x()[..p.n()].to_vec();
        // Move on half a period, then come back to the saved phase.
        sequence.write_frame(600, &mut p);
        assert_eq!(
            solver.solve(&p, Start::Cold, &mut || false),
            QpStatus::Optimal
        );
        assert_ne!(solver.working_set(), saved);
        sequence.write_frame(100, &mut p);
        solver.restore_working_set(&saved);
        assert_eq!(
            solver.solve(&p, Start::Warm, &mut || false),
            QpStatus::Optimal
        );
        assert_eq!(solver.iterations(), 0);
        assert_eq!(solver.working_set(), saved);
        for (a, b) in solver.x()[..p.n()].iter().zip(&at_phase) {
            assert!((a - b).abs() <= 1e-12, "{a} vs {b}");
        }
    }
}
