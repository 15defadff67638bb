//! The working set: a per-variable status ([`VariableStatus`]: free, at lower, at upper) plus
//! a flag per general row (equality rows are in it unless found linearly dependent; inequality
//! rows when active), for the problem shape it was built on. [`WorkingSet`] is both the
//! solver's live working set and the snapshot that [`ActiveSetSolver::working_set`] saves and
//! [`ActiveSetSolver::restore_working_set`] puts back, so saving and restoring copy plain data
//! and allocate nothing. [`Start`] says which working set a solve begins from.
//!
//! Owns the structural rules only: the cold set (every variable free, every equality row
//! offered, no inequality row) and the repair that makes a previous set valid on new data of
//! the same shape (a variable cannot stay fixed at an infinite bound; every equality row is
//! offered again). Whether the rows are independent is the factorisation's call
//! (`active_set/subproblem.rs`) and whether the multiplier signs are right is the GI
//! iteration's (`active_set.rs`): a set that passes the rules here may still be changed by
//! the first solve that uses it.
//!
//! [`ActiveSetSolver::working_set`]: super::ActiveSetSolver::working_set
//! [`ActiveSetSolver::restore_working_set`]: super::ActiveSetSolver::restore_working_set

use super::{MAX_ROWS, MAX_VARS, QpProblem};

/// How [`ActiveSetSolver::solve`](super::ActiveSetSolver::solve) chooses its starting working set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// Reuse the previous solve's working set, repaired on the new data. Falls back to
    /// [`Start::Cold`] when there was no previous solve or the problem's shape changed.
    Warm,
    /// Start from the equality rows alone: every variable free, no inequality row active.
    Cold,
}

/// An [`ActiveSetSolver`](super::ActiveSetSolver)'s working set, and a snapshot of one
/// ([`ActiveSetSolver::working_set`](super::ActiveSetSolver::working_set)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorkingSet {
    /// (n, m_eq, m_in) of the last solve; a warm start needs the same shape.
    pub(super) shape: Option<(usize, usize, usize)>,
    pub(super) variable_status: [VariableStatus; MAX_VARS],
    /// Per general row of [A_eq; A_in]: in the working set. For an equality row `false` means
    /// "left out as linearly dependent"; for an inequality row it means inactive.
    pub(super) row_in_working_set: [bool; MAX_ROWS],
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

impl WorkingSet {
    /// Before any solve: no shape, every variable free, no row working.
    pub(super) const NONE: WorkingSet = WorkingSet {
        shape: None,
        variable_status: [VariableStatus::Free; MAX_VARS],
        row_in_working_set: [false; MAX_ROWS],
    };

    /// Makes this the cold working set: all variables free, all equality rows, no inequality
    /// rows.
    pub(super) fn reset(&mut self, p: &QpProblem) {
        self.variable_status.fill(VariableStatus::Free);
        self.row_in_working_set.fill(false);
        self.row_in_working_set[..p.m_eq].fill(true);
    }

    /// Makes the previous working set structurally valid on new data: a variable cannot be
    /// fixed at an infinite bound, and every equality row is offered again (the factorisation
    /// decides afresh which are dependent). Multiplier signs are checked after the first
    /// subproblem solve, by the GI iteration.
    pub(super) fn repair(&mut self, p: &QpProblem) {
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

    /// Number of variables of the shape this set was built on (0 before any solve).
    pub(super) fn n(&self) -> usize {
        self.shape.map_or(0, |(n, _, _)| n)
    }

    /// Whether inequality row `j` is in the working set (active).
    pub(super) fn inequality_active(&self, j: usize) -> bool {
        let (_, m_eq, m_in) = self.shape.unwrap_or_default();
        j < m_in && self.row_in_working_set[m_eq + j]
    }

    /// Constraints in the working set: fixed variables plus working rows (equality rows not
    /// found dependent, and active inequality rows).
    pub(super) fn size(&self) -> usize {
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
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::qp::ActiveSetSolver;
    use crate::qp::QpStatus;
    use crate::qp::test_support::{GaitSequence, Shape, max_abs_diff, never, random_instance};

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
