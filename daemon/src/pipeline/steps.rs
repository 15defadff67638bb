//! Each leg's stances (docs/signals.md): the stance detector on the leg's vertical force, and
//! the frames of a counted stance into its [`StepEvent`] at toe-off.
//!
//! A step is one contiguous stance on one course of both streams: a stance that meets a
//! discontinuity (a restart, or kinematics silent past `kinematics_max_age_ms`) is ended
//! there and published with `step_interrupted`, and a heel strike the kinematics cannot
//! see starts no counted stance.

use genu_schemas::{Leg, LegLoad, StepEvent, flags};

use crate::gait::{Phase, StanceSample, Transition};

use super::{Pipeline, PipelineCounters};

/// Frame bits that mean the kinematics have gone silent for this frame.
const KINEMATICS_SILENT: u32 = flags::STALE_KINEMATICS | flags::NO_KINEMATICS;

impl Pipeline {
    /// Feeds one leg's frame to its stance detector and step accumulator. Returns the step
    /// that ended here, if any; adds `stream_restart` to `quality` when silent kinematics
    /// ended the stance. `unowned` freezes the detector (the leg's load is unknown).
    pub(super) fn track_stance(
        &mut self,
        leg: Leg,
        t_ns: u64,
        out: &LegLoad,
        quality: &mut u32,
        unowned: bool,
    ) -> Option<StepEvent> {
        let silent = *quality & KINEMATICS_SILENT != 0;
        let state = &mut self.legs[leg.index()];
        let transition = if unowned {
            Transition::None
        } else {
            state.detector.update(out.vertical_grf_n)
        };
        let mut step = None;
        match transition {
            // With no current pose the stance cannot be judged: it does not count.
            Transition::HeelStrike if silent => state.detector.reset(),
            Transition::HeelStrike => state.steps.heel_strike(t_ns),
            Transition::ToeOff => step = state.steps.toe_off(t_ns),
            Transition::None => {}
        }
        if state.detector.phase() == Phase::Stance {
            if silent {
                step = state.steps.interrupt();
                state.detector.reset();
                *quality |= flags::STREAM_RESTART;
            } else {
                state.steps.add(StanceSample {
                    t_ns,
                    medial_n: out.medial_n,
                    total_n: out.total_n,
                    kam_nm: out.kam_nm,
                    kfm_nm: out.kfm_nm,
                    vertical_grf_n: out.vertical_grf_n,
                    quality: *quality,
                });
            }
        }
        count_step(&mut self.counters, step.as_ref());
        step
    }

    /// Ends every open stance at a discontinuity, each published into `steps` with
    /// `step_interrupted`. `forget_load` also forgets whether each foot is loaded (the plate
    /// stream restarted); otherwise a loaded foot stays in an uncounted stance until it
    /// lifts.
    pub(super) fn interrupt_stances(
        &mut self,
        steps: &mut [Option<StepEvent>; 2],
        forget_load: bool,
    ) {
        for (slot, state) in steps.iter_mut().zip(self.legs.iter_mut()) {
            let step = state.steps.interrupt();
            if forget_load {
                state.detector.forget();
            } else {
                state.detector.reset();
            }
            count_step(&mut self.counters, step.as_ref());
            if step.is_some() {
                *slot = step;
            }
        }
    }
}

fn count_step(counters: &mut PipelineCounters, step: Option<&StepEvent>) {
    if let Some(s) = step {
        counters.steps += 1;
        if s.quality & flags::STEP_INTERRUPTED != 0 {
            counters.steps_interrupted += 1;
        }
    }
}
