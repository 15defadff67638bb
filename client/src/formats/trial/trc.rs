//! TRC marker files (the Motion Analysis / OpenSim text format).
//!
//! **Owns**: parsing a TRC into [`MarkerData`] in metres and genu's lab frame.
//!
//! **Assumes** the layout OpenSim and Cortex write:
//! 1. `PathFileType  4  (X/Y/Z)  name`
//! 2. the keys `DataRate CameraRate NumFrames NumMarkers Units OrigDataRate …` (in any order),
//! 3. their values,
//! 4. `Frame#  Time  M1  ·  ·  M2  ·  · …` (each name followed by two empty cells),
//! 5. `·  ·  X1  Y1  Z1  X2 …` (optional),
//!
//! then, after optional blank lines, one row per frame: frame number, time, and X Y Z per
//! marker. Cells are tab-separated (a line with no tab is split on whitespace); CRLF is fine.
//! A blank coordinate triple is a missing marker (`[NaN; 3]`); a triple with only some cells
//! blank is an error. `NumFrames` and `NumMarkers` must match the data; `Units` is `mm`, `cm`
//! or `m`.

use std::path::Path;

use super::{LabConvention, MarkerData, ReadError, origin_of};

/// Reads a TRC file. `convention` is the lab frame the file is written in (OpenSim's example
/// data is [`LabConvention::YUpOpenSim`]).
pub fn read_trc(path: &Path, convention: LabConvention) -> Result<MarkerData, ReadError> {
    let bytes = std::fs::read(path).map_err(|e| ReadError::io(path, e))?;
    parse_trc(
        &String::from_utf8_lossy(&bytes),
        &origin_of(path),
        convention,
    )
}

/// Splits a TRC line into cells: on tabs when it has any, else on whitespace.
fn cells(line: &str) -> Vec<&str> {
    if line.contains('\t') {
        line.split('\t').map(str::trim).collect()
    } else {
        line.split_whitespace().collect()
    }
}

/// Metres per file unit.
fn metres_per_unit(units: &str) -> Option<f64> {
    match units.to_ascii_lowercase().as_str() {
        "mm" => Some(1e-3),
        "cm" => Some(1e-2),
        "m" => Some(1.0),
        _ => None,
    }
}

/// Parses TRC text. `origin` names the file in error messages.
pub fn parse_trc(
    text: &str,
    origin: &str,
    convention: LabConvention,
) -> Result<MarkerData, ReadError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    // (1-based line number, line without its CR).
    let mut lines = text
        .split('\n')
        .map(|l| l.strip_suffix('\r').unwrap_or(l))
        .enumerate()
        .map(|(i, l)| (i + 1, l));
    let err = |line: usize, field: &str, msg: String| ReadError::line(origin, line, field, msg);
    let end_line = text.split('\n').count();
    let mut next_header = |what: &str| {
        lines
            .next()
            .ok_or_else(|| err(end_line, what, "the file ends inside the TRC header".into()))
    };

    let (n1, first) = next_header("PathFileType")?;
    if !first.trim_start().starts_with("PathFileType") {
        return Err(not_trc(origin, n1));
    }
    let keys = next_header("DataRate")?;
    let values = next_header("DataRate")?;
    let header = Header::parse(keys, values, origin)?;
    let names = next_header("Frame#")?;
    let labels = marker_labels(names, header.num_markers, origin)?;

    let width = 2 + 3 * header.num_markers;
    let rows_hint = header.num_frames.min(text.len() / (width.max(2)));
    let mut time_s = Vec::with_capacity(rows_hint);
    let mut frames = Vec::with_capacity(rows_hint);
    let mut last_line = names.0;
    for (n, line) in lines {
        last_line = n;
        if line.trim().is_empty() {
            continue;
        }
        let row = cells(line);
        // The optional `X1 Y1 Z1 …` line before the first data row.
        if frames.is_empty() && time_s.is_empty() && row.iter().skip(2).any(|c| c.starts_with('X'))
        {
            continue;
        }
        let (t, frame) =
            header.data_row(&row, n, &labels, time_s.last().copied(), origin, convention)?;
        time_s.push(t);
        frames.push(frame);
        if frames.len() > header.num_frames {
            return Err(err(
                n,
                "NumFrames",
                format!(
                    "more data rows than the {} frames the header (line {}) says",
                    header.num_frames, header.line
                ),
            ));
        }
    }
    if frames.len() != header.num_frames {
        return Err(err(
            last_line,
            "NumFrames",
            format!(
                "header (line {}) says {} frames but the file has {} data rows: truncated?",
                header.line,
                header.num_frames,
                frames.len()
            ),
        ));
    }
    Ok(MarkerData {
        rate_hz: header.rate_hz,
        time_s,
        labels,
        frames,
    })
}

/// The error for a file whose first line (`line`) is not a TRC header's.
fn not_trc(origin: &str, line: usize) -> ReadError {
    ReadError::line(
        origin,
        line,
        "PathFileType",
        "not a TRC file: the first line does not start with `PathFileType`",
    )
}

/// The header values a TRC file's data rows are read by.
struct Header {
    /// The line the values are on (1-based), for messages.
    line: usize,
    rate_hz: f64,
    num_frames: usize,
    num_markers: usize,
    /// Metres per file unit.
    scale: f64,
}

impl Header {
    /// Reads the header's key line and value line (each with its 1-based line number).
    fn parse(
        (n2, keys_line): (usize, &str),
        (n3, values_line): (usize, &str),
        origin: &str,
    ) -> Result<Header, ReadError> {
        let err = |line: usize, field: &str, msg: String| ReadError::line(origin, line, field, msg);
        let keys = cells(keys_line);
        let values = cells(values_line);
        let value_of = |key: &str| -> Result<&str, ReadError> {
            let i = keys
                .iter()
                .position(|k| k.eq_ignore_ascii_case(key))
                .ok_or_else(|| err(n2, key, format!("header key `{key}` is missing")))?;
            values
                .get(i)
                .copied()
                .filter(|v| !v.is_empty())
                .ok_or_else(|| err(n3, key, format!("no value under header key `{key}`")))
        };
        let rate_hz: f64 = value_of("DataRate")?
            .parse()
            .ok()
            .filter(|r: &f64| r.is_finite() && *r > 0.0)
            .ok_or_else(|| err(n3, "DataRate", "not a positive number".into()))?;
        let count = |key: &str| -> Result<usize, ReadError> {
            value_of(key)?
                .parse()
                .map_err(|_| err(n3, key, "not a non-negative whole number".into()))
        };
        let num_frames = count("NumFrames")?;
        let num_markers = count("NumMarkers")?;
        let units = value_of("Units")?;
        let scale = metres_per_unit(units).ok_or_else(|| {
            err(
                n3,
                "Units",
                format!("unknown units `{units}` (expected mm, cm or m)"),
            )
        })?;
        Ok(Header {
            line: n3,
            rate_hz,
            num_frames,
            num_markers,
            scale,
        })
    }

    /// One data row (line `n`): its time, after `previous`, and each marker in genu's lab
    /// frame, NaN where missing.
    fn data_row(
        &self,
        row: &[&str],
        n: usize,
        labels: &[String],
        previous: Option<f64>,
        origin: &str,
        convention: LabConvention,
    ) -> Result<(f64, Vec<[f64; 3]>), ReadError> {
        let err = |field: &str, msg: String| ReadError::line(origin, n, field, msg);
        let (num_markers, width) = (self.num_markers, 2 + 3 * self.num_markers);
        if row.len() < width || row[width..].iter().any(|c| !c.is_empty()) {
            return Err(err(
                "data row",
                format!(
                    "{} cells, expected {width} (Frame#, Time and X Y Z for {num_markers} markers)",
                    row.len()
                ),
            ));
        }
        let t: f64 = row[1]
            .parse()
            .ok()
            .filter(|t: &f64| t.is_finite())
            .ok_or_else(|| err("Time", format!("`{}` is not a finite number", row[1])))?;
        if let Some(prev) = previous
            && t <= prev
        {
            return Err(err(
                "Time",
                format!("time {t} s does not increase (previous {prev} s)"),
            ));
        }
        let mut frame = Vec::with_capacity(num_markers);
        for (m, label) in labels.iter().enumerate() {
            let xyz = &row[2 + 3 * m..5 + 3 * m];
            frame.push(marker(xyz, self.scale, convention, |msg| err(label, msg))?);
        }
        Ok((t, frame))
    }
}

/// One marker's X, Y and Z cells in genu's lab frame, NaN when missing; `err` makes the
/// error for a message.
fn marker(
    xyz: &[&str],
    scale: f64,
    convention: LabConvention,
    err: impl Fn(String) -> ReadError,
) -> Result<[f64; 3], ReadError> {
    let mut p = [f64::NAN; 3];
    for (k, cell) in xyz.iter().enumerate() {
        if !cell.is_empty() {
            p[k] = cell
                .parse()
                .map_err(|_| err(format!("`{cell}` is not a number ({})", ["X", "Y", "Z"][k])))?;
        }
    }
    let missing = p.iter().filter(|v| !v.is_finite()).count();
    match missing {
        // An all-zero triple is how Vicon's and Motion Analysis's TRC exports (and
        // others) write a gap: a marker exactly at the lab origin is not a sample.
        0 if p == [0.0; 3] => Ok([f64::NAN; 3]),
        0 => Ok(convention.to_lab(p.map(|v| v * scale))),
        3 => Ok([f64::NAN; 3]),
        _ => Err(err(
            "only some of X, Y, Z are present (a missing marker leaves all three blank)".into(),
        )),
    }
}

/// The marker names of the name line (`n4`): each name is followed by two empty cells (its
/// Y and Z columns), and there are as many as the header says.
fn marker_labels(
    (n4, names_line): (usize, &str),
    num_markers: usize,
    origin: &str,
) -> Result<Vec<String>, ReadError> {
    let err = |field: &str, msg: String| ReadError::line(origin, n4, field, msg);
    // Capacities come from the data, never from header counts a corrupt file can inflate.
    let mut labels = Vec::new();
    for (i, c) in cells(names_line).iter().enumerate().skip(2) {
        if c.is_empty() {
            continue;
        }
        if (i - 2) % 3 != 0 {
            return Err(err(
                c,
                format!(
                    "marker name in cell {} is not aligned to an X column",
                    i + 1
                ),
            ));
        }
        labels.push((*c).to_owned());
    }
    if labels.len() != num_markers {
        return Err(err(
            "NumMarkers",
            format!(
                "header says {num_markers} markers but the name line has {}",
                labels.len()
            ),
        ));
    }
    Ok(labels)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    const SMALL: &str = "PathFileType\t4\t(X/Y/Z)\tx.trc\r\n\
DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\r\n\
100\t100\t2\t2\tmm\r\n\
Frame#\tTime\tA\t\t\tB\t\t\r\n\
\t\tX1\tY1\tZ1\tX2\tY2\tZ2\r\n\
\r\n\
1\t0.00\t1000\t2000\t3000\t\t\t\r\n\
2\t0.01\t1\t2\t3\t4\t5\t6\r\n";

    #[test]
    fn parses_units_blanks_and_crlf() {
        let m = parse_trc(SMALL, "x.trc", LabConvention::YUpOpenSim).unwrap();
        assert_eq!(m.labels, ["A", "B"]);
        assert_eq!(m.rate_hz, 100.0);
        assert_eq!(m.frames[0][0], [1.0, -3.0, 2.0]);
        assert!(m.frames[0][1].iter().all(|v| v.is_nan()));
        assert_eq!(m.frames[1][1], [0.004, -0.006, 0.005]);
        assert_eq!(m.time_s, [0.0, 0.01]);
    }

    #[test]
    fn counts_are_checked() {
        let e = parse_trc(
            &SMALL.replace("\t2\t2\tmm", "\t3\t2\tmm"),
            "x.trc",
            LabConvention::ZUp,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("x.trc:") && e.contains("NumFrames"), "{e}");
        let e = parse_trc(
            &SMALL.replace("\t2\t2\tmm", "\t2\t3\tmm"),
            "x.trc",
            LabConvention::ZUp,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("x.trc:4:") && e.contains("NumMarkers"), "{e}");
        let e = parse_trc(&SMALL.replace("\t3000", "\t"), "x.trc", LabConvention::ZUp)
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.trc:7: A:"), "{e}");
    }

    /// Fuzz find: a NumMarkers of 3333333333333333332 used to size an allocation (capacity
    /// overflow panic). It must be a plain count mismatch.
    #[test]
    fn regression_huge_num_markers_does_not_allocate() {
        let text = "PathFileType\t4\t(X/Y/Z)\tx.\nDataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\r\n\
                    100\t100\t0\t3333333333333333332\tmm\r\nF#\tTe\tA\t\t\tB\t\t\r\n";
        let e = parse_trc(text, "x.trc", LabConvention::ZUp)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("x.trc:4: NumMarkers:"), "{e}");
        let text = text.replace("\t0\t3333333333333333332", "\t99999999999999\t2");
        let e = parse_trc(&text, "x.trc", LabConvention::ZUp)
            .unwrap_err()
            .to_string();
        assert!(e.contains("NumFrames"), "{e}");
    }
}
