//! `genu bench load`: the patient-screen session on a busy PC. It starts genud, `genu screen`
//! (with a headless Chromium showing the page), `genu feedback`, N CPU hogs, and a synthetic
//! walk (`genu replay --synthetic --steps`), all on a private prefix, and counts what a
//! therapist would see: the steps, those scored (the same verdict as the screen's,
//! `feedback::scoring::Exclusion`), the fallback frames inside them, and each knee-load
//! frame's latency from its acquisition stamp to this process.
//!
//! The hogs are busy threads of this process, each spinning until the walk is over: to the
//! scheduler each is one more runnable task, as another program's thread would be.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use serde::Serialize;

use genu_client::bench::latency::LatencyTally;
use genu_client::feedback::scoring::Exclusion;
use genu_schemas::clock::monotonic_ns;
use genu_schemas::ports::{Inbox, IpcError, Session};
use genu_schemas::services::Topic;
use genu_schemas::{DaemonStatus, KneeLoadFrame, StepEvent};

use super::bench_procs::{
    BenchSession, Spawned, last_status_of, parse_replay, print_report, start_genud,
};
use crate::cli::BenchLoadArgs;

/// The whole result, as `--json` prints it.
#[derive(Debug, Serialize)]
struct Report {
    hogs: usize,
    cpus: usize,
    browser: bool,
    steps: usize,
    scored: usize,
    /// Steps left unscored, by reason (`Exclusion::name`).
    excluded: Vec<(&'static str, usize)>,
    fallback_frames: u64,
    steps_with_fallback_frames: usize,
    frames_sent: u64,
    frames_received: u64,
    p50_us: f64,
    p99_us: f64,
    max_us: f64,
    daemon_p99_us: f64,
    deadline_misses: u64,
    fallbacks: u64,
}

/// What the session's subscriber saw while the walk ran, and what the walk sent.
struct Seen {
    steps: Vec<StepEvent>,
    tally: LatencyTally,
    frames_sent: u64,
}

pub fn run(args: BenchLoadArgs) -> anyhow::Result<()> {
    if args.hogs > 64 {
        bail!("--hogs must be 0–64, got {}", args.hogs);
    }
    if !(2..=10_000).contains(&args.steps) {
        bail!("--steps must be 2–10000, got {}", args.steps);
    }
    let BenchSession {
        prefix,
        genud_bin,
        genu_bin,
        session,
        status,
    } = BenchSession::open(args.prefix.as_deref(), "genu-bench-load")?;
    let frames = session.inbox::<KneeLoadFrame>(Topic::KneeLoad.qos().max_buffer, 0)?;
    let steps = session.inbox::<StepEvent>(Topic::Steps.qos().max_buffer, 0)?;

    let mut genud = start_genud(
        &genud_bin,
        &prefix,
        "event",
        args.config.as_deref(),
        &session,
        &status,
    )?;
    let (screen, url) = start_screen(&genu_bin, &prefix)?;
    let feedback = Spawned::start(
        "genu feedback",
        Command::new(&genu_bin)
            .args(["feedback", "--prefix", &prefix])
            .stdout(Stdio::null())
            .stderr(Stdio::null()),
    )?;
    let browser = if args.no_browser {
        None
    } else {
        Some(Browser::open(&url)?)
    };
    // The page loads and connects before the walk begins.
    std::thread::sleep(Duration::from_secs(2));
    let hogs = Hogs::start(args.hogs);
    let seen = walk(&session, &frames, &steps, &genu_bin, &prefix, args.steps)?;
    drop(hogs);
    if let Some(exit) = genud.child.try_wait()? {
        bail!("genud exited during the walk ({exit}); its log above says why");
    }
    let daemon = last_status_of(&session, &status)?.unwrap_or_default();
    drop(browser);
    drop(feedback);
    drop(screen);
    genud.terminate();
    genud.wait(Duration::from_secs(10))?;
    let report = report(&args, &seen, &daemon);
    print_report(args.json, &report, print_table)
}

/// `genu screen` on a free port of this machine, and the page's address from its first line.
fn start_screen(genu_bin: &Path, prefix: &str) -> anyhow::Result<(Spawned, String)> {
    let mut screen = Spawned::start(
        "genu screen",
        Command::new(genu_bin)
            .args(["screen", "--listen", "127.0.0.1:0", "--prefix", prefix])
            .stdout(Stdio::piped())
            .stderr(Stdio::null()),
    )?;
    let stdout = screen
        .child
        .stdout
        .take()
        .context("genu screen has no stdout")?;
    let mut line = String::new();
    BufReader::new(stdout).read_line(&mut line)?;
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .with_context(|| format!("genu screen did not say where it serves: {line:?}"))?
        .to_string();
    Ok((screen, url))
}

/// Runs the synthetic walk to its end, receiving every knee-load frame and step meanwhile,
/// then for a second more (the last steps and frames in flight).
fn walk(
    session: &Session,
    frames: &Inbox<KneeLoadFrame>,
    steps: &Inbox<StepEvent>,
    genu_bin: &Path,
    prefix: &str,
    step_count: usize,
) -> anyhow::Result<Seen> {
    let mut replay = Spawned::start(
        "genu replay",
        Command::new(genu_bin)
            .args(["replay", "--synthetic", "--prefix", prefix])
            .args(["--steps", &step_count.to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::piped()),
    )?;
    let mut seen = Seen {
        steps: Vec::with_capacity(step_count + 4),
        tally: LatencyTally::new()?,
        frames_sent: 0,
    };
    let mut ended: Option<Instant> = None;
    while ended.is_none_or(|t| t.elapsed() < Duration::from_secs(1)) {
        if session.interrupted() {
            bail!("interrupted");
        }
        match frames.wait(Duration::from_millis(50)) {
            Ok(()) | Err(IpcError::Interrupted) => {}
            Err(e) => return Err(e.into()),
        }
        while let Some((f, at)) = frames.receive_with(|f| (*f, monotonic_ns()))? {
            seen.tally.record(&f, at);
        }
        while let Some(s) = steps.try_next()? {
            seen.steps.push(s);
        }
        if ended.is_none() && replay.child.try_wait()?.is_some() {
            ended = Some(Instant::now());
        }
    }
    let mut stderr = String::new();
    if let Some(mut e) = replay.child.stderr.take() {
        std::io::Read::read_to_string(&mut e, &mut stderr)?;
    }
    (seen.frames_sent, _) = parse_replay(&stderr)?;
    Ok(seen)
}

/// N threads that keep a CPU busy each until dropped.
struct Hogs {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl Hogs {
    fn start(n: usize) -> Hogs {
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..n)
            .map(|_| {
                let stop = Arc::clone(&stop);
                std::thread::spawn(move || {
                    let mut x = 0u64;
                    while !stop.load(Ordering::Relaxed) {
                        // Work the optimiser cannot remove, between checks of the flag.
                        for i in 0..10_000u64 {
                            x = std::hint::black_box(x.wrapping_mul(6364136223846793005) ^ i);
                        }
                    }
                })
            })
            .collect();
        Hogs { stop, threads }
    }
}

impl Drop for Hogs {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// A headless Chromium showing the page, in its own process group and scratch profile;
/// dropped, every process of it is killed and the profile removed.
struct Browser {
    group: i32,
    profile: PathBuf,
    child: std::process::Child,
}

impl Browser {
    fn open(url: &str) -> anyhow::Result<Browser> {
        use std::os::unix::process::CommandExt;
        let chromium = genu_client::bench::chromium::find().context(
            "headless Chromium not found (looked for $GENU_CHROMIUM, chromium, \
             chromium-browser on PATH): install Debian's `chromium`, or pass --no-browser",
        )?;
        let profile =
            std::env::temp_dir().join(format!("genu-bench-load-browser-{}", std::process::id()));
        std::fs::create_dir_all(&profile)
            .with_context(|| format!("cannot create {}", profile.display()))?;
        let child = Command::new(&chromium)
            .args(["--headless", "--no-sandbox", "--disable-gpu"])
            .args(["--disable-dev-shm-usage", "--no-first-run", "--mute-audio"])
            .arg(format!("--user-data-dir={}", profile.display()))
            .arg(url)
            .env("HOME", &profile)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .process_group(0)
            .spawn()
            .with_context(|| format!("cannot start {}", chromium.display()))?;
        Ok(Browser {
            group: child.id() as i32,
            profile,
            child,
        })
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        // SAFETY: kill(2) has no memory-safety preconditions; the negative pid names the group
        // this browser was started in, which holds only its processes.
        unsafe { libc::kill(-self.group, libc::SIGKILL) };
        let _ = self.child.wait();
        // Chromium's crash handlers leave the group (setsid); they carry the profile's path.
        let marker = self.profile.to_string_lossy().into_owned();
        for _ in 0..100 {
            let left = processes_mentioning(&marker);
            if left.is_empty() {
                break;
            }
            for pid in left {
                // SAFETY: as above; pid was a live process naming our profile just now.
                unsafe { libc::kill(pid, libc::SIGKILL) };
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = std::fs::remove_dir_all(&self.profile);
    }
}

/// Processes whose command line contains `marker`.
fn processes_mentioning(marker: &str) -> Vec<i32> {
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    dir.filter_map(|e| e.ok()?.file_name().to_str()?.parse::<i32>().ok())
        .filter(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .is_ok_and(|c| String::from_utf8_lossy(&c).contains(marker))
        })
        .collect()
}

fn report(args: &BenchLoadArgs, seen: &Seen, daemon: &DaemonStatus) -> Report {
    let mut excluded: Vec<(&'static str, usize)> =
        Exclusion::ALL.iter().map(|e| (e.name(), 0)).collect();
    let mut scored = 0;
    for s in &seen.steps {
        match Exclusion::of(s.quality) {
            None => scored += 1,
            Some(e) => {
                if let Some(row) = excluded.iter_mut().find(|r| r.0 == e.name()) {
                    row.1 += 1;
                }
            }
        }
    }
    let latency = seen.tally.summary().from_acquisition;
    Report {
        hogs: args.hogs,
        cpus: std::thread::available_parallelism().map_or(0, |n| n.get()),
        browser: !args.no_browser,
        steps: seen.steps.len(),
        scored,
        excluded,
        fallback_frames: seen
            .steps
            .iter()
            .map(|s| u64::from(s.fallback_frames))
            .sum(),
        steps_with_fallback_frames: seen.steps.iter().filter(|s| s.fallback_frames > 0).count(),
        frames_sent: seen.frames_sent,
        frames_received: seen.tally.received(),
        p50_us: latency.p50_us,
        p99_us: latency.p99_us,
        max_us: latency.max_us,
        daemon_p99_us: daemon.latency_total_p99_ns as f64 * 1e-3,
        deadline_misses: daemon.deadline_misses,
        fallbacks: daemon.fallbacks,
    }
}

fn print_table(out: &mut impl Write, r: &Report) -> std::io::Result<()> {
    writeln!(
        out,
        "genu bench load: {} hog(s) on {} CPU(s); genud, genu screen{}, genu feedback and a synthetic walk",
        r.hogs,
        r.cpus,
        if r.browser {
            " with headless Chromium"
        } else {
            ""
        },
    )?;
    let share = 100.0 * r.scored as f64 / r.steps.max(1) as f64;
    writeln!(
        out,
        "steps {}, scored {} ({share:.0} %); not scored: {}",
        r.steps,
        r.scored,
        r.excluded
            .iter()
            .map(|(name, n)| format!("{name} {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    )?;
    writeln!(
        out,
        "fallback frames in steps {} (in {} steps); genud fallbacks {}, deadline misses {}",
        r.fallback_frames, r.steps_with_fallback_frames, r.fallbacks, r.deadline_misses
    )?;
    writeln!(
        out,
        "knee-load frames sent {}, received {}; acquisition stamp → this subscriber p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs; genud receive → publish p99 {:.1} µs",
        r.frames_sent, r.frames_received, r.p50_us, r.p99_us, r.max_us, r.daemon_p99_us
    )
}
