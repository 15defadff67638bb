//! How reading a text source fails before its values are judged: the file cannot be read, or
//! its syntax or shape is wrong. One type for the configuration, subject files and the muscle
//! model, so each says it the same way: `cannot read <what> <path>: <OS error>`, and
//! `<origin>: <the parser's message, with line and column>`.

use std::path::Path;

/// A source that could not be read or parsed.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// The file could not be read.
    #[error("cannot read {what} {path}: {source}")]
    Read {
        /// What the file is ("config file", "muscle model").
        what: &'static str,
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// Syntax, an unknown key or a wrong type; the parser's message names line and column.
    #[error("{origin}: {message}")]
    Parse {
        /// The file, or a name for an in-memory string.
        origin: String,
        /// The parser's message.
        message: String,
    },
}

impl SourceError {
    /// Reads `path`, a `what`, to a string.
    pub fn read_to_string(path: &Path, what: &'static str) -> Result<String, SourceError> {
        std::fs::read_to_string(path).map_err(|source| SourceError::Read {
            what,
            path: path.display().to_string(),
            source,
        })
    }

    /// A parse error of `origin`.
    pub fn parse(origin: &str, message: String) -> SourceError {
        SourceError::Parse {
            origin: origin.to_string(),
            message,
        }
    }
}
