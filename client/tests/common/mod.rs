//! What the client's integration tests share: the bundled recordings' path and the two
//! statistics their comparisons use.
#![allow(dead_code)]

use std::path::PathBuf;

/// A file under the repository's `data/`.
pub fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../data")
        .join(rel)
}

/// Root mean square of `d`.
pub fn rms(d: &[f64]) -> f64 {
    (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt()
}
