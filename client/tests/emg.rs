//! EMG-informed static optimisation offline: a manifest's `[emg]` reads the C3D's analog
//! channels, calibrates each channel's gain on the trial (the alternation converges), and
//! informs the solves of the electrodes' leg only; a channel the file lacks is named with
//! those it has. The bundled Plug-in Gait capture carries 16 EMG channels whose muscles it
//! does not name, so the wiring is what is tested here (the in-vivo figures are in
//! tests/validate.rs).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::PathBuf;

use genu_client::offline::analyze;
use genu_client::offline::recording::Recording;
use genu_daemon::config::Config;
use genu_schemas::{Leg, flags};

/// The Plug-in Gait trial's manifest with `[emg]` mapping `channel` on the left leg, in a
/// scratch directory (its data files by absolute path).
fn manifest(name: &str, channel: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("genu-emg-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let original = std::fs::read_to_string(common::data("plug-in-gait/trial.toml")).unwrap();
    let mut text = String::new();
    for line in original.lines() {
        let absolute = |file: &str| format!("{:?}", common::data(&format!("plug-in-gait/{file}")));
        let line = line
            .replace("\"PiG_Motion3_FF.c3d\"", &absolute("PiG_Motion3_FF.c3d"))
            .replace(
                "\"PiG_Calibration3_FF.c3d\"",
                &absolute("PiG_Calibration3_FF.c3d"),
            );
        text.push_str(&line);
        text.push('\n');
    }
    text.push_str(&format!(
        "[emg]\nleg = \"left\"\n[emg.muscles]\n\"{channel}\" = [\"med_gas\", \"gluteus_medius\"]\n"
    ));
    let path = dir.join("trial.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn a_manifests_emg_channel_is_read_calibrated_and_informs_the_solves() {
    let recording = Recording::load(&manifest("ok", "EMG1")).unwrap();
    let emg = recording.emg.as_ref().unwrap();
    assert_eq!(emg.labels, vec!["EMG1".to_string()]);
    assert_eq!(emg.rate_hz, 1000.0);
    assert_eq!(emg.signal_v.len(), 1);
    assert_eq!(emg.signal_v[0].len(), recording.forces.time_s.len());

    let mut cfg = Config::default();
    recording.manifest.apply_to(&mut cfg);
    let model = genu_daemon::muscles::MuscleModel::embedded().unwrap();
    let (informed, gains) = analyze::analyze_emg(&cfg, model.clone(), &recording).unwrap();
    let gains = gains.unwrap();
    assert!(gains.converged, "{gains:?}");
    assert!(gains.gain[0] > 0.0 && gains.gain[0] <= 1.0, "{gains:?}");
    assert!(gains.rounds >= 2, "plain first, then informed: {gains:?}");

    let mut plain_cfg = cfg.clone();
    plain_cfg.emg.weight = 0.0;
    let (plain, _) = analyze::analyze_emg(&plain_cfg, model, &recording).unwrap();
    assert_eq!(
        informed.frames.len(),
        plain.frames.len(),
        "one frame per plate frame"
    );
    let left = Leg::Left.index();
    let solved = |f: &genu_schemas::KneeLoadFrame| f.legs[left].solver.status == flags::SOLVER_WARM;
    let differs = informed
        .frames
        .iter()
        .zip(&plain.frames)
        .filter(|(a, b)| solved(a) && a.legs[left].medial_n != b.legs[left].medial_n)
        .count();
    assert!(differs > 300, "the EMG moved {differs} left-leg solves");
    // The right leg has no electrodes: its solves are the plain ones, never flagged.
    let other = Leg::Right.index();
    for (a, b) in informed.frames.iter().zip(&plain.frames) {
        assert_eq!(a.legs[other].medial_n, b.legs[other].medial_n);
        assert_eq!(a.legs[other].quality & flags::EMG_MISSING, 0);
    }
    // With its channel current from the first sample, no left-leg frame lacks EMG.
    assert!(
        informed
            .frames
            .iter()
            .all(|f| f.legs[left].quality & flags::EMG_MISSING == 0)
    );
}

#[test]
fn a_channel_the_file_lacks_is_named_with_the_channels_it_has() {
    let e = Recording::load(&manifest("missing", "soleus"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("analog channel \"soleus\""), "{e}");
    assert!(e.contains("it has: Fx1, Fy1, Fz1"), "{e}");
}

#[test]
fn bench_qp_solves_a_trial_with_emg_emg_informed() {
    let manifest = manifest("bench", "EMG1");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_genu"))
        .args(["bench", "qp", "--json", "--trial"])
        .arg(&manifest)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["emg_channels"], 1);
    assert!(json["frames"].as_u64().unwrap() > 300, "{json}");
    assert_eq!(json["warm_failures"], 0, "{json}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("EMG-informed (EMG channels: 1)"),
        "{stderr}"
    );
}
