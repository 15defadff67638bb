//! `genu record`: writes P/knee_load (and optionally P/steps) to CSV, with a header naming
//! the daemon's configuration and the subject's body weight, and reports any seq gap.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::time::{Duration, Instant};

use anyhow::Context;

use genu_client::formats::csv;
use genu_schemas::ports::{Inbox, IpcError, Session};
use genu_schemas::services::Topic;
use genu_schemas::{DaemonStatus, KneeLoadFrame, Leg, StepEvent};

use crate::cli::RecordArgs;
use crate::command::status;

/// Recorders take the deepest queue the service allows: a recorder must see every frame.
const RECORDER_BUFFER: usize = Topic::KneeLoad.qos().max_buffer;

pub fn run(args: RecordArgs) -> anyhow::Result<()> {
    let session = Session::open(&args.prefix, "genu-record")?;
    // Subscribe first, so nothing published while we read the status is missed.
    let frames = session.inbox::<KneeLoadFrame>(RECORDER_BUFFER, 0)?;
    let steps = match &args.steps_out {
        Some(_) => Some(session.inbox::<StepEvent>(Topic::Steps.qos().max_buffer, 0)?),
        None => None,
    };
    let daemon = status::fetch(&session, Duration::from_millis(1500))?;

    let (mut out, mut steps_out) = open_files(&args, &header(&args.prefix, daemon.as_ref()))?;

    let started = Instant::now();
    let mut last_frame_at: Option<Instant> = None;
    let mut written = 0u64;
    let mut steps_written = 0u64;
    let mut lost = 0u64;
    let mut last_seq: Option<u64> = None;
    let legs = [Leg::Right, Leg::Left];
    let ns_to_s = |ns: u64| ns as f64 * 1e-9;
    'record: loop {
        let mut got_any = false;
        while let Some(frame) = frames.try_next()? {
            got_any = true;
            // Checked: seq is the publisher's, and a seq of u64::MAX must not overflow here.
            if let Some(next) = last_seq.and_then(|prev| prev.checked_add(1))
                && frame.seq > next
            {
                lost = lost.saturating_add(frame.seq - next);
            }
            last_seq = Some(frame.seq);
            csv::write_frame(&mut out, &frame, ns_to_s(frame.t_source_ns), &legs)?;
            written += 1;
            if args.frames.is_some_and(|n| written >= n) {
                break 'record;
            }
        }
        if let (Some(inbox), Some(w)) = (&steps, &mut steps_out) {
            steps_written += write_steps(inbox, w)?;
        }
        if got_any {
            last_frame_at = Some(Instant::now());
        }
        if args
            .seconds
            .is_some_and(|s| started.elapsed().as_secs_f64() >= s)
        {
            break;
        }
        if let (Some(idle), Some(at)) = (args.idle_timeout, last_frame_at)
            && at.elapsed().as_secs_f64() >= idle
        {
            break;
        }
        if session.interrupted() {
            break;
        }
        match frames.wait(Duration::from_millis(20)) {
            Ok(()) | Err(IpcError::Interrupted) => {}
            Err(e) => return Err(e.into()),
        }
    }
    // Steps that arrived with the last frames.
    if let (Some(inbox), Some(w)) = (&steps, &mut steps_out) {
        steps_written += write_steps(inbox, w)?;
    }
    out.flush()?;
    if let Some(w) = &mut steps_out {
        w.flush()?;
    }
    eprintln!(
        "record: {written} frames ({} rows), {steps_written} steps, {lost} frames missing by seq",
        written * legs.len() as u64
    );
    Ok(())
}

/// A buffered file for writing.
fn open(path: &std::path::Path) -> anyhow::Result<BufWriter<File>> {
    let f = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    Ok(BufWriter::with_capacity(1 << 16, f))
}

/// frames.csv with its header and columns, flushed, and steps.csv when asked for.
#[allow(
    clippy::type_complexity,
    reason = "the two files, named at the one call"
)]
fn open_files(
    args: &RecordArgs,
    header: &[(&str, String)],
) -> anyhow::Result<(BufWriter<File>, Option<BufWriter<File>>)> {
    let mut out = open(&args.out)?;
    csv::write_header(&mut out, header)?;
    writeln!(out, "{}", csv::FRAME_COLUMNS)?;
    // Flushed at once: the header's presence tells scripts the recorder is subscribed.
    out.flush()?;
    let steps_out = match &args.steps_out {
        Some(path) => {
            let mut w = open(path)?;
            csv::start_steps(&mut w, header)?;
            Some(w)
        }
        None => None,
    };
    Ok((out, steps_out))
}

/// The CSV header both files carry: the recorder, the prefix, the time column, and genud's
/// configuration hash and subject when it has reported.
fn header(prefix: &str, daemon: Option<&DaemonStatus>) -> Vec<(&'static str, String)> {
    let mut header = vec![
        ("genu", format!("record {}", env!("CARGO_PKG_VERSION"))),
        ("prefix", prefix.to_string()),
        (
            "t_s",
            "plate frame t_ns in seconds (CLOCK_MONOTONIC at acquisition)".to_string(),
        ),
    ];
    match daemon {
        Some(s) => {
            header.push(("config_hash", format!("{:016x}", s.config_hash)));
            header.push(("body_weight_n", format!("{:.2}", s.body_weight_n)));
            header.push(("height_m", format!("{:.3}", s.height_m)));
        }
        None => header.push((
            "config_hash",
            "unknown (no status from genud yet)".to_string(),
        )),
    }
    header
}

/// Writes every step waiting in `inbox` to steps.csv; returns how many.
fn write_steps(inbox: &Inbox<StepEvent>, w: &mut impl Write) -> anyhow::Result<u64> {
    let mut n = 0;
    while let Some(step) = inbox.try_next()? {
        csv::write_step(w, &step, |ns| ns as f64 * 1e-9)?;
        n += 1;
    }
    Ok(n)
}
