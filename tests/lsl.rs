//! The whole live path over Lab Streaming Layer, real processes on loopback: pylsl outlets
//! play the bundled Vicon trial's raw markers (200 Hz) and plate forces (1 kHz) in real time
//! (`genu lsl play`, fed by `genu replay --markers` on its own domain); `genu lsl in` turns
//! them into P/markers and P/force_plates; `genu track` calibrates from the static trial,
//! announces the trial's subject and tracks; genud computes; `genu lsl out` publishes
//! KneeLoad and KneeSteps; a pylsl inlet collects them. Its steps must agree with
//! `genu analyze` of the same trial within 2 %, with no seq lost and every step there.
//!
//! The interpreter is `GENU_PYTHON` or the repository's `.venv` (see `util::python`).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod util;

use std::process::Stdio;
use std::time::{Duration, Instant};

use util::python::{python, repo};
use util::{Domain, Proc, TempDir, start_genud};

const LONG: Duration = Duration::from_secs(180);

/// `python -m genu.lsl ARGS` as a child killed if the test fails.
fn bridge(args: &[&str]) -> Proc {
    let child = python()
        .command()
        .args(["-m", "genu.lsl"])
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    Proc {
        name: "genu.lsl",
        child: Some(child),
    }
}

/// The lines of a bridge's stderr that start with `lsl: <what>`.
fn said(stderr: &[u8], what: &str) -> Vec<String> {
    String::from_utf8_lossy(stderr)
        .lines()
        .filter(|l| l.starts_with(&format!("lsl: {what}")))
        .map(str::to_string)
        .collect()
}

fn wait_for_file(path: &std::path::Path, what: &str) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while !path.exists() {
        assert!(Instant::now() < deadline, "{what} never happened");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn a_trial_streamed_over_lsl_gives_the_offline_steps_back_over_lsl() {
    let _quiet = util::timing_lock();
    let py = python();
    let source = Domain::new("lslsrc");
    let d = Domain::new("lsl");
    let tmp = TempDir::new("lsl");
    let data = repo().join("data/vicon-walking");
    let trial = data.join("trial.toml");
    let config = tmp.path("genu.toml");
    // A budget no frame reaches, so live equals offline exactly; and a pose wait that covers
    // LSL in and the tracker (behind two bridges a pose comes milliseconds after its plates).
    std::fs::write(
        &config,
        "[solver]\nbudget_us = 1000000\n[signals]\nkinematics_wait_ms = 100\n",
    )
    .unwrap();
    let host_out = py.output(&["-c", "import socket; print(socket.gethostname())"]);
    let host = String::from_utf8_lossy(&host_out.stdout).trim().to_string();

    let genud = start_genud(&d, &["--config", config.to_str().unwrap()]);
    let track = d.genu(&[
        "track",
        "--marker-set",
        "vicon-walking",
        "--static",
        data.join("walking_1.c3d").to_str().unwrap(),
        "--subject-settings",
        trial.to_str().unwrap(),
    ]);
    // The tracker's subject is in force before any frame: genud names its session.
    d.status_until(LONG, |s| s["subject_session_id"] != "0000000000000000");
    let out = bridge(&["out", "--prefix", &d.prefix, "--rate", "1000"]);
    let collected = tmp.path("collected.json");
    let ready = tmp.path("collector-ready");
    let collector = py.spawn_test_script(
        "lsl_collect.py",
        &[
            &d.prefix,
            collected.to_str().unwrap(),
            "4",
            ready.to_str().unwrap(),
        ],
    );
    wait_for_file(&ready, "the LSL collector connecting");
    let stream = |what: &str| format!("source_id=genu:{host}:{}:{what}", source.prefix);
    let lsl_in = bridge(&[
        "in",
        "--prefix",
        &d.prefix,
        "--markers",
        &stream("mocap"),
        "--forces",
        &stream("force"),
    ]);
    let play = bridge(&["play", "--prefix", &source.prefix]);
    // The recording into the player's domain, faster than real time: the player plays it
    // back at its own rates once `genu lsl in` is connected.
    let replay = source.genu_output(
        &[
            "replay",
            trial.to_str().unwrap(),
            "--markers",
            "--speed",
            "4",
        ],
        LONG,
    );
    assert!(
        replay.status.success(),
        "{}",
        String::from_utf8_lossy(&replay.stderr)
    );
    let played = play.wait_output(LONG);
    assert!(
        played.status.success(),
        "{}",
        String::from_utf8_lossy(&played.stderr)
    );
    let collector = collector.wait_output(LONG);
    assert!(
        collector.status.success(),
        "{}",
        String::from_utf8_lossy(&collector.stderr)
    );
    let lsl_in = lsl_in.stop();
    let out = out.stop();
    let track = track.stop();
    let status = d.status();
    genud.stop();
    d.assert_clean();
    source.assert_clean();

    for line in said(&played.stderr, "play")
        .into_iter()
        .chain(said(&lsl_in.stderr, ""))
        .chain(said(&out.stderr, "out"))
    {
        eprintln!("{line}");
    }
    eprintln!("{}", String::from_utf8_lossy(&track.stderr).trim());
    let got: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&collected).unwrap()).unwrap();
    eprintln!(
        "LSL client: {} KneeLoad samples, acquisition → client p50 {:.0} µs, p99 {:.0} µs",
        got["frames"], got["acquisition_to_client_p50_us"], got["acquisition_to_client_p99_us"]
    );
    eprintln!(
        "genud: receive → publish p99 {:.1} µs since start; {} frames held for a pose, {} waited in vain; body weight {} N",
        status["latency_total_p99_ns"].as_f64().unwrap() / 1e3,
        status["kinematics_waits"],
        status["kinematics_wait_timeouts"],
        status["body_weight_n"]
    );

    // Every plate frame of the trial came back, in order, none lost.
    let offline = util::analyze_steps(&trial, &config, &tmp.path("offline"));
    let frames = got["frames"].as_u64().unwrap();
    assert!(frames >= 8000, "{frames} frames");
    assert_eq!(got["missing"], 0, "{got}");
    assert_eq!(got["out_of_order"], 0);
    assert_eq!(got["first_seq"], 0);
    assert_eq!(got["last_seq"].as_u64().unwrap(), frames - 1);
    assert_eq!(status["kinematics_wait_timeouts"], 0, "{status}");
    // The subject came with the tracker: 62.6 kg.
    assert!((status["body_weight_n"].as_f64().unwrap() - 62.6 * 9.80665).abs() < 1e-6);

    // Every step, each within 2 % of offline.
    let steps = got["steps"].as_array().unwrap();
    assert_eq!(steps.len(), offline.rows.len(), "steps over LSL vs offline");
    for (live, off) in steps.iter().zip(&offline.rows) {
        let off_f = |name: &str| off[offline.col(name)].parse::<f64>().unwrap();
        let leg = if off[offline.col("leg")] == "right" {
            0.0
        } else {
            1.0
        };
        assert_eq!(live["leg"].as_f64().unwrap(), leg);
        for name in ["peak1_medial_n", "peak2_medial_n", "peak_kam_nm"] {
            let (a, b) = (live[name].as_f64().unwrap(), off_f(name));
            assert!(
                (a - b).abs() <= 0.02 * b.abs(),
                "{name}: {a} over LSL, {b} offline"
            );
        }
    }
}

#[test]
fn an_lsl_emg_stream_reaches_p_emg_by_label_on_the_monotonic_clock() {
    use genu_schemas::EmgFrame;
    use genu_schemas::clock::monotonic_ns;
    use genu_schemas::ports::Session;

    let py = python();
    let d = Domain::new("lslemg");
    let host_out = py.output(&["-c", "import socket; print(socket.gethostname())"]);
    let host = String::from_utf8_lossy(&host_out.stdout).trim().to_string();
    let source_id = format!("genu-test-emg:{host}:{}", d.prefix);
    let session = Session::open(&d.prefix, "test-emg").unwrap();
    let inbox = session
        .inbox::<EmgFrame>(genu_schemas::services::Topic::Emg.qos().max_buffer, 0)
        .unwrap();
    let lsl_in = bridge(&[
        "in",
        "--prefix",
        &d.prefix,
        "--markers",
        "none",
        "--forces",
        "none",
        "--emg",
        &format!("source_id={source_id}"),
        "--emg-channels",
        "EMG1,EMG2",
    ]);
    const SAMPLES: u64 = 2000;
    let mut source = py.spawn_test_script("lsl_emg_source.py", &[&source_id, &SAMPLES.to_string()]);
    // Collect until every sample came (or a minute passed).
    let mut frames = Vec::new();
    let mut late_ns = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut got = 0;
    while got < SAMPLES && Instant::now() < deadline {
        match inbox
            .next_within(&session, Duration::from_millis(100))
            .unwrap()
        {
            Some(f) => {
                let last = f.t_ns[f.sample_count as usize - 1];
                late_ns.push(monotonic_ns() as i64 - last as i64);
                got += u64::from(f.sample_count);
                frames.push(f);
            }
            None => continue,
        }
    }
    // The outlet goes when its stdin closes.
    drop(source.child.as_mut().unwrap().stdin.take());
    let source = source.wait_output(LONG);
    let lsl_in = lsl_in.stop();
    drop(inbox);
    drop(session);
    d.assert_clean();
    let log = String::from_utf8_lossy(&lsl_in.stderr);
    assert!(
        source.status.success(),
        "{}",
        String::from_utf8_lossy(&source.stderr)
    );
    assert_eq!(got, SAMPLES, "{log}");

    // In order, none lost, the two asked channels by label (EMG1 is sample k's k, EMG2 its
    // −k), named by their id; the trigger left out.
    let id = genu_schemas::emg::channels_id(&["EMG1", "EMG2"]);
    let mut k = 0u64;
    for f in &frames {
        assert_eq!(f.seq, k, "{log}");
        assert_eq!((f.channel_count, f.channels_id), (2, id));
        for i in 0..f.sample_count as usize {
            assert_eq!(f.signal_v[i][..2], [k as f64, -(k as f64)]);
            assert_eq!(f.valid_mask[i], 0b11);
            k += 1;
        }
    }
    assert!(
        frames.len() < SAMPLES as usize / 4,
        "{} frames: samples are batched",
        frames.len()
    );
    // Stamped on this machine's monotonic clock: 1 ms apart as the source stamped them, and
    // the last sample of each frame at most a little before its arrival.
    let t: Vec<u64> = frames
        .iter()
        .flat_map(|f| f.t_ns[..f.sample_count as usize].to_vec())
        .collect();
    assert!(
        t.windows(2)
            .all(|w| w[1].abs_diff(w[0]).abs_diff(1_000_000) < 1_000),
        "1 ms steps"
    );
    late_ns.sort_unstable();
    let median = late_ns[late_ns.len() / 2];
    assert!(
        (0..200_000_000).contains(&median),
        "stamp → arrival median {median} ns"
    );
    eprintln!(
        "LSL EMG: {got} samples in {} frames, stamp → P/emg arrival median {:.2} ms",
        frames.len(),
        median as f64 / 1e6
    );
}

#[test]
fn the_bridges_channel_rules_hold_for_every_source_layout() {
    // python/tests/test_lsl_channels.py: Qualisys, OptiTrack, Vicon and PhaseSpace marker
    // layouts, genu's and AMTI's force layouts, the plate equations, axes and numbering.
    let out = python().output(&[
        "-m",
        "unittest",
        "discover",
        "-s",
        repo().join("python/tests").to_str().unwrap(),
        "-p",
        "test_*.py",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("OK"));
}

/// A running process whose stderr is read line by line as it comes, so a test can wait for
/// what it says.
struct Watched {
    proc: Proc,
    lines: std::sync::Arc<std::sync::Mutex<Vec<String>>>,
    reader: Option<std::thread::JoinHandle<()>>,
}

impl Watched {
    fn new(mut proc: Proc) -> Watched {
        use std::io::BufRead;
        let stderr = proc.child.as_mut().unwrap().stderr.take().unwrap();
        let lines = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let sink = lines.clone();
        let reader = std::thread::spawn(move || {
            for line in std::io::BufReader::new(stderr)
                .lines()
                .map_while(Result::ok)
            {
                sink.lock().unwrap().push(line);
            }
        });
        Watched {
            proc,
            lines,
            reader: Some(reader),
        }
    }

    /// The first line containing `text`, waiting up to `timeout` for it.
    fn wait_for(&self, text: &str, timeout: Duration) -> String {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(l) = self.lines.lock().unwrap().iter().find(|l| l.contains(text)) {
                return l.clone();
            }
            assert!(
                Instant::now() < deadline,
                "no line with {text:?} within {timeout:?}: {:#?}",
                self.lines.lock().unwrap()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// SIGTERM, a clean exit required; every line it wrote to stderr.
    fn stop(mut self) -> Vec<String> {
        let out = self.proc.terminate(Duration::from_secs(20));
        self.reader.take().unwrap().join().unwrap();
        let lines = std::mem::take(&mut *self.lines.lock().unwrap());
        assert!(out.status.success(), "{:?}: {lines:#?}", out.status);
        assert!(
            !lines.iter().any(|l| l.contains("Traceback")),
            "a traceback: {lines:#?}"
        );
        lines
    }
}

/// Every frame of `T` on `inbox` until `done` says enough, or `timeout` passes.
fn collect<T: genu_schemas::services::TopicPayload>(
    session: &genu_schemas::ports::Session,
    inboxes: (
        &genu_schemas::ports::Inbox<T>,
        &genu_schemas::ports::Inbox<genu_schemas::MarkerFrame>,
    ),
    timeout: Duration,
    mut done: impl FnMut(usize, usize) -> bool,
) -> (Vec<T>, Vec<genu_schemas::MarkerFrame>) {
    let (mut a, mut b) = (Vec::new(), Vec::new());
    let deadline = Instant::now() + timeout;
    while !done(a.len(), b.len()) && Instant::now() < deadline {
        let _ = inboxes.0.wait(Duration::from_millis(20));
        while let Some(f) = inboxes.0.try_next().unwrap() {
            a.push(f);
        }
        while let Some(f) = inboxes.1.try_next().unwrap() {
            b.push(f);
        }
        assert!(!session.interrupted());
    }
    (a, b)
}

/// The lines that contain `text`.
fn lines_with<'a>(lines: &'a [String], text: &str) -> Vec<&'a String> {
    lines.iter().filter(|l| l.contains(text)).collect()
}

fn lsl_in(prefix: &str, source: &str) -> Watched {
    Watched::new(bridge(&[
        "in",
        "--prefix",
        prefix,
        "--markers",
        &format!("source_id={source}:mocap"),
        "--forces",
        &format!("source_id={source}:force"),
    ]))
}

fn host() -> String {
    let out = python().output(&["-c", "import socket; print(socket.gethostname())"]);
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

#[test]
fn a_pose_and_a_plate_frame_with_one_lsl_stamp_get_one_monotonic_time_on_every_start() {
    use genu_schemas::ports::Session;
    use genu_schemas::{ForcePlateFrame, MarkerFrame};

    // genud takes, for a plate frame, the newest pose at or before it: a pose a few ns late
    // is the previous pose's frame. So each start must map equal stamps to equal ns.
    let py = python();
    for start in 0..5 {
        let d = Domain::new("lslpair");
        let source = format!("genu-test-pair:{}:{}", host(), d.prefix);
        let session = Session::open(&d.prefix, "test-pair").unwrap();
        let plates = session.inbox::<ForcePlateFrame>(1024, 0).unwrap();
        let markers = session.inbox::<MarkerFrame>(256, 0).unwrap();
        let bridge = lsl_in(&d.prefix, &source);
        let player = py.spawn_test_script("lsl_pairing_source.py", &[&source]);
        let (plates_got, markers_got) = collect(
            &session,
            (&plates, &markers),
            Duration::from_secs(60),
            |p, m| p >= 500 && m >= 50,
        );
        let played = player.wait_output(LONG);
        let said = bridge.stop();
        drop((plates, markers, session));
        d.assert_clean();
        assert!(
            played.status.success(),
            "{}",
            String::from_utf8_lossy(&played.stderr)
        );
        assert_eq!(
            (plates_got.len(), markers_got.len()),
            (500, 50),
            "{said:#?}"
        );
        let offsets = lines_with(&said, "shared by every input");
        assert_eq!(offsets.len(), 1, "{said:#?}");
        // Marker sample j is plate sample 10 j's instant: the same ns, not a few ns apart.
        let plate_t: Vec<u64> = plates_got.iter().map(|f| f.t_ns).collect();
        for (j, m) in markers_got.iter().enumerate() {
            assert_eq!(
                m.t_ns,
                plate_t[10 * j],
                "start {start}, marker {j}: {said:#?}"
            );
        }
        eprintln!("start {start}: {}", offsets[0]);
    }
}

#[test]
fn a_source_refused_paused_and_restarted_in_a_new_format_never_stops_the_bridge() {
    use genu_schemas::ports::Session;
    use genu_schemas::{ForcePlateFrame, MarkerFrame};

    let py = python();
    let d = Domain::new("lsllife");
    let source = format!("genu-test-life:{}:{}", host(), d.prefix);
    let session = Session::open(&d.prefix, "test-life").unwrap();
    let plates = session.inbox::<ForcePlateFrame>(1024, 0).unwrap();
    let markers = session.inbox::<MarkerFrame>(256, 0).unwrap();
    let bridge = lsl_in(&d.prefix, &source);
    let life = py.spawn_test_script("lsl_source_life.py", &[&source, "2.5"]);
    // Three runs of 1 s: 500 plate and 100 marker samples each.
    let (plates_got, markers_got) = collect(&session, (&plates, &markers), LONG, |p, m| {
        p >= 1500 && m >= 300
    });
    let lived = life.wait_output(LONG);
    assert!(
        lived.status.success(),
        "{}",
        String::from_utf8_lossy(&lived.stderr)
    );
    // The refused source went about 15 s ago (the bridge used to crash 10–15 s after it);
    // the bridge is still there and stops cleanly.
    let said = bridge.stop();
    drop((plates, markers, session));
    d.assert_clean();
    for line in &said {
        eprintln!("{line}");
    }
    let runs: serde_json::Value = serde_json::from_slice(&lived.stdout).unwrap();
    assert_eq!(runs.as_array().unwrap().len(), 3, "{runs}");
    assert_eq!(
        (plates_got.len(), markers_got.len()),
        (1500, 300),
        "{said:#?}"
    );

    // The unreadable stream: refused once, never opened again.
    let refused = lines_with(&said, "marker 'B' has no Z channel");
    assert_eq!(refused.len(), 1, "{said:#?}");
    // Pauses are pauses: every seq in order, none skipped, and two pauses per stream.
    assert!(
        plates_got
            .iter()
            .enumerate()
            .all(|(i, f)| f.seq == i as u64)
    );
    assert!(
        markers_got
            .iter()
            .enumerate()
            .all(|(i, f)| f.seq == i as u64)
    );
    for what in ["forces", "markers"] {
        let summary = said
            .iter()
            .find(|l| l.starts_with(&format!("lsl: {what}: ")) && l.contains("samples,"))
            .unwrap();
        assert!(
            summary.contains("0 missing by time stamp, 2 pauses"),
            "{summary}"
        );
    }
    // The double64 run was re-opened (liblsl cannot reconnect an inlet across formats), and
    // its samples are the same forces.
    assert!(
        said.iter()
            .any(|l| l.contains("forces: re-opened on") && l.contains("double64")),
        "{said:#?}"
    );
    assert!(plates_got.iter().all(|f| f.plates[0].force_n[2] == 700.0));
    assert!(markers_got.iter().all(|f| f.valid_mask[0] & 0b11 == 0b11));
}

#[test]
fn lsl_out_without_a_rate_says_genud_is_missing_and_loses_no_first_frame() {
    use genu_schemas::KneeLoadFrame;
    use genu_schemas::clock::monotonic_ns;
    use genu_schemas::ports::Session;

    let py = python();
    let d = Domain::new("lslout");
    let tmp = TempDir::new("lslout");
    let out = Watched::new(bridge(&["out", "--prefix", &d.prefix]));
    // No genud on the prefix: said, with what starts one.
    let line = out.wait_for("no genud", Duration::from_secs(30));
    assert!(
        line.contains(&format!("genud --prefix {}", d.prefix)),
        "{line}"
    );
    // genud's place taken by this test: 2000 frames at 1 kHz on P/knee_load. The outlet opens
    // after the first 50 give the rate, and the client finds it some time later.
    let session = Session::open(&d.prefix, "test-knee-load").unwrap();
    let loads = session.outbox::<KneeLoadFrame>().unwrap();
    let collected = tmp.path("collected.json");
    let ready = tmp.path("ready");
    let collector = py.spawn_test_script(
        "lsl_collect.py",
        &[
            &d.prefix,
            collected.to_str().unwrap(),
            "2",
            ready.to_str().unwrap(),
        ],
    );
    const FRAMES: u64 = 2000;
    let start = monotonic_ns();
    for seq in 0..FRAMES {
        let due = start + seq * 1_000_000;
        while monotonic_ns() < due {
            std::thread::sleep(Duration::from_micros(200));
        }
        let frame = KneeLoadFrame {
            seq,
            t_source_ns: due,
            t_publish_ns: monotonic_ns(),
            ..Default::default()
        };
        loads.send(frame).unwrap();
    }
    let collector = collector.wait_output(LONG);
    let said = out.stop();
    drop((loads, session));
    d.assert_clean();
    assert!(
        collector.status.success(),
        "{}",
        String::from_utf8_lossy(&collector.stderr)
    );
    let got: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&collected).unwrap()).unwrap();
    eprintln!(
        "lsl out without --rate: {} of {FRAMES} frames reached the client",
        got["frames"]
    );
    assert_eq!(got["first_seq"], 0, "{said:#?}");
    assert_eq!(got["frames"], FRAMES, "{said:#?}");
    assert_eq!(got["missing"], 0);
}

#[test]
fn lsl_in_with_every_stream_none_is_an_error() {
    let out = bridge(&[
        "in",
        "--markers",
        "none",
        "--forces",
        "none",
        "--emg",
        "none",
    ])
    .wait_output(Duration::from_secs(30));
    assert_eq!(out.status.code(), Some(2));
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(text.contains("nothing to bridge"), "{text}");
}

/// The long options a `--help` text lists.
fn options(help: &[u8]) -> std::collections::BTreeSet<String> {
    let text = String::from_utf8_lossy(help);
    text.split(|c: char| !(c.is_ascii_alphanumeric() || c == '-'))
        .filter(|w| w.starts_with("--") && w.len() > 2 && *w != "--help")
        .map(str::to_string)
        .collect()
}

#[test]
fn genu_lsl_help_needs_no_python_and_declares_what_the_bridge_takes() {
    for sub in ["in", "out", "play"] {
        let rust = std::process::Command::new(util::bin("genu"))
            .args(["lsl", sub, "--help"])
            .env("GENU_PYTHON", "/nonexistent/python")
            .output()
            .unwrap();
        assert!(
            rust.status.success(),
            "{}",
            String::from_utf8_lossy(&rust.stderr)
        );
        let py = python().output(&["-m", "genu.lsl", sub, "--help"]);
        assert!(py.status.success());
        assert_eq!(options(&rust.stdout), options(&py.stdout), "genu lsl {sub}");
    }
}
