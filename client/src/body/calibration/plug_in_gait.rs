//! Plug-in Gait / CGM1 (Kadaba et al. 1990, J Orthop Res 8:383–392; Davis et al. 1991, Hum
//! Mov Sci 10:575–587): joint centres rebuilt in every frame from a few skin markers and the
//! subject's measurements, rather than landmarks carried by rigid clusters (CAST, the parent
//! module).
//!
//! Markers per side: THI (thigh wand), KNE (lateral femoral epicondyle), TIB (shank wand), ANK
//! (lateral malleolus), HEE, TOE; on the pelvis LASI, RASI and LPSI/RPSI (or SACR). The
//! measurements: leg length, knee width, ankle width and the marker diameter.
//!
//! What this follows, equation by equation, is CGM1 as pyCGM2 documents and implements it
//! (`pyCGM2/Model/modelDecorator.py`, `chord` and the Davis hip), which reproduces Vicon's
//! Plug-in Gait: on the bundled BTK trial these joint centres land within 0.001 mm of the
//! `LFEO`/`RFEO` and `LTIO`/`RTIO` points Vicon Nexus wrote (`client/tests/plug_in_gait.rs`).
//! The code is genu's own.
//!
//! The segment frames are genu's (docs/conventions.md), built by the parent module's
//! `segment_rotation` and `foot_rotation`, so the moments and angles downstream keep their
//! signs:
//! - thigh: origin at the hip centre, y from the knee centre to the hip centre, z along
//!   KJC → KNE (the epicondylar axis: the chord function makes it ⟂ y);
//! - shank: origin at the knee centre, y from the ankle centre to the knee centre, z along the
//!   knee's epicondylar axis as the static trial finds it, carried by the shank's own
//!   markers (the ankle plane KJC–TIB–ANK turned by a static offset). Plug-in Gait's tibia
//!   takes its z from the ankle axis and corrects it by a tibial torsion the clinician
//!   enters; genu measures that angle in the static trial instead, so that KAM is about the
//!   knee's own axes (the same reason as CAST's shank, in the parent module);
//! - foot: origin at the ankle centre, x from HEE to TOE, z along AJC → ANK, times the static
//!   offset that makes it equal the shank frame in the static trial (ankle angle 0 standing).

use nalgebra::{Matrix3, Vector3};

use genu_daemon::mechanics::Pose;
use genu_schemas::{KinematicsFrame, Leg, Segment};

use super::{CalibrationError, StaticTrial, foot_rotation, mean_of, pelvis, segment_rotation};

/// Plug-in Gait markers of one leg, as indices into the trial's marker list; each is a list
/// whose mean is used (normally one marker).
#[derive(Debug, Clone, PartialEq)]
pub struct PigLegMarkers {
    /// THI: the thigh wand, in the plane of the hip centre, knee centre and knee axis.
    pub thigh: Vec<usize>,
    /// KNE: the lateral femoral epicondyle.
    pub knee: Vec<usize>,
    /// TIB: the shank wand, in the plane of the knee centre, ankle centre and ankle axis.
    pub tibia: Vec<usize>,
    /// ANK: the lateral malleolus.
    pub ankle: Vec<usize>,
    /// HEE: the calcaneus.
    pub heel: Vec<usize>,
    /// TOE: the second metatarsal head.
    pub toe: Vec<usize>,
}

/// The Plug-in Gait marker set, as indices into the trial's marker list.
#[derive(Debug, Clone, PartialEq)]
pub struct PigMarkerSet {
    /// RASI.
    pub right_asis: Vec<usize>,
    /// LASI.
    pub left_asis: Vec<usize>,
    /// Both PSIS markers or SACR; the mean is used.
    pub sacrum: Vec<usize>,
    /// `[right, left]`.
    pub legs: [PigLegMarkers; 2],
}

/// The subject measurements Plug-in Gait needs, `[right, left]` where they are per leg.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PigMeasurements {
    /// ASIS to medial malleolus, mm.
    pub leg_length_mm: [f64; 2],
    /// Across the femoral epicondyles, mm.
    pub knee_width_mm: [f64; 2],
    /// Across the malleoli, mm.
    pub ankle_width_mm: [f64; 2],
    /// Marker diameter, mm (Plug-in Gait's default is 14).
    pub marker_diameter_mm: f64,
}

/// A subject calibrated for Plug-in Gait.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct PigCalibration {
    set: PigMarkerSet,
    /// Davis hip centres `[right, left]` in the marker pelvis frame (origin at the ASIS
    /// midpoint, x anterior, y superior, z right), m.
    hip_centres_m: [[f64; 3]; 2],
    legs: [PigLeg; 2],
}

/// One leg's constants from the measurements and the static trial.
#[derive(Debug, Clone, PartialEq)]
struct PigLeg {
    /// KNE → knee centre: (knee width + marker diameter) / 2, m.
    knee_offset_m: f64,
    /// ANK → ankle centre: (ankle width + marker diameter) / 2, m.
    ankle_offset_m: f64,
    /// From the ankle-plane shank frame (z along AJC → ANK) to the knee-axis shank frame: a
    /// turn about the shank's long axis by the static trial's tibial torsion.
    shank_offset: Matrix3<f64>,
    /// From the heel–toe foot frame to the frame that equals the shank's in the static trial.
    foot_offset: Matrix3<f64>,
}

/// Plug-in Gait's Davis constants: θ = 0.5 rad and β = 0.314 rad (Davis 1991 gives 28.4° and
/// 18°; Plug-in Gait and pyCGM2's CGM1 use these radian values, which is what makes the hip
/// centres agree with Vicon's to the micrometre).
const DAVIS_THETA_RAD: f64 = 0.5;
const DAVIS_BETA_RAD: f64 = 0.314;

/// The Davis et al. 1991 hip centres `[right, left]` in genu's marker pelvis frame, m, for an
/// inter-ASIS distance (mm, between the marker centres) and the subject's measurements.
///
/// Davis 1991 (its eq. for the hip centre, in a pelvis frame with X anterior, Y to the left
/// and Z up, all in mm):
/// - C = 0.115·L̄ − 15.3, with L̄ the mean leg length;
/// - x_dis = 0.1288·L − 48.56, the ASIS–trochanter distance of each leg's length L;
/// - X = C·cos θ·sin β − (x_dis + r)·cos β;
/// - Z = −C·cos θ·cos β − (x_dis + r)·sin β;
/// - Y = ±(d_ASIS/2 − C·sin θ), lateral,
///
/// with r the marker radius. In genu's frame (x anterior, y up, z right) that is x = X, y = Z
/// and z = s·(d_ASIS/2 − C·sin θ) with s = +1 right, −1 left.
fn davis_hip_centres_m(inter_asis_mm: f64, m: &PigMeasurements) -> [[f64; 3]; 2] {
    let mean_leg_mm = 0.5 * (m.leg_length_mm[0] + m.leg_length_mm[1]);
    let c = 0.115 * mean_leg_mm - 15.3;
    let radius_mm = 0.5 * m.marker_diameter_mm;
    let (st, ct) = DAVIS_THETA_RAD.sin_cos();
    let (sb, cb) = DAVIS_BETA_RAD.sin_cos();
    let hip = |leg: Leg| {
        let x_dis = 0.1288 * m.leg_length_mm[leg.index()] - 48.56;
        let x = c * ct * sb - (x_dis + radius_mm) * cb;
        let y = -c * ct * cb - (x_dis + radius_mm) * sb;
        let z = leg.side_sign() * (0.5 * inter_asis_mm - c * st);
        [x * 1e-3, y * 1e-3, z * 1e-3]
    };
    [hip(Leg::Right), hip(Leg::Left)]
}

/// Why the chord function found no joint centre.
#[derive(Debug, Clone, Copy, PartialEq)]
enum ChordFailure {
    /// The lateral marker is no further from the proximal centre than the offset.
    TooClose { distance_m: f64 },
    /// The wand lies on the line from the proximal centre to the lateral marker, so the plane
    /// is undefined.
    Collinear,
}

/// The chord function (Kadaba 1990; pyCGM2's `chord`): the joint centre O that lies in the
/// plane of the proximal joint centre I, the wand W and the lateral marker K, at `offset_m`
/// from K, such that I–O–K is a right angle (K − O ⟂ I − O), on the side of the line IK away
/// from the wand (the medial side: the wand is lateral).
///
/// With u = (I − K)/|I − K|, D = |I − K| and v the unit vector in the plane ⟂ u pointing away
/// from W: O = K + offset·(c·u + √(1 − c²)·v) with c = offset/D, since then
/// (K − O)·(I − O) = −offset·(D·c − offset) = 0.
fn chord(
    proximal: Vector3<f64>,
    wand: Vector3<f64>,
    lateral: Vector3<f64>,
    offset_m: f64,
) -> Result<Vector3<f64>, ChordFailure> {
    let to_proximal = proximal - lateral;
    let distance_m = to_proximal.norm();
    if !(distance_m > offset_m && offset_m > 0.0) {
        return Err(ChordFailure::TooClose { distance_m });
    }
    let u = to_proximal / distance_m;
    let w = wand - lateral;
    let v = -(w - w.dot(&u) * u)
        .try_normalize(1e-9)
        .ok_or(ChordFailure::Collinear)?;
    let c = offset_m / distance_m;
    Ok(lateral + offset_m * (c * u + (1.0 - c * c).sqrt() * v))
}

/// The leg's joint centres and axes in one frame: what its segment frames are built from.
struct LegGeometry {
    hip: Option<Vector3<f64>>,
    knee: Option<Vector3<f64>>,
    /// KNE, the lateral epicondyle.
    knee_lateral: Option<Vector3<f64>>,
    ankle: Option<Vector3<f64>>,
    /// ANK, the lateral malleolus.
    ankle_lateral: Option<Vector3<f64>>,
}

impl PigLeg {
    /// Knee and ankle centres from the hip centre and the leg's markers, each `None` where a
    /// marker it needs is missing or the chord has no solution.
    fn geometry(
        &self,
        hip: Option<Vector3<f64>>,
        at: impl Fn(&[usize]) -> Option<Vector3<f64>>,
        m: &PigLegMarkers,
    ) -> LegGeometry {
        let knee_lateral = at(&m.knee);
        let ankle_lateral = at(&m.ankle);
        let knee = match (hip, at(&m.thigh), knee_lateral) {
            (Some(h), Some(w), Some(k)) => chord(h, w, k, self.knee_offset_m).ok(),
            _ => None,
        };
        let ankle = match (knee, at(&m.tibia), ankle_lateral) {
            (Some(k), Some(w), Some(a)) => chord(k, w, a, self.ankle_offset_m).ok(),
            _ => None,
        };
        LegGeometry {
            hip,
            knee,
            knee_lateral,
            ankle,
            ankle_lateral,
        }
    }
}

impl LegGeometry {
    /// Thigh: origin at the hip centre, y knee → hip centre, z = s·(KNE − KJC).
    fn thigh(&self, s: f64) -> Option<Pose> {
        let (hip, knee, lateral) = (self.hip?, self.knee?, self.knee_lateral?);
        Some(Pose {
            origin_m: hip,
            rotation: segment_rotation(hip - knee, s * (lateral - knee))?,
        })
    }

    /// The shank's ankle-plane rotation: y ankle → knee centre, z = s·(ANK − AJC).
    fn shank_ankle_plane(&self, s: f64) -> Option<Matrix3<f64>> {
        let (knee, ankle, lateral) = (self.knee?, self.ankle?, self.ankle_lateral?);
        segment_rotation(knee - ankle, s * (lateral - ankle))
    }

    /// The foot's heel–toe rotation: x heel → toe, z = s·(ANK − AJC).
    fn foot_heel_toe(&self, s: f64, heel: Vector3<f64>, toe: Vector3<f64>) -> Option<Matrix3<f64>> {
        let (ankle, lateral) = (self.ankle?, self.ankle_lateral?);
        foot_rotation(toe - heel, s * (lateral - ankle))
    }
}

impl PigCalibration {
    /// Calibrates from a static trial's frames (m, lab frame; NaN = missing). `names` are the
    /// frames' marker names, for errors.
    pub(super) fn from_static(
        set: PigMarkerSet,
        measurements: &PigMeasurements,
        static_frames: &[Vec<[f64; 3]>],
        names: &[String],
    ) -> Result<PigCalibration, CalibrationError> {
        let trial = StaticTrial::new(static_frames, names)?;
        let r_asis = trial.point(&set.right_asis, "pelvis.right_asis")?;
        let l_asis = trial.point(&set.left_asis, "pelvis.left_asis")?;
        let sacrum = trial.point(&set.sacrum, "pelvis.sacrum")?;
        // Plug-in Gait fixes the inter-ASIS distance from the static trial (between the marker
        // centres), so the hip centres are constant in the pelvis frame while walking.
        let inter_asis_mm = (r_asis - l_asis).norm() * 1e3;
        let hip_centres_m = davis_hip_centres_m(inter_asis_mm, measurements);
        let pelvis_markers = || trial.names_of(&[&set.right_asis, &set.left_asis, &set.sacrum]);
        let (_, hips) = pelvis(r_asis, l_asis, sacrum, Some(&hip_centres_m)).ok_or_else(|| {
            CalibrationError::DegenerateAxes {
                segment: "pelvis".into(),
                markers: pelvis_markers(),
            }
        })?;

        let mut legs = Vec::with_capacity(2);
        for leg in Leg::BOTH {
            let i = leg.index();
            legs.push(PigLeg::from_static(
                &trial,
                leg,
                &set.legs[i],
                measurements,
                hips[i],
            )?);
        }
        let right = legs.remove(0);
        let left = legs.remove(0);
        Ok(PigCalibration {
            set,
            hip_centres_m,
            legs: [right, left],
        })
    }

    /// Segment poses for one marker frame. A segment is valid only when every marker its
    /// joint centres need is visible: the thigh needs the pelvis, THI and KNE; the shank also
    /// TIB and ANK; the foot also HEE and TOE.
    pub(super) fn poses(&self, frame: &[[f64; 3]], seq: u64, t_ns: u64) -> KinematicsFrame {
        let mut out = KinematicsFrame {
            seq,
            t_ns,
            ..KinematicsFrame::default()
        };
        let set = &self.set;
        let at = |idx: &[usize]| mean_of(frame, idx);
        let pelvis_pose = match (at(&set.right_asis), at(&set.left_asis), at(&set.sacrum)) {
            (Some(r), Some(l), Some(s)) => pelvis(r, l, s, Some(&self.hip_centres_m)),
            _ => None,
        };
        let mut put = |seg: Segment, pose: Option<Pose>| {
            if let Some(p) = pose {
                out.segments[seg.index()] = p.to_wire();
                out.valid_mask |= seg.bit();
            }
        };
        if let Some((rotation, hips)) = &pelvis_pose {
            put(
                Segment::Pelvis,
                Some(Pose {
                    origin_m: 0.5 * (hips[0] + hips[1]),
                    rotation: *rotation,
                }),
            );
        }
        for leg in Leg::BOTH {
            let c = &self.legs[leg.index()];
            let m = &set.legs[leg.index()];
            let s = leg.side_sign();
            let [thigh_seg, shank_seg, foot_seg] = Segment::of_leg(leg);
            let hip = pelvis_pose.as_ref().map(|(_, h)| h[leg.index()]);
            let g = c.geometry(hip, at, m);
            put(thigh_seg, g.thigh(s));
            put(
                shank_seg,
                g.knee.zip(g.shank_ankle_plane(s)).map(|(knee, r)| Pose {
                    origin_m: knee,
                    rotation: r * c.shank_offset,
                }),
            );
            let foot = match (at(&m.heel), at(&m.toe)) {
                (Some(heel), Some(toe)) => g.ankle.zip(g.foot_heel_toe(s, heel, toe)),
                _ => None,
            };
            put(
                foot_seg,
                foot.map(|(ankle, r)| Pose {
                    origin_m: ankle,
                    rotation: r * c.foot_offset,
                }),
            );
        }
        out
    }
}

impl PigLeg {
    /// Calibrates one leg from the static trial, given its hip centre (m, lab frame): the
    /// knee and ankle offsets from the measurements, then the shank's torsion and the foot's
    /// offset from the static frames.
    fn from_static(
        trial: &StaticTrial<'_>,
        leg: Leg,
        m: &PigLegMarkers,
        measurements: &PigMeasurements,
        hip: Vector3<f64>,
    ) -> Result<PigLeg, CalibrationError> {
        let side = leg.name();
        let s = leg.side_sign();
        let i = leg.index();
        let key = |k: &str| format!("{side}.{k}");
        // Every marker must be seen in the static trial, the heel and toe too: they set the
        // foot's offset.
        let thigh = trial.point(&m.thigh, &key("thigh"))?;
        let knee_lat = trial.point(&m.knee, &key("knee"))?;
        let tibia = trial.point(&m.tibia, &key("tibia"))?;
        let ankle_lat = trial.point(&m.ankle, &key("ankle"))?;
        let heel = trial.point(&m.heel, &key("heel"))?;
        let toe = trial.point(&m.toe, &key("toe"))?;
        let knee_offset_m =
            0.5 * (measurements.knee_width_mm[i] + measurements.marker_diameter_mm) * 1e-3;
        let ankle_offset_m =
            0.5 * (measurements.ankle_width_mm[i] + measurements.marker_diameter_mm) * 1e-3;
        let knee = chord(hip, thigh, knee_lat, knee_offset_m)
            .map_err(|f| KNEE_CENTRE.error(side, trial, &[&m.thigh, &m.knee], f))?;
        let ankle = chord(knee, tibia, ankle_lat, ankle_offset_m)
            .map_err(|f| ANKLE_CENTRE.error(side, trial, &[&m.tibia, &m.ankle], f))?;
        let geometry = LegGeometry {
            hip: Some(hip),
            knee: Some(knee),
            knee_lateral: Some(knee_lat),
            ankle: Some(ankle),
            ankle_lateral: Some(ankle_lat),
        };
        let degenerate = |segment: &str, groups: &[&[usize]]| CalibrationError::DegenerateAxes {
            segment: format!("{side} {segment}"),
            markers: trial.names_of(groups),
        };
        let ankle_plane = geometry
            .shank_ankle_plane(s)
            .ok_or_else(|| degenerate("shank", &[&m.thigh, &m.knee, &m.tibia, &m.ankle]))?;
        // The shank's anatomical frame in the static trial: its long axis, and the knee's
        // epicondylar axis (KJC → KNE) made ⟂ to it.
        let shank = segment_rotation(knee - ankle, s * (knee_lat - knee))
            .ok_or_else(|| degenerate("shank", &[&m.thigh, &m.knee, &m.tibia, &m.ankle]))?;
        let foot = geometry
            .foot_heel_toe(s, heel, toe)
            .ok_or_else(|| degenerate("foot", &[&m.heel, &m.toe, &m.ankle]))?;
        Ok(PigLeg {
            knee_offset_m,
            ankle_offset_m,
            shank_offset: ankle_plane.transpose() * shank,
            foot_offset: foot.transpose() * shank,
        })
    }
}

/// A joint centre the chord function places in the static trial, as its error names it: the
/// joint, the joint centre above it (`from`) and the subject measurement (`width`) that sets
/// its offset.
struct JointCentre {
    joint: &'static str,
    from: &'static str,
    width: &'static str,
}

/// The knee centre, placed from the hip centre, THI and KNE.
const KNEE_CENTRE: JointCentre = JointCentre {
    joint: "knee",
    from: "hip centre",
    width: "knee_width_mm",
};

/// The ankle centre, placed from the knee centre, TIB and ANK.
const ANKLE_CENTRE: JointCentre = JointCentre {
    joint: "ankle",
    from: "knee centre",
    width: "ankle_width_mm",
};

impl JointCentre {
    /// Why the chord could not place the `side` leg's centre from the wand and lateral marker
    /// `groups`.
    fn error(
        &self,
        side: &str,
        trial: &StaticTrial<'_>,
        groups: &[&[usize]],
        failure: ChordFailure,
    ) -> CalibrationError {
        let JointCentre { joint, from, width } = self;
        CalibrationError::JointCentre {
            joint: format!("{side} {joint}"),
            markers: format!("{from}, {}", trial.names_of(groups)),
            reason: match failure {
                ChordFailure::TooClose { distance_m } => format!(
                    "the lateral marker is {:.0} mm from the {from}, no more than the \
                     offset the subject's `{width}` and `marker_diameter_mm` give",
                    distance_m * 1e3
                ),
                ChordFailure::Collinear => {
                    "the wand lies on the line from the joint centre above to the \
                     lateral marker"
                        .to_string()
                }
            },
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_chord_function_puts_the_centre_at_a_right_angle_opposite_the_wand() {
        let hip = Vector3::new(0.0, 0.0, 0.9);
        let knee_lat = Vector3::new(0.01, -0.06, 0.5);
        let wand = Vector3::new(0.03, -0.10, 0.7);
        let o = chord(hip, wand, knee_lat, 0.058).unwrap();
        assert!(((o - knee_lat).norm() - 0.058).abs() < 1e-12);
        assert!((hip - o).dot(&(knee_lat - o)).abs() < 1e-12);
        // In the plane of the three points.
        let n = (wand - hip).cross(&(knee_lat - hip));
        assert!((o - hip).dot(&n).abs() < 1e-12);
        // Medial: on the other side of the hip–KNE line from the wand.
        let side = |p: Vector3<f64>| (knee_lat - hip).cross(&(p - hip)).dot(&n).signum();
        assert_eq!(side(o), -side(wand));
        assert_eq!(
            chord(hip, hip + 0.5 * (knee_lat - hip), knee_lat, 0.05),
            Err(ChordFailure::Collinear)
        );
        assert!(matches!(
            chord(hip, wand, hip + Vector3::new(0.0, 0.0, -0.04), 0.05),
            Err(ChordFailure::TooClose { .. })
        ));
    }

    #[test]
    fn davis_hip_centres_follow_the_regression() {
        let m = PigMeasurements {
            leg_length_mm: [920.0; 2],
            knee_width_mm: [102.0; 2],
            ankle_width_mm: [70.0; 2],
            marker_diameter_mm: 14.0,
        };
        let [right, left] = davis_hip_centres_m(245.0, &m);
        // C = 90.5 mm, x_dis = 69.94 mm; by hand: x = 24.53 − 73.17, y = −75.54 − 23.76,
        // lateral 122.5 − 43.39 mm.
        let c = 0.115 * 920.0 - 15.3;
        let x_dis = 0.1288 * 920.0 - 48.56;
        let x = c * 0.5f64.cos() * 0.314f64.sin() - (x_dis + 7.0) * 0.314f64.cos();
        assert!(
            (right[0] * 1e3 - x).abs() < 1e-9 && (x + 48.64).abs() < 0.01,
            "{x}"
        );
        assert!((right[1] * 1e3 + 99.30).abs() < 0.01, "{}", right[1]);
        assert!((right[2] * 1e3 - 79.11).abs() < 0.01, "{}", right[2]);
        assert_eq!([left[0], left[1], -left[2]], right);
    }
}
