//! The session scored: the steps fed through the same
//! [`FeedbackState`] the live screens use, per-leg summaries and their text, and the stance
//! curves (0–100 % stance) of the baseline and the last retrained steps. Pure: takes rows.

use genu_schemas::Leg;

use super::read_back::{FrameRow, StepRow};
use crate::feedback::scoring::{
    BaselineStats, Exclusion, FeedbackState, LegBaseline, Metric, Verdict,
};
use crate::feedback::stance::{self, Resampled, StanceCurve, StanceSample};

/// Scored steps per leg at the end of the session whose stance curve is drawn as "retrained".
pub const RETRAINED_STEPS: usize = 10;

/// How the session is scored; the same settings as `genu feedback`'s.
#[derive(Debug, Clone, Copy)]
pub struct ReportSettings {
    /// The metric fed back.
    pub metric: Metric,
    /// Clean steps per leg that form a captured baseline.
    pub baseline_steps: usize,
    /// Signed target against baseline, %.
    pub target_change_pct: f64,
    /// Saved baselines (a subject file's); legs without one capture it from the session.
    pub baseline: Option<[LegBaseline; 2]>,
}

/// One step of a leg, as scored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScoredStep {
    /// The step's row.
    pub row: StepRow,
    /// The metric's value, in [`Metric::unit`].
    pub value: f64,
    /// What the step read as.
    pub verdict: Verdict,
}

/// One leg's session.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LegSummary {
    /// Every step of the leg, in file order.
    pub steps: Vec<ScoredStep>,
    /// The baseline of the metric, when there is one by the end of the session.
    pub baseline: Option<BaselineStats>,
    /// True when the baseline came from the subject file rather than this session.
    pub baseline_from_subject: bool,
    /// Scored steps.
    pub scored: usize,
    /// Scored steps on target.
    pub on_target: usize,
    /// Mean change against baseline over the scored steps, %.
    pub mean_change_pct: Option<f64>,
    /// The first scored step's number: where retraining starts.
    pub first_retraining_step: Option<u64>,
}

impl LegSummary {
    /// Share of scored steps on target, %.
    pub fn success_pct(&self) -> Option<f64> {
        (self.scored > 0).then(|| 100.0 * self.on_target as f64 / self.scored as f64)
    }
}

/// The whole session.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionSummary {
    /// The metric.
    pub metric: Metric,
    /// The target, signed %, against baseline.
    pub target_change_pct: f64,
    /// Clean steps a captured baseline needs.
    pub baseline_steps: usize,
    /// `[right, left]`.
    pub legs: [LegSummary; 2],
    /// Excluded steps by reason, in [`Exclusion::ALL`] order.
    pub excluded: [(Exclusion, u64); 4],
    /// On-target steps among each leg's last scored steps at the end: (on, scored), as the
    /// live screen would show it.
    pub success_last: [(usize, usize); 2],
}

impl SessionSummary {
    /// Steps in the file.
    pub fn steps(&self) -> usize {
        self.legs.iter().map(|l| l.steps.len()).sum()
    }
}

/// Scores the session's steps in file order, as `genu feedback` scored them live.
pub fn summarise(rows: &[StepRow], settings: &ReportSettings) -> SessionSummary {
    let mut state = FeedbackState::new(
        settings.metric,
        settings.baseline_steps,
        settings.target_change_pct,
    );
    let from_subject = settings
        .baseline
        .map(|b| b.map(|l| l.get(settings.metric).is_some()));
    if let Some(b) = settings.baseline {
        state = state.with_baseline(b);
    }
    let mut legs: [LegSummary; 2] = Default::default();
    let mut change_sum = [0.0f64; 2];
    for row in rows {
        let Some(f) = state.on_step(&row.event()) else {
            continue;
        };
        let leg = &mut legs[f.leg.index()];
        if let Verdict::Scored {
            change_pct,
            on_target,
            ..
        } = f.verdict
        {
            leg.scored += 1;
            leg.on_target += usize::from(on_target);
            change_sum[f.leg.index()] += change_pct;
            leg.first_retraining_step.get_or_insert(row.step);
        }
        leg.steps.push(ScoredStep {
            row: *row,
            value: f.value,
            verdict: f.verdict,
        });
    }
    for leg in Leg::BOTH {
        let s = &mut legs[leg.index()];
        s.baseline = state.baseline()[leg.index()].get(settings.metric);
        s.baseline_from_subject = from_subject.is_some_and(|f| f[leg.index()]);
        s.mean_change_pct = (s.scored > 0).then(|| change_sum[leg.index()] / s.scored as f64);
    }
    SessionSummary {
        metric: settings.metric,
        target_change_pct: settings.target_change_pct,
        baseline_steps: state.baseline_steps(),
        legs,
        excluded: Exclusion::ALL.map(|r| (r, state.excluded(r))),
        success_last: Leg::BOTH.map(|l| state.success(l)),
    }
}

/// The summary as text lines, for the PNG and for the terminal.
pub fn summary_lines(s: &SessionSummary) -> Vec<String> {
    let mut lines = vec![format!(
        "{} steps; metric {} ({}); target {:+} % against baseline",
        s.steps(),
        s.metric.name(),
        s.metric.unit(),
        s.target_change_pct
    )];
    for leg in Leg::BOTH {
        let l = &s.legs[leg.index()];
        let baseline = match l.baseline {
            Some(b) => format!(
                "baseline {:.1} ± {:.1} {} over {} steps{}",
                b.mean,
                b.sd,
                s.metric.unit(),
                b.steps,
                if l.baseline_from_subject {
                    " (subject file)"
                } else {
                    ""
                }
            ),
            None => "no baseline".to_string(),
        };
        let scored = match (l.success_pct(), l.mean_change_pct) {
            (Some(pct), Some(change)) => {
                let (on, of) = s.success_last[leg.index()];
                format!(
                    "{} scored, {} on target ({pct:.0} %; {on} of the last {of}); mean change {change:+.1} %",
                    l.scored, l.on_target
                )
            }
            _ => "no scored steps".to_string(),
        };
        lines.push(format!(
            "{}: {} steps; {baseline}; {scored}",
            leg.name(),
            l.steps.len()
        ));
    }
    let excluded: Vec<String> = s
        .excluded
        .iter()
        .map(|(r, n)| format!("{} {n}", r.name()))
        .collect();
    lines.push(format!("excluded: {}", excluded.join(", ")));
    lines
}

/// One leg's stance curves: its baseline steps and its last retrained steps.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LegCurves {
    /// The steps that entered the baseline this session.
    pub baseline: Option<StanceCurve>,
    /// The last [`RETRAINED_STEPS`] scored steps.
    pub retrained: Option<StanceCurve>,
}

/// One step's stance, time-normalised: the leg's in-stance frames between heel strike and
/// toe off, resampled at 0…100 %. `None` with fewer than two frames.
fn normalised_stance(frames: &[FrameRow], step: &StepRow) -> Option<Resampled> {
    let samples: Vec<StanceSample> = frames
        .iter()
        .filter(|f| {
            f.leg == step.leg
                && f.stance
                && f.t_s >= step.t_heel_strike_s
                && f.t_s <= step.t_toe_off_s
        })
        .map(|f| StanceSample {
            t_s: f.t_s,
            medial_n: f.medial_n,
            envelope_min_n: f.envelope_min_n,
            envelope_max_n: f.envelope_max_n,
        })
        .collect();
    stance::resample(&samples)
}

fn mean_curve<'a>(
    frames: &[FrameRow],
    steps: impl Iterator<Item = &'a StepRow>,
) -> Option<StanceCurve> {
    let curves: Vec<Resampled> = steps.filter_map(|s| normalised_stance(frames, s)).collect();
    StanceCurve::mean(&curves)
}

/// Each leg's mean stance curves, `[right, left]`: baseline steps (those that were
/// calibrating) against the last [`RETRAINED_STEPS`] scored steps.
pub fn stance_curves(summary: &SessionSummary, frames: &[FrameRow]) -> [LegCurves; 2] {
    summary.legs.clone().map(|l| {
        let baseline = l
            .steps
            .iter()
            .filter(|s| matches!(s.verdict, Verdict::Calibrating { .. }))
            .map(|s| &s.row);
        let scored: Vec<&StepRow> = l
            .steps
            .iter()
            .filter(|s| matches!(s.verdict, Verdict::Scored { .. }))
            .map(|s| &s.row)
            .collect();
        let last = &scored[scored.len().saturating_sub(RETRAINED_STEPS)..];
        LegCurves {
            baseline: mean_curve(frames, baseline),
            retrained: mean_curve(frames, last.iter().copied()),
        }
    })
}
