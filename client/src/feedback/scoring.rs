//! Per-step feedback logic: each leg's baseline, a signed target against it, and what each
//! step reads as: its share of baseline, on or off target, or excluded and why.
//!
//! Pure: it takes `StepEvent`s and returns what to show, so the terminal console, the
//! browser screen, the plain log and the session report all read the same verdicts. Only
//! clean steps enter a baseline or a score. A step that was never one contiguous stance
//! (`step_interrupted`), too short, without a pose for part of it, or with a peak a fallback
//! solve put in doubt is excluded and counted by reason.
//!
//! Targets are signed changes against baseline, as therapists say them: −15 asks for a step
//! 15 % below baseline, and a step is on target when its change reaches it (≤ −15 %). The
//! success rate is over each leg's last [`SUCCESS_WINDOW`] scored steps.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use genu_schemas::{FirstPeakEvent, Leg, StepEvent, flags};

use crate::feedback::stance::STANCE_POINTS;

/// Scored steps per leg the running success rate covers.
pub const SUCCESS_WINDOW: usize = 10;

/// True when a step's `change_pct` against baseline reaches a signed target: at or below it
/// for a reduction (≤ 0), at or above it for an increase.
pub fn reaches_target(target_change_pct: f64, change_pct: f64) -> bool {
    if target_change_pct <= 0.0 {
        change_pct <= target_change_pct
    } else {
        change_pct >= target_change_pct
    }
}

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
    /// First peak of total contact force (0–50 % stance), N.
    FirstPeakTotal,
}

impl Metric {
    /// Every metric, in the order the console cycles through them.
    pub const ALL: [Metric; 5] = [
        Metric::FirstPeak,
        Metric::SecondPeak,
        Metric::Impulse,
        Metric::Kam,
        Metric::FirstPeakTotal,
    ];

    /// The metric's value in a step.
    pub fn of(self, s: &StepEvent) -> f64 {
        match self {
            Metric::FirstPeak => s.peak1_medial_n,
            Metric::SecondPeak => s.peak2_medial_n,
            Metric::Impulse => s.medial_impulse_ns,
            Metric::Kam => s.peak_kam_nm,
            Metric::FirstPeakTotal => s.peak1_total_n,
        }
    }

    /// Unit for display.
    pub fn unit(self) -> &'static str {
        match self {
            Metric::FirstPeak | Metric::SecondPeak | Metric::FirstPeakTotal => "N",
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
            Metric::FirstPeakTotal => "first-peak total force",
        }
    }

    /// The key in a subject file, with its unit.
    pub fn key(self) -> &'static str {
        match self {
            Metric::FirstPeak => "first_peak_medial_n",
            Metric::SecondPeak => "second_peak_medial_n",
            Metric::Impulse => "medial_impulse_ns",
            Metric::Kam => "peak_kam_nm",
            Metric::FirstPeakTotal => "first_peak_total_n",
        }
    }

    /// The next metric in [`Metric::ALL`], wrapping.
    pub fn next(self) -> Metric {
        let i = Metric::ALL.iter().position(|m| *m == self).unwrap_or(0);
        Metric::ALL[(i + 1) % Metric::ALL.len()]
    }

    fn index(self) -> usize {
        Metric::ALL.iter().position(|m| *m == self).unwrap_or(0)
    }
}

/// Why a step was not scored, in the order they are checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exclusion {
    /// A discontinuity ended the stance (it was never one whole stance), or the filters were
    /// still settling from one during it (`filter_settling`): part of its numbers are not
    /// what a continuous stream gives.
    Interrupted,
    /// Shorter than `min_stance_ms`: likely a blip, not a step.
    Short,
    /// Part of the stance had no current pose (stale kinematics, an invalid segment).
    Stale,
    /// A frame near one of its peaks was solved by a fallback (cold, Clarabel, held, failed)
    /// rather than the warm active set (genud's `solver_fallback` step bit).
    Fallback,
}

impl Exclusion {
    /// Every reason, in the order they are checked and counted.
    pub const ALL: [Exclusion; 4] = [
        Exclusion::Interrupted,
        Exclusion::Short,
        Exclusion::Stale,
        Exclusion::Fallback,
    ];

    /// The reason a step with `quality` is excluded, if any.
    pub fn of(quality: u32) -> Option<Exclusion> {
        const STALE: u32 = flags::STEP_HAD_STALE
            | flags::STALE_KINEMATICS
            | flags::NO_KINEMATICS
            | flags::SEGMENT_INVALID;
        if quality & (flags::STEP_INTERRUPTED | flags::FILTER_SETTLING) != 0 {
            Some(Exclusion::Interrupted)
        } else if quality & flags::STEP_SHORT != 0 {
            Some(Exclusion::Short)
        } else if quality & STALE != 0 {
            Some(Exclusion::Stale)
        } else if quality & (flags::SOLVER_FALLBACK | flags::NO_MUSCLES) != 0 {
            Some(Exclusion::Fallback)
        } else {
            None
        }
    }

    /// Name for display.
    pub fn name(self) -> &'static str {
        match self {
            Exclusion::Interrupted => "interrupted",
            Exclusion::Short => "short",
            Exclusion::Stale => "stale",
            Exclusion::Fallback => "fallback",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// Mean and sample standard deviation of one metric over a leg's baseline steps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineStats {
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (n − 1); 0 for one step.
    pub sd: f64,
    /// Steps it was taken over.
    pub steps: usize,
}

impl BaselineStats {
    fn of(values: &[f64]) -> Option<BaselineStats> {
        let n = values.len();
        if n == 0 {
            return None;
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let sd = if n > 1 {
            let ss: f64 = values.iter().map(|v| (v - mean).powi(2)).sum();
            (ss / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        Some(BaselineStats { mean, sd, steps: n })
    }
}

/// One leg's baseline: every metric over the same clean steps, so the metric can change
/// without a new baseline.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LegBaseline {
    stats: [Option<BaselineStats>; 5],
}

impl LegBaseline {
    /// The baseline of `metric`, once captured.
    pub fn get(&self, metric: Metric) -> Option<BaselineStats> {
        self.stats[metric.index()]
    }
}

/// The subject file: who, and each leg's baseline, so the next session starts from it.
///
/// ```toml
/// subject = "P07"
/// [baseline.right.first_peak_medial_n]
/// mean = 1773.2
/// sd = 21.4
/// steps = 10
/// ```
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SubjectFile {
    /// Free text naming the subject (no identifying data is needed).
    pub subject: Option<String>,
    /// Baselines, `[right, left]`.
    pub baseline: [LegBaseline; 2],
    /// Each leg's baseline stance curve, `[right, left]`, where a display captured one.
    pub stance: [Option<BaselineStance>; 2],
}

/// A leg's baseline stance: the mean medial force of its baseline steps at 0…100 % of
/// stance ([`STANCE_POINTS`] values) and their mean duration, so a display can draw the
/// baseline under the live stance. In the subject file as `[baseline.right.stance]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineStance {
    /// Mean stance duration, s.
    pub duration_s: f64,
    /// Mean medial contact force, N, at 0, 1, …, 100 % of stance.
    pub medial_n: Vec<f64>,
}

impl BaselineStance {
    /// Why this is not a usable baseline stance, if it is not.
    fn problem(&self) -> Option<String> {
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 10.0) {
            Some(format!(
                "duration_s must be 0–10 s, got {}",
                self.duration_s
            ))
        } else if self.medial_n.len() != STANCE_POINTS {
            Some(format!(
                "medial_n must have {STANCE_POINTS} values (0…100 % of stance), got {}",
                self.medial_n.len()
            ))
        } else {
            self.medial_n
                .iter()
                .find(|v| !v.is_finite())
                .map(|v| format!("medial_n must be finite numbers, got {v}"))
        }
    }
}

/// Why a subject file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum SubjectFileError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not a subject file.
    #[error(
        "{path}: not a genu subject file: {message} (expected `subject = \"…\"` and [baseline.right.<metric>] tables with mean, sd, steps)"
    )]
    Parse {
        /// The file.
        path: String,
        /// What the TOML parser said.
        message: String,
    },
    /// A baseline value is not usable.
    #[error("{path}: baseline.{leg}.{metric}: {message}")]
    Invalid {
        /// The file.
        path: String,
        /// `right` or `left`.
        leg: &'static str,
        /// The metric key.
        metric: &'static str,
        /// What is wrong.
        message: String,
    },
}

/// The file's TOML shape: metric keys are optional tables.
#[derive(Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SubjectToml {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    subject: Option<String>,
    #[serde(default)]
    baseline: BaselineToml,
}

#[derive(Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct BaselineToml {
    #[serde(default)]
    right: LegToml,
    #[serde(default)]
    left: LegToml,
}

#[derive(Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LegToml {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    first_peak_medial_n: Option<BaselineStats>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    second_peak_medial_n: Option<BaselineStats>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    medial_impulse_ns: Option<BaselineStats>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    peak_kam_nm: Option<BaselineStats>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    first_peak_total_n: Option<BaselineStats>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    stance: Option<BaselineStance>,
}

impl LegToml {
    fn from_baseline(b: &LegBaseline, stance: Option<BaselineStance>) -> Self {
        LegToml {
            stance,
            first_peak_medial_n: b.get(Metric::FirstPeak),
            second_peak_medial_n: b.get(Metric::SecondPeak),
            medial_impulse_ns: b.get(Metric::Impulse),
            peak_kam_nm: b.get(Metric::Kam),
            first_peak_total_n: b.get(Metric::FirstPeakTotal),
        }
    }

    fn to_baseline(&self) -> LegBaseline {
        LegBaseline {
            stats: [
                self.first_peak_medial_n,
                self.second_peak_medial_n,
                self.medial_impulse_ns,
                self.peak_kam_nm,
                self.first_peak_total_n,
            ],
        }
    }
}

impl SubjectFile {
    /// Parses a subject file's text; `path` names it in errors.
    pub fn from_toml(text: &str, path: &str) -> Result<Self, SubjectFileError> {
        let raw: SubjectToml = toml::from_str(text).map_err(|e| SubjectFileError::Parse {
            path: path.to_string(),
            message: genu_daemon::config::toml_error_line(text, &e),
        })?;
        let file = SubjectFile {
            subject: raw.subject,
            baseline: [
                raw.baseline.right.to_baseline(),
                raw.baseline.left.to_baseline(),
            ],
            stance: [raw.baseline.right.stance, raw.baseline.left.stance],
        };
        for leg in Leg::BOTH {
            for metric in Metric::ALL {
                if let Some(s) = file.baseline[leg.index()].get(metric) {
                    let message = if !(s.mean.is_finite() && s.mean > 0.0) {
                        Some(format!("mean must be a positive number, got {}", s.mean))
                    } else if !(s.sd.is_finite() && s.sd >= 0.0) {
                        Some(format!("sd must be ≥ 0, got {}", s.sd))
                    } else if s.steps == 0 {
                        Some("steps must be ≥ 1".to_string())
                    } else {
                        None
                    };
                    if let Some(message) = message {
                        return Err(SubjectFileError::Invalid {
                            path: path.to_string(),
                            leg: leg.name(),
                            metric: metric.key(),
                            message,
                        });
                    }
                }
            }
            if let Some(message) = file.stance[leg.index()].as_ref().and_then(|s| s.problem()) {
                return Err(SubjectFileError::Invalid {
                    path: path.to_string(),
                    leg: leg.name(),
                    metric: "stance",
                    message,
                });
            }
        }
        Ok(file)
    }

    /// The file's TOML text.
    pub fn to_toml(&self) -> String {
        let raw = SubjectToml {
            subject: self.subject.clone(),
            baseline: BaselineToml {
                right: LegToml::from_baseline(&self.baseline[0], self.stance[0].clone()),
                left: LegToml::from_baseline(&self.baseline[1], self.stance[1].clone()),
            },
        };
        // Serialising these plain structs cannot fail; an empty file is the fallback.
        toml::to_string(&raw).unwrap_or_default()
    }

    /// Reads a subject file.
    pub fn load(path: &std::path::Path) -> Result<Self, SubjectFileError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| SubjectFileError::Io {
            path: name.clone(),
            source,
        })?;
        SubjectFile::from_toml(&text, &name)
    }

    /// Writes the subject file.
    pub fn save(&self, path: &std::path::Path) -> Result<(), SubjectFileError> {
        std::fs::write(path, self.to_toml()).map_err(|source| SubjectFileError::Io {
            path: path.display().to_string(),
            source,
        })
    }
}

/// What a step reads as.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// Entered the leg's baseline: `done` of `needed` steps so far.
    Calibrating {
        /// Baseline steps collected.
        done: usize,
        /// Baseline steps needed.
        needed: usize,
    },
    /// Scored against the baseline.
    Scored {
        /// The leg's baseline of the metric.
        baseline: BaselineStats,
        /// value / baseline mean, %.
        pct_of_baseline: f64,
        /// (value − baseline)/baseline, %.
        change_pct: f64,
        /// True when the change reaches the target.
        on_target: bool,
    },
    /// Not scored, for this reason.
    Excluded(Exclusion),
}

/// One step's feedback.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepFeedback {
    /// The leg.
    pub leg: Leg,
    /// The step's index on its leg.
    pub step_index: u64,
    /// The metric's value, in [`Metric::unit`].
    pub value: f64,
    /// The step's quality bits.
    pub quality: u32,
    /// What it reads as.
    pub verdict: Verdict,
}

/// Baseline, target and scoring state of a session.
#[derive(Debug, Clone)]
pub struct FeedbackState {
    metric: Metric,
    baseline_steps: usize,
    target_change_pct: f64,
    baseline: [LegBaseline; 2],
    /// Clean steps' metric values while a leg's baseline is being captured.
    capturing: [Vec<[f64; 5]>; 2],
    recent: [VecDeque<bool>; 2],
    excluded: [u64; 4],
}

impl FeedbackState {
    /// A session that captures each leg's baseline from its first `baseline_steps` clean
    /// steps. `target_change_pct` is signed: −15 asks for 15 % below baseline.
    pub fn new(metric: Metric, baseline_steps: usize, target_change_pct: f64) -> Self {
        let baseline_steps = baseline_steps.max(1);
        FeedbackState {
            metric,
            baseline_steps,
            target_change_pct,
            baseline: [LegBaseline::default(); 2],
            capturing: [
                Vec::with_capacity(baseline_steps),
                Vec::with_capacity(baseline_steps),
            ],
            recent: [
                VecDeque::with_capacity(SUCCESS_WINDOW),
                VecDeque::with_capacity(SUCCESS_WINDOW),
            ],
            excluded: [0; 4],
        }
    }

    /// Starts from a saved baseline; legs it has no baseline for capture one.
    pub fn with_baseline(mut self, baseline: [LegBaseline; 2]) -> Self {
        self.baseline = baseline;
        self
    }

    /// The metric fed back.
    pub fn metric(&self) -> Metric {
        self.metric
    }

    /// Feeds back another metric; scores from then on use its baseline.
    pub fn set_metric(&mut self, metric: Metric) {
        self.metric = metric;
        self.recent = Default::default();
    }

    /// The target, a signed change against baseline, %.
    pub fn target_change_pct(&self) -> f64 {
        self.target_change_pct
    }

    /// Sets the target, %.
    pub fn set_target_change_pct(&mut self, pct: f64) {
        self.target_change_pct = pct;
    }

    /// Baseline steps each leg needs.
    pub fn baseline_steps(&self) -> usize {
        self.baseline_steps
    }

    /// Each leg's baseline, `[right, left]`.
    pub fn baseline(&self) -> &[LegBaseline; 2] {
        &self.baseline
    }

    /// Forgets both baselines and captures new ones from the next clean steps.
    pub fn capture_baseline(&mut self) {
        self.baseline = [LegBaseline::default(); 2];
        for c in self.capturing.iter_mut() {
            c.clear();
        }
        self.recent = Default::default();
    }

    /// Steps excluded so far for `reason`.
    pub fn excluded(&self, reason: Exclusion) -> u64 {
        self.excluded[reason.index()]
    }

    /// On-target steps among the leg's last [`SUCCESS_WINDOW`] scored steps: (on, scored).
    pub fn success(&self, leg: Leg) -> (usize, usize) {
        let r = &self.recent[leg.index()];
        (r.iter().filter(|on| **on).count(), r.len())
    }

    /// True when `change_pct` reaches the target (in the target's direction).
    pub fn meets_target(&self, change_pct: f64) -> bool {
        reaches_target(self.target_change_pct, change_pct)
    }

    /// What a stance's early first peak reads as, before its step: its share of and change
    /// against the leg's baseline, and whether it reaches the target. `None` unless the metric
    /// is the first-peak medial force, the leg has a baseline, and nothing so far excludes the
    /// stance. Nothing is counted: the step itself is scored at toe-off.
    pub fn preview_first_peak(&self, e: &FirstPeakEvent) -> Option<(f64, f64, bool)> {
        let leg = Leg::from_index(e.leg)?;
        if self.metric != Metric::FirstPeak || Exclusion::of(e.quality).is_some() {
            return None;
        }
        let baseline = self.baseline[leg.index()].get(self.metric)?;
        let change_pct = 100.0 * (e.peak1_medial_n - baseline.mean) / baseline.mean;
        Some((
            100.0 * e.peak1_medial_n / baseline.mean,
            change_pct,
            self.meets_target(change_pct),
        ))
    }

    /// Takes one step. `None` for a step of no known leg.
    pub fn on_step(&mut self, s: &StepEvent) -> Option<StepFeedback> {
        let leg = Leg::from_index(s.leg)?;
        let value = self.metric.of(s);
        let verdict = self.verdict(leg, s);
        Some(StepFeedback {
            leg,
            step_index: s.step_index,
            value,
            quality: s.quality,
            verdict,
        })
    }

    fn verdict(&mut self, leg: Leg, s: &StepEvent) -> Verdict {
        if let Some(reason) = Exclusion::of(s.quality) {
            self.excluded[reason.index()] += 1;
            return Verdict::Excluded(reason);
        }
        let i = leg.index();
        let Some(baseline) = self.baseline[i].get(self.metric) else {
            return self.capture(i, s);
        };
        let value = self.metric.of(s);
        let change_pct = 100.0 * (value - baseline.mean) / baseline.mean;
        let on_target = self.meets_target(change_pct);
        let recent = &mut self.recent[i];
        if recent.len() == SUCCESS_WINDOW {
            recent.pop_front();
        }
        recent.push_back(on_target);
        Verdict::Scored {
            baseline,
            pct_of_baseline: 100.0 * value / baseline.mean,
            change_pct,
            on_target,
        }
    }

    fn capture(&mut self, i: usize, s: &StepEvent) -> Verdict {
        let values = Metric::ALL.map(|m| m.of(s));
        let capturing = &mut self.capturing[i];
        capturing.push(values);
        let done = capturing.len();
        if done >= self.baseline_steps {
            for (k, stats) in self.baseline[i].stats.iter_mut().enumerate() {
                let column: Vec<f64> = capturing.iter().map(|v| v[k]).collect();
                // A metric whose mean is not positive (no load at all) cannot be a baseline.
                *stats = BaselineStats::of(&column).filter(|b| b.mean > 0.0);
            }
            capturing.clear();
        }
        Verdict::Calibrating {
            done,
            needed: self.baseline_steps,
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn step(leg: u32, peak1: f64, quality: u32) -> StepEvent {
        StepEvent {
            leg,
            peak1_medial_n: peak1,
            peak1_total_n: 2.0 * peak1,
            quality,
            ..Default::default()
        }
    }

    fn scored(v: Verdict) -> (f64, bool) {
        match v {
            Verdict::Scored {
                change_pct,
                on_target,
                ..
            } => (change_pct, on_target),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn baseline_is_the_mean_and_sample_sd_of_the_first_clean_steps() {
        let mut f = FeedbackState::new(Metric::FirstPeak, 4, -10.0);
        for (i, v) in [1000.0, 1100.0, 1200.0, 1300.0].into_iter().enumerate() {
            let fb = f.on_step(&step(0, v, 0)).unwrap();
            assert_eq!(
                fb.verdict,
                Verdict::Calibrating {
                    done: i + 1,
                    needed: 4
                }
            );
        }
        let b = f.baseline()[0].get(Metric::FirstPeak).unwrap();
        assert_eq!(b.mean, 1150.0);
        // Sample SD of 1000..1300 step 100: sqrt(50000/3).
        assert!((b.sd - (50_000.0f64 / 3.0).sqrt()).abs() < 1e-9);
        assert_eq!(b.steps, 4);
        // Every metric was captured over the same steps.
        assert_eq!(
            f.baseline()[0].get(Metric::FirstPeakTotal).unwrap().mean,
            2300.0
        );
        // The left leg has its own.
        assert!(f.baseline()[1].get(Metric::FirstPeak).is_none());
    }

    #[test]
    fn targets_are_signed_changes_against_baseline() {
        let mut f = FeedbackState::new(Metric::FirstPeak, 1, -15.0);
        f.on_step(&step(0, 1000.0, 0));
        let fb = f.on_step(&step(0, 840.0, 0)).unwrap();
        let Verdict::Scored {
            pct_of_baseline,
            change_pct,
            on_target,
            ..
        } = fb.verdict
        else {
            panic!("{fb:?}")
        };
        assert!((pct_of_baseline - 84.0).abs() < 1e-9);
        assert!((change_pct + 16.0).abs() < 1e-9);
        assert!(on_target);
        assert!(!scored(f.on_step(&step(0, 860.0, 0)).unwrap().verdict).1);
        assert!(scored(f.on_step(&step(0, 850.0, 0)).unwrap().verdict).1);
        // An increase target (e.g. to load a leg more) is met from below.
        f.set_target_change_pct(10.0);
        assert!(scored(f.on_step(&step(0, 1100.0, 0)).unwrap().verdict).1);
        assert!(!scored(f.on_step(&step(0, 1050.0, 0)).unwrap().verdict).1);
    }

    #[test]
    fn unclean_steps_are_excluded_by_reason_and_never_enter_a_baseline() {
        let mut f = FeedbackState::new(Metric::FirstPeak, 2, -10.0);
        let cases = [
            (
                flags::STEP_INTERRUPTED | flags::STEP_SHORT,
                Exclusion::Interrupted,
            ),
            (flags::STEP_SHORT, Exclusion::Short),
            (flags::STEP_HAD_STALE, Exclusion::Stale),
            (flags::SEGMENT_INVALID, Exclusion::Stale),
            (flags::SOLVER_FALLBACK, Exclusion::Fallback),
            (flags::NO_MUSCLES, Exclusion::Fallback),
        ];
        for (quality, reason) in cases {
            let fb = f.on_step(&step(1, 4317.0, quality)).unwrap();
            assert_eq!(fb.verdict, Verdict::Excluded(reason), "{quality:x}");
        }
        assert_eq!(f.excluded(Exclusion::Interrupted), 1);
        assert_eq!(f.excluded(Exclusion::Stale), 2);
        assert_eq!(f.excluded(Exclusion::Fallback), 2);
        // Bits that say nothing about the step's numbers do not exclude it.
        for quality in [0, flags::RESERVES_USED, flags::MUSCLE_RANGE] {
            assert!(matches!(
                f.on_step(&step(1, 1000.0, quality)).unwrap().verdict,
                Verdict::Calibrating { .. } | Verdict::Scored { .. }
            ));
        }
        assert_eq!(f.baseline()[1].get(Metric::FirstPeak).unwrap().mean, 1000.0);
    }

    #[test]
    fn the_success_rate_covers_the_last_ten_scored_steps() {
        let mut f = FeedbackState::new(Metric::FirstPeak, 1, -10.0);
        f.on_step(&step(0, 1000.0, 0));
        for _ in 0..12 {
            f.on_step(&step(0, 850.0, 0));
        }
        f.on_step(&step(0, 1000.0, flags::STEP_SHORT));
        for _ in 0..3 {
            f.on_step(&step(0, 990.0, 0));
        }
        assert_eq!(f.success(Leg::Right), (7, 10));
        assert_eq!(f.success(Leg::Left), (0, 0));
    }

    #[test]
    fn capturing_on_demand_starts_a_new_baseline() {
        let mut f = FeedbackState::new(Metric::FirstPeak, 2, -10.0);
        for v in [1000.0, 1000.0, 900.0] {
            f.on_step(&step(0, v, 0));
        }
        f.capture_baseline();
        assert!(f.baseline()[0].get(Metric::FirstPeak).is_none());
        assert_eq!(f.success(Leg::Right), (0, 0));
        for v in [800.0, 820.0] {
            f.on_step(&step(0, v, 0));
        }
        assert_eq!(f.baseline()[0].get(Metric::FirstPeak).unwrap().mean, 810.0);
    }

    #[test]
    fn subject_files_round_trip_and_name_what_is_wrong() {
        let mut f = FeedbackState::new(Metric::Kam, 2, -10.0);
        for v in [1000.0, 1100.0] {
            f.on_step(&StepEvent {
                peak_kam_nm: v / 40.0,
                ..step(1, v, 0)
            });
        }
        let stance = BaselineStance {
            duration_s: 0.68,
            medial_n: (0..STANCE_POINTS).map(|k| 10.0 * k as f64).collect(),
        };
        let file = SubjectFile {
            subject: Some("P07".into()),
            baseline: *f.baseline(),
            stance: [None, Some(stance.clone())],
        };
        let text = file.to_toml();
        assert!(
            text.contains("[baseline.left.first_peak_medial_n]"),
            "{text}"
        );
        let back = SubjectFile::from_toml(&text, "p07.toml").unwrap();
        assert_eq!(back, file);
        let resumed = FeedbackState::new(Metric::Kam, 2, -10.0).with_baseline(back.baseline);
        assert_eq!(
            resumed.baseline()[1].get(Metric::Kam).unwrap().mean,
            1050.0 / 40.0
        );

        let bad = SubjectFile::from_toml(
            "[baseline.right.peak_kam_nm]\nmean = -3.0\nsd = 1.0\nsteps = 4\n",
            "p.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(
            bad.contains("p.toml") && bad.contains("baseline.right.peak_kam_nm"),
            "{bad}"
        );
        let unknown = SubjectFile::from_toml("[baseline.right.peak_kfm]\n", "q.toml")
            .unwrap_err()
            .to_string();
        assert!(unknown.contains("q.toml"), "{unknown}");
        let short = BaselineStance {
            medial_n: vec![1.0; 3],
            ..stance
        };
        let text = SubjectFile {
            stance: [Some(short), None],
            ..Default::default()
        }
        .to_toml();
        let short = SubjectFile::from_toml(&text, "s.toml")
            .unwrap_err()
            .to_string();
        assert!(
            short.contains("baseline.right.stance") && short.contains("101 values"),
            "{short}"
        );
    }

    #[test]
    fn every_metric_cycles_and_reads_its_own_field() {
        let s = StepEvent {
            peak1_medial_n: 1.0,
            peak2_medial_n: 2.0,
            medial_impulse_ns: 3.0,
            peak_kam_nm: 4.0,
            peak1_total_n: 5.0,
            ..Default::default()
        };
        let mut m = Metric::FirstPeak;
        for expected in [1.0, 2.0, 3.0, 4.0, 5.0] {
            assert_eq!(m.of(&s), expected);
            m = m.next();
        }
        assert_eq!(m, Metric::FirstPeak);
    }
}
