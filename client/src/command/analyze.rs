//! `genu analyze TRIAL.toml --out DIR`: the live pipeline, offline, on a recording.

use std::fs::File;
use std::io::{BufWriter, Write};

use anyhow::Context;

use genu_client::formats::trial::mot::write_sto;
use genu_client::offline::emg_gains::EmgGains;
use genu_schemas::{Leg, flags};

use crate::cli::AnalyzeArgs;

pub fn run(args: AnalyzeArgs) -> anyhow::Result<()> {
    let trial = super::OfflineTrial::load(
        "analyze",
        args.config.as_deref(),
        &args.trial,
        args.data_dir.as_deref(),
    )?;
    let result = trial.analyze("analyze")?;
    let (cfg, recording) = (trial.config, trial.recording);

    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let header = vec![
        ("genu", format!("analyze {}", env!("CARGO_PKG_VERSION"))),
        ("trial", recording.manifest.trial.name.clone()),
        ("manifest", args.trial.display().to_string()),
        ("config_hash", format!("{:016x}", cfg.hash())),
        ("body_weight_n", format!("{:.2}", cfg.body_weight_n())),
        ("height_m", format!("{:.3}", cfg.subject.height_m)),
        ("t_s", "the recording's own time axis, s".to_string()),
    ];
    let create = |name: &str| -> anyhow::Result<BufWriter<File>> {
        let path = args.out.join(name);
        let f = File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
        Ok(BufWriter::new(f))
    };
    let mut w = create("frames.csv")?;
    result.write_frames_csv(&mut w, &header)?;
    w.flush()?;
    let mut w = create("steps.csv")?;
    result.write_steps_csv(&mut w, &header)?;
    w.flush()?;
    let mut w = create("frames.sto")?;
    write_sto(&mut w, &result.sto_table())?;
    w.flush()?;

    let bw = cfg.body_weight_n();
    eprintln!(
        "analyze: {} frames, {} steps -> {}",
        result.frames.len(),
        result.steps.len(),
        args.out.display()
    );
    for leg in &result.legs {
        let why = result.no_step_reason(*leg);
        if !why.is_empty() {
            eprintln!("analyze: no step of the {} leg: {why}", leg.name());
        }
    }
    for s in &result.steps {
        let leg = Leg::from_index(s.leg).map_or("?", Leg::name);
        eprintln!(
            "  {leg:>5} step {}: {:.3}–{:.3} s, medial peak1 {:.0} N ({:.2} BW), peak2 {:.0} N ({:.2} BW), KAM {:.1} N·m [{}]",
            s.step_index,
            result.time_s(s.t_heel_strike_ns),
            result.time_s(s.t_toe_off_ns),
            s.peak1_medial_n,
            s.peak1_medial_n / bw,
            s.peak2_medial_n,
            s.peak2_medial_n / bw,
            s.peak_kam_nm,
            flags::describe(s.quality)
        );
    }
    Ok(())
}

/// The EMG calibration's result on stderr, with the `[emg.maximum_v]` lines genud takes to use
/// the same normalisation live.
pub fn print_emg_gains(verb: &str, g: &EmgGains) {
    let state = if g.converged {
        "converged"
    } else {
        "not converged"
    };
    eprintln!(
        "{verb}: EMG gains calibrated on the trial in {} rounds ({state}); for genud's config:",
        g.rounds
    );
    eprintln!(
        "[emg.maximum_v]   # envelope of full activation, V (activation at the trial's peak)"
    );
    for ((label, maximum), gain) in g.maximum_v().zip(&g.gain) {
        eprintln!("{label} = {maximum:.6e}   # {gain:.3}");
    }
}
