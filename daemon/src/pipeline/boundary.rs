//! Where a stream's course breaks, and what that ends.
//!
//! Owns the pipeline's side of `course`: a plate frame off its course is rejected and the
//! last state republished under its seq; a restart of either stream ends every open stance
//! (published with `step_interrupted`, never joined to the next) and resets the restarted
//! stream's conditioning. The kinematics history resets itself; it leaves a note
//! (`kinematics_restarted`) for the next plate frame, which is where stances are ended.

use genu_schemas::{ForcePlateFrame, StepEvent, flags};

use crate::course::CourseCheck;

use super::{FaultCounts, Pipeline, PlateOutput};

impl Pipeline {
    /// The output for a plate frame that is not processed: off its stream's course, or
    /// declaring no plate.
    pub(super) fn republish_unprocessed(
        &mut self,
        input: &ForcePlateFrame,
        check: &CourseCheck,
    ) -> PlateOutput {
        if check.accepted() {
            self.republish_empty(input, check.quality)
        } else {
            self.republish_rejected(input, check.quality)
        }
    }

    /// The output for a plate frame off its stream's course: the last state, under this
    /// frame's seq and time, flagged with `quality`. Nothing of the frame enters any state.
    fn republish_rejected(&mut self, input: &ForcePlateFrame, quality: u32) -> PlateOutput {
        self.counters.outliers += 1;
        self.republish_last(input, quality)
    }

    /// The output for a plate frame on course that declares no plate (`plate_count` 0):
    /// nothing to compute, so the last state is republished under its seq, flagged
    /// `plate_flagged` and counted rejected. Taking it as zero load would end the stance it
    /// falls in, and split it into two steps. The sample it lacks is one the GRF filters
    /// miss, so the frames after it are flagged while they settle.
    fn republish_empty(&mut self, input: &ForcePlateFrame, quality: u32) -> PlateOutput {
        self.republish_last(input, quality | flags::PLATE_FLAGGED)
    }

    /// The last state under `input`'s seq and time, flagged with `quality`, counted rejected.
    fn republish_last(&mut self, input: &ForcePlateFrame, quality: u32) -> PlateOutput {
        self.counters.rejected += 1;
        FaultCounts::count(&mut self.faults.plate, &mut self.faults.revision, quality);
        let mut frame = self.last_output;
        frame.seq = input.seq;
        frame.t_source_ns = input.t_ns;
        frame.quality |= quality;
        for leg in frame.legs.iter_mut() {
            leg.quality |= quality;
        }
        PlateOutput {
            frame,
            steps: [None, None],
            first_peaks: [None, None],
        }
    }

    /// Handles a restart of the plate stream at this frame (`plate_restarted`) and one of the
    /// kinematics stream since the last plate frame: ends open stances into `steps` and
    /// resets the plate conditioning. Returns the frame bits it raised.
    pub(super) fn cross_boundaries(
        &mut self,
        plate_restarted: bool,
        steps: &mut [Option<StepEvent>; 2],
    ) -> u32 {
        let kinematics_restarted = std::mem::take(&mut self.kinematics_restarted);
        if !plate_restarted && !kinematics_restarted {
            return 0;
        }
        if kinematics_restarted {
            // No difference may span the old course and the new one.
            for v in self.joint_velocity.iter_mut() {
                v.reset();
            }
        }
        if plate_restarted {
            self.counters.discontinuities += 1;
            for plate in self.plates.iter_mut() {
                plate.restart();
            }
            self.plate_rate.restart();
            self.assigner.forget();
        }
        // After a plate restart nothing is known of either foot's load; after a kinematics
        // restart the plates still say which feet are loaded, but no stance may count on.
        self.interrupt_stances(steps, plate_restarted);
        flags::STREAM_RESTART
    }
}
