//! Frontal-plane knee alignment from a static trial: the hip–knee–ankle angle and where the
//! limb's mechanical axis passes the knee, as a standing radiograph measures them (Moreland et
//! al. 1987, the method Lerner 2015 used), here from the calibrated joint centres.
//!
//! Owns the geometry; takes segment poses ([`Calibration::poses`]) and assumes their origins
//! are the joint centres (thigh: hip, shank: knee, foot: ankle; docs/conventions.md).
//!
//! Reported, not applied. In a model built on the subject's own joint centres the alignment
//! is already in the moments: the knee centre sits where the markers put it, and the external
//! knee adduction moment is taken about it. Lerner 2015's alignment effect (51 N of first-peak
//! medial force per degree) came from moving the knee of a generic skeleton to the subject's
//! alignment; genu's knee needs no moving (docs/calibration.md, "Knee alignment").

use nalgebra::Vector3;

use genu_schemas::{KinematicsFrame, Leg, Segment};

use super::Calibration;

/// One leg's frontal-plane alignment in a standing trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KneeAlignment {
    /// Varus angle, degrees: 180° minus the hip–knee–ankle angle measured on the medial
    /// side, positive varus (bow-legged), negative valgus. The sign of
    /// `[subject.knee] plateau_tilt_deg`.
    pub varus_deg: f64,
    /// How far the knee centre lies lateral of the hip–ankle line (the mechanical axis), mm;
    /// positive in varus, where the axis passes medial of the knee.
    pub knee_lateral_of_axis_mm: f64,
}

impl KneeAlignment {
    /// From the hip, knee and ankle centres (m, any frame) and the knee's anterior direction
    /// (the frontal plane's normal), for `leg`. `None` when the points do not span a plane
    /// (a zero-length segment, or a limb along the normal).
    pub fn from_centres(
        leg: Leg,
        hip_m: &Vector3<f64>,
        knee_m: &Vector3<f64>,
        ankle_m: &Vector3<f64>,
        anterior: &Vector3<f64>,
    ) -> Option<KneeAlignment> {
        let normal = anterior.try_normalize(1e-12)?;
        let in_plane = |v: Vector3<f64>| v - v.dot(&normal) * normal;
        let thigh = in_plane(knee_m - hip_m);
        let shank = in_plane(ankle_m - knee_m);
        let axis = in_plane(ankle_m - hip_m);
        let axis_unit = axis.try_normalize(1e-9)?;
        if thigh.norm() < 1e-9 || shank.norm() < 1e-9 {
            return None;
        }
        // The side's lateral direction in the frontal plane: s·(anterior × superior), with
        // superior = −axis (z to the subject's right on both legs, docs/conventions.md).
        let lateral = leg.side_sign() * normal.cross(&(-axis_unit));
        let from_axis = thigh - thigh.dot(&axis_unit) * axis_unit;
        let knee_lateral_m = from_axis.dot(&lateral);
        let bend = thigh.angle(&shank).to_degrees();
        Some(KneeAlignment {
            varus_deg: bend.copysign(knee_lateral_m),
            knee_lateral_of_axis_mm: knee_lateral_m * 1e3,
        })
    }

    /// The plain-words line a report prints, e.g. `2.7° valgus, the knee centre 9.6 mm
    /// medial of the hip–ankle line`.
    pub fn describe(&self) -> String {
        let kind = if self.varus_deg >= 0.0 {
            "varus"
        } else {
            "valgus"
        };
        let side = if self.knee_lateral_of_axis_mm >= 0.0 {
            "lateral"
        } else {
            "medial"
        };
        format!(
            "{:.1}° {kind}, the knee centre {:.1} mm {side} of the hip–ankle line",
            self.varus_deg.abs(),
            self.knee_lateral_of_axis_mm.abs()
        )
    }
}

/// Each leg's alignment over a static trial's frames (in the calibration's marker layout):
/// the joint centres and the shank's anterior axis averaged over the frames where the leg's
/// three segments are all tracked. `[right, left]`; `None` for a leg never fully tracked.
pub fn static_alignment(
    calibration: &Calibration,
    frames: &[Vec<[f64; 3]>],
) -> [Option<KneeAlignment>; 2] {
    let mut sums = [[Vector3::zeros(); 4]; 2];
    let mut counts = [0usize; 2];
    for (k, frame) in frames.iter().enumerate() {
        let poses = calibration.poses(frame, k as u64, 0);
        for leg in Leg::BOTH {
            let Some(centres) = leg_centres(&poses, leg) else {
                continue;
            };
            for (sum, c) in sums[leg.index()].iter_mut().zip(centres) {
                *sum += c;
            }
            counts[leg.index()] += 1;
        }
    }
    Leg::BOTH.map(|leg| {
        let n = counts[leg.index()];
        if n == 0 {
            return None;
        }
        let [hip, knee, ankle, anterior] = sums[leg.index()].map(|s| s / n as f64);
        KneeAlignment::from_centres(leg, &hip, &knee, &ankle, &anterior)
    })
}

/// Hip, knee and ankle centres and the shank's anterior axis in one frame, when the leg's
/// thigh, shank and foot are all valid.
fn leg_centres(poses: &KinematicsFrame, leg: Leg) -> Option<[Vector3<f64>; 4]> {
    let segments = Segment::of_leg(leg);
    if segments.iter().any(|s| poses.valid_mask & s.bit() == 0) {
        return None;
    }
    let [thigh, shank, foot] = segments.map(|s| poses.segments[s.index()]);
    let r = &shank.rotation;
    Some([
        Vector3::from(thigh.origin_m),
        Vector3::from(shank.origin_m),
        Vector3::from(foot.origin_m),
        Vector3::new(r[0], r[1], r[2]),
    ])
}

#[cfg(test)]
mod tests {
    #![allow(clippy::expect_used)]
    use super::*;

    /// A leg in the lab's frontal plane (x anterior, z to the right, y up): hip at the top,
    /// ankle 0.8 m below, the knee `knee_z` to the right of the hip–ankle line.
    fn leg_with_knee_at(knee_z: f64, leg: Leg) -> KneeAlignment {
        let hip = Vector3::new(0.0, 0.8, 0.0);
        let ankle = Vector3::new(0.0, 0.0, 0.0);
        let knee = Vector3::new(0.0, 0.4, knee_z);
        KneeAlignment::from_centres(leg, &hip, &knee, &ankle, &Vector3::x())
            .expect("a planar leg has an alignment")
    }

    #[test]
    fn a_knee_lateral_of_the_mechanical_axis_is_varus_on_either_side() {
        // Right leg: lateral is +z. Left leg: lateral is −z.
        for (leg, lateral) in [(Leg::Right, 1.0), (Leg::Left, -1.0)] {
            let a = leg_with_knee_at(lateral * 0.01, leg);
            let expected = 2.0 * (0.01f64 / 0.4).atan().to_degrees();
            assert!((a.varus_deg - expected).abs() < 1e-9, "{leg:?}: {a:?}");
            assert!(
                (a.knee_lateral_of_axis_mm - 10.0).abs() < 1e-9,
                "{leg:?}: {a:?}"
            );
            let b = leg_with_knee_at(-lateral * 0.01, leg);
            assert!((b.varus_deg + expected).abs() < 1e-9, "{leg:?}: {b:?}");
            assert!(
                b.describe()
                    .starts_with("2.9° valgus, the knee centre 10.0 mm medial")
            );
        }
    }

    #[test]
    fn a_straight_leg_is_neutral_and_sagittal_bends_do_not_count() {
        let a = leg_with_knee_at(0.0, Leg::Right);
        assert!(a.varus_deg.abs() < 1e-9 && a.knee_lateral_of_axis_mm.abs() < 1e-9);
        // A flexed knee (the knee forward of the hip–ankle line) is not varus or valgus.
        let hip = Vector3::new(0.0, 0.8, 0.0);
        let knee = Vector3::new(0.05, 0.4, 0.0);
        let flexed =
            KneeAlignment::from_centres(Leg::Left, &hip, &knee, &Vector3::zeros(), &Vector3::x())
                .expect("planar");
        assert!(flexed.varus_deg.abs() < 1e-9, "{flexed:?}");
    }

    #[test]
    fn degenerate_centres_have_no_alignment() {
        let p = Vector3::new(0.0, 0.4, 0.0);
        assert!(KneeAlignment::from_centres(Leg::Right, &p, &p, &p, &Vector3::x()).is_none());
        let hip = Vector3::new(0.0, 0.8, 0.0);
        assert!(
            KneeAlignment::from_centres(Leg::Right, &hip, &p, &Vector3::zeros(), &Vector3::zeros())
                .is_none()
        );
    }
}
