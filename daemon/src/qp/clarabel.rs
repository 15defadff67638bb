//! A persistent Clarabel interior-point solver for the same [`QpProblem`]: the fallback when
//! the active-set solver fails (docs/static-optimisation.md), and, built with tight tolerances, the test
//! oracle.
//!
//! Owns one `clarabel::solver::DefaultSolver`, built once per problem shape with a fixed CSC
//! pattern, and updates its data in place on every call (`update_P`, `update_q`, `update_A`,
//! `update_b`). Facts this relies on (checked against Clarabel 0.11's source and docs):
//!
//! - Clarabel 0.11 cannot warm-start: every solve starts from its own initial point, so a
//!   solve costs a full interior-point run (about 12–16 iterations) however close the data is
//!   to the last frame's.
//! - Data updates need an unchanged sparsity pattern, so the pattern holds *every* entry that
//!   may ever be non-zero: all of A_eq and A_in, and one row per finite bound, with explicit
//!   zeros kept (`input_sparse_dropzeros(false)`, the default, set explicitly here) and
//!   presolve off (it would otherwise be allowed to remove rows and forbid updates).
//! - The deadline is the caller's `should_stop`, polled through `set_termination_callback`
//!   once per interior-point iteration. `settings.time_limit` is never used: on a persistent
//!   solver it is compared with a timer that accumulates across solves (Clarabel.rs #233).
//! - A terminated (`Stopped`) iterate is not a usable solution.
//! - Allocation: building the solver allocates (about 100 allocations). A solve through
//!   [`ClarabelQp::solve`] writes only into buffers allocated at construction, but Clarabel
//!   itself makes exactly 1 heap allocation per `solve()` (counted in `tests/alloc.rs`): its
//!   internal timers start a fresh "solve" timer each call, and the first sub-timer inserted
//!   into it allocates that timer's `HashMap` table (about 400 bytes, freed at the next
//!   solve). No setting avoids it, so a frame that falls back to Clarabel allocates once; a
//!   zero-allocation proof of the hot loop must not include fallback frames.
//!
//! Clarabel's form is `min ½xᵀPx + qᵀx` s.t. `Ax + s = b`, `s ∈ K`. The rows are, in order:
//! A_eq (zero cone), −A_in with rhs −b_in (non-negative cone), then for each variable in turn
//! −eᵢᵀ with rhs −loᵢ if loᵢ is finite and eᵢᵀ with rhs hiᵢ if hiᵢ is finite (non-negative
//! cone). Its duals z satisfy `Px + q + Aᵀz = 0`, which maps to this module's convention as
//! λ = −z_eq, μ = z_in, νᵢ = z_loᵢ − z_hiᵢ.

use std::sync::Arc;
use std::sync::atomic::{AtomicPtr, Ordering};

use ::clarabel::algebra::CscMatrix;
use ::clarabel::solver::{
    DataUpdateError, DefaultInfo, DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver,
    SolverError, SolverStatus, SupportedConeT,
};

use super::{MAX_EQ, MAX_IN, MAX_VARS, Multipliers, QpError, QpProblem, QpStatus};

/// Why a [`ClarabelQp`] could not be built or could not run a problem.
#[derive(Debug, thiserror::Error)]
pub enum ClarabelQpError {
    /// The problem data is unusable.
    #[error(transparent)]
    Problem(#[from] QpError),
    /// The problem does not fit the solver's fixed pattern: a different (n, m_eq, m_in), or a
    /// bound that is finite now and was infinite at construction (or the reverse).
    #[error(
        "problem shape (n {n}, m_eq {m_eq}, m_in {m_in}, finite bounds {finite_bounds}) does not \
         match the solver's pattern"
    )]
    PatternMismatch {
        /// The problem's n.
        n: usize,
        /// The problem's m_eq.
        m_eq: usize,
        /// The problem's m_in.
        m_in: usize,
        /// The problem's number of finite bounds.
        finite_bounds: usize,
    },
    /// [`near_optimal_minimum`] was given a direction of the wrong length.
    #[error("direction has {found} entries for a problem of {expected} variables")]
    DirectionLength {
        /// The problem's n.
        expected: usize,
        /// The direction's length.
        found: usize,
    },
    /// Clarabel rejected the problem or the settings at construction.
    #[error("clarabel setup failed: {0}")]
    Setup(#[from] SolverError),
    /// Clarabel rejected an in-place data update (cannot happen with this module's settings).
    #[error("clarabel data update failed: {0}")]
    Update(#[from] DataUpdateError),
    /// The settings builder failed (cannot happen with the fixed settings used here).
    #[error("clarabel settings: {0}")]
    Settings(String),
}

/// Which settings a [`ClarabelQp`] is built with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClarabelMode {
    /// The runtime fallback: default tolerances (1e-8), iterative refinement off (about 40 %
    /// faster here at the same accuracy, notes §3.2), presolve off, quiet.
    Fallback,
    /// The test oracle: feasibility tolerance 1e-11, duality-gap tolerances (absolute and
    /// relative) 1e-12, iterative refinement on, up to 500 iterations. The gap is one decade
    /// tighter than 1e-11 because an interior-point method leaves a bound that is active with
    /// a (near-)zero multiplier at about √μ from the bound: measured over 1000 random
    /// genu-shaped instances, the largest activation difference from the exact active-set
    /// solution was 7.9e-7 at 1e-11 and under 1e-7 at 1e-12, with every solve `Solved`.
    Oracle,
}

/// The slot through which the termination callback, installed once, reaches the `should_stop`
/// of the solve in progress. It holds a pointer to a `&mut dyn FnMut() -> bool` that lives on
/// [`ClarabelQp::solve`]'s stack, and is null outside `solve`.
#[derive(Debug, Default)]
struct StopSlot {
    current: AtomicPtr<()>,
}

impl StopSlot {
    fn poll(&self) -> bool {
        let pointer = self.current.load(Ordering::Acquire);
        if pointer.is_null() {
            return false;
        }
        // SAFETY: a non-null pointer was stored by `ClarabelQp::solve` from
        // `&mut should_stop`, a local `&mut dyn FnMut() -> bool` that outlives the
        // `DefaultSolver::solve` call during which this runs; `SlotGuard` nulls it before that
        // local goes out of scope, including on unwind. Clarabel calls the termination
        // callback synchronously on the thread that called `solve`, and `solve` holds
        // `&mut self`, so no other reference to the closure is live while we use it.
        let should_stop = unsafe { &mut *pointer.cast::<&mut dyn FnMut() -> bool>() };
        should_stop()
    }
}

/// Nulls the slot when dropped, so a dangling pointer can never be observed.
struct SlotGuard<'a>(&'a StopSlot);

impl Drop for SlotGuard<'_> {
    fn drop(&mut self) {
        self.0
            .current
            .store(std::ptr::null_mut(), Ordering::Release);
    }
}

/// Problem data in Clarabel's order (module docs), allocated once at construction.
#[derive(Debug)]
struct Buffers {
    /// Diagonal of P (the only stored entries of its upper triangle).
    p_values: Vec<f64>,
    q: Vec<f64>,
    /// A's non-zeros in CSC order, structural zeros included.
    a_values: Vec<f64>,
    b: Vec<f64>,
}

impl Buffers {
    /// Writes `p` into the buffers. Allocates nothing.
    fn fill(&mut self, p: &QpProblem, lower_finite: &[bool], upper_finite: &[bool]) {
        let (n, m_eq, m_in) = (p.n(), p.m_eq(), p.m_in());
        self.p_values.copy_from_slice(p.hessian_diag());
        self.q.copy_from_slice(p.linear());
        let mut k = 0;
        for i in 0..n {
            for j in 0..m_eq {
                self.a_values[k] = p.eq_row(j)[i];
                k += 1;
            }
            for j in 0..m_in {
                self.a_values[k] = -p.in_row(j)[i];
                k += 1;
            }
            for (finite, coefficient) in [(lower_finite[i], -1.0), (upper_finite[i], 1.0)] {
                if finite {
                    self.a_values[k] = coefficient;
                    k += 1;
                }
            }
        }
        self.b[..m_eq].copy_from_slice(p.b_eq());
        for j in 0..m_in {
            self.b[m_eq + j] = -p.b_in()[j];
        }
        let mut row = m_eq + m_in;
        for i in 0..n {
            if lower_finite[i] {
                self.b[row] = -p.lower()[i];
                row += 1;
            }
            if upper_finite[i] {
                self.b[row] = p.upper()[i];
                row += 1;
            }
        }
    }
}

/// A persistent Clarabel solver for one problem shape; see the module docs.
pub struct ClarabelQp {
    solver: DefaultSolver<f64>,
    mode: ClarabelMode,
    n: usize,
    m_eq: usize,
    m_in: usize,
    lower_finite: [bool; MAX_VARS],
    upper_finite: [bool; MAX_VARS],
    buffers: Buffers,
    stop_slot: Arc<StopSlot>,
    // The last result, in this module's conventions.
    x: [f64; MAX_VARS],
    equality_multipliers: [f64; MAX_EQ],
    inequality_multipliers: [f64; MAX_IN],
    bound_multipliers: [f64; MAX_VARS],
    status: QpStatus,
    clarabel_status: SolverStatus,
    iterations: u32,
    objective: f64,
}

impl std::fmt::Debug for ClarabelQp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClarabelQp")
            .field("mode", &self.mode)
            .field("n", &self.n)
            .field("m_eq", &self.m_eq)
            .field("m_in", &self.m_in)
            .field("status", &self.status)
            .field("clarabel_status", &self.clarabel_status)
            .finish_non_exhaustive()
    }
}

impl ClarabelQp {
    /// The runtime fallback for problems shaped like `template` (dimensions and which bounds
    /// are finite); `template`'s values seed the solver's equilibration, so pass a typical frame.
    pub fn new(template: &QpProblem) -> Result<Self, ClarabelQpError> {
        Self::with_mode(template, ClarabelMode::Fallback)
    }

    /// The tight-tolerance test oracle for problems shaped like `template`.
    pub fn new_oracle(template: &QpProblem) -> Result<Self, ClarabelQpError> {
        Self::with_mode(template, ClarabelMode::Oracle)
    }

    /// A solver with the given settings for problems shaped like `template`.
    pub fn with_mode(template: &QpProblem, mode: ClarabelMode) -> Result<Self, ClarabelQpError> {
        template.validate()?;
        let (n, m_eq, m_in) = (template.n(), template.m_eq(), template.m_in());
        let (lower_finite, upper_finite) = finite_bounds(template);
        let bound_rows = lower_finite[..n].iter().filter(|f| **f).count()
            + upper_finite[..n].iter().filter(|f| **f).count();
        let rows = m_eq + m_in + bound_rows;

        // P: the upper triangle of diag(h).
        let p_matrix = CscMatrix::new(
            n,
            n,
            (0..=n).collect(),
            (0..n).collect(),
            template.hessian_diag().to_vec(),
        );
        let (colptr, rowval) =
            constraint_pattern(m_eq + m_in, &lower_finite[..n], &upper_finite[..n]);
        let mut buffers = Buffers {
            p_values: vec![0.0; n],
            q: vec![0.0; n],
            a_values: vec![0.0; rowval.len()],
            b: vec![0.0; rows],
        };
        buffers.fill(template, &lower_finite, &upper_finite);
        // Clarabel's one-off equilibration is computed from these values, so the template
        // should be a representative frame.
        let a_matrix = CscMatrix::new(rows, n, colptr, rowval, buffers.a_values.clone());
        let mut solver = Self::build_solver(
            &p_matrix,
            &buffers.q,
            &a_matrix,
            &buffers.b,
            m_eq,
            rows - m_eq,
            mode,
        )?;
        let stop_slot = Arc::new(StopSlot::default());
        let slot = Arc::clone(&stop_slot);
        solver.set_termination_callback(move |_info: &DefaultInfo<f64>| slot.poll());
        Ok(Self {
            solver,
            mode,
            n,
            m_eq,
            m_in,
            lower_finite,
            upper_finite,
            buffers,
            stop_slot,
            x: [0.0; MAX_VARS],
            equality_multipliers: [0.0; MAX_EQ],
            inequality_multipliers: [0.0; MAX_IN],
            bound_multipliers: [0.0; MAX_VARS],
            status: QpStatus::Singular,
            clarabel_status: SolverStatus::Unsolved,
            iterations: 0,
            objective: 0.0,
        })
    }

    fn build_solver(
        p_matrix: &CscMatrix<f64>,
        q: &[f64],
        a_matrix: &CscMatrix<f64>,
        b: &[f64],
        zero_rows: usize,
        nonnegative_rows: usize,
        mode: ClarabelMode,
    ) -> Result<DefaultSolver<f64>, ClarabelQpError> {
        let mut cones = Vec::with_capacity(2);
        if zero_rows > 0 {
            cones.push(SupportedConeT::ZeroConeT(zero_rows));
        }
        if nonnegative_rows > 0 {
            cones.push(SupportedConeT::NonnegativeConeT(nonnegative_rows));
        }
        let settings = Self::settings(mode)?;
        Ok(DefaultSolver::new(
            p_matrix, q, a_matrix, b, &cones, settings,
        )?)
    }

    fn settings(mode: ClarabelMode) -> Result<DefaultSettings<f64>, ClarabelQpError> {
        let mut builder = DefaultSettingsBuilder::default();
        builder
            .verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false);
        match mode {
            ClarabelMode::Fallback => {
                builder.iterative_refinement_enable(false);
            }
            ClarabelMode::Oracle => {
                builder
                    .iterative_refinement_enable(true)
                    .tol_gap_abs(1e-12)
                    .tol_gap_rel(1e-12)
                    .tol_feas(1e-11)
                    .max_iter(500);
            }
        }
        builder
            .build()
            .map_err(|e| ClarabelQpError::Settings(e.to_string()))
    }

    /// Solves `p` from Clarabel's own starting point, polling `should_stop` once per
    /// interior-point iteration. `p` must have the shape and finite-bound pattern given at
    /// construction.
    pub fn solve(
        &mut self,
        p: &QpProblem,
        should_stop: &mut dyn FnMut() -> bool,
    ) -> Result<QpStatus, ClarabelQpError> {
        p.validate()?;
        let finite_bounds = p.lower().iter().filter(|v| v.is_finite()).count()
            + p.upper().iter().filter(|v| v.is_finite()).count();
        let same_bounds = (0..p.n()).all(|i| {
            p.lower()[i].is_finite() == self.lower_finite[i]
                && p.upper()[i].is_finite() == self.upper_finite[i]
        });
        if (p.n(), p.m_eq(), p.m_in()) != (self.n, self.m_eq, self.m_in) || !same_bounds {
            return Err(ClarabelQpError::PatternMismatch {
                n: p.n(),
                m_eq: p.m_eq(),
                m_in: p.m_in(),
                finite_bounds,
            });
        }
        self.buffers.fill(p, &self.lower_finite, &self.upper_finite);
        self.solver.update_P(&self.buffers.p_values)?;
        self.solver.update_q(&self.buffers.q)?;
        self.solver.update_A(&self.buffers.a_values)?;
        self.solver.update_b(&self.buffers.b)?;

        let mut stop: &mut dyn FnMut() -> bool = should_stop;
        {
            let slot = &*self.stop_slot;
            let _guard = SlotGuard(slot);
            let pointer: *mut &mut dyn FnMut() -> bool = &mut stop;
            slot.current.store(pointer.cast(), Ordering::Release);
            self.solver.solve();
        }

        self.read_solution(p);
        Ok(self.status)
    }

    /// Takes the status, x and the multipliers (in the module's sign convention) from
    /// Clarabel's solution.
    fn read_solution(&mut self, p: &QpProblem) {
        let solution = &self.solver.solution;
        self.clarabel_status = solution.status;
        self.iterations = solution.iterations;
        self.status = map_status(solution.status);
        let n = self.n;
        self.x[..n].copy_from_slice(&solution.x[..n]);
        for j in 0..self.m_eq {
            self.equality_multipliers[j] = -solution.z[j];
        }
        for j in 0..self.m_in {
            self.inequality_multipliers[j] = solution.z[self.m_eq + j];
        }
        let mut row = self.m_eq + self.m_in;
        for i in 0..n {
            let mut nu = 0.0;
            if self.lower_finite[i] {
                nu += solution.z[row];
                row += 1;
            }
            if self.upper_finite[i] {
                nu -= solution.z[row];
                row += 1;
            }
            self.bound_multipliers[i] = nu;
        }
        self.objective = p.objective(&self.x[..n]);
    }

    /// The last solution (meaningful only after `Optimal`); length n.
    pub fn x(&self) -> &[f64] {
        &self.x[..self.n]
    }

    /// Objective at [`x`](Self::x).
    pub fn objective(&self) -> f64 {
        self.objective
    }

    /// The last status.
    pub fn status(&self) -> QpStatus {
        self.status
    }

    /// Clarabel's own status for the last solve (finer than [`QpStatus`]; e.g. `AlmostSolved`
    /// maps to `Optimal`).
    pub fn clarabel_status(&self) -> SolverStatus {
        self.clarabel_status
    }

    /// Interior-point iterations of the last solve.
    pub fn iterations(&self) -> u32 {
        self.iterations
    }

    /// The last solve's multipliers in the module's sign convention.
    pub fn multipliers(&self) -> Multipliers<'_> {
        Multipliers {
            equality: &self.equality_multipliers[..self.m_eq],
            inequality: &self.inequality_multipliers[..self.m_in],
            bound: &self.bound_multipliers[..self.n],
        }
    }

    /// Which settings this solver was built with.
    pub fn mode(&self) -> ClarabelMode {
        self.mode
    }
}

/// Which of `p`'s bounds are finite, lower and upper.
fn finite_bounds(p: &QpProblem) -> ([bool; MAX_VARS], [bool; MAX_VARS]) {
    let mut lower_finite = [false; MAX_VARS];
    let mut upper_finite = [false; MAX_VARS];
    for i in 0..p.n() {
        lower_finite[i] = p.lower()[i].is_finite();
        upper_finite[i] = p.upper()[i].is_finite();
    }
    (lower_finite, upper_finite)
}

/// A's sparsity pattern (column pointers, row indices): column i holds the `general_rows`
/// rows (all entries, zeros kept), then a row per finite bound of variable i.
fn constraint_pattern(
    general_rows: usize,
    lower_finite: &[bool],
    upper_finite: &[bool],
) -> (Vec<usize>, Vec<usize>) {
    let mut colptr = Vec::with_capacity(lower_finite.len() + 1);
    let mut rowval = Vec::new();
    let mut next_bound_row = general_rows;
    colptr.push(0);
    for (&lower, &upper) in lower_finite.iter().zip(upper_finite) {
        rowval.extend(0..general_rows);
        for finite in [lower, upper] {
            if finite {
                rowval.push(next_bound_row);
                next_bound_row += 1;
            }
        }
        colptr.push(rowval.len());
    }
    (colptr, rowval)
}

/// Constraint rows in triplet form, with their right-hand sides.
struct Triplets {
    rows: Vec<usize>,
    cols: Vec<usize>,
    values: Vec<f64>,
    b: Vec<f64>,
}

impl Triplets {
    fn push(&mut self, r: usize, c: usize, v: f64) {
        self.rows.push(r);
        self.cols.push(c);
        self.values.push(v);
    }

    /// A new row with the one entry `v` in column `c` and right-hand side `rhs`.
    fn push_row(&mut self, c: usize, v: f64, rhs: f64) {
        self.push(self.b.len(), c, v);
        self.b.push(rhs);
    }
}

/// `p`'s constraints as Clarabel rows: the equality rows (zero cone), then the inequality
/// rows and the finite bounds as `s = b − a·x ≥ 0`.
fn polyhedral_rows(p: &QpProblem) -> Triplets {
    let (n, m_eq, m_in) = (p.n(), p.m_eq(), p.m_in());
    let mut t = Triplets {
        rows: Vec::new(),
        cols: Vec::new(),
        values: Vec::new(),
        b: Vec::new(),
    };
    for j in 0..m_eq {
        for i in 0..n {
            t.push(j, i, p.eq_row(j)[i]);
        }
        t.b.push(p.b_eq()[j]);
    }
    for j in 0..m_in {
        for i in 0..n {
            t.push(m_eq + j, i, -p.in_row(j)[i]);
        }
        t.b.push(-p.b_in()[j]);
    }
    for i in 0..n {
        if p.lower()[i].is_finite() {
            t.push_row(i, -1.0, -p.lower()[i]);
        }
        if p.upper()[i].is_finite() {
            t.push_row(i, 1.0, p.upper()[i]);
        }
    }
    t
}

/// Tolerances one to two decades looser than the QP oracle's: at 1e-12 (and at a 1e-10
/// feasibility tolerance) the envelope's conic problem ends `AlmostSolved` on some of the
/// bundled trial's frames, while these are still far below the envelope's own tolerance
/// (5 %, 1 N).
fn cone_oracle_settings() -> Result<DefaultSettings<f64>, ClarabelQpError> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .iterative_refinement_enable(true)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-9)
        .max_iter(500)
        .build()
        .map_err(|e| ClarabelQpError::Settings(e.to_string()))
}

/// The exact extreme of a linear function over the near-optimal set of `p`: the minimum of
/// `direction·x` over every `x` satisfying `p`'s constraints with objective
/// `½xᵀHx + gᵀx ≤ cost_budget` (negate `direction` for the maximum). This is the envelope of
/// docs/estimators.md computed without any approximation, as a second-order cone program: the cost
/// condition is `‖√h ⊙ (x + g/h)‖₂ ≤ √(2·cost_budget + Σ gᵢ²/hᵢ)`. It builds a fresh Clarabel
/// solver at oracle tolerances, so it allocates and takes milliseconds: it is the reference
/// that the hot path's warm envelope (`static_opt`) is tested against, not a hot-path tool.
/// `None` when Clarabel does not reach `Solved` (e.g. the budget is below the optimum).
pub fn near_optimal_minimum(
    p: &QpProblem,
    direction: &[f64],
    cost_budget: f64,
) -> Result<Option<f64>, ClarabelQpError> {
    p.validate()?;
    let (n, m_eq) = (p.n(), p.m_eq());
    if direction.len() != n {
        return Err(ClarabelQpError::DirectionLength {
            expected: n,
            found: direction.len(),
        });
    }
    let mut a = polyhedral_rows(p);
    let nonnegative_rows = a.b.len() - m_eq;
    let completed: f64 = (0..n)
        .map(|i| p.linear()[i] * p.linear()[i] / p.hessian_diag()[i])
        .sum();
    let radius_sq = 2.0 * cost_budget + completed;
    if radius_sq.is_nan() || radius_sq < 0.0 {
        return Ok(None);
    }
    a.b.push(radius_sq.sqrt());
    for i in 0..n {
        let root = p.hessian_diag()[i].sqrt();
        a.push_row(i, -root, p.linear()[i] / root);
    }
    let Triplets {
        rows,
        cols,
        values,
        b,
    } = a;
    let a_matrix = CscMatrix::new_from_triplets(b.len(), n, rows, cols, values);
    let p_matrix = CscMatrix::zeros((n, n));
    let mut cones = Vec::with_capacity(3);
    if m_eq > 0 {
        cones.push(SupportedConeT::ZeroConeT(m_eq));
    }
    if nonnegative_rows > 0 {
        cones.push(SupportedConeT::NonnegativeConeT(nonnegative_rows));
    }
    cones.push(SupportedConeT::SecondOrderConeT(n + 1));
    let settings = cone_oracle_settings()?;
    // The objective in units of its largest coefficient (newtons per activation here, so
    // hundreds), which keeps the gap tolerances meaningful.
    let scale = direction
        .iter()
        .fold(0.0f64, |m, d| m.max(d.abs()))
        .max(f64::MIN_POSITIVE);
    let scaled: Vec<f64> = direction.iter().map(|d| d / scale).collect();
    let mut solver = DefaultSolver::new(&p_matrix, &scaled, &a_matrix, &b, &cones, settings)?;
    solver.solve();
    Ok(match solver.solution.status {
        SolverStatus::Solved => Some(solver.solution.obj_val * scale),
        _ => None,
    })
}

/// Clarabel's status as a [`QpStatus`]. `AlmostSolved` (reduced accuracy, still within
/// Clarabel's reduced tolerances) counts as `Optimal`; callers that need full accuracy check
/// [`ClarabelQp::clarabel_status`].
fn map_status(status: SolverStatus) -> QpStatus {
    match status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => QpStatus::Optimal,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            QpStatus::Infeasible
        }
        SolverStatus::MaxIterations => QpStatus::IterationLimit,
        SolverStatus::CallbackTerminated | SolverStatus::MaxTime => QpStatus::Stopped,
        // Dual infeasibility cannot occur with P ≻ 0; treat it, numerical failures and
        // "unsolved" as a breakdown.
        SolverStatus::DualInfeasible
        | SolverStatus::AlmostDualInfeasible
        | SolverStatus::NumericalError
        | SolverStatus::InsufficientProgress
        | SolverStatus::Unsolved => QpStatus::Singular,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::super::test_support::{GaitSequence, Shape, random_instance};
    use super::super::{ActiveSetSolver, Start, kkt_residual};
    use super::*;

    fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()))
    }

    #[test]
    fn near_optimal_minimum_matches_the_closed_form() {
        // min x₀ over ½(x₀² + x₁²) ≤ B with x₀ + x₁ = 1: on the line x = (s, 1 − s) the cost
        // is ½(s² + (1 − s)²) ≤ B, so the least s is ½ − √(B − ¼).
        let mut p = QpProblem::new(2, 1, 0).unwrap();
        p.eq_row_mut(0).copy_from_slice(&[1.0, 1.0]);
        p.b_eq_mut()[0] = 1.0;
        let budget = 1.0;
        let low = near_optimal_minimum(&p, &[1.0, 0.0], budget)
            .unwrap()
            .unwrap();
        assert!(
            (low - (0.5 - (budget - 0.25f64).sqrt())).abs() < 1e-7,
            "{low}"
        );
        // Below the optimum's cost (¼) nothing is feasible.
        assert_eq!(near_optimal_minimum(&p, &[1.0, 0.0], 0.2).unwrap(), None);
        // A bound cuts it: x₀ ≥ 0.
        p.set_bounds(0, 0.0, f64::INFINITY);
        let low = near_optimal_minimum(&p, &[1.0, 0.0], budget)
            .unwrap()
            .unwrap();
        assert!(low.abs() < 1e-7, "{low}");
    }

    #[test]
    fn persistent_fallback_tracks_the_active_set_solution() {
        let sequence = GaitSequence::new(77);
        let mut p = sequence.problem();
        let mut fallback = ClarabelQp::new(&p).unwrap();
        assert_eq!(fallback.mode(), ClarabelMode::Fallback);
        let mut exact = ActiveSetSolver::new();
        let mut worst = 0.0_f64;
        for t in (0..1000).step_by(25) {
            sequence.write_frame(t, &mut p);
            assert_eq!(
                fallback.solve(&p, &mut || false).unwrap(),
                QpStatus::Optimal
            );
            assert_eq!(
                exact.solve(&p, Start::Warm, &mut || false),
                QpStatus::Optimal
            );
            worst = worst.max(max_abs_diff(fallback.x(), exact.x()));
            assert!(
                (1..=40).contains(&fallback.iterations()),
                "{}",
                fallback.iterations()
            );
        }
        // Default tolerances (1e-8): notes §3.2 measured 2.2e-5 on a similar problem.
        assert!(
            worst < 1e-4,
            "fallback differs from the exact solution by {worst:e}"
        );
    }

    #[test]
    fn oracle_multipliers_satisfy_kkt_in_the_module_convention() {
        let p = random_instance(
            21,
            Shape {
                muscles: 50,
                reserves: 5,
                m_eq: 5,
                m_in: 2,
            },
        );
        let mut oracle = ClarabelQp::new_oracle(&p).unwrap();
        assert_eq!(oracle.solve(&p, &mut || false).unwrap(), QpStatus::Optimal);
        let report = kkt_residual(&p, oracle.x(), oracle.multipliers());
        assert!(report.stationarity < 1e-9, "{report:?}");
        assert!(report.primal_violation < 1e-9, "{report:?}");
        assert!(report.dual_sign_violation < 1e-12, "{report:?}");
        assert!(report.complementarity < 1e-8, "{report:?}");
        let mut exact = ActiveSetSolver::new();
        exact.solve(&p, Start::Cold, &mut || false);
        let dual = max_abs_diff(oracle.multipliers().equality, exact.equality_multipliers());
        assert!(dual < 1e-8, "{dual:e}");
    }

    #[test]
    fn should_stop_terminates_through_the_callback() {
        let p = random_instance(
            22,
            Shape {
                muscles: 40,
                reserves: 4,
                m_eq: 4,
                m_in: 1,
            },
        );
        let mut solver = ClarabelQp::new(&p).unwrap();
        assert_eq!(solver.solve(&p, &mut || true).unwrap(), QpStatus::Stopped);
        assert_eq!(solver.clarabel_status(), SolverStatus::CallbackTerminated);
        let mut polls = 0;
        let status = solver
            .solve(&p, &mut || {
                polls += 1;
                polls >= 4
            })
            .unwrap();
        assert_eq!(status, QpStatus::Stopped);
        assert_eq!(polls, 4, "polled once per iteration");
        // Outside `solve` the slot is empty, so the installed callback never stops a solve.
        assert!(!solver.stop_slot.poll());
        assert_eq!(solver.solve(&p, &mut || false).unwrap(), QpStatus::Optimal);
    }

    #[test]
    fn pattern_keeps_zero_entries_and_rejects_other_shapes() {
        let p = random_instance(
            23,
            Shape {
                muscles: 40,
                reserves: 4,
                m_eq: 4,
                m_in: 1,
            },
        );
        // Build from a template whose rows are all zero: every entry stays in the pattern.
        let mut template = p.clone();
        for j in 0..p.m_eq() {
            template.eq_row_mut(j).fill(0.0);
            template.b_eq_mut()[j] = 0.0;
        }
        template.in_row_mut(0).fill(0.0);
        template.b_in_mut()[0] = 0.0;
        let mut solver = ClarabelQp::new_oracle(&template).unwrap();
        assert_eq!(solver.solve(&p, &mut || false).unwrap(), QpStatus::Optimal);
        let mut exact = ActiveSetSolver::new();
        exact.solve(&p, Start::Cold, &mut || false);
        assert!(max_abs_diff(solver.x(), exact.x()) < 1e-6);

        let other = random_instance(
            24,
            Shape {
                muscles: 41,
                reserves: 4,
                m_eq: 4,
                m_in: 1,
            },
        );
        assert!(matches!(
            solver.solve(&other, &mut || false),
            Err(ClarabelQpError::PatternMismatch { n: 45, .. })
        ));
        let mut unbounded = p.clone();
        unbounded.upper_mut()[0] = f64::INFINITY;
        assert!(matches!(
            solver.solve(&unbounded, &mut || false),
            Err(ClarabelQpError::PatternMismatch { .. })
        ));
        let mut broken = p.clone();
        broken.b_in_mut()[0] = f64::NAN;
        assert!(matches!(
            solver.solve(&broken, &mut || false),
            Err(ClarabelQpError::Problem(_))
        ));
    }

    #[test]
    fn infeasible_problem_is_reported() {
        let mut p = random_instance(
            25,
            Shape {
                muscles: 40,
                reserves: 4,
                m_eq: 4,
                m_in: 1,
            },
        );
        let reachable: f64 = p.in_row(0).iter().map(|k| k.max(0.0)).sum();
        p.b_in_mut()[0] = 1.5 * reachable;
        let mut solver = ClarabelQp::new(&p).unwrap();
        assert_eq!(
            solver.solve(&p, &mut || false).unwrap(),
            QpStatus::Infeasible
        );
    }
}
