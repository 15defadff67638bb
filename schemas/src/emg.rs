//! Surface EMG as a stream (`P/emg`): an amplifier's samples, several to a frame.
//!
//! An [`EmgFrame`] carries up to [`EMG_FRAME_SAMPLES`] consecutive samples of up to
//! [`MAX_EMG_CHANNELS`] channels, each sample with its own acquisition time on the shared
//! CLOCK_MONOTONIC clock (the plates' and the kinematics'). Batching keeps a 1–2 kHz amplifier
//! at the cost of a marker stream: one loan, send and notify per frame rather than per sample
//! (README, "Performance", has the numbers). A publisher sends a frame when it is full, when
//! its source's chunk ends, and before any plate frame later than its samples, so genud never
//! waits for EMG the plates have overtaken.
//!
//! Channels go by index. `channels_id` is the FNV-1a hash of the channel labels in order (the
//! hash [`crate::MarkerLayout`] uses), so genud can refuse a stream whose channels are not the
//! ones its `[emg.muscles]` maps, in that order, without comparing strings; 0 means the
//! publisher names no channels, and then only the count is checked.

use iceoryx2::prelude::*;

/// EMG channels one frame carries (the Grand Challenge captures have 16 per leg).
pub const MAX_EMG_CHANNELS: usize = 16;
/// Samples one [`EmgFrame`] carries: 8 ms at 2 kHz, one LSL chunk of a typical amplifier.
pub const EMG_FRAME_SAMPLES: usize = 16;

/// Consecutive samples of an EMG amplifier's channels.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("genu::EmgFrame/v1")]
pub struct EmgFrame {
    /// The number of the frame's first sample: +1 per sample since the stream began, so the
    /// next frame's is `seq + sample_count`, and a gap is lost samples.
    pub seq: u64,
    /// FNV-1a hash of the channel labels in index order ([`channels_id`]); 0 when the
    /// publisher names none.
    pub channels_id: u64,
    /// Channels in use, ≤ [`MAX_EMG_CHANNELS`].
    pub channel_count: u32,
    /// Samples in this frame, 1 to [`EMG_FRAME_SAMPLES`].
    pub sample_count: u32,
    /// Acquisition time of each sample, ns, on the clock shared with the plates; increasing.
    pub t_ns: [u64; EMG_FRAME_SAMPLES],
    /// Per sample, bit k set when channel k carries a (finite) value.
    pub valid_mask: [u32; EMG_FRAME_SAMPLES],
    /// `signal_v[sample][channel]`, V as the amplifier gives it (normalisation divides any
    /// consistent unit out).
    pub signal_v: [[f64; MAX_EMG_CHANNELS]; EMG_FRAME_SAMPLES],
}

impl Default for EmgFrame {
    fn default() -> Self {
        EmgFrame {
            seq: 0,
            channels_id: 0,
            channel_count: 0,
            sample_count: 0,
            t_ns: [0; EMG_FRAME_SAMPLES],
            valid_mask: [0; EMG_FRAME_SAMPLES],
            signal_v: [[0.0; MAX_EMG_CHANNELS]; EMG_FRAME_SAMPLES],
        }
    }
}

impl EmgFrame {
    /// An empty frame whose first sample will be number `seq`, for `channel_count` channels
    /// (at most [`MAX_EMG_CHANNELS`] are kept) named by `channels_id`.
    pub fn starting(seq: u64, channels_id: u64, channel_count: usize) -> EmgFrame {
        EmgFrame {
            seq,
            channels_id,
            channel_count: channel_count.min(MAX_EMG_CHANNELS) as u32,
            ..EmgFrame::default()
        }
    }

    /// Appends a sample at `t_ns`, channel k = `signal_v[k]` (a non-finite value is marked
    /// missing; values past the frame's channels are ignored). False, and nothing changed,
    /// when the frame is full.
    pub fn push(&mut self, t_ns: u64, signal_v: &[f64]) -> bool {
        let i = self.sample_count as usize;
        if i >= EMG_FRAME_SAMPLES {
            return false;
        }
        let channels = (self.channel_count as usize).min(MAX_EMG_CHANNELS);
        let mut valid = 0;
        for (k, &v) in signal_v.iter().take(channels).enumerate() {
            self.signal_v[i][k] = v;
            if v.is_finite() {
                valid |= 1 << k;
            }
        }
        self.t_ns[i] = t_ns;
        self.valid_mask[i] = valid;
        self.sample_count += 1;
        true
    }

    /// True when no further sample fits.
    pub fn is_full(&self) -> bool {
        self.sample_count as usize >= EMG_FRAME_SAMPLES
    }

    /// True before the first sample.
    pub fn is_empty(&self) -> bool {
        self.sample_count == 0
    }

    /// The number the next frame's first sample has.
    pub fn next_seq(&self) -> u64 {
        self.seq + u64::from(self.sample_count)
    }
}

/// The [`EmgFrame::channels_id`] of channels labelled `labels`, in order: FNV-1a over each
/// label's UTF-8 bytes followed by a 0 byte (as [`crate::MarkerLayout::layout_id`]), never 0.
pub fn channels_id<S: AsRef<str>>(labels: &[S]) -> u64 {
    crate::markers::names_id(labels.iter().map(|l| l.as_ref().as_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_fill_a_frame_and_non_finite_values_are_missing() {
        let mut f = EmgFrame::starting(40, channels_id(&["a", "b"]), 2);
        assert!(f.is_empty());
        for k in 0..EMG_FRAME_SAMPLES as u64 {
            assert!(f.push(1_000 + k, &[0.5, if k == 3 { f64::NAN } else { -0.5 }, 9.0]));
        }
        assert!(f.is_full());
        assert!(!f.push(2_000, &[0.0, 0.0]), "a full frame takes no more");
        assert_eq!(f.next_seq(), 40 + EMG_FRAME_SAMPLES as u64);
        assert_eq!(f.valid_mask[0], 0b11);
        assert_eq!(f.valid_mask[3], 0b01);
        assert_eq!(
            f.signal_v[0][2], 0.0,
            "the third value is past the channels"
        );
        assert_eq!(
            f.t_ns[EMG_FRAME_SAMPLES - 1],
            1_000 + EMG_FRAME_SAMPLES as u64 - 1
        );
    }

    #[test]
    fn the_channels_id_follows_the_labels_and_their_order() {
        let ab = channels_id(&["a", "b"]);
        assert_ne!(ab, channels_id(&["b", "a"]));
        assert_ne!(ab, channels_id(&["ab"]));
        assert_eq!(ab, channels_id(&["a".to_string(), "b".to_string()]));
        assert_ne!(channels_id::<&str>(&[]), 0);
    }
}
