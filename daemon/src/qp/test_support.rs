//! Test support for the `qp` modules' tests and [`clarabel`](super::clarabel)'s: deterministic
//! instances shaped like genu's static optimisation (a seeded generator, a random lower-limb-like
//! muscle model, a 1 kHz gait-like sequence), and the checks those tests share (the worst KKT
//! residual, the Clarabel oracle at tight tolerances).
//!
//! Assumes nothing beyond the public `qp` API: every instance is built through [`QpProblem`]'s
//! accessors, so the tests exercise the same paths as callers do.

use super::clarabel::ClarabelQp;
use super::{KktReport, MAX_EQ, MAX_IN, MAX_VARS, QpProblem, QpStatus};
use ::clarabel::solver::SolverStatus;

/// Worst scaled KKT residual the tests accept from either solver.
pub(crate) const KKT_TOLERANCE: f64 = 1e-9;

/// A `should_stop` that never stops.
pub(crate) fn never() -> impl FnMut() -> bool {
    || false
}

/// maxᵢ |aᵢ − bᵢ|.
pub(crate) fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()))
}

/// The largest of a report's four residuals.
pub(crate) fn kkt_worst(report: &KktReport) -> f64 {
    report
        .stationarity
        .max(report.primal_violation)
        .max(report.complementarity)
        .max(report.dual_sign_violation)
}

/// `p` solved by Clarabel at the oracle's tight tolerances; panics unless it solved.
pub(crate) fn oracle(p: &QpProblem) -> ClarabelQp {
    let mut oracle = ClarabelQp::new_oracle(p).unwrap_or_else(|e| panic!("{e}"));
    let status = oracle
        .solve(p, &mut never())
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(status, QpStatus::Optimal);
    assert_eq!(oracle.clarabel_status(), SolverStatus::Solved);
    oracle
}

/// `base` with one more equality row: `scale` × row `source`, rhs `scale·b + rhs_offset`.
pub(crate) fn with_extra_row(
    base: &QpProblem,
    source: usize,
    scale: f64,
    rhs_offset: f64,
) -> QpProblem {
    let mut p =
        QpProblem::new(base.n(), base.m_eq() + 1, base.m_in()).unwrap_or_else(|e| panic!("{e}"));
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
            let external = self.contact_scale[j] * ((omega + self.contact_phase[j]).sin() + 0.5);
            p.b_in_mut()[j] = -external;
        }
    }
}
