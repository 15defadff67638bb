//! `genu demo`: starts genud on a private prefix, replays the bundled real trial (Vicon
//! treadmill walking) into it in a loop, and prints one line per step, so a newcomer sees the
//! whole path work with one command. `--synthetic` walks the synthetic subject instead, and
//! `--medial-thrust` makes it switch to a medial-thrust gait halfway.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};

use genu_client::feedback::scoring::{FeedbackState, Metric, Verdict};
use genu_client::formats::stream::{Looped, ReplayItem, TrialSample};
use genu_client::live::replay::{self, ReplayPorts};
use genu_client::offline::recording::Recording;
use genu_client::offline::synthetic::{SyntheticConfig, SyntheticGait};
use genu_daemon::config::PlateMapping;
use genu_daemon::subject::SubjectSettings;
use genu_schemas::ports::{IpcError, Session};
use genu_schemas::{DaemonStatus, Leg, StepEvent, flags};

use crate::cli::DemoArgs;
use crate::command::status;

/// genud's path: next to this executable, or `$GENUD`.
pub fn genud_path() -> anyhow::Result<PathBuf> {
    if let Some(p) = std::env::var_os("GENUD") {
        return Ok(PathBuf::from(p));
    }
    let exe = std::env::current_exe().context("cannot locate the genu executable")?;
    let candidate = exe.with_file_name("genud");
    if candidate.exists() {
        Ok(candidate)
    } else {
        bail!(
            "genud not found at {}: build both binaries with `cargo build --release --workspace`, or set GENUD",
            candidate.display()
        )
    }
}

/// The bundled Vicon trial: under the working directory (a checkout), or beside the binary
/// (`target/<profile>/genu` → `data/`).
pub fn bundled_trial() -> anyhow::Result<PathBuf> {
    let rel = Path::new("data/vicon-walking/trial.toml");
    let mut candidates = vec![rel.to_path_buf()];
    if let Ok(exe) = std::env::current_exe()
        && let Some(root) = exe.parent().and_then(Path::parent).and_then(Path::parent)
    {
        candidates.push(root.join(rel));
    }
    candidates.into_iter().find(|p| p.exists()).ok_or_else(|| {
        anyhow::anyhow!("the bundled trial {} was not found: run from the repository, pass --trial, or use --synthetic", rel.display())
    })
}

/// Stops the daemon child on every exit path.
struct Daemon(Child);

impl Drop for Daemon {
    fn drop(&mut self) {
        // SIGTERM first so genud removes its shared memory; SIGKILL only if it hangs.
        // SAFETY: kill(2) with a pid we spawned and still own (not yet waited for).
        unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
        let deadline = Instant::now() + Duration::from_secs(3);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        bail!("--seconds must be > 0");
    }
    let prefix = args
        .prefix
        .clone()
        .unwrap_or_else(|| format!("genu_demo_{}", std::process::id()));
    let genud = genud_path()?;
    let source = if args.synthetic || args.medial_thrust {
        None
    } else {
        let path = match &args.trial {
            Some(p) => p.clone(),
            None => bundled_trial()?,
        };
        Some(Recording::load(&path).with_context(|| format!("cannot load {}", path.display()))?)
    };
    let base = SyntheticConfig::default();
    // genud runs on its defaults and learns who walks from P/subject, as in a live lab.
    let subject = demo_subject(source.as_ref(), &base);
    let (mass_kg, height_m) = (
        subject.mass_kg.unwrap_or(base.body_mass_kg),
        subject.height_m.unwrap_or(base.height_m),
    );
    let _daemon = start_genud(&genud, &prefix)?;

    let session = Session::open(&prefix, "genu-demo")?;
    let steps = session.inbox::<StepEvent>(16, 0)?;
    // Held for the whole demo; answered once genud has started (its history delivers it).
    let announcement = genu_client::live::announce::announce(&session, &subject, "genu demo")?;
    if announcement.uptake != genu_client::live::announce::Uptake::InForce {
        eprintln!(
            "genu demo: {}",
            genu_client::live::announce::uptake_line(&announcement)
        );
    }
    let bw = mass_kg * genu_daemon::GRAVITY_M_S2;
    let bw_ht = bw * height_m;
    print_intro(
        &prefix,
        source.as_ref(),
        (mass_kg, height_m),
        &base,
        args.medial_thrust,
    );
    let samples = source.as_ref().map(Recording::samples);

    let stop = Arc::new(AtomicBool::new(false));
    let halfway = Instant::now() + Duration::from_secs_f64(args.seconds / 2.0);
    let replayer = spawn_replayer(
        prefix.clone(),
        samples,
        base,
        args.medial_thrust.then_some(halfway),
        Arc::clone(&stop),
    );

    let mut feedback = FeedbackState::new(Metric::FirstPeak, 4, -10.0);
    let started = Instant::now();
    let deadline = started + Duration::from_secs_f64(args.seconds);
    while Instant::now() < deadline && !session.interrupted() && !replayer.is_finished() {
        while let Some(s) = steps.try_next()? {
            print_step(&s, &mut feedback, bw, bw_ht);
        }
        match steps.wait(Duration::from_millis(100)) {
            Ok(()) => {}
            Err(IpcError::Interrupted) => break,
            Err(e) => return Err(e.into()),
        }
    }
    let latest = status::fetch(&session, Duration::from_millis(1500))?;
    stop.store(true, Ordering::Relaxed);
    match replayer.join() {
        Ok(r) => r?,
        Err(_) => bail!("replay thread panicked"),
    }
    print_status(latest.as_ref());
    Ok(())
}

/// The subject announced: the trial's, or the synthetic walker's.
fn demo_subject(source: Option<&Recording>, base: &SyntheticConfig) -> SubjectSettings {
    match source {
        Some(r) => r.manifest.subject_settings(),
        None => SubjectSettings {
            name: "synthetic".into(),
            mass_kg: Some(base.body_mass_kg),
            height_m: Some(base.height_m),
            plate_mapping: Some(PlateMapping::Auto),
            ..SubjectSettings::default()
        },
    }
}

/// genud on its defaults under `prefix`, stopped when the handle drops.
fn start_genud(genud: &Path, prefix: &str) -> anyhow::Result<Daemon> {
    let child = Command::new(genud)
        .args(["--prefix", prefix])
        .env(
            "GENU_LOG",
            std::env::var("GENU_LOG").unwrap_or_else(|_| "warn".into()),
        )
        .stdin(Stdio::null())
        .spawn()
        .with_context(|| format!("cannot start {}", genud.display()))?;
    Ok(Daemon(child))
}

/// The replay thread: the trial looped, or one endless synthetic walk (its gait changed to a
/// medial thrust from `thrust_from`, when given), until `stop`.
fn spawn_replayer(
    prefix: String,
    samples: Option<Vec<TrialSample>>,
    base: SyntheticConfig,
    thrust_from: Option<Instant>,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<Result<(), IpcError>> {
    std::thread::spawn(move || -> Result<(), IpcError> {
        let session = Session::open(&prefix, "genu-demo-replay")?;
        let ports = ReplayPorts::open(&session)?;
        let trial: Box<dyn Iterator<Item = ReplayItem>> = match samples {
            Some(samples) => Box::new(Looped::new(move || samples.clone().into_iter())),
            None => {
                // One endless walk, so the gait never jumps; the subject changes gait
                // halfway.
                let mut gait = SyntheticGait::new(base);
                let mut switched = false;
                Box::new(std::iter::from_fn(move || {
                    if !switched && thrust_from.is_some_and(|t| Instant::now() >= t) {
                        gait.set_medial_thrust(true);
                        switched = true;
                    }
                    gait.next_sample().map(ReplayItem::from)
                }))
            }
        };
        let trial = trial.take_while(|_| !stop.load(Ordering::Relaxed));
        match replay::replay(&session, &ports, trial, 1.0, |_, _| {}) {
            Ok(_) | Err(IpcError::Interrupted) => Ok(()),
            Err(e) => Err(e),
        }
    })
}

/// genud's last status, in one line.
fn print_status(latest: Option<&DaemonStatus>) {
    match latest {
        Some(s) => println!(
            "genud: {} frames in, {} out, {} steps, {} lost; receive→publish p50 {:.1} µs, p99 {:.1} µs; hot-loop allocations {}",
            s.frames_in,
            s.frames_out,
            s.steps_out,
            s.gaps,
            s.latency_p50_ns as f64 / 1e3,
            s.latency_p99_ns as f64 / 1e3,
            s.hot_loop_allocations
        ),
        None => println!("genud sent no status"),
    }
}

/// What the demo runs, and what each step line says.
fn print_intro(
    prefix: &str,
    source: Option<&Recording>,
    (mass_kg, height_m): (f64, f64),
    base: &SyntheticConfig,
    medial_thrust: bool,
) {
    match source {
        Some(r) => println!(
            "genu demo: genud on prefix {prefix}, replaying {} ({mass_kg} kg, {height_m} m) in a loop",
            r.manifest.trial.name
        ),
        None => println!(
            "genu demo: genud on prefix {prefix}, synthetic treadmill walking ({} kg, {} m, {} m/s){}",
            base.body_mass_kg,
            base.height_m,
            base.speed_m_s,
            if medial_thrust {
                ", medial thrust from halfway"
            } else {
                ""
            }
        ),
    }
    println!(
        "per step: first and second peaks of medial contact force (static optimisation over gait2392's muscles), peak KAM, change against the first 4 steps of each leg"
    );
}

fn print_step(s: &StepEvent, feedback: &mut FeedbackState, bw: f64, bw_ht: f64) {
    let leg = Leg::from_index(s.leg).map_or("?", Leg::name);
    let versus = match feedback.on_step(s).map(|f| f.verdict) {
        Some(Verdict::Scored { change_pct, .. }) => format!("{change_pct:+5.1} % vs baseline"),
        Some(Verdict::Calibrating { done, needed }) => format!("baseline {done}/{needed}"),
        Some(Verdict::Excluded(reason)) => format!("not scored ({})", reason.name()),
        None => "not scored".to_string(),
    };
    println!(
        "{leg:>5} step {:3}  medial peak1 {:6.0} N ({:.2} BW)  peak2 {:6.0} N  KAM {:5.1} N·m ({:.2} %BW·Ht)  {versus}  [{}]",
        s.step_index,
        s.peak1_medial_n,
        s.peak1_medial_n / bw,
        s.peak2_medial_n,
        s.peak_kam_nm,
        100.0 * s.peak_kam_nm / bw_ht,
        flags::describe(s.quality)
    );
}
