//! What the hot thread tells the housekeeping thread: counters as relaxed atomics (one
//! writer each), and per-frame latency records through a bounded lock-free SPSC queue.
//!
//! The hot thread never waits here: a full queue drops the record and counts the drop.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};

use ringbuf::HeapRb;
use ringbuf::traits::{Consumer, Producer, Split};

/// Counters written by the hot thread, read by housekeeping. Relaxed everywhere: each is an
/// independent statistic and no other memory is published through them.
#[derive(Debug, Default)]
pub struct SharedCounters {
    pub frames_in: AtomicU64,
    pub frames_out: AtomicU64,
    pub kinematics_in: AtomicU64,
    pub steps_out: AtomicU64,
    pub gaps: AtomicU64,
    pub rejected: AtomicU64,
    pub stale: AtomicU64,
    pub fallbacks: AtomicU64,
    pub kinematics_rejected: AtomicU64,
    pub kinematics_gaps: AtomicU64,
    pub outliers: AtomicU64,
    pub discontinuities: AtomicU64,
    pub steps_interrupted: AtomicU64,
    pub kinematics_waits: AtomicU64,
    pub kinematics_wait_timeouts: AtomicU64,
    pub emg_in: AtomicU64,
    pub emg_rejected: AtomicU64,
    pub emg_gaps: AtomicU64,
    /// `EmgRefusal::code` of the last refused `P/emg` frame (0: none yet), for the warning.
    pub emg_last_refusal: AtomicU32,
    /// Frames by fault kind (index = quality bit), plate and kinematics streams: what the
    /// housekeeping thread's rate-limited warnings report.
    pub plate_faults: [AtomicU64; 32],
    pub kinematics_faults: [AtomicU64; 32],
    pub deadline_misses: AtomicU64,
    pub latency_records_dropped: AtomicU64,
    pub publish_errors: AtomicU64,
    /// Subjects on `P/subject` refused (written by the housekeeping thread).
    pub subjects_rejected: AtomicU64,
    pub knee_load_subscribers: AtomicU32,
    /// `session_id` of the subject the hot thread runs with (0: the config's), written when
    /// it swaps a session in.
    pub subject_session_id: AtomicU64,
    /// Set by whichever thread sees a termination request first.
    pub shutdown: AtomicBool,
}

impl SharedCounters {
    pub fn set(counter: &AtomicU64, value: u64) {
        counter.store(value, Ordering::Relaxed);
    }

    pub fn get(counter: &AtomicU64) -> u64 {
        counter.load(Ordering::Relaxed)
    }

    pub fn bump(counter: &AtomicU64) {
        counter.fetch_add(1, Ordering::Relaxed);
    }

    pub fn request_shutdown(&self) {
        // Release pairs with the Acquire in `shutdown_requested`, so a thread that sees the flag
        // also sees the counters written before it.
        self.shutdown.store(true, Ordering::Release);
    }

    pub fn shutdown_requested(&self) -> bool {
        self.shutdown.load(Ordering::Acquire)
    }
}

/// Records the queue holds: 65 536 × 8 B; at 10 kHz that is 6.5 s of slack for a
/// housekeeping thread that drains every 100 ms.
pub const LATENCY_QUEUE_CAPACITY: usize = 1 << 16;

pub type LatencyProducer = <HeapRb<u64> as Split>::Prod;
pub type LatencyConsumer = <HeapRb<u64> as Split>::Cons;

pub fn latency_queue() -> (LatencyProducer, LatencyConsumer) {
    HeapRb::<u64>::new(LATENCY_QUEUE_CAPACITY).split()
}

/// Pushes a receive→publish latency without waiting.
#[inline]
pub fn record_latency(queue: &mut LatencyProducer, counters: &Arc<SharedCounters>, ns: u64) {
    if queue.try_push(ns).is_err() {
        SharedCounters::bump(&counters.latency_records_dropped);
    }
}

/// Drains all pending records.
pub fn drain_latencies(queue: &mut LatencyConsumer, mut f: impl FnMut(u64)) {
    while let Some(ns) = queue.try_pop() {
        f(ns);
    }
}
