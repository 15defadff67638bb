//! Proves the architecture invariant "the frame loop never allocates": a counting global
//! allocator wraps the pipeline over a few thousand warm frames of synthetic walking and the
//! count must be zero. Its own test binary, because a global allocator is process-wide.
//! The last test asks a running genud the same question over publisher restarts and a
//! subject change: its `hot_loop_allocations` must stay 0.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod util;

use std::time::Duration;

use genu_client::formats::stream::TrialSample;
use genu_client::offline::synthetic::{SyntheticConfig, SyntheticGait};
use genu_daemon::alloc_count::{self, CountingAllocator};
use genu_daemon::config::{Config, MusclePhysiology};
use genu_daemon::pipeline::{EmgFeed, Pipeline};
use genu_schemas::EmgFrame;

#[global_allocator]
static A: CountingAllocator = CountingAllocator;

/// Every `n`-th plate frame of the counted stretch is corrupted in one of the ways the
/// boundary and plausibility checks handle, and halfway the plate stream restarts with a new
/// seq base: none of those paths may allocate either.
fn corrupt(samples: &mut [TrialSample]) {
    let half = samples.len() / 2;
    for (i, s) in samples.iter_mut().enumerate() {
        match s {
            TrialSample::Plates(f) => {
                if i >= half {
                    f.seq -= 3_000;
                }
                match i % 701 {
                    0 => f.t_ns = u64::MAX,
                    1 => f.seq = u64::MAX,
                    2 => f.plates[0].force_n[2] = f64::NAN,
                    3 => f.plates[0].cop_m = [10.0, 10.0, 0.0],
                    _ => {}
                }
            }
            TrialSample::Kinematics(f) if i % 301 == 0 => f.segments[2].origin_m[0] = 1e9,
            TrialSample::Kinematics(_) => {}
        }
    }
}

#[test]
fn warm_frames_allocate_nothing() {
    count_allocations(false, MusclePhysiology::Ideal, false);
}

#[test]
fn bad_input_and_restarts_allocate_nothing() {
    count_allocations(true, MusclePhysiology::Ideal, false);
}

/// EMG-informed: `P/emg` frames through genud's `EmgFeed` (checks, held samples, the EMG
/// processing) and the QP's EMG terms.
#[test]
fn warm_frames_with_emg_frames_allocate_nothing() {
    count_allocations(false, MusclePhysiology::Ideal, true);
}

/// Force–length–velocity static optimisation: lengths, joint velocities and strengths per
/// frame, and rows rebuilt whenever q̇ changes.
#[test]
fn warm_frames_with_thelen2003_strengths_allocate_nothing() {
    count_allocations(false, MusclePhysiology::Thelen2003, false);
}

#[test]
fn bad_input_and_restarts_with_thelen2003_strengths_allocate_nothing() {
    count_allocations(true, MusclePhysiology::Thelen2003, false);
}

/// Two EMG channels at 2 kHz over `samples`' time span, in full `P/emg` frames.
fn emg_frames(samples: &[TrialSample]) -> Vec<EmgFrame> {
    let end_ns = samples.last().map_or(0, TrialSample::t_ns);
    let id = genu_schemas::emg::channels_id(&["gmed", "medgas"]);
    let mut frames = Vec::new();
    let mut frame = EmgFrame::starting(0, id, 2);
    for k in 0..=end_ns / 500_000 {
        let t = k as f64 * 5e-4;
        let burst = (2.0 * std::f64::consts::PI * 90.0 * t).sin();
        frame.push(k * 500_000, &[burst, 0.5 * burst]);
        if frame.is_full() {
            frames.push(frame);
            frame = EmgFrame::starting(frame.next_seq(), id, 2);
        }
    }
    frames
}

fn count_allocations(corrupted: bool, physiology: MusclePhysiology, emg: bool) {
    let samples: Vec<TrialSample> = SyntheticGait::new(SyntheticConfig {
        steps: Some(12),
        ..SyntheticConfig::default()
    })
    .collect();
    let mut cfg = Config::default();
    cfg.solver.muscle_physiology = physiology;
    let emg_frames = if emg {
        cfg.emg.leg = Some(genu_daemon::config::LegName::Left);
        cfg.emg.rate_hz = 2000.0;
        cfg.emg
            .muscles
            .insert("gmed".into(), vec!["gluteus_medius".into()]);
        cfg.emg
            .muscles
            .insert("medgas".into(), vec!["med_gas".into()]);
        emg_frames(&samples)
    } else {
        Vec::new()
    };
    let mut queue = emg_frames.iter();
    let mut feed = EmgFeed::new();
    let mut pipeline = Pipeline::new(&cfg).unwrap();
    let (warm, hot) = samples.split_at(samples.len() / 4);
    let mut hot = hot.to_vec();
    if corrupted {
        corrupt(&mut hot);
    }
    let mut run = |frames: &[TrialSample]| {
        let mut steps = 0;
        for s in frames {
            match s {
                TrialSample::Plates(f) => {
                    feed.feed_until(&mut pipeline, f.t_ns, |slot| {
                        queue.next().map(|e| *slot = *e).is_some()
                    });
                    let out = pipeline.process_plates(f);
                    steps += out.steps.iter().flatten().count();
                    std::hint::black_box(out);
                }
                TrialSample::Kinematics(f) => pipeline.push_kinematics(f),
            }
        }
        steps
    };
    run(warm);
    let before = alloc_count::genu_allocations();
    alloc_count::count_this_thread();
    let steps = run(&hot);
    alloc_count::stop_counting_this_thread();
    let allocations = alloc_count::genu_allocations() - before;
    assert!(hot.len() > 4000, "{}", hot.len());
    assert!(
        steps >= 6,
        "the counted stretch must include step events: {steps}"
    );
    if corrupted {
        let c = pipeline.counters();
        assert!(c.outliers > 0 && c.discontinuities > 0, "{c:?}");
    }
    if emg {
        let c = pipeline.counters();
        assert!(c.emg_in > 8000 && c.emg_rejected == 0, "{c:?}");
        assert_eq!(
            pipeline.emg_now().valid,
            0b11,
            "the EMG informed the last frame"
        );
    }
    assert_eq!(
        allocations,
        0,
        "the pipeline allocated {allocations} times in {} warm frames",
        hot.len()
    );
}

/// What force–length–velocity scaling adds to a frame: the lengths in the muscle
/// evaluation and each muscle's strength. Neither may allocate.
#[test]
fn muscle_lengths_and_strength_allocate_nothing() {
    use genu_daemon::muscles::{
        LegMuscles, MuscleModel, MuscleOutputs, QuadricepsLine, Scaling, physiology,
    };
    use genu_schemas::Leg;
    let model = MuscleModel::embedded().unwrap();
    let mut out = LegMuscles::default();
    let q = [0.2, 0.05, 0.0, -0.4, 0.1];
    let run = |out: &mut LegMuscles| {
        let mut total = 0.0;
        for leg in Leg::BOTH {
            model.evaluate_with_lengths(
                leg,
                &q,
                QuadricepsLine::PerMuscle,
                &Scaling::NONE,
                MuscleOutputs::ALL,
                out,
            );
            for (m, s) in model.muscles(leg).iter().zip(out.as_slice()) {
                let p = m.thelen2003.unwrap();
                let v = -s.moment_arms_m[3] * 2.0;
                total +=
                    physiology::strength(&p, s.max_isometric_force_n, s.musculotendon_length_m, v)
                        .active_n;
            }
        }
        total
    };
    run(&mut out);
    let before = alloc_count::genu_allocations();
    alloc_count::count_this_thread();
    let total = std::hint::black_box(run(&mut out));
    alloc_count::stop_counting_this_thread();
    let allocations = alloc_count::genu_allocations() - before;
    assert!(total > 0.0);
    assert_eq!(
        allocations, 0,
        "lengths and strength allocated {allocations} times"
    );
}

/// Three restarts of the plate and pose streams (seq back to 0, a new time base), then a new
/// session's pipeline taking over from the old one, as genud swaps one in for a new subject:
/// none of it may allocate once the pipelines are built.
#[test]
fn restarts_and_a_subject_change_allocate_nothing() {
    let samples: Vec<TrialSample> = SyntheticGait::new(SyntheticConfig {
        steps: Some(4),
        ..SyntheticConfig::default()
    })
    .collect();
    let cfg = Config::default();
    let mut pipeline = Pipeline::new(&cfg).unwrap();
    let mut next = Pipeline::new(&cfg).unwrap();
    // Each run starts its seqs afresh, as a restarted publisher does, on a clock that has
    // moved on by `base_ns`.
    let run = |pipeline: &mut Pipeline, base_ns: u64| {
        for s in &samples {
            match s {
                TrialSample::Plates(f) => {
                    let mut f = *f;
                    f.t_ns += base_ns;
                    std::hint::black_box(pipeline.process_plates(&f));
                }
                TrialSample::Kinematics(k) => {
                    let mut k = *k;
                    k.t_ns += base_ns;
                    pipeline.push_kinematics(&k);
                }
            }
        }
    };
    run(&mut pipeline, 0);
    let before = alloc_count::genu_allocations();
    alloc_count::count_this_thread();
    for round in 1..=3u64 {
        run(&mut pipeline, round * 60_000_000_000);
    }
    next.continue_from(&pipeline);
    run(&mut next, 4 * 60_000_000_000);
    alloc_count::stop_counting_this_thread();
    let allocations = alloc_count::genu_allocations() - before;
    let c = next.counters();
    assert!(
        c.discontinuities >= 6,
        "three restarts of both streams: {c:?}"
    );
    assert_eq!(allocations, 0, "restarts allocated {allocations} times");
}

/// genud's own count on a live domain: `hot_loop_allocations` stays 0 over four synthetic
/// replays (three publisher restarts after the warm-up) and a trial whose subject starts a
/// new session. iceoryx2's connection to each new publisher is made apart from the frame
/// path and counted in `ipc_allocations`.
#[test]
fn genud_allocates_nothing_over_publisher_restarts_and_a_subject_change() {
    let d = util::Domain::new("allocrestart");
    let genud = util::start_genud(&d, &[]);
    let long = Duration::from_secs(120);
    let mut counts = Vec::new();
    let mut session = serde_json::Value::Null;
    let trial = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/opensim-subject01/trial.toml"
    );
    for run in 0..5 {
        let args: &[&str] = if run < 4 {
            &["replay", "--synthetic", "--steps", "6", "--speed", "4"]
        } else {
            &["replay", trial, "--speed", "4"]
        };
        let out = d.genu_output(args, long);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let s = d.status();
        counts.push((
            s["hot_loop_allocations"]
                .as_u64()
                .expect("hot_loop_allocations"),
            s["ipc_allocations"].as_u64().expect("ipc_allocations"),
            s["frames_in"].as_u64().expect("frames_in"),
        ));
        session = s["subject_session_id"].clone();
    }
    eprintln!("(hot_loop_allocations, ipc_allocations, frames_in) after each run: {counts:?}");
    // Counting starts after genud's 2000-frame warm-up, within the first run.
    assert!(counts[0].2 > 2_000, "{counts:?}");
    assert_ne!(
        session, "0000000000000000",
        "the trial's subject never took over"
    );
    assert!(
        counts.iter().all(|c| c.0 == 0),
        "genud's hot loop allocated: {counts:?}"
    );
    genud.stop();
    d.assert_clean();
}
