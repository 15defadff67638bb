//! The housekeeping thread: turns latency records into percentiles (hdrhistogram), publishes
//! `DaemonStatus` at 1 Hz, writes the rate-limited bad-input warnings, cleans up the
//! resources of dead nodes (so that a crashed client never leaves the daemon's publishers
//! counting a ghost subscriber), and builds the pipeline for each new session's subject on
//! `P/subject`, which the hot thread swaps in (see `session`).

use std::sync::Arc;
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;

use genu_daemon::config::Config;
use genu_daemon::muscles::MuscleModel;
use genu_daemon::pipeline::Pipeline;
use genu_daemon::subject::config_for;
use genu_schemas::ports::{Inbox, Session};
use genu_schemas::services::Topic;
use genu_schemas::subject::SUBJECT_NAME_BYTES;
use genu_schemas::{DaemonStatus, Subject};

use crate::dump::DumpWriter;
use crate::error::ShellError;
use crate::session::{NextSession, SessionSlot};
use crate::stats::{self, LatencyConsumer, SharedCounters};
use crate::warnings::FaultWarnings;
use genu_daemon::alloc_count;

const POLL: Duration = Duration::from_millis(100);
const STATUS_PERIOD: Duration = Duration::from_secs(1);

pub struct Housekeeping {
    pub prefix: String,
    pub counters: Arc<SharedCounters>,
    pub latency: LatencyConsumer,
    pub wait_code: u32,
    pub cleanup_period: Duration,
    /// genud's own configuration: what a session's subject is applied over.
    pub config: Config,
    /// The muscle model every session's pipeline is built with.
    pub model: MuscleModel,
    pub sessions: Arc<SessionSlot>,
    /// `--dump-failing`: writes the solves the hot thread queued.
    pub dumps: Option<DumpWriter>,
    /// The subject in force, as status reports it.
    pub in_force: SubjectInForce,
}

/// What status says about a session's subject.
#[derive(Debug, Clone, Copy)]
pub struct SubjectInForce {
    /// 0 for the config's own subject.
    pub session_id: u64,
    pub name: [u8; SUBJECT_NAME_BYTES],
    pub body_weight_n: f64,
    pub height_m: f64,
    pub config_hash: u64,
}

impl SubjectInForce {
    /// The subject of a configuration (`session_id` 0 and no name for genud's own).
    pub fn of(cfg: &Config, session_id: u64, name: [u8; SUBJECT_NAME_BYTES]) -> SubjectInForce {
        SubjectInForce {
            session_id,
            name,
            body_weight_n: cfg.body_weight_n(),
            height_m: cfg.subject.height_m,
            config_hash: cfg.hash(),
        }
    }
}

fn histogram() -> Result<Histogram<u64>, ShellError> {
    // 1 ns .. 60 s at 3 significant digits: fixed size, allocated once.
    Histogram::new_with_bounds(1, 60_000_000_000, 3)
        .map_err(|e| ShellError::Thread(format!("latency histogram: {e}")))
}

impl Housekeeping {
    pub fn run(mut self) -> Result<(), ShellError> {
        let session = Session::open(&self.prefix, "genud-housekeeping")?;
        let status_out = session.outbox::<DaemonStatus>()?;
        let subjects = session.inbox::<Subject>(
            Topic::Subject.qos().max_buffer,
            Topic::Subject.qos().history,
        )?;
        // The newest subject offered to the hot thread and not yet in force.
        let mut offered: Option<SubjectInForce> = None;

        let started = Instant::now();
        let mut window = histogram()?;
        let mut total = histogram()?;
        // The first report goes out at the first poll: a client waiting for genud (a session
        // announcing its subject, `genu status`) need not wait a whole period.
        let mut last_status = Instant::now()
            .checked_sub(STATUS_PERIOD)
            .unwrap_or_else(Instant::now);
        let mut last_cleanup = Instant::now();
        let mut seq = 0u64;
        let mut warnings = FaultWarnings::new();
        while !self.counters.shutdown_requested() {
            self.sleep_one_poll();
            if let Some(dumps) = &mut self.dumps {
                dumps.write_pending();
            }
            stats::drain_latencies(&mut self.latency, |ns| {
                let ns = ns.max(1);
                // saturating_record clamps outliers beyond the bounds instead of failing.
                window.saturating_record(ns);
                total.saturating_record(ns);
            });
            if last_cleanup.elapsed() >= self.cleanup_period {
                let (cleaned, failed) = session.cleanup_dead_nodes();
                if cleaned > 0 || failed > 0 {
                    tracing::info!(cleanups = cleaned, failed, "dead nodes cleaned up");
                }
                last_cleanup = Instant::now();
            }
            let refused = self.receive_subjects(&subjects, &mut offered);
            // Published at once when a session starts or a subject is refused, so its
            // publisher need not wait for the next second.
            let swapped = self.take_up_session(&mut offered);
            if swapped || refused || last_status.elapsed() >= STATUS_PERIOD {
                let status = self.status(seq, started, &window, &total);
                if let Err(e) = status_out.send(status) {
                    tracing::debug!(error = %e, "status send failed");
                }
                tracing::debug!(?status, "status");
                seq += 1;
                window.reset();
                warnings.report(&self.counters, Instant::now());
                last_status = Instant::now();
            }
        }
        // What the hot thread queued before it stopped.
        if let Some(dumps) = &mut self.dumps {
            dumps.write_pending();
            tracing::info!(files = dumps.written(), "failing solves dumped");
        }
        Ok(())
    }

    /// Sleeps one [`POLL`], in slices, so that the hot loop's shutdown (on a signal) is seen
    /// within one slice and genud stops without waiting out the period.
    fn sleep_one_poll(&self) {
        let until = Instant::now() + POLL;
        while !self.counters.shutdown_requested() && !genu_schemas::signals::termination_requested()
        {
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return;
            }
            std::thread::sleep(left.min(genu_schemas::ports::SIGNAL_SLICE));
        }
    }

    fn status(
        &self,
        seq: u64,
        started: Instant,
        window: &Histogram<u64>,
        total: &Histogram<u64>,
    ) -> DaemonStatus {
        let c = &self.counters;
        let get = SharedCounters::get;
        let q = |h: &Histogram<u64>, p: f64| {
            if h.is_empty() {
                0
            } else {
                h.value_at_quantile(p)
            }
        };
        DaemonStatus {
            seq,
            uptime_ns: started.elapsed().as_nanos() as u64,
            frames_in: get(&c.frames_in),
            frames_out: get(&c.frames_out),
            kinematics_in: get(&c.kinematics_in),
            steps_out: get(&c.steps_out),
            gaps: get(&c.gaps),
            rejected: get(&c.rejected),
            stale: get(&c.stale),
            fallbacks: get(&c.fallbacks),
            kinematics_rejected: get(&c.kinematics_rejected),
            kinematics_gaps: get(&c.kinematics_gaps),
            outliers: get(&c.outliers),
            discontinuities: get(&c.discontinuities),
            steps_interrupted: get(&c.steps_interrupted),
            kinematics_waits: get(&c.kinematics_waits),
            kinematics_wait_timeouts: get(&c.kinematics_wait_timeouts),
            publish_errors: get(&c.publish_errors),
            deadline_misses: get(&c.deadline_misses),
            latency_records_dropped: get(&c.latency_records_dropped),
            hot_loop_allocations: alloc_count::genu_allocations(),
            ipc_allocations: alloc_count::ipc_allocations(),
            latency_p50_ns: q(window, 0.5),
            latency_p99_ns: q(window, 0.99),
            latency_p999_ns: q(window, 0.999),
            latency_max_ns: if window.is_empty() { 0 } else { window.max() },
            latency_total_p99_ns: q(total, 0.99),
            knee_load_subscribers: c
                .knee_load_subscribers
                .load(std::sync::atomic::Ordering::Relaxed),
            wait_strategy: self.wait_code,
            config_hash: self.in_force.config_hash,
            body_weight_n: self.in_force.body_weight_n,
            height_m: self.in_force.height_m,
            subject_session_id: self.in_force.session_id,
            subjects_rejected: get(&c.subjects_rejected),
            emg_in: get(&c.emg_in),
            emg_rejected: get(&c.emg_rejected),
            emg_gaps: get(&c.emg_gaps),
            subject_name: self.in_force.name,
        }
    }

    /// Builds a pipeline for each new subject on `P/subject` and offers it to the hot thread.
    /// A subject genud cannot run with is refused in one log line and counted; the session
    /// in force goes on. True when a subject was refused.
    fn receive_subjects(
        &self,
        subjects: &Inbox<Subject>,
        offered: &mut Option<SubjectInForce>,
    ) -> bool {
        let mut refused = false;
        loop {
            let s = match subjects.try_next() {
                Ok(Some(s)) => s,
                Ok(None) => return refused,
                Err(e) => {
                    tracing::debug!(error = %e, "subject receive failed");
                    return refused;
                }
            };
            let known = offered.map_or(self.in_force.session_id, |o| o.session_id);
            if s.session_id == known {
                continue;
            }
            match self.build(&s) {
                Ok((next, in_force)) => {
                    // A newer subject replaces one still waiting for a pause.
                    drop(self.sessions.offer(next));
                    tracing::info!(
                        subject = s.name(),
                        session = format!("{:016x}", s.session_id),
                        mass_kg = in_force.body_weight_n / genu_daemon::GRAVITY_M_S2,
                        height_m = in_force.height_m,
                        "new session's subject received; it takes over once the plates pause"
                    );
                    *offered = Some(in_force);
                }
                Err(message) => {
                    refused = true;
                    SharedCounters::bump(&self.counters.subjects_rejected);
                    tracing::error!(
                        subject = s.name(),
                        session = format!("{:016x}", s.session_id),
                        "subject refused, the session in force goes on: {message}"
                    );
                }
            }
        }
    }

    fn build(&self, s: &Subject) -> Result<(Box<NextSession>, SubjectInForce), String> {
        let cfg = config_for(&self.config, s).map_err(|e| e.to_string())?;
        let pipeline = Pipeline::with_model(&cfg, self.model.clone()).map_err(|e| e.to_string())?;
        let next = Box::new(NextSession {
            pipeline,
            session_id: s.session_id,
        });
        Ok((next, SubjectInForce::of(&cfg, s.session_id, s.name)))
    }

    /// True when the hot thread has swapped the offered session in since the last look.
    fn take_up_session(&mut self, offered: &mut Option<SubjectInForce>) -> bool {
        let running = self
            .counters
            .subject_session_id
            .load(std::sync::atomic::Ordering::Acquire);
        match offered {
            Some(o) if o.session_id == running => {
                self.in_force = *o;
                *offered = None;
                tracing::info!(
                    session = format!("{:016x}", running),
                    body_weight_n = format!("{:.1}", self.in_force.body_weight_n),
                    "session started with its subject"
                );
                true
            }
            _ => false,
        }
    }
}
