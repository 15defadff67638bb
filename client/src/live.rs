//! The live wing: everything that talks to a running genud over IPC.
//!
//! Owns publishing a recording or the synthetic gait at its own rates ([`replay`]), tracking a
//! live marker stream into poses ([`track`]), announcing a session's subject ([`announce`]),
//! what every live display shares ([`display`]), the operator console ([`console`]) and the
//! patient screen ([`screen`]). Builds on the formats, body, feedback and offline wings; none
//! of them imports it.

pub mod announce;
pub mod console;
pub mod display;
pub mod replay;
pub mod screen;
pub mod track;
