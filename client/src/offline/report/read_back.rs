//! The report's input: a recording's steps.csv and frames.csv read back into typed rows by
//! the one CSV reader (`crate::formats::csv::CsvTable`), errors naming file, line and column.
//! Only [`read_steps`] and [`read_frames`] touch the file system.

use std::path::Path;

use genu_schemas::{Leg, StepEvent};

use super::ReportError;
use crate::formats::csv::{CsvTable, FRAME_COLUMNS, STEP_COLUMNS};

/// One row of steps.csv.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRow {
    /// The leg.
    pub leg: Leg,
    /// The step's index on its leg.
    pub step: u64,
    /// Heel strike, s on the file's time axis.
    pub t_heel_strike_s: f64,
    /// Toe off, s.
    pub t_toe_off_s: f64,
    /// First peak of medial force, N.
    pub peak1_medial_n: f64,
    /// Second peak of medial force, N.
    pub peak2_medial_n: f64,
    /// Peak knee adduction moment, N·m.
    pub peak_kam_nm: f64,
    /// Peak knee flexion moment, N·m.
    pub peak_kfm_nm: f64,
    /// Medial impulse, N·s.
    pub medial_impulse_ns: f64,
    /// First peak of total force, N.
    pub peak1_total_n: f64,
    /// Quality bits.
    pub quality: u32,
}

impl StepRow {
    /// The step as the feedback logic takes it; times are not needed for scoring.
    pub(crate) fn event(&self) -> StepEvent {
        StepEvent {
            leg: self.leg.index() as u32,
            step_index: self.step,
            peak1_medial_n: self.peak1_medial_n,
            peak2_medial_n: self.peak2_medial_n,
            peak_kam_nm: self.peak_kam_nm,
            peak_kfm_nm: self.peak_kfm_nm,
            medial_impulse_ns: self.medial_impulse_ns,
            peak1_total_n: self.peak1_total_n,
            quality: self.quality,
            ..Default::default()
        }
    }
}

/// The columns of one frames.csv row the report uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameRow {
    /// Time, s on the file's time axis (the same as steps.csv's).
    pub t_s: f64,
    /// The leg.
    pub leg: Leg,
    /// True in stance.
    pub stance: bool,
    /// Medial contact force, N.
    pub medial_n: f64,
    /// Lower end of the medial force's envelope, N.
    pub envelope_min_n: f64,
    /// Upper end of the medial force's envelope, N.
    pub envelope_max_n: f64,
}

/// Parses steps.csv text; `path` names the file in errors. Rows of an `unknown` leg are an
/// error: the recorder never writes them for a step it scored.
pub fn parse_steps(text: &str, path: &str) -> Result<Vec<StepRow>, ReportError> {
    let t = CsvTable::parse(text, path, STEP_COLUMNS)?;
    let leg = t.column("leg", false)?;
    let step = t.column("step", false)?;
    let hs = t.column("t_heel_strike_s", false)?;
    let to = t.column("t_toe_off_s", false)?;
    let p1 = t.column("peak1_medial_n", false)?;
    let p2 = t.column("peak2_medial_n", false)?;
    let kam = t.column("peak_kam_nm", false)?;
    let kfm = t.column("peak_kfm_nm", false)?;
    let imp = t.column("medial_impulse_ns", false)?;
    let p1t = t.column("peak1_total_n", false)?;
    let quality = t.column("quality", false)?;
    t.rows
        .iter()
        .map(|(line, r)| {
            let line = *line;
            Ok(StepRow {
                leg: t.leg(line, r, leg)?,
                step: t.get(line, r, step)?,
                t_heel_strike_s: t.finite(line, r, hs)?,
                t_toe_off_s: t.finite(line, r, to)?,
                peak1_medial_n: t.finite(line, r, p1)?,
                peak2_medial_n: t.finite(line, r, p2)?,
                peak_kam_nm: t.finite(line, r, kam)?,
                peak_kfm_nm: t.finite(line, r, kfm)?,
                medial_impulse_ns: t.finite(line, r, imp)?,
                peak1_total_n: t.finite(line, r, p1t)?,
                quality: t.get(line, r, quality)?,
            })
        })
        .collect()
}

/// Parses frames.csv text (the columns the report uses; others are ignored).
pub fn parse_frames(text: &str, path: &str) -> Result<Vec<FrameRow>, ReportError> {
    let t = CsvTable::parse(text, path, FRAME_COLUMNS)?;
    let ts = t.column("t_s", false)?;
    let leg = t.column("leg", false)?;
    let stance = t.column("stance", false)?;
    let medial = t.column("medial_n", false)?;
    let lo = t.column("envelope_min_n", false)?;
    let hi = t.column("envelope_max_n", false)?;
    t.rows
        .iter()
        .map(|(line, r)| {
            let line = *line;
            Ok(FrameRow {
                t_s: t.finite(line, r, ts)?,
                leg: t.leg(line, r, leg)?,
                stance: t.get::<u8>(line, r, stance)? != 0,
                medial_n: t.finite(line, r, medial)?,
                envelope_min_n: t.finite(line, r, lo)?,
                envelope_max_n: t.finite(line, r, hi)?,
            })
        })
        .collect()
}

fn read_text(path: &Path) -> Result<String, ReportError> {
    std::fs::read_to_string(path).map_err(|source| ReportError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Reads a steps.csv.
pub fn read_steps(path: &Path) -> Result<Vec<StepRow>, ReportError> {
    parse_steps(&read_text(path)?, &path.display().to_string())
}

/// Reads a frames.csv.
pub fn read_frames(path: &Path) -> Result<Vec<FrameRow>, ReportError> {
    parse_frames(&read_text(path)?, &path.display().to_string())
}
