//! End-to-end tests: real `genud`, `genu replay` and `genu record` processes talking over
//! real iceoryx2 shared memory, each test in its own domain prefix (safe in parallel).
//! Tests never assert a maximum runtime; the watchdogs only stop hung children.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod trials;
mod util;

use std::time::{Duration, Instant};

use genu_schemas::ports::Session;
use genu_schemas::{KneeLoadFrame, flags};

use util::{
    Csv, Domain, TempDir, p99_of_three_windows, plates_sent, record_in, start_genud, within_noise,
};

const LONG: Duration = Duration::from_secs(120);

/// One complete synthetic trial through genud: (plates sent, frames.csv, steps.csv).
fn run_synthetic(d: &Domain, tmp: &TempDir, replay_args: &[&str]) -> (u64, Csv, Csv) {
    let (recorder, frames, steps) = record_in(d, tmp, "2");
    let mut args = vec!["replay", "--synthetic", "--speed", "4"];
    args.extend_from_slice(replay_args);
    let out = d.genu_output(&args, LONG);
    assert!(
        out.status.success(),
        "replay failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let sent = plates_sent(&out.stderr);
    let rec = recorder.wait_output(LONG);
    assert!(
        rec.status.success(),
        "record failed: {}",
        String::from_utf8_lossy(&rec.stderr)
    );
    (sent, Csv::read(&frames), Csv::read(&steps))
}

#[test]
fn every_input_seq_yields_exactly_one_output_frame() {
    let d = Domain::new("seq");
    let tmp = TempDir::new("seq");
    // An unoptimised test build on a busy CI machine can overrun the 100 µs budget and fall
    // back; this test is about continuity and muscle-based output, so give it room.
    let config = tmp.path("genu.toml");
    std::fs::write(&config, "[solver]\nbudget_us = 1000000\n").unwrap();
    let genud = start_genud(&d, &["--config", config.to_str().unwrap()]);
    let (sent, frames, _) = run_synthetic(&d, &tmp, &["--steps", "8", "--seed", "3"]);
    assert!(sent > 3000, "{sent}");
    // Two rows (right, left) per frame; each seq exactly once per leg, none missing.
    let seqs = frames.u64s("seq");
    assert_eq!(seqs.len() as u64, 2 * sent);
    let legs = frames.col("leg");
    for leg in ["right", "left"] {
        let mine: Vec<u64> = frames
            .rows
            .iter()
            .zip(&seqs)
            .filter(|(r, _)| r[legs] == leg)
            .map(|(_, s)| *s)
            .collect();
        assert_eq!(mine, (0..sent).collect::<Vec<_>>(), "{leg}");
    }
    // Contact forces are muscle-based: no frame falls back to the no-muscle estimator, and no
    // solve left the warm path.
    let quality = frames.u64s("quality");
    assert!(quality.iter().all(|q| *q as u32 & flags::NO_MUSCLES == 0));
    let status = d.status_until(Duration::from_secs(10), |s| {
        s["frames_in"].as_u64() == Some(sent)
    });
    assert_eq!(status["frames_out"].as_u64(), Some(sent), "{status}");
    assert_eq!(status["gaps"].as_u64(), Some(0), "{status}");
    assert_eq!(status["hot_loop_allocations"].as_u64(), Some(0), "{status}");
    assert_eq!(status["fallbacks"].as_u64(), Some(0), "{status}");
    // SIGTERM is a clean stop, and the last process of the prefix leaves nothing behind.
    genud.stop();
    d.assert_clean();
}

#[test]
fn step_event_count_equals_the_generated_stance_count() {
    let d = Domain::new("steps");
    let tmp = TempDir::new("steps");
    let genud = start_genud(&d, &[]);
    let (_, _, steps) = run_synthetic(&d, &tmp, &["--steps", "12", "--seed", "5"]);
    assert_eq!(steps.rows.len(), 12, "{:?}", steps.rows);
    let legs: Vec<&str> = steps.rows.iter().map(|r| r[0].as_str()).collect();
    assert_eq!(legs.iter().filter(|l| **l == "right").count(), 6);
    // Alternating legs, and physiological first peaks for a 75 kg subject.
    assert!(legs.windows(2).all(|w| w[0] != w[1]), "{legs:?}");
    for p in steps.f64s("peak1_medial_n") {
        assert!((500.0..3000.0).contains(&p), "{p}");
    }
    genud.stop();
    d.assert_clean();
}

#[test]
fn medial_thrust_lowers_the_first_peak_medial_force() {
    let mean_peak = |thrust: bool| {
        let d = Domain::new(if thrust { "thrust" } else { "normal" });
        let tmp = TempDir::new("thrust");
        let genud = start_genud(&d, &[]);
        let mut args = vec!["--steps", "10", "--seed", "9"];
        if thrust {
            args.push("--medial-thrust");
        }
        let (_, _, steps) = run_synthetic(&d, &tmp, &args);
        genud.stop();
        d.assert_clean();
        assert_eq!(steps.rows.len(), 10);
        let p = steps.f64s("peak1_medial_n");
        let kam = steps.f64s("peak_kam_nm");
        (
            p.iter().sum::<f64>() / p.len() as f64,
            kam.iter().sum::<f64>() / kam.len() as f64,
        )
    };
    let (normal, kam_normal) = mean_peak(false);
    let (thrust, kam_thrust) = mean_peak(true);
    assert!(
        thrust < 0.95 * normal,
        "thrust {thrust:.0} N vs normal {normal:.0} N"
    );
    let kam_drop = 1.0 - kam_thrust / kam_normal;
    assert!(
        (0.2..=0.4).contains(&kam_drop),
        "KAM drop {:.1} %",
        100.0 * kam_drop
    );
}

#[test]
fn killed_publisher_is_picked_up_again_after_restart() {
    let d = Domain::new("restart");
    let tmp = TempDir::new("restart");
    let mut genud = start_genud(&d, &[]);
    let (recorder, frames, steps) = record_in(&d, &tmp, "3");

    let first = d.genu(&["replay", "--synthetic", "--seed", "1"]);
    let before = d.status_until(Duration::from_secs(20), |s| {
        s["frames_in"].as_u64() > Some(1500)
    });
    first.signal(libc::SIGKILL);
    drop(first);
    std::thread::sleep(Duration::from_millis(800));
    assert!(genud.is_running(), "genud died with its publisher");

    let second = d.genu_output(
        &[
            "replay",
            "--synthetic",
            "--steps",
            "6",
            "--seed",
            "2",
            "--speed",
            "2",
        ],
        LONG,
    );
    assert!(
        second.status.success(),
        "{}",
        String::from_utf8_lossy(&second.stderr)
    );
    let second_sent = plates_sent(&second.stderr);
    assert!(genud.is_running());
    let after = d.status_until(Duration::from_secs(20), |s| {
        s["frames_in"].as_u64() == s["frames_out"].as_u64()
            && s["frames_in"].as_u64().unwrap()
                >= before["frames_in"].as_u64().unwrap() + second_sent
    });
    let rec = recorder.wait_output(LONG);
    assert!(rec.status.success());
    let csv = Csv::read(&frames);
    let seqs: Vec<u64> = csv.u64s("seq").into_iter().step_by(2).collect();
    // The restart shows as seq going back to 0 once, flagged, and then the whole second run.
    let restarts: Vec<usize> = (1..seqs.len()).filter(|&i| seqs[i] < seqs[i - 1]).collect();
    assert_eq!(restarts.len(), 1, "{restarts:?}");
    let tail = &seqs[restarts[0]..];
    assert_eq!(tail, (0..second_sent).collect::<Vec<_>>().as_slice());
    let q = csv.u64s("quality");
    // The new publisher's first frame is off the old course (rejected), its second restarts it.
    let first_new = q[2 * restarts[0]] as u32;
    assert_ne!(first_new & flags::STREAM_OUTLIER, 0);
    assert_ne!(first_new & flags::DUPLICATE_SEQ, 0);
    assert_ne!(q[2 * restarts[0] + 2] as u32 & flags::STREAM_RESTART, 0);
    let steps = Csv::read(&steps);
    assert!(steps.rows.len() >= 6, "steps after the restart");
    assert_no_step_spans_a_discontinuity(&steps);
    assert_eq!(after["gaps"].as_u64(), Some(0));
    assert_eq!(after["discontinuities"].as_u64(), Some(2), "{after}");
    // The killed replay's files went with a dead-node cleanup (genud's housekeeping or the
    // second replay's node creation); the clean exits took the rest.
    genud.stop();
    d.assert_clean();
}

/// Every step is one stance of the synthetic gait (≤ 0.8 s) unless it is flagged
/// `step_interrupted`, which ends a stance early and never joins two.
fn assert_no_step_spans_a_discontinuity(steps: &Csv) {
    let on = steps.f64s("t_heel_strike_s");
    let off = steps.f64s("t_toe_off_s");
    let quality = steps.u64s("quality");
    for ((on, off), q) in on.iter().zip(&off).zip(&quality) {
        let interrupted = *q as u32 & flags::STEP_INTERRUPTED != 0;
        assert!(
            (0.0..0.8).contains(&(off - on)),
            "a {:.2}-s step (quality {q}, interrupted {interrupted})",
            off - on
        );
    }
}

#[test]
fn back_to_back_replays_never_join_two_stances() {
    // The second replay's clock starts behind the first one's last frame (speed 4 compresses
    // the send times, not the stamps): a restart of both streams while a stance is open.
    let d = Domain::new("backtoback");
    let tmp = TempDir::new("backtoback");
    let genud = start_genud(&d, &[]);
    let (recorder, _frames, steps) = record_in(&d, &tmp, "3");
    let replay = ["replay", "--synthetic", "--steps", "12", "--speed", "4"];
    for _ in 0..2 {
        let out = d.genu_output(&replay, LONG);
        assert!(out.status.success());
    }
    assert!(recorder.wait_output(LONG).status.success());
    let steps = Csv::read(&steps);
    assert_no_step_spans_a_discontinuity(&steps);
    let quality = steps.u64s("quality");
    let interrupted = quality
        .iter()
        .filter(|q| **q as u32 & flags::STEP_INTERRUPTED != 0)
        .count();
    assert!(
        interrupted >= 1,
        "the open stance is published as interrupted"
    );
    assert!(steps.rows.len() >= 24, "{} steps", steps.rows.len());
    let status = d.status();
    assert_eq!(status["discontinuities"].as_u64(), Some(2), "{status}");
    assert_eq!(
        status["steps_interrupted"].as_u64(),
        Some(interrupted as u64),
        "{status}"
    );
    genud.stop();
    d.assert_clean();
}

#[test]
fn a_sleeping_subscriber_does_not_slow_genud() {
    let _quiet = util::timing_lock();
    let d = Domain::new("sleeper");
    let genud = start_genud(&d, &[]);
    let replay = d.genu(&["replay", "--synthetic", "--seed", "4"]);
    d.status_until(Duration::from_secs(20), |s| {
        s["frames_in"].as_u64() > Some(2000)
    });
    let alone = p99_of_three_windows(&d);

    // A display that subscribes with a full-depth queue and never reads.
    let session = Session::open(&d.prefix, "sleeper").unwrap();
    let sleeper = session.inbox::<KneeLoadFrame>(1024, 0).unwrap();
    let before = d.status();
    let with_sleeper = p99_of_three_windows(&d);
    let after = d.status();
    // What the sleeper holds: every leg solved warm reports its solve time on genud's clock.
    let mut solved = 0;
    while let Some(frame) = sleeper.receive_with(|f| *f).unwrap() {
        for leg in frame.legs {
            if leg.solver.status == flags::SOLVER_WARM {
                assert!(
                    leg.solver.solve_ns > 0 && leg.solver.solve_ns < 100_000_000,
                    "{:?}",
                    leg.solver
                );
                solved += 1;
            }
        }
    }
    assert!(
        solved > 100,
        "{solved} warm-solved legs in the sleeper's queue"
    );
    drop(sleeper);
    // This test process is a node of the domain too; it leaves before the others.
    drop(session);
    replay.stop();
    genud.stop();
    d.assert_clean();

    let in_delta = after["frames_in"].as_u64().unwrap() - before["frames_in"].as_u64().unwrap();
    let out_delta = after["frames_out"].as_u64().unwrap() - before["frames_out"].as_u64().unwrap();
    assert!(in_delta > 2000, "{in_delta}");
    assert!(
        out_delta.abs_diff(in_delta) <= 2,
        "in {in_delta} out {out_delta}"
    );
    assert_eq!(after["gaps"].as_u64(), Some(0));
    assert!(after["knee_load_subscribers"].as_u64() >= Some(1));
    // Unchanged within noise: safe overflow means the sleeper costs genud nothing.
    assert!(
        within_noise(alone, with_sleeper),
        "p99 alone {alone} ns, with a sleeping subscriber {with_sleeper} ns"
    );
}

#[test]
fn logs_to_a_pipe_are_plain_text() {
    let d = Domain::new("plainlog");
    // At info genud logs its start-up lines; the status round trip proves it is running.
    let genud = d.genud_logging("info", &[]);
    d.status_until(Duration::from_secs(20), |_| true);
    std::thread::sleep(Duration::from_secs(1));
    let out = genud.stop();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("genud running"), "{err}");
    assert!(
        !err.contains("\x1b["),
        "colour codes in redirected stderr: {err:?}"
    );
    d.assert_clean();
}

#[test]
fn bad_config_fails_before_any_port_opens_and_names_key_and_line() {
    let tmp = TempDir::new("cfg");
    let path = tmp.path("genu.toml");
    std::fs::write(
        &path,
        "[subject]\nmass_kg = 70\n\n[signals]\ngrf_cutoff_hz = -5\n",
    )
    .unwrap();
    let d = Domain::new("cfg");
    let out = d
        .genud(&["--config", path.to_str().unwrap()])
        .wait_output(Duration::from_secs(20));
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("signals.grf_cutoff_hz") && err.contains(":5:"),
        "{err}"
    );
    std::fs::write(&path, "[signals]\ngrf_cutoff = 5\n").unwrap();
    let out = d
        .genud(&["--config", path.to_str().unwrap()])
        .wait_output(Duration::from_secs(20));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("grf_cutoff") && err.contains("line 2"),
        "{err}"
    );
    // Many machines set RUST_BACKTRACE: a user's mistake is still one line, never a trace.
    let out = std::process::Command::new(util::bin("genud"))
        .args(["--prefix", &d.prefix, "--config", path.to_str().unwrap()])
        .env("RUST_BACKTRACE", "1")
        .env("GENU_LOG", "error")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with("genud: ") && !err.contains("backtrace"),
        "{err}"
    );
    // Nothing of the domain was created.
    d.assert_clean();
}

#[test]
fn the_same_recording_gives_byte_identical_output() {
    use genu_client::formats::stream::TrialSample;
    use genu_client::offline::synthetic::{SyntheticConfig, SyntheticGait};
    use genu_daemon::{config::Config, pipeline::Pipeline};
    let run = || {
        let mut p = Pipeline::new(&Config::default()).unwrap();
        let mut out = String::new();
        let gait = SyntheticGait::new(SyntheticConfig {
            steps: Some(6),
            seed: 11,
            ..SyntheticConfig::default()
        });
        for s in gait {
            match s {
                TrialSample::Plates(f) => {
                    let o = p.process_plates(&f);
                    out.push_str(&format!("{:?}{:?}\n", o.frame, o.steps));
                }
                TrialSample::Kinematics(f) => p.push_kinematics(&f),
            }
        }
        (out, p.counters().steps)
    };
    let (a, steps_a) = run();
    let (b, steps_b) = run();
    assert_eq!(steps_a, 6);
    assert_eq!(steps_a, steps_b);
    assert!(a == b, "two runs over the same input differ");
}

#[test]
fn clients_pick_up_a_restarted_daemon_by_themselves() {
    let d = Domain::new("daemonrestart");
    let tmp = TempDir::new("daemonrestart");
    let first = start_genud(&d, &[]);
    let (recorder, frames, _steps) = record_in(&d, &tmp, "4");
    let replay = d.genu(&["replay", "--synthetic", "--seed", "6"]);
    d.status_until(Duration::from_secs(20), |s| {
        s["frames_out"].as_u64() > Some(1000)
    });
    first.signal(libc::SIGKILL);
    drop(first);
    std::thread::sleep(Duration::from_millis(500));
    let rows_before = Csv::read(&frames).rows.len();

    let second = d.genud(&[]);
    let second_started = Instant::now();
    // A report younger than the second daemon can only come from it.
    d.status_until(Duration::from_secs(20), |s| {
        let young = s["uptime_ns"].as_u64().unwrap() < second_started.elapsed().as_nanos() as u64;
        young && s["frames_out"].as_u64() > Some(1000)
    });
    replay.stop();
    let rec = recorder.wait_output(LONG);
    assert!(
        rec.status.success(),
        "{}",
        String::from_utf8_lossy(&rec.stderr)
    );
    let csv = Csv::read(&frames);
    assert!(
        csv.rows.len() > rows_before + 2 * 1000,
        "the recorder got {} rows before and {} in all",
        rows_before,
        csv.rows.len()
    );
    // The replay never stopped, so its seqs run on; the recorder sees the downtime as a gap.
    let seqs: Vec<u64> = csv.u64s("seq").into_iter().step_by(2).collect();
    assert!(seqs.windows(2).all(|w| w[1] > w[0]));
    // The killed daemon's files went when the second one's node was created.
    second.stop();
    d.assert_clean();
}

#[test]
fn a_replayed_recording_gives_the_same_steps_live_as_offline() {
    let _quiet = util::timing_lock();
    let d = Domain::new("liveoffline");
    let tmp = TempDir::new("liveoffline");
    let trial =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/vicon-walking/trial.toml");
    let config = tmp.path("genu.toml");
    std::fs::write(
        &config,
        // A budget no frame reaches: live may not fall back where offline (no clock) cannot.
        "[subject]\nmass_kg = 62.6\nheight_m = 1.78\n[plates]\nmapping = \"auto\"\n[solver]\nbudget_us = 1000000\n",
    )
    .unwrap();
    let genud = start_genud(&d, &["--config", config.to_str().unwrap()]);
    let (recorder, frames, steps) = record_in(&d, &tmp, "2");
    let out = d.genu_output(&["replay", trial.to_str().unwrap(), "--speed", "4"], LONG);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let sent = plates_sent(&out.stderr);
    assert!(recorder.wait_output(LONG).status.success());
    genud.stop();
    d.assert_clean();

    let live = Csv::read(&steps);
    let off = util::analyze_steps(&trial, &config, &tmp.path("offline"));
    assert_eq!(Csv::read(&frames).rows.len() as u64, 2 * sent);
    assert!(off.rows.len() >= 12, "{} offline steps", off.rows.len());
    assert_eq!(
        live.rows.len(),
        off.rows.len(),
        "live and offline step counts"
    );
    // Same frames, same order, same pipeline: identical numbers. Times differ only by the
    // replay's clock offset, so compare stance durations instead of instants.
    for (a, b) in live.rows.iter().zip(&off.rows) {
        for name in [
            "leg",
            "step",
            "peak1_medial_n",
            "peak2_medial_n",
            "peak_kam_nm",
            "peak_kfm_nm",
            "medial_impulse_ns",
            "quality",
        ] {
            let i = live.col(name);
            assert_eq!(a[i], b[i], "{name}");
        }
        let dur = |r: &Vec<String>, c: &Csv| -> f64 {
            r[c.col("t_toe_off_s")].parse::<f64>().unwrap()
                - r[c.col("t_heel_strike_s")].parse::<f64>().unwrap()
        };
        assert!((dur(a, &live) - dur(b, &off)).abs() < 2e-6);
    }
}

/// The Plug-in Gait capture with `[emg]`: two of its analog EMG channels on the left leg,
/// with the gains `genu analyze` calibrates on this trial as `[emg.maximum_v]` (so neither
/// side calibrates and both normalise alike). Written into `tmp` with absolute data paths.
fn emg_trial(tmp: &TempDir) -> std::path::PathBuf {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/plug-in-gait");
    let original = std::fs::read_to_string(dir.join("trial.toml")).unwrap();
    let mut text = String::new();
    for line in original.lines() {
        let mut line = line.to_string();
        for file in ["PiG_Motion3_FF.c3d", "PiG_Calibration3_FF.c3d"] {
            line = line.replace(&format!("\"{file}\""), &format!("{:?}", dir.join(file)));
        }
        text.push_str(&line);
        text.push('\n');
    }
    text.push_str(EMG_WIRING);
    let path = tmp.path("trial.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// `[emg]` as the manifest and genud's config both give it.
const EMG_WIRING: &str = "[emg]\nleg = \"left\"\n[emg.muscles]\nEMG1 = [\"med_gas\"]\nEMG2 = [\"gluteus_medius\"]\n[emg.maximum_v]\nEMG1 = 4.719047e-3\nEMG2 = 7.152515e-3\n";

#[test]
fn an_emg_informed_trial_gives_the_same_knee_load_live_as_offline() {
    let _quiet = util::timing_lock();
    let d = Domain::new("emglive");
    let tmp = TempDir::new("emglive");
    let trial = emg_trial(&tmp);
    let config = tmp.path("genu.toml");
    // A budget no frame reaches: live may not fall back where offline (no clock) cannot. The
    // EMG is on the plates' analog clock, 1 kHz.
    let genud_config = format!(
        "[subject]\nmass_kg = 74.0\nheight_m = 1.76\n[plates]\nmapping = \"auto\"\n[solver]\nbudget_us = 1000000\n{}",
        EMG_WIRING.replace("[emg]\n", "[emg]\nrate_hz = 1000\n")
    );
    std::fs::write(&config, genud_config).unwrap();
    let genud = start_genud(&d, &["--config", config.to_str().unwrap()]);
    let (recorder, frames, _steps) = record_in(&d, &tmp, "2");
    let out = d.genu_output(&["replay", trial.to_str().unwrap(), "--speed", "4"], LONG);
    let replay_log = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "{replay_log}");
    assert!(
        replay_log.contains("EMG at 1000 Hz on P/emg, channels EMG1, EMG2"),
        "{replay_log}"
    );
    let sent = plates_sent(&out.stderr);
    let emg_sent: u64 = replay_log
        .split(" EMG samples in ")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no EMG count in: {replay_log}"));
    assert!(recorder.wait_output(LONG).status.success());
    let status = d.status();
    genud.stop();
    d.assert_clean();
    // Every sample sent reached the EMG processing; none was refused or lost.
    assert_eq!(status["emg_in"].as_u64(), Some(emg_sent), "{status}");
    assert_eq!(status["emg_rejected"].as_u64(), Some(0), "{status}");
    assert_eq!(status["emg_gaps"].as_u64(), Some(0), "{status}");
    assert!(
        emg_sent + 10 >= sent,
        "{emg_sent} EMG samples for {sent} plate frames"
    );

    let live = Csv::read(&frames);
    util::analyze_steps(&trial, &config, &tmp.path("offline"));
    let off = Csv::read(&tmp.path("offline/frames.csv"));
    assert_eq!(live.rows.len() as u64, 2 * sent);
    assert_eq!(
        live.rows.len(),
        off.rows.len(),
        "live and offline frame counts"
    );
    // Same frames, same EMG in the same order: identical numbers, frame for frame and leg
    // for leg. Times differ only by the replay's clock offset.
    let columns: Vec<&str> = live
        .header
        .iter()
        .map(String::as_str)
        .filter(|c| *c != "t_s")
        .collect();
    for (k, (a, b)) in live.rows.iter().zip(&off.rows).enumerate() {
        for name in &columns {
            assert_eq!(a[live.col(name)], b[off.col(name)], "row {k}, {name}");
        }
    }
    // And the EMG did inform them: the plain analysis differs on the electrodes' leg, and no
    // left-leg frame lacked EMG.
    let plain_config = tmp.path("plain.toml");
    std::fs::write(
        &plain_config,
        std::fs::read_to_string(&config)
            .unwrap()
            .replace("[emg]\n", "[emg]\nweight = 0\n"),
    )
    .unwrap();
    util::analyze_steps(&trial, &plain_config, &tmp.path("plain"));
    let plain = Csv::read(&tmp.path("plain/frames.csv"));
    let (leg, medial, quality) = (live.col("leg"), live.col("medial_n"), live.col("quality"));
    let moved = live
        .rows
        .iter()
        .zip(&plain.rows)
        .filter(|(a, b)| a[leg] == "left" && a[medial] != b[medial])
        .count();
    assert!(moved > 300, "the EMG moved {moved} left-leg frames");
    let missing = genu_schemas::flags::EMG_MISSING;
    assert!(
        live.rows
            .iter()
            .all(|r| r[quality].parse::<u32>().unwrap() & missing == 0)
    );
}

#[test]
fn feedback_puts_thrust_steps_on_target_and_normal_steps_off_it() {
    // 20 normal steps per leg, then 20 with a medial thrust; baseline from the first 10 clean
    // steps of each leg, target 15 % below it.
    let d = Domain::new("feedback");
    let tmp = TempDir::new("feedback");
    let subject = tmp.path("subject.toml");
    // A loaded test machine can overrun the 100 µs budget, and a step with a fallback solve
    // is excluded: give the solver room, this test is about the scoring.
    let config = tmp.path("genu.toml");
    std::fs::write(&config, "[solver]\nbudget_us = 1000000\n").unwrap();
    let genud = start_genud(&d, &["--config", config.to_str().unwrap()]);
    let feedback = d.genu(&[
        "feedback",
        "--plain",
        "--baseline-steps",
        "10",
        "--target",
        "-15",
        "--subject",
        subject.to_str().unwrap(),
        "--steps-out",
        tmp.path("steps.csv").to_str().unwrap(),
    ]);
    // The display subscribes at once; give it a moment before the first step.
    std::thread::sleep(Duration::from_millis(1500));
    for thrust in [false, true] {
        let mut args = vec!["replay", "--synthetic", "--steps", "40", "--speed", "4"];
        if thrust {
            args.push("--medial-thrust");
        }
        assert!(d.genu_output(&args, LONG).status.success());
    }
    std::thread::sleep(Duration::from_millis(1000));
    let out = feedback.stop();
    let text = String::from_utf8_lossy(&out.stdout);
    // "right #12    1712.3 N   93.1 % of baseline 1839.0   -6.9 %  off target  0/3 on target"
    let scored = |thrust: bool| -> (usize, usize) {
        let verdicts: Vec<bool> = text
            .lines()
            // A stance's first peak, printed while the foot is down, comes again as its step.
            .filter(|l| l.contains("% of baseline") && !l.contains("foot down"))
            .filter(|l| {
                let index: u64 = l
                    .split('#')
                    .nth(1)
                    .and_then(|r| r.split_whitespace().next())
                    .and_then(|n| n.parse().ok())
                    .unwrap();
                (index >= 20) == thrust
            })
            .map(|l| l.contains(" on target "))
            .collect();
        (verdicts.iter().filter(|v| **v).count(), verdicts.len())
    };
    let (normal_on, normal) = scored(false);
    let (thrust_on, thrust) = scored(true);
    assert!(normal >= 16 && thrust >= 30, "{text}");
    assert!(
        normal_on * 10 <= normal,
        "normal steps on target: {normal_on}/{normal}\n{text}"
    );
    assert!(
        thrust_on * 2 > thrust,
        "thrust steps on target: {thrust_on}/{thrust}\n{text}"
    );
    // Scored stances' first peaks were printed while the foot was down, before their steps.
    let early = text.lines().filter(|l| l.contains("foot down")).count();
    assert!(
        early >= (normal + thrust) / 2,
        "{early} first peaks early\n{text}"
    );
    // The stance open when the first replay ended was interrupted and never scored.
    assert!(text.contains("step not scored (interrupted)"), "{text}");
    // The baseline went to the subject file, and a new session starts from it.
    let saved = genu_client::feedback::scoring::SubjectFile::load(&subject).unwrap();
    for leg in saved.baseline {
        let b = leg
            .get(genu_client::feedback::scoring::Metric::FirstPeak)
            .unwrap();
        assert_eq!(b.steps, 10);
    }
    genud.stop();
    d.assert_clean();

    // The session's steps, written as they came, make a report of the asked size.
    let steps = Csv::read(&tmp.path("steps.csv"));
    assert!(steps.rows.len() >= 80, "{} steps logged", steps.rows.len());
    let png = tmp.path("report.png");
    let report = std::process::Command::new(util::bin("genu"))
        .args(["report", tmp.path("steps.csv").to_str().unwrap()])
        .args(["--target", "-15", "--size", "800x600", "--out"])
        .arg(&png)
        .output()
        .unwrap();
    assert!(
        report.status.success(),
        "{}",
        String::from_utf8_lossy(&report.stderr)
    );
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    // IHDR: width and height, big-endian, right after the chunk's length and type.
    assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 800);
    assert_eq!(u32::from_be_bytes(bytes[20..24].try_into().unwrap()), 600);
}

#[test]
fn bench_delay_reports_the_default_within_the_10_ms_goal_and_the_trial_cost() {
    let trial =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/vicon-walking/trial.toml");
    let out = std::process::Command::new(util::bin("genu"))
        .args([
            "bench",
            "delay",
            "--json",
            "--trial",
            trial.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for event in ["force_step", "pose_step"] {
        let delay = v[event]["delay_ms"].as_f64().unwrap();
        assert!(delay > 0.0 && delay <= 10.0, "{event}: {v}");
    }
    assert_eq!(v["kinematics_cutoff_hz"].as_f64(), Some(35.0));
    let cost = &v["trial_cost"];
    assert!(cost["steps"].as_u64().unwrap() >= 10, "{cost}");
    assert!(
        cost["peak1_medial"]["mean_pct"].as_f64().unwrap().abs() < 1.0,
        "{cost}"
    );
    assert_eq!(cost["lag_ms"].as_f64(), Some(8.0), "{cost}");
}

#[test]
fn raw_markers_through_genu_track_give_the_offline_steps() {
    let _quiet = util::timing_lock();
    // A motion-capture stream of raw markers, tracked live: replay --markers → genu track
    // (calibrated from the trial's static markers, here the walking file itself) → genud.
    let d = Domain::new("track");
    let tmp = TempDir::new("track");
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/vicon-walking");
    let trial = dir.join("trial.toml");
    let config = tmp.path("genu.toml");
    std::fs::write(
        &config,
        // A test machine running other tests can hold the tracker up for milliseconds: give
        // its poses a generous bound (the default, 2 ms, suits a tracker with a core to spare).
        "[subject]\nmass_kg = 62.6\nheight_m = 1.78\n[signals]\nkinematics_wait_ms = 50\n[plates]\nmapping = \"auto\"\n[solver]\nbudget_us = 1000000\n",
    )
    .unwrap();
    let genud = start_genud(&d, &["--config", config.to_str().unwrap()]);
    let mut track = d.genu(&[
        "track",
        "--marker-set",
        "vicon-walking",
        "--static",
        dir.join("walking_1.c3d").to_str().unwrap(),
    ]);
    // Its subscriptions exist once it says what it waits for; the rest of its log is kept.
    let mut log = std::io::BufReader::new(track.child.as_mut().unwrap().stderr.take().unwrap());
    let mut first = String::new();
    std::io::BufRead::read_line(&mut log, &mut first).unwrap();
    assert!(first.contains("waiting for"), "{first}");
    let rest = std::thread::spawn(move || {
        let mut text = String::new();
        std::io::Read::read_to_string(&mut log, &mut text).unwrap();
        text
    });
    let (recorder, frames, steps) = record_in(&d, &tmp, "2");
    let out = d.genu_output(&["replay", trial.to_str().unwrap(), "--markers"], LONG);
    let replay_log = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "{replay_log}");
    let sent = plates_sent(&out.stderr);
    assert!(replay_log.contains("marker frames"), "{replay_log}");
    assert!(recorder.wait_output(LONG).status.success());
    let status = d.status();
    track.stop();
    let track_log = rest.join().unwrap();
    genud.stop();
    d.assert_clean();
    assert!(track_log.contains("calibrated from"), "{track_log}");
    // One pose per marker frame.
    let markers_sent: u64 = replay_log
        .split(" marker frames")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap();
    assert!(
        track_log.contains(&format!(
            "{markers_sent} marker frames in, {markers_sent} kinematics frames out"
        )),
        "{track_log}"
    );

    let live = Csv::read(&steps);
    let off = util::analyze_steps(&trial, &config, &tmp.path("offline"));
    assert_eq!(Csv::read(&frames).rows.len() as u64, 2 * sent);
    assert_eq!(
        live.rows.len(),
        off.rows.len(),
        "live and offline step counts"
    );
    // The tracker is one more hop, so a plate frame can reach genud before the pose of its
    // instant; genud holds it for that pose (signals.kinematics_wait_ms), and live pairs
    // plates with poses as offline does: the same numbers.
    let waits = status["kinematics_waits"].as_u64().unwrap();
    assert!(waits > 0, "no plate frame waited for its pose: {status}");
    assert_eq!(
        status["kinematics_wait_timeouts"].as_u64(),
        Some(0),
        "{status}"
    );
    for (a, b) in live.rows.iter().zip(&off.rows) {
        for name in [
            "leg",
            "peak1_medial_n",
            "peak2_medial_n",
            "peak_kam_nm",
            "medial_impulse_ns",
            "quality",
        ] {
            assert_eq!(a[live.col(name)], b[off.col(name)], "{name}");
        }
    }
    eprintln!("live through genu track = offline; {waits} plate frames waited for their pose");
}

#[test]
fn two_subjects_back_to_back_each_get_their_own_body_weight() {
    // One genud, started for nobody in particular (the config's 75 kg), computes two trials
    // of two people in turn. Each replay announces its trial's subject on P/subject, genud
    // takes it at the pause between them, and every step carries the body weight it was
    // computed for.
    let _quiet = util::timing_lock();
    let d = Domain::new("subjects");
    let tmp = TempDir::new("subjects");
    let data = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data");
    let trials = [
        (data.join("vicon-walking/trial.toml"), 62.6),
        (data.join("opensim-subject01/trial.toml"), 72.6),
    ];
    let config = tmp.path("genu.toml");
    // A budget no frame reaches, so live equals offline exactly.
    std::fs::write(&config, "[solver]\nbudget_us = 1000000\n").unwrap();
    let genud = start_genud(&d, &["--config", config.to_str().unwrap()]);
    let before = d.status();
    assert_eq!(before["subject_session_id"], "0000000000000000");
    assert!((before["body_weight_n"].as_f64().unwrap() - 75.0 * 9.80665).abs() < 1e-6);

    let (recorder, _frames, steps) = record_in(&d, &tmp, "8");
    let mut sessions = Vec::new();
    for (trial, mass_kg) in &trials {
        let out = d.genu_output(&["replay", trial.to_str().unwrap(), "--speed", "4"], LONG);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{stderr}");
        assert!(stderr.contains("genud computes session"), "{stderr}");
        let s = d.status();
        let bw = s["body_weight_n"].as_f64().unwrap();
        assert!((bw - mass_kg * 9.80665).abs() < 1e-6, "{s}");
        assert_ne!(s["subject_session_id"], "0000000000000000", "{s}");
        sessions.push(s["subject_session_id"].clone());
    }
    assert_ne!(sessions[0], sessions[1]);
    assert!(recorder.wait_output(LONG).status.success());
    let status = d.status();
    assert_eq!(status["subjects_rejected"], 0, "{status}");
    genud.stop();
    d.assert_clean();

    // The recording's steps split into the two sessions by their body weight, each equal to
    // the offline analysis of its trial, %BW included.
    let mut live = Csv::read(&steps);
    let bw_col = live.col("body_weight_n");
    // The first trial's stance still open when the second session takes over is published
    // `step_interrupted` (an offline analysis, at its recording's end, has no such step).
    let interrupted = |r: &Vec<String>| {
        r[live.col("quality")].parse::<u32>().unwrap() & flags::STEP_INTERRUPTED != 0
    };
    let (cut, kept): (Vec<_>, Vec<_>) = live.rows.iter().cloned().partition(interrupted);
    assert!(cut.len() <= 2, "{cut:?}");
    for r in &cut {
        let bw: f64 = r[bw_col].parse().unwrap();
        assert!((bw - trials[0].1 * 9.80665).abs() < 0.01, "{r:?}");
    }
    live.rows = kept;
    let mut start = 0;
    for (k, (trial, mass_kg)) in trials.iter().enumerate() {
        let off = util::analyze_steps(trial, &config, &tmp.path(&format!("offline{k}")));
        assert!(!off.rows.is_empty());
        let rows = &live.rows[start..start + off.rows.len()];
        start += off.rows.len();
        for (a, b) in rows.iter().zip(&off.rows) {
            let bw: f64 = a[bw_col].parse().unwrap();
            assert!((bw - mass_kg * 9.80665).abs() < 0.01, "{a:?}");
            for name in [
                "leg",
                "peak1_medial_n",
                "peak2_medial_n",
                "body_weight_n",
                "peak1_medial_bw",
            ] {
                let i = live.col(name);
                assert_eq!(a[i], b[off.col(name)], "trial {k}: {name}");
            }
            let p1: f64 = a[live.col("peak1_medial_n")].parse().unwrap();
            let p1_bw: f64 = a[live.col("peak1_medial_bw")].parse().unwrap();
            assert!((p1 / bw - p1_bw).abs() < 1e-4, "{a:?}");
        }
    }
    assert_eq!(start, live.rows.len(), "steps beyond the two trials'");
}

/// `genu bench qp --replay FILE --json`, parsed.
fn replay_failing(file: &std::path::Path) -> serde_json::Value {
    let out = std::process::Command::new(util::bin("genu"))
        .args(["bench", "qp", "--json", "--replay"])
        .arg(file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "replay of {} failed: {}",
        file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn solves_that_fall_back_are_dumped_within_the_limit_and_replay() {
    let d = Domain::new("dump");
    let tmp = TempDir::new("dump");
    // A budget of 1 ns: every solve that changes its working set more than once is stopped
    // (the budget's CPU-time grace after the wall deadline is 1 ns too), and held (or failed,
    // before the first good one).
    let config = tmp.path("genu.toml");
    std::fs::write(&config, "[solver]\nbudget_us = 0.001\n").unwrap();
    let dir = tmp.path("failing");
    let genud = start_genud(
        &d,
        &[
            "--config",
            config.to_str().unwrap(),
            "--dump-failing",
            dir.to_str().unwrap(),
            "--dump-failing-max",
            "3",
        ],
    );
    let (sent, _, _) = run_synthetic(&d, &tmp, &["--steps", "4", "--seed", "3"]);
    let status = d.status_until(Duration::from_secs(10), |s| {
        s["frames_in"].as_u64() == Some(sent)
    });
    assert!(status["fallbacks"].as_u64().unwrap() > 3, "{status}");
    genud.stop();
    d.assert_clean();
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert_eq!(files.len(), 3, "{files:?}");
    for file in &files {
        let replay = replay_failing(file);
        let dumped = replay["dumped_path"].as_str().unwrap();
        assert!(dumped == "held" || dumped == "failed", "{replay}");
        // Unhurried, the same problem solves at the chain's first step.
        assert_eq!(replay["replayed_path"], "warm", "{replay}");
        assert_eq!(replay["validation"], serde_json::Value::Null, "{replay}");
    }
}

#[test]
fn a_failing_solve_replays_to_the_same_failure() {
    use genu_daemon::emg::EmgActivations;
    use genu_daemon::muscles::SegmentLengths;
    use genu_daemon::qp::QpProblem;
    use genu_daemon::static_opt::{FailingFrame, LegLoadInput, SolvePath};
    let tmp = TempDir::new("replay");
    // x₀ + x₁ = 3 with both in [0, 1]: infeasible for every solver of the chain.
    let mut problem = QpProblem::new(2, 1, 0).unwrap();
    problem.eq_row_mut(0).copy_from_slice(&[1.0, 1.0]);
    problem.b_eq_mut()[0] = 3.0;
    problem.set_bounds(0, 0.0, 1.0);
    problem.set_bounds(1, 0.0, 1.0);
    // A knee in mid-stance: only the problem is solved again, the load is for the reader.
    let input = LegLoadInput {
        q_rad: [0.2, 0.0, 0.0, -0.3, 0.1],
        external_moments_nm: [20.0, 30.0, 0.0, -40.0, 60.0],
        external_axial_n: 700.0,
        kam_nm: 30.0,
        segment_lengths: SegmentLengths {
            thigh_length_m: 0.41,
            shank_length_m: 0.39,
        },
        emg: EmgActivations::default(),
        q_dot_rad_per_s: [0.0; 5],
    };
    let frame = FailingFrame {
        seq: 41,
        t_ns: 42,
        leg: genu_schemas::Leg::Right,
        path: SolvePath::Failed,
        iterations: 0,
        input,
        problem,
    };
    let file = tmp.path("failing.json");
    std::fs::write(&file, frame.to_json()).unwrap();
    let replay = replay_failing(&file);
    assert_eq!(replay["dumped_path"], "failed", "{replay}");
    assert_eq!(replay["replayed_path"], "failed", "{replay}");
    assert_eq!(replay["cold_status"], "Infeasible", "{replay}");
}
