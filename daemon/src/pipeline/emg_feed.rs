//! `P/emg` frames into the pipeline, in the order offline analysis gives them: every EMG
//! sample at or before a plate frame's instant goes in before that frame, and none after it.
//!
//! Owns the check of a frame against `[emg]`'s channels ([`Pipeline::accept_emg_frame`]: the
//! channel count, the channels' id, sample count and time order, lost samples by seq) and the
//! frame held between plate frames ([`EmgFeed`]): a frame that reaches past the plate frame
//! being processed gives the samples up to it and keeps the rest, so a backlog of plate
//! frames, or an EMG stream ahead of the plates, never feeds the processing a sample early.
//! Fixed-size, allocation-free.

use genu_schemas::{EMG_FRAME_SAMPLES, EmgFrame, MAX_EMG_CHANNELS};

use super::Pipeline;
use crate::emg::EmgSample;

/// Why a `P/emg` frame was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EmgRefusal {
    /// `[emg]` maps no channel: genud takes no EMG.
    Unconfigured,
    /// Its channel count is not the number of channels `[emg.muscles]` maps.
    ChannelCount,
    /// Its `channels_id` names other channels (or another order) than `[emg.muscles]`.
    ChannelLabels,
    /// No sample, more than a frame holds, or times that do not increase.
    Malformed,
}

impl EmgRefusal {
    /// What the operator should do about it, in words.
    pub fn explanation(self) -> &'static str {
        match self {
            EmgRefusal::Unconfigured => {
                "P/emg has a publisher, but [emg.muscles] maps no channel: its samples are \
                 ignored (map the channels in genud's config to use them)"
            }
            EmgRefusal::ChannelCount => {
                "P/emg frames carry another number of channels than [emg.muscles] maps: give \
                 the publisher the channels of [emg.muscles], in its (alphabetical) order"
            }
            EmgRefusal::ChannelLabels => {
                "P/emg frames name other channels than [emg.muscles], or the same in another \
                 order: publish [emg.muscles]' labels in its (alphabetical) order (genu lsl in \
                 --emg-channels)"
            }
            EmgRefusal::Malformed => {
                "P/emg frames are malformed (no sample, more than a frame holds, or sample \
                 times that do not increase)"
            }
        }
    }

    /// A small number for a shared counter; `from_code` reads it back.
    pub fn code(self) -> u32 {
        match self {
            EmgRefusal::Unconfigured => 1,
            EmgRefusal::ChannelCount => 2,
            EmgRefusal::ChannelLabels => 3,
            EmgRefusal::Malformed => 4,
        }
    }

    /// The refusal of a [`EmgRefusal::code`]; `None` for any other number.
    pub fn from_code(code: u32) -> Option<EmgRefusal> {
        match code {
            1 => Some(EmgRefusal::Unconfigured),
            2 => Some(EmgRefusal::ChannelCount),
            3 => Some(EmgRefusal::ChannelLabels),
            4 => Some(EmgRefusal::Malformed),
            _ => None,
        }
    }
}

/// What the pipeline knows of `[emg]`'s channels, to check frames against.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct EmgChannels {
    /// Channels `[emg.muscles]` maps (0: no EMG).
    pub count: usize,
    /// `channels_id` of their labels in `[emg.muscles]`' order.
    pub id: u64,
    /// The seq the next frame should start at.
    pub next_seq: Option<u64>,
    /// The last refusal, for the shell's warning.
    pub last_refusal: Option<EmgRefusal>,
}

impl EmgChannels {
    pub(super) fn of(cfg: &crate::config::Config) -> EmgChannels {
        let labels: Vec<&str> = cfg.emg.channel_labels().collect();
        EmgChannels {
            count: labels.len().min(MAX_EMG_CHANNELS),
            id: genu_schemas::emg::channels_id(&labels),
            next_seq: None,
            last_refusal: None,
        }
    }

    fn check(&self, frame: &EmgFrame) -> Result<(), EmgRefusal> {
        let n = frame.sample_count as usize;
        if self.count == 0 {
            return Err(EmgRefusal::Unconfigured);
        }
        if n == 0 || n > EMG_FRAME_SAMPLES || frame.t_ns[..n].windows(2).any(|w| w[1] <= w[0]) {
            return Err(EmgRefusal::Malformed);
        }
        if frame.channel_count as usize != self.count {
            return Err(EmgRefusal::ChannelCount);
        }
        if frame.channels_id != 0 && frame.channels_id != self.id {
            return Err(EmgRefusal::ChannelLabels);
        }
        Ok(())
    }
}

impl Pipeline {
    /// Whether `frame`'s samples may go into the EMG processing: its channels are
    /// `[emg.muscles]`' and it is well formed. Counts accepted samples, refused frames and
    /// samples lost by seq.
    pub fn accept_emg_frame(&mut self, frame: &EmgFrame) -> bool {
        let c = &mut self.emg_channels;
        match c.check(frame) {
            Ok(()) => {
                if let Some(next) = c.next_seq
                    && frame.seq > next
                {
                    self.counters.emg_gaps =
                        self.counters.emg_gaps.saturating_add(frame.seq - next);
                }
                c.next_seq = Some(frame.next_seq());
                true
            }
            Err(refusal) => {
                self.counters.emg_rejected += 1;
                c.last_refusal = Some(refusal);
                false
            }
        }
    }

    /// The reason the last refused `P/emg` frame was refused, if any was.
    pub fn last_emg_refusal(&self) -> Option<EmgRefusal> {
        self.emg_channels.last_refusal
    }

    /// Sample `i` of an accepted `frame` into the EMG processing.
    fn push_emg_frame_sample(&mut self, frame: &EmgFrame, i: usize) {
        let channels = (frame.channel_count as usize).min(MAX_EMG_CHANNELS);
        let mut sample = EmgSample {
            t_ns: frame.t_ns[i],
            signal_v: [0.0; MAX_EMG_CHANNELS],
            valid: frame.valid_mask[i] & ((1u32 << channels) - 1),
        };
        sample.signal_v[..channels].copy_from_slice(&frame.signal_v[i][..channels]);
        self.push_emg(&sample);
        self.counters.emg_in += 1;
    }
}

/// The `P/emg` frame partly given to the pipeline, between plate frames.
#[derive(Debug, Clone)]
pub struct EmgFeed {
    held: EmgFrame,
    /// Index of `held`'s next sample; `held.sample_count` when nothing is held.
    next: usize,
}

impl Default for EmgFeed {
    fn default() -> Self {
        EmgFeed::new()
    }
}

impl EmgFeed {
    /// A feed holding nothing.
    pub fn new() -> EmgFeed {
        EmgFeed {
            held: EmgFrame::default(),
            next: 0,
        }
    }

    /// Gives `pipeline` every EMG sample at or before `t_ns`: what is left of the held frame,
    /// then the frames `receive` writes into the slot it is handed (returning false when
    /// none is queued), until one reaches past `t_ns`; that one's later samples are held.
    /// Frames the pipeline refuses are dropped whole.
    pub fn feed_until(
        &mut self,
        pipeline: &mut Pipeline,
        t_ns: u64,
        mut receive: impl FnMut(&mut EmgFrame) -> bool,
    ) {
        loop {
            let held = self.held.sample_count as usize;
            while self.next < held {
                if self.held.t_ns[self.next] > t_ns {
                    return;
                }
                pipeline.push_emg_frame_sample(&self.held, self.next);
                self.next += 1;
            }
            if !receive(&mut self.held) {
                self.held.sample_count = 0;
                self.next = 0;
                return;
            }
            self.next = 0;
            if !pipeline.accept_emg_frame(&self.held) {
                self.held.sample_count = 0;
            }
        }
    }

    /// True while part of a frame waits for a later plate frame.
    pub fn is_holding(&self) -> bool {
        self.next < self.held.sample_count as usize
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::config::{Config, LegName};
    use genu_schemas::ForcePlateFrame;

    fn emg_config() -> Config {
        let mut cfg = Config::default();
        cfg.emg.leg = Some(LegName::Left);
        cfg.emg.rate_hz = 1000.0;
        for (label, muscle) in [("a", "gluteus_medius"), ("b", "med_gas")] {
            cfg.emg.muscles.insert(label.into(), vec![muscle.into()]);
        }
        cfg
    }

    /// Sample k at 1 kHz: a 100 Hz burst on channel a, a slower one on b.
    fn signal(k: u64) -> (u64, [f64; 2]) {
        let t = k as f64 * 1e-3;
        let w = 2.0 * std::f64::consts::PI;
        (
            k * 1_000_000,
            [(w * 100.0 * t).sin(), 0.2 * (w * 37.0 * t).sin()],
        )
    }

    /// Samples `range` in frames of `per_frame`, as a publisher would batch them.
    fn frames(range: std::ops::Range<u64>, per_frame: usize, id: u64) -> Vec<EmgFrame> {
        let mut out = Vec::new();
        let mut f = EmgFrame::starting(range.start, id, 2);
        for k in range {
            let (t, v) = signal(k);
            f.push(t, &v);
            if f.sample_count as usize == per_frame {
                let next = f.next_seq();
                out.push(f);
                f = EmgFrame::starting(next, id, 2);
            }
        }
        if !f.is_empty() {
            out.push(f);
        }
        out
    }

    fn plates(k: u64) -> ForcePlateFrame {
        ForcePlateFrame {
            seq: k,
            t_ns: k * 1_000_000,
            plate_count: 2,
            ..ForcePlateFrame::default()
        }
    }

    #[test]
    fn batched_frames_give_each_plate_frame_the_samples_offline_order_gives_it() {
        let cfg = emg_config();
        let id = genu_schemas::emg::channels_id(&["a", "b"]);
        // All of the EMG is queued before the first plate frame is processed: genud with a
        // backlog of plates, or an EMG stream far ahead of them.
        let mut queue = frames(0..400, EMG_FRAME_SAMPLES, id).into_iter();
        let mut live = Pipeline::new(&cfg).unwrap();
        let mut offline = Pipeline::new(&cfg).unwrap();
        let mut feed = EmgFeed::new();
        let mut next_offline = 0u64;
        for k in 0..300 {
            feed.feed_until(&mut live, plates(k).t_ns, |slot| {
                queue.next().map(|f| *slot = f).is_some()
            });
            while next_offline <= k {
                let (t, v) = signal(next_offline);
                let mut s = EmgSample {
                    t_ns: t,
                    signal_v: [0.0; MAX_EMG_CHANNELS],
                    valid: 0b11,
                };
                s.signal_v[..2].copy_from_slice(&v);
                offline.push_emg(&s);
                next_offline += 1;
            }
            live.process_plates(&plates(k));
            offline.process_plates(&plates(k));
            assert_eq!(live.emg_now(), offline.emg_now(), "plate frame {k}");
            assert_eq!(
                live.counters().emg_in,
                k + 1,
                "no sample after the plate frame"
            );
        }
        assert!(feed.is_holding());
        assert!(live.emg_now().valid == 0b11 && live.emg_now().activation[0] > 0.0);
        assert_eq!(live.counters().emg_rejected, 0);
        assert_eq!(live.counters().emg_gaps, 0);
    }

    #[test]
    fn frames_of_other_channels_are_refused_and_lost_samples_counted() {
        let mut p = Pipeline::new(&emg_config()).unwrap();
        let id = genu_schemas::emg::channels_id(&["a", "b"]);
        let good = frames(0..4, 4, id)[0];
        assert!(p.accept_emg_frame(&good));
        let mut later = frames(10..12, 4, 0)[0];
        assert!(
            p.accept_emg_frame(&later),
            "an unnamed frame of two channels is taken"
        );
        assert_eq!(p.counters().emg_gaps, 6);

        later.channels_id = genu_schemas::emg::channels_id(&["b", "a"]);
        assert!(!p.accept_emg_frame(&later));
        assert_eq!(p.last_emg_refusal(), Some(EmgRefusal::ChannelLabels));
        let mut three = later;
        three.channels_id = 0;
        three.channel_count = 3;
        assert!(!p.accept_emg_frame(&three));
        assert_eq!(p.last_emg_refusal(), Some(EmgRefusal::ChannelCount));
        let mut backwards = frames(20..24, 4, id)[0];
        backwards.t_ns[2] = backwards.t_ns[1];
        assert!(!p.accept_emg_frame(&backwards));
        assert_eq!(p.last_emg_refusal(), Some(EmgRefusal::Malformed));
        assert_eq!(p.counters().emg_rejected, 3);
        for r in [
            EmgRefusal::Unconfigured,
            EmgRefusal::ChannelCount,
            EmgRefusal::ChannelLabels,
            EmgRefusal::Malformed,
        ] {
            assert_eq!(EmgRefusal::from_code(r.code()), Some(r));
        }

        let mut plain = Pipeline::new(&Config::default()).unwrap();
        assert!(!plain.accept_emg_frame(&good));
        assert_eq!(plain.last_emg_refusal(), Some(EmgRefusal::Unconfigured));
    }
}
