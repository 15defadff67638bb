//! What one subscriber of `P/knee_load` measures in `genu bench ipc`: per frame, the time
//! from the sample's acquisition stamp to its arrival here, and from genud's publish stamp to
//! its arrival; and which input seqs never arrived.
//!
//! Pure: the caller hands in each frame with the CLOCK_MONOTONIC time it received it. Both
//! stamps are CLOCK_MONOTONIC on the same machine, so their differences are latencies.
//! genud publishes one frame per input frame under the input's seq, so a seq missing here
//! is a frame lost between the publisher and this subscriber.

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

use genu_schemas::KneeLoadFrame;

/// The longest latency a histogram holds, ns: anything later is counted at this value.
const MAX_TRACKED_NS: u64 = 60_000_000_000;

/// Why a tally could not be made.
#[derive(Debug, thiserror::Error)]
#[error("latency histogram: {0}")]
pub struct LatencyError(String);

/// One subscriber's running measurement.
#[derive(Debug, Clone)]
pub struct LatencyTally {
    from_acquisition_ns: Histogram<u64>,
    from_publish_ns: Histogram<u64>,
    received: u64,
    first_seq: Option<u64>,
    last_seq: u64,
    out_of_order: u64,
}

/// Percentiles of one histogram, µs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// 99.9th percentile.
    pub p999_us: f64,
    /// Largest.
    pub max_us: f64,
}

impl Percentiles {
    fn of(h: &Histogram<u64>) -> Percentiles {
        if h.is_empty() {
            return Percentiles::default();
        }
        let us = |ns: u64| ns as f64 * 1e-3;
        Percentiles {
            p50_us: us(h.value_at_quantile(0.50)),
            p99_us: us(h.value_at_quantile(0.99)),
            p999_us: us(h.value_at_quantile(0.999)),
            max_us: us(h.max()),
        }
    }

    /// The worse of two, percentile by percentile.
    pub fn worst(self, other: Percentiles) -> Percentiles {
        Percentiles {
            p50_us: self.p50_us.max(other.p50_us),
            p99_us: self.p99_us.max(other.p99_us),
            p999_us: self.p999_us.max(other.p999_us),
            max_us: self.max_us.max(other.max_us),
        }
    }
}

/// A subscriber's result.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct LatencySummary {
    /// Frames received.
    pub received: u64,
    /// The first seq received.
    pub first_seq: Option<u64>,
    /// The last seq received.
    pub last_seq: u64,
    /// Frames that arrived with a seq at or below one already seen.
    pub out_of_order: u64,
    /// Acquisition stamp (`t_source_ns`) → received here.
    pub from_acquisition: Percentiles,
    /// genud's publish stamp (`t_publish_ns`) → received here.
    pub from_publish: Percentiles,
}

impl LatencySummary {
    /// Seqs in `0..sent` that were not received (the publisher sends seqs from 0).
    pub fn lost_of(&self, sent: u64) -> u64 {
        sent.saturating_sub(self.received)
    }
}

fn histogram() -> Result<Histogram<u64>, LatencyError> {
    Histogram::new_with_bounds(1, MAX_TRACKED_NS, 3).map_err(|e| LatencyError(e.to_string()))
}

impl LatencyTally {
    /// An empty tally. Its histograms are allocated here, once.
    pub fn new() -> Result<LatencyTally, LatencyError> {
        Ok(LatencyTally {
            from_acquisition_ns: histogram()?,
            from_publish_ns: histogram()?,
            received: 0,
            first_seq: None,
            last_seq: 0,
            out_of_order: 0,
        })
    }

    /// Counts a frame received at `receive_ns`.
    pub fn record(&mut self, frame: &KneeLoadFrame, receive_ns: u64) {
        let at = |stamp: u64| receive_ns.saturating_sub(stamp).clamp(1, MAX_TRACKED_NS);
        self.from_acquisition_ns
            .saturating_record(at(frame.t_source_ns));
        self.from_publish_ns
            .saturating_record(at(frame.t_publish_ns));
        if self.first_seq.is_none() {
            self.first_seq = Some(frame.seq);
        } else if frame.seq <= self.last_seq {
            self.out_of_order += 1;
        }
        self.last_seq = self.last_seq.max(frame.seq);
        self.received += 1;
    }

    /// Frames received so far.
    pub fn received(&self) -> u64 {
        self.received
    }

    /// The result so far.
    pub fn summary(&self) -> LatencySummary {
        LatencySummary {
            received: self.received,
            first_seq: self.first_seq,
            last_seq: self.last_seq,
            out_of_order: self.out_of_order,
            from_acquisition: Percentiles::of(&self.from_acquisition_ns),
            from_publish: Percentiles::of(&self.from_publish_ns),
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn frame(seq: u64, t_source_ns: u64, t_publish_ns: u64) -> KneeLoadFrame {
        KneeLoadFrame {
            seq,
            t_source_ns,
            t_publish_ns,
            ..Default::default()
        }
    }

    #[test]
    fn latencies_are_receive_time_minus_each_stamp() {
        let mut t = LatencyTally::new().unwrap();
        // 1000 frames: 100 µs from acquisition, 30 µs from publish; one late frame.
        for seq in 0..1000u64 {
            let acquired = 1_000_000 * seq;
            let extra = if seq == 500 { 2_000_000 } else { 0 };
            t.record(
                &frame(seq, acquired, acquired + 70_000),
                acquired + 100_000 + extra,
            );
        }
        let s = t.summary();
        assert_eq!((s.received, s.first_seq, s.last_seq), (1000, Some(0), 999));
        assert!((s.from_acquisition.p50_us - 100.0).abs() < 0.1, "{s:?}");
        assert!((s.from_acquisition.p99_us - 100.0).abs() < 0.1);
        assert!((s.from_acquisition.max_us - 2100.0).abs() < 2.0);
        assert!((s.from_publish.p50_us - 30.0).abs() < 0.1);
        assert_eq!(s.lost_of(1000), 0);
        assert_eq!(s.lost_of(1003), 3);
    }

    #[test]
    fn a_stamp_after_the_receive_time_counts_as_no_latency_and_repeats_are_counted() {
        let mut early = LatencyTally::new().unwrap();
        early.record(&frame(5, 2_000, 2_000), 1_000);
        assert!(early.summary().from_acquisition.max_us <= 0.002);
        let mut t = LatencyTally::new().unwrap();
        t.record(&frame(5, 2_000, 2_000), 3_000);
        t.record(&frame(5, 2_000, 2_000), 3_000);
        t.record(&frame(4, 2_000, 2_000), 3_000);
        let s = t.summary();
        assert_eq!((s.received, s.out_of_order), (3, 2));
        assert_eq!(LatencyTally::new().unwrap().summary().received, 0);
    }

    #[test]
    fn the_worst_of_two_is_taken_per_percentile() {
        let a = Percentiles {
            p50_us: 1.0,
            p99_us: 9.0,
            p999_us: 3.0,
            max_us: 4.0,
        };
        let b = Percentiles {
            p50_us: 2.0,
            p99_us: 1.0,
            p999_us: 5.0,
            max_us: 1.0,
        };
        assert_eq!(
            a.worst(b),
            Percentiles {
                p50_us: 2.0,
                p99_us: 9.0,
                p999_us: 5.0,
                max_us: 4.0
            }
        );
    }
}
