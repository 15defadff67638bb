//! Each EMG channel's gain, calibrated on the trial itself, for EMG-informed static
//! optimisation offline (docs/static-optimisation.md, "EMG-informed").
//!
//! Without an MVC trial a channel is known only up to its scale: its envelope's peak over the
//! trial is not full activation (walking asks a fraction of a muscle's maximum). The scale is
//! found as CEINMS calibrates an EMG-driven model against the joint moments (Sartori et al.
//! 2012), here within genu's own objective: the activations a and one gain g_c per channel
//! jointly minimise Σ over the trial's solved frames of Σ Wᵢaᵢ² + Σ ρ² + W_e·Σ (aᵢ − g_c·ê_c)²
//! (ê the envelope over its peak), subject to each frame's moment balance and compartment
//! rows. That objective is convex in (a, g) together, so alternating between the frames'
//! solves (a, for fixed g) and the gains' least squares (g_c = Σ aᵢê_c / Σ ê_c², for fixed a,
//! over the channel's muscles and the frames) descends to the joint optimum. The first solve
//! is plain static optimisation. The result is a maximum per channel, the envelope value of
//! full activation, peak / g_c: what `[emg] maximum_v` takes, so genud can use it live.

use genu_daemon::config::Config;
use genu_daemon::emg::{EmgProcessor, EmgSample, MAX_EMG_CHANNELS};
use genu_daemon::muscles::MuscleModel;
use genu_daemon::muscles::muscles_named;
use genu_daemon::pipeline::{Pipeline, PipelineError};
use genu_schemas::{KneeLoadFrame, Leg, flags};

use crate::formats::stream::TrialSample;
use crate::offline::analysis::{Analysis, run_observed, run_with_emg};

/// Alternations at most; they stop earlier once no gain moves by more than
/// [`GAIN_TOLERANCE`] of itself.
pub const MAX_ROUNDS: usize = 12;
/// Relative change of every gain below which the calibration has converged.
pub const GAIN_TOLERANCE: f64 = 0.005;
/// The smallest gain: a channel whose muscles the solves never activate is not scaled to 0,
/// which would make its maximum infinite.
const MIN_GAIN: f64 = 1e-3;

/// What a calibration found.
#[derive(Debug, Clone, PartialEq)]
pub struct EmgGains {
    /// Channel labels, in genu's channel order.
    pub labels: Vec<String>,
    /// Each channel's envelope peak over the trial, V.
    pub peak_v: Vec<f64>,
    /// g_c: the activation at the envelope's peak.
    pub gain: Vec<f64>,
    /// Alternations run.
    pub rounds: usize,
    /// Whether the gains converged within [`MAX_ROUNDS`].
    pub converged: bool,
}

impl EmgGains {
    /// The envelope value of full activation per channel, V: peak / g.
    pub fn maximum_v(&self) -> impl Iterator<Item = (&str, f64)> {
        self.labels
            .iter()
            .zip(self.peak_v.iter().zip(&self.gain))
            .map(|(l, (p, g))| (l.as_str(), p / g))
    }
}

/// Sums for one channel's least squares: Σ aᵢ·ê over its muscles and Σ ê² (per muscle).
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    cross: f64,
    square: f64,
}

/// Calibrates the gains of every channel `cfg` leaves without a maximum, then runs the
/// final analysis with them. Returns the analysis, the gains, and `cfg` with its maxima set.
pub fn calibrate_and_run(
    cfg: &Config,
    model: &MuscleModel,
    samples: &[TrialSample],
    emg: &[EmgSample],
    time_origin_s: f64,
) -> Result<(Analysis, EmgGains, Config), PipelineError> {
    let labels: Vec<String> = cfg.emg.channel_labels().map(str::to_string).collect();
    let peak_v = trial_peaks(cfg, emg);
    let mut gains = EmgGains {
        gain: vec![1.0; labels.len()],
        peak_v,
        labels,
        rounds: 0,
        converged: false,
    };
    let Some(leg) = cfg.emg.leg.map(Leg::from) else {
        let analysis = run_with_emg(cfg, model.clone(), samples, emg, time_origin_s)?;
        return Ok((analysis, gains, cfg.clone()));
    };
    let muscles = channel_muscles(cfg, model, leg);
    let mut weight = 0.0;
    loop {
        let round = with_gains(cfg, &gains, weight);
        let mut sums = vec![Sums::default(); gains.labels.len()];
        let analysis = run_observed(
            &round,
            model.clone(),
            samples,
            emg,
            time_origin_s,
            &mut |p, f| accumulate(p, f, leg, &muscles, &gains.gain, &mut sums),
        )?;
        gains.rounds += 1;
        let moved = refit(&mut gains, &sums, |label| {
            cfg.emg.maximum_v.contains_key(label)
        });
        // With `[emg] weight = 0` the EMG informs nothing: the plain round is the answer, and
        // its fit the gains.
        let informed = weight == cfg.emg.weight;
        let done = informed && (moved <= GAIN_TOLERANCE || gains.rounds >= MAX_ROUNDS);
        if done {
            gains.converged = moved <= GAIN_TOLERANCE;
            let final_cfg = with_gains(cfg, &gains, cfg.emg.weight);
            // The last round ran with the gains before this refit: rerun with the final ones
            // unless they did not move (or inform nothing).
            if moved == 0.0 || cfg.emg.weight == 0.0 {
                return Ok((analysis, gains, final_cfg));
            }
            let analysis = run_with_emg(&final_cfg, model.clone(), samples, emg, time_origin_s)?;
            return Ok((analysis, gains, final_cfg));
        }
        weight = cfg.emg.weight;
    }
}

/// Each channel's envelope peak over the whole trial, V.
fn trial_peaks(cfg: &Config, emg: &[EmgSample]) -> Vec<f64> {
    let n = cfg.emg.muscles.len().min(MAX_EMG_CHANNELS);
    let mut unnormalised = cfg.clone();
    unnormalised.emg.maximum_v.clear();
    let Some(mut p) = EmgProcessor::from_config(&unnormalised) else {
        return vec![0.0; n];
    };
    for e in emg {
        p.push(e);
    }
    p.peaks_v()[..n].to_vec()
}

/// The muscle indices on `leg` of each channel.
fn channel_muscles(cfg: &Config, model: &MuscleModel, leg: Leg) -> Vec<Vec<usize>> {
    cfg.emg
        .muscles
        .values()
        .map(|names| {
            let mut all: Vec<usize> = names
                .iter()
                .flat_map(|n| muscles_named(model, leg, n))
                .collect();
            all.sort_unstable();
            all.dedup();
            all
        })
        .collect()
}

/// `cfg` with the tracking weight `weight` and each channel's maximum peak / g (a maximum the
/// configuration gives stays).
fn with_gains(cfg: &Config, gains: &EmgGains, weight: f64) -> Config {
    let mut c = cfg.clone();
    c.emg.weight = weight;
    for (label, maximum) in gains.maximum_v() {
        if maximum.is_finite() && maximum > 0.0 {
            c.emg.maximum_v.entry(label.to_string()).or_insert(maximum);
        }
    }
    c
}

/// Adds one frame's activations and normalised envelopes to the channels' sums, when the
/// electrodes' leg was solved (warm, cold or Clarabel) in it.
fn accumulate(
    pipeline: &Pipeline,
    frame: &KneeLoadFrame,
    leg: Leg,
    muscles: &[Vec<usize>],
    gain: &[f64],
    sums: &mut [Sums],
) {
    let solver = frame.legs[leg.index()].solver.status;
    if !matches!(
        solver,
        flags::SOLVER_WARM | flags::SOLVER_COLD | flags::SOLVER_CLARABEL
    ) {
        return;
    }
    let (emg, a) = (pipeline.emg_now(), pipeline.muscle_activations(leg));
    for (c, (indices, sum)) in muscles.iter().zip(sums.iter_mut()).enumerate() {
        if emg.valid & (1 << c) == 0 {
            continue;
        }
        // The pipeline's estimate is the envelope over peak / g: ê = estimate / g.
        let e = emg.activation[c] / gain[c].max(MIN_GAIN);
        for &i in indices {
            sum.cross += a.get(i).copied().unwrap_or(0.0) * e;
            sum.square += e * e;
        }
    }
}

/// g_c = Σ aᵢê / Σ ê², within [MIN_GAIN, 1], for every channel whose maximum the
/// configuration does not give (`given`). Returns the largest relative change.
fn refit(gains: &mut EmgGains, sums: &[Sums], given: impl Fn(&str) -> bool) -> f64 {
    let mut moved = 0.0f64;
    for ((g, s), label) in gains.gain.iter_mut().zip(sums).zip(&gains.labels) {
        if given(label) || s.square <= 0.0 {
            continue;
        }
        let new = (s.cross / s.square).clamp(MIN_GAIN, 1.0);
        moved = moved.max((new - *g).abs() / g.max(MIN_GAIN));
        *g = new;
    }
    moved
}
