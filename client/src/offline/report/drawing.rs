//! The report's PNG: per leg, the metric of every step against its step number with the
//! baseline band, the target line and the retraining phase shaded; with frames, the stance
//! curves with their envelope bands; under them, the summary. Drawn by plotters into an RGB
//! buffer and returned as the PNG's bytes.

use plotters::prelude::*;

use genu_schemas::Leg;

use super::ReportError;
use super::scoring::{LegCurves, SessionSummary, summary_lines};
use crate::feedback::scoring::Verdict;
use crate::feedback::stance::STANCE_POINTS;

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
    if crate::offline::png_canvas::size_in_range((width, height)) {
        Ok(())
    } else {
        Err(ReportError::Size { width, height })
    }
}

use crate::offline::png_canvas::{FONT, chart};
const BASELINE_COLOUR: RGBColor = RGBColor(0x1f, 0x60, 0xc4);
const RETRAINED_COLOUR: RGBColor = RGBColor(0xd9, 0x5f, 0x02);
const TARGET_COLOUR: RGBColor = RGBColor(0x1b, 0x9e, 0x3e);
const EXCLUDED_COLOUR: RGBColor = RGBColor(0x99, 0x99, 0x99);

fn register_font() -> Result<(), ReportError> {
    crate::offline::png_canvas::register_font().map_err(ReportError::Draw)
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
    crate::offline::png_canvas::encode_rgb(&rgb, width, height).map_err(ReportError::Png)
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

/// `text` in the report's font at `at` in `area`, where a chart has nothing to draw.
fn note(area: &Area, text: &str, text_px: u32, at: (i32, i32)) -> Result<(), ReportError> {
    area.draw_text(text, &(FONT, text_px).into_font().color(&BLACK), at)
        .map_err(draw_err)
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
    let caption = format!("{} leg: {} per step", leg.name(), summary.metric.name());
    let mut chart = chart(area, caption, text_px, x_min..x_max, y_min..y_max).map_err(draw_err)?;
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
        let (w, h) = area.dim_in_pixel();
        note(area, "no steps", text_px, (w as i32 / 2, h as i32 / 2))?;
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
    let caption = format!("{} leg: medial force over stance", leg.name());
    let y = y_min.min(0.0)..y_max + 0.25 * (y_max - y_min);
    let mut chart = chart(area, caption, text_px, 0.0..100.0, y).map_err(draw_err)?;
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
        let at = (text_px as i32 * 5, area.dim_in_pixel().1 as i32 / 2);
        note(area, "no stance frames for these steps", text_px, at)?;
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
