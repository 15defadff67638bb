//! `genu bench delay`: the feedback delay of a configuration's conditioning
//! (`genu_client::bench::delay`) and, on a recording, what it costs the step peaks against an
//! offline zero-lag reference (`genu_client::bench::conditioning`), as a table or one JSON object.

use std::io::Write;

use anyhow::Context;

use genu_client::bench::conditioning::{
    self, ConditioningCost, REFERENCE_GRF_CUTOFF_HZ, REFERENCE_POSE_CUTOFF_HZ,
};
use genu_client::bench::delay;
use genu_client::offline::recording::Recording;

use crate::cli::BenchDelayArgs;

pub fn run(args: BenchDelayArgs) -> anyhow::Result<()> {
    let loaded = super::LoadedConfig::from_arg(args.config.as_deref())?;
    let cfg = &loaded.config;
    let d = delay::measure(cfg)?;
    let cost = match &args.trial {
        Some(trial) => {
            let model = loaded.muscle_model(args.config.as_deref())?;
            let recording = Recording::load(trial)?;
            let mut trial_cfg = cfg.clone();
            recording.manifest.apply_to(&mut trial_cfg);
            Some((
                trial,
                conditioning::compare(&trial_cfg, &model, &recording.samples())
                    .with_context(|| format!("comparing on {}", trial.display()))?,
            ))
        }
        None => None,
    };
    let s = &cfg.signals;
    let mut out = std::io::stdout().lock();
    if args.json {
        let json = serde_json::json!({
            "grf_cutoff_hz": s.grf_cutoff_hz,
            "kinematics_cutoff_hz": s.kinematics_cutoff_hz,
            "force_step": d.force_step,
            "pose_step": d.pose_step,
            "trial_cost": cost.map(|(_, c)| c),
        });
        writeln!(out, "{json}")?;
        return Ok(());
    }
    writeln!(
        out,
        "feedback delay (signal path: conditioning, pose sample-and-hold, alignment), GRF filter {}, pose filter {}",
        cutoff(s.grf_cutoff_hz),
        cutoff(s.kinematics_cutoff_hz)
    )?;
    for (event, r) in [
        ("force step +20 %", d.force_step),
        ("pose step normal → medial thrust", d.pose_step),
    ] {
        writeln!(
            out,
            "{event:<34} medial {:7.1} N → {:7.1} N, half the change after {:5.1} ms (worst {:.1} ms)",
            r.before_n, r.after_n, r.delay_ms, r.worst_delay_ms
        )?;
    }
    if let Some((trial, c)) = cost {
        write_cost(&mut out, &trial.display().to_string(), &c)?;
    }
    Ok(())
}

fn cutoff(hz: f64) -> String {
    if hz == 0.0 {
        "off".to_string()
    } else {
        format!("{hz} Hz")
    }
}

fn write_cost(out: &mut impl Write, trial: &str, c: &ConditioningCost) -> std::io::Result<()> {
    writeln!(
        out,
        "\n{trial}: {} steps clean in both, live against zero-lag offline processing (GRF {REFERENCE_GRF_CUTOFF_HZ} Hz, poses {REFERENCE_POSE_CUTOFF_HZ} Hz, forwards and backwards)",
        c.steps
    )?;
    for (peak, p) in [
        ("first-peak medial force", c.peak1_medial),
        ("first-peak total force", c.peak1_total),
        ("second-peak medial force", c.peak2_medial),
        ("peak KAM", c.peak_kam),
    ] {
        writeln!(
            out,
            "{peak:<26} {:+6.2} % (steps {:+.2} to {:+.2} %)",
            p.mean_pct, p.min_pct, p.max_pct
        )?;
    }
    writeln!(
        out,
        "medial force lags the reference by {:.0} ms; RMS difference at that lag {:.1} N",
        c.lag_ms, c.residual_rms_n
    )
}
