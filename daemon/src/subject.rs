//! A session's subject: the settings a `P/subject` message carries, how a publisher builds the
//! message from TOML, and how genud turns it into the configuration it runs the session with.
//!
//! Owns the mapping between [`Subject`] (the wire, fixed capacity) and [`SubjectSettings`]
//! (what is given, as the config file writes it). Assumes the base configuration is valid:
//! [`config_for`] applies the given settings over it and validates the result with the same
//! checks as a config file, so a subject can never put genud where its TOML could not.

use std::collections::BTreeMap;

use serde::Deserialize;

use genu_schemas::subject::{
    self, LEGS_LEFT, LEGS_RIGHT, MAX_SUBJECT_WEIGHTS, MuscleWeight, PLATE_TO_LEFT, PLATE_TO_NONE,
    PLATE_TO_RIGHT, SUBJECT_ALL, SUBJECT_HEIGHT, SUBJECT_KNEE, SUBJECT_LEGS, SUBJECT_MASS,
    SUBJECT_PLATE_MAPPING, SUBJECT_WEIGHTS, Subject,
};
use genu_schemas::{MAX_PLATES, subject::pad_str};

use crate::config::{
    CONFIG_FILE, Config, ConfigError, KneeConfig, LegName, PlateMapping, PlateTarget,
};
use crate::source_error::SourceError;

/// Why a subject could not be sent or applied.
#[derive(Debug, thiserror::Error)]
pub enum SubjectError {
    /// A subject file could not be read or parsed, or the settings, applied over genud's
    /// configuration, fail its checks: the config file's own errors.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A setting does not fit the wire or is not a subject's.
    #[error("{origin}: `{key}` {message}")]
    Field {
        /// File or stream.
        origin: String,
        /// Dotted key.
        key: String,
        /// What is wrong and what would fit.
        message: String,
    },
}

/// A subject file: `[subject]` (name, mass, height, legs, `[subject.knee]`), `[plates]
/// mapping` and `[weights]`, keyed as in genud's configuration. A trial manifest reads as one
/// too: its `[trial]` table is ignored.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct SubjectFile {
    #[serde(default)]
    subject: SubjectTable,
    #[serde(default)]
    plates: PlatesTable,
    weights: Option<BTreeMap<String, f64>>,
    #[serde(default, rename = "trial")]
    _trial: Option<toml::Table>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct SubjectTable {
    name: Option<String>,
    mass_kg: Option<f64>,
    height_m: Option<f64>,
    legs: Option<Vec<LegName>>,
    knee: Option<KneeConfig>,
    // The subject measurements a marker model needs (Plug-in Gait), which a trial manifest's
    // or `genu track`'s subject file carries beside these: genu's client reads and checks
    // them (`genu_client::body::marker_sets::SubjectMeasurements`); they mean nothing to genud.
    #[serde(default, rename = "leg_length_mm")]
    _leg_length_mm: Option<toml::Value>,
    #[serde(default, rename = "knee_width_mm")]
    _knee_width_mm: Option<toml::Value>,
    #[serde(default, rename = "ankle_width_mm")]
    _ankle_width_mm: Option<toml::Value>,
    #[serde(default, rename = "marker_diameter_mm")]
    _marker_diameter_mm: Option<toml::Value>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct PlatesTable {
    mapping: Option<PlateMapping>,
}

/// What a subject sets; `None` leaves genud's own setting.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SubjectSettings {
    /// The subject's name or code (≤ 32 bytes of UTF-8).
    pub name: String,
    /// Body mass, kg.
    pub mass_kg: Option<f64>,
    /// Body height, m.
    pub height_m: Option<f64>,
    /// Legs to compute.
    pub legs: Option<Vec<LegName>>,
    /// Plate-to-leg mapping.
    pub plate_mapping: Option<PlateMapping>,
    /// Contact-point geometry.
    pub knee: Option<KneeConfig>,
    /// Static-optimisation weights; replace genud's `[weights]` as a whole.
    pub weights: Option<BTreeMap<String, f64>>,
}

impl SubjectSettings {
    /// Reads a subject file (or a trial manifest).
    pub fn from_file(path: &std::path::Path) -> Result<SubjectSettings, SubjectError> {
        let text = SourceError::read_to_string(path, CONFIG_FILE).map_err(ConfigError::from)?;
        SubjectSettings::from_toml(&text, &path.display().to_string())
    }

    /// Parses a subject file.
    pub fn from_toml(text: &str, origin: &str) -> Result<SubjectSettings, SubjectError> {
        let f: SubjectFile = toml::from_str(text).map_err(|e| {
            ConfigError::from(SourceError::parse(
                origin,
                crate::config::toml_error_line(text, &e),
            ))
        })?;
        Ok(SubjectSettings {
            name: f.subject.name.unwrap_or_default(),
            mass_kg: f.subject.mass_kg,
            height_m: f.subject.height_m,
            legs: f.subject.legs,
            plate_mapping: f.plates.mapping,
            knee: f.subject.knee,
            weights: f.weights,
        })
    }

    /// The `P/subject` message for session `session_id`. `origin` names the source in errors.
    pub fn to_wire(&self, session_id: u64, origin: &str) -> Result<Subject, SubjectError> {
        let field = |key: &str, message: String| SubjectError::Field {
            origin: origin.to_string(),
            key: key.to_string(),
            message,
        };
        let mut s = Subject {
            session_id,
            name: pad_str(&self.name).ok_or_else(|| {
                field(
                    "subject.name",
                    format!(
                        "must be at most {} bytes without NUL, got {:?}",
                        subject::SUBJECT_NAME_BYTES,
                        self.name
                    ),
                )
            })?,
            ..Subject::default()
        };
        if let Some(m) = self.mass_kg {
            s.given |= SUBJECT_MASS;
            s.mass_kg = m;
        }
        if let Some(h) = self.height_m {
            s.given |= SUBJECT_HEIGHT;
            s.height_m = h;
        }
        if let Some(legs) = &self.legs {
            s.given |= SUBJECT_LEGS;
            for leg in legs {
                s.legs |= match leg {
                    LegName::Right => LEGS_RIGHT,
                    LegName::Left => LEGS_LEFT,
                };
            }
        }
        if let Some(mapping) = &self.plate_mapping {
            s.given |= SUBJECT_PLATE_MAPPING;
            plate_mapping_to_wire(mapping, &mut s, &field)?;
        }
        if let Some(k) = &self.knee {
            s.given |= SUBJECT_KNEE;
            s.medial_offset_mm = k.medial_offset_mm;
            s.lateral_offset_mm = k.lateral_offset_mm;
            s.plateau_tilt_deg = k.plateau_tilt_deg;
        }
        if let Some(weights) = &self.weights {
            s.given |= SUBJECT_WEIGHTS;
            weights_to_wire(weights, &mut s, &field)?;
        }
        Ok(s)
    }

    /// What a `P/subject` message sets. `origin` names the source in errors.
    pub fn from_wire(s: &Subject, origin: &str) -> Result<SubjectSettings, SubjectError> {
        let field = |key: &str, message: String| SubjectError::Field {
            origin: origin.to_string(),
            key: key.to_string(),
            message,
        };
        if s.given & !SUBJECT_ALL != 0 {
            return Err(field(
                "given",
                format!(
                    "has bits {:#x} that genu-schemas' Subject/v1 does not define",
                    s.given & !SUBJECT_ALL
                ),
            ));
        }
        let given = |bit: u32| s.given & bit != 0;
        let name = subject::padded_str(&s.name)
            .ok_or_else(|| field("subject.name", "is not UTF-8".into()))?;
        let legs = if given(SUBJECT_LEGS) {
            let mut legs = Vec::new();
            if s.legs & LEGS_RIGHT != 0 {
                legs.push(LegName::Right);
            }
            if s.legs & LEGS_LEFT != 0 {
                legs.push(LegName::Left);
            }
            Some(legs)
        } else {
            None
        };
        let plate_mapping = if given(SUBJECT_PLATE_MAPPING) {
            Some(plate_mapping_from_wire(s, &field)?)
        } else {
            None
        };
        let weights = if given(SUBJECT_WEIGHTS) {
            Some(weights_from_wire(s, &field)?)
        } else {
            None
        };
        Ok(SubjectSettings {
            name: name.to_string(),
            mass_kg: given(SUBJECT_MASS).then_some(s.mass_kg),
            height_m: given(SUBJECT_HEIGHT).then_some(s.height_m),
            legs,
            plate_mapping,
            knee: given(SUBJECT_KNEE).then_some(KneeConfig {
                medial_offset_mm: s.medial_offset_mm,
                lateral_offset_mm: s.lateral_offset_mm,
                plateau_tilt_deg: s.plateau_tilt_deg,
            }),
            weights,
        })
    }

    /// Checks what is given as genud checks its own configuration: applied over the default
    /// configuration and validated there, so a trial manifest's `[subject.knee]` or
    /// `[weights]` is refused with the config file's own message and line (`text` is the
    /// source, to find the line). Weight names are checked against the muscle model only
    /// where the model is loaded (genud, `genu analyze`).
    pub fn validate(&self, text: &str, origin: &str) -> Result<(), SubjectError> {
        let mut cfg = Config::default();
        self.apply_to(&mut cfg);
        cfg.validate(text, origin)?;
        Ok(())
    }

    /// Sets what is given in `cfg`.
    pub fn apply_to(&self, cfg: &mut Config) {
        if let Some(m) = self.mass_kg {
            cfg.subject.mass_kg = m;
        }
        if let Some(h) = self.height_m {
            cfg.subject.height_m = h;
        }
        if let Some(legs) = &self.legs {
            cfg.subject.legs = legs.clone();
        }
        if let Some(mapping) = &self.plate_mapping {
            cfg.plates.mapping = mapping.clone();
        }
        if let Some(k) = &self.knee {
            cfg.subject.knee = k.clone();
        }
        if let Some(w) = &self.weights {
            cfg.weights = w.clone();
        }
    }
}

/// A fixed plate mapping into `s` (`"auto"` is no plates listed).
fn plate_mapping_to_wire(
    mapping: &PlateMapping,
    s: &mut Subject,
    field: &dyn Fn(&str, String) -> SubjectError,
) -> Result<(), SubjectError> {
    if let PlateMapping::Fixed(targets) = mapping {
        if targets.is_empty() || targets.len() > MAX_PLATES {
            return Err(field(
                "plates.mapping",
                format!(
                    "must list 1–{MAX_PLATES} plates (or be \"auto\"), got {}",
                    targets.len()
                ),
            ));
        }
        s.plate_count = targets.len() as u8;
        for (slot, t) in s.plate_mapping.iter_mut().zip(targets) {
            *slot = match t {
                PlateTarget::Right => PLATE_TO_RIGHT,
                PlateTarget::Left => PLATE_TO_LEFT,
                PlateTarget::None => PLATE_TO_NONE,
            };
        }
    }
    Ok(())
}

/// `[weights]` into `s`: at most [`MAX_SUBJECT_WEIGHTS`], names that fit the wire.
fn weights_to_wire(
    weights: &BTreeMap<String, f64>,
    s: &mut Subject,
    field: &dyn Fn(&str, String) -> SubjectError,
) -> Result<(), SubjectError> {
    if weights.len() > MAX_SUBJECT_WEIGHTS {
        return Err(field(
            "weights",
            format!(
                "a subject carries at most {MAX_SUBJECT_WEIGHTS} weights, got {}",
                weights.len()
            ),
        ));
    }
    s.weight_count = weights.len() as u8;
    for (slot, (name, w)) in s.weights.iter_mut().zip(weights) {
        *slot = MuscleWeight {
            name: pad_str(name).ok_or_else(|| {
                field(
                    &format!("weights.{name}"),
                    format!(
                        "names at most {} bytes on the wire",
                        subject::WEIGHT_NAME_BYTES
                    ),
                )
            })?,
            weight: *w,
        };
    }
    Ok(())
}

/// The plate mapping `s` gives: none listed is `"auto"`.
fn plate_mapping_from_wire(
    s: &Subject,
    field: &dyn Fn(&str, String) -> SubjectError,
) -> Result<PlateMapping, SubjectError> {
    if s.plate_count == 0 {
        return Ok(PlateMapping::Auto);
    }
    let n = usize::from(s.plate_count);
    if n > MAX_PLATES {
        return Err(field(
            "plates.mapping",
            format!("lists {n} plates, more than the {MAX_PLATES} a frame carries"),
        ));
    }
    let targets = s.plate_mapping[..n]
        .iter()
        .map(|&code| match code {
            PLATE_TO_RIGHT => Ok(PlateTarget::Right),
            PLATE_TO_LEFT => Ok(PlateTarget::Left),
            PLATE_TO_NONE => Ok(PlateTarget::None),
            other => Err(field(
                "plates.mapping",
                format!("has target code {other}; 0 none, 1 right, 2 left"),
            )),
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(PlateMapping::Fixed(targets))
}

/// The weights `s` gives, by muscle or group name.
fn weights_from_wire(
    s: &Subject,
    field: &dyn Fn(&str, String) -> SubjectError,
) -> Result<BTreeMap<String, f64>, SubjectError> {
    if usize::from(s.weight_count) > MAX_SUBJECT_WEIGHTS {
        return Err(field(
            "weights",
            format!(
                "counts {} weights, more than the {MAX_SUBJECT_WEIGHTS} it holds",
                s.weight_count
            ),
        ));
    }
    let mut map = BTreeMap::new();
    for (name, w) in s.weights() {
        if name.is_empty() {
            return Err(field("weights", "has an empty or non-UTF-8 name".into()));
        }
        map.insert(name.to_string(), w);
    }
    Ok(map)
}

/// genud's configuration for a session of subject `s`: `base` with what `s` gives, checked
/// as a config file would be (errors name the key, from `P/subject`).
pub fn config_for(base: &Config, s: &Subject) -> Result<Config, SubjectError> {
    const ORIGIN: &str = "P/subject";
    let settings = SubjectSettings::from_wire(s, ORIGIN)?;
    let mut cfg = base.clone();
    settings.apply_to(&mut cfg);
    cfg.validate("", ORIGIN)?;
    Ok(cfg)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    const FILE: &str = r#"
[trial]
name = "ignored here"

[subject]
name = "S07"
mass_kg = 81.5
height_m = 1.83
legs = ["left"]
[subject.knee]
medial_offset_mm = 22
lateral_offset_mm = 18
plateau_tilt_deg = 3

[plates]
mapping = ["left", "none"]

[weights]
hamstrings = 2.5
"#;

    #[test]
    fn a_subject_file_round_trips_through_the_wire() {
        let settings = SubjectSettings::from_toml(FILE, "s.toml").unwrap();
        let wire = settings.to_wire(42, "s.toml").unwrap();
        assert_eq!(wire.session_id, 42);
        assert_eq!(wire.given, SUBJECT_ALL);
        assert_eq!(wire.name(), "S07");
        let back = SubjectSettings::from_wire(&wire, "P/subject").unwrap();
        assert_eq!(back, settings);
    }

    #[test]
    fn a_manifest_with_plug_in_gait_measurements_reads_as_a_subject_file() {
        // The measurements are the client's (marker calibration); genud reads past them.
        let text = "[trial]\nname = \"t\"\n[subject]\nmass_kg = 74.0\nleg_length_mm = 920\n\
                    knee_width_mm = [102, 104]\nankle_width_mm = 70\nmarker_diameter_mm = 14\n";
        let settings = SubjectSettings::from_toml(text, "trial.toml").unwrap();
        assert_eq!(settings.mass_kg, Some(74.0));
        assert!(SubjectSettings::from_toml("[subject]\nknee_widht_mm = 1\n", "t").is_err());
    }

    #[test]
    fn what_is_not_given_stays_as_genud_has_it() {
        let mut base = Config::default();
        base.subject.knee.medial_offset_mm = 25.0;
        base.weights.insert("gastrocnemius".into(), 3.0);
        let settings = SubjectSettings {
            name: "S02".into(),
            mass_kg: Some(55.0),
            plate_mapping: Some(PlateMapping::Auto),
            ..SubjectSettings::default()
        };
        let cfg = config_for(&base, &settings.to_wire(1, "t").unwrap()).unwrap();
        assert_eq!(cfg.subject.mass_kg, 55.0);
        assert_eq!(cfg.subject.height_m, base.subject.height_m);
        assert_eq!(cfg.subject.knee.medial_offset_mm, 25.0);
        assert_eq!(cfg.weights, base.weights);
        assert_eq!(cfg.plates.mapping, PlateMapping::Auto);
    }

    #[test]
    fn an_implausible_subject_is_refused_with_its_key() {
        let settings = SubjectSettings {
            mass_kg: Some(-3.0),
            ..SubjectSettings::default()
        };
        let err = config_for(&Config::default(), &settings.to_wire(1, "t").unwrap()).unwrap_err();
        let text = err.to_string();
        assert!(
            text.contains("P/subject") && text.contains("subject.mass_kg"),
            "{text}"
        );
        let mut wire = Subject {
            given: SUBJECT_PLATE_MAPPING,
            plate_count: 2,
            ..Subject::default()
        };
        wire.plate_mapping[1] = 9;
        let text = config_for(&Config::default(), &wire)
            .unwrap_err()
            .to_string();
        assert!(
            text.contains("plates.mapping") && text.contains('9'),
            "{text}"
        );
        wire.given = 1 << 20;
        assert!(config_for(&Config::default(), &wire).is_err());
    }

    #[test]
    fn a_subject_knee_out_of_range_gets_the_config_files_message_and_line() {
        let text = "[subject]\nmass_kg = 70\n[subject.knee]\nmedial_offset_mm = 75\n";
        let settings = SubjectSettings::from_toml(text, "s.toml").unwrap();
        let err = settings.validate(text, "s.toml").unwrap_err().to_string();
        let mut cfg = Config::default();
        settings.apply_to(&mut cfg);
        assert_eq!(err, cfg.validate(text, "s.toml").unwrap_err().to_string());
        assert!(
            err.starts_with("s.toml:4:") && err.contains("subject.knee.medial_offset_mm"),
            "{err}"
        );
        let text = "[weights]\nhamstrings = -1\n";
        let settings = SubjectSettings::from_toml(text, "s.toml").unwrap();
        let err = settings.validate(text, "s.toml").unwrap_err().to_string();
        assert!(
            err.contains("s.toml:2:") && err.contains("weights.hamstrings"),
            "{err}"
        );
        assert!(
            SubjectSettings::from_toml(FILE, "s.toml")
                .unwrap()
                .validate(FILE, "s")
                .is_ok()
        );
    }

    #[test]
    fn what_the_wire_cannot_hold_is_an_error_that_names_it() {
        let long = SubjectSettings {
            name: "x".repeat(40),
            ..SubjectSettings::default()
        };
        assert!(
            long.to_wire(1, "f.toml")
                .unwrap_err()
                .to_string()
                .contains("subject.name")
        );
        let many = SubjectSettings {
            weights: Some((0..20).map(|i| (format!("m{i}"), 1.0)).collect()),
            ..SubjectSettings::default()
        };
        assert!(
            many.to_wire(1, "f")
                .unwrap_err()
                .to_string()
                .contains("weights")
        );
        let unknown = SubjectSettings::from_toml("[subject]\nmodel = \"x.json\"\n", "f.toml");
        assert!(unknown.unwrap_err().to_string().contains("model"));
    }
}
