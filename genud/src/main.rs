//! genud: the iceoryx2 shell around genu's pipeline.
//!
//! Reads the configuration (every value has a default), opens the services, and runs two
//! threads: the hot thread (ports + pipeline, see `hot_loop`) and the housekeeping thread
//! (status, latency percentiles, dead-node cleanup). SIGINT/SIGTERM stop both cleanly, whatever
//! signal follows them (`signals`).

mod dump;
mod error;
mod hot_loop;
mod housekeeping;
mod realtime;
mod session;
mod stats;
mod warnings;

use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use clap::Parser;

use genu_daemon::config::{CONFIG_FILE, Config, ConfigError, WaitStrategy};
use genu_daemon::muscles::MuscleModel;
use genu_daemon::source_error::SourceError;

use crate::error::ShellError;

#[global_allocator]
static ALLOCATOR: genu_daemon::alloc_count::CountingAllocator =
    genu_daemon::alloc_count::CountingAllocator;

/// genu's real-time knee-load daemon.
///
/// Subscribes to P/force_plates and P/kinematics, computes per plate frame the external knee
/// moments and medial/lateral tibiofemoral contact forces, and publishes P/knee_load (one
/// frame per plate frame), P/steps (one per stance) and P/status (1 Hz).
/// Logging: GENU_LOG=error|warn|info|debug|trace (default info), to stderr.
#[derive(Debug, Parser)]
#[command(name = "genud", version)]
struct Args {
    /// TOML configuration file; every key is optional (see docs/configuration.md).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Domain prefix; overrides [ipc] prefix.
    #[arg(long, value_name = "P")]
    prefix: Option<String>,
    /// Wait strategy; overrides [ipc] wait.
    #[arg(long, value_enum)]
    wait: Option<WaitArg>,
    /// Print the resolved configuration and exit.
    #[arg(long)]
    check_config: bool,
    /// Write each leg's solve that fell back or failed to DIR as a JSON file that
    /// `genu bench qp --replay` solves again (docs/cli.md).
    #[arg(long, value_name = "DIR")]
    dump_failing: Option<PathBuf>,
    /// With --dump-failing: at most this many files in a run.
    #[arg(
        long,
        value_name = "N",
        default_value_t = 100,
        requires = "dump_failing"
    )]
    dump_failing_max: u32,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum WaitArg {
    Event,
    Spin,
    Hybrid,
}

/// Logs to stderr at `GENU_LOG`'s level, in colour only for a person at a terminal: a
/// redirected stderr (a file, a pipe, journald) gets plain text, and a set `NO_COLOR`
/// (no-color.org) turns colour off on a terminal too, as tracing-subscriber's own default does.
///
/// iceoryx2's own messages (warnings and worse) go through its console logger, which makes the
/// same terminal check on stderr for every line and writes plain text when redirected; it does
/// not look at `NO_COLOR`.
fn init_logging() {
    let level = match std::env::var("GENU_LOG").as_deref() {
        Ok("error") => tracing::Level::ERROR,
        Ok("warn") => tracing::Level::WARN,
        Ok("debug") => tracing::Level::DEBUG,
        Ok("trace") => tracing::Level::TRACE,
        _ => tracing::Level::INFO,
    };
    let colour = std::io::stderr().is_terminal()
        && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty());
    tracing_subscriber::fmt()
        .with_max_level(level)
        .with_writer(std::io::stderr)
        .with_ansi(colour)
        .with_target(false)
        .init();
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Warn);
}

/// Raw arguments → resolved configuration (file, then command-line overrides, then one
/// validation of the result) and the muscle model it names.
fn resolve(args: &Args) -> Result<(Config, MuscleModel), ConfigError> {
    let (mut cfg, text, origin) = match &args.config {
        Some(path) => {
            let text = SourceError::read_to_string(path, CONFIG_FILE)?;
            let origin = path.display().to_string();
            (Config::from_toml(&text, &origin)?, text, origin)
        }
        None => (Config::default(), String::new(), "<defaults>".to_string()),
    };
    if let Some(p) = &args.prefix {
        cfg.ipc.prefix = p.clone();
    }
    if let Some(w) = args.wait {
        cfg.ipc.wait = match w {
            WaitArg::Event => WaitStrategy::Event,
            WaitArg::Spin => WaitStrategy::Spin,
            WaitArg::Hybrid => WaitStrategy::Hybrid,
        };
    }
    cfg.validate(&text, &origin)?;
    // Loaded before any port opens, so a bad model file stops genud with the key and line.
    let model = cfg.load_muscle_model(
        &text,
        &origin,
        args.config.as_deref().and_then(|p| p.parent()),
    )?;
    tracing::info!(
        muscles_per_leg = model.muscles(genu_schemas::Leg::Right).len(),
        "muscle model loaded"
    );
    Ok((cfg, model))
}

fn run(cfg: Config, model: MuscleModel, args: &Args) -> Result<(), ShellError> {
    let counters = Arc::new(stats::SharedCounters::default());
    let (dump_sender, dump_writer) = match &args.dump_failing {
        Some(dir) => {
            let (sender, writer) = dump::dump_queue(dir.clone(), args.dump_failing_max);
            (Some(sender), Some(writer))
        }
        None => (None, None),
    };
    let (latency_tx, latency_rx) = stats::latency_queue();
    let sessions = Arc::new(session::SessionSlot::default());
    let housekeeping = housekeeping::Housekeeping {
        prefix: cfg.ipc.prefix.clone(),
        counters: Arc::clone(&counters),
        latency: latency_rx,
        wait_code: cfg.ipc.wait.code(),
        cleanup_period: Duration::from_secs_f64(cfg.ipc.cleanup_period_s),
        config: cfg.clone(),
        model: model.clone(),
        sessions: Arc::clone(&sessions),
        dumps: dump_writer,
        in_force: housekeeping::SubjectInForce::of(
            &cfg,
            0,
            [0; genu_schemas::subject::SUBJECT_NAME_BYTES],
        ),
    };
    let keeper = std::thread::Builder::new()
        .name("genud-housekeeping".into())
        .spawn(move || housekeeping.run())
        .map_err(|e| ShellError::Thread(format!("cannot start housekeeping thread: {e}")))?;

    // The hot loop runs on the main thread, which owns its !Send ports.
    let result = (|| {
        let hot =
            hot_loop::HotLoop::open(&cfg, model, Arc::clone(&counters), latency_tx, sessions)?
                .with_dumps(dump_sender);
        realtime::apply(&cfg.realtime);
        let (grf_ms, kin_ms) = hot.filter_delays_ms();
        tracing::info!(
            prefix = %cfg.ipc.prefix,
            wait = ?cfg.ipc.wait,
            config_hash = format!("{:016x}", cfg.hash()),
            grf_filter_delay_ms = format!("{grf_ms:.1}"),
            kinematics_filter_delay_ms = format!("{kin_ms:.1}"),
            "genud running: static optimisation over the gait2392 muscles, point-contact split"
        );
        hot.run()
    })();
    counters.request_shutdown();
    match keeper.join() {
        Ok(r) => r?,
        Err(_) => return Err(ShellError::Thread("housekeeping thread panicked".into())),
    }
    result
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    init_logging();
    match start(&args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // One line with each cause once; never a backtrace for a user's mistake, which
            // `main` returning the error would print wherever RUST_BACKTRACE is set.
            eprintln!("genud: {}", genu_daemon::error_line::error_line(e.as_ref()));
            std::process::ExitCode::FAILURE
        }
    }
}

fn start(args: &Args) -> anyhow::Result<()> {
    let (cfg, model) = resolve(args)?;
    if args.check_config {
        println!("{cfg:#?}");
        return Ok(());
    }
    run(cfg, model, args)?;
    Ok(())
}
