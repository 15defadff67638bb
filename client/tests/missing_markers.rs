//! Missing markers in every encoding the readers meet, on copies of the bundled recordings:
//! TRC blank cells and an all-zero triple, C3D a negative residual and an all-zero point.
//! Each must read as a missing marker, never as a point at the lab origin, and a cluster
//! left with fewer than three markers must make its segment invalid.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::data;

use std::path::{Path, PathBuf};

use genu_client::formats::trial::{LabConvention, parse_c3d, parse_trc};
use genu_client::offline::recording::Recording;
use genu_schemas::Segment;

/// subject01's walking TRC with marker `label`'s cells rewritten in data rows `rows` (0-based
/// frame numbers) to `cell` (empty for blank).
fn trc_with(label: &str, rows: std::ops::Range<usize>, cell: &str) -> String {
    let text = std::fs::read_to_string(data("opensim-subject01/subject01_walk1.trc")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let names: Vec<&str> = lines[3].split('\t').collect();
    let column = names.iter().position(|n| *n == label).unwrap();
    let mut out = Vec::with_capacity(lines.len());
    let mut frame = 0;
    for (n, line) in lines.into_iter().enumerate() {
        // Five header lines, then (after an optional blank one) `Frame# Time X1 Y1 Z1 …`.
        let is_data = n >= 5
            && line
                .split('\t')
                .next()
                .is_some_and(|c| !c.is_empty() && c.chars().all(|ch| ch.is_ascii_digit()));
        if !is_data {
            out.push(line.to_string());
            continue;
        }
        let mut cells: Vec<String> = line.split('\t').map(str::to_string).collect();
        if rows.contains(&frame) {
            for c in &mut cells[column..column + 3] {
                *c = cell.to_string();
            }
        }
        out.push(cells.join("\t"));
        frame += 1;
    }
    out.join("\n") + "\n"
}

#[test]
fn trc_blank_cells_and_zero_triples_are_missing_markers() {
    for (cell, what) in [("", "blank cells"), ("0.00000", "an all-zero triple")] {
        let text = trc_with("R.ASIS", 10..12, cell);
        let m = parse_trc(&text, "copy.trc", LabConvention::YUpOpenSim).unwrap();
        let i = m.index_of("R.ASIS").unwrap();
        for f in 10..12 {
            assert!(
                m.frames[f][i].iter().all(|v| v.is_nan()),
                "{what}: {:?}",
                m.frames[f][i]
            );
        }
        assert!(m.frames[12][i].iter().all(|v| v.is_finite()), "{what}");
    }
}

/// Byte offset of point `p`'s word `w` (0–2 x y z, 3 the residual) in frame `f` of a
/// float-format, little-endian C3D (walking_1.c3d is both: Vicon on Intel).
fn c3d_point_word(bytes: &[u8], f: usize, p: usize, w: usize) -> usize {
    let word = |i: usize| u16::from_le_bytes([bytes[2 * i], bytes[2 * i + 1]]) as usize;
    let points = word(1);
    let analog_per_frame = word(2);
    let scale = f32::from_le_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]);
    assert!(scale < 0.0, "walking_1.c3d stores floats");
    let data_start = (word(8) - 1) * 512;
    let frame_bytes = (4 * points + analog_per_frame) * 4;
    data_start + f * frame_bytes + (4 * p + w) * 4
}

#[test]
fn c3d_negative_residuals_and_zero_points_are_missing_markers() {
    let original = std::fs::read(data("vicon-walking/walking_1.c3d")).unwrap();
    let mut bytes = original.clone();
    // Marker 0 (RASI): an invalid residual in frame 100, an all-zero point in frame 101.
    let at = c3d_point_word(&bytes, 100, 0, 3);
    bytes[at..at + 4].copy_from_slice(&(-1.0f32).to_le_bytes());
    for w in 0..3 {
        let at = c3d_point_word(&bytes, 101, 0, w);
        bytes[at..at + 4].copy_from_slice(&0.0f32.to_le_bytes());
    }
    let before = parse_c3d(&original, "walking_1.c3d").unwrap();
    let after = parse_c3d(&bytes, "copy.c3d").unwrap();
    for f in [100, 101] {
        assert!(before.markers.frames[f][0].iter().all(|v| v.is_finite()));
        assert!(
            after.markers.frames[f][0].iter().all(|v| v.is_nan()),
            "frame {f}: {:?}",
            after.markers.frames[f][0]
        );
    }
    assert_eq!(after.markers.frames[102][0], before.markers.frames[102][0]);
}

/// subject01's trial in `dir`, its walking TRC replaced by `trc`.
fn trial_copy(dir: &Path, trc: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    for f in [
        "trial.toml",
        "subject01_static.trc",
        "subject01_walk1_grf.mot",
    ] {
        std::fs::copy(data(&format!("opensim-subject01/{f}")), dir.join(f)).unwrap();
    }
    std::fs::write(dir.join("subject01_walk1.trc"), trc).unwrap();
    dir.join("trial.toml")
}

#[test]
fn a_thigh_cluster_down_to_two_markers_makes_the_thigh_invalid_whatever_the_encoding() {
    for (cell, what) in [("", "blank"), ("0.00000", "zero")] {
        let dir = std::env::temp_dir().join(format!("genu-missing-{what}-{}", std::process::id()));
        let manifest = trial_copy(&dir, &trc_with("R.Thigh.Front", 40..50, cell));
        let recording = Recording::load(&manifest).unwrap();
        let poses = recording.poses();
        let thigh = Segment::ThighRight.bit();
        for (f, k) in poses.iter().enumerate() {
            let valid = k.valid_mask & thigh != 0;
            assert_eq!(valid, !(40..50).contains(&f), "{what}, frame {f}");
            // The other segments are untouched.
            assert_ne!(
                k.valid_mask & Segment::ThighLeft.bit(),
                0,
                "{what}, frame {f}"
            );
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
