//! Shared by the pipeline fuzz targets: builds genu's wire frames from fuzz input field by
//! field, and checks what the pipeline made of them.
//!
//! Raw bytes reinterpreted as `f64` are almost never a plausible force or pose, so the
//! pipeline would flag every frame and never reach stance detection or static optimisation.
//! Each value therefore starts with a tag byte that picks a plausible value (a scaled `i16`, a
//! small rotation away from a standing pose, a clock that ticks at the stream's rate) most of
//! the time, and raw bits (NaN, ±∞, huge, subnormal) or a clock jump otherwise. A record can
//! also repeat its frame, so that a few kilobytes of input still span whole stances.

use std::sync::OnceLock;

use genu_daemon::config::Config;
use genu_daemon::muscles::MuscleModel;
use genu_daemon::pipeline::{Pipeline, PlateOutput};
use genu_schemas::{
    ForcePlateFrame, KinematicsFrame, LegLoad, MAX_PLATES, PlateReading, SEGMENT_COUNT,
    SegmentPose, StepEvent,
};

/// A fresh `Pipeline::new(&Config::default())`. The embedded muscle model is parsed once per
/// process and cloned: parsing it is ten times the cost of the rest of the construction, and
/// would otherwise set the pace of every run. The pipeline itself is new each run, so no state
/// carries over from one input to the next.
pub fn default_pipeline() -> Pipeline {
    static MODEL: OnceLock<MuscleModel> = OnceLock::new();
    let model = MODEL.get_or_init(|| MuscleModel::embedded().expect("the embedded model loads"));
    Pipeline::with_model(&Config::default(), model.clone()).expect("the default pipeline builds")
}

/// Fuzz input read front to back; reads past the end give zeros, so every decoder is total.
pub struct Bytes<'a> {
    data: &'a [u8],
}

impl<'a> Bytes<'a> {
    /// Reads `data`.
    pub fn new(data: &'a [u8]) -> Self {
        Bytes { data }
    }

    /// True once every byte has been read.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The next `N` bytes, zero-padded at the end of the input.
    pub fn array<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        let n = N.min(self.data.len());
        out[..n].copy_from_slice(&self.data[..n]);
        self.data = &self.data[n..];
        out
    }

    /// One byte.
    pub fn u8(&mut self) -> u8 {
        self.array::<1>()[0]
    }

    /// A little-endian `i16`.
    pub fn i16(&mut self) -> i16 {
        i16::from_le_bytes(self.array())
    }

    /// A little-endian `u32`.
    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.array())
    }

    /// A little-endian `u64`.
    pub fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.array())
    }

    /// Any `f64` bit pattern.
    pub fn f64_bits(&mut self) -> f64 {
        f64::from_bits(self.u64())
    }

    /// A physical quantity: `scale ×` an `i16` for tags below 0xF0, any `f64` bit pattern
    /// above.
    pub fn quantity(&mut self, scale: f64) -> f64 {
        if self.u8() < 0xF0 {
            f64::from(self.i16()) * scale
        } else {
            self.f64_bits()
        }
    }
}

/// A publisher's `seq` and `t_ns`: regular ticks with jitter, plus gaps, duplicates, steps
/// back and arbitrary jumps when the input asks for them. Wrapping arithmetic, since any
/// `u64` is a legal wire value.
pub struct Clock {
    seq: u64,
    t_ns: u64,
    period_ns: u64,
}

impl Clock {
    /// A clock at `rate_hz` starting at `t0_ns`.
    pub fn new(rate_hz: u64, t0_ns: u64) -> Self {
        Clock {
            seq: u64::MAX, // the first regular tick wraps to seq 0
            t_ns: t0_ns,
            period_ns: 1_000_000_000 / rate_hz.max(1),
        }
    }

    /// The current `t_ns`.
    pub fn t_ns(&self) -> u64 {
        self.t_ns
    }

    /// One regular tick: seq + 1, t + one period.
    pub fn tick(&mut self) -> (u64, u64) {
        self.seq = self.seq.wrapping_add(1);
        self.t_ns = self.t_ns.wrapping_add(self.period_ns);
        (self.seq, self.t_ns)
    }

    /// The next stamp, as the input chooses.
    pub fn next(&mut self, b: &mut Bytes) -> (u64, u64) {
        let tag = b.u8();
        self.seq = match tag {
            0..=199 => self.seq.wrapping_add(1),
            200..=229 => self.seq.wrapping_add(2 + u64::from(tag - 200)),
            230..=239 => self.seq,
            240..=249 => self.seq.wrapping_sub(u64::from(tag - 239)),
            _ => b.u64(),
        };
        let tag = b.u8();
        self.t_ns = match tag {
            0..=223 => {
                // ± half a period of jitter.
                let jitter = i64::from(b.u8() as i8) * (self.period_ns as i64 / 256);
                self.t_ns
                    .wrapping_add(self.period_ns)
                    .wrapping_add_signed(jitter)
            }
            224..=239 => self.t_ns,
            240..=247 => self
                .t_ns
                .wrapping_sub(self.period_ns * u64::from(tag - 239)),
            _ => b.u64(),
        };
        (self.seq, self.t_ns)
    }
}

/// One plate reading: force (±1.6 kN shear, ±3.3 kN vertical), COP (±3.3 m), free moment
/// (±33 N·m), publisher flags.
pub fn plate_reading(b: &mut Bytes) -> PlateReading {
    PlateReading {
        force_n: [b.quantity(0.05), b.quantity(0.05), b.quantity(0.1)],
        cop_m: [b.quantity(1e-4), b.quantity(1e-4), b.quantity(1e-4)],
        free_moment_nm: b.quantity(1e-3),
        flags: u32::from(b.u8()),
        reserved: 0,
    }
}

/// A plate frame stamped by `clock`; `plate_count` is usually 0–5 (5 is one too many) with
/// that many readings read (the rest zero), sometimes any `u32` with all four read, so that
/// readings past the count carry input too.
pub fn plate_frame(b: &mut Bytes, clock: &mut Clock) -> ForcePlateFrame {
    let (seq, t_ns) = clock.next(b);
    let tag = b.u8();
    let (plate_count, readings) = if tag < 0xF8 {
        let n = tag % 6;
        (u32::from(n), usize::from(n).min(MAX_PLATES))
    } else {
        (b.u32(), MAX_PLATES)
    };
    let mut plates = [PlateReading::default(); MAX_PLATES];
    for p in plates.iter_mut().take(readings) {
        *p = plate_reading(b);
    }
    ForcePlateFrame {
        seq,
        t_ns,
        plate_count,
        reserved: 0,
        plates,
    }
}

/// Where each segment's origin sits for a subject standing at the lab origin, facing +X,
/// left side towards +Y (pelvis, then thigh/shank/foot right, then left), m.
const STANDING_ORIGINS_M: [[f64; 3]; SEGMENT_COUNT] = [
    [0.0, 0.0, 0.95],
    [0.0, -0.085, 0.90],
    [0.0, -0.085, 0.50],
    [0.0, -0.085, 0.08],
    [0.0, 0.085, 0.90],
    [0.0, 0.085, 0.50],
    [0.0, 0.085, 0.08],
];

/// Segment axes of that standing subject, column-major: x anterior = lab X, y superior = lab
/// Z, z to the subject's right = lab −Y.
const STANDING_ROTATION: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]];

/// Rotation by angle `a` about lab axis `axis` (0 = X, 1 = Y, 2 = Z), applied to vector `v`.
fn rotate(v: [f64; 3], axis: usize, a: f64) -> [f64; 3] {
    let (s, c) = a.sin_cos();
    let (i, j) = ((axis + 1) % 3, (axis + 2) % 3);
    let mut out = v;
    out[i] = c * v[i] - s * v[j];
    out[j] = s * v[i] + c * v[j];
    out
}

/// One segment pose: the standing pose moved by up to ±3.3 m and turned by three angles of
/// up to ±π (an exact rotation) for tags below 0xC0; the same with every rotation element
/// nudged by up to ±0.13 (around the pipeline's orthonormality tolerance) below 0xF0; any
/// twelve `f64` bit patterns above.
pub fn segment_pose(b: &mut Bytes, segment: usize) -> SegmentPose {
    let tag = b.u8();
    let base = STANDING_ORIGINS_M[segment % SEGMENT_COUNT];
    if tag >= 0xF0 {
        let mut pose = SegmentPose {
            origin_m: [0.0; 3],
            rotation: [0.0; 9],
        };
        for v in pose.origin_m.iter_mut().chain(pose.rotation.iter_mut()) {
            *v = b.f64_bits();
        }
        return pose;
    }
    let mut origin_m = base;
    for (o, d) in origin_m.iter_mut().zip([b.i16(), b.i16(), b.i16()]) {
        *o += f64::from(d) * 1e-4;
    }
    let angles =
        [b.u8(), b.u8(), b.u8()].map(|a| f64::from(a as i8) * core::f64::consts::PI / 128.0);
    let mut rotation = [0.0; 9];
    for (c, column) in STANDING_ROTATION.iter().enumerate() {
        let mut v = *column;
        for (axis, a) in angles.iter().enumerate() {
            v = rotate(v, axis, *a);
        }
        rotation[3 * c..3 * c + 3].copy_from_slice(&v);
    }
    if tag >= 0xC0 {
        for r in &mut rotation {
            *r += f64::from(b.u8() as i8) * 1e-3;
        }
    }
    SegmentPose { origin_m, rotation }
}

/// A kinematics frame stamped by `clock`: usually every segment valid, sometimes a chosen
/// 7-bit mask, sometimes any `u32`.
pub fn kinematics_frame(b: &mut Bytes, clock: &mut Clock) -> KinematicsFrame {
    let (seq, t_ns) = clock.next(b);
    let tag = b.u8();
    let valid_mask = match tag {
        0..=0xBF => (1 << SEGMENT_COUNT) - 1,
        0xC0..=0xF7 => u32::from(b.u8()) & ((1 << SEGMENT_COUNT) - 1),
        _ => b.u32(),
    };
    let mut segments = [SegmentPose::default(); SEGMENT_COUNT];
    for (i, s) in segments.iter_mut().enumerate() {
        *s = segment_pose(b, i);
    }
    KinematicsFrame {
        seq,
        t_ns,
        valid_mask,
        reserved: 0,
        segments,
    }
}

/// The f64 fields of one leg's result, named for the panic message.
fn leg_values(l: &LegLoad) -> Vec<(&'static str, f64)> {
    let mut v = vec![
        ("medial_n", l.medial_n),
        ("lateral_n", l.lateral_n),
        ("total_n", l.total_n),
        ("medial_fraction", l.medial_fraction),
        ("kam_nm", l.kam_nm),
        ("kfm_nm", l.kfm_nm),
        ("flexion_rad", l.flexion_rad),
        ("envelope_min_n", l.envelope_min_n),
        ("envelope_max_n", l.envelope_max_n),
        ("external_medial_n", l.alternatives.external_medial_n),
        ("external_lateral_n", l.alternatives.external_lateral_n),
        ("ml_ratio_medial_n", l.alternatives.ml_ratio_medial_n),
        (
            "constant_split_medial_n",
            l.alternatives.constant_split_medial_n,
        ),
        ("vertical_grf_n", l.vertical_grf_n),
    ];
    v.extend(l.joint_angles_rad.iter().map(|a| ("joint_angles_rad", *a)));
    v.extend(
        l.external_coordinate_moments_nm
            .iter()
            .map(|m| ("external_coordinate_moments_nm", *m)),
    );
    v
}

/// The f64 fields of a step.
fn step_values(s: &StepEvent) -> [(&'static str, f64); 5] {
    [
        ("peak1_medial_n", s.peak1_medial_n),
        ("peak2_medial_n", s.peak2_medial_n),
        ("peak_kam_nm", s.peak_kam_nm),
        ("peak_kfm_nm", s.peak_kfm_nm),
        ("medial_impulse_ns", s.medial_impulse_ns),
    ]
}

/// What every output must satisfy whatever the input: it carries the input's `seq` and
/// `t_ns`, and every number in it, and in any step it completes, is finite (bad input is
/// flagged and substituted, never passed through as NaN or ∞).
pub fn assert_output_sane(input: &ForcePlateFrame, out: &PlateOutput) {
    assert_eq!(out.frame.seq, input.seq, "output seq");
    assert_eq!(out.frame.t_source_ns, input.t_ns, "output t_source_ns");
    for (leg, l) in out.frame.legs.iter().enumerate() {
        for (name, v) in leg_values(l) {
            assert!(v.is_finite(), "leg {leg} {name} = {v} for {input:?}");
        }
    }
    for step in out.steps.iter().flatten() {
        for (name, v) in step_values(step) {
            assert!(v.is_finite(), "step {name} = {v} for {input:?}");
        }
    }
}

/// A plate frame with a walking-like load and no noise, for streams whose subject is the
/// kinematics: `load` bit 0 puts 700 N on plate 0 under the right foot, bit 1 puts 300 N on
/// plate 1 under the left, with the COPs 5 cm ahead of the standing ankles.
pub fn standing_plates(load: u8, seq: u64, t_ns: u64) -> ForcePlateFrame {
    let mut plates = [PlateReading::default(); MAX_PLATES];
    let feet = [(0usize, 3usize, 700.0), (1, 6, 300.0)];
    for (bit, (plate, foot, fz)) in feet.into_iter().enumerate() {
        if load & (1 << bit) != 0 {
            let ankle = STANDING_ORIGINS_M[foot];
            plates[plate] = PlateReading {
                force_n: [0.0, 0.0, fz],
                cop_m: [ankle[0] + 0.05, ankle[1], 0.0],
                ..PlateReading::default()
            };
        }
    }
    ForcePlateFrame {
        seq,
        t_ns,
        plate_count: 2,
        reserved: 0,
        plates,
    }
}
