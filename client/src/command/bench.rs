//! `genu bench qp`: the static-optimisation solvers on every stance frame of the bundled real
//! trial, all in one run so their ratios are fair on a noisy machine: warm active set (the hot
//! path), cold active set, a reused Clarabel solver (the fallback) and a fresh Clarabel solver
//! per frame; one leg's static optimisation as the pipeline runs it (muscles + QP + envelope);
//! and the whole frame (everything `Pipeline::process_plates` does) through the pipeline.
//!
//! The whole frame is timed over [`FRAME_PASSES`] identical passes of the trial (the pipeline
//! is deterministic, so each pass does the same work on each frame). `frame_p99_us` is the
//! first pass's; `frame_best_p99_us` takes each frame's fastest
//! pass first, which removes what the machine did to us (preemption, interrupts, a build on
//! the other core) and leaves what the frame costs. `--pace-us N` idles N µs before each
//! timed frame, as a live daemon idles between plate frames: caches and the core's power state
//! cool down in between, and each frame costs more (about twice, on the development VM).
//! `--pace-spin` idles by spinning instead, which keeps the core awake and to itself.
//! `--replay FILE` solves one dumped failing solve instead (`bench_replay`).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;

use genu_client::analysis::{self, Input};
use genu_client::emg_gains;
use genu_client::recording::Recording;
use genu_client::replay::TrialSample;
use genu_daemon::pipeline::Pipeline;
use genu_daemon::qp::clarabel::ClarabelQp;
use genu_daemon::qp::{ActiveSetSolver, QpStatus, Start};
use genu_daemon::static_opt::{OnsetWarmStart, StaticOptimisation};
use genu_schemas::Leg;

use crate::cli::BenchQpArgs;

/// Identical passes over the trial for the whole-frame timing.
const FRAME_PASSES: usize = 5;

struct Percentiles {
    median_us: f64,
    p99_us: f64,
}

fn percentiles(ns: &mut [u64]) -> Percentiles {
    ns.sort_unstable();
    let at = |q: f64| {
        if ns.is_empty() {
            0.0
        } else {
            ns[((ns.len() - 1) as f64 * q).round() as usize] as f64 / 1e3
        }
    };
    Percentiles {
        median_us: at(0.5),
        p99_us: at(0.99),
    }
}

fn trial_path(arg: &Option<PathBuf>) -> anyhow::Result<PathBuf> {
    match arg {
        Some(p) => Ok(p.clone()),
        None => crate::command::demo::bundled_trial(),
    }
}

pub fn run(args: BenchQpArgs) -> anyhow::Result<()> {
    if let Some(file) = &args.replay {
        return super::bench_replay::run(file, args.json);
    }
    let path = trial_path(&args.trial)?;
    let recording = Recording::load_from(&path, args.data_dir.as_deref())
        .with_context(|| format!("cannot load {}", path.display()))?;
    let loaded = super::LoadedConfig::from_arg(args.config.as_deref())?;
    let mut cfg = loaded.config.clone();
    recording.manifest.apply_to(&mut cfg);
    let samples = recording.samples();
    let model = cfg.load_muscle_model(
        &loaded.text,
        &loaded.origin,
        args.config.as_deref().and_then(|p| p.parent()),
    )?;
    // With the trial's EMG, the solves are EMG-informed, with the gains calibrated on it.
    let mut emg = Vec::new();
    if let Some((emg_cfg, samples_emg)) = analysis::emg_ready(&cfg, &model, &recording)? {
        let origin = recording.time_origin_s;
        let (_, gains, calibrated) =
            emg_gains::calibrate_and_run(&emg_cfg, &model, &samples, &samples_emg, origin)?;
        eprintln!(
            "bench qp: EMG-informed (EMG channels: {})",
            gains.labels.len()
        );
        (cfg, emg) = (calibrated, samples_emg);
    }
    let mut pipeline = Pipeline::with_model(&cfg, model.clone())?;
    let mut statics = StaticOptimisation::new(&cfg, model.clone())?;
    let geometry = *pipeline.contact_geometry();

    let mut warm = [ActiveSetSolver::new(), ActiveSetSolver::new()];
    // The same warm start across loadings as the pipeline's solver.
    let mut onset = [OnsetWarmStart::default(); 2];
    let mut cold = ActiveSetSolver::new();
    let mut reused: [Option<ClarabelQp>; 2] = [None, None];
    let (mut t_warm, mut t_cold, mut t_reused, mut t_fresh, mut t_leg) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut warm_iterations = 0u64;
    let mut max_diff = 0.0f64;
    let mut failures = 0u64;
    let mut envelope_approximate = 0u64;
    let never = &mut || false;
    for input in analysis::in_order(&samples, &emg) {
        match input {
            Input::Emg(e) => pipeline.push_emg(e),
            Input::Trial(TrialSample::Kinematics(k)) => pipeline.push_kinematics(k),
            Input::Trial(TrialSample::Plates(f)) => {
                pipeline.process_plates(f);
                for leg in Leg::BOTH {
                    let i = leg.index();
                    let Some(input) = pipeline.last_static_inputs()[i] else {
                        statics.leg_unloaded(leg);
                        onset[i].unloaded();
                        continue;
                    };
                    let start = Instant::now();
                    let solution = statics.solve_leg(leg, &input, &geometry, never);
                    t_leg.push(start.elapsed().as_nanos() as u64);
                    envelope_approximate += u64::from(solution.envelope_approximate);
                    let p = statics.problem(leg);

                    onset[i].prepare(&mut warm[i]);
                    let start = Instant::now();
                    let status = warm[i].solve(p, Start::Warm, never);
                    t_warm.push(start.elapsed().as_nanos() as u64);
                    onset[i].record(&warm[i], 0.0, status == QpStatus::Optimal);
                    warm_iterations += warm[i].iterations() as u64;
                    if status != QpStatus::Optimal {
                        failures += 1;
                        continue;
                    }
                    let start = Instant::now();
                    let _ = cold.solve(p, Start::Cold, never);
                    t_cold.push(start.elapsed().as_nanos() as u64);

                    if reused[i].is_none() {
                        reused[i] = ClarabelQp::new(p).ok();
                    }
                    if let Some(c) = reused[i].as_mut() {
                        let start = Instant::now();
                        let status = c.solve(p, never);
                        t_reused.push(start.elapsed().as_nanos() as u64);
                        if matches!(status, Ok(QpStatus::Optimal)) {
                            for (a, b) in warm[i].x()[..p.n()].iter().zip(c.x()) {
                                max_diff = max_diff.max((a - b).abs());
                            }
                        }
                    }
                    let start = Instant::now();
                    if let Ok(mut fresh) = ClarabelQp::new(p) {
                        let _ = fresh.solve(p, never);
                    }
                    t_fresh.push(start.elapsed().as_nanos() as u64);
                }
            }
        }
    }
    // The whole frame, with nothing else between frames (the solver loop above would evict
    // the pipeline's data from the caches before every frame).
    let mut t_frame: Vec<u64> = Vec::new();
    let mut t_frame_best: Vec<u64> = Vec::new();
    let pace = args.pace_us.map(std::time::Duration::from_micros);
    for pass in 0..FRAME_PASSES {
        let mut pipeline = Pipeline::with_model(&cfg, model.clone())?;
        let mut k = 0;
        for input in analysis::in_order(&samples, &emg) {
            match input {
                Input::Emg(e) => pipeline.push_emg(e),
                Input::Trial(TrialSample::Kinematics(f)) => pipeline.push_kinematics(f),
                Input::Trial(TrialSample::Plates(f)) => {
                    match pace {
                        Some(idle) if args.pace_spin => spin_for(idle),
                        Some(idle) => std::thread::sleep(idle),
                        None => {}
                    }
                    let start = Instant::now();
                    let out = pipeline.process_plates(f);
                    let ns = start.elapsed().as_nanos() as u64;
                    std::hint::black_box(out);
                    if pass == 0 {
                        t_frame.push(ns);
                        t_frame_best.push(ns);
                    } else if let Some(best) = t_frame_best.get_mut(k) {
                        *best = (*best).min(ns);
                    }
                    k += 1;
                }
            }
        }
    }
    let frames = t_warm.len();
    let w = percentiles(&mut t_warm);
    let c = percentiles(&mut t_cold);
    let r = percentiles(&mut t_reused);
    let f = percentiles(&mut t_fresh);
    let whole = percentiles(&mut t_frame);
    let whole_best = percentiles(&mut t_frame_best);
    let leg = percentiles(&mut t_leg);
    let approximate_fraction = envelope_approximate as f64 / t_leg.len().max(1) as f64;
    let report = serde_json::json!({
        "trial": recording.manifest.trial.name,
        "emg_channels": if emg.is_empty() { 0 } else { cfg.emg.muscles.len() },
        "frames": frames,
        "warm_median_us": w.median_us,
        "warm_p99_us": w.p99_us,
        "warm_mean_iterations": warm_iterations as f64 / frames.max(1) as f64,
        "cold_median_us": c.median_us,
        "cold_p99_us": c.p99_us,
        "clarabel_median_us": r.median_us,
        "clarabel_p99_us": r.p99_us,
        "clarabel_fresh_median_us": f.median_us,
        "clarabel_fresh_p99_us": f.p99_us,
        "clarabel_over_warm_median": if w.median_us > 0.0 { r.median_us / w.median_us } else { 0.0 },
        "static_opt_leg_median_us": leg.median_us,
        "static_opt_leg_p99_us": leg.p99_us,
        "envelope_approximate_fraction": approximate_fraction,
        "frame_median_us": whole.median_us,
        "frame_p99_us": whole.p99_us,
        "frame_best_median_us": whole_best.median_us,
        "frame_best_p99_us": whole_best.p99_us,
        "frame_pace_us": args.pace_us.unwrap_or(0),
        "frame_pace_spin": args.pace_spin,
        "max_abs_diff_vs_clarabel": max_diff,
        "warm_failures": failures,
        "optimised_build": !cfg!(debug_assertions),
    });
    if args.json {
        println!("{report}");
    } else {
        println!(
            "bench qp on {} ({frames} leg-frames in stance{}):",
            recording.manifest.trial.name,
            if cfg!(debug_assertions) {
                "; DEBUG BUILD: use --release for numbers"
            } else {
                ""
            }
        );
        println!(
            "  warm active set      median {:8.2} µs  p99 {:8.2} µs",
            w.median_us, w.p99_us
        );
        println!(
            "  cold active set      median {:8.2} µs  p99 {:8.2} µs",
            c.median_us, c.p99_us
        );
        println!(
            "  Clarabel (reused)    median {:8.2} µs  p99 {:8.2} µs",
            r.median_us, r.p99_us
        );
        println!(
            "  Clarabel (fresh)     median {:8.2} µs  p99 {:8.2} µs",
            f.median_us, f.p99_us
        );
        println!(
            "  static opt, one leg  median {:8.2} µs  p99 {:8.2} µs  (muscles + QP + envelope; envelope approximate on {:.1} %)",
            leg.median_us,
            leg.p99_us,
            100.0 * approximate_fraction
        );
        println!(
            "  whole frame          median {:8.2} µs  p99 {:8.2} µs",
            whole.median_us, whole.p99_us
        );
        println!(
            "  whole frame, best of {FRAME_PASSES} median {:8.2} µs  p99 {:8.2} µs",
            whole_best.median_us, whole_best.p99_us
        );
        println!(
            "  Clarabel/warm median ratio {:.0}×; max |Δa| vs Clarabel {:.2e}; warm failures {failures}",
            r.median_us / w.median_us.max(1e-9),
            max_diff
        );
    }
    Ok(())
}

/// Busy-waits for `idle` on the monotonic clock.
fn spin_for(idle: std::time::Duration) {
    let start = Instant::now();
    while start.elapsed() < idle {
        std::hint::spin_loop();
    }
}
