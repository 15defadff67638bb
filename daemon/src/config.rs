//! genud's configuration: the TOML schema, every default, and validation (docs/configuration.md).
//!
//! Owns parsing and checking only. Every field has a default, so an empty file (or none)
//! is a valid configuration. Unknown keys and out-of-range values are errors that name the
//! key and the line of the file, and they happen before any port opens.
//! Fields are read once at start-up; nothing here changes while genud runs.

use std::path::Path;

use serde::Deserialize;

use genu_schemas::Leg;

use crate::muscles::{IliotibialBand, ModelError, MuscleModel, QuadricepsLine};
use crate::source_error::SourceError;

/// What a configuration file is called in a read error.
pub const CONFIG_FILE: &str = "config file";

/// Why a configuration was rejected.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read, or its TOML syntax, a key or a type is wrong (toml's
    /// message names the key and line).
    #[error(transparent)]
    Source(#[from] SourceError),
    /// A value is out of range or inconsistent.
    #[error("{origin}:{line}: invalid value for `{key}`: {message}")]
    Invalid {
        /// The file, or `<config>`.
        origin: String,
        /// Line of the key in the file; 0 when the key was not written (a default).
        line: usize,
        /// Dotted key path, e.g. `signals.grf_cutoff_hz`.
        key: String,
        /// What is wrong and what is allowed.
        message: String,
    },
}

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// `[subject]`: who walks.
    pub subject: SubjectConfig,
    /// `[signals]`: conditioning, thresholds and staleness.
    pub signals: SignalsConfig,
    /// `[plates]`: plate-to-leg mapping and plate surfaces.
    pub plates: PlatesConfig,
    /// `[solver]`: latency budget, reserves, balanced coordinates.
    pub solver: SolverConfig,
    /// `[weights]`: static-optimisation weights by muscle name (`semimem_r`) or group
    /// (`hamstrings`); a name beats its group. Defaults (Lerner 2015): gastrocnemius 1.5,
    /// hamstrings 2, every other muscle 1.
    pub weights: std::collections::BTreeMap<String, f64>,
    /// `[strength]`: multipliers of each muscle's maximal isometric force F0 by muscle name or
    /// group, a name beating its group; default 1. What a musculoskeletal model's strength
    /// scaling does (e.g. knee muscles at 0.6, Modenese 2021's Grand Challenge model): the
    /// muscle's active and passive force both scale, so at full activation it carries the
    /// factor × F0 (docs/static-optimisation.md, "Strength").
    pub strength: std::collections::BTreeMap<String, f64>,
    /// `[ipc]`: domain prefix and wait strategy.
    pub ipc: IpcConfig,
    /// `[estimators]`: presets of the alternative estimators.
    pub estimators: EstimatorsConfig,
    /// `[realtime]`: optional CPU pinning, SCHED_FIFO and memory locking.
    pub realtime: RealtimeConfig,
    /// `[emg]`: EMG-informed static optimisation (off while no channel is mapped).
    pub emg: EmgConfig,
}

/// `[emg]`: which EMG channels inform which muscles, and how they are processed
/// (docs/static-optimisation.md, "EMG-informed").
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EmgConfig {
    /// W_e, the weight of Σ (aᵢ − eᵢ)² over the mapped muscles beside the activations' own
    /// cost (Lerner 2015's weights, 1–2). 0: the EMG is processed but informs nothing.
    /// Default 1.
    pub weight: f64,
    /// The leg the electrodes are on.
    pub leg: Option<LegName>,
    /// Channel label → the muscles it informs: gait2392 names without the `_r`/`_l` suffix
    /// (`glut_med1`) or muscle groups (`gluteus_medius`).
    pub muscles: std::collections::BTreeMap<String, Vec<String>>,
    /// Channel label → the envelope value (V) of full activation, e.g. an MVC trial's peak.
    /// A channel without one is normalised to its peak over the session.
    pub maximum_v: std::collections::BTreeMap<String, f64>,
    /// EMG sample rate, Hz; 0 takes the plates' rate (EMG on the plates' analog clock).
    pub rate_hz: f64,
    /// Band-pass, Hz. Defaults 20 and 450.
    pub high_pass_hz: f64,
    /// Band-pass upper corner, Hz.
    pub low_pass_hz: f64,
    /// The linear envelope's low-pass, Hz. Default 6 (Lloyd & Besier 2003).
    pub envelope_hz: f64,
    /// An estimate older than this is not used, ms. Default 50.
    pub max_age_ms: f64,
}

impl Default for EmgConfig {
    fn default() -> Self {
        EmgConfig {
            weight: 1.0,
            leg: None,
            muscles: std::collections::BTreeMap::new(),
            maximum_v: std::collections::BTreeMap::new(),
            rate_hz: 0.0,
            high_pass_hz: 20.0,
            low_pass_hz: 450.0,
            envelope_hz: 6.0,
            max_age_ms: 50.0,
        }
    }
}

impl EmgConfig {
    /// Whether EMG is read and processed: some channel is mapped. It informs the solve only
    /// with a positive weight.
    pub fn enabled(&self) -> bool {
        !self.muscles.is_empty()
    }

    /// The channels in the order genu numbers them (`EmgSample` index k is the k-th).
    pub fn channel_labels(&self) -> impl Iterator<Item = &str> {
        self.muscles.keys().map(String::as_str)
    }

    /// The first (channel, name) of `[emg.muscles]` that names no muscle or group of
    /// `model` on the electrodes' leg.
    pub fn unknown_muscle(&self, model: &MuscleModel) -> Option<(String, String)> {
        let leg = self.leg?;
        self.muscles.iter().find_map(|(label, names)| {
            names
                .iter()
                .find(|n| {
                    crate::muscles::muscles_named(model, leg.into(), n)
                        .next()
                        .is_none()
                })
                .map(|n| (label.clone(), n.clone()))
        })
    }

    fn validate(&self, bad: &dyn Fn(&str, String) -> ConfigError) -> Result<(), ConfigError> {
        if !(self.weight.is_finite() && (0.0..=100.0).contains(&self.weight)) {
            return Err(bad(
                "emg.weight",
                format!("must be 0–100, got {}", self.weight),
            ));
        }
        if self.muscles.len() > genu_schemas::MAX_EMG_CHANNELS {
            let max = genu_schemas::MAX_EMG_CHANNELS;
            return Err(bad(
                "emg.muscles",
                format!("at most {max} channels, got {}", self.muscles.len()),
            ));
        }
        if !self.muscles.is_empty() && self.leg.is_none() {
            return Err(bad(
                "emg.leg",
                "name the leg the electrodes are on: \"right\" or \"left\"".into(),
            ));
        }
        for (label, v) in &self.maximum_v {
            if !self.muscles.contains_key(label) {
                return Err(bad(
                    &format!("emg.maximum_v.{label}"),
                    "no such channel in [emg.muscles]".into(),
                ));
            }
            if !(v.is_finite() && *v > 0.0) {
                return Err(bad(
                    &format!("emg.maximum_v.{label}"),
                    format!("must be > 0, got {v}"),
                ));
            }
        }
        for (key, v) in [
            ("emg.high_pass_hz", self.high_pass_hz),
            ("emg.low_pass_hz", self.low_pass_hz),
            ("emg.envelope_hz", self.envelope_hz),
            ("emg.max_age_ms", self.max_age_ms),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(key, format!("must be > 0, got {v}")));
            }
        }
        if !(self.rate_hz.is_finite() && self.rate_hz >= 0.0) {
            return Err(bad(
                "emg.rate_hz",
                format!("must be ≥ 0, got {}", self.rate_hz),
            ));
        }
        if self.high_pass_hz >= self.low_pass_hz {
            return Err(bad(
                "emg.high_pass_hz",
                format!("must be below emg.low_pass_hz ({})", self.low_pass_hz),
            ));
        }
        Ok(())
    }
}

/// `[subject]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SubjectConfig {
    /// Body mass, kg. Default 75. Used for %BW reports and the Lundberg ml_ratio.
    pub mass_kg: f64,
    /// Body height, m. Default 1.75. Used for %BW·Ht.
    pub height_m: f64,
    /// Legs to compute. Default both.
    pub legs: Vec<LegName>,
    /// Muscle model file (`genu-muscle-model/2` or `/1` JSON, as `models/export_gait2392.py` writes),
    /// relative to the config file. Default: the embedded gait2392 model.
    pub model: Option<String>,
    /// How the quadriceps pass the knee: `per_muscle` (default: each keeps its own gait2392
    /// path) or `patellar_tendon` (all four share their F0-weighted mean line).
    pub quadriceps_line: QuadricepsLine,
    /// What crosses the knee along the iliotibial band: `tfl` (default: the tensor fasciae
    /// latae alone, as gait2392 has it) or `tfl_and_upper_gluteus_maximus` (gait2392's two
    /// upper gluteus maximus bundles also end on the tibia along the band;
    /// docs/static-optimisation.md, "Iliotibial band").
    pub iliotibial_band: IliotibialBand,
    /// Scale moment arms and knee offsets to the subject: `off` (default), `config` (use
    /// `thigh_length_m` and `shank_length_m`) or `kinematics` (the frame's joint-centre
    /// distances).
    pub muscle_scaling: MuscleScalingSource,
    /// Subject's hip-to-knee-centre length, m, for `muscle_scaling = "config"`.
    pub thigh_length_m: Option<f64>,
    /// Subject's knee-to-ankle-centre length, m, for `muscle_scaling = "config"`.
    pub shank_length_m: Option<f64>,
    /// `[subject.knee]`: contact-point geometry.
    pub knee: KneeConfig,
}

/// Where the segment lengths for muscle scaling come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum MuscleScalingSource {
    /// The generic model as exported (default).
    #[default]
    Off,
    /// `[subject] thigh_length_m` and `shank_length_m`.
    Config,
    /// Hip–knee and knee–ankle distances of each frame's kinematics.
    Kinematics,
}

impl Default for SubjectConfig {
    fn default() -> Self {
        SubjectConfig {
            mass_kg: 75.0,
            height_m: 1.75,
            legs: vec![LegName::Right, LegName::Left],
            model: None,
            quadriceps_line: QuadricepsLine::PerMuscle,
            iliotibial_band: IliotibialBand::Tfl,
            muscle_scaling: MuscleScalingSource::Off,
            thigh_length_m: None,
            shank_length_m: None,
            knee: KneeConfig::default(),
        }
    }
}

/// A leg as written in TOML.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LegName {
    /// `"right"`.
    Right,
    /// `"left"`.
    Left,
}

impl From<LegName> for Leg {
    fn from(l: LegName) -> Leg {
        match l {
            LegName::Right => Leg::Right,
            LegName::Left => Leg::Left,
        }
    }
}

/// `[subject.knee]`: the point-contact geometry (docs/conventions.md).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KneeConfig {
    /// Medial contact point distance from the knee centre, mm. Default 20 (Winby 2009).
    pub medial_offset_mm: f64,
    /// Lateral contact point distance from the knee centre, mm. Default 20.
    pub lateral_offset_mm: f64,
    /// Rotation of the plateau normal about the shank x axis, degrees, varus positive
    /// (Lerner 2015's θ₂). Default 0: mocap joint centres already carry the alignment.
    pub plateau_tilt_deg: f64,
}

impl Default for KneeConfig {
    fn default() -> Self {
        KneeConfig {
            medial_offset_mm: 20.0,
            lateral_offset_mm: 20.0,
            plateau_tilt_deg: 0.0,
        }
    }
}

/// `[signals]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SignalsConfig {
    /// Butterworth cutoff for GRF, COP and free moment, Hz; 0 = no filter. Default 30.
    pub grf_cutoff_hz: f64,
    /// Butterworth cutoff for segment poses, Hz; 0 = no filter. Default 35: the force path's
    /// bandwidth, so a pose lags no more than the force it is paired with, and its step
    /// reaches half way at the first 100 Hz sample (docs/performance.md, "Feedback delay").
    pub kinematics_cutoff_hz: f64,
    /// Plate sample rate, Hz. Default 0 = estimate from the timestamps.
    pub plate_rate_hz: f64,
    /// Kinematics sample rate, Hz. Default 0 = estimate from the timestamps.
    pub kinematics_rate_hz: f64,
    /// Vertical force below which a plate counts as unloaded (force zeroed, COP held), N. Default 20.
    pub stance_threshold_n: f64,
    /// Stance starts at `stance_threshold_n + stance_hysteresis_n` and ends below
    /// `stance_threshold_n`, N. Default 10.
    pub stance_hysteresis_n: f64,
    /// Stances shorter than this are flagged `step_short`, ms. Default 150.
    pub min_stance_ms: f64,
    /// Kinematics older than this make a frame `stale`, ms. Default 50.
    pub kinematics_max_age_ms: f64,
    /// Live only: how long genud holds a plate frame whose pose is due but has not arrived
    /// (poses that come through a tracker or a network bridge arrive after the plates of the
    /// same instant), so that live pairs them as offline does, ms. 0 never waits. Default 2.
    pub kinematics_wait_ms: f64,
    /// Interpolate kinematics to the plate time instead of taking the newest sample at or
    /// before it. Costs one kinematics period of delay. Default false.
    pub interpolate_kinematics: bool,
    /// |F| above this is implausible and flagged `force_range`, N. Default 10000.
    pub max_force_n: f64,
    /// A seq jump of more than this many frames leaves a stream's course (an outlier, or a
    /// restart when the stream carries on from it), frames. Default 100.
    pub max_seq_gap: u64,
    /// A forward time step longer than this leaves a stream's course, ms. Default 200.
    pub max_time_jump_ms: f64,
    /// A segment origin further than this from the lab origin along any axis is implausible,
    /// m. Default 30.
    pub max_lab_extent_m: f64,
    /// Neighbouring segment origins (pelvis–thigh, thigh–shank, shank–foot) further apart than
    /// this are implausible, m. Default 1.
    pub max_joint_gap_m: f64,
}

impl Default for SignalsConfig {
    fn default() -> Self {
        SignalsConfig {
            grf_cutoff_hz: 30.0,
            kinematics_cutoff_hz: 35.0,
            plate_rate_hz: 0.0,
            kinematics_rate_hz: 0.0,
            stance_threshold_n: 20.0,
            stance_hysteresis_n: 10.0,
            min_stance_ms: 150.0,
            kinematics_max_age_ms: 50.0,
            kinematics_wait_ms: 2.0,
            interpolate_kinematics: false,
            max_force_n: 10_000.0,
            max_seq_gap: 100,
            max_time_jump_ms: 200.0,
            max_lab_extent_m: 30.0,
            max_joint_gap_m: 1.0,
        }
    }
}

/// `[plates]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct PlatesConfig {
    /// `"auto"` (default: each loading goes to the nearest foot and stays with it until the
    /// plate unloads) or a list with one entry per plate: `"right"`, `"left"` or `"none"`.
    pub mapping: PlateMapping,
    /// Optional plate surfaces, one per plate, for the COP-outside-plate check. Without
    /// them the check is off.
    pub surfaces: Vec<PlateSurface>,
    /// Tolerance around a surface before a COP counts as outside, m. Default 0.02.
    pub cop_margin_m: Option<f64>,
    /// Without surfaces: a loaded COP further than this from every known foot counts as
    /// outside, m. Default 0.6 (a plate's size).
    pub cop_foot_max_m: Option<f64>,
}

impl PlatesConfig {
    /// The COP-to-foot limit in force.
    pub fn cop_foot_max_m(&self) -> f64 {
        self.cop_foot_max_m.unwrap_or(0.6)
    }

    /// How many plates the configuration knows of: the fixed mapping's entries, else the
    /// surfaces, else every plate a frame can hold. A frame declaring more is flagged.
    pub fn configured_count(&self) -> usize {
        let count = match &self.mapping {
            PlateMapping::Fixed(list) => list.len(),
            PlateMapping::Auto if !self.surfaces.is_empty() => self.surfaces.len(),
            PlateMapping::Auto => genu_schemas::MAX_PLATES,
        };
        count.min(genu_schemas::MAX_PLATES)
    }
}

/// Plate-to-leg mapping.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(untagged)]
pub enum PlateMapping {
    /// `"auto"`.
    #[default]
    #[serde(deserialize_with = "deserialize_auto")]
    Auto,
    /// One entry per plate.
    Fixed(Vec<PlateTarget>),
}

fn deserialize_auto<'de, D: serde::Deserializer<'de>>(d: D) -> Result<(), D::Error> {
    let s = String::deserialize(d)?;
    if s == "auto" {
        Ok(())
    } else {
        Err(serde::de::Error::custom(format!(
            "expected \"auto\" or a list of \"right\"/\"left\"/\"none\", found {s:?}"
        )))
    }
}

/// Where a plate's load goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlateTarget {
    /// The right foot.
    Right,
    /// The left foot.
    Left,
    /// Ignored.
    None,
}

/// A plate's top surface as a convex polygon in the lab XY plane.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlateSurface {
    /// Corners `[x, y]` in m, in order around the plate (either direction).
    pub corners_m: Vec<[f64; 2]>,
}

/// What to do when `thelen2003` is asked of a model without physiology.
pub const NO_PHYSIOLOGY_FIX: &str = "\"thelen2003\" needs each muscle's Thelen 2003 parameters and \
    musculotendon length, which a genu-muscle-model/1 file lacks: re-export the model with \
    models/export_gait2392.py (genu-muscle-model/2), drop [subject] model for the embedded one, \
    or set muscle_physiology = \"ideal\"";

/// `[solver]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverConfig {
    /// Per-frame budget from receive to publish, µs; a frame over it counts as a deadline
    /// miss, and a solve still running at it gets as much again of the hot thread's own CPU
    /// time (it may have been preempted), then stops and falls back. Default 100.
    pub budget_us: f64,
    /// Strength Rⱼ of each coordinate's reserve actuator, N·m per unit activation. Small, so
    /// reserves carry only what muscles cannot. Default 5.
    pub reserve_strength_nm: f64,
    /// Balance hip rotation too (docs/static-optimisation.md's optional row). Default false.
    pub balance_hip_rotation: bool,
    /// Each muscle's strength in the QP: `ideal` (F0, the default) or `thelen2003` (F0·fL·fV·cos α
    /// at the frame's length and lengthening speed, plus its passive force as a known force;
    /// docs/static-optimisation.md). `thelen2003` needs a `genu-muscle-model/2` file. Fixed at
    /// start-up.
    pub muscle_physiology: MusclePhysiology,
}

/// `[solver] muscle_physiology`: how a muscle's activation becomes force in static optimisation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum MusclePhysiology {
    /// F = F0·a: an ideal force generator (the default; what genu did before the option).
    #[default]
    Ideal,
    /// F = F0·fL·fV·cos α·a + F0·fPE·cos α, rigid tendon (Thelen 2003, J Biomech Eng 125:70–77),
    /// as OpenSim's static optimisation does with `use_muscle_physiology`.
    Thelen2003,
}

impl Default for SolverConfig {
    fn default() -> Self {
        SolverConfig {
            budget_us: 100.0,
            reserve_strength_nm: 5.0,
            balance_hip_rotation: false,
            muscle_physiology: MusclePhysiology::Ideal,
        }
    }
}

/// Wait strategy of the hot thread (README, Services).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum WaitStrategy {
    /// Sleep on an iceoryx2 event until a plate frame arrives (default; ~2 % CPU).
    #[default]
    Event,
    /// Busy-poll; lowest latency, one core.
    Spin,
    /// Spin for `hybrid_spin_us` after each frame, then sleep on the event.
    Hybrid,
}

impl WaitStrategy {
    /// The wire code in `DaemonStatus::wait_strategy`.
    pub fn code(self) -> u32 {
        match self {
            WaitStrategy::Event => 0,
            WaitStrategy::Spin => 1,
            WaitStrategy::Hybrid => 2,
        }
    }
}

/// `[ipc]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IpcConfig {
    /// Domain prefix. Default `genu`.
    pub prefix: String,
    /// Wait strategy. Default `event`.
    pub wait: WaitStrategy,
    /// Spin time before sleeping, for `hybrid`, µs. Default 200.
    pub hybrid_spin_us: u64,
    /// genud's queue depth on `force_plates` (≤ the service maximum, 1024). Default 1024.
    pub plate_buffer: usize,
    /// Dead-node cleanup period, s. Default 2.
    pub cleanup_period_s: f64,
}

impl Default for IpcConfig {
    fn default() -> Self {
        IpcConfig {
            prefix: genu_schemas::services::DEFAULT_PREFIX.to_string(),
            wait: WaitStrategy::Event,
            hybrid_spin_us: 200,
            plate_buffer: 1024,
            cleanup_period_s: 2.0,
        }
    }
}

/// Lundberg 2013's ml_ratio presets (c, k).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum MlRatioPreset {
    /// Blinded prediction: c = 0.175, k = 0.5 (default).
    #[default]
    Blinded,
    /// Fitted to normal gait: c = 0.4576, k = 0.6272.
    Normal,
    /// Fitted to medial-thrust gait: c = 0.2293, k = 0.5992.
    MedialThrust,
}

/// `[estimators]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorsConfig {
    /// Preset for `ml_ratio`. Default `blinded`.
    pub ml_ratio_preset: MlRatioPreset,
    /// Medial share for `constant_split`. Default 0.55 (Zhao 2007).
    pub constant_split_medial: f64,
    /// The envelope spans activations whose cost is within (1 + ε) of the optimum.
    /// Default 0.05.
    pub envelope_epsilon: f64,
}

impl Default for EstimatorsConfig {
    fn default() -> Self {
        EstimatorsConfig {
            ml_ratio_preset: MlRatioPreset::Blinded,
            constant_split_medial: 0.55,
            envelope_epsilon: 0.05,
        }
    }
}

/// `[realtime]`: each item is optional; when the OS refuses, genud warns and carries on.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeConfig {
    /// Pin the hot thread to this CPU. Default: not pinned.
    pub cpu: Option<usize>,
    /// Run the hot thread under SCHED_FIFO at this priority (1–99). Default: normal scheduling.
    pub sched_fifo_priority: Option<i32>,
    /// `mlockall` the process so page faults cannot stall the hot loop. Default false.
    pub lock_memory: bool,
}

/// `v` is finite, > 0 and ≤ `max`, else `key`'s error.
fn positive(
    bad: &dyn Fn(&str, String) -> ConfigError,
    key: &str,
    v: f64,
    max: f64,
) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 && v <= max {
        Ok(())
    } else {
        Err(bad(key, format!("must be > 0 and ≤ {max}, got {v}")))
    }
}

impl Config {
    /// Parses and validates a TOML string. `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Config, ConfigError> {
        let cfg: Config = toml::from_str(text)
            .map_err(|e| SourceError::parse(origin, toml_error_line(text, &e)))?;
        cfg.validate(text, origin)?;
        Ok(cfg)
    }

    /// Reads, parses and validates a TOML file.
    pub fn from_file(path: &Path) -> Result<Config, ConfigError> {
        let text = SourceError::read_to_string(path, CONFIG_FILE)?;
        Config::from_toml(&text, &path.display().to_string())
    }

    /// Checks ranges and consistency. `text` is the source, to find the line of a bad key.
    /// Sections are checked in file order; the first bad key is the error.
    pub fn validate(&self, text: &str, origin: &str) -> Result<(), ConfigError> {
        let bad = |key: &str, message: String| ConfigError::Invalid {
            origin: origin.to_string(),
            line: line_of_key(text, key),
            key: key.to_string(),
            message,
        };
        self.check_subject(&bad)?;
        self.check_signals(&bad)?;
        self.check_plates(&bad)?;
        self.check_solver(&bad)?;
        self.check_ipc(&bad)?;
        self.emg.validate(&bad)
    }

    /// `[subject]`: mass, height, legs, the knee and the segment lengths.
    fn check_subject(&self, bad: &dyn Fn(&str, String) -> ConfigError) -> Result<(), ConfigError> {
        let positive = |key: &str, v: f64, max: f64| positive(bad, key, v, max);
        let s = &self.subject;
        positive("subject.mass_kg", s.mass_kg, 500.0)?;
        positive("subject.height_m", s.height_m, 3.0)?;
        if s.legs.is_empty() {
            return Err(bad("subject.legs", "must name at least one leg".into()));
        }
        positive(
            "subject.knee.medial_offset_mm",
            s.knee.medial_offset_mm,
            60.0,
        )?;
        positive(
            "subject.knee.lateral_offset_mm",
            s.knee.lateral_offset_mm,
            60.0,
        )?;
        for (key, v) in [
            ("subject.thigh_length_m", s.thigh_length_m),
            ("subject.shank_length_m", s.shank_length_m),
        ] {
            match v {
                Some(v) if !(v.is_finite() && (0.15..=0.8).contains(&v)) => {
                    return Err(bad(key, format!("must be 0.15–0.8 m, got {v}")));
                }
                None if s.muscle_scaling == MuscleScalingSource::Config => {
                    return Err(bad(
                        key,
                        "is needed when muscle_scaling = \"config\"".into(),
                    ));
                }
                _ => {}
            }
        }
        if !(s.knee.plateau_tilt_deg.is_finite() && s.knee.plateau_tilt_deg.abs() <= 20.0) {
            return Err(bad(
                "subject.knee.plateau_tilt_deg",
                format!("must be within ±20°, got {}", s.knee.plateau_tilt_deg),
            ));
        }
        Ok(())
    }

    /// `[signals]`: filters, rates, stance detection and the plausibility limits.
    fn check_signals(&self, bad: &dyn Fn(&str, String) -> ConfigError) -> Result<(), ConfigError> {
        let positive = |key: &str, v: f64, max: f64| positive(bad, key, v, max);
        let g = &self.signals;
        for (key, cutoff, max) in [
            ("signals.grf_cutoff_hz", g.grf_cutoff_hz, 500.0),
            (
                "signals.kinematics_cutoff_hz",
                g.kinematics_cutoff_hz,
                100.0,
            ),
        ] {
            if !(cutoff.is_finite() && (0.0..=max).contains(&cutoff)) {
                return Err(bad(
                    key,
                    format!("must be 0 (no filter) or > 0 and ≤ {max} Hz, got {cutoff}"),
                ));
            }
        }
        for (key, rate) in [
            ("signals.plate_rate_hz", g.plate_rate_hz),
            ("signals.kinematics_rate_hz", g.kinematics_rate_hz),
        ] {
            if !(rate == 0.0 || (rate.is_finite() && (10.0..=100_000.0).contains(&rate))) {
                return Err(bad(
                    key,
                    format!("must be 0 (estimate) or 10–100000 Hz, got {rate}"),
                ));
            }
        }
        positive("signals.stance_threshold_n", g.stance_threshold_n, 1000.0)?;
        if !(g.stance_hysteresis_n.is_finite() && (0.0..=500.0).contains(&g.stance_hysteresis_n)) {
            return Err(bad(
                "signals.stance_hysteresis_n",
                format!("must be 0–500 N, got {}", g.stance_hysteresis_n),
            ));
        }
        positive("signals.min_stance_ms", g.min_stance_ms, 5000.0)?;
        positive(
            "signals.kinematics_max_age_ms",
            g.kinematics_max_age_ms,
            10_000.0,
        )?;
        if !(g.kinematics_wait_ms.is_finite() && (0.0..=100.0).contains(&g.kinematics_wait_ms)) {
            return Err(bad(
                "signals.kinematics_wait_ms",
                format!("must be 0–100 ms, got {}", g.kinematics_wait_ms),
            ));
        }
        positive("signals.max_force_n", g.max_force_n, 1e6)?;
        if !(1..=1_000_000).contains(&g.max_seq_gap) {
            return Err(bad(
                "signals.max_seq_gap",
                format!("must be 1–1000000 frames, got {}", g.max_seq_gap),
            ));
        }
        positive("signals.max_time_jump_ms", g.max_time_jump_ms, 60_000.0)?;
        positive("signals.max_lab_extent_m", g.max_lab_extent_m, 1e4)?;
        positive("signals.max_joint_gap_m", g.max_joint_gap_m, 10.0)?;
        Ok(())
    }

    /// `[plates]`: the mapping, the surfaces and the COP limits.
    fn check_plates(&self, bad: &dyn Fn(&str, String) -> ConfigError) -> Result<(), ConfigError> {
        let positive = |key: &str, v: f64, max: f64| positive(bad, key, v, max);
        if let PlateMapping::Fixed(list) = &self.plates.mapping
            && (list.is_empty() || list.len() > genu_schemas::MAX_PLATES)
        {
            return Err(bad(
                "plates.mapping",
                format!(
                    "needs 1–{} entries, got {}",
                    genu_schemas::MAX_PLATES,
                    list.len()
                ),
            ));
        }
        if self.plates.surfaces.len() > genu_schemas::MAX_PLATES {
            return Err(bad(
                "plates.surfaces",
                format!("at most {} plates", genu_schemas::MAX_PLATES),
            ));
        }
        for (i, surface) in self.plates.surfaces.iter().enumerate() {
            if let Err(msg) = check_convex(&surface.corners_m) {
                return Err(bad("plates.surfaces", format!("plate {i}: {msg}")));
            }
        }
        if let Some(m) = self.plates.cop_margin_m
            && !(m.is_finite() && (0.0..=1.0).contains(&m))
        {
            return Err(bad(
                "plates.cop_margin_m",
                format!("must be 0–1 m, got {m}"),
            ));
        }
        if let Some(m) = self.plates.cop_foot_max_m {
            positive("plates.cop_foot_max_m", m, 10.0)?;
        }
        Ok(())
    }

    /// `[solver]`, `[weights]`, `[strength]` and the envelope's ε.
    fn check_solver(&self, bad: &dyn Fn(&str, String) -> ConfigError) -> Result<(), ConfigError> {
        let positive = |key: &str, v: f64, max: f64| positive(bad, key, v, max);
        positive("solver.budget_us", self.solver.budget_us, 1e6)?;
        positive(
            "solver.reserve_strength_nm",
            self.solver.reserve_strength_nm,
            1000.0,
        )?;
        for (name, w) in &self.weights {
            if !(w.is_finite() && *w > 0.0 && *w <= 100.0) {
                return Err(bad(
                    &format!("weights.{name}"),
                    format!("must be > 0 and ≤ 100, got {w}"),
                ));
            }
        }
        for (name, f) in &self.strength {
            if !(f.is_finite() && *f > 0.0 && *f <= 10.0) {
                return Err(bad(
                    &format!("strength.{name}"),
                    format!("must be > 0 and ≤ 10 (a multiple of F0), got {f}"),
                ));
            }
        }
        let eps = self.estimators.envelope_epsilon;
        if !(eps.is_finite() && (0.0..=1.0).contains(&eps)) {
            return Err(bad(
                "estimators.envelope_epsilon",
                format!("must be 0–1, got {eps}"),
            ));
        }
        Ok(())
    }

    /// `[ipc]`, the constant split and `[realtime]`.
    fn check_ipc(&self, bad: &dyn Fn(&str, String) -> ConfigError) -> Result<(), ConfigError> {
        let positive = |key: &str, v: f64, max: f64| positive(bad, key, v, max);
        genu_schemas::services::validate_prefix(&self.ipc.prefix)
            .map_err(|e| bad("ipc.prefix", e.to_string()))?;
        let max_buffer = genu_schemas::services::Topic::ForcePlates.qos().max_buffer;
        if self.ipc.plate_buffer == 0 || self.ipc.plate_buffer > max_buffer {
            return Err(bad(
                "ipc.plate_buffer",
                format!("must be 1–{max_buffer}, got {}", self.ipc.plate_buffer),
            ));
        }
        if self.ipc.hybrid_spin_us > 1_000_000 {
            return Err(bad("ipc.hybrid_spin_us", "must be ≤ 1000000".into()));
        }
        positive("ipc.cleanup_period_s", self.ipc.cleanup_period_s, 3600.0)?;

        let split = self.estimators.constant_split_medial;
        if !(split.is_finite() && (0.0..=1.0).contains(&split)) {
            return Err(bad(
                "estimators.constant_split_medial",
                format!("must be 0–1, got {split}"),
            ));
        }
        if let Some(p) = self.realtime.sched_fifo_priority
            && !(1..=99).contains(&p)
        {
            return Err(bad(
                "realtime.sched_fifo_priority",
                format!("must be 1–99, got {p}"),
            ));
        }
        Ok(())
    }

    /// Loads the muscle model `[subject] model` names (relative paths against `config_dir`),
    /// or the embedded one. `text` and `origin` are the config source, for the error's line.
    pub fn load_muscle_model(
        &self,
        text: &str,
        origin: &str,
        config_dir: Option<&Path>,
    ) -> Result<MuscleModel, ConfigError> {
        let loaded = match &self.subject.model {
            None => MuscleModel::embedded(),
            Some(p) => {
                let path = Path::new(p);
                let path = match config_dir {
                    Some(dir) if path.is_relative() => dir.join(path),
                    _ => path.to_path_buf(),
                };
                MuscleModel::from_file(&path)
            }
        };
        let model = loaded.map_err(|e: ModelError| ConfigError::Invalid {
            origin: origin.to_string(),
            line: line_of_key(text, "subject.model"),
            key: "subject.model".to_string(),
            message: e.to_string(),
        })?;
        // Without Thelen parameters and lengths the strengths would silently be F0·cos α₀.
        if self.solver.muscle_physiology == MusclePhysiology::Thelen2003 && !model.has_physiology()
        {
            return Err(ConfigError::Invalid {
                origin: origin.to_string(),
                line: line_of_key(text, "solver.muscle_physiology"),
                key: "solver.muscle_physiology".to_string(),
                message: NO_PHYSIOLOGY_FIX.to_string(),
            });
        }
        self.check_names(&model, text, origin)?;
        Ok(model)
    }

    /// Checks that every `[emg.muscles]` target and `[weights]` or `[strength]` name is a muscle or group of
    /// `model`. Separate from loading so settings applied later (a trial manifest's
    /// `[weights]`) are checked against the model already loaded; `text` and `origin` are
    /// their source, for the error's line.
    pub fn check_names(
        &self,
        model: &MuscleModel,
        text: &str,
        origin: &str,
    ) -> Result<(), ConfigError> {
        // An EMG channel mapped to a muscle the model does not have would inform nothing.
        if let Some((label, name)) = self.emg.unknown_muscle(model) {
            let key = format!("emg.muscles.{label}");
            return Err(ConfigError::Invalid {
                origin: origin.to_string(),
                line: line_of_key(text, &key),
                key,
                message: format!(
                    "{name:?} is no muscle (without its _r/_l suffix) or muscle group of the model"
                ),
            });
        }
        // A weight or strength for a name the model does not have would be silently ignored:
        // refuse it.
        let named = self.weights.keys().map(|n| ("weights", n));
        for (table, name) in named.chain(self.strength.keys().map(|n| ("strength", n))) {
            let known = Leg::BOTH.iter().any(|leg| {
                model
                    .muscles(*leg)
                    .iter()
                    .any(|m| &m.name == name || m.group.name() == name)
            });
            if !known {
                let key = format!("{table}.{name}");
                return Err(ConfigError::Invalid {
                    origin: origin.to_string(),
                    line: line_of_key(text, &key),
                    key,
                    message: "no muscle or muscle group of that name in the model".to_string(),
                });
            }
        }
        Ok(())
    }

    /// Legs to compute, in wire order.
    pub fn legs(&self) -> impl Iterator<Item = Leg> + '_ {
        Leg::BOTH
            .into_iter()
            .filter(|l| self.subject.legs.iter().any(|n| Leg::from(*n) == *l))
    }

    /// Body weight, N.
    pub fn body_weight_n(&self) -> f64 {
        self.subject.mass_kg * crate::GRAVITY_M_S2
    }

    /// FNV-1a over the settings that shape the results (not `[ipc]` or `[realtime]`, which
    /// only say where and how genud runs), so a live recording and an offline analysis can tell
    /// whether they used the same settings.
    pub fn hash(&self) -> u64 {
        let text = format!(
            "{:?}{:?}{:?}{:?}{:?}{:?}{:?}{:?}",
            self.subject,
            self.signals,
            self.plates,
            self.solver,
            self.estimators,
            self.weights,
            self.strength,
            self.emg
        );
        text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
        })
    }
}

fn check_convex(corners: &[[f64; 2]]) -> Result<(), String> {
    if corners.len() < 3 {
        return Err(format!("needs ≥ 3 corners, got {}", corners.len()));
    }
    if corners.iter().flatten().any(|v| !v.is_finite()) {
        return Err("corners must be finite".into());
    }
    let n = corners.len();
    let mut sign = 0.0f64;
    for i in 0..n {
        let a = corners[i];
        let b = corners[(i + 1) % n];
        let c = corners[(i + 2) % n];
        let cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]);
        if cross.abs() < 1e-12 {
            continue;
        }
        if sign == 0.0 {
            sign = cross.signum();
        } else if cross.signum() != sign {
            return Err("corners must form a convex polygon, in order".into());
        }
    }
    if sign == 0.0 {
        return Err("corners are collinear".into());
    }
    Ok(())
}

/// toml's error as one line, `line L, column C: message (in `the line`)`: toml's own text
/// draws a snippet over several lines, and a user's error is one line.
pub fn toml_error_line(text: &str, error: &toml::de::Error) -> String {
    let message = error.message().replace('\n', " ");
    let Some(before) = error.span().and_then(|span| text.get(..span.start)) else {
        return message;
    };
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    // The line itself names the key, which toml's message for a bad value leaves out.
    match text
        .lines()
        .nth(line - 1)
        .map(str::trim)
        .filter(|l| !l.is_empty())
    {
        Some(source) => format!("line {line}, column {column}: {message} (in `{source}`)"),
        None => format!("line {line}, column {column}: {message}"),
    }
}

/// Line (1-based) where a dotted key is written in a TOML text; 0 if it is not written.
/// Understands `[table]` headers and `key = value` lines, which is what a config file uses.
pub fn line_of_key(text: &str, dotted: &str) -> usize {
    let (table, leaf) = match dotted.rsplit_once('.') {
        Some((t, l)) => (t, l),
        None => ("", dotted),
    };
    let mut current = String::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if let Some(header) = line.strip_prefix('[') {
            let name = header.trim_start_matches('[');
            let name = name.split(']').next().unwrap_or("").trim();
            current = name.to_string();
            continue;
        }
        if let Some((k, _)) = line.split_once('=') {
            let k = k.trim().trim_matches('"');
            let full = if current.is_empty() {
                k.to_string()
            } else {
                format!("{current}.{k}")
            };
            if full == dotted || (current == table && k == leaf) {
                return i + 1;
            }
        }
    }
    0
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn weights_applied_after_the_model_is_loaded_are_checked_against_it() {
        // A trial manifest's [weights] replace the config's after genu analyze has loaded
        // the model: a misspelt group must still be an error, naming the manifest's line.
        let cfg = Config::default();
        let model = cfg.load_muscle_model("", "<defaults>", None).unwrap();
        let mut later = cfg.clone();
        later.weights.insert("hamstring".into(), 2.0);
        let text = "[subject]\nmass_kg = 70\n[weights]\nhamstring = 2\n";
        let err = later.check_names(&model, text, "TRIAL.toml").unwrap_err();
        let err = err.to_string();
        assert!(
            err.starts_with("TRIAL.toml:4:") && err.contains("weights.hamstring"),
            "{err}"
        );
        later.weights = [("hamstrings".to_string(), 2.0)].into();
        later.check_names(&model, text, "TRIAL.toml").unwrap();
    }

    #[test]
    fn empty_config_is_all_defaults() {
        let cfg = Config::from_toml("", "<t>").unwrap();
        assert_eq!(cfg, Config::default());
        assert_eq!(cfg.legs().collect::<Vec<_>>(), vec![Leg::Right, Leg::Left]);
    }

    #[test]
    fn full_config_parses() {
        let text = r#"
[subject]
mass_kg = 62.6
height_m = 1.70
legs = ["left"]
[subject.knee]
medial_offset_mm = 23
lateral_offset_mm = 17
plateau_tilt_deg = 3
[signals]
grf_cutoff_hz = 25
[plates]
mapping = ["left", "right", "none"]
surfaces = [ { corners_m = [[0,0],[0.5,0],[0.5,1.6],[0,1.6]] } ]
[ipc]
prefix = "lab1"
wait = "hybrid"
[estimators]
ml_ratio_preset = "medial_thrust"
[realtime]
cpu = 1
"#;
        let cfg = Config::from_toml(text, "<t>").unwrap();
        assert_eq!(cfg.subject.legs, vec![LegName::Left]);
        assert_eq!(
            cfg.plates.mapping,
            PlateMapping::Fixed(vec![
                PlateTarget::Left,
                PlateTarget::Right,
                PlateTarget::None
            ])
        );
        assert_eq!(cfg.ipc.wait, WaitStrategy::Hybrid);
        assert_eq!(cfg.estimators.ml_ratio_preset, MlRatioPreset::MedialThrust);
        assert_eq!(cfg.realtime.cpu, Some(1));
        assert_eq!(cfg.plates.surfaces.len(), 1);
    }

    #[test]
    fn unknown_key_is_named_with_its_line() {
        let err = Config::from_toml("[signals]\ngrf_cutof_hz = 30\n", "genu.toml").unwrap_err();
        let text = err.to_string();
        assert!(text.contains("grf_cutof_hz"), "{text}");
        assert!(text.contains("line 2, column 1: unknown field"), "{text}");
        // One line: toml's snippet under the line would make it several.
        assert_eq!(text.lines().count(), 1, "{text}");
    }

    #[test]
    fn bad_value_is_named_with_its_line() {
        let err = Config::from_toml("[subject]\nheight_m = 1.8\nmass_kg = -3\n", "genu.toml")
            .unwrap_err();
        match err {
            ConfigError::Invalid { line, key, .. } => {
                assert_eq!(key, "subject.mass_kg");
                assert_eq!(line, 3);
            }
            other => panic!("{other}"),
        }
        let err = Config::from_toml("[ipc]\nwait = \"sleep\"\n", "genu.toml").unwrap_err();
        assert!(err.to_string().contains("wait"), "{err}");
        let err = Config::from_toml("[plates]\nmapping = \"nearest\"\n", "g").unwrap_err();
        assert!(err.to_string().contains("mapping"), "{err}");
    }

    #[test]
    fn a_cutoff_of_zero_turns_a_filter_off_and_a_negative_one_is_refused() {
        let off = Config::from_toml(
            "[signals]\nkinematics_cutoff_hz = 0\ngrf_cutoff_hz = 0\n",
            "g",
        );
        assert_eq!(off.map(|c| c.signals.kinematics_cutoff_hz).ok(), Some(0.0));
        assert!(Config::from_toml("[signals]\nkinematics_cutoff_hz = -1\n", "g").is_err());
        assert!(Config::from_toml("[signals]\ngrf_cutoff_hz = 501\n", "g").is_err());
    }

    #[test]
    fn surfaces_are_checked() {
        let concave = "[plates]\nsurfaces = [ { corners_m = [[0,0],[1,0],[0.2,0.2],[0,1]] } ]\n";
        assert!(Config::from_toml(concave, "g").is_err());
        assert!(Config::from_toml("[ipc]\nprefix = \"a/b\"\n", "g").is_err());
    }

    #[test]
    fn muscle_options_parse_and_a_missing_model_is_named() {
        let text = "[subject]\nquadriceps_line = \"patellar_tendon\"\nmuscle_scaling = \"config\"\nthigh_length_m = 0.42\nshank_length_m = 0.41\n";
        let cfg = Config::from_toml(text, "g").unwrap();
        assert_eq!(cfg.subject.quadriceps_line, QuadricepsLine::PatellarTendon);
        assert_eq!(cfg.subject.muscle_scaling, MuscleScalingSource::Config);
        let err = Config::from_toml("[subject]\nmuscle_scaling = \"config\"\n", "g").unwrap_err();
        assert!(err.to_string().contains("thigh_length_m"), "{err}");

        let text = "[subject]\nmass_kg = 70\nmodel = \"no/such/model.json\"\n";
        let cfg = Config::from_toml(text, "genu.toml").unwrap();
        let err = cfg
            .load_muscle_model(text, "genu.toml", Some(Path::new("/etc/genu")))
            .unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("genu.toml:3") && msg.contains("subject.model"),
            "{msg}"
        );
        assert!(msg.contains("/etc/genu/no/such/model.json"), "{msg}");
        assert!(
            Config::default()
                .load_muscle_model("", "<defaults>", None)
                .is_ok()
        );
    }

    #[test]
    fn hash_tracks_settings() {
        let a = Config::default();
        let mut b = Config::default();
        assert_eq!(a.hash(), b.hash());
        b.ipc.prefix = "elsewhere".into();
        assert_eq!(
            a.hash(),
            b.hash(),
            "where genud runs does not change its results"
        );
        b.subject.mass_kg = 80.0;
        assert_ne!(a.hash(), b.hash());
    }
}
