//! The pipeline's unit tests: whole frames in, whole frames out.

#![allow(clippy::unwrap_used)]
use super::*;
use genu_schemas::{SEGMENT_COUNT, Segment, SegmentPose};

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
fn the_external_estimate_never_publishes_a_pulling_compartment() {
    // COP 6 cm medial of each knee: KAM = 400 N × 0.06 m = 24 N·m, so the unclamped split
    // would be F_M = 200 + 24/0.04 = 800 N and F_L = −400 N (the −409 N seen at a real heel
    // strike). Published lifted off: all 400 N medial, 0 lateral; the primary stays ≥ 0.
    let mut p = Pipeline::new(&fixed_config()).unwrap();
    let mut last = None;
    for i in 0..400u64 {
        let t = i * 1_000_000;
        if i % 10 == 0 {
            p.push_kinematics(&standing_kinematics(i / 10, t));
        }
        let mut f = plates(i, t, 400.0, 400.0);
        f.plates[0].cop_m = [0.0, -0.04, 0.0];
        f.plates[1].cop_m = [0.0, 0.04, 0.0];
        last = Some(p.process_plates(&f));
    }
    for leg in last.unwrap().frame.legs {
        assert!((leg.kam_nm - 24.0).abs() < 1e-6, "{leg:?}");
        assert_eq!(leg.alternatives.external_lateral_n, 0.0, "{leg:?}");
        assert!((leg.alternatives.external_medial_n - 400.0).abs() < 1e-6);
        assert!(leg.medial_n >= -1e-6 && leg.lateral_n >= -1e-6);
    }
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
            leg.envelope_min_n <= leg.medial_n + 1e-9 && leg.medial_n <= leg.envelope_max_n + 1e-9
        );
        assert_eq!(leg.quality & flags::NO_MUSCLES, 0);
        assert_eq!(leg.stance, 1);
    }
    assert_eq!(p.counters().frames_in, 400);
    assert_eq!(p.counters().rejected, 0);
}

#[test]
fn reserves_used_is_raised_only_when_a_reserve_runs_past_its_strength() {
    // Standing: every reserve carries its small quadratic share and the frame stays clean.
    // The same subject with the right foot's load 0.3 m in front of the ankle: external
    // knee and ankle moments of some 500 N·m, beyond the muscles at this pose, so the
    // reserves carry the excess and the frame is flagged.
    let run = |cop_x: f64, fz: f64| {
        let mut p = Pipeline::new(&fixed_config()).unwrap();
        let mut last = None;
        for i in 0..200u64 {
            let t = i * 1_000_000;
            if i % 10 == 0 {
                p.push_kinematics(&standing_kinematics(i / 10, t));
            }
            let mut f = plates(i, t, fz, 400.0);
            f.plates[0].cop_m[0] = cop_x;
            last = Some(p.process_plates(&f).frame);
        }
        last.unwrap().legs[0]
    };
    let standing = run(0.0, 400.0);
    assert_eq!(standing.solver.status, flags::SOLVER_WARM, "{standing:?}");
    assert_eq!(standing.quality & flags::RESERVES_USED, 0, "{standing:?}");
    let beyond = run(0.3, 1600.0);
    assert_eq!(beyond.solver.status, flags::SOLVER_WARM, "{beyond:?}");
    assert!(
        beyond.external_coordinate_moments_nm[4].abs() > 400.0,
        "{:?}",
        beyond.external_coordinate_moments_nm
    );
    assert_ne!(beyond.quality & flags::RESERVES_USED, 0, "{beyond:?}");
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

/// A 1 kHz plate stream and a 100 Hz pose stream of a subject walking in place: each foot
/// loaded 600 ms of every 1000 ms, the left half a cycle after the right.
struct Walk {
    pipeline: Pipeline,
    plate_seq: u64,
    pose_seq: u64,
    /// Time of the next plate frame, ns.
    t_ns: u64,
    /// Stride phase origin, ns.
    t0_ns: u64,
    poses: bool,
    frames: Vec<KneeLoadFrame>,
    steps: Vec<StepEvent>,
}

const MS: u64 = 1_000_000;

impl Walk {
    fn new() -> Walk {
        Walk {
            pipeline: Pipeline::new(&fixed_config()).unwrap(),
            plate_seq: 0,
            pose_seq: 0,
            t_ns: 10_000 * MS,
            t0_ns: 10_000 * MS,
            poses: true,
            frames: Vec::new(),
            steps: Vec::new(),
        }
    }

    fn load_at(&self, t_ns: u64) -> (f64, f64) {
        let phase = |offset: u64| {
            let ms = (t_ns + offset - self.t0_ns) / MS % 1000;
            if ms < 600 {
                300.0 + 500.0 * (std::f64::consts::PI * ms as f64 / 600.0).sin()
            } else {
                0.0
            }
        };
        (phase(0), phase(500 * MS))
    }

    /// The next plate frame, with its pose first when one is due.
    fn next_plates(&mut self) -> ForcePlateFrame {
        if self.poses && self.plate_seq.is_multiple_of(10) {
            self.pipeline
                .push_kinematics(&standing_kinematics(self.pose_seq, self.t_ns));
            self.pose_seq += 1;
        }
        let (right, left) = self.load_at(self.t_ns);
        let f = plates(self.plate_seq, self.t_ns, right, left);
        self.plate_seq += 1;
        self.t_ns += MS;
        f
    }

    fn send(&mut self, f: &ForcePlateFrame) -> KneeLoadFrame {
        let out = self.pipeline.process_plates(f);
        assert_eq!(out.frame.seq, f.seq);
        for leg in &out.frame.legs {
            for v in [
                leg.medial_n,
                leg.lateral_n,
                leg.total_n,
                leg.kam_nm,
                leg.kfm_nm,
            ] {
                assert!(v.is_finite(), "{:?}", out.frame);
            }
        }
        self.frames.push(out.frame);
        self.steps.extend(out.steps.iter().flatten());
        out.frame
    }

    fn walk_ms(&mut self, ms: u64) {
        for _ in 0..ms {
            let f = self.next_plates();
            self.send(&f);
        }
    }

    /// Steps with every bit in `bits`.
    fn steps_with(&self, bits: u32) -> usize {
        self.steps
            .iter()
            .filter(|s| s.quality & bits == bits)
            .count()
    }
}

#[test]
fn bad_input_is_flagged_counted_and_never_fatal() {
    let mut w = Walk::new();
    w.walk_ms(100);
    assert!(w.frames.iter().skip(1).all(|f| f.quality == 0));

    let mut nan = w.next_plates();
    nan.plates[0].force_n[0] = f64::NAN;
    nan.plates[1].cop_m[0] = f64::INFINITY;
    assert_ne!(w.send(&nan).quality & flags::NON_FINITE, 0);

    let last = nan;
    let mut back = w.next_plates();
    back.t_ns = last.t_ns - MS / 2;
    // The last state is republished, with its own bits and the rejection's.
    let back = w.send(&back);
    assert_eq!(
        back.quality & (flags::STREAM_OUTLIER | flags::NON_MONOTONIC_TIME | flags::DUPLICATE_SEQ),
        flags::STREAM_OUTLIER | flags::NON_MONOTONIC_TIME
    );
    let dup = w.send(&last);
    assert_eq!(
        dup.quality & (flags::STREAM_OUTLIER | flags::DUPLICATE_SEQ),
        flags::STREAM_OUTLIER | flags::DUPLICATE_SEQ
    );

    for _ in 0..5 {
        w.next_plates();
    }
    let gap = w.next_plates();
    // The GRF filters missed those frames: settling from here on.
    assert_eq!(
        w.send(&gap).quality,
        flags::SEQ_GAP | flags::FILTER_SETTLING
    );

    let mut count = w.next_plates();
    count.plate_count = 99;
    assert_ne!(w.send(&count).quality & flags::PLATE_FLAGGED, 0);
    w.walk_ms(10);
    // Clean of input faults; the GRF filters are still settling from the gap.
    assert_eq!(w.frames.last().unwrap().quality, flags::FILTER_SETTLING);

    let c = w.pipeline.counters();
    assert_eq!(c.frames_in, 100 + 5 + 10);
    // The rejected frames' seqs were published (flagged): only the 5 never sent are lost.
    assert_eq!(c.gaps, 5);
    assert_eq!(c.rejected, 4, "{c:?}");
    assert_eq!(c.outliers, 2);
    assert_eq!(c.discontinuities, 0);
    let faults = w.pipeline.fault_counts();
    assert_eq!(faults.plate[flags::NON_FINITE.trailing_zeros() as usize], 1);
    assert_eq!(
        faults.plate[flags::STREAM_OUTLIER.trailing_zeros() as usize],
        2
    );
}

#[test]
fn regression_seq_jumps_near_u64_max_count_no_gaps() {
    // fuzz/seeds/plate_frame/regression-5775bce9979f: two jumps of almost 2⁶⁴ once overflowed
    // the gap counters. Off the course from the second frame on, they are outliers now.
    let mut p = Pipeline::new(&fixed_config()).unwrap();
    let mut t = 0;
    for seq in [0, u64::MAX, 0, u64::MAX] {
        t += 10_000_000;
        p.push_kinematics(&standing_kinematics(seq, t));
        let out = p.process_plates(&plates(seq, t, 400.0, 400.0));
        assert_eq!(out.frame.seq, seq);
    }
    let c = p.counters();
    assert_eq!((c.gaps, c.kinematics_gaps), (0, 0), "{c:?}");
    assert_eq!(c.outliers, 6, "{c:?}");
}

#[test]
fn lone_wild_frames_never_poison_the_stream() {
    let mut w = Walk::new();
    w.walk_ms(3_000);
    let steps_before = w.steps.len();
    assert!(steps_before >= 4, "{steps_before}");
    let gaps_before = w.pipeline.counters().gaps;

    // One plate frame stamped u64::MAX, one with seq u64::MAX, one stray seq 0, and one
    // pose stamped u64::MAX.
    for corrupt in [
        |f: &mut ForcePlateFrame| f.t_ns = u64::MAX,
        |f: &mut ForcePlateFrame| f.seq = u64::MAX,
        |f: &mut ForcePlateFrame| f.seq = 0,
    ] {
        let mut f = w.next_plates();
        corrupt(&mut f);
        assert_ne!(w.send(&f).quality & flags::STREAM_OUTLIER, 0);
        w.walk_ms(500);
    }
    w.pipeline
        .push_kinematics(&standing_kinematics(w.pose_seq, u64::MAX));
    w.walk_ms(3_000);

    let after = &w.frames[w.frames.len() - 2_900..];
    assert!(
        after.iter().all(|f| f.quality == 0),
        "later frames are clean"
    );
    assert_eq!(w.steps_with(flags::STEP_INTERRUPTED), 0);
    assert!(w.steps.len() >= steps_before + 8, "{}", w.steps.len());
    let c = w.pipeline.counters();
    // The two frames whose seq was replaced left their own seq unseen: 2, not 1.8e19. The
    // one whose time was wild kept its seq and was published, flagged: not lost.
    assert_eq!(c.gaps - gaps_before, 2);
    assert_eq!(c.outliers, 4);
    assert_eq!(c.discontinuities, 0);
}

#[test]
fn a_restarted_publisher_ends_the_open_stance_as_interrupted() {
    let mut w = Walk::new();
    w.walk_ms(2_300);
    // The right foot is 300 ms into a stance. A new publisher: seq from 0, a time base
    // behind the old one's last frame.
    w.plate_seq = 0;
    w.pose_seq = 0;
    w.t_ns -= 1_000 * MS;
    w.t0_ns -= 1_000 * MS;
    let first = w.next_plates();
    assert_ne!(w.send(&first).quality & flags::STREAM_OUTLIER, 0);
    let second = w.next_plates();
    assert_ne!(w.send(&second).quality & flags::STREAM_RESTART, 0);
    w.walk_ms(3_000);

    let interrupted: Vec<_> = w
        .steps
        .iter()
        .filter(|s| s.quality & flags::STEP_INTERRUPTED != 0)
        .collect();
    assert_eq!(
        interrupted.len(),
        1,
        "the right foot was loaded: {interrupted:?}"
    );
    assert_eq!(interrupted[0].leg, Leg::Right as u32);
    // It ends at its own last frame, on the old clock.
    assert_eq!(interrupted[0].t_toe_off_ns, 10_000 * MS + 2_299 * MS);
    for s in &w.steps {
        let duration_ms = (s.t_toe_off_ns - s.t_heel_strike_ns) / MS;
        // 600 ms of load plus the GRF filter's lag at the thresholds.
        assert!(duration_ms <= 650, "a step spans the restart: {s:?}");
    }
    assert!(w.steps_with(0) >= 8);
    // Both streams restarted (the poses too started from seq 0 on the new clock).
    assert_eq!(w.pipeline.counters().discontinuities, 2);
    assert_eq!(w.pipeline.counters().steps_interrupted, 1);
}

#[test]
fn a_seq_jump_of_1000_is_a_discontinuity() {
    let mut w = Walk::new();
    w.walk_ms(2_300);
    w.plate_seq += 1_000;
    w.walk_ms(2_000);
    assert_eq!(w.pipeline.counters().discontinuities, 1);
    assert_eq!(w.steps_with(flags::STEP_INTERRUPTED), 1);
    // Not 1000 lost frames: seq and time disagree, so it is a new seq base.
    assert_eq!(w.pipeline.counters().gaps, 0);
}

#[test]
fn kinematics_silent_in_a_stance_end_it() {
    let mut w = Walk::new();
    w.walk_ms(2_100);
    w.poses = false;
    w.walk_ms(200);
    let silenced: Vec<_> = w
        .frames
        .iter()
        .filter(|f| f.quality & flags::STREAM_RESTART != 0)
        .collect();
    assert_eq!(
        silenced.len(),
        1,
        "one discontinuity when the poses fall silent: {silenced:#?}"
    );
    assert!(w.frames[w.frames.len() - 100..].iter().all(|f| {
        f.legs
            .iter()
            .all(|l| l.quality & flags::STALE_KINEMATICS != 0)
    }));
    assert_eq!(w.steps_with(flags::STEP_INTERRUPTED), 1, "{:#?}", w.steps);
    // The poses come back after a 200 ms pause: a restart of that stream, then clean steps.
    w.poses = true;
    w.walk_ms(3_000);
    assert_eq!(w.pipeline.counters().discontinuities, 2);
    assert!(w.steps_with(0) >= 4);
    assert!(
        w.steps
            .iter()
            .all(|s| s.quality & flags::STEP_HAD_STALE == 0)
    );
}

#[test]
fn missing_and_stale_kinematics_are_flagged() {
    let mut p = Pipeline::new(&fixed_config()).unwrap();
    let none = p.process_plates(&plates(0, MS, 400.0, 400.0)).frame;
    assert!(
        none.legs
            .iter()
            .all(|l| l.quality & flags::NO_KINEMATICS != 0)
    );
    p.push_kinematics(&standing_kinematics(0, 1_500_000));
    let fresh = p.process_plates(&plates(1, 2 * MS, 400.0, 400.0)).frame;
    assert!(
        fresh
            .legs
            .iter()
            .all(|l| l.quality & flags::EXCLUDE_FROM_PEAKS == 0)
    );
    let mut last = fresh;
    for i in 2..100 {
        last = p
            .process_plates(&plates(i, (i + 1) * MS, 400.0, 400.0))
            .frame;
    }
    assert!(
        last.legs
            .iter()
            .all(|l| l.quality & flags::STALE_KINEMATICS != 0)
    );
    assert_eq!(last.t_kinematics_ns, 1_500_000);
    assert_eq!(p.counters().stale, 1 + 98 - 49);
}

#[test]
fn an_implausible_pose_gives_no_contact_force() {
    let mut w = Walk::new();
    w.walk_ms(300);
    let mut far = standing_kinematics(w.pose_seq, w.t_ns);
    far.segments[Segment::ShankRight.index()].origin_m[0] = 1e9;
    w.pose_seq += 1;
    w.pipeline.push_kinematics(&far);
    let out = w.send(&plates(w.plate_seq, w.t_ns, 700.0, 0.0));
    let right = out.legs[Leg::Right.index()];
    assert_eq!(
        right.quality & (flags::POSE_IMPLAUSIBLE | flags::SEGMENT_INVALID),
        flags::POSE_IMPLAUSIBLE | flags::SEGMENT_INVALID
    );
    assert_eq!(right.medial_n, 0.0);
    assert_eq!(right.lateral_n, 0.0);
    assert_eq!(
        out.legs[Leg::Left.index()].quality & flags::POSE_IMPLAUSIBLE,
        0
    );
}

#[test]
fn without_plate_outlines_a_cop_far_from_both_feet_is_flagged() {
    let mut w = Walk::new();
    w.walk_ms(300);
    let mut f = w.next_plates();
    f.plates[0].force_n[2] = 700.0;
    f.plates[0].cop_m = [10.0, 0.0, 0.0];
    assert_ne!(w.send(&f).quality & flags::COP_OUTSIDE, 0);
    // The held COP went through the filters: settling for 35 ms at 30 Hz and 1 kHz.
    w.walk_ms(5);
    assert_eq!(w.frames.last().unwrap().quality, flags::FILTER_SETTLING);
    w.walk_ms(35);
    assert_eq!(w.frames.last().unwrap().quality, 0);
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

/// `standing_kinematics` with the left leg a step (0.45 m) ahead and the segments in `lost`
/// marked invalid.
fn step_apart_kinematics(seq: u64, t_ns: u64, lost: &[Segment]) -> KinematicsFrame {
    let mut f = standing_kinematics(seq, t_ns);
    for s in [Segment::ThighLeft, Segment::ShankLeft, Segment::FootLeft] {
        f.segments[s.index()].origin_m[0] += 0.45;
    }
    for s in lost {
        f.valid_mask &= !s.bit();
    }
    f
}

/// Runs `auto` plate mapping over a second of a double support (left plate under the left
/// foot, a step ahead of the right), and returns the last frame and the fault counts.
fn double_support_auto(lost: &[Segment]) -> (KneeLoadFrame, FaultCounts) {
    let cfg = Config::from_toml("[plates]\nmapping = \"auto\"\n", "<t>").unwrap();
    let mut p = Pipeline::new(&cfg).unwrap();
    let mut last = None;
    for i in 0..1000u64 {
        let t = i * 1_000_000;
        if i % 10 == 0 {
            p.push_kinematics(&step_apart_kinematics(i / 10, t, lost));
        }
        let mut f = plates(i, t, 300.0, 500.0);
        f.plates[1].cop_m = [0.45, 0.08, 0.0];
        last = Some(p.process_plates(&f).frame);
    }
    (last.unwrap(), *p.fault_counts())
}

#[test]
fn a_lost_thigh_does_not_give_its_foot_s_plate_to_the_other_foot() {
    // The left thigh's pose lost (a Grand Challenge trial lost it in 311 of 381 frames): the
    // left foot is still seen, so the left plate is the left's. It went to the right foot,
    // 0.5 m away, when the foot's position needed the whole leg.
    let (out, _) = double_support_auto(&[Segment::ThighLeft]);
    let (right, left) = (out.legs[0], out.legs[1]);
    assert!((right.vertical_grf_n - 300.0).abs() < 1e-6, "{right:?}");
    assert!((left.vertical_grf_n - 500.0).abs() < 1e-6, "{left:?}");
    assert_eq!(out.quality & flags::PLATE_UNASSIGNED, 0);
    // The left leg has no moments without its thigh, and says so.
    assert_ne!(left.quality & flags::SEGMENT_INVALID, 0);
}

#[test]
fn a_lost_foot_s_plate_is_flagged_unassigned_not_given_to_the_other_foot() {
    let (out, faults) = double_support_auto(&[Segment::ShankLeft]);
    let (right, left) = (out.legs[0], out.legs[1]);
    assert!((right.vertical_grf_n - 300.0).abs() < 1e-6, "{right:?}");
    assert_eq!(left.vertical_grf_n, 0.0, "{left:?}");
    assert_ne!(out.quality & flags::PLATE_UNASSIGNED, 0);
    assert_ne!(left.quality & flags::PLATE_UNASSIGNED, 0);
    // The right foot is seen and the load is not under it: its stances go on.
    assert_eq!(right.quality & flags::PLATE_UNASSIGNED, 0);
    assert_eq!(right.stance, 1);
    let bit = flags::PLATE_UNASSIGNED.trailing_zeros() as usize;
    assert!(faults.plate[bit] > 900, "{}", faults.plate[bit]);
}

/// Bits a frame may carry and still be clean: the solver's own, and a swing leg's `no_plate`.
const NOT_ABOUT_INPUT: u32 = flags::NO_PLATE
    | flags::ENVELOPE_APPROXIMATE
    | flags::SOLVER_FALLBACK
    | flags::RESERVES_USED
    | flags::MUSCLE_RANGE;

/// The walk of [`Walk`] for `ms` plate frames, through a fresh pipeline; `fault` may change
/// each plate frame (given its slot) or drop it (false). Poses are always sent.
fn faulted_walk(
    ms: u64,
    mut fault: impl FnMut(u64, &mut ForcePlateFrame) -> bool,
) -> (Vec<KneeLoadFrame>, Vec<StepEvent>) {
    let mut w = Walk::new();
    for slot in 0..ms {
        let mut f = w.next_plates();
        if fault(slot, &mut f) {
            w.send(&f);
        }
    }
    (w.frames, w.steps)
}

/// The largest difference, N, between a clean frame of `faulted` and the frame of `clean` at
/// the same time, over both legs' vertical GRF and medial force; and how many were clean.
fn clean_frame_error(clean: &[KneeLoadFrame], faulted: &[KneeLoadFrame]) -> (f64, usize) {
    let mut worst: f64 = 0.0;
    let mut compared = 0;
    for f in faulted {
        let quality = f.quality | f.legs[0].quality | f.legs[1].quality;
        if quality & !NOT_ABOUT_INPUT != 0 {
            continue;
        }
        let Some(c) = clean.iter().find(|c| c.t_source_ns == f.t_source_ns) else {
            continue;
        };
        compared += 1;
        for (a, b) in f.legs.iter().zip(&c.legs) {
            worst = worst
                .max((a.vertical_grf_n - b.vertical_grf_n).abs())
                .max((a.medial_n - b.medial_n).abs());
        }
    }
    (worst, compared)
}

/// Every clean step of `faulted` is a step of `clean`: the same stance, the same peak.
fn unclean_or_true_steps(clean: &[StepEvent], faulted: &[StepEvent]) -> Result<(), String> {
    for s in faulted.iter().filter(|s| s.quality & !NOT_ABOUT_INPUT == 0) {
        let same = clean.iter().any(|c| {
            c.leg == s.leg
                && c.t_heel_strike_ns == s.t_heel_strike_ns
                && c.t_toe_off_ns == s.t_toe_off_ns
                && (c.peak1_medial_n - s.peak1_medial_n).abs() < 1.0
        });
        if !same {
            return Err(format!("a clean step no clean stream has: {s:?}"));
        }
    }
    Ok(())
}

fn assert_no_clean_wrong_number(name: &str, faulted: (Vec<KneeLoadFrame>, Vec<StepEvent>)) {
    let (clean_frames, clean_steps) = faulted_walk(3000, |_, _| true);
    let (frames, steps) = faulted;
    let (worst, compared) = clean_frame_error(&clean_frames, &frames);
    assert!(compared > 1000, "{name}: only {compared} clean frames");
    // 1 % of a 800 N disturbance, the most a settled filter may still carry.
    assert!(
        worst < 8.0,
        "{name}: a clean frame is {worst:.2} N off the clean stream"
    );
    if let Err(e) = unclean_or_true_steps(&clean_steps, &steps) {
        panic!("{name}: {e}");
    }
}

#[test]
fn a_lossy_link_then_a_restart_gives_no_clean_wrong_number() {
    // Two of every three frames lost for 400 ms, then the publisher restarts (seq from 0,
    // the clock running on) mid-stance.
    let faulted = faulted_walk(3000, |slot, f| {
        if slot >= 1200 {
            f.seq = slot - 1200;
        }
        !(800..1200).contains(&slot) || slot % 3 == 0
    });
    assert_no_clean_wrong_number("lossy link, restart", faulted);
}

#[test]
fn a_storm_of_single_lost_frames_gives_no_clean_wrong_number() {
    let faulted = faulted_walk(3000, |slot, _| {
        !(500..1500).contains(&slot) || slot % 2 == 0
    });
    assert_no_clean_wrong_number("gap storm", faulted);
}

#[test]
fn an_overflowed_burst_gives_no_clean_wrong_number() {
    // What a queue overflow leaves: runs of frames lost, some past `max_seq_gap`.
    let faulted = faulted_walk(3000, |slot, _| {
        !(700..1700).contains(&slot) || slot % 250 < 40
    });
    assert_no_clean_wrong_number("burst", faulted);
}

#[test]
fn a_frame_without_plates_mid_stance_is_flagged_and_splits_nothing() {
    let mut held = None;
    let faulted = faulted_walk(3000, |slot, f| {
        if slot == 1250 {
            // 250 ms into the right stance.
            f.plate_count = 0;
            held = Some(f.seq);
        }
        true
    });
    let frame = faulted.0.iter().find(|f| Some(f.seq) == held).copied();
    let frame = frame.unwrap_or_default();
    assert_ne!(frame.quality & flags::PLATE_FLAGGED, 0, "{frame:?}");
    // The right stance it fell in is one step, as on the clean stream.
    let (_, clean_steps) = faulted_walk(3000, |_, _| true);
    assert_eq!(faulted.1.len(), clean_steps.len(), "{:?}", faulted.1);
    assert_no_clean_wrong_number("plate_count 0", faulted);
}

#[test]
fn a_plate_count_above_the_configured_plates_is_flagged() {
    let mut w = Walk::new();
    w.walk_ms(100);
    let mut f = w.next_plates();
    f.plate_count = 3;
    f.plates[2].force_n = [0.0, 0.0, 900.0];
    let out = w.send(&f);
    assert_ne!(out.quality & flags::PLATE_FLAGGED, 0);
    assert_eq!(w.pipeline.counters().rejected, 1);
}
