//! The per-frame pipeline (DESIGN §5): validate → condition → align → assign → mechanics →
//! contact estimators → gait, one [`KneeLoadFrame`] out for every [`ForcePlateFrame`] in.
//!
//! Pure and deterministic: time comes only from the frames, there is no I/O, and after
//! [`Pipeline::new`] nothing allocates. The same type runs live in genud, offline in
//! `genu analyze`, in tests and in benches.
//!
//! Each loaded leg with kinematics is solved by static optimisation over the gait2392 muscles
//! (`static_opt`); its contact forces are `point_contact` with muscles. Swing legs carry no
//! contact force and no solver run.

use nalgebra::Vector3;

use genu_schemas::{
    ForcePlateFrame, KinematicsFrame, KneeLoadFrame, Leg, LegLoad, MAX_PLATES, PlateReading,
    SolverReport, StepEvent, flags,
};

use crate::assign::PlateAssigner;
use crate::config::Config;
use crate::contact::{ContactForces, ContactGeometry, MlRatioModel, point_contact_external};
use crate::filter::{BiquadCoefficients, FilterBank, RateEstimate};
use crate::gait::{Phase, StanceDetector, StanceSample, StepAccumulator, Transition};
use crate::kinematics::KinematicsHistory;
use crate::mechanics::{self, Wrench};
use crate::muscles::{ModelError, MuscleModel, SegmentLengths};
use crate::qp::QpError;
use crate::static_opt::{LegLoadInput, SolvePath, StaticOptimisation};
use crate::validate::{self, PlateBounds, PlateLimits, SequenceTracker};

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

/// Bits that describe a bad input frame (counted as `rejected`).
const INPUT_FAULTS: u32 = flags::NON_FINITE
    | flags::FORCE_RANGE
    | flags::COP_OUTSIDE
    | flags::NON_MONOTONIC_TIME
    | flags::DUPLICATE_SEQ
    | flags::PLATE_FLAGGED;

/// A silence longer than this between plate frames breaks stance tracking: the stance in
/// progress is abandoned rather than summarised across the hole.
const MAX_PLATE_SILENCE_NS: u64 = 200_000_000;

/// Why a pipeline could not be built.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The muscle model did not load.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The static-optimisation problem could not be sized for the model.
    #[error("static optimisation: {0}")]
    Qp(#[from] QpError),
}

/// Reserve moment above which a frame is flagged `reserves_used`, N·m.
const RESERVE_FLAG_NM: f64 = 1.0;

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
    /// Kinematics frames with a fault (time not advancing, invalid segment).
    pub kinematics_rejected: u64,
    /// Step events produced.
    pub steps: u64,
    /// Leg solves that took a fallback path (cold, Clarabel, held, failed).
    pub fallbacks: u64,
}

/// What one plate frame produced.
#[derive(Debug, Clone, Copy)]
pub struct PlateOutput {
    /// The knee-load frame to publish (its `t_publish_ns` is left for the shell to stamp).
    pub frame: KneeLoadFrame,
    /// Steps completed at this frame, `[right, left]`.
    pub steps: [Option<StepEvent>; 2],
}

/// Conditioning state of one plate.
#[derive(Debug, Clone, Copy)]
struct PlateConditioner {
    filter: FilterBank<7>,
    held_cop_m: [f64; 3],
    raw_loaded: bool,
}

const CH_COP: usize = 3;
const CH_FREE_MOMENT: usize = 6;

/// A plate's conditioned reading.
#[derive(Debug, Clone, Copy, Default)]
struct ConditionedPlate {
    force_n: Vector3<f64>,
    cop_m: Vector3<f64>,
    free_moment_nm: f64,
    loaded: bool,
}

impl PlateConditioner {
    fn new(c: BiquadCoefficients) -> Self {
        PlateConditioner {
            filter: FilterBank::new(c),
            held_cop_m: [0.0; 3],
            raw_loaded: false,
        }
    }

    /// DESIGN §5.2: below the stance threshold zero the force and hold the COP, before and
    /// after the low-pass, so the COP cannot blow up at heel strike and toe-off.
    fn condition(
        &mut self,
        r: &PlateReading,
        hold_cop: bool,
        threshold_n: f64,
    ) -> ConditionedPlate {
        let loaded = r.force_n[2] > threshold_n;
        let mut v = [0.0; 7];
        if loaded {
            v[..3].copy_from_slice(&r.force_n);
            v[CH_FREE_MOMENT] = r.free_moment_nm;
            if !hold_cop {
                if !self.raw_loaded {
                    // A new contact starts where it lands, not where the last one left.
                    for k in 0..3 {
                        self.filter.reset_channel(CH_COP + k, r.cop_m[k]);
                    }
                }
                self.held_cop_m = r.cop_m;
            }
        }
        self.raw_loaded = loaded;
        v[CH_COP..CH_COP + 3].copy_from_slice(&self.held_cop_m);
        self.filter.step(&mut v);
        if v[2] > threshold_n {
            ConditionedPlate {
                force_n: Vector3::new(v[0], v[1], v[2]),
                cop_m: Vector3::new(v[CH_COP], v[CH_COP + 1], v[CH_COP + 2]),
                free_moment_nm: v[CH_FREE_MOMENT],
                loaded: true,
            }
        } else {
            ConditionedPlate {
                cop_m: Vector3::from(self.held_cop_m),
                ..ConditionedPlate::default()
            }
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
    sequence: SequenceTracker,
    kinematics: KinematicsHistory,
    assigner: PlateAssigner,
    legs: [LegState; 2],
    last_output: KneeLoadFrame,
    counters: PipelineCounters,
    statics: StaticOptimisation,
    last_static_inputs: [Option<LegLoadInput>; 2],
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
            BiquadCoefficients::butterworth_lowpass(s.grf_cutoff_hz, plate_rate.designed_hz());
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
            steps: StepAccumulator::new(leg, min_stance_ns),
        };
        Ok(Pipeline {
            statics: StaticOptimisation::new(cfg, model)?,
            last_static_inputs: [None, None],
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
            },
            bounds,
            grf_cutoff_hz: s.grf_cutoff_hz,
            plate_rate,
            plates: [PlateConditioner::new(coefficients); MAX_PLATES],
            sequence: SequenceTracker::default(),
            kinematics: KinematicsHistory::new(s.kinematics_cutoff_hz, s.kinematics_rate_hz),
            assigner: PlateAssigner::new(&cfg.plates.mapping),
            legs: [leg_state(Leg::Right), leg_state(Leg::Left)],
            last_output: KneeLoadFrame::default(),
            counters: PipelineCounters::default(),
        })
    }

    /// What static optimisation solved for each leg in the last plate frame (`None` for a
    /// leg that was not solved), so benches can replay the same problems.
    pub fn last_static_inputs(&self) -> [Option<LegLoadInput>; 2] {
        self.last_static_inputs
    }

    /// The contact geometry in use.
    pub fn contact_geometry(&self) -> &ContactGeometry {
        &self.geometry
    }

    /// Counters since construction.
    pub fn counters(&self) -> &PipelineCounters {
        &self.counters
    }

    /// Group delay of the GRF filter at low frequency, s (the timing cost of conditioning).
    pub fn grf_filter_delay_s(&self) -> f64 {
        let fs = self.plate_rate.designed_hz();
        BiquadCoefficients::butterworth_lowpass(self.grf_cutoff_hz, fs).group_delay_s(0.0, fs)
    }

    /// Group delay of the kinematics filter, s.
    pub fn kinematics_filter_delay_s(&self) -> f64 {
        self.kinematics.filter_delay_s()
    }

    /// Estimated plate and kinematics rates, Hz.
    pub fn rates_hz(&self) -> (f64, f64) {
        (self.plate_rate.estimate_hz(), self.kinematics.rate_hz())
    }

    /// Takes one kinematics frame into the history.
    pub fn push_kinematics(&mut self, frame: &KinematicsFrame) {
        let r = self.kinematics.push(frame);
        self.counters.kinematics_in += 1;
        // A publisher may jump its seq anywhere (a restart, a bug, garbage); the counters
        // saturate rather than overflow, which would panic in a debug build.
        self.counters.kinematics_gaps = self.counters.kinematics_gaps.saturating_add(r.lost);
        if r.quality & !flags::SEQ_GAP != 0 {
            self.counters.kinematics_rejected += 1;
        }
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
        let previous_t = self.sequence.last_t_ns();
        let check = self.sequence.check(input.seq, input.t_ns);
        self.counters.gaps = self.counters.gaps.saturating_add(check.lost); // see push_kinematics
        let mut frame_quality = check.quality;

        if !check.advances_time {
            // Time did not move: republish the last state under this seq, flagged, without
            // letting the frame into the filters or the gait state.
            self.counters.rejected += 1;
            let mut frame = self.last_output;
            frame.seq = input.seq;
            frame.t_source_ns = input.t_ns;
            frame.quality |= frame_quality;
            for leg in frame.legs.iter_mut() {
                leg.quality |= frame_quality;
            }
            return PlateOutput {
                frame,
                steps: [None, None],
            };
        }

        self.last_static_inputs = [None, None];
        let silence_ns = previous_t.map_or(0, |p| input.t_ns - p);
        if silence_ns > MAX_PLATE_SILENCE_NS {
            for leg in self.legs.iter_mut() {
                leg.detector.reset();
                leg.steps.abandon();
            }
        }
        if let Some(hz) = self.plate_rate.observe(input.t_ns) {
            let c = BiquadCoefficients::butterworth_lowpass(self.grf_cutoff_hz, hz);
            for p in self.plates.iter_mut() {
                p.filter.set_coefficients(c);
            }
        }

        let plate_count = input.plate_count as usize;
        if plate_count > MAX_PLATES {
            frame_quality |= flags::PLATE_FLAGGED;
        }
        let plate_count = plate_count.min(MAX_PLATES);
        let mut conditioned = [ConditionedPlate::default(); MAX_PLATES];
        for (i, c) in conditioned.iter_mut().enumerate().take(plate_count) {
            let checked =
                validate::check_plate(&input.plates[i], &self.limits, self.bounds[i].as_ref());
            frame_quality |= checked.quality;
            *c = self.plates[i].condition(
                &checked.reading,
                checked.hold_cop,
                self.stance_threshold_n,
            );
        }
        if frame_quality & INPUT_FAULTS != 0 {
            self.counters.rejected += 1;
        }

        let aligned = self.kinematics.sample_at(input.t_ns, self.interpolate);
        let kinematics_quality = match &aligned {
            None => flags::NO_KINEMATICS,
            Some(a) if a.age_ns > self.max_age_ns => flags::STALE_KINEMATICS,
            Some(_) => 0,
        };
        let leg_poses = Leg::BOTH.map(|leg| aligned.as_ref().and_then(|a| a.sample.leg_poses(leg)));
        let ankles_xy = leg_poses.map(|p| p.map(|p| [p.foot.origin_m.x, p.foot.origin_m.y]));

        let mut loads = [Wrench::default(); 2];
        let mut has_plate = [false; 2];
        let mut unowned_load = false;
        for (i, c) in conditioned.iter().enumerate().take(plate_count) {
            let cop_xy = [c.cop_m.x, c.cop_m.y];
            match self.assigner.assign(i, c.loaded, cop_xy, ankles_xy) {
                Some(leg) if c.loaded => {
                    loads[leg.index()].add_plate(c.force_n, c.cop_m, c.free_moment_nm);
                    has_plate[leg.index()] = true;
                }
                None if c.loaded && self.assigner.is_auto() => unowned_load = true,
                _ => {}
            }
        }
        if unowned_load {
            // Some foot is loaded but we cannot tell which: neither leg may be taken to be in
            // swing, or the next loading would count as a heel strike it was not.
            for leg in self.legs.iter_mut() {
                leg.detector.forget();
                leg.steps.abandon();
            }
        }

        let mut output = PlateOutput {
            frame: KneeLoadFrame {
                seq: input.seq,
                t_source_ns: input.t_ns,
                t_kinematics_ns: aligned.as_ref().map_or(0, |a| a.sample.t_ns),
                t_publish_ns: 0,
                quality: frame_quality,
                reserved: 0,
                legs: [LegLoad::default(); 2],
            },
            steps: [None, None],
        };
        let mut any_stale = false;
        for leg in Leg::BOTH {
            let i = leg.index();
            if !self.legs_enabled[i] {
                continue;
            }
            let mut quality = frame_quality | kinematics_quality;
            if aligned.is_some() && leg_poses[i].is_none() {
                quality |= flags::SEGMENT_INVALID;
            }
            if !has_plate[i] {
                quality |= flags::NO_PLATE;
            }
            any_stale |= quality & flags::EXCLUDE_FROM_PEAKS != 0;
            let load = &loads[i];
            let mut out = LegLoad {
                vertical_grf_n: load.force_n.z,
                solver: SolverReport {
                    status: flags::SOLVER_NOT_RUN,
                    iterations: 0,
                    solve_ns: 0,
                },
                ..LegLoad::default()
            };
            let mut solved = false;
            if let Some(poses) = &leg_poses[i] {
                let angles = mechanics::joint_angles(leg, poses);
                let knee = mechanics::knee_moments(leg, &poses.shank, load);
                let external = if has_plate[i] {
                    point_contact_external(&self.geometry, leg, &knee.force_shank_n, knee.kam_nm)
                } else {
                    ContactForces::default()
                };
                let moments = mechanics::external_coordinate_moments(leg, poses, &angles, load);
                out.kam_nm = knee.kam_nm;
                out.kfm_nm = knee.kfm_nm;
                out.flexion_rad = angles.knee_flexion();
                out.joint_angles_rad = angles.to_array();
                out.external_coordinate_moments_nm = moments;
                out.alternatives.external_medial_n = external.medial_n;
                out.alternatives.external_lateral_n = external.lateral_n;
                let contact = if has_plate[i] {
                    let input = LegLoadInput {
                        q_rad: angles.to_array(),
                        external_moments_nm: moments,
                        external_axial_n: external.total_n,
                        kam_nm: knee.kam_nm,
                        segment_lengths: SegmentLengths::from_poses(poses),
                    };
                    self.last_static_inputs[i] = Some(input);
                    solved = true;
                    let started_ns = clock.now_ns();
                    let so = self
                        .statics
                        .solve_leg(leg, &input, &self.geometry, &mut || clock.budget_spent());
                    out.solver = SolverReport {
                        status: so.path.code(),
                        iterations: so.iterations,
                        solve_ns: clock.now_ns().saturating_sub(started_ns),
                    };
                    if so.path != SolvePath::Warm {
                        quality |= flags::SOLVER_FALLBACK;
                        self.counters.fallbacks += 1;
                    }
                    if so.path == SolvePath::Failed {
                        quality |= flags::NO_MUSCLES;
                    }
                    if so.reserve_moment_nm > RESERVE_FLAG_NM {
                        quality |= flags::RESERVES_USED;
                    }
                    if so.clamped_coordinates != 0 {
                        quality |= flags::MUSCLE_RANGE;
                    }
                    if so.envelope_approximate {
                        quality |= flags::ENVELOPE_APPROXIMATE;
                    }
                    out.envelope_min_n = so.envelope_n.0;
                    out.envelope_max_n = so.envelope_n.1;
                    so.contact
                } else {
                    out.envelope_min_n = 0.0;
                    out.envelope_max_n = 0.0;
                    ContactForces::default()
                };
                out.medial_n = contact.medial_n;
                out.lateral_n = contact.lateral_n;
                out.total_n = contact.total_n;
                out.medial_fraction = contact.medial_fraction();
                out.alternatives.ml_ratio_medial_n =
                    self.ml_ratio
                        .medial_share(knee.kam_nm, self.body_weight_n, self.height_m)
                        * contact.total_n;
                out.alternatives.constant_split_medial_n =
                    self.constant_split_medial * contact.total_n;
            }

            if !solved {
                self.statics.leg_unloaded(leg);
            }
            let state = &mut self.legs[i];
            let transition = if unowned_load {
                Transition::None
            } else {
                state.detector.update(load.force_n.z)
            };
            match transition {
                Transition::HeelStrike => state.steps.heel_strike(input.t_ns),
                Transition::ToeOff => {
                    output.steps[i] = state.steps.toe_off(input.t_ns);
                    if output.steps[i].is_some() {
                        self.counters.steps += 1;
                    }
                }
                Transition::None => {}
            }
            if state.detector.phase() == Phase::Stance {
                state.steps.add(StanceSample {
                    t_ns: input.t_ns,
                    medial_n: out.medial_n,
                    kam_nm: out.kam_nm,
                    kfm_nm: out.kfm_nm,
                    quality,
                });
            }
            out.stance = u32::from(state.detector.in_stance());
            out.quality = quality;
            output.frame.legs[i] = out;
        }
        if any_stale {
            self.counters.stale += 1;
        }
        self.last_output = output.frame;
        output
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use genu_schemas::{SEGMENT_COUNT, SegmentPose};

    /// Upright subject facing lab +X; right knee at y = −0.1, left at +0.1.
    fn standing_kinematics(seq: u64, t_ns: u64) -> KinematicsFrame {
        // Segment axes: x = lab X, y = lab Z, z = −lab Y (subject's right).
        let rotation = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0];
        let mut f = KinematicsFrame {
            seq,
            t_ns,
            valid_mask: (1 << SEGMENT_COUNT) - 1,
            ..Default::default()
        };
        let origins = [
            [0.0, 0.0, 0.9],
            [0.0, -0.1, 0.9],
            [0.0, -0.1, 0.5],
            [0.0, -0.1, 0.08],
            [0.0, 0.1, 0.9],
            [0.0, 0.1, 0.5],
            [0.0, 0.1, 0.08],
        ];
        for (s, o) in f.segments.iter_mut().zip(origins) {
            *s = SegmentPose {
                origin_m: o,
                rotation,
            };
        }
        f
    }

    fn plates(seq: u64, t_ns: u64, right_fz: f64, left_fz: f64) -> ForcePlateFrame {
        let mut f = ForcePlateFrame {
            seq,
            t_ns,
            plate_count: 2,
            ..Default::default()
        };
        // COP 2 cm medial of each knee.
        f.plates[0].force_n = [0.0, 0.0, right_fz];
        f.plates[0].cop_m = [0.0, -0.08, 0.0];
        f.plates[1].force_n = [0.0, 0.0, left_fz];
        f.plates[1].cop_m = [0.0, 0.08, 0.0];
        f
    }

    fn fixed_config() -> Config {
        Config::from_toml("[plates]\nmapping = [\"right\", \"left\"]\n", "<t>").unwrap()
    }

    #[test]
    fn standing_subject_gives_symmetric_medial_loads() {
        let mut p = Pipeline::new(&fixed_config()).unwrap();
        let mut last = None;
        for i in 0..400u64 {
            let t = i * 1_000_000;
            if i % 10 == 0 {
                p.push_kinematics(&standing_kinematics(i / 10, t));
            }
            last = Some(p.process_plates(&plates(i, t, 400.0, 400.0)));
        }
        let out = last.unwrap().frame;
        for leg in out.legs {
            // KAM = 400 N × 0.02 m = 8 N·m: without muscles F_M = 200 + 8/0.04 = 400, F_L = 0.
            assert!((leg.kam_nm - 8.0).abs() < 1e-6, "{leg:?}");
            assert!((leg.alternatives.external_medial_n - 400.0).abs() < 1e-6);
            assert!(leg.alternatives.external_lateral_n.abs() < 1e-6);
            assert!(leg.kfm_nm.abs() < 1e-9);
            // With muscles: solved warm, the muscles add compression, the split adds up, and
            // the envelope brackets the optimum.
            assert_eq!(leg.solver.status, flags::SOLVER_WARM, "{leg:?}");
            assert!(leg.total_n > 400.0, "{}", leg.total_n);
            assert!((leg.medial_n + leg.lateral_n - leg.total_n).abs() < 1e-6);
            assert!(leg.medial_n >= -1e-6 && leg.lateral_n >= -1e-6);
            assert!(
                leg.envelope_min_n <= leg.medial_n + 1e-9
                    && leg.medial_n <= leg.envelope_max_n + 1e-9
            );
            assert_eq!(leg.quality & flags::NO_MUSCLES, 0);
            assert_eq!(leg.stance, 1);
        }
        assert_eq!(p.counters().frames_in, 400);
        assert_eq!(p.counters().rejected, 0);
    }

    #[test]
    fn kinematics_scaling_uses_each_frames_segment_lengths() {
        let run = |scaling: &str| {
            let text = format!(
                "[subject]\nmuscle_scaling = \"{scaling}\"\n[plates]\nmapping = [\"right\", \"left\"]\n"
            );
            let mut p = Pipeline::new(&Config::from_toml(&text, "<t>").unwrap()).unwrap();
            let mut last = None;
            for i in 0..200u64 {
                let t = i * 1_000_000;
                if i % 10 == 0 {
                    p.push_kinematics(&standing_kinematics(i / 10, t));
                }
                last = Some(p.process_plates(&plates(i, t, 400.0, 400.0)).frame);
            }
            last.unwrap().legs[0]
        };
        let (off, scaled) = (run("off"), run("kinematics"));
        assert_eq!(scaled.solver.status, flags::SOLVER_WARM);
        // This subject's thigh (0.40 m) and shank (0.42 m) differ from gait2392's.
        assert!(
            (off.total_n - scaled.total_n).abs() > 1e-6,
            "{} {}",
            off.total_n,
            scaled.total_n
        );
    }

    #[test]
    fn bad_input_is_flagged_counted_and_never_fatal() {
        let mut p = Pipeline::new(&fixed_config()).unwrap();
        p.push_kinematics(&standing_kinematics(0, 0));
        assert_eq!(
            p.process_plates(&plates(0, 1_000_000, 400.0, 400.0))
                .frame
                .quality,
            0
        );

        let mut nan = plates(1, 2_000_000, f64::NAN, 400.0);
        nan.plates[1].cop_m[0] = f64::INFINITY;
        let out = p.process_plates(&nan).frame;
        assert_ne!(out.quality & flags::NON_FINITE, 0);
        assert!(
            out.legs
                .iter()
                .all(|l| l.medial_n.is_finite() && l.kam_nm.is_finite())
        );

        let back = p.process_plates(&plates(2, 1_500_000, 400.0, 400.0)).frame;
        assert_ne!(back.quality & flags::NON_MONOTONIC_TIME, 0);
        assert_eq!(back.seq, 2);

        let dup = p.process_plates(&plates(2, 1_500_000, 400.0, 400.0)).frame;
        assert_ne!(dup.quality & flags::DUPLICATE_SEQ, 0);

        let gap = p.process_plates(&plates(10, 4_000_000, 400.0, 400.0)).frame;
        assert_ne!(gap.quality & flags::SEQ_GAP, 0);

        let mut count = plates(11, 5_000_000, 400.0, 400.0);
        count.plate_count = 99;
        assert_ne!(
            p.process_plates(&count).frame.quality & flags::PLATE_FLAGGED,
            0
        );

        let c = p.counters();
        assert_eq!(c.frames_in, 6);
        assert_eq!(c.gaps, 7);
        assert_eq!(c.rejected, 4, "{c:?}");
    }

    #[test]
    fn regression_seq_jumps_near_u64_max_saturate_the_gap_counters() {
        // fuzz/seeds/plate_frame/regression-5775bce9979f: two jumps of almost 2⁶⁴ overflowed.
        let mut p = Pipeline::new(&fixed_config()).unwrap();
        let mut t = 0;
        for seq in [0, u64::MAX, 0, u64::MAX] {
            t += 10_000_000;
            p.push_kinematics(&standing_kinematics(seq, t));
            let out = p.process_plates(&plates(seq, t, 400.0, 400.0));
            assert_eq!(out.frame.seq, seq);
        }
        let c = p.counters();
        assert_eq!(c.gaps, u64::MAX);
        assert_eq!(c.kinematics_gaps, u64::MAX);
    }

    #[test]
    fn missing_and_stale_kinematics_are_flagged() {
        let mut p = Pipeline::new(&fixed_config()).unwrap();
        let none = p.process_plates(&plates(0, 1_000_000, 400.0, 400.0)).frame;
        assert!(
            none.legs
                .iter()
                .all(|l| l.quality & flags::NO_KINEMATICS != 0)
        );
        p.push_kinematics(&standing_kinematics(0, 1_500_000));
        let fresh = p.process_plates(&plates(1, 2_000_000, 400.0, 400.0)).frame;
        assert!(
            fresh
                .legs
                .iter()
                .all(|l| l.quality & flags::EXCLUDE_FROM_PEAKS == 0)
        );
        let stale = p
            .process_plates(&plates(2, 100_000_000, 400.0, 400.0))
            .frame;
        assert!(
            stale
                .legs
                .iter()
                .all(|l| l.quality & flags::STALE_KINEMATICS != 0)
        );
        assert_eq!(stale.t_kinematics_ns, 1_500_000);
        assert_eq!(p.counters().stale, 2);
    }

    #[test]
    fn identical_input_gives_identical_output() {
        let run = || {
            let mut p = Pipeline::new(&Config::default()).unwrap();
            let mut outs = Vec::new();
            for i in 0..300u64 {
                let t = i * 1_000_000;
                if i % 10 == 3 {
                    p.push_kinematics(&standing_kinematics(i / 10, t));
                }
                let fz = 400.0 + 300.0 * ((i as f64) * 0.02).sin();
                outs.push(p.process_plates(&plates(i, t, fz, 800.0 - fz)).frame);
            }
            outs
        };
        let a = run();
        let b = run();
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
    }
}
