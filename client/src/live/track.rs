//! Live pose tracking: raw marker frames in, segment poses out, with the calibration and
//! tracking (CAST, or Plug-in Gait with the subject's measurements) that `genu analyze` and
//! `genu replay` use (`calibration`, `crate::body::marker_calibration::calibrate_with`).
//!
//! Owns the tracker's states: waiting for the stream's names (`P/marker_layout`), calibrating,
//! and tracking. Calibration comes from a static-trial file given at start, or from the first
//! S seconds of the live stream while the subject stands (again on request). Every marker
//! frame yields exactly one kinematics frame with the marker frame's seq and time; until the
//! subject is calibrated, and while the frames' layout is unknown, that frame has no valid
//! segment, so genud flags the legs stale instead of seeing a gap. What goes wrong (a torn or
//! unknown layout, a failed calibration, a segment lost or back) is reported once, when it
//! changes, never per frame. Pure: no I/O.

use genu_schemas::{KinematicsFrame, MarkerFrame, MarkerLayout, Segment};

use crate::body::calibration::Calibration;
use crate::body::marker_calibration::{calibrate_on_frames_with, calibrate_with};
use crate::body::marker_sets::{RawMarkerSet, SubjectMeasurements};
use crate::formats::trial::MarkerData;

/// Where the subject's calibration comes from.
pub enum CalibrationSource {
    /// A static trial read at start; `file` names it in messages.
    Static {
        /// Its markers.
        markers: MarkerData,
        /// Its path, as given.
        file: String,
    },
    /// The live stream's first `seconds` (the subject standing still).
    Live {
        /// How long to collect, s.
        seconds: f64,
    },
}

/// The tracker's state.
enum State {
    /// No layout yet: frames cannot be read.
    AwaitingLayout,
    /// Collecting live frames until `seconds` have passed since the first one.
    Collecting {
        seconds: f64,
        first_t_ns: Option<u64>,
        frames: Vec<Vec<[f64; 3]>>,
    },
    /// Calibrated for the current layout (boxed: made once per calibration, and much larger
    /// than the other states).
    Tracking(Box<Calibration>),
    /// The static trial does not calibrate against this layout; poses stay invalid until a
    /// new layout or a live recalibration.
    Failed,
}

/// Turns one marker stream into poses.
pub struct Tracker {
    set: RawMarkerSet,
    /// The subject's measurements, for marker sets that need them (Plug-in Gait).
    measurements: SubjectMeasurements,
    source: CalibrationSource,
    /// The layout frames must carry, with its names.
    layout: Option<(u64, Vec<String>)>,
    state: State,
    /// The last frame's layout did not match (reported once until it does).
    mismatched: bool,
    /// Segments valid in the last tracked frame.
    valid_mask: u32,
    positions: Vec<[f64; 3]>,
}

impl Tracker {
    /// A tracker for `set`, calibrated from `source`.
    pub fn new(set: RawMarkerSet, source: CalibrationSource) -> Tracker {
        Tracker {
            set,
            measurements: SubjectMeasurements::default(),
            source,
            layout: None,
            state: State::AwaitingLayout,
            mismatched: false,
            valid_mask: 0,
            positions: Vec::new(),
        }
    }

    /// The same tracker, calibrating with the subject's measurements (which a Plug-in Gait
    /// marker set needs: `genu track --subject-settings FILE` gives them).
    pub fn with_measurements(mut self, measurements: SubjectMeasurements) -> Tracker {
        self.measurements = measurements;
        self
    }

    /// The layout frames are read against, once known.
    pub fn layout_id(&self) -> Option<u64> {
        self.layout.as_ref().map(|(id, _)| *id)
    }

    /// True once frames turn into poses.
    pub fn is_tracking(&self) -> bool {
        matches!(self.state, State::Tracking(_))
    }

    /// Takes the stream's names. A repeat of the current layout changes nothing; a new one
    /// calibrates afresh (from the static trial, or by collecting live frames).
    pub fn on_layout(&mut self, layout: &MarkerLayout) -> Option<String> {
        if !layout.is_consistent() {
            return Some(format!(
                "marker layout {:#x} does not match its own names (a torn or hand-made payload); ignored",
                layout.layout_id
            ));
        }
        if self
            .layout
            .as_ref()
            .is_some_and(|(id, _)| *id == layout.layout_id)
        {
            return None;
        }
        let labels: Vec<String> = layout.names().map(str::to_string).collect();
        let count = labels.len();
        let absent: Vec<String> = self
            .set
            .tracking_marker_names()
            .into_iter()
            .filter(|n| !labels.contains(n))
            .collect();
        self.layout = Some((layout.layout_id, labels));
        self.valid_mask = 0;
        let calibrated = match &self.source {
            CalibrationSource::Static { .. } => self.calibrate_from_static(),
            CalibrationSource::Live { seconds } => {
                let seconds = *seconds;
                self.collect(seconds)
            }
        };
        let absent = if absent.is_empty() {
            String::new()
        } else {
            format!(
                "; not in the stream, so their segments cannot be tracked: {}",
                absent.join(", ")
            )
        };
        Some(format!(
            "marker layout of {count} markers; {calibrated}{absent}"
        ))
    }

    /// Starts a live calibration over the next `seconds` of frames.
    pub fn recalibrate(&mut self, seconds: f64) -> String {
        if self.layout.is_none() {
            // Collected once the layout arrives.
            self.source = CalibrationSource::Live { seconds };
            return format!("will calibrate over {seconds} s once the marker names arrive");
        }
        self.collect(seconds)
    }

    /// The kinematics frame for one marker frame, and what changed, if anything.
    pub fn on_frame(&mut self, frame: &MarkerFrame) -> (KinematicsFrame, Option<String>) {
        let mut out = KinematicsFrame {
            seq: frame.seq,
            t_ns: frame.t_ns,
            ..KinematicsFrame::default()
        };
        let Some((layout_id, count)) = self.layout.as_ref().map(|(id, l)| (*id, l.len())) else {
            return (out, self.mismatch("arrive before any marker layout"));
        };
        if frame.layout_id != layout_id {
            let why = format!(
                "carry layout {:#x}, but the names known are layout {layout_id:#x}",
                frame.layout_id
            );
            return (out, self.mismatch(&why));
        }
        let note = self
            .mismatched
            .then(|| "marker frames match their layout again".to_string());
        self.mismatched = false;
        self.positions.clear();
        self.positions
            .extend((0..count).map(|i| frame.position(i).unwrap_or([f64::NAN; 3])));
        match &mut self.state {
            State::AwaitingLayout | State::Failed => (out, note),
            State::Collecting {
                seconds,
                first_t_ns,
                frames,
            } => {
                let first = *first_t_ns.get_or_insert(frame.t_ns);
                frames.push(self.positions.clone());
                let elapsed_s = frame.t_ns.saturating_sub(first) as f64 * 1e-9;
                if elapsed_s < *seconds {
                    return (out, note);
                }
                let (count, seconds) = (frames.len(), *seconds);
                let frames = std::mem::take(frames);
                (out, Some(self.calibrate_live(&frames, count, seconds)))
            }
            State::Tracking(calibration) => {
                out = calibration.poses(&self.positions, frame.seq, frame.t_ns);
                let change = segment_change(self.valid_mask, out.valid_mask);
                self.valid_mask = out.valid_mask;
                (out, change.or(note))
            }
        }
    }

    fn mismatch(&mut self, why: &str) -> Option<String> {
        if self.mismatched {
            return None;
        }
        self.mismatched = true;
        Some(format!(
            "marker frames {why}: poses invalid until they match"
        ))
    }

    fn collect(&mut self, seconds: f64) -> String {
        self.state = State::Collecting {
            seconds,
            first_t_ns: None,
            frames: Vec::new(),
        };
        format!("calibrating over the next {seconds} s: the subject stands still")
    }

    fn calibrate_from_static(&mut self) -> String {
        let (Some((_, labels)), CalibrationSource::Static { markers, file }) =
            (&self.layout, &self.source)
        else {
            return "no static trial".to_string();
        };
        match calibrate_with(&self.set, &self.measurements, markers, file, labels) {
            Ok(c) => {
                self.state = State::Tracking(Box::new(c));
                format!("calibrated from {file}")
            }
            Err(e) => {
                self.state = State::Failed;
                format!(
                    "calibration failed: {e}; poses stay invalid (recalibrate live with `genu track --recalibrate`)"
                )
            }
        }
    }

    fn calibrate_live(&mut self, frames: &[Vec<[f64; 3]>], count: usize, seconds: f64) -> String {
        let Some((_, labels)) = &self.layout else {
            return "no marker layout".to_string();
        };
        let origin = format!("the live stream's {seconds} s ({count} frames)");
        match calibrate_on_frames_with(&self.set, &self.measurements, frames, labels, &origin) {
            Ok(c) => {
                self.state = State::Tracking(Box::new(c));
                format!("calibrated on {origin}")
            }
            Err(e) => {
                // The subject may not have been in view yet: try again on the next stretch.
                let message =
                    format!("calibration failed: {e}; trying again over the next {seconds} s");
                self.collect(seconds);
                message
            }
        }
    }
}

/// "left foot lost; right shank back", for the segments whose validity changed.
fn segment_change(before: u32, after: u32) -> Option<String> {
    if before == after {
        return None;
    }
    let list = |mask: u32| -> Vec<&str> {
        Segment::ALL
            .iter()
            .filter(|s| mask & s.bit() != 0)
            .map(|s| s.name())
            .collect()
    };
    let (lost, back) = (list(before & !after), list(after & !before));
    let mut parts = Vec::new();
    if !lost.is_empty() {
        parts.push(format!(
            "{} lost (fewer than 3 cluster markers, or a pelvis marker, tracked)",
            lost.join(", ")
        ));
    }
    if !back.is_empty() {
        parts.push(format!("{} tracked", back.join(", ")));
    }
    Some(parts.join("; "))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::body::marker_sets::load_marker_set;
    use crate::formats::stream::ReplayItem;
    use crate::offline::recording::Recording;

    fn vicon() -> Recording {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../data/vicon-walking/trial.toml");
        Recording::load(&path).unwrap()
    }

    fn set() -> RawMarkerSet {
        load_marker_set("vicon-walking", std::path::Path::new(".")).unwrap()
    }

    #[test]
    fn tracked_poses_equal_the_offline_ones_frame_for_frame() {
        let rec = vicon();
        let layout = rec.marker_layout().unwrap();
        let source = CalibrationSource::Static {
            markers: rec.markers.clone(),
            file: "walking_1.c3d".into(),
        };
        let mut tracker = Tracker::new(set(), source);
        let note = tracker.on_layout(&layout).unwrap();
        assert!(note.contains("calibrated from walking_1.c3d"), "{note}");
        assert!(
            tracker.on_layout(&layout).is_none(),
            "a repeat changes nothing"
        );
        let offline: Vec<KinematicsFrame> = rec.poses();
        let live: Vec<KinematicsFrame> = rec
            .marker_samples(layout)
            .filter_map(|s| match s {
                ReplayItem::Markers(m) => Some(tracker.on_frame(&m).0),
                ReplayItem::Trial(_) | ReplayItem::Emg(_) => None,
            })
            .collect();
        assert_eq!(live.len(), offline.len());
        assert!(
            live == offline,
            "the live path must pose exactly as analyze does"
        );
    }

    #[test]
    fn live_calibration_waits_its_seconds_then_tracks_and_reports_lost_segments() {
        let rec = vicon();
        let layout = rec.marker_layout().unwrap();
        let mut tracker = Tracker::new(set(), CalibrationSource::Live { seconds: 1.0 });
        // Frames before the names: no pose, one note.
        let standing = rec.marker_samples(layout).find_map(|s| match s {
            ReplayItem::Markers(m) => Some(m),
            ReplayItem::Trial(_) | ReplayItem::Emg(_) => None,
        });
        let mut frame = standing.unwrap();
        let (k, note) = tracker.on_frame(&frame);
        assert_eq!(k.valid_mask, 0);
        assert!(note.is_some());
        assert!(tracker.on_frame(&frame).1.is_none(), "reported once");
        let note = tracker.on_layout(&layout).unwrap();
        assert!(note.contains("calibrating over the next 1 s"), "{note}");
        // The subject stands for 1 s at 100 Hz: the same frame, 10 ms apart.
        let mut calibrated = None;
        for i in 0..=100u64 {
            frame.seq = i;
            frame.t_ns = i * 10_000_000;
            let (k, note) = tracker.on_frame(&frame);
            assert_eq!((k.seq, k.t_ns), (frame.seq, frame.t_ns));
            if let Some(n) = note {
                calibrated = Some((i, n));
            }
        }
        let (at, note) = calibrated.unwrap();
        assert_eq!(at, 100);
        assert!(
            note.contains("calibrated on the live stream's 1 s (101 frames)"),
            "{note}"
        );
        assert!(tracker.is_tracking());
        frame.seq += 1;
        let (k, note) = tracker.on_frame(&frame);
        assert_eq!(k.valid_mask, 0x7f, "{note:?}");
        // Two of the four right-thigh cluster markers occluded: the thigh is lost, once.
        for name in ["RTHU", "RTHD"] {
            let i = rec.markers.index_of(name).unwrap();
            frame.set(i, [f64::NAN; 3]);
        }
        frame.seq += 1;
        let (k, note) = tracker.on_frame(&frame);
        assert_eq!(k.valid_mask & genu_schemas::Segment::ThighRight.bit(), 0);
        assert!(note.unwrap().starts_with("right thigh lost"));
        frame.seq += 1;
        assert!(tracker.on_frame(&frame).1.is_none());
        // Frames of another layout are not read against these names.
        frame.layout_id ^= 1;
        let (k, note) = tracker.on_frame(&frame);
        assert_eq!(k.valid_mask, 0);
        assert!(note.unwrap().contains("carry layout"));
    }

    #[test]
    fn a_layout_without_a_cluster_marker_names_it() {
        let rec = vicon();
        let labels: Vec<&String> = rec.markers.labels.iter().filter(|l| *l != "RTHU").collect();
        let layout =
            MarkerLayout::from_names(&labels.iter().map(|l| l.as_str()).collect::<Vec<_>>())
                .unwrap();
        let mut tracker = Tracker::new(set(), CalibrationSource::Live { seconds: 1.0 });
        let note = tracker.on_layout(&layout).unwrap();
        assert!(note.ends_with("cannot be tracked: RTHU"), "{note}");
    }

    #[test]
    fn a_failed_calibration_is_one_line_and_retried() {
        let rec = vicon();
        let layout = rec.marker_layout().unwrap();
        let mut tracker = Tracker::new(set(), CalibrationSource::Live { seconds: 0.1 });
        tracker.on_layout(&layout);
        // Nobody in view: every marker untracked.
        let mut empty = MarkerFrame::for_layout(&layout, 0, 0);
        let mut notes = Vec::new();
        for i in 0..=10u64 {
            empty.seq = i;
            empty.t_ns = i * 10_000_000;
            let (k, note) = tracker.on_frame(&empty);
            assert_eq!(k.valid_mask, 0);
            notes.extend(note);
        }
        assert_eq!(notes.len(), 1, "{notes:?}");
        assert!(notes[0].contains("calibration failed") && notes[0].contains("trying again"));
        assert!(!tracker.is_tracking());
    }
}
