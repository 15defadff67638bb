//! `genu validate TRIAL.toml --reference REF.csv`: the trial's offline analysis against a
//! reference's medial, lateral and total force (docs/validation.md).

use anyhow::Context;
use serde_json::{Value, json};

use genu_client::offline::analysis::Analysis;
use genu_client::offline::validation::{
    self, Agreement, Compartment, LegCurves, PeakError, ReferenceColumns, ReferenceSample,
    Validation, ValidationSettings,
};
use genu_schemas::Leg;

use crate::cli::ValidateArgs;

pub fn run(args: ValidateArgs) -> anyhow::Result<()> {
    let trial = super::OfflineTrial::load(
        "validate",
        args.config.as_deref(),
        &args.trial,
        args.data_dir.as_deref(),
    )?;
    let analysis = trial.analyze("validate")?;
    let recording = trial.recording;
    let reference = validation::read_reference(&args.reference, &columns(&args))?;
    let leg = match args.leg {
        Some(l) => l.leg(),
        None => covered_leg(&analysis, &reference)?,
    };
    let settings = ValidationSettings {
        leg,
        lag_search_s: args.lag_search.max(0.0) * 1e-3,
    };
    let result = validation::validate(&analysis, &reference, &settings)?;
    let trial = &recording.manifest.trial.name;
    if let Some(path) = &args.plot {
        let curves = LegCurves::of(&analysis, leg);
        let png = validation::plot::render_png(&result, &curves, &reference, trial, args.size)
            .map_err(|e| anyhow::anyhow!("drawing {}: {e}", path.display()))?;
        std::fs::write(path, png).with_context(|| format!("writing {}", path.display()))?;
    }
    if args.json {
        println!("{}", to_json(&result, trial, &args));
    } else {
        print_table(&result, trial);
    }
    Ok(())
}

fn columns(args: &ValidateArgs) -> ReferenceColumns {
    ReferenceColumns {
        time_s: args.time_column.clone(),
        medial_n: args.medial_column.clone(),
        lateral_n: args.lateral_column.clone(),
        total_n: (args.total_column != "-").then(|| args.total_column.clone()),
    }
}

/// The one analysed leg whose steps the reference covers.
fn covered_leg(analysis: &Analysis, reference: &[ReferenceSample]) -> anyhow::Result<Leg> {
    let covers = |leg: Leg| {
        analysis.steps.iter().any(|s| {
            s.leg as usize == leg.index()
                && reference.iter().any(|r| {
                    (analysis.time_s(s.t_heel_strike_ns)..=analysis.time_s(s.t_toe_off_ns))
                        .contains(&r.t_s)
                })
        })
    };
    let legs: Vec<Leg> = analysis
        .legs
        .iter()
        .copied()
        .filter(|l| covers(*l))
        .collect();
    match legs.as_slice() {
        [leg] => Ok(*leg),
        [] => Ok(analysis.legs.first().copied().unwrap_or(Leg::Left)),
        _ => anyhow::bail!(
            "the reference covers steps of both legs; say which leg it measures with --leg left \
             or --leg right"
        ),
    }
}

fn print_table(v: &Validation, trial: &str) {
    let steps: Vec<String> = v
        .steps
        .iter()
        .map(|s| format!("{:.3}–{:.3} s", s.heel_strike_s, s.toe_off_s))
        .collect();
    println!(
        "validate: {trial}, {} leg, {} step(s) ({}), {} reference samples in stance; the \
         reference lies inside the envelope over {:.0} % of them",
        v.leg.name(),
        v.steps.len(),
        steps.join(", "),
        v.stance_samples,
        100.0 * v.envelope_inside_share
    );
    println!(
        "{:<24} {:<8} {:>6} {:>6} {:>7}  {:>16}  {:>16}  {:>15}",
        "estimator",
        "",
        "RMS N",
        "r",
        "bias N",
        "1st peak N (%)",
        "2nd peak N (%)",
        "lag ms (RMS N)"
    );
    for (estimator, agreements) in &v.estimators {
        for (compartment, a) in Compartment::ALL.iter().zip(agreements) {
            println!(
                "{:<24} {:<8} {:>6.0} {:>6} {:>+7.0}  {:>16}  {:>16}  {:>15}",
                estimator.name(),
                compartment.name(),
                a.rms_n,
                a.r.map_or("—".to_string(), |r| format!("{r:.2}")),
                a.bias_n,
                mean_peak(a, |p| &p.first),
                mean_peak(a, |p| &p.second),
                format!("{:+.1} ({:.0})", a.best_lag_s * 1e3, a.at_best_lag.rms_n),
            );
        }
    }
}

/// A peak's error, averaged over the steps compared: `+123 (+12 %)`.
fn mean_peak(a: &Agreement, which: impl Fn(&validation::StepPeaks) -> &PeakError) -> String {
    let n = a.peaks.len().max(1) as f64;
    let error_n: f64 = a.peaks.iter().map(|p| which(p).error_n).sum::<f64>() / n;
    let error_pct: f64 = a.peaks.iter().map(|p| which(p).error_pct).sum::<f64>() / n;
    format!("{error_n:+.0} ({error_pct:+.0} %)")
}

fn peak_json(p: &PeakError) -> Value {
    json!({
        "genu_n": p.genu_n,
        "reference_n": p.reference_n,
        "reference_t_s": p.reference_t_s,
        "error_n": p.error_n,
        "error_pct": p.error_pct,
    })
}

fn agreement_json(compartment: Compartment, a: &Agreement) -> Value {
    json!({
        "compartment": compartment.name(),
        "rms_n": a.rms_n,
        "r": a.r,
        "bias_n": a.bias_n,
        "best_lag_ms": a.best_lag_s * 1e3,
        "at_best_lag": {
            "rms_n": a.at_best_lag.rms_n,
            "r": a.at_best_lag.r,
            "bias_n": a.at_best_lag.bias_n,
            "centred_rms_n": a.at_best_lag.centred_rms_n,
        },
        "peaks": a.peaks.iter().map(|p| json!({
            "step": p.step,
            "first": peak_json(&p.first),
            "second": peak_json(&p.second),
        })).collect::<Vec<_>>(),
    })
}

fn to_json(v: &Validation, trial: &str, args: &ValidateArgs) -> Value {
    json!({
        "format": "genu-validation/1",
        "trial": trial,
        "manifest": args.trial.display().to_string(),
        "reference": args.reference.display().to_string(),
        "leg": v.leg.name(),
        "lag_search_ms": args.lag_search,
        "stance_samples": v.stance_samples,
        "envelope_inside_share": v.envelope_inside_share,
        "steps": v.steps.iter().map(|s| json!({
            "step": s.step,
            "heel_strike_s": s.heel_strike_s,
            "toe_off_s": s.toe_off_s,
            "samples": s.samples,
        })).collect::<Vec<_>>(),
        "estimators": v.estimators.iter().map(|(e, a)| json!({
            "name": e.name(),
            "compartments": Compartment::ALL.iter().zip(a)
                .map(|(c, a)| agreement_json(*c, a)).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
    })
}
