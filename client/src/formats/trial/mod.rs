//! Trial recording files: the readers that turn TRC marker files, OpenSim MOT/STO tables and
//! C3D captures into genu's frames and units, and the STO writer `genu analyze` uses.
//!
//! **Owns**: file parsing, unit conversion to SI, conversion of the source lab frame to genu's
//! Z-up lab frame (docs/conventions.md), force-plate maths for C3D (force, COP and free moment from the
//! `FORCE_PLATFORM` parameters), and the error type every reader returns.
//!
//! **Assumes**:
//! - Files fit in memory (a whole trial is read at once; these are offline readers, never on
//!   the hot path).
//! - TRC and C3D marker positions are in the units their header names (`Units`, `POINT:UNITS`);
//!   MOT/STO force tables are in OpenSim's units (N, m, N·m), whatever their header says.
//! - The caller knows the source lab convention of a TRC or MOT file (the trial manifest says
//!   it); C3D labs are taken to be Z-up already, as Vicon, Qualisys and Motion Analysis write.
//!
//! **Failure behaviour** (docs/reliability.md): a truncated, malformed or inconsistent file is an
//! [`Err`], never a panic and never a silent loss. Every [`ReadError`] names the file, where in
//! it (line, byte offset, or column/row of a parsed table) and the field. A C3D file that holds
//! fewer frames than its header says is an error, not a shorter trial.
//!
//! Submodules: [`trc`] (markers), [`mot`] (tables, OpenSim GRF, STO writing), [`c3d`] (markers,
//! analog channels and force plates).

pub mod c3d;
pub mod mot;
pub mod trc;

pub use c3d::{C3dData, ModelOutput, parse_c3d, read_c3d};
pub use mot::{grf_from_table, parse_table, read_table, write_sto};
pub use trc::{parse_trc, read_trc};

use genu_schemas::Vec3;

/// Vertical force below which a plate counts as unloaded and its COP as undefined, N.
///
/// Below it the COP (a moment divided by Fz) is dominated by noise; C3D plates then report their
/// centre, MOT files keep the file's value (see [`PlateSeries::cop_m`]).
pub const UNLOADED_FZ_N: f64 = 10.0;

/// Why a trial file could not be read. Every message names the file, the place in it and the
/// field, so a user can open the file at the right spot.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be opened or read at all.
    #[error("{file}: cannot read the file: {source}")]
    Io {
        /// The file, as the caller named it.
        file: String,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A problem at a line of a text file (TRC, MOT, STO). Lines count from 1.
    #[error("{file}:{line}: {field}: {message}")]
    Line {
        /// The file, as the caller named it.
        file: String,
        /// 1-based line number.
        line: usize,
        /// The header key, column label or marker the problem is in.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// A problem at a byte offset of a binary file (C3D). Offsets count from 0.
    #[error("{file}: byte {offset}: {field}: {message}")]
    Byte {
        /// The file, as the caller named it.
        file: String,
        /// 0-based byte offset of the offending value (or of where data should have been).
        offset: u64,
        /// The header word or `GROUP:PARAMETER` the problem is in.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// A problem found in an already parsed [`Table`] (e.g. GRF columns missing), which no
    /// longer knows its line numbers: `location` names the column-label line or the data row.
    #[error("{file}: {location}: {field}: {message}")]
    Table {
        /// The file, as the caller named it.
        file: String,
        /// `column labels`, or `data row N (t = … s)` with N counted from 1.
        location: String,
        /// The column label (or label pattern) the problem is in.
        field: String,
        /// What is wrong.
        message: String,
    },
}

impl ReadError {
    /// A [`ReadError::Line`] error.
    pub(crate) fn line(
        file: &str,
        line: usize,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        ReadError::Line {
            file: file.to_owned(),
            line,
            field: field.into(),
            message: message.into(),
        }
    }

    /// A [`ReadError::Byte`] error.
    pub(crate) fn byte(
        file: &str,
        offset: usize,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        ReadError::Byte {
            file: file.to_owned(),
            offset: offset as u64,
            field: field.into(),
            message: message.into(),
        }
    }

    /// A [`ReadError::Table`] error.
    pub(crate) fn table(
        file: &str,
        location: impl Into<String>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        ReadError::Table {
            file: file.to_owned(),
            location: location.into(),
            field: field.into(),
            message: message.into(),
        }
    }

    /// A [`ReadError::Io`] error.
    pub(crate) fn io(file: &std::path::Path, source: std::io::Error) -> Self {
        ReadError::Io {
            file: file.display().to_string(),
            source,
        }
    }
}

/// The lab frame a file's vectors are expressed in. genu's own lab frame is right-handed with
/// Z up (docs/conventions.md); [`LabConvention::to_lab`] converts into it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LabConvention {
    /// Already right-handed Z-up (C3D from Vicon/Qualisys/Motion Analysis, genu's own files).
    ZUp,
    /// OpenSim's lab frame: X forward, Y up, Z to the right (as in the OpenSim example data).
    YUpOpenSim,
}

impl LabConvention {
    /// Converts a vector (a position, a force or a torque: all are vectors and convert the same
    /// way) into genu's Z-up lab frame.
    ///
    /// OpenSim maps as X→X, Z_osim→−Y, Y_osim→Z (docs/conventions.md), i.e. (x, y, z)_osim → (x, −z, y).
    /// That is a proper rotation (+90° about X), so handedness, cross products and hence torque
    /// directions are preserved.
    pub fn to_lab(&self, v: Vec3) -> Vec3 {
        match self {
            LabConvention::ZUp => v,
            LabConvention::YUpOpenSim => [v[0], -v[2], v[1]],
        }
    }
}

/// Marker trajectories, in metres and genu's lab frame.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerData {
    /// Marker sampling rate, Hz (TRC `DataRate`, C3D `POINT:RATE`).
    pub rate_hz: f64,
    /// Time of each frame, s, on the recording's own time axis.
    pub time_s: Vec<f64>,
    /// Marker names, in file order; `frames[f][i]` is marker `labels[i]`.
    pub labels: Vec<String>,
    /// `frames[frame][marker]`: position in m, lab frame. A missing or occluded marker is
    /// `[NaN; 3]` (TRC blank cells; C3D residual < 0 or an all-zero point).
    pub frames: Vec<Vec<Vec3>>,
}

impl MarkerData {
    /// Index of the marker called `label`, if any.
    pub fn index_of(&self, label: &str) -> Option<usize> {
        self.labels.iter().position(|l| l == label)
    }
}

/// One force plate's samples, all in genu's lab frame and SI units (docs/conventions.md).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PlateSeries {
    /// Ground reaction force acting **on the body**, N. Standing still gives +Z ≈ body weight.
    pub force_n: Vec<Vec3>,
    /// Centre of pressure on the plate surface, m. Undefined while the plate is unloaded
    /// (|Fz| < [`UNLOADED_FZ_N`]): C3D plates then give the plate centre; MOT files keep the
    /// file's own value (OpenSim writers usually hold or zero it).
    pub cop_m: Vec<Vec3>,
    /// Free moment: the vertical torque about the COP, acting on the body, N·m about lab +Z.
    pub free_moment_nm: Vec<f64>,
}

impl PlateSeries {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.force_n.len()
    }

    /// `true` when the series holds no samples.
    pub fn is_empty(&self) -> bool {
        self.force_n.is_empty()
    }
}

/// Force-plate data: every plate sampled on one time axis.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ForceData {
    /// Sampling rate, Hz (the C3D analog rate; for a MOT, derived from its time column).
    pub rate_hz: f64,
    /// Time of each sample, s, on the recording's own time axis.
    pub time_s: Vec<f64>,
    /// One series per plate, in file order (C3D plate number; MOT prefix "", "1_", "2_", …).
    pub plates: Vec<PlateSeries>,
}

/// A numeric table as OpenSim writes it (`.mot`, `.sto`): a header of `key=value` lines, then
/// tab-separated column labels and rows of numbers. The first column is normally `time`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Table {
    /// The table's name: the first header line when it is not a `key=value` line, else empty.
    pub name: String,
    /// Header entries in file order, except those the struct itself carries (`version`,
    /// `nRows`, `nColumns`, `inDegrees`). A free-text header line is kept as `("", text)`.
    pub header: Vec<(String, String)>,
    /// `inDegrees=yes`: angular columns are in degrees (OpenSim's flag; `no` when absent).
    pub in_degrees: bool,
    /// Column labels, including the first (`time`).
    pub labels: Vec<String>,
    /// Rows of values; every row has `labels.len()` values.
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// Index of the column labelled exactly `label`.
    pub fn column_index(&self, label: &str) -> Option<usize> {
        self.labels.iter().position(|l| l == label)
    }

    /// A copy of the column labelled exactly `label`, one value per row.
    pub fn column(&self, label: &str) -> Option<Vec<f64>> {
        let i = self.column_index(label)?;
        Some(
            self.rows
                .iter()
                .map(|r| r.get(i).copied().unwrap_or(f64::NAN))
                .collect(),
        )
    }
}

/// The file name used in error messages for `path`.
pub(crate) fn origin_of(path: &std::path::Path) -> String {
    path.display().to_string()
}

// The dispatch by file extension: a new file format is one more arm here.

/// What a marker file held: a C3D file carries its forces (and notes) too.
pub enum Loaded {
    /// A TRC file: markers only.
    Markers(MarkerData),
    /// A C3D file: markers, forces and the reader's notes.
    Both(MarkerData, ForceData, Vec<String>),
}

/// True for a `.c3d` file (any case): the dispatch by extension every reader entry shares.
pub fn is_c3d(path: &std::path::Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("c3d"))
}

/// The markers of a `.trc` or `.c3d` file (with a C3D's forces).
pub fn read_markers(path: &std::path::Path, lab: LabConvention) -> Result<Loaded, ReadError> {
    Ok(if is_c3d(path) {
        let c = c3d::read_c3d(path)?;
        Loaded::Both(c.markers, c.forces, c.notes)
    } else {
        Loaded::Markers(trc::read_trc(path, lab)?)
    })
}

/// The forces of a `.mot`/`.sto` table or a `.c3d` file, with the reader's notes.
pub fn read_forces(
    path: &std::path::Path,
    lab: LabConvention,
) -> Result<(ForceData, Vec<String>), ReadError> {
    Ok(if is_c3d(path) {
        let c = c3d::read_c3d(path)?;
        (c.forces, c.notes)
    } else {
        let table = mot::read_table(path)?;
        (
            mot::grf_from_table(&table, lab, &path.display().to_string())?,
            Vec::new(),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opensim_to_lab_is_a_proper_rotation() {
        let c = LabConvention::YUpOpenSim;
        // Y up becomes Z up; Z right becomes −Y (so +Y is the subject's left when walking +X).
        assert_eq!(c.to_lab([0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]);
        assert_eq!(c.to_lab([0.0, 0.0, 1.0]), [0.0, -1.0, 0.0]);
        assert_eq!(c.to_lab([1.0, 0.0, 0.0]), [1.0, 0.0, 0.0]);
        // Cross products survive: x̂ × ŷ = ẑ before and after.
        let (x, y) = (c.to_lab([1.0, 0.0, 0.0]), c.to_lab([0.0, 1.0, 0.0]));
        let z = [
            x[1] * y[2] - x[2] * y[1],
            x[2] * y[0] - x[0] * y[2],
            x[0] * y[1] - x[1] * y[0],
        ];
        assert_eq!(z, c.to_lab([0.0, 0.0, 1.0]));
        assert_eq!(LabConvention::ZUp.to_lab([1.0, 2.0, 3.0]), [1.0, 2.0, 3.0]);
    }

    #[test]
    fn errors_name_file_place_and_field() {
        let e = ReadError::line("a.trc", 3, "NumFrames", "bad");
        assert_eq!(e.to_string(), "a.trc:3: NumFrames: bad");
        let e = ReadError::byte("b.c3d", 512, "POINT:USED", "bad");
        assert_eq!(e.to_string(), "b.c3d: byte 512: POINT:USED: bad");
    }
}
