//! The fault and bad-input suite: real `genud`, `genu` and test-built publishers over real
//! iceoryx2 shared memory, each test in its own domain prefix.
//!
//! Four faults, each in rounds; every round checks that genud is alive, answers
//! `genu status --json`, shows the counters the fault implies and returns to clean output:
//! 1. a publisher SIGKILLed at seeded random points and restarted (recovery time measured);
//! 2. genud SIGKILLed under a recorder and a feedback display, then restarted;
//! 3. one subscriber SIGKILLed and another SIGSTOPped for 5 s under a live stream;
//! 4. bad input from a publisher built in this process: the [`BAD_INPUTS`] table.
//!
//! The tests here run one at a time ([`serial`]): two of them measure latency and recovery
//! times, and the burst saturates both cores, so running them side by side would only
//! measure each other. Recovery times and the table's observations go to stderr
//! (`cargo test --test faults -- --nocapture`); `GENU_FAULTS_ONLY=text` runs only the table
//! cases whose name contains it, `GENU_FAULTS_KEEP=dir` keeps the table's recorded CSVs.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod util;

use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use genu_schemas::clock::monotonic_ns;
use genu_schemas::{ForcePlateFrame, KinematicsFrame, Segment, flags};

use util::craft::{Crafter, PLATE_PERIOD_NS, PLATES_PER_POSE, Tap, TapLog, WalkInPlace};
use util::{Csv, Domain, Proc, TempDir, p99_of_three_windows, plates_sent, start_genud};
use util::{record_in, start_recorder, within_noise};

const LONG: Duration = Duration::from_secs(120);

use flags::{POSE_IMPLAUSIBLE, STEP_INTERRUPTED, STREAM_OUTLIER, STREAM_RESTART};

/// Bits that say something was wrong with the input. A frame free of these is clean; the
/// solver's own bits (fallback, reserves, muscle range, envelope) and `no_plate` in swing
/// are not about the input.
const INPUT_BITS: u32 = flags::NON_FINITE
    | flags::FORCE_RANGE
    | flags::COP_OUTSIDE
    | flags::NON_MONOTONIC_TIME
    | flags::DUPLICATE_SEQ
    | flags::SEQ_GAP
    | flags::STALE_KINEMATICS
    | flags::NO_KINEMATICS
    | flags::SEGMENT_INVALID
    | flags::PLATE_FLAGGED
    | STREAM_OUTLIER
    | STREAM_RESTART
    | POSE_IMPLAUSIBLE;

/// Frame bits of a plate frame genud rejected (counted in `rejected` or `outliers`).
const REJECTED_BITS: u32 = flags::NON_FINITE
    | flags::FORCE_RANGE
    | flags::COP_OUTSIDE
    | flags::NON_MONOTONIC_TIME
    | flags::DUPLICATE_SEQ
    | flags::PLATE_FLAGGED
    | STREAM_OUTLIER;

/// Step bits that keep a step from being a clean, scored step.
const STEP_UNCLEAN: u32 = INPUT_BITS | STEP_INTERRUPTED | flags::STEP_SHORT | flags::STEP_HAD_STALE;

/// One test at a time (see the module doc). A test that failed while holding the lock
/// poisons it; the next one runs anyway.
fn serial() -> MutexGuard<'static, ()> {
    static SERIAL: Mutex<()> = Mutex::new(());
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// xorshift64: the seeded randomness of the kill points (no crate for four numbers).
struct XorShift(u64);

impl XorShift {
    fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.0 = x;
        x
    }

    /// A number in `lo..hi` (the modulo bias does not matter for kill points).
    fn range(&mut self, lo: u64, hi: u64) -> u64 {
        lo + self.next() % (hi - lo)
    }
}

/// Asserts that nothing of `d` is left in /dev/shm or /tmp/iceoryx2 ([`Domain::assert_clean`]),
/// giving the last exits a moment.
fn assert_no_shm_left(d: &Domain) {
    let deadline = Instant::now() + Duration::from_secs(5);
    while !d.leftovers().is_empty() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(100));
    }
    d.assert_clean();
}

/// The iceoryx2 node directories (`/tmp/iceoryx2/nodes/<id>`) of process `pid` in `d`.
fn node_dirs_of(d: &Domain, pid: i32) -> Vec<PathBuf> {
    let details = format!("{}_node.details", d.prefix);
    let Ok(entries) = std::fs::read_dir("/tmp/iceoryx2/nodes") else {
        return Vec::new();
    };
    entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            std::fs::read_to_string(p.join(&details))
                .is_ok_and(|t| t.lines().any(|l| l.trim() == format!("process = {pid}")))
        })
        .collect()
}

/// A node's files: its directory and the `<prefix>_<id>.node_monitor*` files beside it.
fn node_files(d: &Domain, dir: &Path) -> Vec<PathBuf> {
    let id = dir.file_name().unwrap().to_string_lossy().into_owned();
    let monitor = format!("{}_{id}.node_monitor", d.prefix);
    let mut files: Vec<PathBuf> = std::fs::read_dir("/tmp/iceoryx2/nodes")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&monitor))
        .map(|e| e.path())
        .collect();
    if dir.exists() {
        files.push(dir.to_path_buf());
    }
    files
}

fn u64_field(s: &serde_json::Value, name: &str) -> u64 {
    s[name]
        .as_u64()
        .unwrap_or_else(|| panic!("no {name} in status {s}"))
}

// ---------------------------------------------------------------------------------------
// 1. SIGKILL the publisher
// ---------------------------------------------------------------------------------------

/// How long after a restarted publisher's first sample genud's output is good again.
#[derive(Debug)]
struct Recovery {
    /// To the first output frame not flagged rejected, ms.
    unrejected_ms: f64,
    /// To the first output frame with no input bit at all on either leg (fresh kinematics
    /// included), ms.
    clean_ms: f64,
}

/// Finds every restart in the tap's log (seq going back) and measures its recovery.
fn recoveries(log: &TapLog) -> Vec<Recovery> {
    let f = &log.frames;
    let mut out = Vec::new();
    for i in 1..f.len() {
        if f[i].frame.seq >= f[i - 1].frame.seq {
            continue;
        }
        let t0 = f[i].frame.t_source_ns;
        let after = |pred: &dyn Fn(&genu_schemas::KneeLoadFrame) -> bool| {
            f[i..]
                .iter()
                .find(|t| pred(&t.frame))
                .map(|t| (t.frame.t_publish_ns as f64 - t0 as f64) * 1e-6)
                .unwrap_or(f64::INFINITY)
        };
        out.push(Recovery {
            unrejected_ms: after(&|k| k.quality & REJECTED_BITS == 0),
            clean_ms: after(&|k| {
                (k.quality | k.legs[0].quality | k.legs[1].quality) & INPUT_BITS == 0
            }),
        });
    }
    out
}

#[test]
fn killed_publishers_are_recovered_from_within_100_ms() {
    let _serial = serial();
    let d = Domain::new("pubkill");
    let mut genud = start_genud(&d, &[]);
    let tap = Tap::start(&d.prefix);
    // Fixed seed: the same kill points every run, spread over the gait cycle.
    let mut rng = XorShift(0x5eed_f00d_0000_0001);
    const KILLS: usize = 4;
    let mut before = d.status();
    for round in 0..KILLS {
        let seed = (round + 1).to_string();
        let replay = d.genu(&["replay", "--synthetic", "--seed", &seed]);
        let run_ms = rng.range(400, 1600);
        let pause_ms = rng.range(100, 500);
        // The run must have reached genud before it is killed, or there is no restart.
        d.status_until(Duration::from_secs(20), |s| {
            u64_field(s, "frames_in") > u64_field(&before, "frames_in") + 50
        });
        std::thread::sleep(Duration::from_millis(run_ms));
        replay.signal(libc::SIGKILL);
        drop(replay);
        eprintln!(
            "publisher kill {round}: after {run_ms} ms of running, restart {pause_ms} ms later"
        );
        std::thread::sleep(Duration::from_millis(pause_ms));
        assert!(genud.is_running(), "genud died with its publisher");
        let s = d.status();
        let (fin, fout) = (u64_field(&s, "frames_in"), u64_field(&s, "frames_out"));
        assert!(fin.abs_diff(fout) <= 2, "in {fin} out {fout}");
        assert_eq!(u64_field(&s, "gaps"), 0, "a kill loses no seq: {s}");
        if round > 0 {
            // The restart that began this round was flagged and counted as rejected (its seq
            // went back).
            assert!(
                u64_field(&s, "rejected") > u64_field(&before, "rejected"),
                "restart not counted: before {before} after {s}"
            );
            // A discontinuity and an outlier per restart.
            for name in ["discontinuities", "outliers"] {
                assert!(
                    u64_field(&s, name) > u64_field(&before, name),
                    "{name}: before {before} after {s}"
                );
            }
        }
        before = s;
    }
    // The last restart runs to its end: steps are detected again after all the kills.
    let last = d.genu_output(
        &["replay", "--synthetic", "--seed", "9", "--steps", "4"],
        LONG,
    );
    assert!(
        last.status.success(),
        "{}",
        String::from_utf8_lossy(&last.stderr)
    );
    let last_sent = plates_sent(&last.stderr);
    let settled = d.status_until(Duration::from_secs(20), |s| {
        u64_field(s, "frames_in") >= u64_field(&before, "frames_in") + last_sent
            && s["frames_in"] == s["frames_out"]
    });
    assert!(genud.is_running());
    assert_eq!(u64_field(&settled, "gaps"), 0, "{settled}");
    let rejected = u64_field(&settled, "rejected");
    assert!(
        rejected >= KILLS as u64,
        "{rejected} rejected after {KILLS} restarts"
    );
    std::thread::sleep(Duration::from_millis(300));
    let log = tap.finish();

    // The tap saw every frame genud published, in order: one run after another.
    assert_eq!(
        log.frames.len() as u64,
        u64_field(&settled, "frames_out"),
        "the tap missed frames"
    );
    let seqs: Vec<u64> = log.frames.iter().map(|t| t.frame.seq).collect();
    let breaks: Vec<usize> = (1..seqs.len())
        .filter(|&i| seqs[i] != seqs[i - 1] + 1)
        .collect();
    assert!(
        breaks.iter().all(|&i| seqs[i] == 0),
        "seq breaks that are not restarts at 0: {:?}",
        breaks
            .iter()
            .map(|&i| (seqs[i - 1], seqs[i]))
            .collect::<Vec<_>>()
    );
    let rec = recoveries(&log);
    assert_eq!(rec.len(), KILLS, "{breaks:?}");
    for (i, r) in rec.iter().enumerate() {
        eprintln!(
            "publisher restart {i}: output unrejected {:.2} ms, fully clean {:.2} ms after the first new sample",
            r.unrejected_ms, r.clean_ms
        );
    }
    for r in &rec {
        assert!(r.unrejected_ms < 100.0, "{rec:?}");
        assert!(r.clean_ms < 100.0, "{rec:?}");
    }
    // Output stays clean after each recovery: from 100 ms after a restart to the next kill.
    let restarts = breaks;
    for (n, &i) in restarts.iter().enumerate() {
        let end = restarts.get(n + 1).copied().unwrap_or(log.frames.len());
        let t0 = log.frames[i].frame.t_source_ns;
        let dirty: Vec<(u64, String)> = log.frames[i..end]
            .iter()
            .map(|t| t.frame)
            .filter(|k| k.t_source_ns > t0 + 100_000_000)
            .map(|k| (k.seq, k.quality | k.legs[0].quality | k.legs[1].quality))
            .filter(|(_, q)| q & INPUT_BITS != 0)
            .map(|(s, q)| (s, flags::describe(q)))
            .collect();
        assert!(
            dirty.is_empty(),
            "restart {n}: {:?}",
            &dirty[..dirty.len().min(10)]
        );
    }
    let t_last = log.frames[*restarts.last().unwrap()].frame.t_source_ns;
    let steps_after = log
        .steps
        .iter()
        .filter(|s| s.t_heel_strike_ns > t_last && s.quality & STEP_UNCLEAN == 0)
        .count();
    assert!(
        steps_after >= 4,
        "{steps_after} clean steps after the last restart"
    );

    genud.stop();
    assert_no_shm_left(&d);
}

// ---------------------------------------------------------------------------------------
// 2. SIGKILL genud
// ---------------------------------------------------------------------------------------

/// Lines a child prints, each with the CLOCK_MONOTONIC time it arrived.
fn timed_lines(p: &mut Proc) -> std::sync::mpsc::Receiver<(u64, String)> {
    use std::io::BufRead;
    let out = p.child.as_mut().unwrap().stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(out).lines() {
            let Ok(line) = line else { break };
            if tx.send((monotonic_ns(), line)).is_err() {
                break;
            }
        }
    });
    rx
}

#[test]
fn clients_outlive_a_killed_daemon_and_the_new_one_cleans_up_after_it() {
    let _serial = serial();
    let d = Domain::new("genudkill");
    let tmp = TempDir::new("genudkill");
    let mut genud = start_genud(&d, &[]);
    let (mut recorder, frames, _steps) = record_in(&d, &tmp, "3600");
    let mut feedback = d.genu(&["feedback", "--plain", "--baseline-steps", "2"]);
    let feedback_lines = timed_lines(&mut feedback);
    let mut replay = d.genu(&["replay", "--synthetic", "--seed", "6"]);
    d.status_until(Duration::from_secs(20), |s| {
        u64_field(s, "frames_out") > 1000
    });
    let mut rng = XorShift(0x5eed_f00d_0000_0002);
    let mut restarts_ns = Vec::new();
    for round in 0..2 {
        let old_pid = genud.pid();
        let old_nodes = node_dirs_of(&d, old_pid);
        // genud has two nodes: the hot loop's and housekeeping's.
        assert_eq!(old_nodes.len(), 2, "{old_nodes:?}");
        let old_files: Vec<PathBuf> = old_nodes.iter().flat_map(|n| node_files(&d, n)).collect();
        genud.signal(libc::SIGKILL);
        drop(genud);
        let down_ms = rng.range(200, 800);
        std::thread::sleep(Duration::from_millis(down_ms));
        while feedback_lines.try_recv().is_ok() {}

        let restart_ns = monotonic_ns();
        restarts_ns.push(restart_ns);
        let started = Instant::now();
        genud = d.genud(&[]);
        // A report younger than the new genud can only come from it.
        let s = d.status_until(Duration::from_secs(20), |s| {
            u64_field(s, "uptime_ns") < started.elapsed().as_nanos() as u64
                && u64_field(s, "frames_out") > 200
        });
        assert!(recorder.is_running(), "the recorder died with genud");
        assert!(feedback.is_running(), "feedback died with genud");
        assert!(replay.is_running(), "the replay died with genud");
        assert!(u64_field(&s, "knee_load_subscribers") >= 1, "{s}");
        assert_eq!(u64_field(&s, "gaps"), 0, "{s}");
        // The dead genud's nodes are cleaned by the new one, at start or by housekeeping.
        let deadline = Instant::now() + Duration::from_secs(10);
        while old_files.iter().any(|f| f.exists()) {
            assert!(
                Instant::now() < deadline,
                "round {round}: the dead genud's node files are still there: {:?}",
                old_files.iter().filter(|f| f.exists()).collect::<Vec<_>>()
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        // And nothing of it answers any more: every status a fresh `genu status` gets is
        // the new daemon's.
        for _ in 0..3 {
            let s = d.status();
            assert!(
                u64_field(&s, "uptime_ns") < started.elapsed().as_nanos() as u64,
                "a status from the dead genud: {s}"
            );
        }
        // feedback prints the next step (a whole stance after the restart).
        let (t_line, line) = feedback_lines
            .recv_timeout(Duration::from_secs(10))
            .expect("feedback printed nothing after the restart");
        eprintln!(
            "genud kill {round}: down {down_ms} ms; feedback's first line {:.0} ms after the restart: {line}",
            (t_line - restart_ns) as f64 * 1e-6
        );
    }
    replay.signal(libc::SIGTERM);
    assert!(replay.wait_output(Duration::from_secs(20)).status.success());
    recorder.stop();
    feedback.stop();

    let csv = Csv::read(&frames);
    let seqs: Vec<u64> = csv.u64s("seq").into_iter().step_by(2).collect();
    let t_s: Vec<f64> = csv.f64s("t_s").into_iter().step_by(2).collect();
    // The replay never stopped, so its seqs run on through both restarts.
    assert!(seqs.windows(2).all(|w| w[1] > w[0]));
    for (round, &r) in restarts_ns.iter().enumerate() {
        // The first frame the recorder wrote from the new genud: t_source is the send time
        // (speed 1), and genud takes only frames sent after it subscribed.
        let first = t_s
            .iter()
            .find(|&&t| t * 1e9 >= r as f64)
            .expect("no frame after the restart");
        let reconnect_ms = (first * 1e9 - r as f64) * 1e-6;
        eprintln!(
            "genud kill {round}: the recorder's data resumed {reconnect_ms:.0} ms after the restart"
        );
        assert!(reconnect_ms < 1000.0, "round {round}: {reconnect_ms} ms");
    }
    genud.stop();
    assert_no_shm_left(&d);
}

// ---------------------------------------------------------------------------------------
// 3. SIGKILL one subscriber, SIGSTOP another
// ---------------------------------------------------------------------------------------

/// `max lateness X ms` from `genu replay`'s summary.
fn max_lateness_ms(stderr: &[u8]) -> f64 {
    let text = String::from_utf8_lossy(stderr);
    let after = text
        .split("max lateness ")
        .nth(1)
        .unwrap_or_else(|| panic!("no lateness in: {text}"));
    after.split_whitespace().next().unwrap().parse().unwrap()
}

#[test]
fn killed_and_stopped_subscribers_cost_genud_nothing() {
    let _serial = serial();
    let d = Domain::new("subfault");
    let tmp = TempDir::new("subfault");
    let mut genud = start_genud(&d, &[]);
    // 72 steps ≈ 40 s of walking at speed 1: the baseline and two rounds take about 30 s
    // (every `genu status` waits up to a second for the next report).
    let started = Instant::now();
    let replay = d.genu(&["replay", "--synthetic", "--seed", "4", "--steps", "72"]);
    d.status_until(Duration::from_secs(20), |s| {
        u64_field(s, "frames_in") > 2000
    });
    let alone = p99_of_three_windows(&d);
    for round in 0..2 {
        let paths = |n: &str| {
            (
                tmp.path(&format!("{n}{round}.csv")),
                tmp.path(&format!("{n}{round}-steps.csv")),
            )
        };
        let (fa, sa) = paths("killed");
        let (fb, sb) = paths("stopped");
        let killed = start_recorder(&d, &fa, &sa, "3600");
        let mut stopped = start_recorder(&d, &fb, &sb, "3600");
        let subs = d.status_until(Duration::from_secs(10), |s| {
            u64_field(s, "knee_load_subscribers") >= 2
        });
        let before = d.status();
        let t_stop = Instant::now();
        killed.signal(libc::SIGKILL);
        drop(killed);
        stopped.signal(libc::SIGSTOP);
        // Continued after exactly 5 s, whatever the measurement below is doing by then.
        let pid = stopped.pid();
        let waker = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_secs(5));
            // SAFETY: kill(2) on our own child, which cannot be reaped while stopped.
            unsafe { libc::kill(pid, libc::SIGCONT) };
            t_stop.elapsed()
        });
        let with_faults = p99_of_three_windows(&d);
        let stopped_for = waker.join().unwrap();
        assert!(genud.is_running());
        let after = d.status();
        eprintln!(
            "subscriber faults {round}: p99 alone {:.0} µs, with a killed and a stopped subscriber {:.0} µs; hot-loop allocations {} → {}",
            alone as f64 * 1e-3,
            with_faults as f64 * 1e-3,
            u64_field(&before, "hot_loop_allocations"),
            u64_field(&after, "hot_loop_allocations"),
        );
        assert!(
            within_noise(alone, with_faults),
            "p99 alone {alone} ns, with the faults {with_faults} ns"
        );
        // genud kept taking the publisher's frames at its 1 kHz the whole time: frames per
        // second of genud's own uptime between the two reports (each report is up to a
        // second old, so wall time would not do).
        let in_delta = u64_field(&after, "frames_in") - u64_field(&before, "frames_in");
        let out_delta = u64_field(&after, "frames_out") - u64_field(&before, "frames_out");
        let span_s =
            (u64_field(&after, "uptime_ns") - u64_field(&before, "uptime_ns")) as f64 * 1e-9;
        let rate_hz = in_delta as f64 / span_s;
        eprintln!(
            "subscriber faults {round}: stopped {:.1} s; genud took {in_delta} frames over {span_s:.1} s of its reports ({rate_hz:.0} Hz)",
            stopped_for.as_secs_f64()
        );
        assert!(span_s > 3.0, "round {round}: reports {span_s} s apart");
        assert!(
            (900.0..1100.0).contains(&rate_hz),
            "round {round}: {in_delta} frames in {span_s:.2} s"
        );
        assert!(
            out_delta.abs_diff(in_delta) <= 2,
            "in {in_delta} out {out_delta}"
        );
        assert_eq!(u64_field(&after, "gaps"), 0);
        // The killed recorder is cleaned up: its ghost stops counting as a subscriber.
        let n = u64_field(&subs, "knee_load_subscribers");
        d.status_until(Duration::from_secs(10), |s| {
            u64_field(s, "knee_load_subscribers") < n
        });
        // The stopped one lost its own oldest frames (its queue is 1 s deep at 1 kHz), not
        // genud's, and finishes cleanly.
        assert!(stopped.is_running());
        let out = stopped.terminate(Duration::from_secs(20));
        let text = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{text}");
        let missing: u64 = text
            .split(" frames missing by seq")
            .next()
            .and_then(|s| s.rsplit(", ").next())
            .and_then(|s| s.trim().parse().ok())
            .unwrap_or_else(|| panic!("no missing count in {text}"));
        eprintln!(
            "subscriber faults {round}: the stopped recorder reports: {}",
            text.trim()
        );
        assert!(
            missing > 0,
            "a recorder stopped 5 s at 1 kHz must have lost frames: {text}"
        );
    }
    // The publisher never blocked: it stayed on its schedule, and the run took its own length.
    let out = replay.wait_output(LONG);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let wall_s = started.elapsed().as_secs_f64();
    let sent = plates_sent(&out.stderr);
    let late_ms = max_lateness_ms(&out.stderr);
    eprintln!(
        "subscriber faults: the publisher sent {sent} frames in {wall_s:.1} s, max lateness {late_ms:.2} ms"
    );
    assert!(late_ms < 1000.0, "the publisher fell {late_ms} ms behind");
    assert!(
        wall_s < sent as f64 * 1e-3 + 5.0,
        "{sent} frames took {wall_s} s"
    );
    let s = d.status_until(Duration::from_secs(20), |s| {
        u64_field(s, "frames_in") == sent && u64_field(s, "frames_out") == sent
    });
    assert_eq!(u64_field(&s, "gaps"), 0, "{s}");
    genud.stop();
    assert_no_shm_left(&d);
}

// ---------------------------------------------------------------------------------------
// 4. Bad input: the table
// ---------------------------------------------------------------------------------------

/// How a case corrupts the clean walk. Every corruption starts [`INJECT_MS`] into its case
/// (early in the right stance, right leg loaded, left in swing) and ends within 150 ms.
#[derive(Clone, Copy)]
enum Corrupt {
    /// Nothing: the fixture's own check.
    Clean,
    /// Seven plate frames 20 ms apart, each with one field of the right plate set to the
    /// value: force_n[0..3], cop_m[0..3], free_moment_nm.
    PlateFields(f64),
    /// One plate frame changed; the second argument is the frame sent before it.
    Plate(fn(&mut ForcePlateFrame, &ForcePlateFrame)),
    /// One extra plate frame sent right after a clean one (which it is given).
    StrayPlate(fn(&ForcePlateFrame) -> ForcePlateFrame),
    /// Twelve kinematics frames, each with one pose field set to the value: origin_m[0..3],
    /// rotation[0..9], on segment i mod 7 (every segment, every field).
    PoseFields(f64),
    /// One kinematics frame changed; the second argument is the one sent before it.
    Pose(fn(&mut KinematicsFrame, &KinematicsFrame)),
    /// One extra kinematics frame sent right after a clean one.
    StrayPose(fn(&KinematicsFrame) -> KinematicsFrame),
    /// No kinematics for 200 ms (19 frames not sent; seq runs on as for lost frames).
    KinematicsSilence,
    /// A second publisher (another node) interleaves 50 frames of its own stream. genud
    /// takes the two publishers' frames in whatever order iceoryx2 hands them over, so
    /// several of the second stream's frames may arrive in a row and look like a stream of
    /// their own: no frame's bits are pinned, only that the intrusion shows (`once`), costs
    /// no gaps, and the first stream is clean after it.
    SecondPublisher,
    /// Both streams restart: seq back to 0, the clock running on.
    Restart,
}

/// A status counter's expected change over one case.
#[derive(Clone, Copy, Debug)]
enum Count {
    Exactly(u64),
    AtLeast(u64),
    /// Not pinned down (it depends on delivery order).
    Any,
}

/// One bad-input case: what is corrupted, and what genud must show for it.
struct BadInput {
    name: &'static str,
    corrupt: Corrupt,
    /// Bits every output frame of the bad input carries (either leg); 0: they stay clean.
    bits: u32,
    /// Bits that must show on at least one output frame of the case.
    once: u32,
    /// Bits a step of the case must carry.
    step: u32,
    /// Changes of the [`WATCHED`] counters; a watched counter not named must not change.
    counts: &'static [(&'static str, Count)],
}

/// Status counters whose change every case pins down.
const WATCHED: [&str; 5] = [
    "gaps",
    "rejected",
    "outliers",
    "discontinuities",
    "kinematics_rejected",
];

use Corrupt::*;
use Count::{Any, AtLeast, Exactly};

const NAN: f64 = f64::NAN;
const INF: f64 = f64::INFINITY;
const MS: u64 = 1_000_000;

/// A frame with every byte zero (`Default` would give identity rotations).
fn zero_pose() -> KinematicsFrame {
    let mut f = KinematicsFrame::default();
    for s in f.segments.iter_mut() {
        s.rotation = [0.0; 9];
    }
    f
}

const SHANK_R: usize = Segment::ShankRight as usize;

/// The suite. The `u64::MAX` cases come last, the seq last of all: before each stream had a
/// course (`genu_daemon::course`) they poisoned what followed them (a time stamp of u64::MAX
/// made every later frame "non-monotonic"; a seq of u64::MAX added ~2^64 to `gaps`, which
/// overflowed and panicked a debug genud), and last they still cannot hide a regression.
///
/// Stray frames are extra frames between two clean ones, so nothing is lost and `gaps` must
/// not move; replaced frames (`Plate`, `Pose`) keep their slot and seq.
#[rustfmt::skip] // One case per two lines: the suite reads as the table.
const BAD_INPUTS: &[BadInput] = &[
    BadInput { name: "clean walking (the fixture itself)", corrupt: Clean,
               bits: 0, once: 0, step: 0, counts: &[] },
    BadInput { name: "NaN in every plate field", corrupt: PlateFields(NAN),
               bits: NON_FINITE, once: 0, step: 0, counts: &[(REJ, Exactly(7))] },
    BadInput { name: "+Inf in every plate field", corrupt: PlateFields(INF),
               bits: NON_FINITE, once: 0, step: 0, counts: &[(REJ, Exactly(7))] },
    BadInput { name: "-Inf in every plate field", corrupt: PlateFields(-INF),
               bits: NON_FINITE, once: 0, step: 0, counts: &[(REJ, Exactly(7))] },
    BadInput { name: "|F| = 1e6 N", corrupt: Plate(|f, _| f.plates[0].force_n = [0.0, 0.0, 1e6]),
               bits: FORCE_RANGE, once: 0, step: 0, counts: &[(REJ, Exactly(1))] },
    BadInput { name: "COP 10 m from the plate", corrupt: Plate(|f, _| f.plates[0].cop_m[0] += 10.0),
               bits: COP_OUTSIDE, once: 0, step: 0, counts: &[(REJ, Exactly(1))] },
    BadInput { name: "time backwards (5 ms)", corrupt: Plate(|f, p| f.t_ns = p.t_ns - 5 * MS),
               bits: OUTLIER | NON_MONOTONIC, once: 0, step: 0, counts: &[(REJ, Exactly(1)), (OUT, Exactly(1))] },
    BadInput { name: "t_ns = 0", corrupt: Plate(|f, _| f.t_ns = 0),
               bits: OUTLIER | NON_MONOTONIC, once: 0, step: 0, counts: &[(REJ, Exactly(1)), (OUT, Exactly(1))] },
    BadInput { name: "duplicate seq (a frame sent twice)", corrupt: StrayPlate(|p| *p),
               bits: OUTLIER | DUPLICATE, once: 0, step: 0, counts: &[(REJ, Exactly(1)), (OUT, Exactly(1))] },
    BadInput { name: "seq + 1000 (a stray frame)", corrupt: StrayPlate(|p| ForcePlateFrame { seq: p.seq + 1000, t_ns: p.t_ns + MS / 2, ..*p }),
               bits: OUTLIER | SEQ_GAP, once: 0, step: 0, counts: &[(REJ, Exactly(1)), (OUT, Exactly(1))] },
    BadInput { name: "stray seq 0", corrupt: StrayPlate(|p| ForcePlateFrame { seq: 0, t_ns: p.t_ns + MS / 2, ..*p }),
               bits: OUTLIER | DUPLICATE, once: 0, step: 0, counts: &[(REJ, Exactly(1)), (OUT, Exactly(1))] },
    BadInput { name: "kinematics silent 200 ms in stance", corrupt: KinematicsSilence,
               bits: STALE, once: RESTART, step: STEP_INTERRUPTED, counts: &[(DISC, Exactly(1))] },
    BadInput { name: "segment invalid (valid_mask bit cleared)", corrupt: Pose(|f, _| f.valid_mask &= !Segment::ShankRight.bit()),
               bits: SEGMENT_INVALID, once: 0, step: 0, counts: &[] },
    BadInput { name: "non-orthonormal rotation", corrupt: Pose(|f, _| f.segments[SHANK_R].rotation.iter_mut().for_each(|v| *v *= 1.5)),
               bits: SEGMENT_INVALID, once: 0, step: 0, counts: &[(KREJ, Exactly(1))] },
    BadInput { name: "all-zero rotation", corrupt: Pose(|f, _| f.segments[SHANK_R].rotation = [0.0; 9]),
               bits: SEGMENT_INVALID, once: 0, step: 0, counts: &[(KREJ, Exactly(1))] },
    BadInput { name: "translation of 1e9 m", corrupt: Pose(|f, _| f.segments[SHANK_R].origin_m[0] = 1e9),
               bits: IMPLAUSIBLE | SEGMENT_INVALID, once: 0, step: 0, counts: &[(KREJ, Any)] },
    BadInput { name: "joint gap of 1.5 m", corrupt: Pose(|f, _| f.segments[SHANK_R].origin_m[0] += 1.5),
               bits: IMPLAUSIBLE | SEGMENT_INVALID, once: 0, step: 0, counts: &[(KREJ, Any)] },
    BadInput { name: "NaN in every pose field", corrupt: PoseFields(NAN),
               bits: SEGMENT_INVALID, once: 0, step: 0, counts: &[(KREJ, Exactly(12))] },
    BadInput { name: "+Inf in every pose field", corrupt: PoseFields(INF),
               bits: SEGMENT_INVALID, once: 0, step: 0, counts: &[(KREJ, Exactly(12))] },
    BadInput { name: "-Inf in every pose field", corrupt: PoseFields(-INF),
               bits: SEGMENT_INVALID, once: 0, step: 0, counts: &[(KREJ, Exactly(12))] },
    BadInput { name: "all-zero plate frame (stray)", corrupt: StrayPlate(|_| ForcePlateFrame::default()),
               bits: OUTLIER | DUPLICATE | NON_MONOTONIC, once: 0, step: 0, counts: &[(REJ, Exactly(1)), (OUT, Exactly(1))] },
    BadInput { name: "all-zero pose frame (stray)", corrupt: StrayPose(|_| zero_pose()),
               bits: 0, once: 0, step: 0, counts: &[(KREJ, Exactly(1)), (OUT, Exactly(1))] },
    BadInput { name: "garbage PlateReading::flags", corrupt: Plate(|f, _| f.plates[0].flags = 0xdead_beef),
               bits: PLATE_FLAGGED, once: 0, step: 0, counts: &[(REJ, Exactly(1))] },
    BadInput { name: "plate_count = 99", corrupt: Plate(|f, _| f.plate_count = 99),
               bits: PLATE_FLAGGED, once: 0, step: 0, counts: &[(REJ, Exactly(1))] },
    BadInput { name: "garbage in plate reserved fields", corrupt: Plate(|f, _| { f.reserved = u32::MAX; f.plates.iter_mut().for_each(|r| r.reserved = 0xdead_beef) }),
               bits: 0, once: 0, step: 0, counts: &[] },
    BadInput { name: "garbage in KinematicsFrame::reserved", corrupt: Pose(|f, _| f.reserved = u32::MAX),
               bits: 0, once: 0, step: 0, counts: &[] },
    BadInput { name: "a second publisher on the same service", corrupt: SecondPublisher,
               bits: 0, once: OUTLIER, step: 0, counts: &[(REJ, Any), (OUT, AtLeast(1)), (DISC, Any)] },
    BadInput { name: "kinematics time backwards (5 ms)", corrupt: Pose(|f, p| f.t_ns = p.t_ns - 5 * MS),
               bits: 0, once: 0, step: 0, counts: &[(KREJ, Exactly(1)), (OUT, Exactly(1))] },
    BadInput { name: "kinematics seq + 1000 (a stray frame)", corrupt: StrayPose(|p| KinematicsFrame { seq: p.seq + 1000, t_ns: p.t_ns + 5 * MS, ..*p }),
               bits: 0, once: 0, step: 0, counts: &[(KREJ, Exactly(1)), (OUT, Exactly(1))] },
    BadInput { name: "publisher restart (seq to 0, clock runs on)", corrupt: Restart,
               bits: OUTLIER | DUPLICATE, once: RESTART, step: STEP_INTERRUPTED, counts: &[(REJ, Exactly(1)), (OUT, Exactly(2)), (DISC, Exactly(2)), (KREJ, Exactly(1))] },
    BadInput { name: "kinematics t_ns = u64::MAX", corrupt: Pose(|f, _| f.t_ns = u64::MAX),
               bits: 0, once: 0, step: 0, counts: &[(KREJ, Exactly(1)), (OUT, Exactly(1))] },
    BadInput { name: "plate t_ns = u64::MAX", corrupt: Plate(|f, _| f.t_ns = u64::MAX),
               bits: OUTLIER, once: 0, step: 0, counts: &[(REJ, Exactly(1)), (OUT, Exactly(1))] },
    BadInput { name: "seq = u64::MAX (a stray frame)", corrupt: StrayPlate(|p| ForcePlateFrame { seq: u64::MAX, t_ns: p.t_ns + MS / 2, ..*p }),
               bits: OUTLIER | SEQ_GAP, once: 0, step: 0, counts: &[(REJ, Exactly(1)), (OUT, Exactly(1))] },
];

// Short names for the table.
use flags::{
    COP_OUTSIDE, DUPLICATE_SEQ as DUPLICATE, FORCE_RANGE, NON_FINITE,
    NON_MONOTONIC_TIME as NON_MONOTONIC, PLATE_FLAGGED, SEGMENT_INVALID, SEQ_GAP,
    STALE_KINEMATICS as STALE,
};
use flags::{
    POSE_IMPLAUSIBLE as IMPLAUSIBLE, STREAM_OUTLIER as OUTLIER, STREAM_RESTART as RESTART,
};
const REJ: &str = "rejected";
const OUT: &str = "outliers";
const DISC: &str = "discontinuities";
const KREJ: &str = "kinematics_rejected";

/// Where in its case a corruption starts, ms: the right leg is 150 ms into its stance.
const INJECT_MS: u64 = 150;
/// A case is two gait cycles: after the corruption, one whole stance of each leg.
const CASE_MS: u64 = 2000;
/// Output must be clean again this long after the last bad input, ms.
const SETTLE_MS: u64 = 100;
/// Frames the second publisher sends.
const SECOND_PUBLISHER_FRAMES: u64 = 50;
/// The clean streams' first seqs, so that stray seqs (0, +1000) are far off them.
const PLATE_SEQ_BASE: u64 = 1_000_000;
const POSE_SEQ_BASE: u64 = 100_000;
const SECOND_SEQ_BASE: u64 = 500;
/// The table is sent at twice real time: stamps keep their 1 ms steps, the recorder keeps
/// half a second of slack in its queue.
const SPEED: f64 = 2.0;

/// One plate frame as sent.
#[derive(Debug, Clone, Copy)]
struct Sent {
    seq: u64,
    /// Milliseconds into its case.
    slot: u64,
    /// Output of the bad input: must carry the case's bits.
    bad: bool,
}

/// What one case sent.
struct CaseRun {
    plates: Vec<Sent>,
    poses: u64,
    t_start_ns: u64,
    t_end_ns: u64,
    /// Output from here on must be clean again, ms into the case.
    settle_slot: u64,
    /// Outputs may come out in another order (two publishers).
    interleaved: bool,
}

/// The crafted stream never runs more than this many plate frames ahead of genud's output.
/// genud drains every queued pose whenever it takes a plate frame, into a 32-pose history
/// (320 ms at 100 Hz): a genud more than that far behind its plate queue finds none of the
/// poses its frames need and flags them `no_kinematics` (see the burst test). The table is
/// about validation, not throughput, so it keeps genud's backlog well inside that.
const MAX_AHEAD: u64 = 150;

/// The crafted stream: the clean walk, stamped, numbered and paced, with the corruptions.
struct Stream {
    walk: WalkInPlace,
    a: Crafter,
    /// Counts genud's output, for [`MAX_AHEAD`].
    tap: Tap,
    /// Plate frames sent by every publisher of the stream, less those genud dropped (see
    /// [`Stream::resync`]): what should have come out.
    sent: u64,
    prefix: String,
    t0_ns: u64,
    /// Next plate slot, ms since t0.
    slot: u64,
    plate_seq: u64,
    pose_seq: u64,
    prev_plate: ForcePlateFrame,
    prev_pose: KinematicsFrame,
    pace_from: (Instant, u64),
}

impl Stream {
    fn new(prefix: &str) -> Stream {
        Stream {
            walk: WalkInPlace::default(),
            a: Crafter::open(prefix, "craft"),
            tap: Tap::counting(prefix),
            sent: 0,
            prefix: prefix.to_string(),
            t0_ns: monotonic_ns(),
            slot: 0,
            plate_seq: PLATE_SEQ_BASE,
            pose_seq: POSE_SEQ_BASE,
            prev_plate: ForcePlateFrame::default(),
            prev_pose: KinematicsFrame::default(),
            pace_from: (Instant::now(), 0),
        }
    }

    fn t(&self, slot: u64) -> u64 {
        self.t0_ns + slot * PLATE_PERIOD_NS
    }

    /// Sleeps until `slot` is due at [`SPEED`], counted from the last [`Stream::repace`].
    fn pace(&self, slot: u64) {
        let (at, from) = self.pace_from;
        let due = at + Duration::from_secs_f64((slot - from) as f64 * 1e-3 / SPEED);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
    }

    /// Waits until genud's output is within [`MAX_AHEAD`] frames of what was sent; false
    /// when it does not get there within 5 s (genud stalled or died).
    fn keep_within_reach(&self) -> bool {
        let deadline = Instant::now() + Duration::from_secs(5);
        while self.sent > self.tap.received() + MAX_AHEAD {
            if Instant::now() > deadline {
                return false;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        true
    }

    /// Waits until genud's output stops growing, then takes what came out as the new
    /// reference for [`MAX_AHEAD`]: after a burst genud has dropped frames its queue could
    /// not hold, and those never come out.
    fn resync(&mut self) {
        let mut last = self.tap.received();
        loop {
            std::thread::sleep(Duration::from_millis(300));
            let now = self.tap.received();
            if now == last {
                break;
            }
            last = now;
        }
        self.sent = last;
    }

    /// Restarts the pacing clock (after a pause, so the stream does not rush to catch up).
    fn repace(&mut self) {
        self.pace_from = (Instant::now(), self.slot);
    }

    fn pose(&mut self, f: KinematicsFrame) {
        self.a.pose(f);
        self.prev_pose = f;
    }

    fn plate(&mut self, f: ForcePlateFrame) {
        self.a.plate(f);
        self.sent += 1;
        self.prev_plate = f;
    }

    /// Sends one case: `CASE_MS` of walking with `corrupt` applied.
    fn run(&mut self, corrupt: Corrupt) -> CaseRun {
        let second =
            matches!(corrupt, SecondPublisher).then(|| Crafter::open(&self.prefix, "craft-b"));
        let first_slot = self.slot;
        let mut run = CaseRun {
            plates: Vec::with_capacity(CASE_MS as usize + 64),
            poses: 0,
            t_start_ns: self.t(first_slot),
            t_end_ns: self.t(first_slot + CASE_MS),
            settle_slot: INJECT_MS + SETTLE_MS,
            interleaved: second.is_some(),
        };
        let mut last_bad_slot = None;
        let mut bad_pose_slots = Vec::new();
        let mut reachable = true;
        for rel in 0..CASE_MS {
            let slot = self.slot;
            self.slot += 1;
            if rel % 10 == 0 {
                self.pace(slot);
                reachable = reachable && self.keep_within_reach();
            }
            let t = self.t(slot);
            let inject = rel.checked_sub(INJECT_MS);
            if slot.is_multiple_of(PLATES_PER_POSE) {
                let mut k = self.walk.kinematics();
                k.seq = self.pose_seq;
                k.t_ns = t;
                self.pose_seq += 1;
                let mut send = true;
                let mut bad = false;
                match (corrupt, inject) {
                    (PoseFields(v), Some(d)) if d < 120 => {
                        let i = (d / 10) as usize;
                        let s = &mut k.segments[i % 7];
                        if i < 3 {
                            s.origin_m[i] = v;
                        } else {
                            s.rotation[i - 3] = v;
                        }
                        bad = true;
                    }
                    (Pose(f), Some(0)) => {
                        f(&mut k, &self.prev_pose);
                        bad = true;
                    }
                    (KinematicsSilence, Some(d)) if d < 190 => send = false,
                    (Restart, Some(0)) => {
                        k.seq = 0;
                        self.pose_seq = 1;
                    }
                    _ => {}
                }
                if send {
                    self.pose(k);
                    run.poses += 1;
                }
                if let (StrayPose(f), Some(0)) = (corrupt, inject) {
                    let x = f(&k);
                    self.a.pose(x);
                    run.poses += 1;
                    bad = true;
                }
                if bad {
                    bad_pose_slots.push(rel);
                }
            }
            let mut p = self.walk.plates(t - self.t0_ns);
            p.seq = self.plate_seq;
            p.t_ns = t;
            self.plate_seq += 1;
            // A plate frame is bad when it is corrupted itself or uses a bad pose.
            let mut bad = bad_pose_slots.contains(&(rel - rel % PLATES_PER_POSE));
            match (corrupt, inject) {
                (PlateFields(v), Some(d)) if d < 140 && d % 20 == 0 => {
                    let i = (d / 20) as usize;
                    let r = &mut p.plates[0];
                    match i {
                        0..3 => r.force_n[i] = v,
                        3..6 => r.cop_m[i - 3] = v,
                        _ => r.free_moment_nm = v,
                    }
                    bad = true;
                }
                (Plate(f), Some(0)) => {
                    f(&mut p, &self.prev_plate);
                    bad = true;
                }
                (Restart, Some(0)) => {
                    p.seq = 0;
                    self.plate_seq = 1;
                    bad = true;
                }
                // Stale once the last pose (10 ms before the silence) is over 50 ms old,
                // until the first pose after it; a few ms of margin at both ends.
                (KinematicsSilence, Some(d)) if (45..185).contains(&d) => bad = true,
                _ => {}
            }
            self.plate(p);
            run.plates.push(Sent {
                seq: p.seq,
                slot: rel,
                bad,
            });
            if bad {
                last_bad_slot = Some(rel);
            }
            match (corrupt, inject, &second) {
                (StrayPlate(f), Some(0), _) => {
                    let x = f(&p);
                    self.a.plate(x);
                    self.sent += 1;
                    run.plates.push(Sent {
                        seq: x.seq,
                        slot: rel,
                        bad: true,
                    });
                }
                (SecondPublisher, Some(d), Some(b)) if d < SECOND_PUBLISHER_FRAMES => {
                    // Another rig's idle plates, on the same clock, half a period later.
                    let x = ForcePlateFrame {
                        seq: SECOND_SEQ_BASE + d,
                        t_ns: t + PLATE_PERIOD_NS / 2,
                        plate_count: 2,
                        ..Default::default()
                    };
                    b.plate(x);
                    self.sent += 1;
                    run.plates.push(Sent {
                        seq: x.seq,
                        slot: rel,
                        bad: false,
                    });
                    last_bad_slot = Some(rel);
                }
                _ => {}
            }
        }
        if let Some(s) = last_bad_slot {
            run.settle_slot = run.settle_slot.max(s + SETTLE_MS);
        }
        // The second publisher leaves with its case.
        drop(second);
        run
    }
}

impl Stream {
    /// Sends `n` clean plate frames (and their poses) as fast as the ports take them: no
    /// pacing, no waiting for genud. Returns the poses sent.
    fn burst(&mut self, n: u64) -> u64 {
        let mut poses = 0;
        for _ in 0..n {
            let slot = self.slot;
            self.slot += 1;
            let t = self.t(slot);
            if slot.is_multiple_of(PLATES_PER_POSE) {
                let mut k = self.walk.kinematics();
                k.seq = self.pose_seq;
                k.t_ns = t;
                self.pose_seq += 1;
                self.pose(k);
                poses += 1;
            }
            let mut p = self.walk.plates(t - self.t0_ns);
            p.seq = self.plate_seq;
            p.t_ns = t;
            self.plate_seq += 1;
            self.plate(p);
        }
        poses
    }
}

/// One output frame as the recorder wrote it (two CSV rows, right and left).
#[derive(Debug, Clone, Copy)]
struct Out {
    seq: u64,
    /// Both legs' quality.
    quality: u32,
    finite: bool,
}

fn outputs(csv: &Csv) -> Vec<Out> {
    let (leg, seq, q) = (csv.col("leg"), csv.col("seq"), csv.col("quality"));
    csv.rows
        .chunks(2)
        .map(|pair| {
            assert!(pair.len() == 2 && pair[0][leg] == "right" && pair[1][leg] == "left");
            assert_eq!(pair[0][seq], pair[1][seq]);
            let finite = pair.iter().all(|r| {
                r.iter()
                    .enumerate()
                    .filter(|(i, _)| *i != leg)
                    .all(|(_, v)| v.parse::<f64>().is_ok_and(f64::is_finite))
            });
            Out {
                seq: pair[0][seq].parse().unwrap(),
                quality: pair[0][q].parse::<u32>().unwrap() | pair[1][q].parse::<u32>().unwrap(),
                finite,
            }
        })
        .collect()
}

/// A recorded step: leg, heel strike and toe-off (s), quality.
struct StepRow {
    leg: String,
    t_on: f64,
    t_off: f64,
    quality: u32,
}

fn step_rows(csv: &Csv) -> Vec<StepRow> {
    let (leg, on, off, q) = (
        csv.col("leg"),
        csv.col("t_heel_strike_s"),
        csv.col("t_toe_off_s"),
        csv.col("quality"),
    );
    csv.rows
        .iter()
        .map(|r| StepRow {
            leg: r[leg].clone(),
            t_on: r[on].parse().unwrap(),
            t_off: r[off].parse().unwrap(),
            quality: r[q].parse().unwrap(),
        })
        .collect()
}

/// `genu status --json`, or `None` when genud does not answer.
fn try_status(d: &Domain) -> Option<serde_json::Value> {
    let out = d.genu_output(
        &["status", "--json", "--timeout", "3"],
        Duration::from_secs(10),
    );
    out.status
        .success()
        .then(|| serde_json::from_slice(&out.stdout).ok())
        .flatten()
}

/// The status once genud has taken every frame sent so far, and whether it got there;
/// `None` when genud stopped answering.
fn settled_status(d: &Domain, plates: u64, poses: u64) -> Option<(serde_json::Value, bool)> {
    let deadline = Instant::now() + Duration::from_secs(15);
    loop {
        let s = try_status(d)?;
        let done = s["frames_in"].as_u64() == Some(plates)
            && s["frames_out"].as_u64() == Some(plates)
            && s["kinematics_in"].as_u64() == Some(poses);
        if done || Instant::now() > deadline {
            return Some((s, done));
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// What one case showed, for the report.
struct Observed {
    /// Bits every bad output frame carried (AND over them) and any of them carried (OR).
    bad_and: u32,
    bad_or: u32,
    deltas: Vec<(&'static str, Option<u64>)>,
    failures: Vec<String>,
}

/// Checks one case against its row of the table.
fn check_case(
    case: &BadInput,
    run: &CaseRun,
    out: Option<&[Out]>,
    steps: &[StepRow],
    before: &serde_json::Value,
    after: &serde_json::Value,
    settled: bool,
) -> Observed {
    let mut failures = Vec::new();
    if !settled {
        failures.push(format!(
            "genud never reported all {} frames of the case: {after}",
            run.plates.len()
        ));
    }
    // Counters.
    let delta = |name: &str| -> Option<u64> {
        Some(after[name].as_u64()?.wrapping_sub(before[name].as_u64()?))
    };
    let mut deltas = Vec::new();
    for name in WATCHED {
        let expected = case
            .counts
            .iter()
            .find(|(n, _)| *n == name)
            .map_or(Exactly(0), |(_, c)| *c);
        let got = delta(name);
        deltas.push((name, got));
        match (got, expected) {
            (_, Any) => {}
            (None, _) => failures.push(format!("status has no `{name}`")),
            (Some(g), Exactly(n)) if g != n => {
                failures.push(format!("{name} changed by {g}, expected {n}"))
            }
            (Some(g), AtLeast(n)) if g < n => {
                failures.push(format!("{name} changed by {g}, expected at least {n}"))
            }
            _ => {}
        }
    }
    for (name, n) in [
        ("frames_in", run.plates.len() as u64),
        ("kinematics_in", run.poses),
    ] {
        if delta(name) != Some(n) {
            failures.push(format!("{name} changed by {:?}, {n} sent", delta(name)));
        }
    }
    if delta("frames_out") != delta("frames_in") {
        failures.push(format!(
            "frames_out changed by {:?}, frames_in by {:?}",
            delta("frames_out"),
            delta("frames_in")
        ));
    }

    let mut bad_and = u32::MAX;
    let mut bad_or = 0;
    let Some(out) = out else {
        failures.push("the recorder did not record the case whole".into());
        return Observed {
            bad_and: 0,
            bad_or: 0,
            deltas,
            failures,
        };
    };
    // One output per input, same seqs, in order (any order with two publishers).
    let mut sent_seqs: Vec<u64> = run.plates.iter().map(|p| p.seq).collect();
    let mut out_seqs: Vec<u64> = out.iter().map(|o| o.seq).collect();
    if run.interleaved {
        sent_seqs.sort_unstable();
        out_seqs.sort_unstable();
    }
    if sent_seqs != out_seqs {
        failures.push("output seqs are not the input seqs".into());
    }
    if out.iter().any(|o| !o.finite) {
        failures.push(format!(
            "{} output frames with a non-finite value",
            out.iter().filter(|o| !o.finite).count()
        ));
    }
    // Match outputs to inputs by position, or by seq where the order may differ.
    let matched: Vec<(Sent, Out)> = if run.interleaved {
        run.plates
            .iter()
            .filter_map(|s| out.iter().find(|o| o.seq == s.seq).map(|o| (*s, *o)))
            .collect()
    } else {
        run.plates
            .iter()
            .copied()
            .zip(out.iter().copied())
            .collect()
    };
    let mut case_or = 0;
    let mut dirty_late = Vec::new();
    for (s, o) in &matched {
        case_or |= o.quality;
        if s.bad {
            bad_and &= o.quality;
            bad_or |= o.quality;
        } else if s.slot >= run.settle_slot && o.quality & INPUT_BITS != 0 {
            dirty_late.push((s.slot, flags::describe(o.quality & INPUT_BITS)));
        }
    }
    let any_bad = run.plates.iter().any(|s| s.bad);
    if !any_bad {
        bad_and = 0;
    }
    if case.bits != 0 && bad_and & case.bits != case.bits {
        failures.push(format!(
            "bad frames carry {} (all) / {} (some), expected {}",
            flags::describe(bad_and),
            flags::describe(bad_or),
            flags::describe(case.bits)
        ));
    }
    if case.bits == 0 && bad_or & INPUT_BITS != 0 {
        failures.push(format!(
            "should pass unflagged, carries {}",
            flags::describe(bad_or & INPUT_BITS)
        ));
    }
    if case_or & case.once != case.once {
        failures.push(format!("no frame carries {}", flags::describe(case.once)));
    }
    if !dirty_late.is_empty() {
        failures.push(format!(
            "{} frames still flagged {SETTLE_MS} ms after the bad input, first at {} ms: {}",
            dirty_late.len(),
            dirty_late[0].0,
            dirty_late[0].1
        ));
    }
    // Steps: the corrupted stance's step carries the case's step bits; after the settle
    // point, each leg has a whole clean step within the case.
    let secs = |ns: u64| ns as f64 * 1e-9;
    let (t_start, t_end) = (secs(run.t_start_ns), secs(run.t_end_ns));
    let t_settle = t_start + run.settle_slot as f64 * 1e-3;
    // From the case's start: an interrupted stance ends at its last frame before the
    // discontinuity, which may be the frame before the injection.
    let mine: Vec<&StepRow> = steps
        .iter()
        .filter(|s| s.t_off > t_start + 1e-6 && s.t_off <= t_end + 1e-6)
        .collect();
    if case.step != 0 && !mine.iter().any(|s| s.quality & case.step == case.step) {
        failures.push(format!(
            "no step carries {}; steps: {:?}",
            flags::describe(case.step),
            mine.iter()
                .map(|s| flags::describe(s.quality))
                .collect::<Vec<_>>()
        ));
    }
    for leg in ["right", "left"] {
        let clean = mine
            .iter()
            .any(|s| s.leg == leg && s.t_on >= t_settle && s.quality & STEP_UNCLEAN == 0);
        if !clean {
            failures.push(format!(
                "no clean {leg} step after the bad input; steps: {:?}",
                mine.iter()
                    .map(|s| format!(
                        "{} {:.3}–{:.3} {}",
                        s.leg,
                        s.t_on - t_start,
                        s.t_off - t_start,
                        flags::describe(s.quality)
                    ))
                    .collect::<Vec<_>>()
            ));
        }
    }
    Observed {
        bad_and,
        bad_or,
        deltas,
        failures,
    }
}

#[test]
fn bad_input_is_flagged_counted_and_never_fatal() {
    let _serial = serial();
    let d = Domain::new("badinput");
    let tmp = TempDir::new("badinput");
    let mut genud = start_genud(&d, &[]);
    let (recorder, frames, steps) = record_in(&d, &tmp, "3600");
    let mut stream = Stream::new(&d.prefix);
    let mut runs = Vec::new();
    let mut statuses = vec![(d.status(), true)];
    let (mut plates, mut poses) = (0u64, 0u64);
    // Where genud died, with its stderr: the cases after it cannot run.
    let mut death: Option<(usize, String)> = None;
    // GENU_FAULTS_ONLY=text runs only the cases whose name contains it (and the fixture's
    // own case), for adjusting the table.
    let only = std::env::var("GENU_FAULTS_ONLY").ok();
    let cases: Vec<&BadInput> = BAD_INPUTS
        .iter()
        .enumerate()
        .filter(|(i, c)| *i == 0 || only.as_ref().is_none_or(|o| c.name.contains(o.as_str())))
        .map(|(_, c)| c)
        .collect();
    for (i, case) in cases.iter().enumerate() {
        stream.repace();
        let run = stream.run(case.corrupt);
        plates += run.plates.len() as u64;
        poses += run.poses;
        runs.push(run);
        // genud must still be there, answer status, and have taken the case whole.
        let settled = settled_status(&d, plates, poses);
        if let (true, Some(s)) = (genud.is_running(), settled) {
            statuses.push(s);
            continue;
        }
        std::thread::sleep(Duration::from_millis(500));
        let out = std::mem::replace(&mut genud, d.genud(&[])).wait_output(Duration::from_secs(10));
        death = Some((
            i,
            format!(
                "{:?}: {}",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            ),
        ));
        break;
    }
    drop(stream);
    let rec = recorder.terminate(Duration::from_secs(30));
    let rec_text = String::from_utf8_lossy(&rec.stderr).into_owned();
    assert!(genud.is_running());

    // GENU_FAULTS_KEEP=dir keeps the recorder's CSVs for a look at the raw output.
    if let Ok(dir) = std::env::var("GENU_FAULTS_KEEP") {
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::copy(&frames, Path::new(&dir).join("frames.csv")).unwrap();
        std::fs::copy(&steps, Path::new(&dir).join("steps.csv")).unwrap();
    }
    let all = Csv::read(&frames);
    let out = outputs(&all);
    let step_csv = step_rows(&Csv::read(&steps));
    let mut offset = 0;
    let mut failed = 0;
    eprintln!(
        "\nbad input: {} cases, recorder: {}",
        cases.len(),
        rec_text.trim()
    );
    eprintln!(
        "{:<44} {:<40} {:<40} counters Δ (gaps rejected outliers discontinuities kinematics_rejected)",
        "case", "expected on bad frames", "observed on all bad frames"
    );
    for (i, (case, run)) in cases.iter().zip(&runs).enumerate() {
        if let Some((at, why)) = death.as_ref().filter(|(at, _)| *at == i) {
            eprintln!("{:<44} FAIL: genud died (case {at}): {why}", case.name);
            failed += 1;
            break;
        }
        let n = run.plates.len();
        // A recorder that died early still wrote what it had; cases past its end are missing.
        let slice = out.get(offset..offset + n);
        offset += n;
        let (before, _) = &statuses[i];
        let (after, settled) = &statuses[i + 1];
        let o = check_case(case, run, slice, &step_csv, before, after, *settled);
        let deltas: Vec<String> = o
            .deltas
            .iter()
            .map(|(_, v)| v.map_or("–".into(), |v| v.to_string()))
            .collect();
        let verdict = if o.failures.is_empty() {
            "PASS".to_string()
        } else {
            format!("FAIL: {}", o.failures.join("; "))
        };
        eprintln!(
            "{:<44} {:<40} {:<40} {:<16} {verdict}",
            case.name,
            flags::describe(case.bits),
            if run.plates.iter().any(|s| s.bad) {
                format!(
                    "{} (any: {})",
                    flags::describe(o.bad_and),
                    flags::describe(o.bad_or)
                )
            } else {
                "-".into()
            },
            deltas.join(" "),
        );
        failed += usize::from(!o.failures.is_empty());
    }
    let out_genud = genud.terminate(Duration::from_secs(20));
    let mut problems = Vec::new();
    if failed > 0 {
        problems.push(format!(
            "{failed} of {} cases failed (table above)",
            cases.len()
        ));
    }
    if !out_genud.status.success() {
        problems.push(format!(
            "genud exit {:?}: {}",
            out_genud.status,
            String::from_utf8_lossy(&out_genud.stderr)
        ));
    }
    if !rec.status.success() || out.len() as u64 != plates {
        problems.push(format!(
            "the recorder wrote {} of {plates} frames: {rec_text}",
            out.len()
        ));
    }
    assert_no_shm_left(&d);
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// An unpaced burst of 100 000 plate frames. The publisher never waits (safe overflow), so
/// when genud is slower than the burst its 1024-deep plate queue overflows: the invariant is
/// that nothing is lost silently. Every frame genud took comes out, and every frame it did
/// not is counted in `gaps` (the recorder, slower still, reports its own losses by seq).
#[test]
fn an_unpaced_burst_of_100k_plate_frames_is_accounted_for() {
    let _serial = serial();
    let d = Domain::new("burst");
    let tmp = TempDir::new("burst");
    let genud = start_genud(&d, &[]);
    let (recorder, frames, _steps) = record_in(&d, &tmp, "3600");
    let mut stream = Stream::new(&d.prefix);
    // Walking first, so the burst lands on a warm pipeline.
    stream.repace();
    let lead = stream.run(Clean);
    let (plates, poses) = (lead.plates.len() as u64, lead.poses);
    let (before, ok) = settled_status(&d, plates, poses).expect("genud stopped answering");
    assert!(ok, "{before}");

    const BURST: u64 = 100_000;
    let started = Instant::now();
    let burst_poses = stream.burst(BURST);
    let send_s = started.elapsed().as_secs_f64();
    stream.resync();
    // Then walking again: output must be clean after the burst.
    stream.repace();
    let tail = stream.run(Clean);
    let sent = BURST + tail.plates.len() as u64;
    let get = |s: &serde_json::Value, n: &str| u64_field(s, n);
    // Settled when every frame is accounted for: taken (frames_in) or counted lost (gaps).
    let deadline = Instant::now() + Duration::from_secs(20);
    let after = loop {
        let s = d.status();
        let accounted = get(&s, "frames_in") + get(&s, "gaps")
            - get(&before, "frames_in")
            - get(&before, "gaps");
        if accounted == sent && s["frames_in"] == s["frames_out"] {
            break s;
        }
        assert!(
            Instant::now() < deadline,
            "{sent} sent, {accounted} accounted for: {s}"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    drop(stream);
    let rec = recorder.terminate(Duration::from_secs(30));
    let rec_text = String::from_utf8_lossy(&rec.stderr).into_owned();
    let delta = |n: &str| get(&after, n) - get(&before, n);
    eprintln!(
        "burst: {BURST} plate frames sent in {send_s:.2} s ({:.0} kHz); genud: frames_in +{}, frames_out +{}, gaps +{}, kinematics_in +{} of {}; recorder: {}",
        BURST as f64 / send_s * 1e-3,
        delta("frames_in"),
        delta("frames_out"),
        delta("gaps"),
        delta("kinematics_in"),
        burst_poses + tail.poses,
        rec_text.trim()
    );
    let out = outputs(&Csv::read(&frames));
    let burst_out = &out[lead.plates.len()..out.len() - tail.plates.len()];
    let no_kin = burst_out
        .iter()
        .filter(|o| o.quality & flags::NO_KINEMATICS != 0)
        .count();
    eprintln!(
        "burst: the recorder wrote {} burst frames, {no_kin} of them flagged no_kinematics",
        burst_out.len()
    );
    assert!(rec.status.success(), "{rec_text}");
    genud.stop();
    assert_no_shm_left(&d);

    assert!(out.iter().all(|o| o.finite), "non-finite output");
    assert_eq!(delta("frames_out"), delta("frames_in"), "{after}");
    // Poses can be lost the same way (a 256-deep queue); they count in `kinematics_gaps`
    // unless the stream then restarts on a new base, so only this much is exact.
    assert!(
        delta("kinematics_in") <= burst_poses + tail.poses,
        "{after}"
    );
    // The recorder's own account closes too: written + missing by seq = every seq.
    assert_eq!(
        record_summary(&rec_text),
        (out.len() as u64, plates + sent - out.len() as u64),
        "{rec_text}"
    );
    // After the burst, the walk is clean again.
    let tail_out = &out[out.len() - tail.plates.len()..];
    let dirty = tail
        .plates
        .iter()
        .zip(tail_out)
        .filter(|(s, o)| s.slot >= SETTLE_MS && o.quality & INPUT_BITS != 0)
        .count();
    assert_eq!(dirty, 0, "frames flagged after the burst");
    // Every pose was delivered before the plate frames that use it, so no frame genud took
    // lacks kinematics. (It drains all queued poses into a 32-pose history whenever it takes
    // a plate frame: behind its plate queue by more than 320 ms, it evicts the poses the
    // frames it is working through need.)
    assert_eq!(
        no_kin,
        0,
        "{no_kin} of {} burst frames flagged no_kinematics, though each one's pose was sent before it",
        burst_out.len()
    );
}

/// (frames written, frames missing by seq) from `genu record`'s summary.
fn record_summary(stderr: &str) -> (u64, u64) {
    let num = |after: &str, before: &str| -> u64 {
        let head = stderr.split(before).next().unwrap_or("");
        head.rsplit(after)
            .next()
            .unwrap_or("")
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("{stderr}"))
    };
    (
        num("record: ", " frames ("),
        num("steps, ", " frames missing by seq"),
    )
}

// ---------------------------------------------------------------------------------------
// 5. Stop signals
// ---------------------------------------------------------------------------------------

/// SIGTERM and then SIGCONT, as a service manager stops a unit, each try on a fresh genud:
/// it must exit cleanly every time. iceoryx2's own handler keeps only the last signal, and
/// SIGCONT overwrote the SIGTERM in 6 of 118 tries before genud read the signals itself.
#[test]
fn sigterm_then_sigcont_always_stops_genud() {
    let _serial = serial();
    let d = Domain::new("sigcont");
    const TRIES: usize = 40;
    let mut rng = XorShift(0x5eed_0000_c047_0001);
    let mut still_running = 0;
    let mut exit_ms = Vec::with_capacity(TRIES);
    for _ in 0..TRIES {
        let mut genud = start_genud(&d, &[]);
        // At random moments of the hot loop's tick; every other try sends the two signals
        // back to back (both are then pending at once, and SIGCONT is handled last), the
        // others up to 100 µs apart.
        std::thread::sleep(Duration::from_micros(rng.range(0, 100_000)));
        let gap_us = if rng.next().is_multiple_of(2) {
            0
        } else {
            rng.range(1, 100)
        };
        let sent = Instant::now();
        genud.signal(libc::SIGTERM);
        if gap_us > 0 {
            std::thread::sleep(Duration::from_micros(gap_us));
        }
        genud.signal(libc::SIGCONT);
        while genud.is_running() && sent.elapsed() < Duration::from_secs(3) {
            std::thread::sleep(Duration::from_millis(5));
        }
        if genud.is_running() {
            still_running += 1;
            genud.signal(libc::SIGKILL);
            drop(genud);
            continue;
        }
        exit_ms.push(sent.elapsed().as_secs_f64() * 1e3);
        let out = genud.wait_output(Duration::from_secs(5));
        assert!(
            out.status.success(),
            "genud exit {:?}: {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
    }
    exit_ms.sort_by(f64::total_cmp);
    eprintln!(
        "SIGTERM + SIGCONT: {} of {TRIES} stopped, exit after {:.0}–{:.0} ms",
        TRIES - still_running,
        exit_ms.first().unwrap_or(&0.0),
        exit_ms.last().unwrap_or(&0.0)
    );
    assert_eq!(still_running, 0, "genud ignored SIGTERM + SIGCONT");
    assert_no_shm_left(&d);
}

// ---------------------------------------------------------------------------------------
// 6. Faults on the wire against the clean stream
// ---------------------------------------------------------------------------------------

/// A crafted fault on the wire: given a plate frame's slot (ms into the walk), change it or
/// drop it (false); `Some` of the slots it sends unpaced, for a burst.
struct WireFault {
    name: &'static str,
    change: fn(u64, &mut ForcePlateFrame) -> bool,
    unpaced: Option<std::ops::Range<u64>>,
}

/// Plate frames of each wire run: three gait cycles.
const WIRE_SLOTS: u64 = 3000;
/// A restart 300 ms into the right stance of the second cycle.
const RESTART_SLOT: u64 = 1300;

#[rustfmt::skip]
const WIRE_FAULTS: &[WireFault] = &[
    // Two frames of every three lost for 400 ms, then the publisher restarts mid-stance.
    WireFault { name: "lossy link, then a publisher restart", unpaced: None, change: |slot, f| {
        if slot >= RESTART_SLOT { f.seq = slot - RESTART_SLOT; }
        !(800..1200).contains(&slot) || slot % 3 == 0 } },
    WireFault { name: "an unpaced burst of 1500 frames", unpaced: Some(1000..2500), change: |_, _| true },
    WireFault { name: "a storm of 1-ms gaps (every other frame lost for 1 s)", unpaced: None,
        change: |slot, _| !(500..1500).contains(&slot) || slot % 2 == 0 },
    WireFault { name: "plate_count 0 mid-stance", unpaced: None, change: |slot, f| {
        if slot == 1250 { f.plate_count = 0; }
        true } },
];

/// Frame and step bits that say nothing about the input: a clean frame may carry them.
const NOT_ABOUT_INPUT: u32 =
    flags::NO_PLATE | flags::ENVELOPE_APPROXIMATE | flags::RESERVES_USED | flags::MUSCLE_RANGE;

/// The walk, `fault` applied, into a fresh genud; what it published.
fn wire_run(fault: Option<&WireFault>) -> util::craft::TapLog {
    let d = Domain::new("wire");
    let genud = start_genud(&d, &[]);
    let tap = Tap::start(&d.prefix);
    let crafter = Crafter::open(&d.prefix, "craft");
    let walk = WalkInPlace::default();
    let t0 = monotonic_ns();
    let started = Instant::now();
    for slot in 0..WIRE_SLOTS {
        let t = t0 + slot * PLATE_PERIOD_NS;
        let unpaced = fault
            .and_then(|f| f.unpaced.clone())
            .is_some_and(|r| r.contains(&slot));
        if !unpaced && slot % 10 == 0 {
            // Twice real time, as the bad-input table.
            let due = Duration::from_secs_f64(slot as f64 * 1e-3 / SPEED);
            std::thread::sleep(due.saturating_sub(started.elapsed()));
        }
        if slot.is_multiple_of(PLATES_PER_POSE) {
            let mut k = walk.kinematics();
            k.seq = POSE_SEQ_BASE + slot / PLATES_PER_POSE;
            k.t_ns = t;
            crafter.pose(k);
        }
        let mut p = walk.plates(t - t0);
        p.seq = PLATE_SEQ_BASE + slot;
        p.t_ns = t;
        if fault.is_none_or(|f| (f.change)(slot, &mut p)) {
            crafter.plate(p);
        }
    }
    // Until genud's output stops growing.
    let mut last = u64::MAX;
    while tap.received() != last {
        last = tap.received();
        std::thread::sleep(Duration::from_millis(300));
    }
    let mut log = tap.finish();
    drop(crafter);
    genud.stop();
    assert_no_shm_left(&d);
    // Stream time, ns from the walk's start, in place of t_source_ns.
    for f in log.frames.iter_mut() {
        f.frame.t_source_ns -= t0;
    }
    for s in log.steps.iter_mut() {
        s.t_heel_strike_ns -= t0;
        s.t_toe_off_ns -= t0;
    }
    log
}

fn frame_is_clean(f: &genu_schemas::KneeLoadFrame) -> bool {
    (f.quality | f.legs[0].quality | f.legs[1].quality) & !NOT_ABOUT_INPUT == 0
}

/// The largest difference between a clean frame of `faulted` and the clean stream's frame of
/// the same instant (both legs' vertical GRF and medial force, N), and how many were compared.
fn worst_clean_error(clean: &TapLog, faulted: &TapLog) -> (f64, usize) {
    let reference: std::collections::HashMap<u64, &genu_schemas::KneeLoadFrame> = clean
        .frames
        .iter()
        .filter(|t| frame_is_clean(&t.frame))
        .map(|t| (t.frame.t_source_ns, &t.frame))
        .collect();
    let mut worst: f64 = 0.0;
    let mut compared = 0;
    for t in faulted.frames.iter().filter(|t| frame_is_clean(&t.frame)) {
        let Some(c) = reference.get(&t.frame.t_source_ns) else {
            continue;
        };
        compared += 1;
        for (a, b) in t.frame.legs.iter().zip(&c.legs) {
            worst = worst
                .max((a.vertical_grf_n - b.vertical_grf_n).abs())
                .max((a.medial_n - b.medial_n).abs());
        }
    }
    (worst, compared)
}

/// The clean steps of `faulted` that the clean stream does not have (same leg, stance and
/// first peak within 8 N).
fn false_clean_steps(clean: &TapLog, faulted: &TapLog) -> Vec<String> {
    let unclean = STEP_UNCLEAN | flags::FILTER_SETTLING | flags::SOLVER_FALLBACK;
    faulted
        .steps
        .iter()
        .filter(|s| s.quality & unclean == 0)
        .filter(|s| {
            !clean.steps.iter().any(|c| {
                c.leg == s.leg
                    && c.t_heel_strike_ns == s.t_heel_strike_ns
                    && c.t_toe_off_ns == s.t_toe_off_ns
                    && (c.peak1_medial_n - s.peak1_medial_n).abs() < 8.0
            })
        })
        .map(|s| {
            format!(
                "leg {} {:.0}–{:.0} ms, peak1 {:.0} N, {}",
                s.leg,
                s.t_heel_strike_ns as f64 * 1e-6,
                s.t_toe_off_ns as f64 * 1e-6,
                s.peak1_medial_n,
                flags::describe(s.quality)
            )
        })
        .collect()
}

/// Each wire fault on a fresh genud against the clean walk on another: no frame or step
/// published clean carries the fault's error. 8 N is 1 % of the walk's ~800 N loads, what a
/// settled filter may still hold of a disturbance that size.
#[test]
fn faults_on_the_wire_never_give_a_clean_wrong_number() {
    let _serial = serial();
    let clean = wire_run(None);
    let mut failures = Vec::new();
    for fault in WIRE_FAULTS {
        let log = wire_run(Some(fault));
        let (worst, compared) = worst_clean_error(&clean, &log);
        let false_steps = false_clean_steps(&clean, &log);
        let flagged = log
            .frames
            .iter()
            .filter(|t| !frame_is_clean(&t.frame))
            .count();
        eprintln!(
            "{:<56} {} frames out, {flagged} flagged; {compared} clean compared, worst {worst:.2} N; {} steps, {} clean and false",
            fault.name,
            log.frames.len(),
            log.steps.len(),
            false_steps.len()
        );
        if worst >= 8.0 || compared < 1000 {
            failures.push(format!(
                "{}: worst {worst:.2} N over {compared} clean frames",
                fault.name
            ));
        }
        if !false_steps.is_empty() {
            failures.push(format!("{}: {false_steps:?}", fault.name));
        }
        if fault.name.starts_with("plate_count") {
            let stances = |l: &TapLog| -> Vec<(u32, u64, u64)> {
                l.steps
                    .iter()
                    .map(|s| (s.leg, s.t_heel_strike_ns, s.t_toe_off_ns))
                    .collect()
            };
            if stances(&log) != stances(&clean) {
                failures.push(format!(
                    "{}: the stances split: {:?}",
                    fault.name,
                    stances(&log)
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
