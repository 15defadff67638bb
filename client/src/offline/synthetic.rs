//! Synthetic treadmill walking: deterministic force-plate and kinematics streams for genu.
//!
//! Owns [`SyntheticGait`], a seeded generator of the two input streams genud consumes
//! ([`ForcePlateFrame`] and [`KinematicsFrame`]) for one subject walking in place on a split-belt
//! instrumented treadmill, so tests, demos and benches get realistic input without hardware or a
//! recorded trial. The same [`SyntheticConfig`] (seed included) always gives the same samples.
//!
//! Assumptions, all from docs/conventions.md:
//! - Lab frame right-handed, Z up; the plate surfaces lie in Z = 0. Walking direction is
//!   [`SyntheticConfig::heading_rad`] in the lab XY plane, so nothing here assumes +X forward.
//! - Plate 0 is the **right** belt, plate 1 the **left**; `plate_count` is 2. Each plate is a
//!   0.5 m × 1.6 m belt surface centred beside the subject ([`SyntheticGait::plate_corners_m`]).
//! - Force is the GRF on the body; free moment about lab +Z; segment axes ISB-style (x anterior,
//!   y superior, z to the subject's right on both legs), origins at the proximal joint centres.
//!
//! Timing and step counting:
//! - At t = 0 the right leg is at 80 % of its gait cycle (mid-swing) and the left is in mid
//!   single support. The left stance in progress at t = 0 never counts.
//! - The first counted stance is the right one, heel strike at 20 % of a cycle after t = 0;
//!   counted stances then alternate right, left, right…
//! - With `steps: Some(N)` both streams end 60 ms after the N-th counted toe-off. The next
//!   stance has already begun then (double support), so a consumer sees its heel strike but never
//!   its toe-off: counting completed stances (swing → stance → swing) gives exactly N, counting
//!   heel strikes alone would give N + 1.
//! - Each stream has its own clock: a random start offset within one sample period, a rate drift
//!   of up to ±40 ppm and (with `noise`) Gaussian timestamp jitter, σ 10 µs for plates and
//!   σ 200 µs for kinematics. Signals are evaluated at the true sampling instant; `t_ns` is that
//!   instant plus jitter, forced strictly increasing. The true instants are on one shared clock.
//!
//! In swing a plate carries noise only and its COP holds the last toe-off position; like a real
//! plate's, the COP of an unloaded plate means nothing.
//!
//! The model is a tuned approximation, not a simulation:
//! - The ground reaction forces are shaped curves in stance progress.
//! - The leg chain follows the knee-angle curve and a planned foot pitch, with the stance foot
//!   rolling heel to toe on the belt at belt speed, and the pelvis riding on the stance leg.
//!   Stance hip and ankle angles, and the joins into swing, come out of that geometry.
//! - The frontal plane is set so that the GRF passes medial to the knee.
//!
//! At the defaults (noise off) the vertical GRF peaks at 1.17 and 1.13 BW over a 0.76 BW valley;
//! KAM by docs/conventions.md peaks at about 3.0 and 2.6 %BW·Ht and KFM at about 3.1 %BW·Ht. Medial
//! thrust lowers the first KAM peak by about a third. The gait is tuned for belt speeds of
//! 0.8–1.4 m/s; outside that range it stays finite but grows less typical.

use std::f64::consts::PI;

use crate::formats::stream::TrialSample;
use crate::vec3::{cross, dot, scale, sub, unit};
use genu_schemas::{
    ForcePlateFrame, KinematicsFrame, Leg, MAX_PLATES, PlateReading, SEGMENT_COUNT, Segment,
    SegmentPose, Vec3,
};

const GRAVITY_M_S2: f64 = genu_daemon::GRAVITY_M_S2;
/// Every [`Segment::bit`] set: the generator never loses a marker.
const ALL_SEGMENTS_VALID: u32 = (1 << SEGMENT_COUNT) - 1;
/// Stance as a fraction of the gait cycle; 0.6 leaves two 10 % double supports.
const STANCE_FRACTION: f64 = 0.6;
/// Right-leg gait phase at t = 0: mid-swing, so the first right heel strike is observed.
const START_PHASE: f64 = 0.8;
/// How long the streams run past the last counted toe-off, so detectors with filters see it.
const END_MARGIN_S: f64 = 0.060;
/// The clocks drift by up to this fraction; real DAQ and camera crystals sit at tens of ppm.
const MAX_CLOCK_DRIFT: f64 = 40e-6;

const PLATE_FORCE_NOISE_N: f64 = 2.0;
const PLATE_COP_NOISE_M: f64 = 0.001;
const PLATE_FREE_MOMENT_NOISE_NM: f64 = 0.1;
const PLATE_JITTER_S: f64 = 10e-6;
const KINEMATICS_POSITION_NOISE_M: f64 = 0.0005;
/// Orientation noise of 0.2° matches 0.5 mm marker noise over a ~15 cm marker cluster.
const KINEMATICS_ANGLE_NOISE_RAD: f64 = 0.2 * PI / 180.0;
const KINEMATICS_JITTER_S: f64 = 200e-6;

/// Belt-plate surface: along the walking direction and across it, m.
const PLATE_LENGTH_M: f64 = 1.6;
const PLATE_WIDTH_M: f64 = 0.5;
/// Gap between the two belts at the midline, m.
const BELT_GAP_M: f64 = 0.01;
/// Longest stride, in body heights, the leg chain can take on the belt with the knee still on
/// its curve; faster belts at a given cadence are clamped to it.
const MAX_STRIDE_HEIGHTS: f64 = 0.85;

/// What to generate. Out-of-range values are clamped by [`SyntheticConfig::sanitized`], which
/// [`SyntheticGait::new`] applies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyntheticConfig {
    /// Seed of every random choice (clock offsets, drift, jitter, noise). Default 1.
    pub seed: u64,
    /// Body mass, kg. Default 75; clamped to 20–300.
    pub body_mass_kg: f64,
    /// Standing height, m; segment lengths scale with it. Default 1.75; clamped to 1.0–2.3.
    pub height_m: f64,
    /// Belt speed, m/s. Default 1.2; clamped to 0.1 m/s and to a stride of at most 0.85·height
    /// (1.36 m/s at the default height and cadence). Tuned for 0.8–1.4 m/s.
    pub speed_m_s: f64,
    /// Steps per minute, counting stances of either leg. Default 110; clamped to 60–160.
    pub cadence_steps_per_min: f64,
    /// Force-plate sample rate, Hz. Default 1000; clamped to 100–20 000.
    pub plate_rate_hz: f64,
    /// Kinematics sample rate, Hz. Default 100; clamped to 10–1000.
    pub kinematics_rate_hz: f64,
    /// Walking direction in the lab XY plane, rad from lab +X towards +Y. Default 0.
    pub heading_rad: f64,
    /// Medial-thrust gait: the stance knee moves up to 1.5 cm (at 1.75 m) towards the midline.
    /// Forces are unchanged. Default false.
    pub medial_thrust: bool,
    /// With `medial_thrust`: complete stances (both legs counted) of normal walking before
    /// the thrust begins, as a retraining session's baseline. Default 0 (thrust throughout).
    pub medial_thrust_after: u32,
    /// Measurement noise: force σ 2 N, COP σ 1 mm, free moment σ 0.1 N·m, joint centres
    /// σ 0.5 mm, segment orientation σ 0.2°, timestamp jitter. Default true. Clock offsets and
    /// drift stay without it: they belong to the seeded clocks, not to the measurement.
    pub noise: bool,
    /// Number of complete stances to emit (both legs, alternating); `None` runs forever.
    pub steps: Option<u32>,
}

impl Default for SyntheticConfig {
    fn default() -> Self {
        SyntheticConfig {
            seed: 1,
            body_mass_kg: 75.0,
            height_m: 1.75,
            speed_m_s: 1.2,
            cadence_steps_per_min: 110.0,
            plate_rate_hz: 1000.0,
            kinematics_rate_hz: 100.0,
            heading_rad: 0.0,
            medial_thrust: false,
            medial_thrust_after: 0,
            noise: true,
            steps: None,
        }
    }
}

impl SyntheticConfig {
    /// The configuration the generator actually runs: non-finite numbers replaced by their
    /// defaults, the rest clamped to the ranges in the field docs. The speed limit keeps the
    /// stride within the leg's reach, beyond which the chain would stop being anatomical.
    pub fn sanitized(&self) -> SyntheticConfig {
        let d = SyntheticConfig::default();
        let pick = |v: f64, default: f64, lo: f64, hi: f64| {
            if v.is_finite() {
                v.clamp(lo, hi)
            } else {
                default
            }
        };
        let height_m = pick(self.height_m, d.height_m, 1.0, 2.3);
        let cadence = pick(
            self.cadence_steps_per_min,
            d.cadence_steps_per_min,
            60.0,
            160.0,
        );
        let max_speed_m_s = MAX_STRIDE_HEIGHTS * height_m * cadence / 120.0;
        SyntheticConfig {
            seed: self.seed,
            body_mass_kg: pick(self.body_mass_kg, d.body_mass_kg, 20.0, 300.0),
            height_m,
            speed_m_s: pick(self.speed_m_s, d.speed_m_s, 0.1, max_speed_m_s),
            cadence_steps_per_min: cadence,
            plate_rate_hz: pick(self.plate_rate_hz, d.plate_rate_hz, 100.0, 20_000.0),
            kinematics_rate_hz: pick(self.kinematics_rate_hz, d.kinematics_rate_hz, 10.0, 1000.0),
            heading_rad: if self.heading_rad.is_finite() {
                self.heading_rad
            } else {
                0.0
            },
            medial_thrust: self.medial_thrust,
            medial_thrust_after: self.medial_thrust_after,
            noise: self.noise,
            steps: self.steps,
        }
    }
}

/// The generator: a time-ordered merge of a force-plate stream and a kinematics stream.
#[derive(Debug, Clone)]
pub struct SyntheticGait {
    cfg: SyntheticConfig,
    model: GaitModel,
    plates: StreamClock,
    kinematics: StreamClock,
    plate_rng: SplitMix64,
    kinematics_rng: SplitMix64,
    pending_plate: Option<(ForcePlateFrame, f64)>,
    pending_kinematics: Option<KinematicsFrame>,
    completed_stances: u32,
    end_s: f64,
}

impl SyntheticGait {
    /// A generator for `cfg` after [`SyntheticConfig::sanitized`].
    pub fn new(cfg: SyntheticConfig) -> Self {
        let cfg = cfg.sanitized();
        let mut seeder = SplitMix64::new(cfg.seed);
        let mut clock_rng = SplitMix64::new(seeder.next_u64());
        let plate_rng = SplitMix64::new(seeder.next_u64());
        let kinematics_rng = SplitMix64::new(seeder.next_u64());
        let jitter = |s: f64| if cfg.noise { s } else { 0.0 };
        let plates = StreamClock::new(cfg.plate_rate_hz, jitter(PLATE_JITTER_S), &mut clock_rng);
        let kinematics = StreamClock::new(
            cfg.kinematics_rate_hz,
            jitter(KINEMATICS_JITTER_S),
            &mut clock_rng,
        );
        let mut model = GaitModel::new(&cfg);
        // A thrust that waits for its baseline stances starts as normal walking.
        model.medial_thrust = cfg.medial_thrust && cfg.medial_thrust_after == 0;
        let end_s = match cfg.steps {
            Some(n) => model.timing.counted_toe_off_s(i64::from(n) - 1) + END_MARGIN_S,
            None => f64::INFINITY,
        };
        let mut gait = SyntheticGait {
            cfg,
            model,
            plates,
            kinematics,
            plate_rng,
            kinematics_rng,
            pending_plate: None,
            pending_kinematics: None,
            completed_stances: 0,
            end_s,
        };
        gait.pending_plate = gait.produce_plate_frame();
        gait.pending_kinematics = gait.produce_kinematics_frame();
        gait
    }

    /// The next sample of either stream, in `t_ns` order (poses first on a tie, as a plate frame uses the newest pose at or before its time); `None` once
    /// both streams have passed the end.
    pub fn next_sample(&mut self) -> Option<TrialSample> {
        let plate_first = match (&self.pending_plate, &self.pending_kinematics) {
            (None, None) => return None,
            (Some(_), None) => true,
            (None, Some(_)) => false,
            (Some((p, _)), Some(k)) => p.t_ns < k.t_ns,
        };
        if plate_first {
            let (frame, t_s) = self.pending_plate.take()?;
            self.completed_stances = self.model.timing.completed_stances(t_s, self.cfg.steps);
            if self.cfg.medial_thrust
                && !self.model.medial_thrust
                && self.completed_stances >= self.cfg.medial_thrust_after
            {
                self.model.medial_thrust = true;
            }
            self.pending_plate = self.produce_plate_frame();
            Some(TrialSample::Plates(frame))
        } else {
            let frame = self.pending_kinematics.take()?;
            self.pending_kinematics = self.produce_kinematics_frame();
            Some(TrialSample::Kinematics(frame))
        }
    }

    /// Complete stances (heel strike and toe-off both after the stream start) whose toe-off
    /// lies at or before the last emitted plate frame. Equals `steps` at the end of the stream.
    pub fn completed_stances(&self) -> u32 {
        self.completed_stances
    }

    /// The configuration in use, after clamping.
    pub fn config(&self) -> &SyntheticConfig {
        &self.cfg
    }

    /// Switches medial-thrust gait on or off from the next sample on, as a subject who is
    /// told to change gait does. A leg already in stance shifts its knee at once.
    pub fn set_medial_thrust(&mut self, on: bool) {
        self.cfg.medial_thrust = on;
        self.model.medial_thrust = on;
    }

    /// Lab XY corners (counter-clockwise) of a plate's surface: plate 0 the right belt, 1 the
    /// left; `None` for other indices. Every COP the generator emits lies inside, noise included.
    pub fn plate_corners_m(&self, plate: usize) -> Option<[[f64; 2]; 4]> {
        let leg = Leg::from_index(u32::try_from(plate).ok()?)?;
        let s = leg.side_sign();
        let near_r = s * BELT_GAP_M / 2.0;
        let far_r = s * (BELT_GAP_M / 2.0 + PLATE_WIDTH_M);
        let half_l = PLATE_LENGTH_M / 2.0;
        let corner = |a: f64, r: f64| {
            let p = self.model.lab.point([a, 0.0, r]);
            [p[0], p[1]]
        };
        let mut corners = [
            corner(-half_l, near_r),
            corner(-half_l, far_r),
            corner(half_l, far_r),
            corner(half_l, near_r),
        ];
        // Mirroring flips the winding between the belts; report both counter-clockwise.
        let twice_area: f64 = (0..4)
            .map(|i| {
                let (a, b) = (corners[i], corners[(i + 1) % 4]);
                a[0] * b[1] - b[0] * a[1]
            })
            .sum();
        if twice_area < 0.0 {
            corners.reverse();
        }
        Some(corners)
    }

    /// Time of the `k`-th counted heel strike (k = 0 is the first, a right one), s on the
    /// shared clock. Stances alternate right, left, right…
    pub fn heel_strike_s(&self, k: u32) -> f64 {
        self.model.timing.counted_heel_strike_s(i64::from(k))
    }

    /// Time of the `k`-th counted toe-off, s on the shared clock.
    pub fn toe_off_s(&self, k: u32) -> f64 {
        self.model.timing.counted_toe_off_s(i64::from(k))
    }

    fn produce_plate_frame(&mut self) -> Option<(ForcePlateFrame, f64)> {
        let t_s = self.plates.time_s(self.plates.next_seq);
        if t_s > self.end_s {
            return None;
        }
        let mut plates = [PlateReading::default(); MAX_PLATES];
        for leg in Leg::BOTH {
            let mut reading = self.model.plate_reading(leg, t_s);
            if self.cfg.noise {
                add_plate_noise(&mut reading, &mut self.plate_rng);
            }
            plates[plate_index(leg)] = reading;
        }
        let (seq, t_ns) = self.plates.stamp(t_s, &mut self.plate_rng);
        let frame = ForcePlateFrame {
            seq,
            t_ns,
            plate_count: 2,
            reserved: 0,
            plates,
        };
        Some((frame, t_s))
    }

    fn produce_kinematics_frame(&mut self) -> Option<KinematicsFrame> {
        let t_s = self.kinematics.time_s(self.kinematics.next_seq);
        if t_s > self.end_s {
            return None;
        }
        let mut segments = self.model.segment_poses(t_s);
        if self.cfg.noise {
            for pose in &mut segments {
                add_pose_noise(pose, &mut self.kinematics_rng);
            }
        }
        let (seq, t_ns) = self.kinematics.stamp(t_s, &mut self.kinematics_rng);
        Some(KinematicsFrame {
            seq,
            t_ns,
            valid_mask: ALL_SEGMENTS_VALID,
            reserved: 0,
            segments,
        })
    }
}

impl Iterator for SyntheticGait {
    type Item = TrialSample;

    fn next(&mut self) -> Option<TrialSample> {
        self.next_sample()
    }
}

/// Plate number of a leg's belt.
fn plate_index(leg: Leg) -> usize {
    match leg {
        Leg::Right => 0,
        Leg::Left => 1,
    }
}

fn add_plate_noise(reading: &mut PlateReading, rng: &mut SplitMix64) {
    for f in &mut reading.force_n {
        *f += PLATE_FORCE_NOISE_N * rng.gaussian();
    }
    // The COP stays on the plate surface: only its horizontal coordinates are noisy.
    reading.cop_m[0] += PLATE_COP_NOISE_M * rng.gaussian();
    reading.cop_m[1] += PLATE_COP_NOISE_M * rng.gaussian();
    reading.free_moment_nm += PLATE_FREE_MOMENT_NOISE_NM * rng.gaussian();
}

fn add_pose_noise(pose: &mut SegmentPose, rng: &mut SplitMix64) {
    for p in &mut pose.origin_m {
        *p += KINEMATICS_POSITION_NOISE_M * rng.gaussian();
    }
    // Rotate by a small random rotation vector so the matrix stays exactly a rotation.
    let w = [
        KINEMATICS_ANGLE_NOISE_RAD * rng.gaussian(),
        KINEMATICS_ANGLE_NOISE_RAD * rng.gaussian(),
        KINEMATICS_ANGLE_NOISE_RAD * rng.gaussian(),
    ];
    for c in 0..3 {
        let axis = [
            pose.rotation[3 * c],
            pose.rotation[3 * c + 1],
            pose.rotation[3 * c + 2],
        ];
        let rotated = rotate_by_vector(axis, w);
        pose.rotation[3 * c..3 * c + 3].copy_from_slice(&rotated);
    }
}

// ---------------------------------------------------------------------------------------------
// Clocks and randomness
// ---------------------------------------------------------------------------------------------

/// One acquisition device's sample clock, as seen on the shared clock.
#[derive(Debug, Clone)]
struct StreamClock {
    start_s: f64,
    period_s: f64,
    jitter_s: f64,
    next_seq: u64,
    last_t_ns: Option<u64>,
}

impl StreamClock {
    fn new(rate_hz: f64, jitter_s: f64, rng: &mut SplitMix64) -> Self {
        let nominal_period_s = 1.0 / rate_hz;
        let drift = MAX_CLOCK_DRIFT * (2.0 * rng.uniform() - 1.0);
        StreamClock {
            start_s: nominal_period_s * rng.uniform(),
            period_s: nominal_period_s / (1.0 + drift),
            jitter_s,
            next_seq: 0,
            last_t_ns: None,
        }
    }

    /// True sampling instant of frame `seq`; multiplied, not accumulated, so it never drifts
    /// numerically on endless runs.
    fn time_s(&self, seq: u64) -> f64 {
        self.start_s + seq as f64 * self.period_s
    }

    /// Consumes the next frame's seq and returns it with its timestamp.
    fn stamp(&mut self, t_s: f64, rng: &mut SplitMix64) -> (u64, u64) {
        let jitter_s = if self.jitter_s > 0.0 {
            self.jitter_s * rng.gaussian()
        } else {
            0.0
        };
        let raw_ns = ((t_s + jitter_s) * 1e9).round().max(0.0) as u64;
        let t_ns = match self.last_t_ns {
            Some(last) => raw_ns.max(last + 1),
            None => raw_ns,
        };
        self.last_t_ns = Some(t_ns);
        let seq = self.next_seq;
        self.next_seq += 1;
        (seq, t_ns)
    }
}

/// SplitMix64 (Steele, Lea & Flood 2014): tiny, fast and good enough for measurement noise.
#[derive(Debug, Clone)]
struct SplitMix64 {
    state: u64,
    spare_gaussian: Option<f64>,
}

impl SplitMix64 {
    fn new(seed: u64) -> Self {
        SplitMix64 {
            state: seed,
            spare_gaussian: None,
        }
    }

    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1) with 53 random bits.
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal by Box–Muller, using both outputs of each pair.
    fn gaussian(&mut self) -> f64 {
        if let Some(g) = self.spare_gaussian.take() {
            return g;
        }
        // 1 − u lies in (0, 1], so the logarithm is finite.
        let radius = (-2.0 * (1.0 - self.uniform()).ln()).sqrt();
        let angle = 2.0 * PI * self.uniform();
        self.spare_gaussian = Some(radius * angle.sin());
        radius * angle.cos()
    }
}

// ---------------------------------------------------------------------------------------------
// Gait model
// ---------------------------------------------------------------------------------------------

/// Segment dimensions, scaled from standing height: Winter's segment-length fractions, and
/// foot, pelvis and step-width values typical of adults.
#[derive(Debug, Clone, Copy)]
struct Body {
    weight_n: f64,
    height_m: f64,
    thigh_m: f64,
    shank_m: f64,
    /// Ankle centre above the sole with the foot flat.
    ankle_height_m: f64,
    /// Heel contact point, along the foot x axis from the ankle (negative: behind).
    heel_x_m: f64,
    /// Forefoot (metatarsal-head) rocker point along the foot x axis from the ankle.
    forefoot_x_m: f64,
    hip_half_width_m: f64,
    /// Half the step width: the ankle's distance from the midline.
    foot_half_width_m: f64,
    pelvis_sway_m: f64,
    medial_thrust_m: f64,
}

impl Body {
    fn new(cfg: &SyntheticConfig) -> Self {
        let h = cfg.height_m;
        Body {
            weight_n: cfg.body_mass_kg * GRAVITY_M_S2,
            height_m: h,
            thigh_m: 0.245 * h,
            shank_m: 0.246 * h,
            ankle_height_m: 0.039 * h,
            heel_x_m: -0.029 * h,
            forefoot_x_m: 0.086 * h,
            hip_half_width_m: 0.0486 * h,
            foot_half_width_m: 0.034 * h,
            pelvis_sway_m: 0.008 * h,
            medial_thrust_m: 0.0086 * h,
        }
    }

    /// Hip-to-ankle distance at a knee flexion angle.
    fn leg_length_m(&self, knee_flexion_rad: f64) -> f64 {
        let (t, s) = (self.thigh_m, self.shank_m);
        (t * t + s * s + 2.0 * t * s * knee_flexion_rad.cos()).sqrt()
    }
}

/// When each leg is in which part of its gait cycle. Phase 0 is that leg's heel strike.
#[derive(Debug, Clone, Copy)]
struct GaitTiming {
    cycle_s: f64,
}

impl GaitTiming {
    fn right_phase(&self, t_s: f64) -> f64 {
        (START_PHASE + t_s / self.cycle_s).rem_euclid(1.0)
    }

    /// The right leg leads the left by half a cycle.
    fn leg_phase(leg: Leg, right_phase: f64) -> f64 {
        match leg {
            Leg::Right => right_phase,
            Leg::Left => (right_phase + 0.5).rem_euclid(1.0),
        }
    }

    /// Heel strike of counted stance k (negative k: stances before the first counted one).
    fn counted_heel_strike_s(&self, k: i64) -> f64 {
        (1.0 - START_PHASE) * self.cycle_s + k as f64 * 0.5 * self.cycle_s
    }

    fn counted_toe_off_s(&self, k: i64) -> f64 {
        self.counted_heel_strike_s(k) + STANCE_FRACTION * self.cycle_s
    }

    fn completed_stances(&self, t_s: f64, limit: Option<u32>) -> u32 {
        let first_toe_off_s = self.counted_toe_off_s(0);
        if t_s < first_toe_off_s {
            return 0;
        }
        let n = ((t_s - first_toe_off_s) / (0.5 * self.cycle_s)).floor() + 1.0;
        let n = n.min(f64::from(u32::MAX)) as u32;
        limit.map_or(n, |l| n.min(l))
    }
}

/// Maps body-frame vectors (anterior, superior, right) into the lab; right-handed like the
/// segment axes, so cross products carry over.
#[derive(Debug, Clone, Copy)]
struct LabFrame {
    forward: Vec3,
    right: Vec3,
}

impl LabFrame {
    fn new(heading_rad: f64) -> Self {
        let (s, c) = heading_rad.sin_cos();
        LabFrame {
            forward: [c, s, 0.0],
            // forward × up: the subject's right.
            right: [s, -c, 0.0],
        }
    }

    fn vector(&self, b: Vec3) -> Vec3 {
        [
            self.forward[0] * b[0] + self.right[0] * b[2],
            self.forward[1] * b[0] + self.right[1] * b[2],
            b[1],
        ]
    }

    /// Positions map like vectors: the lab origin is on the belt surface under the pelvis'
    /// mean position, between the belts.
    fn point(&self, b: Vec3) -> Vec3 {
        self.vector(b)
    }
}

/// Sagittal angles of one leg's segments from the vertical, rad, about the body's right axis,
/// positive when the segment's distal end swings forward. Hip flexion is the thigh angle plus
/// the pelvic tilt.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LegAngles {
    thigh_rad: f64,
    shank_rad: f64,
    foot_rad: f64,
}

impl LegAngles {
    fn knee_flexion_rad(&self) -> f64 {
        self.thigh_rad - self.shank_rad
    }

    fn ankle_dorsiflexion_rad(&self) -> f64 {
        self.foot_rad - self.shank_rad
    }

    /// Per-joint difference, for blending the swing between its end poses.
    fn joint_offsets(&self, other: &LegAngles) -> [f64; 3] {
        [
            self.thigh_rad - other.thigh_rad,
            self.knee_flexion_rad() - other.knee_flexion_rad(),
            self.ankle_dorsiflexion_rad() - other.ankle_dorsiflexion_rad(),
        ]
    }

    /// From hip flexion (thigh against the tilted pelvis), knee flexion and ankle dorsiflexion.
    fn from_joints(hip_rad: f64, knee_rad: f64, ankle_rad: f64) -> Self {
        let thigh_rad = hip_rad - PELVIC_TILT_RAD;
        let shank_rad = thigh_rad - knee_rad;
        LegAngles {
            thigh_rad,
            shank_rad,
            foot_rad: shank_rad + ankle_rad,
        }
    }
}

/// Normal-gait joint angle curves (Winter 1991; Perry), degrees over the gait cycle. In stance
/// only the knee curve is used directly; hip and ankle then follow from the foot on the belt.
const HIP_FLEXION_DEG: PeriodicCurve = PeriodicCurve {
    keys: &[(0.0, 30.0), (0.55, -10.0), (0.87, 34.0)],
};
const KNEE_FLEXION_DEG: PeriodicCurve = PeriodicCurve {
    keys: &[
        (0.0, 5.0),
        (0.15, 18.0),
        (0.40, 5.0),
        (0.50, 22.0),
        (0.60, 40.0),
        (0.73, 60.0),
        (0.88, 25.0),
        (0.97, 3.0),
    ],
};
const ANKLE_DORSIFLEXION_DEG: PeriodicCurve = PeriodicCurve {
    keys: &[
        (0.0, 0.0),
        (0.07, -5.0),
        (0.45, 10.0),
        (0.62, -15.0),
        (0.72, -5.0),
        (0.80, 3.0),
        (0.92, 2.0),
    ],
};

/// Foot pitch on the belt (toes up positive), deg, and where the rockers change, in stance
/// progress: heel rocker to foot flat, flat, then heel rise until toe-off. After heel-off the
/// plan only sets the pelvis height; the actual heel rise is solved (see `stance_angles`).
const HEEL_STRIKE_PITCH_DEG: f64 = 20.0;
const FOOT_FLAT_PROGRESS: f64 = 0.13;
const HEEL_OFF_PROGRESS: f64 = 0.55;
const PLANNED_TOE_OFF_PITCH_DEG: f64 = -55.0;
/// Steepest heel rise the stance solution may use.
const MAX_HEEL_RISE_PITCH_DEG: f64 = -70.0;
/// Where the heel lands: half a step ahead of the hip, less this share of the heel–forefoot
/// length (0.5 would put the hip exactly midway between the feet in double support).
const LANDING_ROCKER_SHARE: f64 = 0.25;
/// The COP line runs this far (in body heights) medial of the ankle centre: the loaded heel
/// and first metatarsal sit slightly inside the ankle's line.
const COP_MEDIAL_OFFSET_HEIGHTS: f64 = 0.003;
/// Anterior pelvic tilt: hip flexion is the thigh's angle from the tilted pelvis.
const PELVIC_TILT_RAD: f64 = 5.0 * PI / 180.0;

/// Everything that turns time into plate readings and segment poses, without noise.
#[derive(Debug, Clone)]
struct GaitModel {
    body: Body,
    timing: GaitTiming,
    lab: LabFrame,
    belt_speed_m_s: f64,
    medial_thrust: bool,
    /// Joint-angle corrections (hip, knee, ankle) that join the curve-driven swing to the
    /// solved stance at toe-off and at heel strike.
    swing_offsets_at_toe_off: [f64; 3],
    swing_offsets_at_heel_strike: [f64; 3],
}

/// A stance foot's ankle centre (anterior, superior; body frame) and pitch.
#[derive(Debug, Clone, Copy)]
struct StanceFoot {
    ankle_ap_m: f64,
    ankle_up_m: f64,
    pitch_rad: f64,
}

/// Joint centres of one leg in the body frame (anterior, superior, right).
#[derive(Debug, Clone, Copy)]
struct LegChain {
    hip: Vec3,
    knee: Vec3,
    ankle: Vec3,
    foot_pitch_rad: f64,
}

impl GaitModel {
    fn new(cfg: &SyntheticConfig) -> Self {
        let mut model = GaitModel {
            body: Body::new(cfg),
            timing: GaitTiming {
                cycle_s: 120.0 / cfg.cadence_steps_per_min,
            },
            lab: LabFrame::new(cfg.heading_rad),
            belt_speed_m_s: cfg.speed_m_s,
            medial_thrust: cfg.medial_thrust,
            swing_offsets_at_toe_off: [0.0; 3],
            swing_offsets_at_heel_strike: [0.0; 3],
        };
        // The gait is periodic and symmetric, so the right leg's two joins serve both legs.
        let at_toe_off = model.stance_angles(STANCE_FRACTION, STANCE_FRACTION);
        let at_heel_strike = model.stance_angles(0.0, 0.0);
        model.swing_offsets_at_toe_off = at_toe_off.joint_offsets(&curve_angles(STANCE_FRACTION));
        model.swing_offsets_at_heel_strike = at_heel_strike.joint_offsets(&curve_angles(0.0));
        model
    }

    fn stance_duration_s(&self) -> f64 {
        STANCE_FRACTION * self.timing.cycle_s
    }

    // --- force plates ------------------------------------------------------------------------

    fn plate_reading(&self, leg: Leg, t_s: f64) -> PlateReading {
        let phase = GaitTiming::leg_phase(leg, self.timing.right_phase(t_s));
        let s = leg.side_sign();
        let bw = self.body.weight_n;
        if phase >= STANCE_FRACTION {
            // Unloaded: hold the COP where the last stance left it, under the toe-off forefoot.
            return PlateReading {
                cop_m: self.lab.point(self.cop_body_m(leg, 1.0)),
                ..PlateReading::default()
            };
        }
        let u = phase / STANCE_FRACTION;
        let vertical_n = vertical_grf_bw(u) * bw;
        let force_body = [
            anteroposterior_grf_bw(u) * bw,
            vertical_n,
            -s * medial_grf_ratio(u) * vertical_n,
        ];
        PlateReading {
            force_n: self.lab.vector(force_body),
            cop_m: self.lab.point(self.cop_body_m(leg, u)),
            free_moment_nm: s * free_moment_bw_ht(u) * bw * self.body.height_m,
            flags: 0,
            reserved: 0,
        }
    }

    /// COP in the body frame at stance progress u: it rolls from the heel to the forefoot along
    /// the foot while the whole foot rides backwards on the belt.
    fn cop_body_m(&self, leg: Leg, u: f64) -> Vec3 {
        let along_foot_m = self.cop_along_foot_m(u);
        let ap_m = self.heel_contact_ap_m(u) + (along_foot_m - self.body.heel_x_m);
        let s = leg.side_sign();
        let medial_m = COP_MEDIAL_OFFSET_HEIGHTS * self.body.height_m;
        [ap_m, 0.0, s * (self.body.foot_half_width_m - medial_m)]
    }

    /// Along the foot x axis from the ankle: quick off the heel, slowing through mid-stance and
    /// settling under the forefoot by the time the heel has risen, so the COP stays inside the
    /// part of the foot that is on the belt.
    fn cop_along_foot_m(&self, u: f64) -> f64 {
        let start_m = self.body.heel_x_m + 0.003 * self.body.height_m;
        let travel_m = self.body.forefoot_x_m - start_m;
        start_m + travel_m * (0.5 * PI * u).sin()
    }

    /// The heel's contact point on the belt (its extension once the heel has lifted). At the
    /// other foot's heel strike the hip is a little ahead of midway between the trailing
    /// forefoot and the leading heel, so the trailing leg can still reach the belt at toe-off.
    fn heel_contact_ap_m(&self, u: f64) -> f64 {
        let step_length_m = self.belt_speed_m_s * 0.5 * self.timing.cycle_s;
        let rocker_m = self.body.forefoot_x_m - self.body.heel_x_m;
        let landing_m = (0.5 * step_length_m - LANDING_ROCKER_SHARE * rocker_m).max(0.0);
        landing_m - self.belt_speed_m_s * self.stance_duration_s() * u
    }

    // --- kinematics --------------------------------------------------------------------------

    fn segment_poses(&self, t_s: f64) -> [SegmentPose; SEGMENT_COUNT] {
        let right_phase = self.timing.right_phase(t_s);
        let pelvis = [
            0.0,
            self.pelvis_height_m(right_phase),
            self.pelvis_sway_m(right_phase),
        ];
        let mut poses = [SegmentPose::default(); SEGMENT_COUNT];
        // Anterior tilt turns the pelvis x axis down and its y axis forwards.
        let (sin_t, cos_t) = PELVIC_TILT_RAD.sin_cos();
        poses[Segment::Pelvis.index()] = SegmentPose {
            origin_m: self.lab.point(pelvis),
            rotation: self.lab_rotation([cos_t, -sin_t, 0.0], [sin_t, cos_t, 0.0], [0.0, 0.0, 1.0]),
        };
        for leg in Leg::BOTH {
            let chain = self.leg_chain(leg, right_phase, pelvis);
            let [thigh, shank, foot] = Segment::of_leg(leg);
            poses[thigh.index()] = self.segment_pose(chain.hip, chain.knee);
            poses[shank.index()] = self.segment_pose(chain.knee, chain.ankle);
            let (sin_p, cos_p) = chain.foot_pitch_rad.sin_cos();
            poses[foot.index()] = SegmentPose {
                origin_m: self.lab.point(chain.ankle),
                rotation: self.lab_rotation(
                    [cos_p, sin_p, 0.0],
                    [-sin_p, cos_p, 0.0],
                    [0.0, 0.0, 1.0],
                ),
            };
        }
        poses
    }

    /// A long segment from its proximal to its distal joint centre: y runs distal → proximal,
    /// z stays as close to the body's right as y allows.
    fn segment_pose(&self, proximal: Vec3, distal: Vec3) -> SegmentPose {
        let y = normalize(sub(proximal, distal));
        let right = [0.0, 0.0, 1.0];
        let z = normalize(sub(right, scale(y, dot(right, y))));
        let x = cross(y, z);
        SegmentPose {
            origin_m: self.lab.point(proximal),
            rotation: self.lab_rotation(x, y, z),
        }
    }

    fn lab_rotation(&self, x: Vec3, y: Vec3, z: Vec3) -> [f64; 9] {
        let (x, y, z) = (self.lab.vector(x), self.lab.vector(y), self.lab.vector(z));
        [x[0], x[1], x[2], y[0], y[1], y[2], z[0], z[1], z[2]]
    }

    fn leg_chain(&self, leg: Leg, right_phase: f64, pelvis: Vec3) -> LegChain {
        let phase = GaitTiming::leg_phase(leg, right_phase);
        let s = leg.side_sign();
        let hip_up_m = pelvis[1];
        let angles = if phase < STANCE_FRACTION {
            self.stance_angles(phase, right_phase)
        } else {
            self.swing_angles(phase)
        };
        let knee_ap = self.body.thigh_m * angles.thigh_rad.sin();
        let knee_up = hip_up_m - self.body.thigh_m * angles.thigh_rad.cos();
        let ankle_ap = knee_ap + self.body.shank_m * angles.shank_rad.sin();
        let ankle_up = knee_up - self.body.shank_m * angles.shank_rad.cos();

        // Frontal plane: the hip rides on the swaying pelvis, the foot keeps its line on the
        // belt, and the knee sits on the hip–ankle line unless medial thrust pulls it inwards.
        // The segments tilt by under 2°, so their lengths change by well under a millimetre.
        let hip_r = pelvis[2] + s * self.body.hip_half_width_m;
        let ankle_r = s * self.body.foot_half_width_m;
        let thigh_share = self.body.thigh_m / (self.body.thigh_m + self.body.shank_m);
        let knee_r = hip_r + (ankle_r - hip_r) * thigh_share - s * self.medial_thrust_m(phase);
        LegChain {
            hip: [0.0, hip_up_m, hip_r],
            knee: [knee_ap, knee_up, knee_r],
            ankle: [ankle_ap, ankle_up, ankle_r],
            foot_pitch_rad: angles.foot_rad,
        }
    }

    /// Stance: the thigh and shank reach the foot from the hip by two-link inverse kinematics,
    /// knee forwards. Until heel-off the foot's pitch is planned; after it, the pitch is the
    /// heel rise that keeps the knee on its curve. That is how the trailing leg shares the
    /// pelvis with the leading one in double support without either knee leaving its curve.
    fn stance_angles(&self, phase: f64, right_phase: f64) -> LegAngles {
        let u = phase / STANCE_FRACTION;
        let hip_up_m = self.pelvis_height_m(right_phase);
        let foot = if u > HEEL_OFF_PROGRESS {
            let leg_m = self.body.leg_length_m(KNEE_FLEXION_DEG.at_rad(phase));
            self.heel_rise_foot(u, hip_up_m, leg_m)
        } else {
            self.stance_foot(u, planned_foot_pitch_rad(u))
        };
        let (thigh_rad, shank_rad) = self.reach(foot.ankle_ap_m, foot.ankle_up_m - hip_up_m);
        LegAngles {
            thigh_rad,
            shank_rad,
            foot_rad: foot.pitch_rad,
        }
    }

    /// Swing: the normal-gait curves, shifted by offsets that fade from the toe-off join to the
    /// heel-strike join so the pose is continuous at both ends.
    fn swing_angles(&self, phase: f64) -> LegAngles {
        // Each join fades within its half of the swing, so mid-swing is the plain curve and
        // the foot clears the belt as in normal gait.
        let w = (phase - STANCE_FRACTION) / (1.0 - STANCE_FRACTION);
        let from_toe_off = 1.0 - smoothstep(2.0 * w);
        let to_heel_strike = smoothstep(2.0 * w - 1.0);
        let curve = curve_angles(phase);
        let off = |i: usize| {
            self.swing_offsets_at_toe_off[i] * from_toe_off
                + self.swing_offsets_at_heel_strike[i] * to_heel_strike
        };
        LegAngles::from_joints(
            curve.thigh_rad + PELVIC_TILT_RAD + off(0),
            curve.knee_flexion_rad() + off(1),
            curve.ankle_dorsiflexion_rad() + off(2),
        )
    }

    /// Thigh and shank angles that put the ankle at (ap, up) from the hip; an out-of-reach
    /// target gets the straight (or fully folded) leg pointing at it.
    fn reach(&self, ap_m: f64, up_m: f64) -> (f64, f64) {
        let (t, s) = (self.body.thigh_m, self.body.shank_m);
        let d = (ap_m * ap_m + up_m * up_m)
            .sqrt()
            .clamp((t - s).abs() + 1e-9, t + s);
        let cos_knee = ((d * d - t * t - s * s) / (2.0 * t * s)).clamp(-1.0, 1.0);
        let knee_flexion_rad = cos_knee.acos();
        let cos_hip = ((t * t + d * d - s * s) / (2.0 * t * d)).clamp(-1.0, 1.0);
        // The hip–ankle line's angle, in the same sense as the segment angles.
        let line_rad = ap_m.atan2(-up_m);
        let thigh_rad = line_rad + cos_hip.acos();
        (thigh_rad, thigh_rad - knee_flexion_rad)
    }

    /// The stance foot at a pitch: it rolls over the heel while toes-up and over the forefoot
    /// once the heel has lifted, the rolling point riding on the belt.
    fn stance_foot(&self, u: f64, pitch_rad: f64) -> StanceFoot {
        let heel_ap_m = self.heel_contact_ap_m(u);
        let (pivot_x_m, pivot_ap_m) = if pitch_rad >= 0.0 {
            (self.body.heel_x_m, heel_ap_m)
        } else {
            let forefoot_ap_m = heel_ap_m + self.body.forefoot_x_m - self.body.heel_x_m;
            (self.body.forefoot_x_m, forefoot_ap_m)
        };
        let pivot_y_m = -self.body.ankle_height_m;
        let (sin_p, cos_p) = pitch_rad.sin_cos();
        let pivot_from_ankle = [
            pivot_x_m * cos_p - pivot_y_m * sin_p,
            pivot_x_m * sin_p + pivot_y_m * cos_p,
        ];
        StanceFoot {
            ankle_ap_m: pivot_ap_m - pivot_from_ankle[0],
            ankle_up_m: -pivot_from_ankle[1],
            pitch_rad,
        }
    }

    /// The heel-rise pitch that puts the ankle `leg_m` from the hip. Lifting the heel swings
    /// the ankle about the forefoot towards the hip, so the distance falls monotonically with
    /// pitch and bisection finds it; out of range, the nearer end wins.
    fn heel_rise_foot(&self, u: f64, hip_up_m: f64, leg_m: f64) -> StanceFoot {
        let distance_m = |pitch_rad: f64| {
            let f = self.stance_foot(u, pitch_rad);
            f.ankle_ap_m.hypot(f.ankle_up_m - hip_up_m)
        };
        let (mut flat, mut lifted) = (0.0, MAX_HEEL_RISE_PITCH_DEG.to_radians());
        if distance_m(flat) <= leg_m {
            return self.stance_foot(u, flat);
        }
        if distance_m(lifted) >= leg_m {
            return self.stance_foot(u, lifted);
        }
        for _ in 0..40 {
            let mid = 0.5 * (flat + lifted);
            if distance_m(mid) > leg_m {
                flat = mid;
            } else {
                lifted = mid;
            }
        }
        self.stance_foot(u, 0.5 * (flat + lifted))
    }

    /// Hip height at which a stance leg on its planned foot has its knee on the knee curve.
    /// The hip is at AP 0 (walking in place), so the ankle's AP is the horizontal reach.
    fn hip_height_on_planned_foot_m(&self, phase: f64) -> f64 {
        let u = phase / STANCE_FRACTION;
        let foot = self.stance_foot(u, planned_foot_pitch_rad(u));
        let leg_m = self.body.leg_length_m(KNEE_FLEXION_DEG.at_rad(phase));
        let drop_sq = leg_m * leg_m - foot.ankle_ap_m * foot.ankle_ap_m;
        foot.ankle_up_m + drop_sq.max(0.0).sqrt()
    }

    /// The pelvis rides on the support leg, the stance leg whose heel strike is the latest
    /// (phase < 0.5; exactly one leg at any time). Through heel rise it is eased towards the
    /// height the other leg needs at its heel strike, so the handover is continuous.
    fn pelvis_height_m(&self, right_phase: f64) -> f64 {
        let phase = right_phase.rem_euclid(0.5);
        let planned_m = self.hip_height_on_planned_foot_m(phase);
        let heel_off_phase = HEEL_OFF_PROGRESS * STANCE_FRACTION;
        if phase <= heel_off_phase {
            return planned_m;
        }
        let handover_m =
            self.hip_height_on_planned_foot_m(0.0) - self.hip_height_on_planned_foot_m(0.5);
        planned_m + handover_m * smoothstep((phase - heel_off_phase) / (0.5 - heel_off_phase))
    }

    /// Lateral pelvis sway, towards the stance leg, peaking at mid single support.
    fn pelvis_sway_m(&self, right_phase: f64) -> f64 {
        let mid_stance_phase = 0.5 * STANCE_FRACTION;
        self.body.pelvis_sway_m * (2.0 * PI * (right_phase - mid_stance_phase)).cos()
    }

    /// Medial knee shift of medial-thrust gait: in from late swing, held through loading and
    /// mid-stance, out again through push-off.
    fn medial_thrust_m(&self, phase: f64) -> f64 {
        if !self.medial_thrust {
            return 0.0;
        }
        let p = if phase > 0.9 { phase - 1.0 } else { phase };
        let rise = smoothstep((p + 0.1) / 0.15);
        let fall = 1.0 - smoothstep((p - 0.42) / 0.25);
        self.body.medial_thrust_m * rise * fall
    }
}

/// The curve-driven leg pose at a gait phase.
fn curve_angles(phase: f64) -> LegAngles {
    LegAngles::from_joints(
        HIP_FLEXION_DEG.at_rad(phase),
        KNEE_FLEXION_DEG.at_rad(phase),
        ANKLE_DORSIFLEXION_DEG.at_rad(phase),
    )
}

/// Planned foot pitch: heel rocker, foot flat, then a heel rise that accelerates into push-off.
fn planned_foot_pitch_rad(u: f64) -> f64 {
    let deg = if u < FOOT_FLAT_PROGRESS {
        HEEL_STRIKE_PITCH_DEG * (1.0 - smoothstep(u / FOOT_FLAT_PROGRESS))
    } else if u < HEEL_OFF_PROGRESS {
        0.0
    } else {
        let x = (u - HEEL_OFF_PROGRESS) / (1.0 - HEEL_OFF_PROGRESS);
        PLANNED_TOE_OFF_PITCH_DEG * x * x
    };
    deg.to_radians()
}

// --- ground reaction force shapes, in stance progress u ∈ [0, 1] --------------------------------

/// Vertical GRF / BW: the double hump (weight acceptance, mid-stance valley, push-off).
fn vertical_grf_bw(u: f64) -> f64 {
    let x = PI * u;
    1.19 * (x.sin() + 0.36 * (3.0 * x).sin()) + 0.02 * (2.0 * x).sin()
}

/// Anterior GRF / BW along the walking direction: braking, then propulsion, with zero net
/// impulse as steady treadmill walking needs. The second harmonic moves the peaks outwards.
fn anteroposterior_grf_bw(u: f64) -> f64 {
    let x = 2.0 * PI * u;
    -0.17 * x.sin() - 0.05 * (2.0 * x).sin()
}

/// Medial GRF as a fraction of the vertical: the GRF leans towards the body's centre of mass,
/// a little less so at push-off.
fn medial_grf_ratio(u: f64) -> f64 {
    0.05 - 0.015 * u
}

/// Free moment / (BW·Ht) for the right leg (the left is mirrored): a few N·m over stance.
fn free_moment_bw_ht(u: f64) -> f64 {
    -0.003 * (PI * u).sin()
}

// ---------------------------------------------------------------------------------------------
// Small maths
// ---------------------------------------------------------------------------------------------

/// A smooth periodic curve through (phase, value) keys: shape-preserving cubic Hermite
/// (Fritsch–Carlson), so extremes stay at the keys instead of overshooting them.
#[derive(Debug, Clone, Copy)]
struct PeriodicCurve {
    /// Sorted by phase, phases in [0, 1).
    keys: &'static [(f64, f64)],
}

impl PeriodicCurve {
    fn at_rad(&self, phase: f64) -> f64 {
        self.at(phase).to_radians()
    }

    fn at(&self, phase: f64) -> f64 {
        let p = phase.rem_euclid(1.0);
        let i = self
            .keys
            .iter()
            .rposition(|k| k.0 <= p)
            .map_or(-1, |i| i as isize);
        let (x0, y0) = self.key(i);
        let (x1, y1) = self.key(i + 1);
        let h = x1 - x0;
        let t = (p - x0) / h;
        let (m0, m1) = (self.slope(i) * h, self.slope(i + 1) * h);
        let (t2, t3) = (t * t, t * t * t);
        (2.0 * t3 - 3.0 * t2 + 1.0) * y0
            + (t3 - 2.0 * t2 + t) * m0
            + (-2.0 * t3 + 3.0 * t2) * y1
            + (t3 - t2) * m1
    }

    /// Key i of the periodic extension.
    fn key(&self, i: isize) -> (f64, f64) {
        let n = self.keys.len() as isize;
        let (x, y) = self.keys[i.rem_euclid(n) as usize];
        (x + i.div_euclid(n) as f64, y)
    }

    fn slope(&self, i: isize) -> f64 {
        let (x0, y0) = self.key(i - 1);
        let (x1, y1) = self.key(i);
        let (x2, y2) = self.key(i + 1);
        let (h0, h1) = (x1 - x0, x2 - x1);
        let (d0, d1) = ((y1 - y0) / h0, (y2 - y1) / h1);
        if d0 * d1 <= 0.0 {
            return 0.0;
        }
        let (w0, w1) = (2.0 * h1 + h0, h1 + 2.0 * h0);
        (w0 + w1) / (w0 / d0 + w1 / d1)
    }
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// a / |a|, or a unchanged when it is zero.
fn normalize(a: Vec3) -> Vec3 {
    unit(a).unwrap_or(a)
}

/// Rodrigues: `v` rotated by the rotation vector `w` (axis × angle).
fn rotate_by_vector(v: Vec3, w: Vec3) -> Vec3 {
    let angle = dot(w, w).sqrt();
    if angle == 0.0 {
        return v;
    }
    let k = scale(w, 1.0 / angle);
    let (sin_a, cos_a) = angle.sin_cos();
    let kxv = cross(k, v);
    let kv = dot(k, v);
    [
        v[0] * cos_a + kxv[0] * sin_a + k[0] * kv * (1.0 - cos_a),
        v[1] * cos_a + kxv[1] * sin_a + k[1] * kv * (1.0 - cos_a),
        v[2] * cos_a + kxv[2] * sin_a + k[2] * kv * (1.0 - cos_a),
    ]
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    struct Recording {
        plates: Vec<ForcePlateFrame>,
        kinematics: Vec<KinematicsFrame>,
        merged_t_ns: Vec<u64>,
        completed_stances: u32,
    }

    fn record(cfg: SyntheticConfig) -> Recording {
        let mut gait = SyntheticGait::new(cfg);
        let mut rec = Recording {
            plates: Vec::new(),
            kinematics: Vec::new(),
            merged_t_ns: Vec::new(),
            completed_stances: 0,
        };
        while let Some(sample) = gait.next_sample() {
            rec.merged_t_ns.push(sample.t_ns());
            match sample {
                TrialSample::Plates(f) => rec.plates.push(f),
                TrialSample::Kinematics(f) => rec.kinematics.push(f),
            }
        }
        rec.completed_stances = gait.completed_stances();
        rec
    }

    fn steps(n: u32) -> SyntheticConfig {
        SyntheticConfig {
            steps: Some(n),
            ..SyntheticConfig::default()
        }
    }

    fn vertical_n(frame: &ForcePlateFrame, leg: Leg) -> f64 {
        frame.plates[plate_index(leg)].force_n[2]
    }

    /// Plate-frame index ranges of complete stances (onset after observed swing), found with
    /// the on > 30 N / off < 20 N hysteresis a consumer would use.
    fn stances(plates: &[ForcePlateFrame], leg: Leg) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        let mut loaded = vertical_n(&plates[0], leg) > 30.0;
        let mut seen_swing = !loaded;
        let mut onset = 0;
        for (i, f) in plates.iter().enumerate() {
            let fz = vertical_n(f, leg);
            if !loaded && fz > 30.0 {
                loaded = true;
                onset = i;
            } else if loaded && fz < 20.0 {
                loaded = false;
                if seen_swing {
                    out.push((onset, i));
                }
                seen_swing = true;
            }
        }
        out
    }

    fn nearest_plate(plates: &[ForcePlateFrame], t_ns: u64) -> &ForcePlateFrame {
        let i = plates.partition_point(|p| p.t_ns < t_ns);
        let after = &plates[i.min(plates.len() - 1)];
        let before = &plates[i.saturating_sub(1)];
        if after.t_ns.abs_diff(t_ns) < before.t_ns.abs_diff(t_ns) {
            after
        } else {
            before
        }
    }

    fn column(pose: &SegmentPose, c: usize) -> Vec3 {
        [
            pose.rotation[3 * c],
            pose.rotation[3 * c + 1],
            pose.rotation[3 * c + 2],
        ]
    }

    /// docs/conventions.md: M = (cop − k) × F + free_moment·Ẑ; KAM = s·x̂·M; KFM = −ẑ·M.
    fn knee_moments_nm(plate: &PlateReading, shank: &SegmentPose, leg: Leg) -> (f64, f64) {
        let lever = sub(plate.cop_m, shank.origin_m);
        let mut m = cross(lever, plate.force_n);
        m[2] += plate.free_moment_nm;
        let kam = leg.side_sign() * dot(column(shank, 0), m);
        let kfm = -dot(column(shank, 2), m);
        (kam, kfm)
    }

    fn knee_flexion_deg(frame: &KinematicsFrame, leg: Leg) -> f64 {
        let [thigh, shank, _] = Segment::of_leg(leg);
        let thigh = &frame.segments[thigh.index()];
        let shank = &frame.segments[shank.index()];
        let (yt, ys, zt) = (column(thigh, 1), column(shank, 1), column(thigh, 2));
        // Flexion turns the shank backwards about the thigh's right axis.
        (-dot(cross(yt, ys), zt)).atan2(dot(yt, ys)).to_degrees()
    }

    /// Per complete stance of `leg`: (first-half peak, second-half peak) of KAM and of KFM at
    /// the kinematics instants, using the nearest plate frame.
    struct StanceMoments {
        kam_peaks_nm: Vec<(f64, f64)>,
        kfm_peak_nm: Vec<f64>,
        kam_min_nm: Vec<f64>,
    }

    fn stance_moments(rec: &Recording, leg: Leg) -> StanceMoments {
        let shank = Segment::of_leg(leg)[1];
        let mut out = StanceMoments {
            kam_peaks_nm: Vec::new(),
            kfm_peak_nm: Vec::new(),
            kam_min_nm: Vec::new(),
        };
        for (on, off) in stances(&rec.plates, leg) {
            let (t_on, t_off) = (rec.plates[on].t_ns, rec.plates[off].t_ns);
            let t_mid = (t_on + t_off) / 2;
            let (mut p1, mut p2, mut kfm_max, mut kam_min) =
                (f64::MIN, f64::MIN, f64::MIN, f64::MAX);
            for k in rec
                .kinematics
                .iter()
                .filter(|k| k.t_ns > t_on && k.t_ns < t_off)
            {
                let plate = &nearest_plate(&rec.plates, k.t_ns).plates[plate_index(leg)];
                let (kam, kfm) = knee_moments_nm(plate, &k.segments[shank.index()], leg);
                if k.t_ns < t_mid {
                    p1 = p1.max(kam);
                } else {
                    p2 = p2.max(kam);
                }
                kfm_max = kfm_max.max(kfm);
                kam_min = kam_min.min(kam);
            }
            out.kam_peaks_nm.push((p1, p2));
            out.kfm_peak_nm.push(kfm_max);
            out.kam_min_nm.push(kam_min);
        }
        out
    }

    fn mean(v: impl Iterator<Item = f64>) -> f64 {
        let (mut sum, mut n) = (0.0, 0.0);
        for x in v {
            sum += x;
            n += 1.0;
        }
        sum / n
    }

    fn bw_ht(cfg: &SyntheticConfig) -> f64 {
        cfg.body_mass_kg * GRAVITY_M_S2 * cfg.height_m
    }

    #[test]
    fn same_seed_same_samples_other_seed_differs() {
        let a: Vec<_> = SyntheticGait::new(steps(3)).collect();
        let b: Vec<_> = SyntheticGait::new(steps(3)).collect();
        assert_eq!(a, b);
        let c: Vec<_> = SyntheticGait::new(SyntheticConfig {
            seed: 2,
            ..steps(3)
        })
        .collect();
        assert_ne!(a, c);
    }

    #[test]
    fn vertical_grf_has_a_double_hump_peaking_near_1_15_bw() {
        let cfg = steps(10);
        let rec = record(cfg);
        let bw = cfg.body_mass_kg * GRAVITY_M_S2;
        for leg in Leg::BOTH {
            for (on, off) in stances(&rec.plates, leg) {
                let fz: Vec<f64> = rec.plates[on..off]
                    .iter()
                    .map(|f| vertical_n(f, leg) / bw)
                    .collect();
                let mid = fz.len() / 2;
                let peak1 = fz[..mid].iter().copied().fold(f64::MIN, f64::max);
                let peak2 = fz[mid..].iter().copied().fold(f64::MIN, f64::max);
                let valley = fz[fz.len() / 4..3 * fz.len() / 4]
                    .iter()
                    .copied()
                    .fold(f64::MAX, f64::min);
                println!(
                    "{} peaks {peak1:.3} {peak2:.3} valley {valley:.3} BW",
                    leg.name()
                );
                for p in [peak1, peak2] {
                    assert!((1.1..=1.2).contains(&p), "peak {p} BW");
                }
                assert!(
                    valley < peak1 && valley < peak2 && (0.7..=0.8).contains(&valley),
                    "{valley}"
                );
                let duty = (off - on) as f64 / (1000.0 * 120.0 / cfg.cadence_steps_per_min);
                assert!((0.57..=0.61).contains(&duty), "stance {duty} of the cycle");
            }
        }
    }

    #[test]
    fn step_count_is_exact() {
        for n in [0, 1, 2, 10] {
            let rec = record(steps(n));
            let seen =
                stances(&rec.plates, Leg::Right).len() + stances(&rec.plates, Leg::Left).len();
            assert_eq!(seen, n as usize, "steps {n}");
            assert_eq!(rec.completed_stances, n);
        }
        let mut gait = SyntheticGait::new(steps(10));
        let mut last = 0;
        while let Some(s) = gait.next_sample() {
            assert!(gait.completed_stances() >= last);
            last = gait.completed_stances();
            let _ = s;
        }
        assert_eq!(last, 10);
    }

    #[test]
    fn stance_alternates_and_starts_with_right() {
        let rec = record(steps(6));
        let right = stances(&rec.plates, Leg::Right);
        let left = stances(&rec.plates, Leg::Left);
        assert_eq!((right.len(), left.len()), (3, 3));
        assert!(right[0].0 < left[0].0 && left[0].0 < right[1].0);
        let gait = SyntheticGait::new(steps(6));
        let hs_s = rec.plates[right[0].0].t_ns as f64 * 1e-9;
        assert!((hs_s - gait.heel_strike_s(0)).abs() < 0.01, "{hs_s}");
        let to_s = rec.plates[left[2].1].t_ns as f64 * 1e-9;
        assert!((to_s - gait.toe_off_s(5)).abs() < 0.01, "{to_s}");
    }

    #[test]
    fn knee_flexion_follows_normal_gait() {
        let rec = record(steps(10));
        let in_window = |t0: u64, t1: u64| {
            rec.kinematics
                .iter()
                .filter(move |k| k.t_ns >= t0 && k.t_ns <= t1)
        };
        for leg in Leg::BOTH {
            let stances = stances(&rec.plates, leg);
            for (i, &(on, off)) in stances.iter().enumerate() {
                let (t_on, t_off) = (rec.plates[on].t_ns, rec.plates[off].t_ns);
                let t_mid = (t_on + t_off) / 2;
                let flexion = |t0, t1| {
                    in_window(t0, t1)
                        .map(|k| knee_flexion_deg(k, leg))
                        .fold((f64::MAX, f64::MIN), |(lo, hi), f| (lo.min(f), hi.max(f)))
                };
                let (early_min, early_max) = flexion(t_on, t_mid);
                let (_, late_max) = flexion(t_mid, t_off);
                let swing_end = stances
                    .get(i + 1)
                    .map_or(u64::MAX, |s| rec.plates[s.0].t_ns);
                let (_, swing_max) = flexion(t_off, swing_end);
                println!(
                    "{}: first half of stance {early_min:.1}..{early_max:.1}°, second half up to {late_max:.1}°, swing max {swing_max:.1}°",
                    leg.name()
                );
                assert!(
                    early_min > 3.0 && (15.0..=20.5).contains(&early_max),
                    "{early_min} {early_max}"
                );
                assert!((35.0..=45.0).contains(&late_max), "{late_max}");
                if swing_end != u64::MAX {
                    assert!((55.0..=65.0).contains(&swing_max), "{swing_max}");
                }
            }
        }
    }

    #[test]
    fn knee_moments_are_frame_independent_and_realistic() {
        let base = SyntheticConfig {
            noise: false,
            ..steps(10)
        };
        let turned = SyntheticConfig {
            heading_rad: 2.0,
            ..base
        };
        let (a, b) = (record(base), record(turned));
        assert_eq!(a.kinematics.len(), b.kinematics.len());
        for leg in Leg::BOTH {
            let shank = Segment::of_leg(leg)[1].index();
            for (ka, kb) in a.kinematics.iter().zip(&b.kinematics) {
                let pa = &nearest_plate(&a.plates, ka.t_ns).plates[plate_index(leg)];
                let pb = &nearest_plate(&b.plates, kb.t_ns).plates[plate_index(leg)];
                let (kam_a, kfm_a) = knee_moments_nm(pa, &ka.segments[shank], leg);
                let (kam_b, kfm_b) = knee_moments_nm(pb, &kb.segments[shank], leg);
                assert!((kam_a - kam_b).abs() < 1e-6 && (kfm_a - kfm_b).abs() < 1e-6);
            }
        }
        let scale = 100.0 / bw_ht(&base);
        for leg in Leg::BOTH {
            let m = stance_moments(&a, leg);
            let p1 = mean(m.kam_peaks_nm.iter().map(|p| p.0));
            let p2 = mean(m.kam_peaks_nm.iter().map(|p| p.1));
            let kfm = mean(m.kfm_peak_nm.iter().copied());
            let kam_min = mean(m.kam_min_nm.iter().copied());
            println!(
                "{}: KAM peaks {p1:.1} / {p2:.1} N·m ({:.2} / {:.2} %BW·Ht), KAM min {kam_min:.1}, KFM peak {kfm:.1} N·m ({:.2} %BW·Ht)",
                leg.name(),
                p1 * scale,
                p2 * scale,
                kfm * scale
            );
            assert!((2.5..=3.5).contains(&(p1 * scale)), "{}", p1 * scale);
            assert!((2.0..=3.5).contains(&(p2 * scale)), "{}", p2 * scale);
        }
    }

    #[test]
    fn medial_thrust_lowers_the_first_kam_peak_not_the_grf() {
        for noise in [false, true] {
            let normal = record(SyntheticConfig { noise, ..steps(10) });
            let thrust = record(SyntheticConfig {
                noise,
                medial_thrust: true,
                ..steps(10)
            });
            let scale = 100.0 / bw_ht(&SyntheticConfig::default());
            for leg in Leg::BOTH {
                let first_peak = |rec: &Recording| {
                    mean(stance_moments(rec, leg).kam_peaks_nm.iter().map(|p| p.0))
                };
                let (p_normal, p_thrust) = (first_peak(&normal), first_peak(&thrust));
                let drop = 1.0 - p_thrust / p_normal;
                println!(
                    "noise {noise} {}: KAM first peak {p_normal:.1} → {p_thrust:.1} N·m ({:.2} → {:.2} %BW·Ht), −{:.0} %",
                    leg.name(),
                    p_normal * scale,
                    p_thrust * scale,
                    drop * 100.0
                );
                assert!((0.2..=0.4).contains(&drop), "{drop}");
                let peak = |rec: &Recording| {
                    rec.plates
                        .iter()
                        .map(|f| vertical_n(f, leg))
                        .fold(f64::MIN, f64::max)
                };
                let (a, b) = (peak(&normal), peak(&thrust));
                assert!((a - b).abs() <= 0.01 * a, "{a} {b}");
            }
        }
    }

    #[test]
    fn a_thrust_after_n_stances_walks_normally_first() {
        let normal = record(SyntheticConfig {
            noise: false,
            ..steps(12)
        });
        let later = record(SyntheticConfig {
            noise: false,
            medial_thrust: true,
            medial_thrust_after: 6,
            ..steps(12)
        });
        for leg in Leg::BOTH {
            let peaks = |rec: &Recording| -> Vec<f64> {
                stance_moments(rec, leg)
                    .kam_peaks_nm
                    .iter()
                    .map(|p| p.0)
                    .collect()
            };
            let (a, b) = (peaks(&normal), peaks(&later));
            assert_eq!(a.len(), b.len());
            // Six stances of both legs are three per leg: those are normal walking, the
            // stance in progress at the switch is mixed, the rest are thrust.
            for k in 0..3 {
                assert!(
                    (a[k] - b[k]).abs() < 1e-9 * a[k].abs().max(1.0),
                    "{k}: {} {}",
                    a[k],
                    b[k]
                );
            }
            for k in 4..a.len() {
                let drop = 1.0 - b[k] / a[k];
                assert!((0.2..=0.4).contains(&drop), "{k}: −{:.0} %", drop * 100.0);
            }
        }
    }

    #[test]
    fn left_leg_mirrors_the_right() {
        let rec = record(steps(10));
        let right_axis = [0.0, -1.0, 0.0];
        let bw = SyntheticConfig::default().body_mass_kg * GRAVITY_M_S2;
        let mut free_moment_sums = Vec::new();
        for leg in Leg::BOTH {
            let (on, off) = stances(&rec.plates, leg)[1];
            let loaded = &rec.plates[on..off];
            // Medial shear on the body: towards the midline, so against the leg's side.
            let medial_share = loaded
                .iter()
                .filter(|f| {
                    let p = &f.plates[plate_index(leg)];
                    leg.side_sign() * dot(p.force_n, right_axis) < 0.0
                })
                .count() as f64
                / loaded.len() as f64;
            assert!(medial_share > 0.9, "{} {medial_share}", leg.name());
            let ml_peak_bw = loaded
                .iter()
                .map(|f| dot(f.plates[plate_index(leg)].force_n, right_axis).abs() / bw)
                .fold(f64::MIN, f64::max);
            assert!((0.04..=0.07).contains(&ml_peak_bw), "{ml_peak_bw}");
            free_moment_sums.push(
                loaded
                    .iter()
                    .map(|f| f.plates[plate_index(leg)].free_moment_nm)
                    .sum::<f64>()
                    / loaded.len() as f64,
            );
        }
        let (right, left) = (free_moment_sums[0], free_moment_sums[1]);
        assert!(
            right < -1.0 && (right + left).abs() < 0.05 * right.abs(),
            "{right} {left}"
        );
    }

    #[test]
    fn left_kam_is_positive_in_stance_like_the_right() {
        let rec = record(steps(10));
        for leg in Leg::BOTH {
            let m = stance_moments(&rec, leg);
            assert!(!m.kam_peaks_nm.is_empty());
            for ((p1, p2), min) in m.kam_peaks_nm.iter().zip(&m.kam_min_nm) {
                assert!(*p1 > 20.0 && *p2 > 15.0, "{} {p1} {p2}", leg.name());
                assert!(*min > -15.0, "{} {min}", leg.name());
            }
        }
    }

    #[test]
    fn poses_are_rotations_and_clocks_are_sane() {
        let rec = record(SyntheticConfig {
            heading_rad: -2.5,
            ..steps(4)
        });
        for k in &rec.kinematics {
            assert_eq!(k.valid_mask, 0x7F);
            for pose in &k.segments {
                let (x, y, z) = (column(pose, 0), column(pose, 1), column(pose, 2));
                for (a, b, want) in [
                    (x, x, 1.0),
                    (y, y, 1.0),
                    (z, z, 1.0),
                    (x, y, 0.0),
                    (y, z, 0.0),
                    (x, z, 0.0),
                ] {
                    assert!((dot(a, b) - want).abs() < 1e-9);
                }
                assert!((dot(cross(x, y), z) - 1.0).abs() < 1e-9);
            }
        }
        for (i, w) in rec.plates.windows(2).enumerate() {
            assert!(
                w[1].t_ns > w[0].t_ns && w[1].seq == w[0].seq + 1,
                "plate {i}"
            );
        }
        for w in rec.kinematics.windows(2) {
            assert!(w[1].t_ns > w[0].t_ns && w[1].seq == w[0].seq + 1);
        }
        assert_eq!((rec.plates[0].seq, rec.kinematics[0].seq), (0, 0));
        assert!(rec.plates[0].t_ns < 2_000_000 && rec.kinematics[0].t_ns < 11_000_000);
        assert!(rec.merged_t_ns.windows(2).all(|w| w[1] >= w[0]));
        assert!(rec.plates.iter().all(|p| p.plate_count == 2));
        // Rates within drift of nominal.
        let span_s = (rec.plates.last().unwrap().t_ns - rec.plates[0].t_ns) as f64 * 1e-9;
        let rate = (rec.plates.len() - 1) as f64 / span_s;
        assert!((rate - 1000.0).abs() < 0.1, "{rate}");
    }

    #[test]
    fn stance_foot_rides_the_belt_and_cop_stays_on_the_plate() {
        let cfg = SyntheticConfig {
            heading_rad: 2.0,
            noise: false,
            ..steps(6)
        };
        let gait = SyntheticGait::new(cfg);
        let rec = record(cfg);
        let forward = [cfg.heading_rad.cos(), cfg.heading_rad.sin(), 0.0];
        for leg in Leg::BOTH {
            // Every COP (swing included) is on this belt's plate, in its surface.
            let foot = Segment::of_leg(leg)[2].index();
            let corners = gait.plate_corners_m(plate_index(leg)).unwrap();
            for f in &rec.plates {
                let cop = f.plates[plate_index(leg)].cop_m;
                assert_eq!(cop[2], 0.0);
                assert!(inside(&corners, cop), "{} {cop:?}", leg.name());
            }
            // Foot flat in single support: the ankle rides backwards at belt speed, at its
            // standing height.
            let mut checked = 0;
            for w in rec.kinematics.windows(2) {
                let p0 = nearest_plate(&rec.plates, w[0].t_ns);
                let other = if leg == Leg::Right {
                    Leg::Left
                } else {
                    Leg::Right
                };
                if vertical_n(p0, leg) > 600.0 && vertical_n(p0, other) < 1.0 {
                    let dt = (w[1].t_ns - w[0].t_ns) as f64 * 1e-9;
                    let (a0, a1) = (w[0].segments[foot].origin_m, w[1].segments[foot].origin_m);
                    let pitch0 = dot(column(&w[0].segments[foot], 0), [0.0, 0.0, 1.0]);
                    if pitch0.abs() < 1e-6 {
                        checked += 1;
                        let v = dot(sub(a1, a0), forward) / dt;
                        assert!((v + cfg.speed_m_s).abs() < 0.05, "{v}");
                        let height = a0[2] / cfg.height_m;
                        assert!((height - 0.039).abs() < 1e-6, "{height}");
                    }
                }
            }
            assert!(checked > 20, "{checked} foot-flat samples");
        }
    }

    fn inside(corners: &[[f64; 2]; 4], p: Vec3) -> bool {
        (0..4).all(|i| {
            let (a, b) = (corners[i], corners[(i + 1) % 4]);
            (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) >= 0.0
        })
    }

    #[test]
    fn chain_is_connected_and_the_swing_foot_clears_the_belt() {
        let cfg = SyntheticConfig {
            noise: false,
            heading_rad: 0.7,
            ..steps(6)
        };
        let rec = record(cfg);
        let body = Body::new(&cfg);
        for k in &rec.kinematics {
            for leg in Leg::BOTH {
                let [thigh, shank, foot] = Segment::of_leg(leg).map(|s| k.segments[s.index()]);
                let thigh_len = dot(sub(thigh.origin_m, shank.origin_m), column(&thigh, 1));
                let shank_len = dot(sub(shank.origin_m, foot.origin_m), column(&shank, 1));
                assert!((thigh_len - body.thigh_m).abs() < 0.002, "{thigh_len}");
                assert!((shank_len - body.shank_m).abs() < 0.002, "{shank_len}");
                // The forefoot rocker point never sinks into the belt.
                let sole = add_scaled(foot.origin_m, column(&foot, 1), -body.ankle_height_m);
                let forefoot = add_scaled(sole, column(&foot, 0), body.forefoot_x_m);
                let heel = add_scaled(sole, column(&foot, 0), body.heel_x_m);
                assert!(
                    forefoot[2] > -1e-6 && heel[2] > -1e-6,
                    "{forefoot:?} {heel:?}"
                );
            }
        }
    }

    fn add_scaled(a: Vec3, b: Vec3, k: f64) -> Vec3 {
        [a[0] + b[0] * k, a[1] + b[1] * k, a[2] + b[2] * k]
    }

    #[test]
    fn endless_by_default() {
        let mut gait = SyntheticGait::new(SyntheticConfig::default());
        let samples = gait.by_ref().take(30_000).count();
        assert_eq!(samples, 30_000);
        assert!(
            gait.completed_stances() > 40,
            "{}",
            gait.completed_stances()
        );
    }

    #[test]
    fn absurd_configs_are_clamped_and_stay_finite() {
        let cfg = SyntheticConfig {
            body_mass_kg: f64::NAN,
            height_m: 9.0,
            speed_m_s: 50.0,
            cadence_steps_per_min: 1.0,
            plate_rate_hz: 0.0,
            kinematics_rate_hz: f64::INFINITY,
            heading_rad: f64::NAN,
            ..steps(2)
        };
        let gait = SyntheticGait::new(cfg);
        assert_eq!(gait.config().body_mass_kg, 75.0);
        assert_eq!(gait.config().height_m, 2.3);
        let mut n = 0;
        for s in gait {
            n += 1;
            let finite = match s {
                TrialSample::Plates(f) => f
                    .plates
                    .iter()
                    .all(|p| p.force_n.iter().chain(&p.cop_m).all(|v| v.is_finite())),
                TrialSample::Kinematics(f) => f
                    .segments
                    .iter()
                    .all(|p| p.origin_m.iter().chain(&p.rotation).all(|v| v.is_finite())),
            };
            assert!(finite);
        }
        assert!(n > 0);
    }
}
