//! The Plug-in Gait marker set on the bundled BTK capture (`data/plug-in-gait/`), against the
//! Plug-in Gait outputs Vicon Nexus stored in the walking file itself: its knee and ankle
//! centres (`LFEO`/`RFEO`, `LTIO`/`RTIO`), knee angles (`LKneeAnglesV`, degrees) and knee
//! moments (`LKneeMoment`, N·mm/kg, internal, in Vicon's tibia axes). Each test prints what it
//! measured; `cargo test -p genu-client --test plug_in_gait -- --nocapture` shows the figures
//! that README's "Validation on real data" and docs/validation.md quote.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::rms;
use genu_client::offline::validation::metrics::pearson;

use std::path::{Path, PathBuf};

use genu_client::formats::trial::{C3dData, read_c3d};
use genu_client::offline::analyze;
use genu_client::offline::manifest::Manifest;
use genu_client::offline::recording::Recording;
use genu_daemon::config::Config;
use genu_daemon::mechanics::{LegPoses, Pose, joint_angles};
use genu_schemas::{KinematicsFrame, Leg, Segment};

fn data(rel: &str) -> PathBuf {
    common::data(&format!("plug-in-gait/{rel}"))
}

fn recording() -> Recording {
    Recording::load(&data("trial.toml")).unwrap()
}

fn vicon() -> C3dData {
    read_c3d(&data("PiG_Motion3_FF.c3d")).unwrap()
}

/// One clean single-foot strike per plate (data/README.md): plate 1 left, 2 right, 3 left.
const PLATE_LEGS: [Leg; 3] = [Leg::Left, Leg::Right, Leg::Left];

/// Each plate's loading, as a span of marker frames `[first, last]` where the plate carries
/// more than 20 N (the plates' first and last loaded samples, to the nearest marker frame).
fn stances(rec: &Recording) -> Vec<(Leg, usize, usize)> {
    let f = &rec.forces;
    assert_eq!(f.plates.len(), 3, "three plates");
    let frame_of = |t: f64| {
        rec.markers
            .time_s
            .partition_point(|&x| x < t)
            .min(rec.markers.time_s.len() - 1)
    };
    f.plates
        .iter()
        .zip(PLATE_LEGS)
        .map(|(p, leg)| {
            let loaded: Vec<usize> = (0..p.len()).filter(|&i| p.force_n[i][2] > 20.0).collect();
            let (first, last) = (loaded[0], loaded[loaded.len() - 1]);
            // One contiguous loading per plate.
            assert_eq!(loaded.len(), last - first + 1, "one loading per plate");
            (leg, frame_of(f.time_s[first]), frame_of(f.time_s[last]))
        })
        .collect()
}

fn pose(k: &KinematicsFrame, s: Segment) -> Option<Pose> {
    (k.valid_mask & s.bit() != 0).then(|| Pose::from_wire(&k.segments[s.index()]))
}

fn side(leg: Leg) -> char {
    match leg {
        Leg::Right => 'R',
        Leg::Left => 'L',
    }
}

#[test]
fn knee_and_ankle_centres_match_vicons_plug_in_gait() {
    let rec = recording();
    let v = vicon();
    let k = rec.poses();
    assert_eq!(k.len(), rec.markers.frames.len());
    for leg in Leg::BOTH {
        let [_, shank, foot] = Segment::of_leg(leg);
        for (what, segment, label) in [("knee", shank, "FEO"), ("ankle", foot, "TIO")] {
            let label = format!("{}{label}", side(leg));
            let i = v.markers.index_of(&label).unwrap();
            let d_mm: Vec<f64> = k
                .iter()
                .enumerate()
                .filter_map(|(f, k)| {
                    let ours = pose(k, segment)?.origin_m;
                    let theirs = v.markers.frames[f][i];
                    theirs[0]
                        .is_finite()
                        .then(|| (ours - nalgebra::Vector3::from(theirs)).norm() * 1e3)
                })
                .collect();
            let max = d_mm.iter().copied().fold(0.0, f64::max);
            eprintln!(
                "plug-in-gait {} {what} centre vs {label}: RMS {:.4} mm, max {max:.4} mm over {} frames",
                leg.name(),
                rms(&d_mm),
                d_mm.len()
            );
            assert!(d_mm.len() > 280, "{label}: {} frames", d_mm.len());
            assert!(rms(&d_mm) <= 5.0, "{label}: RMS {:.2} mm", rms(&d_mm));
        }
    }
}

#[test]
fn knee_flexion_matches_vicons_over_each_stance() {
    let rec = recording();
    let v = vicon();
    let k = rec.poses();
    for (n, (leg, first, last)) in stances(&rec).into_iter().enumerate() {
        let vicon_knee = v
            .model_output(&format!("{}KneeAnglesV", side(leg)))
            .unwrap();
        assert_eq!(vicon_knee.unit, "deg");
        let [thigh, shank, foot] = Segment::of_leg(leg);
        let d: Vec<f64> = (first..=last)
            .map(|f| {
                let p = |s| pose(&k[f], s).unwrap();
                let angles = joint_angles(
                    leg,
                    &LegPoses {
                        pelvis: p(Segment::Pelvis),
                        thigh: p(thigh),
                        shank: p(shank),
                        foot: p(foot),
                    },
                );
                // Vicon's knee X angle is flexion, positive flexing, as genu's clinical sign.
                angles.knee_flexion().to_degrees() - vicon_knee.values[f][0]
            })
            .collect();
        eprintln!(
            "plug-in-gait plate {} ({} stance, {} frames): knee flexion RMS {:.1e}° vs {}KneeAnglesV",
            n + 1,
            leg.name(),
            d.len(),
            rms(&d),
            side(leg)
        );
        assert!(rms(&d) <= 3.0, "plate {}: RMS {:.2}°", n + 1, rms(&d));
    }
}

#[test]
fn knee_moments_follow_vicons_over_each_stance() {
    let rec = recording();
    let v = vicon();
    let mut cfg = Config::default();
    rec.manifest.apply_to(&mut cfg);
    let result = analyze::analyze(&cfg, &rec).unwrap();
    let t_out: Vec<f64> = result
        .frames
        .iter()
        .map(|f| result.time_s(f.t_source_ns))
        .collect();
    let k = rec.poses();
    for (n, (leg, first, last)) in stances(&rec).into_iter().enumerate() {
        let moment = v.model_output(&format!("{}KneeMoment", side(leg))).unwrap();
        // The plate frame at (or just after) each marker frame of the stance.
        let (mut kfm, mut kam, mut vx, mut vy) = (vec![], vec![], vec![], vec![]);
        // The same moments in Vicon's tibia axes (z along the ankle axis AJC → ANK), and the
        // angle between those axes and genu's (the static trial's tibial torsion).
        let (mut kfm_ankle_axes, mut kam_ankle_axes, mut torsion_deg) = (vec![], vec![], vec![]);
        let ank = rec.markers.index_of(&format!("{}ANK", side(leg))).unwrap();
        let [_, shank, foot] = Segment::of_leg(leg);
        let s = leg.side_sign();
        let mut quality = 0;
        for (f, kin) in k.iter().enumerate().take(last + 1).skip(first) {
            let m = moment.values[f];
            if !m[0].is_finite() {
                continue;
            }
            let t = rec.markers.time_s[f];
            let i = t_out.partition_point(|&x| x < t - 1e-9);
            let l = &result.frames[i].legs[leg.index()];
            quality |= l.quality;
            kfm.push(l.kfm_nm);
            kam.push(l.kam_nm);
            vx.push(m[0]);
            vy.push(m[1]);
            let (sh, ankle) = (pose(kin, shank).unwrap(), pose(kin, foot).unwrap().origin_m);
            let (x, y, z) = (
                sh.rotation.column(0).into_owned(),
                sh.rotation.column(1).into_owned(),
                sh.rotation.column(2).into_owned(),
            );
            let lateral = s * (nalgebra::Vector3::from(rec.markers.frames[f][ank]) - ankle);
            let za = (lateral - lateral.dot(&y) * y).normalize();
            let xa = y.cross(&za);
            // M in genu's shank axes is (s·KAM, ·, −KFM); both frames share y.
            let (mx, mz) = (s * l.kam_nm, -l.kfm_nm);
            kam_ankle_axes.push(s * (xa.dot(&x) * mx + xa.dot(&z) * mz));
            kfm_ankle_axes.push(-(za.dot(&x) * mx + za.dot(&z) * mz));
            torsion_deg.push(za.dot(&x).atan2(za.dot(&z)).to_degrees() * s);
        }
        // Vicon's knee moments are internal, in N·mm/kg: X the extensor moment, which
        // balances an external flexion moment (KFM), and Y the abductor (valgus) moment,
        // which balances an external adduction moment (KAM); so each keeps its sign. The
        // mass (74 kg) turns them into N·m for the peaks.
        let peak = |x: &[f64]| x.iter().copied().fold(f64::MIN, f64::max);
        let nm = |x: &[f64]| peak(x) * 74.0e-3;
        let (r_kfm, r_kam) = (
            pearson(&kfm, &vx).unwrap_or(f64::NAN),
            pearson(&kam, &vy).unwrap_or(f64::NAN),
        );
        let (r_kfm_vicon_axes, r_kam_vicon_axes) = (
            pearson(&kfm_ankle_axes, &vx).unwrap_or(f64::NAN),
            pearson(&kam_ankle_axes, &vy).unwrap_or(f64::NAN),
        );
        eprintln!(
            "plug-in-gait plate {} ({} stance, {} frames, quality {quality:#x}):\n  \
             genu's axes: KFM r {r_kfm:.3} (peak {:.1} N·m), KAM r {r_kam:.3} (peak {:.1} N·m)\n  \
             Vicon's tibia axes, turned {:.1}° about the shank: KFM r {r_kfm_vicon_axes:.3} \
             (peak {:.1} vs Vicon {:.1} N·m), KAM r {r_kam_vicon_axes:.3} (peak {:.1} vs Vicon {:.1} N·m)",
            n + 1,
            leg.name(),
            kfm.len(),
            peak(&kfm),
            peak(&kam),
            torsion_deg.iter().sum::<f64>() / torsion_deg.len() as f64,
            peak(&kfm_ankle_axes),
            nm(&vx),
            peak(&kam_ankle_axes),
            nm(&vy),
        );
        assert!(kfm.len() > 50, "plate {}: {} frames", n + 1, kfm.len());
        assert!(r_kfm >= 0.9, "plate {}: KFM r {r_kfm:.3}", n + 1);
        // Like for like, in the axes Vicon resolved its moments in, both shapes must follow.
        // genu's own KAM is about the knee's epicondylar axis; Vicon's tibia here took the
        // ankle axis with a tibial torsion of 0 entered, 21–44° from the knee's, which mixes
        // its KFM into its frontal moment, so KAM in genu's axes is reported, not held to
        // r ≥ 0.9 (docs/validation.md).
        assert!(
            r_kfm_vicon_axes >= 0.9 && r_kam_vicon_axes >= 0.9,
            "plate {}: in Vicon's axes KFM r {r_kfm_vicon_axes:.3}, KAM r {r_kam_vicon_axes:.3}",
            n + 1
        );
    }
}

#[test]
fn every_foot_strike_is_one_step_of_its_own_leg() {
    let rec = recording();
    let mut cfg = Config::default();
    rec.manifest.apply_to(&mut cfg);
    let result = analyze::analyze(&cfg, &rec).unwrap();
    let steps: Vec<(Leg, f64, f64)> = result
        .steps
        .iter()
        .map(|s| {
            (
                if s.leg == Leg::Right as u32 {
                    Leg::Right
                } else {
                    Leg::Left
                },
                result.time_s(s.t_heel_strike_ns),
                result.time_s(s.t_toe_off_ns),
            )
        })
        .collect();
    eprintln!("plug-in-gait steps (leg, heel strike s, toe off s): {steps:?}");
    let stances = stances(&rec);
    assert_eq!(steps.len(), stances.len(), "{steps:?}");
    for ((leg, hs, _), (want, first, _)) in steps.iter().zip(&stances) {
        assert_eq!(leg, want);
        assert!((hs - rec.markers.time_s[*first]).abs() < 0.05, "{hs}");
    }
}

#[test]
fn a_missing_marker_invalidates_the_segments_that_need_it() {
    let rec = recording();
    let knee = rec.markers.index_of("RKNE").unwrap();
    let heel = rec.markers.index_of("LHEE").unwrap();
    let mut frame = rec.markers.frames[100].clone();
    let all = rec.calibration.poses(&frame, 0, 0).valid_mask;
    assert_eq!(all, (1 << 7) - 1);
    frame[knee] = [f64::NAN; 3];
    frame[heel] = [f64::NAN; 3];
    let k = rec.calibration.poses(&frame, 0, 0);
    // RKNE places the right knee centre, so the right thigh, shank and foot (whose ankle
    // centre hangs from the knee centre) go; LHEE only the left foot.
    for s in [
        Segment::ThighRight,
        Segment::ShankRight,
        Segment::FootRight,
        Segment::FootLeft,
    ] {
        assert_eq!(k.valid_mask & s.bit(), 0, "{s:?}");
        assert_eq!(k.segments[s.index()].origin_m, [0.0; 3]);
    }
    for s in [Segment::Pelvis, Segment::ThighLeft, Segment::ShankLeft] {
        assert_ne!(k.valid_mask & s.bit(), 0, "{s:?}");
    }
    // A pelvis marker: every segment hangs from the hip centres.
    let mut frame = rec.markers.frames[100].clone();
    frame[rec.markers.index_of("LPSI").unwrap()] = [f64::NAN; 3];
    assert_eq!(rec.calibration.poses(&frame, 0, 0).valid_mask, 0);
}

#[test]
fn missing_measurements_and_markers_are_named_with_the_fix() {
    let text = std::fs::read_to_string(data("trial.toml")).unwrap();
    let dir = std::env::temp_dir().join(format!("genu-pig-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for f in ["PiG_Calibration3_FF.c3d", "PiG_Motion3_FF.c3d"] {
        std::fs::copy(data(f), dir.join(f)).unwrap();
    }
    let load = |manifest: &str| {
        let path = dir.join("trial.toml");
        std::fs::write(&path, manifest).unwrap();
        Recording::load(&path).map(|_| ()).unwrap_err().to_string()
    };
    let e = load(&text.replace("knee_width_mm = 102", ""));
    assert!(
        e.contains("PiG_Calibration3_FF.c3d")
            && e.contains("`subject.knee_width_mm`")
            && e.contains("[subject]"),
        "{e}"
    );
    let e = load(&text.replace("ankle_width_mm = 70", "ankle_width_mm = 700"));
    assert!(
        e.contains("`subject.ankle_width_mm`: must be 30–200 mm, got 700"),
        "{e}"
    );
    let e = load(&text.replace("knee_width_mm = 102", "knee_widht_mm = 102"));
    assert!(e.contains("knee_widht_mm"), "{e}");
    // Per-leg measurements as [right, left].
    Manifest::from_toml(
        &text.replace("knee_width_mm = 102", "knee_width_mm = [102, 104]"),
        "t.toml",
    )
    .unwrap();
    let e = Manifest::from_toml(
        &text.replace("knee_width_mm = 102", "knee_width_mm = [102, 104, 1]"),
        "t.toml",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("[right, left]"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_preset_loads_and_names_every_marker() {
    let set =
        genu_client::body::marker_sets::load_marker_set("plug-in-gait", Path::new(".")).unwrap();
    let names = set.tracking_marker_names();
    assert_eq!(names.len(), 16, "{names:?}");
    assert_eq!(set.marker_names(), names);
}

#[test]
fn live_tracking_gives_the_poses_the_recording_gives() {
    use genu_client::body::marker_calibration::read_static_markers;
    use genu_client::body::marker_sets::{SubjectMeasurements, load_marker_set};
    use genu_client::formats::trial::LabConvention;
    use genu_client::live::track::{CalibrationSource, Tracker};
    use genu_schemas::{MarkerFrame, MarkerLayout};

    let rec = recording();
    let layout = MarkerLayout::from_names(&rec.markers.labels).unwrap();
    let source = || CalibrationSource::Static {
        markers: read_static_markers(&data("PiG_Calibration3_FF.c3d"), LabConvention::ZUp).unwrap(),
        file: "PiG_Calibration3_FF.c3d".to_string(),
    };
    let set = || load_marker_set("plug-in-gait", Path::new(".")).unwrap();
    // Without the measurements: one line that says which one and where to give it.
    let mut bare = Tracker::new(set(), source());
    let note = bare.on_layout(&layout).unwrap();
    assert!(
        note.contains("calibration failed")
            && note.contains("`subject.leg_length_mm`")
            && note.contains("--subject-settings"),
        "{note}"
    );
    // `genu track --subject-settings data/plug-in-gait/trial.toml` reads them from the file.
    let measurements = SubjectMeasurements::from_file(&data("trial.toml")).unwrap();
    let mut tracker = Tracker::new(set(), source()).with_measurements(measurements);
    let note = tracker.on_layout(&layout).unwrap();
    assert!(note.contains("calibrated from"), "{note}");
    let offline = rec.poses();
    for (k, positions) in rec.markers.frames.iter().enumerate() {
        let mut f = MarkerFrame::for_layout(&layout, k as u64, offline[k].t_ns);
        for (i, p) in positions.iter().enumerate() {
            f.set(i, *p);
        }
        let (live, _) = tracker.on_frame(&f);
        assert_eq!(live.valid_mask, offline[k].valid_mask, "frame {k}");
        for (a, b) in live.segments.iter().zip(&offline[k].segments) {
            let close = |x: &[f64], y: &[f64]| x.iter().zip(y).all(|(p, q)| (p - q).abs() < 1e-9);
            assert!(close(&a.origin_m, &b.origin_m) && close(&a.rotation, &b.rotation));
        }
    }
}

#[test]
fn corrupted_model_output_parameters_never_panic() {
    use genu_client::formats::trial::parse_c3d;
    // Vicon's static file: its parameter section holds the POINT type lists (ANGLES,
    // TYPE_GROUPS, ANGLE_UNITS) the reader now follows.
    let file = std::fs::read(data("PiG_Calibration3_FF.c3d")).unwrap();
    let data_start = (u16::from_le_bytes([file[16], file[17]]) as usize - 1) * 512;
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut below = |n: usize| {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (state >> 33) as usize % n
    };
    for case in 0..1500 {
        let mut b = file.clone();
        let at = 512 + below(data_start - 512);
        b[at] = match case % 3 {
            0 => b[at] ^ (1 << below(8)),
            1 => 0xff,
            _ => below(256) as u8,
        };
        let parsed = std::panic::catch_unwind(|| parse_c3d(&b, "pig.c3d"));
        match parsed {
            Ok(Ok(c)) => {
                let frames = c.markers.time_s.len();
                assert!(
                    c.markers
                        .frames
                        .iter()
                        .all(|f| f.len() == c.markers.labels.len())
                );
                assert!(c.model_outputs.iter().all(|o| o.values.len() == frames));
            }
            Ok(Err(e)) => assert!(e.to_string().starts_with("pig.c3d"), "{e}"),
            Err(_) => panic!("byte {at} set to {:#04x} panicked the reader", b[at]),
        }
    }
}

#[test]
fn a_marker_set_file_is_read_strictly_against_its_model() {
    use genu_client::body::marker_sets::load_marker_set;
    let dir = std::env::temp_dir().join(format!("genu-pig-set-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let preset = include_str!("../markersets/plug-in-gait.toml");
    let load = |name: &str, text: &str| {
        std::fs::write(dir.join(name), text).unwrap();
        load_marker_set(name, &dir).map(|_| ())
    };
    // A lab with one sacral marker.
    load(
        "sacr.toml",
        &preset.replace(r#"sacrum = ["RPSI", "LPSI"]"#, r#"sacrum = ["SACR"]"#),
    )
    .unwrap();
    let e = load(
        "model.toml",
        &preset.replace(r#"model = "plug-in-gait""#, r#"model = "pig""#),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("model.toml") && e.contains("plug-in-gait"),
        "{e}"
    );
    // A CAST key in a Plug-in Gait set, and a Plug-in Gait key in a CAST set.
    let e = load(
        "cast-key.toml",
        &preset.replace(r#"thigh = ["RTHI"]"#, r#"thigh_cluster = ["RTHI"]"#),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("thigh_cluster"), "{e}");
    let e = load(
        "pig-key.toml",
        &preset.replace("model = \"plug-in-gait\"\n", ""),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("pig-key.toml") && e.contains("thigh"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
