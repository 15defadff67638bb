//! genu-client: everything a genu client needs besides the daemon itself (the ports are
//! `genu_schemas::ports`, shared with genud). The `genu` binary (`main.rs`, `cli.rs`, one file
//! per verb under `command/`) is a thin shell over these wings, listed from the ground up;
//! each imports only the wings above it in this list (ARCHITECTURE.md, "genu-client"):
//!
//! - [`formats`], what genu reads and writes. [`formats::trial`] (the TRC, MOT/STO and C3D
//!   readers, the STO writer, the dispatch by extension), [`formats::csv`] (`frames.csv`,
//!   `steps.csv` and the one table reader), [`formats::stream`] (the trial sample, the replay
//!   item, EMG merged into the stream, looping).
//! - [`body`], from markers to segment poses. [`body::calibration`] (CAST; its children
//!   Plug-in Gait and the standing alignment), [`body::joint_centres`] (functional joint
//!   centres and axes), [`body::marker_sets`] (the presets and their resolution against
//!   labels), [`body::marker_calibration`] (which calibration a trial or stream gets).
//! - [`feedback`], [`feedback::scoring`] (baselines, targets, step scores, the subject file)
//!   and [`feedback::stance`] (time-normalised stances).
//! - [`offline`], [`offline::manifest`] (`TRIAL.toml`), [`offline::recording`] (a trial
//!   loaded into time-ordered frames), [`offline::analysis`] (the pipeline over samples, and
//!   its writers), [`offline::analyze`] (a recording analysed, EMG gains first when it has
//!   EMG), [`offline::emg_gains`], [`offline::report`] (read-back, scoring, drawing),
//!   [`offline::synthetic`] (the synthetic gait), [`offline::radiograph`],
//!   [`offline::validation`], [`offline::png_canvas`] (what every PNG shares).
//! - [`live`], [`live::replay`] (the IPC publisher), [`live::track`] (live tracking),
//!   [`live::announce`] (a session's subject on `P/subject`), [`live::display`] (what every
//!   live display shares), [`live::console`] (the operator console), [`live::screen`] (the
//!   patient screen).
//! - [`bench`], [`bench::latency`] (a `genu bench ipc` subscriber), [`bench::delay`] (the
//!   feedback delay of a configuration), [`bench::conditioning`] (what live conditioning
//!   costs a trial's step peaks).
//! - `vec3` (private): small `[f64; 3]` helpers the C3D maths and the synthetic gait share.

pub mod bench;
pub mod body;
pub mod feedback;
pub mod formats;
pub mod live;
pub mod offline;
mod vec3;
