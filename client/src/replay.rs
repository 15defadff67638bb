//! Replay: publishes a recorded or generated trial onto `P/force_plates` and `P/kinematics`
//! at its own rates, paced at real time × `speed` (or as fast as possible).
//!
//! Owns pacing and re-stamping. Each frame's `t_ns` becomes `t_base + (t − t_first)`, with
//! `t_base` the CLOCK_MONOTONIC reading at start: at speed 1 a replayed frame looks exactly
//! like live acquisition (its stamp is its send time, so end-to-end latency can be read
//! against it), and at any speed the intervals between stamps stay the recording's own, so
//! filters and stance timing see the real signal. Seqs are the source's, untouched.

use std::time::Duration;

use genu_schemas::clock::monotonic_ns;
use genu_schemas::{ForcePlateFrame, KinematicsFrame};

use genu_schemas::ports::{IpcError, Outbox, Session};

/// One frame of a trial, in time order across both streams.
#[allow(
    clippy::large_enum_variant,
    reason = "both are Copy wire payloads copied straight into loaned samples; boxing would allocate per frame"
)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TrialSample {
    /// A force-plate frame.
    Plates(ForcePlateFrame),
    /// A kinematics frame.
    Kinematics(KinematicsFrame),
}

impl TrialSample {
    /// The frame's own time, ns.
    pub fn t_ns(&self) -> u64 {
        match self {
            TrialSample::Plates(f) => f.t_ns,
            TrialSample::Kinematics(f) => f.t_ns,
        }
    }
}

/// How long before a frame is due the replay stops sleeping and spins, ns: nanosleep
/// overshoots by tens of µs on a VM, which at 1–2 kHz is a visible share of the period.
const SPIN_NS: u64 = 150_000;

/// The same for gaps under 200 µs (plates at 5–10 kHz): spinning 150 µs of every 100 µs
/// period would hold a whole core, and genud with its subscribers would fall behind on the
/// other (at 10 kHz to 8 subscribers, 3–4 % of the frames overflowed genud's queue in 60 s).
const SHORT_GAP_SPIN_NS: u64 = 60_000;

/// When to send each frame.
#[derive(Debug, Clone, Copy)]
pub struct Pacer {
    speed: f64,
    start_mono_ns: u64,
    first_t_ns: Option<u64>,
}

impl Pacer {
    /// `speed` 1 is real time; `f64::INFINITY` sends as fast as possible.
    pub fn new(speed: f64, start_mono_ns: u64) -> Self {
        Pacer {
            speed,
            start_mono_ns,
            first_t_ns: None,
        }
    }

    /// The monotonic time at which a frame stamped `t_ns` is due, and its new stamp.
    pub fn schedule(&mut self, t_ns: u64) -> (u64, u64) {
        let first = *self.first_t_ns.get_or_insert(t_ns);
        let offset = t_ns.saturating_sub(first);
        let due = if self.speed.is_finite() {
            self.start_mono_ns + (offset as f64 / self.speed) as u64
        } else {
            self.start_mono_ns
        };
        (due, self.start_mono_ns + offset)
    }
}

/// Totals of one replay.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReplayStats {
    /// Plate frames published.
    pub plates_sent: u64,
    /// Kinematics frames published.
    pub kinematics_sent: u64,
    /// Largest lateness of a send against its schedule, ns.
    pub max_late_ns: u64,
    /// True when SIGINT/SIGTERM ended the replay before its samples did.
    pub interrupted: bool,
}

/// Publisher ports of a replay.
pub struct ReplayPorts {
    plates: Outbox<ForcePlateFrame>,
    kinematics: Outbox<KinematicsFrame>,
}

impl ReplayPorts {
    /// Opens both publishers.
    pub fn open(session: &Session) -> Result<Self, IpcError> {
        Ok(ReplayPorts {
            plates: session.outbox()?,
            kinematics: session.outbox()?,
        })
    }
}

/// Publishes `samples` until they end or SIGINT/SIGTERM (then `interrupted`, with the totals
/// sent). `progress` is called about once a second with the totals so far and the trial time
/// reached, s.
pub fn replay(
    session: &Session,
    ports: &ReplayPorts,
    samples: impl Iterator<Item = TrialSample>,
    speed: f64,
    mut progress: impl FnMut(&ReplayStats, f64),
) -> Result<ReplayStats, IpcError> {
    let start = monotonic_ns();
    let mut pacer = Pacer::new(speed, start);
    let mut stats = ReplayStats::default();
    let mut last_progress = start;
    let mut last_check = start;
    for sample in samples {
        let (due, stamp) = pacer.schedule(sample.t_ns());
        let now = monotonic_ns();
        if due > now {
            let wait = due - now;
            // Sleep most of the gap, then spin the last stretch.
            let spin = if wait > 200_000 {
                SPIN_NS
            } else {
                SHORT_GAP_SPIN_NS
            };
            if wait > spin + 20_000 {
                if interrupted(session.sleep(Duration::from_nanos(wait - spin)))? {
                    stats.interrupted = true;
                    return Ok(stats);
                }
                last_check = monotonic_ns();
            }
            while monotonic_ns() < due {
                std::hint::spin_loop();
            }
        } else {
            stats.max_late_ns = stats.max_late_ns.max(now - due);
        }
        let now = monotonic_ns();
        if now - last_check > 50_000_000 {
            if interrupted(session.sleep(Duration::ZERO))? {
                stats.interrupted = true;
                return Ok(stats);
            }
            last_check = now;
        }
        match sample {
            TrialSample::Plates(mut f) => {
                f.t_ns = stamp;
                ports.plates.send(f)?;
                stats.plates_sent += 1;
            }
            TrialSample::Kinematics(mut f) => {
                f.t_ns = stamp;
                ports.kinematics.send(f)?;
                stats.kinematics_sent += 1;
            }
        }
        if now - last_progress >= 1_000_000_000 {
            progress(&stats, (stamp - start) as f64 * 1e-9);
            last_progress = now;
        }
    }
    Ok(stats)
}

/// True when a sleep was cut short by SIGINT/SIGTERM; other errors pass on.
fn interrupted(slept: Result<(), IpcError>) -> Result<bool, IpcError> {
    match slept {
        Ok(()) => Ok(false),
        Err(IpcError::Interrupted) => Ok(true),
        Err(e) => Err(e),
    }
}

/// Repeats a trial forever: each pass continues the previous one's time axis (one plate
/// period after its last frame) and both streams' seqs, so a loop looks like one long trial.
pub struct Looped<I, F> {
    make: F,
    current: I,
    t_offset_ns: u64,
    seq_offset: [u64; 2],
    pass_first_t_ns: Option<u64>,
    last_t_ns: u64,
    last_plate_t_ns: Option<u64>,
    plate_period_ns: u64,
    seq_next: [u64; 2],
}

impl<I: Iterator<Item = TrialSample>, F: FnMut() -> I> Looped<I, F> {
    /// Loops the trials that `make` produces.
    pub fn new(mut make: F) -> Self {
        let current = make();
        Looped {
            make,
            current,
            t_offset_ns: 0,
            seq_offset: [0; 2],
            pass_first_t_ns: None,
            last_t_ns: 0,
            last_plate_t_ns: None,
            plate_period_ns: 1_000_000,
            seq_next: [0; 2],
        }
    }
}

impl<I: Iterator<Item = TrialSample>, F: FnMut() -> I> Iterator for Looped<I, F> {
    type Item = TrialSample;

    fn next(&mut self) -> Option<TrialSample> {
        let mut restarted = false;
        let sample = loop {
            match self.current.next() {
                Some(s) => break s,
                None if restarted => return None,
                None => {
                    self.current = (self.make)();
                    self.t_offset_ns = self.last_t_ns + self.plate_period_ns;
                    self.seq_offset = self.seq_next;
                    self.pass_first_t_ns = None;
                    restarted = true;
                }
            }
        };
        let first = *self.pass_first_t_ns.get_or_insert(sample.t_ns());
        let t = self.t_offset_ns + sample.t_ns().saturating_sub(first);
        self.last_t_ns = t;
        Some(match sample {
            TrialSample::Plates(mut f) => {
                if let Some(prev) = self.last_plate_t_ns.replace(t)
                    && t > prev
                {
                    self.plate_period_ns = t - prev;
                }
                f.t_ns = t;
                f.seq += self.seq_offset[0];
                self.seq_next[0] = f.seq + 1;
                TrialSample::Plates(f)
            }
            TrialSample::Kinematics(mut f) => {
                f.t_ns = t;
                f.seq += self.seq_offset[1];
                self.seq_next[1] = f.seq + 1;
                TrialSample::Kinematics(f)
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pacing_and_stamps() {
        let mut p = Pacer::new(2.0, 1_000);
        assert_eq!(p.schedule(5_000_000), (1_000, 1_000));
        // 10 ms later in the trial: due 5 ms later at 2×, stamped 10 ms later.
        assert_eq!(
            p.schedule(15_000_000),
            (1_000 + 5_000_000, 1_000 + 10_000_000)
        );
        let mut fast = Pacer::new(f64::INFINITY, 7);
        fast.schedule(0);
        assert_eq!(fast.schedule(1_000_000_000), (7, 7 + 1_000_000_000));
    }

    #[test]
    fn looping_continues_time_and_seq() {
        let trial = || {
            (0..3u64).map(|i| {
                TrialSample::Plates(ForcePlateFrame {
                    seq: i,
                    t_ns: 500 + i * 1_000,
                    ..Default::default()
                })
            })
        };
        let got: Vec<(u64, u64)> = Looped::new(trial)
            .take(7)
            .map(|s| match s {
                TrialSample::Plates(f) => (f.seq, f.t_ns),
                TrialSample::Kinematics(f) => (f.seq, f.t_ns),
            })
            .collect();
        assert_eq!(
            got,
            vec![
                (0, 0),
                (1, 1000),
                (2, 2000),
                (3, 3000),
                (4, 4000),
                (5, 5000),
                (6, 6000)
            ]
        );
    }
}
