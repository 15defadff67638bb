//! One module per `genu` verb.

pub mod analyze;
pub mod bench;
pub mod bench_delay;
pub mod bench_ipc;
pub mod demo;
pub mod feedback;
pub mod live;
pub mod record;
pub mod replay;
pub mod report;
pub mod screen;
pub mod status;
