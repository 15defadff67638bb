//! Marker → segment pose: the calibrated anatomical systems technique (CAST; Cappozzo et al.
//! 1995, Clin Biomech 10:171–178).
//!
//! Owns three steps:
//! - **calibrate**: in a static trial, locate anatomical landmarks (epicondyles, malleoli,
//!   heel, toe) in the technical frame of each segment's marker cluster, and the hip centres
//!   from the pelvis markers by Harrington et al. 2007's regression;
//! - **track**: in a moving trial, carry the landmarks with each cluster by a least-squares
//!   rigid fit (SVD; Arun, Huang & Blostein 1987, IEEE PAMI 9:698–700) that needs ≥ 3
//!   visible cluster markers;
//! - **build** ISB-style segment frames (docs/conventions.md: x anterior, y superior, z to the
//!   subject's right on both legs, origins at the proximal joint centres).
//!
//! Plug-in Gait / CGM1 marker sets, which rebuild their joint centres in every frame from a
//! few markers instead of tracking clusters, are the child module [`plug_in_gait`]; both
//! build their segment frames with the same functions here. [`Calibration`] holds either.
//! The child module [`alignment`] measures the standing knee's frontal alignment from them.
//!
//! Assumes marker positions in metres in genu's Z-up lab frame, missing markers as NaN.
//! Pure: no I/O.

use nalgebra::{Matrix3, Vector3};

use genu_schemas::{KinematicsFrame, Leg, SEGMENT_COUNT, Segment};

use genu_daemon::mechanics::Pose;

mod alignment;
mod plug_in_gait;

pub use alignment::{KneeAlignment, static_alignment};

use plug_in_gait::PigCalibration;
pub use plug_in_gait::{PigLegMarkers, PigMarkerSet, PigMeasurements};

/// Marker names (indices into a trial's marker list) that define one leg.
#[derive(Debug, Clone, PartialEq)]
pub struct LegMarkers {
    /// Thigh tracking cluster (≥ 3 markers).
    pub thigh_cluster: Vec<usize>,
    /// Lateral femoral epicondyle marker(s); the mean is used.
    pub knee_lateral: Vec<usize>,
    /// Medial femoral epicondyle marker(s).
    pub knee_medial: Vec<usize>,
    /// Shank tracking cluster (≥ 3 markers).
    pub shank_cluster: Vec<usize>,
    /// Lateral malleolus marker(s).
    pub ankle_lateral: Vec<usize>,
    /// Medial malleolus marker(s).
    pub ankle_medial: Vec<usize>,
    /// Foot tracking cluster (≥ 3 markers).
    pub foot_cluster: Vec<usize>,
    /// Heel marker(s).
    pub heel: Vec<usize>,
    /// Toe marker(s) (e.g. the first and fifth metatarsal heads; the mean is used).
    pub toe: Vec<usize>,
}

/// The whole marker set, as indices into the trial's marker list.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerSet {
    /// Right anterior superior iliac spine.
    pub right_asis: Vec<usize>,
    /// Left ASIS.
    pub left_asis: Vec<usize>,
    /// Posterior pelvis: both PSIS markers or one sacral marker; the mean is used.
    pub sacrum: Vec<usize>,
    /// Hip centres `[right, left]` in the marker-based pelvis frame (origin at the ASIS
    /// midpoint, x anterior, y superior, z right), m; `None` uses Harrington et al. 2007.
    pub hip_centres_m: Option<[[f64; 3]; 2]>,
    /// `[right, left]`.
    pub legs: [LegMarkers; 2],
}

/// Why calibration failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// A marker needed for calibration is missing (or zero) in every static frame.
    #[error(
        "static trial: marker {marker} (the marker set's `{key}`) is never visible; give the \
         trial a static trial that has it (the manifest's `static`), set `calibration = \
         \"auto\"` to place that joint from the motion, or set `{key}` to a marker the file has"
    )]
    MissingMarker {
        /// The file's marker name.
        marker: String,
        /// The marker set's key that names it, e.g. `right.knee_medial`.
        key: String,
    },
    /// A cluster has fewer than three markers visible together in the static trial.
    #[error("static trial: the {0} cluster needs 3 non-collinear markers")]
    DegenerateCluster(String),
    /// A segment's anatomical landmarks coincide or lie on one line, so its axes cannot be
    /// built (e.g. epicondyles and malleoli all at one point).
    #[error(
        "static trial: the {segment} axes cannot be built: {markers} coincide or lie on one \
         line; check them in the static trial"
    )]
    DegenerateAxes {
        /// e.g. `right shank`.
        segment: String,
        /// The landmarks' marker names.
        markers: String,
    },
    /// The static trial has no frames.
    #[error("static trial has no frames")]
    Empty,
    /// A Plug-in Gait joint centre cannot be placed by the chord function.
    #[error(
        "static trial: the {joint} centre cannot be placed from {markers}: {reason}; check \
         those markers in the static trial and the subject's measurements"
    )]
    JointCentre {
        /// e.g. `right knee`.
        joint: String,
        /// The centre above and the markers used, e.g. `hip centre, RTHI, RKNE`.
        markers: String,
        /// What the geometry lacks.
        reason: String,
    },
}

/// A landmark expressed in a cluster's technical frame, with the cluster's static marker
/// positions in the same frame.
#[derive(Debug, Clone, PartialEq)]
struct ClusterModel {
    markers: Vec<usize>,
    /// Static marker positions in the cluster's technical frame, m.
    local_markers: Vec<Vector3<f64>>,
}

/// Landmarks of one leg, each in the technical frame of the cluster that tracks it.
#[derive(Debug, Clone, PartialEq)]
struct LegCalibration {
    thigh: ClusterModel,
    /// In the thigh cluster frame: knee lateral, knee medial.
    thigh_knee_lat: Vector3<f64>,
    thigh_knee_med: Vector3<f64>,
    shank: ClusterModel,
    /// In the shank cluster frame: knee lateral and medial epicondyles (their midpoint is the
    /// knee centre), ankle lateral, ankle medial.
    shank_knee_lat: Vector3<f64>,
    shank_knee_med: Vector3<f64>,
    shank_ankle_lat: Vector3<f64>,
    shank_ankle_med: Vector3<f64>,
    foot: ClusterModel,
    /// In the foot cluster frame: ankle centre, heel, toe, ankle lateral, ankle medial.
    foot_ankle_centre: Vector3<f64>,
    foot_heel: Vector3<f64>,
    foot_toe: Vector3<f64>,
    foot_ankle_lat: Vector3<f64>,
    foot_ankle_med: Vector3<f64>,
    /// Rotation from the foot's heel–toe frame to the frame that equals the shank frame in the
    /// static trial, so that standing is ankle_angle 0 (a static offset, as Plug-in Gait does).
    foot_offset: Matrix3<f64>,
}

impl LegCalibration {
    /// The thigh's, shank's and foot's poses in one frame of markers, with the hip centre
    /// from the pelvis; `s` is the side sign. A segment whose markers or joint are missing
    /// has none.
    fn poses(&self, frame: &[[f64; 3]], hip: Option<Vector3<f64>>, s: f64) -> [Option<Pose>; 3] {
        let c = self;
        let thigh = c.thigh.track(frame);
        let shank = c.shank.track(frame);
        let foot = c.foot.track(frame);
        let at =
            |t: &Option<(Matrix3<f64>, Vector3<f64>)>, p: &Vector3<f64>| t.map(|(r, o)| r * p + o);

        // Thigh: origin at the hip centre, y from the knee centre to the hip centre, z along
        // the epicondyles (lateral − medial is to the right on the right leg).
        let thigh_pose = match (
            hip,
            at(&thigh, &c.thigh_knee_lat),
            at(&thigh, &c.thigh_knee_med),
        ) {
            (Some(hjc), Some(lat), Some(med)) => {
                let kjc = 0.5 * (lat + med);
                segment_rotation(hjc - kjc, s * (lat - med)).map(|r| Pose {
                    origin_m: hjc,
                    rotation: r,
                })
            }
            _ => None,
        };

        // Shank: origin at the knee centre, y from the ankle centre to the knee centre, z along
        // the knee's epicondylar axis carried by the shank cluster, not the malleoli: the
        // transmalleolar axis is externally rotated some 20–30° by tibial torsion, which
        // would rotate the knee's frontal plane and mix KFM into KAM.
        let shank_pose = match (
            at(&shank, &c.shank_knee_lat),
            at(&shank, &c.shank_knee_med),
            at(&shank, &c.shank_ankle_lat),
            at(&shank, &c.shank_ankle_med),
        ) {
            (Some(klat), Some(kmed), Some(alat), Some(amed)) => {
                let kjc = 0.5 * (klat + kmed);
                let ajc = 0.5 * (alat + amed);
                segment_rotation(kjc - ajc, s * (klat - kmed)).map(|r| Pose {
                    origin_m: kjc,
                    rotation: r,
                })
            }
            _ => None,
        };

        let foot_pose = match (
            at(&foot, &c.foot_ankle_centre),
            at(&foot, &c.foot_heel),
            at(&foot, &c.foot_toe),
            at(&foot, &c.foot_ankle_lat),
            at(&foot, &c.foot_ankle_med),
        ) {
            (Some(ajc), Some(heel), Some(toe), Some(lat), Some(med)) => {
                foot_rotation(toe - heel, s * (lat - med)).map(|r| Pose {
                    origin_m: ajc,
                    rotation: r * c.foot_offset,
                })
            }
            _ => None,
        };
        [thigh_pose, shank_pose, foot_pose]
    }
}

/// One leg's landmarks, each in the technical frame of the cluster that carries it: what
/// [`Calibration::from_static`] finds in a static trial, found another way (functional joint
/// centres and axes, `crate::body::joint_centres`). The shapes list the cluster markers' positions in
/// their technical frame, in the marker set's order.
#[derive(Debug, Clone, PartialEq)]
pub struct LegLandmarks {
    /// Thigh cluster shape, m.
    pub thigh_shape_m: Vec<Vector3<f64>>,
    /// Lateral and medial knee landmarks in the thigh frame, m (their midpoint is the knee
    /// centre, lateral − medial points to the side's lateral).
    pub thigh_knee_lateral_m: Vector3<f64>,
    /// See `thigh_knee_lateral_m`.
    pub thigh_knee_medial_m: Vector3<f64>,
    /// Shank cluster shape, m.
    pub shank_shape_m: Vec<Vector3<f64>>,
    /// The knee landmarks in the shank frame, m.
    pub shank_knee_lateral_m: Vector3<f64>,
    /// See `shank_knee_lateral_m`.
    pub shank_knee_medial_m: Vector3<f64>,
    /// Lateral and medial ankle landmarks in the shank frame, m (their midpoint is the ankle
    /// centre).
    pub shank_ankle_lateral_m: Vector3<f64>,
    /// See `shank_ankle_lateral_m`.
    pub shank_ankle_medial_m: Vector3<f64>,
    /// Foot cluster shape, m.
    pub foot_shape_m: Vec<Vector3<f64>>,
    /// The ankle centre in the foot frame, m.
    pub foot_ankle_centre_m: Vector3<f64>,
    /// Heel, toe and ankle landmarks in the foot frame, m, which give its heel–toe frame.
    pub foot_heel_m: Vector3<f64>,
    /// See `foot_heel_m`.
    pub foot_toe_m: Vector3<f64>,
    /// See `foot_heel_m`.
    pub foot_ankle_lateral_m: Vector3<f64>,
    /// See `foot_heel_m`.
    pub foot_ankle_medial_m: Vector3<f64>,
    /// Rotation from the heel–toe frame to the foot frame (the static offset).
    pub foot_offset: Matrix3<f64>,
}

/// A calibrated subject: everything needed to turn marker frames into segment poses, by the
/// marker set's model.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    model: Model,
}

/// How a calibration turns markers into poses.
#[derive(Debug, Clone, PartialEq)]
enum Model {
    /// CAST: landmarks carried by rigid clusters.
    Cast {
        set: Box<MarkerSet>,
        /// `None` for a leg left uncalibrated (not analysed, and its joints could not be
        /// found): its segments are never valid.
        legs: Box<[Option<LegCalibration>; 2]>,
    },
    /// Plug-in Gait / CGM1: joint centres rebuilt in every frame ([`plug_in_gait`]).
    PlugInGait(Box<PigCalibration>),
}

/// Mean of the listed markers in one frame; `None` if any is missing.
pub(crate) fn mean_of(frame: &[[f64; 3]], idx: &[usize]) -> Option<Vector3<f64>> {
    if idx.is_empty() {
        return None;
    }
    let mut sum = Vector3::zeros();
    for &i in idx {
        let p = frame.get(i)?;
        if !p.iter().all(|v| v.is_finite()) {
            return None;
        }
        sum += Vector3::from(*p);
    }
    Some(sum / idx.len() as f64)
}

/// Marker positions averaged over the static trial's frames where each is visible.
fn static_mean(frames: &[Vec<[f64; 3]>], marker_count: usize) -> Vec<Option<Vector3<f64>>> {
    let mut sums = vec![(Vector3::zeros(), 0usize); marker_count];
    for f in frames {
        for (i, p) in f.iter().enumerate().take(marker_count) {
            if p.iter().all(|v| v.is_finite()) {
                sums[i].0 += Vector3::from(*p);
                sums[i].1 += 1;
            }
        }
    }
    sums.into_iter()
        .map(|(s, n)| (n > 0).then(|| s / n as f64))
        .collect()
}

/// A static trial reduced to what calibration reads: each marker's mean position (m, lab
/// frame; `None` for a marker never visible) and the markers' names, for errors.
struct StaticTrial<'a> {
    mean: Vec<Option<Vector3<f64>>>,
    names: &'a [String],
}

impl<'a> StaticTrial<'a> {
    /// Averages a static trial's frames (NaN = missing); `names` are their marker names. A
    /// trial with no frames is [`CalibrationError::Empty`].
    fn new(
        frames: &[Vec<[f64; 3]>],
        names: &'a [String],
    ) -> Result<StaticTrial<'a>, CalibrationError> {
        if frames.is_empty() {
            return Err(CalibrationError::Empty);
        }
        Ok(StaticTrial {
            mean: static_mean(frames, names.len()),
            names,
        })
    }

    /// The landmark the markers `idx` give (their mean), each of which must be visible; `key`
    /// is the marker set's key that lists them, for the error.
    fn point(&self, idx: &[usize], key: &str) -> Result<Vector3<f64>, CalibrationError> {
        let missing = |marker: String| CalibrationError::MissingMarker {
            marker,
            key: key.to_string(),
        };
        if idx.is_empty() {
            return Err(missing("(none listed)".into()));
        }
        let mut sum = Vector3::zeros();
        for &i in idx {
            sum += self.mean.get(i).copied().flatten().ok_or_else(|| {
                missing(
                    self.names
                        .get(i)
                        .cloned()
                        .unwrap_or_else(|| format!("#{i}")),
                )
            })?;
        }
        Ok(sum / idx.len() as f64)
    }

    /// The names of the markers in `groups`, for error messages.
    fn names_of(&self, groups: &[&[usize]]) -> String {
        groups
            .iter()
            .flat_map(|g| g.iter())
            .filter_map(|&i| self.names.get(i).map(String::as_str))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// A right-handed orthonormal frame from a primary axis and a secondary direction:
/// `primary` is kept exactly; the third axis is primary × secondary.
fn frame_from(primary: Vector3<f64>, secondary: Vector3<f64>) -> Option<[Vector3<f64>; 3]> {
    let p = primary.try_normalize(1e-9)?;
    let t = p.cross(&secondary).try_normalize(1e-9)?;
    let s = t.cross(&p);
    Some([p, s, t])
}

/// The pelvis frame and hip centres from the pelvis markers. Without given hip centres they
/// come from Harrington et al. 2007 (J Biomech 40:595–602), the regression on pelvis width PW
/// and depth PD with the origin at the ASIS midpoint, in mm:
/// x = −0.24·PD − 9.9, y = −0.30·PW − 10.9, z = ±(0.33·PW + 7.3).
pub(crate) fn pelvis(
    r_asis: Vector3<f64>,
    l_asis: Vector3<f64>,
    sacrum: Vector3<f64>,
    given: Option<&[[f64; 3]; 2]>,
) -> Option<(Matrix3<f64>, [Vector3<f64>; 2])> {
    let mid = 0.5 * (r_asis + l_asis);
    let z = (r_asis - l_asis).try_normalize(1e-9)?;
    let forward = mid - sacrum;
    let [z, x, _] = frame_from(z, forward)?;
    // frame_from(z, forward) gives z and the anterior x' ⟂ z; for a right-handed frame with
    // x anterior, y up and z right, y = z × x, taken explicitly.
    let y = z.cross(&x);
    let rotation = Matrix3::from_columns(&[x, y, z]);
    let pw_mm = (r_asis - l_asis).norm() * 1e3;
    let pd_mm = (mid - sacrum).norm() * 1e3;
    if let Some(h) = given {
        return Some((
            rotation,
            [
                mid + rotation * Vector3::from(h[0]),
                mid + rotation * Vector3::from(h[1]),
            ],
        ));
    }
    let hjc = |side: f64| {
        let local_mm = Vector3::new(
            -0.24 * pd_mm - 9.9,
            -0.30 * pw_mm - 10.9,
            side * (0.33 * pw_mm + 7.3),
        );
        mid + rotation * (local_mm * 1e-3)
    };
    Some((rotation, [hjc(1.0), hjc(-1.0)]))
}

/// Rigid transform (R, t) with current ≈ R·reference + t, by SVD of the cross-covariance
/// (Arun et al. 1987), over the markers visible in both. `None` with fewer than three.
pub(crate) fn rigid_fit(
    reference: &[Vector3<f64>],
    current: &[Option<Vector3<f64>>],
) -> Option<(Matrix3<f64>, Vector3<f64>)> {
    let pairs: Vec<(Vector3<f64>, Vector3<f64>)> = reference
        .iter()
        .zip(current.iter())
        .filter_map(|(r, c)| c.map(|c| (*r, c)))
        .collect();
    if pairs.len() < 3 {
        return None;
    }
    let n = pairs.len() as f64;
    let rc = pairs.iter().fold(Vector3::zeros(), |s, (r, _)| s + r) / n;
    let cc = pairs.iter().fold(Vector3::zeros(), |s, (_, c)| s + c) / n;
    let mut h = Matrix3::zeros();
    for (r, c) in &pairs {
        h += (r - rc) * (c - cc).transpose();
    }
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    // Degenerate (collinear) markers leave two singular values at zero.
    let sv = svd.singular_values;
    if sv[1] < 1e-9 * sv[0].max(1e-12) {
        return None;
    }
    let mut d = Matrix3::identity();
    if (v_t.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let rotation = v_t.transpose() * d * u.transpose();
    Some((rotation, cc - rotation * rc))
}

impl ClusterModel {
    /// The cluster's technical frame in the static trial: origin at the markers' centroid, axes
    /// from the first three markers. Returns the model and the frame (R, origin).
    fn calibrate(
        markers: &[usize],
        static_pos: &[Option<Vector3<f64>>],
        name: &str,
    ) -> Result<(ClusterModel, Matrix3<f64>, Vector3<f64>), CalibrationError> {
        let pts: Vec<Vector3<f64>> = markers
            .iter()
            .filter_map(|&i| static_pos.get(i).copied().flatten())
            .collect();
        if pts.len() < 3 || pts.len() != markers.len() {
            return Err(CalibrationError::DegenerateCluster(name.to_string()));
        }
        let origin = pts.iter().fold(Vector3::zeros(), |s, p| s + p) / pts.len() as f64;
        let [a, b, c] = frame_from(pts[1] - pts[0], pts[2] - pts[0])
            .ok_or_else(|| CalibrationError::DegenerateCluster(name.to_string()))?;
        let rotation = Matrix3::from_columns(&[a, b, c]);
        let local_markers = pts
            .iter()
            .map(|p| rotation.transpose() * (p - origin))
            .collect();
        Ok((
            ClusterModel {
                markers: markers.to_vec(),
                local_markers,
            },
            rotation,
            origin,
        ))
    }

    /// Where the cluster is in a frame: (R, t) mapping technical-frame points to the lab.
    fn track(&self, frame: &[[f64; 3]]) -> Option<(Matrix3<f64>, Vector3<f64>)> {
        let current: Vec<Option<Vector3<f64>>> =
            self.markers.iter().map(|&i| mean_of(frame, &[i])).collect();
        rigid_fit(&self.local_markers, &current)
    }
}

impl Calibration {
    /// Calibrates from a static trial's frames (positions in m, lab frame; NaN = missing).
    pub fn from_static(
        set: MarkerSet,
        static_frames: &[Vec<[f64; 3]>],
        marker_names: &[String],
    ) -> Result<Calibration, CalibrationError> {
        let trial = StaticTrial::new(static_frames, marker_names)?;
        // The pelvis is its own cluster (its markers are anatomical), so calibration only checks
        // that it can be built; the hip centres are recomputed from it in every frame.
        pelvis(
            trial.point(&set.right_asis, "pelvis.right_asis")?,
            trial.point(&set.left_asis, "pelvis.left_asis")?,
            trial.point(&set.sacrum, "pelvis.sacrum")?,
            set.hip_centres_m.as_ref(),
        )
        .ok_or_else(|| CalibrationError::DegenerateCluster("pelvis".into()))?;

        let mut legs = Vec::with_capacity(2);
        for leg in Leg::BOTH {
            legs.push(LegCalibration::from_static(
                &trial,
                leg,
                &set.legs[leg.index()],
            )?);
        }
        let right = legs.remove(0);
        let left = legs.remove(0);
        Ok(Calibration {
            model: Model::Cast {
                set: Box::new(set),
                legs: Box::new([Some(right), Some(left)]),
            },
        })
    }

    /// A CAST calibration from landmarks found without a static trial ([`LegLandmarks`],
    /// `[right, left]`); `set` names the cluster and pelvis markers that track them. A leg
    /// given `None` is left uncalibrated: its thigh, shank and foot are never valid.
    pub fn from_landmarks(set: MarkerSet, legs: [Option<LegLandmarks>; 2]) -> Calibration {
        let cast = |l: LegLandmarks, m: &LegMarkers| LegCalibration {
            thigh: ClusterModel {
                markers: m.thigh_cluster.clone(),
                local_markers: l.thigh_shape_m,
            },
            thigh_knee_lat: l.thigh_knee_lateral_m,
            thigh_knee_med: l.thigh_knee_medial_m,
            shank: ClusterModel {
                markers: m.shank_cluster.clone(),
                local_markers: l.shank_shape_m,
            },
            shank_knee_lat: l.shank_knee_lateral_m,
            shank_knee_med: l.shank_knee_medial_m,
            shank_ankle_lat: l.shank_ankle_lateral_m,
            shank_ankle_med: l.shank_ankle_medial_m,
            foot: ClusterModel {
                markers: m.foot_cluster.clone(),
                local_markers: l.foot_shape_m,
            },
            foot_ankle_centre: l.foot_ankle_centre_m,
            foot_heel: l.foot_heel_m,
            foot_toe: l.foot_toe_m,
            foot_ankle_lat: l.foot_ankle_lateral_m,
            foot_ankle_med: l.foot_ankle_medial_m,
            foot_offset: l.foot_offset,
        };
        let [right, left] = legs;
        let legs = [
            right.map(|l| cast(l, &set.legs[0])),
            left.map(|l| cast(l, &set.legs[1])),
        ];
        Calibration {
            model: Model::Cast {
                set: Box::new(set),
                legs: Box::new(legs),
            },
        }
    }

    /// Calibrates a Plug-in Gait marker set from a static trial's frames (m, lab frame; NaN =
    /// missing) with the subject's measurements.
    pub fn plug_in_gait(
        set: PigMarkerSet,
        measurements: &PigMeasurements,
        static_frames: &[Vec<[f64; 3]>],
        marker_names: &[String],
    ) -> Result<Calibration, CalibrationError> {
        let pig = PigCalibration::from_static(set, measurements, static_frames, marker_names)?;
        Ok(Calibration {
            model: Model::PlugInGait(Box::new(pig)),
        })
    }

    /// Segment poses for one marker frame. Segments that cannot be reconstructed (fewer than
    /// three cluster markers, missing pelvis markers; for Plug-in Gait, any marker its joint
    /// centres need) are left invalid in the mask.
    pub fn poses(&self, frame: &[[f64; 3]], seq: u64, t_ns: u64) -> KinematicsFrame {
        let (set, legs) = match &self.model {
            Model::Cast { set, legs } => (set, legs),
            Model::PlugInGait(pig) => return pig.poses(frame, seq, t_ns),
        };
        let mut out = KinematicsFrame {
            seq,
            t_ns,
            ..KinematicsFrame::default()
        };
        let pelvis_pose = match (
            mean_of(frame, &set.right_asis),
            mean_of(frame, &set.left_asis),
            mean_of(frame, &set.sacrum),
        ) {
            (Some(r), Some(l), Some(s)) => pelvis(r, l, s, set.hip_centres_m.as_ref()),
            _ => None,
        };
        let mut put = |seg: Segment, pose: Option<Pose>| {
            if let Some(p) = pose {
                out.segments[seg.index()] = p.to_wire();
                out.valid_mask |= seg.bit();
            }
        };
        if let Some((rot, hips)) = &pelvis_pose {
            put(
                Segment::Pelvis,
                Some(Pose {
                    origin_m: 0.5 * (hips[0] + hips[1]),
                    rotation: *rot,
                }),
            );
        }
        for leg in Leg::BOTH {
            let Some(c) = &legs[leg.index()] else {
                continue;
            };
            let [thigh_seg, shank_seg, foot_seg] = Segment::of_leg(leg);
            let hip = pelvis_pose.as_ref().map(|(_, h)| h[leg.index()]);
            let [thigh, shank, foot] = c.poses(frame, hip, leg.side_sign());
            put(thigh_seg, thigh);
            put(shank_seg, shank);
            put(foot_seg, foot);
        }
        out
    }

    /// The distance between a leg's knee landmarks (the epicondyle markers' centres, or the
    /// functional landmarks standing in for them), m; `None` for Plug-in Gait, whose knee
    /// width is a measurement given to it, and for a leg left uncalibrated.
    pub fn knee_landmark_width_m(&self, leg: Leg) -> Option<f64> {
        match &self.model {
            Model::Cast { legs, .. } => legs[leg.index()]
                .as_ref()
                .map(|c| (c.shank_knee_lat - c.shank_knee_med).norm()),
            Model::PlugInGait(_) => None,
        }
    }

    /// Segments this calibration can produce, as a valid mask.
    pub fn all_segments_mask() -> u32 {
        (1 << SEGMENT_COUNT) - 1
    }
}

/// A CAST leg's anatomical landmarks in the static trial, m, lab frame.
struct StaticLandmarks {
    knee_lat: Vector3<f64>,
    knee_med: Vector3<f64>,
    ankle_lat: Vector3<f64>,
    ankle_med: Vector3<f64>,
    heel: Vector3<f64>,
    toe: Vector3<f64>,
}

impl StaticLandmarks {
    /// Reads the `side` leg's epicondyles, malleoli, heel and toe; each must be visible.
    fn read(
        trial: &StaticTrial<'_>,
        side: &str,
        m: &LegMarkers,
    ) -> Result<StaticLandmarks, CalibrationError> {
        Ok(StaticLandmarks {
            knee_lat: trial.point(&m.knee_lateral, &format!("{side}.knee_lateral"))?,
            knee_med: trial.point(&m.knee_medial, &format!("{side}.knee_medial"))?,
            ankle_lat: trial.point(&m.ankle_lateral, &format!("{side}.ankle_lateral"))?,
            ankle_med: trial.point(&m.ankle_medial, &format!("{side}.ankle_medial"))?,
            heel: trial.point(&m.heel, &format!("{side}.heel"))?,
            toe: trial.point(&m.toe, &format!("{side}.toe"))?,
        })
    }

    /// The ankle's static offset ([`LegCalibration::foot_offset`]): from the static heel–toe
    /// foot frame to the static shank frame.
    fn foot_offset(
        &self,
        trial: &StaticTrial<'_>,
        leg: Leg,
        m: &LegMarkers,
    ) -> Result<Matrix3<f64>, CalibrationError> {
        let side = leg.name();
        let s = leg.side_sign();
        let knee_centre = 0.5 * (self.knee_lat + self.knee_med);
        let ankle_centre = 0.5 * (self.ankle_lat + self.ankle_med);
        let degenerate = |segment: &str, groups: &[&[usize]]| CalibrationError::DegenerateAxes {
            segment: format!("{side} {segment}"),
            markers: trial.names_of(groups),
        };
        let shank_rot = segment_rotation(
            knee_centre - ankle_centre,
            s * (self.knee_lat - self.knee_med),
        )
        .ok_or_else(|| {
            degenerate(
                "shank",
                &[
                    &m.knee_lateral,
                    &m.knee_medial,
                    &m.ankle_lateral,
                    &m.ankle_medial,
                ],
            )
        })?;
        let foot_rot = foot_rotation(self.toe - self.heel, s * (self.ankle_lat - self.ankle_med))
            .ok_or_else(|| {
            degenerate(
                "foot",
                &[&m.heel, &m.toe, &m.ankle_lateral, &m.ankle_medial],
            )
        })?;
        Ok(foot_rot.transpose() * shank_rot)
    }
}

impl LegCalibration {
    /// Calibrates one CAST leg from the static trial: its three clusters' shapes and the
    /// landmarks in the frame of each cluster that tracks them.
    fn from_static(
        trial: &StaticTrial<'_>,
        leg: Leg,
        m: &LegMarkers,
    ) -> Result<LegCalibration, CalibrationError> {
        let side = leg.name();
        let local = |r: &Matrix3<f64>, o: &Vector3<f64>, p: Vector3<f64>| r.transpose() * (p - o);
        let p = StaticLandmarks::read(trial, side, m)?;
        let ankle_centre = 0.5 * (p.ankle_lat + p.ankle_med);
        let (thigh, tr, to) =
            ClusterModel::calibrate(&m.thigh_cluster, &trial.mean, &format!("{side} thigh"))?;
        let (shank, sr, so) =
            ClusterModel::calibrate(&m.shank_cluster, &trial.mean, &format!("{side} shank"))?;
        let (foot, fr, fo) =
            ClusterModel::calibrate(&m.foot_cluster, &trial.mean, &format!("{side} foot"))?;
        // Static shank and heel–toe foot frames, for the ankle's static offset.
        let foot_offset = p.foot_offset(trial, leg, m)?;
        Ok(LegCalibration {
            thigh,
            thigh_knee_lat: local(&tr, &to, p.knee_lat),
            thigh_knee_med: local(&tr, &to, p.knee_med),
            shank,
            shank_knee_lat: local(&sr, &so, p.knee_lat),
            shank_knee_med: local(&sr, &so, p.knee_med),
            shank_ankle_lat: local(&sr, &so, p.ankle_lat),
            shank_ankle_med: local(&sr, &so, p.ankle_med),
            foot,
            foot_ankle_centre: local(&fr, &fo, ankle_centre),
            foot_heel: local(&fr, &fo, p.heel),
            foot_toe: local(&fr, &fo, p.toe),
            foot_ankle_lat: local(&fr, &fo, p.ankle_lat),
            foot_ankle_med: local(&fr, &fo, p.ankle_med),
            foot_offset,
        })
    }
}

/// A long-axis segment frame: y along `long_axis` (distal → proximal), z along `rightward`
/// made perpendicular to y, x = y × z (anterior).
pub(crate) fn segment_rotation(
    long_axis: Vector3<f64>,
    rightward: Vector3<f64>,
) -> Option<Matrix3<f64>> {
    let y = long_axis.try_normalize(1e-9)?;
    let x = y.cross(&rightward).try_normalize(1e-9)?;
    let z = x.cross(&y);
    Some(Matrix3::from_columns(&[x, y, z]))
}

/// A foot frame: x along `heel_to_toe`, z along `rightward` made perpendicular, y = z × x.
fn foot_rotation(heel_to_toe: Vector3<f64>, rightward: Vector3<f64>) -> Option<Matrix3<f64>> {
    let x = heel_to_toe.try_normalize(1e-9)?;
    let y = rightward.cross(&x).try_normalize(1e-9)?;
    let z = x.cross(&y);
    Some(Matrix3::from_columns(&[x, y, z]))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use genu_daemon::mechanics::{LegPoses, joint_angles, rot_x, rot_z};

    /// Synthetic subject standing facing +X (lab Y is the subject's left), with markers at
    /// fixed offsets in each segment; returns (names, static frame, marker set).
    fn subject() -> (Vec<String>, MarkerSet) {
        let names: Vec<String> = [
            "RASI", "LASI", "SACR", // 0..3
            "RT1", "RT2", "RT3", "RKL", "RKM", "RS1", "RS2", "RS3", "RAL", "RAM", "RH", "RM",
            "RT", // 3..16
            "LT1", "LT2", "LT3", "LKL", "LKM", "LS1", "LS2", "LS3", "LAL", "LAM", "LH", "LM",
            "LT", // 16..29
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let leg = |b: usize| LegMarkers {
            thigh_cluster: vec![b, b + 1, b + 2],
            knee_lateral: vec![b + 3],
            knee_medial: vec![b + 4],
            shank_cluster: vec![b + 5, b + 6, b + 7],
            ankle_lateral: vec![b + 8],
            ankle_medial: vec![b + 9],
            foot_cluster: vec![b + 10, b + 11, b + 12],
            heel: vec![b + 10],
            toe: vec![b + 12],
        };
        let set = MarkerSet {
            right_asis: vec![0],
            left_asis: vec![1],
            sacrum: vec![2],
            hip_centres_m: None,
            legs: [leg(3), leg(16)],
        };
        (names, set)
    }

    /// Markers for a pose where the right knee is flexed by `knee_flex` and the whole body
    /// turned by `heading` about the vertical.
    fn markers(knee_flex: f64, heading: f64) -> Vec<[f64; 3]> {
        let turn = rot_z(heading);
        let p = |v: [f64; 3]| -> [f64; 3] { (turn * Vector3::from(v)).into() };
        let mut m = vec![[0.0; 3]; 29];
        m[0] = p([0.05, -0.12, 1.0]);
        m[1] = p([0.05, 0.12, 1.0]);
        m[2] = p([-0.12, 0.0, 1.03]);
        for (b, side) in [(3usize, -1.0f64), (16, 1.0)] {
            let y0 = side * 0.09;
            let flex = if b == 3 { knee_flex } else { 0.0 };
            let hip = Vector3::new(0.0, y0, 0.92);
            let knee = Vector3::new(0.0, y0, 0.50);
            // The shank rotates about the knee's medio-lateral axis (lab Y) when the knee
            // flexes: +Y rotation sends the distal end (−Z) backwards (−X).
            let shank_rot =
                nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), flex).into_inner();
            let shank_pt = |v: Vector3<f64>| -> [f64; 3] { p((knee + shank_rot * v).into()) };
            m[b] = p((hip + Vector3::new(0.06, side * 0.02, -0.15)).into());
            m[b + 1] = p((hip + Vector3::new(0.08, side * 0.04, -0.25)).into());
            m[b + 2] = p((hip + Vector3::new(0.00, side * 0.07, -0.30)).into());
            m[b + 3] = p((knee + Vector3::new(0.0, side * 0.05, 0.0)).into());
            m[b + 4] = p((knee + Vector3::new(0.0, -side * 0.05, 0.0)).into());
            m[b + 5] = shank_pt(Vector3::new(0.05, side * 0.03, -0.1));
            m[b + 6] = shank_pt(Vector3::new(0.07, side * 0.01, -0.2));
            m[b + 7] = shank_pt(Vector3::new(0.01, side * 0.06, -0.3));
            m[b + 8] = shank_pt(Vector3::new(0.0, side * 0.035, -0.42));
            m[b + 9] = shank_pt(Vector3::new(0.0, -side * 0.035, -0.42));
            m[b + 10] = shank_pt(Vector3::new(-0.06, 0.0, -0.47));
            m[b + 11] = shank_pt(Vector3::new(0.08, side * 0.03, -0.44));
            m[b + 12] = shank_pt(Vector3::new(0.18, 0.0, -0.48));
        }
        m
    }

    #[test]
    fn harrington_hip_centres_are_where_the_regression_puts_them() {
        let (rot, hips) = pelvis(
            Vector3::new(0.0, -0.12, 1.0),
            Vector3::new(0.0, 0.12, 1.0),
            Vector3::new(-0.15, 0.0, 1.0),
            None,
        )
        .unwrap();
        // PW = 240 mm, PD = 150 mm → x = −45.9, y = −82.9, z = ±86.5 mm in the pelvis frame.
        let local = rot.transpose() * (hips[0] - Vector3::new(0.0, 0.0, 1.0));
        assert!(
            (local - Vector3::new(-0.0459, -0.0829, 0.0865)).norm() < 1e-9,
            "{local}"
        );
        // The right hip is to the right (−lab Y when facing +X) and below the ASIS.
        assert!(hips[0].y < 0.0 && hips[1].y > 0.0 && hips[0].z < 1.0);
    }

    #[test]
    fn rigid_fit_recovers_a_known_transform() {
        let reference = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(0.1, 0.0, 0.0),
            Vector3::new(0.0, 0.1, 0.02),
            Vector3::new(0.03, 0.04, 0.1),
        ];
        let r = rot_z(0.4) * rot_x(-0.3);
        let t = Vector3::new(1.0, -2.0, 0.5);
        let current: Vec<Option<Vector3<f64>>> =
            reference.iter().map(|p| Some(r * p + t)).collect();
        let (rr, tt) = rigid_fit(&reference, &current).unwrap();
        assert!((rr - r).amax() < 1e-12 && (tt - t).norm() < 1e-12);
        // One marker missing: still three.
        let mut three = current.clone();
        three[1] = None;
        assert!(rigid_fit(&reference, &three).is_some());
        three[2] = None;
        assert!(rigid_fit(&reference, &three).is_none());
    }

    #[test]
    fn tracks_knee_flexion_in_any_walking_direction() {
        let (names, set) = subject();
        let static_frames = vec![markers(0.0, 0.0); 5];
        let cal = Calibration::from_static(set, &static_frames, &names).unwrap();
        let knee_flexion_deg = |f: &KinematicsFrame| {
            let pose = |s: Segment| Pose::from_wire(&f.segments[s.index()]);
            let right = LegPoses {
                pelvis: pose(Segment::Pelvis),
                thigh: pose(Segment::ThighRight),
                shank: pose(Segment::ShankRight),
                foot: pose(Segment::FootRight),
            };
            joint_angles(Leg::Right, &right)
        };
        // The synthetic thigh was not built through the Harrington hip centre, so standing
        // shows a small constant flexion; the change with knee flexion must be exact.
        let standing = knee_flexion_deg(&cal.poses(&markers(0.0, 0.0), 0, 0));
        for heading in [0.0, 1.3, -2.5] {
            for flex_deg in [0.0f64, 20.0, 60.0] {
                let f = cal.poses(&markers(flex_deg.to_radians(), heading), 0, 0);
                assert_eq!(f.valid_mask, Calibration::all_segments_mask());
                let pose = |s: Segment| Pose::from_wire(&f.segments[s.index()]);
                let a = knee_flexion_deg(&f);
                let change = (a.knee_flexion() - standing.knee_flexion()).to_degrees();
                // The Harrington hip centre sits slightly off the knee's frontal line, so the
                // thigh's z axis is not exactly the flexion axis: ~0.001° of cross-talk.
                assert!(
                    (change - flex_deg).abs() < 0.01,
                    "heading {heading}: {change} vs {flex_deg}"
                );
                // The foot moves with the shank here, so the ankle stays at its static 0.
                assert!(a.ankle_angle.abs() < 1e-6, "{}", a.ankle_angle);
                // Frames follow docs/conventions.md: z to the subject's right on both legs.
                let lab_right = rot_z(heading) * Vector3::new(0.0, -1.0, 0.0);
                for s in [Segment::ShankRight, Segment::ShankLeft, Segment::ThighLeft] {
                    assert!(pose(s).rotation.column(2).dot(&lab_right) > 0.9);
                    assert!(pose(s).is_valid_rotation(1e-9));
                }
            }
        }
    }

    #[test]
    fn occluded_cluster_markers_are_tolerated_until_fewer_than_three() {
        let (names, set) = subject();
        let cal = Calibration::from_static(set, &vec![markers(0.0, 0.0); 3], &names).unwrap();
        let mut f = markers(0.3, 0.0);
        // The right shank cluster has exactly three markers: losing one invalidates the shank.
        f[9] = [f64::NAN; 3];
        let k = cal.poses(&f, 1, 10);
        assert_eq!(k.valid_mask & Segment::ShankRight.bit(), 0);
        assert_ne!(k.valid_mask & Segment::ShankLeft.bit(), 0);
        // Missing pelvis marker: pelvis and both thighs (hip centres) are invalid.
        let mut g = markers(0.0, 0.0);
        g[2] = [f64::NAN; 3];
        let k = cal.poses(&g, 2, 20);
        assert_eq!(
            k.valid_mask & (Segment::Pelvis.bit() | Segment::ThighRight.bit()),
            0
        );
    }

    #[test]
    fn a_missing_static_marker_is_named() {
        let (names, set) = subject();
        let mut f = markers(0.0, 0.0);
        f[6] = [f64::NAN; 3];
        let err = Calibration::from_static(set, &[f], &names).unwrap_err();
        assert_eq!(
            err,
            CalibrationError::MissingMarker {
                marker: "RKL".into(),
                key: "right.knee_lateral".into()
            }
        );
        assert!(err.to_string().contains("`right.knee_lateral`"), "{err}");
    }
}
