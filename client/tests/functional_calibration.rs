//! Functional calibration (`genu_client::body::joint_centres`: SARA knee axis, SCoRE ankle, the knee
//! centre on the axis where the hip–ankle line crosses it) against the static calibration of
//! the same trial, on both bundled recordings: the knee centre, knee flexion against OpenSim
//! IK (subject01), and each step's KAM and first-peak medial force. Run with `-- --nocapture`
//! for the tables that docs/validation.md quotes.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::data;

use std::path::{Path, PathBuf};

use genu_client::body::calibration::Calibration;
use genu_client::body::joint_centres::CalibrationMode;
use genu_client::body::marker_calibration::{calibrate_functional, read_static_markers};
use genu_client::body::marker_sets::load_marker_set;
use genu_client::formats::trial::Table;
use genu_client::formats::trial::mot::read_table;
use genu_client::offline::analysis::Analysis;
use genu_client::offline::analyze;
use genu_client::offline::recording::Recording;
use genu_daemon::config::Config;
use genu_daemon::mechanics::{LegPoses, Pose, joint_angles};
use genu_schemas::{Leg, Segment, StepEvent};

/// How the second calibration is made.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Variant {
    /// `calibration = "functional"`: no landmark from the static trial.
    Functional,
    /// `calibration = "auto"` with the epicondyle markers taken out of both trials: the knee
    /// by SARA, the ankle from the malleoli (a lab that marks malleoli but not epicondyles).
    AutoWithoutEpicondyles,
}

/// The trial as its manifest has it (static calibration), and the same trial calibrated as
/// `variant` says, with the notes that say how.
fn both(manifest: &str, variant: Variant) -> (Recording, Recording, Vec<String>) {
    let path = data(manifest);
    let rec = Recording::load(&path).unwrap();
    let base = path.parent().unwrap();
    let raw = load_marker_set(&rec.manifest.trial.marker_set, base).unwrap();
    let static_path = rec
        .manifest
        .trial
        .static_trial
        .as_ref()
        .map_or_else(|| base.join(&rec.manifest.trial.markers), |p| base.join(p));
    let mut static_markers =
        read_static_markers(&static_path, rec.manifest.trial.lab.into()).unwrap();
    let mut walking = rec.markers.clone();
    let mode = match variant {
        Variant::Functional => CalibrationMode::Functional,
        Variant::AutoWithoutEpicondyles => {
            let is_epicondyle =
                |l: &str| l.contains("Knee.") || l.ends_with("FCL") || l.ends_with("FCM");
            let static_gone = static_markers.labels.iter().filter(|l| is_epicondyle(l));
            assert_eq!(static_gone.count(), 4, "{:?}", static_markers.labels);
            for m in [&mut static_markers, &mut walking] {
                let gone: Vec<usize> = (0..m.labels.len())
                    .filter(|&i| is_epicondyle(&m.labels[i]))
                    .collect();
                for f in &mut m.frames {
                    for &i in &gone {
                        f[i] = [f64::NAN; 3];
                    }
                }
            }
            CalibrationMode::Auto
        }
    };
    let (calibration, notes) = calibrate_functional(
        &raw,
        mode,
        &walking,
        &base.join(&rec.manifest.trial.markers).display().to_string(),
        &static_markers,
        &static_path.display().to_string(),
        &Leg::BOTH,
    )
    .unwrap();
    let mut other = rec.clone();
    other.calibration = calibration;
    (rec, other, notes)
}

/// One leg's geometric differences between two calibrations, means over the walking frames
/// where both have the leg.
#[derive(Debug, Clone, Copy, Default)]
struct Geometry {
    /// Distance between the knee centres, mm.
    knee_mm: f64,
    /// Its part along the static knee axis, + lateral, mm: what moves KAM.
    knee_lateral_mm: f64,
    /// Angle between the knee axes, deg.
    axis_deg: f64,
    /// Distance between the ankle centres, mm.
    ankle_mm: f64,
}

fn geometry(a: &Calibration, b: &Calibration, rec: &Recording, leg: Leg) -> Geometry {
    let [_, shank, foot] = Segment::of_leg(leg);
    let need = shank.bit() | foot.bit();
    let (mut g, mut n) = (Geometry::default(), 0.0);
    for f in &rec.markers.frames {
        let (ka, kb) = (a.poses(f, 0, 0), b.poses(f, 0, 0));
        if ka.valid_mask & need != need || kb.valid_mask & need != need {
            continue;
        }
        let pose =
            |k: &genu_schemas::KinematicsFrame, s: Segment| Pose::from_wire(&k.segments[s.index()]);
        let (sa, sb) = (pose(&ka, shank), pose(&kb, shank));
        let d = sb.origin_m - sa.origin_m;
        let z = sa.rotation.column(2);
        g.knee_mm += d.norm() * 1e3;
        g.knee_lateral_mm += leg.side_sign() * d.dot(&z) * 1e3;
        g.axis_deg += z
            .dot(&sb.rotation.column(2))
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees();
        g.ankle_mm += (pose(&kb, foot).origin_m - pose(&ka, foot).origin_m).norm() * 1e3;
        n += 1.0;
    }
    assert!(n > 100.0, "{n} frames with both");
    Geometry {
        knee_mm: g.knee_mm / n,
        knee_lateral_mm: g.knee_lateral_mm / n,
        axis_deg: g.axis_deg / n,
        ankle_mm: g.ankle_mm / n,
    }
}

/// Linear interpolation of (xs, ys) at x; xs ascending.
fn interp(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    let i = xs.partition_point(|v| *v < x).clamp(1, xs.len() - 1);
    let (x0, x1) = (xs[i - 1], xs[i]);
    let w = if x1 > x0 {
        ((x - x0) / (x1 - x0)).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ys[i - 1] * (1.0 - w) + ys[i] * w
}

/// Knee flexion RMS (deg) of a recording's poses against OpenSim IK, measured as
/// tests/trials/mod.rs does: genu's flexion interpolated at IK's times.
fn flexion_rms_vs_ik_deg(rec: &Recording, leg: Leg, ik: &Table) -> f64 {
    let [a, b, c] = Segment::of_leg(leg);
    let need = Segment::Pelvis.bit() | a.bit() | b.bit() | c.bit();
    let (mut t, mut flex) = (Vec::new(), Vec::new());
    for k in rec.poses() {
        if k.valid_mask & need != need {
            continue;
        }
        let p = |s: Segment| Pose::from_wire(&k.segments[s.index()]);
        let j = joint_angles(
            leg,
            &LegPoses {
                pelvis: p(Segment::Pelvis),
                thigh: p(a),
                shank: p(b),
                foot: p(c),
            },
        );
        t.push(rec.recording_time_s(k.t_ns));
        flex.push(j.knee_flexion().to_degrees());
    }
    let sfx = if leg == Leg::Right { "r" } else { "l" };
    let ik_t = ik.column("time").unwrap();
    // knee_angle is negative in flexion; IK is in degrees.
    let ik_knee = ik.column(&format!("knee_angle_{sfx}")).unwrap();
    let sq: f64 = ik_t
        .iter()
        .zip(&ik_knee)
        .map(|(x, k)| (interp(&t, &flex, *x) + k).powi(2))
        .sum();
    (sq / ik_t.len() as f64).sqrt()
}

fn analyse(rec: &Recording) -> Analysis {
    let mut cfg = Config::default();
    rec.manifest.apply_to(&mut cfg);
    analyze::analyze(&cfg, rec).unwrap()
}

/// One step under both calibrations (the plates decide the stances, so both find the same).
struct Step {
    leg: Leg,
    body_weight_n: f64,
    kam_nm: [f64; 2],
    kfm_nm: [f64; 2],
    medial_n: [f64; 2],
}

fn steps(a: &Analysis, b: &Analysis) -> Vec<Step> {
    a.steps
        .iter()
        .map(|s: &StepEvent| {
            let o = b
                .steps
                .iter()
                .find(|o| {
                    o.leg == s.leg && o.t_heel_strike_ns.abs_diff(s.t_heel_strike_ns) < 20_000_000
                })
                .expect("every static step has its twin");
            Step {
                leg: if s.leg == Leg::Right as u32 {
                    Leg::Right
                } else {
                    Leg::Left
                },
                body_weight_n: s.body_weight_n,
                kam_nm: [s.peak_kam_nm, o.peak_kam_nm],
                kfm_nm: [s.peak_kfm_nm, o.peak_kfm_nm],
                medial_n: [s.peak1_medial_n, o.peak1_medial_n],
            }
        })
        .collect()
}

fn pct([old, new]: [f64; 2]) -> f64 {
    100.0 * (new - old) / old
}

/// What one trial and variant measured.
struct Measured {
    name: &'static str,
    variant: Variant,
    geometry: [Geometry; 2],
    /// Per leg, [static, other] knee flexion RMS against IK, deg.
    flexion_rms_deg: Option<[[f64; 2]; 2]>,
    steps: Vec<Step>,
}

fn measure(name: &'static str, manifest: &str, ik: Option<&Path>, variant: Variant) -> Measured {
    let (stat, other, notes) = both(manifest, variant);
    for n in &notes {
        eprintln!("{name} ({variant:?}): {n}");
    }
    let geometry = Leg::BOTH.map(|leg| geometry(&stat.calibration, &other.calibration, &stat, leg));
    let flexion_rms_deg = ik.map(|p| {
        let ik = read_table(p).unwrap();
        Leg::BOTH.map(|leg| {
            [
                flexion_rms_vs_ik_deg(&stat, leg, &ik),
                flexion_rms_vs_ik_deg(&other, leg, &ik),
            ]
        })
    });
    Measured {
        name,
        variant,
        geometry,
        flexion_rms_deg,
        steps: steps(&analyse(&stat), &analyse(&other)),
    }
}

fn print(m: &Measured) {
    eprintln!("\n{} — {:?} against static", m.name, m.variant);
    for leg in Leg::BOTH {
        let g = m.geometry[leg.index()];
        eprint!(
            "  {:5}: knee centres {:.1} mm apart ({:+.1} mm medio-lateral, + lateral), knee axes {:.1}°, ankle centres {:.1} mm",
            leg.name(),
            g.knee_mm,
            g.knee_lateral_mm,
            g.axis_deg,
            g.ankle_mm
        );
        match m.flexion_rms_deg {
            Some(r) => {
                let [s, f] = r[leg.index()];
                eprintln!("; knee flexion RMS vs IK {s:.2}° static, {f:.2}° this");
            }
            None => eprintln!(),
        }
    }
    eprintln!(
        "  leg   | peak KAM N·m static → this (Δ)  | peak KFM N·m (Δ)      | first-peak medial N static → this (Δ)"
    );
    for s in &m.steps {
        eprintln!(
            "  {:5} | {:5.1} → {:5.1} ({:+6.1} %)     | {:5.1} → {:5.1}         | {:5.0} → {:5.0} ({:+5.1} %)",
            s.leg.name(),
            s.kam_nm[0],
            s.kam_nm[1],
            pct(s.kam_nm),
            s.kfm_nm[0],
            s.kfm_nm[1],
            s.medial_n[0],
            s.medial_n[1],
            pct(s.medial_n)
        );
    }
    for leg in Leg::BOTH {
        let mine: Vec<&Step> = m.steps.iter().filter(|s| s.leg == leg).collect();
        let n = mine.len() as f64;
        if n > 0.0 {
            eprintln!(
                "  {} mean over {n} steps: KAM {:+.1} %, first-peak medial {:+.1} %",
                leg.name(),
                mine.iter().map(|s| pct(s.kam_nm)).sum::<f64>() / n,
                mine.iter().map(|s| pct(s.medial_n)).sum::<f64>() / n
            );
        }
    }
}

/// The bounds, each from what moving the knee centre and axis can do, not from the numbers.
fn check(m: &Measured) {
    let what = format!("{} {:?}", m.name, m.variant);
    for leg in Leg::BOTH {
        let g = m.geometry[leg.index()];
        // The functional centre lies on the flexion axis the clusters turn about, which soft
        // tissue under the clusters and the epicondyle markers' own placement keep 1–3 cm
        // from the epicondyles' midpoint; medio-laterally the hip–ankle line places it within
        // the leg's alignment (a few mm) plus the ankle centre's error along the axis, halved.
        assert!(g.knee_mm < 30.0, "{what} {leg:?}: knee centres {g:?}");
        assert!(g.knee_lateral_mm.abs() < 20.0, "{what} {leg:?}: {g:?}");
        // A functional knee axis is within 10° of the epicondylar one (the flexion axis and
        // the transepicondylar line differ by a few degrees, skin motion adds some).
        assert!(g.axis_deg < 10.0, "{what} {leg:?}: {g:?}");
    }
    if let Some(r) = m.flexion_rms_deg {
        for leg in Leg::BOTH {
            // The target the static calibration is held to (tests/trials/mod.rs).
            assert!(r[leg.index()][1] <= 5.0, "{what} {leg:?}: {r:?}");
        }
    }
    assert!(!m.steps.is_empty());
    for s in &m.steps {
        let g = m.geometry[s.leg.index()];
        // KAM about a knee centre moved by Δ, in a frame turned by θ: the GRF (≤ 1.3 BW in
        // walking) gains at most |F|·Δ of moment, and the turned x axis picks up at most
        // sin θ of the flexion moment.
        let kam_bound = 1.3 * s.body_weight_n * g.knee_mm * 1e-3
            + s.kfm_nm[0].abs().max(s.kfm_nm[1].abs()) * g.axis_deg.to_radians().sin();
        let d_kam = (s.kam_nm[1] - s.kam_nm[0]).abs();
        assert!(
            d_kam <= kam_bound,
            "{what} {s:?}: ΔKAM {d_kam:.1} > {kam_bound:.1} N·m",
            s = s.kam_nm
        );
        // The medial force moves with KAM through the contact points' 40 mm lever (Winby
        // 2009's split) and with the total force, which follows the knee flexion moment
        // through the quadriceps' ~40 mm patellar lever arm; 5 % more for the muscles' own
        // redistribution.
        let medial_bound =
            (d_kam + (s.kfm_nm[1] - s.kfm_nm[0]).abs()) / 0.040 + 0.05 * s.medial_n[0];
        let d_medial = (s.medial_n[1] - s.medial_n[0]).abs();
        assert!(
            d_medial <= medial_bound,
            "{what}: Δ first-peak medial {d_medial:.0} > {medial_bound:.0} N"
        );
    }
}

#[test]
fn functional_calibration_against_static_on_both_bundled_trials() {
    let ik = data("opensim-subject01/subject01_walk1_ik.mot");
    for variant in [Variant::Functional, Variant::AutoWithoutEpicondyles] {
        for m in [
            measure(
                "opensim-subject01",
                "opensim-subject01/trial.toml",
                Some(&ik),
                variant,
            ),
            measure("vicon-walking", "vicon-walking/trial.toml", None, variant),
        ] {
            print(&m);
            check(&m);
        }
    }
}

/// A manifest for subject01's walk in a scratch directory, with `extra` in its `[trial]`.
fn scratch_manifest(name: &str, markers: &str, extra: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("genu-functional-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    let text = format!(
        "[trial]\nname = \"{name}\"\nmarkers = {markers:?}\nforces = {forces:?}\n\
         lab = \"y_up_opensim\"\nmarker_set = \"opensim-subject01\"\n{extra}\n\
         [subject]\nmass_kg = 72.6\nheight_m = 1.80\n[plates]\nmapping = [\"right\", \"left\"]\n",
        markers = data(markers).display().to_string(),
        forces = data("opensim-subject01/subject01_walk1_grf.mot")
            .display()
            .to_string(),
    );
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn a_walk_with_no_static_trial_and_no_landmarks_is_analysed_with_auto() {
    // subject01's walking trial has no epicondyle or malleolus markers; without its static
    // trial, `static` cannot calibrate it, and `auto` finds every joint from the walk.
    let path = scratch_manifest(
        "auto.toml",
        "opensim-subject01/subject01_walk1.trc",
        "calibration = \"auto\"",
    );
    let rec = Recording::load(&path).unwrap();
    let said: Vec<&String> = rec
        .notes
        .iter()
        .filter(|n| n.starts_with("calibration (auto)"))
        .collect();
    assert_eq!(said.len(), 7, "one note per segment: {said:#?}");
    assert!(said[1].contains("knee axis by SARA"), "{}", said[1]);
    assert!(said[2].contains("ankle centre by SCoRE"), "{}", said[2]);
    let steps = analyse(&rec).steps;
    let reference = analyse(&Recording::load(&data("opensim-subject01/trial.toml")).unwrap()).steps;
    assert_eq!(steps.len(), reference.len());
    // No pose is missing, so no step is flagged for its kinematics.
    let kinematic = genu_schemas::flags::SEGMENT_INVALID
        | genu_schemas::flags::NO_KINEMATICS
        | genu_schemas::flags::STALE_KINEMATICS;
    for s in &steps {
        assert_eq!(s.quality & kinematic, 0, "{s:?}");
    }
    // A misspelt mode is the manifest's error, naming the key's line.
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("\"auto\"", "\"automatic\"");
    let err = genu_client::offline::manifest::Manifest::from_toml(&text, "auto.toml")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("auto.toml") && err.contains("automatic"),
        "{err}"
    );
    // `static` on the same manifest says what is missing and what would fix it.
    let path = scratch_manifest("static.toml", "opensim-subject01/subject01_walk1.trc", "");
    let err = Recording::load(&path).unwrap_err().to_string();
    assert!(err.contains("R.Knee.Lat"), "{err}");
}

#[test]
fn too_little_motion_is_one_line_naming_file_joint_markers_and_fix() {
    // The static trial as the "walking" trial: a subject standing still.
    let path = scratch_manifest(
        "still.toml",
        "opensim-subject01/subject01_static.trc",
        "calibration = \"functional\"",
    );
    let err = Recording::load(&path).unwrap_err().to_string();
    eprintln!("{err}");
    assert!(!err.contains('\n'), "{err}");
    for part in [
        "subject01_static.trc: functional calibration: right ankle by SCoRE",
        "R.Shank.Upper, R.Shank.Front, R.Shank.Rear; R.Heel",
        "RMS off its main axis, at least 3.0° is needed",
        "`right.ankle_lateral`",
    ] {
        assert!(err.contains(part), "{part:?} not in {err}");
    }
}
