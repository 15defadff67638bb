//! Kinematics conditioning and alignment (docs/signals.md).
//!
//! Owns the low-pass filtering of segment poses, the fixed-capacity history of recent
//! conditioned samples, and the choice of which sample a plate frame uses. Assumes plate and
//! kinematics timestamps share one clock. A frame off the stream's course (`course`) is not
//! stored; a restart of the stream empties the history and restarts the filters, so no pose
//! of the old course is ever aligned with a plate frame of the new one. Segments that fail
//! the plausibility checks (`validate::implausible_segments`) are treated as invalid.
//! Nothing here allocates after construction: the history is a `ringbuf` with fixed storage,
//! owned by the hot thread.

use nalgebra::{Matrix3, Vector3};
use ringbuf::traits::{Consumer, Observer, RingBuffer};
use ringbuf::{LocalRb, storage::Array};

use genu_schemas::{KinematicsFrame, SEGMENT_COUNT, Segment, flags};

use crate::course::{CourseLimits, StreamCourse};
use crate::filter::{BiquadCoefficients, FilterBank, RateEstimate};
use crate::mechanics::{LegPoses, Pose, orthonormalize};
use crate::validate::{PoseLimits, implausible_segments};

/// Conditioned samples kept: as many as genud's kinematics queue holds
/// (`services::Topic::Kinematics`' buffer), because when genud falls behind it drains every
/// queued pose before the oldest queued plate frame, and that frame must still find its pose
/// here, as it would offline. At 200 Hz this is 1.28 s, more than the plate queue's backlog.
pub const HISTORY_CAPACITY: usize = 256;
const _: () =
    assert!(HISTORY_CAPACITY >= genu_schemas::services::Topic::Kinematics.qos().max_buffer);
/// Channels per segment: 3 origin + 9 rotation elements.
const CHANNELS_PER_SEGMENT: usize = 12;
const CHANNELS: usize = SEGMENT_COUNT * CHANNELS_PER_SEGMENT;
/// A rotation further than this from orthonormal is rejected as garbage, not repaired.
const ROTATION_TOLERANCE: f64 = 0.05;

/// One conditioned kinematics sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KinematicsSample {
    /// Capture time, ns.
    pub t_ns: u64,
    /// Valid segments, as in [`KinematicsFrame::valid_mask`].
    pub valid_mask: u32,
    /// Segments the frame marked valid that failed the plausibility checks (not in
    /// `valid_mask`).
    pub implausible_mask: u32,
    /// Filtered poses, index = `Segment::index()`.
    pub poses: [Pose; SEGMENT_COUNT],
}

impl KinematicsSample {
    /// True when any segment `leg` needs failed the plausibility checks.
    pub fn leg_implausible(&self, leg: genu_schemas::Leg) -> bool {
        let [thigh, shank, foot] = Segment::of_leg(leg);
        let needed = Segment::Pelvis.bit() | thigh.bit() | shank.bit() | foot.bit();
        self.implausible_mask & needed != 0
    }

    /// The foot's ankle centre in the horizontal plane, from the leg's own shank and foot
    /// poses (the foot's origin), or `None` when either is invalid. Where a plate's load
    /// belongs needs only where the foot is: not the thigh, pelvis or hip centre that
    /// [`Self::leg_poses`] needs for the moments.
    pub fn foot_xy(&self, leg: genu_schemas::Leg) -> Option<[f64; 2]> {
        let [_, shank, foot] = Segment::of_leg(leg);
        let needed = shank.bit() | foot.bit();
        let origin = &self.poses[foot.index()].origin_m;
        (self.valid_mask & needed == needed).then(|| [origin.x, origin.y])
    }

    /// The poses a leg needs, or `None` when any of them is invalid.
    pub fn leg_poses(&self, leg: genu_schemas::Leg) -> Option<LegPoses> {
        let [thigh, shank, foot] = Segment::of_leg(leg);
        let needed = Segment::Pelvis.bit() | thigh.bit() | shank.bit() | foot.bit();
        (self.valid_mask & needed == needed).then(|| LegPoses {
            pelvis: self.poses[Segment::Pelvis.index()],
            thigh: self.poses[thigh.index()],
            shank: self.poses[shank.index()],
            foot: self.poses[foot.index()],
        })
    }
}

/// Result of pushing one kinematics frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KinematicsPush {
    /// Quality bits (course, invalid or implausible segments).
    pub quality: u32,
    /// Frames missing before this one.
    pub lost: u64,
    /// False when the frame was not stored (it was off the stream's course).
    pub stored: bool,
    /// True when the stream restarted at this frame: the history was emptied first.
    pub restarted: bool,
}

/// Where a plate frame's kinematics came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlignedKinematics {
    /// The sample (interpolated or not).
    pub sample: KinematicsSample,
    /// Plate time minus sample time, ns.
    pub age_ns: u64,
}

/// Filtered kinematics history.
pub struct KinematicsHistory {
    /// Boxed (allocated once, here): at 176 kB it would make every move of a pipeline a deep
    /// stack copy.
    ring: Box<LocalRb<Array<KinematicsSample, HISTORY_CAPACITY>>>,
    filter: FilterBank<CHANNELS>,
    rate: RateEstimate,
    cutoff_hz: f64,
    course: StreamCourse,
    pose_limits: PoseLimits,
    filtered_mask: u32,
}

impl KinematicsHistory {
    /// A history whose filter has `cutoff_hz`; `rate_hz` 0 estimates the rate. Frames off
    /// `course` are not stored; segments outside `pose` are treated as invalid.
    pub fn new(cutoff_hz: f64, rate_hz: f64, course: CourseLimits, pose: PoseLimits) -> Self {
        let rate = RateEstimate::new(rate_hz, 100.0);
        KinematicsHistory {
            ring: Box::default(),
            filter: FilterBank::new(BiquadCoefficients::lowpass_or_identity(
                cutoff_hz,
                rate.designed_hz(),
            )),
            rate,
            cutoff_hz,
            course: StreamCourse::new(course),
            pose_limits: pose,
            filtered_mask: 0,
        }
    }

    /// Current rate estimate, Hz.
    pub fn rate_hz(&self) -> f64 {
        self.rate.estimate_hz()
    }

    /// The stream's sample period at the current rate estimate, ns.
    fn period_ns(&self) -> u64 {
        (1e9 / self.rate.estimate_hz()) as u64
    }

    /// How long a disturbance of the pose filters (a restart, lost poses) shows in their
    /// output, ns.
    pub fn settling_ns(&self) -> u64 {
        let samples = self.filter.coefficients().settling_samples();
        (f64::from(samples) * 1e9 / self.rate.designed_hz()) as u64
    }

    /// Group delay of the pose filter at low frequency, s.
    pub fn filter_delay_s(&self) -> f64 {
        BiquadCoefficients::lowpass_or_identity(self.cutoff_hz, self.rate.designed_hz())
            .group_delay_s(0.0, self.rate.designed_hz())
    }

    /// Validates, filters and stores one frame.
    pub fn push(&mut self, frame: &KinematicsFrame) -> KinematicsPush {
        let check = self.course.check(frame.seq, frame.t_ns);
        let mut quality = check.quality;
        if !check.accepted() {
            return KinematicsPush {
                quality,
                lost: 0,
                stored: false,
                restarted: false,
            };
        }
        if check.restarts() {
            self.restart();
        }
        if let Some(hz) = self.rate.observe(frame.seq, frame.t_ns) {
            self.filter
                .set_coefficients(BiquadCoefficients::lowpass_or_identity(self.cutoff_hz, hz));
        }
        let mut sample = KinematicsSample {
            t_ns: frame.t_ns,
            valid_mask: 0,
            implausible_mask: 0,
            poses: [Pose {
                origin_m: Vector3::zeros(),
                rotation: Matrix3::identity(),
            }; SEGMENT_COUNT],
        };
        let poses = frame.segments.each_ref().map(Pose::from_wire);
        let mut usable = 0u32;
        for (i, pose) in poses.iter().enumerate() {
            if pose.is_valid_rotation(ROTATION_TOLERANCE) {
                usable |= frame.valid_mask & (1 << i);
            }
        }
        let origins = frame.segments.map(|s| s.origin_m);
        sample.implausible_mask = implausible_segments(&origins, usable, &self.pose_limits);
        if sample.implausible_mask != 0 {
            quality |= flags::POSE_IMPLAUSIBLE;
        }
        usable &= !sample.implausible_mask;
        for (i, pose) in poses.iter().enumerate() {
            let bit = 1u32 << i;
            if usable & bit == 0 {
                if frame.valid_mask & bit != 0 {
                    quality |= flags::SEGMENT_INVALID;
                }
                self.filtered_mask &= !bit;
                continue;
            }
            let mut values = [0.0; CHANNELS_PER_SEGMENT];
            values[..3].copy_from_slice(pose.origin_m.as_slice());
            values[3..].copy_from_slice(pose.rotation.as_slice());
            let base = i * CHANNELS_PER_SEGMENT;
            let restart = self.filtered_mask & bit == 0;
            for (k, v) in values.iter_mut().enumerate() {
                // A segment that reappears restarts at its new pose instead of sliding to it.
                if restart {
                    self.filter.reset_channel(base + k, *v);
                }
                *v = self.filter.step_channel(base + k, *v);
            }
            self.filtered_mask |= bit;
            let rotation = Matrix3::from_column_slice(&values[3..]);
            sample.poses[i] = Pose {
                origin_m: Vector3::new(values[0], values[1], values[2]),
                rotation: orthonormalize(&rotation),
            };
            sample.valid_mask |= bit;
        }
        self.ring.push_overwrite(sample);
        KinematicsPush {
            quality,
            lost: check.lost(),
            stored: true,
            restarted: check.restarts(),
        }
    }

    /// Forgets the old course: no stored pose, every segment's filter restarts at its next
    /// pose, and the rate is learned afresh.
    fn restart(&mut self) {
        self.ring.clear();
        self.filtered_mask = 0;
        self.rate.restart();
    }

    /// The sample for a plate frame at `t_plate_ns`: the newest at or before it, or with
    /// `interpolate` the pose one kinematics period earlier, interpolated between its two
    /// neighbours (smoother, one period later). `None` when no sample is old enough.
    pub fn sample_at(&self, t_plate_ns: u64, interpolate: bool) -> Option<AlignedKinematics> {
        if interpolate {
            let target = t_plate_ns.saturating_sub(self.period_ns());
            if let Some(s) = self.interpolated(target) {
                return Some(AlignedKinematics {
                    sample: s,
                    age_ns: t_plate_ns - s.t_ns,
                });
            }
        }
        self.ring
            .iter()
            .rev()
            .find(|s| s.t_ns <= t_plate_ns)
            .map(|s| AlignedKinematics {
                sample: *s,
                age_ns: t_plate_ns - s.t_ns,
            })
    }

    fn interpolated(&self, target_ns: u64) -> Option<KinematicsSample> {
        let mut after: Option<&KinematicsSample> = None;
        for s in self.ring.iter().rev() {
            if s.t_ns <= target_ns {
                let b = after?;
                let span = (b.t_ns - s.t_ns) as f64;
                let w = if span > 0.0 {
                    (target_ns - s.t_ns) as f64 / span
                } else {
                    0.0
                };
                let mut out = *s;
                out.t_ns = target_ns;
                out.valid_mask = s.valid_mask & b.valid_mask;
                out.implausible_mask = s.implausible_mask | b.implausible_mask;
                for (o, (pa, pb)) in out.poses.iter_mut().zip(s.poses.iter().zip(b.poses.iter())) {
                    o.origin_m = pa.origin_m.lerp(&pb.origin_m, w);
                    o.rotation = orthonormalize(&(pa.rotation * (1.0 - w) + pb.rotation * w));
                }
                return Some(out);
            }
            after = Some(s);
        }
        None
    }

    /// Whether a sample the plate frame at `t_plate_ns` would pair with offline is still to
    /// come: the stream's next sample is due, one period after the newest, at or before the
    /// plate's time, and less than `window_ns` before it; a sample later than that is taken as
    /// a stopped stream, not a late one. A sample stamped early by clock jitter is not waited
    /// for: allowing for it would hold every plate frame just before each due sample, on
    /// streams whose poses come first, for nothing. Offline, samples come in time
    /// order and this never holds for a sample that exists.
    pub fn sample_due(&self, t_plate_ns: u64, window_ns: u64) -> bool {
        let Some(newest) = self.ring.iter().next_back() else {
            return false;
        };
        let next_ns = newest.t_ns.saturating_add(self.period_ns());
        next_ns <= t_plate_ns && t_plate_ns < next_ns.saturating_add(window_ns)
    }

    /// Samples stored (≤ [`HISTORY_CAPACITY`]).
    pub fn len(&self) -> usize {
        self.ring.occupied_len()
    }

    /// True when nothing is stored yet.
    pub fn is_empty(&self) -> bool {
        self.ring.is_empty()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use genu_schemas::SegmentPose;

    fn history(cutoff_hz: f64) -> KinematicsHistory {
        KinematicsHistory::new(
            cutoff_hz,
            100.0,
            CourseLimits {
                max_seq_gap: 100,
                max_time_jump_ns: 200_000_000,
            },
            PoseLimits {
                max_lab_extent_m: 30.0,
                max_joint_gap_m: 1.0,
            },
        )
    }

    fn frame(seq: u64, t_ns: u64, x: f64) -> KinematicsFrame {
        let mut f = KinematicsFrame {
            seq,
            t_ns,
            valid_mask: (1 << SEGMENT_COUNT) - 1,
            ..Default::default()
        };
        for s in f.segments.iter_mut() {
            *s = SegmentPose {
                origin_m: [x, 0.0, 1.0],
                ..SegmentPose::default()
            };
        }
        f
    }

    #[test]
    fn a_pose_is_due_from_its_time_until_the_window_passes() {
        let mut h = history(15.0);
        assert!(
            !h.sample_due(5_000_000, 2_000_000),
            "no stream, nothing due"
        );
        for i in 0..10u64 {
            h.push(&frame(i, i * 10_000_000, 0.0));
        }
        // Newest pose at 90 ms, 100 Hz: the next is due at 100 ms.
        assert!(!h.sample_due(95_000_000, 2_000_000));
        assert!(!h.sample_due(99_900_000, 2_000_000));
        assert!(h.sample_due(100_000_000, 2_000_000));
        // 2 ms past due the stream is taken as stopped: later plates do not wait.
        assert!(h.sample_due(101_900_000, 2_000_000));
        assert!(!h.sample_due(102_000_000, 2_000_000));
        h.push(&frame(10, 100_000_000, 0.0));
        assert!(!h.sample_due(100_500_000, 2_000_000), "it came");
    }

    #[test]
    fn newest_at_or_before_the_plate_time() {
        let mut h = history(15.0);
        for i in 0..10u64 {
            assert!(h.push(&frame(i, i * 10_000_000, 0.0)).stored);
        }
        let a = h.sample_at(55_000_000, false).unwrap();
        assert_eq!(a.sample.t_ns, 50_000_000);
        assert_eq!(a.age_ns, 5_000_000);
        assert!(h.sample_at(5, false).is_some());
        let mut empty = history(15.0);
        assert!(empty.sample_at(1, false).is_none());
        empty.push(&frame(0, 100, 0.0));
        assert!(
            empty.sample_at(99, false).is_none(),
            "only newer samples exist"
        );
    }

    #[test]
    fn ring_keeps_the_newest_capacity_samples() {
        let mut h = history(15.0);
        for i in 0..300u64 {
            h.push(&frame(i, i * 10_000_000, 0.0));
        }
        assert_eq!(h.len(), HISTORY_CAPACITY);
        assert!(h.sample_at(40 * 10_000_000, false).is_none());
        assert!(h.sample_at(50 * 10_000_000, false).is_some());
    }

    #[test]
    fn interpolation_lands_one_period_back() {
        let mut h = history(40.0);
        // Constant velocity 1 m/s along x: a linear signal through a unity-DC filter
        // lags by the group delay, but stays linear between samples.
        for i in 0..50u64 {
            h.push(&frame(i, i * 10_000_000, i as f64 * 0.01));
        }
        let plain = h.sample_at(485_000_000, false).unwrap();
        let interp = h.sample_at(485_000_000, true).unwrap();
        assert_eq!(plain.sample.t_ns, 480_000_000);
        assert_eq!(interp.sample.t_ns, 475_000_000);
        let x_plain = plain.sample.poses[0].origin_m.x;
        let x_interp = interp.sample.poses[0].origin_m.x;
        assert!(
            (x_plain - x_interp - 0.005).abs() < 1e-6,
            "{x_plain} {x_interp}"
        );
    }

    #[test]
    fn bad_segments_are_invalid_and_bad_time_is_not_stored() {
        let mut h = history(15.0);
        h.push(&frame(0, 0, 0.0));
        let mut f = frame(1, 10_000_000, 0.0);
        f.segments[Segment::ShankRight.index()].origin_m[0] = f64::NAN;
        f.segments[Segment::FootLeft.index()].rotation[0] = 3.0;
        let r = h.push(&f);
        assert_eq!(r.quality, flags::SEGMENT_INVALID);
        let s = h.sample_at(10_000_000, false).unwrap().sample;
        assert!(s.leg_poses(genu_schemas::Leg::Right).is_none());
        assert!(s.leg_poses(genu_schemas::Leg::Left).is_none());
        let back = h.push(&frame(2, 5_000_000, 0.0));
        assert!(!back.stored);
        assert_ne!(back.quality & flags::NON_MONOTONIC_TIME, 0);
    }

    #[test]
    fn a_displaced_segment_is_implausible_and_never_filtered() {
        let mut h = history(15.0);
        h.push(&frame(0, 0, 0.0));
        let mut f = frame(1, 10_000_000, 0.0);
        f.segments[Segment::ShankRight.index()].origin_m[0] = 1e9;
        let r = h.push(&f);
        assert_eq!(r.quality, flags::POSE_IMPLAUSIBLE | flags::SEGMENT_INVALID);
        let s = h.sample_at(10_000_000, false).unwrap().sample;
        assert!(s.leg_implausible(genu_schemas::Leg::Right));
        assert!(s.leg_poses(genu_schemas::Leg::Right).is_none());
        assert!(s.leg_poses(genu_schemas::Leg::Left).is_some());
        // The next sound frame restarts the shank's filter at its own pose, not at 1e9 m.
        h.push(&frame(2, 20_000_000, 0.0));
        let s = h.sample_at(20_000_000, false).unwrap().sample;
        let shank = s.leg_poses(genu_schemas::Leg::Right).unwrap().shank;
        assert!(shank.origin_m.x.abs() < 1e-9, "{}", shank.origin_m.x);
    }

    #[test]
    fn a_lone_wild_time_stamp_is_not_stored_and_not_the_reference() {
        let mut h = history(15.0);
        for i in 0..10u64 {
            h.push(&frame(i, i * 10_000_000, 0.0));
        }
        let wild = h.push(&frame(10, u64::MAX, 0.0));
        assert!(!wild.stored);
        assert_ne!(wild.quality & flags::STREAM_OUTLIER, 0);
        for i in 11..20u64 {
            let r = h.push(&frame(i, i * 10_000_000, 0.0));
            assert!(r.stored && !r.restarted, "{i}: {r:?}");
        }
        assert_eq!(
            h.sample_at(195_000_000, false).unwrap().sample.t_ns,
            190_000_000
        );
    }

    #[test]
    fn a_restarted_stream_empties_the_history() {
        let mut h = history(15.0);
        for i in 0..10u64 {
            h.push(&frame(i, 1_000_000_000 + i * 10_000_000, 0.0));
        }
        // A new publisher: seq from 0 again, its clock behind the old one.
        assert!(!h.push(&frame(0, 500_000_000, 0.0)).stored);
        let r = h.push(&frame(1, 510_000_000, 0.0));
        assert!(r.stored && r.restarted);
        assert_eq!(h.len(), 1);
        assert!(
            h.sample_at(2_000_000_000, false)
                .is_some_and(|a| a.sample.t_ns == 510_000_000)
        );
    }
}
