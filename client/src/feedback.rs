//! The feedback wing: the UI-free feedback logic the live displays and the offline report
//! share.
//!
//! Owns per-leg baselines, targets, step scores and the subject file ([`scoring`]) and the
//! time-normalised stance ([`stance`]). Pure: no I/O, no IPC, no drawing.

pub mod scoring;
pub mod stance;
