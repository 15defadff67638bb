//! genu-daemon: the pure per-frame pipeline that turns force-plate and kinematics frames
//! into knee-load frames, and the modules it is built from.
//!
//! Architecture invariants (see ARCHITECTURE.md):
//! - the pipeline does no I/O and reads no clock: time comes from the frames;
//! - after [`pipeline::Pipeline::new`], processing a frame never allocates or blocks;
//! - signs and frames follow docs/conventions.md everywhere.
//!
//! The `genud` crate (`genud/`) is the iceoryx2 shell around it. This crate depends on no IPC,
//! logging, CLI or OS crate, so Cargo keeps the pipeline free of I/O.
//!
//! ```
//! use genu_daemon::{config::Config, pipeline::Pipeline};
//! use genu_schemas::ForcePlateFrame;
//!
//! let mut pipeline = Pipeline::new(&Config::default()).expect("the embedded model loads");
//! let out = pipeline.process_plates(&ForcePlateFrame { seq: 0, t_ns: 1, plate_count: 1, ..Default::default() });
//! assert_eq!(out.frame.seq, 0);
//! ```

pub mod alloc_count;
pub mod assign;
pub mod config;
pub mod contact;
pub mod course;
pub mod emg;
pub mod error_line;
pub mod filter;
pub mod gait;
pub mod kinematics;
pub mod mechanics;
pub mod muscles;
pub mod pipeline;
pub mod qp;
pub mod source_error;
pub mod static_opt;
pub mod subject;
pub mod validate;

/// Standard gravity, m/s², for body weight.
pub const GRAVITY_M_S2: f64 = 9.80665;
