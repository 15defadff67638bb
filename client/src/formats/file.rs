//! A file genu could not read, or whose text is malformed: the two ways every manifest,
//! subject file and marker-set file can fail before its contents are judged, and a trial data
//! file's own [`ReadError`]. The errors of each job wrap this one, so the variants are written
//! once.

use std::path::Path;

use crate::formats::trial::ReadError;

/// Why a file's text could not be had, or parsed.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// The file could not be read.
    #[error("cannot read trial manifest {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is malformed; toml's message names key and line.
    #[error("{origin}: {message}")]
    Parse {
        /// The file.
        origin: String,
        /// What is wrong.
        message: String,
    },
    /// A trial data file could not be read.
    #[error(transparent)]
    Data(#[from] ReadError),
}

/// A manifest's, subject file's or marker set's text.
pub fn read_text(path: &Path) -> Result<String, FileError> {
    std::fs::read_to_string(path).map_err(|source| FileError::Read {
        path: path.display().to_string(),
        source,
    })
}
