//! Replay: publishes a recorded or generated trial onto `P/force_plates` and `P/kinematics`
//! (or, with markers, `P/markers` under a layout on `P/marker_layout`) at its own rates,
//! paced at real time × `speed` (or as fast as possible); with EMG, also `P/emg`.
//!
//! EMG samples are batched into `EmgFrame`s: a frame is sent when it is full and before any
//! plate frame, so every EMG sample at or before a plate frame's instant is out before it, in
//! the order offline analysis takes them (`crate::formats::stream::with_emg`), on the same re-stamped clock.
//!
//! Owns pacing and re-stamping. Each frame's `t_ns` becomes `t_base + (t − t_first)`, with
//! `t_base` the CLOCK_MONOTONIC reading at start: at speed 1 a replayed frame looks exactly
//! like live acquisition (its stamp is its send time, so end-to-end latency can be read
//! against it), and at any speed the intervals between stamps stay the recording's own, so
//! filters and stance timing see the real signal. Seqs are the source's, untouched.

use std::time::Duration;

use genu_daemon::emg::EmgSample;
use genu_schemas::clock::monotonic_ns;
use genu_schemas::{EmgFrame, ForcePlateFrame, KinematicsFrame, MarkerFrame, MarkerLayout};

use genu_schemas::ports::{IpcError, Outbox, Session};

use crate::formats::stream::{self, Input, ReplayItem, TrialSample};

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
    /// Marker frames published.
    pub markers_sent: u64,
    /// EMG samples published, and the `P/emg` frames that carried them.
    pub emg_samples_sent: u64,
    /// `P/emg` frames published.
    pub emg_frames_sent: u64,
    /// Largest lateness of a send against its schedule, ns.
    pub max_late_ns: u64,
    /// True when SIGINT/SIGTERM ended the replay before its samples did.
    pub interrupted: bool,
}

/// Publisher ports of a replay.
pub struct ReplayPorts {
    plates: Outbox<ForcePlateFrame>,
    kinematics: Outbox<KinematicsFrame>,
    markers: Option<MarkerPorts>,
    emg: Option<EmgPorts>,
}

/// The EMG stream's port and what its frames say about their channels.
struct EmgPorts {
    frames: Outbox<EmgFrame>,
    channels_id: u64,
    channel_count: usize,
}

/// The marker stream's ports and the layout its frames follow.
struct MarkerPorts {
    frames: Outbox<MarkerFrame>,
    layout: Outbox<MarkerLayout>,
    current: MarkerLayout,
}

impl ReplayPorts {
    /// Opens the plate and kinematics publishers.
    pub fn open(session: &Session) -> Result<Self, IpcError> {
        Ok(ReplayPorts {
            plates: session.outbox()?,
            kinematics: session.outbox()?,
            markers: None,
            emg: None,
        })
    }

    /// Also publishes `P/emg`, channels labelled `labels` in order (`[emg.muscles]`' order).
    pub fn with_emg<S: AsRef<str>>(
        mut self,
        session: &Session,
        labels: &[S],
    ) -> Result<Self, IpcError> {
        self.emg = Some(EmgPorts {
            frames: session.outbox()?,
            channels_id: genu_schemas::emg::channels_id(labels),
            channel_count: labels.len(),
        });
        Ok(self)
    }

    /// Opens the plate and kinematics publishers, and the marker publishers under `layout`,
    /// which is published at once (and again every second, so that a subscriber joining late
    /// gets it from the service's history).
    pub fn open_with_markers(session: &Session, layout: MarkerLayout) -> Result<Self, IpcError> {
        let markers = MarkerPorts {
            frames: session.outbox()?,
            layout: session.outbox()?,
            current: layout,
        };
        markers.layout.send(layout)?;
        Ok(ReplayPorts {
            markers: Some(markers),
            ..ReplayPorts::open(session)?
        })
    }
}

/// `items` with the trial's EMG samples merged in, each before the first plate frame at or
/// after its time (the order `genu analyze` computes in).
pub fn with_emg<'a>(
    items: impl Iterator<Item = ReplayItem> + 'a,
    emg: &'a [EmgSample],
) -> impl Iterator<Item = ReplayItem> + 'a {
    let plate_t_ns = |i: &ReplayItem| match i {
        ReplayItem::Trial(TrialSample::Plates(f)) => Some(f.t_ns),
        _ => None,
    };
    stream::with_emg(items, emg, plate_t_ns).map(|i| match i {
        Input::Trial(item) => item,
        Input::Emg(e) => ReplayItem::Emg(*e),
    })
}

/// Publishes `samples` until they end or SIGINT/SIGTERM (then `interrupted`, with the totals
/// sent). `progress` is called about once a second with the totals so far and the trial time
/// reached, s.
pub fn replay<S: Into<ReplayItem>>(
    session: &Session,
    ports: &ReplayPorts,
    samples: impl Iterator<Item = S>,
    speed: f64,
    mut progress: impl FnMut(&ReplayStats, f64),
) -> Result<ReplayStats, IpcError> {
    let start = monotonic_ns();
    let mut pacer = Pacer::new(speed, start);
    let mut stats = ReplayStats::default();
    let mut last_progress = start;
    let mut last_check = start;
    let mut emg = EmgBatch::new(ports.emg.as_ref());
    for sample in samples {
        let sample = sample.into();
        let (due, stamp) = pacer.schedule(sample.t_ns());
        if let ReplayItem::Emg(mut e) = sample {
            // Not paced: it waits in the batch, which goes out with the next plate frame.
            e.t_ns = stamp;
            emg.push(&e, &mut stats)?;
            continue;
        }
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
        send(ports, sample, stamp, &mut emg, &mut stats)?;
        if now - last_progress >= 1_000_000_000 {
            if let Some(m) = &ports.markers {
                m.layout.send(m.current)?;
            }
            progress(&stats, (stamp - start) as f64 * 1e-9);
            last_progress = now;
        }
    }
    emg.flush(&mut stats)?;
    Ok(stats)
}

/// The `P/emg` frame being filled, and its port.
struct EmgBatch<'a> {
    ports: Option<&'a EmgPorts>,
    frame: EmgFrame,
}

impl<'a> EmgBatch<'a> {
    fn new(ports: Option<&'a EmgPorts>) -> Self {
        let frame = ports.map_or_else(EmgFrame::default, |p| {
            EmgFrame::starting(0, p.channels_id, p.channel_count)
        });
        EmgBatch { ports, frame }
    }

    /// Adds a sample (dropped when the replay publishes no EMG), sending a full frame.
    fn push(&mut self, e: &EmgSample, stats: &mut ReplayStats) -> Result<(), IpcError> {
        if self.ports.is_none() {
            return Ok(());
        }
        let mut signal_v = e.signal_v;
        for (k, v) in signal_v.iter_mut().enumerate() {
            if e.valid & (1 << k) == 0 {
                *v = f64::NAN;
            }
        }
        self.frame.push(e.t_ns, &signal_v);
        if self.frame.is_full() {
            self.flush(stats)?;
        }
        Ok(())
    }

    /// Sends the frame if it holds any sample, and starts the next.
    fn flush(&mut self, stats: &mut ReplayStats) -> Result<(), IpcError> {
        let Some(ports) = self.ports else {
            return Ok(());
        };
        if self.frame.is_empty() {
            return Ok(());
        }
        ports.frames.send(self.frame)?;
        stats.emg_samples_sent += u64::from(self.frame.sample_count);
        stats.emg_frames_sent += 1;
        self.frame = EmgFrame::starting(
            self.frame.next_seq(),
            ports.channels_id,
            ports.channel_count,
        );
        Ok(())
    }
}

/// Sends one paced item, re-stamped `stamp`, on its port; a plate frame takes the EMG batch
/// out first, as offline order has it. EMG items are batched before pacing, not sent here.
fn send(
    ports: &ReplayPorts,
    sample: ReplayItem,
    stamp: u64,
    emg: &mut EmgBatch<'_>,
    stats: &mut ReplayStats,
) -> Result<(), IpcError> {
    match sample {
        ReplayItem::Trial(TrialSample::Plates(mut f)) => {
            // The EMG of this instant and before goes first, as offline order has it.
            emg.flush(stats)?;
            f.t_ns = stamp;
            ports.plates.send(f)?;
            stats.plates_sent += 1;
        }
        ReplayItem::Trial(TrialSample::Kinematics(mut f)) => {
            f.t_ns = stamp;
            ports.kinematics.send(f)?;
            stats.kinematics_sent += 1;
        }
        ReplayItem::Markers(mut f) => {
            // Only a replay opened with markers makes marker items.
            if let Some(m) = &ports.markers {
                f.t_ns = stamp;
                m.frames.send(f)?;
                stats.markers_sent += 1;
            }
        }
        ReplayItem::Emg(_) => {}
    }
    Ok(())
}

/// True when a sleep was cut short by SIGINT/SIGTERM; other errors pass on.
fn interrupted(slept: Result<(), IpcError>) -> Result<bool, IpcError> {
    match slept {
        Ok(()) => Ok(false),
        Err(IpcError::Interrupted) => Ok(true),
        Err(e) => Err(e),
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
}
