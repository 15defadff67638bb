//! The session report (`genu report`): a recording's steps.csv (and optionally its
//! frames.csv) read back into typed rows, the session scored with the same
//! [`FeedbackState`] the live screens use, and one PNG a therapist can file.
//!
//! Functional core: parsing takes text, [`summarise`] and [`stance_curves`] take rows, and
//! [`render_png`] returns the PNG's bytes. Only [`read_steps`] and [`read_frames`] touch the
//! file system, and the verb writes the PNG.
//!
//! The picture: per leg, the metric of every step against its step number, with the baseline
//! band (mean ± SD), the target line and the retraining phase shaded; with frames, the
//! stance-averaged medial force (0–100 % stance) of the baseline steps against the last
//! [`RETRAINED_STEPS`] scored steps, each with its envelope band; under them, the summary.
//!
//! In files by job: [`read_back`] (steps.csv and frames.csv into typed rows), [`scoring`] (the
//! session scored, and the stance curves) and [`drawing`] (the PNG). This file holds the error
//! they share and names what the verb uses.

pub mod drawing;
pub mod read_back;
pub mod scoring;

pub use crate::feedback::stance::{STANCE_POINTS, StanceCurve};
/// Smallest and largest PNG the report draws, px (every genu PNG's range).
pub use crate::offline::png_canvas::{MAX_SIZE_PX, MIN_SIZE_PX};
pub use drawing::{parse_size, render_png};
pub use read_back::{FrameRow, StepRow, parse_frames, parse_steps, read_frames, read_steps};
pub use scoring::{
    LegCurves, LegSummary, RETRAINED_STEPS, ReportSettings, ScoredStep, SessionSummary,
    stance_curves, summarise, summary_lines,
};

use crate::formats::csv::CsvError;

/// Why a report could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The CSV itself is malformed: the file, line and column are named.
    #[error(transparent)]
    Csv(#[from] CsvError),
    /// A size outside [`MIN_SIZE_PX`]…[`MAX_SIZE_PX`].
    #[error(
        "size {width}x{height} px is outside {}x{}…{}x{}",
        MIN_SIZE_PX.0,
        MIN_SIZE_PX.1,
        MAX_SIZE_PX.0,
        MAX_SIZE_PX.1
    )]
    Size {
        /// Asked width, px.
        width: u32,
        /// Asked height, px.
        height: u32,
    },
    /// Drawing failed (a font or backend error).
    #[error("drawing the report: {0}")]
    Draw(String),
    /// The PNG encoder failed.
    #[error("encoding the PNG: {0}")]
    Png(String),
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::feedback::scoring::{Exclusion, FeedbackState, Metric};
    use crate::formats::csv::{FRAME_COLUMNS, STEP_COLUMNS};
    use genu_schemas::flags;
    use genu_schemas::{Leg, StepEvent};

    /// A session: per leg, 4 baseline steps at 1000 N, then 6 steps at 850 N (on a −10 %
    /// target) and one short step, and the right leg's 3 last steps at 980 N (off target).
    fn steps_csv() -> String {
        let mut text = format!("# genu: steps\n# body_weight_n: 735.0\n{STEP_COLUMNS}\n");
        let mut t = 0.0;
        for (k, (peak, quality)) in [1000.0, 1010.0, 990.0, 1000.0]
            .map(|p| (p, 0))
            .into_iter()
            .chain([(850.0, 0); 6])
            .chain([(700.0, flags::STEP_SHORT)])
            .enumerate()
        {
            for leg in ["right", "left"] {
                let peak = if leg == "right" && k >= 8 && quality == 0 {
                    980.0
                } else {
                    peak
                };
                text.push_str(&format!(
                    "{leg},{k},{t:.6},{:.6},{peak:.3},0,{:.3},0,40.0,20.0,300.0,{:.3},{quality},735.00,{:.4},0,0\n",
                    t + 0.6,
                    0.9 * peak,
                    2.0 * peak,
                    peak / 735.0
                ));
                t += 0.55;
            }
        }
        text
    }

    fn settings() -> ReportSettings {
        ReportSettings {
            metric: Metric::FirstPeak,
            baseline_steps: 4,
            target_change_pct: -10.0,
            baseline: None,
        }
    }

    #[test]
    fn steps_csv_reads_into_typed_rows_and_scores_like_the_live_feedback() {
        let rows = parse_steps(&steps_csv(), "s.csv").unwrap();
        assert_eq!(rows.len(), 22);
        assert_eq!(rows[1].leg, Leg::Left);
        assert_eq!(rows[1].peak1_total_n, 2000.0);
        assert_eq!(rows[20].quality, flags::STEP_SHORT);

        let s = summarise(&rows, &settings());
        assert_eq!(s.steps(), 22);
        let right = &s.legs[Leg::Right.index()];
        let left = &s.legs[Leg::Left.index()];
        assert_eq!(right.baseline.unwrap().mean, 1000.0);
        assert_eq!(right.first_retraining_step, Some(4));
        // Right: 4 of 6 scored steps at −15 % (on target), 2 at −2 % (off).
        assert_eq!((right.scored, right.on_target), (6, 4));
        let expected = (4.0 * -15.0 + 2.0 * -2.0) / 6.0;
        assert!((right.mean_change_pct.unwrap() - expected).abs() < 1e-9);
        assert_eq!((left.scored, left.on_target), (6, 6));
        assert!((left.success_pct().unwrap() - 100.0).abs() < 1e-9);
        assert_eq!(s.excluded[1], (Exclusion::Short, 2));
        assert_eq!(s.success_last[0], (4, 6));

        let text = summary_lines(&s).join("\n");
        assert!(text.contains("22 steps"), "{text}");
        assert!(text.contains("mean change -15.0 %"), "{text}");
        assert!(text.contains("short 2"), "{text}");
    }

    #[test]
    fn a_subject_files_baseline_scores_every_step() {
        let rows = parse_steps(&steps_csv(), "s.csv").unwrap();
        let mut captured = FeedbackState::new(Metric::FirstPeak, 1, -10.0);
        captured.on_step(&StepEvent {
            leg: 0,
            peak1_medial_n: 2000.0,
            ..Default::default()
        });
        let s = summarise(
            &rows,
            &ReportSettings {
                baseline: Some(*captured.baseline()),
                ..settings()
            },
        );
        let right = &s.legs[Leg::Right.index()];
        assert!(right.baseline_from_subject);
        assert_eq!(right.baseline.unwrap().mean, 2000.0);
        assert_eq!(right.first_retraining_step, Some(0));
        assert_eq!(right.scored, 10);
        // The left leg had none in the file and captured its own.
        assert!(!s.legs[Leg::Left.index()].baseline_from_subject);
        assert_eq!(s.legs[Leg::Left.index()].scored, 6);
    }

    #[test]
    fn errors_name_the_file_line_and_column() {
        let mut text = steps_csv();
        text.push_str("left,99,1.0,2.0,abc,0,1,0,1,1,1,1,0,700,0,0,0\n");
        let e = parse_steps(&text, "s.csv").unwrap_err().to_string();
        assert!(
            e.starts_with("s.csv:26: column 5 (`peak1_medial_n`)"),
            "{e}"
        );

        let e = parse_steps("# only a header line\n", "e.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("e.csv: no column header"), "{e}");

        let e = parse_steps("leg,step\nright,1\n", "m.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("m.csv:1: no column `t_heel_strike_s`"), "{e}");

        let e = parse_steps(&format!("{STEP_COLUMNS}\nright,1\n"), "f.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("f.csv:2: 2 fields, the header has 17"), "{e}");

        let bad_leg = format!("{STEP_COLUMNS}\nmiddle,1,0,1,1,0,1,0,1,1,1,1,0,700,0,0,0\n");
        let e = parse_steps(&bad_leg, "l.csv").unwrap_err().to_string();
        assert!(e.contains("l.csv:2: column 1 (`leg`)"), "{e}");

        let nan = format!("{STEP_COLUMNS}\nright,1,0,1,NaN,0,1,0,1,1,1,1,0,700,0,0,0\n");
        let e = parse_steps(&nan, "n.csv").unwrap_err().to_string();
        assert!(e.contains("not a finite number"), "{e}");
    }

    /// frames.csv for the steps of [`steps_csv`]: 11 stance frames per step, a half-sine of
    /// the step's peak (baseline 1000 N, retrained 850 N on the left leg).
    fn frames_csv(rows: &[StepRow]) -> String {
        let mut text = format!("# genu: frames\n{FRAME_COLUMNS}\n");
        for r in rows {
            for k in 0..=10 {
                let w = k as f64 / 10.0;
                let t = r.t_heel_strike_s + w * (r.t_toe_off_s - r.t_heel_strike_s);
                let m = r.peak1_medial_n * (std::f64::consts::PI * w).sin();
                text.push_str(&format!(
                    "{t:.6},{},1,{m:.3},0,0,0,0,0,{:.3},{:.3},0,0,0,0,0\n",
                    r.leg.name(),
                    0.9 * m,
                    1.1 * m
                ));
            }
        }
        text
    }

    #[test]
    fn stance_curves_average_the_baseline_and_the_last_retrained_steps() {
        let rows = parse_steps(&steps_csv(), "s.csv").unwrap();
        let frames = parse_frames(&frames_csv(&rows), "f.csv").unwrap();
        assert_eq!(frames.len(), 22 * 11);
        let s = summarise(&rows, &settings());
        let c = stance_curves(&s, &frames);
        let left = &c[Leg::Left.index()];
        let base = left.baseline.as_ref().unwrap();
        let retrained = left.retrained.as_ref().unwrap();
        assert_eq!((base.steps, retrained.steps), (4, 6));
        assert_eq!(base.medial_n.len(), STANCE_POINTS);
        // Mid-stance is the half-sine's peak: the steps' mean peak.
        assert!(
            (base.medial_n[50] - 1000.0).abs() < 0.01,
            "{}",
            base.medial_n[50]
        );
        assert!((retrained.medial_n[50] - 850.0).abs() < 0.01);
        assert!((retrained.envelope_max_n[50] - 935.0).abs() < 0.01);
        assert!(base.medial_n[0].abs() < 1e-6);
    }

    #[test]
    fn sizes_parse_and_stay_within_bounds() {
        assert_eq!(parse_size("1600x1200"), Ok((1600, 1200)));
        assert!(parse_size("1600").is_err());
        assert!(parse_size("10x10").unwrap_err().contains("outside"));
        assert!(parse_size("axb").is_err());
    }

    /// Width and height from the PNG's IHDR chunk (bytes 16–23, big-endian).
    fn png_size(png: &[u8]) -> (u32, u32) {
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        assert_eq!(&png[12..16], b"IHDR");
        let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
        (be(&png[16..20]), be(&png[20..24]))
    }

    #[test]
    fn the_report_is_a_png_of_the_asked_size_with_something_drawn() {
        let rows = parse_steps(&steps_csv(), "s.csv").unwrap();
        let frames = parse_frames(&frames_csv(&rows), "f.csv").unwrap();
        let s = summarise(&rows, &settings());
        let c = stance_curves(&s, &frames);
        let png = render_png(&s, Some(&c), (900, 700)).unwrap();
        assert_eq!(png_size(&png), (900, 700));
        let plain = render_png(&s, None, (640, 480)).unwrap();
        assert_eq!(png_size(&plain), (640, 480));
        // A blank white 640×480 RGB image deflates to well under 2 kB; the drawn one cannot.
        assert!(plain.len() > 10_000, "{} bytes", plain.len());
        assert!(render_png(&s, None, (100, 100)).is_err());
    }
}
