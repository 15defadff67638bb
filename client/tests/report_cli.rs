//! `genu report` as a user runs it: the binary on a steps.csv and frames.csv written here,
//! a PNG of the asked size out, the summary on stdout, and a bad file named with its line.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;
use std::process::Command;

use genu_client::formats::csv::{FRAME_COLUMNS, STEP_COLUMNS};

/// A fresh directory per test under the system temp dir.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("genu-report-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// 12 steps per leg: 5 baseline steps at 1000 N, then 7 at 800 N (−20 %), stance frames a
/// half-sine of each step's peak.
fn write_session(dir: &std::path::Path) -> (PathBuf, PathBuf) {
    let mut steps = format!("# genu: test\n{STEP_COLUMNS}\n");
    let mut frames = format!("# genu: test\n{FRAME_COLUMNS}\n");
    let mut t = 0.0f64;
    for k in 0..12 {
        for leg in ["right", "left"] {
            let peak = if k < 5 { 1000.0 + k as f64 } else { 800.0 };
            steps.push_str(&format!(
                "{leg},{k},{t:.6},{:.6},{peak:.3},0,{peak:.3},0,30,20,400,{:.3},0,700.00,0,0,0\n",
                t + 0.6,
                2.0 * peak
            ));
            for i in 0..=30 {
                let w = i as f64 / 30.0;
                let m = peak * (std::f64::consts::PI * w).sin();
                frames.push_str(&format!(
                    "{:.6},{leg},1,{m:.3},0,0,0,0,0,{:.3},{:.3},0,0,0,0,0\n",
                    t + 0.6 * w,
                    0.9 * m,
                    1.1 * m
                ));
            }
            t += 0.55;
        }
    }
    let (s, f) = (dir.join("steps.csv"), dir.join("frames.csv"));
    std::fs::write(&s, steps).unwrap();
    std::fs::write(&f, frames).unwrap();
    (s, f)
}

fn png_size(path: &std::path::Path) -> (u32, u32) {
    let png = std::fs::read(path).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "not a PNG");
    assert_eq!(&png[12..16], b"IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&png[16..20]), be(&png[20..24]))
}

#[test]
fn genu_report_writes_a_png_of_the_asked_size_and_prints_the_summary() {
    let dir = scratch("ok");
    let (steps, frames) = write_session(&dir);
    let out = dir.join("report.png");
    let run = Command::new(env!("CARGO_BIN_EXE_genu"))
        .arg("report")
        .arg(&steps)
        .arg("--frames")
        .arg(&frames)
        .args([
            "--baseline-steps",
            "5",
            "--target",
            "-15",
            "--size",
            "1000x750",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert_eq!(png_size(&out), (1000, 750));
    assert!(stdout.contains("24 steps"), "{stdout}");
    // Every retrained step is −20 %, on a −15 % target.
    assert!(stdout.contains("7 scored, 7 on target (100 %"), "{stdout}");
    assert!(stdout.contains("target -15 %"), "{stdout}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn genu_report_names_the_bad_file_and_line() {
    let dir = scratch("bad");
    let steps = dir.join("steps.csv");
    std::fs::write(
        &steps,
        format!(
            "{STEP_COLUMNS}\nright,0,0,0.6,1000,0,1000,0,30,20,400,2000,0,700,0,0,0\nright,1,x\n"
        ),
    )
    .unwrap();
    let out = dir.join("report.png");
    let run = Command::new(env!("CARGO_BIN_EXE_genu"))
        .arg("report")
        .arg(&steps)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success());
    assert!(stderr.contains("steps.csv:3: 3 fields"), "{stderr}");
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&dir);
}
