//! Surface EMG → an activation estimate per channel, for EMG-informed static optimisation
//! (docs/static-optimisation.md, "EMG-informed"; the idea of CEINMS's EMG-assisted mode,
//! Sartori et al. 2014, solved in genu's own QP).
//!
//! Owns the processing of each channel, sample by sample and causally, as a live amplifier
//! stream needs it: a band-pass (2nd-order Butterworth high-pass and low-pass, by default
//! 20–450 Hz, which removes motion artefact and noise above the EMG band), full-wave
//! rectification, a low-pass linear envelope (by default 6 Hz, Lloyd & Besier 2003), and
//! normalisation to a given maximum (an MVC trial's envelope peak) or, without one, to the
//! channel's running peak since the session began. The estimate is clamped to [0, 1].
//! Fixed-size state: nothing here allocates after construction. Assumes samples arrive at
//! the configured rate in time order; a channel whose sample is not finite is invalid until
//! a finite one arrives.

use crate::filter::{Biquad, BiquadCoefficients};

/// EMG channels genu carries (the Grand Challenge captures have 16 per leg): as many as a
/// `P/emg` frame has.
pub use genu_schemas::MAX_EMG_CHANNELS;

/// One EMG sample of every channel, as an amplifier or a file gives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmgSample {
    /// Time, ns, on the plates' clock.
    pub t_ns: u64,
    /// Raw signal per channel, V (any consistent unit: normalisation divides it out).
    pub signal_v: [f64; MAX_EMG_CHANNELS],
    /// Bit k set when channel k carries a sample.
    pub valid: u32,
}

/// The processing's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmgProcessing {
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Band-pass corners, Hz.
    pub high_pass_hz: f64,
    /// Upper band-pass corner, Hz; at or above 0.45 of the rate, no low-pass.
    pub low_pass_hz: f64,
    /// The envelope's low-pass, Hz.
    pub envelope_hz: f64,
    /// Channels in use.
    pub channels: usize,
    /// Per channel, the envelope value that means full activation (an MVC trial's peak);
    /// 0 normalises to the channel's running peak.
    pub maximum_v: [f64; MAX_EMG_CHANNELS],
}

/// Activation estimates, one per channel, as the QP takes them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EmgActivations {
    /// The estimate per channel, 0–1.
    pub activation: [f64; MAX_EMG_CHANNELS],
    /// Bit k set when channel k's estimate is current.
    pub valid: u32,
}

#[derive(Debug, Clone, Copy, Default)]
struct Channel {
    high: Biquad,
    low: Biquad,
    envelope: Biquad,
    started: bool,
    peak_v: f64,
    envelope_v: f64,
}

/// The per-channel processing chain.
#[derive(Debug, Clone)]
pub struct EmgProcessor {
    settings: EmgProcessing,
    high: BiquadCoefficients,
    low: BiquadCoefficients,
    envelope: BiquadCoefficients,
    channels: [Channel; MAX_EMG_CHANNELS],
    latest: EmgActivations,
    last_t_ns: Option<u64>,
}

impl EmgProcessor {
    /// The processing `[emg]` asks for, when it maps any channel; the
    /// rate is `[emg] rate_hz`, else the plates' configured rate, else 1 kHz.
    pub fn from_config(cfg: &crate::config::Config) -> Option<EmgProcessor> {
        let e = &cfg.emg;
        if !e.enabled() {
            return None;
        }
        let mut maximum_v = [0.0; MAX_EMG_CHANNELS];
        for (m, label) in maximum_v.iter_mut().zip(e.channel_labels()) {
            *m = e.maximum_v.get(label).copied().unwrap_or(0.0);
        }
        let rate_hz = match e.rate_hz {
            r if r > 0.0 => r,
            _ if cfg.signals.plate_rate_hz > 0.0 => cfg.signals.plate_rate_hz,
            _ => 1000.0,
        };
        Some(EmgProcessor::new(EmgProcessing {
            rate_hz,
            high_pass_hz: e.high_pass_hz,
            low_pass_hz: e.low_pass_hz,
            envelope_hz: e.envelope_hz,
            channels: e.muscles.len(),
            maximum_v,
        }))
    }

    /// A processor for `settings` (channels beyond [`MAX_EMG_CHANNELS`] are ignored).
    pub fn new(settings: EmgProcessing) -> Self {
        let rate = settings.rate_hz;
        EmgProcessor {
            high: BiquadCoefficients::butterworth_highpass(settings.high_pass_hz, rate),
            low: BiquadCoefficients::lowpass_or_identity(settings.low_pass_hz, rate),
            envelope: BiquadCoefficients::butterworth_lowpass(settings.envelope_hz, rate),
            settings,
            channels: [Channel::default(); MAX_EMG_CHANNELS],
            latest: EmgActivations::default(),
            last_t_ns: None,
        }
    }

    /// Takes one sample of every channel.
    pub fn push(&mut self, sample: &EmgSample) {
        self.last_t_ns = Some(sample.t_ns);
        let n = self.settings.channels.min(MAX_EMG_CHANNELS);
        for k in 0..n {
            let x = sample.signal_v[k];
            if sample.valid & (1 << k) == 0 || !x.is_finite() {
                self.latest.valid &= !(1 << k);
                continue;
            }
            let envelope_v = self.step_channel(k, x);
            let maximum = match self.settings.maximum_v[k] {
                m if m > 0.0 => m,
                _ => self.channels[k].peak_v,
            };
            self.latest.activation[k] = if maximum > 0.0 {
                (envelope_v / maximum).clamp(0.0, 1.0)
            } else {
                0.0
            };
            self.latest.valid |= 1 << k;
        }
    }

    /// Band-pass, rectify, envelope; returns the envelope and updates the running peak.
    fn step_channel(&mut self, k: usize, x: f64) -> f64 {
        let c = &mut self.channels[k];
        if !c.started {
            // A raw EMG's offset is removed by the high-pass: start it as if the offset had
            // always been there, so the first samples do not ring.
            c.high.reset_steady(&self.high, x);
            c.low.reset_steady(&self.low, 0.0);
            c.envelope.reset_steady(&self.envelope, 0.0);
            c.started = true;
        }
        let band = c.low.step(&self.low, c.high.step(&self.high, x));
        let envelope_v = c.envelope.step(&self.envelope, band.abs()).max(0.0);
        c.envelope_v = envelope_v;
        c.peak_v = c.peak_v.max(envelope_v);
        envelope_v
    }

    /// The latest estimates if the last sample is at most `max_age_ns` before `t_ns`; none
    /// valid otherwise.
    pub fn activations_at(&self, t_ns: u64, max_age_ns: u64) -> EmgActivations {
        match self.last_t_ns {
            Some(last) if t_ns >= last && t_ns - last <= max_age_ns => self.latest,
            Some(last) if t_ns < last => self.latest,
            _ => EmgActivations::default(),
        }
    }

    /// Each channel's envelope peak so far, V (what an offline pass hands a second pass as
    /// its `maximum_v`, normalising to the peak over the whole session).
    pub fn peaks_v(&self) -> [f64; MAX_EMG_CHANNELS] {
        self.channels.map(|c| c.peak_v)
    }

    /// The envelope filter's group delay at low frequency, s: how late the estimate follows
    /// the muscle's excitation (the band-pass adds well under a millisecond in the envelope's
    /// band).
    pub fn envelope_delay_s(&self) -> f64 {
        self.envelope.group_delay_s(1.0, self.settings.rate_hz)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn settings(maximum: f64) -> EmgProcessing {
        EmgProcessing {
            rate_hz: 1200.0,
            high_pass_hz: 20.0,
            low_pass_hz: 450.0,
            envelope_hz: 6.0,
            channels: 2,
            maximum_v: [maximum; MAX_EMG_CHANNELS],
        }
    }

    /// A 100 Hz burst of amplitude `a` on a 0.3 V offset, channel 0; channel 1 absent.
    fn sample(k: u64, a: f64) -> EmgSample {
        let t = k as f64 / 1200.0;
        let mut signal_v = [0.0; MAX_EMG_CHANNELS];
        signal_v[0] = 0.3 + a * (2.0 * std::f64::consts::PI * 100.0 * t).sin();
        EmgSample {
            t_ns: (t * 1e9) as u64,
            signal_v,
            valid: 1,
        }
    }

    #[test]
    fn a_steady_burst_gives_its_mean_rectified_amplitude() {
        let mut p = EmgProcessor::new(settings(0.0));
        for k in 0..2400 {
            p.push(&sample(k, 0.5));
        }
        // The mean of |sin| is 2/π; the offset is gone.
        let envelope = p.channels[0].envelope_v;
        assert!(
            (envelope - 0.5 * 2.0 / std::f64::consts::PI).abs() < 0.01,
            "{envelope}"
        );
        let a = p.activations_at(2_000_000_000, 10_000_000);
        assert_eq!(a.valid, 1, "channel 1 was never given");
        assert!(
            a.activation[0] > 0.95 && a.activation[0] <= 1.0,
            "{:?}",
            a.activation
        );
    }

    #[test]
    fn a_given_maximum_normalises_and_silence_decays() {
        let mut p = EmgProcessor::new(settings(0.636));
        for k in 0..2400 {
            p.push(&sample(k, 0.5));
        }
        let a = p.activations_at(2_000_000_000, 10_000_000).activation[0];
        assert!((a - 0.5).abs() < 0.02, "{a}");
        for k in 2400..3600 {
            p.push(&sample(k, 0.0));
        }
        let a = p.activations_at(3_000_000_000, 10_000_000).activation[0];
        assert!(a < 0.01, "{a}");
        // Stale: no sample within 10 ms.
        assert_eq!(p.activations_at(4_000_000_000, 10_000_000).valid, 0);
    }

    #[test]
    fn a_non_finite_sample_invalidates_its_channel_until_a_finite_one() {
        let mut p = EmgProcessor::new(settings(0.0));
        p.push(&sample(0, 0.5));
        let mut bad = sample(1, 0.5);
        bad.signal_v[0] = f64::NAN;
        p.push(&bad);
        assert_eq!(p.activations_at(bad.t_ns, 1_000_000).valid, 0);
        p.push(&sample(2, 0.5));
        assert_eq!(p.activations_at(sample(2, 0.5).t_ns, 1_000_000).valid, 1);
        assert!(p.envelope_delay_s() > 0.02 && p.envelope_delay_s() < 0.06);
    }
}
