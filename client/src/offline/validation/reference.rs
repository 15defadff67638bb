//! The reference a lab validates against: a CSV of time and medial, lateral and total contact
//! force, from an instrumented implant or another model (OpenSim's joint reaction split the
//! same way). Column names are the caller's; the defaults read the Knee Grand Challenge
//! in-vivo files (`data/in-vivo-PS/README.md`).

use std::path::Path;

use crate::formats::csv::{CsvError, CsvTable};

/// Which columns hold what.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReferenceColumns {
    /// Time, s, on the trial's own time axis (the C3D's or the TRC's, as the manifest reads).
    pub time_s: String,
    /// Medial contact force, N.
    pub medial_n: String,
    /// Lateral contact force, N.
    pub lateral_n: String,
    /// Total (medial + lateral) force, N; `None` to take medial + lateral.
    pub total_n: Option<String>,
}

impl Default for ReferenceColumns {
    /// The Grand Challenge in-vivo CSVs: the C3D clock, and the sum of the two compartments
    /// (what a medial + lateral estimate compares with; the resultant differs by up to
    /// ~130 N).
    fn default() -> Self {
        ReferenceColumns {
            time_s: "time_c3d_s".to_string(),
            medial_n: "medial_N".to_string(),
            lateral_n: "lateral_N".to_string(),
            total_n: Some("medial_plus_lateral_N".to_string()),
        }
    }
}

/// One reference sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceSample {
    /// Time, s.
    pub t_s: f64,
    /// Medial force, N.
    pub medial_n: f64,
    /// Lateral force, N.
    pub lateral_n: f64,
    /// Total force, N.
    pub total_n: f64,
}

/// Why a reference could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    /// The file could not be read.
    #[error("cannot read reference {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The CSV is malformed or lacks a column.
    #[error(transparent)]
    Csv(#[from] CsvError),
    /// Times that do not increase.
    #[error(
        "{path}:{line}: time {t_s} s does not follow {previous_s} s; the reference's times must \
         increase (name another column with --time-column)"
    )]
    TimeOrder {
        /// The file.
        path: String,
        /// The line, from 1.
        line: usize,
        /// This row's time.
        t_s: f64,
        /// The previous row's.
        previous_s: f64,
    },
    /// Fewer than three rows: no correlation can be taken.
    #[error("{path}: {rows} data rows; a reference needs at least 3")]
    TooShort {
        /// The file.
        path: String,
        /// Rows found.
        rows: usize,
    },
}

/// Reads a reference file.
pub fn read_reference(
    path: &Path,
    columns: &ReferenceColumns,
) -> Result<Vec<ReferenceSample>, ReferenceError> {
    let text = std::fs::read_to_string(path).map_err(|source| ReferenceError::Read {
        path: path.display().to_string(),
        source,
    })?;
    parse_reference(&text, &path.display().to_string(), columns)
}

/// Parses a reference's text; `path` names it in errors.
pub fn parse_reference(
    text: &str,
    path: &str,
    columns: &ReferenceColumns,
) -> Result<Vec<ReferenceSample>, ReferenceError> {
    let expected = format!(
        "{}, {}, {}",
        columns.time_s, columns.medial_n, columns.lateral_n
    );
    let table = CsvTable::parse(text, path, &expected)?;
    let time = table.column(&columns.time_s, true)?;
    let medial = table.column(&columns.medial_n, true)?;
    let lateral = table.column(&columns.lateral_n, true)?;
    let total = match &columns.total_n {
        Some(name) => Some(table.column(name, true)?),
        None => None,
    };
    let mut samples: Vec<ReferenceSample> = Vec::with_capacity(table.rows.len());
    for (line, row) in &table.rows {
        let t_s = table.finite(*line, row, time)?;
        let medial_n = table.finite(*line, row, medial)?;
        let lateral_n = table.finite(*line, row, lateral)?;
        let total_n = match total {
            Some(c) => table.finite(*line, row, c)?,
            None => medial_n + lateral_n,
        };
        if let Some(previous) = samples.last()
            && t_s <= previous.t_s
        {
            return Err(ReferenceError::TimeOrder {
                path: path.to_string(),
                line: *line,
                t_s,
                previous_s: previous.t_s,
            });
        }
        samples.push(ReferenceSample {
            t_s,
            medial_n,
            lateral_n,
            total_n,
        });
    }
    if samples.len() < 3 {
        return Err(ReferenceError::TooShort {
            path: path.to_string(),
            rows: samples.len(),
        });
    }
    Ok(samples)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    const GC: &str = "gait_cycle_pct,time_trc_s,time_c3d_s,medial_N,lateral_N,total_resultant_N,medial_plus_lateral_N\n\
        0,0.0,5.1,545.8,62.5,630.0,608.3\n\
        1,0.01,5.11,476.1,63.5,556.7,539.6\n\
        2,0.02,5.12,400.0,70.0,480.0,470.0\n";

    #[test]
    fn the_defaults_read_the_grand_challenge_files() {
        let r = parse_reference(GC, "ss1.csv", &ReferenceColumns::default()).unwrap();
        assert_eq!(r.len(), 3);
        assert_eq!(r[1].t_s, 5.11);
        assert_eq!(r[1].medial_n, 476.1);
        assert_eq!(r[1].total_n, 539.6);
    }

    #[test]
    fn without_a_total_column_the_total_is_the_sum() {
        let cols = ReferenceColumns {
            total_n: None,
            ..ReferenceColumns::default()
        };
        let r = parse_reference(GC, "ss1.csv", &cols).unwrap();
        assert!((r[0].total_n - (545.8 + 62.5)).abs() < 1e-12);
    }

    #[test]
    fn a_missing_column_is_named_with_what_the_file_has() {
        let cols = ReferenceColumns {
            medial_n: "med".to_string(),
            ..ReferenceColumns::default()
        };
        let e = parse_reference(GC, "ss1.csv", &cols)
            .unwrap_err()
            .to_string();
        assert!(e.contains("ss1.csv:1: no column `med`"), "{e}");
        assert!(e.contains("it has: gait_cycle_pct, time_trc_s"), "{e}");
    }

    #[test]
    fn times_must_increase_and_values_be_finite() {
        let back = GC.replace("5.12,", "5.105,");
        let e = parse_reference(&back, "r.csv", &ReferenceColumns::default()).unwrap_err();
        assert!(e.to_string().contains("r.csv:4: time 5.105 s"), "{e}");
        let nan = GC.replace("400.0", "nan");
        let e = parse_reference(&nan, "r.csv", &ReferenceColumns::default()).unwrap_err();
        assert!(
            e.to_string().contains("r.csv:4: column 4 (`medial_N`)"),
            "{e}"
        );
        let short: String = GC.lines().take(3).collect::<Vec<_>>().join("\n");
        let e = parse_reference(&short, "r.csv", &ReferenceColumns::default()).unwrap_err();
        assert!(e.to_string().contains("2 data rows"), "{e}");
    }
}
