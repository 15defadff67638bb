//! The formats wing: what genu reads and writes, and the streams a trial becomes.
//!
//! Owns the trial readers ([`trial`]: TRC, MOT/STO and C3D, with the STO writer and the
//! dispatch by file extension), genu's own CSV files ([`csv`]: `frames.csv` and `steps.csv`,
//! and the one reader of such tables), and the in-memory stream types every other wing passes
//! around ([`stream`]), and the read and parse errors every text file shares ([`file`]). Knows nothing of calibration, the pipeline or IPC.

pub mod csv;
pub mod file;
pub mod stream;
pub mod trial;
