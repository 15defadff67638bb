//! `genu radiograph`: reads a landmark file, runs the asked models in the asked stances, and
//! prints a table (or JSON) and draws the free-body diagrams.

use anyhow::Context;

use genu_client::offline::radiograph::models::GravityLine;
use genu_client::offline::radiograph::{self, Model, ModelResult, Outcome, Radiograph, Stance};

use crate::cli::{RadiographArgs, RadiographModelArg};

pub fn run(a: RadiographArgs) -> anyhow::Result<()> {
    let r = radiograph::landmarks::read(&a.landmarks)?;
    // Written before the models run: a file marked only for the knee (no Kettelkamp or Minns
    // landmarks) still gives its geometry, and the models' report follows as usual.
    if let Some(out) = &a.subject_knee {
        let knee = radiograph::knee::measure(&r)?;
        std::fs::write(out, radiograph::knee::to_toml(&r, &knee))
            .with_context(|| format!("cannot write {}", out.display()))?;
        eprintln!(
            "subject knee: medial {:.1} mm, lateral {:.1} mm, plateau tilt {:+.2}° -> {}",
            knee.medial.mm,
            knee.lateral.mm,
            knee.plateau_tilt_deg,
            out.display()
        );
    }
    let models: Vec<Model> = match a.model {
        RadiographModelArg::Maquet => vec![Model::Maquet],
        RadiographModelArg::Kettelkamp => vec![Model::Kettelkamp],
        RadiographModelArg::Minns => vec![Model::Minns],
        RadiographModelArg::All => Model::ALL.to_vec(),
    };
    let stances: Vec<Stance> = a.stance.map_or(Stance::BOTH.to_vec(), |s| vec![s]);
    let outcome = radiograph::outcome::run(&r, &models, &stances)?;
    // On stderr as well as in the output, so a clinician reading the terminal sees it even
    // when stdout goes to a file or another program.
    for w in &outcome.warnings {
        eprintln!("warning: {w}");
    }
    if a.json {
        println!("{}", json(&r, &outcome)?);
    } else {
        print!("{}", table(&r, &outcome));
    }
    if let Some(out) = &a.plot {
        let png = radiograph::plot::render_png(&r, &outcome, a.size)
            .map_err(|e| anyhow::anyhow!("drawing {}: {e}", out.display()))?;
        std::fs::write(out, png).with_context(|| format!("cannot write {}", out.display()))?;
        if !a.json {
            println!("free-body diagrams: {}", out.display());
        }
    }
    Ok(())
}

fn json(r: &Radiograph, outcome: &Outcome) -> anyhow::Result<String> {
    let not_computed: Vec<serde_json::Value> = outcome
        .not_computed
        .iter()
        .map(|n| {
            serde_json::json!({
                "model": n.model,
                "missing_landmarks": n.missing_landmarks,
                "reason": format!("not computed: {}", n.reason()),
            })
        })
        .collect();
    let value = serde_json::json!({
        "format": "genu-radiograph/1",
        "source": r.source,
        "patient": r.patient,
        "side": r.side,
        "mass_kg": r.mass_kg,
        "height_m": r.height_m,
        "body_weight_n": r.body_weight_n(),
        "varus_deg": radiograph::varus_deg(r),
        "anatomical_varus_deg": radiograph::anatomical_varus_deg(r),
        "anatomical_mechanical_deg": radiograph::landmarks::anatomical_mechanical_deg(&r.landmarks),
        "sagittal": r.sagittal,
        "parameters": r.parameters,
        "results": outcome.results,
        "not_computed": not_computed,
        "warnings": outcome.warnings.iter().map(ToString::to_string).collect::<Vec<_>>(),
    });
    Ok(serde_json::to_string_pretty(&value)?)
}

/// Millimetres medial of G along u, for a line's point.
fn mm_medial(r: &Radiograph, u: f64) -> f64 {
    let g = r.landmarks.get(radiograph::Mark::G).unwrap_or_default();
    (u - g.u) * 1e3
}

/// "3.5° varus" or "4.0° valgus".
fn alignment(deg: f64) -> String {
    format!(
        "{:.1}° {}",
        deg.abs(),
        if deg >= 0.0 { "varus" } else { "valgus" }
    )
}

fn heading(r: &Radiograph) -> String {
    let mut out = format!(
        "{}: {} leg, {:.1} kg ({:.0} N), {:.2} m",
        r.source,
        r.side.name(),
        r.mass_kg,
        r.body_weight_n(),
        r.height_m
    );
    if let Some(p) = &r.patient {
        out = format!("{p}, {out}");
    }
    if let Some(v) = radiograph::varus_deg(r) {
        out.push_str(&format!("; mechanical axis {}", alignment(v)));
    }
    if let (Some(v), Some(a)) = (
        radiograph::anatomical_varus_deg(r),
        radiograph::landmarks::anatomical_mechanical_deg(&r.landmarks),
    ) {
        out.push_str(&format!(
            "; anatomical (F) {}, femoral anatomical–mechanical angle {a:.1}°",
            alignment(v)
        ));
    }
    out.push('\n');
    out
}

fn table(r: &Radiograph, outcome: &Outcome) -> String {
    let mut out = heading(r);
    out.push_str(&format!(
        "{:<11} {:<8} {:>16} {:>16} {:>16} {:>8}  lines of action (mm medial of G, on the plateau)\n",
        "model", "stance", "medial N (%BW)", "lateral N (%BW)", "resultant N (%BW)", "medial %"
    ));
    for x in &outcome.results {
        out.push_str(&row(r, x));
    }
    for (model, stance) in &outcome.undefined {
        out.push_str(&format!(
            "{:<11} {:<8} not defined: {} is a one-leg stance model (the study left it out of two-leg stance)\n",
            model.name(),
            stance.name(),
            model.name()
        ));
    }
    for n in &outcome.not_computed {
        out.push_str(&format!(
            "{:<11} {:<8} not computed: {}\n",
            n.model.name(),
            "-",
            n.reason()
        ));
    }
    if outcome.results.iter().any(from_table_one) {
        out.push_str("*: line of gravity at Table 1's d, as the file gives no H_contra: one-leg loads too high (see the warning)\n");
    }
    let lifts_off = |x: &ModelResult| {
        [x.medial, x.lateral]
            .into_iter()
            .flatten()
            .any(|c| c.lift_off)
    };
    if outcome.results.iter().any(lifts_off) {
        out.push_str(
            "off: the compartment lifts off (force 0) and its collateral ligament holds the joint\n",
        );
    }
    out
}

fn from_table_one(x: &ModelResult) -> bool {
    x.gravity_line == Some(GravityLine::TableOneD)
}

fn row(r: &Radiograph, x: &ModelResult) -> String {
    let compartment = |c: Option<radiograph::models::CompartmentLoad>| match c {
        Some(c) => format!(
            "{:.0} ({:.0}){}",
            c.force_n,
            c.force_bw_pct,
            if c.lift_off { " off" } else { "" }
        ),
        None => "-".to_string(),
    };
    let mut lines = format!("R at {:+.0}", mm_medial(r, x.resultant_at.u));
    lines.push_str(&format!(
        ", {:+.1}° from vertical",
        x.resultant_from_vertical_deg
    ));
    if let (Some(m), Some(l)) = (x.medial, x.lateral) {
        lines.push_str(&format!(
            "; F2 at {:+.0}, F1 at {:+.0}",
            mm_medial(r, m.at.u),
            mm_medial(r, l.at.u)
        ));
        for (c, side) in [(m, "medial"), (l, "lateral")] {
            if c.ligament_n > 0.0 {
                lines.push_str(&format!("; {side} collateral {:.0} N", c.ligament_n));
            }
        }
    }
    for f in &x.free_body {
        if matches!(f.label, "L" | "PT") {
            lines.push_str(&format!("; {} {:.0} N", f.label, f.force.vector_n.norm()));
        }
    }
    let stance = format!(
        "{}{}",
        x.stance.name(),
        if from_table_one(x) { "*" } else { "" }
    );
    format!(
        "{:<11} {:<8} {:>16} {:>16} {:>16} {:>8}  {lines}\n",
        x.model.name(),
        stance,
        compartment(x.medial),
        compartment(x.lateral),
        format!("{:.0} ({:.0})", x.resultant_n, x.resultant_bw_pct),
        x.medial_ratio_pct
            .map_or("-".to_string(), |p| format!("{p:.0}")),
    )
}
