//! What live conditioning costs a recorded trial's step peaks: the live pipeline's output
//! against an offline, zero-lag reference of the same recording.
//!
//! The reference is how a trial is processed offline (OpenSim's tools, a lab's own
//! pipeline): each stream low-passed forwards and then backwards, so without lag, at
//! [`REFERENCE_GRF_CUTOFF_HZ`] and [`REFERENCE_POSE_CUTOFF_HZ`] (genu's conditioning
//! bandwidth before it was tuned for delay), then run through the same pipeline with its
//! own filters off. The live output differs from it in three ways: the filters' lag; any
//! mismatch between the two paths' lags (a pose that lags the force puts the force at the
//! wrong lever arm, which moves the peaks); and noise the live filters let through. Peak
//! values show the last two; the lag that best aligns the two medial-force curves shows
//! the first, and the residual at that lag what is left of the other two.
//!
//! Owns the zero-lag filter and the comparison. Pure: samples in, figures out.

use genu_daemon::config::Config;
use genu_daemon::filter::{Biquad, BiquadCoefficients};
use genu_daemon::muscles::MuscleModel;
use genu_daemon::pipeline::PipelineError;
use genu_schemas::{ForcePlateFrame, KinematicsFrame, KneeLoadFrame, MAX_PLATES, SEGMENT_COUNT};
use genu_schemas::{Leg, StepEvent};

use crate::feedback::scoring::Exclusion;
use crate::formats::stream::TrialSample;
use crate::offline::analysis;

/// The reference's force, COP and free-moment cutoff, Hz.
pub const REFERENCE_GRF_CUTOFF_HZ: f64 = 30.0;
/// The reference's segment-pose cutoff, Hz.
pub const REFERENCE_POSE_CUTOFF_HZ: f64 = 15.0;
/// Two passes of a 2nd-order Butterworth put the −3 dB point at this fraction of one pass's
/// cutoff, (√2 − 1)^¼ (Winter 2009, Biomechanics and Motor Control of Human Movement, 4th ed.,
/// §3.4.4): each pass is designed at cutoff / this, so the pair has its −3 dB at the cutoff.
const TWO_PASS_CORRECTION: f64 = 0.802;
/// A step of each run whose heel strikes are this close is the same step, ns.
const SAME_STEP_NS: u64 = 50_000_000;
/// Largest lag searched when aligning the curves, plate frames.
const MAX_LAG_FRAMES: usize = 60;

/// Why a comparison could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ConditioningError {
    /// The pipeline could not be built from the configuration.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    /// The recording has too few frames of a stream to estimate its rate.
    #[error("the recording has fewer than two {0} frames: no sample rate to filter at")]
    TooShort(&'static str),
    /// No step was clean in both runs.
    #[error(
        "no step is clean in both the live run ({live} clean) and the zero-lag reference ({reference} clean): nothing to compare"
    )]
    NoCommonSteps {
        /// Clean steps in the live run.
        live: usize,
        /// Clean steps in the reference.
        reference: usize,
    },
}

/// One peak's live value against the reference's, over the matched steps, % of the
/// reference's.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PeakDifference {
    /// Mean of (live − reference) / reference, %.
    pub mean_pct: f64,
    /// The most negative step's, %.
    pub min_pct: f64,
    /// The most positive step's, %.
    pub max_pct: f64,
}

/// A configuration's conditioning against the zero-lag reference on one trial.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ConditioningCost {
    /// Steps clean in both runs and compared.
    pub steps: usize,
    /// First peak of medial force.
    pub peak1_medial: PeakDifference,
    /// First peak of total contact force.
    pub peak1_total: PeakDifference,
    /// Second peak of medial force.
    pub peak2_medial: PeakDifference,
    /// Peak knee adduction moment.
    pub peak_kam: PeakDifference,
    /// The lag of the live medial force behind the reference's that aligns them best, ms.
    pub lag_ms: f64,
    /// RMS of live − reference medial force over the compared stances at that lag, N.
    pub residual_rms_n: f64,
}

/// Runs `samples` through the pipeline as `cfg` conditions them and through the zero-lag
/// reference, and compares the steps clean in both.
pub fn compare(
    cfg: &Config,
    model: &MuscleModel,
    samples: &[TrialSample],
) -> Result<ConditioningCost, ConditioningError> {
    let live = analysis::run(cfg, model.clone(), samples, 0.0)?;
    let mut reference_cfg = cfg.clone();
    reference_cfg.signals.grf_cutoff_hz = 0.0;
    reference_cfg.signals.kinematics_cutoff_hz = 0.0;
    let filtered = zero_lag(samples, cfg.signals.stance_threshold_n)?;
    let reference = analysis::run(&reference_cfg, model.clone(), &filtered, 0.0)?;
    let pairs = matched_steps(&live.steps, &reference.steps);
    if pairs.is_empty() {
        return Err(ConditioningError::NoCommonSteps {
            live: clean(&live.steps).count(),
            reference: clean(&reference.steps).count(),
        });
    }
    let (lag_frames, residual_rms_n) = best_alignment(&live.frames, &reference.frames, &pairs);
    let plate_times = live.frames.iter().map(|f| f.t_source_ns);
    let plate_period_ms = 1e3 / rate_hz(plate_times).unwrap_or(1000.0);
    Ok(ConditioningCost {
        steps: pairs.len(),
        peak1_medial: difference(&pairs, |s| s.peak1_medial_n),
        peak1_total: difference(&pairs, |s| s.peak1_total_n),
        peak2_medial: difference(&pairs, |s| s.peak2_medial_n),
        peak_kam: difference(&pairs, |s| s.peak_kam_nm),
        lag_ms: lag_frames as f64 * plate_period_ms,
        residual_rms_n,
    })
}

fn clean(steps: &[StepEvent]) -> impl Iterator<Item = &StepEvent> {
    steps.iter().filter(|s| Exclusion::of(s.quality).is_none())
}

/// (live, reference) for every step clean in both, by leg and heel-strike time.
fn matched_steps<'a>(
    live: &'a [StepEvent],
    reference: &'a [StepEvent],
) -> Vec<(&'a StepEvent, &'a StepEvent)> {
    clean(live)
        .filter_map(|l| {
            clean(reference)
                .find(|r| {
                    r.leg == l.leg && r.t_heel_strike_ns.abs_diff(l.t_heel_strike_ns) < SAME_STEP_NS
                })
                .map(|r| (l, r))
        })
        .collect()
}

fn difference(
    pairs: &[(&StepEvent, &StepEvent)],
    value: impl Fn(&StepEvent) -> f64,
) -> PeakDifference {
    let pct: Vec<f64> = pairs
        .iter()
        .map(|(l, r)| 100.0 * (value(l) - value(r)) / value(r))
        .collect();
    PeakDifference {
        mean_pct: pct.iter().sum::<f64>() / pct.len() as f64,
        min_pct: pct.iter().copied().fold(f64::INFINITY, f64::min),
        max_pct: pct.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    }
}

/// The lag (plate frames) at which the live medial force best matches the reference's over
/// the reference's stances, and the RMS difference there.
fn best_alignment(
    live: &[KneeLoadFrame],
    reference: &[KneeLoadFrame],
    pairs: &[(&StepEvent, &StepEvent)],
) -> (usize, f64) {
    let stances: Vec<(usize, std::ops::Range<usize>)> = pairs
        .iter()
        .filter_map(|(_, r)| {
            let first = reference.partition_point(|f| f.t_source_ns < r.t_heel_strike_ns);
            let end = reference.partition_point(|f| f.t_source_ns <= r.t_toe_off_ns);
            Some((Leg::from_index(r.leg)?.index(), first..end))
        })
        .collect();
    let rms_at = |lag: usize| {
        let (mut sum, mut n) = (0.0, 0usize);
        for (leg, range) in &stances {
            for k in range.clone() {
                if let Some(l) = live.get(k + lag) {
                    let d = l.legs[*leg].medial_n - reference[k].legs[*leg].medial_n;
                    sum += d * d;
                    n += 1;
                }
            }
        }
        if n == 0 {
            f64::INFINITY
        } else {
            (sum / n as f64).sqrt()
        }
    };
    (0..=MAX_LAG_FRAMES)
        .map(|lag| (lag, rms_at(lag)))
        .fold(
            (0, f64::INFINITY),
            |best, c| if c.1 < best.1 { c } else { best },
        )
}

/// Mean sample rate of a stream's time stamps, Hz.
fn rate_hz(mut times: impl Iterator<Item = u64>) -> Option<f64> {
    let first = times.next()?;
    let (mut last, mut n) = (first, 0u64);
    for t in times {
        last = t;
        n += 1;
    }
    (n > 0 && last > first).then(|| n as f64 * 1e9 / (last - first) as f64)
}

/// The samples with every plate and pose channel low-passed without lag at the reference
/// cutoffs. Below `stance_threshold_n` a plate's force and free moment are zeroed and its COP
/// bridged straight from one contact to the next, as the live conditioner holds it, so no
/// unloaded plate's COP leaks into a stance.
pub fn zero_lag(
    samples: &[TrialSample],
    stance_threshold_n: f64,
) -> Result<Vec<TrialSample>, ConditioningError> {
    let (mut plates, mut poses): (Vec<ForcePlateFrame>, Vec<KinematicsFrame>) =
        (Vec::new(), Vec::new());
    for s in samples {
        match s {
            TrialSample::Plates(f) => plates.push(*f),
            TrialSample::Kinematics(f) => poses.push(*f),
        }
    }
    let plate_hz =
        rate_hz(plates.iter().map(|f| f.t_ns)).ok_or(ConditioningError::TooShort("plate"))?;
    let pose_hz =
        rate_hz(poses.iter().map(|f| f.t_ns)).ok_or(ConditioningError::TooShort("kinematics"))?;
    filter_plates(&mut plates, plate_hz, stance_threshold_n);
    filter_poses(&mut poses, pose_hz);
    let (mut plates, mut poses) = (plates.into_iter(), poses.into_iter());
    Ok(samples
        .iter()
        .filter_map(|s| match s {
            TrialSample::Plates(_) => plates.next().map(TrialSample::Plates),
            TrialSample::Kinematics(_) => poses.next().map(TrialSample::Kinematics),
        })
        .collect())
}

fn filter_plates(frames: &mut [ForcePlateFrame], rate_hz: f64, stance_threshold_n: f64) {
    let plates = frames
        .iter()
        .map(|f| (f.plate_count as usize).min(MAX_PLATES))
        .max()
        .unwrap_or(0);
    let filter = ZeroLag::new(REFERENCE_GRF_CUTOFF_HZ, rate_hz);
    for p in 0..plates {
        let loaded: Vec<bool> = frames
            .iter()
            .map(|f| f.plates[p].force_n[2] > stance_threshold_n)
            .collect();
        let mut channels: [Vec<f64>; 7] = std::array::from_fn(|k| {
            frames
                .iter()
                .zip(&loaded)
                .map(|(f, &on)| {
                    let r = &f.plates[p];
                    match k {
                        0..3 if on => r.force_n[k],
                        3..6 => r.cop_m[k - 3],
                        6 if on => r.free_moment_nm,
                        _ => 0.0,
                    }
                })
                .collect()
        });
        for cop in &mut channels[3..6] {
            bridge_unloaded(cop, &loaded);
        }
        for ch in &mut channels {
            filter.apply(ch);
        }
        for (i, f) in frames.iter_mut().enumerate() {
            let r = &mut f.plates[p];
            r.force_n = [channels[0][i], channels[1][i], channels[2][i]];
            r.cop_m = [channels[3][i], channels[4][i], channels[5][i]];
            r.free_moment_nm = channels[6][i];
        }
    }
}

/// Replaces the values where `loaded` is false by a straight line between the loaded values
/// either side (or the nearest one at the ends).
fn bridge_unloaded(x: &mut [f64], loaded: &[bool]) {
    let mut last: Option<usize> = None;
    let mut i = 0;
    while i < x.len() {
        if loaded[i] {
            last = Some(i);
            i += 1;
            continue;
        }
        let end = (i..x.len()).find(|&k| loaded[k]);
        match (last, end) {
            (Some(a), Some(b)) => {
                for k in i..b {
                    let w = (k - a) as f64 / (b - a) as f64;
                    x[k] = x[a] + w * (x[b] - x[a]);
                }
            }
            (Some(a), None) => {
                let v = x[a];
                x[i..].fill(v);
            }
            (None, Some(b)) => {
                let v = x[b];
                x[i..b].fill(v);
            }
            (None, None) => return,
        }
        i = end.unwrap_or(x.len());
    }
}

/// Each segment's origin and rotation elements, over every run of frames in which the
/// segment is valid. The pipeline re-orthonormalises the rotations.
fn filter_poses(frames: &mut [KinematicsFrame], rate_hz: f64) {
    let filter = ZeroLag::new(REFERENCE_POSE_CUTOFF_HZ, rate_hz);
    for s in 0..SEGMENT_COUNT {
        let bit = 1u32 << s;
        let mut start = 0;
        while start < frames.len() {
            if frames[start].valid_mask & bit == 0 {
                start += 1;
                continue;
            }
            let end = (start..frames.len())
                .find(|&k| frames[k].valid_mask & bit == 0)
                .unwrap_or(frames.len());
            let run = &mut frames[start..end];
            for k in 0..12 {
                let mut ch: Vec<f64> = run.iter().map(|f| pose_channel(f, s, k)).collect();
                filter.apply(&mut ch);
                for (f, v) in run.iter_mut().zip(ch) {
                    set_pose_channel(f, s, k, v);
                }
            }
            start = end;
        }
    }
}

fn pose_channel(f: &KinematicsFrame, segment: usize, k: usize) -> f64 {
    let p = &f.segments[segment];
    if k < 3 {
        p.origin_m[k]
    } else {
        p.rotation[k - 3]
    }
}

fn set_pose_channel(f: &mut KinematicsFrame, segment: usize, k: usize, v: f64) {
    let p = &mut f.segments[segment];
    if k < 3 {
        p.origin_m[k] = v;
    } else {
        p.rotation[k - 3] = v;
    }
}

/// A zero-lag low-pass at `cutoff_hz`: one pass's design and how far to extend each end.
#[derive(Debug, Clone, Copy)]
struct ZeroLag {
    pass: BiquadCoefficients,
    /// Two cutoff periods, samples.
    pad: usize,
}

impl ZeroLag {
    fn new(cutoff_hz: f64, rate_hz: f64) -> Self {
        ZeroLag {
            pass: BiquadCoefficients::butterworth_lowpass(cutoff_hz / TWO_PASS_CORRECTION, rate_hz),
            pad: (2.0 * rate_hz / cutoff_hz).ceil() as usize,
        }
    }

    /// Filters `x` forwards, then backwards: zero phase, the magnitude response squared. Each
    /// end is extended by its point reflection (2·x₀ − x_k), so neither pass starts with a
    /// transient inside the data.
    fn apply(&self, x: &mut [f64]) {
        let n = x.len();
        if n < 2 {
            return;
        }
        let pad = self.pad.clamp(1, n - 1);
        let (first, last) = (x[0], x[n - 1]);
        let mut padded: Vec<f64> = (1..=pad)
            .rev()
            .map(|i| 2.0 * first - x[i])
            .chain(x.iter().copied())
            .chain((1..=pad).map(|i| 2.0 * last - x[n - 1 - i]))
            .collect();
        let mut state = Biquad::default();
        for v in padded.iter_mut() {
            *v = state.step(&self.pass, *v);
        }
        let mut state = Biquad::default();
        for v in padded.iter_mut().rev() {
            *v = state.step(&self.pass, *v);
        }
        x.copy_from_slice(&padded[pad..pad + n]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_backward_has_no_lag_and_passes_dc() {
        let fs = 1000.0;
        let filter = ZeroLag::new(30.0, fs);
        // A 2 Hz sine: a causal 30 Hz filter delays it by ~7 ms; the two-pass one not at all.
        let mut x: Vec<f64> = (0..2000)
            .map(|i| 5.0 + (2.0 * std::f64::consts::PI * 2.0 * i as f64 / fs).sin())
            .collect();
        let original = x.clone();
        filter.apply(&mut x);
        let worst = x
            .iter()
            .zip(&original)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 2e-3, "zero-lag filter moved a 2 Hz sine by {worst}");
    }

    #[test]
    fn two_passes_put_minus_3_db_at_the_cutoff() {
        let fs = 1000.0;
        let c = ZeroLag::new(30.0, fs).pass;
        let gain = c.magnitude(30.0, fs).powi(2);
        assert!(
            (gain - 0.5f64.sqrt()).abs() < 0.01,
            "two-pass gain at cutoff {gain}"
        );
    }

    #[test]
    fn unloaded_cop_is_bridged_between_contacts() {
        let mut x = [9.0, 1.0, 9.0, 9.0, 9.0, 5.0, 9.0];
        let loaded = [false, true, false, false, false, true, false];
        bridge_unloaded(&mut x, &loaded);
        assert_eq!(x, [1.0, 1.0, 2.0, 3.0, 4.0, 5.0, 5.0]);
    }
}
