//! The offline wing: a recording loaded and run through the pipeline after the fact.
//!
//! Owns the trial manifest ([`manifest`]) and the recording it loads into time-ordered frames
//! ([`recording`]), the pipeline over a recording ([`analysis`], [`analyze`], with EMG gains
//! calibrated on the trial in [`emg_gains`]), the session report ([`report`]), the synthetic
//! gait ([`synthetic`]), the 2-D radiograph models ([`radiograph`]), the validation against
//! measured or modelled knee forces ([`validation`]) and what their PNGs share
//! ([`png_canvas`]). Touches no IPC: the live wing publishes what this wing loads.

pub mod analysis;
pub mod analyze;
pub mod emg_gains;
pub mod manifest;
pub mod png_canvas;
pub mod radiograph;
pub mod recording;
pub mod report;
pub mod synthetic;
pub mod validation;
