//! Marker sets: the presets shipped with genu (`client/markersets/*.toml`, embedded) or a
//! TOML file of marker names, the subject measurements a marker model may need, and a set
//! resolved against any list of labels, a file's or a live stream's.
//!
//! Owns the marker-set file format (docs/recordings.md) and every error a set's names can
//! fail against a file. Which calibration a set then gets is `crate::body::marker_calibration`'s.

use std::path::Path;

use serde::Deserialize;

use genu_daemon::config::toml_error_line;

use crate::body::calibration::{
    CalibrationError, LegMarkers, MarkerSet, PigLegMarkers, PigMarkerSet, PigMeasurements,
};
use crate::body::joint_centres::FunctionalError;
use crate::formats::file::{FileError, read_text};
use crate::formats::trial::ReadError;

/// Why a marker set could not be had, resolved or calibrated.
#[derive(Debug, thiserror::Error)]
pub enum MarkerSetError {
    /// The marker-set file (or a subject file, or a static trial) could not be read or parsed.
    #[error(transparent)]
    File(#[from] FileError),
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

impl From<ReadError> for MarkerSetError {
    fn from(e: ReadError) -> Self {
        MarkerSetError::File(FileError::Data(e))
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

/// Plug-in Gait's marker diameter when none is given, mm (Vicon's default marker).
pub const DEFAULT_MARKER_DIAMETER_MM: f64 = 14.0;

impl SubjectMeasurements {
    /// The measurements in a subject file's (or a trial manifest's) `[subject]`, for `genu
    /// track --subject-settings`. The rest of the file is genud's to check.
    pub fn from_file(path: &Path) -> Result<SubjectMeasurements, MarkerSetError> {
        let text = read_text(path, "subject file")?;
        SubjectMeasurements::from_toml(&text, &path.display().to_string())
    }

    /// Parses a subject file's `[subject]` measurements; other keys are left alone.
    pub fn from_toml(text: &str, origin: &str) -> Result<SubjectMeasurements, MarkerSetError> {
        #[derive(Deserialize)]
        struct File {
            #[serde(default)]
            subject: SubjectMeasurements,
        }
        let f: File = toml::from_str(text)
            .map_err(|e| FileError::parse(origin, toml_error_line(text, &e)))?;
        f.subject.check(origin)?;
        Ok(f.subject)
    }

    /// Each given measurement within what a person measures (mm), else an error naming it.
    pub(crate) fn check(&self, origin: &str) -> Result<(), MarkerSetError> {
        let bad = |key: &str, message: String| -> MarkerSetError {
            FileError::parse(origin, format!("`subject.{key}`: {message}")).into()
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
    pub(crate) fn for_plug_in_gait(
        &self,
        file: &str,
        set: &str,
    ) -> Result<PigMeasurements, MarkerSetError> {
        let need = |value: Option<Sides>, key: &'static str, what: &'static str| {
            value
                .map(|v| v.both())
                .ok_or_else(|| MarkerSetError::MissingMeasurement {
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

/// A marker set by marker names (a preset or a TOML file), before it is resolved against the
/// labels of a file or a live stream.
#[derive(Debug)]
pub struct RawMarkerSet {
    pub(crate) name: String,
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
        include_str!("../../markersets/opensim-subject01.toml"),
    ),
    (
        "vicon-walking",
        include_str!("../../markersets/vicon-walking.toml"),
    ),
    (
        "plug-in-gait",
        include_str!("../../markersets/plug-in-gait.toml"),
    ),
    (
        "nih-knee-loads",
        include_str!("../../markersets/nih-knee-loads.toml"),
    ),
];

fn parse_marker_set(text: &str, origin: &str) -> Result<RawMarkerSet, MarkerSetError> {
    let parse_error = |e: toml::de::Error| FileError::parse(origin, toml_error_line(text, &e));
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

/// The marker set called `name`: a preset (`PRESETS`) or a TOML file relative to `base`.
pub fn load_marker_set(name: &str, base: &Path) -> Result<RawMarkerSet, MarkerSetError> {
    if let Some((_, text)) = PRESETS.iter().find(|(n, _)| *n == name) {
        return parse_marker_set(text, &format!("marker set preset {name}"));
    }
    let path = base.join(name);
    let text = read_text(&path, "marker set")?;
    parse_marker_set(&text, &path.display().to_string())
}

/// A marker set resolved against a list of labels.
pub(crate) enum Resolved {
    Cast(MarkerSet),
    PlugInGait {
        set: PigMarkerSet,
        /// The marker set's name, for errors.
        name: String,
    },
}

pub(crate) fn resolve(
    raw: &RawMarkerSet,
    labels: &[String],
    file: &str,
) -> Result<Resolved, MarkerSetError> {
    let find = |names: &[String]| -> Result<Vec<usize>, MarkerSetError> {
        names
            .iter()
            .map(|n| {
                labels
                    .iter()
                    .position(|l| l == n)
                    .ok_or_else(|| MarkerSetError::UnknownMarker {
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
            let leg = |l: &RawPigLeg| -> Result<PigLegMarkers, MarkerSetError> {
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
    let leg = |l: &RawLeg| -> Result<LegMarkers, MarkerSetError> {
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
pub(crate) fn remap(
    frames: &[Vec<[f64; 3]>],
    from: &[String],
    to: &[String],
) -> Vec<Vec<[f64; 3]>> {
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
