//! The muscle model (docs/static-optimisation.md): for every muscle of a leg, at the frame's joint angles,
//! its maximal isometric force, its moment arm about each gait2392 coordinate it crosses,
//! where its line of action passes the knee in the frontal plane, and its musculotendon
//! length; and each muscle's Thelen 2003 parameters with the force–length–velocity functions
//! ([`physiology`]) that turn length and lengthening speed into strength.
//!
//! Owns loading and validating the exported model (`models/gait2392.json`, made from OpenSim
//! by `models/export_gait2392.py`; `format.rs`) and evaluating it (here). Assumes the file's
//! polynomials use one normalisation per coordinate, so that every monomial of the five
//! coordinates is computed once per evaluation and each fitted quantity is a dot product over
//! them. Loading allocates; [`MuscleModel::evaluate`] writes into fixed-capacity buffers and
//! allocates nothing.

use serde::Deserialize;

use genu_schemas::Leg;

use crate::source_error::SourceError;

mod format;
pub mod physiology;
#[cfg(test)]
mod tests;

pub use physiology::{Strength, Thelen2003};

/// Muscles a leg may have (gait2392 has 43).
pub const MAX_MUSCLES_PER_LEG: usize = 64;
/// The five gait2392 coordinates genu uses, in wire order.
pub const COORDINATE_NAMES: [&str; 5] = [
    "hip_flexion",
    "hip_adduction",
    "hip_rotation",
    "knee_angle",
    "ankle_angle",
];
/// Index of `knee_angle` in [`COORDINATE_NAMES`].
pub const KNEE: usize = 3;
/// Highest total polynomial degree the evaluator accepts.
pub const MAX_DEGREE: u8 = 16;
/// Most distinct monomials the evaluator tabulates (all of degree ≤ 6 in 5 variables is 462).
const MAX_MONOMIALS: usize = 1024;
const _: () = assert!(MAX_MONOMIALS.is_power_of_two());

/// The default model, embedded so genud needs no file.
const EMBEDDED_MODEL: &str = include_str!("../../../models/gait2392.json");

/// Why a model file was rejected.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file could not be read, or its JSON syntax or shape is wrong (serde's message names
    /// line and column).
    #[error(transparent)]
    Source(#[from] SourceError),
    /// The content is inconsistent.
    #[error("{origin}: {what}: {message}")]
    Invalid {
        /// The file.
        origin: String,
        /// Which muscle or field.
        what: String,
        /// What is wrong.
        message: String,
    },
}

/// Functional groups, which decide the static-optimisation weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
#[allow(missing_docs, reason = "the names are the groups")]
pub enum MuscleGroup {
    Quadriceps,
    Hamstrings,
    Gastrocnemius,
    GluteusMedius,
    GluteusMinimus,
    GluteusMaximus,
    Adductors,
    Gracilis,
    HipFlexors,
    Sartorius,
    Tfl,
    DeepHipRotators,
    Soleus,
    AnklePlantarflexorsOther,
    AnkleDorsiflexors,
}

impl MuscleGroup {
    /// The group's name as the model file and the config spell it.
    pub fn name(self) -> &'static str {
        match self {
            MuscleGroup::Quadriceps => "quadriceps",
            MuscleGroup::Hamstrings => "hamstrings",
            MuscleGroup::Gastrocnemius => "gastrocnemius",
            MuscleGroup::GluteusMedius => "gluteus_medius",
            MuscleGroup::GluteusMinimus => "gluteus_minimus",
            MuscleGroup::GluteusMaximus => "gluteus_maximus",
            MuscleGroup::Adductors => "adductors",
            MuscleGroup::Gracilis => "gracilis",
            MuscleGroup::HipFlexors => "hip_flexors",
            MuscleGroup::Sartorius => "sartorius",
            MuscleGroup::Tfl => "tfl",
            MuscleGroup::DeepHipRotators => "deep_hip_rotators",
            MuscleGroup::Soleus => "soleus",
            MuscleGroup::AnklePlantarflexorsOther => "ankle_plantarflexors_other",
            MuscleGroup::AnkleDorsiflexors => "ankle_dorsiflexors",
        }
    }
}

/// Segment lengths, the model's or a subject's, for optional scaling.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentLengths {
    /// Hip centre to knee centre, m.
    pub thigh_length_m: f64,
    /// Knee centre to ankle centre, m.
    pub shank_length_m: f64,
}

impl SegmentLengths {
    /// A subject's lengths from one frame's joint centres (the segment origins).
    pub fn from_poses(p: &crate::mechanics::LegPoses) -> SegmentLengths {
        SegmentLengths {
            thigh_length_m: (p.thigh.origin_m - p.shank.origin_m).norm(),
            shank_length_m: (p.shank.origin_m - p.foot.origin_m).norm(),
        }
    }
}

// ---------------------------------------------------------------- the loaded model

/// A fitted quantity: Σ coefficient · monomial over the model's monomial table, stored as a
/// range of its leg's [`Terms`].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Fitted {
    start: u32,
    end: u32,
}

/// Every fitted term of one leg, contiguous and in evaluation order: a leg is evaluated by
/// streaming through two flat arrays (about 20 kB for gait2392) instead of chasing one
/// allocation per fitted quantity.
#[derive(Debug, Clone, Default, PartialEq)]
struct Terms {
    /// Index of each term's monomial in the monomial table.
    monomial: Vec<u16>,
    coefficient: Vec<f64>,
}

impl Fitted {
    /// Σ cₖ·m[iₖ] in four independent partial sums. One running sum makes every term wait for
    /// the previous add (its latency, about 4 cycles), which made this loop, 3024 terms per
    /// leg, the largest single cost of a frame; four sums let the adds overlap. The
    /// summation order is fixed, so the result is still deterministic.
    #[inline]
    fn eval(&self, terms: &Terms, monomials: &[f64; MAX_MONOMIALS]) -> f64 {
        let range = self.start as usize..self.end as usize;
        let (Some(index), Some(coefficient)) = (
            terms.monomial.get(range.clone()),
            terms.coefficient.get(range),
        ) else {
            return f64::NAN;
        };
        // Indices are below the table's size by construction (`MonomialTable::intern`); the
        // mask (the size is a power of two) makes that visible to the compiler, so the loop
        // has no bounds checks. Entries past the model's table are never referenced.
        let term = |i: &u16, c: &f64| c * monomials[usize::from(*i) & (MAX_MONOMIALS - 1)];
        let mut sums = [0.0; 4];
        let (i4, c4) = (index.chunks_exact(4), coefficient.chunks_exact(4));
        let (i_rest, c_rest) = (i4.remainder(), c4.remainder());
        for (i, c) in i4.zip(c4) {
            for lane in 0..4 {
                sums[lane] += term(&i[lane], &c[lane]);
            }
        }
        for (lane, (i, c)) in i_rest.iter().zip(c_rest).enumerate() {
            sums[lane] += term(i, c);
        }
        (sums[0] + sums[1]) + (sums[2] + sums[3])
    }
}

/// One muscle of one leg.
#[derive(Debug, Clone, PartialEq)]
pub struct Muscle {
    /// OpenSim name, e.g. `semimem_r`.
    pub name: String,
    /// Its group.
    pub group: MuscleGroup,
    /// F0, N.
    pub max_isometric_force_n: f64,
    /// Bit j set when it crosses coordinate j.
    pub crosses_mask: u8,
    /// The exporter's held-out fit errors for this muscle (informational).
    pub fit: serde_json::Value,
    /// Its Thelen 2003 parameters, for [`physiology`]; `None` in a `/1` file.
    pub thelen2003: Option<Thelen2003>,
    moment_arms: [Option<Fitted>; 5],
    knee_line: Option<KneeLine>,
    musculotendon_length: Option<Fitted>,
}

/// Fitted knee line of action: offset u, axial cosine c, and their product w = c·u fitted
/// directly. Only w and c enter the point-contact equations; w is fitted on its own because u
/// runs off to infinity where the line turns parallel to the knee plane in deep flexion
/// (c → 0), while c·u stays small and smooth (models/README.md).
#[derive(Debug, Clone, PartialEq)]
struct KneeLine {
    medial_offset: Fitted,
    axial_cosine: Fitted,
    frontal_moment_arm: Fitted,
}

impl Muscle {
    /// True when it crosses the knee.
    pub fn crosses_knee(&self) -> bool {
        self.knee_line.is_some()
    }

    /// Its state from the leg's terms and the monomial table at the frame's coordinates.
    /// Always inlined: it runs 43 times per leg and frame, and as a call it cost measurably.
    #[inline(always)]
    fn evaluate(
        &self,
        terms: &Terms,
        monomials: &[f64; MAX_MONOMIALS],
        scaling: &Scaling,
        wanted: Wanted,
        with_offset: bool,
        s: &mut MuscleState,
    ) {
        s.max_isometric_force_n = self.max_isometric_force_n;
        for j in 0..5 {
            s.moment_arms_m[j] = match &self.moment_arms[j] {
                _ if wanted.outputs.coordinates & (1 << j) == 0 => f64::NAN,
                Some(f) => f.eval(terms, monomials) * scaling.moment_arm[j],
                None => 0.0,
            };
        }
        (
            s.knee_medial_offset_m,
            s.knee_axial_cosine,
            s.knee_frontal_moment_arm_m,
        ) = match &self.knee_line {
            Some(k) => (
                if with_offset {
                    k.medial_offset.eval(terms, monomials) * scaling.offset
                } else {
                    f64::NAN
                },
                k.axial_cosine.eval(terms, monomials),
                k.frontal_moment_arm.eval(terms, monomials) * scaling.offset,
            ),
            None if with_offset => (0.0, 0.0, 0.0),
            None => (f64::NAN, 0.0, 0.0),
        };
        s.musculotendon_length_m = match &self.musculotendon_length {
            Some(f) if wanted.lengths => f.eval(terms, monomials),
            _ => f64::NAN,
        };
    }
}

/// An OpenSim reference value kept in the model file for verification.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckPoint {
    /// The leg.
    pub leg: Leg,
    /// Joint coordinates, rad, wire order.
    pub q_rad: [f64; 5],
    /// Per muscle (index into the leg's muscles): exact moment arms (NaN where not crossed),
    /// medial offset and axial cosine (NaN when not crossing the knee).
    pub values: Vec<(usize, [f64; 5], f64, f64)>,
    /// OpenSim's exact musculotendon length for each entry of `values`, m (NaN in a `/1` file).
    pub musculotendon_length_m: Vec<f64>,
}

/// What crosses the knee along the iliotibial band (ITB), the lateral thigh's tension band
/// from the iliac crest to Gerdy's tubercle on the tibia.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IliotibialBand {
    /// Tensor fasciae latae alone, as gait2392 models the band: its path ends on the tibia
    /// along the ITB, and every gluteus maximus bundle ends on the femur. The default.
    #[default]
    Tfl,
    /// Also the upper gluteus maximus: the superior two of gait2392's three bundles
    /// (`glut_max1`, `glut_max2`) take the TFL's knee terms (knee moment arm, axial cosine c,
    /// frontal moment arm w) as well as their own hip ones. The upper part of the muscle, the
    /// greater part of its insertion (Gray's Anatomy), ends in the ITB, not on the femur, so
    /// its tension reaches the tibia laterally. Their lengths keep their femoral
    /// insertion's (a rigid band adds no length that changes with the knee).
    TflAndUpperGluteusMaximus,
}

/// How the quadriceps pass the knee in the frontal plane.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QuadricepsLine {
    /// Each quadriceps muscle keeps the line of its own model path (gait2392 has no patella:
    /// vastus medialis passes medially, vastus lateralis laterally). The default, because it is
    /// what the model says.
    #[default]
    PerMuscle,
    /// All four share one patellar-tendon line: the F0-weighted mean of their offsets and
    /// cosines at each state, as a patella would route them.
    PatellarTendon,
}

/// Optional geometric scaling of the generic model to a subject (off by default).
/// Moment arms about the hip scale with the thigh-length ratio, about the knee with the mean
/// of the thigh and shank ratios (attachments on both bones), about the ankle with the shank
/// ratio; knee offsets scale with the shank ratio; cosines do not scale. An approximation of
/// OpenSim's per-body geometric scaling, good for moderate size differences.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scaling {
    /// Per-coordinate moment-arm factor.
    pub moment_arm: [f64; 5],
    /// Knee offset factor.
    pub offset: f64,
}

impl Scaling {
    /// No scaling.
    pub const NONE: Scaling = Scaling {
        moment_arm: [1.0; 5],
        offset: 1.0,
    };

    /// From a subject's segment lengths against the model's.
    pub fn from_lengths(model: &SegmentLengths, subject: &SegmentLengths) -> Scaling {
        let thigh = subject.thigh_length_m / model.thigh_length_m;
        let shank = subject.shank_length_m / model.shank_length_m;
        let knee = 0.5 * (thigh + shank);
        Scaling {
            moment_arm: [thigh, thigh, thigh, knee, shank],
            offset: shank,
        }
    }
}

/// One muscle's evaluated state.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MuscleState {
    /// F0, N.
    pub max_isometric_force_n: f64,
    /// Moment arm about each coordinate, m (0 where not crossed).
    pub moment_arms_m: [f64; 5],
    /// Where its line crosses the knee-centre transverse plane, m, positive medial (both legs).
    /// 0 when it does not cross the knee. Informational: ill-defined where the cosine is small.
    pub knee_medial_offset_m: f64,
    /// Share of its tension that compresses the knee (cosine to the tibia's long axis).
    /// 0 when it does not cross the knee.
    pub knee_axial_cosine: f64,
    /// Frontal-plane moment arm about the knee centre per unit tension, w = c·u, m, positive
    /// when the tension adds to the medial compartment's load. This, not u, is what
    /// docs/static-optimisation.md's Σ F0ᵢ aᵢ cᵢ uᵢ uses.
    pub knee_frontal_moment_arm_m: f64,
    /// Musculotendon (path) length l_MT, m, of the generic model: never scaled, because
    /// [`physiology`] pairs it with the generic l_opt and l_ts. NaN when not asked for
    /// ([`MuscleModel::evaluate_selected`]) or when the model has no physiology.
    pub musculotendon_length_m: f64,
}

/// Which outputs [`MuscleModel::evaluate_selected`] computes. The knee line's cosine c and
/// frontal moment arm w are always computed; they are what the point-contact split needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MuscleOutputs {
    /// Bit j set: moment arms about coordinate j.
    pub coordinates: u8,
    /// The knee offset u ([`MuscleState::knee_medial_offset_m`]).
    pub medial_offset: bool,
}

impl MuscleOutputs {
    /// Everything.
    pub const ALL: MuscleOutputs = MuscleOutputs {
        coordinates: 0b1_1111,
        medial_offset: true,
    };
}

/// A leg's evaluated muscles: a fixed-capacity buffer, reused every frame.
#[derive(Debug, Clone)]
pub struct LegMuscles {
    /// Muscles in use (the leg's count in the model).
    pub count: usize,
    /// States, index = the muscle's index in [`MuscleModel::muscles`].
    pub states: [MuscleState; MAX_MUSCLES_PER_LEG],
    /// The monomial table at the last evaluation's coordinates (scratch, kept here so an
    /// evaluation neither zeroes 8 kB of stack nor allocates).
    monomials: [f64; MAX_MONOMIALS],
}

impl Default for LegMuscles {
    fn default() -> Self {
        LegMuscles {
            count: 0,
            states: [MuscleState::default(); MAX_MUSCLES_PER_LEG],
            monomials: [0.0; MAX_MONOMIALS],
        }
    }
}

impl LegMuscles {
    /// The evaluated muscles.
    pub fn as_slice(&self) -> &[MuscleState] {
        &self.states[..self.count]
    }
}

/// How to build each monomial from a lower one: value = table[parent] · x[var].
#[derive(Debug, Clone, Copy, PartialEq)]
struct MonomialStep {
    parent: u16,
    var: u8,
}

/// The loaded, validated model.
#[derive(Debug, Clone, PartialEq)]
pub struct MuscleModel {
    legs: [Vec<Muscle>; 2],
    /// The fitted terms of each leg's muscles.
    terms: [Terms; 2],
    segments: [SegmentLengths; 2],
    center: [f64; 5],
    half_range: [f64; 5],
    /// Monomial 0 is 1; monomial k > 0 is built by `steps[k]`.
    steps: Vec<MonomialStep>,
    checks: Vec<CheckPoint>,
    provenance: serde_json::Value,
    /// Every muscle has Thelen parameters and a length polynomial (a `/2` file).
    physiology: bool,
}

/// What one evaluation computes: the selected outputs, and the lengths or not.
#[derive(Debug, Clone, Copy)]
struct Wanted {
    outputs: MuscleOutputs,
    lengths: bool,
}

impl MuscleModel {
    /// The embedded gait2392 model.
    pub fn embedded() -> Result<MuscleModel, ModelError> {
        MuscleModel::from_json(EMBEDDED_MODEL, "embedded gait2392.json")
    }

    /// A leg's muscles, in evaluation order.
    pub fn muscles(&self, leg: Leg) -> &[Muscle] {
        &self.legs[leg.index()]
    }

    /// The model's segment lengths for a leg.
    pub fn segments(&self, leg: Leg) -> &SegmentLengths {
        &self.segments[leg.index()]
    }

    /// OpenSim reference values stored with the model.
    pub fn checks(&self) -> &[CheckPoint] {
        &self.checks
    }

    /// Where the model came from (file hash, OpenSim version, ranges, fit errors).
    pub fn provenance(&self) -> &serde_json::Value {
        &self.provenance
    }

    /// True when every muscle has its Thelen 2003 parameters and musculotendon length (a
    /// `genu-muscle-model/2` file); false for a `/1` file, whose lengths evaluate to NaN.
    pub fn has_physiology(&self) -> bool {
        self.physiology
    }

    /// Evaluates every muscle of `leg` at joint coordinates `q_rad` (gait2392 signs, wire
    /// order) into `out`: every output, the musculotendon lengths included. No allocation.
    ///
    /// Coordinates outside the fitted range are clamped to it, because a polynomial grows
    /// without bound outside the data it was fitted to; the returned mask has bit j set for
    /// each coordinate that was clamped, so the caller can flag the frame.
    pub fn evaluate(
        &self,
        leg: Leg,
        q_rad: &[f64; 5],
        quadriceps: QuadricepsLine,
        scaling: &Scaling,
        out: &mut LegMuscles,
    ) -> u8 {
        let wanted = Wanted {
            outputs: MuscleOutputs::ALL,
            lengths: true,
        };
        self.evaluate_into(leg, q_rad, quadriceps, scaling, wanted, out)
    }

    /// [`evaluate`](Self::evaluate), computing only the outputs `selected` asks for and no
    /// musculotendon lengths; the others are set to NaN so that a caller who reads one it did
    /// not ask for sees it at once. Static optimisation skips hip rotation when that row is
    /// not balanced, and the informational offset u: a quarter of the model's terms.
    pub fn evaluate_selected(
        &self,
        leg: Leg,
        q_rad: &[f64; 5],
        quadriceps: QuadricepsLine,
        scaling: &Scaling,
        selected: MuscleOutputs,
        out: &mut LegMuscles,
    ) -> u8 {
        let wanted = Wanted {
            outputs: selected,
            lengths: false,
        };
        self.evaluate_into(leg, q_rad, quadriceps, scaling, wanted, out)
    }

    /// [`evaluate_selected`](Self::evaluate_selected) plus each muscle's musculotendon length
    /// ([`MuscleState::musculotendon_length_m`], NaN if the model has no physiology), in the
    /// same pass: what force–length–velocity scaling needs.
    pub fn evaluate_with_lengths(
        &self,
        leg: Leg,
        q_rad: &[f64; 5],
        quadriceps: QuadricepsLine,
        scaling: &Scaling,
        selected: MuscleOutputs,
        out: &mut LegMuscles,
    ) -> u8 {
        let wanted = Wanted {
            outputs: selected,
            lengths: true,
        };
        self.evaluate_into(leg, q_rad, quadriceps, scaling, wanted, out)
    }

    fn evaluate_into(
        &self,
        leg: Leg,
        q_rad: &[f64; 5],
        quadriceps: QuadricepsLine,
        scaling: &Scaling,
        wanted: Wanted,
        out: &mut LegMuscles,
    ) -> u8 {
        let (x, clamped) = self.normalised(q_rad);
        let monomials = &mut out.monomials;
        monomials[0] = 1.0;
        for (k, step) in self.steps.iter().enumerate().skip(1) {
            monomials[k] = monomials[usize::from(step.parent)] * x[usize::from(step.var)];
        }
        // The shared patellar-tendon line is built from the quadriceps' offsets.
        let with_offset =
            wanted.outputs.medial_offset || quadriceps == QuadricepsLine::PatellarTendon;
        let muscles = &self.legs[leg.index()];
        let terms = &self.terms[leg.index()];
        out.count = muscles.len();
        for (m, s) in muscles.iter().zip(out.states.iter_mut()) {
            m.evaluate(terms, &out.monomials, scaling, wanted, with_offset, s);
        }
        if quadriceps == QuadricepsLine::PatellarTendon {
            share_patellar_tendon_line(muscles, out);
        }
        clamped
    }

    /// Normalised coordinates in [−1, 1] and the mask of those clamped to get there.
    fn normalised(&self, q_rad: &[f64; 5]) -> ([f64; 5], u8) {
        let mut x = [0.0; 5];
        let mut clamped = 0u8;
        for j in 0..5 {
            let xj = (q_rad[j] - self.center[j]) / self.half_range[j];
            // NaN compares false both ways and would poison every monomial: treat it as the
            // range centre and report it clamped.
            x[j] = if xj.is_nan() {
                0.0
            } else {
                xj.clamp(-1.0, 1.0)
            };
            if x[j] != xj {
                clamped |= 1 << j;
            }
        }
        (x, clamped)
    }

    /// The fitted range of each coordinate, rad: (low, high).
    pub fn coordinate_ranges(&self) -> [(f64, f64); 5] {
        let mut r = [(0.0, 0.0); 5];
        for (j, out) in r.iter_mut().enumerate() {
            *out = (
                self.center[j] - self.half_range[j],
                self.center[j] + self.half_range[j],
            );
        }
        r
    }
}

/// The muscles of `leg` that `name` means where a setting names muscles without their side
/// (`[emg.muscles]`): the muscle of that name without its `_r`/`_l` suffix, or every muscle of
/// that group. Indices into [`MuscleModel::muscles`].
pub fn muscles_named<'a>(
    model: &'a MuscleModel,
    leg: Leg,
    name: &'a str,
) -> impl Iterator<Item = usize> + 'a {
    let suffix = match leg {
        Leg::Right => "_r",
        Leg::Left => "_l",
    };
    model
        .muscles(leg)
        .iter()
        .enumerate()
        .filter(move |(_, m)| m.name.strip_suffix(suffix) == Some(name) || m.group.name() == name)
        .map(|(i, _)| i)
}

/// Routes the upper gluteus maximus along the TFL's knee line for
/// [`IliotibialBand::TflAndUpperGluteusMaximus`]: each such bundle's knee moment arm, axial
/// cosine, frontal moment arm and offset become the TFL's at this state. A model without a
/// TFL, or without bundles so named, is left as it is. Call after evaluating `out`.
pub fn route_iliotibial_band(muscles: &[Muscle], out: &mut LegMuscles) {
    let Some(tfl) = muscles.iter().position(|m| m.group == MuscleGroup::Tfl) else {
        return;
    };
    let band = out.states[tfl];
    for (m, s) in muscles.iter().zip(out.states.iter_mut()) {
        if is_upper_gluteus_maximus(m) {
            s.moment_arms_m[KNEE] = band.moment_arms_m[KNEE];
            s.knee_axial_cosine = band.knee_axial_cosine;
            s.knee_frontal_moment_arm_m = band.knee_frontal_moment_arm_m;
            s.knee_medial_offset_m = band.knee_medial_offset_m;
        }
    }
}

/// gait2392's superior and middle gluteus maximus bundles (`glut_max1_*`, `glut_max2_*`).
fn is_upper_gluteus_maximus(m: &Muscle) -> bool {
    m.group == MuscleGroup::GluteusMaximus
        && (m.name.starts_with("glut_max1_") || m.name.starts_with("glut_max2_"))
}

fn share_patellar_tendon_line(muscles: &[Muscle], out: &mut LegMuscles) {
    let (mut f, mut fu, mut fc) = (0.0, 0.0, 0.0);
    for (m, s) in muscles.iter().zip(out.states.iter()) {
        if m.group == MuscleGroup::Quadriceps {
            f += m.max_isometric_force_n;
            fu += m.max_isometric_force_n * s.knee_medial_offset_m;
            fc += m.max_isometric_force_n * s.knee_axial_cosine;
        }
    }
    if f > 0.0 {
        let (u, c) = (fu / f, fc / f);
        for (m, s) in muscles.iter().zip(out.states.iter_mut()) {
            if m.group == MuscleGroup::Quadriceps {
                s.knee_medial_offset_m = u;
                s.knee_axial_cosine = c;
                s.knee_frontal_moment_arm_m = c * u;
            }
        }
    }
}
