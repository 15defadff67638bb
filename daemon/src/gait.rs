//! Gait events and per-step summaries (docs/signals.md).
//!
//! Owns stance detection (two thresholds, so noise near one threshold cannot chatter) and
//! the per-stance accumulation of medial force, KAM and KFM into a [`StepEvent`] emitted at
//! toe-off. A stance counts only when its heel strike was seen: a leg that is already loaded
//! when genud starts (or after a gap) is ignored until its next swing. Fixed-capacity storage:
//! nothing here allocates after construction.

use genu_schemas::{FirstPeakEvent, Leg, StepEvent, flags};

/// Stance phase of a leg.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Not yet known: waiting to see the leg unloaded once.
    Unknown,
    /// Loaded since before we could see a heel strike; will not count.
    UncountedStance,
    /// Swing (unloaded).
    Swing,
    /// Stance that began with an observed heel strike.
    Stance,
}

/// What one sample did to the phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transition {
    /// No event.
    None,
    /// Heel strike at this sample.
    HeelStrike,
    /// Toe-off at this sample.
    ToeOff,
}

/// Two-threshold stance detector on a leg's vertical GRF.
#[derive(Debug, Clone, Copy)]
pub struct StanceDetector {
    on_n: f64,
    off_n: f64,
    phase: Phase,
}

impl StanceDetector {
    /// Stance starts above `on_n` and ends below `off_n` (`off_n` ≤ `on_n`).
    pub fn new(on_n: f64, off_n: f64) -> Self {
        StanceDetector {
            on_n,
            off_n: off_n.min(on_n),
            phase: Phase::Unknown,
        }
    }

    /// Current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// True in any loaded phase.
    pub fn in_stance(&self) -> bool {
        matches!(self.phase, Phase::Stance | Phase::UncountedStance)
    }

    /// Feeds one vertical force sample.
    pub fn update(&mut self, vertical_n: f64) -> Transition {
        let loaded = vertical_n > self.on_n;
        let unloaded = vertical_n < self.off_n;
        match self.phase {
            Phase::Unknown if unloaded => self.phase = Phase::Swing,
            Phase::Unknown if loaded => self.phase = Phase::UncountedStance,
            Phase::UncountedStance if unloaded => self.phase = Phase::Swing,
            Phase::Swing if loaded => {
                self.phase = Phase::Stance;
                return Transition::HeelStrike;
            }
            Phase::Stance if unloaded => {
                self.phase = Phase::Swing;
                return Transition::ToeOff;
            }
            _ => {}
        }
        Transition::None
    }

    /// Forgets everything: the leg's load is unknown (e.g. a loaded plate could not be
    /// assigned to a foot), so the next stance counts only after a swing is seen.
    pub fn forget(&mut self) {
        self.phase = Phase::Unknown;
    }

    /// Forgets the phase, e.g. after lost input: the next stance counts only after a swing.
    pub fn reset(&mut self) {
        self.phase = match self.phase {
            Phase::Stance | Phase::UncountedStance => Phase::UncountedStance,
            other => other,
        };
    }
}

/// One stance sample kept for the peak search.
#[derive(Debug, Clone, Copy, Default)]
struct TraceSample {
    t_ns: u64,
    medial_n: f64,
    total_n: f64,
    /// The frame (or, decimated, one of the frames it stands for) was solved by a fallback.
    fallback: bool,
}

/// How near a step's peak a fallback frame puts the peak in doubt, ns. A held solve's medial
/// force was measured against the unhurried one on the Vicon trial: within 20 ms of a peak it
/// was up to 8 % off (`tests/trials`, `a_held_solve…`), so such a step is not scored; farther
/// out a fallback frame moves no peak, and only its one frame's share of the impulse.
pub const FALLBACK_PEAK_WINDOW_NS: u64 = 20_000_000;

/// The first peak is confirmed once the medial force has fallen this far below its highest
/// value since heel strike: in walking the force falls from the first peak into the
/// mid-stance valley, and rises past it again only in the second half (docs/signals.md).
pub const FIRST_PEAK_DROP: f64 = 0.15;

/// A peak is confirmed no sooner than this after heel strike, ns.
pub const FIRST_PEAK_EARLIEST_NS: u64 = 80_000_000;

/// Only a peak at a vertical force of at least this share of body weight is confirmed. The
/// first peak of knee load comes with the weight-acceptance peak of the vertical force, above
/// body weight in walking; the heel-strike transient before it (at 0.3–0.6 BW on subject01)
/// can fall away by more than [`FIRST_PEAK_DROP`] before the load rises to the real peak.
pub const FIRST_PEAK_MIN_GRF_BW: f64 = 0.8;

/// Samples kept per stance before decimation. At 2 kHz this holds a 1 s stance exactly;
/// longer or faster stances are decimated by 2 (keeping each pair's larger value), which
/// keeps the peaks' values exact and their times to within the decimated period.
pub const TRACE_CAPACITY: usize = 2048;

/// Accumulates one stance into a [`StepEvent`].
#[derive(Debug, Clone)]
pub struct StepAccumulator {
    leg: Leg,
    step_index: u64,
    min_stance_ns: u64,
    active: bool,
    t_heel_strike_ns: u64,
    /// `TRACE_CAPACITY` samples, allocated once in `new` (48 kB per leg, off the stack).
    trace: Box<[TraceSample]>,
    len: usize,
    stride: u32,
    pending_pair: Option<TraceSample>,
    quality: u32,
    frames: u32,
    /// Frames whose solve fell back (`solver_fallback`), anywhere in the stance.
    fallback_frames: u32,
    peak_kam_nm: f64,
    peak_kfm_nm: f64,
    impulse_ns: f64,
    last: Option<TraceSample>,
    t_last_frame_ns: u64,
    /// The subject's body weight, N, stamped on every step.
    body_weight_n: f64,
    /// The highest usable medial sample so far, while the first peak is unconfirmed, with
    /// its vertical force, N.
    first_peak: Option<(TraceSample, f64)>,
    /// The highest total force so far, N.
    total_so_far_n: f64,
    /// The first peak is confirmed (and its event taken or pending).
    first_peak_confirmed: bool,
    /// A confirmed first peak not yet taken by [`StepAccumulator::take_first_peak`].
    first_peak_event: Option<FirstPeakEvent>,
}

/// A frame's contribution to the stance summary.
#[derive(Debug, Clone, Copy)]
pub struct StanceSample {
    /// Plate time, ns.
    pub t_ns: u64,
    /// Medial contact force, N.
    pub medial_n: f64,
    /// Total contact force, N.
    pub total_n: f64,
    /// KAM, N·m.
    pub kam_nm: f64,
    /// KFM, N·m.
    pub kfm_nm: f64,
    /// The leg's vertical ground reaction force, N.
    pub vertical_grf_n: f64,
    /// The frame's quality bits for this leg.
    pub quality: u32,
}

impl StepAccumulator {
    /// An idle accumulator for a subject of `body_weight_n`. Stances shorter than
    /// `min_stance_ns` are flagged `step_short`.
    pub fn new(leg: Leg, min_stance_ns: u64, body_weight_n: f64) -> Self {
        StepAccumulator {
            body_weight_n,
            leg,
            step_index: 0,
            min_stance_ns,
            active: false,
            t_heel_strike_ns: 0,
            trace: vec![TraceSample::default(); TRACE_CAPACITY].into_boxed_slice(),
            len: 0,
            stride: 1,
            pending_pair: None,
            quality: 0,
            frames: 0,
            fallback_frames: 0,
            peak_kam_nm: f64::NEG_INFINITY,
            peak_kfm_nm: f64::NEG_INFINITY,
            impulse_ns: 0.0,
            last: None,
            t_last_frame_ns: 0,
            first_peak: None,
            total_so_far_n: f64::NEG_INFINITY,
            first_peak_confirmed: false,
            first_peak_event: None,
        }
    }

    /// Numbers this leg's next step after `previous`'s last one: a new session's accumulator
    /// goes on counting where the old one stopped, so step indices stay unique per genud run.
    pub fn continue_numbering(&mut self, previous: &StepAccumulator) {
        self.step_index = previous.step_index;
    }

    /// Starts a stance at heel strike.
    pub fn heel_strike(&mut self, t_ns: u64) {
        self.active = true;
        self.t_heel_strike_ns = t_ns;
        self.len = 0;
        self.stride = 1;
        self.pending_pair = None;
        self.quality = 0;
        self.frames = 0;
        self.fallback_frames = 0;
        self.peak_kam_nm = f64::NEG_INFINITY;
        self.peak_kfm_nm = f64::NEG_INFINITY;
        self.impulse_ns = 0.0;
        self.last = None;
        self.t_last_frame_ns = t_ns;
        self.first_peak = None;
        self.total_so_far_n = f64::NEG_INFINITY;
        self.first_peak_confirmed = false;
        self.first_peak_event = None;
    }

    /// Abandons the current stance without emitting it: its heel strike turned out not to be
    /// one (a loaded plate nobody could be assigned to).
    pub fn abandon(&mut self) {
        self.active = false;
    }

    /// True while a stance is being accumulated.
    pub fn is_active(&self) -> bool {
        self.active
    }

    /// Adds one stance frame. Frames flagged stale or without kinematics are left out of the
    /// peaks and the impulse, and mark the step `step_had_stale`. A frame solved by a fallback
    /// is counted; it marks the step `solver_fallback` only if it lies near a peak
    /// ([`FALLBACK_PEAK_WINDOW_NS`]), which is known at toe-off.
    pub fn add(&mut self, s: StanceSample) {
        if !self.active {
            return;
        }
        self.t_last_frame_ns = s.t_ns;
        let fallback = s.quality & flags::SOLVER_FALLBACK != 0;
        self.fallback_frames += u32::from(fallback);
        self.quality |= s.quality & !(flags::NOT_CARRIED_TO_STEPS | flags::SOLVER_FALLBACK);
        if s.quality & flags::EXCLUDE_FROM_PEAKS != 0 {
            self.quality |= flags::STEP_HAD_STALE;
            self.last = None;
            return;
        }
        self.frames = self.frames.saturating_add(1);
        self.peak_kam_nm = self.peak_kam_nm.max(s.kam_nm);
        self.peak_kfm_nm = self.peak_kfm_nm.max(s.kfm_nm);
        let sample = TraceSample {
            t_ns: s.t_ns,
            medial_n: s.medial_n,
            total_n: s.total_n,
            fallback,
        };
        if let Some(prev) = self.last {
            // Trapezoid rule over consecutive usable frames.
            let dt_s = s.t_ns.saturating_sub(prev.t_ns) as f64 * 1e-9;
            self.impulse_ns += 0.5 * (prev.medial_n + s.medial_n) * dt_s;
        }
        self.last = Some(sample);
        self.push_trace(sample);
        self.watch_first_peak(sample, s.vertical_grf_n);
    }

    /// Follows the highest medial sample while the first peak is unconfirmed, and confirms
    /// it once the force has fallen [`FIRST_PEAK_DROP`] below it, if it came with a vertical
    /// force of [`FIRST_PEAK_MIN_GRF_BW`], at least [`FIRST_PEAK_EARLIEST_NS`] after heel
    /// strike and [`FALLBACK_PEAK_WINDOW_NS`] after the peak (so the peak's fallback window is
    /// complete).
    fn watch_first_peak(&mut self, s: TraceSample, vertical_grf_n: f64) {
        if self.first_peak_confirmed {
            return;
        }
        self.total_so_far_n = self.total_so_far_n.max(s.total_n);
        let (peak, peak_grf_n) = match self.first_peak {
            Some((p, g)) if p.medial_n >= s.medial_n => (p, g),
            _ => {
                self.first_peak = Some((s, vertical_grf_n));
                return;
            }
        };
        let fallen = s.medial_n <= (1.0 - FIRST_PEAK_DROP) * peak.medial_n;
        let late_enough = s.t_ns >= self.t_heel_strike_ns + FIRST_PEAK_EARLIEST_NS
            && s.t_ns >= peak.t_ns + FALLBACK_PEAK_WINDOW_NS;
        let loaded = peak_grf_n >= FIRST_PEAK_MIN_GRF_BW * self.body_weight_n;
        if fallen && late_enough && loaded && peak.medial_n > 0.0 {
            self.first_peak_confirmed = true;
            let mut quality = self.quality;
            if self.fallback_near(&[peak.t_ns]) {
                quality |= flags::SOLVER_FALLBACK;
            }
            self.first_peak_event = Some(FirstPeakEvent {
                leg: self.leg as u32,
                quality,
                step_index: self.step_index,
                t_heel_strike_ns: self.t_heel_strike_ns,
                t_peak1_ns: peak.t_ns,
                t_confirmed_ns: s.t_ns,
                peak1_medial_n: peak.medial_n,
                peak1_total_n: self.total_so_far_n,
                body_weight_n: self.body_weight_n,
            });
        }
    }

    /// The first peak confirmed since the last call, if any: at most one per stance.
    pub fn take_first_peak(&mut self) -> Option<FirstPeakEvent> {
        self.first_peak_event.take()
    }

    fn push_trace(&mut self, sample: TraceSample) {
        // With stride 2^k, each stored sample is the larger of 2^k raw samples.
        let sample = if self.stride > 1 {
            match self.pending_pair.take() {
                None => {
                    self.pending_pair = Some(sample);
                    return;
                }
                Some(p) => larger(p, sample),
            }
        } else {
            sample
        };
        if self.len == TRACE_CAPACITY {
            for i in 0..TRACE_CAPACITY / 2 {
                self.trace[i] = larger(self.trace[2 * i], self.trace[2 * i + 1]);
            }
            self.len = TRACE_CAPACITY / 2;
            self.stride *= 2;
            self.quality |= flags::STEP_DECIMATED;
        }
        self.trace[self.len] = sample;
        self.len += 1;
    }

    /// Ends the stance at toe-off and returns its summary, or `None` when no stance was
    /// being accumulated.
    pub fn toe_off(&mut self, t_ns: u64) -> Option<StepEvent> {
        self.finish(t_ns, 0)
    }

    /// Ends the stance at a discontinuity and returns what it had, flagged
    /// `step_interrupted`, or `None` when no stance was being accumulated. It ends at its
    /// last frame: the frame that found the discontinuity belongs to another course.
    pub fn interrupt(&mut self) -> Option<StepEvent> {
        self.finish(self.t_last_frame_ns, flags::STEP_INTERRUPTED)
    }

    /// The trace's samples with the largest medial force before and from `mid`, and the one
    /// with the largest total force before it (the first-peak total).
    fn peaks(&self, mid: u64) -> (TraceSample, TraceSample, TraceSample) {
        let none = TraceSample {
            t_ns: 0,
            medial_n: f64::NEG_INFINITY,
            total_n: f64::NEG_INFINITY,
            fallback: false,
        };
        let (mut p1, mut p2, mut p1_total) = (none, none, none);
        for s in &self.trace[..self.len] {
            let best = if s.t_ns < mid { &mut p1 } else { &mut p2 };
            if s.medial_n > best.medial_n {
                *best = *s;
            }
            if s.t_ns < mid && s.total_n > p1_total.total_n {
                p1_total = *s;
            }
        }
        (p1, p2, p1_total)
    }

    /// True when a fallback frame lies within [`FALLBACK_PEAK_WINDOW_NS`] of one of `peaks_ns`.
    fn fallback_near(&self, peaks_ns: &[u64]) -> bool {
        self.fallback_frames > 0
            && self.trace[..self.len].iter().any(|s| {
                s.fallback
                    && peaks_ns
                        .iter()
                        .any(|&p| s.t_ns.abs_diff(p) <= FALLBACK_PEAK_WINDOW_NS)
            })
    }

    fn finish(&mut self, t_ns: u64, step_quality: u32) -> Option<StepEvent> {
        if !self.active {
            return None;
        }
        self.active = false;
        if let Some(p) = self.pending_pair.take()
            && self.len < TRACE_CAPACITY
        {
            self.trace[self.len] = p;
            self.len += 1;
        }
        let duration = t_ns.saturating_sub(self.t_heel_strike_ns);
        let mid = self.t_heel_strike_ns + duration / 2;
        let (p1, p2, p1_total) = self.peaks(mid);
        let mut quality = self.quality | step_quality;
        if duration < self.min_stance_ns {
            quality |= flags::STEP_SHORT;
        }
        if self.fallback_near(&[p1.t_ns, p2.t_ns, p1_total.t_ns]) {
            quality |= flags::SOLVER_FALLBACK;
        }
        let finite_or_zero = |v: f64| if v.is_finite() { v } else { 0.0 };
        let event = StepEvent {
            leg: self.leg as u32,
            quality,
            step_index: self.step_index,
            t_heel_strike_ns: self.t_heel_strike_ns,
            t_toe_off_ns: t_ns,
            peak1_medial_n: finite_or_zero(p1.medial_n),
            t_peak1_ns: p1.t_ns,
            peak2_medial_n: finite_or_zero(p2.medial_n),
            t_peak2_ns: p2.t_ns,
            peak_kam_nm: finite_or_zero(self.peak_kam_nm),
            peak_kfm_nm: finite_or_zero(self.peak_kfm_nm),
            medial_impulse_ns: self.impulse_ns,
            peak1_total_n: finite_or_zero(p1_total.total_n),
            frames: self.frames,
            fallback_frames: self.fallback_frames,
            body_weight_n: self.body_weight_n,
        };
        self.step_index += 1;
        Some(event)
    }
}

/// The pair's sample with the larger medial force (its time is the medial peak's), carrying
/// the pair's larger total force, so decimation keeps both peaks' values exact, and marked
/// fallback if either frame was.
fn larger(a: TraceSample, b: TraceSample) -> TraceSample {
    let mut kept = if b.medial_n > a.medial_n { b } else { a };
    kept.total_n = a.total_n.max(b.total_n);
    kept.fallback = a.fallback || b.fallback;
    kept
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// A tiny deterministic noise source (SplitMix64) so the test needs no crate.
    struct Noise(u64);
    impl Noise {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        }
    }

    /// Double-hump vertical GRF over a 0.65 s stance in a 1.1 s cycle, 1 kHz, ±8 N noise.
    fn vertical(t_s: f64, noise: &mut Noise) -> f64 {
        let phase = (t_s % 1.1) / 0.65;
        let f = if phase < 1.0 {
            let p = std::f64::consts::PI * phase;
            800.0 * (p.sin() + 0.25 * (3.0 * p).sin())
        } else {
            0.0
        };
        f + 8.0 * noise.next()
    }

    #[test]
    fn events_on_noisy_synthetic_gait() {
        let mut det = StanceDetector::new(30.0, 20.0);
        let mut acc = StepAccumulator::new(Leg::Right, 150_000_000, 700.0);
        let mut noise = Noise(7);
        let mut strikes = Vec::new();
        let mut steps = Vec::new();
        // Start mid-stance: that first stance must not count.
        for i in 300..(300 + 5500) {
            let t_s = i as f64 * 1e-3;
            let t_ns = (t_s * 1e9) as u64;
            let f = vertical(t_s, &mut noise);
            match det.update(f) {
                Transition::HeelStrike => {
                    strikes.push(t_s);
                    acc.heel_strike(t_ns);
                }
                Transition::ToeOff => steps.push(acc.toe_off(t_ns).unwrap()),
                Transition::None => {}
            }
            if det.phase() == Phase::Stance {
                acc.add(StanceSample {
                    t_ns,
                    medial_n: f * 0.6,
                    total_n: f,
                    kam_nm: f * 0.04,
                    kfm_nm: 0.0,
                    vertical_grf_n: 0.0,
                    quality: 0,
                });
            }
        }
        // Cycles start at 1.1, 2.2, 3.3, 4.4, 5.5 s; stance ends at +0.65; the run ends at 5.8 s.
        assert_eq!(strikes.len(), 5, "{strikes:?}");
        for (k, t) in strikes.iter().enumerate() {
            let expected = 1.1 * (k as f64 + 1.0);
            assert!((t - expected).abs() < 0.02, "strike {k} at {t}");
        }
        assert_eq!(
            steps.len(),
            4,
            "the stance cut off at the end is not emitted"
        );
        for s in &steps {
            let dur_s = (s.t_toe_off_ns - s.t_heel_strike_ns) as f64 * 1e-9;
            assert!((dur_s - 0.65).abs() < 0.03, "{dur_s}");
            // sin(p) + 0.25 sin(3p) has two equal peaks, symmetric about mid-stance.
            let hump = (0..1000)
                .map(|k| {
                    let p = std::f64::consts::PI * k as f64 / 1000.0;
                    p.sin() + 0.25 * (3.0 * p).sin()
                })
                .fold(0.0, f64::max);
            let peak = 0.6 * 800.0 * hump;
            assert!((s.peak1_medial_n - peak).abs() < 8.0, "{s:?}");
            assert!((s.peak2_medial_n - peak).abs() < 8.0);
            // Total force here is the vertical force itself.
            assert!((s.peak1_total_n - 800.0 * hump).abs() < 13.0, "{s:?}");
            let t1 = (s.t_peak1_ns - s.t_heel_strike_ns) as f64 * 1e-9 / 0.65;
            assert!(t1 < 0.5 && t1 > 0.1, "{t1}");
            assert_eq!(s.quality, 0);
            // ∫ 0.6·800·(sin + 0.25 sin 3p) dt = 0.6·800·0.65/π·(2 + 0.25·2/3).
            let impulse = 0.6 * 800.0 * 0.65 / std::f64::consts::PI * (2.0 + 0.5 / 3.0);
            assert!((s.medial_impulse_ns - impulse).abs() / impulse < 0.02);
        }
        assert_eq!(steps[3].step_index, 3);
    }

    #[test]
    fn stale_frames_are_left_out_and_flagged() {
        let mut acc = StepAccumulator::new(Leg::Left, 0, 700.0);
        acc.heel_strike(0);
        for i in 0..100u64 {
            let q = if i == 50 { flags::STALE_KINEMATICS } else { 0 };
            let medial = if i == 50 { 1e6 } else { i as f64 };
            acc.add(StanceSample {
                t_ns: i * 1_000_000,
                medial_n: medial,
                total_n: 0.0,
                kam_nm: 0.0,
                kfm_nm: 0.0,
                vertical_grf_n: 0.0,
                quality: q,
            });
        }
        let s = acc.toe_off(100_000_000).unwrap();
        assert!(s.peak1_medial_n < 1e5);
        assert_ne!(s.quality & flags::STEP_HAD_STALE, 0);
        assert_ne!(s.quality & flags::STALE_KINEMATICS, 0);
        assert_eq!(s.frames, 99);
    }

    #[test]
    fn frame_bits_about_the_frame_alone_do_not_mark_the_step() {
        let mut acc = StepAccumulator::new(Leg::Right, 0, 700.0);
        acc.heel_strike(0);
        for i in 0..100u64 {
            let q = match i {
                10 => flags::ENVELOPE_APPROXIMATE | flags::NO_PLATE,
                20 => flags::RESERVES_USED,
                _ => 0,
            };
            acc.add(StanceSample {
                t_ns: i * 1_000_000,
                medial_n: i as f64,
                total_n: 0.0,
                kam_nm: 0.0,
                kfm_nm: 0.0,
                vertical_grf_n: 0.0,
                quality: q,
            });
        }
        let s = acc.toe_off(100_000_000).unwrap();
        assert_eq!(s.quality, flags::RESERVES_USED);
    }

    /// A stance frame at `ms` with a total force of 1.5 × `medial_n`.
    fn sample_at(ms: u64, medial_n: f64, vertical_grf_n: f64, quality: u32) -> StanceSample {
        StanceSample {
            t_ns: ms * 1_000_000,
            medial_n,
            total_n: 1.5 * medial_n,
            kam_nm: 0.0,
            kfm_nm: 0.0,
            vertical_grf_n,
            quality,
        }
    }

    /// A 600-ms double-hump stance at 1 kHz (peaks at 150 and 450 ms) whose frames in
    /// `fallback_ms` were solved by a fallback.
    fn stance_with_fallbacks(fallback_ms: &[u64]) -> StepEvent {
        let mut acc = StepAccumulator::new(Leg::Right, 0, 700.0);
        acc.heel_strike(0);
        for ms in 0..600u64 {
            let hump = |c: f64| 1000.0 * (-((ms as f64 - c) / 60.0).powi(2)).exp();
            let medial_n = hump(150.0) + 0.9 * hump(450.0);
            let quality = if fallback_ms.contains(&ms) {
                flags::SOLVER_FALLBACK
            } else {
                0
            };
            acc.add(sample_at(ms, medial_n, 0.0, quality));
        }
        acc.toe_off(600_000_000).unwrap()
    }

    #[test]
    fn fallback_frames_away_from_the_peaks_leave_the_step_scored_and_counted() {
        let s = stance_with_fallbacks(&[5, 300, 301, 590]);
        assert_eq!(s.quality & flags::SOLVER_FALLBACK, 0);
        assert_eq!(s.fallback_frames, 4);
        assert_eq!(stance_with_fallbacks(&[]).fallback_frames, 0);
    }

    #[test]
    fn a_fallback_frame_near_a_peak_marks_the_step() {
        for ms in [150, 131, 169, 450, 470] {
            let s = stance_with_fallbacks(&[ms]);
            assert_ne!(s.quality & flags::SOLVER_FALLBACK, 0, "fallback at {ms} ms");
            assert_eq!(s.fallback_frames, 1);
        }
        let s = stance_with_fallbacks(&[125, 175, 425, 475]);
        assert_eq!(
            s.quality & flags::SOLVER_FALLBACK,
            0,
            "just outside the windows"
        );
    }

    #[test]
    fn decimation_keeps_a_fallback_frame_near_a_peak() {
        // 3000 frames at 5 kHz outgrow the trace: pairs are merged, and a merged sample
        // stands for a fallback if either frame was one.
        let mut acc = StepAccumulator::new(Leg::Right, 0, 700.0);
        acc.heel_strike(0);
        for i in 0..3000u64 {
            let t_ns = i * 200_000;
            let ms = t_ns as f64 * 1e-6;
            let medial_n = 1000.0 * (-((ms - 150.0) / 60.0).powi(2)).exp();
            acc.add(StanceSample {
                t_ns,
                medial_n,
                total_n: medial_n,
                kam_nm: 0.0,
                kfm_nm: 0.0,
                vertical_grf_n: 0.0,
                quality: if i == 751 { flags::SOLVER_FALLBACK } else { 0 },
            });
        }
        let s = acc.toe_off(600_000_000).unwrap();
        assert_ne!(s.quality & flags::STEP_DECIMATED, 0);
        assert_ne!(s.quality & flags::SOLVER_FALLBACK, 0);
    }

    #[test]
    fn the_first_peak_is_confirmed_while_the_foot_is_down_and_a_transient_is_not() {
        // A heel-strike transient (300 N at 15 ms, vertical force 0.4 BW) falls away before
        // the first peak (1000 N at 150 ms, 1.1 BW): only the peak is confirmed, once the force
        // is 15 % below it, and the event carries the step index the StepEvent gets.
        let mut acc = StepAccumulator::new(Leg::Right, 0, 700.0);
        acc.heel_strike(0);
        let mut events = Vec::new();
        for ms in 0..600u64 {
            let t = ms as f64;
            let hump = |c: f64, w: f64| (-((t - c) / w).powi(2)).exp();
            let medial_n = 300.0 * hump(15.0, 8.0) + 1000.0 * hump(150.0, 60.0);
            let vertical_grf_n = 700.0 * (0.4 * hump(15.0, 8.0) + 1.1 * hump(150.0, 60.0));
            acc.add(sample_at(ms, medial_n, vertical_grf_n, 0));
            events.extend(acc.take_first_peak().map(|e| (ms, e)));
        }
        let step = acc.toe_off(600_000_000).unwrap();
        assert_eq!(events.len(), 1, "{events:?}");
        let (ms, e) = events[0];
        assert_eq!(e.t_peak1_ns, 150_000_000);
        assert_eq!(e.peak1_medial_n, step.peak1_medial_n);
        assert_eq!(e.step_index, step.step_index);
        assert_eq!(e.t_confirmed_ns, ms * 1_000_000);
        assert!((170..250).contains(&ms), "confirmed at {ms} ms");
    }

    #[test]
    fn long_stance_decimates_but_keeps_peak_values() {
        let mut acc = StepAccumulator::new(Leg::Right, 0, 700.0);
        acc.heel_strike(0);
        let n = 5 * TRACE_CAPACITY as u64;
        for i in 0..n {
            let x = i as f64 / n as f64;
            let medial = if x < 0.5 { 100.0 + x } else { 50.0 + (1.0 - x) };
            acc.add(StanceSample {
                t_ns: i * 100_000,
                medial_n: if i == n / 5 { 999.0 } else { medial },
                total_n: 0.0,
                kam_nm: 0.0,
                kfm_nm: 0.0,
                vertical_grf_n: 0.0,
                quality: 0,
            });
        }
        let s = acc.toe_off(n * 100_000).unwrap();
        assert_eq!(s.peak1_medial_n, 999.0);
        assert_eq!(s.t_peak1_ns, (n / 5) * 100_000);
        assert_ne!(s.quality & flags::STEP_DECIMATED, 0);
    }

    #[test]
    fn short_blips_are_flagged() {
        let mut acc = StepAccumulator::new(Leg::Right, 150_000_000, 700.0);
        acc.heel_strike(1_000);
        let s = acc.toe_off(5_000_000).unwrap();
        assert_ne!(s.quality & flags::STEP_SHORT, 0);
        assert!(acc.toe_off(6_000_000).is_none());
    }

    #[test]
    fn an_interrupted_stance_ends_at_its_last_frame_and_says_so() {
        let mut acc = StepAccumulator::new(Leg::Left, 150_000_000, 700.0);
        assert!(acc.interrupt().is_none(), "no stance, nothing to publish");
        acc.heel_strike(1_000_000_000);
        for i in 0..300u64 {
            acc.add(StanceSample {
                t_ns: 1_000_000_000 + i * 1_000_000,
                medial_n: 1000.0 + i as f64,
                total_n: 0.0,
                kam_nm: 30.0,
                kfm_nm: 10.0,
                vertical_grf_n: 0.0,
                quality: 0,
            });
        }
        let step = acc.interrupt().unwrap();
        assert_eq!(step.quality, flags::STEP_INTERRUPTED);
        assert_eq!(step.t_toe_off_ns, 1_299_000_000);
        assert_eq!(step.frames, 300);
        assert!(!acc.is_active());
        // Nothing of it is carried into the next stance.
        acc.heel_strike(2_000_000_000);
        let next = acc.toe_off(2_600_000_000).unwrap();
        assert_eq!(next.quality, 0);
        assert_eq!(next.frames, 0);
        assert_eq!(next.step_index, step.step_index + 1);
    }
}
