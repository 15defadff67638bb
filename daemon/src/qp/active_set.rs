//! The warm-started Goldfarb–Idnani dual active-set solver, [`ActiveSetSolver`], that runs in
//! the hot path. Why this method, and what an S-pair is, is in the [`qp`](super) module docs.
//!
//! # The iteration
//!
//! A solve starts from a working set ([`Start`]; the structural rules are in
//! `working_set.rs`), solves its subproblem (`active_set/subproblem.rs`, which also defines B,
//! F, R, S and G) and drops working inequalities whose multiplier has the wrong sign until the
//! pair is an S-pair. Then, while a constraint is violated, GI steps add the most violated
//! one. GI's step directions for adding a constraint with normal `n` (z, the primal step, and
//! r, the rate at which the working multipliers fall) become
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
//! # What this file owns and assumes
//!
//! It owns the solver's state (working set, iterate, multipliers, and the Schur workspace whose
//! arithmetic is in `subproblem`), the outcome of a solve ([`QpStatus`]), the tolerances
//! ([`Tolerances`]) and the cap on working-set changes. It assumes nothing of the problem
//! beyond its shape fitting the capacities: `prepare` brings the per-revision data up to date
//! (the problem's [`QpProblem::precompute`]d copy or its own) and ends the solve `Singular` when
//! the data is unusable, before the iteration starts. It reads no clock and never allocates.

use super::kernels::{axpy, dot};
use super::problem::Derived;
use super::{MAX_ROWS, MAX_VARS, Multipliers, QpProblem, Start, VariableStatus, WorkingSet};

mod subproblem;

/// Relative residual of a working row below which rank-one-updated data is accepted without
/// a rebuild: a hundred times the rounding of an n-term dot product in f64, and a decade
/// below [`Tolerances::feasibility`]'s default, so an accepted solution is feasible by the
/// solver's own test with room to spare.
const ROUNDING_RESIDUAL: f64 = 1e-11;

/// Default cap on working-set changes per solve. A cold solve of the genu-shaped test problems
/// takes about 24 changes on average (n ≈ 54) and at most 84 in the 1000 random instances of
/// up to 66 variables, so 150 stops only a solve that is going wrong; a warm solve needs 0.17
/// on average and at most 26 (a joint moment crossing zero) on the gait test sequence.
pub const DEFAULT_ITERATION_LIMIT: usize = 150;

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
    /// The working set and the shape it was built on, kept between solves.
    working: WorkingSet,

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
    /// The problem revision and working set G and its factor were last built from scratch
    /// for, while nothing has changed either since: a solve that starts from the same set on
    /// the same rows (a frame whose pose did not change, and whose solve ended where it began)
    /// reuses them, which gives the same numbers as rebuilding them.
    factored: Option<(u64, WorkingSet)>,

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
            working: WorkingSet::NONE,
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
            factored: None,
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
        let (_, m_eq, _) = self.working.shape.unwrap_or_default();
        &self.row_multipliers[..m_eq]
    }

    /// μ: one multiplier per inequality row (0 when inactive).
    pub fn inequality_multipliers(&self) -> &[f64] {
        let (_, m_eq, m_in) = self.working.shape.unwrap_or_default();
        &self.row_multipliers[m_eq..m_eq + m_in]
    }

    /// ν: the signed bound multipliers, one per variable.
    pub fn bound_multipliers(&self) -> &[f64] {
        &self.bound_multipliers[..self.n()]
    }

    /// All multipliers, ready for [`kkt_residual`](super::kkt_residual).
    pub fn multipliers(&self) -> Multipliers<'_> {
        Multipliers {
            equality: self.equality_multipliers(),
            inequality: self.inequality_multipliers(),
            bound: self.bound_multipliers(),
        }
    }

    /// Each variable's place in the working set; length n.
    pub fn variable_status(&self) -> &[VariableStatus] {
        &self.working.variable_status[..self.n()]
    }

    /// Whether inequality row `j` is in the working set (active).
    pub fn inequality_active(&self, j: usize) -> bool {
        self.working.inequality_active(j)
    }

    /// A copy of the working set (which variables are fixed, which rows work), to restore
    /// later with [`restore_working_set`](Self::restore_working_set). Plain data: copying it
    /// allocates nothing.
    pub fn working_set(&self) -> WorkingSet {
        self.working
    }

    /// Makes `set` the working set the next [`Start::Warm`] solve starts from. For a periodic
    /// stream, restoring the working set of the same phase one period ago (a heel strike's at
    /// the next heel strike) warm-starts the solve where the previous frame's set would be far
    /// off. The iterate is untouched; the next solve recomputes it from the working set.
    pub fn restore_working_set(&mut self, set: &WorkingSet) {
        self.working = *set;
    }

    /// Constraints in the working set: fixed variables plus working rows (equality rows not
    /// found dependent, and active inequality rows).
    pub fn working_set_size(&self) -> usize {
        self.working.size()
    }

    fn n(&self) -> usize {
        self.working.n()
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
        let warm = start == Start::Warm && self.working.shape == Some(shape);
        self.working.shape = Some(shape);
        if !self.prepare(p) {
            self.working.reset(p);
            self.x[..p.n].fill(0.0);
            self.row_multipliers.fill(0.0);
            self.bound_multipliers.fill(0.0);
            return QpStatus::Singular;
        }
        if warm {
            self.working.repair(p);
        } else {
            self.working.reset(p);
        }
        match self.iterate(p, should_stop) {
            Ok(()) => QpStatus::Optimal,
            Err(status) => status,
        }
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
    /// S-pair (the `qp` module docs).
    fn refresh_from_scratch(
        &mut self,
        p: &QpProblem,
        should_stop: &mut dyn FnMut() -> bool,
    ) -> Result<(), QpStatus> {
        for i in 0..p.n {
            match self.working.variable_status[i] {
                VariableStatus::Free => {}
                VariableStatus::AtLower => self.x[i] = p.lower[i],
                VariableStatus::AtUpper => self.x[i] = p.upper[i],
            }
        }
        if self.factored != Some((p.revision, self.working)) {
            self.rebuild_gram(p);
            self.factored = None;
            self.factorise(p, true)?;
            self.factored = Some((p.revision, self.working));
        }
        self.solve_subproblem(p);
        self.restore_dual_feasibility(p, should_stop)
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
                if self.working.row_in_working_set[j] {
                    let scaled = self.row_multipliers[j] * self.derived.row_norm[j];
                    if scaled < worst {
                        worst = scaled;
                        wrong_sign = Some(Blocking::Row(j));
                    }
                }
            }
            for i in 0..p.n {
                let status = self.working.variable_status[i];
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
            if !self.working.row_in_working_set[j] {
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
            if !self.working.row_in_working_set[j] {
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
            if self.working.variable_status[i] != VariableStatus::Free {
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
        // G and its factor are about to be updated for another working set.
        self.factored = None;
        if let Constraint::Row { row, .. } = constraint {
            self.ensure_gram_row(p, row);
        }
        loop {
            self.begin_iteration(should_stop)?;
            let (curvature, own_scale) = self.step_direction(p, constraint);
            let (dual_limit, blocking) = self.dual_step_limit(p);

            if curvature <= self.tolerances.dependence * own_scale {
                // n is in the span of the working normals: no primal step exists (z = 0). If
                // nothing can be dropped the dual is unbounded, i.e. the QP is infeasible
                // (`qp` module docs); otherwise take the pure dual step and drop the blocker.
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

    /// GI's step directions for adding `constraint` (file docs) on the current working set:
    /// r into `schur_step`, and `combination` = A_Rᵀ·r − n, which is −H·z on free variables
    /// (z the primal step) and the rate of change of ν on fixed ones. Returns the curvature
    /// nᵀ·z and the scale its dependence test is relative to.
    fn step_direction(&mut self, p: &QpProblem, constraint: Constraint) -> (f64, f64) {
        let n = p.n;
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
        (curvature, own_scale)
    }

    /// The largest dual step along the current step direction that keeps every working
    /// inequality multiplier ≥ 0, and the working inequality that limits it (none: unlimited).
    fn dual_step_limit(&self, p: &QpProblem) -> (f64, Option<Blocking>) {
        let mut dual_limit = f64::INFINITY;
        let mut blocking = None;
        for (k, &rate) in self
            .schur_step
            .iter()
            .enumerate()
            .take(self.working_row_count)
        {
            let j = self.working_rows[k];
            if j >= p.m_eq && rate > 0.0 {
                let ratio = self.row_multipliers[j].max(0.0) / rate;
                if ratio < dual_limit {
                    dual_limit = ratio;
                    blocking = Some(Blocking::Row(j));
                }
            }
        }
        for i in 0..p.n {
            let status = self.working.variable_status[i];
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
        (dual_limit, blocking)
    }

    /// Moves the working multipliers by a dual step of length `step`: λ_R −= step·r and, on
    /// fixed variables, ν += step·(A_Rᵀ·r − n).
    fn step_multipliers(&mut self, p: &QpProblem, step: f64) {
        for k in 0..self.working_row_count {
            let j = self.working_rows[k];
            self.row_multipliers[j] -= step * self.schur_step[k];
        }
        for i in 0..p.n {
            if self.working.variable_status[i] != VariableStatus::Free {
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
            Constraint::Row { row, .. } => self.working.row_in_working_set[row] = true,
            Constraint::Bound { var, side } => {
                self.working.variable_status[var] = side;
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
        self.factored = None;
        match constraint {
            Blocking::Row(j) => {
                self.working.row_in_working_set[j] = false;
                self.row_multipliers[j] = 0.0;
            }
            Blocking::Bound(i) => {
                self.working.variable_status[i] = VariableStatus::Free;
                self.bound_multipliers[i] = 0.0;
                self.update_gram_for_variable(p, i, true);
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::qp::clarabel::ClarabelQp;
    use crate::qp::kkt_residual;
    use crate::qp::test_support::{
        GaitSequence, KKT_TOLERANCE, Shape, kkt_worst, max_abs_diff, never, oracle,
        random_instance, with_extra_row,
    };
    use proptest::test_runner::{Config, RngSeed, TestCaseError, TestRunner};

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
    fn a_solve_on_unchanged_rows_reuses_the_factor_and_gives_the_rebuilt_numbers() {
        // The same rows with a new right-hand side (a frame whose pose did not change): the
        // solver that kept its factor and one that rebuilds it from the same working set agree
        // bit for bit.
        let shape = Shape {
            muscles: 30,
            reserves: 4,
            m_eq: 4,
            m_in: 2,
        };
        let mut reused = 0;
        for seed in 0..200u64 {
            let mut p = random_instance(seed, shape);
            let mut kept = ActiveSetSolver::new();
            if kept.solve(&p, Start::Cold, &mut never()) != QpStatus::Optimal {
                continue;
            }
            // A first warm solve ends, most often, where it began, on a factor built for it.
            for b in p.b_eq_mut() {
                *b *= 1.0 + 1e-4;
            }
            kept.solve(&p, Start::Warm, &mut never());
            let set = kept.working_set();
            for b in p.b_eq_mut() {
                *b *= 1.0 + 1e-4;
            }
            let revision = p.revision;
            let factored_before = kept.factored;
            let status = kept.solve(&p, Start::Warm, &mut never());
            assert_eq!(p.revision, revision, "b changes keep the revision");
            let mut rebuilt = ActiveSetSolver::new();
            rebuilt.restore_working_set(&set);
            rebuilt.working.shape = set.shape;
            assert_eq!(rebuilt.solve(&p, Start::Warm, &mut never()), status);
            assert_eq!(kept.x(), rebuilt.x(), "seed {seed}");
            if factored_before == Some((revision, set)) && kept.iterations() == 0 {
                reused += 1;
            }
        }
        assert!(
            reused > 20,
            "the factor was reused in {reused} of 200 solves"
        );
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
}
