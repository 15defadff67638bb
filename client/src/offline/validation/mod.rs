//! Validation against measured (or independently modelled) knee contact forces
//! (`genu validate`, docs/validation.md): a trial's offline analysis against a reference's
//! medial, lateral and total force, over the analysed leg's stance, per estimator.
//!
//! Owns the comparison: which samples are stance (the reference's samples inside a step genu
//! detected on that leg, heel strike to toe-off), each estimator's three compartments, RMS,
//! Pearson's r, bias, the first- and second-peak errors (the largest value in each half of
//! the stance, as genu's steps define their peaks), the best lag within a search window, and
//! the share of stance where the reference lies inside the near-optimal envelope. Pure: it
//! takes an [`Analysis`] and reference samples; reading ([`reference`]) and drawing
//! ([`plot`]) are apart, and the verb does the I/O.

pub mod metrics;
pub mod plot;
pub mod reference;

use genu_schemas::{Leg, LegLoad};

use crate::offline::analysis::Analysis;
pub use reference::{ReferenceColumns, ReferenceError, ReferenceSample, read_reference};

/// The estimators a validation compares (docs/estimators.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Estimator {
    /// `point_contact`, the primary: static optimisation's muscles and the point-contact split.
    PointContact,
    /// `point_contact_external`: the split with every muscle through the knee centre.
    PointContactExternal,
    /// `ml_ratio`: Lundberg 2013's medial share × the primary total.
    MlRatio,
    /// `constant_split`: the configured share × the primary total.
    ConstantSplit,
}

impl Estimator {
    /// Every estimator, the primary first.
    pub const ALL: [Estimator; 4] = [
        Estimator::PointContact,
        Estimator::PointContactExternal,
        Estimator::MlRatio,
        Estimator::ConstantSplit,
    ];

    /// The name the docs and the config use.
    pub fn name(self) -> &'static str {
        match self {
            Estimator::PointContact => "point_contact",
            Estimator::PointContactExternal => "point_contact_external",
            Estimator::MlRatio => "ml_ratio",
            Estimator::ConstantSplit => "constant_split",
        }
    }

    /// This estimator's force in `compartment` for one leg's frame, N. The lateral force of
    /// the share-based estimators is what their medial share leaves of the primary total.
    pub fn force_n(self, load: &LegLoad, compartment: Compartment) -> f64 {
        let a = &load.alternatives;
        let (medial, total) = match self {
            Estimator::PointContact => (load.medial_n, load.total_n),
            Estimator::PointContactExternal => (
                a.external_medial_n,
                a.external_medial_n + a.external_lateral_n,
            ),
            Estimator::MlRatio => (a.ml_ratio_medial_n, load.total_n),
            Estimator::ConstantSplit => (a.constant_split_medial_n, load.total_n),
        };
        match compartment {
            Compartment::Medial => medial,
            Compartment::Lateral if self == Estimator::PointContact => load.lateral_n,
            Compartment::Lateral => total - medial,
            Compartment::Total => total,
        }
    }
}

/// A compartment of the knee, or both together.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compartment {
    /// The medial compartment.
    Medial,
    /// The lateral compartment.
    Lateral,
    /// Medial + lateral.
    Total,
}

impl Compartment {
    /// All three, in the order reports list them.
    pub const ALL: [Compartment; 3] = [
        Compartment::Medial,
        Compartment::Lateral,
        Compartment::Total,
    ];

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Compartment::Medial => "medial",
            Compartment::Lateral => "lateral",
            Compartment::Total => "total",
        }
    }

    /// The reference's value.
    pub fn reference_n(self, s: &ReferenceSample) -> f64 {
        match self {
            Compartment::Medial => s.medial_n,
            Compartment::Lateral => s.lateral_n,
            Compartment::Total => s.total_n,
        }
    }
}

/// How a validation runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValidationSettings {
    /// The leg the reference measures.
    pub leg: Leg,
    /// Lags searched, ± s (0: none).
    pub lag_search_s: f64,
}

/// A peak, genu's against the reference's, over the same samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeakError {
    /// genu's largest value over the half stance, N.
    pub genu_n: f64,
    /// The reference's, N.
    pub reference_n: f64,
    /// When the reference's occurs, s.
    pub reference_t_s: f64,
    /// genu − reference, N.
    pub error_n: f64,
    /// The error in % of the reference's peak.
    pub error_pct: f64,
}

/// The first- and second-peak errors of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepPeaks {
    /// The step's index on its leg.
    pub step: u64,
    /// Largest value in the first half of stance.
    pub first: PeakError,
    /// Largest value in the second half.
    pub second: PeakError,
}

/// One estimator's agreement in one compartment.
#[derive(Debug, Clone, PartialEq)]
pub struct Agreement {
    /// RMS of genu − reference over stance, N.
    pub rms_n: f64,
    /// Pearson's r over stance; `None` where either curve is constant.
    pub r: Option<f64>,
    /// Mean of genu − reference, N.
    pub bias_n: f64,
    /// The lag (reference later than genu, positive) that best aligns the shapes, s.
    pub best_lag_s: f64,
    /// At that lag: RMS, r and bias, and the RMS with the bias removed.
    pub at_best_lag: Lagged,
    /// The peaks of each step.
    pub peaks: Vec<StepPeaks>,
}

/// The agreement with genu's curve moved by the best lag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lagged {
    /// RMS of genu − reference, N.
    pub rms_n: f64,
    /// Pearson's r.
    pub r: Option<f64>,
    /// Mean of genu − reference, N.
    pub bias_n: f64,
    /// RMS of genu − reference less its mean, N: what the lag minimises.
    pub centred_rms_n: f64,
}

/// A step of the analysed leg that the reference covers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoveredStep {
    /// The step's index on its leg.
    pub step: u64,
    /// Heel strike, s.
    pub heel_strike_s: f64,
    /// Toe-off, s.
    pub toe_off_s: f64,
    /// Reference samples inside it.
    pub samples: usize,
}

/// A validation's result.
#[derive(Debug, Clone, PartialEq)]
pub struct Validation {
    /// The leg.
    pub leg: Leg,
    /// The steps compared.
    pub steps: Vec<CoveredStep>,
    /// Reference samples in stance, over all steps.
    pub stance_samples: usize,
    /// Per estimator, its agreement per compartment ([`Compartment::ALL`] order).
    pub estimators: Vec<(Estimator, [Agreement; 3])>,
    /// Share of the stance samples whose reference medial force lies inside genu's
    /// near-optimal envelope.
    pub envelope_inside_share: f64,
}

/// Why a validation could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ValidationError {
    /// The analysis did not compute the leg.
    #[error("the {leg} leg was not analysed; add it to the config's `legs`")]
    LegNotAnalysed {
        /// The leg.
        leg: &'static str,
    },
    /// genu found no step on the leg.
    #[error("genu found no step of the {leg} leg: {why}")]
    NoStep {
        /// The leg.
        leg: &'static str,
        /// Why, as [`Analysis::no_step_reason`] says.
        why: String,
    },
    /// The reference covers none of the leg's steps.
    #[error(
        "the reference ({from_s:.3}–{to_s:.3} s) has no sample inside a {leg} step genu found \
         ({steps}); is its time column on the trial's clock (--time-column)?"
    )]
    NoOverlap {
        /// The leg.
        leg: &'static str,
        /// The reference's first time, s.
        from_s: f64,
        /// Its last, s.
        to_s: f64,
        /// The steps, as text.
        steps: String,
    },
}

/// One leg's curves from an analysis, on the recording's time axis.
pub struct LegCurves<'a> {
    /// Frame times, s.
    pub t_s: Vec<f64>,
    /// The leg's load in each frame.
    pub loads: Vec<&'a LegLoad>,
}

impl<'a> LegCurves<'a> {
    /// The leg's frames of `analysis`.
    pub fn of(analysis: &'a Analysis, leg: Leg) -> LegCurves<'a> {
        LegCurves {
            t_s: analysis
                .frames
                .iter()
                .map(|f| analysis.time_s(f.t_source_ns))
                .collect(),
            loads: analysis
                .frames
                .iter()
                .map(|f| &f.legs[leg.index()])
                .collect(),
        }
    }

    /// One quantity of every frame.
    pub fn series(&self, value: impl Fn(&LegLoad) -> f64) -> Vec<f64> {
        self.loads.iter().map(|l| value(l)).collect()
    }

    /// The frames' mean period, s, the lag grid's step: the mean, because files that round
    /// their times (a 600 Hz MOT to 0.1 ms) have steps that alternate about it.
    pub fn period_s(&self) -> f64 {
        match (self.t_s.first(), self.t_s.last()) {
            (Some(a), Some(b)) if self.t_s.len() > 1 => (b - a) / (self.t_s.len() - 1) as f64,
            _ => 0.0,
        }
    }
}

/// Compares `analysis` with `reference` over the leg's stance.
pub fn validate(
    analysis: &Analysis,
    reference: &[ReferenceSample],
    settings: &ValidationSettings,
) -> Result<Validation, ValidationError> {
    let leg = settings.leg;
    if !analysis.legs.contains(&leg) {
        return Err(ValidationError::LegNotAnalysed { leg: leg.name() });
    }
    let steps = covered_steps(analysis, reference, leg)?;
    let stance: Vec<ReferenceSample> = reference
        .iter()
        .filter(|s| steps.iter().any(|c| in_step(c, s.t_s)))
        .copied()
        .collect();
    let curves = LegCurves::of(analysis, leg);
    let estimators = Estimator::ALL
        .map(|e| {
            let agreement =
                Compartment::ALL.map(|c| agreement(&curves, e, c, &stance, &steps, settings));
            (e, agreement)
        })
        .to_vec();
    Ok(Validation {
        leg,
        stance_samples: stance.len(),
        envelope_inside_share: envelope_inside_share(&curves, &stance),
        steps,
        estimators,
    })
}

fn in_step(step: &CoveredStep, t_s: f64) -> bool {
    (step.heel_strike_s..=step.toe_off_s).contains(&t_s)
}

/// The leg's steps with at least one reference sample inside.
fn covered_steps(
    analysis: &Analysis,
    reference: &[ReferenceSample],
    leg: Leg,
) -> Result<Vec<CoveredStep>, ValidationError> {
    let all: Vec<CoveredStep> = analysis
        .steps
        .iter()
        .filter(|s| s.leg as usize == leg.index())
        .map(|s| CoveredStep {
            step: s.step_index,
            heel_strike_s: analysis.time_s(s.t_heel_strike_ns),
            toe_off_s: analysis.time_s(s.t_toe_off_ns),
            samples: 0,
        })
        .collect();
    if all.is_empty() {
        return Err(ValidationError::NoStep {
            leg: leg.name(),
            why: analysis.no_step_reason(leg),
        });
    }
    let covered: Vec<CoveredStep> = all
        .iter()
        .map(|c| CoveredStep {
            samples: reference.iter().filter(|s| in_step(c, s.t_s)).count(),
            ..*c
        })
        .filter(|c| c.samples > 0)
        .collect();
    if covered.is_empty() {
        let steps = all
            .iter()
            .map(|c| format!("{:.3}–{:.3} s", c.heel_strike_s, c.toe_off_s))
            .collect::<Vec<_>>()
            .join(", ");
        return Err(ValidationError::NoOverlap {
            leg: leg.name(),
            from_s: reference.first().map_or(f64::NAN, |s| s.t_s),
            to_s: reference.last().map_or(f64::NAN, |s| s.t_s),
            steps,
        });
    }
    Ok(covered)
}

fn agreement(
    curves: &LegCurves,
    estimator: Estimator,
    compartment: Compartment,
    stance: &[ReferenceSample],
    steps: &[CoveredStep],
    settings: &ValidationSettings,
) -> Agreement {
    let values = curves.series(|l| estimator.force_n(l, compartment));
    let at = |t: f64| metrics::interpolate(&curves.t_s, &values, t);
    let times: Vec<f64> = stance.iter().map(|s| s.t_s).collect();
    let genu: Vec<f64> = times.iter().map(|&t| at(t)).collect();
    let truth: Vec<f64> = stance.iter().map(|s| compartment.reference_n(s)).collect();
    let (best_lag_s, _) =
        metrics::best_lag(at, &times, &truth, curves.period_s(), settings.lag_search_s);
    let lagged: Vec<f64> = times.iter().map(|&t| at(t - best_lag_s)).collect();
    Agreement {
        rms_n: metrics::rms_difference(&genu, &truth),
        r: metrics::pearson(&genu, &truth),
        bias_n: metrics::bias(&genu, &truth),
        best_lag_s,
        at_best_lag: Lagged {
            rms_n: metrics::rms_difference(&lagged, &truth),
            r: metrics::pearson(&lagged, &truth),
            bias_n: metrics::bias(&lagged, &truth),
            centred_rms_n: metrics::centred_rms_difference(&lagged, &truth),
        },
        peaks: steps
            .iter()
            .map(|step| step_peaks(step, stance, &genu, &truth))
            .collect(),
    }
}

/// The peaks in each half of `step`, over the stance samples inside it.
fn step_peaks(
    step: &CoveredStep,
    stance: &[ReferenceSample],
    genu: &[f64],
    truth: &[f64],
) -> StepPeaks {
    let mid_s = 0.5 * (step.heel_strike_s + step.toe_off_s);
    let half = |first: bool| {
        let inside = stance
            .iter()
            .enumerate()
            .filter(|(_, s)| in_step(step, s.t_s) && ((s.t_s < mid_s) == first));
        let mut genu_n = f64::NEG_INFINITY;
        let (mut reference_n, mut reference_t_s) = (f64::NEG_INFINITY, f64::NAN);
        for (k, s) in inside {
            genu_n = genu_n.max(genu[k]);
            if truth[k] > reference_n {
                (reference_n, reference_t_s) = (truth[k], s.t_s);
            }
        }
        let error_n = genu_n - reference_n;
        PeakError {
            genu_n,
            reference_n,
            reference_t_s,
            error_n,
            error_pct: 100.0 * error_n / reference_n,
        }
    };
    StepPeaks {
        step: step.step,
        first: half(true),
        second: half(false),
    }
}

fn envelope_inside_share(curves: &LegCurves, stance: &[ReferenceSample]) -> f64 {
    if stance.is_empty() {
        return f64::NAN;
    }
    let lo = curves.series(|l| l.envelope_min_n);
    let hi = curves.series(|l| l.envelope_max_n);
    let inside = stance
        .iter()
        .filter(|s| {
            let a = metrics::interpolate(&curves.t_s, &lo, s.t_s);
            let b = metrics::interpolate(&curves.t_s, &hi, s.t_s);
            (a..=b).contains(&s.medial_n)
        })
        .count();
    inside as f64 / stance.len() as f64
}
