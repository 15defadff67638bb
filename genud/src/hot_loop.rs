//! The hot thread: owns the iceoryx2 ports and the pipeline, and runs
//! wait → receive → compute → publish → notify for every plate frame.
//!
//! Kinematics and EMG are drained once each plate frame is in hand, just before it is
//! processed, because a plate frame is the only thing that needs them: one wake-up source
//! (the plate event) serves every stream, and every pose and EMG sample sent before the frame
//! is in the pipeline when it is used, so live output equals offline output frame for frame.
//! EMG samples later than the frame are held for the frames they precede (`EmgFeed`).
//! Nothing here blocks on a client: publishers use safe overflow, so a slow subscriber
//! loses its oldest samples and genud loses nothing. The plate frame is processed in place in
//! shared memory (`receive_with`), not copied out.

use std::sync::Arc;
use std::time::Duration;

use genu_daemon::config::{Config, WaitStrategy};
use genu_daemon::muscles::MuscleModel;
use genu_daemon::pipeline::{EmgFeed, FrameClock, Pipeline, PlateOutput};
use genu_schemas::clock::{monotonic_ns, thread_cpu_ns};
use genu_schemas::ports::{Inbox, Outbox, Session};
use genu_schemas::{
    EmgFrame, FirstPeakEvent, ForcePlateFrame, KinematicsFrame, KneeLoadFrame, StepEvent,
};

use crate::dump::DumpSender;
use crate::error::ShellError;
use crate::session::{SESSION_GAP, SessionSlot};
use crate::stats::{self, LatencyProducer, SharedCounters};
use genu_daemon::alloc_count;

/// One frame's budget. Once the wall clock passes `deadline_ns`, the solve still gets
/// `budget_ns` of this thread's own CPU time before it must stop: on a busy PC the thread may
/// have sat preempted for most of the wall budget, and stopping then would turn a frame that
/// was merely late into a fallback, whose estimate the step cannot be scored on. A solve that
/// truly runs long still stops, after at most twice the budget of work. The thread's CPU clock
/// is a system call (about 1 µs on a VM, 40 times the wall clock's vDSO read), so it is read
/// only on frames already late.
struct Deadline {
    deadline_ns: u64,
    budget_ns: u64,
    /// This thread's CPU time when the wall budget was first seen spent.
    cpu_at_deadline_ns: Option<u64>,
}

impl Deadline {
    /// A budget of `budget_ns` from the wall-clock instant `t_ready_ns`.
    fn starting(t_ready_ns: u64, budget_ns: u64) -> Deadline {
        Deadline {
            deadline_ns: t_ready_ns + budget_ns,
            budget_ns,
            cpu_at_deadline_ns: None,
        }
    }
}

impl FrameClock for Deadline {
    fn budget_spent(&mut self) -> bool {
        if monotonic_ns() <= self.deadline_ns {
            return false;
        }
        let cpu_ns = thread_cpu_ns();
        let since = cpu_ns.saturating_sub(*self.cpu_at_deadline_ns.get_or_insert(cpu_ns));
        since > self.budget_ns
    }

    fn now_ns(&mut self) -> u64 {
        monotonic_ns()
    }
}

/// Brings `inbox`'s publisher connections up to date, counted as iceoryx2's allocations: a
/// publisher that restarted (or a new one) is connected here, before the receive whose
/// closure runs the pipeline, so the frame path itself never pays for it.
fn connect_publishers<T: genu_schemas::services::TopicPayload>(inbox: &Inbox<T>) {
    if let Err(e) = alloc_count::in_ipc_scope(|| inbox.update_connections()) {
        tracing::debug!(error = %e, "publisher connection failed");
    }
}

/// How often the loop looks up from its work: shutdown checks, counters.
const TICK: Duration = Duration::from_millis(100);
/// Frames processed before allocation counting starts: the first sends to each new
/// subscriber set up connections, which is start-up, not steady state.
const WARM_UP_FRAMES: u64 = 2_000;

/// What wakes the hot loop.
enum Event {
    /// Plate frames may be waiting.
    Plates,
    /// Nothing arrived within a tick.
    Tick,
    /// SIGINT/SIGTERM or the housekeeping thread asked to stop.
    Shutdown,
}

/// A plate frame the pipeline has processed, with the instants its latency is judged by.
struct Received {
    output: PlateOutput,
    /// When the frame was taken from its queue (monotonic ns).
    t_received_ns: u64,
    /// When its poses and EMG were in and the solvers' budget started (monotonic ns).
    t_ready_ns: u64,
}

pub struct HotLoop {
    /// Every port below is registered under this session's node, which lives as long as they do.
    _session: Session,
    plates: Inbox<ForcePlateFrame>,
    kinematics: Inbox<KinematicsFrame>,
    emg: Inbox<EmgFrame>,
    /// The `P/emg` frame whose later samples wait for the plate frames they precede.
    emg_feed: EmgFeed,
    knee_load: Outbox<KneeLoadFrame>,
    steps: Outbox<StepEvent>,
    /// Each stance's first peak, confirmed while the foot is down.
    first_peaks: Outbox<FirstPeakEvent>,
    pipeline: Pipeline,
    counters: Arc<SharedCounters>,
    latency: LatencyProducer,
    wait: WaitStrategy,
    hybrid_spin_ns: u64,
    budget_ns: u64,
    /// `signals.kinematics_wait_ms`: how long a plate frame may wait for its pose, ns.
    pose_wait_ns: u64,
    /// Plate frames that waited for a pose, and those whose pose did not come in time.
    pose_waits: u64,
    pose_wait_timeouts: u64,
    frames_out: u64,
    steps_out: u64,
    deadline_misses: u64,
    /// `FaultCounts::revision` last copied into the shared counters.
    faults_published: u64,
    /// Where the next session's pipeline waits for a pause in the plates.
    sessions: Arc<SessionSlot>,
    /// When the last plate frame came (monotonic ns); `None` before the first.
    last_plate_ns: Option<u64>,
    /// `--dump-failing`: where solves that fell back or failed are copied.
    dumps: Option<DumpSender>,
}

impl HotLoop {
    /// Opens every port the hot thread owns. Runs on the hot thread: ports are not `Send`.
    pub fn open(
        cfg: &Config,
        model: MuscleModel,
        counters: Arc<SharedCounters>,
        latency: LatencyProducer,
        sessions: Arc<SessionSlot>,
    ) -> Result<HotLoop, ShellError> {
        let session = Session::open(&cfg.ipc.prefix, "genud")?;
        let (cleaned, _) = session.cleanup_dead_nodes();
        if cleaned > 0 {
            tracing::info!(cleanups = cleaned, "removed dead nodes' resources at start");
        }
        let plates = session.inbox::<ForcePlateFrame>(cfg.ipc.plate_buffer, 0)?;
        // Only the newest pose matters, but the history filter wants every sample in order.
        let kinematics = session.inbox::<KinematicsFrame>(
            genu_schemas::services::Topic::Kinematics.qos().max_buffer,
            0,
        )?;
        // As deep as the service allows: EMG waits here while a backlog of plates is worked off.
        let emg =
            session.inbox::<EmgFrame>(genu_schemas::services::Topic::Emg.qos().max_buffer, 0)?;
        let knee_load = session.outbox::<KneeLoadFrame>()?;
        let steps = session.outbox::<StepEvent>()?;
        let first_peaks = session.outbox::<FirstPeakEvent>()?;
        Ok(HotLoop {
            _session: session,
            plates,
            kinematics,
            emg,
            emg_feed: EmgFeed::new(),
            knee_load,
            steps,
            first_peaks,
            pipeline: Pipeline::with_model(cfg, model)?,
            counters,
            latency,
            wait: cfg.ipc.wait,
            hybrid_spin_ns: cfg.ipc.hybrid_spin_us * 1_000,
            budget_ns: (cfg.solver.budget_us * 1e3) as u64,
            pose_wait_ns: (cfg.signals.kinematics_wait_ms * 1e6) as u64,
            pose_waits: 0,
            pose_wait_timeouts: 0,
            frames_out: 0,
            steps_out: 0,
            deadline_misses: 0,
            faults_published: 0,
            sessions,
            last_plate_ns: None,
            dumps: None,
        })
    }

    /// Copies each solve that falls back or fails to `dumps` (`--dump-failing`).
    pub fn with_dumps(mut self, dumps: Option<DumpSender>) -> HotLoop {
        self.dumps = dumps;
        self
    }

    /// Group delays the pipeline's filters cost, for the start-up log.
    pub fn filter_delays_ms(&self) -> (f64, f64) {
        (
            self.pipeline.grf_filter_delay_s() * 1e3,
            self.pipeline.kinematics_filter_delay_s() * 1e3,
        )
    }

    /// Runs until a termination request.
    pub fn run(mut self) -> Result<(), ShellError> {
        let mut counting = false;
        loop {
            match self.next_event() {
                Event::Shutdown => break,
                Event::Tick => self.start_pending_session(),
                Event::Plates => {
                    self.start_pending_session();
                    self.drain_plates();
                }
            }
            if !counting && self.frames_out >= WARM_UP_FRAMES {
                alloc_count::count_this_thread();
                counting = true;
            }
        }
        // Closing the ports frees iceoryx2's connections: shutdown, not the frame loop.
        alloc_count::stop_counting_this_thread();
        self.counters.request_shutdown();
        tracing::info!(
            frames_in = self.pipeline.counters().frames_in,
            frames_out = self.frames_out,
            "hot loop stopped"
        );
        Ok(())
    }

    /// Swaps in the next session's pipeline if one waits and the plates have paused for
    /// [`SESSION_GAP`]: before the first frame after the pause, so the whole new session runs
    /// with its subject. The old pipeline's counters and step numbers carry on.
    fn start_pending_session(&mut self) {
        if !self.sessions.is_pending() {
            return;
        }
        let gap_ns = SESSION_GAP.as_nanos() as u64;
        if self
            .last_plate_ns
            .is_some_and(|t| monotonic_ns().saturating_sub(t) < gap_ns)
        {
            return;
        }
        let Some(next) = self.sessions.take() else {
            return;
        };
        let next = *next;
        // The old session's open stances end here, published as interrupted (the publisher
        // that restarted with the new subject cut them short), before its counters move on.
        for step in self.pipeline.end_session().iter().flatten() {
            self.send_step(step);
        }
        let mut pipeline = next.pipeline;
        pipeline.continue_from(&self.pipeline);
        // The old pipeline is freed here, in a pause: no frame waits on it.
        self.pipeline = pipeline;
        self.counters
            .subject_session_id
            .store(next.session_id, std::sync::atomic::Ordering::Release);
        self.publish_counters();
    }

    fn send_step(&mut self, step: &StepEvent) {
        if alloc_count::in_ipc_scope(|| self.steps.send(*step)).is_ok() {
            self.steps_out += 1;
        } else {
            SharedCounters::bump(&self.counters.publish_errors);
        }
    }

    /// Checked on every wake-up, so the flag alone (an atomic load; `Session::open` put genu's
    /// handler in place), not `Session::interrupted`, which also asks iceoryx2.
    fn termination_requested(&self) -> bool {
        genu_schemas::signals::termination_requested() || self.counters.shutdown_requested()
    }

    fn next_event(&mut self) -> Event {
        match self.wait {
            WaitStrategy::Event => self.sleep_on_event(),
            WaitStrategy::Spin => self.spin(u64::MAX),
            WaitStrategy::Hybrid => match self.spin(self.hybrid_spin_ns) {
                Event::Tick => self.sleep_on_event(),
                other => other,
            },
        }
    }

    /// Polls for up to `limit_ns` (or one tick), returning as soon as a plate frame is there.
    fn spin(&mut self, limit_ns: u64) -> Event {
        let start = monotonic_ns();
        let tick_ns = TICK.as_nanos() as u64;
        loop {
            if alloc_count::in_ipc_scope(|| self.plates.has_samples()) {
                return Event::Plates;
            }
            let elapsed = monotonic_ns() - start;
            if elapsed >= tick_ns {
                return if self.termination_requested() {
                    Event::Shutdown
                } else {
                    Event::Plates
                };
            }
            if elapsed >= limit_ns {
                return Event::Tick;
            }
            core::hint::spin_loop();
        }
    }

    fn sleep_on_event(&mut self) -> Event {
        if self.termination_requested() {
            return Event::Shutdown;
        }
        // `wait` returns at once when frames are already queued, so a frame sent between the
        // last drain and now does not wait for the next notification.
        match alloc_count::in_ipc_scope(|| self.plates.wait(TICK)) {
            Ok(()) if !self.termination_requested() => Event::Plates,
            Ok(()) => Event::Shutdown,
            Err(e) => {
                tracing::debug!(error = %e, "plate wait interrupted");
                if self.termination_requested() {
                    Event::Shutdown
                } else {
                    Event::Tick
                }
            }
        }
    }

    /// Pushes every queued kinematics frame into the pipeline's history.
    fn drain_kinematics(kinematics: &Inbox<KinematicsFrame>, pipeline: &mut Pipeline) {
        loop {
            connect_publishers(kinematics);
            match kinematics.receive_with(|f| pipeline.push_kinematics(f)) {
                Ok(Some(())) => {}
                Ok(None) => break,
                Err(e) => {
                    tracing::debug!(error = %e, "kinematics receive failed");
                    break;
                }
            }
        }
    }

    /// Waits up to `wait_ns` after `t_received` for the pose a plate frame at `t_plate_ns`
    /// pairs with offline, draining poses as they come. Returns (waited, timed out).
    fn await_pose(
        kinematics: &Inbox<KinematicsFrame>,
        pipeline: &mut Pipeline,
        t_plate_ns: u64,
        t_received: u64,
        wait_ns: u64,
    ) -> (bool, bool) {
        let until = t_received + wait_ns;
        let mut waited = false;
        while pipeline.pose_due(t_plate_ns, wait_ns) {
            let now = monotonic_ns();
            if now >= until {
                return (true, true);
            }
            waited = true;
            let wait = Duration::from_nanos(until - now);
            if alloc_count::in_ipc_scope(|| kinematics.wait(wait)).is_err() {
                // A signal: the hot loop's next look at the session handles it.
                return (true, true);
            }
            Self::drain_kinematics(kinematics, pipeline);
        }
        (waited, false)
    }

    /// Brings in what offline order gives a plate frame at `t_plate_ns`, received at
    /// `t_received` (monotonic ns): every queued pose, a late pose within `pose_wait_ns`, and
    /// the EMG samples at or before it. Returns (waited for a pose, timed out).
    fn take_inputs(
        kinematics: &Inbox<KinematicsFrame>,
        emg: &Inbox<EmgFrame>,
        emg_feed: &mut EmgFeed,
        pipeline: &mut Pipeline,
        (t_plate_ns, t_received): (u64, u64),
        pose_wait_ns: u64,
    ) -> (bool, bool) {
        // Drained only now that the plate frame is in hand: a publisher sends each
        // pose before the plate frames that follow it, so every pose at or before this
        // frame's time is queued by now. Draining before the receive raced with a
        // pose sent in between, and the frame then used the pose before.
        Self::drain_kinematics(kinematics, pipeline);
        // A pose that comes another way (a tracker, a bridge) can still be on its way:
        // hold the frame for it, within the bound, rather than pair it with the one
        // before as offline processing never would.
        let mut wait = (false, false);
        if pose_wait_ns > 0 {
            wait = Self::await_pose(kinematics, pipeline, t_plate_ns, t_received, pose_wait_ns);
        }
        // Every EMG sample at or before the frame's instant, as offline order gives
        // them; later ones stay held. EMG is not waited for: a late sample goes in
        // before the next frame, and the frame uses the estimate it has
        // (`[emg] max_age_ms`).
        emg_feed.feed_until(pipeline, t_plate_ns, |slot| {
            connect_publishers(emg);
            matches!(emg.receive_with(|e| *slot = *e), Ok(Some(())))
        });
        wait
    }

    /// Processes and publishes every queued plate frame.
    fn drain_plates(&mut self) {
        while let Some(received) = self.receive_plates() {
            self.publish(received);
        }
    }

    /// Takes the next plate frame, brings in the poses and EMG samples offline order gives
    /// it, and runs the pipeline on it in place in shared memory. `None` when no frame is
    /// queued (the pose history is then brought up to date) or the receive failed.
    fn receive_plates(&mut self) -> Option<Received> {
        let mut t_received = 0;
        let mut wait = (false, false);
        let mut t_ready = 0;
        let pipeline = &mut self.pipeline;
        let kinematics = &self.kinematics;
        let emg = &self.emg;
        let emg_feed = &mut self.emg_feed;
        let budget_ns = self.budget_ns;
        let pose_wait_ns = self.pose_wait_ns;
        connect_publishers(&self.plates);
        let output = match self.plates.receive_with(|f| {
            t_received = monotonic_ns();
            wait = Self::take_inputs(
                kinematics,
                emg,
                emg_feed,
                pipeline,
                (f.t_ns, t_received),
                pose_wait_ns,
            );
            // The solvers' budget starts once the inputs are in.
            t_ready = monotonic_ns();
            // The solvers poll this between working-set changes: a solve over budget falls
            // back instead of running on.
            pipeline.process_plates_within(f, &mut Deadline::starting(t_ready, budget_ns))
        }) {
            Ok(Some(o)) => o,
            Ok(None) => {
                // Poses keep flowing while plates are quiet; keep the history current.
                Self::drain_kinematics(&self.kinematics, &mut self.pipeline);
                return None;
            }
            Err(e) => {
                tracing::debug!(error = %e, "plate receive failed");
                return None;
            }
        };
        self.last_plate_ns = Some(t_received);
        self.pose_waits += u64::from(wait.0);
        self.pose_wait_timeouts += u64::from(wait.1);
        Some(Received {
            output,
            t_received_ns: t_received,
            t_ready_ns: t_ready,
        })
    }

    /// Publishes one processed frame, its first peaks and its steps, then records its latency
    /// and counters.
    fn publish(&mut self, received: Received) {
        let Received {
            output,
            t_received_ns,
            t_ready_ns,
        } = received;
        let mut frame = output.frame;
        frame.t_publish_ns = monotonic_ns();
        match alloc_count::in_ipc_scope(|| self.knee_load.publish(frame)) {
            Ok(receivers) => {
                self.frames_out += 1;
                self.counters
                    .knee_load_subscribers
                    .store(receivers as u32, std::sync::atomic::Ordering::Relaxed);
            }
            Err(e) => {
                SharedCounters::bump(&self.counters.publish_errors);
                tracing::debug!(error = %e, "knee_load send failed");
            }
        }
        let latency_ns = monotonic_ns() - t_received_ns;
        // iceoryx2 sets up a subscriber that joined since the last notify inside this call:
        // its allocations are iceoryx2's, not the pipeline's.
        alloc_count::in_ipc_scope(|| self.knee_load.notify());
        for peak in output.first_peaks.iter().flatten() {
            if alloc_count::in_ipc_scope(|| self.first_peaks.send(*peak)).is_err() {
                SharedCounters::bump(&self.counters.publish_errors);
            }
        }
        for step in output.steps.iter().flatten() {
            self.send_step(step);
        }
        // A wait for a late pose is latency, but not the solvers' lateness.
        if latency_ns - (t_ready_ns - t_received_ns) > self.budget_ns {
            self.deadline_misses += 1;
        }
        stats::record_latency(&mut self.latency, &self.counters, latency_ns);
        if let Some(dumps) = &mut self.dumps {
            dumps.offer(&self.pipeline, &frame);
        }
        self.publish_counters();
    }

    fn publish_counters(&mut self) {
        let p = self.pipeline.counters();
        let c = &self.counters;
        SharedCounters::set(&c.frames_in, p.frames_in);
        SharedCounters::set(&c.frames_out, self.frames_out);
        SharedCounters::set(&c.kinematics_in, p.kinematics_in);
        SharedCounters::set(&c.steps_out, self.steps_out);
        SharedCounters::set(&c.gaps, p.gaps);
        SharedCounters::set(&c.rejected, p.rejected);
        SharedCounters::set(&c.stale, p.stale);
        SharedCounters::set(&c.fallbacks, p.fallbacks);
        SharedCounters::set(&c.kinematics_rejected, p.kinematics_rejected);
        SharedCounters::set(&c.kinematics_gaps, p.kinematics_gaps);
        SharedCounters::set(&c.outliers, p.outliers);
        SharedCounters::set(&c.discontinuities, p.discontinuities);
        SharedCounters::set(&c.steps_interrupted, p.steps_interrupted);
        SharedCounters::set(&c.kinematics_waits, self.pose_waits);
        SharedCounters::set(&c.kinematics_wait_timeouts, self.pose_wait_timeouts);
        SharedCounters::set(&c.deadline_misses, self.deadline_misses);
        SharedCounters::set(&c.emg_in, p.emg_in);
        if SharedCounters::get(&c.emg_rejected) != p.emg_rejected {
            let code = self.pipeline.last_emg_refusal().map_or(0, |r| r.code());
            c.emg_last_refusal
                .store(code, std::sync::atomic::Ordering::Relaxed);
            SharedCounters::set(&c.emg_rejected, p.emg_rejected);
        }
        SharedCounters::set(&c.emg_gaps, p.emg_gaps);
        let faults = self.pipeline.fault_counts();
        if faults.revision != self.faults_published {
            // Only when a count moved: bad input is the exception, so this costs nothing on
            // a clean stream.
            self.faults_published = faults.revision;
            for (shared, count) in c.plate_faults.iter().zip(faults.plate) {
                SharedCounters::set(shared, count);
            }
            for (shared, count) in c.kinematics_faults.iter().zip(faults.kinematics) {
                SharedCounters::set(shared, count);
            }
        }
    }
}
