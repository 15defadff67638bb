//! The per-frame pipeline (docs/signals.md): validate → condition → align → assign → mechanics →
//! contact estimators → gait, one [`KneeLoadFrame`] out for every [`ForcePlateFrame`] in.
//!
//! Pure and deterministic: time comes only from the frames, there is no I/O, and after
//! [`Pipeline::new`] nothing allocates. The same type runs live in genud, offline in
//! `genu analyze`, in tests and in benches.
//!
//! Each loaded leg with kinematics is solved by static optimisation over the gait2392 muscles
//! (`static_opt`); its contact forces are `point_contact` with muscles. Swing legs carry no
//! contact force and no solver run.
//!
//! One file per job: `boundary` decides where each stream's course breaks (outliers,
//! restarts) and what that ends; `plates` validates, conditions and assigns the plate
//! readings; `leg` turns one leg's poses and load into its [`LegLoad`]; `steps` follows each
//! leg's stances into [`StepEvent`]s. This file wires them in order.

mod boundary;
mod emg_feed;
mod leg;
mod plates;
mod steps;
#[cfg(test)]
mod tests;
mod velocity;

use genu_schemas::{
    FirstPeakEvent, ForcePlateFrame, KinematicsFrame, KneeLoadFrame, Leg, MAX_PLATES, StepEvent,
    flags,
};

use crate::assign::PlateAssigner;
use crate::config::Config;
use crate::contact::{ContactGeometry, MlRatioModel};
use crate::course::{CourseLimits, StreamCourse};
use crate::emg::{EmgActivations, EmgProcessor, EmgSample};
use crate::filter::{BiquadCoefficients, RateEstimate};
use crate::gait::{StanceDetector, StepAccumulator};
use crate::kinematics::KinematicsHistory;
use crate::muscles::{ModelError, MuscleModel};
use crate::static_opt::{
    FailingFrame, LegLoadInput, SolvePath, StaticOptError, StaticOptimisation,
};
use crate::validate::{PlateBounds, PlateLimits, PoseLimits};

pub use emg_feed::{EmgFeed, EmgRefusal};
use plates::PlateConditioner;
use velocity::JointVelocity;

/// Time as the shell sees it during one frame. The pipeline reads no clock of its own: live,
/// genud's clock bounds the solvers and times them; offline and in tests, [`NoClock`].
pub trait FrameClock {
    /// True once the frame's budget is spent: the solvers stop and fall back. Polled between
    /// working-set changes.
    fn budget_spent(&mut self) -> bool;
    /// Monotonic time, ns, used only to report each leg's `solve_ns`.
    fn now_ns(&mut self) -> u64;
}

/// No budget and no clock: nothing stops early, and `solve_ns` is 0. Keeps the output a pure
/// function of the input (offline analysis, tests).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoClock;

impl FrameClock for NoClock {
    fn budget_spent(&mut self) -> bool {
        false
    }

    fn now_ns(&mut self) -> u64 {
        0
    }
}

/// Bits that describe a bad plate frame (counted as `rejected`).
const INPUT_FAULTS: u32 = flags::NON_FINITE
    | flags::FORCE_RANGE
    | flags::COP_OUTSIDE
    | flags::NON_MONOTONIC_TIME
    | flags::DUPLICATE_SEQ
    | flags::PLATE_FLAGGED
    | flags::STREAM_OUTLIER;

/// Bits counted by kind in [`FaultCounts`], for the shell's rate-limited warnings: what a
/// source or its wiring got wrong, not what the solver did with good input.
pub const COUNTED_FAULTS: u32 = INPUT_FAULTS
    | flags::SEQ_GAP
    | flags::STALE_KINEMATICS
    | flags::SEGMENT_INVALID
    | flags::STREAM_RESTART
    | flags::POSE_IMPLAUSIBLE
    | flags::PLATE_UNASSIGNED;

/// Why a pipeline could not be built.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The muscle model did not load.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// Static optimisation could not be set up for the model and config.
    #[error("static optimisation: {0}")]
    StaticOpt(#[from] StaticOptError),
    /// The configuration does not fit the model (said in full, with the key).
    #[error("{0}")]
    Config(String),
}

/// Frames counted per quality bit (index = bit position), for the bits in
/// [`COUNTED_FAULTS`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FaultCounts {
    /// Plate frames whose frame or leg quality carried each bit.
    pub plate: [u64; 32],
    /// Kinematics frames whose push carried each bit.
    pub kinematics: [u64; 32],
    /// Bumped whenever any count above changes, so a shell can copy them only then.
    pub revision: u64,
}

impl FaultCounts {
    fn count(counts: &mut [u64; 32], revision: &mut u64, quality: u32) {
        let mut bits = quality & COUNTED_FAULTS;
        if bits == 0 {
            return;
        }
        *revision += 1;
        while bits != 0 {
            let bit = bits.trailing_zeros();
            counts[bit as usize] += 1;
            bits &= bits - 1;
        }
    }
}

/// Counters the pipeline keeps; the shell publishes them in `DaemonStatus`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PipelineCounters {
    /// Plate frames processed.
    pub frames_in: u64,
    /// Plate frames missing by seq.
    pub gaps: u64,
    /// Plate frames with an input fault bit.
    pub rejected: u64,
    /// Frames where a computed leg had stale or no kinematics.
    pub stale: u64,
    /// Kinematics frames received.
    pub kinematics_in: u64,
    /// Kinematics frames missing by seq.
    pub kinematics_gaps: u64,
    /// Kinematics frames with a fault (off course, invalid or implausible segment).
    pub kinematics_rejected: u64,
    /// Frames of either stream rejected as off their stream's course.
    pub outliers: u64,
    /// Discontinuities: restarts of either stream, and kinematics going silent in a stance.
    pub discontinuities: u64,
    /// Step events produced.
    pub steps: u64,
    /// Of those, stances ended by a discontinuity (`step_interrupted`).
    pub steps_interrupted: u64,
    /// Leg solves that took a fallback path (cold, Clarabel, held, failed).
    pub fallbacks: u64,
    /// EMG samples of accepted `P/emg` frames given to the EMG processing.
    pub emg_in: u64,
    /// `P/emg` frames refused ([`EmgRefusal`]).
    pub emg_rejected: u64,
    /// EMG samples missing by seq.
    pub emg_gaps: u64,
}

/// What one plate frame produced.
#[derive(Debug, Clone, Copy)]
pub struct PlateOutput {
    /// The knee-load frame to publish (its `t_publish_ns` is left for the shell to stamp).
    pub frame: KneeLoadFrame,
    /// Steps completed at this frame, `[right, left]`.
    pub steps: [Option<StepEvent>; 2],
    /// First peaks confirmed at this frame, `[right, left]`: each stance's, while the foot is
    /// down.
    pub first_peaks: [Option<FirstPeakEvent>; 2],
}

impl PlateOutput {
    /// The output of plate frame `input` before anything is computed: its seq and time, no
    /// load, no step.
    fn of(input: &ForcePlateFrame) -> PlateOutput {
        PlateOutput {
            frame: KneeLoadFrame {
                seq: input.seq,
                t_source_ns: input.t_ns,
                ..KneeLoadFrame::default()
            },
            steps: [None, None],
            first_peaks: [None, None],
        }
    }
}

/// Per-leg gait state.
#[derive(Debug, Clone)]
struct LegState {
    detector: StanceDetector,
    steps: StepAccumulator,
}

/// The pipeline.
pub struct Pipeline {
    /// The EMG channels' processing, when `[emg]` maps any (EMG-informed static optimisation).
    emg: Option<EmgProcessor>,
    /// The EMG estimates current at the plate frame being processed.
    emg_now: EmgActivations,
    emg_max_age_ns: u64,
    /// `[emg]`'s channels, which `P/emg` frames are checked against.
    emg_channels: emg_feed::EmgChannels,
    legs_enabled: [bool; 2],
    geometry: ContactGeometry,
    ml_ratio: MlRatioModel,
    constant_split_medial: f64,
    body_weight_n: f64,
    height_m: f64,
    max_age_ns: u64,
    interpolate: bool,
    stance_threshold_n: f64,
    limits: PlateLimits,
    bounds: [Option<PlateBounds>; MAX_PLATES],
    grf_cutoff_hz: f64,
    plate_rate: RateEstimate,
    plates: [PlateConditioner; MAX_PLATES],
    /// `[plates]`' plate count: a frame declaring more is flagged, its extra plates ignored.
    configured_plates: usize,
    /// When the plate and pose filters have settled from their last disturbance (frame
    /// time, ns), and the seq of the last plate frame the GRF filters took.
    settling: plates::Settling,
    plate_course: StreamCourse,
    kinematics: KinematicsHistory,
    /// Set when the kinematics stream restarted since the last plate frame.
    kinematics_restarted: bool,
    assigner: PlateAssigner,
    legs: [LegState; 2],
    last_output: KneeLoadFrame,
    counters: PipelineCounters,
    faults: FaultCounts,
    statics: StaticOptimisation,
    last_static_inputs: [Option<LegLoadInput>; 2],
    /// Each leg's q̇ from its poses, for `muscle_physiology = "thelen2003"`.
    joint_velocity: [JointVelocity; 2],
}

impl Pipeline {
    /// Builds the pipeline with the embedded gait2392 muscle model.
    pub fn new(cfg: &Config) -> Result<Self, PipelineError> {
        Pipeline::with_model(cfg, MuscleModel::embedded()?)
    }

    /// Builds the pipeline with a loaded muscle model; every buffer it will ever use is
    /// allocated here.
    pub fn with_model(cfg: &Config, model: MuscleModel) -> Result<Self, PipelineError> {
        let s = &cfg.signals;
        let plate_rate = RateEstimate::new(s.plate_rate_hz, 1000.0);
        let coefficients =
            BiquadCoefficients::lowpass_or_identity(s.grf_cutoff_hz, plate_rate.designed_hz());
        let margin = cfg.plates.cop_margin_m.unwrap_or(0.02);
        let mut bounds = [None; MAX_PLATES];
        for (b, surface) in bounds.iter_mut().zip(cfg.plates.surfaces.iter()) {
            *b = Some(PlateBounds::new(&surface.corners_m, margin));
        }
        let mut legs_enabled = [false; 2];
        for leg in cfg.legs() {
            legs_enabled[leg.index()] = true;
        }
        let min_stance_ns = (s.min_stance_ms * 1e6) as u64;
        let leg_state = |leg| LegState {
            detector: StanceDetector::new(
                s.stance_threshold_n + s.stance_hysteresis_n,
                s.stance_threshold_n,
            ),
            steps: StepAccumulator::new(leg, min_stance_ns, cfg.body_weight_n()),
        };
        let course = CourseLimits {
            max_seq_gap: s.max_seq_gap,
            max_time_jump_ns: (s.max_time_jump_ms * 1e6) as u64,
        };
        let pose = PoseLimits {
            max_lab_extent_m: s.max_lab_extent_m,
            max_joint_gap_m: s.max_joint_gap_m,
        };
        Ok(Pipeline {
            emg: EmgProcessor::from_config(cfg),
            emg_now: EmgActivations::default(),
            emg_max_age_ns: (cfg.emg.max_age_ms * 1e6) as u64,
            emg_channels: emg_feed::EmgChannels::of(cfg),
            statics: StaticOptimisation::new(cfg, model)?,
            last_static_inputs: [None, None],
            joint_velocity: [JointVelocity::default(); 2],
            legs_enabled,
            geometry: ContactGeometry::from_config(&cfg.subject.knee),
            ml_ratio: MlRatioModel::preset(cfg.estimators.ml_ratio_preset),
            constant_split_medial: cfg.estimators.constant_split_medial,
            body_weight_n: cfg.body_weight_n(),
            height_m: cfg.subject.height_m,
            max_age_ns: (s.kinematics_max_age_ms * 1e6) as u64,
            interpolate: s.interpolate_kinematics,
            stance_threshold_n: s.stance_threshold_n,
            limits: PlateLimits {
                max_force_n: s.max_force_n,
                loaded_threshold_n: s.stance_threshold_n,
                cop_foot_max_m: cfg.plates.cop_foot_max_m(),
            },
            bounds,
            grf_cutoff_hz: s.grf_cutoff_hz,
            plate_rate,
            plates: [PlateConditioner::new(coefficients); MAX_PLATES],
            configured_plates: cfg.plates.configured_count(),
            settling: plates::Settling::new(&coefficients, plate_rate.designed_hz()),
            plate_course: StreamCourse::new(course),
            kinematics: KinematicsHistory::new(
                s.kinematics_cutoff_hz,
                s.kinematics_rate_hz,
                course,
                pose,
            ),
            kinematics_restarted: false,
            assigner: PlateAssigner::new(&cfg.plates.mapping, cfg.plates.cop_foot_max_m()),
            legs: [leg_state(Leg::Right), leg_state(Leg::Left)],
            last_output: KneeLoadFrame::default(),
            counters: PipelineCounters::default(),
            faults: FaultCounts::default(),
        })
    }

    /// What static optimisation solved for each leg in the last plate frame (`None` for a
    /// leg that was not solved), so benches can replay the same problems.
    pub fn last_static_inputs(&self) -> [Option<LegLoadInput>; 2] {
        self.last_static_inputs
    }

    /// The last plate frame's solve of `leg` when it did not end warm (`frame` is that
    /// frame's output): its problem as filled, its load and its path, for genud's
    /// `--dump-failing`. Copies into fixed-size storage; no heap.
    pub fn failing_solve(&self, frame: &KneeLoadFrame, leg: Leg) -> Option<FailingFrame> {
        let i = leg.index();
        let report = frame.legs[i].solver;
        let path = SolvePath::from_code(report.status).filter(|p| *p != SolvePath::Warm)?;
        Some(FailingFrame {
            seq: frame.seq,
            t_ns: frame.t_source_ns,
            leg,
            path,
            iterations: report.iterations,
            input: self.last_static_inputs[i]?,
            problem: self.statics.problem(leg).clone(),
        })
    }

    /// The contact geometry in use.
    pub fn contact_geometry(&self) -> &ContactGeometry {
        &self.geometry
    }

    /// Ends the session: every open stance comes back with `step_interrupted` (counted), as a
    /// restart of the plate stream ends it. genud calls this on the old pipeline before a new
    /// session's takes over, so a stance a publisher's restart cut short is published, not
    /// dropped with the pipeline.
    pub fn end_session(&mut self) -> [Option<StepEvent>; 2] {
        let mut steps = [None, None];
        self.interrupt_stances(&mut steps, true);
        steps
    }

    /// Takes over `previous`'s counters and step numbering: a pipeline built for a new
    /// session's subject continues the old one's totals, so genud's status and step indices
    /// run on across sessions. Nothing else carries over; the new session starts clean.
    pub fn continue_from(&mut self, previous: &Pipeline) {
        self.counters = previous.counters;
        self.faults = previous.faults;
        // The EMG stream runs on across sessions: its seqs, and what was said about it.
        self.emg_channels.next_seq = previous.emg_channels.next_seq;
        self.emg_channels.last_refusal = previous.emg_channels.last_refusal;
        for (leg, old) in self.legs.iter_mut().zip(&previous.legs) {
            leg.steps.continue_numbering(&old.steps);
        }
    }

    /// The body weight this pipeline computes for, N.
    pub fn body_weight_n(&self) -> f64 {
        self.body_weight_n
    }

    /// Counters since construction.
    pub fn counters(&self) -> &PipelineCounters {
        &self.counters
    }

    /// Frames counted by fault kind since construction.
    pub fn fault_counts(&self) -> &FaultCounts {
        &self.faults
    }

    /// Group delay of the GRF filter at low frequency, s (the timing cost of conditioning).
    pub fn grf_filter_delay_s(&self) -> f64 {
        let fs = self.plate_rate.designed_hz();
        BiquadCoefficients::lowpass_or_identity(self.grf_cutoff_hz, fs).group_delay_s(0.0, fs)
    }

    /// Group delay of the kinematics filter, s.
    pub fn kinematics_filter_delay_s(&self) -> f64 {
        self.kinematics.filter_delay_s()
    }

    /// Estimated plate and kinematics rates, Hz.
    pub fn rates_hz(&self) -> (f64, f64) {
        (self.plate_rate.estimate_hz(), self.kinematics.rate_hz())
    }

    /// Whether the pose that offline processing would pair with a plate frame at
    /// `t_plate_ns` has not arrived yet, and is late by less than `window_ns`: genud then
    /// waits for it (`signals.kinematics_wait_ms`), so that live pairs plates with poses as
    /// offline does even when poses come through a slower path (a tracker, a network bridge).
    pub fn pose_due(&self, t_plate_ns: u64, window_ns: u64) -> bool {
        self.kinematics.sample_due(t_plate_ns, window_ns)
    }

    /// Takes one kinematics frame into the history.
    pub fn push_kinematics(&mut self, frame: &KinematicsFrame) {
        let r = self.kinematics.push(frame);
        self.counters.kinematics_in += 1;
        self.counters.kinematics_gaps = self.counters.kinematics_gaps.saturating_add(r.lost);
        if r.quality & !(flags::SEQ_GAP | flags::STREAM_RESTART) != 0 {
            self.counters.kinematics_rejected += 1;
        }
        if r.quality & flags::STREAM_OUTLIER != 0 {
            self.counters.outliers += 1;
        }
        if r.restarted {
            self.kinematics_restarted = true;
            self.counters.discontinuities += 1;
        }
        if r.restarted || r.lost > 0 {
            // The pose filters start primed, or skip the lost poses: not yet what a
            // continuous stream would give.
            self.settling
                .disturb_kinematics(frame.t_ns, self.kinematics.settling_ns());
        }
        FaultCounts::count(
            &mut self.faults.kinematics,
            &mut self.faults.revision,
            r.quality,
        );
    }

    /// Takes one EMG sample of every channel (`[emg]`'s channels in their order). Without
    /// `[emg]` channels it is ignored.
    pub fn push_emg(&mut self, sample: &EmgSample) {
        if let Some(p) = &mut self.emg {
            p.push(sample);
        }
    }

    /// The EMG estimates the last plate frame was solved with.
    pub fn emg_now(&self) -> &EmgActivations {
        &self.emg_now
    }

    /// `leg`'s muscle activations in the last plate frame that solved it (model order).
    pub fn muscle_activations(&self, leg: Leg) -> &[f64] {
        self.statics.activations(leg)
    }

    /// Processes one plate frame into exactly one knee-load frame, with no time limit
    /// (offline analysis, tests).
    pub fn process_plates(&mut self, input: &ForcePlateFrame) -> PlateOutput {
        self.process_plates_within(input, &mut NoClock)
    }

    /// Processes one plate frame under the shell's `clock`: the static-optimisation solvers
    /// stop and fall back as soon as it says the frame's budget is spent, and each leg's
    /// `solve_ns` is measured on it.
    pub fn process_plates_within(
        &mut self,
        input: &ForcePlateFrame,
        clock: &mut dyn FrameClock,
    ) -> PlateOutput {
        self.counters.frames_in += 1;
        let check = self.plate_course.check(input.seq, input.t_ns);
        // Saturating: a coherent gap may be as long as the seq and clock ranges allow.
        self.counters.gaps = self.counters.gaps.saturating_add(check.lost());
        if !check.accepted() || input.plate_count == 0 {
            return self.republish_unprocessed(input, &check);
        }
        let mut output = PlateOutput::of(input);
        let mut frame_quality =
            check.quality | self.cross_boundaries(check.restarts(), &mut output.steps);
        self.last_static_inputs = [None, None];

        let (aligned, kinematics_quality) = self.align_kinematics(input.t_ns);
        let leg_poses = Leg::BOTH.map(|leg| aligned.as_ref().and_then(|a| a.sample.leg_poses(leg)));
        let feet_xy = Leg::BOTH.map(|leg| aligned.as_ref().and_then(|a| a.sample.foot_xy(leg)));

        let conditioned = self.condition_plates(input, &feet_xy, check.restarts());
        frame_quality |= conditioned.quality;
        if frame_quality & INPUT_FAULTS != 0 {
            self.counters.rejected += 1;
        }
        let loads = self.assign_loads(&conditioned, feet_xy);
        output.frame.t_kinematics_ns = aligned.as_ref().map_or(0, |a| a.sample.t_ns);

        let mut any_stale = false;
        // `plate_unassigned` is the frame's, and each leg's that might own the load.
        let mut all_quality = frame_quality | loads.quality;
        self.emg_now = self.emg.as_ref().map_or_else(EmgActivations::default, |p| {
            p.activations_at(input.t_ns, self.emg_max_age_ns)
        });
        let frame = FrameInputs {
            t_ns: input.t_ns,
            quality: frame_quality | kinematics_quality,
            aligned: aligned.as_ref(),
            leg_poses: &leg_poses,
            loads: &loads,
        };
        for leg in Leg::BOTH {
            let i = leg.index();
            if !self.legs_enabled[i] {
                continue;
            }
            let (out, step, stale) = self.process_leg(leg, &frame, clock);
            any_stale |= stale;
            all_quality |= out.quality;
            output.steps[i] = output.steps[i].or(step);
            output.first_peaks[i] = self.legs[i].steps.take_first_peak();
            output.frame.legs[i] = out;
        }
        output.frame.quality =
            self.close_frame(frame_quality, all_quality, loads.quality, any_stale);
        self.last_output = output.frame;
        output
    }

    /// The poses aligned with a plate frame at `t_ns`, and their quality: none, or stale past
    /// `[signals]`' age limit.
    fn align_kinematics(&self, t_ns: u64) -> (Option<crate::kinematics::AlignedKinematics>, u32) {
        let aligned = self.kinematics.sample_at(t_ns, self.interpolate);
        let quality = match &aligned {
            None => flags::NO_KINEMATICS,
            Some(a) if a.age_ns > self.max_age_ns => flags::STALE_KINEMATICS,
            Some(_) => 0,
        };
        (aligned, quality)
    }

    /// One leg's part of a plate frame: its input flags, its load (mechanics, static
    /// optimisation, contact forces) and its stance, with the quality it ends with; and
    /// whether its inputs alone already exclude it from peaks (stale, for the counters).
    fn process_leg(
        &mut self,
        leg: Leg,
        frame: &FrameInputs<'_>,
        clock: &mut dyn FrameClock,
    ) -> (genu_schemas::LegLoad, Option<StepEvent>, bool) {
        let i = leg.index();
        let pose_missing = frame.leg_poses[i].is_none();
        let mut quality =
            frame.quality | leg_input_quality(leg, frame.aligned, pose_missing, frame.loads);
        let stale = quality & flags::EXCLUDE_FROM_PEAKS != 0;
        let poses = frame.leg_poses[i]
            .as_ref()
            .zip(frame.aligned.map(|a| a.sample.t_ns));
        let mut out = self.leg_load(leg, poses, frame.loads, &mut quality, clock);
        let unowned = frame.loads.unowned[i];
        let step = self.track_stance(leg, frame.t_ns, &out, &mut quality, unowned);
        out.stance = u32::from(self.legs[i].detector.in_stance());
        out.quality = quality;
        (out, step, stale)
    }

    /// The frame's own quality once its legs are done, counting what the frame was: a stance
    /// ended by silent kinematics is a discontinuity of the whole frame, and a frame with a
    /// stale leg is stale.
    fn close_frame(
        &mut self,
        frame_quality: u32,
        all_quality: u32,
        loads_quality: u32,
        any_stale: bool,
    ) -> u32 {
        let silenced = all_quality & flags::STREAM_RESTART & !frame_quality;
        if silenced != 0 {
            self.counters.discontinuities += 1;
        }
        if any_stale {
            self.counters.stale += 1;
        }
        FaultCounts::count(
            &mut self.faults.plate,
            &mut self.faults.revision,
            all_quality,
        );
        frame_quality | silenced | loads_quality
    }
}

/// What every leg of one plate frame shares: its time, the frame's and the kinematics'
/// quality, the aligned poses and the loads assigned to the legs.
struct FrameInputs<'a> {
    t_ns: u64,
    quality: u32,
    aligned: Option<&'a crate::kinematics::AlignedKinematics>,
    leg_poses: &'a [Option<crate::mechanics::LegPoses>; 2],
    loads: &'a plates::LegLoads,
}

/// The flags `leg`'s inputs give it in this frame: its pose missing or implausible in the
/// aligned kinematics, no plate under it, or a load no seen foot could own.
fn leg_input_quality(
    leg: Leg,
    aligned: Option<&crate::kinematics::AlignedKinematics>,
    pose_missing: bool,
    loads: &plates::LegLoads,
) -> u32 {
    let i = leg.index();
    let mut quality = 0;
    if let Some(a) = aligned {
        if pose_missing {
            quality |= flags::SEGMENT_INVALID;
        }
        if a.sample.leg_implausible(leg) {
            quality |= flags::POSE_IMPLAUSIBLE;
        }
    }
    if !loads.has_plate[i] {
        quality |= flags::NO_PLATE;
    }
    if loads.unowned[i] {
        quality |= flags::PLATE_UNASSIGNED;
    }
    quality
}
