//! A file genu could not read, or whose text is malformed: the two ways every manifest,
//! subject file and marker-set file can fail before its contents are judged. They are the
//! daemon's [`SourceError`], so a manifest says it as the configuration and the muscle model
//! do, and a trial data file adds its own [`ReadError`]. The errors of each job wrap this one.

use std::path::Path;

use genu_daemon::source_error::SourceError;

use crate::formats::trial::ReadError;

/// Why a file's text could not be had, or parsed: the daemon's [`SourceError`] (the same two
/// variants the configuration and the muscle model use), or a trial data file's [`ReadError`].
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// The file could not be read, or its text is malformed (toml's message names key and line).
    #[error(transparent)]
    Source(#[from] SourceError),
    /// A trial data file could not be read.
    #[error(transparent)]
    Data(#[from] ReadError),
}

impl FileError {
    /// `origin` (a file, or a preset's name) is malformed: `message` says where and how.
    pub fn parse(origin: &str, message: String) -> FileError {
        SourceError::parse(origin, message).into()
    }
}

/// The text of `path`, a `what` ("trial manifest", "subject file", "marker set").
pub fn read_text(path: &Path, what: &'static str) -> Result<String, FileError> {
    Ok(SourceError::read_to_string(path, what)?)
}
