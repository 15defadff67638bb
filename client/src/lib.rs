//! genu-client: everything a genu client needs besides the daemon itself (the ports are
//! `genu_schemas::ports`, shared with genud): trial replay ([`replay`]), the synthetic gait generator ([`synthetic`]), the
//! CSV formats ([`csv`]), per-step feedback logic ([`feedback`]), its terminal console
//! ([`console`]) and the session report ([`report`]). The `genu` binary is a thin shell over
//! these modules.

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
