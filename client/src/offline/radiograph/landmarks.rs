//! The landmark file (`LANDMARKS.toml`): what a planner clicked on an anterior–posterior
//! long-leg radiograph (and, for Minns, a lateral one), read into the models' frame.
//!
//! Owns the file format, the image-to-model transform and every check a person's clicks can
//! fail: a missing or misplaced landmark, three collinear circle points, a side or image
//! orientation that contradicts the landmarks. Each error names the file and the landmark.
//! The landmark names and definitions are the study's Table 3 (Asseln et al. 2020,
//! `docs/radiograph.md`); the model frame is `u` toward the leg's medial side and `z` up, in
//! metres, so a left leg and a right leg give the same numbers.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;

use super::plane::{P2, circle_centre};

/// Standard gravity, m/s², for body weight from mass.
pub const GRAVITY_M_S2: f64 = 9.81;

/// The leg the landmarks belong to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// The right leg.
    Right,
    /// The left leg.
    Left,
}

impl Side {
    /// "right" or "left".
    pub fn name(self) -> &'static str {
        match self {
            Side::Right => "right",
            Side::Left => "left",
        }
    }
}

/// A landmark of the study's Table 3, plus the contralateral hip centre that places the
/// body's midline when the radiograph shows both hips.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
pub enum Mark {
    /// Lateral point of the talar dome (the ankle centre is its midpoint with `CM`).
    CL,
    /// Medial point of the talar dome.
    CM,
    /// Centre of the knee joint.
    G,
    /// Centre of the hip joint (a point, or three points on the femoral head's rim).
    H,
    /// Midpoint of the distal femoral shaft (the femur's anatomical axis runs F → G).
    F,
    /// Centre of curvature of the lateral femoral condyle.
    CA,
    /// Centre of curvature of the medial femoral condyle.
    CB,
    /// Lateral tibiofemoral contact point.
    A,
    /// Medial tibiofemoral contact point.
    B,
    /// Most medial point of the tibial plateau.
    PTM,
    /// Most lateral point of the tibial plateau.
    PTL,
    /// Most lateral point of the femoral condyles.
    PFL,
    /// Most medial point of the femoral condyles.
    PFM,
    /// Most proximolateral point of the tibial plateau.
    TL,
    /// Most proximomedial point of the tibial plateau.
    TM,
    /// Centre of the other hip (optional): with it the line of gravity is the body's midline.
    HContra,
}

impl Mark {
    /// Every landmark, in Table 3's order.
    pub const ALL: [Mark; 16] = [
        Mark::CL,
        Mark::CM,
        Mark::G,
        Mark::H,
        Mark::F,
        Mark::CA,
        Mark::CB,
        Mark::A,
        Mark::B,
        Mark::PTM,
        Mark::PTL,
        Mark::PFL,
        Mark::PFM,
        Mark::TL,
        Mark::TM,
        Mark::HContra,
    ];

    /// The name in the landmark file (the study's notation, subscripts after `_`).
    pub fn name(self) -> &'static str {
        match self {
            Mark::CL => "C_L",
            Mark::CM => "C_M",
            Mark::G => "G",
            Mark::H => "H",
            Mark::F => "F",
            Mark::CA => "C_A",
            Mark::CB => "C_B",
            Mark::A => "A",
            Mark::B => "B",
            Mark::PTM => "P_TM",
            Mark::PTL => "P_TL",
            Mark::PFL => "P_FL",
            Mark::PFM => "P_FM",
            Mark::TL => "T_L",
            Mark::TM => "T_M",
            Mark::HContra => "H_contra",
        }
    }

    /// Whether the landmark tool fits a circle to three clicks for it (the study's circle
    /// tool: the hips and the condyles' centres of curvature).
    fn may_be_circle(self) -> bool {
        matches!(self, Mark::H | Mark::HContra | Mark::CA | Mark::CB)
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// The landmarks in the model frame, m.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Landmarks([Option<P2>; 16]);

impl Landmarks {
    /// The landmark, if the file gives it.
    pub fn get(&self, mark: Mark) -> Option<P2> {
        self.0[mark.index()]
    }

    /// Sets a landmark (the leg builder and tests).
    pub fn set(&mut self, mark: Mark, at: P2) {
        self.0[mark.index()] = Some(at);
    }

    /// Every landmark given, with its name.
    pub fn iter(&self) -> impl Iterator<Item = (Mark, P2)> + '_ {
        Mark::ALL
            .into_iter()
            .filter_map(|m| self.get(m).map(|p| (m, p)))
    }
}

/// What the lateral radiograph gives Minns' sagittal view.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Sagittal {
    /// The patellar tendon's angle to the tibial axis, deg (the study's ψ).
    pub patellar_tendon_angle_deg: f64,
    /// How far below the plateau's centre the tendon inserts, along the tibial axis, m.
    pub tuberosity_depth_m: f64,
}

/// The models' fixed parameters: the study's Table 1 values as defaults, and ours where
/// Table 1 is silent (`docs/radiograph.md` gives each one's source).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct Parameters {
    /// Maquet's partial body weight P in one-leg stance, ×BW (Table 1: 0.929).
    pub maquet_partial_body_weight_bw: f64,
    /// How far medial of the hip centre the line of gravity falls in one-leg stance, m.
    /// Unset: the midline between both hips when `H_contra` is given, else Table 1's
    /// d = 0.191/2 · body height.
    pub gravity_line_offset_m: Option<f64>,
    /// The ground reaction force in one-leg stance, ×BW (Table 1: 1).
    pub grf_one_leg_bw: f64,
    /// The ground reaction force on each leg in two-leg stance, ×BW (Table 1: 0.5).
    pub grf_two_leg_bw: f64,
    /// Kettelkamp's weight of the leg below the knee, ×BW (Table 1: 0.07).
    pub kettelkamp_leg_weight_bw: f64,
    /// Minns' weight of the leg below the knee, ×BW (Table 1: 0.06).
    pub minns_leg_weight_bw: f64,
    /// Where the leg-and-foot's mass centre lies from knee to ankle (Dempster, via Winter:
    /// 0.606).
    pub leg_mass_centre_fraction: f64,
    /// Minns' patellar tendon tension as a multiple of the ground reaction force (Table 1:
    /// PT ≈ BW when R = BW).
    pub minns_patellar_tendon_per_grf: f64,
    /// Minns' φ: the patellar tendon's lateral inclination to the tibial axis in the frontal
    /// plane, deg (Table 1: 11).
    pub minns_phi_deg: f64,
    /// Minns' ψ: the patellar tendon's inclination to the tibial axis in the sagittal plane,
    /// deg (Table 1: 20); a `[sagittal]` section measures it instead.
    pub minns_psi_deg: f64,
    /// How far below the plateau the patellar tendon inserts, m (ours: 0.03); a
    /// `[sagittal]` section measures it instead.
    pub minns_tuberosity_depth_m: f64,
}

impl Default for Parameters {
    fn default() -> Self {
        Parameters {
            maquet_partial_body_weight_bw: 0.929,
            gravity_line_offset_m: None,
            grf_one_leg_bw: 1.0,
            grf_two_leg_bw: 0.5,
            kettelkamp_leg_weight_bw: 0.07,
            minns_leg_weight_bw: 0.06,
            leg_mass_centre_fraction: 0.606,
            minns_patellar_tendon_per_grf: 1.0,
            minns_phi_deg: 11.0,
            minns_psi_deg: 20.0,
            minns_tuberosity_depth_m: 0.03,
        }
    }
}

/// One radiograph's landmarks and subject, ready for the models.
#[derive(Debug, Clone, PartialEq)]
pub struct Radiograph {
    /// Where it came from, for messages.
    pub source: String,
    /// The patient's name or ID, if the file gives one (`patient = "…"`), for the diagram.
    pub patient: Option<String>,
    /// The leg.
    pub side: Side,
    /// Body mass, kg.
    pub mass_kg: f64,
    /// Body height, m.
    pub height_m: f64,
    /// The frontal landmarks, model frame.
    pub landmarks: Landmarks,
    /// The lateral radiograph's measurements, if given.
    pub sagittal: Option<Sagittal>,
    /// The models' parameters.
    pub parameters: Parameters,
}

impl Radiograph {
    /// Body weight, N.
    pub fn body_weight_n(&self) -> f64 {
        self.mass_kg * GRAVITY_M_S2
    }
}

/// A landmark file that cannot be used, or geometry a model cannot stand on.
#[derive(Debug, thiserror::Error)]
pub enum RadiographError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not valid TOML, or a field has the wrong type or name.
    #[error("{path}: {message}")]
    Syntax {
        /// The file.
        path: String,
        /// The parser's message, which names the field.
        message: String,
    },
    /// A field's value is unusable; the message names the field and what would fix it.
    #[error("{path}: {field}: {message}")]
    Field {
        /// The file.
        path: String,
        /// The field, as written in the file.
        field: String,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// A model needs landmarks the file does not give.
    #[error("{path}: {model} needs landmark{plural} {names}, which the file does not give", plural = if names.contains(',') { "s" } else { "" })]
    Missing {
        /// The file.
        path: String,
        /// The model.
        model: &'static str,
        /// The missing landmarks, comma-separated.
        names: String,
    },
    /// The landmarks give a geometry the model cannot stand on.
    #[error("{path}: {model}: {message}")]
    Geometry {
        /// The file.
        path: String,
        /// The model.
        model: &'static str,
        /// Which landmark or force, and why.
        message: String,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    patient: Option<String>,
    side: Side,
    subject: RawSubject,
    #[serde(default)]
    image: RawImage,
    landmarks: BTreeMap<String, toml::Value>,
    sagittal: Option<RawSagittal>,
    #[serde(default)]
    parameters: Parameters,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSubject {
    mass_kg: f64,
    height_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
enum Units {
    Px,
    Mm,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
enum YAxis {
    Down,
    Up,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum XToward {
    PatientLeft,
    PatientRight,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawImage {
    #[serde(default = "default_units")]
    units: Units,
    mm_per_px: Option<f64>,
    #[serde(default = "default_y_axis")]
    y_axis: YAxis,
    #[serde(default = "default_x_toward")]
    x_toward: XToward,
}

fn default_units() -> Units {
    Units::Px
}
fn default_y_axis() -> YAxis {
    YAxis::Down
}
fn default_x_toward() -> XToward {
    XToward::PatientLeft
}

impl Default for RawImage {
    fn default() -> Self {
        RawImage {
            units: default_units(),
            mm_per_px: None,
            y_axis: default_y_axis(),
            x_toward: default_x_toward(),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSagittal {
    #[serde(default = "default_units")]
    units: Units,
    mm_per_px: Option<f64>,
    #[serde(default = "default_y_axis")]
    y_axis: YAxis,
    patella_distal: [f64; 2],
    tuberosity: [f64; 2],
    tibia_proximal: [f64; 2],
    tibia_distal: [f64; 2],
}

/// Reads and checks a landmark file.
pub fn read(path: &Path) -> Result<Radiograph, RadiographError> {
    let source = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| RadiographError::Read {
        path: source.clone(),
        source: e,
    })?;
    parse(&text, &source)
}

/// Parses and checks a landmark file's text; `source` names it in errors.
pub fn parse(text: &str, source: &str) -> Result<Radiograph, RadiographError> {
    let raw: RawFile = toml::from_str(text).map_err(|e| RadiographError::Syntax {
        path: source.to_string(),
        message: e.message().to_string(),
    })?;
    let field = |field: &str, message: String| RadiographError::Field {
        path: source.to_string(),
        field: field.to_string(),
        message,
    };
    check_range(raw.subject.mass_kg, 20.0, 300.0, "kg").map_err(|m| field("subject.mass_kg", m))?;
    check_range(raw.subject.height_m, 1.0, 2.5, "m").map_err(|m| field("subject.height_m", m))?;
    check_parameters(&raw.parameters).map_err(|(f, m)| field(f, m))?;
    let patient = raw
        .patient
        .as_deref()
        .map(check_patient)
        .transpose()
        .map_err(|m| field("patient", m))?;
    let to_m = scale_m(raw.image.units, raw.image.mm_per_px).map_err(|m| field("image", m))?;
    let medial_x = match (raw.side, raw.image.x_toward) {
        (Side::Right, XToward::PatientLeft) | (Side::Left, XToward::PatientRight) => 1.0,
        _ => -1.0,
    };
    let up_y = if raw.image.y_axis == YAxis::Up {
        1.0
    } else {
        -1.0
    };
    let to_model = |[x, y]: [f64; 2]| P2::new(medial_x * x * to_m, up_y * y * to_m);
    let mut landmarks = Landmarks::default();
    for (name, value) in &raw.landmarks {
        let mark = Mark::ALL
            .into_iter()
            .find(|m| m.name() == name)
            .ok_or_else(|| {
                field(
                    &format!("landmarks.{name}"),
                    format!(
                        "not a landmark; the names are {}",
                        Mark::ALL.map(Mark::name).join(", ")
                    ),
                )
            })?;
        let at = landmark_point(mark, value, &to_model)
            .map_err(|m| field(&format!("landmarks.{name}"), m))?;
        landmarks.set(mark, at);
    }
    let sagittal = raw
        .sagittal
        .as_ref()
        .map(sagittal_measurements)
        .transpose()
        .map_err(|(f, m)| field(&format!("sagittal.{f}"), m))?;
    check_layout(&landmarks, raw.side, raw.image.x_toward).map_err(|(f, m)| field(f, m))?;
    Ok(Radiograph {
        source: source.to_string(),
        patient,
        side: raw.side,
        mass_kg: raw.subject.mass_kg,
        height_m: raw.subject.height_m,
        landmarks,
        sagittal,
        parameters: raw.parameters,
    })
}

/// The patient's name or ID goes on one line of the diagram's header.
fn check_patient(name: &str) -> Result<String, String> {
    let name = name.trim();
    if name.is_empty() || name.chars().count() > 80 || name.chars().any(char::is_control) {
        Err("give one line of 1–80 characters (a name or an ID), or drop the key".to_string())
    } else {
        Ok(name.to_string())
    }
}

fn check_range(v: f64, lo: f64, hi: f64, unit: &str) -> Result<(), String> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(format!("{v} is outside {lo}–{hi} {unit}"))
    }
}

fn check_parameters(p: &Parameters) -> Result<(), (&'static str, String)> {
    let fractions = [
        (
            "parameters.maquet_partial_body_weight_bw",
            p.maquet_partial_body_weight_bw,
            0.0,
            2.0,
        ),
        ("parameters.grf_one_leg_bw", p.grf_one_leg_bw, 0.0, 3.0),
        ("parameters.grf_two_leg_bw", p.grf_two_leg_bw, 0.0, 3.0),
        (
            "parameters.kettelkamp_leg_weight_bw",
            p.kettelkamp_leg_weight_bw,
            0.0,
            0.3,
        ),
        (
            "parameters.minns_leg_weight_bw",
            p.minns_leg_weight_bw,
            0.0,
            0.3,
        ),
        (
            "parameters.leg_mass_centre_fraction",
            p.leg_mass_centre_fraction,
            0.0,
            1.0,
        ),
        (
            "parameters.minns_patellar_tendon_per_grf",
            p.minns_patellar_tendon_per_grf,
            0.0,
            5.0,
        ),
        ("parameters.minns_phi_deg", p.minns_phi_deg, -45.0, 45.0),
        ("parameters.minns_psi_deg", p.minns_psi_deg, -60.0, 60.0),
        (
            "parameters.minns_tuberosity_depth_m",
            p.minns_tuberosity_depth_m,
            0.0,
            0.15,
        ),
    ];
    for (name, v, lo, hi) in fractions {
        check_range(v, lo, hi, "").map_err(|m| (name, m))?;
    }
    if let Some(d) = p.gravity_line_offset_m {
        check_range(d, -0.5, 0.5, "m").map_err(|m| ("parameters.gravity_line_offset_m", m))?;
    }
    Ok(())
}

/// Metres per file unit.
fn scale_m(units: Units, mm_per_px: Option<f64>) -> Result<f64, String> {
    match (units, mm_per_px) {
        (Units::Mm, None) => Ok(1e-3),
        (Units::Mm, Some(_)) => Err("mm_per_px is for units = \"px\"; drop it".to_string()),
        (Units::Px, Some(s)) if s.is_finite() && s > 0.0 && s < 10.0 => Ok(s * 1e-3),
        (Units::Px, Some(s)) => Err(format!("mm_per_px = {s} is not a scale (0–10 mm/px)")),
        (Units::Px, None) => Err(
            "units = \"px\" needs mm_per_px (the calibrated scale), or give the landmarks in mm with units = \"mm\""
                .to_string(),
        ),
    }
}

fn landmark_point(
    mark: Mark,
    value: &toml::Value,
    to_model: &impl Fn([f64; 2]) -> P2,
) -> Result<P2, String> {
    if let Some(circle) = value.as_table().and_then(|t| t.get("circle")) {
        if !mark.may_be_circle() {
            return Err("only H, H_contra, C_A and C_B may be given as a circle".to_string());
        }
        let points = circle
            .as_array()
            .filter(|a| a.len() == 3)
            .ok_or("circle takes three [x, y] points on the rim")?
            .iter()
            .map(|v| xy(v).map(to_model))
            .collect::<Result<Vec<_>, _>>()?;
        return circle_centre(points[0], points[1], points[2]).ok_or_else(|| {
            "the three circle points are collinear or coincide; click three points spread round the rim".to_string()
        });
    }
    xy(value).map(to_model)
}

fn xy(value: &toml::Value) -> Result<[f64; 2], String> {
    let number = |v: &toml::Value| v.as_float().or_else(|| v.as_integer().map(|i| i as f64));
    match value.as_array().map(|a| a.as_slice()) {
        Some([x, y]) => match (number(x), number(y)) {
            (Some(x), Some(y)) if x.is_finite() && y.is_finite() => Ok([x, y]),
            _ => Err("coordinates must be finite numbers".to_string()),
        },
        _ => Err("expected [x, y] (or {circle = [[x, y], [x, y], [x, y]]})".to_string()),
    }
}

fn sagittal_measurements(s: &RawSagittal) -> Result<Sagittal, (&'static str, String)> {
    let to_m = scale_m(s.units, s.mm_per_px).map_err(|m| ("mm_per_px", m))?;
    let up = if s.y_axis == YAxis::Up { 1.0 } else { -1.0 };
    let p = |[x, y]: [f64; 2]| P2::new(x * to_m, up * y * to_m);
    let axis = (p(s.tibia_proximal) - p(s.tibia_distal))
        .unit()
        .ok_or(("tibia_distal", "coincides with tibia_proximal".to_string()))?;
    if axis.z <= 0.0 {
        return Err((
            "tibia_distal",
            "lies above tibia_proximal: check y_axis or the two labels".to_string(),
        ));
    }
    let tendon = (p(s.patella_distal) - p(s.tuberosity))
        .unit()
        .ok_or(("patella_distal", "coincides with tuberosity".to_string()))?;
    let angle = tendon
        .cross(axis)
        .atan2(tendon.dot(axis))
        .abs()
        .to_degrees();
    if angle >= 60.0 {
        return Err((
            "patella_distal",
            format!(
                "the patellar tendon is {angle:.0}° off the tibial axis; a standing knee's is under 60°"
            ),
        ));
    }
    let depth = (p(s.tibia_proximal) - p(s.tuberosity)).dot(axis);
    if !(0.0..=0.15).contains(&depth) {
        return Err((
            "tuberosity",
            format!(
                "lies {:.0} mm below tibia_proximal; it must be 0–150 mm below the plateau",
                depth * 1e3
            ),
        ));
    }
    Ok(Sagittal {
        patellar_tendon_angle_deg: angle,
        tuberosity_depth_m: depth,
    })
}

/// The landmarks agree with the side and the image's orientation: each medial landmark lies
/// medial of its lateral twin, the hip above the knee above the ankle.
fn check_layout(
    l: &Landmarks,
    side: Side,
    x_toward: XToward,
) -> Result<(), (&'static str, String)> {
    let orientation = match x_toward {
        XToward::PatientLeft => "image.x_toward = \"patient-left\"",
        XToward::PatientRight => "image.x_toward = \"patient-right\"",
    };
    let pairs = [
        (Mark::TM, Mark::TL),
        (Mark::PTM, Mark::PTL),
        (Mark::PFM, Mark::PFL),
        (Mark::CM, Mark::CL),
        (Mark::B, Mark::A),
        (Mark::CB, Mark::CA),
    ];
    for (medial, lateral) in pairs {
        if let (Some(m), Some(lat)) = (l.get(medial), l.get(lateral))
            && m.u <= lat.u
        {
            return Err((
                medial.name(),
                format!(
                    "lies lateral of {} for a {} leg with {orientation}: check `side`, the orientation, or the two labels",
                    lateral.name(),
                    side.name()
                ),
            ));
        }
    }
    let ankle = l.get(Mark::CL).zip(l.get(Mark::CM)).map(|(a, b)| a.mid(b));
    if let (Some(h), Some(g)) = (l.get(Mark::H), l.get(Mark::G))
        && h.z <= g.z
    {
        return Err((
            "H",
            "lies below G: check image.y_axis (\"down\" when rows grow downward)".to_string(),
        ));
    }
    if let (Some(g), Some(a)) = (l.get(Mark::G), ankle)
        && g.z <= a.z
    {
        return Err((
            "G",
            "lies below the ankle (C_L, C_M): check image.y_axis or the labels".to_string(),
        ));
    }
    check_femoral_shaft(l)
}

/// The largest angle between the femur's anatomical axis (F–G) and its mechanical axis
/// (H–G) a real femur shows: typically 5–7°, rarely past 10°; beyond 15° F is misplaced.
pub const MAX_ANATOMICAL_MECHANICAL_DEG: f64 = 15.0;

/// F, the midpoint of the distal femoral shaft, lies on the femur between knee and hip and
/// close to the mechanical axis: it defines the anatomical axis, so a stray click would
/// report a wrong anatomical angle.
fn check_femoral_shaft(l: &Landmarks) -> Result<(), (&'static str, String)> {
    let (Some(f), Some(g), Some(h)) = (l.get(Mark::F), l.get(Mark::G), l.get(Mark::H)) else {
        return Ok(());
    };
    if f.z <= g.z || f.z >= h.z {
        return Err((
            "F",
            format!(
                "lies {} {}: F is the midpoint of the distal femoral shaft, between the knee centre G and the hip H; click it on the shaft a hand's width above the knee",
                if f.z <= g.z { "below" } else { "above" },
                if f.z <= g.z { "G" } else { "H" }
            ),
        ));
    }
    match anatomical_mechanical_deg(l) {
        Some(a) if a.abs() <= MAX_ANATOMICAL_MECHANICAL_DEG => Ok(()),
        a => Err((
            "F",
            format!(
                "the femur's anatomical axis F–G is {:.0}° off its mechanical axis H–G (a femur's is 5–7°, under {MAX_ANATOMICAL_MECHANICAL_DEG:.0}°): click F midway between the cortices of the distal femoral shaft",
                a.unwrap_or(f64::NAN).abs()
            ),
        )),
    }
}

/// The femoral anatomical–mechanical angle, deg: the anatomical axis (G → F, up the distal
/// shaft) against the mechanical axis (G → H), positive when the shaft leans lateral of the
/// mechanical axis, as a femur's does. `None` without F, G and H.
pub fn anatomical_mechanical_deg(l: &Landmarks) -> Option<f64> {
    let g = l.get(Mark::G)?;
    let mechanical = (l.get(Mark::H)? - g).unit()?;
    let anatomical = (l.get(Mark::F)? - g).unit()?;
    // u is medial: a shaft leaning lateral is counter-clockwise of the mechanical axis.
    Some(
        mechanical
            .cross(anatomical)
            .atan2(mechanical.dot(anatomical))
            .to_degrees(),
    )
}

/// Checks that the landmarks `model` needs are given, naming every missing one.
pub fn require(r: &Radiograph, model: &'static str, marks: &[Mark]) -> Result<(), RadiographError> {
    let missing: Vec<&str> = marks
        .iter()
        .filter(|m| r.landmarks.get(**m).is_none())
        .map(|m| m.name())
        .collect();
    if missing.is_empty() {
        Ok(())
    } else {
        Err(RadiographError::Missing {
            path: r.source.clone(),
            model,
            names: missing.join(", "),
        })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::offline::radiograph::construct::{LegShape, build, to_toml};

    fn neutral_text() -> String {
        let r = build(LegShape {
            side: Side::Right,
            mass_kg: 80.0,
            height_m: 1.75,
            varus_deg: 0.0,
        });
        to_toml(&r, 0.15, "neutral")
    }

    /// The file's `F = [x, y]` line, replaced.
    fn with_f(text: &str, f: &str) -> String {
        text.lines()
            .map(|l| {
                if l.starts_with("F = ") {
                    f.to_string()
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n")
    }

    #[test]
    fn f_gives_the_femurs_anatomical_mechanical_angle() {
        let r = parse(&neutral_text(), "neutral.toml").unwrap();
        // The built femur's shaft leans 6° lateral of its mechanical axis.
        let a = anatomical_mechanical_deg(&r.landmarks).unwrap();
        assert!((a - 6.0).abs() < 0.1, "{a}");
    }

    #[test]
    fn a_misplaced_f_is_an_error_naming_f_and_the_fix() {
        let text = neutral_text();
        let g = text.lines().find(|l| l.starts_with("G = ")).unwrap();
        let (gx, gy) = g[5..g.len() - 1].split_once(", ").unwrap();
        let (gx, gy): (f64, f64) = (gx.parse().unwrap(), gy.parse().unwrap());
        let cases = [
            (format!("F = [{gx}, {}]", gy + 100.0), "F: lies below G"),
            (format!("F = [{gx}, 10.0]"), "F: lies above H"),
            (
                format!("F = [{}, {}]", gx + 1500.0, gy - 1500.0),
                "F: the femur's anatomical axis F–G is 45° off",
            ),
        ];
        for (f, expected) in cases {
            let e = parse(&with_f(&text, &f), "k.toml").unwrap_err().to_string();
            assert!(e.starts_with("k.toml: ") && e.contains(expected), "{e}");
            assert!(e.contains("click") && !e.contains('\n'), "{e}");
        }
    }

    #[test]
    fn the_patient_key_is_one_line_and_optional() {
        let text = neutral_text();
        assert_eq!(parse(&text, "n").unwrap().patient, None);
        let named = format!("patient = \"  K3R  \"\n{text}");
        assert_eq!(parse(&named, "n").unwrap().patient.as_deref(), Some("K3R"));
        let e = parse(&format!("patient = \"\"\n{text}"), "n").unwrap_err();
        assert!(
            e.to_string().starts_with("n: patient: give one line"),
            "{e}"
        );
    }
}
