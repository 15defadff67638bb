//! One leg's muscle-model evaluation (43 gait2392 muscles: moment arms about every crossed
//! coordinate, the knee line of action and, where asked, the musculotendon lengths), at
//! gait-like joint states.

#![allow(clippy::expect_used, reason = "a bench has no input to recover from")]

use criterion::{Criterion, criterion_group, criterion_main};

use genu_daemon::muscles::{LegMuscles, MuscleModel, MuscleOutputs, QuadricepsLine, Scaling};
use genu_schemas::Leg;

fn bench(c: &mut Criterion) {
    let model = MuscleModel::embedded().expect("embedded model loads");
    let mut out = LegMuscles::default();
    // A sweep through a gait cycle's joint angles, so branch and cache behaviour is realistic.
    let states: Vec<[f64; 5]> = (0..100)
        .map(|i| {
            let p = i as f64 / 100.0 * std::f64::consts::TAU;
            [
                0.35 * p.cos() + 0.15,
                0.08 * (2.0 * p).sin(),
                0.1 * p.sin(),
                -0.6 + 0.5 * p.cos(),
                0.15 * (p + 1.0).sin(),
            ]
        })
        .collect();
    let mut k = 0;
    // Everything, musculotendon lengths included.
    c.bench_function("muscles: evaluate one leg (43 muscles)", |b| {
        b.iter(|| {
            k = (k + 1) % states.len();
            model.evaluate(
                Leg::Right,
                std::hint::black_box(&states[k]),
                QuadricepsLine::PerMuscle,
                &Scaling::NONE,
                &mut out,
            );
            std::hint::black_box(&out);
        })
    });
    // What static optimisation asks for by default: the four balanced coordinates and the
    // knee line's c and w (no hip rotation, no offset u).
    let selected = MuscleOutputs {
        coordinates: 0b1_1011,
        medial_offset: false,
    };
    c.bench_function(
        "muscles: evaluate one leg, static-optimisation outputs",
        |b| {
            b.iter(|| {
                k = (k + 1) % states.len();
                model.evaluate_selected(
                    Leg::Right,
                    std::hint::black_box(&states[k]),
                    QuadricepsLine::PerMuscle,
                    &Scaling::NONE,
                    selected,
                    &mut out,
                );
                std::hint::black_box(&out);
            })
        },
    );
    // The same, plus each muscle's musculotendon length: what force–length–velocity scaling
    // will ask for.
    c.bench_function(
        "muscles: evaluate one leg, static-optimisation outputs and lengths",
        |b| {
            b.iter(|| {
                k = (k + 1) % states.len();
                model.evaluate_with_lengths(
                    Leg::Right,
                    std::hint::black_box(&states[k]),
                    QuadricepsLine::PerMuscle,
                    &Scaling::NONE,
                    selected,
                    &mut out,
                );
                std::hint::black_box(&out);
            })
        },
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
