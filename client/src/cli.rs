//! The clap types of every `genu` verb (docs/cli.md). Parsing only; each verb resolves its own
//! raw arguments into settings in `command/<verb>.rs`.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

use genu_schemas::services::DEFAULT_PREFIX;

/// genu: real-time knee-load biofeedback. Talks to `genud` over iceoryx2 shared memory.
#[derive(Debug, Parser)]
#[command(name = "genu", version)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Start genud, replay the bundled real trial into it in a loop, and print a line per step.
    Demo(DemoArgs),
    /// Publish a trial onto P/force_plates and P/kinematics at its own rates.
    Replay(ReplayArgs),
    /// Live pose tracking: calibrate the subject, then turn P/markers into P/kinematics.
    Track(TrackArgs),
    /// Write P/knee_load (and P/steps) to CSV.
    Record(RecordArgs),
    /// Per-step feedback against a baseline, for gait retraining: the operator console on a
    /// terminal, else one line per step.
    Feedback(FeedbackArgs),
    /// The patient screen: serve a page that shows every step against the target, live, to
    /// any number of browsers.
    Screen(ScreenArgs),
    /// Draw a session's steps.csv (and frames.csv) as one PNG: per-step metric against
    /// baseline and target, stance-averaged medial force, and the summary.
    Report(ReportArgs),
    /// Print genud's latest status.
    Status(StatusArgs),
    /// Print the wire contract: every wire type's iceoryx2 name, size, alignment and fields,
    /// every service's payload and QoS, and the constants a client needs.
    Schema(SchemaArgs),
    /// Lab Streaming Layer bridges (the Python package's `genu.lsl`): `in` (LSL mocap and
    /// force streams into P/markers and P/force_plates), `out` (P/knee_load and P/steps to
    /// LSL), `play` (a replay's raw markers and plates as LSL streams in real time).
    Lsl(LslArgs),
    /// The 2-D radiograph models (Maquet, Kettelkamp, Minns): static-stance medial and lateral
    /// knee load from landmarks on a long-leg radiograph, for pre-operative planning.
    Radiograph(RadiographArgs),
    /// Run the pipeline offline on a recording: DIR/frames.csv, DIR/steps.csv, DIR/frames.sto.
    Analyze(AnalyzeArgs),
    /// Compare a recording's medial, lateral and total contact force with a reference (an
    /// instrumented implant, or another model's joint reaction) over the leg's stance.
    Validate(ValidateArgs),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Static-optimisation solvers on every stance frame of a real trial, in one run: warm
    /// and cold active set, Clarabel reused and fresh, and the whole frame.
    Qp(BenchQpArgs),
    /// End-to-end latency and loss, publisher → genud → subscribers, with real processes: a
    /// synthetic publisher at the rate, genud, and N subscribers (the first a recorder, the
    /// others displays).
    Ipc(BenchIpcArgs),
    /// The patient-screen session on a busy PC: genud, genu screen with a headless Chromium,
    /// genu feedback and a synthetic walk beside N CPU hogs; how many steps are scored, the
    /// fallback frames, and the frames' latency.
    Load(BenchLoadArgs),
    /// Feedback delay: how long after a force step and a pose step (injected in signal time
    /// through the pipeline) the published medial force makes half of its change, filters
    /// included.
    Delay(BenchDelayArgs),
    /// One subscriber of `genu bench ipc` (started by it): measures every knee-load frame
    /// until the stream has been idle, then prints its summary as JSON.
    #[command(hide = true)]
    IpcSubscriber(BenchIpcSubscriberArgs),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum WaitArg {
    Event,
    Spin,
    Hybrid,
}

impl WaitArg {
    /// The name genud's `--wait` takes.
    pub fn name(self) -> &'static str {
        match self {
            WaitArg::Event => "event",
            WaitArg::Spin => "spin",
            WaitArg::Hybrid => "hybrid",
        }
    }
}

#[derive(Debug, Args)]
pub struct BenchIpcArgs {
    /// How long the publisher sends, s.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Plate frames per second (100–20 000).
    #[arg(long, value_name = "HZ", default_value_t = 1000.0)]
    pub rate: f64,
    /// genud's wait strategy.
    #[arg(long, value_enum, default_value_t = WaitArg::Event)]
    pub wait: WaitArg,
    /// Subscribers of P/knee_load (1–12): the first a recorder with the deepest queue, the
    /// others displays with `--display-buffer`.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub subscribers: usize,
    /// genud's configuration (e.g. a `[realtime]` table pinning its hot thread or giving it
    /// SCHED_FIFO); `--wait` overrides its `[ipc] wait`.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Queue depth of each display subscriber, frames (the recorder's is 1024).
    #[arg(long, value_name = "N", default_value_t = 256)]
    pub display_buffer: usize,
    /// One JSON object on stdout. Keys: wait, rate_hz, seconds, subscribers, frames_sent,
    /// frames_received (the fewest any subscriber received), lost (summed over subscribers),
    /// p50_us, p99_us, p999_us, max_us (acquisition stamp → subscriber, the worst subscriber
    /// per percentile), publish_p50_us, publish_p99_us, publish_max_us (genud's publish →
    /// subscriber), daemon_p99_us (genud's receive → publish since it started),
    /// daemon_p50_us and daemon_p999_us (the median of its 1 s windows),
    /// publisher_max_late_us, genud counters (frames_in, frames_out, gaps, outliers,
    /// deadline_misses), genud's RSS (rss_start_kb, rss_warm_kb a fifth into the run,
    /// rss_end_kb, rss_max_kb) and per_subscriber (role, buffer, lost, received, latencies).
    #[arg(long)]
    pub json: bool,
    /// Domain prefix (default: a private one per run, so it never disturbs a running genud).
    #[arg(long, value_name = "P")]
    pub prefix: Option<String>,
}

#[derive(Debug, Args)]
pub struct BenchLoadArgs {
    /// Busy threads beside the session, each keeping a CPU busy (0–64).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub hogs: usize,
    /// Stances the synthetic walk takes (both legs counted).
    #[arg(long, value_name = "N", default_value_t = 40)]
    pub steps: usize,
    /// genud's configuration (e.g. a `[realtime]` table).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Leave the browser out (no Chromium on this machine).
    #[arg(long)]
    pub no_browser: bool,
    /// One JSON object on stdout. Keys: hogs, cpus, browser, steps, scored, excluded (reason,
    /// count pairs), fallback_frames (summed over the steps), steps_with_fallback_frames,
    /// frames_sent, frames_received, p50_us, p99_us, max_us (acquisition stamp → this
    /// process's subscriber), daemon_p99_us (genud's receive → publish since it started),
    /// deadline_misses, fallbacks.
    #[arg(long)]
    pub json: bool,
    /// Domain prefix (default: a private one per run, so it never disturbs a running genud).
    #[arg(long, value_name = "P")]
    pub prefix: Option<String>,
}

#[derive(Debug, Args)]
pub struct BenchDelayArgs {
    /// genud configuration whose `[signals]` conditioning to measure (default: the defaults).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Also run this recording (trial manifest) through the conditioning and through an
    /// offline zero-lag reference, and compare their clean steps' peaks.
    #[arg(long, value_name = "TRIAL.toml")]
    pub trial: Option<PathBuf>,
    /// One JSON object: grf_cutoff_hz, kinematics_cutoff_hz, force_step and pose_step, each
    /// with before_n, after_n, delay_ms (mean over the event's phase against the sampling)
    /// and worst_delay_ms; with --trial, also trial_cost (steps, lag_ms, residual_rms_n, and
    /// mean_pct/min_pct/max_pct for peak1_medial, peak1_total, peak2_medial, peak_kam).
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchIpcSubscriberArgs {
    /// Queue depth, frames.
    #[arg(long, value_name = "N")]
    pub buffer: usize,
    /// End once no frame arrived for this long after the first, s.
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    pub idle_s: f64,
    /// Domain prefix.
    #[arg(long, value_name = "P")]
    pub prefix: String,
}

#[derive(Debug, Args)]
pub struct BenchQpArgs {
    /// One JSON object: trial, emg_channels, frames, warm_median_us, warm_p99_us, warm_mean_iterations,
    /// cold_median_us, cold_p99_us, clarabel_median_us, clarabel_p99_us,
    /// clarabel_fresh_median_us, clarabel_fresh_p99_us, clarabel_over_warm_median,
    /// static_opt_leg_median_us, static_opt_leg_p99_us, envelope_approximate_fraction,
    /// frame_median_us, frame_p99_us, frame_best_median_us, frame_best_p99_us (each frame's
    /// fastest of 5 identical passes), frame_pace_us, frame_pace_spin, max_abs_diff_vs_clarabel, warm_failures,
    /// optimised_build.
    #[arg(long)]
    pub json: bool,
    /// Idle this many µs before each whole-frame timing, as live genud idles between plate
    /// frames (e.g. 900 at 1 kHz). Default: frames back to back.
    #[arg(long, value_name = "N")]
    pub pace_us: Option<u64>,
    /// With --pace-us: idle by spinning on the clock instead of sleeping, so the core stays
    /// awake and no other task runs on it in between (what is left is the cost of the
    /// frame's own data going cold, not of the core being put to sleep).
    #[arg(long, requires = "pace_us")]
    pub pace_spin: bool,
    /// Trial manifest (default: the bundled data/vicon-walking/trial.toml).
    #[arg(long, value_name = "TRIAL.toml")]
    pub trial: Option<PathBuf>,
    /// Read the trial manifest's data files from DIR instead of beside it.
    #[arg(long, value_name = "DIR")]
    pub data_dir: Option<PathBuf>,
    /// genud configuration to bench with (e.g. `[solver] muscle_physiology`); the trial's
    /// subject and plate mapping apply on top. Default: the defaults.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Instead of the trial: solve again one solve genud dumped with `--dump-failing`, by the
    /// same fallback chain, and print each solver's status and median time (--json keys:
    /// file, seq, leg, n, dumped_path, replayed_path, chain_median_us, cold_status,
    /// cold_iterations, cold_median_us, clarabel_status, clarabel_iterations,
    /// clarabel_median_us, validation).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["trial", "data_dir", "config", "pace_us"])]
    pub replay: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct AnalyzeArgs {
    /// Trial manifest (TRIAL.toml).
    pub trial: PathBuf,
    /// Output directory (created if needed).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// genud configuration to analyse with (the manifest's subject and plate mapping apply on top).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Read the manifest's data files from DIR instead of beside the manifest (for data
    /// kept apart from the manifest, e.g. under a licence that keeps it out of a repository).
    #[arg(long, value_name = "DIR")]
    pub data_dir: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct ValidateArgs {
    /// Trial manifest (TRIAL.toml).
    pub trial: PathBuf,
    /// The reference forces: a CSV with a header line (after any `#` lines).
    #[arg(long, value_name = "REF.csv")]
    pub reference: PathBuf,
    /// The leg the reference measures (default: the only leg whose steps it covers).
    #[arg(long, value_enum)]
    pub leg: Option<LegArg>,
    /// genud configuration to analyse with (the manifest's subject and plate mapping apply on top).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Read the manifest's data files from DIR instead of beside the manifest.
    #[arg(long, value_name = "DIR")]
    pub data_dir: Option<PathBuf>,
    /// Search lags of up to ± this many ms for the best alignment of each curve (0: none).
    #[arg(long, value_name = "MS", default_value_t = 50.0)]
    pub lag_search: f64,
    /// Draw genu and the reference over the stance, with the envelope, to this PNG.
    #[arg(long, value_name = "out.png")]
    pub plot: Option<PathBuf>,
    /// The PNG's size, px.
    #[arg(long, value_name = "WxH", default_value = "1400x1400", value_parser = genu_client::offline::report::parse_size)]
    pub size: (u32, u32),
    /// One JSON object on stdout instead of the table (format "genu-validation/1").
    #[arg(long)]
    pub json: bool,
    /// The reference's time column, s on the trial's own clock.
    #[arg(long, value_name = "NAME", default_value = "time_c3d_s")]
    pub time_column: String,
    /// The reference's medial force column, N.
    #[arg(long, value_name = "NAME", default_value = "medial_N")]
    pub medial_column: String,
    /// The reference's lateral force column, N.
    #[arg(long, value_name = "NAME", default_value = "lateral_N")]
    pub lateral_column: String,
    /// The reference's total force column, N; `-` takes medial + lateral.
    #[arg(long, value_name = "NAME", default_value = "medial_plus_lateral_N")]
    pub total_column: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LegArg {
    Right,
    Left,
}

impl LegArg {
    /// The leg.
    pub fn leg(self) -> genu_schemas::Leg {
        match self {
            LegArg::Right => genu_schemas::Leg::Right,
            LegArg::Left => genu_schemas::Leg::Left,
        }
    }
}

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// How long to run, s.
    #[arg(long, default_value_t = 20.0)]
    pub seconds: f64,
    /// Domain prefix (default: a private one per demo, so it never disturbs a running genud).
    #[arg(long, value_name = "P")]
    pub prefix: Option<String>,
    /// Trial to replay in a loop (default: the bundled data/vicon-walking/trial.toml).
    #[arg(long, value_name = "TRIAL.toml")]
    pub trial: Option<PathBuf>,
    /// Use the synthetic treadmill subject instead of a recorded trial.
    #[arg(long)]
    pub synthetic: bool,
    /// Synthetic subject that switches to a medial-thrust gait halfway (implies --synthetic).
    #[arg(long)]
    pub medial_thrust: bool,
}

/// Synthetic subject and gait options, shared by `replay --synthetic` and `demo`.
#[derive(Debug, Args, Clone)]
pub struct SyntheticArgs {
    /// Generate treadmill walking instead of reading a trial.
    #[arg(long)]
    pub synthetic: bool,
    /// Synthetic: walk with a medial knee thrust in stance (KAM −20…40 %).
    #[arg(long)]
    pub medial_thrust: bool,
    /// Synthetic, with --medial-thrust: walk normally for the first N stances (both legs
    /// counted), a baseline for the feedback, then with the thrust.
    #[arg(
        long,
        value_name = "N",
        default_value_t = 0,
        requires = "medial_thrust"
    )]
    pub thrust_after: u32,
    /// Synthetic: stop after N complete stances (both legs counted); default endless.
    #[arg(long, value_name = "N")]
    pub steps: Option<u32>,
    /// Synthetic: random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Synthetic: body mass, kg.
    #[arg(long, default_value_t = 75.0)]
    pub mass_kg: f64,
    /// Synthetic: body height, m.
    #[arg(long, default_value_t = 1.75)]
    pub height_m: f64,
    /// Synthetic: walking direction in the lab XY plane, degrees from +X.
    #[arg(long, default_value_t = 0.0)]
    pub heading_deg: f64,
    /// Synthetic: plate rate, Hz.
    #[arg(long, default_value_t = 1000.0)]
    pub plate_rate_hz: f64,
    /// Synthetic: kinematics rate, Hz.
    #[arg(long, default_value_t = 100.0)]
    pub kinematics_rate_hz: f64,
}

#[derive(Debug, Args)]
pub struct TrackArgs {
    /// Marker set: a preset (vicon-walking, opensim-subject01) or a marker-set TOML file.
    #[arg(long, value_name = "SET", required_unless_present = "recalibrate")]
    pub marker_set: Option<String>,
    /// Calibrate from this static trial (TRC or C3D) instead of from the live stream.
    #[arg(
        long = "static",
        value_name = "FILE",
        conflicts_with = "calibrate_seconds"
    )]
    pub static_trial: Option<PathBuf>,
    /// Lab frame of the static trial's file.
    #[arg(long, value_enum, default_value = "z-up")]
    pub lab: LabArg,
    /// Calibrate on the first S seconds of the live stream, the subject standing still
    /// (default 2 without --static); with --recalibrate, how long the running tracker
    /// collects.
    #[arg(long, value_name = "S")]
    pub calibrate_seconds: Option<f64>,
    /// Announce the session's subject from this TOML on P/subject: `[subject]` name,
    /// mass_kg, height_m, legs and `[subject.knee]`, `[plates] mapping`, `[weights]`, keyed
    /// as in genud's config (a trial manifest works too). Unset keys stay as genud has them.
    #[arg(long, value_name = "FILE.toml", conflicts_with = "recalibrate")]
    pub subject_settings: Option<PathBuf>,
    /// Ask the `genu track` running under --prefix to calibrate again on the live stream,
    /// then exit.
    #[arg(long)]
    pub recalibrate: bool,
    /// Domain prefix.
    #[arg(long, value_name = "P", default_value = DEFAULT_PREFIX)]
    pub prefix: String,
}

/// A file's lab frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LabArg {
    /// Z up (C3D from Vicon, Qualisys, Motion Analysis; genu's own files).
    ZUp,
    /// OpenSim: X forward, Y up, Z right.
    YUpOpensim,
}

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// Trial manifest (TRIAL.toml) to replay at its own rates.
    pub trial: Option<PathBuf>,
    #[command(flatten)]
    pub synthetic: SyntheticArgs,
    /// Playback speed: 1 is real time, 2 twice as fast, `inf` as fast as possible.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Start again at the end, with time and seq continuing.
    #[arg(long = "loop")]
    pub repeat: bool,
    /// Publish the trial's raw markers on `P/markers` (names on `P/marker_layout`) instead of
    /// poses on `P/kinematics`, as a motion-capture system would: `genu track` turns them into
    /// poses.
    #[arg(long)]
    pub markers: bool,
    /// Domain prefix.
    #[arg(long, value_name = "P", default_value = DEFAULT_PREFIX)]
    pub prefix: String,
}

#[derive(Debug, Args)]
pub struct RecordArgs {
    /// Output CSV of knee-load frames (frames.csv columns plus `seq`).
    #[arg(long, value_name = "FILE.csv")]
    pub out: PathBuf,
    /// Output CSV of steps (steps.csv columns).
    #[arg(long, value_name = "FILE.csv")]
    pub steps_out: Option<PathBuf>,
    /// Stop after this many seconds.
    #[arg(long, value_name = "S", conflicts_with = "frames")]
    pub seconds: Option<f64>,
    /// Stop after this many knee-load frames.
    #[arg(long, value_name = "N")]
    pub frames: Option<u64>,
    /// Stop after this many seconds without any frame once recording has begun.
    #[arg(long, value_name = "S")]
    pub idle_timeout: Option<f64>,
    /// Domain prefix.
    #[arg(long, value_name = "P", default_value = DEFAULT_PREFIX)]
    pub prefix: String,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum MetricArg {
    FirstPeak,
    SecondPeak,
    Impulse,
    Kam,
    FirstPeakTotal,
}

#[derive(Debug, Args)]
pub struct FeedbackArgs {
    /// Plain lines, no colour or bars (for logs and screen readers).
    #[arg(long)]
    pub plain: bool,
    #[command(flatten)]
    pub live: LiveArgs,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum LegsArg {
    Both,
    Right,
    Left,
}

#[derive(Debug, Args)]
pub struct ScreenArgs {
    /// Address to serve the page on. The default is this machine only; `0.0.0.0:8080`
    /// serves every network the machine is on (a screen on another computer), and port 0
    /// picks a free port (the line on stdout names it).
    #[arg(long, value_name = "ADDR:PORT", default_value = "127.0.0.1:8080")]
    pub listen: std::net::SocketAddr,
    /// The legs the screen shows (the treated knee alone, or both).
    #[arg(long, value_enum, default_value_t = LegsArg::Both)]
    pub legs: LegsArg,
    #[command(flatten)]
    pub live: LiveArgs,
}

/// What every live scoring client (`genu feedback`, `genu screen`) is told.
#[derive(Debug, Args)]
pub struct LiveArgs {
    #[command(flatten)]
    pub scoring: ScoringArgs,
    /// Subject file (TOML): its baselines are used when it exists; a baseline captured in
    /// this session is written to it.
    #[arg(long, value_name = "FILE")]
    pub subject: Option<std::path::PathBuf>,
    /// Write the session's steps to this CSV (steps.csv columns) as they arrive, each row
    /// flushed, so `genu report` can follow any session.
    #[arg(long, value_name = "FILE.csv")]
    pub steps_out: Option<std::path::PathBuf>,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long, value_name = "S")]
    pub seconds: Option<f64>,
    /// Domain prefix.
    #[arg(long, value_name = "P", default_value = DEFAULT_PREFIX)]
    pub prefix: String,
}

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// The session's steps.csv (from `genu record --steps-out` or `genu analyze`).
    #[arg(value_name = "STEPS.csv")]
    pub steps: PathBuf,
    /// The session's frames.csv: adds the stance-averaged medial force of the baseline
    /// steps against the last 10 retrained steps.
    #[arg(long, value_name = "FRAMES.csv")]
    pub frames: Option<PathBuf>,
    /// Subject file (TOML) whose baselines score the session; legs without one capture it
    /// from the session's first clean steps. Only read.
    #[arg(long, value_name = "FILE")]
    pub subject: Option<PathBuf>,
    /// Output PNG.
    #[arg(long, value_name = "report.png")]
    pub out: PathBuf,
    /// Image size, px.
    #[arg(long, value_name = "WxH", default_value = "1600x1200", value_parser = genu_client::offline::report::parse_size)]
    pub size: (u32, u32),
    #[command(flatten)]
    pub scoring: ScoringArgs,
}

/// How steps are scored, shared by `genu feedback` and `genu screen` (live) and `genu report`
/// (afterwards), so a report scores a session as it was fed back.
#[derive(Debug, Args, Clone, Copy)]
pub struct ScoringArgs {
    /// The per-step number to feed back and score.
    #[arg(long, value_enum, default_value_t = MetricArg::FirstPeak)]
    pub metric: MetricArg,
    /// Clean steps per leg that form the baseline.
    #[arg(long, value_name = "N", default_value_t = 10)]
    pub baseline_steps: usize,
    /// Target as a signed change against baseline, %: -15 asks for 15 % below baseline
    /// (a step is on target when its change reaches it).
    #[arg(long, value_name = "PCT", default_value_t = -10.0, allow_negative_numbers = true)]
    pub target: f64,
}

#[derive(Debug, Args)]
pub struct StatusArgs {
    /// One JSON object on stdout. Keys: every DaemonStatus field by name (ns and counts), plus
    /// latency_p50_us, latency_p99_us, latency_p999_us, latency_max_us, wait (event|spin|hybrid)
    /// and prefix.
    #[arg(long)]
    pub json: bool,
    /// How long to wait for genud's report, s.
    #[arg(long, value_name = "S", default_value_t = 3.0)]
    pub timeout: f64,
    /// Domain prefix.
    #[arg(long, value_name = "P", default_value = DEFAULT_PREFIX)]
    pub prefix: String,
}

/// `genu lsl`'s command line, declared here as well as in the Python package's
/// `genu.lsl.__main__` so that `--help` and mistakes need no Python; the words themselves
/// go on to `python -m genu.lsl` as typed. `tests/lsl.rs` checks the two declare the same
/// options.
#[derive(Debug, Args)]
pub struct LslArgs {
    #[command(subcommand)]
    pub command: LslCommand,
}

#[derive(Debug, Subcommand)]
pub enum LslCommand {
    /// LSL mocap, force and EMG streams → P/markers, P/force_plates, P/emg.
    In(LslInArgs),
    /// P/knee_load and P/steps → LSL KneeLoad and KneeSteps.
    Out(LslOutArgs),
    /// A replay's P/markers and P/force_plates → LSL Mocap and Force, in real time.
    Play(LslPlayArgs),
}

#[derive(Debug, Args)]
pub struct LslInArgs {
    /// genu domain prefix.
    #[arg(long, value_name = "P", default_value = DEFAULT_PREFIX)]
    pub prefix: String,
    /// The marker stream: name=…, type=…, source_id=… or a name; 'none' for no markers.
    #[arg(long, value_name = "QUERY", default_value = "type=Mocap")]
    pub markers: String,
    /// The force stream, as --markers; 'none' for no plates.
    #[arg(long, value_name = "QUERY", default_value = "type=Force")]
    pub forces: String,
    /// The EMG stream (float32 or double64 channels), as --markers, e.g. type=EMG.
    #[arg(long, value_name = "QUERY", default_value = "none")]
    pub emg: String,
    /// The EMG channels to publish, by label, in genud's [emg.muscles] (alphabetical) order
    /// (default: every channel in the stream's order).
    #[arg(long, value_name = "A,B,…")]
    pub emg_channels: Option<String>,
    /// The lab's up axis in the streams (y: Motive's default); genu's lab is Z up.
    #[arg(long, value_name = "z|y", default_value = "z")]
    pub up: String,
    /// Unit of marker channels that declare none (mm, cm, m).
    #[arg(long, value_name = "UNIT")]
    pub marker_unit: Option<String>,
    /// Whom the streamed force acts on: plate or body (default: as the stream declares, else
    /// plate).
    #[arg(long, value_name = "plate|body")]
    pub force_on: Option<String>,
    /// For plates streamed as force and moment: the point, m in the lab, the moments are
    /// about (repeat per plate).
    #[arg(long, value_name = "K:X,Y,Z")]
    pub plate_origin: Vec<String>,
    /// Height of the plate surfaces in the lab, m (default 0: flush with the floor).
    #[arg(long, value_name = "M", default_value_t = 0.0)]
    pub surface_z_m: f64,
}

#[derive(Debug, Args)]
pub struct LslOutArgs {
    /// genu domain prefix.
    #[arg(long, value_name = "P", default_value = DEFAULT_PREFIX)]
    pub prefix: String,
    /// KneeLoad's nominal rate, Hz (default: learnt from the first frames).
    #[arg(long, value_name = "HZ", default_value_t = 0.0)]
    pub rate: f64,
}

#[derive(Debug, Args)]
pub struct LslPlayArgs {
    /// genu domain prefix.
    #[arg(long, value_name = "P", default_value = DEFAULT_PREFIX)]
    pub prefix: String,
    /// How long to wait for a consumer of each outlet before playing, s.
    #[arg(long, value_name = "S", default_value_t = 60.0)]
    pub consumers_timeout: f64,
}

#[derive(Debug, Args)]
pub struct SchemaArgs {
    /// One JSON object on stdout (format "genu-schema/1"). Keys: types (name, type_name,
    /// size, align, service, and fields with name, offset, size, align, kind scalar|struct,
    /// element and shape), services (leaf, payload, type_name, max_publishers,
    /// max_subscribers, max_buffer, history), constants and quality_bits.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct RadiographArgs {
    /// The landmark file (docs/radiograph.md gives its format).
    #[arg(value_name = "LANDMARKS.toml")]
    pub landmarks: PathBuf,
    /// The stance to read the radiograph as; both when absent.
    #[arg(long, value_enum)]
    pub stance: Option<genu_client::offline::radiograph::Stance>,
    /// Which model.
    #[arg(long, value_enum, default_value_t = RadiographModelArg::All)]
    pub model: RadiographModelArg,
    /// One JSON object on stdout instead of the table (format "genu-radiograph/1").
    #[arg(long)]
    pub json: bool,
    /// Draw the frontal free-body diagrams to this PNG.
    #[arg(long, value_name = "out.png")]
    pub plot: Option<PathBuf>,
    /// The PNG's size, px.
    #[arg(long, value_name = "WxH", default_value = "1800x1300", value_parser = genu_client::offline::report::parse_size)]
    pub size: (u32, u32),
    /// Write the `[subject.knee]` genud and `genu analyze` take (contact offsets from A and B,
    /// plateau tilt as half the hip–knee–ankle angle) to this TOML fragment.
    #[arg(long, value_name = "out.toml")]
    pub subject_knee: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RadiographModelArg {
    Maquet,
    Kettelkamp,
    Minns,
    All,
}
