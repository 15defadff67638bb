//! The 2-D radiograph knee models (Maquet, Kettelkamp, Minns): static one- and two-leg
//! stance medial and lateral tibiofemoral load from landmarks on a long-leg radiograph, for
//! pre-operative planning beside genu's dynamic estimators (`docs/radiograph.md`).
//!
//! - [`landmarks`]: the landmark file and its checks;
//! - [`models`]: the three models' free bodies and their equilibrium;
//! - [`outcome`]: one run's models and stances, what could not run and the warnings;
//! - [`knee`]: the `[subject.knee]` genud takes (contact offsets, plateau tilt), measured;
//! - [`construct`]: legs built from body proportions, for tests and the example files;
//! - [`plot`]: the frontal free-body diagram as a PNG, with [`labels`] placing its text;
//! - [`plane`]: the 2-D statics underneath.
//!
//! Pure, like the pipeline: a file's text in, forces out; the `genu radiograph` verb is the
//! shell that reads, prints and writes.

pub mod construct;
pub mod knee;
pub mod labels;
pub mod landmarks;
pub mod models;
pub mod outcome;
pub mod plane;
pub mod plot;

pub use landmarks::{Mark, Parameters, Radiograph, RadiographError, Side};
pub use models::{Model, ModelResult, Stance, anatomical_varus_deg, evaluate, varus_deg};
pub use outcome::{NotComputed, Outcome, Warning};
