//! Rate-limited warnings about bad input, written by the housekeeping thread (the hot
//! thread never logs: formatting allocates and a slow stderr would stall it).
//!
//! One warning per kind of fault (a quality bit, per stream) at most every
//! [`WARNING_PERIOD`], with how many frames it hit since the last warning and since start, so
//! a source that sends NaN at 1 kHz costs one line per period, not a thousand.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use genu_daemon::pipeline::EmgRefusal;
use genu_schemas::flags;

use crate::stats::SharedCounters;

/// Shortest time between two warnings of one kind.
pub const WARNING_PERIOD: Duration = Duration::from_secs(10);

/// What was last said about one stream's faults.
struct StreamWarnings {
    stream: &'static str,
    reported: [u64; 32],
    last_warning: [Option<Instant>; 32],
}

/// The warnings state of both input streams, and of `P/emg`'s refused frames.
pub struct FaultWarnings {
    plate: StreamWarnings,
    kinematics: StreamWarnings,
    emg_reported: u64,
    emg_last_warning: Option<Instant>,
}

impl FaultWarnings {
    pub fn new() -> Self {
        FaultWarnings {
            plate: StreamWarnings::new("plate"),
            kinematics: StreamWarnings::new("kinematics"),
            emg_reported: 0,
            emg_last_warning: None,
        }
    }

    /// Warns about every kind whose count grew, unless it was warned about within the
    /// period (its growth is then reported with the next warning).
    pub fn report(&mut self, counters: &SharedCounters, now: Instant) {
        self.plate.report(&counters.plate_faults, now);
        self.kinematics.report(&counters.kinematics_faults, now);
        self.report_emg(counters, now);
    }

    /// One warning per period while `P/emg` frames are refused, with the last reason.
    fn report_emg(&mut self, counters: &SharedCounters, now: Instant) {
        let total = SharedCounters::get(&counters.emg_rejected);
        let new = total.saturating_sub(self.emg_reported);
        let due = self
            .emg_last_warning
            .is_none_or(|t| now.duration_since(t) >= WARNING_PERIOD);
        if new == 0 || !due {
            return;
        }
        let code = counters.emg_last_refusal.load(Ordering::Relaxed);
        let reason =
            EmgRefusal::from_code(code).map_or("P/emg frames refused", |r| r.explanation());
        tracing::warn!(
            stream = "emg",
            frames = new,
            since_start = total,
            "{new} P/emg frame(s) refused: {reason}"
        );
        self.emg_reported = total;
        self.emg_last_warning = Some(now);
    }
}

impl StreamWarnings {
    fn new(stream: &'static str) -> Self {
        StreamWarnings {
            stream,
            reported: [0; 32],
            last_warning: [None; 32],
        }
    }

    fn report(&mut self, counts: &[AtomicU64; 32], now: Instant) {
        for (bit, name) in flags::QUALITY_NAMES {
            let i = bit.trailing_zeros() as usize;
            let total = SharedCounters::get(&counts[i]);
            let new = total.saturating_sub(self.reported[i]);
            let due = self.last_warning[i].is_none_or(|t| now.duration_since(t) >= WARNING_PERIOD);
            if new == 0 || !due {
                continue;
            }
            tracing::warn!(
                stream = self.stream,
                fault = *name,
                frames = new,
                since_start = total,
                "bad input: {new} {} frame(s) flagged {name} (genu status and the flagged frames say more)",
                self.stream
            );
            self.reported[i] = total;
            self.last_warning[i] = Some(now);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_warning_per_kind_and_period() {
        let counters = SharedCounters::default();
        let mut w = FaultWarnings::new();
        let start = Instant::now();
        let nan = flags::NON_FINITE.trailing_zeros() as usize;
        SharedCounters::set(&counters.plate_faults[nan], 5);
        w.report(&counters, start);
        assert_eq!(w.plate.reported[nan], 5);
        SharedCounters::set(&counters.plate_faults[nan], 9);
        w.report(&counters, start + Duration::from_secs(1));
        assert_eq!(w.plate.reported[nan], 5, "held back within the period");
        w.report(&counters, start + WARNING_PERIOD);
        assert_eq!(w.plate.reported[nan], 9);
    }

    #[test]
    fn refused_emg_is_warned_once_per_period() {
        let counters = SharedCounters::default();
        let mut w = FaultWarnings::new();
        let start = Instant::now();
        SharedCounters::set(&counters.emg_rejected, 3);
        counters
            .emg_last_refusal
            .store(EmgRefusal::ChannelLabels.code(), Ordering::Relaxed);
        w.report(&counters, start);
        assert_eq!(w.emg_reported, 3);
        SharedCounters::set(&counters.emg_rejected, 8);
        w.report(&counters, start + Duration::from_secs(1));
        assert_eq!(w.emg_reported, 3, "held back within the period");
        w.report(&counters, start + WARNING_PERIOD);
        assert_eq!(w.emg_reported, 8);
    }
}
