//! Trial manifests (`TRIAL.toml`, docs/recordings.md) and turning a recording into the frame stream
//! that replay publishes and `analyze` runs offline.
//!
//! Owns: the manifest schema, marker-set presets (`client/markersets/*.toml`, embedded),
//! calibration from the static trial, and the time-ordered merge of plate and kinematics
//! frames. Reading the files themselves is `crate::trial`'s job; the pose maths is
//! `crate::calibration`'s. Paths in a manifest are relative to the manifest.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use genu_daemon::config::{Config, KneeConfig, LegName, PlateMapping, toml_error_line};
use genu_daemon::emg::{EmgSample, MAX_EMG_CHANNELS};
use genu_daemon::subject::{SubjectError, SubjectSettings};
use genu_schemas::{
    ForcePlateFrame, KinematicsFrame, LayoutError, Leg, MAX_PLATES, MarkerFrame, MarkerLayout,
    PlateReading,
};

use crate::calibration::{
    Calibration, CalibrationError, KneeAlignment, LegMarkers, MarkerSet, PigLegMarkers,
    PigMarkerSet, PigMeasurements,
};
use crate::functional::{self, CalibrationMode, FunctionalError};
use crate::replay::{ReplayItem, TrialSample};
use crate::trial::{self, ForceData, LabConvention, MarkerData, ReadError};

/// Why a trial could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The manifest could not be read.
    #[error("cannot read trial manifest {path}: {source}")]
    Read {
        /// The manifest.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The manifest or a marker-set preset is malformed; toml's message names key and line.
    #[error("{origin}: {message}")]
    Parse {
        /// The file.
        origin: String,
        /// What is wrong.
        message: String,
    },
    /// A data file could not be read.
    #[error(transparent)]
    Data(#[from] ReadError),
    /// A marker the marker set names is not in the file.
    #[error(
        "{file}: marker {marker:?} (marker set {set:?}) is not in the file; name a marker the \
         file has in the marker set, or, for a landmark only a static trial carries, give the \
         manifest a `static` trial or set `calibration = \"auto\"` in its [trial]"
    )]
    UnknownMarker {
        /// The marker file.
        file: String,
        /// The marker.
        marker: String,
        /// The marker set.
        set: String,
    },
    /// Calibration failed.
    #[error("{file}: {error}")]
    Calibration {
        /// The static trial.
        file: String,
        /// Why (quoted in the message, so not a separate cause: it is said once).
        error: CalibrationError,
    },
    /// Functional (or auto) calibration failed: the joint, its markers and the fix.
    #[error("{file}: {error}")]
    Functional {
        /// The walking trial whose motion was used.
        file: String,
        /// Why (said once, in the message).
        error: Box<FunctionalError>,
    },
    /// The manifest's `[subject.knee]` or `[weights]` fails genud's checks: the config
    /// file's own message, with the manifest's name and line.
    #[error(transparent)]
    Subject(#[from] SubjectError),
    /// The force file has more plates than genu carries.
    #[error("{file}: {count} force plates, genu carries at most {MAX_PLATES}")]
    TooManyPlates {
        /// The force file.
        file: String,
        /// Plates found.
        count: usize,
    },
    /// The marker set's model needs a subject measurement that was not given.
    #[error(
        "{file}: marker set {set:?} (Plug-in Gait) needs the subject's `subject.{key}` ({what}); \
         add it to the trial manifest's [subject], or for `genu track` to the \
         --subject-settings file's [subject]"
    )]
    MissingMeasurement {
        /// The static trial being calibrated.
        file: String,
        /// The marker set.
        set: String,
        /// The `[subject]` key, e.g. `knee_width_mm`.
        key: &'static str,
        /// What it measures.
        what: &'static str,
    },
}

/// `[trial]` of a manifest.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialSection {
    /// Human-readable name.
    pub name: String,
    /// Marker file: `.trc` or `.c3d`.
    pub markers: PathBuf,
    /// Static calibration trial (`.trc` or `.c3d`); default: the marker file itself (use that
    /// when the anatomical markers stay on during walking).
    #[serde(rename = "static")]
    pub static_trial: Option<PathBuf>,
    /// Force file: `.mot`/`.sto` or the same `.c3d`.
    pub forces: PathBuf,
    /// Lab convention of the files: `z_up` (C3D labs) or `y_up_opensim` (TRC/MOT from OpenSim).
    pub lab: LabName,
    /// Marker-set preset name (`opensim-subject01`, `vicon-walking`, `plug-in-gait`) or a
    /// `.toml` path.
    pub marker_set: String,
    /// Where the joint centres and axes come from: `static` (the default: the static trial's
    /// landmarks), `functional` (the walking trial's motion: SCoRE, SARA) or `auto` (the
    /// static landmarks where there are, functional methods for the rest).
    #[serde(default)]
    pub calibration: CalibrationMode,
}

/// Lab conventions as a manifest spells them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LabName {
    /// Z up already.
    ZUp,
    /// OpenSim: X forward, Y up, Z right.
    YUpOpensim,
}

impl From<LabName> for LabConvention {
    fn from(l: LabName) -> Self {
        match l {
            LabName::ZUp => LabConvention::ZUp,
            LabName::YUpOpensim => LabConvention::YUpOpenSim,
        }
    }
}

/// `[subject]` of a manifest.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubjectSection {
    /// The subject's name or code, for genud's status and logs (≤ 32 bytes).
    #[serde(default)]
    pub name: Option<String>,
    /// Body mass, kg.
    pub mass_kg: f64,
    /// Body height, m.
    pub height_m: f64,
    /// Leg length (ASIS to medial malleolus), mm: one value for both legs or `[right, left]`.
    /// Read only by marker sets that need it (Plug-in Gait).
    #[serde(default)]
    pub leg_length_mm: Option<Sides>,
    /// Knee width across the femoral epicondyles, mm (Plug-in Gait).
    #[serde(default)]
    pub knee_width_mm: Option<Sides>,
    /// Ankle width across the malleoli, mm (Plug-in Gait).
    #[serde(default)]
    pub ankle_width_mm: Option<Sides>,
    /// Marker diameter, mm (Plug-in Gait; default 14).
    #[serde(default)]
    pub marker_diameter_mm: Option<f64>,
    /// `[subject.knee]`: the contact-point geometry, keyed as genud's config keys it (a
    /// radiograph's, from `genu radiograph --subject-knee`); replaces the config's as a whole,
    /// with the config's defaults for keys not written.
    #[serde(default)]
    pub knee: Option<KneeConfig>,
}

impl SubjectSection {
    /// The measurements a marker model may need.
    pub fn measurements(&self) -> SubjectMeasurements {
        SubjectMeasurements {
            leg_length_mm: self.leg_length_mm,
            knee_width_mm: self.knee_width_mm,
            ankle_width_mm: self.ankle_width_mm,
            marker_diameter_mm: self.marker_diameter_mm,
        }
    }
}

/// A length given once for both legs (`knee_width_mm = 102`) or per leg as `[right, left]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sides {
    /// The right leg's, mm.
    pub right: f64,
    /// The left leg's, mm.
    pub left: f64,
}

impl Sides {
    /// `[right, left]`.
    pub fn both(&self) -> [f64; 2] {
        [self.right, self.left]
    }
}

impl<'de> Deserialize<'de> for Sides {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Sides, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Sides;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a length in mm for both legs, or [right, left] in mm")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Sides, E> {
                Ok(Sides { right: v, left: v })
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Sides, E> {
                self.visit_f64(v as f64)
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Sides, E> {
                self.visit_f64(v as f64)
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<Sides, A::Error> {
                let mut next = |i: usize| -> Result<f64, A::Error> {
                    seq.next_element::<f64>()?
                        .ok_or_else(|| serde::de::Error::invalid_length(i, &V))
                };
                let (right, left) = (next(0)?, next(1)?);
                if seq.next_element::<f64>()?.is_some() {
                    return Err(serde::de::Error::invalid_length(3, &V));
                }
                Ok(Sides { right, left })
            }
        }
        d.deserialize_any(V)
    }
}

/// The subject measurements a marker model may need (Plug-in Gait: leg length for the Davis
/// hip centre, knee and ankle widths and the marker diameter for the chord function), as a
/// manifest's `[subject]` or a subject file's gives them. Each is checked where it is read;
/// only a marker set that needs one asks for it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Deserialize)]
pub struct SubjectMeasurements {
    /// `subject.leg_length_mm`.
    #[serde(default)]
    pub leg_length_mm: Option<Sides>,
    /// `subject.knee_width_mm`.
    #[serde(default)]
    pub knee_width_mm: Option<Sides>,
    /// `subject.ankle_width_mm`.
    #[serde(default)]
    pub ankle_width_mm: Option<Sides>,
    /// `subject.marker_diameter_mm`.
    #[serde(default)]
    pub marker_diameter_mm: Option<f64>,
}

/// A manifest's or subject file's text.
fn read_text(path: &Path) -> Result<String, RecordingError> {
    std::fs::read_to_string(path).map_err(|source| RecordingError::Read {
        path: path.display().to_string(),
        source,
    })
}

/// Plug-in Gait's marker diameter when none is given, mm (Vicon's default marker).
pub const DEFAULT_MARKER_DIAMETER_MM: f64 = 14.0;

impl SubjectMeasurements {
    /// The measurements in a subject file's (or a trial manifest's) `[subject]`, for `genu
    /// track --subject-settings`. The rest of the file is genud's to check.
    pub fn from_file(path: &Path) -> Result<SubjectMeasurements, RecordingError> {
        let text = read_text(path)?;
        SubjectMeasurements::from_toml(&text, &path.display().to_string())
    }

    /// Parses a subject file's `[subject]` measurements; other keys are left alone.
    pub fn from_toml(text: &str, origin: &str) -> Result<SubjectMeasurements, RecordingError> {
        #[derive(Deserialize)]
        struct File {
            #[serde(default)]
            subject: SubjectMeasurements,
        }
        let f: File = toml::from_str(text).map_err(|e| RecordingError::Parse {
            origin: origin.to_string(),
            message: toml_error_line(text, &e),
        })?;
        f.subject.check(origin)?;
        Ok(f.subject)
    }

    /// Each given measurement within what a person measures (mm), else an error naming it.
    fn check(&self, origin: &str) -> Result<(), RecordingError> {
        let bad = |key: &str, message: String| RecordingError::Parse {
            origin: origin.to_string(),
            message: format!("`subject.{key}`: {message}"),
        };
        let lengths = [
            ("leg_length_mm", self.leg_length_mm, 300.0, 1500.0),
            ("knee_width_mm", self.knee_width_mm, 40.0, 250.0),
            ("ankle_width_mm", self.ankle_width_mm, 30.0, 200.0),
        ];
        for (key, value, lo, hi) in lengths {
            for v in value.iter().flat_map(Sides::both) {
                if !(v.is_finite() && (lo..=hi).contains(&v)) {
                    return Err(bad(key, format!("must be {lo}–{hi} mm, got {v}")));
                }
            }
        }
        if let Some(d) = self.marker_diameter_mm
            && !(d.is_finite() && (2.0..=40.0).contains(&d))
        {
            return Err(bad(
                "marker_diameter_mm",
                format!("must be 2–40 mm, got {d}"),
            ));
        }
        Ok(())
    }

    /// What Plug-in Gait needs, or an error naming the first measurement missing.
    fn for_plug_in_gait(&self, file: &str, set: &str) -> Result<PigMeasurements, RecordingError> {
        let need = |value: Option<Sides>, key: &'static str, what: &'static str| {
            value
                .map(|v| v.both())
                .ok_or_else(|| RecordingError::MissingMeasurement {
                    file: file.to_string(),
                    set: set.to_string(),
                    key,
                    what,
                })
        };
        Ok(PigMeasurements {
            leg_length_mm: need(
                self.leg_length_mm,
                "leg_length_mm",
                "ASIS to medial malleolus, mm, for the Davis hip centre",
            )?,
            knee_width_mm: need(
                self.knee_width_mm,
                "knee_width_mm",
                "across the femoral epicondyles, mm",
            )?,
            ankle_width_mm: need(
                self.ankle_width_mm,
                "ankle_width_mm",
                "across the malleoli, mm",
            )?,
            marker_diameter_mm: self
                .marker_diameter_mm
                .unwrap_or(DEFAULT_MARKER_DIAMETER_MM),
        })
    }
}

/// `[plates]` of a manifest.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlatesSection {
    /// As `[plates] mapping` in genud's config: `"auto"` or one entry per plate.
    pub mapping: PlateMapping,
}

/// A trial manifest.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Files and conventions.
    pub trial: TrialSection,
    /// Who walked.
    pub subject: SubjectSection,
    /// Plate-to-foot mapping.
    pub plates: PlatesSection,
    /// `[weights]`: static-optimisation weights as genud's config keys them; replace the
    /// config's `[weights]` as a whole, as a subject file's do.
    #[serde(default)]
    pub weights: Option<std::collections::BTreeMap<String, f64>>,
    /// The trial's EMG, for EMG-informed static optimisation (docs/static-optimisation.md).
    #[serde(default)]
    pub emg: Option<EmgSection>,
}

/// `[emg]` of a manifest: which of the marker file's analog channels are EMG, on which leg,
/// and which muscles each informs. How they are processed and weighed is genud's `[emg]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmgSection {
    /// The leg the electrodes are on.
    pub leg: LegName,
    /// Analog channel label → the muscles it informs (gait2392 names without `_r`/`_l`, or
    /// muscle groups).
    pub muscles: std::collections::BTreeMap<String, Vec<String>>,
    /// Channel label → the envelope value of full activation (an MVC trial's peak), V;
    /// without it a channel is normalised to its peak over the trial.
    #[serde(default)]
    pub maximum_v: std::collections::BTreeMap<String, f64>,
}

/// The trial's EMG channels, in `[emg.muscles]`' order, on the analog clock.
#[derive(Debug, Clone, PartialEq)]
pub struct EmgTrack {
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Time of each sample, s, on the recording's time axis.
    pub time_s: Vec<f64>,
    /// The channels' labels.
    pub labels: Vec<String>,
    /// `signal_v[channel][sample]`, V.
    pub signal_v: Vec<Vec<f64>>,
}

/// A marker set by marker names (a preset or a TOML file), before it is resolved against the
/// labels of a file or a live stream.
#[derive(Debug)]
pub struct RawMarkerSet {
    name: String,
    kind: RawKind,
}

/// The marker set's model and its markers.
#[derive(Debug)]
enum RawKind {
    /// CAST clusters and landmarks (`model = "cast"`, the default).
    Cast {
        pelvis: RawPelvis,
        right: Box<RawLeg>,
        left: Box<RawLeg>,
    },
    /// Plug-in Gait / CGM1 (`model = "plug-in-gait"`).
    PlugInGait {
        pelvis: RawPigPelvis,
        right: Box<RawPigLeg>,
        left: Box<RawPigLeg>,
    },
}

/// A marker set's `model` key.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum ModelName {
    /// Clusters tracked by rigid fits (calibration.rs).
    #[default]
    Cast,
    /// Plug-in Gait / CGM1 (calibration/plug_in_gait.rs).
    PlugInGait,
}

/// A CAST marker-set file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CastFile {
    name: String,
    #[serde(default, rename = "model")]
    _model: ModelName,
    pelvis: RawPelvis,
    right: RawLeg,
    left: RawLeg,
}

/// A Plug-in Gait marker-set file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PigFile {
    name: String,
    #[serde(rename = "model")]
    _model: ModelName,
    pelvis: RawPigPelvis,
    right: RawPigLeg,
    left: RawPigLeg,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPigPelvis {
    right_asis: Vec<String>,
    left_asis: Vec<String>,
    /// Both PSIS markers or SACR; the mean is used.
    sacrum: Vec<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPigLeg {
    thigh: Vec<String>,
    knee: Vec<String>,
    tibia: Vec<String>,
    ankle: Vec<String>,
    heel: Vec<String>,
    toe: Vec<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPelvis {
    right_asis: Vec<String>,
    left_asis: Vec<String>,
    sacrum: Vec<String>,
    /// Hip centres in the marker-based pelvis frame, m; default Harrington 2007.
    hip_centre_right_m: Option<[f64; 3]>,
    hip_centre_left_m: Option<[f64; 3]>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLeg {
    thigh_cluster: Vec<String>,
    knee_lateral: Vec<String>,
    knee_medial: Vec<String>,
    shank_cluster: Vec<String>,
    ankle_lateral: Vec<String>,
    ankle_medial: Vec<String>,
    foot_cluster: Vec<String>,
    heel: Vec<String>,
    toe: Vec<String>,
}

impl RawMarkerSet {
    /// Every marker the set names, each once, pelvis first.
    pub fn marker_names(&self) -> Vec<String> {
        self.names(false)
    }

    /// The markers that tracking reads (the pelvis and the thigh, shank and foot clusters);
    /// the others are needed only for calibration.
    pub fn tracking_marker_names(&self) -> Vec<String> {
        self.names(true)
    }

    fn names(&self, tracking_only: bool) -> Vec<String> {
        let groups: Vec<&Vec<String>> = match &self.kind {
            RawKind::Cast {
                pelvis: p,
                right,
                left,
            } => {
                let legs = [right, left].into_iter().flat_map(|l| {
                    let all = [
                        &l.thigh_cluster,
                        &l.shank_cluster,
                        &l.foot_cluster,
                        &l.knee_lateral,
                        &l.knee_medial,
                        &l.ankle_lateral,
                        &l.ankle_medial,
                        &l.heel,
                        &l.toe,
                    ];
                    all.into_iter()
                        .take(if tracking_only { 3 } else { all.len() })
                });
                [&p.right_asis, &p.left_asis, &p.sacrum]
                    .into_iter()
                    .chain(legs)
                    .collect()
            }
            // Plug-in Gait rebuilds every joint centre in every frame: each marker is tracked.
            RawKind::PlugInGait {
                pelvis: p,
                right,
                left,
            } => [&p.right_asis, &p.left_asis, &p.sacrum]
                .into_iter()
                .chain(
                    [right, left]
                        .into_iter()
                        .flat_map(|l| [&l.thigh, &l.knee, &l.tibia, &l.ankle, &l.heel, &l.toe]),
                )
                .collect(),
        };
        let mut out: Vec<String> = Vec::new();
        for n in groups.into_iter().flatten() {
            if !out.contains(n) {
                out.push(n.clone());
            }
        }
        out
    }
}

/// Marker-set presets shipped with genu.
pub const PRESETS: [(&str, &str); 4] = [
    (
        "opensim-subject01",
        include_str!("../markersets/opensim-subject01.toml"),
    ),
    (
        "vicon-walking",
        include_str!("../markersets/vicon-walking.toml"),
    ),
    (
        "plug-in-gait",
        include_str!("../markersets/plug-in-gait.toml"),
    ),
    (
        "nih-knee-loads",
        include_str!("../markersets/nih-knee-loads.toml"),
    ),
];

fn parse_marker_set(text: &str, origin: &str) -> Result<RawMarkerSet, RecordingError> {
    let parse_error = |e: toml::de::Error| RecordingError::Parse {
        origin: origin.to_string(),
        message: toml_error_line(text, &e),
    };
    // The model decides which keys the rest of the file may have: read it first, then the
    // whole file strictly against that model's keys.
    #[derive(Deserialize)]
    struct Probe {
        #[serde(default)]
        model: ModelName,
    }
    let probe: Probe = toml::from_str(text).map_err(parse_error)?;
    Ok(match probe.model {
        ModelName::Cast => {
            let f: CastFile = toml::from_str(text).map_err(parse_error)?;
            RawMarkerSet {
                name: f.name,
                kind: RawKind::Cast {
                    pelvis: f.pelvis,
                    right: Box::new(f.right),
                    left: Box::new(f.left),
                },
            }
        }
        ModelName::PlugInGait => {
            let f: PigFile = toml::from_str(text).map_err(parse_error)?;
            RawMarkerSet {
                name: f.name,
                kind: RawKind::PlugInGait {
                    pelvis: f.pelvis,
                    right: Box::new(f.right),
                    left: Box::new(f.left),
                },
            }
        }
    })
}

impl Manifest {
    /// Reads a manifest.
    pub fn from_file(path: &Path) -> Result<Manifest, RecordingError> {
        let text = read_text(path)?;
        Manifest::from_toml(&text, &path.display().to_string())
    }

    /// Parses a manifest.
    pub fn from_toml(text: &str, origin: &str) -> Result<Manifest, RecordingError> {
        let m: Manifest = toml::from_str(text).map_err(|e| RecordingError::Parse {
            origin: origin.to_string(),
            message: toml_error_line(text, &e),
        })?;
        let bad = |key: &str, message: String| RecordingError::Parse {
            origin: origin.to_string(),
            message: format!("`{key}`: {message}"),
        };
        if !(m.subject.mass_kg.is_finite() && (20.0..=300.0).contains(&m.subject.mass_kg)) {
            return Err(bad(
                "subject.mass_kg",
                format!("must be 20–300 kg, got {}", m.subject.mass_kg),
            ));
        }
        if !(m.subject.height_m.is_finite() && (1.0..=2.5).contains(&m.subject.height_m)) {
            return Err(bad(
                "subject.height_m",
                format!("must be 1–2.5 m, got {}", m.subject.height_m),
            ));
        }
        m.subject.measurements().check(origin)?;
        if let Some(e) = &m.emg
            && e.muscles.len() > MAX_EMG_CHANNELS
        {
            return Err(bad(
                "emg.muscles",
                format!(
                    "{} channels; genu carries at most {MAX_EMG_CHANNELS}",
                    e.muscles.len()
                ),
            ));
        }
        // genud's own checks and messages, not a copy of them.
        m.subject_settings().validate(text, origin)?;
        Ok(m)
    }

    /// Applies the manifest's subject (with `[subject.knee]`), plate mapping and `[weights]`
    /// to a genud configuration, so offline analysis runs with the trial's own body weight,
    /// knee geometry and plate assignment; and its EMG channels' wiring, when it has `[emg]`.
    pub fn apply_to(&self, cfg: &mut Config) {
        self.subject_settings().apply_to(cfg);
        if let Some(e) = &self.emg {
            cfg.emg.leg = Some(e.leg);
            cfg.emg.muscles = e.muscles.clone();
            cfg.emg.maximum_v = e.maximum_v.clone();
        }
    }

    /// The trial's subject as a session's subject: its mass, height, plate mapping, and the
    /// knee geometry and weights when the manifest gives them (`P/subject` carries both).
    pub fn subject_settings(&self) -> SubjectSettings {
        SubjectSettings {
            name: self.subject.name.clone().unwrap_or_default(),
            mass_kg: Some(self.subject.mass_kg),
            height_m: Some(self.subject.height_m),
            plate_mapping: Some(self.plates.mapping.clone()),
            knee: self.subject.knee.clone(),
            weights: self.weights.clone(),
            ..SubjectSettings::default()
        }
    }
}

/// A loaded trial: the data, the calibration, and the time origin.
#[derive(Debug, Clone)]
pub struct Recording {
    /// The manifest.
    pub manifest: Manifest,
    /// Walking-trial markers (m, lab).
    pub markers: MarkerData,
    /// Force plates (lab).
    pub forces: ForceData,
    /// CAST calibration from the static trial.
    pub calibration: Calibration,
    /// The recording time (s, as in its files) that becomes `t_ns = 0`.
    pub time_origin_s: f64,
    /// Notes from the readers (e.g. the Vicon/Bertec ORIGIN correction).
    pub notes: Vec<String>,
    /// Each leg's frontal knee alignment standing in the static trial, `[right, left]`;
    /// `None` without a static trial of its own (the walking trial standing in) or where the
    /// leg's segments were never all tracked in it.
    pub standing_knee: [Option<KneeAlignment>; 2],
    /// The EMG channels `[emg]` names, from the marker file's analog channels.
    pub emg: Option<EmgTrack>,
}

/// The EMG channels `section` names, from the C3D `path`'s analog channels.
fn read_emg(path: &Path, section: &EmgSection) -> Result<EmgTrack, RecordingError> {
    let file = path.display().to_string();
    if !is_c3d(path) {
        return Err(RecordingError::Parse {
            origin: file,
            message: "`[emg]` reads the marker file's analog channels, which only a C3D has"
                .to_string(),
        });
    }
    let c = trial::c3d::read_c3d(path)?;
    let mut signal_v = Vec::with_capacity(section.muscles.len());
    for label in section.muscles.keys() {
        let channel = c.analog.iter().find(|a| &a.label == label).ok_or_else(|| {
            let has: Vec<&str> = c.analog.iter().map(|a| a.label.as_str()).collect();
            RecordingError::Parse {
                origin: file.clone(),
                message: format!(
                    "`[emg.muscles]` names analog channel {label:?}, which the file lacks; it \
                     has: {}",
                    has.join(", ")
                ),
            }
        })?;
        signal_v.push(channel.samples.clone());
    }
    Ok(EmgTrack {
        rate_hz: c.analog_rate_hz,
        time_s: c.forces.time_s,
        labels: section.muscles.keys().cloned().collect(),
        signal_v,
    })
}

enum Loaded {
    Markers(MarkerData),
    Both(MarkerData, ForceData, Vec<String>),
}

fn is_c3d(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("c3d"))
}

fn read_markers(path: &Path, lab: LabConvention) -> Result<Loaded, RecordingError> {
    Ok(if is_c3d(path) {
        let c = trial::c3d::read_c3d(path)?;
        Loaded::Both(c.markers, c.forces, c.notes)
    } else {
        Loaded::Markers(trial::trc::read_trc(path, lab)?)
    })
}

fn read_forces(
    path: &Path,
    lab: LabConvention,
) -> Result<(ForceData, Vec<String>), RecordingError> {
    Ok(if is_c3d(path) {
        let c = trial::c3d::read_c3d(path)?;
        (c.forces, c.notes)
    } else {
        let table = trial::mot::read_table(path)?;
        (
            trial::mot::grf_from_table(&table, lab, &path.display().to_string())?,
            Vec::new(),
        )
    })
}

/// The marker set called `name`: a preset (`PRESETS`) or a TOML file relative to `base`.
pub fn load_marker_set(name: &str, base: &Path) -> Result<RawMarkerSet, RecordingError> {
    if let Some((_, text)) = PRESETS.iter().find(|(n, _)| *n == name) {
        return parse_marker_set(text, &format!("marker set preset {name}"));
    }
    let path = base.join(name);
    let text = std::fs::read_to_string(&path).map_err(|source| RecordingError::Read {
        path: path.display().to_string(),
        source,
    })?;
    parse_marker_set(&text, &path.display().to_string())
}

/// The markers of a static (or calibrating) trial file: TRC, or C3D (whose forces are
/// ignored).
pub fn read_static_markers(path: &Path, lab: LabConvention) -> Result<MarkerData, RecordingError> {
    Ok(match read_markers(path, lab)? {
        Loaded::Markers(m) | Loaded::Both(m, _, _) => m,
    })
}

/// Calibrates `raw` on a static trial (`static_file` names it in errors) for tracking markers
/// listed as `labels` (a walking file's, or a live stream's layout). The two may list markers
/// in different orders, and the static trial may have anatomical markers that `labels` lacks:
/// the static frames are re-indexed to `labels`, with the static-only markers appended.
/// Tracking reads only cluster and pelvis markers, which `labels` then has at its own indices.
pub fn calibrate(
    raw: &RawMarkerSet,
    static_markers: &MarkerData,
    static_file: &str,
    labels: &[String],
) -> Result<Calibration, RecordingError> {
    calibrate_with(
        raw,
        &SubjectMeasurements::default(),
        static_markers,
        static_file,
        labels,
    )
}

/// [`calibrate`] with the subject's measurements, which some marker sets need (Plug-in
/// Gait: [`SubjectMeasurements`]); without them such a set fails with an error naming the
/// first one missing.
pub fn calibrate_with(
    raw: &RawMarkerSet,
    measurements: &SubjectMeasurements,
    static_markers: &MarkerData,
    static_file: &str,
    labels: &[String],
) -> Result<Calibration, RecordingError> {
    if labels == static_markers.labels.as_slice() {
        let set = resolve(raw, labels, static_file)?;
        return calibrate_resolved(
            set,
            measurements,
            &static_markers.frames,
            labels,
            static_file,
        );
    }
    // Resolving against the static file's own labels first names a marker it lacks in its
    // own terms.
    resolve(raw, &static_markers.labels, static_file)?;
    let all = with_static_markers(labels, &static_markers.labels);
    let frames = remap(&static_markers.frames, &static_markers.labels, &all);
    let set = resolve(raw, &all, static_file)?;
    calibrate_resolved(set, measurements, &frames, &all, static_file)
}

/// `labels`, then the markers of `static_labels` that `labels` lacks: one index serves a
/// walking (or live) layout and the static trial calibrated for it.
fn with_static_markers(labels: &[String], static_labels: &[String]) -> Vec<String> {
    let mut all = labels.to_vec();
    for l in static_labels {
        if !all.contains(l) {
            all.push(l.clone());
        }
    }
    all
}

/// Calibrates `raw` for `mode` (`functional` or `auto`, [`functional::calibrate`]): the
/// motion of `walking` (whose file `walking_file` names), and the landmarks and reference
/// posture of `static_markers` (`static_file`), which may be the same trial (the same file
/// name). `analysed` are the legs the analysis computes (the config's `subject.legs`): a leg
/// outside it that cannot be calibrated is left invalid, with a note, rather than failing the
/// trial. Returns the calibration and one note per segment saying where its joints came from.
pub fn calibrate_functional(
    raw: &RawMarkerSet,
    mode: CalibrationMode,
    walking: &MarkerData,
    walking_file: &str,
    static_markers: &MarkerData,
    static_file: &str,
    analysed: &[Leg],
) -> Result<(Calibration, Vec<String>), RecordingError> {
    // As in `calibrate_with`: the static-only markers are appended to the walking labels,
    // so one index serves both trials (the walking frames simply lack the appended ones).
    let mut all = with_static_markers(&walking.labels, &static_markers.labels);
    // A landmark marker (epicondyle, malleolus, heel, toe) that neither file has is simply
    // missing: that is what functional methods are for. Tracked markers must still exist.
    let tracked = raw.tracking_marker_names();
    for n in raw.marker_names() {
        if !tracked.contains(&n) && !all.contains(&n) {
            all.push(n);
        }
    }
    let frames = if static_markers.labels == all {
        static_markers.frames.clone()
    } else {
        remap(&static_markers.frames, &static_markers.labels, &all)
    };
    let Resolved::Cast(set) = resolve(raw, &all, walking_file)? else {
        return Err(RecordingError::Parse {
            origin: walking_file.to_string(),
            message: format!(
                "`trial.calibration = \"{}\"` needs a marker set of tracked clusters; {:?} is \
                 Plug-in Gait, which calibrates from its static trial: use calibration = \
                 \"static\"",
                mode.name(),
                raw.name
            ),
        });
    };
    // The walking trial as its own static trial (the manifest's default) is said so in the
    // notes.
    let static_frames = (static_file != walking_file).then_some(frames.as_slice());
    let result = functional::calibrate(set, mode, &walking.frames, static_frames, &all, analysed);
    match result {
        Ok(c) => Ok((c.calibration, c.notes)),
        Err(FunctionalError::Static(error)) => Err(RecordingError::Calibration {
            file: static_file.to_string(),
            error,
        }),
        Err(error) => Err(RecordingError::Functional {
            file: walking_file.to_string(),
            error: Box::new(error),
        }),
    }
}

/// Calibrates `raw` on frames captured live (the subject standing), listed as `labels`;
/// `origin` names the source in errors.
pub fn calibrate_on_frames(
    raw: &RawMarkerSet,
    frames: &[Vec<[f64; 3]>],
    labels: &[String],
    origin: &str,
) -> Result<Calibration, RecordingError> {
    calibrate_on_frames_with(raw, &SubjectMeasurements::default(), frames, labels, origin)
}

/// [`calibrate_on_frames`] with the subject's measurements (see [`calibrate_with`]).
pub fn calibrate_on_frames_with(
    raw: &RawMarkerSet,
    measurements: &SubjectMeasurements,
    frames: &[Vec<[f64; 3]>],
    labels: &[String],
    origin: &str,
) -> Result<Calibration, RecordingError> {
    let set = resolve(raw, labels, origin)?;
    calibrate_resolved(set, measurements, frames, labels, origin)
}

/// Each leg's standing knee alignment on the static trial
/// ([`crate::calibration::static_alignment`]), its frames put in the walking labels' layout
/// with the static-only markers appended, as the calibration was.
fn standing_alignment(
    calibration: &Calibration,
    static_markers: &MarkerData,
    labels: &[String],
) -> [Option<KneeAlignment>; 2] {
    let all = with_static_markers(labels, &static_markers.labels);
    let frames = if static_markers.labels == all {
        std::borrow::Cow::Borrowed(&static_markers.frames)
    } else {
        std::borrow::Cow::Owned(remap(&static_markers.frames, &static_markers.labels, &all))
    };
    crate::calibration::static_alignment(calibration, &frames)
}

/// One note per analysed leg with its standing knee alignment and knee landmarks' width:
/// what a clinician checks against a radiograph.
fn alignment_notes(
    calibration: &Calibration,
    standing_knee: &[Option<KneeAlignment>; 2],
    static_file: &str,
    legs: &[Leg],
) -> Vec<String> {
    legs.iter()
        .filter_map(|&leg| {
            let a = standing_knee[leg.index()]?;
            let width = calibration
                .knee_landmark_width_m(leg)
                .map(|w| format!("; knee landmarks {:.0} mm apart", w * 1e3))
                .unwrap_or_default();
            Some(format!(
                "{static_file}: standing {} knee {}{width} (reported, not applied: the joint \
                 centres already carry it)",
                leg.name(),
                a.describe()
            ))
        })
        .collect()
}

/// A marker set resolved against a list of labels.
enum Resolved {
    Cast(MarkerSet),
    PlugInGait {
        set: PigMarkerSet,
        /// The marker set's name, for errors.
        name: String,
    },
}

fn calibrate_resolved(
    set: Resolved,
    measurements: &SubjectMeasurements,
    frames: &[Vec<[f64; 3]>],
    labels: &[String],
    file: &str,
) -> Result<Calibration, RecordingError> {
    let failed = |error| RecordingError::Calibration {
        file: file.to_string(),
        error,
    };
    match set {
        Resolved::Cast(set) => Calibration::from_static(set, frames, labels).map_err(failed),
        Resolved::PlugInGait { set, name } => {
            let m = measurements.for_plug_in_gait(file, &name)?;
            Calibration::plug_in_gait(set, &m, frames, labels).map_err(failed)
        }
    }
}

fn resolve(raw: &RawMarkerSet, labels: &[String], file: &str) -> Result<Resolved, RecordingError> {
    let find = |names: &[String]| -> Result<Vec<usize>, RecordingError> {
        names
            .iter()
            .map(|n| {
                labels
                    .iter()
                    .position(|l| l == n)
                    .ok_or_else(|| RecordingError::UnknownMarker {
                        file: file.to_string(),
                        marker: n.clone(),
                        set: raw.name.clone(),
                    })
            })
            .collect()
    };
    let (pelvis, right, left) = match &raw.kind {
        RawKind::Cast {
            pelvis,
            right,
            left,
        } => (pelvis, right, left),
        RawKind::PlugInGait {
            pelvis,
            right,
            left,
        } => {
            let leg = |l: &RawPigLeg| -> Result<PigLegMarkers, RecordingError> {
                Ok(PigLegMarkers {
                    thigh: find(&l.thigh)?,
                    knee: find(&l.knee)?,
                    tibia: find(&l.tibia)?,
                    ankle: find(&l.ankle)?,
                    heel: find(&l.heel)?,
                    toe: find(&l.toe)?,
                })
            };
            return Ok(Resolved::PlugInGait {
                set: PigMarkerSet {
                    right_asis: find(&pelvis.right_asis)?,
                    left_asis: find(&pelvis.left_asis)?,
                    sacrum: find(&pelvis.sacrum)?,
                    legs: [leg(right)?, leg(left)?],
                },
                name: raw.name.clone(),
            });
        }
    };
    let leg = |l: &RawLeg| -> Result<LegMarkers, RecordingError> {
        Ok(LegMarkers {
            thigh_cluster: find(&l.thigh_cluster)?,
            knee_lateral: find(&l.knee_lateral)?,
            knee_medial: find(&l.knee_medial)?,
            shank_cluster: find(&l.shank_cluster)?,
            ankle_lateral: find(&l.ankle_lateral)?,
            ankle_medial: find(&l.ankle_medial)?,
            foot_cluster: find(&l.foot_cluster)?,
            heel: find(&l.heel)?,
            toe: find(&l.toe)?,
        })
    };
    let hip_centres_m = match (pelvis.hip_centre_right_m, pelvis.hip_centre_left_m) {
        (Some(r), Some(l)) => Some([r, l]),
        _ => None,
    };
    Ok(Resolved::Cast(MarkerSet {
        hip_centres_m,
        right_asis: find(&pelvis.right_asis)?,
        left_asis: find(&pelvis.left_asis)?,
        sacrum: find(&pelvis.sacrum)?,
        legs: [leg(right)?, leg(left)?],
    }))
}

/// Re-indexes a marker set resolved against one file's labels onto another file's labels
/// (the static and walking trials may list markers in different orders).
fn remap(frames: &[Vec<[f64; 3]>], from: &[String], to: &[String]) -> Vec<Vec<[f64; 3]>> {
    let index: Vec<Option<usize>> = to
        .iter()
        .map(|n| from.iter().position(|l| l == n))
        .collect();
    frames
        .iter()
        .map(|f| {
            index
                .iter()
                .map(|i| i.and_then(|i| f.get(i).copied()).unwrap_or([f64::NAN; 3]))
                .collect()
        })
        .collect()
}

impl Recording {
    /// Loads everything a manifest names and calibrates the subject, both legs.
    pub fn load(manifest_path: &Path) -> Result<Recording, RecordingError> {
        Recording::load_from(manifest_path, None)
    }

    /// [`Recording::load`], reading the manifest's data files (markers, static trial, forces)
    /// from `data_dir` when given, instead of beside the manifest. A marker-set file is still
    /// found beside the manifest: it belongs with the manifest, not with the data.
    pub fn load_from(
        manifest_path: &Path,
        data_dir: Option<&Path>,
    ) -> Result<Recording, RecordingError> {
        Recording::load_for(manifest_path, data_dir, &Leg::BOTH)
    }

    /// [`Recording::load_from`] for an analysis of `legs` only (the config's `subject.legs`):
    /// a functional or auto calibration then leaves a leg outside them invalid, with a note,
    /// when its joints cannot be found, instead of failing the trial.
    pub fn load_for(
        manifest_path: &Path,
        data_dir: Option<&Path>,
        legs: &[Leg],
    ) -> Result<Recording, RecordingError> {
        let manifest = Manifest::from_file(manifest_path)?;
        let manifest_dir = manifest_path.parent().unwrap_or_else(|| Path::new("."));
        let base = data_dir.unwrap_or(manifest_dir);
        let lab: LabConvention = manifest.trial.lab.into();
        let markers_path = base.join(&manifest.trial.markers);
        let forces_path = base.join(&manifest.trial.forces);
        let mut notes = Vec::new();
        let (markers, bundled_forces) = match read_markers(&markers_path, lab)? {
            Loaded::Markers(m) => (m, None),
            Loaded::Both(m, f, n) => {
                notes.extend(n);
                (m, Some(f))
            }
        };
        let forces = match bundled_forces {
            Some(f) if forces_path == markers_path => f,
            _ => {
                let (f, n) = read_forces(&forces_path, lab)?;
                notes.extend(n);
                f
            }
        };
        if forces.plates.len() > MAX_PLATES {
            return Err(RecordingError::TooManyPlates {
                file: forces_path.display().to_string(),
                count: forces.plates.len(),
            });
        }
        let static_path = manifest
            .trial
            .static_trial
            .as_ref()
            .map_or_else(|| markers_path.clone(), |p| base.join(p));
        let static_markers = if static_path == markers_path {
            markers.clone()
        } else {
            read_static_markers(&static_path, lab)?
        };
        let raw_set = load_marker_set(&manifest.trial.marker_set, manifest_dir)?;
        let calibration = match manifest.trial.calibration {
            CalibrationMode::Static => calibrate_with(
                &raw_set,
                &manifest.subject.measurements(),
                &static_markers,
                &static_path.display().to_string(),
                &markers.labels,
            )?,
            mode => {
                let (calibration, said) = calibrate_functional(
                    &raw_set,
                    mode,
                    &markers,
                    &markers_path.display().to_string(),
                    &static_markers,
                    &static_path.display().to_string(),
                    legs,
                )?;
                notes.extend(said);
                calibration
            }
        };
        // A walking trial standing in for its own static trial has no standing posture.
        let standing_knee = if static_path == markers_path {
            [None; 2]
        } else {
            standing_alignment(&calibration, &static_markers, &markers.labels)
        };
        notes.extend(alignment_notes(
            &calibration,
            &standing_knee,
            &static_path.display().to_string(),
            legs,
        ));
        let emg = match &manifest.emg {
            Some(section) => Some(read_emg(&markers_path, section)?),
            None => None,
        };
        let time_origin_s = markers
            .time_s
            .first()
            .copied()
            .unwrap_or(0.0)
            .min(forces.time_s.first().copied().unwrap_or(0.0));
        Ok(Recording {
            manifest,
            markers,
            forces,
            calibration,
            time_origin_s,
            notes,
            standing_knee,
            emg,
        })
    }

    /// The EMG as samples on the stream clock, one per analog sample; empty without `[emg]`.
    pub fn emg_samples(&self) -> Vec<EmgSample> {
        let Some(e) = &self.emg else {
            return Vec::new();
        };
        let channels = e.signal_v.len().min(MAX_EMG_CHANNELS);
        (0..e.time_s.len())
            .map(|k| {
                let mut s = EmgSample {
                    t_ns: self.stamp(e.time_s[k]),
                    signal_v: [0.0; MAX_EMG_CHANNELS],
                    valid: 0,
                };
                for c in 0..channels {
                    if let Some(&v) = e.signal_v[c].get(k) {
                        s.signal_v[c] = v;
                        s.valid |= 1 << c;
                    }
                }
                s
            })
            .collect()
    }

    /// The recording's own time (s) of a stream time stamp.
    pub fn recording_time_s(&self, t_ns: u64) -> f64 {
        self.time_origin_s + t_ns as f64 * 1e-9
    }

    fn stamp(&self, t_s: f64) -> u64 {
        (((t_s - self.time_origin_s) * 1e9).round().max(0.0)) as u64
    }

    /// The plate and kinematics frames in time order, seqs from 0. On a tie the pose goes
    /// first: a plate frame uses the newest pose *at or before* its time, so a pose stamped
    /// with the same instant must already be there, live (where genud drains poses when a
    /// plate frame arrives) as offline.
    pub fn samples(&self) -> Vec<TrialSample> {
        self.in_time_order()
            .map(|next| match next {
                Next::Plates(i) => TrialSample::Plates(self.plate_frame(i)),
                Next::Markers(k) => TrialSample::Kinematics(self.pose(k)),
            })
            .collect()
    }

    /// The kinematics frames alone, one per marker frame, in order: what `samples` carries
    /// between the plate frames.
    pub fn poses(&self) -> Vec<KinematicsFrame> {
        (0..self.markers.frames.len())
            .map(|k| self.pose(k))
            .collect()
    }

    fn pose(&self, k: usize) -> KinematicsFrame {
        self.calibration.poses(
            &self.markers.frames[k],
            k as u64,
            self.stamp(self.markers.time_s[k]),
        )
    }

    /// The layout of this recording's markers, for publishing them raw.
    pub fn marker_layout(&self) -> Result<MarkerLayout, LayoutError> {
        MarkerLayout::from_names(&self.markers.labels)
    }

    /// The plate frames and the raw marker frames under `layout` in time order, as
    /// [`Recording::samples`] orders plates and poses: what a mocap system and the plates
    /// would stream, for a tracker to turn into poses.
    pub fn marker_samples(&self, layout: MarkerLayout) -> impl Iterator<Item = ReplayItem> + '_ {
        self.in_time_order().map(move |next| match next {
            Next::Plates(i) => ReplayItem::Trial(TrialSample::Plates(self.plate_frame(i))),
            Next::Markers(k) => {
                let mut f =
                    MarkerFrame::for_layout(&layout, k as u64, self.stamp(self.markers.time_s[k]));
                for (i, p) in self.markers.frames[k].iter().enumerate() {
                    f.set(i, *p);
                }
                ReplayItem::Markers(f)
            }
        })
    }

    /// Plate frame `i`, seq `i`.
    fn plate_frame(&self, i: usize) -> ForcePlateFrame {
        let plates = self.forces.plates.len().min(MAX_PLATES);
        let mut f = ForcePlateFrame {
            seq: i as u64,
            t_ns: self.stamp(self.forces.time_s[i]),
            plate_count: plates as u32,
            ..ForcePlateFrame::default()
        };
        for (p, series) in self.forces.plates.iter().take(plates).enumerate() {
            f.plates[p] = PlateReading {
                force_n: series.force_n.get(i).copied().unwrap_or([f64::NAN; 3]),
                cop_m: series.cop_m.get(i).copied().unwrap_or([f64::NAN; 3]),
                free_moment_nm: series.free_moment_nm.get(i).copied().unwrap_or(f64::NAN),
                flags: 0,
                reserved: 0,
            };
        }
        f
    }

    /// Plate and marker frame indices merged by time; on a tie the marker frame first.
    fn in_time_order(&self) -> impl Iterator<Item = Next> + '_ {
        let (mut i, mut k) = (0usize, 0usize);
        std::iter::from_fn(move || {
            let tp = self.forces.time_s.get(i);
            let tk = self.markers.time_s.get(k);
            let take_plate = match (tp, tk) {
                (None, None) => return None,
                (Some(_), None) => true,
                (None, Some(_)) => false,
                (Some(a), Some(b)) => a < b,
            };
            Some(if take_plate {
                i += 1;
                Next::Plates(i - 1)
            } else {
                k += 1;
                Next::Markers(k - 1)
            })
        })
    }
}

/// The next frame of a recording, by index into its plate or marker series.
enum Next {
    Plates(usize),
    Markers(usize),
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    const MANIFEST: &str = r#"[trial]
name = "walk"
markers = "walk.trc"
forces = "walk.mot"
lab = "y_up_opensim"
marker_set = "opensim-subject01"

[subject]
mass_kg = 67.0
height_m = 1.72
[subject.knee]
medial_offset_mm = 23
lateral_offset_mm = 17
plateau_tilt_deg = -1.5

[plates]
mapping = ["right", "left"]

[weights]
hamstrings = 2
gastrocnemius = 1.5
"#;

    #[test]
    fn a_manifests_emg_wiring_reaches_the_config_and_too_many_channels_are_refused() {
        let emg = "\n[emg]\nleg = \"left\"\n[emg.muscles]\ngmed = [\"gluteus_medius\"]\n";
        let m = Manifest::from_toml(&format!("{MANIFEST}{emg}"), "t.toml").unwrap();
        let mut cfg = Config::default();
        m.apply_to(&mut cfg);
        assert_eq!(cfg.emg.leg, Some(LegName::Left));
        assert_eq!(cfg.emg.muscles["gmed"], vec!["gluteus_medius".to_string()]);
        let many: String = (0..=MAX_EMG_CHANNELS)
            .map(|k| format!("ch{k} = [\"soleus\"]\n"))
            .collect();
        let text = format!("{MANIFEST}\n[emg]\nleg = \"left\"\n[emg.muscles]\n{many}");
        let e = Manifest::from_toml(&text, "t.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`emg.muscles`: 17 channels; genu carries at most 16"),
            "{e}"
        );
    }

    #[test]
    fn a_manifests_knee_and_weights_reach_the_config_and_the_subject() {
        let m = Manifest::from_toml(MANIFEST, "t.toml").unwrap();
        let mut cfg = Config::default();
        cfg.weights.insert("soleus".into(), 4.0);
        m.apply_to(&mut cfg);
        assert_eq!(cfg.subject.knee.medial_offset_mm, 23.0);
        assert_eq!(cfg.subject.knee.lateral_offset_mm, 17.0);
        assert_eq!(cfg.subject.knee.plateau_tilt_deg, -1.5);
        // `[weights]` replaces the config's as a whole, as a subject file's does.
        assert_eq!(cfg.weights.len(), 2);
        assert_eq!(cfg.weights["hamstrings"], 2.0);
        let s = m.subject_settings();
        assert_eq!(s.knee, Some(cfg.subject.knee.clone()));
        assert_eq!(s.weights.as_ref(), Some(&cfg.weights));
        // And they travel on P/subject: what genud reads back is what the manifest says.
        let wire = s.to_wire(7, "t.toml").unwrap();
        let back = SubjectSettings::from_wire(&wire, "P/subject").unwrap();
        assert_eq!(back, s);
        // A subject file read from the same manifest says the same (except `[trial]`).
        let as_subject = SubjectSettings::from_toml(MANIFEST, "t.toml").unwrap();
        assert_eq!(as_subject.knee, s.knee);
        assert_eq!(as_subject.weights, s.weights);
    }

    #[test]
    fn a_manifest_without_them_leaves_the_config_s() {
        let text = MANIFEST.replace("[subject.knee]", "[x]");
        let text = &text[..text.find("[x]").unwrap()];
        let text = format!("{text}[plates]\nmapping = \"auto\"\n");
        let m = Manifest::from_toml(&text, "t.toml").unwrap();
        let mut cfg = Config::default();
        cfg.subject.knee.medial_offset_mm = 25.0;
        cfg.weights.insert("soleus".into(), 4.0);
        m.apply_to(&mut cfg);
        assert_eq!(cfg.subject.knee.medial_offset_mm, 25.0);
        assert_eq!(cfg.weights["soleus"], 4.0);
    }

    #[test]
    fn a_manifests_knee_out_of_range_is_genuds_message_with_the_manifests_line() {
        let text = MANIFEST.replace("lateral_offset_mm = 17", "lateral_offset_mm = 0");
        let err = Manifest::from_toml(&text, "t.toml")
            .unwrap_err()
            .to_string();
        assert_eq!(
            err,
            "t.toml:13: invalid value for `subject.knee.lateral_offset_mm`: must be > 0 and ≤ 60, got 0"
        );
        let text = MANIFEST.replace("plateau_tilt_deg = -1.5", "plateau_tilt_deg = 25");
        let err = Manifest::from_toml(&text, "t.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("t.toml:14:") && err.contains("±20°"), "{err}");
        let text = MANIFEST.replace("hamstrings = 2", "hamstrings = 0");
        let err = Manifest::from_toml(&text, "t.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("weights.hamstrings"), "{err}");
        let text = MANIFEST.replace("plateau_tilt_deg", "plateau_tilt");
        let err = Manifest::from_toml(&text, "t.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("plateau_tilt"), "{err}");
    }
}
