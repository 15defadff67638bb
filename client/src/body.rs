//! The body wing: from markers to segment poses.
//!
//! Owns calibration ([`calibration`]: CAST and, as its children, Plug-in Gait and the standing
//! knee's alignment), joint centres and axes from the clusters' motion ([`joint_centres`]),
//! the marker-set presets and their resolution against a file's or a stream's labels
//! ([`marker_sets`]), and the choice of which calibration a trial or a live stream gets
//! ([`marker_calibration`]). Uses the formats wing's readers; pure apart from reading files.

pub mod calibration;
pub mod joint_centres;
pub mod marker_calibration;
pub mod marker_sets;
