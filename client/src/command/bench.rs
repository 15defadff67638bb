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

use genu_client::formats::stream::TrialSample;
use genu_client::formats::stream::{self, Input};
use genu_client::offline::analyze;
use genu_client::offline::emg_gains;
use genu_client::offline::recording::Recording;
use genu_daemon::config::Config;
use genu_daemon::emg::EmgSample;
use genu_daemon::muscles::MuscleModel;
use genu_daemon::pipeline::Pipeline;
use genu_daemon::qp::clarabel::ClarabelQp;
use genu_daemon::qp::{ActiveSetSolver, QpProblem, QpStatus, Start};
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
    let (recording, cfg, model, samples, emg) = load(&args)?;
    let mut solvers = time_solvers(&cfg, &model, &samples, &emg)?;
    let (mut t_frame, mut t_frame_best) = time_frames(&args, &cfg, &model, &samples, &emg)?;
    let t = &mut solvers;
    let frames = t.warm.len();
    let w = percentiles(&mut t.warm);
    let c = percentiles(&mut t.cold);
    let r = percentiles(&mut t.reused);
    let f = percentiles(&mut t.fresh);
    let whole = percentiles(&mut t_frame);
    let whole_best = percentiles(&mut t_frame_best);
    let leg = percentiles(&mut t.leg);
    let (warm_iterations, max_diff, failures) = (t.warm_iterations, t.max_diff, t.failures);
    let approximate_fraction = t.envelope_approximate as f64 / t.leg.len().max(1) as f64;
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
        return Ok(());
    }
    let name = &recording.manifest.trial.name;
    print_text(
        name,
        frames,
        [&w, &c, &r, &f, &leg, &whole, &whole_best],
        approximate_fraction,
        max_diff,
        failures,
    );
    Ok(())
}

/// The trial, the configuration (with the trial's manifest, and EMG-informed with the gains
/// calibrated on the trial when it has EMG), the muscle model, the samples and the EMG.
#[allow(
    clippy::type_complexity,
    reason = "the bench's five inputs, named at the one call"
)]
fn load(
    args: &BenchQpArgs,
) -> anyhow::Result<(
    Recording,
    Config,
    MuscleModel,
    Vec<TrialSample>,
    Vec<EmgSample>,
)> {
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
    if let Some((emg_cfg, samples_emg)) = analyze::emg_ready(&cfg, &model, &recording)? {
        let origin = recording.time_origin_s;
        let (_, gains, calibrated) =
            emg_gains::calibrate_and_run(&emg_cfg, &model, &samples, &samples_emg, origin)?;
        eprintln!(
            "bench qp: EMG-informed (EMG channels: {})",
            gains.labels.len()
        );
        (cfg, emg) = (calibrated, samples_emg);
    }
    Ok((recording, cfg, model, samples, emg))
}

/// Each solver's times per leg-frame in stance, ns, and what the runs found.
#[derive(Default)]
struct SolverTimes {
    warm: Vec<u64>,
    cold: Vec<u64>,
    reused: Vec<u64>,
    fresh: Vec<u64>,
    leg: Vec<u64>,
    warm_iterations: u64,
    max_diff: f64,
    failures: u64,
    envelope_approximate: u64,
}

/// The solvers, one after the other on every loaded leg of every plate frame.
fn time_solvers(
    cfg: &Config,
    model: &MuscleModel,
    samples: &[TrialSample],
    emg: &[EmgSample],
) -> anyhow::Result<SolverTimes> {
    let mut pipeline = Pipeline::with_model(cfg, model.clone())?;
    let mut statics = StaticOptimisation::new(cfg, model.clone())?;
    let geometry = *pipeline.contact_geometry();
    let mut solvers = Solvers {
        warm: [ActiveSetSolver::new(), ActiveSetSolver::new()],
        // The same warm start across loadings as the pipeline's solver.
        onset: [OnsetWarmStart::default(); 2],
        cold: ActiveSetSolver::new(),
        reused: [None, None],
    };
    let mut t = SolverTimes::default();
    let never = &mut || false;
    for input in stream::in_order(samples, emg) {
        match input {
            Input::Emg(e) => pipeline.push_emg(e),
            Input::Trial(TrialSample::Kinematics(k)) => pipeline.push_kinematics(k),
            Input::Trial(TrialSample::Plates(f)) => {
                pipeline.process_plates(f);
                for leg in Leg::BOTH {
                    let i = leg.index();
                    let Some(input) = pipeline.last_static_inputs()[i] else {
                        statics.leg_unloaded(leg);
                        solvers.onset[i].unloaded();
                        continue;
                    };
                    let start = Instant::now();
                    let solution = statics.solve_leg(leg, &input, &geometry, never);
                    t.leg.push(start.elapsed().as_nanos() as u64);
                    t.envelope_approximate += u64::from(solution.envelope_approximate);
                    solvers.time_leg(i, statics.problem(leg), &mut t);
                }
            }
        }
    }
    Ok(t)
}

/// The solvers compared, each leg's own where they keep state between frames.
struct Solvers {
    warm: [ActiveSetSolver; 2],
    onset: [OnsetWarmStart; 2],
    cold: ActiveSetSolver,
    reused: [Option<ClarabelQp>; 2],
}

impl Solvers {
    /// Times leg `i`'s problem `p` warm, cold, on its reused Clarabel solver and on a fresh
    /// one, into `t`.
    fn time_leg(&mut self, i: usize, p: &QpProblem, t: &mut SolverTimes) {
        let never = &mut || false;
        let (warm, onset, cold, reused) = (
            &mut self.warm,
            &mut self.onset,
            &mut self.cold,
            &mut self.reused,
        );
        onset[i].prepare(&mut warm[i]);
        let start = Instant::now();
        let status = warm[i].solve(p, Start::Warm, never);
        t.warm.push(start.elapsed().as_nanos() as u64);
        onset[i].record(&warm[i], 0.0, status == QpStatus::Optimal);
        t.warm_iterations += warm[i].iterations() as u64;
        if status != QpStatus::Optimal {
            t.failures += 1;
            return;
        }
        let start = Instant::now();
        let _ = cold.solve(p, Start::Cold, never);
        t.cold.push(start.elapsed().as_nanos() as u64);

        if reused[i].is_none() {
            reused[i] = ClarabelQp::new(p).ok();
        }
        if let Some(c) = reused[i].as_mut() {
            let start = Instant::now();
            let status = c.solve(p, never);
            t.reused.push(start.elapsed().as_nanos() as u64);
            if matches!(status, Ok(QpStatus::Optimal)) {
                for (a, b) in warm[i].x()[..p.n()].iter().zip(c.x()) {
                    t.max_diff = t.max_diff.max((a - b).abs());
                }
            }
        }
        let start = Instant::now();
        if let Ok(mut fresh) = ClarabelQp::new(p) {
            let _ = fresh.solve(p, never);
        }
        t.fresh.push(start.elapsed().as_nanos() as u64);
    }
}

/// The whole frame over [`FRAME_PASSES`] passes: the first pass's times and each frame's
/// fastest, ns.
fn time_frames(
    args: &BenchQpArgs,
    cfg: &Config,
    model: &MuscleModel,
    samples: &[TrialSample],
    emg: &[EmgSample],
) -> anyhow::Result<(Vec<u64>, Vec<u64>)> {
    // The whole frame, with nothing else between frames (the solver loop above would evict
    // the pipeline's data from the caches before every frame).
    let mut t_frame: Vec<u64> = Vec::new();
    let mut t_frame_best: Vec<u64> = Vec::new();
    let pace = args.pace_us.map(std::time::Duration::from_micros);
    for pass in 0..FRAME_PASSES {
        let mut pipeline = Pipeline::with_model(cfg, model.clone())?;
        let mut k = 0;
        for input in stream::in_order(samples, emg) {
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
    Ok((t_frame, t_frame_best))
}

/// The human-readable table: warm, cold, reused Clarabel, fresh Clarabel, one leg's static
/// optimisation, the whole frame and its best of the passes.
fn print_text(
    name: &str,
    frames: usize,
    [w, c, r, f, leg, whole, whole_best]: [&Percentiles; 7],
    approximate_fraction: f64,
    max_diff: f64,
    failures: u64,
) {
    println!(
        "bench qp on {} ({frames} leg-frames in stance{}):",
        name,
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

/// Busy-waits for `idle` on the monotonic clock.
fn spin_for(idle: std::time::Duration) {
    let start = Instant::now();
    while start.elapsed() < idle {
        std::hint::spin_loop();
    }
}
