//! `genu track`: the shell around `genu_client::live::track::Tracker`. It subscribes to
//! `P/markers`, `P/marker_layout` and `P/track_control`, publishes one `P/kinematics` frame
//! per marker frame, and prints each change the tracker reports as one line on stderr.
//! `genu track --recalibrate` instead sends a recalibration request to the running tracker.

use std::time::Duration;

use anyhow::{Context, bail};
use genu_daemon::subject::SubjectSettings;

use genu_client::body::marker_calibration::read_static_markers;
use genu_client::body::marker_sets::{SubjectMeasurements, load_marker_set};
use genu_client::formats::trial::LabConvention;
use genu_client::live::track::{CalibrationSource, Tracker};
use genu_schemas::clock::monotonic_ns;
use genu_schemas::ports::{Inbox, IpcError, Session};
use genu_schemas::{
    KinematicsFrame, MarkerFrame, MarkerLayout, TRACK_RECALIBRATE, TrackRequest, services::Topic,
};

use crate::cli::{LabArg, TrackArgs};

/// Live calibration length when none is given, s.
const DEFAULT_CALIBRATION_S: f64 = 2.0;
/// How long the loop sleeps when no marker frame comes.
const TICK: Duration = Duration::from_millis(100);

pub fn run(args: TrackArgs) -> anyhow::Result<()> {
    let seconds = args.calibrate_seconds.unwrap_or(DEFAULT_CALIBRATION_S);
    if !(seconds.is_finite() && (0.1..=60.0).contains(&seconds)) {
        bail!("--calibrate-seconds must be within 0.1–60 s, got {seconds}");
    }
    let session = Session::open(&args.prefix, "genu-track")?;
    if args.recalibrate {
        return request_recalibration(&session, &args.prefix, seconds);
    }
    let set_name = args.marker_set.as_deref().unwrap_or_default();
    let set = load_marker_set(set_name, std::path::Path::new("."))?;
    let source = calibration_source(&args, seconds)?;
    // Announced first and held while tracking: genud computes the session for this subject.
    let _announcement = announce_subject(&session, &args)?;
    // The same file may carry the measurements a Plug-in Gait marker set needs.
    let measurements = match &args.subject_settings {
        Some(path) => SubjectMeasurements::from_file(path)?,
        None => SubjectMeasurements::default(),
    };
    let mut tracker = Tracker::new(set, source).with_measurements(measurements);
    let markers = session.inbox::<MarkerFrame>(Topic::Markers.qos().max_buffer, 0)?;
    let layouts = session.inbox::<MarkerLayout>(4, 1)?;
    let control = session.inbox::<TrackRequest>(4, 0)?;
    let kinematics = session.outbox::<KinematicsFrame>()?;
    eprintln!(
        "track: marker set {set_name}, waiting for {}/marker_layout",
        args.prefix
    );
    let mut frames = 0u64;
    // Marker frame in hand → its pose sent, for the exit line (one of the live path's hops).
    let mut latency = hdrhistogram::Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)
        .context("latency histogram")?;
    let result = (|| -> Result<(), IpcError> {
        loop {
            take_layouts(&layouts, &mut tracker)?;
            take_requests(&control, &mut tracker, seconds)?;
            while let Some(frame) = markers.try_next()? {
                let received_ns = monotonic_ns();
                if tracker.layout_id() != Some(frame.layout_id) {
                    // A publisher sends the names before the frames that use them, on
                    // another service: look there before calling the frame unknown.
                    take_layouts(&layouts, &mut tracker)?;
                }
                let (pose, note) = tracker.on_frame(&frame);
                kinematics.send(pose)?;
                latency.saturating_record(monotonic_ns().saturating_sub(received_ns).max(1));
                frames += 1;
                if let Some(note) = note {
                    eprintln!("track: {note}");
                }
            }
            if session.interrupted() {
                return Ok(());
            }
            markers.wait(TICK)?;
        }
    })();
    let us = |q: f64| latency.value_at_quantile(q) as f64 / 1e3;
    eprintln!(
        "track: {frames} marker frames in, {frames} kinematics frames out; receive → publish p50 {:.1} µs, p99 {:.1} µs",
        us(0.5),
        us(0.99)
    );
    match result {
        Ok(()) | Err(IpcError::Interrupted) => Ok(()),
        Err(e) => Err(e.into()),
    }
}

/// Where the calibration comes from: the static trial given, or the live stream's first
/// `seconds`.
fn calibration_source(args: &TrackArgs, seconds: f64) -> anyhow::Result<CalibrationSource> {
    Ok(match &args.static_trial {
        Some(path) => {
            let lab = match args.lab {
                LabArg::ZUp => LabConvention::ZUp,
                LabArg::YUpOpensim => LabConvention::YUpOpenSim,
            };
            CalibrationSource::Static {
                markers: read_static_markers(path, lab)?,
                file: path.display().to_string(),
            }
        }
        None => CalibrationSource::Live { seconds },
    })
}

/// The subject file's subject announced on P/subject, held while tracking.
fn announce_subject(
    session: &Session,
    args: &TrackArgs,
) -> anyhow::Result<Option<genu_client::live::announce::Announcement>> {
    Ok(match &args.subject_settings {
        Some(path) => {
            let settings = SubjectSettings::from_file(path)?;
            let a = genu_client::live::announce::announce(
                session,
                &settings,
                &path.display().to_string(),
            )?;
            eprintln!("track: {}", genu_client::live::announce::uptake_line(&a));
            Some(a)
        }
        None => None,
    })
}

/// Recalibrates on each request waiting on `control` (for `r.seconds`, else `seconds`).
fn take_requests(
    control: &Inbox<TrackRequest>,
    tracker: &mut Tracker,
    seconds: f64,
) -> Result<(), IpcError> {
    while let Some(r) = control.try_next()? {
        if r.request == TRACK_RECALIBRATE {
            let s = if r.seconds.is_finite() && r.seconds > 0.0 {
                r.seconds
            } else {
                seconds
            };
            eprintln!("track: {}", tracker.recalibrate(s));
        }
    }
    Ok(())
}

fn take_layouts(
    layouts: &genu_schemas::ports::Inbox<MarkerLayout>,
    tracker: &mut Tracker,
) -> Result<(), IpcError> {
    while let Some(layout) = layouts.try_next()? {
        if let Some(note) = tracker.on_layout(&layout) {
            eprintln!("track: {note}");
        }
    }
    Ok(())
}

fn request_recalibration(session: &Session, prefix: &str, seconds: f64) -> anyhow::Result<()> {
    let control = session.outbox::<TrackRequest>()?;
    // A fresh publisher reaches a subscriber once iceoryx2 has connected the two; retry for a
    // moment rather than report a tracker that is there as missing.
    for _ in 0..20 {
        let reached = control
            .send(TrackRequest {
                seq: 0,
                request: TRACK_RECALIBRATE,
                reserved: 0,
                seconds,
            })
            .context("sending the recalibration request")?;
        if reached > 0 {
            eprintln!(
                "track: asked {reached} tracker(s) under {prefix} to calibrate over {seconds} s"
            );
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    bail!("no genu track is running under prefix {prefix:?}")
}
