//! The session report (`genu report`): a recording's steps.csv (and optionally its
//! frames.csv) read back into typed rows, the session scored with the same
//! [`FeedbackState`] the live screens use, and one PNG a therapist can file.
//!
//! Functional core: parsing takes text, [`summarise`] and [`stance_curves`] take rows, and
//! [`render_png`] returns the PNG's bytes. Only [`read_steps`] and [`read_frames`] touch the
//! file system, and the verb writes the PNG.
//!
//! The picture: per leg, the metric of every step against its step number, with the baseline
//! band (mean ± SD), the target line and the retraining phase shaded; with frames, the
//! stance-averaged medial force (0–100 % stance) of the baseline steps against the last
//! [`RETRAINED_STEPS`] scored steps, each with its envelope band; under them, the summary.

use std::path::Path;

use plotters::prelude::*;

use genu_schemas::{Leg, StepEvent};

use crate::csv::{CsvError, CsvTable, FRAME_COLUMNS, STEP_COLUMNS};
use crate::feedback::{BaselineStats, Exclusion, FeedbackState, LegBaseline, Metric, Verdict};

/// Scored steps per leg at the end of the session whose stance curve is drawn as "retrained".
pub const RETRAINED_STEPS: usize = 10;

use crate::stance::{self, Resampled, StanceSample};
pub use crate::stance::{STANCE_POINTS, StanceCurve};

/// Smallest and largest PNG the report draws, px (every genu PNG's range).
pub use crate::png_canvas::{MAX_SIZE_PX, MIN_SIZE_PX};

/// One row of steps.csv.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRow {
    /// The leg.
    pub leg: Leg,
    /// The step's index on its leg.
    pub step: u64,
    /// Heel strike, s on the file's time axis.
    pub t_heel_strike_s: f64,
    /// Toe off, s.
    pub t_toe_off_s: f64,
    /// First peak of medial force, N.
    pub peak1_medial_n: f64,
    /// Second peak of medial force, N.
    pub peak2_medial_n: f64,
    /// Peak knee adduction moment, N·m.
    pub peak_kam_nm: f64,
    /// Peak knee flexion moment, N·m.
    pub peak_kfm_nm: f64,
    /// Medial impulse, N·s.
    pub medial_impulse_ns: f64,
    /// First peak of total force, N.
    pub peak1_total_n: f64,
    /// Quality bits.
    pub quality: u32,
}

impl StepRow {
    /// The step as the feedback logic takes it; times are not needed for scoring.
    fn event(&self) -> StepEvent {
        StepEvent {
            leg: self.leg.index() as u32,
            step_index: self.step,
            peak1_medial_n: self.peak1_medial_n,
            peak2_medial_n: self.peak2_medial_n,
            peak_kam_nm: self.peak_kam_nm,
            peak_kfm_nm: self.peak_kfm_nm,
            medial_impulse_ns: self.medial_impulse_ns,
            peak1_total_n: self.peak1_total_n,
            quality: self.quality,
            ..Default::default()
        }
    }
}

/// The columns of one frames.csv row the report uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameRow {
    /// Time, s on the file's time axis (the same as steps.csv's).
    pub t_s: f64,
    /// The leg.
    pub leg: Leg,
    /// True in stance.
    pub stance: bool,
    /// Medial contact force, N.
    pub medial_n: f64,
    /// Lower end of the medial force's envelope, N.
    pub envelope_min_n: f64,
    /// Upper end of the medial force's envelope, N.
    pub envelope_max_n: f64,
}

/// Why a report could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The CSV itself is malformed: the file, line and column are named.
    #[error(transparent)]
    Csv(#[from] CsvError),
    /// A size outside [`MIN_SIZE_PX`]…[`MAX_SIZE_PX`].
    #[error(
        "size {width}x{height} px is outside {}x{}…{}x{}",
        MIN_SIZE_PX.0,
        MIN_SIZE_PX.1,
        MAX_SIZE_PX.0,
        MAX_SIZE_PX.1
    )]
    Size {
        /// Asked width, px.
        width: u32,
        /// Asked height, px.
        height: u32,
    },
    /// Drawing failed (a font or backend error).
    #[error("drawing the report: {0}")]
    Draw(String),
    /// The PNG encoder failed.
    #[error("encoding the PNG: {0}")]
    Png(String),
}

/// Parses steps.csv text; `path` names the file in errors. Rows of an `unknown` leg are an
/// error: the recorder never writes them for a step it scored.
pub fn parse_steps(text: &str, path: &str) -> Result<Vec<StepRow>, ReportError> {
    let t = CsvTable::parse(text, path, STEP_COLUMNS)?;
    let leg = t.column("leg", false)?;
    let step = t.column("step", false)?;
    let hs = t.column("t_heel_strike_s", false)?;
    let to = t.column("t_toe_off_s", false)?;
    let p1 = t.column("peak1_medial_n", false)?;
    let p2 = t.column("peak2_medial_n", false)?;
    let kam = t.column("peak_kam_nm", false)?;
    let kfm = t.column("peak_kfm_nm", false)?;
    let imp = t.column("medial_impulse_ns", false)?;
    let p1t = t.column("peak1_total_n", false)?;
    let quality = t.column("quality", false)?;
    t.rows
        .iter()
        .map(|(line, r)| {
            let line = *line;
            Ok(StepRow {
                leg: t.leg(line, r, leg)?,
                step: t.get(line, r, step)?,
                t_heel_strike_s: t.finite(line, r, hs)?,
                t_toe_off_s: t.finite(line, r, to)?,
                peak1_medial_n: t.finite(line, r, p1)?,
                peak2_medial_n: t.finite(line, r, p2)?,
                peak_kam_nm: t.finite(line, r, kam)?,
                peak_kfm_nm: t.finite(line, r, kfm)?,
                medial_impulse_ns: t.finite(line, r, imp)?,
                peak1_total_n: t.finite(line, r, p1t)?,
                quality: t.get(line, r, quality)?,
            })
        })
        .collect()
}

/// Parses frames.csv text (the columns the report uses; others are ignored).
pub fn parse_frames(text: &str, path: &str) -> Result<Vec<FrameRow>, ReportError> {
    let t = CsvTable::parse(text, path, FRAME_COLUMNS)?;
    let ts = t.column("t_s", false)?;
    let leg = t.column("leg", false)?;
    let stance = t.column("stance", false)?;
    let medial = t.column("medial_n", false)?;
    let lo = t.column("envelope_min_n", false)?;
    let hi = t.column("envelope_max_n", false)?;
    t.rows
        .iter()
        .map(|(line, r)| {
            let line = *line;
            Ok(FrameRow {
                t_s: t.finite(line, r, ts)?,
                leg: t.leg(line, r, leg)?,
                stance: t.get::<u8>(line, r, stance)? != 0,
                medial_n: t.finite(line, r, medial)?,
                envelope_min_n: t.finite(line, r, lo)?,
                envelope_max_n: t.finite(line, r, hi)?,
            })
        })
        .collect()
}

fn read_text(path: &Path) -> Result<String, ReportError> {
    std::fs::read_to_string(path).map_err(|source| ReportError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Reads a steps.csv.
pub fn read_steps(path: &Path) -> Result<Vec<StepRow>, ReportError> {
    parse_steps(&read_text(path)?, &path.display().to_string())
}

/// Reads a frames.csv.
pub fn read_frames(path: &Path) -> Result<Vec<FrameRow>, ReportError> {
    parse_frames(&read_text(path)?, &path.display().to_string())
}

/// Parses `WxH` (e.g. `1600x1200`), px, within [`MIN_SIZE_PX`]…[`MAX_SIZE_PX`].
pub fn parse_size(text: &str) -> Result<(u32, u32), String> {
    let (w, h) = text
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{text}` is not WxH, e.g. 1600x1200"))?;
    let parse = |s: &str| {
        s.trim()
            .parse::<u32>()
            .map_err(|e| format!("`{text}`: `{s}`: {e}"))
    };
    let size = (parse(w)?, parse(h)?);
    check_size(size).map_err(|e| e.to_string())?;
    Ok(size)
}

fn check_size((width, height): (u32, u32)) -> Result<(), ReportError> {
    if crate::png_canvas::size_in_range((width, height)) {
        Ok(())
    } else {
        Err(ReportError::Size { width, height })
    }
}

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

use crate::png_canvas::FONT;
const BASELINE_COLOUR: RGBColor = RGBColor(0x1f, 0x60, 0xc4);
const RETRAINED_COLOUR: RGBColor = RGBColor(0xd9, 0x5f, 0x02);
const TARGET_COLOUR: RGBColor = RGBColor(0x1b, 0x9e, 0x3e);
const EXCLUDED_COLOUR: RGBColor = RGBColor(0x99, 0x99, 0x99);

fn register_font() -> Result<(), ReportError> {
    crate::png_canvas::register_font().map_err(ReportError::Draw)
}

fn draw_err(e: impl std::fmt::Display) -> ReportError {
    ReportError::Draw(e.to_string())
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// Draws the report and returns the PNG's bytes. `size` is (width, height), px.
pub fn render_png(
    summary: &SessionSummary,
    curves: Option<&[LegCurves; 2]>,
    size: (u32, u32),
) -> Result<Vec<u8>, ReportError> {
    check_size(size)?;
    register_font()?;
    let (width, height) = size;
    let mut rgb = vec![0u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        let lines = summary_lines(summary);
        // Text scales with the image, shrunk until the longest summary line fits beside
        // the legend.
        let text_room = (width * 7 / 10).saturating_sub(width / 50);
        let mut text_px = (height / 45).clamp(11, 40);
        while text_px > 10 {
            let font = (FONT, text_px).into_font().color(&BLACK);
            let mut widest = 0;
            for line in &lines {
                widest = widest.max(root.estimate_text_size(line, &font).map_err(draw_err)?.0);
            }
            if widest <= text_room {
                break;
            }
            text_px -= 1;
        }
        let text_height = (lines.len().max(4) as u32 + 1) * text_px * 3 / 2;
        let (charts, strip) = root.split_vertically(height.saturating_sub(text_height));
        let (text, legend) = strip.split_horizontally(width * 7 / 10);
        draw_step_legend(&legend, text_px)?;
        let rows = if curves.is_some() { 2 } else { 1 };
        let panels = charts.split_evenly((rows, 2));
        for leg in Leg::BOTH {
            let i = leg.index();
            draw_steps(&panels[i], summary, leg, text_px)?;
            if let Some(c) = curves {
                draw_curves(&panels[2 + i], &c[i], leg, text_px)?;
            }
        }
        let style = (FONT, text_px).into_font().color(&BLACK);
        for (k, line) in lines.iter().enumerate() {
            let y = (text_px / 2 + k as u32 * text_px * 3 / 2) as i32;
            text.draw_text(line, &style, (text_px as i32, y))
                .map_err(draw_err)?;
        }
        root.present().map_err(draw_err)?;
    }
    crate::png_canvas::encode_rgb(&rgb, width, height).map_err(ReportError::Png)
}

/// A range around `values` with 5 % room, never empty.
fn padded_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(hi.abs().max(1.0) * 0.01);
    (lo - pad, hi + pad)
}

/// How a step is marked by what it read as: (legend label, which steps, style).
type StepMark = (&'static str, fn(&Verdict) -> bool, ShapeStyle);

fn step_marks() -> [StepMark; 4] {
    [
        (
            "baseline step",
            |v| matches!(v, Verdict::Calibrating { .. }),
            BASELINE_COLOUR.filled(),
        ),
        (
            "on target",
            |v| {
                matches!(
                    v,
                    Verdict::Scored {
                        on_target: true,
                        ..
                    }
                )
            },
            TARGET_COLOUR.filled(),
        ),
        (
            "off target",
            |v| {
                matches!(
                    v,
                    Verdict::Scored {
                        on_target: false,
                        ..
                    }
                )
            },
            RETRAINED_COLOUR.filled(),
        ),
        (
            "excluded",
            |v| matches!(v, Verdict::Excluded(_)),
            EXCLUDED_COLOUR.stroke_width(1),
        ),
    ]
}

/// The step charts' shared legend, in two columns: drawn once beside the summary rather
/// than in each chart, where it would hide steps.
fn draw_step_legend(area: &Area, text_px: u32) -> Result<(), ReportError> {
    let radius = (text_px / 4).max(2) as i32;
    let px = text_px as i32;
    let font = (FONT, text_px).into_font().color(&BLACK);
    let column = area.dim_in_pixel().0 as i32 / 2;
    let at = |k: i32| (px / 2 + (k / 4) * column, px + (k % 4) * px * 3 / 2);
    for (k, (name, _, style)) in step_marks().into_iter().enumerate() {
        let (x, y) = at(k as i32);
        area.draw(&Circle::new((x + px / 2, y), radius, style))
            .map_err(draw_err)?;
        area.draw_text(name, &font, (x + px * 3 / 2, y - px / 2))
            .map_err(draw_err)?;
    }
    let swatches: [(&str, ShapeStyle, bool); 3] = [
        (
            "baseline mean ± SD",
            BASELINE_COLOUR.mix(0.3).filled(),
            false,
        ),
        ("target", TARGET_COLOUR.stroke_width(2), true),
        (
            "retraining phase",
            RETRAINED_COLOUR.mix(0.2).filled(),
            false,
        ),
    ];
    for (k, (name, style, line)) in swatches.into_iter().enumerate() {
        let (x, y) = at(4 + k as i32);
        if line {
            area.draw(&PathElement::new([(x, y), (x + px, y)], style))
                .map_err(draw_err)?;
        } else {
            area.draw(&Rectangle::new(
                [(x, y - px / 3), (x + px, y + px / 3)],
                style,
            ))
            .map_err(draw_err)?;
        }
        area.draw_text(name, &font, (x + px * 3 / 2, y - px / 2))
            .map_err(draw_err)?;
    }
    Ok(())
}

fn draw_steps(
    area: &Area,
    summary: &SessionSummary,
    leg: Leg,
    text_px: u32,
) -> Result<(), ReportError> {
    let l = &summary.legs[leg.index()];
    let unit = summary.metric.unit();
    let x_max = l.steps.iter().map(|s| s.row.step).max().unwrap_or(1) as f64 + 1.0;
    let x_min = l.steps.iter().map(|s| s.row.step).min().unwrap_or(0) as f64 - 1.0;
    let target = l
        .baseline
        .map(|b| b.mean * (1.0 + summary.target_change_pct / 100.0));
    let band = l.baseline.map(|b| (b.mean - b.sd, b.mean + b.sd));
    let (y_min, y_max) = padded_range(
        l.steps
            .iter()
            .map(|s| s.value)
            .chain(target)
            .chain(band.into_iter().flat_map(|(a, b)| [a, b])),
    );
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("{} leg: {} per step", leg.name(), summary.metric.name()),
            (FONT, text_px + 2),
        )
        .margin(text_px / 2 + 4)
        .x_label_area_size(text_px * 2 + 6)
        .y_label_area_size(text_px * 4)
        .build_cartesian_2d(x_min..x_max, y_min..y_max)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .x_desc("step")
        .y_desc(unit)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style((FONT, text_px))
        .light_line_style(WHITE)
        .draw()
        .map_err(draw_err)?;
    if let Some(first) = l.first_retraining_step {
        chart
            .draw_series([Rectangle::new(
                [(first as f64 - 0.5, y_min), (x_max, y_max)],
                RETRAINED_COLOUR.mix(0.07).filled(),
            )])
            .map_err(draw_err)?;
    }
    if let (Some((lo, hi)), Some(b)) = (band, l.baseline) {
        chart
            .draw_series([Rectangle::new(
                [(x_min, lo), (x_max, hi)],
                BASELINE_COLOUR.mix(0.15).filled(),
            )])
            .map_err(draw_err)?;
        chart
            .draw_series(LineSeries::new(
                [(x_min, b.mean), (x_max, b.mean)],
                BASELINE_COLOUR.stroke_width(1),
            ))
            .map_err(draw_err)?;
    }
    if let Some(t) = target {
        chart
            .draw_series(LineSeries::new(
                [(x_min, t), (x_max, t)],
                TARGET_COLOUR.stroke_width(2),
            ))
            .map_err(draw_err)?;
    }
    let radius = (text_px / 4).max(2) as i32;
    for (_, keep, style) in step_marks() {
        let points = l
            .steps
            .iter()
            .filter(|s| keep(&s.verdict))
            .map(|s| Circle::new((s.row.step as f64, s.value), radius, style));
        chart.draw_series(points).map_err(draw_err)?;
    }
    if l.steps.is_empty() {
        area.draw_text(
            "no steps",
            &(FONT, text_px).into_font().color(&BLACK),
            (
                area.dim_in_pixel().0 as i32 / 2,
                area.dim_in_pixel().1 as i32 / 2,
            ),
        )
        .map_err(draw_err)?;
    }
    Ok(())
}

fn draw_curves(area: &Area, c: &LegCurves, leg: Leg, text_px: u32) -> Result<(), ReportError> {
    let all = [c.baseline.as_ref(), c.retrained.as_ref()];
    let (y_min, y_max) = padded_range(all.iter().flatten().flat_map(|c| {
        c.envelope_min_n
            .iter()
            .chain(&c.envelope_max_n)
            .chain(&c.medial_n)
            .copied()
    }));
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("{} leg: medial force over stance", leg.name()),
            (FONT, text_px + 2),
        )
        .margin(text_px / 2 + 4)
        .x_label_area_size(text_px * 2 + 6)
        .y_label_area_size(text_px * 4)
        .build_cartesian_2d(0.0..100.0, y_min.min(0.0)..y_max + 0.25 * (y_max - y_min))
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .x_desc("% stance")
        .y_desc("N")
        .x_labels(11)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style((FONT, text_px))
        .light_line_style(WHITE)
        .draw()
        .map_err(draw_err)?;
    let pct = |k: usize| 100.0 * k as f64 / (STANCE_POINTS - 1) as f64;
    let groups = [
        ("baseline steps", c.baseline.as_ref(), BASELINE_COLOUR),
        (
            "last retrained steps",
            c.retrained.as_ref(),
            RETRAINED_COLOUR,
        ),
    ];
    for (name, curve, colour) in groups {
        let Some(curve) = curve else {
            continue;
        };
        // The envelope band: up along its top, back along its bottom.
        let band: Vec<(f64, f64)> = curve
            .envelope_max_n
            .iter()
            .enumerate()
            .map(|(k, v)| (pct(k), *v))
            .chain(
                curve
                    .envelope_min_n
                    .iter()
                    .enumerate()
                    .rev()
                    .map(|(k, v)| (pct(k), *v)),
            )
            .collect();
        chart
            .draw_series([Polygon::new(band, colour.mix(0.18).filled())])
            .map_err(draw_err)?;
        chart
            .draw_series(LineSeries::new(
                curve.medial_n.iter().enumerate().map(|(k, v)| (pct(k), *v)),
                colour.stroke_width(2),
            ))
            .map_err(draw_err)?
            .label(format!("{name} ({}), envelope shaded", curve.steps))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour.stroke_width(2)));
    }
    if all.iter().all(Option::is_none) {
        area.draw_text(
            "no stance frames for these steps",
            &(FONT, text_px).into_font().color(&BLACK),
            (text_px as i32 * 5, area.dim_in_pixel().1 as i32 / 2),
        )
        .map_err(draw_err)?;
        return Ok(());
    }
    chart
        .configure_series_labels()
        .label_font((FONT, text_px.saturating_sub(2).max(10)))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(draw_err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use genu_schemas::flags;

    /// A session: per leg, 4 baseline steps at 1000 N, then 6 steps at 850 N (on a −10 %
    /// target) and one short step, and the right leg's 3 last steps at 980 N (off target).
    fn steps_csv() -> String {
        let mut text = format!("# genu: steps\n# body_weight_n: 735.0\n{STEP_COLUMNS}\n");
        let mut t = 0.0;
        for (k, (peak, quality)) in [1000.0, 1010.0, 990.0, 1000.0]
            .map(|p| (p, 0))
            .into_iter()
            .chain([(850.0, 0); 6])
            .chain([(700.0, flags::STEP_SHORT)])
            .enumerate()
        {
            for leg in ["right", "left"] {
                let peak = if leg == "right" && k >= 8 && quality == 0 {
                    980.0
                } else {
                    peak
                };
                text.push_str(&format!(
                    "{leg},{k},{t:.6},{:.6},{peak:.3},0,{:.3},0,40.0,20.0,300.0,{:.3},{quality},735.00,{:.4},0\n",
                    t + 0.6,
                    0.9 * peak,
                    2.0 * peak,
                    peak / 735.0
                ));
                t += 0.55;
            }
        }
        text
    }

    fn settings() -> ReportSettings {
        ReportSettings {
            metric: Metric::FirstPeak,
            baseline_steps: 4,
            target_change_pct: -10.0,
            baseline: None,
        }
    }

    #[test]
    fn steps_csv_reads_into_typed_rows_and_scores_like_the_live_feedback() {
        let rows = parse_steps(&steps_csv(), "s.csv").unwrap();
        assert_eq!(rows.len(), 22);
        assert_eq!(rows[1].leg, Leg::Left);
        assert_eq!(rows[1].peak1_total_n, 2000.0);
        assert_eq!(rows[20].quality, flags::STEP_SHORT);

        let s = summarise(&rows, &settings());
        assert_eq!(s.steps(), 22);
        let right = &s.legs[Leg::Right.index()];
        let left = &s.legs[Leg::Left.index()];
        assert_eq!(right.baseline.unwrap().mean, 1000.0);
        assert_eq!(right.first_retraining_step, Some(4));
        // Right: 4 of 6 scored steps at −15 % (on target), 2 at −2 % (off).
        assert_eq!((right.scored, right.on_target), (6, 4));
        let expected = (4.0 * -15.0 + 2.0 * -2.0) / 6.0;
        assert!((right.mean_change_pct.unwrap() - expected).abs() < 1e-9);
        assert_eq!((left.scored, left.on_target), (6, 6));
        assert!((left.success_pct().unwrap() - 100.0).abs() < 1e-9);
        assert_eq!(s.excluded[1], (Exclusion::Short, 2));
        assert_eq!(s.success_last[0], (4, 6));

        let text = summary_lines(&s).join("\n");
        assert!(text.contains("22 steps"), "{text}");
        assert!(text.contains("mean change -15.0 %"), "{text}");
        assert!(text.contains("short 2"), "{text}");
    }

    #[test]
    fn a_subject_files_baseline_scores_every_step() {
        let rows = parse_steps(&steps_csv(), "s.csv").unwrap();
        let mut captured = FeedbackState::new(Metric::FirstPeak, 1, -10.0);
        captured.on_step(&StepEvent {
            leg: 0,
            peak1_medial_n: 2000.0,
            ..Default::default()
        });
        let s = summarise(
            &rows,
            &ReportSettings {
                baseline: Some(*captured.baseline()),
                ..settings()
            },
        );
        let right = &s.legs[Leg::Right.index()];
        assert!(right.baseline_from_subject);
        assert_eq!(right.baseline.unwrap().mean, 2000.0);
        assert_eq!(right.first_retraining_step, Some(0));
        assert_eq!(right.scored, 10);
        // The left leg had none in the file and captured its own.
        assert!(!s.legs[Leg::Left.index()].baseline_from_subject);
        assert_eq!(s.legs[Leg::Left.index()].scored, 6);
    }

    #[test]
    fn errors_name_the_file_line_and_column() {
        let mut text = steps_csv();
        text.push_str("left,99,1.0,2.0,abc,0,1,0,1,1,1,1,0,700,0,0\n");
        let e = parse_steps(&text, "s.csv").unwrap_err().to_string();
        assert!(
            e.starts_with("s.csv:26: column 5 (`peak1_medial_n`)"),
            "{e}"
        );

        let e = parse_steps("# only a header line\n", "e.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("e.csv: no column header"), "{e}");

        let e = parse_steps("leg,step\nright,1\n", "m.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("m.csv:1: no column `t_heel_strike_s`"), "{e}");

        let e = parse_steps(&format!("{STEP_COLUMNS}\nright,1\n"), "f.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("f.csv:2: 2 fields, the header has 16"), "{e}");

        let bad_leg = format!("{STEP_COLUMNS}\nmiddle,1,0,1,1,0,1,0,1,1,1,1,0,700,0,0\n");
        let e = parse_steps(&bad_leg, "l.csv").unwrap_err().to_string();
        assert!(e.contains("l.csv:2: column 1 (`leg`)"), "{e}");

        let nan = format!("{STEP_COLUMNS}\nright,1,0,1,NaN,0,1,0,1,1,1,1,0,700,0,0\n");
        let e = parse_steps(&nan, "n.csv").unwrap_err().to_string();
        assert!(e.contains("not a finite number"), "{e}");
    }

    /// frames.csv for the steps of [`steps_csv`]: 11 stance frames per step, a half-sine of
    /// the step's peak (baseline 1000 N, retrained 850 N on the left leg).
    fn frames_csv(rows: &[StepRow]) -> String {
        let mut text = format!("# genu: frames\n{FRAME_COLUMNS}\n");
        for r in rows {
            for k in 0..=10 {
                let w = k as f64 / 10.0;
                let t = r.t_heel_strike_s + w * (r.t_toe_off_s - r.t_heel_strike_s);
                let m = r.peak1_medial_n * (std::f64::consts::PI * w).sin();
                text.push_str(&format!(
                    "{t:.6},{},1,{m:.3},0,0,0,0,0,{:.3},{:.3},0,0,0,0,0\n",
                    r.leg.name(),
                    0.9 * m,
                    1.1 * m
                ));
            }
        }
        text
    }

    #[test]
    fn stance_curves_average_the_baseline_and_the_last_retrained_steps() {
        let rows = parse_steps(&steps_csv(), "s.csv").unwrap();
        let frames = parse_frames(&frames_csv(&rows), "f.csv").unwrap();
        assert_eq!(frames.len(), 22 * 11);
        let s = summarise(&rows, &settings());
        let c = stance_curves(&s, &frames);
        let left = &c[Leg::Left.index()];
        let base = left.baseline.as_ref().unwrap();
        let retrained = left.retrained.as_ref().unwrap();
        assert_eq!((base.steps, retrained.steps), (4, 6));
        assert_eq!(base.medial_n.len(), STANCE_POINTS);
        // Mid-stance is the half-sine's peak: the steps' mean peak.
        assert!(
            (base.medial_n[50] - 1000.0).abs() < 0.01,
            "{}",
            base.medial_n[50]
        );
        assert!((retrained.medial_n[50] - 850.0).abs() < 0.01);
        assert!((retrained.envelope_max_n[50] - 935.0).abs() < 0.01);
        assert!(base.medial_n[0].abs() < 1e-6);
    }

    #[test]
    fn sizes_parse_and_stay_within_bounds() {
        assert_eq!(parse_size("1600x1200"), Ok((1600, 1200)));
        assert!(parse_size("1600").is_err());
        assert!(parse_size("10x10").unwrap_err().contains("outside"));
        assert!(parse_size("axb").is_err());
    }

    /// Width and height from the PNG's IHDR chunk (bytes 16–23, big-endian).
    fn png_size(png: &[u8]) -> (u32, u32) {
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        assert_eq!(&png[12..16], b"IHDR");
        let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
        (be(&png[16..20]), be(&png[20..24]))
    }

    #[test]
    fn the_report_is_a_png_of_the_asked_size_with_something_drawn() {
        let rows = parse_steps(&steps_csv(), "s.csv").unwrap();
        let frames = parse_frames(&frames_csv(&rows), "f.csv").unwrap();
        let s = summarise(&rows, &settings());
        let c = stance_curves(&s, &frames);
        let png = render_png(&s, Some(&c), (900, 700)).unwrap();
        assert_eq!(png_size(&png), (900, 700));
        let plain = render_png(&s, None, (640, 480)).unwrap();
        assert_eq!(png_size(&plain), (640, 480));
        // A blank white 640×480 RGB image deflates to well under 2 kB; the drawn one cannot.
        assert!(plain.len() > 10_000, "{} bytes", plain.len());
        assert!(render_png(&s, None, (100, 100)).is_err());
    }
}
