//! The standing knee's frontal alignment measured on the bundled static trials
//! (`genu_client::body::calibration::static_alignment`, docs/calibration.md "Knee alignment").
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::data;

use genu_client::offline::recording::Recording;
use genu_schemas::Leg;

fn load(trial: &str) -> Recording {
    Recording::load_for(&data(trial), None, &Leg::BOTH).unwrap()
}

#[test]
fn every_static_trial_gives_both_knees_a_physiological_alignment_and_a_note() {
    for trial in ["opensim-subject01/trial.toml", "plug-in-gait/trial.toml"] {
        let rec = load(trial);
        for leg in Leg::BOTH {
            let a = rec.standing_knee[leg.index()]
                .unwrap_or_else(|| panic!("{trial}: no {} alignment", leg.name()));
            // Adults without a deformity stand within a few degrees of neutral (Moreland et
            // al. 1987), and the axis then passes the knee within a couple of centimetres.
            assert!(a.varus_deg.abs() < 5.0, "{trial} {}: {a:?}", leg.name());
            assert!(
                a.knee_lateral_of_axis_mm.abs() < 20.0,
                "{trial} {}: {a:?}",
                leg.name()
            );
            // Varus and a knee lateral of the axis are the same thing.
            assert_eq!(a.varus_deg > 0.0, a.knee_lateral_of_axis_mm > 0.0, "{a:?}");
            let said = format!("standing {} knee {}", leg.name(), a.describe());
            assert!(
                rec.notes.iter().any(|n| n.contains(&said)),
                "{trial}: no note {said:?} in {:?}",
                rec.notes
            );
        }
    }
}

#[test]
fn a_walking_trial_standing_in_for_its_static_trial_reports_no_standing_alignment() {
    let rec = load("vicon-walking/trial.toml");
    assert_eq!(rec.standing_knee, [None, None]);
    assert!(
        !rec.notes.iter().any(|n| n.contains("standing")),
        "{:?}",
        rec.notes
    );
}
