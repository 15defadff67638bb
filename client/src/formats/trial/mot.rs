//! OpenSim tables (`.mot`, `.sto`): reading any of them into a [`Table`], extracting
//! ground-reaction forces from one ([`grf_from_table`]), and writing a [`Table`] back as an
//! STO that OpenSim and [`parse_table`] both read ([`write_sto`]).
//!
//! **Owns**: the header grammar, column splitting, the GRF column naming conventions, and the
//! STO number format.
//!
//! **Assumes** the layouts OpenSim writes:
//! - OpenSim 3 (`Storage`): a name line, `version=1`, `nRows=`, `nColumns=` (counting `time`),
//!   `inDegrees=yes|no`, optional free text, `endheader`;
//! - OpenSim 4 (`TimeSeriesTable`): optional name line, `inDegrees=`, `DataType=double`,
//!   `version=3`, `OpenSimVersion=4.x`, `endheader`, often without `nRows`/`nColumns`.
//!
//! Then one line of column labels (tab-separated, or whitespace-separated when it has no tab)
//! and rows of numbers separated by any whitespace. `NaN`/`nan`/`inf` cells are values, not
//! errors (OpenSim writes `NaN` for missing data). `nRows`/`nColumns`, when present, must match.
//!
//! GRF tables are taken to be in OpenSim's units: force in N (`*_v*`), point in m (`*_p*`) and
//! torque in N·m (`*_torque_*`), with the force acting on the body.

use std::io::{self, Write};
use std::path::Path;

use super::{ForceData, LabConvention, PlateSeries, ReadError, Table, origin_of};

/// Reads an OpenSim `.mot` or `.sto` file.
pub fn read_table(path: &Path) -> Result<Table, ReadError> {
    let bytes = std::fs::read(path).map_err(|e| ReadError::io(path, e))?;
    parse_table(&String::from_utf8_lossy(&bytes), &origin_of(path))
}

/// Header keys the [`Table`] struct carries itself, so [`Table::header`] leaves them out.
const STRUCTURAL_KEYS: [&str; 4] = ["version", "nRows", "nColumns", "inDegrees"];

/// Parses OpenSim table text. `origin` names the file in error messages.
pub fn parse_table(text: &str, origin: &str) -> Result<Table, ReadError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .split('\n')
        .map(|l| l.strip_suffix('\r').unwrap_or(l))
        .enumerate()
        .map(|(i, l)| (i + 1, l));
    let end_line = text.split('\n').count();
    let err = |line: usize, field: &str, msg: String| ReadError::line(origin, line, field, msg);

    let header = read_header(&mut lines, origin, end_line)?;
    let (label_line, labels) = read_labels(&mut lines, origin, end_line)?;
    if let Some((nc, line)) = header.n_columns
        && nc != labels.len()
    {
        return Err(err(
            line,
            "nColumns",
            format!(
                "header says {nc} columns but line {label_line} has {} labels",
                labels.len()
            ),
        ));
    }

    let mut table = header.table;
    for (n, raw) in lines {
        if raw.trim().is_empty() {
            continue;
        }
        table.rows.push(parse_row(raw, n, &labels, origin)?);
    }
    if let Some((nr, line)) = header.n_rows
        && nr != table.rows.len()
    {
        return Err(err(
            line,
            "nRows",
            format!(
                "header (line {line}) says {nr} rows but the file has {}: truncated or edited?",
                table.rows.len()
            ),
        ));
    }
    table.labels = labels;
    Ok(table)
}

/// What an OpenSim header says: the [`Table`] fields it fills (name line, free entries,
/// `inDegrees`) and the `nRows`/`nColumns` it announces, each with its line number, which the
/// body that follows must match.
struct Header {
    table: Table,
    /// `nRows`: (value, line).
    n_rows: Option<(usize, usize)>,
    /// `nColumns`: (value, line).
    n_columns: Option<(usize, usize)>,
}

impl Header {
    /// Takes in the header line `n`, `key=value` (both trimmed). The structural keys are checked
    /// and kept in their fields; any other key is kept as a [`Table::header`] entry.
    fn entry(&mut self, key: &str, value: &str, n: usize, origin: &str) -> Result<(), ReadError> {
        let err = |msg: String| ReadError::line(origin, n, key, msg);
        let count = |v: &str| {
            v.parse::<usize>()
                .map_err(|_| err(format!("`{v}` is not a non-negative whole number")))
        };
        match key {
            "version" => {
                value
                    .parse::<i64>()
                    .map_err(|_| err(format!("`{value}` is not a whole number")))?;
            }
            "nRows" => self.n_rows = Some((count(value)?, n)),
            "nColumns" => self.n_columns = Some((count(value)?, n)),
            "inDegrees" => {
                self.table.in_degrees = match value.to_ascii_lowercase().as_str() {
                    "yes" | "true" => true,
                    "no" | "false" => false,
                    _ => return Err(err(format!("`{value}` is neither yes nor no"))),
                }
            }
            _ => self.table.header.push((key.to_owned(), value.to_owned())),
        }
        Ok(())
    }
}

/// Reads the header up to and including its `endheader` line. A first line without `=` is the
/// table's name; a later one is free text, kept as an entry with an empty key. A file with no
/// `endheader` is not an OpenSim table (`end_line` is its last line, for the message).
fn read_header<'a>(
    lines: &mut impl Iterator<Item = (usize, &'a str)>,
    origin: &str,
    end_line: usize,
) -> Result<Header, ReadError> {
    let mut header = Header {
        table: Table::default(),
        n_rows: None,
        n_columns: None,
    };
    let mut first = true;
    for (n, raw) in lines {
        let line = raw.trim();
        if line.eq_ignore_ascii_case("endheader") {
            return Ok(header);
        }
        let is_first = std::mem::replace(&mut first, false);
        if line.is_empty() {
            continue;
        }
        match line.split_once('=') {
            Some((key, value)) => header.entry(key.trim(), value.trim(), n, origin)?,
            None if is_first => header.table.name = line.to_owned(),
            None => header.table.header.push((String::new(), line.to_owned())),
        }
    }
    Err(ReadError::line(
        origin,
        end_line,
        "endheader",
        "no `endheader` line: not an OpenSim table",
    ))
}

/// Reads the column labels, the first non-blank line after `endheader`, and returns its line
/// number with them. Every label must be non-empty.
fn read_labels<'a>(
    lines: &mut impl Iterator<Item = (usize, &'a str)>,
    origin: &str,
    end_line: usize,
) -> Result<(usize, Vec<String>), ReadError> {
    let Some((n, raw)) = lines.find(|(_, raw)| !raw.trim().is_empty()) else {
        return Err(ReadError::line(
            origin,
            end_line,
            "column labels",
            "the file ends before the column labels",
        ));
    };
    let labels = split_labels(raw);
    if let Some(i) = labels.iter().position(String::is_empty) {
        return Err(ReadError::line(
            origin,
            n,
            "column labels",
            format!("column {} has an empty label", i + 1),
        ));
    }
    Ok((n, labels))
}

/// Splits the label line on tabs (dropping the empty cells trailing tabs leave), or on any
/// whitespace when it has no tab: OpenSim separates labels with tabs, and a label may hold a
/// space.
fn split_labels(raw: &str) -> Vec<String> {
    if raw.contains('\t') {
        let mut cells: Vec<&str> = raw.split('\t').map(str::trim).collect();
        while cells.last().is_some_and(|c| c.is_empty()) {
            cells.pop();
        }
        cells.into_iter().map(str::to_owned).collect()
    } else {
        raw.split_whitespace().map(str::to_owned).collect()
    }
}

/// Parses the data row on line `n`: one number per column label, separated by any whitespace.
fn parse_row(raw: &str, n: usize, labels: &[String], origin: &str) -> Result<Vec<f64>, ReadError> {
    let err = |field: &str, msg: String| ReadError::line(origin, n, field, msg);
    let mut row = Vec::with_capacity(labels.len());
    for (i, cell) in raw.split_whitespace().enumerate() {
        let Some(label) = labels.get(i) else {
            return Err(err(
                "data row",
                format!(
                    "more than the {} values the column labels announce",
                    labels.len()
                ),
            ));
        };
        row.push(
            cell.parse::<f64>()
                .map_err(|_| err(label, format!("`{cell}` is not a number")))?,
        );
    }
    if row.len() != labels.len() {
        let missing = labels.get(row.len()).map_or("data row", String::as_str);
        return Err(err(
            missing,
            format!(
                "{} values, expected {} (one per column label)",
                row.len(),
                labels.len()
            ),
        ));
    }
    Ok(row)
}

/// Formats a value so that Rust's and OpenSim's parsers read back exactly the same `f64`:
/// the shortest round-trip decimal, in exponent form only where plain form would be long.
fn format_value(v: f64) -> String {
    if v.is_nan() {
        "NaN".to_owned()
    } else if v.is_infinite() {
        if v > 0.0 { "inf" } else { "-inf" }.to_owned()
    } else if v == 0.0 || (1e-5..1e16).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// Writes `table` as an OpenSim STO (`version=1`, `nRows`, `nColumns`, `inDegrees`, the other
/// header entries, `endheader`, tab-separated labels and rows).
///
/// Numbers are written in their shortest exact form, so [`parse_table`] returns the same values
/// bit for bit. An empty [`Table::name`] is written as `genu` (OpenSim 3 needs a name line).
/// Fails with [`io::ErrorKind::InvalidInput`] when the table cannot be represented: a row of the
/// wrong length, or a label, key or text containing a tab, newline or (keys, names) `=`.
pub fn write_sto(out: &mut impl Write, table: &Table) -> io::Result<()> {
    let invalid = |msg: String| io::Error::new(io::ErrorKind::InvalidInput, msg);
    let bad_text = |s: &str| s.contains(['\n', '\r']) || s.trim().eq_ignore_ascii_case("endheader");
    let name = if table.name.trim().is_empty() {
        "genu"
    } else {
        table.name.trim()
    };
    if bad_text(name) || name.contains('=') {
        return Err(invalid(format!(
            "table name `{name}` cannot be written as a name line"
        )));
    }
    // Labels are written tab-separated and read back split on tabs, or on any whitespace when
    // the line has no tab (one column): so no whitespace but plain spaces, and none at all in
    // a lone label.
    for l in &table.labels {
        let bad_space = l
            .chars()
            .any(|c| c.is_whitespace() && (c != ' ' || table.labels.len() == 1));
        if l.is_empty() || bad_space || l.trim() != l {
            return Err(invalid(format!("column label `{l}` cannot be written")));
        }
    }
    if let Some((i, r)) = table
        .rows
        .iter()
        .enumerate()
        .find(|(_, r)| r.len() != table.labels.len())
    {
        return Err(invalid(format!(
            "row {} has {} values for {} labels",
            i + 1,
            r.len(),
            table.labels.len()
        )));
    }
    writeln!(out, "{name}")?;
    writeln!(out, "version=1")?;
    writeln!(out, "nRows={}", table.rows.len())?;
    writeln!(out, "nColumns={}", table.labels.len())?;
    writeln!(
        out,
        "inDegrees={}",
        if table.in_degrees { "yes" } else { "no" }
    )?;
    for (k, v) in &table.header {
        if STRUCTURAL_KEYS.contains(&k.as_str()) {
            continue; // Written above from the struct itself.
        }
        if bad_text(k) || bad_text(v) || k.contains('=') || k.trim() != k || v.trim() != v {
            return Err(invalid(format!("header entry `{k}={v}` cannot be written")));
        }
        if k.is_empty() {
            if v.contains('=') || v.is_empty() {
                return Err(invalid(format!(
                    "header text `{v}` would read back as a key"
                )));
            }
            writeln!(out, "{v}")?;
        } else {
            writeln!(out, "{k}={v}")?;
        }
    }
    writeln!(out, "endheader")?;
    writeln!(out, "{}", table.labels.join("\t"))?;
    let mut line = String::new();
    for row in &table.rows {
        line.clear();
        for (i, v) in row.iter().enumerate() {
            if i > 0 {
                line.push('\t');
            }
            line.push_str(&format_value(*v));
        }
        writeln!(out, "{line}")?;
    }
    Ok(())
}

/// What a GRF column holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Quantity {
    /// `*_v[xyz]`: force, N.
    Force,
    /// `*_p[xyz]`: point of application (COP), m.
    Point,
    /// `*_torque_[xyz]` (or `_moment_`): torque at the point, N·m.
    Torque,
}

/// Recognises a GRF column label and returns (plate key, quantity, axis).
///
/// The plate key is the label with its quantity word replaced by `*` and the quantity suffix
/// removed, so that all nine columns of one plate share it whatever the naming style:
/// `1_ground_force_vx` and `1_ground_torque_x` → `1_ground_*`; Moco's `ground_force_r_vx` and
/// `ground_torque_r_x` → `ground_*_r`; `R_force_vx` and `R_torque_x` → `r_*`.
fn classify(label: &str) -> Option<(String, Quantity, usize)> {
    let lower = label.trim().to_ascii_lowercase();
    let axis = match lower.as_bytes().last()? {
        b'x' => 0,
        b'y' => 1,
        b'z' => 2,
        _ => return None,
    };
    let rest = &lower[..lower.len() - 1];
    let (base, quantity) = if let Some(b) = rest.strip_suffix("_v") {
        (b, Quantity::Force)
    } else if let Some(b) = rest.strip_suffix("_p") {
        (b, Quantity::Point)
    } else if let Some(b) = rest.strip_suffix('_') {
        if b.contains("torque") || b.contains("moment") {
            (b, Quantity::Torque)
        } else {
            // `ground_force_x`: a force column written without the `v`.
            (b, Quantity::Force)
        }
    } else {
        return None;
    };
    let words: &[&str] = match quantity {
        Quantity::Force | Quantity::Point => &["force"],
        Quantity::Torque => &["torque", "moment"],
    };
    let (at, word) = words
        .iter()
        .filter_map(|w| base.rfind(w).map(|i| (i, *w)))
        .max_by_key(|(i, _)| *i)?;
    Some((
        format!("{}*{}", &base[..at], &base[at + word.len()..]),
        quantity,
        axis,
    ))
}

/// The label [`classify`] maps to (`key`, `quantity`, `axis`), in the common spelling.
fn expected_label(key: &str, quantity: Quantity, axis: usize) -> String {
    let a = ["x", "y", "z"][axis];
    match quantity {
        Quantity::Force => format!("{}_v{a}", key.replacen('*', "force", 1)),
        Quantity::Point => format!("{}_p{a}", key.replacen('*', "force", 1)),
        Quantity::Torque => format!("{}_{a}", key.replacen('*', "torque", 1)),
    }
}

/// Sort key putting the unprefixed plate first, then `1_`, `2_`, … numerically, then any other
/// prefix (`r_`, `l_`, Moco's sides) in file order.
fn plate_order(key: &str, first_column: usize) -> (u8, u64, usize) {
    let prefix = &key[..key.find('*').unwrap_or(key.len())];
    let prefix = prefix.strip_suffix("ground_").unwrap_or(prefix);
    if prefix.is_empty() {
        (0, 0, first_column)
    } else if let Some(n) = prefix.strip_suffix('_').and_then(|p| p.parse::<u64>().ok()) {
        (1, n, first_column)
    } else {
        (2, 0, first_column)
    }
}

/// Extracts every force plate of an OpenSim GRF table (`P ground_force_v*`, `P ground_force_p*`,
/// `P ground_torque_*` for each prefix P: "", "1_", "2_", … and the other common spellings) and
/// converts it to genu's lab frame.
///
/// The MOT torque is the torque at the point `p`; with `p` the COP its vertical component is
/// the free moment, so [`PlateSeries::free_moment_nm`] is the z of the converted torque.
/// `origin` names the file in error messages. The time column must be finite and strictly
/// increasing; [`ForceData::rate_hz`] is the mean rate over it.
pub fn grf_from_table(
    table: &Table,
    convention: LabConvention,
    origin: &str,
) -> Result<ForceData, ReadError> {
    let time_s = time_column(table, origin)?;
    let span = time_s[time_s.len() - 1] - time_s[0];
    let rate_hz = (time_s.len() - 1) as f64 / span;
    let plates = plate_columns(table, origin)?;
    let mut out = Vec::with_capacity(plates.len());
    for (key, _, cols) in &plates {
        out.push(plate_series(table, key, cols, convention, origin)?);
    }
    Ok(ForceData {
        rate_hz,
        time_s,
        plates: out,
    })
}

/// The `time` column of a GRF table: at least 2 rows, finite and strictly increasing.
fn time_column(table: &Table, origin: &str) -> Result<Vec<f64>, ReadError> {
    let time_col = table
        .labels
        .iter()
        .position(|l| l.eq_ignore_ascii_case("time"))
        .ok_or_else(|| ReadError::table(origin, "column labels", "time", "no `time` column"))?;
    let row_at = |i: usize| {
        let t = table
            .rows
            .get(i)
            .and_then(|r| r.get(time_col))
            .copied()
            .unwrap_or(f64::NAN);
        format!("data row {} (t = {t} s)", i + 1)
    };
    if table.rows.len() < 2 {
        return Err(ReadError::table(
            origin,
            "data rows",
            "time",
            format!("{} rows: a force series needs at least 2", table.rows.len()),
        ));
    }
    let mut time_s = Vec::with_capacity(table.rows.len());
    for (i, row) in table.rows.iter().enumerate() {
        let t = row.get(time_col).copied().unwrap_or(f64::NAN);
        let increasing = time_s.last().is_none_or(|&prev| t > prev);
        if !t.is_finite() || !increasing {
            return Err(ReadError::table(
                origin,
                row_at(i),
                &table.labels[time_col],
                "time is not finite and strictly increasing",
            ));
        }
        time_s.push(t);
    }
    Ok(time_s)
}

/// One plate's columns in a GRF table: its plate key (see [`classify`]), the first column seen
/// for it, and the column index of each of force xyz, point xyz, torque xyz.
type PlateColumns = (String, usize, [Option<usize>; 9]);

/// Groups a GRF table's columns by plate, in plate order ([`plate_order`]). Two columns of the
/// same plate, quantity and axis are an error; a key with neither all three force nor all three
/// point columns is not a plate; a table with no plate at all is an error.
fn plate_columns(table: &Table, origin: &str) -> Result<Vec<PlateColumns>, ReadError> {
    let mut plates: Vec<PlateColumns> = Vec::new();
    for (col, label) in table.labels.iter().enumerate() {
        let Some((key, quantity, axis)) = classify(label) else {
            continue;
        };
        let slot = match quantity {
            Quantity::Force => axis,
            Quantity::Point => 3 + axis,
            Quantity::Torque => 6 + axis,
        };
        let entry = match plates.iter().position(|(k, _, _)| *k == key) {
            Some(i) => &mut plates[i],
            None => {
                plates.push((key, col, [None; 9]));
                let last = plates.len() - 1;
                &mut plates[last]
            }
        };
        if let Some(prev) = entry.2[slot] {
            return Err(ReadError::table(
                origin,
                "column labels",
                label,
                format!("same quantity as column `{}`", table.labels[prev]),
            ));
        }
        entry.2[slot] = Some(col);
    }
    // A lone force- or torque-like column (e.g. `pelvis_force_x`, `hip_moment_y`) is not a
    // plate: keep only keys that have all three force or all three point columns.
    plates.retain(|(_, _, c)| {
        c[0..3].iter().all(Option::is_some) || c[3..6].iter().all(Option::is_some)
    });
    if plates.is_empty() {
        return Err(ReadError::table(
            origin,
            "column labels",
            "ground_force_vx",
            "no ground-reaction columns (`[P]ground_force_v[xyz]`, `…_p[xyz]`, `[P]ground_torque_[xyz]`)",
        ));
    }
    plates.sort_by_key(|(k, first, _)| plate_order(k, *first));
    Ok(plates)
}

/// The series of the plate `key` whose columns are `cols`, converted to genu's lab frame. All
/// nine columns must be there.
fn plate_series(
    table: &Table,
    key: &str,
    cols: &[Option<usize>; 9],
    convention: LabConvention,
    origin: &str,
) -> Result<PlateSeries, ReadError> {
    let missing: Vec<String> = (0..9)
        .filter(|&s| cols[s].is_none())
        .map(|s| {
            let q = [Quantity::Force, Quantity::Point, Quantity::Torque][s / 3];
            expected_label(key, q, s % 3)
        })
        .collect();
    if !missing.is_empty() {
        return Err(ReadError::table(
            origin,
            "column labels",
            missing.join(", "),
            format!(
                "missing for the plate with columns `{}`",
                expected_label(key, Quantity::Force, 0)
            ),
        ));
    }
    let c: Vec<usize> = cols.iter().map(|c| c.unwrap_or(0)).collect();
    let mut series = PlateSeries {
        force_n: Vec::with_capacity(table.rows.len()),
        cop_m: Vec::with_capacity(table.rows.len()),
        free_moment_nm: Vec::with_capacity(table.rows.len()),
    };
    for row in &table.rows {
        let v = |i: usize| row.get(c[i]).copied().unwrap_or(f64::NAN);
        series.force_n.push(convention.to_lab([v(0), v(1), v(2)]));
        series.cop_m.push(convention.to_lab([v(3), v(4), v(5)]));
        series
            .free_moment_nm
            .push(convention.to_lab([v(6), v(7), v(8)])[2]);
    }
    Ok(series)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn classifies_the_common_spellings() {
        let k = classify;
        assert_eq!(
            k("ground_force_vx"),
            Some(("ground_*".into(), Quantity::Force, 0))
        );
        assert_eq!(
            k("1_ground_force_pz"),
            Some(("1_ground_*".into(), Quantity::Point, 2))
        );
        assert_eq!(
            k("1_ground_torque_y"),
            Some(("1_ground_*".into(), Quantity::Torque, 1))
        );
        assert_eq!(
            k("ground_force_r_vy"),
            Some(("ground_*_r".into(), Quantity::Force, 1))
        );
        assert_eq!(
            k("ground_torque_r_y"),
            Some(("ground_*_r".into(), Quantity::Torque, 1))
        );
        assert_eq!(k("R_force_px"), Some(("r_*".into(), Quantity::Point, 0)));
        assert_eq!(k("knee_angle_r_moment"), None);
        assert_eq!(k("pelvis_tx"), None);
        assert_eq!(k("time"), None);
    }

    #[test]
    fn opensim4_sto_without_counts_parses() {
        let text = "inDegrees=no\nDataType=double\nversion=3\nOpenSimVersion=4.1\nendheader\n\
                    time\ta\tb\n0\t1\tNaN\n0.5\t-2e-3\t4\n";
        let t = parse_table(text, "x.sto").unwrap();
        assert_eq!(t.name, "");
        assert_eq!(t.labels, ["time", "a", "b"]);
        assert_eq!(t.rows.len(), 2);
        assert!(t.rows[0][2].is_nan());
        assert_eq!(t.header[0], ("DataType".to_owned(), "double".to_owned()));
        assert_eq!(t.column("a").unwrap(), [1.0, -0.002]);
    }

    #[test]
    fn counts_must_match() {
        let text = "x\nversion=1\nnRows=3\nnColumns=2\nendheader\ntime a\n0 1\n1 2\n";
        let e = parse_table(text, "x.mot").unwrap_err().to_string();
        assert!(e.starts_with("x.mot:") && e.contains("nRows"), "{e}");
        let text = "x\nversion=1\nnRows=2\nnColumns=3\nendheader\ntime a\n0 1\n1 2\n";
        let e = parse_table(text, "x.mot").unwrap_err().to_string();
        assert!(e.starts_with("x.mot:4:") && e.contains("nColumns"), "{e}");
        let text = "x\nendheader\ntime a\n0 1\n1\n";
        let e = parse_table(text, "x.mot").unwrap_err().to_string();
        assert!(e.starts_with("x.mot:5: a:"), "{e}");
    }

    #[test]
    fn missing_grf_columns_are_named() {
        let text = "g\nendheader\ntime\tground_force_vx\tground_force_vy\tground_force_vz\t\
                    ground_force_px\tground_force_py\tground_force_pz\tground_torque_x\tground_torque_y\n\
                    0 1 2 3 4 5 6 7 8\n1 1 2 3 4 5 6 7 8\n";
        let t = parse_table(text, "g.mot").unwrap();
        let e = grf_from_table(&t, LabConvention::ZUp, "g.mot")
            .unwrap_err()
            .to_string();
        assert!(e.contains("g.mot: column labels: ground_torque_z"), "{e}");
    }

    #[test]
    fn values_format_exactly() {
        for v in [
            0.0,
            -0.0,
            1.0 / 3.0,
            1e-7,
            -2.5e300,
            123456.789,
            5e-324,
            f64::MAX,
        ] {
            assert_eq!(
                format_value(v).parse::<f64>().unwrap().to_bits(),
                v.to_bits()
            );
        }
    }

    /// Fuzz find: a lone column label containing a vertical tab was written as is and read
    /// back as two whitespace-separated labels. Such a label is now refused by the writer.
    #[test]
    fn regression_lone_label_with_whitespace_round_trips_or_is_refused() {
        let text = "subje\t!a\nn\nendheader\n\nti\u{b}=lvi\t\t\t\n";
        let t = parse_table(text, "x.mot").unwrap();
        assert_eq!(t.labels, ["ti\u{b}=lvi"]);
        assert!(write_sto(&mut Vec::new(), &t).is_err());
        let two = Table {
            labels: vec!["time".into(), "a b".into()],
            rows: vec![vec![0.0, 1.0]],
            ..Table::default()
        };
        let mut out = Vec::new();
        write_sto(&mut out, &two).unwrap();
        let back = parse_table(std::str::from_utf8(&out).unwrap(), "x.sto").unwrap();
        assert_eq!(back.labels, two.labels);
    }
}
