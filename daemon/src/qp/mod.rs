//! The static-optimisation QP (docs/signals.md steps 7–8): problem storage, the warm-started dual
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
//!   working-set solve and one feasibility scan (measured in docs/performance.md).
//!
//! # Files, by job
//!
//! - `problem.rs`: [`QpProblem`], the fixed-capacity storage and its accessors, the data
//!   checks, and what a solve derives from the rows once per problem revision (1/h, row norms,
//!   Schur pivot scales; [`QpProblem::precompute`]), shared by every solver of that problem.
//! - `active_set.rs`: [`ActiveSetSolver`], the GI iteration (warm start, dual-feasibility
//!   repair, most-violated search, the GI step and its ratio test, the final rebuild rule),
//!   with [`QpStatus`] and [`Tolerances`]; its child `active_set/subproblem.rs` holds the
//!   working-set subproblem: the Gram matrix and its rank-one updates, the Cholesky factor of
//!   the Schur complement with its dependence test, and the range-space solve.
//! - `working_set.rs`: [`WorkingSet`] (a per-variable [`VariableStatus`] plus a flag per general
//!   row), the cold set and the warm-start repair, and [`Start`]; also the snapshot that
//!   [`ActiveSetSolver::working_set`] saves and [`ActiveSetSolver::restore_working_set`] restores.
//! - `kkt.rs`: [`kkt_residual`], [`KktReport`] and the [`Multipliers`] view.
//! - `kernels.rs`: the four-lane dot, axpy and fused reductions the hot loops share.
//! - [`clarabel`]: the persistent Clarabel solver (fallback and test oracle) and the exact
//!   envelope as a cone program.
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

mod active_set;
pub mod clarabel;
mod kernels;
mod kkt;
mod problem;
#[cfg(test)]
pub(crate) mod test_support;
mod working_set;

pub use active_set::{ActiveSetSolver, DEFAULT_ITERATION_LIMIT, QpStatus, Tolerances};
pub use kkt::{KktReport, Multipliers, kkt_residual};
pub use problem::{MAX_EQ, MAX_IN, MAX_ROWS, MAX_VARS, QpProblem};
pub use working_set::{Start, VariableStatus, WorkingSet};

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
