//! `genu validate`: a reference made from genu's own output, moved by a known lag and offset,
//! is recovered exactly (library and binary); a bad reference is named; and, where the Knee
//! Grand Challenge files are beside the repository, the in-vivo figures of docs/validation.md.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

use genu_client::offline::analysis::Analysis;
use genu_client::offline::analyze;
use genu_client::offline::recording::Recording;
use genu_client::offline::validation::{
    self, Compartment, Estimator, LegCurves, ReferenceSample, ValidationSettings, metrics,
};
use genu_daemon::config::Config;
use genu_schemas::Leg;

/// Frames by which the synthetic reference trails genu (20 ms at subject01's 600 Hz plates).
const LAG_FRAMES: usize = 12;
/// The synthetic reference's offsets from genu's medial and lateral force, N.
const MEDIAL_OFFSET_N: f64 = 80.0;
const LATERAL_OFFSET_N: f64 = -30.0;

fn subject01() -> (PathBuf, Analysis) {
    let manifest = common::data("opensim-subject01/trial.toml");
    let recording = Recording::load(&manifest).unwrap();
    let mut cfg = Config::default();
    recording.manifest.apply_to(&mut cfg);
    (manifest, analyze::analyze(&cfg, &recording).unwrap())
}

/// genu's right-leg primary forces `LAG_FRAMES` frame periods later and offset, sampled
/// every 10 ms (as a reference is, not at genu's frames) over the right leg's complete step.
/// Returns the samples and the lag, s.
fn synthetic_reference(a: &Analysis) -> (Vec<ReferenceSample>, f64) {
    let step = a.steps.iter().find(|s| s.leg == 0).unwrap();
    let (hs, to) = (a.time_s(step.t_heel_strike_ns), a.time_s(step.t_toe_off_ns));
    let curves = LegCurves::of(a, Leg::Right);
    let lag_s = LAG_FRAMES as f64 * curves.period_s();
    let medial = curves.series(|l| l.medial_n);
    let lateral = curves.series(|l| l.lateral_n);
    let samples = (0..)
        .map(|k| hs - 0.02 + 0.01 * k as f64)
        .take_while(|t| *t <= to + 0.02)
        .map(|t_s| {
            let earlier = |v: &[f64]| metrics::interpolate(&curves.t_s, v, t_s - lag_s);
            let medial_n = earlier(&medial) + MEDIAL_OFFSET_N;
            let lateral_n = earlier(&lateral) + LATERAL_OFFSET_N;
            ReferenceSample {
                t_s,
                medial_n,
                lateral_n,
                total_n: medial_n + lateral_n,
            }
        })
        .collect();
    (samples, lag_s)
}

#[test]
fn a_reference_with_a_known_lag_and_offset_is_recovered_exactly() {
    let (_, a) = subject01();
    let (reference, lag_s) = synthetic_reference(&a);
    let settings = ValidationSettings {
        leg: Leg::Right,
        lag_search_s: 0.05,
    };
    let v = validation::validate(&a, &reference, &settings).unwrap();
    assert_eq!(v.steps.len(), 1, "{:?}", v.steps);
    let (estimator, agreements) = &v.estimators[0];
    assert_eq!(*estimator, Estimator::PointContact);
    let offsets = [
        MEDIAL_OFFSET_N,
        LATERAL_OFFSET_N,
        MEDIAL_OFFSET_N + LATERAL_OFFSET_N,
    ];
    for ((compartment, a), offset) in Compartment::ALL.iter().zip(agreements).zip(offsets) {
        let name = compartment.name();
        assert!(
            (a.best_lag_s - lag_s).abs() < 1e-12,
            "{name}: lag {} s",
            a.best_lag_s
        );
        let b = &a.at_best_lag;
        assert!(
            (b.bias_n + offset).abs() < 1e-9,
            "{name}: bias {}",
            b.bias_n
        );
        assert!(b.centred_rms_n < 1e-9, "{name}: {}", b.centred_rms_n);
        assert!((b.rms_n - offset.abs()).abs() < 1e-9, "{name}: {}", b.rms_n);
        assert!(b.r.unwrap() > 1.0 - 1e-9, "{name}: r {:?}", b.r);
        // Unlagged, the same curves agree less.
        assert!(a.rms_n > b.rms_n, "{name}");
    }
    // The reference medial force sits 80 N above genu's: inside the envelope only where the
    // envelope is wider than that.
    assert!((0.0..1.0).contains(&v.envelope_inside_share));
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("genu-validate-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn genu(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_genu"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn the_binary_reads_named_columns_and_reports_the_lag_as_json_and_a_plot() {
    let (manifest, a) = subject01();
    let (reference, lag_s) = synthetic_reference(&a);
    let dir = scratch("cli");
    let csv = dir.join("ref.csv");
    let mut text = "# a reference\nt,med,lat\n".to_string();
    for s in &reference {
        // Every digit, so the file holds the samples exactly.
        text.push_str(&format!("{:?},{:?},{:?}\n", s.t_s, s.medial_n, s.lateral_n));
    }
    std::fs::write(&csv, text).unwrap();
    let png = dir.join("v.png");
    let (m, c, p) = (
        manifest.to_str().unwrap(),
        csv.to_str().unwrap(),
        png.to_str().unwrap(),
    );
    let columns = [
        "--time-column",
        "t",
        "--medial-column",
        "med",
        "--lateral-column",
        "lat",
    ];
    let mut args = vec!["validate", m, "--reference", c, "--json", "--plot", p];
    args.extend(columns);
    args.extend(["--total-column", "-", "--leg", "right"]);
    let out = genu(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["format"], "genu-validation/1");
    assert_eq!(json["leg"], "right");
    let medial = &json["estimators"][0]["compartments"][0];
    assert_eq!(medial["compartment"], "medial");
    let lag_ms = medial["best_lag_ms"].as_f64().unwrap();
    assert!((lag_ms - lag_s * 1e3).abs() < 1e-9, "{lag_ms}");
    let bias = medial["at_best_lag"]["bias_n"].as_f64().unwrap();
    assert!((bias + MEDIAL_OFFSET_N).abs() < 1e-9, "{bias}");
    assert_eq!(&std::fs::read(&png).unwrap()[..4], b"\x89PNG");

    // A column the file lacks is named, with the columns it has.
    let mut args = vec!["validate", m, "--reference", c, "--leg", "right"];
    args.extend(["--time-column", "t", "--medial-column", "medial"]);
    let out = genu(&args);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no column `medial`") && err.contains("it has: t, med, lat"),
        "{err}"
    );
}

/// The Grand Challenge files, where the project's shared data lies beside the repository.
fn in_vivo_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/in-vivo-PS");
    dir.join("PS_static.trc").exists().then_some(dir)
}

/// The left leg of `manifest` (in data/in-vivo-PS/) validated against `trial`'s in-vivo
/// forces, every row printed.
fn validate_in_vivo(dir: &Path, manifest: &str, trial: &str) -> validation::Validation {
    validate_in_vivo_with(Config::default(), dir, manifest, trial)
}

/// [`validate_in_vivo`] with `cfg` under the manifest's settings.
fn validate_in_vivo_with(
    mut cfg: Config,
    dir: &Path,
    manifest: &str,
    trial: &str,
) -> validation::Validation {
    let path = common::data(&format!("in-vivo-PS/{manifest}.toml"));
    let recording = Recording::load_from(&path, Some(dir)).unwrap();
    recording.manifest.apply_to(&mut cfg);
    let a = analyze::analyze(&cfg, &recording).unwrap();
    let csv = dir.join(format!("PS_ngait_og_{trial}_invivo.csv"));
    let reference =
        validation::read_reference(&csv, &validation::ReferenceColumns::default()).unwrap();
    let settings = ValidationSettings {
        leg: Leg::Left,
        lag_search_s: 0.05,
    };
    let v = validation::validate(&a, &reference, &settings).unwrap();
    for (e, agreements) in &v.estimators {
        for (c, a) in Compartment::ALL.iter().zip(agreements) {
            let p = &a.peaks[0];
            eprintln!(
                "{manifest} {:<22} {:<7} RMS {:>4.0} N  r {:>5.2}  bias {:>+5.0} N  peaks {:+.0} % / {:+.0} %  lag {:+.1} ms (RMS {:.0} N)",
                e.name(),
                c.name(),
                a.rms_n,
                a.r.unwrap_or(f64::NAN),
                a.bias_n,
                p.first.error_pct,
                p.second.error_pct,
                a.best_lag_s * 1e3,
                a.at_best_lag.rms_n,
            );
        }
    }
    eprintln!(
        "{manifest} envelope holds the reference over {:.0} % of stance",
        100.0 * v.envelope_inside_share
    );
    v
}

#[test]
fn the_in_vivo_trials_validate() {
    let Some(dir) = in_vivo_dir() else {
        // Straight to stderr, past the test harness's capture, so `cargo test` shows it.
        let _ = writeln!(
            std::io::stderr(),
            "the_in_vivo_trials_validate: not run: the Grand Challenge files \
             (data/in-vivo-PS/README.md) are not beside this checkout"
        );
        return;
    };
    for trial in ["ss1", "ss3"] {
        let plain = validate_in_vivo(&dir, trial, trial);
        // One left stance, foot strike to foot off: 65 of the cycle's 101 samples.
        assert_eq!(plain.steps.len(), 1, "{trial}");
        assert!(
            (60..=70).contains(&plain.stance_samples),
            "{trial}: {}",
            plain.stance_samples
        );
        // The medial curve's shape follows the implant's (docs/validation.md has the figures).
        let medial = &plain.estimators[0].1[0];
        assert!(medial.r.unwrap() > 0.7, "{trial}: {:?}", medial.r);
        // The EMG-informed solve lowers the primary's total error (docs/validation.md: from
        // 339 / 478 N to 243 / 403 N).
        let informed = validate_in_vivo(&dir, &format!("{trial}-emg"), trial);
        let total = |v: &validation::Validation| v.estimators[0].1[2].rms_n;
        assert!(
            total(&informed) < total(&plain) - 50.0,
            "{trial}: {} vs {}",
            total(&informed),
            total(&plain)
        );
        // data/in-vivo-PS/held-back.toml (the iliotibial band, the knee muscles at 0.6) lowers
        // every compartment's error (docs/validation.md: medial 514 / 675 → 224 / 436 N,
        // lateral 381 / 383 → 369 / 350 N, total 339 / 478 → 217 / 356 N).
        let held_back = Config::from_file(&common::data("in-vivo-PS/held-back.toml")).unwrap();
        let tuned = validate_in_vivo_with(held_back, &dir, trial, trial);
        let rms = |v: &validation::Validation, c: usize| v.estimators[0].1[c].rms_n;
        assert!(rms(&tuned, 0) < rms(&plain, 0) - 150.0, "{trial} medial");
        assert!(rms(&tuned, 1) < rms(&plain, 1), "{trial} lateral");
        assert!(rms(&tuned, 2) < rms(&plain, 2) - 100.0, "{trial} total");
    }
}
