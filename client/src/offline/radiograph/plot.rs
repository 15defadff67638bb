//! The frontal free-body diagram as a PNG: a header naming the patient and the leg, one
//! panel per model and stance, and a legend. Each panel shows the leg's landmarks, the
//! mechanical axis, the line of gravity and every force on the model's free body as an arrow
//! along its line of action, with a scale bar in mm. Force labels stand in a column beside
//! the leg with leader lines to their arrows, and landmark names are nudged clear of arrows
//! and of each other ([`super::labels`]), because at the knee a dozen of them fall within
//! 30 mm. Drawn as the film is viewed (the patient's left on the image's right), in metres
//! with equal axes.

use plotters::prelude::*;
use plotters::style::TextStyle;

use super::labels::{Rect, along, beside, stack};
use super::landmarks::{Mark, Radiograph, Side};
use super::models::{FreeBody, ModelResult, Stance, gravity_line_u, varus_deg};
use super::outcome::Outcome;
use super::plane::P2;
use crate::offline::png_canvas::{
    FONT, MAX_SIZE_PX, MIN_SIZE_PX, encode_rgb, register_font, size_in_range,
};

const LEG: RGBColor = RGBColor(0x55, 0x55, 0x55);
const JOINT: RGBColor = RGBColor(0x1f, 0x60, 0xc4);
const EXTERNAL: RGBColor = RGBColor(0xc0, 0x20, 0x20);
const SOFT_TISSUE: RGBColor = RGBColor(0x1b, 0x8e, 0x3e);

/// The share of a panel's width the leg takes; the force labels' column has the rest.
const LEG_SHARE: f64 = 0.64;

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;
type DrawResult = Result<(), Box<dyn std::error::Error>>;

/// Draws `outcome`'s results side by side and returns the PNG's bytes. `size` is (width,
/// height), px.
pub fn render_png(r: &Radiograph, outcome: &Outcome, size: (u32, u32)) -> Result<Vec<u8>, String> {
    register_font()?;
    let (width, height) = size;
    let results = &outcome.results;
    if results.is_empty() {
        return Err("no model result to draw".to_string());
    }
    if !size_in_range(size) {
        return Err(format!(
            "{width}x{height} px is outside {}x{}–{}x{} px",
            MIN_SIZE_PX.0, MIN_SIZE_PX.1, MAX_SIZE_PX.0, MAX_SIZE_PX.1
        ));
    }
    let mut rgb = vec![0u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        draw_figure(&root, r, outcome).map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    encode_rgb(&rgb, width, height)
}

fn draw_figure(root: &Area, r: &Radiograph, outcome: &Outcome) -> DrawResult {
    root.fill(&WHITE)?;
    let (_, height) = root.dim_in_pixel();
    let text_px = (height / 62).clamp(11, 22);
    let header_h = text_px * 2 + 8;
    let rows = legend_rows(root, text_px)? + outcome.warnings.len() as u32;
    let legend_h = rows * (text_px * 3 / 2) + 16;
    let (header, rest) = root.split_vertically(header_h);
    let body_h = rest.dim_in_pixel().1.saturating_sub(legend_h);
    let (body, footer) = rest.split_vertically(body_h);
    draw_header(&header, r, text_px)?;
    let results = &outcome.results;
    let columns = results.len().min(3);
    let panels = body.split_evenly((results.len().div_ceil(columns), columns));
    for (panel, result) in panels.iter().zip(results) {
        draw_panel(panel, r, result, text_px)?;
    }
    draw_legend(&footer, outcome, text_px)
}

/// The patient (when the file names one), the file, the leg and its alignment.
fn draw_header(area: &Area, r: &Radiograph, text_px: u32) -> DrawResult {
    let mut leg = format!(
        "{} leg, {:.1} kg, {:.2} m",
        r.side.name(),
        r.mass_kg,
        r.height_m
    );
    if let Some(v) = varus_deg(r) {
        let kind = if v >= 0.0 { "varus" } else { "valgus" };
        leg.push_str(&format!(", mechanical axis {:.1}° {kind}", v.abs()));
    }
    let who = r
        .patient
        .as_deref()
        .unwrap_or("patient not named in the file");
    let big = (FONT, text_px * 5 / 4).into_font().color(&BLACK);
    area.draw(&Text::new(who.to_string(), (12, 6), big.clone()))?;
    let offset = area.estimate_text_size(who, &big)?.0 as i32 + 28;
    let rest = (FONT, text_px).into_font().color(&LEG);
    let line = format!("{}  ·  {leg}", r.source);
    area.draw(&Text::new(line, (12 + offset, 8), rest))?;
    Ok(())
}

/// The film's horizontal coordinate for a model-frame point.
fn film_x(r: &Radiograph, p: P2) -> f64 {
    if r.side == Side::Right { p.u } else { -p.u }
}

/// The knee-centred window a panel shows: G − 0.22 m to G + 0.14 m vertically, m.
const BELOW_KNEE_M: f64 = 0.22;
const ABOVE_KNEE_M: f64 = 0.14;

/// A force drawn as an arrow from `tail` to `head` (model frame), with its label.
struct Arrow {
    text: String,
    colour: RGBColor,
    tail: P2,
    head: P2,
}

fn draw_panel(area: &Area, r: &Radiograph, result: &ModelResult, text_px: u32) -> DrawResult {
    let title = (FONT, text_px * 9 / 8).into_font();
    let inner = area.titled(&panel_title(result), title)?;
    let (w, h) = inner.dim_in_pixel();
    let (leg_area, column) = inner.split_horizontally((f64::from(w) * LEG_SHARE) as u32);
    let margin = 8;
    let plot_h = f64::from(h.saturating_sub(2 * margin).max(50));
    let plot_w = f64::from(leg_area.dim_in_pixel().0.saturating_sub(2 * margin).max(50));
    // Equal metres per pixel on both axes.
    let span = (BELOW_KNEE_M + ABOVE_KNEE_M) / plot_h;
    let g = r.landmarks.get(Mark::G).unwrap_or_default();
    let (gx, half_w) = (film_x(r, g), span * plot_w / 2.0);
    let (z0, z1) = (g.z - BELOW_KNEE_M, g.z + ABOVE_KNEE_M);
    let mut chart = ChartBuilder::on(&leg_area)
        .margin(margin)
        .build_cartesian_2d(gx - half_w..gx + half_w, z0..z1)?;
    draw_leg(&mut chart, r, result, (z0, z1))?;
    let arrows = arrows(r, result, (z0, z1));
    for a in &arrows {
        draw_arrow(&mut chart, r, a, span)?;
    }
    let to_px = |p: P2| {
        let (x, y) = chart.backend_coord(&(film_x(r, p), p.z));
        (f64::from(x), f64::from(y))
    };
    let mut taken = lines_drawn(r, result, (z0, z1), &to_px);
    for a in &arrows {
        taken.extend(along(to_px(a.tail), to_px(a.head), 4.0, 5.0));
    }
    let (xs, ys) = chart.plotting_area().get_pixel_range();
    let plot = Rect {
        x0: f64::from(xs.start),
        y0: f64::from(ys.start),
        x1: f64::from(xs.end),
        y1: f64::from(ys.end),
    };
    taken.push(draw_scale_bar(area, &plot, span, text_px)?);
    draw_force_labels(area, &column, &arrows, &to_px, &mut taken, text_px)?;
    draw_landmark_names(area, r, (z0, z1), &to_px, &mut taken, &plot, text_px)
}

type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The mechanical axis, the hip–ankle line, the plateau, the line of gravity (one-leg) and
/// the resultant's line of action.
fn draw_leg(
    chart: &mut Chart,
    r: &Radiograph,
    result: &ModelResult,
    (z0, z1): (f64, f64),
) -> DrawResult {
    let to = |p: P2| (film_x(r, p), p.z);
    let l = &r.landmarks;
    let g = l.get(Mark::G).unwrap_or_default();
    let ankle = l.get(Mark::CL).zip(l.get(Mark::CM)).map(|(a, b)| a.mid(b));
    if let (Some(hip), Some(a)) = (l.get(Mark::H), ankle) {
        chart.draw_series(LineSeries::new(
            [to(hip), to(g), to(a)],
            LEG.stroke_width(2),
        ))?;
        chart.draw_series(LineSeries::new(
            [to(hip), to(a)],
            LEG.mix(0.4).stroke_width(1),
        ))?;
    }
    if let (Some(tl), Some(tm)) = (l.get(Mark::TL), l.get(Mark::TM)) {
        chart.draw_series(LineSeries::new([to(tl), to(tm)], BLACK.stroke_width(2)))?;
    }
    if result.stance == Stance::OneLeg {
        let x = film_x(r, P2::new(gravity_line_u(r), 0.0));
        chart.draw_series(LineSeries::new(
            [(x, z0), (x, z1)],
            EXTERNAL.mix(0.35).stroke_width(1),
        ))?;
    }
    let d = result.resultant_direction;
    let line = [result.resultant_at - d * 0.2, result.resultant_at + d * 0.2].map(to);
    chart.draw_series(LineSeries::new(line, JOINT.mix(0.5).stroke_width(1)))?;
    for (_, p) in l.iter().filter(|(_, p)| (z0..z1).contains(&p.z)) {
        chart.draw_series(std::iter::once(Circle::new(to(p), 3, LEG.filled())))?;
    }
    Ok(())
}

/// The lines `draw_leg` draws, as boxes a landmark name must keep off.
fn lines_drawn(
    r: &Radiograph,
    result: &ModelResult,
    (z0, z1): (f64, f64),
    to_px: &impl Fn(P2) -> (f64, f64),
) -> Vec<Rect> {
    let l = &r.landmarks;
    let ankle = l.get(Mark::CL).zip(l.get(Mark::CM)).map(|(a, b)| a.mid(b));
    let mut segments: Vec<(P2, P2)> = Vec::new();
    if let (Some(h), Some(g), Some(a)) = (l.get(Mark::H), l.get(Mark::G), ankle) {
        segments.extend([(h, g), (g, a), (h, a)]);
    }
    if let (Some(tl), Some(tm)) = (l.get(Mark::TL), l.get(Mark::TM)) {
        segments.push((tl, tm));
    }
    if result.stance == Stance::OneLeg {
        let u = gravity_line_u(r);
        segments.push((P2::new(u, z0), P2::new(u, z1)));
    }
    let d = result.resultant_direction;
    segments.push((result.resultant_at - d * 0.2, result.resultant_at + d * 0.2));
    segments
        .into_iter()
        .flat_map(|(a, b)| along(to_px(a), to_px(b), 2.0, 3.0))
        .collect()
}

/// Every force big enough to see, scaled so the largest is 0.4 of the window's height.
fn arrows(r: &Radiograph, result: &ModelResult, (z0, z1): (f64, f64)) -> Vec<Arrow> {
    let bw = r.body_weight_n();
    let largest = result
        .free_body
        .iter()
        .map(|f| f.force.vector_n.norm())
        .fold(0.0, f64::max);
    let m_per_n = 0.4 * (z1 - z0) / largest.max(1e-9);
    let mut out = Vec::new();
    for f in &result.free_body {
        let magnitude = f.force.vector_n.norm();
        if magnitude < 1e-6 * bw {
            continue;
        }
        let colour = colour(result, f.label);
        let d = f.force.vector_n.unit().unwrap_or(P2::UP);
        let length = magnitude * m_per_n;
        // A force may slide along its line: one acting off the window (the ground reaction,
        // the leg's weight) is drawn where its line enters the window.
        let mut at = f.force.at;
        let floor = z0 + 0.02 + length;
        if at.z < floor && d.z.abs() > 0.2 {
            at = at + d * ((floor - at.z) / d.z);
        }
        // Joint forces end at their point (they push on it); the others start there.
        let (tail, head) = if colour == JOINT && f.label != "S" {
            (at - d * length, at)
        } else {
            (at, at + d * length)
        };
        let text = format!(
            "{} {:.0} N ({:.0} %BW)",
            f.label,
            magnitude,
            100.0 * magnitude / bw
        );
        out.push(Arrow {
            text,
            colour,
            tail,
            head,
        });
    }
    out
}

fn draw_arrow(chart: &mut Chart, r: &Radiograph, a: &Arrow, span: f64) -> DrawResult {
    let to = |p: P2| (film_x(r, p), p.z);
    chart.draw_series(LineSeries::new(
        [to(a.tail), to(a.head)],
        a.colour.stroke_width(3),
    ))?;
    let d = (a.head - a.tail).unit().unwrap_or(P2::UP);
    let barb = span * 12.0;
    let side = d.perp() * (barb * 0.45);
    chart.draw_series(std::iter::once(Polygon::new(
        vec![
            to(a.head),
            to(a.head - d * barb + side),
            to(a.head - d * barb - side),
        ],
        a.colour.filled(),
    )))?;
    Ok(())
}

/// Pixel coordinates inside `area` for an absolute pixel.
fn local(area: &Area, (x, y): (f64, f64)) -> (i32, i32) {
    let (bx, by) = area.get_base_pixel();
    (x.round() as i32 - bx, y.round() as i32 - by)
}

/// A bar of a round length, at most a quarter of the plot's width, in its bottom-left
/// corner; returns the box it takes.
fn draw_scale_bar(
    area: &Area,
    plot: &Rect,
    m_per_px: f64,
    text_px: u32,
) -> Result<Rect, Box<dyn std::error::Error>> {
    let room_mm = 0.25 * (plot.x1 - plot.x0) * m_per_px * 1e3;
    let mm = [100.0, 50.0, 20.0, 10.0, 5.0]
        .into_iter()
        .find(|&mm| mm <= room_mm)
        .unwrap_or(5.0);
    let length_px = mm * 1e-3 / m_per_px;
    let (x0, y) = (plot.x0 + 12.0, plot.y1 - 12.0);
    let style = BLACK.stroke_width(2);
    let ends = [(x0, y), (x0 + length_px, y)].map(|p| local(area, p));
    area.draw(&PathElement::new(ends.to_vec(), style))?;
    for (x, y) in ends {
        area.draw(&PathElement::new(vec![(x, y - 5), (x, y + 5)], style))?;
    }
    let font = (FONT, text_px).into_font().color(&BLACK);
    let label = format!("{mm:.0} mm");
    let (tw, th) = area.estimate_text_size(&label, &font)?;
    let at = local(
        area,
        (
            x0 + length_px / 2.0 - f64::from(tw) / 2.0,
            y - 8.0 - f64::from(th),
        ),
    );
    area.draw(&Text::new(label, at, font))?;
    Ok(Rect {
        x0: x0 - 4.0,
        y0: y - 10.0 - f64::from(th),
        x1: x0 + length_px + 4.0,
        y1: y + 6.0,
    })
}

/// The force labels in the column right of the leg, each level with its arrow's middle
/// where the others allow, with a leader line to it; the leader lines join `taken`.
fn draw_force_labels(
    area: &Area,
    column: &Area,
    arrows: &[Arrow],
    to_px: &impl Fn(P2) -> (f64, f64),
    taken: &mut Vec<Rect>,
    text_px: u32,
) -> DrawResult {
    let (cx, cy) = column.get_base_pixel();
    let (_, ch) = column.dim_in_pixel();
    let pitch = f64::from(text_px) * 1.5;
    let middles: Vec<(f64, f64)> = arrows.iter().map(|a| to_px(a.tail.mid(a.head))).collect();
    let wanted: Vec<f64> = middles.iter().map(|m| m.1 - pitch / 2.0).collect();
    let top = f64::from(cy) + 4.0;
    let tops = stack(&wanted, pitch, top, top + f64::from(ch) - 8.0);
    let x = f64::from(cx) + 10.0;
    for ((a, middle), label_top) in arrows.iter().zip(&middles).zip(tops) {
        let font: TextStyle = (FONT, text_px).into_font().color(&a.colour);
        let centre = (x - 4.0, label_top + pitch / 2.0);
        let leader = [*middle, centre].map(|p| local(area, p));
        area.draw(&PathElement::new(
            leader.to_vec(),
            a.colour.mix(0.45).stroke_width(1),
        ))?;
        taken.extend(along(*middle, centre, 2.0, 6.0));
        let at = local(area, (x, label_top + pitch * 0.15));
        area.draw(&Text::new(a.text.clone(), at, font))?;
    }
    Ok(())
}

/// Each landmark's name beside its dot, clear of arrows, leader lines, the scale bar and the
/// names already placed; a faint line joins a name pushed away from its dot.
fn draw_landmark_names(
    area: &Area,
    r: &Radiograph,
    (z0, z1): (f64, f64),
    to_px: &impl Fn(P2) -> (f64, f64),
    taken: &mut Vec<Rect>,
    plot: &Rect,
    text_px: u32,
) -> DrawResult {
    let font: TextStyle = (FONT, (text_px * 4 / 5).max(9)).into_font().color(&LEG);
    let marks: Vec<(Mark, (f64, f64))> = r
        .landmarks
        .iter()
        .filter(|(_, p)| (z0..z1).contains(&p.z))
        .map(|(m, p)| (m, to_px(p)))
        .collect();
    taken.extend(marks.iter().map(|(_, at)| Rect::around(*at, 4.0)));
    for (m, at) in marks {
        let (tw, th) = area.estimate_text_size(m.name(), &font)?;
        let size = (f64::from(tw) + 2.0, f64::from(th) + 2.0);
        let spot = beside(at, size, taken, plot);
        let near = spot.nearest(at);
        if (near.0 - at.0).hypot(near.1 - at.1) > 8.0 {
            let line = [at, near].map(|p| local(area, p));
            area.draw(&PathElement::new(
                line.to_vec(),
                LEG.mix(0.35).stroke_width(1),
            ))?;
        }
        area.draw(&Text::new(
            m.name(),
            local(area, (spot.x0 + 1.0, spot.y0 + 1.0)),
            font.clone(),
        ))?;
        taken.push(spot);
    }
    Ok(())
}

/// The legend's entries: colour, drawn as an arrow (a force) or a thin line, and meaning.
const LEGEND: [(RGBColor, bool, &str); 6] = [
    (
        JOINT,
        true,
        "joint forces: contacts F1 lateral, F2 medial, shear S; Maquet's joint reaction R",
    ),
    (
        EXTERNAL,
        true,
        "external and body forces: ground reaction R, leg weight W; Maquet's partial body weight P",
    ),
    (
        SOFT_TISSUE,
        true,
        "soft tissue: lateral muscles L, collaterals P lateral and Q medial, patellar tendon PT",
    ),
    (EXTERNAL, false, "line of gravity (one-leg)"),
    (JOINT, false, "resultant's line of action"),
    (
        LEG,
        false,
        "hip–knee–ankle (mechanical axis), landmarks; black: plateau T_L–T_M; arrows to scale within a panel",
    ),
];

/// Where each legend entry starts, (x, row), flowing into rows across `width`.
fn legend_flow(
    area: &Area,
    text_px: u32,
    width: i32,
) -> Result<Vec<(i32, i32)>, Box<dyn std::error::Error>> {
    let font: TextStyle = (FONT, text_px).into_font().color(&BLACK);
    let (mut x, mut row) = (12, 0);
    let mut out = Vec::new();
    for (_, _, text) in LEGEND {
        let tw = area.estimate_text_size(text, &font)?.0 as i32;
        if x > 12 && x + 40 + tw > width - 12 {
            (x, row) = (12, row + 1);
        }
        out.push((x, row));
        x += 40 + tw + 28;
    }
    Ok(out)
}

fn legend_rows(area: &Area, text_px: u32) -> Result<u32, Box<dyn std::error::Error>> {
    let width = area.dim_in_pixel().0 as i32;
    let flow = legend_flow(area, text_px, width)?;
    Ok(flow.last().map_or(0, |(_, row)| *row as u32 + 1))
}

/// What each colour and line means, and the warnings, in rows under the panels.
fn draw_legend(area: &Area, outcome: &Outcome, text_px: u32) -> DrawResult {
    let font: TextStyle = (FONT, text_px).into_font().color(&BLACK);
    let pitch = (text_px * 3 / 2) as i32;
    let flow = legend_flow(area, text_px, area.dim_in_pixel().0 as i32)?;
    let mut y = 6;
    for ((colour, arrow, text), (x, row)) in LEGEND.into_iter().zip(flow) {
        y = 6 + row * pitch;
        let mid = y + pitch / 2 - 2;
        let thickness = if arrow { 3 } else { 1 };
        area.draw(&PathElement::new(
            vec![(x, mid), (x + 28, mid)],
            colour.stroke_width(thickness),
        ))?;
        if arrow {
            area.draw(&Polygon::new(
                vec![(x + 34, mid), (x + 26, mid - 5), (x + 26, mid + 5)],
                colour.filled(),
            ))?;
        }
        area.draw(&Text::new(text, (x + 40, y), font.clone()))?;
    }
    for w in &outcome.warnings {
        y += pitch;
        area.draw(&Text::new(w.headline(), (12, y), font.color(&EXTERNAL)))?;
    }
    Ok(())
}

/// The study's Fig 1 colours: joint forces blue, external and body forces red, soft tissue
/// green. P is Maquet's partial body weight above the knee, the lateral ligament below it.
fn colour(result: &ModelResult, label: &str) -> RGBColor {
    let above = result.free_body_is == FreeBody::AboveKnee;
    match label {
        "F1" | "F2" | "S" => JOINT,
        "R" if above => JOINT,
        "R" | "W" => EXTERNAL,
        "P" if above => EXTERNAL,
        _ => SOFT_TISSUE,
    }
}

fn panel_title(result: &ModelResult) -> String {
    let stance = result.stance.name();
    match (result.medial, result.lateral) {
        (Some(m), Some(l)) => format!(
            "{} {stance}: medial {:.0}, lateral {:.0} %BW{}",
            result.model.name(),
            m.force_bw_pct,
            l.force_bw_pct,
            if m.lift_off || l.lift_off {
                " (lift-off)"
            } else {
                ""
            }
        ),
        _ => format!(
            "{} {stance}: R {:.0} %BW",
            result.model.name(),
            result.resultant_bw_pct
        ),
    }
}
