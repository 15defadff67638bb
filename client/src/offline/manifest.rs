//! Trial manifests (`TRIAL.toml`, docs/recordings.md): the files of a trial, its lab
//! convention, marker set and calibration, the subject, the plate mapping, `[weights]` and
//! the EMG channels.
//!
//! Owns the manifest schema and its checks; genud's own `[subject.knee]` and `[weights]` are
//! checked by the daemon's `SubjectSettings`. Paths in a manifest are relative to the
//! manifest. Loading the files it names is `crate::offline::recording`'s job.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use genu_daemon::config::{Config, KneeConfig, LegName, PlateMapping, toml_error_line};
use genu_daemon::emg::MAX_EMG_CHANNELS;
use genu_daemon::subject::SubjectSettings;

use crate::body::joint_centres::CalibrationMode;
use crate::body::marker_sets::{Sides, SubjectMeasurements};
use crate::formats::file::{FileError, read_text};
use crate::formats::trial::LabConvention;
use genu_daemon::subject::SubjectError;
use genu_schemas::MAX_PLATES;

use crate::body::marker_sets::MarkerSetError;
use crate::formats::trial::ReadError;

/// Why a trial could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The manifest or a file it names could not be read or parsed.
    #[error(transparent)]
    File(#[from] FileError),
    /// The marker set could not be had, resolved or calibrated.
    #[error(transparent)]
    MarkerSet(#[from] MarkerSetError),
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
}

impl From<ReadError> for RecordingError {
    fn from(e: ReadError) -> Self {
        RecordingError::File(FileError::Data(e))
    }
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

impl Manifest {
    /// Reads a manifest.
    pub fn from_file(path: &Path) -> Result<Manifest, RecordingError> {
        let text = read_text(path, "trial manifest")?;
        Manifest::from_toml(&text, &path.display().to_string())
    }

    /// Parses a manifest.
    pub fn from_toml(text: &str, origin: &str) -> Result<Manifest, RecordingError> {
        let m: Manifest = toml::from_str(text)
            .map_err(|e| FileError::parse(origin, toml_error_line(text, &e)))?;
        let bad = |key: &str, message: String| -> RecordingError {
            FileError::parse(origin, format!("`{key}`: {message}")).into()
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
