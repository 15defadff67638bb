//! `[subject.knee]` from a radiograph's landmarks (`genu radiograph --subject-knee`): the
//! medial and lateral contact offsets and the plateau tilt genud's point-contact split takes
//! (docs/estimators.md), measured the way Lerner et al. (2015, J Biomech 48:644) informed
//! their "fully informed" model, which cut the first-peak errors from 63 %/42 % to 12 %.
//!
//! - **Offsets.** Each compartment's contact point (B medial, A lateral; without them the
//!   condyle's centre of curvature, C_B or C_A) projected on the plateau line T_L → T_M, as a
//!   distance from the knee centre G. Lerner measured only the shift of the femoral component
//!   against the tibial one and kept the implant's 40 mm intercondylar distance (Zhao et al.
//!   2007), because an implant's contact does not show on a film; a landmark file marks both
//!   contact points, so genu measures the distance as well as the shift.
//! - **Tilt.** Lerner's θ₂: half the varus–valgus deviation of the mechanical hip–knee–ankle
//!   angle (H, G, the talar dome's midpoint), varus positive (Lerner 2015, Methods and Fig. 2).

use super::landmarks::{Mark, Radiograph, RadiographError, require};
use super::models::varus_deg;
use super::plane::P2;

/// The config's bounds on a contact offset, mm: (0, 60] (`subject.knee.*_offset_mm`).
const OFFSET_MAX_MM: f64 = 60.0;
/// The config's bound on the plateau tilt, deg (`subject.knee.plateau_tilt_deg`).
const TILT_MAX_DEG: f64 = 20.0;
/// What names the command in a missing-landmark error.
const WHAT: &str = "--subject-knee";

/// One compartment's contact offset and where it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Offset {
    /// Distance from G along the plateau toward this compartment, mm.
    pub mm: f64,
    /// The landmark it was measured to.
    pub from: Mark,
}

/// A radiograph's `[subject.knee]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubjectKnee {
    /// `medial_offset_mm`.
    pub medial: Offset,
    /// `lateral_offset_mm`.
    pub lateral: Offset,
    /// The mechanical hip–knee–ankle angle, deg, varus positive.
    pub varus_deg: f64,
    /// `plateau_tilt_deg`: Lerner's θ₂, half of `varus_deg`.
    pub plateau_tilt_deg: f64,
}

impl SubjectKnee {
    /// The distance between the two contact points along the plateau, mm.
    pub fn intercondylar_mm(&self) -> f64 {
        self.medial.mm + self.lateral.mm
    }

    /// How far the contact points' midpoint sits medial of G, mm (Lerner's d).
    pub fn medial_shift_mm(&self) -> f64 {
        (self.medial.mm - self.lateral.mm) / 2.0
    }
}

/// Measures `[subject.knee]` on `r`, or says which landmark is missing or out of range.
pub fn measure(r: &Radiograph) -> Result<SubjectKnee, RadiographError> {
    require(
        r,
        WHAT,
        &[Mark::G, Mark::TL, Mark::TM, Mark::H, Mark::CL, Mark::CM],
    )?;
    let l = &r.landmarks;
    let g = l.get(Mark::G).unwrap_or_default();
    let (tl, tm) = (
        l.get(Mark::TL).unwrap_or_default(),
        l.get(Mark::TM).unwrap_or_default(),
    );
    let field = |mark: &str, message: String| RadiographError::Field {
        path: r.source.clone(),
        field: format!("landmarks.{mark}"),
        message,
    };
    // The landmarks are in the model frame, u toward the leg's medial side, in metres (the
    // reader applied the image scale); the plateau line is the tibia's own medial direction.
    let medial_dir = (tm - tl).unit().ok_or_else(|| {
        field(
            "T_M",
            "coincides with T_L, so the plateau has no direction; mark the plateau's \
             proximomedial and proximolateral points"
                .into(),
        )
    })?;
    let medial = offset(r, g, medial_dir, [Mark::B, Mark::CB], "medial")?;
    let lateral = offset(r, g, -medial_dir, [Mark::A, Mark::CA], "lateral")?;
    let varus = varus_deg(r).ok_or_else(|| {
        field(
            "H",
            "H, G and the talar dome's midpoint give no hip–knee–ankle angle (two coincide); \
             check the hip, knee and ankle landmarks"
                .into(),
        )
    })?;
    let tilt = varus / 2.0;
    if tilt.abs() > TILT_MAX_DEG {
        return Err(field(
            "H",
            format!(
                "the hip–knee–ankle angle H–G–(C_L, C_M) is {varus:.1}° off straight, so the \
                 plateau tilt (half of it) {tilt:.1}° is beyond the config's ±{TILT_MAX_DEG}°; \
                 check H, G, C_L and C_M and the image's y_axis"
            ),
        ));
    }
    Ok(SubjectKnee {
        medial,
        lateral,
        varus_deg: varus,
        plateau_tilt_deg: tilt,
    })
}

/// The offset toward `toward` of the first of `marks` the file gives, within the config's
/// bounds, or an error naming the landmark.
fn offset(
    r: &Radiograph,
    g: P2,
    toward: P2,
    marks: [Mark; 2],
    side: &str,
) -> Result<Offset, RadiographError> {
    let Some((from, at)) = marks
        .iter()
        .find_map(|&m| r.landmarks.get(m).map(|p| (m, p)))
    else {
        let names = marks.map(Mark::name).join(" or ");
        return Err(RadiographError::Missing {
            path: r.source.clone(),
            model: WHAT,
            names: format!("{names} (the {side} contact point)"),
        });
    };
    let mm = (at - g).dot(toward) * 1e3;
    if !(mm.is_finite() && mm > 0.0 && mm <= OFFSET_MAX_MM) {
        return Err(RadiographError::Field {
            path: r.source.clone(),
            field: format!("landmarks.{}", from.name()),
            message: format!(
                "lies {mm:.1} mm {side} of the knee centre G along the plateau T_L–T_M; a \
                 {side} contact offset must be in (0, {OFFSET_MAX_MM}] mm: check {} and G, \
                 the file's side and mm_per_px",
                from.name()
            ),
        });
    }
    Ok(Offset { mm, from })
}

/// What each landmark is, for the comments of the written file.
fn described(mark: Mark) -> &'static str {
    match mark {
        Mark::A => "A, the lateral contact point",
        Mark::B => "B, the medial contact point",
        Mark::CA => "C_A, the lateral condyle's centre of curvature",
        Mark::CB => "C_B, the medial condyle's centre of curvature",
        _ => "a landmark",
    }
}

/// The `[subject.knee]` fragment a user pastes into a trial manifest's `[subject]`, a subject
/// file or genud's config: the values, and comments naming the file and what each came from.
pub fn to_toml(r: &Radiograph, k: &SubjectKnee) -> String {
    let who = r
        .patient
        .as_ref()
        .map_or(String::new(), |p| format!("patient {p}, "));
    let bent = if k.varus_deg >= 0.0 {
        "varus"
    } else {
        "valgus"
    };
    let mut out = format!(
        "# [subject.knee] measured by `genu radiograph --subject-knee` on the landmark file\n\
         # {}\n# ({who}{} leg). Paste it into a trial manifest or subject file (after its\n\
         # [subject] keys) or into genud's config; docs/radiograph.md says how it is measured.\n",
        r.source,
        r.side.name()
    );
    out.push_str("[subject.knee]\n");
    out.push_str(&format!(
        "# {} projected on the plateau line T_L–T_M, from the knee centre G.\n\
         medial_offset_mm = {:.2}\n",
        described(k.medial.from),
        k.medial.mm
    ));
    out.push_str(&format!(
        "# {}, likewise. Both measured: the intercondylar distance is {:.1} mm\n\
         # (not Lerner 2015's assumed 40 mm), the points' midpoint {:+.1} mm medial of G.\n\
         lateral_offset_mm = {:.2}\n",
        described(k.lateral.from),
        k.intercondylar_mm(),
        k.medial_shift_mm(),
        k.lateral.mm
    ));
    out.push_str(&format!(
        "# Lerner 2015's θ₂: half the mechanical hip–knee–ankle angle H–G–(C_L, C_M midpoint),\n\
         # {:.2}° {bent}; varus positive.\nplateau_tilt_deg = {:.2}\n",
        k.varus_deg.abs(),
        k.plateau_tilt_deg
    ));
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::offline::radiograph::construct::{LegShape, build};
    use crate::offline::radiograph::landmarks::{Landmarks, Side};

    fn leg(varus_deg: f64) -> Radiograph {
        build(LegShape {
            side: Side::Left,
            mass_kg: 70.0,
            height_m: 1.70,
            varus_deg,
        })
    }

    #[test]
    fn without_contact_points_the_centres_of_curvature_mark_the_compartments() {
        let mut r = leg(2.0);
        let with = measure(&r).unwrap();
        r.landmarks = r
            .landmarks
            .iter()
            .filter(|(m, _)| !matches!(m, Mark::A | Mark::B))
            .fold(Landmarks::default(), |mut l, (m, p)| {
                l.set(m, p);
                l
            });
        let without = measure(&r).unwrap();
        assert_eq!(without.medial.from, Mark::CB);
        assert_eq!(without.lateral.from, Mark::CA);
        // The construction puts each centre of curvature straight above its contact point.
        assert!((without.medial.mm - with.medial.mm).abs() < 1e-9);
    }

    #[test]
    fn a_contact_point_across_the_knee_centre_is_refused_naming_it() {
        let mut r = leg(0.0);
        let g = r.landmarks.get(Mark::G).unwrap();
        let a = r.landmarks.get(Mark::A).unwrap();
        // A on the medial side of G: a swapped label.
        r.landmarks.set(Mark::A, g + (g - a));
        let err = measure(&r).unwrap_err().to_string();
        assert!(
            err.contains("landmarks.A") && err.contains("(0, 60]") && !err.contains('\n'),
            "{err}"
        );
        let mut r = leg(0.0);
        r.landmarks.set(Mark::B, g + P2::new(0.075, 0.0));
        let err = measure(&r).unwrap_err().to_string();
        assert!(
            err.contains("landmarks.B") && err.contains("75.0 mm"),
            "{err}"
        );
    }
}
