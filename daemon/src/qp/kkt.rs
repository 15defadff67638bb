//! The KKT check: [`kkt_residual`] measures how far a candidate (x, multipliers) is from
//! satisfying the optimality conditions of a [`QpProblem`], in the sign convention of the
//! [`qp`](super) module docs, and reports each condition's worst residual in a
//! [`KktReport`]. [`Multipliers`] is the borrowed view both solvers hand it.
//!
//! Owns no state and trusts nothing it is given: it reads the problem's data, not a solver's,
//! so the tests use it to certify the active-set solver and the Clarabel oracle alike, and a
//! slice shorter than the problem's dimensions counts as zero-padded. Every residual is scaled
//! by the magnitude of the terms it is computed from, so a value near machine precision means
//! "exact up to rounding" whatever the row's units. Not on the hot path: plain sums, no lanes.

use super::QpProblem;

/// A borrowed view of a solution's multipliers, in the sign convention of the [`qp`](super) module
/// docs.
#[derive(Debug, Clone, Copy)]
pub struct Multipliers<'a> {
    /// λ, one per equality row (free sign).
    pub equality: &'a [f64],
    /// μ, one per inequality row (≥ 0).
    pub inequality: &'a [f64],
    /// ν, one per variable (≥ 0 at lower, ≤ 0 at upper, 0 when free).
    pub bound: &'a [f64],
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

/// Computes the [`KktReport`] of `x` with `multipliers` for `p` (sign convention in the
/// [`qp`](super) module docs). Slices shorter than the problem's dimensions are treated as
/// zero-padded.
pub fn kkt_residual(p: &QpProblem, x: &[f64], multipliers: Multipliers<'_>) -> KktReport {
    let multiplier_scale = multiplier_scale(p, multipliers);
    let mut report = KktReport {
        stationarity: stationarity(p, x, multipliers),
        ..KktReport::default()
    };
    check_rows(p, x, multipliers, multiplier_scale, &mut report);
    check_bounds(p, x, multipliers.bound, multiplier_scale, &mut report);
    report
}

/// Entry `i` of `v`, or 0 past its end (the zero padding of [`kkt_residual`]).
fn padded(v: &[f64], i: usize) -> f64 {
    v.get(i).copied().unwrap_or(0.0)
}

/// ‖row‖∞.
fn max_abs(row: &[f64]) -> f64 {
    row.iter().fold(0.0_f64, |m, a| m.max(a.abs()))
}

/// `1 + max|mult|`: the largest |λ|, |μ| (both scaled by their row's ‖a‖∞) or |ν|, plus one.
fn multiplier_scale(p: &QpProblem, multipliers: Multipliers<'_>) -> f64 {
    let mut multiplier_scale = 0.0_f64;
    for j in 0..p.m_eq {
        let norm = max_abs(p.eq_row(j));
        multiplier_scale = multiplier_scale.max(padded(multipliers.equality, j).abs() * norm);
    }
    for j in 0..p.m_in {
        let norm = max_abs(p.in_row(j));
        multiplier_scale = multiplier_scale.max(padded(multipliers.inequality, j).abs() * norm);
    }
    for i in 0..p.n {
        multiplier_scale = multiplier_scale.max(padded(multipliers.bound, i).abs());
    }
    1.0 + multiplier_scale
}

/// [`KktReport::stationarity`].
fn stationarity(p: &QpProblem, x: &[f64], multipliers: Multipliers<'_>) -> f64 {
    let mut worst = 0.0_f64;
    for i in 0..p.n {
        let (h, g, nu) = (p.hessian_diag[i], p.linear[i], padded(multipliers.bound, i));
        let mut residual = h * padded(x, i) + g - nu;
        let mut magnitude = 1.0 + (h * padded(x, i)).abs() + g.abs() + nu.abs();
        for j in 0..p.m_eq {
            let term = p.a_eq[j][i] * padded(multipliers.equality, j);
            residual -= term;
            magnitude += term.abs();
        }
        for j in 0..p.m_in {
            let term = p.a_in[j][i] * padded(multipliers.inequality, j);
            residual -= term;
            magnitude += term.abs();
        }
        worst = worst.max(residual.abs() / magnitude);
    }
    worst
}

/// `1 + |b| + Σᵢ|aᵢxᵢ|`: the scale of a row's residual.
fn row_scale(row: &[f64], b: f64, x: &[f64]) -> f64 {
    1.0 + b.abs()
        + row
            .iter()
            .enumerate()
            .map(|(i, a)| (a * padded(x, i)).abs())
            .sum::<f64>()
}

/// The rows' share of the primal, complementarity and dual-sign figures.
fn check_rows(
    p: &QpProblem,
    x: &[f64],
    multipliers: Multipliers<'_>,
    multiplier_scale: f64,
    report: &mut KktReport,
) {
    let n = p.n;
    for j in 0..p.m_eq {
        let row = p.eq_row(j);
        let residual = (0..n).map(|i| row[i] * padded(x, i)).sum::<f64>() - p.b_eq[j];
        report.primal_violation = report
            .primal_violation
            .max(residual.abs() / row_scale(row, p.b_eq[j], x));
    }
    for j in 0..p.m_in {
        let row = p.in_row(j);
        let scale = row_scale(row, p.b_in[j], x);
        let slack = (0..n).map(|i| row[i] * padded(x, i)).sum::<f64>() - p.b_in[j];
        let mu = padded(multipliers.inequality, j);
        report.primal_violation = report.primal_violation.max((-slack).max(0.0) / scale);
        report.complementarity = report
            .complementarity
            .max(mu.abs() * slack.abs() / (multiplier_scale * scale));
        report.dual_sign_violation = report
            .dual_sign_violation
            .max((-mu * max_abs(p.in_row(j))).max(0.0) / multiplier_scale);
    }
}

/// The bounds' share of the primal, complementarity and dual-sign figures.
fn check_bounds(
    p: &QpProblem,
    x: &[f64],
    bound_multipliers: &[f64],
    multiplier_scale: f64,
    report: &mut KktReport,
) {
    for i in 0..p.n {
        let (lower, upper, value) = (p.lower[i], p.upper[i], padded(x, i));
        let below = (lower - value).max(0.0) / (1.0 + lower.abs());
        let above = (value - upper).max(0.0) / (1.0 + upper.abs());
        report.primal_violation = report.primal_violation.max(below).max(above);
        let nu = padded(bound_multipliers, i);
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
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::qp::test_support::{Shape, kkt_worst, never, random_instance};
    use crate::qp::{ActiveSetSolver, MAX_IN, MAX_VARS, QpStatus, Start};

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
}
