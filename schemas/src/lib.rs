//! genu's wire contract: the `#[repr(C)]` payloads that cross iceoryx2 shared memory, the
//! service names, the quality-flag bits and the queue sizes every port agrees on.
//!
//! Everything here is part of the IPC ABI. A change to a payload's layout bumps the `/vN`
//! suffix of its type name, so an old peer fails to connect with `IncompatibleTypes` instead
//! of misreading memory. Conventions follow docs/conventions.md: SI units, Z-up right-handed lab frame,
//! `u64` nanosecond timestamps, anatomical signs mirrored so that a positive number means the
//! same thing on either leg.
//!
//! The crate knows nothing about the pipeline. It depends only on iceoryx2 (and libc for the
//! clock): for the `ZeroCopySend` derive, the service-opening helpers in [`services`] and
//! the ports in [`ports`] that genud and every client share.

pub mod clock;
pub mod emg;
pub mod flags;
pub mod layout;
pub mod markers;
pub mod ports;
pub mod services;
pub mod signals;
pub mod subject;

pub use emg::{EMG_FRAME_SAMPLES, EmgFrame, MAX_EMG_CHANNELS};
pub use markers::{
    LayoutError, MAX_MARKERS, MarkerFrame, MarkerLayout, TRACK_RECALIBRATE, TrackRequest,
};
pub use subject::{MuscleWeight, Subject};

use iceoryx2::prelude::*;

/// Maximum number of force plates in one [`ForcePlateFrame`].
pub const MAX_PLATES: usize = 4;
/// Number of segment poses in a [`KinematicsFrame`] (pelvis + thigh/shank/foot per leg).
pub const SEGMENT_COUNT: usize = 7;

/// A 3-vector in the lab frame (or the frame its field names).
pub type Vec3 = [f64; 3];

/// Which leg. `s` in docs/conventions.md is +1 for [`Leg::Right`] and −1 for [`Leg::Left`].
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Leg {
    /// The right leg, s = +1.
    Right = 0,
    /// The left leg, s = −1.
    Left = 1,
}

impl Leg {
    /// Both legs, in the index order used by every per-leg array on the wire.
    pub const BOTH: [Leg; 2] = [Leg::Right, Leg::Left];

    /// docs/conventions.md's side sign s: +1 right, −1 left.
    pub const fn side_sign(self) -> f64 {
        match self {
            Leg::Right => 1.0,
            Leg::Left => -1.0,
        }
    }

    /// Index into per-leg arrays (`legs[0]` is right, `legs[1]` is left).
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The leg for a per-leg array index or a wire `u32`; `None` for anything else.
    pub const fn from_index(i: u32) -> Option<Leg> {
        match i {
            0 => Some(Leg::Right),
            1 => Some(Leg::Left),
            _ => None,
        }
    }

    /// `right` or `left`, as CSV files and the CLI spell it.
    pub const fn name(self) -> &'static str {
        match self {
            Leg::Right => "right",
            Leg::Left => "left",
        }
    }
}

/// Index of each segment in [`KinematicsFrame::segments`].
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Segment {
    /// Pelvis; origin at the midpoint of the hip centres.
    Pelvis = 0,
    /// Right thigh; origin at the right hip centre.
    ThighRight = 1,
    /// Right shank; origin at the right knee centre.
    ShankRight = 2,
    /// Right foot; origin at the right ankle centre.
    FootRight = 3,
    /// Left thigh; origin at the left hip centre.
    ThighLeft = 4,
    /// Left shank; origin at the left knee centre.
    ShankLeft = 5,
    /// Left foot; origin at the left ankle centre.
    FootLeft = 6,
}

impl Segment {
    /// Every segment, in index order.
    pub const ALL: [Segment; SEGMENT_COUNT] = [
        Segment::Pelvis,
        Segment::ThighRight,
        Segment::ShankRight,
        Segment::FootRight,
        Segment::ThighLeft,
        Segment::ShankLeft,
        Segment::FootLeft,
    ];

    /// `pelvis`, `right thigh`, …, as messages spell it.
    pub const fn name(self) -> &'static str {
        match self {
            Segment::Pelvis => "pelvis",
            Segment::ThighRight => "right thigh",
            Segment::ShankRight => "right shank",
            Segment::FootRight => "right foot",
            Segment::ThighLeft => "left thigh",
            Segment::ShankLeft => "left shank",
            Segment::FootLeft => "left foot",
        }
    }

    /// The thigh, shank and foot of one leg.
    pub const fn of_leg(leg: Leg) -> [Segment; 3] {
        match leg {
            Leg::Right => [Segment::ThighRight, Segment::ShankRight, Segment::FootRight],
            Leg::Left => [Segment::ThighLeft, Segment::ShankLeft, Segment::FootLeft],
        }
    }

    /// Index into [`KinematicsFrame::segments`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// Bit of this segment in [`KinematicsFrame::valid_mask`].
    pub const fn bit(self) -> u32 {
        1 << (self as u32)
    }
}

/// One force plate's reading at one instant.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("genu::PlateReading/v1")]
pub struct PlateReading {
    /// Ground reaction force acting **on the body**, N, lab frame.
    pub force_n: Vec3,
    /// Centre of pressure on the plate surface, m, lab frame. Meaningless when unloaded.
    pub cop_m: Vec3,
    /// Vertical torque about the COP, N·m about lab +Z.
    pub free_moment_nm: f64,
    /// Publisher-side flags: [`flags::PLATE_SATURATED`], [`flags::PLATE_INVALID`]. 0 when clean.
    pub flags: u32,
    /// Reserved, zero.
    pub reserved: u32,
}

/// Force-plate samples, published by acquisition or replay at 1–2 kHz.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("genu::ForcePlateFrame/v1")]
pub struct ForcePlateFrame {
    /// Publisher's frame counter, +1 per frame. A gap is lost input.
    pub seq: u64,
    /// Acquisition time of the sample, ns, on the clock shared with kinematics.
    pub t_ns: u64,
    /// Number of valid entries in `plates` (≤ [`MAX_PLATES`]).
    pub plate_count: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Readings, index = plate number.
    pub plates: [PlateReading; MAX_PLATES],
}

/// A rigid segment pose in the lab frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("genu::SegmentPose/v1")]
pub struct SegmentPose {
    /// Segment origin (its proximal joint centre), m, lab frame.
    pub origin_m: Vec3,
    /// Rotation, **column-major**: `rotation[0..3]` is the segment x axis (anterior) in the lab,
    /// `[3..6]` the y axis (superior), `[6..9]` the z axis (to the subject's right, both legs).
    pub rotation: [f64; 9],
}

impl Default for SegmentPose {
    fn default() -> Self {
        SegmentPose {
            origin_m: [0.0; 3],
            rotation: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        }
    }
}

/// Segment poses, published by a mocap adapter or replay at 100–200 Hz.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("genu::KinematicsFrame/v1")]
pub struct KinematicsFrame {
    /// Publisher's frame counter, +1 per frame.
    pub seq: u64,
    /// Capture time, ns, on the clock shared with the force plates.
    pub t_ns: u64,
    /// Bit `Segment::bit()` set when that segment's pose is valid (tracked) in this frame.
    pub valid_mask: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Poses, index = [`Segment::index`].
    pub segments: [SegmentPose; SEGMENT_COUNT],
}

/// Solver report for one leg's static optimisation in one frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("genu::SolverReport/v1")]
pub struct SolverReport {
    /// The solver path taken: `flags::SOLVER_*` (0 not run, 1 warm, 2 cold, 3 Clarabel,
    /// 4 held, 5 failed).
    pub status: u32,
    /// Active-set iterations used (0 when not run).
    pub iterations: u32,
    /// Wall time of this leg's static optimisation (muscles, QP and envelope), ns, on genud's
    /// monotonic clock. 0 where no clock is given (`genu analyze`, offline tests) or nothing
    /// was solved.
    pub solve_ns: u64,
}

/// Alternative contact-force estimators, published beside the primary one (docs/estimators.md).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("genu::AlternativeEstimates/v1")]
pub struct AlternativeEstimates {
    /// `point_contact_external`: medial force with muscles through the knee centre, N.
    pub external_medial_n: f64,
    /// `point_contact_external`: lateral force, N.
    pub external_lateral_n: f64,
    /// `ml_ratio`: Lundberg 2013 medial fraction × the total, N.
    pub ml_ratio_medial_n: f64,
    /// `constant_split`: the configured medial share (default 0.55) × the total, N.
    pub constant_split_medial_n: f64,
}

/// One leg's result in one plate frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("genu::LegLoad/v1")]
pub struct LegLoad {
    /// Medial tibiofemoral contact force (primary estimator), N, compressive positive.
    pub medial_n: f64,
    /// Lateral tibiofemoral contact force, N.
    pub lateral_n: f64,
    /// Total tibiofemoral contact force along the plateau normal, N.
    pub total_n: f64,
    /// `medial_n / total_n`, 0 when unloaded.
    pub medial_fraction: f64,
    /// External knee adduction moment (varus-producing positive), N·m, shank frame (docs/conventions.md).
    pub kam_nm: f64,
    /// External knee flexion moment (GRF behind the knee positive), N·m, shank frame.
    pub kfm_nm: f64,
    /// Knee flexion angle, rad, flexion positive.
    pub flexion_rad: f64,
    /// Lowest medial force over muscle strategies within (1+ε) of the optimal cost, N.
    pub envelope_min_n: f64,
    /// Highest medial force over those strategies, N.
    pub envelope_max_n: f64,
    /// Alternative estimators.
    pub alternatives: AlternativeEstimates,
    /// Joint angles in gait2392 coordinates, rad, in the order
    /// hip_flexion, hip_adduction, hip_rotation, knee_angle (negative = flexion), ankle_angle.
    pub joint_angles_rad: [f64; 5],
    /// External moment about each gait2392 coordinate axis, N·m, same order as
    /// `joint_angles_rad`. A muscle set balances it with Σ F·r = −moment.
    pub external_coordinate_moments_nm: [f64; 5],
    /// Vertical GRF on this leg after conditioning, N.
    pub vertical_grf_n: f64,
    /// 1 in stance, 0 in swing.
    pub stance: u32,
    /// Quality bits from [`flags`]; 0 when clean.
    pub quality: u32,
    /// Static-optimisation report.
    pub solver: SolverReport,
}

/// genud's output: exactly one per input [`ForcePlateFrame`].
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("genu::KneeLoadFrame/v1")]
pub struct KneeLoadFrame {
    /// The input plate frame's `seq`, so a recorder can prove nothing was lost.
    pub seq: u64,
    /// The input plate frame's `t_ns`.
    pub t_source_ns: u64,
    /// `t_ns` of the kinematics sample used; 0 when none was available.
    pub t_kinematics_ns: u64,
    /// CLOCK_MONOTONIC when genud published this frame, ns.
    pub t_publish_ns: u64,
    /// Frame-level quality bits (input validation); per-leg bits are in `legs[i].quality`.
    pub quality: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// `legs[0]` right, `legs[1]` left.
    pub legs: [LegLoad; 2],
}

/// A completed stance, emitted at toe-off.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("genu::StepEvent/v4")]
pub struct StepEvent {
    /// [`Leg`] as u32: 0 right, 1 left.
    pub leg: u32,
    /// Quality bits: the OR of the stance's frame bits, plus the step bits ([`flags::STEP_SHORT`], [`flags::STEP_INTERRUPTED`], …).
    pub quality: u32,
    /// Per-leg step counter since genud started.
    pub step_index: u64,
    /// Heel-strike time, ns (plate clock).
    pub t_heel_strike_ns: u64,
    /// Toe-off time, ns.
    pub t_toe_off_ns: u64,
    /// First peak of medial force (0–50 % of stance), N.
    pub peak1_medial_n: f64,
    /// Time of the first peak, ns.
    pub t_peak1_ns: u64,
    /// Second peak of medial force (50–100 % of stance), N.
    pub peak2_medial_n: f64,
    /// Time of the second peak, ns.
    pub t_peak2_ns: u64,
    /// Peak external knee adduction moment, N·m.
    pub peak_kam_nm: f64,
    /// Peak external knee flexion moment, N·m.
    pub peak_kfm_nm: f64,
    /// ∫ medial force dt over stance, N·s.
    pub medial_impulse_ns: f64,
    /// First peak of total tibiofemoral contact force (0–50 % of stance), N.
    pub peak1_total_n: f64,
    /// Frames in the stance that entered the peaks (not stale).
    pub frames: u32,
    /// Frames of the stance solved by a fallback (cold, Clarabel, held, failed). The step is
    /// flagged [`flags::SOLVER_FALLBACK`] only when one lies near a peak.
    pub fallback_frames: u32,
    /// The body weight the stance was computed for, N (the session's subject), so a step
    /// carries its own %BW whatever subject came before or after it.
    pub body_weight_n: f64,
}

/// A stance's first medial peak, published while the foot is still down: once the medial
/// force has fallen far enough below its highest value since heel strike that the value
/// stands as the step's first peak (docs/signals.md, "The first peak early"). The full
/// [`StepEvent`] with the same `leg` and `step_index` follows at toe-off.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("genu::FirstPeakEvent/v1")]
pub struct FirstPeakEvent {
    /// [`Leg`] as u32: 0 right, 1 left.
    pub leg: u32,
    /// Quality bits of the stance so far, as a step's are formed ([`StepEvent::quality`]).
    pub quality: u32,
    /// The step index the stance's [`StepEvent`] will carry.
    pub step_index: u64,
    /// Heel-strike time, ns (plate clock).
    pub t_heel_strike_ns: u64,
    /// Time of the first medial peak, ns.
    pub t_peak1_ns: u64,
    /// The plate time of the frame that confirmed the peak, ns.
    pub t_confirmed_ns: u64,
    /// First peak of medial force, N.
    pub peak1_medial_n: f64,
    /// Highest total tibiofemoral contact force so far in the stance, N.
    pub peak1_total_n: f64,
    /// The body weight the stance is computed for, N.
    pub body_weight_n: f64,
}

/// genud's health, published at 1 Hz.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("genu::DaemonStatus/v5")]
pub struct DaemonStatus {
    /// Status message counter.
    pub seq: u64,
    /// Time since genud started, ns.
    pub uptime_ns: u64,
    /// Plate frames received.
    pub frames_in: u64,
    /// Knee-load frames published.
    pub frames_out: u64,
    /// Kinematics frames received.
    pub kinematics_in: u64,
    /// Step events published.
    pub steps_out: u64,
    /// Plate frames missing according to seq gaps (lost input).
    pub gaps: u64,
    /// Plate frames carrying any input-validation flag.
    pub rejected: u64,
    /// Frames published with stale or missing kinematics.
    pub stale: u64,
    /// Leg solves that took a fallback path (cold, Clarabel, held, failed).
    pub fallbacks: u64,
    /// Kinematics frames with a fault (off course, invalid or implausible segment).
    pub kinematics_rejected: u64,
    /// Kinematics frames missing according to seq gaps (lost input).
    pub kinematics_gaps: u64,
    /// Frames of either stream rejected as far off their stream's course (`stream_outlier`).
    pub outliers: u64,
    /// Discontinuities: restarts of either stream, and kinematics falling silent in a stance.
    pub discontinuities: u64,
    /// Step events ended by a discontinuity (`step_interrupted`), of `steps_out`.
    pub steps_interrupted: u64,
    /// Plate frames held for a pose that was due but had not arrived
    /// (`signals.kinematics_wait_ms`).
    pub kinematics_waits: u64,
    /// Of those, frames whose pose did not come within the wait (they used the pose before).
    pub kinematics_wait_timeouts: u64,
    /// Knee-load or step sends that iceoryx2 refused (then `frames_out` < `frames_in`).
    pub publish_errors: u64,
    /// Frames whose receive→publish time exceeded the solver budget.
    pub deadline_misses: u64,
    /// Latency records the hot thread dropped because the housekeeping queue was full.
    pub latency_records_dropped: u64,
    /// Heap allocations made by genu's hot-loop code after warm-up (stays 0).
    pub hot_loop_allocations: u64,
    /// Heap allocations inside iceoryx2's publish calls after warm-up: iceoryx2 0.10
    /// allocates one small `Rc` per loaned sample, freed at send.
    pub ipc_allocations: u64,
    /// Receive→publish latency percentiles over the last reporting window, ns.
    pub latency_p50_ns: u64,
    /// 99th percentile, ns.
    pub latency_p99_ns: u64,
    /// 99.9th percentile, ns.
    pub latency_p999_ns: u64,
    /// Maximum, ns.
    pub latency_max_ns: u64,
    /// Same percentiles since start-up, ns.
    pub latency_total_p99_ns: u64,
    /// Subscribers connected to `knee_load` as of the last publish.
    pub knee_load_subscribers: u32,
    /// Wait strategy: 0 event, 1 spin, 2 hybrid.
    pub wait_strategy: u32,
    /// FNV-1a hash of the resolved configuration.
    pub config_hash: u64,
    /// The body weight genud computes with, N (its config's or the session's subject's), so
    /// clients can report %BW.
    pub body_weight_n: f64,
    /// The body height genud computes with, m, so clients can report %BW·Ht.
    pub height_m: f64,
    /// `session_id` of the [`Subject`] in force; 0 while genud runs its config's subject.
    pub subject_session_id: u64,
    /// Subjects on `P/subject` that genud refused (each reported once in its log).
    pub subjects_rejected: u64,
    /// EMG samples received on `P/emg` and given to the pipeline, in frames it accepted.
    pub emg_in: u64,
    /// `P/emg` frames refused: channels other than `[emg.muscles]` maps, or a malformed frame.
    pub emg_rejected: u64,
    /// EMG samples missing according to `P/emg`'s seqs (lost input).
    pub emg_gaps: u64,
    /// The name of the subject in force, UTF-8, zero-padded; empty for the config's.
    pub subject_name: [u8; subject::SUBJECT_NAME_BYTES],
}

// The ABI is fixed: these asserts fail the build if a field change moves the layout.
const _: () = {
    use core::mem::{align_of, size_of};
    assert!(size_of::<PlateReading>() == 64);
    assert!(size_of::<ForcePlateFrame>() == 24 + 64 * MAX_PLATES);
    assert!(size_of::<SegmentPose>() == 96);
    assert!(size_of::<KinematicsFrame>() == 24 + 96 * SEGMENT_COUNT);
    assert!(size_of::<SolverReport>() == 16);
    assert!(size_of::<AlternativeEstimates>() == 32);
    assert!(size_of::<LegLoad>() == 72 + 32 + 80 + 8 + 8 + 16);
    assert!(size_of::<KneeLoadFrame>() == 40 + 2 * size_of::<LegLoad>());
    assert!(size_of::<StepEvent>() == 112);
    assert!(size_of::<FirstPeakEvent>() == 64);
    assert!(
        size_of::<DaemonStatus>() == 8 * 27 + 8 + 8 + 16 + 16 + 24 + subject::SUBJECT_NAME_BYTES
    );
    assert!(size_of::<EmgFrame>() == 24 + (8 + 4 + 8 * MAX_EMG_CHANNELS) * EMG_FRAME_SAMPLES);
    assert!(align_of::<EmgFrame>() == 8);
    assert!(align_of::<ForcePlateFrame>() == 8);
    assert!(align_of::<KinematicsFrame>() == 8);
    assert!(align_of::<KneeLoadFrame>() == 8);
    assert!(align_of::<StepEvent>() == 8);
    assert!(align_of::<FirstPeakEvent>() == 8);
    assert!(align_of::<DaemonStatus>() == 8);
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_are_versioned() {
        // SAFETY: type_name() is an unsafe trait fn only because implementors promise layout;
        // reading the name has no preconditions.
        let names = unsafe {
            [
                ForcePlateFrame::type_name(),
                KinematicsFrame::type_name(),
                KneeLoadFrame::type_name(),
                StepEvent::type_name(),
                DaemonStatus::type_name(),
                MarkerFrame::type_name(),
                MarkerLayout::type_name(),
                TrackRequest::type_name(),
                Subject::type_name(),
                MuscleWeight::type_name(),
                EmgFrame::type_name(),
            ]
        };
        for n in names {
            let version = n.rsplit_once("/v").map(|(_, v)| v);
            assert!(
                n.starts_with("genu::")
                    && version
                        .is_some_and(|v| !v.is_empty() && v.bytes().all(|b| b.is_ascii_digit())),
                "{n}"
            );
        }
    }

    #[test]
    fn leg_round_trips_through_index() {
        for leg in Leg::BOTH {
            assert_eq!(Leg::from_index(leg.index() as u32), Some(leg));
        }
        assert_eq!(Leg::from_index(2), None);
        assert_eq!(Leg::Right.side_sign(), 1.0);
        assert_eq!(Leg::Left.side_sign(), -1.0);
    }
}
