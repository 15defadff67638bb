//! The bench wing: measurement code, none of it on the frame path.
//!
//! Owns what one `genu bench ipc` subscriber measures ([`latency`]), the feedback delay of a
//! configuration ([`delay`]), what live conditioning costs a recording's step peaks
//! ([`conditioning`]), and where the headless browser is ([`chromium`]). Builds on the formats,
//! feedback and offline wings.

pub mod chromium;
pub mod conditioning;
pub mod delay;
pub mod latency;
