//! The CSV formats of docs/cli.md: `frames.csv` (one row per leg per knee-load frame) and
//! `steps.csv` (one row per stance). `genu record` and `genu analyze` both write them here,
//! so a recording and an offline analysis of the same trial can be diffed directly.
//!
//! Owns column order and number formatting; takes an `io::Write`. Also owns reading such
//! files back ([`CsvTable`]): a header line after `#` lines, columns found by name, and errors
//! that name the file, line and column.

use std::collections::HashMap;
use std::io::{self, Write};
use std::str::FromStr;

use genu_schemas::{KneeLoadFrame, Leg, StepEvent};

/// `frames.csv` columns (docs/cli.md), plus `seq` last, so a recording proves its continuity.
pub const FRAME_COLUMNS: &str = "t_s,leg,stance,medial_n,lateral_n,total_n,medial_ext_n,ml_ratio_n,constant_split_n,envelope_min_n,envelope_max_n,kam_nm,kfm_nm,flexion_deg,quality,seq";

/// `steps.csv` columns (docs/cli.md).
pub const STEP_COLUMNS: &str = "leg,step,t_heel_strike_s,t_toe_off_s,peak1_medial_n,t_peak1_s,peak2_medial_n,t_peak2_s,peak_kam_nm,peak_kfm_nm,medial_impulse_ns,peak1_total_n,quality,body_weight_n,peak1_medial_bw,peak2_medial_bw,fallback_frames";

/// Writes `# key: value` header lines. Readers skip lines starting with `#`.
pub fn write_header(out: &mut impl Write, entries: &[(&str, String)]) -> io::Result<()> {
    for (k, v) in entries {
        writeln!(out, "# {k}: {v}")?;
    }
    Ok(())
}

/// One row per computed leg. `t_s` is the caller's choice of time axis (docs/cli.md).
pub fn write_frame(
    out: &mut impl Write,
    frame: &KneeLoadFrame,
    t_s: f64,
    legs: &[Leg],
) -> io::Result<()> {
    for leg in legs {
        let l = &frame.legs[leg.index()];
        writeln!(
            out,
            "{t_s:.6},{},{},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.4},{:.4},{:.3},{},{}",
            leg.name(),
            l.stance,
            l.medial_n,
            l.lateral_n,
            l.total_n,
            l.alternatives.external_medial_n,
            l.alternatives.ml_ratio_medial_n,
            l.alternatives.constant_split_medial_n,
            l.envelope_min_n,
            l.envelope_max_n,
            l.kam_nm,
            l.kfm_nm,
            l.flexion_rad.to_degrees(),
            l.quality,
            frame.seq,
        )?;
    }
    Ok(())
}

/// Starts a steps.csv: the `# key: value` header lines, then the column line.
pub fn start_steps(out: &mut impl Write, entries: &[(&str, String)]) -> io::Result<()> {
    write_header(out, entries)?;
    writeln!(out, "{STEP_COLUMNS}")
}

/// One step row. `time_s` maps a plate-clock ns time to the file's time axis.
pub fn write_step(
    out: &mut impl Write,
    s: &StepEvent,
    time_s: impl Fn(u64) -> f64,
) -> io::Result<()> {
    let leg = Leg::from_index(s.leg).map_or("unknown", Leg::name);
    // In body weights of the subject the step was computed for (the step's own, which may
    // differ from the file header's when sessions changed subject during the recording).
    let bw = |n: f64| n / s.body_weight_n;
    writeln!(
        out,
        "{leg},{},{:.6},{:.6},{:.3},{:.6},{:.3},{:.6},{:.4},{:.4},{:.4},{:.3},{},{:.2},{:.4},{:.4},{}",
        s.step_index,
        time_s(s.t_heel_strike_ns),
        time_s(s.t_toe_off_ns),
        s.peak1_medial_n,
        time_s(s.t_peak1_ns),
        s.peak2_medial_n,
        time_s(s.t_peak2_ns),
        s.peak_kam_nm,
        s.peak_kfm_nm,
        s.medial_impulse_ns,
        s.peak1_total_n,
        s.quality,
        s.body_weight_n,
        bw(s.peak1_medial_n),
        bw(s.peak2_medial_n),
        s.fallback_frames,
    )
}

/// Why a CSV file could not be read as a table.
#[derive(Debug, thiserror::Error)]
pub enum CsvError {
    /// No column header line after the `#` lines.
    #[error("{path}: no column header line (expected {expected})")]
    NoHeader {
        /// The file.
        path: String,
        /// The columns expected.
        expected: String,
    },
    /// The header lacks a column the reader needs.
    #[error("{path}:{line}: no column `{column}` in the header{hint}")]
    MissingColumn {
        /// The file.
        path: String,
        /// The header's line, from 1.
        line: usize,
        /// The column.
        column: String,
        /// What the header has, or how to name another column; may be empty.
        hint: String,
    },
    /// A row has a different number of fields than the header.
    #[error("{path}:{line}: {found} fields, the header has {expected}")]
    FieldCount {
        /// The file.
        path: String,
        /// The line, from 1.
        line: usize,
        /// Fields in the row.
        found: usize,
        /// Fields in the header.
        expected: usize,
    },
    /// A field does not parse.
    #[error("{path}:{line}: column {column} (`{column_name}`): {message}")]
    Field {
        /// The file.
        path: String,
        /// The line, from 1.
        line: usize,
        /// The column, from 1.
        column: usize,
        /// The column's name.
        column_name: String,
        /// What is wrong.
        message: String,
    },
}

/// A parsed CSV table: column index by name, and the data rows with their line numbers.
#[derive(Debug)]
pub struct CsvTable<'a> {
    path: &'a str,
    header_line: usize,
    names: Vec<&'a str>,
    columns: HashMap<&'a str, usize>,
    width: usize,
    /// The data rows with their line numbers (from 1), fields trimmed.
    pub rows: Vec<(usize, Vec<&'a str>)>,
}

/// A column of a [`CsvTable`], found by name.
#[derive(Debug, Clone, Copy)]
pub struct Column<'n> {
    name: &'n str,
    index: usize,
}

impl<'a> CsvTable<'a> {
    /// Skips `# key: value` and blank lines; the first other line is the header. `expected`
    /// describes the columns for the error when there is no header.
    pub fn parse(text: &'a str, path: &'a str, expected: &str) -> Result<Self, CsvError> {
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim_end_matches('\r')))
            .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'));
        let Some((header_line, header)) = lines.next() else {
            return Err(CsvError::NoHeader {
                path: path.to_string(),
                expected: expected.to_string(),
            });
        };
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        let columns = names.iter().enumerate().map(|(i, n)| (*n, i)).collect();
        let width = names.len();
        let mut rows = Vec::new();
        for (line, l) in lines {
            let fields: Vec<&str> = l.split(',').map(str::trim).collect();
            if fields.len() != width {
                return Err(CsvError::FieldCount {
                    path: path.to_string(),
                    line,
                    found: fields.len(),
                    expected: width,
                });
            }
            rows.push((line, fields));
        }
        Ok(CsvTable {
            path,
            header_line,
            names,
            columns,
            width,
            rows,
        })
    }

    /// The column called `name`, or an error naming it (and, with `list_columns`, the
    /// header's columns, for a file whose names the caller chose).
    pub fn column<'n>(&self, name: &'n str, list_columns: bool) -> Result<Column<'n>, CsvError> {
        match self.columns.get(name) {
            Some(&index) if index < self.width => Ok(Column { name, index }),
            _ => Err(CsvError::MissingColumn {
                path: self.path.to_string(),
                line: self.header_line,
                column: name.to_string(),
                hint: if list_columns {
                    format!("; it has: {}", self.names.join(", "))
                } else {
                    String::new()
                },
            }),
        }
    }

    fn field_error(&self, line: usize, c: Column, message: String) -> CsvError {
        CsvError::Field {
            path: self.path.to_string(),
            line,
            column: c.index + 1,
            column_name: c.name.to_string(),
            message,
        }
    }

    /// Field `c` of `row` (at `line`) parsed as `T`.
    pub fn get<T: FromStr>(&self, line: usize, row: &[&str], c: Column) -> Result<T, CsvError>
    where
        T::Err: std::fmt::Display,
    {
        let raw = row.get(c.index).copied().unwrap_or("");
        raw.parse::<T>()
            .map_err(|e| self.field_error(line, c, format!("`{raw}`: {e}")))
    }

    /// A number that must be finite: NaN or inf would poison every mean it enters.
    pub fn finite(&self, line: usize, row: &[&str], c: Column) -> Result<f64, CsvError> {
        let v: f64 = self.get(line, row, c)?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.field_error(line, c, format!("`{v}` is not a finite number")))
        }
    }

    /// A `right` or `left` field.
    pub fn leg(&self, line: usize, row: &[&str], c: Column) -> Result<Leg, CsvError> {
        let raw = row.get(c.index).copied().unwrap_or("");
        Leg::BOTH
            .into_iter()
            .find(|l| l.name() == raw)
            .ok_or_else(|| self.field_error(line, c, format!("`{raw}` is not right or left")))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn rows_match_the_header() {
        let mut frame = KneeLoadFrame {
            seq: 42,
            ..Default::default()
        };
        frame.legs[0].medial_n = 1234.5;
        frame.legs[0].flexion_rad = 0.5f64.to_radians() * 20.0;
        let mut buf = Vec::new();
        write_frame(&mut buf, &frame, 1.5, &[Leg::Right, Leg::Left]).unwrap();
        let text = String::from_utf8(buf).unwrap();
        let rows: Vec<&str> = text.lines().collect();
        assert_eq!(rows.len(), 2);
        let cols = FRAME_COLUMNS.split(',').count();
        for r in &rows {
            assert_eq!(r.split(',').count(), cols, "{r}");
        }
        assert!(rows[0].starts_with("1.500000,right,0,1234.500,"));
        assert!(rows[0].ends_with(",10.000,0,42"), "{}", rows[0]);

        let mut buf = Vec::new();
        let step = StepEvent {
            leg: 1,
            step_index: 3,
            t_toe_off_ns: 2_000_000_000,
            peak1_medial_n: 1400.0,
            body_weight_n: 700.0,
            ..Default::default()
        };
        write_step(&mut buf, &step, |ns| ns as f64 * 1e-9).unwrap();
        let row = String::from_utf8(buf).unwrap();
        assert_eq!(
            row.trim().split(',').count(),
            STEP_COLUMNS.split(',').count()
        );
        assert!(row.starts_with("left,3,0.000000,2.000000,"));
        assert!(row.trim().ends_with(",700.00,2.0000,0.0000,0"), "{row}");
    }
}
