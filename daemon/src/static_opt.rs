//! Static optimisation and the point-contact split with muscles (docs/static-optimisation.md and docs/estimators.md).
//!
//! Owns the formulation: per stance leg and frame, minimise Σ wᵢaᵢ² + Σ ρⱼ² over muscle
//! activations a ∈ [0, 1] and unbounded reserve activations ρ, subject to joint-moment balance
//! Σᵢ F0ᵢ·aᵢ·rᵢⱼ(q) + Rⱼ·ρⱼ = −τⱼᵉˣᵗ (Lerner et al. 2015, J Biomech 48:644–650, the static-optimisation problem of its
//! methods; docs/static-optimisation.md) and
//! both compartment forces F_M ≥ 0, F_L ≥ 0; the fallback chain warm → cold → Clarabel → hold
//! the last good solution; and the near-optimal envelope of F_M. Assumes the muscle model's
//! knee line (axial cosine c, frontal moment arm w = c·u) and the external knee load from
//! `mechanics`. Reads no clock: the caller's `should_stop` bounds each solve.
//!
//! F0ᵢ is each muscle's force per unit activation for `[solver] muscle_physiology = "ideal"`;
//! under `"thelen2003"` it is F0ᵢ·fL·fV·cos α at the frame's length and lengthening speed, and
//! each muscle's passive force is a known load on both sides of the rows (`strength`; OpenSim's
//! static optimisation with `use_muscle_physiology`, Thelen 2003, J Biomech Eng 125:70–77).

mod failing;
mod strength;

pub use failing::{FAILING_FRAME_FORMAT, FailingFrame, FailingFrameError};

use genu_schemas::{Leg, flags};

use crate::config::{Config, MusclePhysiology, MuscleScalingSource, NO_PHYSIOLOGY_FIX};
use crate::contact::{ContactForces, ContactGeometry, split_point_contact};
use crate::emg::{EmgActivations, MAX_EMG_CHANNELS};
use crate::muscles::{
    IliotibialBand, KNEE, LegMuscles, MAX_MUSCLES_PER_LEG, Muscle, MuscleGroup, MuscleModel,
    MuscleOutputs, QuadricepsLine, Scaling, SegmentLengths, muscles_named, route_iliotibial_band,
};
use crate::qp::clarabel::ClarabelQp;
use crate::qp::{ActiveSetSolver, MAX_VARS, QpError, QpProblem, QpStatus, Start, WorkingSet};

use strength::MuscleStrengths;

/// Why static optimisation could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum StaticOptError {
    /// The problem could not be sized for the model.
    #[error(transparent)]
    Qp(#[from] QpError),
    /// `muscle_physiology = "thelen2003"` with a model that has no physiology (a `/1` file).
    #[error("solver.muscle_physiology: {NO_PHYSIOLOGY_FIX}")]
    NoPhysiology,
}

/// Coordinates balanced by default: hip flexion, hip adduction, knee, ankle (docs/static-optimisation.md).
/// Hip rotation is optional (`[solver] balance_hip_rotation`).
const DEFAULT_ROWS: [usize; 4] = [0, 1, KNEE, 4];

/// Which path produced a leg's solution; the wire code goes in `SolverReport::status`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolvePath {
    /// Warm-started active set.
    Warm,
    /// Cold active set after the warm solve failed.
    Cold,
    /// Persistent Clarabel after both active-set solves failed.
    Clarabel,
    /// Every solver failed; the last good solution was held.
    Held,
    /// Every solver failed and there was no earlier solution.
    Failed,
}

impl SolvePath {
    /// `SolverReport::status` code (see `genu_schemas::flags::SOLVER_*`).
    pub fn code(self) -> u32 {
        match self {
            SolvePath::Warm => flags::SOLVER_WARM,
            SolvePath::Cold => flags::SOLVER_COLD,
            SolvePath::Clarabel => flags::SOLVER_CLARABEL,
            SolvePath::Held => flags::SOLVER_HELD,
            SolvePath::Failed => flags::SOLVER_FAILED,
        }
    }

    /// Every path, in the chain's order.
    pub const ALL: [SolvePath; 5] = [
        SolvePath::Warm,
        SolvePath::Cold,
        SolvePath::Clarabel,
        SolvePath::Held,
        SolvePath::Failed,
    ];

    /// The path of a `SolverReport::status` code; `None` for "not run" and unknown codes.
    pub fn from_code(code: u32) -> Option<SolvePath> {
        SolvePath::ALL.into_iter().find(|p| p.code() == code)
    }

    /// Its name in files and reports: "warm", "cold", "clarabel", "held", "failed".
    pub fn name(self) -> &'static str {
        match self {
            SolvePath::Warm => "warm",
            SolvePath::Cold => "cold",
            SolvePath::Clarabel => "clarabel",
            SolvePath::Held => "held",
            SolvePath::Failed => "failed",
        }
    }

    /// The path of a [`name`](Self::name).
    pub fn from_name(name: &str) -> Option<SolvePath> {
        SolvePath::ALL.into_iter().find(|p| p.name() == name)
    }
}

/// One leg's result in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegSolution {
    /// The solver path taken.
    pub path: SolvePath,
    /// Active-set iterations (or Clarabel iterations) of the accepted solve.
    pub iterations: u32,
    /// Medial, lateral and total contact force with muscles.
    pub contact: ContactForces,
    /// Σ Fᵢaᵢcᵢ (+ Σ F_pass,ᵢ·cᵢ under `thelen2003`), the muscles' share of the axial load, N.
    pub muscle_axial_n: f64,
    /// |Rⱼρⱼ| summed over the balanced coordinates, N·m. With quadratic reserves this is
    /// never zero (each reserve carries Rⱼ²·λⱼ/2, λⱼ the multiplier of its balance row), so
    /// on its own it does not say the muscles fell short: see
    /// [`reserve_activation_peak`](Self::reserve_activation_peak).
    pub reserve_moment_nm: f64,
    /// Rⱼρⱼ per coordinate, N·m, in the wire order of the joint angles (0 for a coordinate
    /// that is not balanced): the moment the reserve adds to the muscles' side of
    /// Σᵢ F0ᵢ·rᵢⱼ·aᵢ + Rⱼ·ρⱼ = −τⱼᵉˣᵗ.
    pub reserve_moments_nm: [f64; 5],
    /// maxⱼ |ρⱼ|: the largest reserve activation. Above 1 a reserve works harder than a fully
    /// active muscle of its strength, which the optimum allows only when the muscles that
    /// could take its moment over are saturated (docs/static-optimisation.md).
    pub reserve_activation_peak: f64,
    /// Lowest and highest F_M over activations whose cost is within (1+ε) of the optimum, N.
    pub envelope_n: (f64, f64),
    /// True when the envelope search hit its iteration cap (the bounds are then inner
    /// approximations: still feasible, possibly not extreme).
    pub envelope_approximate: bool,
    /// Bit j set when joint coordinate j lay outside the muscle model's fitted range.
    pub clamped_coordinates: u8,
    /// Bit k set when EMG channel k informed this solve.
    pub emg_channels_used: u32,
}

/// The external load on one knee, as the QP needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegLoadInput {
    /// gait2392 joint coordinates, rad.
    pub q_rad: [f64; 5],
    /// External moment about each coordinate, N·m (muscles must supply the negative).
    pub external_moments_nm: [f64; 5],
    /// GRF component along the plateau normal, N.
    pub external_axial_n: f64,
    /// External knee adduction moment, N·m.
    pub kam_nm: f64,
    /// This frame's thigh and shank lengths (joint-centre distances), for
    /// `muscle_scaling = "kinematics"`.
    pub segment_lengths: SegmentLengths,
    /// The EMG estimates current at this frame (none valid without EMG).
    pub emg: EmgActivations,
    /// Joint velocities q̇, rad/s, wire order: what the muscles' lengthening speeds come from
    /// under `muscle_physiology = "thelen2003"` (ignored for `ideal`). The pipeline derives
    /// them from consecutive poses (`pipeline::velocity`).
    pub q_dot_rad_per_s: [f64; 5],
}

struct LegWork {
    problem: QpProblem,
    solver: ActiveSetSolver,
    envelope: [ActiveSetSolver; 2],
    envelope_scale: [f64; 2],
    clarabel: Option<ClarabelQp>,
    muscles: LegMuscles,
    /// Each muscle's force per unit activation and passive force at the rows' state.
    strengths: MuscleStrengths,
    /// The passive forces' known loads at the rows' state: Σ F_pass·r about each balanced
    /// coordinate (row order), Σ F_pass·c and Σ F_pass·w. Zero for `ideal`.
    passive: PassiveLoad,
    last_good: [f64; MAX_VARS],
    has_good: bool,
    /// Warm starts across loadings: the main solver's, then each envelope bound's.
    onset: [OnsetWarmStart; 3],
    /// What the muscles and the problem's rows were last computed from.
    rows_from: Option<RowsKey>,
    /// Bit i set when muscle i's EMG term is in the Hessian now.
    emg_tracked: u64,
    /// The objective's linear part without the envelope's tilt: the EMG terms −2W_e·eᵢ.
    base_linear: [f64; MAX_VARS],
    /// The objective's constant, Σ W_e·eᵢ², so that cost = objective + constant ≥ 0.
    cost_constant: f64,
    /// Bit k set when EMG channel k is in this frame's objective.
    emg_used: u32,
}

/// What the muscles' passive forces add to a leg's loads, independently of the activations.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct PassiveLoad {
    /// Σᵢ F_pass,ᵢ·rᵢⱼ per balanced coordinate (row order), N·m.
    moments_nm: [f64; 5],
    /// Σᵢ F_pass,ᵢ·cᵢ, N: compresses the knee like the activated share.
    axial_n: f64,
    /// Σᵢ F_pass,ᵢ·wᵢ, N·m: adds to the medial side like the activated share.
    frontal_nm: f64,
}

/// Marks a muscle no EMG channel informs.
const NO_CHANNEL: u8 = u8::MAX;

/// EMG-informed static optimisation: which channel informs each muscle of the electrodes'
/// leg, and the weight of the tracking term.
#[derive(Debug, Clone, Copy)]
struct EmgTracking {
    weight: f64,
    leg: Leg,
    channel_of: [u8; MAX_MUSCLES_PER_LEG],
}

impl EmgTracking {
    fn from_config(cfg: &Config, model: &MuscleModel) -> Option<EmgTracking> {
        let e = &cfg.emg;
        let leg: Leg = e.leg.filter(|_| e.enabled() && e.weight > 0.0)?.into();
        let mut channel_of = [NO_CHANNEL; MAX_MUSCLES_PER_LEG];
        // Channels past what an `EmgSample` carries never have an estimate.
        for (k, names) in e.muscles.values().enumerate().take(MAX_EMG_CHANNELS) {
            for name in names {
                for i in muscles_named(model, leg, name) {
                    channel_of[i] = k as u8;
                }
            }
        }
        Some(EmgTracking {
            weight: e.weight,
            leg,
            channel_of,
        })
    }
}

/// Everything the muscle states and the QP's rows (not its right-hand sides) depend on. Mocap
/// runs at 100–200 Hz and plates at 1–2 kHz, so without interpolation four frames in five see
/// the same pose: those reuse the muscles and rows and write only the right-hand sides.
#[derive(Debug, Clone, Copy, PartialEq)]
struct RowsKey {
    q_rad: [f64; 5],
    /// q̇ under `thelen2003` (fV and the lengthening speeds depend on it); zero for `ideal`,
    /// whose rows do not.
    q_dot_rad_per_s: [f64; 5],
    scaling: Scaling,
    geometry: ContactGeometry,
    clamped: u8,
}

/// Warm starts one solver at a loading onset (the first solve after frames without one) from
/// its working set at the previous onset. Gait is periodic, so the last heel strike's working
/// set is a far better start for this heel strike than the last toe-off's, which is what the
/// solver holds otherwise: on the bundled trial a heel-strike solve went from 19–42
/// working-set changes to 2–15. Plain data; allocates nothing.
#[derive(Debug, Clone, Copy)]
pub struct OnsetWarmStart {
    at_onset: bool,
    /// The working set at the last onset, and a value the caller keeps with it.
    saved: Option<(WorkingSet, f64)>,
}

impl Default for OnsetWarmStart {
    fn default() -> Self {
        OnsetWarmStart {
            at_onset: true,
            saved: None,
        }
    }
}

impl OnsetWarmStart {
    /// The solver was not run this frame: its next solve starts a loading.
    pub fn unloaded(&mut self) {
        self.at_onset = true;
    }

    /// Call before solving: at an onset, puts the last onset's working set into `solver`
    /// and returns the value saved with it.
    pub fn prepare(&self, solver: &mut ActiveSetSolver) -> Option<f64> {
        match (self.at_onset, &self.saved) {
            (true, Some((set, value))) => {
                solver.restore_working_set(set);
                Some(*value)
            }
            _ => None,
        }
    }

    /// Call after solving: at an onset, remembers `solver`'s working set (when `solved`) and
    /// `value` for the next onset.
    pub fn record(&mut self, solver: &ActiveSetSolver, value: f64, solved: bool) {
        if self.at_onset && solved {
            self.saved = Some((solver.working_set(), value));
        }
        self.at_onset = false;
    }
}

/// Static optimisation for both legs, with every buffer allocated up front.
pub struct StaticOptimisation {
    model: MuscleModel,
    quadriceps: QuadricepsLine,
    iliotibial_band: IliotibialBand,
    scaling_source: MuscleScalingSource,
    /// Fixed scaling (`off` or `config`); `kinematics` scales per frame instead.
    scaling: [Scaling; 2],
    rows: [usize; 5],
    row_count: usize,
    /// The muscle outputs the rows use: moment arms about the balanced coordinates, c and w.
    outputs: MuscleOutputs,
    reserve_strength_nm: f64,
    /// `[solver] muscle_physiology`.
    physiology: MusclePhysiology,
    envelope_epsilon: f64,
    /// Wᵢ per leg and muscle, the activations' own weights.
    weights: [[f64; MAX_MUSCLES_PER_LEG]; 2],
    /// `[strength]`'s multiplier of each muscle's F0, per leg (1 where not given).
    strength_factors: [[f64; MAX_MUSCLES_PER_LEG]; 2],
    emg: Option<EmgTracking>,
    legs: [LegWork; 2],
}

/// A `[weights]` or `[strength]` entry for `m`: by its name, else by its group.
fn by_name_or_group(table: &std::collections::BTreeMap<String, f64>, m: &Muscle) -> Option<f64> {
    table
        .get(&m.name)
        .or_else(|| table.get(m.group.name()))
        .copied()
}

/// Default static-optimisation weight of a muscle group (Lerner et al. 2015: gastrocnemii 1.5,
/// hamstrings 2, every other muscle 1).
pub fn default_weight(group: MuscleGroup) -> f64 {
    match group {
        MuscleGroup::Gastrocnemius => 1.5,
        MuscleGroup::Hamstrings => 2.0,
        _ => 1.0,
    }
}

/// Working-set changes an envelope solve may make in one frame. A bound whose working set
/// moves further (a change of gait phase) is left approximate for this frame and continues
/// from where it stopped on the next, so the envelope never costs more than this per frame.
const ENVELOPE_ITERATION_LIMIT: usize = 4;

/// Working-set changes per leg and frame, main solve included, beyond which the envelope gets
/// no more (the main solve always gets what it needs: it is the answer). This bounds the
/// frame's cost without reading a clock, so the pipeline stays deterministic: on the bundled
/// trial a leg's solves fit it on all but a few per cent of frames, and those frames are
/// flagged `envelope_approximate`.
const LEG_ITERATION_BUDGET: usize = 8;

/// Warm solves per bound and frame at most: a second, at the corrected t, only when the first
/// solved but its certificate is not within tolerance (the data moved t's target: at a new
/// kinematics sample, for instance).
const ENVELOPE_SOLVES_PER_BOUND: usize = 2;

/// The envelope's tilt t is kept below this multiple of the unconstrained t₀ (see
/// [`envelope`]).
const ENVELOPE_T_CEILING: f64 = 1e4;

/// A bound counts as exact when its certified distance from the true extreme (see
/// [`envelope`]) is at most this fraction of the bound's distance from the optimum's F_M…
const ENVELOPE_RELATIVE_TOLERANCE: f64 = 0.05;
/// …or at most this many newtons.
const ENVELOPE_ABSOLUTE_TOLERANCE_N: f64 = 1.0;

/// The coordinates balanced, in row order, and how many.
fn balanced_rows(cfg: &Config) -> ([usize; 5], usize) {
    let mut rows = [0usize; 5];
    let mut row_count = 0;
    for r in DEFAULT_ROWS {
        rows[row_count] = r;
        row_count += 1;
    }
    if cfg.solver.balance_hip_rotation {
        rows[row_count] = 2;
        row_count += 1;
    }
    (rows, row_count)
}

/// Wᵢ and the `[strength]` multiplier of F0 per leg and muscle.
type PerMuscle = [[f64; MAX_MUSCLES_PER_LEG]; 2];

/// Each muscle's weight (`[weights]` by name or group, else [`default_weight`]) and its
/// `[strength]` multiplier (1 where not given), per leg.
fn weights_and_strengths(cfg: &Config, model: &MuscleModel) -> (PerMuscle, PerMuscle) {
    let mut weights = [[1.0; MAX_MUSCLES_PER_LEG]; 2];
    let mut strength_factors = [[1.0; MAX_MUSCLES_PER_LEG]; 2];
    for leg in Leg::BOTH {
        for (i, m) in model.muscles(leg).iter().enumerate() {
            weights[leg.index()][i] =
                by_name_or_group(&cfg.weights, m).unwrap_or_else(|| default_weight(m.group));
            strength_factors[leg.index()][i] = by_name_or_group(&cfg.strength, m).unwrap_or(1.0);
        }
    }
    (weights, strength_factors)
}

impl LegWork {
    /// A leg's problem for `m` muscles and `row_count` balanced coordinates: Hessian 2Wᵢ and
    /// activations in [0, 1], reserves weighted 2 and unbounded, two compartment rows.
    fn new(
        m: usize,
        row_count: usize,
        weights: &[f64; MAX_MUSCLES_PER_LEG],
    ) -> Result<LegWork, QpError> {
        let n = m + row_count;
        let mut problem = QpProblem::new(n, row_count, 2)?;
        for (i, w) in weights[..m].iter().enumerate() {
            problem.hessian_diag_mut()[i] = 2.0 * w;
            problem.set_bounds(i, 0.0, 1.0);
        }
        for k in 0..row_count {
            problem.hessian_diag_mut()[m + k] = 2.0;
            problem.set_bounds(m + k, f64::NEG_INFINITY, f64::INFINITY);
        }
        // Without a working Clarabel the chain is warm → cold → hold; say so, don't fail.
        let clarabel = ClarabelQp::new(&problem).ok();
        Ok(LegWork {
            problem,
            solver: ActiveSetSolver::new(),
            envelope: [ActiveSetSolver::new(), ActiveSetSolver::new()],
            envelope_scale: [1.0, 1.0],
            clarabel,
            muscles: LegMuscles::default(),
            strengths: MuscleStrengths::default(),
            passive: PassiveLoad::default(),
            last_good: [0.0; MAX_VARS],
            has_good: false,
            onset: [OnsetWarmStart::default(); 3],
            rows_from: None,
            emg_tracked: 0,
            base_linear: [0.0; MAX_VARS],
            cost_constant: 0.0,
            emg_used: 0,
        })
    }
}

impl StaticOptimisation {
    /// Builds the problems for the model's muscles. Allocates; nothing after this does,
    /// except the Clarabel fallback (one allocation per Clarabel solve, in Clarabel).
    pub fn new(cfg: &Config, model: MuscleModel) -> Result<StaticOptimisation, StaticOptError> {
        let physiology = cfg.solver.muscle_physiology;
        if physiology == MusclePhysiology::Thelen2003 && !model.has_physiology() {
            return Err(StaticOptError::NoPhysiology);
        }
        let (rows, row_count) = balanced_rows(cfg);
        let (weights, strength_factors) = weights_and_strengths(cfg, &model);
        let scaling = Leg::BOTH.map(|leg| {
            match (
                cfg.subject.muscle_scaling,
                cfg.subject.thigh_length_m,
                cfg.subject.shank_length_m,
            ) {
                (MuscleScalingSource::Config, Some(t), Some(s)) => Scaling::from_lengths(
                    model.segments(leg),
                    &SegmentLengths {
                        thigh_length_m: t,
                        shank_length_m: s,
                    },
                ),
                _ => Scaling::NONE,
            }
        });
        Ok(StaticOptimisation {
            legs: [
                LegWork::new(model.muscles(Leg::Right).len(), row_count, &weights[0])?,
                LegWork::new(model.muscles(Leg::Left).len(), row_count, &weights[1])?,
            ],
            quadriceps: cfg.subject.quadriceps_line,
            iliotibial_band: cfg.subject.iliotibial_band,
            scaling_source: cfg.subject.muscle_scaling,
            scaling,
            rows,
            row_count,
            outputs: MuscleOutputs {
                // Lengthening speeds need the arms about every coordinate, balanced or not.
                coordinates: match physiology {
                    MusclePhysiology::Ideal => {
                        rows[..row_count].iter().fold(0, |mask, &j| mask | (1 << j))
                    }
                    MusclePhysiology::Thelen2003 => MuscleOutputs::ALL.coordinates,
                },
                medial_offset: false,
            },
            reserve_strength_nm: cfg.solver.reserve_strength_nm,
            physiology,
            envelope_epsilon: cfg.estimators.envelope_epsilon,
            weights,
            strength_factors,
            emg: EmgTracking::from_config(cfg, &model),
            model,
        })
    }

    /// The muscle model in use.
    pub fn model(&self) -> &MuscleModel {
        &self.model
    }

    /// Evaluates the muscles and writes the leg's QP for this load (no solve). Returns the
    /// mask of clamped coordinates. `genu bench qp` uses it to time solvers on real frames.
    pub fn fill_problem(
        &mut self,
        leg: Leg,
        load: &LegLoadInput,
        geometry: &ContactGeometry,
    ) -> u8 {
        let scaling = match self.scaling_source {
            MuscleScalingSource::Kinematics => {
                Scaling::from_lengths(self.model.segments(leg), &load.segment_lengths)
            }
            _ => self.scaling[leg.index()],
        };
        let key = RowsKey {
            q_rad: load.q_rad,
            q_dot_rad_per_s: match self.physiology {
                MusclePhysiology::Ideal => [0.0; 5],
                MusclePhysiology::Thelen2003 => load.q_dot_rad_per_s,
            },
            scaling,
            geometry: *geometry,
            clamped: 0,
        };
        let w = &self.legs[leg.index()];
        let same_rows = w
            .rows_from
            .is_some_and(|k| RowsKey { clamped: 0, ..k } == key);
        if !same_rows {
            let clamped = self.evaluate_muscles(leg, &key);
            self.write_rows(leg, geometry);
            self.legs[leg.index()].rows_from = Some(RowsKey { clamped, ..key });
        }
        self.write_right_hand_sides(leg, load, geometry);
        self.write_emg_terms(leg, &load.emg);
        let w = &mut self.legs[leg.index()];
        // The main solve and up to four envelope solves share these rows.
        w.problem.precompute();
        w.rows_from.map_or(0, |k| k.clamped)
    }

    /// Evaluates `leg`'s muscles at the key's state, their strengths and their passive loads.
    /// Returns the mask of clamped coordinates.
    fn evaluate_muscles(&mut self, leg: Leg, key: &RowsKey) -> u8 {
        let w = &mut self.legs[leg.index()];
        let (q, scaling, out) = (&key.q_rad, &key.scaling, &mut w.muscles);
        // Lengths only when they are used: they are a fifth of the model's terms.
        let clamped = match self.physiology {
            MusclePhysiology::Ideal => {
                self.model
                    .evaluate_selected(leg, q, self.quadriceps, scaling, self.outputs, out)
            }
            MusclePhysiology::Thelen2003 => self.model.evaluate_with_lengths(
                leg,
                q,
                self.quadriceps,
                scaling,
                self.outputs,
                out,
            ),
        };
        if self.iliotibial_band == IliotibialBand::TflAndUpperGluteusMaximus {
            route_iliotibial_band(self.model.muscles(leg), out);
        }
        // `[strength]` scales F0 itself, so the active and the passive force follow it.
        let factors = &self.strength_factors[leg.index()];
        for (s, f) in out.states[..out.count].iter_mut().zip(factors) {
            s.max_isometric_force_n *= f;
        }
        w.strengths.update(
            self.physiology,
            self.model.muscles(leg),
            &w.muscles,
            &key.scaling,
            &key.q_dot_rad_per_s,
        );
        let mut passive = PassiveLoad::default();
        let forces = w.muscles.as_slice().iter().zip(&w.strengths.passive_n);
        for (s, &f) in forces.filter(|(_, f)| **f != 0.0) {
            for (k, &j) in self.rows[..self.row_count].iter().enumerate() {
                passive.moments_nm[k] += f * s.moment_arms_m[j];
            }
            passive.axial_n += f * s.knee_axial_cosine;
            passive.frontal_nm += f * s.knee_frontal_moment_arm_m;
        }
        w.passive = passive;
        clamped
    }

    /// Writes `leg`'s rows from its evaluated muscles and strengths: each muscle's column is
    /// its force per unit activation (F0 for `ideal`, F0·fL·fV·cos α for `thelen2003`, as
    /// OpenSim's static optimisation puts it in place of F0) times its lever in each row.
    fn write_rows(&mut self, leg: Leg, geometry: &ContactGeometry) {
        let w = &mut self.legs[leg.index()];
        let m = w.muscles.count;
        let strength = &w.strengths.active_n;
        // Equality rows: Σ F·a·r + R·ρ = −τ_ext (− the passive moments, right-hand side).
        for (k, &j) in self.rows[..self.row_count].iter().enumerate() {
            let row = w.problem.eq_row_mut(k);
            for (i, s) in w.muscles.as_slice().iter().enumerate() {
                row[i] = strength[i] * s.moment_arms_m[j];
            }
            for kk in 0..self.row_count {
                row[m + kk] = if kk == k {
                    self.reserve_strength_nm
                } else {
                    0.0
                };
            }
        }
        // F_M = (d_L·F_tot + M)/d ≥ 0 and F_L = (d_M·F_tot − M)/d ≥ 0, with
        // F_tot = F_ext + Σ F·a·c and M = KAM + Σ F·a·w (contact::split_point_contact;
        // the plateau tilt is already in F_ext, the GRF along the tilted normal).
        // F_M ≥ 0 is row 0 (lever d_L, +M), F_L ≥ 0 is row 1 (lever d_M, −M).
        let (dm, dl) = (geometry.medial_offset_m, geometry.lateral_offset_m);
        let d = dm + dl;
        for (r, lever, sign) in [(0, dl, 1.0), (1, dm, -1.0)] {
            let row = w.problem.in_row_mut(r);
            for (i, s) in w.muscles.as_slice().iter().enumerate() {
                row[i] = strength[i]
                    * (lever * s.knee_axial_cosine + sign * s.knee_frontal_moment_arm_m)
                    / d;
            }
            row[m..m + self.row_count].fill(0.0);
        }
    }

    /// Writes `leg`'s right-hand sides: the external moments and knee load, and under
    /// `thelen2003` the passive forces' known share of both (moved to the right-hand side:
    /// −Σ F_pass·r in the balance rows; F_tot and M each gain Σ F_pass·c and Σ F_pass·w).
    fn write_right_hand_sides(
        &mut self,
        leg: Leg,
        load: &LegLoadInput,
        geometry: &ContactGeometry,
    ) {
        let w = &mut self.legs[leg.index()];
        let (dm, dl) = (geometry.medial_offset_m, geometry.lateral_offset_m);
        let d = dm + dl;
        let (axial_n, kam_nm) = known_knee_load(self.physiology, &w.passive, load);
        for (k, &j) in self.rows[..self.row_count].iter().enumerate() {
            w.problem.b_eq_mut()[k] = match self.physiology {
                MusclePhysiology::Ideal => -load.external_moments_nm[j],
                MusclePhysiology::Thelen2003 => {
                    -load.external_moments_nm[j] - w.passive.moments_nm[k]
                }
            };
        }
        for (r, lever, sign) in [(0, dl, 1.0), (1, dm, -1.0)] {
            w.problem.b_in_mut()[r] = -(lever * axial_n + sign * kam_nm) / d;
        }
    }

    /// Writes the objective's EMG terms for `leg`: W_e·(aᵢ − eᵢ)² for every muscle whose
    /// channel has a current estimate eᵢ, i.e. W_e on the Hessian's diagonal (as 2W_e), the
    /// linear term −2W_e·eᵢ and the constant W_e·eᵢ² (CEINMS's EMG-assisted idea, Sartori et
    /// al. 2014: follow the measured excitations where there are, optimise the rest). The
    /// Hessian is rewritten only when the set of tracked muscles changes, since that takes
    /// the problem to a new revision. Returns the channels used.
    fn write_emg_terms(&mut self, leg: Leg, emg: &EmgActivations) -> u32 {
        let w = &mut self.legs[leg.index()];
        let (m, n) = (w.muscles.count, w.problem.n());
        w.base_linear[..n].fill(0.0);
        let (mut tracked, mut used, mut constant) = (0u64, 0u32, 0.0);
        let tracking = self.emg.filter(|t| t.leg == leg);
        if let Some(t) = &tracking {
            for i in 0..m {
                let c = t.channel_of[i];
                if c == NO_CHANNEL || emg.valid & (1 << c) == 0 {
                    continue;
                }
                let e = emg.activation[usize::from(c)];
                tracked |= 1 << i;
                used |= 1 << c;
                w.base_linear[i] = -2.0 * t.weight * e;
                constant += t.weight * e * e;
            }
        }
        if tracked != w.emg_tracked {
            let weight = tracking.map_or(0.0, |t| t.weight);
            for i in 0..m {
                let extra = if tracked & (1 << i) != 0 { weight } else { 0.0 };
                w.problem.hessian_diag_mut()[i] = 2.0 * (self.weights[leg.index()][i] + extra);
            }
            w.emg_tracked = tracked;
        }
        w.problem.linear_mut()[..n].copy_from_slice(&w.base_linear[..n]);
        w.cost_constant = constant;
        w.emg_used = used;
        used
    }

    /// The muscle activations of `leg`'s last accepted solution (held ones on a held frame),
    /// in the model's muscle order.
    pub fn activations(&self, leg: Leg) -> &[f64] {
        let w = &self.legs[leg.index()];
        &w.last_good[..w.muscles.count]
    }

    /// Whether EMG informs `leg`'s solves (the leg the electrodes are on, with EMG mapped).
    pub fn emg_informs(&self, leg: Leg) -> bool {
        self.emg.is_some_and(|t| t.leg == leg)
    }

    /// Tells the solvers that `leg` was not solved this frame (swing, or no kinematics), so
    /// its next solve starts a new loading and warm-starts from the last loading's onset.
    pub fn leg_unloaded(&mut self, leg: Leg) {
        for onset in self.legs[leg.index()].onset.iter_mut() {
            onset.unloaded();
        }
    }

    /// The leg's QP as last filled.
    pub fn problem(&self, leg: Leg) -> &QpProblem {
        &self.legs[leg.index()].problem
    }

    /// Solves one stance leg. `should_stop` is polled by the solvers (the live shell passes a
    /// clock check against `budget_us`; offline analysis passes `|| false`).
    pub fn solve_leg(
        &mut self,
        leg: Leg,
        load: &LegLoadInput,
        geometry: &ContactGeometry,
        should_stop: &mut dyn FnMut() -> bool,
    ) -> LegSolution {
        let clamped = self.fill_problem(leg, load, geometry);
        let w = &mut self.legs[leg.index()];
        let m = w.muscles.count;
        w.prepare_warm_starts();
        let (path, iterations) = fallback_chain(
            &w.problem,
            &mut w.solver,
            w.clarabel.as_mut(),
            w.has_good,
            should_stop,
        );
        w.keep_solution(path);
        let x = &w.last_good[..w.problem.n()];
        let (axial, frontal) = muscle_knee_load(w, self.physiology, x);
        let (reserve_moments_nm, reserve_activation_peak) = reserve_moments(
            &self.rows[..self.row_count],
            &x[m..],
            self.reserve_strength_nm,
        );
        let reserve_moment_nm = reserve_moments_nm.iter().map(|r| r.abs()).sum();
        let contact = if path == SolvePath::Failed {
            // `point_contact_external` as published: a compartment that would pull lifts off.
            split_point_contact(geometry, load.external_axial_n, load.kam_nm).lifted_off()
        } else {
            let (known_axial_n, known_kam_nm) = known_knee_load(self.physiology, &w.passive, load);
            split_point_contact(geometry, known_axial_n + axial, known_kam_nm + frontal)
        };
        let (envelope_n, envelope_approximate) = envelope_of(
            w,
            path,
            contact.medial_n,
            self.envelope_epsilon,
            iterations,
            should_stop,
        );
        LegSolution {
            path,
            iterations,
            contact,
            muscle_axial_n: match self.physiology {
                MusclePhysiology::Ideal => axial,
                MusclePhysiology::Thelen2003 => axial + w.passive.axial_n,
            },
            reserve_moment_nm,
            reserve_moments_nm,
            reserve_activation_peak,
            envelope_n,
            envelope_approximate,
            clamped_coordinates: clamped,
            emg_channels_used: w.emg_used,
        }
    }
}

impl LegWork {
    /// Each solver's warm start for this solve: from the last loading's onset when this solve
    /// starts a loading.
    fn prepare_warm_starts(&mut self) {
        self.onset[0].prepare(&mut self.solver);
        for side in 0..2 {
            if let Some(t) = self.onset[1 + side].prepare(&mut self.envelope[side]) {
                self.envelope_scale[side] = t;
            }
        }
    }

    /// Keeps the activations of a solve that succeeded as the last good ones, and records the
    /// main solver's working set for the next loading.
    fn keep_solution(&mut self, path: SolvePath) {
        let n = self.problem.n();
        match path {
            SolvePath::Warm | SolvePath::Cold => {
                self.last_good[..n].copy_from_slice(&self.solver.x()[..n])
            }
            SolvePath::Clarabel => {
                if let Some(c) = &self.clarabel {
                    self.last_good[..n].copy_from_slice(&c.x()[..n]);
                }
            }
            SolvePath::Held | SolvePath::Failed => {}
        }
        if matches!(
            path,
            SolvePath::Warm | SolvePath::Cold | SolvePath::Clarabel
        ) {
            self.has_good = true;
        }
        self.onset[0].record(
            &self.solver,
            0.0,
            matches!(path, SolvePath::Warm | SolvePath::Cold),
        );
    }
}

/// Rⱼρⱼ per balanced coordinate in wire order (`rows`, the reserves' activations `reserves`
/// in row order), and the largest |ρⱼ|.
fn reserve_moments(rows: &[usize], reserves: &[f64], strength_nm: f64) -> ([f64; 5], f64) {
    let mut moments_nm = [0.0; 5];
    let mut peak = 0.0f64;
    for (&j, &rho) in rows.iter().zip(reserves) {
        moments_nm[j] = rho * strength_nm;
        peak = peak.max(rho.abs());
    }
    (moments_nm, peak)
}

/// The fallback chain on a filled problem: the active set warm (from `solver`'s working
/// set), then cold, then Clarabel while there is budget left, else the last good solution
/// when there is one (`has_good`). Returns the path and the accepted solve's iterations; the
/// solution is in `solver` (warm, cold) or `clarabel`. `genu bench qp --replay` runs the same
/// chain on a dumped problem.
pub fn fallback_chain(
    problem: &QpProblem,
    solver: &mut ActiveSetSolver,
    clarabel: Option<&mut ClarabelQp>,
    has_good: bool,
    should_stop: &mut dyn FnMut() -> bool,
) -> (SolvePath, u32) {
    if solver.solve(problem, Start::Warm, should_stop) == QpStatus::Optimal {
        return (SolvePath::Warm, solver.iterations() as u32);
    }
    if solver.solve(problem, Start::Cold, should_stop) == QpStatus::Optimal {
        return (SolvePath::Cold, solver.iterations() as u32);
    }
    // Clarabel only while there is budget left: a frame that is already late goes straight
    // to the held solution (Clarabel would stop at its first iteration anyway, after
    // allocating for its timers).
    if let Some(c) = clarabel.filter(|_| !should_stop())
        && matches!(c.solve(problem, should_stop), Ok(QpStatus::Optimal))
    {
        return (SolvePath::Clarabel, c.iterations());
    }
    if has_good {
        (SolvePath::Held, 0)
    } else {
        (SolvePath::Failed, 0)
    }
}

/// Σ F·a·c and Σ F·a·w over `w`'s muscles at activations `x`: the activated muscles' axial
/// load and frontal moment at the knee, N and N·m (F the force per unit activation).
fn muscle_knee_load(w: &LegWork, physiology: MusclePhysiology, x: &[f64]) -> (f64, f64) {
    let (mut axial, mut frontal) = (0.0, 0.0);
    let states = w.muscles.as_slice().iter().zip(x.iter());
    for ((s, a), f) in states.zip(&w.strengths.active_n) {
        // `ideal` keeps the product's order F0·a·c, so its output is bit-identical.
        debug_assert!(physiology != MusclePhysiology::Ideal || *f == s.max_isometric_force_n);
        axial += f * a * s.knee_axial_cosine;
        frontal += f * a * s.knee_frontal_moment_arm_m;
    }
    (axial, frontal)
}

/// The knee's axial load and frontal moment before the activated muscles: the external ones,
/// plus under `thelen2003` the passive forces' share (they compress and tilt the knee whatever
/// the activations). For `ideal` exactly the external values, so its output is unchanged.
fn known_knee_load(
    physiology: MusclePhysiology,
    passive: &PassiveLoad,
    load: &LegLoadInput,
) -> (f64, f64) {
    match physiology {
        MusclePhysiology::Ideal => (load.external_axial_n, load.kam_nm),
        MusclePhysiology::Thelen2003 => (
            load.external_axial_n + passive.axial_n,
            load.kam_nm + passive.frontal_nm,
        ),
    }
}

/// The envelope after a solve on `path` that took `iterations`: searched on what is left of
/// the leg's iteration budget when a solver succeeded, else the point `medial_n`, approximate.
fn envelope_of(
    w: &mut LegWork,
    path: SolvePath,
    medial_n: f64,
    epsilon: f64,
    iterations: u32,
    should_stop: &mut dyn FnMut() -> bool,
) -> ((f64, f64), bool) {
    if !matches!(
        path,
        SolvePath::Warm | SolvePath::Cold | SolvePath::Clarabel
    ) {
        return ((medial_n, medial_n), true);
    }
    let optimum = w.problem.objective(&w.last_good[..w.problem.n()]) + w.cost_constant;
    envelope(
        w,
        medial_n,
        optimum,
        epsilon,
        LEG_ITERATION_BUDGET.saturating_sub(iterations as usize),
        should_stop,
    )
}

/// The envelope of F_M over {a feasible, cost(a) ≤ (1+ε)·cost*} (Lundberg et al. 2013's
/// solution space), from one or two warm active-set solves per bound and frame.
///
/// F_M is linear in a (its gradient g is the medial inequality row), so the maximiser of F_M
/// on the budget is the minimiser y(t) of cost(a) − t·F_M(a) for the t at which the cost
/// excess e(t) = cost(y) − cost* reaches the budget E = ε·cost* (a Lagrangian of this convex
/// problem; the minimum is the same with +t). Each solve is warm from the previous one's
/// working set and t; then it:
///
/// - **Meets the budget exactly along a segment.** Every point x* + θ·(y − x*) satisfies the
///   equality rows (both ends do) and stays inside the bounds and F ≥ 0 rows up to a ratio
///   test's θ_max; its cost is cost* + θβ + ½θ²α (β = ∇cost(x*)·d, α = dᵀHd). The reported
///   bound is F_M at the largest admissible θ with cost ≤ cost* + E: a feasible, within-budget
///   activation, so the envelope is never wider than the true one. This holds for an iterate
///   cut short by the iteration cap too.
/// - **Certifies how far it is from the true extreme.** The value function v(e) = max F_M
///   on cost ≤ cost* + e is concave with supergradient 1/t at e(t) (y(t) is its maximiser
///   there), so v(E) ≤ F_M(y) + (E − e(t))/t: a Lagrangian dual bound. The bound is flagged
///   approximate when the gap between that and the reported bound exceeds
///   [`ENVELOPE_RELATIVE_TOLERANCE`] of the bound's distance from F_M(x*) and
///   [`ENVELOPE_ABSOLUTE_TOLERANCE_N`], or when no solve completed (no certificate then).
/// - **Corrects t.** For a fixed working set e(t) ∝ t² exactly, so t ← t·√(E/e(t)). A second
///   solve at the corrected t runs when the first is not within tolerance
///   ([`ENVELOPE_SOLVES_PER_BOUND`]); the corrected t is kept for the next frame, on which
///   the working set rarely changes at 1 kHz.
///
/// Working-set changes are capped per solve ([`ENVELOPE_ITERATION_LIMIT`]) and per leg and
/// frame with the main solve ([`LEG_ITERATION_BUDGET`]), which bounds the frame's cost without
/// a clock. `tests/trials` checks the result against the exact envelope (a second-order cone
/// program, [`crate::qp::clarabel::near_optimal_minimum`]) on the bundled trial.
fn envelope(
    w: &mut LegWork,
    medial_at_optimum: f64,
    optimum: f64,
    epsilon: f64,
    mut iterations_left: usize,
    should_stop: &mut dyn FnMut() -> bool,
) -> ((f64, f64), bool) {
    let n = w.problem.n();
    let budget = optimum * epsilon;
    if budget <= 1e-12 {
        return ((medial_at_optimum, medial_at_optimum), false);
    }
    let mut bounds = [medial_at_optimum; 2];
    let mut approximate = false;
    let mut gradient = [0.0; MAX_VARS];
    gradient[..n].copy_from_slice(w.problem.in_row(0));
    let t_ceiling = tilt_ceiling(&gradient[..n], w.problem.hessian_diag(), budget);
    for (side, sign) in [(0usize, 1.0f64), (1, -1.0)] {
        let (improvement, certified, solved) = envelope_bound(
            w,
            side,
            sign,
            &gradient[..n],
            budget,
            t_ceiling,
            &mut iterations_left,
            should_stop,
        );
        bounds[side] = medial_at_optimum - sign * improvement;
        approximate |= !certified_within_tolerance(certified, improvement);
        w.onset[1 + side].record(&w.envelope[side], w.envelope_scale[side], solved);
    }
    w.problem.linear_mut()[..n].copy_from_slice(&w.base_linear[..n]);
    (
        (
            bounds[0].min(medial_at_optimum),
            bounds[1].max(medial_at_optimum),
        ),
        approximate,
    )
}

/// The largest tilt t the envelope tries for a budget of `budget` over the optimum's cost.
fn tilt_ceiling(gradient: &[f64], hessian_diag: &[f64], budget: f64) -> f64 {
    // Unconstrained, the tilt t·g costs e = ½t²·gᵀH⁻¹g, so t₀ = √(2E/gᵀH⁻¹g) meets the budget;
    // constraints only slow the cost's growth, so the right t is at least t₀. When the bound
    // is a constraint (F_M ≥ 0, or every muscle that moves F_M at a limit) the cost stops
    // growing with t and the correction would raise t without end: 251 937 on one frame of the
    // bundled trial, with a tilt so large that the solve lost seven digits. The ceiling is far
    // above any t a budget needs, and the certificate's gap (E − e)/t is negligible there.
    let curvature: f64 = gradient
        .iter()
        .zip(hessian_diag)
        .map(|(g, h)| g * g / h)
        .sum();
    if curvature > 0.0 {
        ENVELOPE_T_CEILING * (2.0 * budget / curvature).sqrt()
    } else {
        f64::INFINITY
    }
}

/// One bound of the envelope (`sign` +1 the minimum, −1 the maximum; `side` its solver):
/// up to [`ENVELOPE_SOLVES_PER_BOUND`] warm solves of the tilted problem, each met on the
/// budget along the segment from the optimum. Returns the best improvement over the
/// optimum's F_M, the least certified bound on it, and whether the last solve completed.
#[allow(clippy::too_many_arguments)] // the envelope's state for one bound, named
fn envelope_bound(
    w: &mut LegWork,
    side: usize,
    sign: f64,
    gradient: &[f64],
    budget: f64,
    t_ceiling: f64,
    iterations_left: &mut usize,
    should_stop: &mut dyn FnMut() -> bool,
) -> (f64, f64, bool) {
    let n = w.problem.n();
    // Best improvement over the optimum's F_M, and the least certified upper bound on it.
    let (mut improvement, mut certified) = (0.0f64, f64::INFINITY);
    let mut solved = false;
    for _ in 0..ENVELOPE_SOLVES_PER_BOUND {
        let t = w.envelope_scale[side].max(1e-9).min(t_ceiling);
        let tilted = w.problem.linear_mut().iter_mut().zip(&w.base_linear[..n]);
        for ((l, base), g) in tilted.zip(gradient) {
            *l = base + sign * t * g;
        }
        let limit = ENVELOPE_ITERATION_LIMIT.min(*iterations_left);
        w.envelope[side].set_iteration_limit(limit);
        let status = w.envelope[side].solve(&w.problem, Start::Warm, should_stop);
        *iterations_left -= w.envelope[side].iterations().min(*iterations_left);
        solved = status == QpStatus::Optimal;
        let Some(step) = segment_to_budget(
            &w.problem,
            &w.base_linear[..n],
            &w.last_good[..n],
            w.envelope[side].x(),
            budget,
        ) else {
            break;
        };
        // −sign·slope > 0: F_M moves the way this side wants (down for the minimum).
        improvement = improvement.max(-sign * step.slope * step.theta);
        if !solved || step.excess_at_end <= 0.0 {
            break;
        }
        certified = certified.min(-sign * step.slope + (budget - step.excess_at_end) / t);
        w.envelope_scale[side] =
            (t * (budget / step.excess_at_end).sqrt().clamp(0.1, 10.0)).min(t_ceiling);
        if certified_within_tolerance(certified, improvement) {
            break;
        }
    }
    (improvement, certified, solved)
}

/// Whether a bound that improves on the optimum's F_M by `improvement` is within tolerance of
/// the true extreme, whose improvement is at most `certified` (false for NaN or no
/// certificate, `certified` = ∞).
fn certified_within_tolerance(certified: f64, improvement: f64) -> bool {
    certified - improvement
        <= (ENVELOPE_RELATIVE_TOLERANCE * improvement).max(ENVELOPE_ABSOLUTE_TOLERANCE_N)
}

/// How far, relative to the row's magnitudes, a point on an envelope segment may break an
/// equality row (the moment balance).
const EQUALITY_TOLERANCE: f64 = 1e-7;

/// Where the segment from the optimum x* towards an envelope iterate y meets the cost budget.
struct BudgetStep {
    /// Fraction of the way from x* to y (may exceed 1 when the segment's extension stays
    /// feasible and within budget).
    theta: f64,
    /// dF_M/dθ along the segment, N.
    slope: f64,
    /// cost(y) − cost*: the excess at θ = 1.
    excess_at_end: f64,
}

/// The largest θ ≥ 0 for which x* + θ·(y − x*) is feasible for `p` and costs at most
/// cost* + `budget` (cost = `p`'s quadratic part and the EMG terms' linear part `cost_linear`;
/// the rest of `p`'s linear part is the envelope's tilt).
/// `None` when the data is not finite, or when y breaks an equality row (an iterate cut short
/// may not hold them yet, and an optimal one must, to the solver's tolerance): the segment is
/// then not feasible, and the bound must not come from it.
fn segment_to_budget(
    p: &QpProblem,
    cost_linear: &[f64],
    optimum: &[f64],
    y: &[f64],
    budget: f64,
) -> Option<BudgetStep> {
    let n = p.n();
    let (h, lower, upper) = (p.hessian_diag(), p.lower(), p.upper());
    let gradient = p.in_row(0);
    let (mut alpha, mut beta, mut slope) = (0.0, 0.0, 0.0);
    // Plain comparisons, not f64::min: this runs up to four times per leg and frame, and the
    // NaN-aware min made the loop's dependency chain its cost. A NaN d fails both tests and
    // is caught by the finiteness check below.
    let mut theta_max = f64::INFINITY;
    for i in 0..n {
        let d = y[i] - optimum[i];
        alpha += h[i] * d * d;
        beta += (h[i] * optimum[i] + cost_linear.get(i).copied().unwrap_or(0.0)) * d;
        slope += gradient[i] * d;
        let limit = if d < 0.0 {
            (lower[i] - optimum[i]) / d
        } else if d > 0.0 {
            (upper[i] - optimum[i]) / d
        } else {
            f64::INFINITY
        };
        // An infinite bound gives +∞; a bound x* sits on (or just past) gives ≤ 0.
        if limit < theta_max {
            theta_max = if limit > 0.0 { limit } else { 0.0 };
        }
    }
    let theta_max = equality_rows_limit(p, optimum, y, theta_max)?;
    let theta_max = inequality_rows_limit(p, optimum, y, theta_max);
    if !(alpha.is_finite() && beta.is_finite() && slope.is_finite()) {
        return None;
    }
    // cost* + θβ + ½θ²α = cost* + budget; β ≥ 0 at an optimum (d is a feasible direction).
    let beta = beta.max(0.0);
    let theta_budget = if alpha > 0.0 {
        (-beta + (beta * beta + 2.0 * alpha * budget).sqrt()) / alpha
    } else {
        0.0
    };
    Some(BudgetStep {
        theta: theta_budget.min(theta_max),
        slope,
        excess_at_end: beta + 0.5 * alpha,
    })
}

/// `theta_max` lowered to where the segment from `optimum` through `y` would break an
/// equality row's tolerance; `None` when `y` itself does not hold one.
#[inline]
fn equality_rows_limit(
    p: &QpProblem,
    optimum: &[f64],
    y: &[f64],
    mut theta_max: f64,
) -> Option<f64> {
    for j in 0..p.m_eq() {
        let (mut residual, mut scale) = (-p.b_eq()[j], 1.0 + p.b_eq()[j].abs());
        let mut rate = 0.0;
        for ((a, v), x) in p.eq_row(j).iter().zip(y).zip(optimum) {
            residual += a * v;
            scale += (a * v).abs();
            rate += a * (v - x);
        }
        let tolerance = EQUALITY_TOLERANCE * scale;
        // A NaN residual fails this too.
        let holds = residual.abs() <= tolerance;
        if !holds {
            return None;
        }
        // Both ends hold the row to the tolerance, but the segment is extended past y, and
        // its residual grows by `rate` per unit θ. When y differs from x* only by rounding,
        // d is noise and the extension's θ runs to 1e14: 18.6 N of F_M from a direction that
        // breaks the moment balance (a frame of the bundled trial did this).
        if rate != 0.0 {
            let limit = tolerance / rate.abs();
            if limit < theta_max {
                theta_max = limit;
            }
        }
    }
    Some(theta_max)
}

/// `theta_max` lowered to where the segment from `optimum` through `y` would leave an
/// inequality row (F ≥ 0).
#[inline]
fn inequality_rows_limit(p: &QpProblem, optimum: &[f64], y: &[f64], mut theta_max: f64) -> f64 {
    let n = p.n();
    for j in 0..p.m_in() {
        let row = p.in_row(j);
        let mut slack = -p.b_in()[j];
        let mut rate = 0.0;
        for i in 0..n {
            slack += row[i] * optimum[i];
            rate += row[i] * (y[i] - optimum[i]);
        }
        if rate < 0.0 {
            let limit = slack / -rate;
            if limit < theta_max {
                theta_max = if limit > 0.0 { limit } else { 0.0 };
            }
        }
    }
    theta_max
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn stance_load(kam_nm: f64) -> LegLoadInput {
        LegLoadInput {
            q_rad: [0.2, 0.05, 0.0, -0.3, 0.1],
            external_moments_nm: [-30.0, -25.0, 0.0, 20.0, 60.0],
            external_axial_n: 700.0,
            kam_nm,
            segment_lengths: SegmentLengths {
                thigh_length_m: 0.4,
                shank_length_m: 0.4,
            },
            emg: EmgActivations::default(),
            q_dot_rad_per_s: [0.0; 5],
        }
    }

    /// A load far from `stance_load`'s: the solvers must change working set to reach it.
    fn late_stance_load() -> LegLoadInput {
        LegLoadInput {
            q_rad: [-0.2, 0.0, 0.0, -0.6, -0.2],
            external_moments_nm: [25.0, -10.0, 0.0, -15.0, 90.0],
            ..stance_load(-10.0)
        }
    }

    fn setup() -> (StaticOptimisation, ContactGeometry) {
        let cfg = Config::default();
        let model = MuscleModel::embedded().unwrap();
        (
            StaticOptimisation::new(&cfg, model).unwrap(),
            ContactGeometry::from_config(&cfg.subject.knee),
        )
    }

    /// Static optimisation of the right leg with its medial gastrocnemius informed by EMG
    /// channel 0 at `weight`.
    fn emg_setup(weight: f64) -> (StaticOptimisation, ContactGeometry) {
        let mut cfg = Config::default();
        cfg.emg.weight = weight;
        cfg.emg.leg = Some(crate::config::LegName::Right);
        cfg.emg
            .muscles
            .insert("medgas".into(), vec!["med_gas".into()]);
        let model = MuscleModel::embedded().unwrap();
        (
            StaticOptimisation::new(&cfg, model).unwrap(),
            ContactGeometry::from_config(&cfg.subject.knee),
        )
    }

    fn med_gas(so: &StaticOptimisation) -> usize {
        let model = so.model();
        muscles_named(model, Leg::Right, "med_gas").next().unwrap()
    }

    #[test]
    fn strength_scales_its_muscles_columns_and_no_other() {
        let (mut plain, geometry) = setup();
        let mut cfg = Config::default();
        cfg.strength.insert("gastrocnemius".into(), 0.5);
        cfg.strength.insert("vas_lat_r".into(), 2.0);
        cfg.strength.insert("quadriceps".into(), 0.8);
        let mut scaled = StaticOptimisation::new(&cfg, MuscleModel::embedded().unwrap()).unwrap();
        let load = stance_load(-10.0);
        plain.fill_problem(Leg::Right, &load, &geometry);
        scaled.fill_problem(Leg::Right, &load, &geometry);
        let muscles = plain.model().muscles(Leg::Right);
        let (a, b) = (plain.problem(Leg::Right), scaled.problem(Leg::Right));
        for (i, m) in muscles.iter().enumerate() {
            // A name beats its group.
            let factor = match (m.name.as_str(), m.group) {
                ("vas_lat_r", _) => 2.0,
                (_, MuscleGroup::Quadriceps) => 0.8,
                (_, MuscleGroup::Gastrocnemius) => 0.5,
                _ => 1.0,
            };
            let rows = (0..plain.row_count).map(|k| (a.eq_row(k)[i], b.eq_row(k)[i]));
            let compartments = (0..2).map(|r| (a.in_row(r)[i], b.in_row(r)[i]));
            for (before, after) in rows.chain(compartments) {
                assert!(
                    (after - factor * before).abs() <= 1e-12 * before.abs(),
                    "{}: {before} → {after}, factor {factor}",
                    m.name
                );
            }
        }
    }

    #[test]
    fn emg_pulls_its_muscle_towards_the_estimate_and_without_one_the_solve_is_plain() {
        let (mut plain, geometry) = setup();
        let load = late_stance_load();
        let base = plain.solve_leg(Leg::Right, &load, &geometry, &mut || false);
        let i = med_gas(&plain);
        let a_plain = plain.activations(Leg::Right)[i];

        let (mut informed, _) = emg_setup(10.0);
        // No estimate yet: the same solve as without EMG, and no channel used.
        let none = informed.solve_leg(Leg::Right, &load, &geometry, &mut || false);
        assert_eq!(none.emg_channels_used, 0);
        assert_eq!(none.contact, base.contact);
        let mut emg = EmgActivations::default();
        emg.activation[0] = (a_plain + 0.3).min(1.0);
        emg.valid = 1;
        let with = informed.solve_leg(
            Leg::Right,
            &LegLoadInput { emg, ..load },
            &geometry,
            &mut || false,
        );
        assert_eq!(with.path, SolvePath::Warm);
        assert_eq!(with.emg_channels_used, 1);
        let a = informed.activations(Leg::Right)[i];
        assert!(
            a > a_plain + 0.1 && a <= emg.activation[0],
            "{a_plain} → {a} (target {})",
            emg.activation[0]
        );
        // The envelope still brackets the published medial force.
        let (lo, hi) = with.envelope_n;
        assert!(
            lo <= with.contact.medial_n && with.contact.medial_n <= hi,
            "{lo} {hi} {:?}",
            with.contact
        );
        // Weight 0 reads the EMG but informs nothing.
        let (mut off, _) = emg_setup(0.0);
        assert!(!off.emg_informs(Leg::Right));
        let zero = off.solve_leg(
            Leg::Right,
            &LegLoadInput { emg, ..load },
            &geometry,
            &mut || false,
        );
        assert_eq!(zero.contact, base.contact);
    }

    fn thelen_setup() -> (StaticOptimisation, ContactGeometry) {
        let mut cfg = Config::default();
        cfg.solver.muscle_physiology = MusclePhysiology::Thelen2003;
        let model = MuscleModel::embedded().unwrap();
        (
            StaticOptimisation::new(&cfg, model).unwrap(),
            ContactGeometry::from_config(&cfg.subject.knee),
        )
    }

    #[test]
    fn thelen2003_rows_follow_the_joint_velocities_and_a_new_q_dot_rebuilds_them() {
        let (mut so, geometry) = thelen_setup();
        let still = stance_load(20.0);
        let at_rest = so.solve_leg(Leg::Right, &still, &geometry, &mut || false);
        // The same pose, moving: q̇ is part of the rows' key, so the rows are rebuilt and
        // equal a fresh build's.
        let moving = LegLoadInput {
            q_dot_rad_per_s: [0.5, 0.0, 0.0, -3.0, 1.0],
            ..still
        };
        let warm = so.solve_leg(Leg::Right, &moving, &geometry, &mut || false);
        let (mut fresh, _) = thelen_setup();
        let reference = fresh.solve_leg(Leg::Right, &moving, &geometry, &mut || false);
        assert_eq!(so.problem(Leg::Right), fresh.problem(Leg::Right));
        assert!((warm.contact.medial_n - reference.contact.medial_n).abs() < 1e-6);
        assert_ne!(warm.contact, at_rest.contact);
        // The strengths are not F0: the rows differ from the ideal model's.
        let (mut ideal, _) = setup();
        ideal.solve_leg(Leg::Right, &still, &geometry, &mut || false);
        assert_ne!(
            ideal.problem(Leg::Right).eq_row(0),
            so.problem(Leg::Right).eq_row(0)
        );
        // The envelope brackets the published force.
        let (lo, hi) = warm.envelope_n;
        assert!(lo <= warm.contact.medial_n && warm.contact.medial_n <= hi);
    }

    #[test]
    fn passive_forces_are_known_loads_in_the_balance_rows_and_the_contact_force() {
        // Hip flexed with the knee straight stretches the hamstrings past optimal length.
        let load = LegLoadInput {
            q_rad: [1.1, 0.0, 0.0, 0.0, 0.0],
            ..stance_load(20.0)
        };
        let (mut so, geometry) = thelen_setup();
        let solution = so.solve_leg(Leg::Right, &load, &geometry, &mut || false);
        let w = &so.legs[Leg::Right.index()];
        assert!(w.passive.axial_n > 1.0, "{:?}", w.passive);
        for (k, &j) in DEFAULT_ROWS.iter().enumerate() {
            let want = -load.external_moments_nm[j] - w.passive.moments_nm[k];
            assert_eq!(w.problem.b_eq()[k], want);
        }
        // Published: F_tot = F_ext + Σ F·a·c + Σ F_pass·c.
        let (activated, _) = muscle_knee_load(w, MusclePhysiology::Thelen2003, &w.last_good);
        let total = load.external_axial_n + activated + w.passive.axial_n;
        assert!(
            (solution.contact.total_n - total).abs() < 1e-9 * total,
            "{solution:?}"
        );
        assert!((solution.muscle_axial_n - activated - w.passive.axial_n).abs() < 1e-9);
    }

    #[test]
    fn a_frame_with_the_same_pose_reuses_the_rows_and_matches_a_fresh_build() {
        // The second frame has the same joint angles (the mocap has not updated) but a new
        // load: only the right-hand sides may change, and the answer must be the one a
        // problem built from scratch gives.
        let (mut warm, geometry) = setup();
        let first = warm.solve_leg(Leg::Right, &stance_load(20.0), &geometry, &mut || false);
        let second = warm.solve_leg(Leg::Right, &stance_load(35.0), &geometry, &mut || false);
        let (mut fresh, _) = setup();
        let reference = fresh.solve_leg(Leg::Right, &stance_load(35.0), &geometry, &mut || false);
        assert_eq!(second.path, SolvePath::Warm);
        assert!(
            (second.contact.medial_n - reference.contact.medial_n).abs() < 1e-6,
            "{} vs {}",
            second.contact.medial_n,
            reference.contact.medial_n
        );
        assert!((second.muscle_axial_n - reference.muscle_axial_n).abs() < 1e-6);
        // A larger KAM moves load medially.
        assert!(second.contact.medial_n > first.contact.medial_n);
        assert_eq!(warm.problem(Leg::Right), fresh.problem(Leg::Right));
    }

    #[test]
    fn onset_warm_start_restores_the_working_set_of_the_last_loading() {
        let (mut so, geometry) = setup();
        let load = stance_load(20.0);
        so.solve_leg(Leg::Left, &load, &geometry, &mut || false);
        let at_onset = so.legs[Leg::Left.index()].solver.working_set();
        // Late stance: a very different load moves the working set.
        let late = late_stance_load();
        so.solve_leg(Leg::Left, &late, &geometry, &mut || false);
        assert_ne!(so.legs[Leg::Left.index()].solver.working_set(), at_onset);
        // Swing, then the next heel strike at the same phase: no working-set change needed.
        so.leg_unloaded(Leg::Left);
        let again = so.solve_leg(Leg::Left, &load, &geometry, &mut || false);
        assert_eq!(again.path, SolvePath::Warm);
        assert_eq!(again.iterations, 0);
    }

    #[test]
    fn the_fallback_chain_runs_warm_cold_clarabel_then_holds() {
        let (mut so, geometry) = setup();
        let load = stance_load(20.0);
        // Nothing solved yet and no budget at all: every solver is stopped, nothing to hold.
        let failed = so.solve_leg(Leg::Right, &load, &geometry, &mut || true);
        assert_eq!(failed.path, SolvePath::Failed);
        assert_eq!(failed.path.code(), flags::SOLVER_FAILED);
        // The budget runs out during the warm and the cold solve (one poll each), then is
        // back: Clarabel solves it.
        let mut polls = 0;
        let mut budget = || {
            polls += 1;
            polls <= 2
        };
        let clarabel = so.solve_leg(Leg::Right, &load, &geometry, &mut budget);
        assert_eq!(clarabel.path, SolvePath::Clarabel);
        let (mut fresh, _) = setup();
        let exact = fresh.solve_leg(Leg::Right, &load, &geometry, &mut || false);
        assert!(
            (clarabel.contact.medial_n - exact.contact.medial_n).abs() < 1e-3,
            "{} vs {}",
            clarabel.contact.medial_n,
            exact.contact.medial_n
        );
        // A later frame that needs working-set changes, with no budget: the last good
        // solution is held.
        let late = late_stance_load();
        let held = so.solve_leg(Leg::Right, &late, &geometry, &mut || true);
        assert_eq!(held.path, SolvePath::Held);
        assert_eq!(held.path.code(), flags::SOLVER_HELD);
        // The held activations, through this frame's muscles and load.
        assert!(held.contact.medial_n.is_finite() && held.envelope_approximate);
    }

    #[test]
    fn a_reserve_carries_its_quadratic_share_and_exceeds_its_strength_only_past_the_muscles() {
        let (mut so, geometry) = setup();
        let strength = Config::default().solver.reserve_strength_nm;
        // A walking load: each balanced coordinate's reserve carries R²·λ/2 (the optimality
        // condition of its cost ρ², docs/static-optimisation.md), never zero, and none comes
        // near its own strength.
        let load = stance_load(20.0);
        let walking = so.solve_leg(Leg::Right, &load, &geometry, &mut || false);
        let lambda = so.legs[Leg::Right.index()].solver.equality_multipliers();
        for (k, &j) in DEFAULT_ROWS.iter().enumerate() {
            let share = strength * strength * lambda[k] / 2.0;
            let carried = walking.reserve_moments_nm[j];
            assert!(carried.abs() > 1e-6, "coordinate {j}: {carried}");
            assert!(
                (carried.abs() - share.abs()).abs() < 1e-9 * (1.0 + share.abs()),
                "coordinate {j}: carried {carried}, R²λ/2 = {share}"
            );
        }
        assert_eq!(
            walking.reserve_moments_nm[2], 0.0,
            "hip rotation is not balanced"
        );
        let sum: f64 = walking.reserve_moments_nm.iter().map(|r| r.abs()).sum();
        assert!((walking.reserve_moment_nm - sum).abs() < 1e-12);
        assert!(
            walking.reserve_activation_peak < 0.2,
            "{}",
            walking.reserve_activation_peak
        );
        // A knee extension moment far beyond what the muscles can give at this pose: the
        // reserve carries the excess, far above its strength.
        let mut muscles = LegMuscles::default();
        so.model().evaluate(
            Leg::Right,
            &load.q_rad,
            QuadricepsLine::PerMuscle,
            &Scaling::NONE,
            &mut muscles,
        );
        let extensors: f64 = muscles
            .as_slice()
            .iter()
            .map(|s| (s.max_isometric_force_n * s.moment_arms_m[KNEE]).max(0.0))
            .sum();
        let mut heavy = load;
        heavy.external_moments_nm[KNEE] = -1000.0;
        let beyond = so.solve_leg(Leg::Right, &heavy, &geometry, &mut || false);
        assert!(extensors < 500.0, "{extensors}");
        assert!(
            beyond.reserve_moments_nm[KNEE] >= 1000.0 - extensors - 1e-6,
            "reserve {} for 1000 N·m against {extensors:.0} N·m of extensors",
            beyond.reserve_moments_nm[KNEE]
        );
        assert!(beyond.reserve_activation_peak > 1.0);
    }

    #[test]
    fn a_segment_of_rounding_noise_is_not_extended_past_the_moment_balance() {
        // min ½(x₀² + x₁²) s.t. x₀ + x₁ = 1, F_M = x₀ ≥ 0: x* = (½, ½). An envelope iterate
        // that is x* plus rounding noise off the equality row must not be extended to the
        // budget: in exact arithmetic that extension breaks x₀ + x₁ = 1.
        let mut p = QpProblem::new(2, 1, 1).unwrap();
        p.hessian_diag_mut().copy_from_slice(&[1.0, 1.0]);
        p.eq_row_mut(0).copy_from_slice(&[1.0, 1.0]);
        p.b_eq_mut()[0] = 1.0;
        p.in_row_mut(0).copy_from_slice(&[1.0, 0.0]);
        p.set_bounds(0, 0.0, 1.0);
        p.set_bounds(1, 0.0, 1.0);
        p.precompute();
        let optimum = [0.5, 0.5];
        let noise = [0.5 + f64::EPSILON, 0.5];
        let step = segment_to_budget(&p, &[], &optimum, &noise, 0.01).unwrap();
        let moved = (step.slope * step.theta).abs();
        assert!(moved < 1e-6, "F_M moved {moved} along a noise direction");
        // A real direction along the row is still extended to the budget.
        let along = [0.6, 0.4];
        let step = segment_to_budget(&p, &[], &optimum, &along, 0.01).unwrap();
        // cost(θ) = ¼ + 0.01·θ², so θ = 1 at the budget: F_M = 0.6.
        assert!((step.theta - 1.0).abs() < 1e-9, "θ = {}", step.theta);
    }
}
