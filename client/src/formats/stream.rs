//! The stream a trial becomes: the sample types every wing passes around, EMG merged into
//! them by the one rule live and offline share, and a trial looped into one long trial.
//!
//! Owns `TrialSample` (a plate or kinematics frame), `ReplayItem` (what a replay sends), the
//! merge of time-ordered EMG before the plate frame of its instant ([`with_emg`], [`in_order`])
//! and [`Looped`]. Pure: no IPC, no clock; `crate::live::replay` publishes these.

use genu_daemon::emg::EmgSample;
use genu_schemas::{ForcePlateFrame, KinematicsFrame, MarkerFrame};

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

/// What a replay sends: a trial sample, or a raw marker frame (for a tracker to turn into
/// poses, as live motion capture would).
#[allow(
    clippy::large_enum_variant,
    reason = "items are made one at a time and sent at once, never stored in bulk"
)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReplayItem {
    /// A plate or kinematics frame.
    Trial(TrialSample),
    /// A marker frame under the replay's layout.
    Markers(MarkerFrame),
    /// An EMG sample, `[emg.muscles]`' channels in order.
    Emg(EmgSample),
}

impl From<TrialSample> for ReplayItem {
    fn from(s: TrialSample) -> Self {
        ReplayItem::Trial(s)
    }
}

impl ReplayItem {
    /// The frame's own time, ns.
    pub fn t_ns(&self) -> u64 {
        match self {
            ReplayItem::Trial(s) => s.t_ns(),
            ReplayItem::Markers(f) => f.t_ns,
            ReplayItem::Emg(e) => e.t_ns,
        }
    }
}

/// One input of a recording, in the order the pipeline takes them.
#[derive(Debug, Clone, Copy)]
pub enum Input<'a, T = &'a TrialSample> {
    /// A plate or kinematics frame (or whatever else the merged stream carries).
    Trial(T),
    /// An EMG sample.
    Emg(&'a EmgSample),
}

/// `samples` with `emg` (both time-ordered) merged: each EMG sample before the plate frame
/// of its instant, as a live amplifier's sample arrives with the plates'.
pub fn in_order<'a>(
    samples: &'a [TrialSample],
    emg: &'a [EmgSample],
) -> impl Iterator<Item = Input<'a>> + 'a {
    with_emg(samples.iter(), emg, |s| match s {
        TrialSample::Plates(f) => Some(f.t_ns),
        TrialSample::Kinematics(_) => None,
    })
}

/// `items` with `emg` (both time-ordered) merged by the one rule live and offline share:
/// each EMG sample goes in before the first plate frame at or after its time (`plate_t_ns`
/// says which items are plate frames, and their time). EMG after the last item is left out.
/// `genu replay` publishes in this order, and `genu analyze` computes in it.
pub fn with_emg<'a, T: 'a>(
    items: impl Iterator<Item = T> + 'a,
    emg: &'a [EmgSample],
    plate_t_ns: impl Fn(&T) -> Option<u64> + 'a,
) -> impl Iterator<Item = Input<'a, T>> + 'a {
    let mut items = items.peekable();
    let mut k = 0usize;
    std::iter::from_fn(move || {
        let next = items.peek()?;
        if let (Some(t_ns), Some(e)) = (plate_t_ns(next), emg.get(k))
            && e.t_ns <= t_ns
        {
            k += 1;
            return Some(Input::Emg(e));
        }
        items.next().map(Input::Trial)
    })
}

/// Repeats a trial forever: each pass continues the previous one's time axis (one plate
/// period after its last frame) and both streams' seqs, so a loop looks like one long trial.
pub struct Looped<I, F> {
    make: F,
    current: I,
    t_offset_ns: u64,
    /// Per stream: plates, kinematics, markers.
    seq_offset: [u64; 3],
    pass_first_t_ns: Option<u64>,
    last_t_ns: u64,
    last_plate_t_ns: Option<u64>,
    plate_period_ns: u64,
    seq_next: [u64; 3],
}

impl<S: Into<ReplayItem>, I: Iterator<Item = S>, F: FnMut() -> I> Looped<I, F> {
    /// Loops the trials that `make` produces.
    pub fn new(mut make: F) -> Self {
        let current = make();
        Looped {
            make,
            current,
            t_offset_ns: 0,
            seq_offset: [0; 3],
            pass_first_t_ns: None,
            last_t_ns: 0,
            last_plate_t_ns: None,
            plate_period_ns: 1_000_000,
            seq_next: [0; 3],
        }
    }
}

impl<S: Into<ReplayItem>, I: Iterator<Item = S>, F: FnMut() -> I> Iterator for Looped<I, F> {
    type Item = ReplayItem;

    fn next(&mut self) -> Option<ReplayItem> {
        let mut restarted = false;
        let sample: ReplayItem = loop {
            match self.current.next() {
                Some(s) => break s.into(),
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
            ReplayItem::Trial(TrialSample::Plates(mut f)) => {
                if let Some(prev) = self.last_plate_t_ns.replace(t)
                    && t > prev
                {
                    self.plate_period_ns = t - prev;
                }
                f.t_ns = t;
                f.seq = self.continued(0, f.seq);
                ReplayItem::Trial(TrialSample::Plates(f))
            }
            ReplayItem::Trial(TrialSample::Kinematics(mut f)) => {
                f.t_ns = t;
                f.seq = self.continued(1, f.seq);
                ReplayItem::Trial(TrialSample::Kinematics(f))
            }
            ReplayItem::Markers(mut f) => {
                f.t_ns = t;
                f.seq = self.continued(2, f.seq);
                ReplayItem::Markers(f)
            }
            // The EMG's seqs are the replay's own count of samples sent: they run on.
            ReplayItem::Emg(mut e) => {
                e.t_ns = t;
                ReplayItem::Emg(e)
            }
        })
    }
}

impl<I, F> Looped<I, F> {
    /// `seq` of stream `k` on the looped axis, remembering where the next pass starts.
    fn continued(&mut self, k: usize, seq: u64) -> u64 {
        let looped = seq + self.seq_offset[k];
        self.seq_next[k] = looped + 1;
        looped
    }
}

#[cfg(test)]
mod tests {
    use super::*;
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
                ReplayItem::Trial(TrialSample::Plates(f)) => (f.seq, f.t_ns),
                ReplayItem::Trial(TrialSample::Kinematics(f)) => (f.seq, f.t_ns),
                ReplayItem::Markers(f) => (f.seq, f.t_ns),
                ReplayItem::Emg(e) => (0, e.t_ns),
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
