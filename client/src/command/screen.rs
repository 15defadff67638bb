//! `genu screen`: the patient screen. Serves the page (`genu_client::live::screen`) and keeps every
//! connected browser current from genud's knee-load frames and steps.
//!
//! This is the imperative shell. The main thread is the IPC thread: it reads the ports, feeds
//! the pure [`Screen`], and publishes a whole view to the [`Hub`] at display rate, and at
//! once when a step arrives. The server's threads take views from the hub; a full browser
//! channel drops its oldest view, so no browser can slow this loop or genud.

use std::io::Write;
use std::net::{SocketAddr, TcpListener};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;

use genu_client::feedback::scoring::SubjectFile;
use genu_client::live::display::{Connection, LegsShown};
use genu_client::live::screen::hub::Hub;
use genu_client::live::screen::model::Screen;
use genu_client::live::screen::server;
use genu_schemas::ports::{IpcError, Session};
use genu_schemas::services::Topic;
use genu_schemas::{DaemonStatus, FirstPeakEvent, KneeLoadFrame, StepEvent};

use super::displays::{self, StepsLog};
use crate::cli::{LegsArg, ScreenArgs};

/// Views per second sent to browsers between steps: smooth for a trace, and a small fraction
/// of what the knee-load stream carries (1–2 kHz).
const VIEW_INTERVAL: Duration = Duration::from_millis(33);

/// The longest the loop sleeps waiting for a knee-load frame, so views keep coming (and the
/// badge keeps telling the truth) when genud is silent.
const WAIT: Duration = Duration::from_millis(10);

/// As deep as genud lets a subscriber queue: 1 s of knee-load frames at 1 kHz.
const FRAMES_BUFFER: usize = Topic::KneeLoad.qos().max_buffer;

fn legs(l: LegsArg) -> LegsShown {
    match l {
        LegsArg::Both => LegsShown::Both,
        LegsArg::Right => LegsShown::Right,
        LegsArg::Left => LegsShown::Left,
    }
}

/// The whole picture to every browser, with the connection judged from the ages of the last
/// status and the last step.
fn publish_view(
    screen: &mut Screen,
    hub: &Hub,
    (last_status, last_step): (Option<Instant>, Instant),
    prefix: &str,
) -> anyhow::Result<()> {
    let connection = Connection::from_ages(last_status.map(|t| t.elapsed()), last_step.elapsed());
    let view = screen.view(connection, prefix);
    let json = serde_json::to_string(&view).context("serialising the view")?;
    hub.publish(Arc::from(json));
    Ok(())
}

/// The screen's listening socket, or why it cannot have it.
fn listen(addr: SocketAddr) -> anyhow::Result<TcpListener> {
    TcpListener::bind(addr).with_context(|| {
        format!(
            "cannot listen on {addr} (is another genu screen serving it? choose another with --listen ADDR:PORT)"
        )
    })
}

/// Where the screen is served, and, when on every network, how to reach it.
fn print_serving(stdout: &mut impl Write, addr: SocketAddr, prefix: &str) -> std::io::Result<()> {
    writeln!(
        stdout,
        "genu screen: serving {} for prefix {}; Ctrl-C to stop",
        server::url_of(addr),
        prefix
    )?;
    if addr.ip().is_unspecified() {
        writeln!(
            stdout,
            "genu screen: listening on every network of this machine: open it at this machine's address, port {}",
            addr.port()
        )?;
    }
    stdout.flush()
}

/// Scores `step` on the screen, and saves a baseline it completed to the subject file.
fn take_step(
    screen: &mut Screen,
    step: &StepEvent,
    subject: &mut Option<SubjectFile>,
    args: &ScreenArgs,
    stdout: &mut impl Write,
) -> anyhow::Result<()> {
    let had_baseline = *screen.feedback().baseline();
    screen.on_step(step);
    if let Some(path) = &args.live.subject
        && *screen.feedback().baseline() != had_baseline
    {
        displays::save_subject(
            path,
            subject,
            screen.feedback().baseline(),
            Some(screen.baseline_stance()),
        )?;
        writeln!(stdout, "genu screen: baseline saved to {}", path.display())?;
    }
    Ok(())
}

pub fn run(args: ScreenArgs) -> anyhow::Result<()> {
    let listener = listen(args.listen)?;
    let addr = listener.local_addr().context("the listening address")?;
    // The subject file's baselines are in `state` already; its baseline stances go here.
    let (state, mut subject) = displays::initial_state(&args.live)?;
    let stance = subject
        .as_ref()
        .map(|f| f.stance.clone())
        .unwrap_or_default();
    let mut screen = Screen::new(state, legs(args.legs)).with_baseline_stance(stance);
    let session = Session::open(&args.live.prefix, "genu-screen")?;
    let frames = session.inbox::<KneeLoadFrame>(FRAMES_BUFFER, 0)?;
    let steps = session.inbox::<StepEvent>(16, 0)?;
    let first_peaks = session.inbox::<FirstPeakEvent>(16, 0)?;
    let status = session
        .inbox::<DaemonStatus>(4, 1)
        .context("cannot subscribe to status")?;
    let mut log = StepsLog::create(&args.live, "screen")?;
    let hub = Arc::new(Hub::default());
    server::spawn(listener, Arc::clone(&hub)).context("cannot start the server thread")?;

    let mut stdout = std::io::stdout().lock();
    print_serving(&mut stdout, addr, &args.live.prefix)?;

    let started = Instant::now();
    let mut last_status: Option<Instant> = None;
    // No step yet counts from the start, so a daemon without data reads as stale.
    let mut last_step = started;
    let mut last_view: Option<Instant> = None;
    let mut arrived: Vec<StepEvent> = Vec::with_capacity(16);
    loop {
        // Steps first, then frames: genud publishes a stance's frames before its step, so
        // every step taken here finds its whole stance fed in.
        arrived.clear();
        while let Some(step) = steps.try_next()? {
            arrived.push(step);
        }
        while let Some(frame) = frames.try_next()? {
            screen.on_frame(&frame);
        }
        // A first peak is shown at once: the foot is still down.
        let mut early = false;
        while let Some(e) = first_peaks.try_next()? {
            screen.on_first_peak(&e);
            early = true;
        }
        while status.try_next()?.is_some() {
            last_status = Some(Instant::now());
        }
        for step in &arrived {
            StepsLog::write(&mut log, step)?;
            last_step = Instant::now();
            take_step(&mut screen, step, &mut subject, &args, &mut stdout)?;
        }
        if early || !arrived.is_empty() || last_view.is_none_or(|t| t.elapsed() >= VIEW_INTERVAL) {
            publish_view(
                &mut screen,
                &hub,
                (last_status, last_step),
                &args.live.prefix,
            )?;
            last_view = Some(Instant::now());
        }
        if displays::time_is_up(&args.live, started) || session.interrupted() {
            return Ok(());
        }
        match frames.wait(WAIT) {
            Ok(()) => {}
            Err(IpcError::Interrupted) => return Ok(()),
            Err(e) => return Err(e.into()),
        }
    }
}
