//! Per-step feedback logic: a baseline from the first steps of each leg, then each step's
//! change against it and whether it meets the retraining target.
//!
//! Pure: it takes `StepEvent`s and returns what to show. The terminal drawing lives in the
//! `genu feedback` and `genu demo` commands. Steps flagged short or with stale kinematics
//! never enter the baseline, and are shown as unreliable.

use genu_schemas::{Leg, StepEvent, flags};

/// Which per-step number is fed back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// First peak of medial force (0–50 % stance), N.
    FirstPeak,
    /// Second peak of medial force (50–100 % stance), N.
    SecondPeak,
    /// Medial impulse, N·s.
    Impulse,
    /// Peak knee adduction moment, N·m.
    Kam,
}

impl Metric {
    /// The metric's value in a step.
    pub fn of(self, s: &StepEvent) -> f64 {
        match self {
            Metric::FirstPeak => s.peak1_medial_n,
            Metric::SecondPeak => s.peak2_medial_n,
            Metric::Impulse => s.medial_impulse_ns,
            Metric::Kam => s.peak_kam_nm,
        }
    }

    /// Unit for display.
    pub fn unit(self) -> &'static str {
        match self {
            Metric::FirstPeak | Metric::SecondPeak => "N",
            Metric::Impulse => "N·s",
            Metric::Kam => "N·m",
        }
    }

    /// Name for display.
    pub fn name(self) -> &'static str {
        match self {
            Metric::FirstPeak => "first-peak medial force",
            Metric::SecondPeak => "second-peak medial force",
            Metric::Impulse => "medial impulse",
            Metric::Kam => "peak KAM",
        }
    }
}

/// Step bits that make a step unfit for a baseline or a score. An interrupted stance is only
/// part of one (a discontinuity ended it), so it is never scored.
pub const UNRELIABLE: u32 = flags::STEP_SHORT
    | flags::STEP_HAD_STALE
    | flags::STEP_INTERRUPTED
    | flags::NO_KINEMATICS
    | flags::SEGMENT_INVALID;

/// What to show for one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Feedback {
    /// Still collecting the baseline: `done` of `needed` steps for this leg.
    Calibrating {
        /// The leg.
        leg: Leg,
        /// The step's value.
        value: f64,
        /// Baseline steps collected.
        done: usize,
        /// Baseline steps needed.
        needed: usize,
    },
    /// Scored against the baseline.
    Scored {
        /// The leg.
        leg: Leg,
        /// The step's value.
        value: f64,
        /// The leg's baseline mean.
        baseline: f64,
        /// (value − baseline)/baseline, %.
        change_pct: f64,
        /// True when the reduction reaches the target.
        on_target: bool,
    },
    /// The step is flagged unreliable and was not scored.
    Unreliable {
        /// The leg.
        leg: Leg,
        /// The step's quality bits.
        quality: u32,
    },
}

/// Baseline and scoring state.
#[derive(Debug, Clone)]
pub struct FeedbackState {
    metric: Metric,
    baseline_steps: usize,
    target_reduction_pct: f64,
    sums: [f64; 2],
    counts: [usize; 2],
}

impl FeedbackState {
    /// `target_reduction_pct`: e.g. 10 asks for a 10 % lower value than baseline.
    pub fn new(metric: Metric, baseline_steps: usize, target_reduction_pct: f64) -> Self {
        FeedbackState {
            metric,
            baseline_steps: baseline_steps.max(1),
            target_reduction_pct,
            sums: [0.0; 2],
            counts: [0; 2],
        }
    }

    /// The metric fed back.
    pub fn metric(&self) -> Metric {
        self.metric
    }

    /// Takes one step.
    pub fn on_step(&mut self, s: &StepEvent) -> Option<Feedback> {
        let leg = Leg::from_index(s.leg)?;
        if s.quality & UNRELIABLE != 0 {
            return Some(Feedback::Unreliable {
                leg,
                quality: s.quality,
            });
        }
        let i = leg.index();
        let value = self.metric.of(s);
        if self.counts[i] < self.baseline_steps {
            self.sums[i] += value;
            self.counts[i] += 1;
            return Some(Feedback::Calibrating {
                leg,
                value,
                done: self.counts[i],
                needed: self.baseline_steps,
            });
        }
        let baseline = self.sums[i] / self.counts[i] as f64;
        let change_pct = if baseline.abs() > 1e-9 {
            100.0 * (value - baseline) / baseline
        } else {
            0.0
        };
        Some(Feedback::Scored {
            leg,
            value,
            baseline,
            change_pct,
            on_target: -change_pct >= self.target_reduction_pct,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(leg: u32, peak1: f64, quality: u32) -> StepEvent {
        StepEvent {
            leg,
            peak1_medial_n: peak1,
            quality,
            ..Default::default()
        }
    }

    #[test]
    fn baseline_then_score_per_leg() {
        let mut f = FeedbackState::new(Metric::FirstPeak, 2, 10.0);
        assert!(matches!(
            f.on_step(&step(0, 1000.0, 0)),
            Some(Feedback::Calibrating { done: 1, .. })
        ));
        assert!(matches!(
            f.on_step(&step(0, 1200.0, 0)),
            Some(Feedback::Calibrating { done: 2, .. })
        ));
        // Left leg has its own baseline.
        assert!(matches!(
            f.on_step(&step(1, 900.0, 0)),
            Some(Feedback::Calibrating { done: 1, .. })
        ));
        match f.on_step(&step(0, 990.0, flags::NO_MUSCLES)) {
            Some(Feedback::Scored {
                baseline,
                change_pct,
                on_target,
                ..
            }) => {
                assert_eq!(baseline, 1100.0);
                assert!((change_pct + 10.0).abs() < 1e-9);
                assert!(on_target);
            }
            other => panic!("{other:?}"),
        }
        match f.on_step(&step(0, 1050.0, 0)) {
            Some(Feedback::Scored { on_target, .. }) => assert!(!on_target),
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            f.on_step(&step(0, 1.0, flags::STEP_SHORT)),
            Some(Feedback::Unreliable { .. })
        ));
        assert!(matches!(
            f.on_step(&step(0, 4317.0, flags::STEP_INTERRUPTED)),
            Some(Feedback::Unreliable { .. })
        ));
        assert!(f.on_step(&step(7, 1.0, 0)).is_none());
    }
}
