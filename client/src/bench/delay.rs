//! Feedback delay: how long after a physical event genu's published medial force has made half
//! of its change, with every conditioning filter of the configuration in the way.
//!
//! The event is injected in signal time through the pure pipeline, so the figure is the
//! signal path's delay alone (filters, pose sample-and-hold, alignment), the same on any
//! machine; the compute and IPC latency on top of it is `genu bench ipc`'s. Two events, each
//! into a subject frozen at right mid-stance of the synthetic gait (plates at 1 kHz, poses at
//! 100 Hz, no noise):
//! - a force step: the ground reaction force, COP kept, steps up by 20 % at t0;
//! - a pose step: the poses step from normal walking to medial-thrust walking at the same
//!   instant of the gait (the forces are the same in both), at a pose sample t0.
//!
//! Delay = the time of the first published frame whose right-leg medial force is past halfway
//! from its settled value before t0 to its settled value after, minus the time of the event.
//! A pose is captured only at pose samples, so a physical event between two of them waits for
//! the next one: the pose step is timed for events 0, 1, …, 9 ms before the sample that first
//! shows them, and reported as the mean and the worst of those (the mean includes half a pose
//! period of sample-and-hold, 5 ms at 100 Hz). Plates sample every 1 ms, so the force step's
//! event is at its sample.

use genu_daemon::config::Config;
use genu_daemon::pipeline::{Pipeline, PipelineError};
use genu_schemas::{ForcePlateFrame, KinematicsFrame};

use crate::formats::stream::TrialSample;
use crate::offline::synthetic::{SyntheticConfig, SyntheticGait};

/// Plate frames per pose frame (1 kHz plates, 100 Hz poses).
const PLATES_PER_POSE: u64 = 10;
/// Plate period, ns.
const PLATE_NS: u64 = 1_000_000;
/// Frames before the step, so the filters have settled (2 s).
const SETTLE_FRAMES: u64 = 2000;
/// Frames after it, to settle again (0.5 s).
const AFTER_FRAMES: u64 = 500;
/// A change smaller than this cannot be timed against the solver's tolerance, N.
const MIN_CHANGE_N: f64 = 20.0;

/// Why a delay could not be measured.
#[derive(Debug, thiserror::Error)]
pub enum DelayError {
    /// The pipeline could not be built from the configuration.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    /// The synthetic gait gave no frame at the chosen instant.
    #[error("the synthetic gait has no frame at right mid-stance")]
    NoFrame,
    /// The event did not change the medial force enough to time it.
    #[error(
        "{event}: medial force {before_n:.1} N → {after_n:.1} N, a change under {MIN_CHANGE_N} N cannot be timed (is the right leg in stance? its frames' quality bits: {quality:#x})"
    )]
    NoChange {
        /// Which event.
        event: &'static str,
        /// Settled before, N.
        before_n: f64,
        /// Settled after, N.
        after_n: f64,
        /// The right leg's quality bits at the end.
        quality: u32,
    },
}

/// One event's response.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StepResponse {
    /// Settled medial force before the event, N.
    pub before_n: f64,
    /// Settled medial force after it, N.
    pub after_n: f64,
    /// Half-change delay, ms: the mean over the event's phases against the sampling.
    pub delay_ms: f64,
    /// The worst phase's, ms.
    pub worst_delay_ms: f64,
}

/// Both events' responses under one configuration.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FeedbackDelay {
    /// The force step.
    pub force_step: StepResponse,
    /// The pose step.
    pub pose_step: StepResponse,
}

/// The frozen instant: its plate frame, and its pose in normal and in medial-thrust walking.
struct Instant {
    plates: ForcePlateFrame,
    pose_normal: KinematicsFrame,
    pose_thrust: KinematicsFrame,
}

/// The latest plate frame and pose at or before `t_s` of one synthetic walk.
fn frames_at(cfg: SyntheticConfig, t_s: f64) -> Option<(ForcePlateFrame, KinematicsFrame)> {
    let mut gait = SyntheticGait::new(cfg);
    let (mut plates, mut pose) = (None, None);
    let limit = (t_s * 1e9) as u64;
    while let Some(sample) = gait.next_sample() {
        if sample.t_ns() > limit {
            break;
        }
        match sample {
            TrialSample::Plates(f) => plates = Some(f),
            TrialSample::Kinematics(f) => pose = Some(f),
        }
    }
    Some((plates?, pose?))
}

fn right_mid_stance() -> Result<Instant, DelayError> {
    let cfg = SyntheticConfig {
        noise: false,
        steps: Some(4),
        ..SyntheticConfig::default()
    };
    let gait = SyntheticGait::new(cfg);
    // The second right stance (counted stance 2), 40 % in: single support, near the first
    // medial peak.
    let (hs, to) = (gait.heel_strike_s(2), gait.toe_off_s(2));
    let t_s = hs + 0.4 * (to - hs);
    let (plates, pose_normal) = frames_at(cfg, t_s).ok_or(DelayError::NoFrame)?;
    let thrust = SyntheticConfig {
        medial_thrust: true,
        ..cfg
    };
    let (_, pose_thrust) = frames_at(thrust, t_s).ok_or(DelayError::NoFrame)?;
    Ok(Instant {
        plates,
        pose_normal,
        pose_thrust,
    })
}

/// Feeds `before` until the step and `after` from it; returns the response.
fn respond(
    cfg: &Config,
    event: &'static str,
    before: (&ForcePlateFrame, &KinematicsFrame),
    after: (&ForcePlateFrame, &KinematicsFrame),
) -> Result<StepResponse, DelayError> {
    let mut pipeline = Pipeline::new(cfg)?;
    let t0_ns = 1_000_000_000u64;
    let mut medial = Vec::with_capacity((SETTLE_FRAMES + AFTER_FRAMES) as usize);
    let mut quality = 0;
    for i in 0..SETTLE_FRAMES + AFTER_FRAMES {
        let (plates, pose) = if i < SETTLE_FRAMES { before } else { after };
        let t_ns = t0_ns + i * PLATE_NS;
        if i % PLATES_PER_POSE == 0 {
            pipeline.push_kinematics(&KinematicsFrame {
                seq: i / PLATES_PER_POSE,
                t_ns,
                ..*pose
            });
        }
        let out = pipeline.process_plates(&ForcePlateFrame {
            seq: i,
            t_ns,
            ..*plates
        });
        medial.push(out.frame.legs[0].medial_n);
        quality = out.frame.legs[0].quality;
    }
    let before_n = medial[SETTLE_FRAMES as usize - 1];
    let after_n = medial[medial.len() - 1];
    if (after_n - before_n).abs() < MIN_CHANGE_N {
        return Err(DelayError::NoChange {
            event,
            before_n,
            after_n,
            quality,
        });
    }
    let half = 0.5 * (before_n + after_n);
    let rising = after_n > before_n;
    let crossed = |v: f64| if rising { v >= half } else { v <= half };
    let step = SETTLE_FRAMES as usize;
    let k = (step..medial.len())
        .find(|&k| crossed(medial[k]))
        .unwrap_or(medial.len() - 1);
    let capture_to_half_ms = (k - step) as f64 * PLATE_NS as f64 * 1e-6;
    Ok(StepResponse {
        before_n,
        after_n,
        delay_ms: capture_to_half_ms,
        worst_delay_ms: capture_to_half_ms,
    })
}

/// A response whose event came `0..hold_ms` ms (every 1 ms) before the sample that captured
/// it: the mean and the worst of those delays.
fn with_sample_and_hold(captured: StepResponse, hold_ms: u64) -> StepResponse {
    let phases = (0..hold_ms).map(|phase| captured.delay_ms + phase as f64);
    let n = hold_ms.max(1) as f64;
    StepResponse {
        delay_ms: phases.clone().sum::<f64>() / n,
        worst_delay_ms: phases.fold(captured.delay_ms, f64::max),
        ..captured
    }
}

/// The feedback delay of a configuration.
pub fn measure(cfg: &Config) -> Result<FeedbackDelay, DelayError> {
    let at = right_mid_stance()?;
    let mut stronger = at.plates;
    for plate in stronger.plates.iter_mut() {
        for f in plate.force_n.iter_mut() {
            *f *= 1.2;
        }
        plate.free_moment_nm *= 1.2;
    }
    Ok(FeedbackDelay {
        force_step: respond(
            cfg,
            "force step",
            (&at.plates, &at.pose_normal),
            (&stronger, &at.pose_normal),
        )?,
        pose_step: with_sample_and_hold(
            respond(
                cfg,
                "pose step",
                (&at.plates, &at.pose_normal),
                (&at.plates, &at.pose_thrust),
            )?,
            PLATES_PER_POSE,
        ),
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_default_conditioning_meets_the_10_ms_goal_and_the_delay_follows_the_cutoffs() {
        let default = measure(&Config::default()).unwrap();
        println!("default: {default:?}");
        let f = default.force_step;
        assert!(f.after_n > f.before_n + MIN_CHANGE_N, "{f:?}");
        let p = default.pose_step;
        assert!(
            p.after_n < p.before_n - MIN_CHANGE_N,
            "thrust lowers medial force: {p:?}"
        );
        // The default conditioning meets the 10 ms goal on both paths. A pose event waits
        // for its sample, half a 100 Hz period on average, which no filter can take back.
        assert!(f.delay_ms > 1.0 && f.delay_ms <= 10.0, "{f:?}");
        assert!(p.delay_ms >= 4.5 && p.delay_ms <= 10.0, "{p:?}");
        assert_eq!(p.worst_delay_ms, p.delay_ms + 4.5);
        // At 15 Hz the first pose sample after a step is less than half way there: the
        // change passes half one pose period later.
        let mut slow = Config::default();
        slow.signals.kinematics_cutoff_hz = 15.0;
        let slow = measure(&slow).unwrap();
        assert_eq!(slow.pose_step.delay_ms, p.delay_ms + 10.0, "{slow:?}");
        let mut faster = Config::default();
        faster.signals.grf_cutoff_hz *= 2.0;
        let fast = measure(&faster).unwrap();
        println!("GRF cutoff doubled: {fast:?}");
        assert!(fast.force_step.delay_ms < f.delay_ms);
    }
}
