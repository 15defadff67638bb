//! The patient screen of `genu screen`: one self-contained page, served over HTTP to any
//! number of browsers, each kept current by Server-Sent Events.
//!
//! - [`model`]: the pure state (scores, last steps, the live stance and its baseline) and the
//!   whole-picture [`model::ScreenView`] every browser draws.
//! - [`hub`]: hands views from the IPC thread to each browser's thread over bounded crossbeam
//!   channels that drop the oldest view rather than wait.
//! - [`http`]: the request parsing and response writing a browser's `GET` needs.
//! - [`server`]: the listener and one thread per connection.
//! - `page.html`: the page, HTML, CSS and script in one file, compiled into the binary
//!   ([`PAGE_HTML`]): nothing is fetched from anywhere, so it works offline.

pub mod http;
pub mod hub;
pub mod model;
pub mod server;

/// The page every browser loads.
pub const PAGE_HTML: &str = include_str!("page.html");
