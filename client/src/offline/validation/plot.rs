//! The validation's picture: per compartment (medial, lateral, total), genu's primary estimate
//! and the reference over the compared stances, with the near-optimal envelope shaded on the
//! medial panel and each panel's RMS and r in its caption. Returns PNG bytes.

use plotters::prelude::*;

use super::{Compartment, Estimator, LegCurves, ReferenceSample, Validation};
use crate::offline::png_canvas::{FONT, chart, encode_rgb, register_font, size_in_range};

const GENU_COLOUR: RGBColor = RGBColor(31, 119, 180);
const EXTERNAL_COLOUR: RGBColor = RGBColor(230, 130, 20);
const REFERENCE_COLOUR: RGBColor = BLACK;

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

fn draw_err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// Draws `validation` of `curves` against `reference`; `title` heads the picture (the trial's
/// name). `size` is (width, height), px, within the range every genu PNG takes.
pub fn render_png(
    validation: &Validation,
    curves: &LegCurves,
    reference: &[ReferenceSample],
    title: &str,
    size: (u32, u32),
) -> Result<Vec<u8>, String> {
    if !size_in_range(size) {
        return Err(format!(
            "size {}x{} px is outside what genu draws",
            size.0, size.1
        ));
    }
    register_font()?;
    let (width, height) = size;
    let mut rgb = vec![0u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        let text_px = (height / 50).clamp(11, 32);
        let (head, body) = root.split_vertically(text_px * 2 + 8);
        head.draw_text(
            &format!(
                "{title}: {} leg against the reference",
                validation.leg.name()
            ),
            &(FONT, text_px + 4).into_font().color(&BLACK),
            (text_px as i32, 4),
        )
        .map_err(draw_err)?;
        let panels = body.split_evenly((3, 1));
        for (k, compartment) in Compartment::ALL.into_iter().enumerate() {
            draw_panel(
                &panels[k],
                validation,
                curves,
                reference,
                compartment,
                text_px,
            )?;
        }
    }
    encode_rgb(&rgb, width, height)
}

/// The stances' span with a margin of a tenth of it each side, s.
fn time_span(validation: &Validation) -> (f64, f64) {
    let from = validation
        .steps
        .iter()
        .map(|s| s.heel_strike_s)
        .fold(f64::INFINITY, f64::min);
    let to = validation
        .steps
        .iter()
        .map(|s| s.toe_off_s)
        .fold(f64::NEG_INFINITY, f64::max);
    let margin = 0.1 * (to - from).max(0.01);
    (from - margin, to + margin)
}

/// The panel's force axis: from 0 (or below, for a negative force) to a tenth above the
/// largest of the curves and the band, and at least 110 N.
fn y_range(genu: &[(f64, f64)], truth: &[(f64, f64)], band: Option<&[(f64, f64)]>) -> (f64, f64) {
    let y_max = genu
        .iter()
        .chain(truth)
        .chain(band.into_iter().flatten())
        .map(|p| p.1)
        .fold(100.0_f64, f64::max)
        * 1.1;
    let y_min = genu
        .iter()
        .chain(truth)
        .map(|p| p.1)
        .fold(0.0_f64, f64::min);
    (y_min, y_max)
}

fn draw_panel(
    area: &Area,
    validation: &Validation,
    curves: &LegCurves,
    reference: &[ReferenceSample],
    compartment: Compartment,
    text_px: u32,
) -> Result<(), String> {
    let (t0, t1) = time_span(validation);
    let visible = |t: f64| (t0..=t1).contains(&t);
    let genu = estimator_series(curves, Estimator::PointContact, compartment, (t0, t1));
    let truth: Vec<(f64, f64)> = reference
        .iter()
        .filter(|s| visible(s.t_s))
        .map(|s| (s.t_s, compartment.reference_n(s)))
        .collect();
    let band = (compartment == Compartment::Medial).then(|| envelope_band(curves, t0, t1));
    let (y_min, y_max) = y_range(&genu, &truth, band.as_deref());
    let title = caption(validation, compartment);
    let mut chart = chart(area, title, text_px, t0..t1, y_min..y_max)?;
    chart
        .configure_mesh()
        .x_desc("s")
        .y_desc("N")
        .x_label_formatter(&|x| format!("{x:.2}"))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style((FONT, text_px))
        .light_line_style(WHITE)
        .draw()
        .map_err(draw_err)?;
    if let Some(band) = band {
        chart
            .draw_series([Polygon::new(band, GENU_COLOUR.mix(0.18).filled())])
            .map_err(draw_err)?
            .label("near-optimal envelope")
            .legend(|(x, y)| {
                Rectangle::new(
                    [(x, y - 5), (x + 18, y + 5)],
                    GENU_COLOUR.mix(0.18).filled(),
                )
            });
    }
    if compartment != Compartment::Total {
        let external = estimator_series(
            curves,
            Estimator::PointContactExternal,
            compartment,
            (t0, t1),
        );
        chart
            .draw_series(LineSeries::new(external, EXTERNAL_COLOUR.stroke_width(1)))
            .map_err(draw_err)?
            .label("genu point_contact_external")
            .legend(|(x, y)| {
                PathElement::new([(x, y), (x + 18, y)], EXTERNAL_COLOUR.stroke_width(1))
            });
    }
    chart
        .draw_series(LineSeries::new(genu, GENU_COLOUR.stroke_width(2)))
        .map_err(draw_err)?
        .label("genu point_contact (primary)")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], GENU_COLOUR.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(
            truth.iter().copied(),
            REFERENCE_COLOUR.stroke_width(2),
        ))
        .map_err(draw_err)?
        .label("reference")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], REFERENCE_COLOUR.stroke_width(2)));
    chart
        .configure_series_labels()
        .label_font((FONT, text_px))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(draw_err)
}

/// `estimator`'s force in `compartment` at the frames within `span` (s), as (t, N) points.
fn estimator_series(
    curves: &LegCurves,
    estimator: Estimator,
    compartment: Compartment,
    (t0, t1): (f64, f64),
) -> Vec<(f64, f64)> {
    curves
        .t_s
        .iter()
        .zip(&curves.loads)
        .filter(|(t, _)| (t0..=t1).contains(*t))
        .map(|(t, l)| (*t, estimator.force_n(l, compartment)))
        .collect()
}

/// The envelope as one polygon: along its top, back along its bottom.
fn envelope_band(curves: &LegCurves, t0: f64, t1: f64) -> Vec<(f64, f64)> {
    let lo = curves.series(|l| l.envelope_min_n);
    let hi = curves.series(|l| l.envelope_max_n);
    let inside: Vec<usize> = (0..curves.t_s.len())
        .filter(|&k| (t0..=t1).contains(&curves.t_s[k]))
        .collect();
    inside
        .iter()
        .map(|&k| (curves.t_s[k], hi[k]))
        .chain(inside.iter().rev().map(|&k| (curves.t_s[k], lo[k])))
        .collect()
}

fn caption(validation: &Validation, compartment: Compartment) -> String {
    let primary = validation
        .estimators
        .iter()
        .find(|(e, _)| *e == Estimator::PointContact)
        .map(|(_, a)| {
            &a[Compartment::ALL
                .iter()
                .position(|c| *c == compartment)
                .unwrap_or(0)]
        });
    match primary {
        Some(a) => format!(
            "{}: RMS {:.0} N, r {}, bias {:+.0} N",
            compartment.name(),
            a.rms_n,
            a.r.map_or("—".to_string(), |r| format!("{r:.2}")),
            a.bias_n
        ),
        None => compartment.name().to_string(),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_span_has_a_margin() {
        let v = Validation {
            leg: genu_schemas::Leg::Left,
            steps: vec![super::super::CoveredStep {
                step: 0,
                heel_strike_s: 1.0,
                toe_off_s: 2.0,
                samples: 3,
            }],
            stance_samples: 3,
            estimators: Vec::new(),
            envelope_inside_share: 0.0,
        };
        let (a, b) = time_span(&v);
        assert!((a - 0.9).abs() < 1e-12 && (b - 2.1).abs() < 1e-12);
    }
}
