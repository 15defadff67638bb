//! Quality and status bits carried in `quality`, `flags` and `status` fields.
//!
//! A bit set means "published, but read with care". 0 is a clean sample. The same
//! numbers appear in CSV `quality` columns, so they are stable: add bits, never renumber.

// --- PlateReading::flags (set by the publisher) ---
/// The acquisition reported a saturated channel.
pub const PLATE_SATURATED: u32 = 1 << 0;
/// The publisher marked this plate's reading invalid.
pub const PLATE_INVALID: u32 = 1 << 1;

// --- KneeLoadFrame::quality and LegLoad::quality (set by genud) ---
/// Contact forces come from `point_contact_external` (muscles assumed to pass through the
/// knee centre) because static optimisation failed with no earlier solution to hold.
pub const NO_MUSCLES: u32 = 1 << 0;
/// An input value was NaN or infinite; the reading was replaced by zero load.
pub const NON_FINITE: u32 = 1 << 1;
/// |F| exceeded the plausible range (default 10 kN); the reading was replaced by zero load.
pub const FORCE_RANGE: u32 = 1 << 2;
/// The COP lay outside the configured plate surface; the COP was held.
pub const COP_OUTSIDE: u32 = 1 << 3;
/// `t_ns` did not increase against the previous plate frame.
pub const NON_MONOTONIC_TIME: u32 = 1 << 4;
/// `seq` repeated or went backwards (duplicate or replayed frame).
pub const DUPLICATE_SEQ: u32 = 1 << 5;
/// `seq` jumped forward: earlier frames were lost (counted in `DaemonStatus::gaps`).
pub const SEQ_GAP: u32 = 1 << 6;
/// The newest kinematics sample is older than `kinematics_max_age_ms`.
pub const STALE_KINEMATICS: u32 = 1 << 7;
/// No kinematics sample at or before the plate time; moments are not computed.
pub const NO_KINEMATICS: u32 = 1 << 8;
/// A segment this leg needs was marked invalid (occluded) in the kinematics frame.
pub const SEGMENT_INVALID: u32 = 1 << 9;
/// `plate_count` exceeded `MAX_PLATES`, or a plate's publisher flags were set.
pub const PLATE_FLAGGED: u32 = 1 << 10;
/// No plate is assigned to this leg in this frame (not an error in swing).
pub const NO_PLATE: u32 = 1 << 11;
/// The static-optimisation solution did not come from the warm active-set solve (cold,
/// Clarabel, held or failed: see `SolverReport::status`).
pub const SOLVER_FALLBACK: u32 = 1 << 12;
/// A reserve actuator carried more than its strength (activation |ρ| > 1): the muscles could
/// not balance the moments (docs/static-optimisation.md).
pub const RESERVES_USED: u32 = 1 << 13;
/// A joint coordinate lay outside the muscle model's fitted range and was clamped to it.
pub const MUSCLE_RANGE: u32 = 1 << 14;
/// The envelope's bounds are feasible, within-budget strategies (never wider than the true
/// envelope) but are not certified within 5 % (or 1 N) of the true extremes this frame.
pub const ENVELOPE_APPROXIMATE: u32 = 1 << 15;

/// The frame's `seq` or `t_ns` lay far off its stream's course (seq repeating, going back
/// or jumping more than `max_seq_gap`; time not advancing, jumping more than
/// `max_time_jump_ms`, or more than half a period off the line its seq predicts). The frame
/// was rejected: the last state is republished under its seq, and it never becomes the
/// stream's reference. The reason bit comes with it where there is one (`duplicate_seq`,
/// `non_monotonic_time`, `seq_gap`).
pub const STREAM_OUTLIER: u32 = 1 << 20;
/// A discontinuity at this frame: the plate stream restarted (an off-course frame was followed
/// by one that continues it: a new seq and time base), the kinematics stream restarted, or
/// kinematics went silent past `kinematics_max_age_ms` in a stance. Every open stance was
/// ended and published with `step_interrupted`; the restarted stream's conditioning was reset.
pub const STREAM_RESTART: u32 = 1 << 21;
/// A segment lay outside the plausible lab volume (`max_lab_extent_m`) or further than
/// `max_joint_gap_m` from its neighbour: the leg's poses were treated as invalid (with
/// `segment_invalid`) and never entered the pose filters.
pub const POSE_IMPLAUSIBLE: u32 = 1 << 22;
/// A loaded plate could not be given to a foot (`auto` mapping): no foot's pose was known
/// near its COP, or the one foot known was too far for the load to be its own while the
/// other foot's pose was lost. Its load is in neither leg rather than in the wrong one; the
/// legs that might own it do not count a heel strike meanwhile (docs/signals.md).
pub const PLATE_UNASSIGNED: u32 = 1 << 23;

/// Frame bits that say nothing about a step's own numbers and are not carried into
/// `StepEvent::quality`: a step's peaks and impulse use neither the plate-presence of the
/// other frames nor the envelope.
pub const NOT_CARRIED_TO_STEPS: u32 = NO_PLATE | ENVELOPE_APPROXIMATE;

// --- StepEvent::quality (in addition to the OR of the stance's frame bits, except
// NOT_CARRIED_TO_STEPS) ---
/// Stance shorter than the configured minimum: likely a blip, not a step.
pub const STEP_SHORT: u32 = 1 << 16;
/// The stance trace overflowed its buffer and was decimated: peak times are approximate.
pub const STEP_DECIMATED: u32 = 1 << 17;
/// Some of the stance's frames had no usable pose for the leg (a segment invalid or
/// implausible) and were left out of the peaks. (Kinematics gone stale end the stance
/// instead: `step_interrupted`.)
pub const STEP_HAD_STALE: u32 = 1 << 18;

/// The stance was ended by a discontinuity in either stream (see `stream_restart`), not by a
/// toe-off: its numbers cover only part of a stance. Never joined to the next stance, and
/// never to be scored as a step.
pub const STEP_INTERRUPTED: u32 = 1 << 19;

/// Bits that make a frame unusable for step peaks.
pub const EXCLUDE_FROM_PEAKS: u32 = STALE_KINEMATICS | NO_KINEMATICS | SEGMENT_INVALID;

// --- SolverReport::status ---
/// The static-optimisation QP did not run (the leg is in swing or has no kinematics).
pub const SOLVER_NOT_RUN: u32 = 0;
/// Solved by the warm-started active set (the normal path).
pub const SOLVER_WARM: u32 = 1;
/// The warm solve failed; solved cold.
pub const SOLVER_COLD: u32 = 2;
/// Both active-set solves failed; solved by the Clarabel fallback.
pub const SOLVER_CLARABEL: u32 = 3;
/// Every solver failed within the budget; the last good solution was held.
pub const SOLVER_HELD: u32 = 4;
/// Every solver failed and no earlier solution existed; forces are `point_contact_external`.
pub const SOLVER_FAILED: u32 = 5;

/// EMG informs this leg's static optimisation (`[emg]`), but no channel had a current
/// estimate: the frame was solved without EMG (plain static optimisation).
pub const EMG_MISSING: u32 = 1 << 24;

/// The GRF or pose filters are within their settling time after a disturbance of their input:
/// a restart of the stream (the filters start primed on its first sample), frames lost or
/// rejected (a sample missing), a reading replaced (zero load, held COP), a redesign for a
/// new rate. Until the disturbance has decayed below 1 % the output is not what a continuous
/// stream gives (35 ms for the GRF filter at 30 Hz and 1 kHz, 80 ms for the pose filter at
/// 35 Hz and 100 Hz). Carried into the step, so a step that began or ran through one is never
/// clean.
pub const FILTER_SETTLING: u32 = 1 << 25;

/// Every frame-quality bit with its name, for logs, CSV readers and `--help` texts.
pub const QUALITY_NAMES: &[(u32, &str)] = &[
    (NO_MUSCLES, "no_muscles"),
    (NON_FINITE, "non_finite"),
    (FORCE_RANGE, "force_range"),
    (COP_OUTSIDE, "cop_outside"),
    (NON_MONOTONIC_TIME, "non_monotonic_time"),
    (DUPLICATE_SEQ, "duplicate_seq"),
    (SEQ_GAP, "seq_gap"),
    (STALE_KINEMATICS, "stale_kinematics"),
    (NO_KINEMATICS, "no_kinematics"),
    (SEGMENT_INVALID, "segment_invalid"),
    (PLATE_FLAGGED, "plate_flagged"),
    (NO_PLATE, "no_plate"),
    (SOLVER_FALLBACK, "solver_fallback"),
    (RESERVES_USED, "reserves_used"),
    (MUSCLE_RANGE, "muscle_range"),
    (ENVELOPE_APPROXIMATE, "envelope_approximate"),
    (STEP_SHORT, "step_short"),
    (STEP_DECIMATED, "step_decimated"),
    (STEP_HAD_STALE, "step_had_stale"),
    (STEP_INTERRUPTED, "step_interrupted"),
    (STREAM_OUTLIER, "stream_outlier"),
    (STREAM_RESTART, "stream_restart"),
    (POSE_IMPLAUSIBLE, "pose_implausible"),
    (PLATE_UNASSIGNED, "plate_unassigned"),
    (EMG_MISSING, "emg_missing"),
    (FILTER_SETTLING, "filter_settling"),
];

/// The names of the bits set in `quality`, joined with `|`; `clean` for 0.
pub fn describe(quality: u32) -> String {
    if quality == 0 {
        return "clean".to_string();
    }
    let mut parts: Vec<&str> = QUALITY_NAMES
        .iter()
        .filter(|(bit, _)| quality & bit != 0)
        .map(|(_, name)| *name)
        .collect();
    let known = QUALITY_NAMES.iter().fold(0, |acc, (bit, _)| acc | bit);
    let unknown = quality & !known;
    let unknown_text;
    if unknown != 0 {
        unknown_text = format!("unknown(0x{unknown:x})");
        parts.push(&unknown_text);
    }
    parts.join("|")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_are_distinct() {
        let mut seen = 0u32;
        for (bit, name) in QUALITY_NAMES {
            assert_eq!(bit.count_ones(), 1, "{name}");
            assert_eq!(seen & bit, 0, "{name} reuses a bit");
            seen |= bit;
        }
    }

    #[test]
    fn describe_names_bits() {
        assert_eq!(describe(0), "clean");
        assert_eq!(describe(NO_MUSCLES | SEQ_GAP), "no_muscles|seq_gap");
        assert_eq!(describe(1 << 30), "unknown(0x40000000)");
    }
}
