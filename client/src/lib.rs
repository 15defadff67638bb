//! genu-client: everything a genu client needs besides the daemon itself (the ports are
//! `genu_schemas::ports`, shared with genud). The `genu` binary (`main.rs`, `cli.rs`, one file
//! per verb under `command/`) is a thin shell over these modules:
//!
//! - Recordings: [`trial`] (the TRC, MOT/STO and C3D readers and the STO writer),
//!   [`recording`] (trial manifests, marker sets, and a recording turned into the frame
//!   stream), [`csv`] (`frames.csv` and `steps.csv`).
//! - From markers to segment poses: [`calibration`] (CAST and Plug-in Gait), [`functional`]
//!   (functional joint centres and axes), [`track`] (live tracking of a marker stream).
//! - Live: [`replay`] (a trial or the synthetic gait published at its own rates),
//!   [`synthetic`] (the synthetic gait), [`subject`] (a session's subject announced on
//!   `P/subject`), [`feedback`] (baselines, targets and step scores), [`live`] (what every
//!   display shares besides the scores), [`stance`] (time-normalised stances), [`console`]
//!   (the operator console), [`screen`] (the patient screen).
//! - Offline: [`analysis`] (the pipeline over a recording), [`emg_gains`] (EMG gains calibrated
//!   on the trial), [`validation`] (against measured or modelled knee forces), [`report`] (the
//!   session report), [`radiograph`] (the 2-D radiograph models), [`png_canvas`] (what every
//!   PNG shares).
//! - Measurement: [`latency`] (a `genu bench ipc` subscriber), [`delay`] (the feedback delay of
//!   a configuration), [`conditioning`] (what live conditioning costs a trial's step peaks).
//! - `vec3` (private): small `[f64; 3]` helpers.

pub mod analysis;
pub mod calibration;
pub mod conditioning;
pub mod console;
pub mod csv;
pub mod delay;
pub mod emg_gains;
pub mod feedback;
pub mod functional;
pub mod latency;
pub mod live;
pub mod png_canvas;
pub mod radiograph;
pub mod recording;
pub mod replay;
pub mod report;
pub mod screen;
pub mod stance;
pub mod subject;
pub mod synthetic;
pub mod track;
pub mod trial;
pub mod validation;
mod vec3;
