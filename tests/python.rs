//! The Python package (`python/`) against the Rust side: its wire mirrors against
//! `genu schema --json`, its ports against Rust ports on every service in both creation
//! orders, and a Python subscriber against a real genud beside `genu record`.
//!
//! The interpreter is `GENU_PYTHON` or the repository's `.venv` (see `util::python`); the
//! package is the working tree's `python/`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod util;

use std::io::BufRead;
use std::process::Command;
use std::sync::mpsc;
use std::time::Duration;

use genu_schemas::ports::{Inbox, Outbox, Session};
use genu_schemas::services::{Topic, TopicPayload};
use genu_schemas::{
    AlternativeEstimates, DaemonStatus, EmgFrame, FirstPeakEvent, ForcePlateFrame, KinematicsFrame,
    KneeLoadFrame, Leg, LegLoad, MarkerFrame, MarkerLayout, SolverReport, StepEvent, Subject,
    TrackRequest,
};

use util::python::{python, repo};
use util::{Csv, Domain, Proc, TempDir, plates_sent, record_in, start_genud};

/// Watchdog for children that should finish: generous, CI machines are slow and shared.
const LONG: Duration = Duration::from_secs(120);
/// How long a Python child may take to say the next thing (its interpreter and iceoryx2
/// start in well under a second on an idle machine).
const SAY: Duration = Duration::from_secs(60);

/// A child's stdout, line by line, read on a thread so that a silent child times out instead
/// of hanging the test.
struct Lines(mpsc::Receiver<String>);

impl Lines {
    fn of(p: &mut Proc) -> Lines {
        let out = p.child.as_mut().unwrap().stdout.take().unwrap();
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(out).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Lines(rx)
    }

    /// The next line, or a panic with the child's stderr when it does not come.
    fn next(&self, child: &mut Option<Proc>, what: &str) -> String {
        match self.0.recv_timeout(SAY) {
            Ok(line) => line,
            Err(_) => {
                let out = child.take().unwrap().terminate(Duration::from_secs(10));
                panic!(
                    "the Python script never said {what} ({:?}); stderr:\n{}",
                    out.status,
                    String::from_utf8_lossy(&out.stderr)
                );
            }
        }
    }
}

fn assert_success(what: &str, out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{what} failed ({:?}):\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn python_mirrors_match_the_rust_wire_types() {
    let py = python();
    let tmp = TempDir::new("pylayout");
    let schema = Command::new(util::bin("genu"))
        .args(["schema", "--json"])
        .output()
        .unwrap();
    assert_success("genu schema --json", &schema);
    let path = tmp.path("schema.json");
    std::fs::write(&path, &schema.stdout).unwrap();
    let check = py.output(&["-m", "genu.check_layout", path.to_str().unwrap()]);
    assert_success("python -m genu.check_layout", &check);
    let text = String::from_utf8_lossy(&check.stdout);
    let v: serde_json::Value = serde_json::from_slice(&schema.stdout).unwrap();
    let types = v["types"].as_array().unwrap().len();
    assert!(
        text.contains(&format!("{types} wire types")) && text.contains("match"),
        "{text}"
    );

    // The check is not vacuous: a schema that moved a field, grew a type and changed a
    // queue is three differences, each named.
    let mut moved = v.clone();
    let knee = moved["types"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .find(|t| t["name"] == "KneeLoadFrame")
        .unwrap();
    let legs = knee["fields"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .find(|f| f["name"] == "legs")
        .unwrap();
    legs["offset"] = 48.into();
    moved["types"]
        .as_array_mut()
        .unwrap()
        .push(serde_json::json!({
            "name": "GhostFrame", "type_name": "genu::GhostFrame/v1", "size": 8, "align": 8,
            "service": null, "fields": [],
        }));
    let knee_load = moved["services"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .find(|s| s["leaf"] == "knee_load")
        .unwrap();
    knee_load["max_buffer"] = 512.into();
    let path = tmp.path("moved.json");
    std::fs::write(&path, moved.to_string()).unwrap();
    let check = py.output(&["-m", "genu.check_layout", path.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&check.stdout);
    assert_eq!(check.status.code(), Some(1), "{text}");
    for expected in [
        "KneeLoadFrame.legs: offset 40, genu has 48",
        "GhostFrame: genu has this wire type, genu.wire has no mirror of it",
        "service knee_load: max_buffer 1024, genu has 512",
    ] {
        assert!(text.contains(expected), "{expected:?} not in:\n{text}");
    }
}

/// One topic seen from the Rust side: a subscriber, a publisher, the sample it sends and a
/// test for the sample the Python side sends back (every tag + 100).
trait Peer {
    fn topic(&self) -> Topic;
    fn send(&self);
    fn received(&self, session: &Session) -> Result<(), String>;
}

struct Both<T: TopicPayload + PartialEq> {
    inbox: Inbox<T>,
    outbox: Outbox<T>,
    ours: T,
    theirs_ok: fn(&T) -> bool,
}

impl<T: TopicPayload + PartialEq> Peer for Both<T> {
    fn topic(&self) -> Topic {
        T::TOPIC
    }

    fn send(&self) {
        self.outbox.send(self.ours).unwrap();
    }

    fn received(&self, session: &Session) -> Result<(), String> {
        loop {
            match self.inbox.next_within(session, SAY).unwrap() {
                // The session's own publisher reaches its own subscriber too.
                Some(v) if v == self.ours => continue,
                Some(v) if (self.theirs_ok)(&v) => return Ok(()),
                Some(v) => return Err(format!("{:?}: unexpected sample {v:?}", T::TOPIC)),
                None => return Err(format!("{:?}: nothing from Python", T::TOPIC)),
            }
        }
    }
}

fn both<T: TopicPayload + PartialEq>(
    s: &Session,
    ours: T,
    theirs_ok: fn(&T) -> bool,
) -> Box<dyn Peer> {
    Box::new(Both {
        inbox: s.inbox::<T>(T::TOPIC.qos().max_buffer, 0).unwrap(),
        outbox: s.outbox::<T>().unwrap(),
        ours,
        theirs_ok,
    })
}

/// The Rust side of the exchange. Ports before the session: fields drop in order, and ports
/// must not outlive their session.
struct RustSide {
    peers: Vec<Box<dyn Peer>>,
    session: Session,
}

/// Every service, tagged as `python/tests/every_service.py` expects.
fn rust_side(prefix: &str) -> RustSide {
    let s = Session::open(prefix, "rust-every").unwrap();
    let peers = vec![
        both(
            &s,
            ForcePlateFrame {
                seq: 101,
                ..Default::default()
            },
            |v| v.seq == 201,
        ),
        both(
            &s,
            KinematicsFrame {
                seq: 102,
                ..Default::default()
            },
            |v| v.seq == 202,
        ),
        both(
            &s,
            KneeLoadFrame {
                seq: 103,
                ..Default::default()
            },
            |v| v.seq == 203,
        ),
        both(
            &s,
            StepEvent {
                step_index: 104,
                ..Default::default()
            },
            |v| v.step_index == 204,
        ),
        both(
            &s,
            DaemonStatus {
                seq: 105,
                ..Default::default()
            },
            |v| v.seq == 205,
        ),
        both(
            &s,
            MarkerFrame {
                seq: 106,
                ..Default::default()
            },
            |v| v.seq == 206,
        ),
        // Names both ways: the layout id is a hash each language computes itself.
        both(
            &s,
            MarkerLayout::from_names(&["RASI", "LASI"]).unwrap(),
            |v| {
                v.is_consistent()
                    && v.names().collect::<Vec<_>>() == ["LTHI", "RKNE", "Subject01:RTOE"]
            },
        ),
        both(
            &s,
            TrackRequest {
                seq: 108,
                ..Default::default()
            },
            |v| v.seq == 208,
        ),
        both(
            &s,
            Subject {
                session_id: 109,
                ..Default::default()
            },
            |v| v.session_id == 209,
        ),
        both(
            &s,
            EmgFrame {
                seq: 110,
                ..Default::default()
            },
            |v| {
                v.seq == 210
                    && v.channel_count == 2
                    && v.channels_id == genu_schemas::emg::channels_id(&["EMG1", "EMG2"])
            },
        ),
        both(
            &s,
            FirstPeakEvent {
                step_index: 111,
                ..Default::default()
            },
            |v| v.step_index == 211,
        ),
    ];
    for topic in Topic::ALL {
        let n = peers.iter().filter(|p| p.topic() == topic).count();
        assert_eq!(n, 1, "{topic:?} in the exchange");
    }
    RustSide { peers, session: s }
}

/// One sample each way on every service, the Python side opening what the Rust side created
/// or the other way round. iceoryx2 refuses an open whose settings differ from the
/// creator's, and treats most numbers as minimums, so both orders together prove the two
/// sides build every service with the same settings.
fn exchange_on_every_service(python_first: bool) {
    let py = python();
    let d = Domain::new(if python_first { "pyfirst" } else { "rustfirst" });
    let mut rust = (!python_first).then(|| rust_side(&d.prefix));
    let mut script = Some(py.spawn_test_script("every_service.py", &["--prefix", &d.prefix]));
    let lines = Lines::of(script.as_mut().unwrap());
    assert_eq!(lines.next(&mut script, "ready"), "ready");
    if python_first {
        rust = Some(rust_side(&d.prefix));
    }
    let side = rust.as_ref().unwrap();
    for p in &side.peers {
        p.send();
    }
    let report: serde_json::Value =
        serde_json::from_str(&lines.next(&mut script, "what it received")).unwrap();
    assert_eq!(report["problems"], serde_json::json!([]), "{report}");
    assert_eq!(report["tags"]["subject"], 109, "{report}");
    assert_eq!(report["layout_consistent"], true, "{report}");
    assert_eq!(lines.next(&mut script, "sent"), "sent");
    for p in &side.peers {
        p.received(&side.session).unwrap_or_else(|e| panic!("{e}"));
    }
    let mut script = script.unwrap();
    let stdin = script.child.as_mut().unwrap().stdin.take();
    if python_first {
        // The Rust side leaves first, so the Python session is the domain's last one out
        // and must remove what iceoryx2 keeps per domain.
        drop(rust.take());
    }
    drop(stdin);
    assert_success("every_service.py", &script.wait_output(LONG));
    drop(rust);
    d.assert_clean();
}

#[test]
fn python_opens_every_service_rust_created() {
    exchange_on_every_service(false);
}

#[test]
fn rust_opens_every_service_python_created() {
    exchange_on_every_service(true);
}

/// One knee-load frame from the Python subscriber's two rows (right, left), with every field
/// that `genu record` writes.
fn frame_from_rows(csv: &Csv, rows: &[Vec<String>]) -> KneeLoadFrame {
    let f64_at = |r: &Vec<String>, name: &str| -> f64 { r[csv.col(name)].parse().unwrap() };
    let u64_at = |r: &Vec<String>, name: &str| -> u64 { r[csv.col(name)].parse().unwrap() };
    let first = &rows[0];
    let mut frame = KneeLoadFrame {
        seq: u64_at(first, "seq"),
        t_source_ns: u64_at(first, "t_source_ns"),
        t_kinematics_ns: u64_at(first, "t_kinematics_ns"),
        t_publish_ns: u64_at(first, "t_publish_ns"),
        quality: u64_at(first, "frame_quality") as u32,
        ..Default::default()
    };
    for r in rows {
        assert_eq!(u64_at(r, "seq"), frame.seq, "a frame's rows are adjacent");
        let leg = match r[csv.col("leg")].as_str() {
            "right" => Leg::Right,
            "left" => Leg::Left,
            other => panic!("leg {other}"),
        };
        frame.legs[leg.index()] = LegLoad {
            medial_n: f64_at(r, "medial_n"),
            lateral_n: f64_at(r, "lateral_n"),
            total_n: f64_at(r, "total_n"),
            medial_fraction: f64_at(r, "medial_fraction"),
            kam_nm: f64_at(r, "kam_nm"),
            kfm_nm: f64_at(r, "kfm_nm"),
            flexion_rad: f64_at(r, "flexion_rad"),
            envelope_min_n: f64_at(r, "envelope_min_n"),
            envelope_max_n: f64_at(r, "envelope_max_n"),
            alternatives: AlternativeEstimates {
                external_medial_n: f64_at(r, "external_medial_n"),
                external_lateral_n: f64_at(r, "external_lateral_n"),
                ml_ratio_medial_n: f64_at(r, "ml_ratio_medial_n"),
                constant_split_medial_n: f64_at(r, "constant_split_medial_n"),
            },
            vertical_grf_n: f64_at(r, "vertical_grf_n"),
            stance: u64_at(r, "stance") as u32,
            quality: u64_at(r, "quality") as u32,
            solver: SolverReport {
                status: u64_at(r, "solver_status") as u32,
                ..Default::default()
            },
            ..Default::default()
        };
    }
    frame
}

#[test]
fn a_python_subscriber_receives_what_genu_record_writes() {
    let _quiet = util::timing_lock();
    let py = python();
    let d = Domain::new("pysub");
    let tmp = TempDir::new("pysub");
    let trial = repo().join("data/vicon-walking/trial.toml");
    let config = tmp.path("genu.toml");
    std::fs::write(
        &config,
        "[subject]\nmass_kg = 62.6\nheight_m = 1.78\n[plates]\nmapping = \"auto\"\n",
    )
    .unwrap();
    let genud = start_genud(&d, &["--config", config.to_str().unwrap()]);
    let (recorder, frames, _steps) = record_in(&d, &tmp, "3");
    let py_csv = tmp.path("python.csv");
    let mut sub = Some(py.spawn_test_script(
        "knee_load_to_csv.py",
        &[
            "--prefix",
            &d.prefix,
            "--out",
            py_csv.to_str().unwrap(),
            "--idle-timeout",
            "3",
        ],
    ));
    let lines = Lines::of(sub.as_mut().unwrap());
    assert_eq!(lines.next(&mut sub, "subscribed"), "subscribed");
    // Real time, as in a lab: both subscribers take the deepest queue (1024 frames, a second
    // of plates), so neither loses a frame to a busy machine holding it off a core.
    let replay = d.genu_output(&["replay", trial.to_str().unwrap()], LONG);
    assert_success("genu replay", &replay);
    let sent = plates_sent(&replay.stderr);
    assert_success("genu record", &recorder.wait_output(LONG));
    let python_log = sub.take().unwrap().wait_output(LONG);
    assert_success("knee_load_to_csv.py", &python_log);
    genud.stop();
    d.assert_clean();

    let recorded = Csv::read(&frames);
    let received = Csv::read(&py_csv);
    assert!(sent > 5000, "{sent} plate frames");
    assert_eq!(recorded.rows.len() as u64, 2 * sent, "genu record's rows");
    assert_eq!(received.rows.len(), recorded.rows.len(), "the Python rows");
    let seqs: Vec<u64> = received.u64s("seq").into_iter().step_by(2).collect();
    assert_eq!(
        seqs,
        (0..sent).collect::<Vec<_>>(),
        "every seq, once, in order"
    );
    // Frame for frame: the Python subscriber's frames, written by genu record's own code,
    // are genu record's rows, byte for byte.
    let mut loaded = 0;
    for (python_rows, record_rows) in received.rows.chunks(2).zip(recorded.rows.chunks(2)) {
        let frame = frame_from_rows(&received, python_rows);
        let mut text = Vec::new();
        genu_client::formats::csv::write_frame(
            &mut text,
            &frame,
            frame.t_source_ns as f64 * 1e-9,
            &Leg::BOTH,
        )
        .unwrap();
        let expected: String = record_rows.iter().map(|r| r.join(",") + "\n").collect();
        assert_eq!(
            String::from_utf8(text).unwrap(),
            expected,
            "seq {}",
            frame.seq
        );
        loaded += frame.legs.iter().filter(|l| l.medial_n > 100.0).count();
    }
    // A walking trial, not a stream of zeros: most frames load one leg or both.
    assert!(
        loaded as u64 > sent,
        "{loaded} loaded legs in {sent} frames"
    );
}

#[test]
fn a_subject_announced_from_python_is_the_one_genud_computes_for() {
    let d = Domain::new("pysubject");
    let genud = start_genud(&d, &[]);
    let script = r#"
import sys, time, genu
with genu.Session(prefix=sys.argv[1], name="py-subject") as s:
    status = s.subscriber(genu.STATUS, history=1)
    subject = genu.Subject.of("py01", mass_kg=81.0, height_m=1.9, plate_mapping="auto")
    # Held: the subject (and the history a late genud reads) lives in its publisher.
    announcer = s.publisher(genu.SUBJECT)
    announcer.send(subject)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        st = status.next(1.0)
        if st is not None and st.subject_session_id == subject.session_id:
            print(st.body_weight_n, st.height_m, st.subject)
            break
    else:
        sys.exit("genud never named the session")
"#;
    let out = python().output(&["-c", script, &d.prefix]);
    assert_success("the Python subject publisher", &out);
    let text = String::from_utf8_lossy(&out.stdout);
    let fields: Vec<&str> = text.split_whitespace().collect();
    assert_eq!(fields.len(), 3, "{text}");
    let bw: f64 = fields[0].parse().unwrap();
    assert!((bw - 81.0 * 9.80665).abs() < 1e-6, "{text}");
    assert_eq!(fields[1], "1.9");
    assert_eq!(fields[2], "py01");
    genud.stop();
    d.assert_clean();
}

#[test]
fn a_python_publisher_killed_mid_stance_and_restarted_publishes_the_stance_interrupted() {
    // As after a `genu replay` restart: the stance the SIGKILL cut short is published with
    // `step_interrupted` and counted, though the new subject's session starts a new pipeline.
    let d = Domain::new("pyrestart");
    let genud = start_genud(&d, &[]);
    let session = Session::open(&d.prefix, "test-steps").unwrap();
    let steps = session.inbox::<StepEvent>(64, 0).unwrap();
    // The tracker's part, running on across the publisher's restart: the upright poses of
    // the fault tests' walk in place, at 100 Hz on the monotonic clock.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let poses = {
        let (stop, prefix) = (stop.clone(), d.prefix.clone());
        std::thread::spawn(move || {
            let crafter = util::craft::Crafter::open(&prefix, "test-poses");
            let mut pose = util::craft::WalkInPlace::default().kinematics();
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                pose.t_ns = genu_schemas::clock::monotonic_ns();
                crafter.pose(pose);
                pose.seq += 1;
                std::thread::sleep(Duration::from_millis(10));
            }
        })
    };
    let py = python();
    let mut first = Some(py.spawn_test_script("walk_publisher.py", &[&d.prefix, "first", "5"]));
    let lines = Lines::of(first.as_mut().unwrap());
    assert_eq!(lines.next(&mut first, "walking"), "walking");
    assert_eq!(lines.next(&mut first, "mid-stance"), "mid-stance");
    let first = first.take().unwrap();
    first.signal(libc::SIGKILL);
    let _ = first.wait_output(LONG);
    let second = py.spawn_test_script("walk_publisher.py", &[&d.prefix, "second", "2.5"]);
    let second = second.wait_output(LONG);
    assert_success("the second publisher", &second);
    let status = d.status_until(Duration::from_secs(10), |s| {
        s["steps_out"].as_u64() >= Some(4)
    });
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    poses.join().unwrap();
    let mut got = Vec::new();
    while let Some(s) = steps.try_next().unwrap() {
        got.push(s);
    }
    // The killed publisher's files go with a dead-node cleanup, as any process's would.
    session.cleanup_dead_nodes();
    drop((steps, session));
    genud.stop();
    d.assert_clean();
    let interrupted: Vec<&StepEvent> = got
        .iter()
        .filter(|s| s.quality & genu_schemas::flags::STEP_INTERRUPTED != 0)
        .collect();
    eprintln!(
        "{} steps, {} interrupted; status steps_interrupted {}",
        got.len(),
        interrupted.len(),
        status["steps_interrupted"]
    );
    for s in &got {
        eprintln!(
            "leg {} heel strike {} toe-off {} ms, quality {:#x}",
            s.leg,
            s.t_heel_strike_ns / 1_000_000,
            s.t_toe_off_ns / 1_000_000,
            s.quality
        );
    }
    assert!(
        interrupted.iter().any(|s| s.leg == Leg::Right as u32),
        "the right stance open at the kill: {got:#?}"
    );
    assert_eq!(
        status["steps_interrupted"].as_u64(),
        Some(interrupted.len() as u64),
        "{status}"
    );
}
