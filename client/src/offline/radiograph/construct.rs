//! Landmark sets built from a leg's shape, for the tests and the example files in
//! `data/radiograph/` (their README says how they were made). No radiograph is read here:
//! the leg is drawn from body proportions, so a test can set the alignment it needs.
//!
//! Proportions (fractions of body height): hip, knee and ankle heights 0.530, 0.285 and
//! 0.039 (Drillis & Contini, via Winter 2009, Fig 4.1); the rest are ours, chosen as
//! typical adult knees — tibial plateau width 0.045 (79 mm at 1.75 m), femoral condyles
//! 0.047, talar dome 0.017, hip centres 0.10 apart. The hip stands above the ankle (feet at
//! hip width), the plateau is square to the tibia's mechanical axis (as a knee replacement's
//! tibial cut is) and the knee is symmetric about its centre G.

use super::landmarks::{Landmarks, Mark, Parameters, Radiograph, Side};
use super::plane::P2;

/// The leg to build.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegShape {
    /// Which leg.
    pub side: Side,
    /// Body mass, kg.
    pub mass_kg: f64,
    /// Body height, m.
    pub height_m: f64,
    /// Mechanical hip–knee–ankle angle, deg: positive varus, negative valgus.
    pub varus_deg: f64,
}

/// The landmarks of a leg of this shape, in the model frame (H above the ankle at u = 0).
pub fn build(shape: LegShape) -> Radiograph {
    let bh = shape.height_m;
    let (femur_m, tibia_m) = ((0.530 - 0.285) * bh, (0.285 - 0.039) * bh);
    let alpha = shape.varus_deg.to_radians();
    let hip_ankle =
        (femur_m.powi(2) + tibia_m.powi(2) + 2.0 * femur_m * tibia_m * alpha.cos()).sqrt();
    // The angle at the hip between the hip–ankle line and the femur (law of sines); varus
    // swings the knee lateral (−u).
    let at_hip = (tibia_m * alpha.sin() / hip_ankle).asin();
    let ankle = P2::new(0.0, 0.039 * bh);
    let h = ankle + P2::UP * hip_ankle;
    let g = h + P2::new(-at_hip.sin(), -at_hip.cos()) * femur_m;
    let up_tibia = (g - ankle).unit().unwrap_or(P2::UP);
    let medial = -up_tibia.perp();
    let up_femur = (h - g).unit().unwrap_or(P2::UP);
    let knee = |m: f64, z: f64| g + medial * m + up_tibia * z;
    let (plateau, condyles, talus) = (0.045 * bh, 0.047 * bh, 0.017 * bh);
    let mut l = Landmarks::default();
    l.set(Mark::H, h);
    l.set(Mark::HContra, h + P2::new(0.10 * bh, 0.0));
    l.set(Mark::G, g);
    // The femur's anatomical axis leans 6° lateral of its mechanical axis (a typical
    // anatomical–mechanical angle); F is a quarter of the femur up it.
    l.set(
        Mark::F,
        g + up_femur.rotated(6f64.to_radians()) * (0.25 * femur_m),
    );
    l.set(Mark::TL, knee(-plateau / 2.0, 0.0));
    l.set(Mark::TM, knee(plateau / 2.0, 0.0));
    l.set(Mark::PTL, knee(-plateau / 2.0 - 0.002, -0.010));
    l.set(Mark::PTM, knee(plateau / 2.0 + 0.002, -0.010));
    l.set(Mark::PFL, knee(-condyles / 2.0, 0.020));
    l.set(Mark::PFM, knee(condyles / 2.0, 0.020));
    l.set(Mark::A, knee(-plateau / 4.0, 0.0));
    l.set(Mark::B, knee(plateau / 4.0, 0.0));
    l.set(Mark::CA, knee(-plateau / 4.0, 0.025));
    l.set(Mark::CB, knee(plateau / 4.0, 0.025));
    l.set(Mark::CL, ankle - medial * (talus / 2.0));
    l.set(Mark::CM, ankle + medial * (talus / 2.0));
    Radiograph {
        source: format!(
            "built {} leg, {:+.1}° varus",
            shape.side.name(),
            shape.varus_deg
        ),
        patient: None,
        side: shape.side,
        mass_kg: shape.mass_kg,
        height_m: shape.height_m,
        landmarks: l,
        sagittal: None,
        parameters: Parameters::default(),
    }
}

/// The landmark file for `r`, as a planner's tool would write it: pixels at `mm_per_px`,
/// rows growing downward, the patient's left on the image's right.
pub fn to_toml(r: &Radiograph, mm_per_px: f64, header: &str) -> String {
    let medial_x = if r.side == Side::Right { 1.0 } else { -1.0 };
    let points: Vec<(Mark, f64, f64)> = r
        .landmarks
        .iter()
        .map(|(m, p)| (m, medial_x * p.u * 1e3, p.z * 1e3))
        .collect();
    let x0 = points.iter().map(|p| p.1).fold(f64::INFINITY, f64::min) - 100.0;
    let top = points.iter().map(|p| p.2).fold(f64::NEG_INFINITY, f64::max) + 100.0;
    let mut out = String::new();
    for line in header.lines() {
        out.push_str(&format!("# {line}\n"));
    }
    if let Some(patient) = &r.patient {
        // TOML's own quoting, so any name reads back.
        let quoted = toml::Value::String(patient.clone());
        out.push_str(&format!("patient = {quoted}\n"));
    }
    out.push_str(&format!("side = \"{}\"\n\n[subject]\n", r.side.name()));
    out.push_str(&format!(
        "mass_kg = {}\nheight_m = {}\n\n",
        r.mass_kg, r.height_m
    ));
    out.push_str("[image]\nunits = \"px\"\n");
    out.push_str(&format!(
        "mm_per_px = {mm_per_px}\ny_axis = \"down\"\nx_toward = \"patient-left\"\n\n[landmarks]\n"
    ));
    for (m, x, z) in points {
        let (px, py) = ((x - x0) / mm_per_px, (top - z) / mm_per_px);
        out.push_str(&format!("{} = [{:.1}, {:.1}]\n", m.name(), px, py));
    }
    out
}
