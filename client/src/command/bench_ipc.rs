//! `genu bench ipc`: end-to-end latency and loss with real processes on a private prefix.
//!
//! It starts genud (`--wait` as asked), N subscriber processes (`genu bench ipc-subscriber`:
//! the first a recorder with the deepest queue, the others displays with shallow ones), and
//! `genu replay --synthetic` at the rate as the publisher, which stamps each frame with its
//! scheduled acquisition time and sends it then. Each subscriber measures every frame from
//! its stamps (`genu_client::bench::latency`); this process watches genud's status and RSS, stops
//! everything, and reports.
//!
//! The publisher's own lateness (how late a send left against its stamp) is inside the
//! acquisition → subscriber figure, as it would be for a lab's acquisition; the publish →
//! subscriber figure and genud's receive → publish figure split the rest.

use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;
use std::process::{ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use serde::Serialize;

use genu_client::bench::latency::{LatencySummary, LatencyTally, Percentiles};
use genu_schemas::clock::monotonic_ns;
use genu_schemas::ports::{Inbox, IpcError, Session};
use genu_schemas::services::Topic;
use genu_schemas::{DaemonStatus, KneeLoadFrame};

use super::bench_procs::{
    BenchSession, Spawned, last_status_of, parse_replay, print_report, rss_kb, start_genud,
};
use crate::cli::{BenchIpcArgs, BenchIpcSubscriberArgs};

/// The whole result, as `--json` prints it.
#[derive(Debug, Serialize)]
struct Report {
    wait: &'static str,
    rate_hz: f64,
    seconds: f64,
    subscribers: usize,
    display_buffer: usize,
    frames_sent: u64,
    frames_received: u64,
    lost: u64,
    p50_us: f64,
    p99_us: f64,
    p999_us: f64,
    max_us: f64,
    publish_p50_us: f64,
    publish_p99_us: f64,
    publish_max_us: f64,
    daemon_p50_us: f64,
    daemon_p99_us: f64,
    daemon_p999_us: f64,
    publisher_max_late_us: f64,
    frames_in: u64,
    frames_out: u64,
    gaps: u64,
    outliers: u64,
    deadline_misses: u64,
    rss_start_kb: u64,
    rss_warm_kb: u64,
    rss_end_kb: u64,
    rss_max_kb: u64,
    per_subscriber: Vec<SubscriberReport>,
}

#[derive(Debug, Serialize)]
struct SubscriberReport {
    role: &'static str,
    buffer: usize,
    lost: u64,
    #[serde(flatten)]
    summary: LatencySummary,
}

fn check(args: &BenchIpcArgs) -> anyhow::Result<()> {
    let max = Topic::KneeLoad.qos().max_subscribers;
    if !(1..=max).contains(&args.subscribers) {
        bail!("--subscribers must be 1–{max}, got {}", args.subscribers);
    }
    if !(args.rate.is_finite() && (100.0..=20_000.0).contains(&args.rate)) {
        bail!("--rate must be 100–20000 Hz, got {}", args.rate);
    }
    if !(args.seconds.is_finite() && (1.0..=3600.0).contains(&args.seconds)) {
        bail!("--seconds must be 1–3600, got {}", args.seconds);
    }
    let deepest = Topic::KneeLoad.qos().max_buffer;
    if !(1..=deepest).contains(&args.display_buffer) {
        bail!(
            "--display-buffer must be 1–{deepest}, got {}",
            args.display_buffer
        );
    }
    Ok(())
}

/// Starts a subscriber and waits until it says it is subscribed.
fn start_subscriber(
    genu: &Path,
    prefix: &str,
    buffer: usize,
) -> anyhow::Result<(Spawned, BufReader<ChildStdout>)> {
    let mut sub = Spawned::start(
        "a bench subscriber",
        Command::new(genu)
            .args(["bench", "ipc-subscriber", "--prefix", prefix])
            .args(["--buffer", &buffer.to_string()])
            .stdout(Stdio::piped()),
    )?;
    let stdout = sub
        .child
        .stdout
        .take()
        .context("a bench subscriber has no stdout")?;
    let mut out = BufReader::new(stdout);
    let mut line = String::new();
    out.read_line(&mut line)?;
    if line.trim() != "subscribed" {
        bail!("a bench subscriber did not start: {line:?}");
    }
    Ok((sub, out))
}

pub fn run(args: BenchIpcArgs) -> anyhow::Result<()> {
    check(&args)?;
    let BenchSession {
        prefix,
        genud_bin,
        genu_bin,
        session,
        status,
    } = BenchSession::open(args.prefix.as_deref(), "genu-bench-ipc")?;

    let (wait, config) = (args.wait.name(), args.config.as_deref());
    let mut genud = start_genud(&genud_bin, &prefix, wait, config, &session, &status)?;
    let subscribers = start_subscribers(&genu_bin, &prefix, &args)?;
    let rss_start_kb = rss_kb(genud.pid()).unwrap_or(0);
    let replay = start_replay(&genu_bin, &prefix, args.rate)?;

    // Watch genud while the publisher runs: its RSS and its latest status.
    let watched = watch(&session, &status, genud.pid(), args.seconds, rss_start_kb)?;
    let (frames_sent, max_late_ms) = stop_replay(replay)?;

    // The subscribers end once the stream has been idle for a second.
    let per_subscriber = collect(subscribers, frames_sent)?;
    // genud's last status covers every frame; then stop it.
    let last_status = last_status_of(&session, &status)?.or(watched.last_status);
    let rss_end_kb = rss_kb(genud.pid()).unwrap_or(0);
    genud.terminate();
    genud.wait(Duration::from_secs(10))?;
    let daemon = last_status.unwrap_or_default();

    let e2e = worst(&per_subscriber, |s| s.from_acquisition);
    let hop = worst(&per_subscriber, |s| s.from_publish);
    let us = |ns: u64| ns as f64 * 1e-3;
    let report = Report {
        wait: args.wait.name(),
        rate_hz: args.rate,
        seconds: args.seconds,
        subscribers: args.subscribers,
        display_buffer: args.display_buffer,
        frames_sent,
        frames_received: per_subscriber
            .iter()
            .map(|s| s.summary.received)
            .min()
            .unwrap_or(0),
        lost: per_subscriber.iter().map(|s| s.lost).sum(),
        p50_us: e2e.p50_us,
        p99_us: e2e.p99_us,
        p999_us: e2e.p999_us,
        max_us: e2e.max_us,
        publish_p50_us: hop.p50_us,
        publish_p99_us: hop.p99_us,
        publish_max_us: hop.max_us,
        daemon_p50_us: us(median(watched.windows.iter().map(|w| w.latency_p50_ns))),
        daemon_p99_us: us(daemon.latency_total_p99_ns),
        daemon_p999_us: us(median(watched.windows.iter().map(|w| w.latency_p999_ns))),
        publisher_max_late_us: max_late_ms * 1e3,
        frames_in: daemon.frames_in,
        frames_out: daemon.frames_out,
        gaps: daemon.gaps,
        outliers: daemon.outliers,
        deadline_misses: daemon.deadline_misses,
        rss_start_kb,
        rss_warm_kb: watched.rss_warm_kb.unwrap_or(rss_start_kb),
        rss_end_kb,
        rss_max_kb: watched.rss_max_kb,
        per_subscriber,
    };
    print_report(args.json, &report, print_table)
}

/// The subscriber processes: the first with a recorder's queue, the others a display's.
fn start_subscribers(
    genu_bin: &Path,
    prefix: &str,
    args: &BenchIpcArgs,
) -> anyhow::Result<Vec<(Spawned, BufReader<ChildStdout>, usize)>> {
    let mut subscribers = Vec::with_capacity(args.subscribers);
    for i in 0..args.subscribers {
        let buffer = if i == 0 {
            Topic::KneeLoad.qos().max_buffer
        } else {
            args.display_buffer
        };
        let (sub, out) = start_subscriber(genu_bin, prefix, buffer)?;
        subscribers.push((sub, out, buffer));
    }
    Ok(subscribers)
}

/// Stops the publisher; the frames it sent and its worst lateness, ms, from its last line.
fn stop_replay(mut replay: Spawned) -> anyhow::Result<(u64, f64)> {
    replay.terminate();
    replay.wait(Duration::from_secs(10))?;
    let mut replay_err = String::new();
    if let Some(mut e) = replay.child.stderr.take() {
        e.read_to_string(&mut replay_err)?;
    }
    parse_replay(&replay_err)
}

/// `genu replay` of the synthetic gait at `rate` Hz, its stderr kept for its last line.
fn start_replay(genu_bin: &Path, prefix: &str, rate: f64) -> anyhow::Result<Spawned> {
    Spawned::start(
        "genu replay",
        Command::new(genu_bin)
            .args(["replay", "--synthetic", "--prefix", prefix])
            .args(["--plate-rate-hz", &rate.to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::piped()),
    )
}

/// The worst of every subscriber's percentiles that `f` picks.
fn worst(
    per_subscriber: &[SubscriberReport],
    f: fn(&LatencySummary) -> Percentiles,
) -> Percentiles {
    per_subscriber
        .iter()
        .map(|s| f(&s.summary))
        .fold(Percentiles::default(), Percentiles::worst)
}

/// What watching genud during the run found.
struct Watched {
    rss_max_kb: u64,
    last_status: Option<DaemonStatus>,
    /// The status windows in which frames flowed.
    windows: Vec<DaemonStatus>,
    /// genud's RSS once warm: a fifth into the run, its queues and histograms have been touched.
    rss_warm_kb: Option<u64>,
}

/// genud's RSS and status every 200 ms for `seconds`, or until interrupted.
fn watch(
    session: &Session,
    status: &Inbox<DaemonStatus>,
    pid: i32,
    seconds: f64,
    rss_start_kb: u64,
) -> anyhow::Result<Watched> {
    let started = Instant::now();
    let mut rss_max_kb = rss_start_kb;
    let mut last_status: Option<DaemonStatus> = None;
    let mut windows: Vec<DaemonStatus> = Vec::new();
    // genud's RSS once warm: a fifth into the run, its queues and histograms have been touched.
    let mut rss_warm_kb = None;
    while started.elapsed().as_secs_f64() < seconds && !session.interrupted() {
        match session.sleep(Duration::from_millis(200)) {
            Ok(()) | Err(IpcError::Interrupted) => {}
            Err(e) => return Err(e.into()),
        }
        while let Some(s) = status.try_next()? {
            // A window in which frames flowed (the first may end before the publisher began).
            if last_status.is_some_and(|l| s.frames_in > l.frames_in) {
                windows.push(s);
            }
            last_status = Some(s);
        }
        let rss = rss_kb(pid).unwrap_or(0);
        rss_max_kb = rss_max_kb.max(rss);
        if rss_warm_kb.is_none() && started.elapsed().as_secs_f64() >= 0.2 * seconds {
            rss_warm_kb = Some(rss);
        }
    }
    Ok(Watched {
        rss_max_kb,
        last_status,
        windows,
        rss_warm_kb,
    })
}

/// Each subscriber's summary, read once it has ended, with what it lost of `frames_sent`.
fn collect(
    subscribers: Vec<(Spawned, BufReader<ChildStdout>, usize)>,
    frames_sent: u64,
) -> anyhow::Result<Vec<SubscriberReport>> {
    let mut per_subscriber = Vec::with_capacity(subscribers.len());
    for (i, (mut sub, mut out, buffer)) in subscribers.into_iter().enumerate() {
        let mut json = String::new();
        out.read_to_string(&mut json)?;
        sub.wait(Duration::from_secs(10))?;
        let summary: LatencySummary = serde_json::from_str(json.trim())
            .with_context(|| format!("subscriber {i} printed no summary: {json:?}"))?;
        per_subscriber.push(SubscriberReport {
            role: if i == 0 { "recorder" } else { "display" },
            buffer,
            lost: summary.lost_of(frames_sent),
            summary,
        });
    }
    Ok(per_subscriber)
}

/// The median of some values; 0 for none.
fn median(values: impl Iterator<Item = u64>) -> u64 {
    let mut v: Vec<u64> = values.collect();
    v.sort_unstable();
    v.get(v.len() / 2).copied().unwrap_or(0)
}

fn print_table(out: &mut impl Write, r: &Report) -> std::io::Result<()> {
    writeln!(
        out,
        "genu bench ipc: {} Hz for {} s, genud --wait {}, {} subscriber(s) (display queues {})",
        r.rate_hz, r.seconds, r.wait, r.subscribers, r.display_buffer
    )?;
    writeln!(
        out,
        "frames sent {}, received {} (fewest of any subscriber), lost {}",
        r.frames_sent, r.frames_received, r.lost
    )?;
    writeln!(
        out,
        "{:<36} {:>9} {:>9} {:>9} {:>9}",
        "µs", "p50", "p99", "p99.9", "max"
    )?;
    writeln!(
        out,
        "{:<36} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
        "acquisition stamp → subscriber", r.p50_us, r.p99_us, r.p999_us, r.max_us
    )?;
    writeln!(
        out,
        "{:<36} {:>9.1} {:>9.1} {:>9} {:>9.1}",
        "genud publish → subscriber", r.publish_p50_us, r.publish_p99_us, "", r.publish_max_us
    )?;
    writeln!(
        out,
        "{:<36} {:>9.1} {:>9.1} {:>9.1} {:>9}",
        "genud receive → publish", r.daemon_p50_us, r.daemon_p99_us, r.daemon_p999_us, ""
    )?;
    writeln!(
        out,
        "publisher max lateness {:.1} µs; genud gaps {}, outliers {}, deadline misses {}; genud RSS {} kB at start, {} warm, {} at the end (max {})",
        r.publisher_max_late_us,
        r.gaps,
        r.outliers,
        r.deadline_misses,
        r.rss_start_kb,
        r.rss_warm_kb,
        r.rss_end_kb,
        r.rss_max_kb
    )
}

/// `genu bench ipc-subscriber`: measures frames until the stream has been idle.
pub fn run_subscriber(args: BenchIpcSubscriberArgs) -> anyhow::Result<()> {
    let session = Session::open(&args.prefix, "genu-bench-subscriber")?;
    let frames = session.inbox::<KneeLoadFrame>(args.buffer, 0)?;
    let mut tally = LatencyTally::new()?;
    let mut stdout = std::io::stdout().lock();
    writeln!(stdout, "subscribed")?;
    stdout.flush()?;
    let idle = Duration::from_secs_f64(args.idle_s.max(0.1));
    let mut last_frame = Instant::now();
    loop {
        while let Some(received) = frames.receive_with(|f| (*f, monotonic_ns()))? {
            tally.record(&received.0, received.1);
            last_frame = Instant::now();
        }
        let idle_after_data = tally.received() > 0 && last_frame.elapsed() > idle;
        if idle_after_data || session.interrupted() {
            break;
        }
        match frames.wait(Duration::from_millis(50)) {
            Ok(()) => {}
            Err(IpcError::Interrupted) => break,
            Err(e) => return Err(e.into()),
        }
    }
    writeln!(stdout, "{}", serde_json::to_string(&tally.summary())?)?;
    Ok(())
}
