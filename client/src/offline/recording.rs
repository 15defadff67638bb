//! A recording: a trial manifest's files loaded, calibrated and turned into the time-ordered
//! frame stream that replay publishes and `analyze` runs offline.
//!
//! Owns loading the marker, force and EMG files a manifest names, and the time-ordered merge
//! of plate and kinematics (or raw-marker) frames. The manifest is
//! `crate::offline::manifest`'s; reading the files is `crate::formats::trial`'s; the
//! calibration is `crate::body`'s.

use std::path::Path;

use genu_daemon::emg::{EmgSample, MAX_EMG_CHANNELS};
use genu_schemas::{
    ForcePlateFrame, KinematicsFrame, LayoutError, Leg, MAX_PLATES, MarkerFrame, MarkerLayout,
    PlateReading,
};

use crate::body::calibration::{Calibration, KneeAlignment};
use crate::body::joint_centres::CalibrationMode;
use crate::body::marker_calibration::{
    alignment_notes, calibrate_functional, calibrate_with, read_static_markers, standing_alignment,
};
use crate::body::marker_sets::load_marker_set;
use crate::formats::file::FileError;
use crate::formats::stream::{ReplayItem, TrialSample};
use crate::formats::trial::{
    self, ForceData, LabConvention, Loaded, MarkerData, is_c3d, read_forces, read_markers,
};
pub use crate::offline::manifest::RecordingError;
use crate::offline::manifest::{EmgSection, Manifest};

/// The trial's EMG channels, in `[emg.muscles]`' order, on the analog clock.
#[derive(Debug, Clone, PartialEq)]
pub struct EmgTrack {
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Time of each sample, s, on the recording's time axis.
    pub time_s: Vec<f64>,
    /// The channels' labels.
    pub labels: Vec<String>,
    /// `signal_v[channel][sample]`, V.
    pub signal_v: Vec<Vec<f64>>,
}

/// A loaded trial: the data, the calibration, and the time origin.
#[derive(Debug, Clone)]
pub struct Recording {
    /// The manifest.
    pub manifest: Manifest,
    /// Walking-trial markers (m, lab).
    pub markers: MarkerData,
    /// Force plates (lab).
    pub forces: ForceData,
    /// CAST calibration from the static trial.
    pub calibration: Calibration,
    /// The recording time (s, as in its files) that becomes `t_ns = 0`.
    pub time_origin_s: f64,
    /// Notes from the readers (e.g. the Vicon/Bertec ORIGIN correction).
    pub notes: Vec<String>,
    /// Each leg's frontal knee alignment standing in the static trial, `[right, left]`;
    /// `None` without a static trial of its own (the walking trial standing in) or where the
    /// leg's segments were never all tracked in it.
    pub standing_knee: [Option<KneeAlignment>; 2],
    /// The EMG channels `[emg]` names, from the marker file's analog channels.
    pub emg: Option<EmgTrack>,
}

/// The EMG channels `section` names, from the C3D `path`'s analog channels.
fn read_emg(path: &Path, section: &EmgSection) -> Result<EmgTrack, RecordingError> {
    let file = path.display().to_string();
    if !is_c3d(path) {
        return Err(FileError::parse(
            &file,
            "`[emg]` reads the marker file's analog channels, which only a C3D has".to_string(),
        )
        .into());
    }
    let c = trial::c3d::read_c3d(path)?;
    let mut signal_v = Vec::with_capacity(section.muscles.len());
    for label in section.muscles.keys() {
        let channel = c.analog.iter().find(|a| &a.label == label).ok_or_else(|| {
            let has: Vec<&str> = c.analog.iter().map(|a| a.label.as_str()).collect();
            FileError::parse(
                &file,
                format!(
                    "`[emg.muscles]` names analog channel {label:?}, which the file lacks; it \
                     has: {}",
                    has.join(", ")
                ),
            )
        })?;
        signal_v.push(channel.samples.clone());
    }
    Ok(EmgTrack {
        rate_hz: c.analog_rate_hz,
        time_s: c.forces.time_s,
        labels: section.muscles.keys().cloned().collect(),
        signal_v,
    })
}

impl Recording {
    /// Loads everything a manifest names and calibrates the subject, both legs.
    pub fn load(manifest_path: &Path) -> Result<Recording, RecordingError> {
        Recording::load_from(manifest_path, None)
    }

    /// [`Recording::load`], reading the manifest's data files (markers, static trial, forces)
    /// from `data_dir` when given, instead of beside the manifest. A marker-set file is still
    /// found beside the manifest: it belongs with the manifest, not with the data.
    pub fn load_from(
        manifest_path: &Path,
        data_dir: Option<&Path>,
    ) -> Result<Recording, RecordingError> {
        Recording::load_for(manifest_path, data_dir, &Leg::BOTH)
    }

    /// [`Recording::load_from`] for an analysis of `legs` only (the config's `subject.legs`):
    /// a functional or auto calibration then leaves a leg outside them invalid, with a note,
    /// when its joints cannot be found, instead of failing the trial.
    pub fn load_for(
        manifest_path: &Path,
        data_dir: Option<&Path>,
        legs: &[Leg],
    ) -> Result<Recording, RecordingError> {
        let manifest = Manifest::from_file(manifest_path)?;
        let manifest_dir = manifest_path.parent().unwrap_or_else(|| Path::new("."));
        let base = data_dir.unwrap_or(manifest_dir);
        let lab: LabConvention = manifest.trial.lab.into();
        let markers_path = base.join(&manifest.trial.markers);
        let forces_path = base.join(&manifest.trial.forces);
        let mut notes = Vec::new();
        let (markers, forces) = read_walking(&markers_path, &forces_path, lab, &mut notes)?;
        let static_path = manifest
            .trial
            .static_trial
            .as_ref()
            .map_or_else(|| markers_path.clone(), |p| base.join(p));
        let static_markers = if static_path == markers_path {
            markers.clone()
        } else {
            read_static_markers(&static_path, lab)?
        };
        let raw_set = load_marker_set(&manifest.trial.marker_set, manifest_dir)?;
        let calibration = match manifest.trial.calibration {
            CalibrationMode::Static => calibrate_with(
                &raw_set,
                &manifest.subject.measurements(),
                &static_markers,
                &static_path.display().to_string(),
                &markers.labels,
            )?,
            mode => {
                let (calibration, said) = calibrate_functional(
                    &raw_set,
                    mode,
                    &markers,
                    &markers_path.display().to_string(),
                    &static_markers,
                    &static_path.display().to_string(),
                    legs,
                )?;
                notes.extend(said);
                calibration
            }
        };
        // A walking trial standing in for its own static trial has no standing posture.
        let standing_knee = if static_path == markers_path {
            [None; 2]
        } else {
            standing_alignment(&calibration, &static_markers, &markers.labels)
        };
        notes.extend(alignment_notes(
            &calibration,
            &standing_knee,
            &static_path.display().to_string(),
            legs,
        ));
        let emg = match &manifest.emg {
            Some(section) => Some(read_emg(&markers_path, section)?),
            None => None,
        };
        let time_origin_s = markers
            .time_s
            .first()
            .copied()
            .unwrap_or(0.0)
            .min(forces.time_s.first().copied().unwrap_or(0.0));
        Ok(Recording {
            manifest,
            markers,
            forces,
            calibration,
            time_origin_s,
            notes,
            standing_knee,
            emg,
        })
    }

    /// The EMG as samples on the stream clock, one per analog sample; empty without `[emg]`.
    pub fn emg_samples(&self) -> Vec<EmgSample> {
        let Some(e) = &self.emg else {
            return Vec::new();
        };
        let channels = e.signal_v.len().min(MAX_EMG_CHANNELS);
        (0..e.time_s.len())
            .map(|k| {
                let mut s = EmgSample {
                    t_ns: self.stamp(e.time_s[k]),
                    signal_v: [0.0; MAX_EMG_CHANNELS],
                    valid: 0,
                };
                for c in 0..channels {
                    if let Some(&v) = e.signal_v[c].get(k) {
                        s.signal_v[c] = v;
                        s.valid |= 1 << c;
                    }
                }
                s
            })
            .collect()
    }

    /// The recording's own time (s) of a stream time stamp.
    pub fn recording_time_s(&self, t_ns: u64) -> f64 {
        self.time_origin_s + t_ns as f64 * 1e-9
    }

    fn stamp(&self, t_s: f64) -> u64 {
        (((t_s - self.time_origin_s) * 1e9).round().max(0.0)) as u64
    }

    /// The plate and kinematics frames in time order, seqs from 0. On a tie the pose goes
    /// first: a plate frame uses the newest pose *at or before* its time, so a pose stamped
    /// with the same instant must already be there, live (where genud drains poses when a
    /// plate frame arrives) as offline.
    pub fn samples(&self) -> Vec<TrialSample> {
        self.in_time_order()
            .map(|next| match next {
                Next::Plates(i) => TrialSample::Plates(self.plate_frame(i)),
                Next::Markers(k) => TrialSample::Kinematics(self.pose(k)),
            })
            .collect()
    }

    /// The kinematics frames alone, one per marker frame, in order: what `samples` carries
    /// between the plate frames.
    pub fn poses(&self) -> Vec<KinematicsFrame> {
        (0..self.markers.frames.len())
            .map(|k| self.pose(k))
            .collect()
    }

    fn pose(&self, k: usize) -> KinematicsFrame {
        self.calibration.poses(
            &self.markers.frames[k],
            k as u64,
            self.stamp(self.markers.time_s[k]),
        )
    }

    /// The layout of this recording's markers, for publishing them raw.
    pub fn marker_layout(&self) -> Result<MarkerLayout, LayoutError> {
        MarkerLayout::from_names(&self.markers.labels)
    }

    /// The plate frames and the raw marker frames under `layout` in time order, as
    /// [`Recording::samples`] orders plates and poses: what a mocap system and the plates
    /// would stream, for a tracker to turn into poses.
    pub fn marker_samples(&self, layout: MarkerLayout) -> impl Iterator<Item = ReplayItem> + '_ {
        self.in_time_order().map(move |next| match next {
            Next::Plates(i) => ReplayItem::Trial(TrialSample::Plates(self.plate_frame(i))),
            Next::Markers(k) => {
                let mut f =
                    MarkerFrame::for_layout(&layout, k as u64, self.stamp(self.markers.time_s[k]));
                for (i, p) in self.markers.frames[k].iter().enumerate() {
                    f.set(i, *p);
                }
                ReplayItem::Markers(f)
            }
        })
    }

    /// Plate frame `i`, seq `i`.
    fn plate_frame(&self, i: usize) -> ForcePlateFrame {
        let plates = self.forces.plates.len().min(MAX_PLATES);
        let mut f = ForcePlateFrame {
            seq: i as u64,
            t_ns: self.stamp(self.forces.time_s[i]),
            plate_count: plates as u32,
            ..ForcePlateFrame::default()
        };
        for (p, series) in self.forces.plates.iter().take(plates).enumerate() {
            f.plates[p] = PlateReading {
                force_n: series.force_n.get(i).copied().unwrap_or([f64::NAN; 3]),
                cop_m: series.cop_m.get(i).copied().unwrap_or([f64::NAN; 3]),
                free_moment_nm: series.free_moment_nm.get(i).copied().unwrap_or(f64::NAN),
                flags: 0,
                reserved: 0,
            };
        }
        f
    }

    /// Plate and marker frame indices merged by time; on a tie the marker frame first.
    fn in_time_order(&self) -> impl Iterator<Item = Next> + '_ {
        let (mut i, mut k) = (0usize, 0usize);
        std::iter::from_fn(move || {
            let tp = self.forces.time_s.get(i);
            let tk = self.markers.time_s.get(k);
            let take_plate = match (tp, tk) {
                (None, None) => return None,
                (Some(_), None) => true,
                (None, Some(_)) => false,
                (Some(a), Some(b)) => a < b,
            };
            Some(if take_plate {
                i += 1;
                Next::Plates(i - 1)
            } else {
                k += 1;
                Next::Markers(k - 1)
            })
        })
    }
}

/// The walking trial's markers and forces (the same C3D's, when the manifest names one file
/// for both), with the readers' notes; more plates than genu carries is an error.
fn read_walking(
    markers_path: &Path,
    forces_path: &Path,
    lab: LabConvention,
    notes: &mut Vec<String>,
) -> Result<(MarkerData, ForceData), RecordingError> {
    let (markers, bundled_forces) = match read_markers(markers_path, lab)? {
        Loaded::Markers(m) => (m, None),
        Loaded::Both(m, f, n) => {
            notes.extend(n);
            (m, Some(f))
        }
    };
    let forces = match bundled_forces {
        Some(f) if forces_path == markers_path => f,
        _ => {
            let (f, n) = read_forces(forces_path, lab)?;
            notes.extend(n);
            f
        }
    };
    if forces.plates.len() > MAX_PLATES {
        return Err(RecordingError::TooManyPlates {
            file: forces_path.display().to_string(),
            count: forces.plates.len(),
        });
    }
    Ok((markers, forces))
}

/// The next frame of a recording, by index into its plate or marker series.
enum Next {
    Plates(usize),
    Markers(usize),
}
