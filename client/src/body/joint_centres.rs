//! Functional joint centres and axes: where two marker clusters' relative motion says a joint
//! is, for trials with no static trial or no anatomical markers.
//!
//! Owns:
//! - **SCoRE**, the symmetrical centre of rotation estimation (Ehrig, Taylor, Duda & Heller
//!   2006, J Biomech 39:2798–2809): the point fixed in both segments of a ball joint;
//! - **SARA**, the symmetrical axis of rotation approach (Ehrig, Taylor, Duda & Heller 2007,
//!   J Biomech 40:2150–2157): the line fixed in both segments of a hinge;
//! - the motion a joint went through, which decides whether either can be trusted;
//! - a cluster's reference shape (its markers' positions in a technical frame) and its pose in
//!   each frame where every one of its markers is visible;
//! - [`calibrate`]: a CAST [`Calibration`] whose knee and ankle come from the motion, the
//!   static trial's landmarks, or both (the manifest's `calibration`), with the knee centre
//!   placed on its axis by [`knee_centre_along_axis_m`] and a note per segment.
//!
//! Both methods are symmetrical: neither segment is assumed still, so they work on walking,
//! where the pelvis and the thigh both move. Both reduce to one linear least-squares problem
//! over all frames; its normal matrix depends on the rotations only, so how well the answer is
//! determined is a property of the motion, measured before anything is solved.
//!
//! Positions in metres; poses map a cluster's technical frame to the lab. Pure: no I/O
//! (`crate::offline::recording` reads the files). The segment frames are built by
//! `crate::body::calibration`, from the landmarks found here.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

use genu_schemas::Leg;

use crate::body::calibration::{
    Calibration, CalibrationError, LegLandmarks, MarkerSet, mean_of, pelvis, rigid_fit,
    segment_rotation,
};

/// Fewer frames than this never make a functional fit: the answer would rest on a handful of
/// poses whatever their spread.
pub const MIN_FRAMES: usize = 10;

/// Where a cluster is in one frame: `p_lab = rotation · p_local + origin_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidPose {
    /// Rotation from the cluster's technical frame to the lab.
    pub rotation: Matrix3<f64>,
    /// The technical frame's origin in the lab, m.
    pub origin_m: Vector3<f64>,
}

impl RigidPose {
    /// A technical-frame point in the lab, m.
    pub fn to_lab(&self, local_m: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * local_m + self.origin_m
    }

    /// A lab point in the technical frame, m.
    pub fn to_local(&self, lab_m: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.transpose() * (lab_m - self.origin_m)
    }
}

/// How far a joint turned over the frames used, as RMS angles about the mean relative
/// orientation.
///
/// The three angles come from the singular values σ₁ ≥ σ₂ ≥ σ₃ of the mean relative rotation
/// M = (1/n) Σ Rᵢᵀ Sᵢ (parent Rᵢ, child Sᵢ) as θₖ = √(2 (1 − σₖ)). The SCoRE/SARA normal
/// matrix divided by n is [[I, −M], [−Mᵀ, I]], whose three smallest eigenvalues are exactly
/// 1 − σₖ: so θ₁ says how well the worst-determined direction of a centre is pinned, θ₂ the
/// same for an axis. For small rotations with covariance C (rotation vectors, rad²) and
/// principal variances c₁ ≥ c₂ ≥ c₃, 1 − σₖ ≈ ½ (tr C − cₖ): θ₁ ≈ √(c₂ + c₃) is the RMS
/// rotation *off* the axis the joint turned most about, θ₂ ≈ √(c₁ + c₃) the RMS rotation
/// about it (exact for a hinge: its RMS angle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionSpread {
    /// Frames used.
    pub frames: usize,
    /// θ₂: RMS rotation about the joint's main axis, deg. SARA needs it.
    pub main_axis_rms_deg: f64,
    /// θ₁: RMS rotation off the main axis, deg. SCoRE needs it, to pin the centre along the
    /// main axis.
    pub off_axis_rms_deg: f64,
}

/// A ball joint found by SCoRE.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BallJoint {
    /// The centre in the parent's technical frame, m.
    pub centre_parent_m: Vector3<f64>,
    /// The centre in the child's technical frame, m.
    pub centre_child_m: Vector3<f64>,
    /// RMS over frames of the distance between the two segments' versions of the centre, m:
    /// how far the motion is from a ball joint (soft-tissue motion, noise).
    pub residual_rms_m: f64,
    /// The motion it was found from.
    pub spread: MotionSpread,
}

/// A hinge axis found by SARA: one line, written in each segment's technical frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HingeAxis {
    /// A point of the axis in the parent's technical frame, m.
    pub point_parent_m: Vector3<f64>,
    /// The axis direction in the parent's technical frame (unit).
    pub direction_parent: Vector3<f64>,
    /// The same point in the child's technical frame, m.
    pub point_child_m: Vector3<f64>,
    /// The same direction in the child's technical frame (unit).
    pub direction_child: Vector3<f64>,
    /// RMS over frames of the distance between the two segments' versions of the axis point,
    /// m: how far the motion is from a hinge.
    pub residual_rms_m: f64,
    /// The motion it was found from.
    pub spread: MotionSpread,
}

/// Why a functional fit was refused. The caller adds the file, the joint and its markers.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum MotionError {
    /// Too few frames had both clusters fully visible.
    #[error("only {frames} frames have both clusters fully visible, {needed} are needed")]
    TooFewFrames {
        /// Frames with both clusters complete.
        frames: usize,
        /// [`MIN_FRAMES`].
        needed: usize,
    },
    /// The joint did not turn enough for the method to pin its answer down.
    #[error("the joint turned {measured_deg:.1}° RMS {about}, at least {needed_deg:.1}° is needed")]
    TooLittleMotion {
        /// The RMS angle measured, deg.
        measured_deg: f64,
        /// The minimum, deg.
        needed_deg: f64,
        /// "about its main axis" (SARA) or "off its main axis" (SCoRE).
        about: &'static str,
    },
    /// A pose was not finite, or the least-squares system came out singular anyway.
    #[error("the poses are not finite or the fit is singular")]
    Degenerate,
}

/// The motion of `child` relative to `parent` over paired frames.
pub fn motion_spread(pairs: &[(RigidPose, RigidPose)]) -> Option<MotionSpread> {
    if pairs.is_empty() {
        return None;
    }
    let mut mean = Matrix3::zeros();
    for (p, c) in pairs {
        mean += p.rotation.transpose() * c.rotation;
    }
    mean /= pairs.len() as f64;
    if !mean.iter().all(|v| v.is_finite()) {
        return None;
    }
    let sv = mean.svd(false, false).singular_values;
    let mut s = [sv[0], sv[1], sv[2]];
    s.sort_by(|a, b| b.total_cmp(a));
    // θ = √(2 (1 − σ)); σ ≤ 1 for a mean of rotations, clamped against rounding.
    let angle_deg = |sigma: f64| (2.0 * (1.0 - sigma).max(0.0)).sqrt().to_degrees();
    Some(MotionSpread {
        frames: pairs.len(),
        main_axis_rms_deg: angle_deg(s[1]),
        off_axis_rms_deg: angle_deg(s[0]),
    })
}

/// The stacked least-squares system of both methods, as normal equations.
///
/// A point with constant coordinates x_p in the parent and x_c in the child (a joint centre,
/// or any point of a hinge axis) satisfies, in every frame i with parent pose (Rᵢ, tᵢ) and
/// child pose (Sᵢ, uᵢ), Rᵢ x_p + tᵢ = Sᵢ x_c + uᵢ. Over all frames that is the overdetermined
/// linear system [Rᵢ  −Sᵢ] [x_p; x_c] = uᵢ − tᵢ, whose least-squares solution is SCoRE
/// (Ehrig et al. 2006, the objective Σᵢ ‖Rᵢ x_p + tᵢ − Sᵢ x_c − uᵢ‖²). Its normal matrix is
/// N = Σ AᵢᵀAᵢ = [[nI, −Σ RᵢᵀSᵢ], [−Σ SᵢᵀRᵢ, nI]] and right-hand side g = Σ Aᵢᵀ(uᵢ − tᵢ).
struct Normal {
    g: Vector6<f64>,
    /// The eigenpairs of N, largest eigenvalue first.
    eigen: [(f64, Vector6<f64>); 6],
}

fn normal_equations(pairs: &[(RigidPose, RigidPose)]) -> Result<Normal, MotionError> {
    let mut n = Matrix6::zeros();
    let mut g = Vector6::zeros();
    for (p, c) in pairs {
        let (r, s) = (&p.rotation, &c.rotation);
        let b = c.origin_m - p.origin_m;
        let cross = -(r.transpose() * s);
        let mut block = Matrix6::identity();
        block.fixed_view_mut::<3, 3>(0, 3).copy_from(&cross);
        block
            .fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&cross.transpose());
        n += block;
        let (top, bottom) = (r.transpose() * b, s.transpose() * b);
        for k in 0..3 {
            g[k] += top[k];
            g[k + 3] -= bottom[k];
        }
    }
    if !(n.iter().all(|v: &f64| v.is_finite()) && g.iter().all(|v: &f64| v.is_finite())) {
        return Err(MotionError::Degenerate);
    }
    // N is symmetric positive semi-definite, so its SVD is its eigen-decomposition.
    let svd = n.svd(true, false);
    let u = svd.u.ok_or(MotionError::Degenerate)?;
    let mut eigen: Vec<(f64, Vector6<f64>)> = (0..6)
        .map(|k| (svd.singular_values[k], u.column(k).into_owned()))
        .collect();
    eigen.sort_by(|a: &(f64, Vector6<f64>), b| b.0.total_cmp(&a.0));
    let eigen: [(f64, Vector6<f64>); 6] = eigen.try_into().map_err(|_| MotionError::Degenerate)?;
    Ok(Normal { g, eigen })
}

impl Normal {
    /// The least-squares solution restricted to the eigenvectors `0..keep` (the pseudo-inverse
    /// with the rest of the spectrum zeroed).
    fn solve(&self, keep: usize) -> Result<Vector6<f64>, MotionError> {
        let mut x = Vector6::zeros();
        for (lambda, v) in self.eigen.iter().take(keep) {
            if lambda.is_nan() || *lambda <= 0.0 {
                return Err(MotionError::Degenerate);
            }
            x += v * (v.dot(&self.g) / lambda);
        }
        Ok(x)
    }
}

/// RMS over frames of ‖(Rᵢ x_p + tᵢ) − (Sᵢ x_c + uᵢ)‖, m.
fn residual_rms_m(pairs: &[(RigidPose, RigidPose)], x_p: &Vector3<f64>, x_c: &Vector3<f64>) -> f64 {
    let sum: f64 = pairs
        .iter()
        .map(|(p, c)| (p.to_lab(x_p) - c.to_lab(x_c)).norm_squared())
        .sum();
    (sum / pairs.len() as f64).sqrt()
}

fn spread_checked(pairs: &[(RigidPose, RigidPose)]) -> Result<MotionSpread, MotionError> {
    if pairs.len() < MIN_FRAMES {
        return Err(MotionError::TooFewFrames {
            frames: pairs.len(),
            needed: MIN_FRAMES,
        });
    }
    motion_spread(pairs).ok_or(MotionError::Degenerate)
}

/// SCoRE (Ehrig et al. 2006): the point fixed in both the parent and the child, by linear
/// least squares over paired frames. Refused when the joint turned less than
/// `min_off_axis_rms_deg` off its main axis: a joint that only flexes pins its centre down
/// everywhere but along the flexion axis.
pub fn score(
    pairs: &[(RigidPose, RigidPose)],
    min_off_axis_rms_deg: f64,
) -> Result<BallJoint, MotionError> {
    let spread = spread_checked(pairs)?;
    if spread.off_axis_rms_deg.is_nan() || spread.off_axis_rms_deg < min_off_axis_rms_deg {
        return Err(MotionError::TooLittleMotion {
            measured_deg: spread.off_axis_rms_deg,
            needed_deg: min_off_axis_rms_deg,
            about: "off its main axis",
        });
    }
    let normal = normal_equations(pairs)?;
    // Full-rank solve of N x = g (Ehrig 2006's least-squares solution).
    let x = normal.solve(6)?;
    let centre_parent_m = x.fixed_rows::<3>(0).into_owned();
    let centre_child_m = x.fixed_rows::<3>(3).into_owned();
    Ok(BallJoint {
        residual_rms_m: residual_rms_m(pairs, &centre_parent_m, &centre_child_m),
        centre_parent_m,
        centre_child_m,
        spread,
    })
}

/// SARA (Ehrig et al. 2007): the line fixed in both the parent and the child. For a hinge the
/// SCoRE system is satisfied by every point of the axis, so N has a null vector
/// [a_p; a_c], the axis direction in each frame: the eigenvector of N's smallest eigenvalue
/// (SARA's singular vector of the smallest singular value). A point of the axis is the
/// least-squares solution in the other five directions (the pseudo-inverse with that
/// eigenvalue set to zero). Refused when the joint turned less than `min_main_axis_rms_deg`
/// about its main axis.
pub fn sara(
    pairs: &[(RigidPose, RigidPose)],
    min_main_axis_rms_deg: f64,
) -> Result<HingeAxis, MotionError> {
    let spread = spread_checked(pairs)?;
    if spread.main_axis_rms_deg.is_nan() || spread.main_axis_rms_deg < min_main_axis_rms_deg {
        return Err(MotionError::TooLittleMotion {
            measured_deg: spread.main_axis_rms_deg,
            needed_deg: min_main_axis_rms_deg,
            about: "about its main axis",
        });
    }
    let normal = normal_equations(pairs)?;
    let x = normal.solve(5)?;
    let null = normal.eigen[5].1;
    // For a hinge, Rᵢ a_p = Sᵢ a_c: the two halves are the same lab direction, each of
    // length 1/√2; normalised separately they are the axis in each frame, with one sign.
    let direction_parent = null
        .fixed_rows::<3>(0)
        .into_owned()
        .try_normalize(1e-9)
        .ok_or(MotionError::Degenerate)?;
    let direction_child = null
        .fixed_rows::<3>(3)
        .into_owned()
        .try_normalize(1e-9)
        .ok_or(MotionError::Degenerate)?;
    let point_parent_m = x.fixed_rows::<3>(0).into_owned();
    let point_child_m = x.fixed_rows::<3>(3).into_owned();
    Ok(HingeAxis {
        residual_rms_m: residual_rms_m(pairs, &point_parent_m, &point_child_m),
        point_parent_m,
        direction_parent,
        point_child_m,
        direction_child,
        spread,
    })
}

impl HingeAxis {
    /// The same axis with its direction reversed when, summed over `samples` (the parent's
    /// pose and a lab direction in one frame, e.g. the subject's right), it points against
    /// that direction.
    pub fn signed_toward(
        mut self,
        samples: impl IntoIterator<Item = (RigidPose, Vector3<f64>)>,
    ) -> HingeAxis {
        let dot: f64 = samples
            .into_iter()
            .map(|(p, toward)| (p.rotation * self.direction_parent).dot(&toward))
            .sum();
        if dot < 0.0 {
            self.direction_parent = -self.direction_parent;
            self.direction_child = -self.direction_child;
        }
        self
    }

    /// Distance of a point given in the parent's frame from the axis, m.
    pub fn distance_parent_m(&self, point_parent_m: &Vector3<f64>) -> f64 {
        let d = point_parent_m - self.point_parent_m;
        (d - self.direction_parent * d.dot(&self.direction_parent)).norm()
    }

    /// Distance of a point given in the child's frame from the axis, m.
    pub fn distance_child_m(&self, point_child_m: &Vector3<f64>) -> f64 {
        let d = point_child_m - self.point_child_m;
        (d - self.direction_child * d.dot(&self.direction_child)).norm()
    }

    /// The point of the axis at signed distance `along_m` from `point_parent_m`, in the
    /// parent's and the child's frames.
    pub fn point_at(&self, along_m: f64) -> (Vector3<f64>, Vector3<f64>) {
        (
            self.point_parent_m + along_m * self.direction_parent,
            self.point_child_m + along_m * self.direction_child,
        )
    }

    /// The signed distance along the axis, from `point_parent_m`, of the foot of the
    /// perpendicular from a point given in the parent's frame.
    pub fn along_parent_m(&self, point_parent_m: &Vector3<f64>) -> f64 {
        (point_parent_m - self.point_parent_m).dot(&self.direction_parent)
    }

    /// As [`HingeAxis::along_parent_m`], for a point given in the child's frame. A point
    /// fixed in the child keeps this value however the hinge turns.
    pub fn along_child_m(&self, point_child_m: &Vector3<f64>) -> f64 {
        (point_child_m - self.point_child_m).dot(&self.direction_child)
    }
}

/// The positions of `markers` in `frame`, if every one is visible (finite).
fn complete(frame: &[[f64; 3]], markers: &[usize]) -> Option<Vec<Vector3<f64>>> {
    markers
        .iter()
        .map(|&i| {
            frame
                .get(i)
                .filter(|p| p.iter().all(|v| v.is_finite()))
                .map(|p| Vector3::from(*p))
        })
        .collect()
}

/// A cluster's reference shape: its markers' positions in a technical frame (origin at their
/// centroid), as the Procrustes mean over every frame where all of them are visible. Each
/// frame is fitted rigidly to the current mean and the fitted frames averaged, a few times
/// (generalised Procrustes analysis; Gower 1975, Psychometrika 40:33–51). Averaging raw lab
/// positions instead would shrink a moving cluster. `None` with fewer than [`MIN_FRAMES`]
/// complete frames or collinear markers.
pub fn cluster_shape(frames: &[Vec<[f64; 3]>], markers: &[usize]) -> Option<Vec<Vector3<f64>>> {
    if markers.len() < 3 {
        return None;
    }
    let sets: Vec<Vec<Vector3<f64>>> = frames.iter().filter_map(|f| complete(f, markers)).collect();
    if sets.len() < MIN_FRAMES {
        return None;
    }
    let centred = |pts: &[Vector3<f64>]| {
        let c = pts.iter().sum::<Vector3<f64>>() / pts.len() as f64;
        pts.iter().map(|p| p - c).collect::<Vec<_>>()
    };
    let mut shape = centred(&sets[0]);
    // Three passes: for a rigid cluster the mean is fixed after the first; with skin motion
    // it settles within a few.
    for _ in 0..3 {
        let mut sum = vec![Vector3::zeros(); markers.len()];
        let mut used = 0usize;
        for set in &sets {
            let current: Vec<Option<Vector3<f64>>> = set.iter().map(|p| Some(*p)).collect();
            let Some((r, t)) = rigid_fit(&shape, &current) else {
                continue;
            };
            for (s, p) in sum.iter_mut().zip(set) {
                *s += r.transpose() * (p - t);
            }
            used += 1;
        }
        if used < MIN_FRAMES {
            return None;
        }
        shape = centred(&sum.iter().map(|s| s / used as f64).collect::<Vec<_>>());
    }
    Some(shape)
}

/// A cluster's pose in one frame, only if every one of its markers is visible: a functional
/// fit must not see a cluster fitted to a changing subset of its markers, whose skin motion
/// differs.
pub fn cluster_pose(
    shape: &[Vector3<f64>],
    frame: &[[f64; 3]],
    markers: &[usize],
) -> Option<RigidPose> {
    let pts = complete(frame, markers)?;
    let current: Vec<Option<Vector3<f64>>> = pts.into_iter().map(Some).collect();
    rigid_fit(shape, &current).map(|(rotation, origin_m)| RigidPose { rotation, origin_m })
}

/// A cluster's pose in one frame, as [`cluster_pose`], and the RMS distance of its markers
/// from the fitted shape, m: how far the cluster is from rigid in that frame.
fn cluster_fit(
    shape: &[Vector3<f64>],
    frame: &[[f64; 3]],
    markers: &[usize],
) -> Option<(RigidPose, f64)> {
    let pts = complete(frame, markers)?;
    let pose = cluster_pose(shape, frame, markers)?;
    let sum: f64 = shape
        .iter()
        .zip(&pts)
        .map(|(local, lab)| (pose.to_lab(local) - lab).norm_squared())
        .sum();
    Some((pose, (sum / pts.len() as f64).sqrt()))
}

// ─── Calibration from motion ────────────────────────────────────────────────────────────

/// The manifest's `[trial] calibration`: where the landmarks come from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CalibrationMode {
    /// Every landmark from the static trial ([`Calibration::from_static`]).
    #[default]
    Static,
    /// Every joint from the walking trial's motion: the hip by SCoRE (the marker set's hip
    /// model when the hip moved too little), the knee by SARA, the ankle by SCoRE.
    Functional,
    /// The static trial's landmarks where it has them, functional methods for the rest.
    Auto,
}

impl CalibrationMode {
    /// As a manifest spells it.
    pub fn name(self) -> &'static str {
        match self {
            CalibrationMode::Static => "static",
            CalibrationMode::Functional => "functional",
            CalibrationMode::Auto => "auto",
        }
    }
}

/// SARA's minimum RMS rotation of the shank about the knee's axis, deg. Over a raised-cosine
/// flexion that is a range of about 30°; walking gives 19–22° RMS on the bundled trials. Below
/// it, 1 mm of marker noise on clusters 0.1 m across already tilts the axis by degrees.
pub const KNEE_MIN_ROTATION_RMS_DEG: f64 = 10.0;

/// SCoRE's minimum RMS rotation of the thigh off its main axis, deg, before its hip centre
/// replaces the marker set's hip model (Harrington 2007, or the set's given centres): about
/// ±15° of ab/adduction and rotation on top of flexion, as a star-arc hip movement gives.
/// Walking gives 4–5°, and SCoRE then put the hip 64–116 mm from the static hip centres on
/// the bundled trials: its error along the flexion axis grows as residual / angle.
pub const HIP_MIN_OFF_AXIS_RMS_DEG: f64 = 10.0;

/// SCoRE's minimum RMS rotation of the foot off the ankle's main axis, deg. There is no
/// model to fall back on for the ankle, and walking gives 3.6–4.9° on the bundled trials; at
/// 3° one millimetre of residual already leaves √2·1 mm / 3° ≈ 27 mm of possible error along
/// the ankle's axis (the Cauchy–Schwarz bound of the least-squares solution). That direction
/// is nearly medio-lateral, where the ankle centre moves the knee centre by about half as
/// much (see [`knee_centre_along_axis_m`]) and changes the knee moments not at all.
pub const ANKLE_MIN_OFF_AXIS_RMS_DEG: f64 = 3.0;

/// The largest SARA residual a knee axis is accepted with, m. The bundled walking trials
/// fit with 8.2–11.2 mm (Vicon 8.3 and 8.2, subject01 9.0 and 11.2) and the Grand
/// Challenge's PS with 5.9–6.5 mm on the knees whose clusters stay rigid: what skin motion of
/// thigh and shank clusters gives (Leardini et al. 2005, Gait Posture 21:212–225: soft-tissue
/// artefact up to 10–30 mm on the thigh, less on the shank). PS ss3's left knee fitted with
/// 30.7 mm while its shank cluster deformed by up to 23 mm RMS in swing, and gave a medial
/// peak of 4.4 BW.
pub const KNEE_MAX_RESIDUAL_M: f64 = 0.015;

/// A thigh or shank cluster deforms in a frame when its markers lie further than this from
/// its rigidly fitted shape, RMS, m. On the bundled trials neither ever exceeds 3.0 mm
/// (Vicon ≤ 3.0, subject01 ≤ 2.6); PS's reach 15–23 mm in swing, where a marker slides or is
/// mislabelled. A knee fit whose residual is too large says how many frames passed it.
pub const CLUSTER_MAX_DEFORMATION_M: f64 = 0.005;

/// Half the spacing of the virtual epicondyles and malleoli placed along a functional axis,
/// m: [`Calibration`] builds the frames from landmark pairs, of which only the midpoint and
/// the direction count.
const VIRTUAL_HALF_WIDTH_M: f64 = 0.05;

/// A calibration and what it was made from.
#[derive(Debug, Clone, PartialEq)]
pub struct FunctionalCalibration {
    /// The calibrated subject.
    pub calibration: Calibration,
    /// One line per segment (pelvis, then thigh, shank and foot of each leg): which method
    /// placed its joint centres and axes, and the motion it used.
    pub notes: Vec<String>,
}

/// Why a functional (or auto) calibration failed. Each is one line naming the segment, its
/// markers and what would fix it; the caller adds the file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FunctionalError {
    /// The static landmarks were asked for (or the mode is `static`) and failed.
    #[error(transparent)]
    Static(#[from] CalibrationError),
    /// A cluster has all its markers in too few frames to fix its shape.
    #[error(
        "functional calibration: the {segment} cluster ({markers}, the marker set's `{key}`) \
         has all its markers in only {frames} frames, at least {MIN_FRAMES} are needed; fill \
         the gaps or list markers that are tracked"
    )]
    Cluster {
        /// e.g. `right shank`.
        segment: String,
        /// Its marker names.
        markers: String,
        /// e.g. `right.shank_cluster`.
        key: String,
        /// Frames with every marker visible.
        frames: usize,
    },
    /// No frame has every pelvis marker, which tell right from left.
    #[error(
        "functional calibration: no frame has every pelvis marker ({markers}); the pelvis \
         tells the knee axis's right from left and carries the hip centres: check the marker \
         set's `pelvis` keys"
    )]
    NoPelvis {
        /// The pelvis markers.
        markers: String,
    },
    /// A joint's motion cannot pin down its centre or axis.
    #[error(
        "functional calibration: {side} {joint} by {} ({markers}): {reason}; {}",
        .joint.method(),
        .joint.fix(side)
    )]
    Motion {
        /// `right` or `left`.
        side: &'static str,
        /// Which joint.
        joint: Joint,
        /// The two clusters' markers.
        markers: String,
        /// What the motion lacked.
        reason: MotionError,
    },
    /// The knee axis fits the clusters' motion too badly to be a hinge's: a cluster deforms.
    #[error(
        "functional calibration: {side} knee by SARA ({markers}): the axis fits the thigh and \
         shank clusters' motion over {frames} frames with a {residual_mm:.1} mm RMS residual, \
         more than the {bound_mm:.0} mm skin motion explains; the thigh cluster deformed by \
         more than {deform_mm:.0} mm RMS in {} frames (up to {:.1} mm), the shank cluster in \
         {} (up to {:.1} mm); check those clusters for a loose, sliding or mislabelled marker, \
         or give a static trial with `{side}.knee_lateral` and `{side}.knee_medial` and \
         calibration = \"auto\"",
        .deformed[0], .worst_mm[0], .deformed[1], .worst_mm[1],
        bound_mm = KNEE_MAX_RESIDUAL_M * 1e3,
        deform_mm = CLUSTER_MAX_DEFORMATION_M * 1e3
    )]
    KneeResidual {
        /// `right` or `left`.
        side: &'static str,
        /// The two clusters' markers.
        markers: String,
        /// The SARA residual, mm.
        residual_mm: f64,
        /// Frames fitted.
        frames: usize,
        /// Frames where the thigh and the shank cluster deformed past the bound.
        deformed: [usize; 2],
        /// The worst deformation of each, RMS, mm.
        worst_mm: [f64; 2],
    },
    /// The joint centres found leave a segment without axes (e.g. the ankle centre on the
    /// knee axis).
    #[error(
        "functional calibration: the {segment} axes cannot be built from the joint centres \
         found ({what}); check its clusters ({markers}) or give a static trial with its \
         landmarks and calibration = \"auto\""
    )]
    Degenerate {
        /// e.g. `right shank`.
        segment: String,
        /// Which landmarks coincide.
        what: &'static str,
        /// Its clusters' markers.
        markers: String,
    },
}

/// A joint found from motion, in errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Joint {
    /// The knee, by SARA.
    Knee,
    /// The ankle, by SCoRE.
    Ankle,
}

impl std::fmt::Display for Joint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Joint::Knee => "knee",
            Joint::Ankle => "ankle",
        })
    }
}

impl Joint {
    /// The method that finds it.
    pub fn method(self) -> &'static str {
        match self {
            Joint::Knee => "SARA",
            Joint::Ankle => "SCoRE",
        }
    }

    /// What would let a calibration place it.
    fn fix(self, side: &str) -> String {
        match self {
            Joint::Knee => format!(
                "record the knee flexing through 30° or more (walking does), or give a static \
                 trial with `{side}.knee_lateral` and `{side}.knee_medial` and calibration = \
                 \"auto\""
            ),
            Joint::Ankle => format!(
                "record the ankle flexing and turning (walking usually does), or give a static \
                 trial with `{side}.ankle_lateral` and `{side}.ankle_medial` and calibration = \
                 \"auto\""
            ),
        }
    }
}

/// Where the knee centre sits along the functional knee axis: the signed distance from the
/// axis's reference point, given the hip centre's and the ankle centre's positions along the
/// axis (`hip_along_m`, `ankle_along_m`) and their distances from it (`hip_off_m`,
/// `ankle_off_m`).
///
/// The axis fixes the knee centre but for one coordinate, nearly medio-lateral. In a
/// neutrally aligned leg the mechanical axis, the line from the hip centre to the ankle
/// centre, passes through the knee centre (Moreland, Bassett & Hanker 1987, J Bone Joint Surg
/// Am 69:745–749). Straighten the leg about the knee axis, so that hip and ankle lie on
/// opposite sides of it in one plane: the line between them crosses the axis at the fraction
/// hip_off / (hip_off + ankle_off) of the way from the hip's position along it to the
/// ankle's. Positions along a hinge axis do not change as it turns, so this needs no pose.
///
/// Why not the foot of the perpendicular from the hip alone: the functional axis is tilted
/// from the femur's perpendicular by a few degrees, which over a 0.4 m femur moves that foot
/// 23–43 mm along the axis (measured on the bundled trials). The tilt moves the hip's and the
/// ankle's feet in opposite directions, by lever arms in proportion to their distances, so
/// the interpolation cancels it. Its remaining error is the leg's own alignment: in a varus
/// knee the centre sits lateral of the hip–ankle line, and is placed medial of the truth.
pub fn knee_centre_along_axis_m(
    hip_along_m: f64,
    hip_off_m: f64,
    ankle_along_m: f64,
    ankle_off_m: f64,
) -> Option<f64> {
    let span = hip_off_m + ankle_off_m;
    (span > 1e-6).then(|| hip_along_m + (ankle_along_m - hip_along_m) * hip_off_m / span)
}

/// Marker names of `idx`, comma-separated.
fn names_of(names: &[String], idx: &[usize]) -> String {
    idx.iter()
        .map(|&i| names.get(i).map_or_else(|| format!("#{i}"), String::clone))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The marker pelvis frame (origin at the ASIS midpoint) and both hip centres from the
/// marker set's hip model, in one frame.
fn pelvis_in(set: &MarkerSet, frame: &[[f64; 3]]) -> Option<(RigidPose, [Vector3<f64>; 2])> {
    let r = mean_of(frame, &set.right_asis)?;
    let l = mean_of(frame, &set.left_asis)?;
    let s = mean_of(frame, &set.sacrum)?;
    let (rotation, hips) = pelvis(r, l, s, set.hip_centres_m.as_ref())?;
    Some((
        RigidPose {
            rotation,
            origin_m: 0.5 * (r + l),
        },
        hips,
    ))
}

/// Frames where both poses exist.
fn paired(a: &[Option<RigidPose>], b: &[Option<RigidPose>]) -> Vec<(RigidPose, RigidPose)> {
    a.iter()
        .zip(b)
        .filter_map(|(a, b)| Some(((*a)?, (*b)?)))
        .collect()
}

/// Mean of some points (`None` when there are none).
fn mean(points: impl IntoIterator<Item = Vector3<f64>>) -> Option<Vector3<f64>> {
    let (sum, n) = points
        .into_iter()
        .fold((Vector3::zeros(), 0usize), |(s, n), p| (s + p, n + 1));
    (n > 0).then(|| sum / n as f64)
}

/// The rotation nearest (chordally) to the mean of some rotations: the polar factor of their
/// sum, by SVD.
fn mean_rotation(rotations: impl IntoIterator<Item = Matrix3<f64>>) -> Option<Matrix3<f64>> {
    let sum: Matrix3<f64> = rotations.into_iter().sum();
    let svd = sum.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * v_t;
    r.iter().all(|v| v.is_finite()).then_some(r)
}

/// A cluster's shape and its poses in every motion frame where it is rigid.
struct Cluster {
    shape: Vec<Vector3<f64>>,
    markers: Vec<usize>,
    motion: Vec<Option<RigidPose>>,
    /// Per motion frame, the RMS distance of its markers from the fitted shape, m (NaN
    /// without a pose): how far from rigid the cluster is there.
    fit_rms_m: Vec<f64>,
}

impl Cluster {
    fn new(
        markers: &[usize],
        motion_frames: &[Vec<[f64; 3]>],
        names: &[String],
        segment: String,
        key: String,
    ) -> Result<Cluster, FunctionalError> {
        let complete_frames = || {
            motion_frames
                .iter()
                .filter(|f| complete(f, markers).is_some())
                .count()
        };
        let error = |frames| FunctionalError::Cluster {
            segment: segment.clone(),
            markers: names_of(names, markers),
            key: key.clone(),
            frames,
        };
        let shape =
            cluster_shape(motion_frames, markers).ok_or_else(|| error(complete_frames()))?;
        let (motion, fit_rms_m) = motion_frames
            .iter()
            .map(|f| match cluster_fit(&shape, f, markers) {
                Some((pose, rms)) => (Some(pose), rms),
                None => (None, f64::NAN),
            })
            .unzip();
        Ok(Cluster {
            shape,
            markers: markers.to_vec(),
            motion,
            fit_rms_m,
        })
    }

    fn pose(&self, frame: &[[f64; 3]]) -> Option<RigidPose> {
        cluster_pose(&self.shape, frame, &self.markers)
    }

    /// The mean position of `landmark` (a list of markers, averaged) in this cluster's frame
    /// over the static frames where both are visible; `None` if it never is.
    fn static_landmark(
        &self,
        frames: &[Vec<[f64; 3]>],
        landmark: &[usize],
    ) -> Option<Vector3<f64>> {
        mean(frames.iter().filter_map(|f| {
            let pose = self.pose(f)?;
            Some(pose.to_local(&mean_of(f, landmark)?))
        }))
    }
}

/// One leg's hip centre: from SCoRE, or the marker set's model (and why not SCoRE).
enum Hip {
    Score(BallJoint),
    Model(Option<MotionError>),
}

/// Calibrates `set` for `mode`: `static` is [`Calibration::from_static`]; `functional` finds
/// every joint from `motion_frames` (the walking trial); `auto` is `static` when the static
/// trial has every landmark, else takes each joint's landmarks from the static trial where it
/// has them and from the motion where not. `static_frames` is the manifest's static trial, or
/// `None` when the walking trial is its own (the default); its mean posture is where the
/// ankle angle is 0. Both frame lists are indexed by `names` (NaN = missing). `analysed` are
/// the legs the analysis computes (the config's `subject.legs`): a leg outside it whose joints
/// cannot be found is left uncalibrated with a note instead of failing the trial.
pub fn calibrate(
    set: MarkerSet,
    mode: CalibrationMode,
    motion_frames: &[Vec<[f64; 3]>],
    static_frames: Option<&[Vec<[f64; 3]>]>,
    names: &[String],
    analysed: &[Leg],
) -> Result<FunctionalCalibration, FunctionalError> {
    let tag = mode.name();
    let (static_frames, source) = match static_frames {
        Some(frames) => (frames, "the static trial"),
        None => (motion_frames, "the walking trial"),
    };
    if mode != CalibrationMode::Functional {
        match Calibration::from_static(set.clone(), static_frames, names) {
            Ok(calibration) => {
                let notes = static_notes(tag, source);
                return Ok(FunctionalCalibration { calibration, notes });
            }
            Err(e) if mode == CalibrationMode::Static => return Err(e.into()),
            // Auto: some landmark is missing; each joint below takes what the static trial has.
            Err(_) => {}
        }
    }
    let pelvis_motion: Vec<Option<(RigidPose, [Vector3<f64>; 2])>> =
        motion_frames.iter().map(|f| pelvis_in(&set, f)).collect();
    let pelvis_poses = pelvis_motion
        .iter()
        .map(|p| p.map(|(pose, _)| pose))
        .collect();
    let ctx = Context {
        set: &set,
        tag,
        functional: mode == CalibrationMode::Functional,
        motion_frames,
        static_frames,
        source,
        names,
        pelvis_motion,
        pelvis_poses,
    };
    if ctx.pelvis_poses.iter().all(Option::is_none) {
        return Err(FunctionalError::NoPelvis {
            markers: ctx.pelvis_markers(),
        });
    }
    let [right, left] = Leg::BOTH.map(|leg| leg_or_skipped(&ctx, leg, analysed));
    let (right, left) = (right?, left?);
    let any_score_hip = [&right, &left]
        .iter()
        .any(|r| matches!(r, LegOutcome::Calibrated(r) if r.score_hip));
    let mut notes = vec![format!(
        "calibration ({tag}): pelvis: {}",
        pelvis_note(any_score_hip, &set)
    )];
    let (landmarks, hips_pelvis_m) = take_legs(&ctx, [right, left], &mut notes);
    let mut set = set;
    if any_score_hip {
        // Both or neither, as the marker set gives them: the other leg keeps its model's.
        set.hip_centres_m = Some(hips_pelvis_m.map(Into::into));
    }
    Ok(FunctionalCalibration {
        calibration: Calibration::from_landmarks(set, landmarks),
        notes,
    })
}

/// Each leg's landmarks (none for a leg skipped) and hip centre in the pelvis frame (a
/// skipped leg's from the hip model), with the legs' notes added to `notes`.
fn take_legs(
    ctx: &Context<'_>,
    outcomes: [LegOutcome; 2],
    notes: &mut Vec<String>,
) -> ([Option<LegLandmarks>; 2], [Vector3<f64>; 2]) {
    let mut landmarks = [None, None];
    let mut hips_pelvis_m = [Vector3::zeros(); 2];
    for (leg, result) in Leg::BOTH.into_iter().zip(outcomes) {
        match result {
            LegOutcome::Calibrated(r) => {
                notes.extend(r.notes);
                hips_pelvis_m[leg.index()] = r.hip_pelvis_m;
                landmarks[leg.index()] = Some(r.landmarks);
            }
            LegOutcome::Skipped(note) => {
                notes.push(note);
                // Its hip centre still places the pelvis origin, from the hip model.
                if let Some(h) = ctx.model_hip_pelvis_m(leg) {
                    hips_pelvis_m[leg.index()] = h;
                }
            }
        }
    }
    (landmarks, hips_pelvis_m)
}

/// Where the hip centres in the pelvis came from.
fn pelvis_note(any_score_hip: bool, set: &MarkerSet) -> &'static str {
    if any_score_hip {
        "hip centres by SCoRE where the hip moved enough (see the thighs)"
    } else if set.hip_centres_m.is_some() {
        "hip centres given by the marker set"
    } else {
        "hip centres by Harrington 2007"
    }
}

/// The notes of a calibration whose every landmark came from `source`.
fn static_notes(tag: &str, source: &str) -> Vec<String> {
    let mut notes = vec![format!(
        "calibration ({tag}): pelvis: hip centres by the marker set's model"
    )];
    for leg in Leg::BOTH {
        for seg in ["thigh", "shank", "foot"] {
            notes.push(format!(
                "calibration ({tag}): {} {seg}: the landmarks in {source}",
                leg.name()
            ));
        }
    }
    notes
}

/// A leg calibrated, or left uncalibrated with the note that says why.
enum LegOutcome {
    Calibrated(Box<LegResult>),
    Skipped(String),
}

/// One leg calibrated, or, for a leg not in `analysed` whose joints cannot be found, the note
/// that says it is left uncalibrated: a leg nobody analyses must not stop the trial. A
/// failure on an analysed leg is the error.
fn leg_or_skipped(
    ctx: &Context<'_>,
    leg: Leg,
    analysed: &[Leg],
) -> Result<LegOutcome, FunctionalError> {
    match calibrate_leg(ctx, leg) {
        Ok(result) => Ok(LegOutcome::Calibrated(Box::new(result))),
        Err(e) if !analysed.contains(&leg) => Ok(LegOutcome::Skipped(format!(
            "calibration ({}): {} leg: not calibrated, its thigh, shank and foot are invalid in \
             every frame; it is not analysed (the config's `subject.legs`), so the trial goes \
             on without it ({e})",
            ctx.tag,
            leg.name()
        ))),
        Err(e) => Err(e),
    }
}

/// What the frames show, shared by both legs.
struct Context<'a> {
    set: &'a MarkerSet,
    tag: &'static str,
    functional: bool,
    motion_frames: &'a [Vec<[f64; 3]>],
    static_frames: &'a [Vec<[f64; 3]>],
    /// What `static_frames` are, for the notes: "the static trial" or "the walking trial".
    source: &'static str,
    names: &'a [String],
    /// Per motion frame: the marker pelvis frame and the model's hip centres.
    pelvis_motion: Vec<Option<(RigidPose, [Vector3<f64>; 2])>>,
    /// Per motion frame: the marker pelvis frame.
    pelvis_poses: Vec<Option<RigidPose>>,
}

impl Context<'_> {
    /// The marker set's hip centre of `leg` in the marker pelvis frame, averaged over the
    /// motion frames.
    fn model_hip_pelvis_m(&self, leg: Leg) -> Option<Vector3<f64>> {
        mean(self.pelvis_motion.iter().filter_map(|p| {
            let (pose, hips) = (*p)?;
            Some(pose.to_local(&hips[leg.index()]))
        }))
    }

    fn pelvis_markers(&self) -> String {
        let mut all = self.set.right_asis.clone();
        all.extend(&self.set.left_asis);
        all.extend(&self.set.sacrum);
        names_of(self.names, &all)
    }
}

/// One leg calibrated: its landmarks, a note per segment, and its hip centre in the marker
/// pelvis frame (for the marker set, when SCoRE placed either hip).
struct LegResult {
    landmarks: LegLandmarks,
    notes: [String; 3],
    hip_pelvis_m: Vector3<f64>,
    score_hip: bool,
}

/// The knee's SARA axis between the thigh and shank clusters. A residual above
/// [`KNEE_MAX_RESIDUAL_M`] is not skin motion, and is an error that says in how many frames
/// either cluster deformed past [`CLUSTER_MAX_DEFORMATION_M`], and by how much at worst.
///
/// Why not leave those frames out and fit again: on PS ss3's left knee that brought the
/// residual from 30.7 to 6.9 mm on 89 of 144 frames, yet the medial peak rose from 4.4 to
/// 4.6 BW and KAM from 87 to 92 N·m (in vivo: 1.7 BW). The same deforming cluster carries
/// the knee in every stance frame, so a good-looking refit would hide an untrustworthy
/// result; the lab is better served by being told which cluster to fix. `markers` names
/// both clusters.
fn knee_axis(
    thigh: &Cluster,
    shank: &Cluster,
    side: &'static str,
    markers: impl Fn() -> String,
) -> Result<HingeAxis, FunctionalError> {
    let pairs = paired(&thigh.motion, &shank.motion);
    let axis =
        sara(&pairs, KNEE_MIN_ROTATION_RMS_DEG).map_err(|reason| FunctionalError::Motion {
            side,
            joint: Joint::Knee,
            markers: markers(),
            reason,
        })?;
    if axis.residual_rms_m <= KNEE_MAX_RESIDUAL_M {
        return Ok(axis);
    }
    let deformed = |c: &Cluster| {
        c.fit_rms_m
            .iter()
            .filter(|r| **r > CLUSTER_MAX_DEFORMATION_M)
            .count()
    };
    let worst = |c: &Cluster| {
        c.fit_rms_m
            .iter()
            .copied()
            .filter(|r| r.is_finite())
            .fold(0.0, f64::max)
    };
    Err(FunctionalError::KneeResidual {
        side,
        markers: markers(),
        residual_mm: axis.residual_rms_m * 1e3,
        frames: pairs.len(),
        deformed: [deformed(thigh), deformed(shank)],
        worst_mm: [worst(thigh) * 1e3, worst(shank) * 1e3],
    })
}

/// One leg's hip, knee and ankle, each from the static trial or the motion as the mode says.
fn calibrate_leg(ctx: &Context<'_>, leg: Leg) -> Result<LegResult, FunctionalError> {
    let m = &ctx.set.legs[leg.index()];
    let (side, s) = (leg.name(), leg.side_sign());
    let cluster = |markers: &[usize], seg: &str| {
        Cluster::new(
            markers,
            ctx.motion_frames,
            ctx.names,
            format!("{side} {seg}"),
            format!("{side}.{seg}_cluster"),
        )
    };
    let thigh = cluster(&m.thigh_cluster, "thigh")?;
    let shank = cluster(&m.shank_cluster, "shank")?;
    let foot = cluster(&m.foot_cluster, "foot")?;

    let (hip_thigh_m, hip_pelvis_m, hip_note, score_hip) = leg_hip(ctx, leg, &thigh)?;
    let (ankle_shank_m, ankle_foot_m, malleoli_shank, ankle_note) =
        leg_ankle(ctx, leg, &shank, &foot)?;
    let (thigh_knee, shank_knee, knee_note) =
        leg_knee(ctx, leg, (&thigh, &shank), hip_thigh_m, ankle_shank_m)?;
    let knee_shank_m = 0.5 * (shank_knee[0] + shank_knee[1]);
    // Only the malleoli's midpoint enters the shank frame; without them, a virtual pair
    // along the knee axis.
    let (ankle_lat, ankle_med) = malleoli_shank.unwrap_or_else(|| {
        let d = shank_knee[0] - shank_knee[1];
        (ankle_shank_m + 0.5 * d, ankle_shank_m - 0.5 * d)
    });

    let (foot_offset, posture) = foot_offset(
        ctx,
        leg,
        (&shank, &foot),
        shank_knee,
        knee_shank_m,
        ankle_shank_m,
    )?;
    // Virtual heel, toe and malleoli in the foot frame that make its heel–toe frame the
    // foot cluster's own axes, so that the offset above is the whole rotation.
    let wf = VIRTUAL_HALF_WIDTH_M;
    let foot_heel_m = ankle_foot_m;
    let foot_toe_m = ankle_foot_m + Vector3::new(wf, 0.0, 0.0);
    let foot_ankle_lateral_m = ankle_foot_m + Vector3::new(0.0, 0.0, s * wf);
    let foot_ankle_medial_m = ankle_foot_m - Vector3::new(0.0, 0.0, s * wf);

    let tag_seg =
        |seg: &str, what: String| format!("calibration ({}): {side} {seg}: {what}", ctx.tag);
    let notes = [
        tag_seg("thigh", format!("{hip_note}; {knee_note}")),
        tag_seg("shank", format!("{knee_note}; {ankle_note}")),
        tag_seg(
            "foot",
            format!("{ankle_note}; ankle angle 0 in {posture}'s mean posture"),
        ),
    ];
    let landmarks = LegLandmarks {
        thigh_shape_m: thigh.shape,
        thigh_knee_lateral_m: thigh_knee[0],
        thigh_knee_medial_m: thigh_knee[1],
        shank_shape_m: shank.shape,
        shank_knee_lateral_m: shank_knee[0],
        shank_knee_medial_m: shank_knee[1],
        shank_ankle_lateral_m: ankle_lat,
        shank_ankle_medial_m: ankle_med,
        foot_shape_m: foot.shape,
        foot_ankle_centre_m: ankle_foot_m,
        foot_heel_m,
        foot_toe_m,
        foot_ankle_lateral_m,
        foot_ankle_medial_m,
        foot_offset,
    };
    Ok(LegResult {
        landmarks,
        notes,
        hip_pelvis_m,
        score_hip,
    })
}

/// A leg's hip centre in the thigh cluster's and the pelvis's frames, and its note: SCoRE
/// between the marker pelvis frame and the thigh cluster, or the marker set's model
/// (Harrington 2007, or its given centres). Also says whether SCoRE found it.
fn leg_hip(
    ctx: &Context<'_>,
    leg: Leg,
    thigh: &Cluster,
) -> Result<(Vector3<f64>, Vector3<f64>, String, bool), FunctionalError> {
    let hip = if ctx.functional {
        let pairs = paired(&ctx.pelvis_poses, &thigh.motion);
        match score(&pairs, HIP_MIN_OFF_AXIS_RMS_DEG) {
            Ok(ball) => Hip::Score(ball),
            Err(e) => Hip::Model(Some(e)),
        }
    } else {
        Hip::Model(None)
    };
    let model_hip_lab = |f: usize| ctx.pelvis_motion[f].map(|(_, h)| h[leg.index()]);
    let (hip_thigh_m, hip_pelvis_m, hip_note) = match &hip {
        Hip::Score(ball) => (
            ball.centre_child_m,
            ball.centre_parent_m,
            format!(
                "hip centre by SCoRE (pelvis–thigh, {} frames, {:.1}° RMS off its main \
                     axis, residual {:.1} mm)",
                ball.spread.frames,
                ball.spread.off_axis_rms_deg,
                ball.residual_rms_m * 1e3
            ),
        ),
        Hip::Model(refused) => {
            let thigh_local = mean(
                (0..ctx.motion_frames.len())
                    .filter_map(|f| Some(thigh.motion[f]?.to_local(&model_hip_lab(f)?))),
            );
            let pelvis_local = ctx.model_hip_pelvis_m(leg);
            let (Some(t), Some(p)) = (thigh_local, pelvis_local) else {
                return Err(FunctionalError::NoPelvis {
                    markers: ctx.pelvis_markers(),
                });
            };
            let model = if ctx.set.hip_centres_m.is_some() {
                "the marker set's hip centres"
            } else {
                "Harrington 2007"
            };
            let why = match refused {
                Some(e) => format!(" (SCoRE refused: {e})"),
                None => String::new(),
            };
            (t, p, format!("hip centre by {model}{why}"))
        }
    };

    Ok((
        hip_thigh_m,
        hip_pelvis_m,
        hip_note,
        matches!(hip, Hip::Score(_)),
    ))
}

/// A leg's ankle centre in the shank and foot clusters' frames, the malleoli in the shank's
/// frame when the static trial has them (auto), and its note; else SCoRE between the shank
/// and foot clusters.
#[allow(
    clippy::type_complexity,
    reason = "the ankle's four results, named at the one call"
)]
fn leg_ankle(
    ctx: &Context<'_>,
    leg: Leg,
    shank: &Cluster,
    foot: &Cluster,
) -> Result<
    (
        Vector3<f64>,
        Vector3<f64>,
        Option<(Vector3<f64>, Vector3<f64>)>,
        String,
    ),
    FunctionalError,
> {
    let m = &ctx.set.legs[leg.index()];
    let side = leg.name();
    let static_malleoli = if ctx.functional {
        None
    } else {
        match (
            shank.static_landmark(ctx.static_frames, &m.ankle_lateral),
            shank.static_landmark(ctx.static_frames, &m.ankle_medial),
        ) {
            (Some(lat), Some(med)) => {
                let mut both = m.ankle_lateral.clone();
                both.extend(&m.ankle_medial);
                foot.static_landmark(ctx.static_frames, &both)
                    .map(|centre_foot| (lat, med, centre_foot))
            }
            _ => None,
        }
    };
    let (ankle_shank_m, ankle_foot_m, malleoli_shank, ankle_note) = match static_malleoli {
        Some((lat, med, centre_foot)) => (
            0.5 * (lat + med),
            centre_foot,
            Some((lat, med)),
            format!("ankle centre from the malleoli in {}", ctx.source),
        ),
        None => {
            let pairs = paired(&shank.motion, &foot.motion);
            let ball = score(&pairs, ANKLE_MIN_OFF_AXIS_RMS_DEG).map_err(|reason| {
                FunctionalError::Motion {
                    side,
                    joint: Joint::Ankle,
                    markers: two(ctx, shank, foot),
                    reason,
                }
            })?;
            (
                ball.centre_parent_m,
                ball.centre_child_m,
                None,
                format!(
                    "ankle centre by SCoRE (shank–foot, {} frames, {:.1}° RMS off its main \
                     axis, residual {:.1} mm)",
                    ball.spread.frames,
                    ball.spread.off_axis_rms_deg,
                    ball.residual_rms_m * 1e3
                ),
            )
        }
    };

    Ok((ankle_shank_m, ankle_foot_m, malleoli_shank, ankle_note))
}

/// The knee's lateral and medial epicondyles, in one segment's frame, m.
type Epicondyles = [Vector3<f64>; 2];

/// A leg's knee epicondyles in the thigh's and the shank's frames, and its note: from the
/// static trial where it has them (auto), else two virtual points on the SARA axis about the
/// centre where the hip–ankle line crosses it.
fn leg_knee(
    ctx: &Context<'_>,
    leg: Leg,
    (thigh, shank): (&Cluster, &Cluster),
    hip_thigh_m: Vector3<f64>,
    ankle_shank_m: Vector3<f64>,
) -> Result<(Epicondyles, Epicondyles, String), FunctionalError> {
    let m = &ctx.set.legs[leg.index()];
    let (side, s) = (leg.name(), leg.side_sign());
    let static_epicondyles = if ctx.functional {
        None
    } else {
        match (
            thigh.static_landmark(ctx.static_frames, &m.knee_lateral),
            thigh.static_landmark(ctx.static_frames, &m.knee_medial),
            shank.static_landmark(ctx.static_frames, &m.knee_lateral),
            shank.static_landmark(ctx.static_frames, &m.knee_medial),
        ) {
            (Some(a), Some(b), Some(c), Some(d)) => Some(([a, b], [c, d])),
            _ => None,
        }
    };
    let (thigh_knee, shank_knee, knee_note) = match static_epicondyles {
        Some((t, sh)) => (
            t,
            sh,
            format!(
                "knee centre and axis from the epicondyles in {}",
                ctx.source
            ),
        ),
        None => {
            let axis = knee_axis(thigh, shank, side, || two(ctx, thigh, shank))?;
            // Signed to the subject's right: the pelvis's z (left to right ASIS).
            let axis = axis.signed_toward((0..ctx.motion_frames.len()).filter_map(|f| {
                Some((
                    thigh.motion[f]?,
                    ctx.pelvis_poses[f]?.rotation.column(2).into_owned(),
                ))
            }));
            let along = knee_centre_along_axis_m(
                axis.along_parent_m(&hip_thigh_m),
                axis.distance_parent_m(&hip_thigh_m),
                axis.along_child_m(&ankle_shank_m),
                axis.distance_child_m(&ankle_shank_m),
            )
            .ok_or_else(|| FunctionalError::Degenerate {
                segment: format!("{side} thigh"),
                what: "the hip and ankle centres both on the knee axis",
                markers: two(ctx, thigh, shank),
            })?;
            let (k_thigh, k_shank) = axis.point_at(along);
            let w = s * VIRTUAL_HALF_WIDTH_M;
            (
                [
                    k_thigh + w * axis.direction_parent,
                    k_thigh - w * axis.direction_parent,
                ],
                [
                    k_shank + w * axis.direction_child,
                    k_shank - w * axis.direction_child,
                ],
                format!(
                    "knee axis by SARA (thigh–shank, {} frames, {:.1}° RMS about it, \
                     residual {:.1} mm), knee centre where the hip–ankle line crosses it",
                    axis.spread.frames,
                    axis.spread.main_axis_rms_deg,
                    axis.residual_rms_m * 1e3
                ),
            )
        }
    };
    Ok((thigh_knee, shank_knee, knee_note))
}

/// The foot's rotation offset from the shank's frame, carried by the foot cluster from the
/// reference posture (the static trial's frames, averaged, else the walking trial's), as
/// Calibration::from_static's static offset makes it: ankle angle 0 there. Also names the
/// posture.
fn foot_offset(
    ctx: &Context<'_>,
    leg: Leg,
    (shank, foot): (&Cluster, &Cluster),
    shank_knee: [Vector3<f64>; 2],
    knee_shank_m: Vector3<f64>,
    ankle_shank_m: Vector3<f64>,
) -> Result<(Matrix3<f64>, &'static str), FunctionalError> {
    let (side, s) = (leg.name(), leg.side_sign());
    let shank_frame = |pose: &RigidPose| {
        segment_rotation(
            pose.to_lab(&knee_shank_m) - pose.to_lab(&ankle_shank_m),
            s * (pose.rotation * (shank_knee[0] - shank_knee[1])),
        )
    };
    let offsets = |frames: &[Vec<[f64; 3]>]| {
        let list: Vec<Matrix3<f64>> = frames
            .iter()
            .filter_map(|f| {
                let (sp, fp) = (shank.pose(f)?, foot.pose(f)?);
                Some(fp.rotation.transpose() * shank_frame(&sp)?)
            })
            .collect();
        (!list.is_empty()).then(|| mean_rotation(list)).flatten()
    };
    Ok(match offsets(ctx.static_frames) {
        Some(o) => (o, ctx.source),
        None => (
            offsets(ctx.motion_frames).ok_or_else(|| FunctionalError::Degenerate {
                segment: format!("{side} shank"),
                what: "the knee and ankle centres coincide, or the knee axis is along the shank",
                markers: two(ctx, shank, foot),
            })?,
            "the walking trial",
        ),
    })
}

/// Two clusters' marker names, for an error about the joint between them.
fn two(ctx: &Context<'_>, a: &Cluster, b: &Cluster) -> String {
    format!(
        "{}; {}",
        names_of(ctx.names, &a.markers),
        names_of(ctx.names, &b.markers)
    )
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::{Rotation3, Unit};
    use proptest::prelude::*;

    /// A small deterministic generator (SplitMix64), so the noise tests are reproducible.
    struct Rng(u64);
    impl Rng {
        fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        fn uniform(&mut self) -> f64 {
            (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
        }
        /// Standard normal (Box–Muller).
        fn normal(&mut self) -> f64 {
            let u1 = self.uniform().max(1e-300);
            let u2 = self.uniform();
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        }
        fn vector(&mut self, sd: f64) -> Vector3<f64> {
            Vector3::new(self.normal(), self.normal(), self.normal()) * sd
        }
    }

    fn rotation(axis: Vector3<f64>, angle: f64) -> Matrix3<f64> {
        Rotation3::from_axis_angle(&Unit::new_normalize(axis), angle).into_inner()
    }

    /// A parent that wanders (turns up to ~35° and translates ~0.3 m, as a thigh in gait).
    fn parent_pose(i: usize) -> RigidPose {
        let t = i as f64 * 0.05;
        RigidPose {
            rotation: rotation(Vector3::new(0.3, 1.0, 0.2), 0.6 * t.sin())
                * rotation(Vector3::new(1.0, 0.1, 0.0), 0.3 * (1.7 * t).cos()),
            origin_m: Vector3::new(0.3 * t.cos(), 0.1 * t, 0.9 + 0.02 * (3.0 * t).sin()),
        }
    }

    /// The child's pose when it turns about `axis` through `centre` (both in the parent's
    /// frame) by `relative`, with the child's technical frame offset from the parent's by a
    /// fixed transform.
    fn child_pose(parent: &RigidPose, centre: &Vector3<f64>, relative: &Matrix3<f64>) -> RigidPose {
        // Child technical frame in the parent at rest: rotated and 0.25 m below the centre.
        let rest = RigidPose {
            rotation: rotation(Vector3::new(0.2, -0.5, 1.0), 0.7),
            origin_m: centre + Vector3::new(0.03, -0.25, 0.05),
        };
        // x_parent = relative · (x_rest − centre) + centre with x_rest = rest(x_child).
        let in_parent = RigidPose {
            rotation: relative * rest.rotation,
            origin_m: relative * (rest.origin_m - centre) + centre,
        };
        RigidPose {
            rotation: parent.rotation * in_parent.rotation,
            origin_m: parent.to_lab(&in_parent.origin_m),
        }
    }

    fn distance_to_line(p: &Vector3<f64>, on: &Vector3<f64>, dir: &Vector3<f64>) -> f64 {
        let d = p - on;
        (d - dir * d.dot(dir)).norm()
    }

    fn hinge_pairs(
        axis: &Vector3<f64>,
        point: &Vector3<f64>,
        range_rad: f64,
        frames: usize,
    ) -> Vec<(RigidPose, RigidPose)> {
        (0..frames)
            .map(|i| {
                let p = parent_pose(i);
                // Flexion from 0 to range_rad and back, as a knee through a gait cycle.
                let angle = 0.5 * range_rad * (1.0 - (i as f64 * 0.13).cos());
                let c = child_pose(&p, point, &rotation(*axis, angle));
                (p, c)
            })
            .collect()
    }

    #[test]
    fn sara_recovers_a_known_hinge_exactly_without_noise() {
        let axis = Vector3::new(0.1, 0.05, 1.0).normalize();
        let point = Vector3::new(0.02, -0.38, 0.04);
        let pairs = hinge_pairs(&axis, &point, 60f64.to_radians(), 200);
        let hinge = sara(&pairs, 10.0).unwrap();
        let angle = hinge.direction_parent.dot(&axis).abs().acos();
        assert!(angle < 1e-8, "axis off by {angle} rad");
        assert!(distance_to_line(&hinge.point_parent_m, &point, &axis) < 1e-9);
        assert!(hinge.residual_rms_m < 1e-10, "{}", hinge.residual_rms_m);
        // Both frames' versions are one lab line with one sign.
        for (p, c) in &pairs {
            let a = p.rotation * hinge.direction_parent;
            let b = c.rotation * hinge.direction_child;
            assert!((a - b).norm() < 1e-9);
            assert!(
                (p.to_lab(&hinge.point_parent_m) - c.to_lab(&hinge.point_child_m)).norm() < 1e-9
            );
        }
        // 60° from 0 and back: the RMS about the axis is that of a raised cosine.
        assert!(hinge.spread.main_axis_rms_deg > 15.0, "{:?}", hinge.spread);
        assert!(hinge.spread.off_axis_rms_deg < 1e-6, "{:?}", hinge.spread);
    }

    #[test]
    fn score_recovers_a_known_ball_joint_exactly_without_noise() {
        let centre = Vector3::new(-0.05, -0.08, 0.09);
        let pairs: Vec<_> = (0..150)
            .map(|i| {
                let t = i as f64 * 0.1;
                let relative = rotation(Vector3::z(), 0.5 * t.sin())
                    * rotation(Vector3::x(), 0.25 * (0.7 * t).cos())
                    * rotation(Vector3::y(), 0.15 * (1.3 * t).sin());
                let p = parent_pose(i);
                (p, child_pose(&p, &centre, &relative))
            })
            .collect();
        let ball = score(&pairs, 3.0).unwrap();
        assert!(
            (ball.centre_parent_m - centre).norm() < 1e-9,
            "{}",
            ball.centre_parent_m
        );
        assert!(ball.residual_rms_m < 1e-10);
        let child_centre = pairs[0].1.to_local(&pairs[0].0.to_lab(&centre));
        assert!((ball.centre_child_m - child_centre).norm() < 1e-9);
    }

    /// Markers at fixed spots in a cluster, with Gaussian noise, fitted back by the cluster
    /// code: what a functional fit sees from a real camera.
    fn noisy_cluster_pairs(
        rng: &mut Rng,
        truth: &[(RigidPose, RigidPose)],
        noise_m: f64,
    ) -> Vec<(RigidPose, RigidPose)> {
        // Four markers ~0.1 m apart around each technical origin, as a thigh or shank plate.
        let shape = [
            Vector3::new(0.06, 0.05, 0.0),
            Vector3::new(-0.05, 0.06, 0.01),
            Vector3::new(-0.04, -0.07, 0.02),
            Vector3::new(0.05, -0.04, -0.03),
        ];
        let mut frames = |which: usize| -> Vec<Vec<[f64; 3]>> {
            truth
                .iter()
                .map(|pair| {
                    let pose = if which == 0 { &pair.0 } else { &pair.1 };
                    shape
                        .iter()
                        .map(|s| (pose.to_lab(s) + rng.vector(noise_m)).into())
                        .collect()
                })
                .collect()
        };
        let (pf, cf) = (frames(0), frames(1));
        let markers = [0, 1, 2, 3];
        let ps = cluster_shape(&pf, &markers).unwrap();
        let cs = cluster_shape(&cf, &markers).unwrap();
        pf.iter()
            .zip(&cf)
            .map(|(p, c)| {
                (
                    cluster_pose(&ps, p, &markers).unwrap(),
                    cluster_pose(&cs, c, &markers).unwrap(),
                )
            })
            .collect()
    }

    /// The mean transform from fitted technical frames to the true ones (chordal mean of the
    /// rotations, mean of the translations).
    fn mean_transform<'a>(
        fitted: impl Iterator<Item = &'a RigidPose>,
        truth: impl Iterator<Item = &'a RigidPose>,
    ) -> RigidPose {
        let (mut r, mut t, mut n) = (Matrix3::zeros(), Vector3::zeros(), 0.0);
        for (f, tr) in fitted.zip(truth) {
            r += tr.rotation.transpose() * f.rotation;
            t += tr.to_local(&f.origin_m);
            n += 1.0;
        }
        let svd = (r / n).svd(true, true);
        let rotation = svd.u.unwrap() * svd.v_t.unwrap();
        RigidPose {
            rotation,
            origin_m: t / n,
        }
    }

    #[test]
    fn sara_and_score_stay_close_with_one_millimetre_of_marker_noise() {
        let mut rng = Rng(7);
        // Knee: 60° of flexion over 400 frames (two gait cycles at 100 Hz).
        let axis = Vector3::new(0.1, 0.05, 1.0).normalize();
        let point = Vector3::new(0.02, -0.38, 0.04);
        let truth = hinge_pairs(&axis, &point, 60f64.to_radians(), 400);
        let noisy = noisy_cluster_pairs(&mut rng, &truth, 0.001);
        let hinge = sara(&noisy, 10.0).unwrap();
        // The technical frames are the fitted clusters': map the answer into the true
        // parent frame through the mean fitted-to-true transform (one frame's fit carries
        // its own ~0.4° of noise, which would swamp the estimate's own error).
        let to_true = mean_transform(noisy.iter().map(|p| &p.0), truth.iter().map(|p| &p.0));
        let dir = to_true.rotation * hinge.direction_parent;
        let angle_deg = dir.dot(&axis).abs().min(1.0).acos().to_degrees();
        let offset_mm =
            1e3 * distance_to_line(&point, &to_true.to_lab(&hinge.point_parent_m), &dir);
        eprintln!("SARA with 1 mm noise: axis {angle_deg:.3}°, {offset_mm:.2} mm off");
        // 1 mm of noise on markers ~0.1 m apart turns each cluster by ~0.5°; averaged over
        // 400 frames the axis is found within a fraction of that (0.10°, 0.8 mm here).
        assert!(angle_deg < 0.5, "axis off by {angle_deg:.3}°");
        assert!(offset_mm < 2.0, "axis {offset_mm:.2} mm from the true one");

        // Hip: ±30° flexion, ±15° abduction, ±10° rotation.
        let centre = Vector3::new(-0.05, -0.08, 0.09);
        let truth: Vec<_> = (0..400)
            .map(|i| {
                let t = i as f64 * 0.07;
                let relative = rotation(Vector3::z(), 0.5 * t.sin())
                    * rotation(Vector3::x(), 0.25 * (0.7 * t).cos())
                    * rotation(Vector3::y(), 0.17 * (1.3 * t).sin());
                let p = parent_pose(i);
                (p, child_pose(&p, &centre, &relative))
            })
            .collect();
        let noisy = noisy_cluster_pairs(&mut rng, &truth, 0.001);
        let ball = score(&noisy, 3.0).unwrap();
        let to_true = mean_transform(noisy.iter().map(|p| &p.0), truth.iter().map(|p| &p.0));
        let error_mm = 1e3 * (to_true.to_lab(&ball.centre_parent_m) - centre).norm();
        eprintln!("SCoRE with 1 mm noise: centre {error_mm:.2} mm off");
        // √2 · residual / θ₁ bounds the worst direction at ~15 mm for this motion; random
        // noise averages far below that over 400 frames (0.8 mm here).
        assert!(error_mm < 2.0, "centre off by {error_mm:.2} mm");
    }

    #[test]
    fn too_little_motion_is_refused_with_the_motion_measured() {
        let axis = Vector3::z();
        let point = Vector3::new(0.0, -0.4, 0.0);
        // 6° of flexion: a subject standing still, swaying.
        let pairs = hinge_pairs(&axis, &point, 6f64.to_radians(), 100);
        match sara(&pairs, 10.0) {
            Err(MotionError::TooLittleMotion {
                measured_deg,
                needed_deg,
                ..
            }) => {
                assert!(measured_deg > 1.0 && measured_deg < 3.0, "{measured_deg}");
                assert_eq!(needed_deg, 10.0);
            }
            other => panic!("{other:?}"),
        }
        // A pure hinge gives SCoRE nothing off its axis.
        let pairs = hinge_pairs(&axis, &point, 60f64.to_radians(), 100);
        assert!(matches!(
            score(&pairs, 3.0),
            Err(MotionError::TooLittleMotion { .. })
        ));
        assert_eq!(
            sara(&pairs[..5], 10.0),
            Err(MotionError::TooFewFrames {
                frames: 5,
                needed: MIN_FRAMES
            })
        );
    }

    #[test]
    fn clusters_with_a_missing_marker_are_left_out() {
        let shape = vec![
            Vector3::new(0.05, 0.0, 0.0),
            Vector3::new(0.0, 0.05, 0.0),
            Vector3::new(0.0, 0.0, 0.05),
        ];
        let frame = vec![[0.05, 0.0, 1.0], [0.0, 0.05, 1.0], [f64::NAN; 3]];
        assert!(cluster_pose(&shape, &frame, &[0, 1, 2]).is_none());
        let frames: Vec<Vec<[f64; 3]>> = vec![frame; 20];
        assert!(cluster_shape(&frames, &[0, 1, 2]).is_none());
    }

    #[test]
    fn the_knee_centre_rule_cancels_a_tilted_axis() {
        // Hip 0.42 m above and ankle 0.40 m below a knee centre at 0 on the axis; an axis tilted
        // by δ in the frontal plane moves their feet by +0.42·sin δ and −0.40·sin δ.
        for tilt_deg in [-6.0f64, 0.0, 3.0, 8.0] {
            let (sin, cos) = tilt_deg.to_radians().sin_cos();
            let along =
                knee_centre_along_axis_m(0.42 * sin, 0.42 * cos, -0.40 * sin, 0.40 * cos).unwrap();
            assert!(along.abs() < 1e-15, "{tilt_deg}°: {along}");
        }
        assert_eq!(knee_centre_along_axis_m(0.1, 0.0, -0.1, 0.0), None);
    }

    /// Segment axes as genu's conventions have them (x anterior, y superior, z right) for a
    /// subject walking along lab +X with lab Y on its left.
    fn isb_to_lab() -> Matrix3<f64> {
        Matrix3::from_columns(&[Vector3::x(), Vector3::z(), -Vector3::y()])
    }

    fn rx(a: f64) -> Matrix3<f64> {
        rotation(Vector3::x(), a)
    }
    fn ry(a: f64) -> Matrix3<f64> {
        rotation(Vector3::y(), a)
    }
    fn rz(a: f64) -> Matrix3<f64> {
        rotation(Vector3::z(), a)
    }

    /// Marker names of the synthetic walker: pelvis, then per leg thigh cluster (4), knee
    /// lateral/medial, shank cluster (4), ankle lateral/medial, foot cluster (heel, mid, toe).
    fn walker_names() -> Vec<String> {
        let mut names = vec!["RASI".to_string(), "LASI".into(), "SACR".into()];
        for side in ["R", "L"] {
            for n in [
                "T1", "T2", "T3", "T4", "KL", "KM", "S1", "S2", "S3", "S4", "AL", "AM", "HEE",
                "MID", "TOE",
            ] {
                names.push(format!("{side}{n}"));
            }
        }
        names
    }

    /// The true hip centres in the marker pelvis frame (origin at the ASIS midpoint).
    const WALKER_HIPS_M: [[f64; 3]; 2] = [[-0.07, -0.09, 0.085], [-0.07, -0.09, -0.085]];

    fn walker_set() -> MarkerSet {
        let leg = |b: usize| crate::body::calibration::LegMarkers {
            thigh_cluster: vec![b, b + 1, b + 2, b + 3],
            knee_lateral: vec![b + 4],
            knee_medial: vec![b + 5],
            shank_cluster: vec![b + 6, b + 7, b + 8, b + 9],
            ankle_lateral: vec![b + 10],
            ankle_medial: vec![b + 11],
            foot_cluster: vec![b + 12, b + 13, b + 14],
            heel: vec![b + 12],
            toe: vec![b + 14],
        };
        MarkerSet {
            right_asis: vec![0],
            left_asis: vec![1],
            sacrum: vec![2],
            hip_centres_m: Some(WALKER_HIPS_M),
            legs: [leg(3), leg(18)],
        }
    }

    /// The truth of one leg in one frame: hip, knee and ankle centres, the knee axis (lab), and
    /// knee flexion (rad).
    #[derive(Debug, Clone, Copy)]
    struct LegTruth {
        hip_m: Vector3<f64>,
        knee_m: Vector3<f64>,
        ankle_m: Vector3<f64>,
        knee_axis: Vector3<f64>,
        knee_flexion_rad: f64,
    }

    /// Frame `i` (100 Hz) of the walker, with motion scaled by `motion` (1 = walking: hip
    /// ±20° flexion and ±3.4° off it, knee 0–60°, ankle ±14° and ±7° off it), and the
    /// anatomical markers present or NaN.
    fn walker_frame(i: usize, motion: f64, landmarks: bool) -> (Vec<[f64; 3]>, [LegTruth; 2]) {
        walker_frame_with(i, motion, landmarks, 1.0)
    }

    /// [`walker_frame`] with the right ankle's motion scaled by `right_ankle` on top.
    fn walker_frame_with(
        i: usize,
        motion: f64,
        landmarks: bool,
        right_ankle: f64,
    ) -> (Vec<[f64; 3]>, [LegTruth; 2]) {
        let t = i as f64 / 100.0;
        let w = std::f64::consts::TAU * t;
        let b = isb_to_lab();
        let pelvis_r = b * rz(0.04 * (2.0 * w).sin()) * rx(0.03 * w.sin()) * ry(0.05 * w.cos());
        let pelvis_o = Vector3::new(1.2 * t, 0.0, 0.95 + 0.02 * (2.0 * w).sin());
        let at = |r: &Matrix3<f64>, o: &Vector3<f64>, p: [f64; 3]| -> [f64; 3] {
            (r * Vector3::from(p) + o).into()
        };
        let mut m = vec![[f64::NAN; 3]; 33];
        m[0] = at(&pelvis_r, &pelvis_o, [0.0, 0.0, 0.12]);
        m[1] = at(&pelvis_r, &pelvis_o, [0.0, 0.0, -0.12]);
        m[2] = at(&pelvis_r, &pelvis_o, [-0.16, 0.0, 0.0]);
        let mut truth = Vec::new();
        for (k, leg) in Leg::BOTH.into_iter().enumerate() {
            let s = leg.side_sign();
            let ph = w + k as f64 * std::f64::consts::PI;
            let base = 3 + 15 * k;
            let hip = pelvis_r * Vector3::from(WALKER_HIPS_M[k]) + pelvis_o;
            let thigh_r = pelvis_r
                * rz(motion * 0.35 * ph.sin())
                * rx(s * motion * 0.06 * (2.0 * ph).sin())
                * ry(s * motion * 0.06 * ph.cos());
            let knee = hip + thigh_r * Vector3::new(0.0, -0.42, 0.0);
            let flexion = motion * 0.5 * 60f64.to_radians() * (1.0 - (ph + 0.6).cos());
            let shank_r = thigh_r * rz(-flexion);
            let ankle = knee + shank_r * Vector3::new(0.0, -0.40, 0.0);
            let ankle_motion = motion * if k == 0 { right_ankle } else { 1.0 };
            let foot_r = shank_r
                * rz(ankle_motion * 0.25 * ph.sin())
                * rx(s * ankle_motion * 0.12 * (2.0 * ph + 1.0).sin())
                * ry(s * ankle_motion * 0.08 * ph.cos());
            for (j, p) in [
                [0.03, -0.15, 0.08],
                [0.06, -0.25, 0.07],
                [-0.02, -0.30, 0.09],
                [0.02, -0.20, 0.10],
            ]
            .into_iter()
            .enumerate()
            {
                m[base + j] = at(&thigh_r, &hip, [p[0], p[1], s * p[2]]);
            }
            for (j, p) in [
                [0.03, -0.10, 0.06],
                [0.05, -0.20, 0.05],
                [-0.01, -0.28, 0.06],
                [0.02, -0.15, 0.07],
            ]
            .into_iter()
            .enumerate()
            {
                m[base + 6 + j] = at(&shank_r, &knee, [p[0], p[1], s * p[2]]);
            }
            for (j, p) in [[-0.06, -0.05, 0.0], [0.06, -0.04, 0.03], [0.16, -0.06, 0.0]]
                .into_iter()
                .enumerate()
            {
                m[base + 12 + j] = at(&foot_r, &ankle, [p[0], p[1], s * p[2]]);
            }
            if landmarks {
                m[base + 4] = at(&thigh_r, &knee, [0.0, 0.0, s * 0.05]);
                m[base + 5] = at(&thigh_r, &knee, [0.0, 0.0, -s * 0.05]);
                m[base + 10] = at(&shank_r, &ankle, [0.0, 0.0, s * 0.035]);
                m[base + 11] = at(&shank_r, &ankle, [0.0, 0.0, -s * 0.035]);
            }
            truth.push(LegTruth {
                hip_m: hip,
                knee_m: knee,
                ankle_m: ankle,
                knee_axis: thigh_r.column(2).into_owned(),
                knee_flexion_rad: flexion,
            });
        }
        (m, [truth[0], truth[1]])
    }

    fn walker_trial(motion: f64, landmarks: bool) -> Vec<Vec<[f64; 3]>> {
        (0..300)
            .map(|i| walker_frame(i, motion, landmarks).0)
            .collect()
    }

    #[test]
    fn a_walk_without_anatomical_markers_gives_the_true_joints() {
        use genu_daemon::mechanics::{LegPoses, Pose, joint_angles};
        use genu_schemas::Segment;
        let names = walker_names();
        let walk = walker_trial(1.0, false);
        let cal = calibrate(
            walker_set(),
            CalibrationMode::Functional,
            &walk,
            None,
            &names,
            &Leg::BOTH,
        )
        .unwrap();
        assert_eq!(cal.notes.len(), 7, "{:#?}", cal.notes);
        let right = &cal.notes[1];
        assert!(
            right.contains("the marker set's hip centres (SCoRE"),
            "{right}"
        );
        assert!(right.contains("knee axis by SARA"), "{right}");
        assert!(
            cal.notes[2].contains("ankle centre by SCoRE"),
            "{}",
            cal.notes[2]
        );
        for i in [0usize, 37, 150, 299] {
            let (frame, truth) = walker_frame(i, 1.0, false);
            let k = cal.calibration.poses(&frame, 0, 0);
            for leg in Leg::BOTH {
                let [ts, ss, fs] = Segment::of_leg(leg);
                let pose = |seg: Segment| Pose::from_wire(&k.segments[seg.index()]);
                let t = truth[leg.index()];
                assert!((pose(ts).origin_m - t.hip_m).norm() < 1e-6);
                assert!(
                    (pose(ss).origin_m - t.knee_m).norm() < 1e-6,
                    "{leg:?} frame {i}"
                );
                assert!(
                    (pose(fs).origin_m - t.ankle_m).norm() < 1e-6,
                    "{leg:?} frame {i}"
                );
                // z to the subject's right on both legs, along the true hinge.
                for seg in [ts, ss] {
                    assert!(pose(seg).rotation.column(2).dot(&t.knee_axis) > 1.0 - 1e-9);
                }
                let angles = joint_angles(
                    leg,
                    &LegPoses {
                        pelvis: pose(Segment::Pelvis),
                        thigh: pose(ts),
                        shank: pose(ss),
                        foot: pose(fs),
                    },
                );
                assert!((angles.knee_flexion() - t.knee_flexion_rad).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn auto_takes_the_static_landmarks_it_finds_and_finds_the_rest() {
        let names = walker_names();
        // Every landmark present: auto is static.
        let full = walker_trial(1.0, true);
        let cal = calibrate(
            walker_set(),
            CalibrationMode::Auto,
            &full,
            None,
            &names,
            &Leg::BOTH,
        )
        .unwrap();
        let static_cal = Calibration::from_static(walker_set(), &full, &names).unwrap();
        assert_eq!(cal.calibration, static_cal);
        assert!(
            cal.notes[1].contains("the landmarks in the walking trial"),
            "{:?}",
            cal.notes
        );
        // Malleoli but no epicondyles: the ankle from the malleoli, the knee by SARA.
        let mut partial = full.clone();
        for f in &mut partial {
            for i in [7, 8, 22, 23] {
                f[i] = [f64::NAN; 3];
            }
        }
        let cal = calibrate(
            walker_set(),
            CalibrationMode::Auto,
            &partial,
            None,
            &names,
            &Leg::BOTH,
        )
        .unwrap();
        assert!(cal.notes[1].contains("SARA"), "{}", cal.notes[1]);
        assert!(
            cal.notes[2].contains("from the malleoli"),
            "{}",
            cal.notes[2]
        );
        let (frame, truth) = walker_frame(80, 1.0, false);
        let k = cal.calibration.poses(&frame, 0, 0);
        let knee = genu_daemon::mechanics::Pose::from_wire(
            &k.segments[genu_schemas::Segment::ShankRight.index()],
        )
        .origin_m;
        assert!((knee - truth[0].knee_m).norm() < 1e-6);
    }

    #[test]
    fn a_subject_standing_still_is_refused_with_what_would_fix_it() {
        let names = walker_names();
        let still = walker_trial(0.05, false);
        let err = calibrate(
            walker_set(),
            CalibrationMode::Functional,
            &still,
            None,
            &names,
            &Leg::BOTH,
        )
        .unwrap_err();
        let text = err.to_string();
        assert!(
            matches!(
                err,
                FunctionalError::Motion {
                    joint: Joint::Ankle,
                    ..
                }
            ),
            "{text}"
        );
        // One line naming the joint, its clusters, the motion measured and needed, the fix.
        assert!(!text.contains('\n'), "{text}");
        for part in [
            "right ankle by SCoRE",
            "RS1, RS2, RS3, RS4; RHEE, RMID, RTOE",
            "at least 3.0°",
            "`right.ankle_lateral`",
        ] {
            assert!(text.contains(part), "{part:?} not in {text}");
        }
        // With the malleoli, the knee is what is refused next.
        let still = walker_trial(0.05, true)
            .into_iter()
            .map(|mut f| {
                for i in [7, 8, 22, 23] {
                    f[i] = [f64::NAN; 3];
                }
                f
            })
            .collect::<Vec<_>>();
        let err = calibrate(
            walker_set(),
            CalibrationMode::Auto,
            &still,
            None,
            &names,
            &Leg::BOTH,
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("right knee by SARA"), "{err}");
        assert!(
            err.contains("about its main axis, at least 10.0° is needed"),
            "{err}"
        );
    }

    #[test]
    fn a_knee_axis_behind_a_deforming_cluster_is_refused_naming_it() {
        // The right shank cluster's upper marker slides 100 mm in every swing (as PS ss3's
        // shank cluster deformed in swing): SARA's residual is far past skin motion, and
        // the error names the knee, the residual, the bound and what to check.
        let names = walker_names();
        let mut walk = walker_trial(1.0, false);
        for (i, f) in walk.iter_mut().enumerate() {
            if i % 100 >= 55 {
                f[9][2] += 0.1;
            }
        }
        let err = calibrate(
            walker_set(),
            CalibrationMode::Functional,
            &walk,
            None,
            &names,
            &Leg::BOTH,
        )
        .unwrap_err();
        let FunctionalError::KneeResidual {
            side,
            residual_mm,
            deformed,
            ..
        } = &err
        else {
            panic!("{err}");
        };
        assert_eq!(*side, "right");
        assert!(*residual_mm > KNEE_MAX_RESIDUAL_M * 1e3, "{err}");
        assert_eq!(deformed[0], 0, "{err}");
        assert!(deformed[1] > 100, "{err}");
        let text = err.to_string();
        for part in [
            "right knee by SARA",
            "more than the 15 mm",
            "the shank cluster in",
            "`right.knee_lateral`",
        ] {
            assert!(text.contains(part), "{part:?} not in {text}");
        }
        // Without the slide the same walk calibrates, well inside the bound.
        let clean = calibrate(
            walker_set(),
            CalibrationMode::Functional,
            &walker_trial(1.0, false),
            None,
            &names,
            &Leg::BOTH,
        );
        assert!(clean.is_ok());
    }

    #[test]
    fn a_leg_not_analysed_that_cannot_be_calibrated_does_not_stop_the_trial() {
        use genu_schemas::Segment;
        // The right ankle barely moves (SCoRE refuses it, as a real right ankle at 2.7° was):
        // a left-leg analysis goes on with the right leg left invalid, said in a note; an
        // analysis of both legs, or of the right, still fails naming the right ankle.
        let names = walker_names();
        let walk: Vec<Vec<[f64; 3]>> = (0..300)
            .map(|i| walker_frame_with(i, 1.0, false, 0.05).0)
            .collect();
        let run = |legs: &[Leg]| {
            calibrate(
                walker_set(),
                CalibrationMode::Auto,
                &walk,
                None,
                &names,
                legs,
            )
        };
        for legs in [&Leg::BOTH[..], &[Leg::Right]] {
            let err = run(legs).unwrap_err().to_string();
            assert!(err.contains("right ankle by SCoRE"), "{err}");
        }
        let cal = run(&[Leg::Left]).unwrap();
        let said = cal.notes.join("\n");
        assert!(said.contains("right leg: not calibrated"), "{said}");
        assert!(said.contains("right ankle by SCoRE"), "{said}");
        assert!(said.contains("left shank: knee axis by SARA"), "{said}");
        let pose = cal.calibration.poses(&walk[80], 0, 0);
        for seg in [Segment::ThighRight, Segment::ShankRight, Segment::FootRight] {
            assert_eq!(pose.valid_mask & seg.bit(), 0, "{seg:?}");
        }
        for seg in [
            Segment::Pelvis,
            Segment::ThighLeft,
            Segment::ShankLeft,
            Segment::FootLeft,
        ] {
            assert_ne!(pose.valid_mask & seg.bit(), 0, "{seg:?}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// Any hinge axis through any point near the parent, turned through 20–120°, is found
        /// exactly from noise-free motion.
        #[test]
        fn sara_finds_any_hinge(
            ax in -1.0f64..1.0, ay in -1.0f64..1.0, az in 0.2f64..1.0,
            px in -0.2f64..0.2, py in -0.5f64..0.0, pz in -0.2f64..0.2,
            range_deg in 20.0f64..120.0,
        ) {
            let axis = Vector3::new(ax, ay, az).normalize();
            let point = Vector3::new(px, py, pz);
            let pairs = hinge_pairs(&axis, &point, range_deg.to_radians(), 120);
            let hinge = sara(&pairs, 5.0).unwrap();
            prop_assert!(hinge.direction_parent.dot(&axis).abs() > 1.0 - 1e-12);
            prop_assert!(distance_to_line(&hinge.point_parent_m, &point, &axis) < 1e-8);
        }

        /// Any centre, turned about three axes by at least ±10°, is found exactly by SCoRE.
        #[test]
        fn score_finds_any_centre(
            cx in -0.2f64..0.2, cy in -0.2f64..0.2, cz in -0.2f64..0.2,
            a in 0.17f64..0.8, b in 0.17f64..0.5, c in 0.0f64..0.3,
        ) {
            let centre = Vector3::new(cx, cy, cz);
            let pairs: Vec<_> = (0..120)
                .map(|i| {
                    let t = i as f64 * 0.1;
                    let relative = rotation(Vector3::z(), a * t.sin())
                        * rotation(Vector3::x(), b * (0.7 * t).cos())
                        * rotation(Vector3::y(), c * (1.3 * t).sin());
                    let p = parent_pose(i);
                    (p, child_pose(&p, &centre, &relative))
                })
                .collect();
            let ball = score(&pairs, 3.0).unwrap();
            prop_assert!((ball.centre_parent_m - centre).norm() < 1e-8);
        }
    }
}
