//! The patient screen's state and the view it sends to every browser: the feedback logic's
//! verdicts, each leg's last steps, the live medial-force trace of the current stance, and the
//! baseline stance curve it is drawn against.
//!
//! Pure: knee-load frames and steps go in ([`Screen::on_frame`], [`Screen::on_step`]), a
//! [`ScreenView`] comes out. Every view is whole (not a delta), so a browser that missed
//! some views, or just connected, draws the right picture from the next one.
//!
//! Assumes genud's order: a stance's knee-load frames are published before its step, so a
//! caller that feeds every frame received before a step gets the step's whole trace.

use serde::Serialize;

use genu_schemas::{FirstPeakEvent, KneeLoadFrame, Leg, StepEvent};

use crate::feedback::scoring::{BaselineStance, Exclusion, FeedbackState, StepFeedback, Verdict};
use crate::feedback::stance::{self, Resampled, StanceSample};
use crate::live::display::{Connection, EarlyPeak, LegsShown, RECENT_STEPS, RecentSteps, StepView};

/// Time between the trace's samples, s: 100 Hz is smooth at any screen size, and keeps a
/// 1 s stance to 100 points per view.
pub const TRACE_INTERVAL_NS: u64 = 10_000_000;

/// The longest stance the trace follows, s; a subject standing on one plate longer than this
/// is not walking, and the trace stops growing rather than the view.
pub const TRACE_MAX_S: f64 = 5.0;

const TRACE_MAX_SAMPLES: usize = (TRACE_MAX_S * 1e9 / TRACE_INTERVAL_NS as f64) as usize + 1;

/// One leg's stance as the screen follows it, decimated to [`TRACE_INTERVAL_NS`].
#[derive(Debug, Clone, Default)]
struct LegTrace {
    in_stance: bool,
    /// The plate clock of the last sample kept, ns (integer, so decimation never drifts).
    last_kept_ns: u64,
    /// The stance in progress, or the last one once it ended; `t_s` on the plate clock.
    samples: Vec<StanceSample>,
}

impl LegTrace {
    fn on_frame(&mut self, t_ns: u64, load: &genu_schemas::LegLoad) {
        let sample = StanceSample {
            t_s: ns_to_s(t_ns),
            medial_n: load.medial_n,
            envelope_min_n: load.envelope_min_n,
            envelope_max_n: load.envelope_max_n,
        };
        match (self.in_stance, load.stance != 0) {
            (false, true) => {
                self.samples.clear();
                self.samples.push(sample);
                self.last_kept_ns = t_ns;
                self.in_stance = true;
            }
            (true, true) => {
                let due = t_ns.saturating_sub(self.last_kept_ns) >= TRACE_INTERVAL_NS;
                if due && self.samples.len() < TRACE_MAX_SAMPLES {
                    self.samples.push(sample);
                    self.last_kept_ns = t_ns;
                }
            }
            (true, false) => self.in_stance = false,
            (false, false) => {}
        }
    }

    fn heel_strike_s(&self) -> Option<f64> {
        self.samples.first().map(|s| s.t_s)
    }

    /// The samples of the step between `heel_strike_s` and `toe_off_s`, if this trace is it.
    fn of_step(&self, heel_strike_s: f64, toe_off_s: f64) -> Option<&[StanceSample]> {
        let first = self.heel_strike_s()?;
        // The trace's first sample is the step's first in-stance frame, which genud dates
        // as the heel strike; a different first sample means the trace missed the onset.
        if (first - heel_strike_s).abs() > TRACE_INTERVAL_NS as f64 * 1e-9 {
            return None;
        }
        let end = self.samples.partition_point(|s| s.t_s <= toe_off_s);
        Some(&self.samples[..end])
    }
}

/// A leg's baseline stance while its baseline steps come in.
#[derive(Debug, Clone, Default)]
struct StanceCapture {
    curves: Vec<Resampled>,
    durations_s: Vec<f64>,
}

impl StanceCapture {
    fn mean(&self) -> Option<BaselineStance> {
        let curve = stance::StanceCurve::mean(&self.curves)?;
        Some(BaselineStance {
            duration_s: self.durations_s.iter().sum::<f64>() / self.durations_s.len() as f64,
            medial_n: curve.medial_n,
        })
    }
}

/// The patient screen's state.
#[derive(Debug, Clone)]
pub struct Screen {
    feedback: FeedbackState,
    legs: LegsShown,
    recent: RecentSteps,
    traces: [LegTrace; 2],
    stance: [Option<BaselineStance>; 2],
    capture: [StanceCapture; 2],
    steps_seen: u64,
    views: u64,
    /// The newest first peak of a shown leg; shown until its step comes.
    early: Option<FirstPeakEvent>,
    /// Each leg's newest step index: a first peak whose step has come (even when the two were
    /// read in one poll) is not shown.
    last_step_index: [Option<u64>; 2],
}

fn ns_to_s(t_ns: u64) -> f64 {
    t_ns as f64 * 1e-9
}

impl Screen {
    /// A screen scoring with `feedback`, showing `legs`.
    pub fn new(feedback: FeedbackState, legs: LegsShown) -> Screen {
        Screen {
            feedback,
            legs,
            recent: RecentSteps::default(),
            traces: Default::default(),
            stance: [None, None],
            capture: Default::default(),
            steps_seen: 0,
            views: 0,
            early: None,
            last_step_index: [None, None],
        }
    }

    /// Starts from saved baseline stances (a subject file's; its baselines go to the
    /// [`FeedbackState`] this screen is made with).
    pub fn with_baseline_stance(mut self, stance: [Option<BaselineStance>; 2]) -> Screen {
        self.stance = stance;
        self
    }

    /// The feedback logic's state (baselines, target, counts).
    pub fn feedback(&self) -> &FeedbackState {
        &self.feedback
    }

    /// Each leg's baseline stance, `[right, left]`, once captured or loaded.
    pub fn baseline_stance(&self) -> &[Option<BaselineStance>; 2] {
        &self.stance
    }

    /// Follows each leg's stance.
    pub fn on_frame(&mut self, frame: &KneeLoadFrame) {
        for (trace, load) in self.traces.iter_mut().zip(&frame.legs) {
            trace.on_frame(frame.t_source_ns, load);
        }
    }

    /// Shows a stance's first peak while the foot is down, until its step comes.
    pub fn on_first_peak(&mut self, e: &FirstPeakEvent) {
        if Leg::from_index(e.leg).is_some_and(|l| self.legs.shows(l)) {
            self.early = Some(*e);
        }
    }

    /// Scores a step, and adds a baseline step's stance to the leg's baseline stance.
    pub fn on_step(&mut self, step: &StepEvent) -> Option<StepFeedback> {
        if let Some(leg) = Leg::from_index(step.leg) {
            self.last_step_index[leg.index()] = Some(step.step_index);
        }
        let f = self.feedback.on_step(step)?;
        self.steps_seen += 1;
        self.recent.push(StepView::new(f, step));
        if let Verdict::Calibrating { done, needed } = f.verdict {
            self.capture_stance(f.leg, step, done, needed);
        }
        Some(f)
    }

    fn capture_stance(&mut self, leg: Leg, step: &StepEvent, done: usize, needed: usize) {
        let i = leg.index();
        let capture = &mut self.capture[i];
        if done == 1 {
            *capture = StanceCapture::default();
        }
        let (heel_strike_s, toe_off_s) =
            (ns_to_s(step.t_heel_strike_ns), ns_to_s(step.t_toe_off_ns));
        if let Some(curve) = self.traces[i]
            .of_step(heel_strike_s, toe_off_s)
            .and_then(stance::resample)
        {
            capture.curves.push(curve);
            capture.durations_s.push(toe_off_s - heel_strike_s);
        }
        if done >= needed {
            self.stance[i] = capture.mean();
            *capture = StanceCapture::default();
        }
    }

    /// The view of the screen now, with the daemon's health as the caller measured it.
    pub fn view(&mut self, connection: Connection, prefix: &str) -> ScreenView {
        self.views += 1;
        let shown: Vec<Leg> = Leg::BOTH
            .into_iter()
            .filter(|l| self.legs.shows(*l))
            .collect();
        let metric = self.feedback.metric();
        ScreenView {
            view: self.views,
            connection: connection.key(),
            connection_text: connection.name(),
            prefix: prefix.to_string(),
            metric: MetricView {
                key: metric.key(),
                name: metric.name(),
                unit: metric.unit(),
            },
            target_change_pct: self.feedback.target_change_pct(),
            target_pct_of_baseline: 100.0 + self.feedback.target_change_pct(),
            on_target_below: self.feedback.target_change_pct() <= 0.0,
            current: self
                .recent
                .last_shown(self.legs)
                .map(|s| CurrentStep::of(&s)),
            early: self.early.and_then(|e| self.early_view(&e)),
            legs: shown.iter().map(|l| self.leg_view(*l)).collect(),
            trace: self.current_trace(&shown),
            excluded: Exclusion::ALL
                .iter()
                .map(|r| (r.name(), self.feedback.excluded(*r)))
                .collect(),
            steps_seen: self.steps_seen,
        }
    }

    fn early_view(&self, e: &FirstPeakEvent) -> Option<EarlyPeakView> {
        let early = EarlyPeak::of(&self.feedback, e)?;
        let stepped = self.last_step_index[early.leg.index()].is_some_and(|i| i >= e.step_index);
        (!stepped).then(|| EarlyPeakView {
            leg: early.leg.name(),
            step_index: early.step_index,
            state: if early.on_target { "on" } else { "off" },
            value: round(early.value_n, 1),
            pct_of_baseline: round(early.pct_of_baseline, 1),
            change_pct: round(early.change_pct, 1),
        })
    }

    fn leg_view(&self, leg: Leg) -> LegView {
        let (on, of) = self.feedback.success(leg);
        let baseline = self.feedback.baseline()[leg.index()].get(self.feedback.metric());
        LegView {
            leg: leg.name(),
            baseline_mean: baseline.map(|b| round(b.mean, 1)),
            baseline_sd: baseline.map(|b| round(b.sd, 1)),
            on_target: on,
            scored: of,
            recent: self
                .recent
                .last(leg, RECENT_STEPS)
                .map(StripStep::of)
                .collect(),
        }
    }

    /// The trace of the shown leg whose stance began last.
    fn current_trace(&self, shown: &[Leg]) -> Option<TraceView> {
        let leg = shown
            .iter()
            .copied()
            .filter(|l| self.traces[l.index()].heel_strike_s().is_some())
            .max_by(|a, b| {
                let t = |l: &Leg| self.traces[l.index()].heel_strike_s().unwrap_or(0.0);
                t(a).total_cmp(&t(b))
            })?;
        let trace = &self.traces[leg.index()];
        let t0 = trace.heel_strike_s()?;
        let column = |f: &dyn Fn(&StanceSample) -> f64, digits: i32| -> Vec<f64> {
            trace.samples.iter().map(|s| round(f(s), digits)).collect()
        };
        Some(TraceView {
            leg: leg.name(),
            in_stance: trace.in_stance,
            t_s: column(&|s| s.t_s - t0, 3),
            medial_n: column(&|s| s.medial_n, 0),
            envelope_min_n: column(&|s| s.envelope_min_n, 0),
            envelope_max_n: column(&|s| s.envelope_max_n, 0),
            baseline: self.stance[leg.index()]
                .as_ref()
                .map(|b| BaselineCurveView {
                    duration_s: round(b.duration_s, 3),
                    medial_n: b.medial_n.iter().map(|v| round(*v, 0)).collect(),
                }),
        })
    }
}

/// `v` to `digits` decimals: the view is for eyes, and shorter numbers keep it small.
fn round(v: f64, digits: i32) -> f64 {
    let scale = 10f64.powi(digits);
    (v * scale).round() / scale
}

/// What a step reads as, as the page colours it.
fn state_of(verdict: &Verdict) -> &'static str {
    match verdict {
        Verdict::Calibrating { .. } => "calibrating",
        Verdict::Scored {
            on_target: true, ..
        } => "on",
        Verdict::Scored { .. } => "off",
        Verdict::Excluded(_) => "excluded",
    }
}

/// Everything a browser draws, as JSON.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScreenView {
    /// Views made so far, so a page can tell a fresh view from a repeated one.
    pub view: u64,
    /// `alive`, `stale` or `no-daemon`.
    pub connection: &'static str,
    /// The same for people.
    pub connection_text: &'static str,
    /// The domain prefix.
    pub prefix: String,
    /// The metric fed back.
    pub metric: MetricView,
    /// The target, a signed change against baseline, %.
    pub target_change_pct: f64,
    /// The target as a share of baseline, %: the band's edge.
    pub target_pct_of_baseline: f64,
    /// True when on target means at or below the edge (a reduction target).
    pub on_target_below: bool,
    /// The newest step of the legs shown.
    pub current: Option<CurrentStep>,
    /// The first peak of a shown leg's stance still in progress, scored against its baseline
    /// before the step comes (the metric being the first-peak medial force).
    pub early: Option<EarlyPeakView>,
    /// The legs shown.
    pub legs: Vec<LegView>,
    /// The stance in progress (or the last), of the shown leg that stepped last.
    pub trace: Option<TraceView>,
    /// Steps excluded so far, by reason.
    pub excluded: Vec<(&'static str, u64)>,
    /// Steps taken so far, of both legs.
    pub steps_seen: u64,
}

/// The metric, named.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MetricView {
    /// Its key in the subject file.
    pub key: &'static str,
    /// Its name for people.
    pub name: &'static str,
    /// Its unit.
    pub unit: &'static str,
}

/// The newest step.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CurrentStep {
    /// `right` or `left`.
    pub leg: &'static str,
    /// The step's index on its leg.
    pub step_index: u64,
    /// `on`, `off`, `calibrating` or `excluded`.
    pub state: &'static str,
    /// The metric's value.
    pub value: f64,
    /// Share of baseline, %, when scored.
    pub pct_of_baseline: Option<f64>,
    /// Change against baseline, %, when scored.
    pub change_pct: Option<f64>,
    /// Why it was not scored.
    pub excluded: Option<&'static str>,
    /// Baseline steps so far and needed, while calibrating.
    pub calibrating: Option<(usize, usize)>,
    /// First-peak medial force, N.
    pub peak1_medial_n: f64,
    /// First-peak total force, N.
    pub peak1_total_n: f64,
    /// Peak knee adduction moment, N·m.
    pub peak_kam_nm: f64,
}

impl CurrentStep {
    fn of(s: &StepView) -> CurrentStep {
        let f = &s.feedback;
        let (pct, change) = match f.verdict {
            Verdict::Scored {
                pct_of_baseline,
                change_pct,
                ..
            } => (Some(round(pct_of_baseline, 1)), Some(round(change_pct, 1))),
            _ => (None, None),
        };
        CurrentStep {
            leg: f.leg.name(),
            step_index: f.step_index,
            state: state_of(&f.verdict),
            value: round(f.value, 1),
            pct_of_baseline: pct,
            change_pct: change,
            excluded: match f.verdict {
                Verdict::Excluded(r) => Some(r.name()),
                _ => None,
            },
            calibrating: match f.verdict {
                Verdict::Calibrating { done, needed } => Some((done, needed)),
                _ => None,
            },
            peak1_medial_n: round(s.peak1_medial_n, 0),
            peak1_total_n: round(s.peak1_total_n, 0),
            peak_kam_nm: round(s.peak_kam_nm, 1),
        }
    }
}

/// A stance's first peak while the foot is down.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EarlyPeakView {
    /// `right` or `left`.
    pub leg: &'static str,
    /// The index its step will have.
    pub step_index: u64,
    /// `on` or `off` target.
    pub state: &'static str,
    /// The first-peak medial force, N.
    pub value: f64,
    /// Share of baseline, %.
    pub pct_of_baseline: f64,
    /// Change against baseline, %.
    pub change_pct: f64,
}

/// One leg's baseline, success rate and last steps.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LegView {
    /// `right` or `left`.
    pub leg: &'static str,
    /// The baseline of the metric, once captured.
    pub baseline_mean: Option<f64>,
    /// Its standard deviation.
    pub baseline_sd: Option<f64>,
    /// On-target steps among the last scored ones.
    pub on_target: usize,
    /// Scored steps in that window.
    pub scored: usize,
    /// The last steps, oldest first.
    pub recent: Vec<StripStep>,
}

/// One step of the strip.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StripStep {
    /// Index on its leg.
    pub step_index: u64,
    /// As [`CurrentStep::state`].
    pub state: &'static str,
    /// Share of baseline, %, when scored.
    pub pct_of_baseline: Option<f64>,
}

impl StripStep {
    fn of(s: &StepView) -> StripStep {
        StripStep {
            step_index: s.feedback.step_index,
            state: state_of(&s.feedback.verdict),
            pct_of_baseline: match s.feedback.verdict {
                Verdict::Scored {
                    pct_of_baseline, ..
                } => Some(round(pct_of_baseline, 1)),
                _ => None,
            },
        }
    }
}

/// The live stance: medial force and its envelope since heel strike.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TraceView {
    /// `right` or `left`.
    pub leg: &'static str,
    /// False once the stance ended (the trace then shows the whole last stance).
    pub in_stance: bool,
    /// Time since heel strike, s.
    pub t_s: Vec<f64>,
    /// Medial contact force, N.
    pub medial_n: Vec<f64>,
    /// Envelope lower end, N.
    pub envelope_min_n: Vec<f64>,
    /// Envelope upper end, N.
    pub envelope_max_n: Vec<f64>,
    /// The leg's baseline stance, drawn under the trace.
    pub baseline: Option<BaselineCurveView>,
}

/// A baseline stance for drawing.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BaselineCurveView {
    /// Mean stance duration, s: the curve spans 0…this.
    pub duration_s: f64,
    /// Mean medial force at 0…100 % of stance, N.
    pub medial_n: Vec<f64>,
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::feedback::scoring::Metric;
    use crate::feedback::stance::STANCE_POINTS;
    use genu_schemas::{LegLoad, flags};

    const MS: u64 = 1_000_000;

    /// A stance of the right leg from `t0_ms`, 600 ms at 1 kHz, medial force a half sine
    /// peaking at `peak_n`, then 400 ms of swing; returns the frames and the step genud
    /// would publish at toe-off.
    fn stance(
        t0_ms: u64,
        index: u64,
        peak_n: f64,
        quality: u32,
    ) -> (Vec<KneeLoadFrame>, StepEvent) {
        let mut frames = Vec::new();
        for k in 0..1000u64 {
            let in_stance = k < 600;
            let medial = if in_stance {
                peak_n * (std::f64::consts::PI * k as f64 / 600.0).sin()
            } else {
                0.0
            };
            let mut f = KneeLoadFrame {
                t_source_ns: (t0_ms + k) * MS,
                ..Default::default()
            };
            f.legs[0] = LegLoad {
                medial_n: medial,
                envelope_min_n: medial - 50.0,
                envelope_max_n: medial + 50.0,
                stance: u32::from(in_stance),
                ..Default::default()
            };
            frames.push(f);
        }
        let step = StepEvent {
            leg: 0,
            step_index: index,
            quality,
            t_heel_strike_ns: t0_ms * MS,
            t_toe_off_ns: (t0_ms + 600) * MS,
            peak1_medial_n: peak_n,
            peak1_total_n: peak_n,
            ..Default::default()
        };
        (frames, step)
    }

    fn walk(screen: &mut Screen, t0_ms: u64, index: u64, peak_n: f64, quality: u32) {
        let (frames, step) = stance(t0_ms, index, peak_n, quality);
        // Frames up to toe-off before the step, as genud publishes them; swing after.
        for f in &frames[..=600] {
            screen.on_frame(f);
        }
        screen.on_step(&step);
        for f in &frames[601..] {
            screen.on_frame(f);
        }
    }

    fn screen() -> Screen {
        Screen::new(
            FeedbackState::new(Metric::FirstPeak, 3, -15.0),
            LegsShown::Both,
        )
    }

    #[test]
    fn a_first_peak_is_shown_early_against_the_baseline_until_its_step_comes() {
        let mut s = screen();
        let early = |index: u64, peak_n: f64| FirstPeakEvent {
            leg: 0,
            step_index: index,
            peak1_medial_n: peak_n,
            ..Default::default()
        };
        // No baseline yet: nothing to score the early peak against.
        s.on_first_peak(&early(0, 2000.0));
        assert_eq!(s.view(Connection::Alive, "p").early, None);
        for i in 0..3 {
            walk(&mut s, 1000 * i, i, 2000.0, 0);
        }
        s.on_first_peak(&early(3, 1600.0));
        let e = s.view(Connection::Alive, "p").early.unwrap();
        assert_eq!((e.leg, e.step_index, e.state), ("right", 3, "on"));
        assert_eq!((e.change_pct, e.pct_of_baseline), (-20.0, 80.0));
        walk(&mut s, 3000, 3, 1600.0, 0);
        assert_eq!(s.view(Connection::Alive, "p").early, None);
        // Read after its own step (both in one poll): not shown.
        s.on_first_peak(&early(3, 1600.0));
        assert_eq!(s.view(Connection::Alive, "p").early, None);
        // A stance already in doubt is not scored early.
        s.on_first_peak(&FirstPeakEvent {
            quality: flags::SOLVER_FALLBACK,
            ..early(4, 1600.0)
        });
        assert_eq!(s.view(Connection::Alive, "p").early, None);
    }

    #[test]
    fn baseline_steps_make_the_baseline_stance_and_later_steps_are_scored_against_it() {
        let mut s = screen();
        for i in 0..3 {
            walk(&mut s, 1000 * i, i, 2000.0, 0);
        }
        let curve = s.baseline_stance()[0].clone().unwrap();
        assert_eq!(curve.medial_n.len(), STANCE_POINTS);
        assert!((curve.duration_s - 0.6).abs() < 1e-9);
        // The half sine peaks at mid-stance; decimation to 10 ms costs well under 1 %.
        assert!(
            (curve.medial_n[50] - 2000.0).abs() < 20.0,
            "{}",
            curve.medial_n[50]
        );
        assert!(curve.medial_n[0].abs() < 1.0 && curve.medial_n[100] < 120.0);

        walk(&mut s, 3000, 3, 1600.0, 0);
        let v = s.view(Connection::Alive, "p");
        let c = v.current.unwrap();
        assert_eq!((c.state, c.pct_of_baseline), ("on", Some(80.0)));
        walk(&mut s, 4000, 4, 1900.0, 0);
        let v = s.view(Connection::Alive, "p");
        assert_eq!(v.current.as_ref().unwrap().state, "off");
        assert_eq!(v.target_pct_of_baseline, 85.0);
        assert!(v.on_target_below);
        let right = &v.legs[0];
        assert_eq!((right.on_target, right.scored), (1, 2));
        let states: Vec<_> = right.recent.iter().map(|r| r.state).collect();
        assert_eq!(
            states,
            ["calibrating", "calibrating", "calibrating", "on", "off"]
        );
        assert_eq!(v.steps_seen, 5);
    }

    #[test]
    fn the_trace_follows_the_stance_in_progress_at_display_rate() {
        let mut s = screen();
        let (frames, _) = stance(0, 0, 2000.0, 0);
        for f in &frames[..300] {
            s.on_frame(f);
        }
        let v = s.view(Connection::Alive, "p");
        let t = v.trace.unwrap();
        assert!(t.in_stance);
        assert_eq!(t.leg, "right");
        assert_eq!(t.t_s.len(), 30, "300 ms at 10 ms");
        assert_eq!(t.t_s[0], 0.0);
        assert!((t.t_s[29] - 0.29).abs() < 1e-9);
        assert!(t.envelope_min_n[20] < t.medial_n[20] && t.medial_n[20] < t.envelope_max_n[20]);
        assert!(t.baseline.is_none(), "no baseline stance yet");
        for f in &frames[300..] {
            s.on_frame(f);
        }
        let t = s.view(Connection::Alive, "p").trace.unwrap();
        assert!(
            !t.in_stance,
            "the last stance stays on screen through swing"
        );
        assert_eq!(t.t_s.len(), 60);
    }

    #[test]
    fn an_excluded_step_is_shown_as_excluded_and_enters_no_baseline() {
        let mut s = screen();
        walk(&mut s, 0, 0, 2000.0, flags::STEP_INTERRUPTED);
        let v = s.view(Connection::DataStale, "p");
        let c = v.current.unwrap();
        assert_eq!((c.state, c.excluded), ("excluded", Some("interrupted")));
        assert_eq!(v.excluded[0], ("interrupted", 1));
        assert_eq!(v.connection, "stale");
        for i in 1..3 {
            walk(&mut s, 1000 * i, i, 2000.0, 0);
        }
        assert!(s.baseline_stance()[0].is_none(), "two clean steps of three");
    }

    #[test]
    fn a_step_whose_onset_the_trace_missed_adds_no_stance_curve() {
        let mut s = screen();
        for i in 0..3 {
            let (frames, step) = stance(1000 * i, i, 2000.0, 0);
            // The screen joined mid-stance: the first 200 frames never arrived.
            for f in &frames[200..=600] {
                s.on_frame(f);
            }
            s.on_step(&step);
        }
        assert!(s.feedback().baseline()[0].get(Metric::FirstPeak).is_some());
        assert!(s.baseline_stance()[0].is_none());
    }

    #[test]
    fn the_view_is_json_with_the_fields_the_page_reads() {
        let mut s = screen();
        walk(&mut s, 0, 0, 2000.0, 0);
        let json = serde_json::to_value(s.view(Connection::NoDaemon, "genu")).unwrap();
        for key in [
            "view",
            "connection",
            "metric",
            "target_pct_of_baseline",
            "current",
            "legs",
            "trace",
            "excluded",
        ] {
            assert!(json.get(key).is_some(), "{key} missing: {json}");
        }
        assert_eq!(json["connection"], "no-daemon");
        assert_eq!(json["current"]["calibrating"], serde_json::json!([1, 3]));
        let text = serde_json::to_string(&json).unwrap();
        assert!(!text.contains('\n'), "one SSE data line per view");
    }
}
