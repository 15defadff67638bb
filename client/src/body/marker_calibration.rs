//! Which calibration a marker set gets, and running it: on a static trial, on a walking
//! trial's motion (functional joint centres, or `auto`), or on the first frames of a live
//! stream, for tracking markers listed in any order (a walking file's, or a live stream's
//! layout).
//!
//! Owns the dispatch between CAST, Plug-in Gait and the functional methods, the re-indexing of
//! a static trial to the tracked labels, and the standing alignment notes. The maths is
//! `crate::body::calibration`'s and `crate::body::joint_centres`'s; the names are resolved by
//! `crate::body::marker_sets`.

use std::path::Path;

use crate::body::calibration::{Calibration, KneeAlignment};
use crate::body::joint_centres::{self, CalibrationMode, FunctionalError};
use crate::body::marker_sets::{
    MarkerSetError, RawMarkerSet, Resolved, SubjectMeasurements, remap, resolve,
};
use genu_schemas::Leg;

use crate::formats::file::FileError;
use crate::formats::trial::{LabConvention, Loaded, MarkerData, read_markers};

/// The markers of a static (or calibrating) trial file: TRC, or C3D (whose forces are
/// ignored).
pub fn read_static_markers(path: &Path, lab: LabConvention) -> Result<MarkerData, MarkerSetError> {
    Ok(match read_markers(path, lab)? {
        Loaded::Markers(m) | Loaded::Both(m, _, _) => m,
    })
}

/// Calibrates `raw` on a static trial (`static_file` names it in errors) for tracking markers
/// listed as `labels` (a walking file's, or a live stream's layout). The two may list markers
/// in different orders, and the static trial may have anatomical markers that `labels` lacks:
/// the static frames are re-indexed to `labels`, with the static-only markers appended.
/// Tracking reads only cluster and pelvis markers, which `labels` then has at its own indices.
pub fn calibrate(
    raw: &RawMarkerSet,
    static_markers: &MarkerData,
    static_file: &str,
    labels: &[String],
) -> Result<Calibration, MarkerSetError> {
    calibrate_with(
        raw,
        &SubjectMeasurements::default(),
        static_markers,
        static_file,
        labels,
    )
}

/// [`calibrate`] with the subject's measurements, which some marker sets need (Plug-in
/// Gait: [`SubjectMeasurements`]); without them such a set fails with an error naming the
/// first one missing.
pub fn calibrate_with(
    raw: &RawMarkerSet,
    measurements: &SubjectMeasurements,
    static_markers: &MarkerData,
    static_file: &str,
    labels: &[String],
) -> Result<Calibration, MarkerSetError> {
    if labels == static_markers.labels.as_slice() {
        let set = resolve(raw, labels, static_file)?;
        return calibrate_resolved(
            set,
            measurements,
            &static_markers.frames,
            labels,
            static_file,
        );
    }
    // Resolving against the static file's own labels first names a marker it lacks in its
    // own terms.
    resolve(raw, &static_markers.labels, static_file)?;
    let all = with_static_markers(labels, &static_markers.labels);
    let frames = remap(&static_markers.frames, &static_markers.labels, &all);
    let set = resolve(raw, &all, static_file)?;
    calibrate_resolved(set, measurements, &frames, &all, static_file)
}

/// `labels`, then the markers of `static_labels` that `labels` lacks: one index serves a
/// walking (or live) layout and the static trial calibrated for it.
fn with_static_markers(labels: &[String], static_labels: &[String]) -> Vec<String> {
    let mut all = labels.to_vec();
    for l in static_labels {
        if !all.contains(l) {
            all.push(l.clone());
        }
    }
    all
}

/// Calibrates `raw` for `mode` (`functional` or `auto`, [`functional::calibrate`]): the
/// motion of `walking` (whose file `walking_file` names), and the landmarks and reference
/// posture of `static_markers` (`static_file`), which may be the same trial (the same file
/// name). `analysed` are the legs the analysis computes (the config's `subject.legs`): a leg
/// outside it that cannot be calibrated is left invalid, with a note, rather than failing the
/// trial. Returns the calibration and one note per segment saying where its joints came from.
pub fn calibrate_functional(
    raw: &RawMarkerSet,
    mode: CalibrationMode,
    walking: &MarkerData,
    walking_file: &str,
    static_markers: &MarkerData,
    static_file: &str,
    analysed: &[Leg],
) -> Result<(Calibration, Vec<String>), MarkerSetError> {
    // As in `calibrate_with`: the static-only markers are appended to the walking labels,
    // so one index serves both trials (the walking frames simply lack the appended ones).
    let mut all = with_static_markers(&walking.labels, &static_markers.labels);
    // A landmark marker (epicondyle, malleolus, heel, toe) that neither file has is simply
    // missing: that is what functional methods are for. Tracked markers must still exist.
    let tracked = raw.tracking_marker_names();
    for n in raw.marker_names() {
        if !tracked.contains(&n) && !all.contains(&n) {
            all.push(n);
        }
    }
    let frames = if static_markers.labels == all {
        static_markers.frames.clone()
    } else {
        remap(&static_markers.frames, &static_markers.labels, &all)
    };
    let Resolved::Cast(set) = resolve(raw, &all, walking_file)? else {
        return Err(FileError::parse(
            walking_file,
            format!(
                "`trial.calibration = \"{}\"` needs a marker set of tracked clusters; {:?} is \
                 Plug-in Gait, which calibrates from its static trial: use calibration = \
                 \"static\"",
                mode.name(),
                raw.name
            ),
        )
        .into());
    };
    // The walking trial as its own static trial (the manifest's default) is said so in the
    // notes.
    let static_frames = (static_file != walking_file).then_some(frames.as_slice());
    let result =
        joint_centres::calibrate(set, mode, &walking.frames, static_frames, &all, analysed);
    match result {
        Ok(c) => Ok((c.calibration, c.notes)),
        Err(FunctionalError::Static(error)) => Err(MarkerSetError::Calibration {
            file: static_file.to_string(),
            error,
        }),
        Err(error) => Err(MarkerSetError::Functional {
            file: walking_file.to_string(),
            error: Box::new(error),
        }),
    }
}

/// Calibrates `raw` on frames captured live (the subject standing), listed as `labels`;
/// `origin` names the source in errors.
pub fn calibrate_on_frames(
    raw: &RawMarkerSet,
    frames: &[Vec<[f64; 3]>],
    labels: &[String],
    origin: &str,
) -> Result<Calibration, MarkerSetError> {
    calibrate_on_frames_with(raw, &SubjectMeasurements::default(), frames, labels, origin)
}

/// [`calibrate_on_frames`] with the subject's measurements (see [`calibrate_with`]).
pub fn calibrate_on_frames_with(
    raw: &RawMarkerSet,
    measurements: &SubjectMeasurements,
    frames: &[Vec<[f64; 3]>],
    labels: &[String],
    origin: &str,
) -> Result<Calibration, MarkerSetError> {
    let set = resolve(raw, labels, origin)?;
    calibrate_resolved(set, measurements, frames, labels, origin)
}

/// Each leg's standing knee alignment on the static trial
/// ([`crate::body::calibration::static_alignment`]), its frames put in the walking labels' layout
/// with the static-only markers appended, as the calibration was.
pub(crate) fn standing_alignment(
    calibration: &Calibration,
    static_markers: &MarkerData,
    labels: &[String],
) -> [Option<KneeAlignment>; 2] {
    let all = with_static_markers(labels, &static_markers.labels);
    let frames = if static_markers.labels == all {
        std::borrow::Cow::Borrowed(&static_markers.frames)
    } else {
        std::borrow::Cow::Owned(remap(&static_markers.frames, &static_markers.labels, &all))
    };
    crate::body::calibration::static_alignment(calibration, &frames)
}

/// One note per analysed leg with its standing knee alignment and knee landmarks' width:
/// what a clinician checks against a radiograph.
pub(crate) fn alignment_notes(
    calibration: &Calibration,
    standing_knee: &[Option<KneeAlignment>; 2],
    static_file: &str,
    legs: &[Leg],
) -> Vec<String> {
    legs.iter()
        .filter_map(|&leg| {
            let a = standing_knee[leg.index()]?;
            let width = calibration
                .knee_landmark_width_m(leg)
                .map(|w| format!("; knee landmarks {:.0} mm apart", w * 1e3))
                .unwrap_or_default();
            Some(format!(
                "{static_file}: standing {} knee {}{width} (reported, not applied: the joint \
                 centres already carry it)",
                leg.name(),
                a.describe()
            ))
        })
        .collect()
}

fn calibrate_resolved(
    set: Resolved,
    measurements: &SubjectMeasurements,
    frames: &[Vec<[f64; 3]>],
    labels: &[String],
    file: &str,
) -> Result<Calibration, MarkerSetError> {
    let failed = |error| MarkerSetError::Calibration {
        file: file.to_string(),
        error,
    };
    match set {
        Resolved::Cast(set) => Calibration::from_static(set, frames, labels).map_err(failed),
        Resolved::PlugInGait { set, name } => {
            let m = measurements.for_plug_in_gait(file, &name)?;
            Calibration::plug_in_gait(set, &m, frames, labels).map_err(failed)
        }
    }
}
