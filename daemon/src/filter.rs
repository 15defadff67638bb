//! Causal low-pass conditioning: 2nd-order Butterworth biquads and the sample-rate
//! estimate they are designed for.
//!
//! Owns filter design (bilinear transform with frequency pre-warping), the per-sample
//! update, and the group delay the filter costs, which genud reports so nobody mistakes a
//! filtered signal's timing. Assumes uniform sampling near the design rate; the rate
//! estimate, taken from the stream's time stamps per frame of seq (so lost frames are no
//! change of rate), redesigns the filter when the real rate drifts more than 5 % from it. A
//! redesign carries each channel's output over, and [`BiquadCoefficients::settling_samples`]
//! says how long a disturbance of the filter's input history (a restart, a lost frame, a
//! redesign) still shows in its output.

use core::f64::consts::{PI, SQRT_2};

/// What is left of a disturbance once a filter has settled, as a fraction of its size.
pub const SETTLED_FRACTION: f64 = 0.01;

/// The highest cutoff, as a fraction of the sample rate, that is designed as a filter; from
/// here up the conditioning passes the signal unfiltered.
pub const MAX_CUTOFF_RATIO: f64 = 0.45;

/// Coefficients of a normalised biquad (a0 = 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BiquadCoefficients {
    /// Feed-forward b0, b1, b2.
    pub b: [f64; 3],
    /// Feedback a1, a2.
    pub a: [f64; 2],
}

impl BiquadCoefficients {
    /// A 2nd-order Butterworth low-pass at `cutoff_hz` for `sample_rate_hz`.
    ///
    /// Bilinear transform of H(s) = ωc² / (s² + √2·ωc·s + ωc²) with K = tan(π·fc/fs), so the
    /// −3 dB point lands exactly on `cutoff_hz` (pre-warping).
    pub fn butterworth_lowpass(cutoff_hz: f64, sample_rate_hz: f64) -> Self {
        // Keep the design defined for any input: clamp below Nyquist.
        let ratio = (cutoff_hz / sample_rate_hz).clamp(1e-6, 0.49);
        let k = (PI * ratio).tan();
        let k2 = k * k;
        let norm = 1.0 / (1.0 + SQRT_2 * k + k2);
        let b0 = k2 * norm;
        BiquadCoefficients {
            b: [b0, 2.0 * b0, b0],
            a: [2.0 * (k2 - 1.0) * norm, (1.0 - SQRT_2 * k + k2) * norm],
        }
    }

    /// A 2nd-order Butterworth high-pass at `cutoff_hz` for `sample_rate_hz`: the bilinear
    /// transform of H(s) = s² / (s² + √2·ωc·s + ωc²), pre-warped as the low-pass is, so the
    /// two share their poles (a) and differ in their zeros (b: a double zero at z = 1).
    pub fn butterworth_highpass(cutoff_hz: f64, sample_rate_hz: f64) -> Self {
        let low = Self::butterworth_lowpass(cutoff_hz, sample_rate_hz);
        let ratio = (cutoff_hz / sample_rate_hz).clamp(1e-6, 0.49);
        let k = (PI * ratio).tan();
        let norm = 1.0 / (1.0 + SQRT_2 * k + k * k);
        BiquadCoefficients {
            b: [norm, -2.0 * norm, norm],
            a: low.a,
        }
    }

    /// The gain at 0 Hz, (b0 + b1 + b2) / (1 + a1 + a2).
    pub fn dc_gain(&self) -> f64 {
        (self.b[0] + self.b[1] + self.b[2]) / (1.0 + self.a[0] + self.a[1])
    }

    /// The conditioning low-pass for a configured cutoff: the Butterworth at `cutoff_hz`;
    /// no filter at all for a cutoff of 0 (input already filtered upstream, or an offline
    /// reference filtered before it reaches the pipeline), or for a cutoff at or above
    /// [`MAX_CUTOFF_RATIO`] of the rate. Such a cutoff passes everything a signal at that
    /// rate can hold; a Butterworth pressed against Nyquist instead has poles near z = −1,
    /// which ring at Nyquist after every transient (pole radius 0.96 at 0.49 of the rate).
    pub fn lowpass_or_identity(cutoff_hz: f64, sample_rate_hz: f64) -> Self {
        if cutoff_hz == 0.0 || cutoff_hz >= MAX_CUTOFF_RATIO * sample_rate_hz {
            Self::IDENTITY
        } else {
            Self::butterworth_lowpass(cutoff_hz, sample_rate_hz)
        }
    }

    /// Passes the input through unchanged.
    pub const IDENTITY: BiquadCoefficients = BiquadCoefficients {
        b: [1.0, 0.0, 0.0],
        a: [0.0, 0.0],
    };

    /// Samples after which a disturbance of the state (a restart primed on one sample, a lost
    /// input, a redesign) stays within [`SETTLED_FRACTION`] of its size: the response of a
    /// filter primed at 1 to an input of 0, followed until the slowest pole's envelope is far
    /// below the fraction. 0 for the identity; 35 samples for 30 Hz at 1 kHz.
    pub fn settling_samples(&self) -> u32 {
        let envelope = self.envelope_samples();
        if envelope == 0 {
            return 0;
        }
        let mut f = Biquad::default();
        f.reset_to(self, 1.0);
        let mut settled_from = 0;
        // The envelope bounds the response but for the pair's phase factor: 3 times its
        // length is far past the last excursion.
        for n in 0..envelope.saturating_mul(3) {
            if f.step(self, 0.0).abs() > SETTLED_FRACTION {
                settled_from = n + 1;
            }
        }
        settled_from
    }

    /// Samples until the slowest pole's envelope r^n falls to [`SETTLED_FRACTION`].
    fn envelope_samples(&self) -> u32 {
        let [a1, a2] = self.a;
        let discriminant = a1 * a1 - 4.0 * a2;
        // Poles of z² + a1·z + a2: a complex pair has radius √a2; real ones their larger |z|.
        let radius = if discriminant < 0.0 {
            a2.sqrt()
        } else {
            let root = discriminant.sqrt();
            ((-a1 + root) / 2.0).abs().max(((-a1 - root) / 2.0).abs())
        };
        if radius <= 0.0 {
            return 0;
        }
        if radius >= 1.0 {
            // Not stable: never settles (no design here produces one). Bounded, so the
            // caller's search ends.
            return 1_000_000;
        }
        (SETTLED_FRACTION.ln() / radius.ln()).ceil() as u32
    }

    /// |H| at `freq_hz` for `sample_rate_hz`.
    pub fn magnitude(&self, freq_hz: f64, sample_rate_hz: f64) -> f64 {
        let w = 2.0 * PI * freq_hz / sample_rate_hz;
        let (num, _) = self.poly(&[self.b[0], self.b[1], self.b[2]], w);
        let (den, _) = self.poly(&[1.0, self.a[0], self.a[1]], w);
        num.norm() / den.norm()
    }

    /// Group delay at `freq_hz`, s: τ = −dφ/dω, from the exact identity
    /// τ = Re(Σ k·c_k·e^{−jkω} / Σ c_k·e^{−jkω}) for numerator minus denominator.
    pub fn group_delay_s(&self, freq_hz: f64, sample_rate_hz: f64) -> f64 {
        let w = 2.0 * PI * freq_hz / sample_rate_hz;
        let (nb, nkb) = self.poly(&[self.b[0], self.b[1], self.b[2]], w);
        let (na, nka) = self.poly(&[1.0, self.a[0], self.a[1]], w);
        let samples = nkb.div(nb).re - nka.div(na).re;
        samples / sample_rate_hz
    }

    /// Σ c_k e^{−jkω} and Σ k c_k e^{−jkω}.
    fn poly(&self, c: &[f64; 3], w: f64) -> (Complex, Complex) {
        let mut sum = Complex { re: 0.0, im: 0.0 };
        let mut ksum = Complex { re: 0.0, im: 0.0 };
        for (k, ck) in c.iter().enumerate() {
            let angle = -(k as f64) * w;
            let term = Complex {
                re: ck * angle.cos(),
                im: ck * angle.sin(),
            };
            sum = sum.add(term);
            ksum = ksum.add(term.scale(k as f64));
        }
        (sum, ksum)
    }
}

#[derive(Debug, Clone, Copy)]
struct Complex {
    re: f64,
    im: f64,
}

impl Complex {
    fn add(self, o: Complex) -> Complex {
        Complex {
            re: self.re + o.re,
            im: self.im + o.im,
        }
    }
    fn scale(self, s: f64) -> Complex {
        Complex {
            re: self.re * s,
            im: self.im * s,
        }
    }
    fn norm(self) -> f64 {
        self.re.hypot(self.im)
    }
    fn div(self, o: Complex) -> Complex {
        let d = o.re * o.re + o.im * o.im;
        Complex {
            re: (self.re * o.re + self.im * o.im) / d,
            im: (self.im * o.re - self.re * o.im) / d,
        }
    }
}

/// One channel's filter state (direct form II transposed: two state values, good numerics).
#[derive(Debug, Clone, Copy, Default)]
pub struct Biquad {
    s1: f64,
    s2: f64,
    /// The last output, which a redesign carries over.
    y: f64,
    primed: bool,
}

impl Biquad {
    /// Filters one sample. The first sample primes the state at steady state, so a signal
    /// that starts away from zero does not ring.
    #[inline]
    pub fn step(&mut self, c: &BiquadCoefficients, x: f64) -> f64 {
        if !self.primed {
            self.reset_to(c, x);
        }
        let y = c.b[0] * x + self.s1;
        self.s1 = c.b[1] * x - c.a[0] * y + self.s2;
        self.s2 = c.b[2] * x - c.a[1] * y;
        self.y = y;
        y
    }

    /// Sets the state as if `x` had been the input forever, for a filter of any DC gain (a
    /// high-pass then outputs 0). [`Biquad::reset_to`] is this for the unit-gain low-pass.
    #[inline]
    pub fn reset_steady(&mut self, c: &BiquadCoefficients, x: f64) {
        let y = c.dc_gain() * x;
        self.s2 = c.b[2] * x - c.a[1] * y;
        self.s1 = c.b[1] * x - c.a[0] * y + self.s2;
        self.primed = true;
    }

    /// Sets the state as if `x` had been the input forever (output = x, DC gain 1).
    #[inline]
    pub fn reset_to(&mut self, c: &BiquadCoefficients, x: f64) {
        self.s2 = (c.b[2] - c.a[1]) * x;
        self.s1 = (c.b[1] - c.a[0]) * x + self.s2;
        self.y = x;
        self.primed = true;
    }
}

/// A bank of `N` channels sharing one design.
#[derive(Debug, Clone, Copy)]
pub struct FilterBank<const N: usize> {
    coefficients: BiquadCoefficients,
    channels: [Biquad; N],
}

impl<const N: usize> FilterBank<N> {
    /// A bank with the given design.
    pub fn new(coefficients: BiquadCoefficients) -> Self {
        FilterBank {
            coefficients,
            channels: [Biquad::default(); N],
        }
    }

    /// Replaces the design. Each primed channel restarts at steady state on its last output:
    /// one design's state means nothing to another (the identity's is all zeros, so a
    /// Butterworth taking it over started from 0 N mid-stance).
    pub fn set_coefficients(&mut self, coefficients: BiquadCoefficients) {
        self.coefficients = coefficients;
        for ch in self.channels.iter_mut().filter(|ch| ch.primed) {
            let y = ch.y;
            ch.reset_to(&coefficients, y);
        }
    }

    /// The design in use.
    pub fn coefficients(&self) -> &BiquadCoefficients {
        &self.coefficients
    }

    /// Filters all channels in place.
    #[inline]
    pub fn step(&mut self, values: &mut [f64; N]) {
        for (ch, v) in self.channels.iter_mut().zip(values.iter_mut()) {
            *v = ch.step(&self.coefficients, *v);
        }
    }

    /// Filters channel `i` alone.
    #[inline]
    pub fn step_channel(&mut self, i: usize, x: f64) -> f64 {
        self.channels[i].step(&self.coefficients, x)
    }

    /// Restarts channel `i` at steady state `x`.
    #[inline]
    pub fn reset_channel(&mut self, i: usize, x: f64) {
        self.channels[i].reset_to(&self.coefficients, x);
    }
}

/// Estimates a stream's sample rate from its timestamps and says when a filter designed for
/// an older estimate should be redesigned.
///
/// Each interval is divided by the frames of seq it spans, so frames lost on the way are no
/// sample of a slower rate: before, an interval under 4 periods was taken whole, and a lossy
/// link drove the estimate down and the filter towards pass-through.
#[derive(Debug, Clone, Copy)]
pub struct RateEstimate {
    fixed_hz: Option<f64>,
    mean_dt_s: f64,
    /// The last frame observed: (seq, t_ns).
    last: Option<(u64, u64)>,
    samples: u32,
    designed_hz: f64,
}

/// Relative drift between the estimate and the current design that triggers a redesign.
const REDESIGN_TOLERANCE: f64 = 0.05;

impl RateEstimate {
    /// `configured_hz` > 0 fixes the rate; 0 estimates it, starting from `initial_hz`.
    pub fn new(configured_hz: f64, initial_hz: f64) -> Self {
        let fixed = (configured_hz > 0.0).then_some(configured_hz);
        let start = fixed.unwrap_or(initial_hz);
        RateEstimate {
            fixed_hz: fixed,
            mean_dt_s: 1.0 / start,
            last: None,
            samples: 0,
            designed_hz: start,
        }
    }

    /// The rate the current filter design assumes, Hz.
    pub fn designed_hz(&self) -> f64 {
        self.designed_hz
    }

    /// Current estimate, Hz.
    pub fn estimate_hz(&self) -> f64 {
        self.fixed_hz.unwrap_or(1.0 / self.mean_dt_s)
    }

    /// Forgets the stream's history at a restart: the new course may run at another rate, and
    /// the step from the old course's last frame is no sample of either.
    pub fn restart(&mut self) {
        self.last = None;
        self.samples = 0;
    }

    /// Feeds one frame of the stream's course, its `seq` and time stamp. Returns
    /// `Some(new_rate_hz)` when the filters should be redesigned for it.
    pub fn observe(&mut self, seq: u64, t_ns: u64) -> Option<f64> {
        let last = self.last.replace((seq, t_ns));
        if self.fixed_hz.is_some() {
            return None;
        }
        let dt_s = match last {
            Some((prev_seq, prev_t)) if seq > prev_seq && t_ns > prev_t => {
                (t_ns - prev_t) as f64 * 1e-9 / (seq - prev_seq) as f64
            }
            _ => return None,
        };
        self.samples = self.samples.saturating_add(1);
        // Cumulative mean while warming up, then an EMA over ~64 samples to follow drift.
        let weight = 1.0 / f64::from(self.samples.min(64));
        if self.samples == 1 {
            self.mean_dt_s = dt_s;
        } else {
            self.mean_dt_s += weight * (dt_s - self.mean_dt_s);
        }
        let estimate = 1.0 / self.mean_dt_s;
        if self.samples >= 8 && (estimate / self.designed_hz - 1.0).abs() > REDESIGN_TOLERANCE {
            self.designed_hz = estimate;
            return Some(estimate);
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cutoff_of_zero_or_near_nyquist_is_no_filter() {
        assert_eq!(
            BiquadCoefficients::lowpass_or_identity(0.0, 100.0),
            BiquadCoefficients::IDENTITY
        );
        // 35 Hz poses at 60 Hz (OpenSim's subject01): unfiltered, not a filter ringing at 30 Hz.
        assert_eq!(
            BiquadCoefficients::lowpass_or_identity(35.0, 60.0),
            BiquadCoefficients::IDENTITY
        );
        assert_eq!(
            BiquadCoefficients::lowpass_or_identity(35.0, 100.0),
            BiquadCoefficients::butterworth_lowpass(35.0, 100.0)
        );
    }

    #[test]
    fn minus_three_db_at_cutoff() {
        for (fc, fs) in [(30.0, 1000.0), (15.0, 100.0), (6.0, 60.0), (30.0, 600.0)] {
            let c = BiquadCoefficients::butterworth_lowpass(fc, fs);
            let db = 20.0 * c.magnitude(fc, fs).log10();
            assert!((db + 3.0103).abs() < 1e-6, "fc={fc} fs={fs}: {db} dB");
            assert!((c.magnitude(0.0, fs) - 1.0).abs() < 1e-12);
            // Two poles: -40 dB/decade well above the cutoff.
            assert!(c.magnitude(4.0 * fc, fs) < 0.07);
        }
    }

    #[test]
    fn group_delay_matches_the_analog_prototype() {
        // Analog 2nd-order Butterworth: τ(0) = √2 / ωc. At 30 Hz that is 7.50 ms; at 6 Hz 37.5 ms,
        // the cost of the heavy filtering common in the field.
        for (fc, fs) in [(30.0, 1000.0), (15.0, 200.0), (6.0, 1000.0)] {
            let c = BiquadCoefficients::butterworth_lowpass(fc, fs);
            let analog = SQRT_2 / (2.0 * PI * fc);
            let digital = c.group_delay_s(0.0, fs);
            assert!(
                (digital / analog - 1.0).abs() < 0.03,
                "fc={fc} fs={fs}: {digital} vs {analog}"
            );
        }
        let c = BiquadCoefficients::butterworth_lowpass(30.0, 1000.0);
        assert!((c.group_delay_s(0.0, 1000.0) * 1e3 - 7.5).abs() < 0.2);
        // Near Nyquist the bilinear warp shortens it: 15 Hz at 100 Hz costs 13.9 ms, not 15.
        let c = BiquadCoefficients::butterworth_lowpass(15.0, 100.0);
        assert!((c.group_delay_s(0.0, 100.0) * 1e3 - 13.88).abs() < 0.05);
    }

    #[test]
    fn measured_delay_of_a_slow_ramp_equals_the_group_delay() {
        // A ramp through a DC-unity filter lags by exactly the DC group delay in steady state.
        let fs = 1000.0;
        let c = BiquadCoefficients::butterworth_lowpass(30.0, fs);
        let mut f = Biquad::default();
        let mut y = 0.0;
        let n = 2000;
        for i in 0..n {
            y = f.step(&c, i as f64 / fs);
        }
        let lag_s = (n - 1) as f64 / fs - y;
        assert!((lag_s - c.group_delay_s(0.0, fs)).abs() < 1e-5, "{lag_s}");
    }

    #[test]
    fn primed_filter_holds_a_constant() {
        let c = BiquadCoefficients::butterworth_lowpass(15.0, 100.0);
        let mut f = Biquad::default();
        for _ in 0..10 {
            assert!((f.step(&c, 812.5) - 812.5).abs() < 1e-9);
        }
    }

    #[test]
    fn rate_estimate_converges_and_redesigns() {
        let mut r = RateEstimate::new(0.0, 1000.0);
        let mut redesigned = None;
        for i in 0..200u64 {
            if let Some(hz) = r.observe(i, i * 1_666_667) {
                redesigned = Some(hz);
            }
        }
        let hz = redesigned.unwrap_or(0.0);
        assert!((hz - 600.0).abs() < 5.0, "{hz}");
        assert!((r.estimate_hz() - 600.0).abs() < 1.0);
        let mut fixed = RateEstimate::new(1000.0, 1000.0);
        assert!((0..100u64).all(|i| fixed.observe(i, i * 1_666_667).is_none()));
    }

    #[test]
    fn lost_frames_are_no_change_of_rate() {
        // A lossy link: two frames of every three lost, then a storm of single losses.
        let mut r = RateEstimate::new(0.0, 1000.0);
        let seqs = (0..600u64)
            .filter(|s| s % 3 == 0)
            .chain((600..2000).step_by(2));
        for seq in seqs {
            assert_eq!(r.observe(seq, seq * 1_000_000), None, "seq {seq}");
        }
        assert!(
            (r.estimate_hz() - 1000.0).abs() < 1e-6,
            "{}",
            r.estimate_hz()
        );
    }

    #[test]
    fn a_redesign_carries_the_output_over() {
        // Pass-through first, as a filter pushed there would be, then the real design: the
        // output stays where it was instead of starting from the identity's zero state.
        let mut bank = FilterBank::<1>::new(BiquadCoefficients::IDENTITY);
        for _ in 0..10 {
            bank.step(&mut [596.0]);
        }
        bank.set_coefficients(BiquadCoefficients::butterworth_lowpass(30.0, 1000.0));
        let mut v = [596.0];
        bank.step(&mut v);
        assert!((v[0] - 596.0).abs() < 1e-9, "{}", v[0]);
    }

    #[test]
    fn settling_follows_the_slowest_pole() {
        assert_eq!(BiquadCoefficients::IDENTITY.settling_samples(), 0);
        let c = BiquadCoefficients::butterworth_lowpass(30.0, 1000.0);
        let n = c.settling_samples() as usize;
        assert_eq!(n, 35);
        // A disturbance of the state (primed at 100 while the input is 0) is out of 1 % of
        // its size until then, and within it ever after.
        let mut f = Biquad::default();
        f.reset_to(&c, 100.0);
        let errors: Vec<f64> = (0..400).map(|_| f.step(&c, 0.0)).collect();
        assert!(errors[n - 1].abs() > 1.0, "{errors:?}");
        assert!(errors[n..].iter().all(|e| e.abs() <= 1.0), "{errors:?}");
    }
}
