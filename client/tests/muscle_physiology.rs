//! Force–length–velocity static optimisation (`[solver] muscle_physiology = "thelen2003"`,
//! docs/static-optimisation.md) on the synthetic treadmill gait: medial thrust must still
//! lower the first medial peak, as it does with ideal muscles (`tests/tests.rs`,
//! `medial_thrust_lowers_the_first_peak_medial_force`, through genud). Offline, straight
//! into the pipeline. Run with `--nocapture` for the figures in docs/static-optimisation.md.
#![allow(clippy::unwrap_used)]

use genu_client::formats::stream::TrialSample;
use genu_client::offline::synthetic::{SyntheticConfig, SyntheticGait};
use genu_daemon::config::{Config, MusclePhysiology};
use genu_daemon::pipeline::Pipeline;

/// Mean first and second medial peaks of the clean steps of 10 synthetic steps.
fn mean_peaks(thrust: bool, physiology: MusclePhysiology) -> (f64, f64) {
    let gait = SyntheticGait::new(SyntheticConfig {
        steps: Some(10),
        seed: 9,
        medial_thrust: thrust,
        ..SyntheticConfig::default()
    });
    let mut cfg = Config::default();
    cfg.solver.muscle_physiology = physiology;
    let mut pipeline = Pipeline::new(&cfg).unwrap();
    let (mut first, mut second) = (Vec::new(), Vec::new());
    for s in gait {
        match s {
            TrialSample::Plates(f) => {
                for step in pipeline.process_plates(&f).steps.into_iter().flatten() {
                    first.push(step.peak1_medial_n);
                    second.push(step.peak2_medial_n);
                }
            }
            TrialSample::Kinematics(f) => pipeline.push_kinematics(&f),
        }
    }
    assert!(first.len() >= 8, "{} steps", first.len());
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    (mean(&first), mean(&second))
}

#[test]
fn medial_thrust_lowers_the_first_medial_peak_with_thelen2003_strengths_too() {
    for physiology in [MusclePhysiology::Ideal, MusclePhysiology::Thelen2003] {
        let (normal, normal2) = mean_peaks(false, physiology);
        let (thrust, thrust2) = mean_peaks(true, physiology);
        let drop = 1.0 - thrust / normal;
        println!(
            "{physiology:?}: first peak {normal:.0} → {thrust:.0} N ({:.1} % lower), \
             second {normal2:.0} → {thrust2:.0} N",
            100.0 * drop
        );
        assert!(drop > 0.05, "{physiology:?}: {normal:.0} → {thrust:.0} N");
    }
}
