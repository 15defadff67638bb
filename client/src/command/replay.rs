//! `genu replay --synthetic`: publishes generated treadmill walking into genud.

use std::io::IsTerminal;
use std::path::Path;

use anyhow::{Context, bail};

use genu_client::formats::stream::{Looped, ReplayItem, TrialSample};
use genu_client::live::replay::{self, ReplayPorts, ReplayStats};
use genu_client::offline::recording::Recording;
use genu_client::offline::synthetic::{SyntheticConfig, SyntheticGait};
use genu_schemas::ports::{IpcError, Session};

use crate::cli::{ReplayArgs, SyntheticArgs};

/// Resolves the synthetic options.
pub fn synthetic_config(a: &SyntheticArgs) -> anyhow::Result<SyntheticConfig> {
    let checks = [
        ("--mass-kg", a.mass_kg, 20.0, 250.0),
        ("--height-m", a.height_m, 1.0, 2.3),
        ("--plate-rate-hz", a.plate_rate_hz, 100.0, 20_000.0),
        ("--kinematics-rate-hz", a.kinematics_rate_hz, 10.0, 1_000.0),
    ];
    for (name, v, lo, hi) in checks {
        if !(v.is_finite() && (lo..=hi).contains(&v)) {
            bail!("{name} must be within {lo}–{hi}, got {v}");
        }
    }
    Ok(SyntheticConfig {
        seed: a.seed,
        body_mass_kg: a.mass_kg,
        height_m: a.height_m,
        plate_rate_hz: a.plate_rate_hz,
        kinematics_rate_hz: a.kinematics_rate_hz,
        heading_rad: a.heading_deg.to_radians(),
        medial_thrust: a.medial_thrust,
        medial_thrust_after: a.thrust_after,
        steps: a.steps,
        ..SyntheticConfig::default()
    })
}

/// The synthetic trial as replay samples.
pub fn synthetic_trial(cfg: SyntheticConfig) -> impl Iterator<Item = TrialSample> {
    SyntheticGait::new(cfg)
}

/// A progress line: trial time, and a bar when the trial's length is known.
fn progress_line(s: &ReplayStats, t_s: f64, duration_s: Option<f64>) -> String {
    let bar = match duration_s {
        Some(d) if d > 0.0 => {
            let loops = (t_s / d).floor();
            let frac = (t_s / d - loops).clamp(0.0, 1.0);
            let filled = (frac * 30.0).round() as usize;
            format!(
                " [{}{}] {:3.0} %{}",
                "#".repeat(filled),
                "-".repeat(30 - filled),
                frac * 100.0,
                if loops >= 1.0 {
                    format!(" (loop {})", loops as u64 + 1)
                } else {
                    String::new()
                }
            )
        }
        _ => String::new(),
    };
    format!("\rreplay: {t_s:7.1} s{bar}, {}", sent(s))
}

pub fn run(args: ReplayArgs) -> anyhow::Result<()> {
    if args.speed.is_nan() || args.speed <= 0.0 {
        bail!(
            "--speed must be > 0 (use inf for as fast as possible), got {}",
            args.speed
        );
    }
    let session = Session::open(&args.prefix, "genu-replay")?;
    let show_progress = std::io::stderr().is_terminal();
    let result = match (&args.trial, args.synthetic.synthetic) {
        (Some(_), true) => bail!("give either a trial manifest or --synthetic, not both"),
        (None, false) => bail!("nothing to replay: give a TRIAL.toml or --synthetic"),
        (None, true) if args.markers => {
            bail!("--markers needs a trial manifest: the synthetic gait has poses, not markers")
        }
        (Some(path), false) => replay_recording(&session, path, &args, show_progress)?,
        (None, true) => {
            let ports = ReplayPorts::open(&session)?;
            let cfg = synthetic_config(&args.synthetic)?;
            let progress = |s: &ReplayStats, t_s: f64| {
                if show_progress {
                    eprint!("{}", progress_line(s, t_s, None));
                }
            };
            replay_trial(&session, &ports, || synthetic_trial(cfg), &args, progress)
        }
    };
    if show_progress {
        eprintln!();
    }
    report(result)
}

/// A trial manifest's recording, announced on P/subject and replayed, with its EMG and, with
/// `--markers`, as raw markers under their layout.
fn replay_recording(
    session: &Session,
    path: &Path,
    args: &ReplayArgs,
    show_progress: bool,
) -> anyhow::Result<Result<ReplayStats, IpcError>> {
    let recording = Recording::load(path)?;
    for note in &recording.notes {
        eprintln!("replay: {note}");
    }
    eprintln!(
        "replay: {} ({} kg, {} m), announced on P/subject",
        recording.manifest.trial.name,
        recording.manifest.subject.mass_kg,
        recording.manifest.subject.height_m
    );
    // Held until the replay ends: a genud that starts later still learns the subject.
    let announcement = genu_client::live::announce::announce(
        session,
        &recording.manifest.subject_settings(),
        &path.display().to_string(),
    )?;
    eprintln!(
        "replay: {}",
        genu_client::live::announce::uptake_line(&announcement)
    );
    let duration_s = recording
        .forces
        .time_s
        .last()
        .zip(recording.markers.time_s.last())
        .map(|(a, b)| a.max(*b) - recording.time_origin_s);
    let progress = |s: &ReplayStats, t_s: f64| {
        if show_progress {
            eprint!("{}", progress_line(s, t_s, duration_s));
        }
    };
    let emg = recording.emg_samples();
    let with_emg = |ports: ReplayPorts| match &recording.emg {
        Some(e) => {
            eprintln!(
                "replay: EMG at {} Hz on P/emg, channels {}",
                e.rate_hz,
                e.labels.join(", ")
            );
            ports.with_emg(session, &e.labels)
        }
        None => Ok(ports),
    };
    Ok(if args.markers {
        let layout = recording
            .marker_layout()
            .with_context(|| format!("{}: its markers", path.display()))?;
        let ports = with_emg(ReplayPorts::open_with_markers(session, layout)?)?;
        let trial = || replay::with_emg(recording.marker_samples(layout), &emg);
        replay_trial(session, &ports, trial, args, progress)
    } else {
        let ports = with_emg(ReplayPorts::open(session)?)?;
        let samples = recording.samples();
        let trial = || replay::with_emg(samples.iter().copied().map(ReplayItem::from), &emg);
        replay_trial(session, &ports, trial, args, progress)
    })
}

/// The replay's last line: what was sent, or that it was interrupted.
fn report(result: Result<ReplayStats, IpcError>) -> anyhow::Result<()> {
    match result {
        Ok(s) => {
            if s.interrupted {
                eprintln!("replay: interrupted");
            }
            eprintln!(
                "replay: sent {} (max lateness {:.2} ms)",
                sent(&s),
                s.max_late_ns as f64 * 1e-6
            );
            Ok(())
        }
        Err(IpcError::Interrupted) => {
            eprintln!("replay: interrupted");
            Ok(())
        }
        Err(e) => Err(e.into()),
    }
}

/// Replays the trial `make` produces, once, or with `--loop` again and again.
fn replay_trial<S: Into<ReplayItem>, I: Iterator<Item = S>>(
    session: &Session,
    ports: &ReplayPorts,
    mut make: impl FnMut() -> I,
    args: &ReplayArgs,
    progress: impl FnMut(&ReplayStats, f64),
) -> Result<ReplayStats, IpcError> {
    if args.repeat {
        replay::replay(session, ports, Looped::new(make), args.speed, progress)
    } else {
        replay::replay(session, ports, make(), args.speed, progress)
    }
}

/// "N plate frames and M kinematics (or marker) frames", and the EMG when there is any.
fn sent(s: &ReplayStats) -> String {
    let frames = if s.markers_sent > 0 {
        format!(
            "{} plate frames and {} marker frames",
            s.plates_sent, s.markers_sent
        )
    } else {
        format!(
            "{} plate frames and {} kinematics frames",
            s.plates_sent, s.kinematics_sent
        )
    };
    if s.emg_frames_sent == 0 {
        return frames;
    }
    format!(
        "{frames}, {} EMG samples in {} P/emg frames",
        s.emg_samples_sent, s.emg_frames_sent
    )
}
