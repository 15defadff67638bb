//! `genu bench delay`: the feedback delay of a configuration's conditioning
//! (`genu_client::delay`), as a table or one JSON object.

use std::io::Write;

use anyhow::Context;

use genu_client::delay;
use genu_daemon::config::Config;

use crate::cli::BenchDelayArgs;

pub fn run(args: BenchDelayArgs) -> anyhow::Result<()> {
    let cfg = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            Config::from_toml(&text, &path.display().to_string())?
        }
        None => Config::default(),
    };
    let d = delay::measure(&cfg)?;
    let s = &cfg.signals;
    let mut out = std::io::stdout().lock();
    if args.json {
        let json = serde_json::json!({
            "grf_cutoff_hz": s.grf_cutoff_hz,
            "kinematics_cutoff_hz": s.kinematics_cutoff_hz,
            "force_step": d.force_step,
            "pose_step": d.pose_step,
        });
        writeln!(out, "{json}")?;
        return Ok(());
    }
    writeln!(
        out,
        "feedback delay (signal path: conditioning, pose sample-and-hold, alignment), GRF filter {} Hz, pose filter {} Hz",
        s.grf_cutoff_hz, s.kinematics_cutoff_hz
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
    Ok(())
}
