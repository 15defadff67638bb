//! Where the static optimisation's reserve actuators carry moment on the bundled trials, and
//! why (issue 13, part 8; docs/validation.md, "Reserves"). For every stance frame of every
//! complete step, per balanced coordinate, it records the reserve's moment Rⱼ·ρⱼ, the external
//! moment τⱼ, the muscles' capacity at the pose in the direction they must pull
//! (Σᵢ F0ᵢ·max(∓rᵢⱼ, 0): every muscle that helps at full activation), and whether a
//! coordinate lay outside the muscle model's fitted range. Run with `--nocapture` for the
//! table in docs/validation.md.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::data;

use genu_client::formats::stream::TrialSample;
use genu_client::offline::analyze;
use genu_client::offline::recording::Recording;
use genu_daemon::config::Config;
use genu_daemon::muscles::{COORDINATE_NAMES, LegMuscles, QuadricepsLine, Scaling};
use genu_daemon::pipeline::Pipeline;
use genu_daemon::static_opt::StaticOptimisation;
use genu_schemas::{Leg, StepEvent, flags};

/// The coordinates balanced by default (hip flexion, hip adduction, knee, ankle).
const BALANCED: [usize; 4] = [0, 1, 3, 4];
/// Stance split into five phases: 0–20 %, …, 80–100 %.
const PHASES: usize = 5;

/// One leg in one plate frame.
#[derive(Debug, Clone, Copy)]
struct LegFrame {
    leg: Leg,
    t_ns: u64,
    /// Rⱼ·ρⱼ per balanced coordinate, N·m.
    reserve_nm: [f64; 4],
    /// Largest |ρⱼ|.
    activation_peak: f64,
    /// |τⱼ| over the muscles' capacity in the direction they must pull.
    demand: [f64; 4],
    /// External moment τⱼ, N·m.
    tau_nm: [f64; 4],
    clamped: u8,
}

/// Every stance leg-frame of a trial with the default configuration, and its steps.
fn measure(trial: &str) -> (Vec<LegFrame>, Vec<StepEvent>) {
    let rec = Recording::load(&data(trial)).unwrap();
    let mut cfg = Config::default();
    rec.manifest.apply_to(&mut cfg);
    let model = cfg.load_muscle_model("", "<defaults>", None).unwrap();
    let mut pipeline = Pipeline::with_model(&cfg, model.clone()).unwrap();
    // A second static optimisation fed the pipeline's own inputs: it gives the same
    // solution, and its LegSolution is in reach.
    let mut statics = StaticOptimisation::new(&cfg, model.clone()).unwrap();
    let geometry = *pipeline.contact_geometry();
    let mut muscles = LegMuscles::default();
    let (mut frames, mut steps) = (Vec::new(), Vec::new());
    for s in rec.samples() {
        match s {
            TrialSample::Kinematics(k) => pipeline.push_kinematics(&k),
            TrialSample::Plates(f) => {
                let out = pipeline.process_plates(&f);
                steps.extend(out.steps.iter().flatten().copied());
                for leg in Leg::BOTH {
                    let Some(input) = pipeline.last_static_inputs()[leg.index()] else {
                        statics.leg_unloaded(leg);
                        continue;
                    };
                    let so = statics.solve_leg(leg, &input, &geometry, &mut || false);
                    assert!(
                        (so.contact.medial_n - out.frame.legs[leg.index()].medial_n).abs() < 1e-6,
                        "the second optimisation must match the pipeline's"
                    );
                    model.evaluate(
                        leg,
                        &input.q_rad,
                        QuadricepsLine::PerMuscle,
                        &Scaling::NONE,
                        &mut muscles,
                    );
                    let mut lf = LegFrame {
                        leg,
                        t_ns: f.t_ns,
                        reserve_nm: [0.0; 4],
                        activation_peak: so.reserve_activation_peak,
                        demand: [0.0; 4],
                        tau_nm: [0.0; 4],
                        clamped: so.clamped_coordinates,
                    };
                    for (k, &j) in BALANCED.iter().enumerate() {
                        let tau = input.external_moments_nm[j];
                        // The muscles must supply −τ: capacity is every muscle pulling that way.
                        let capacity: f64 = muscles
                            .as_slice()
                            .iter()
                            .map(|m| {
                                (-tau.signum() * m.max_isometric_force_n * m.moment_arms_m[j])
                                    .max(0.0)
                            })
                            .sum();
                        lf.reserve_nm[k] = so.reserve_moments_nm[j];
                        lf.tau_nm[k] = tau;
                        lf.demand[k] = tau.abs() / capacity;
                    }
                    frames.push(lf);
                }
            }
        }
    }
    (frames, steps)
}

/// Per coordinate and phase over a trial's complete steps of one leg (or both).
#[derive(Debug, Clone, Copy, Default)]
struct Cell {
    /// Largest |Rⱼρⱼ|, N·m.
    reserve_max_nm: f64,
    /// Frames with |Rⱼρⱼ| > 1 N·m.
    over_1nm: usize,
    frames: usize,
    /// Largest |τⱼ|/capacity.
    demand_max: f64,
    /// Largest |τⱼ|, N·m.
    tau_max_nm: f64,
    clamped: usize,
}

struct Summary {
    cells: [[Cell; PHASES]; 4],
    /// Steps whose frames' Σⱼ|Rⱼρⱼ| exceeded 1 N·m somewhere (the earlier flag rule).
    steps_over_old_rule: usize,
    steps: usize,
    activation_peak: f64,
    /// Largest Σⱼ|Rⱼρⱼ| in a frame, N·m.
    sum_max_nm: f64,
}

fn summarise(frames: &[LegFrame], steps: &[StepEvent], leg: Option<Leg>) -> Summary {
    let mut s = Summary {
        cells: [[Cell::default(); PHASES]; 4],
        steps_over_old_rule: 0,
        steps: 0,
        activation_peak: 0.0,
        sum_max_nm: 0.0,
    };
    for step in steps
        .iter()
        .filter(|st| leg.is_none_or(|l| st.leg == l as u32))
    {
        s.steps += 1;
        let span = (step.t_toe_off_ns - step.t_heel_strike_ns) as f64;
        let mut old_rule = false;
        for f in frames.iter().filter(|f| {
            f.leg as u32 == step.leg
                && f.t_ns >= step.t_heel_strike_ns
                && f.t_ns <= step.t_toe_off_ns
        }) {
            let phase = (((f.t_ns - step.t_heel_strike_ns) as f64 / span * PHASES as f64) as usize)
                .min(PHASES - 1);
            let sum: f64 = f.reserve_nm.iter().map(|r| r.abs()).sum();
            old_rule |= sum > 1.0;
            s.sum_max_nm = s.sum_max_nm.max(sum);
            s.activation_peak = s.activation_peak.max(f.activation_peak);
            for (k, &j) in BALANCED.iter().enumerate() {
                let c = &mut s.cells[k][phase];
                c.frames += 1;
                c.reserve_max_nm = c.reserve_max_nm.max(f.reserve_nm[k].abs());
                c.over_1nm += usize::from(f.reserve_nm[k].abs() > 1.0);
                c.demand_max = c.demand_max.max(f.demand[k]);
                c.tau_max_nm = c.tau_max_nm.max(f.tau_nm[k].abs());
                c.clamped += usize::from(f.clamped & (1 << j) != 0);
            }
        }
        s.steps_over_old_rule += usize::from(old_rule);
    }
    s
}

fn print_table(title: &str, s: &Summary) {
    eprintln!(
        "\n{title}: {} steps, {} over the old rule (Σ|Rρ| > 1 N·m, largest {:.2} N·m); largest |ρ| {:.3}",
        s.steps, s.steps_over_old_rule, s.sum_max_nm, s.activation_peak
    );
    eprintln!(
        "| coordinate | 0–20 % | 20–40 % | 40–60 % | 60–80 % | 80–100 % |\n|---|---|---|---|---|---|"
    );
    for (k, row) in s.cells.iter().enumerate() {
        let cells: Vec<String> = row
            .iter()
            .map(|c| {
                format!(
                    "{:.2} N·m ({} > 1) · τ {:.0} N·m, {:.0} % of capacity{}",
                    c.reserve_max_nm,
                    c.over_1nm,
                    c.tau_max_nm,
                    100.0 * c.demand_max,
                    if c.clamped > 0 {
                        format!(" · {} clamped", c.clamped)
                    } else {
                        String::new()
                    }
                )
            })
            .collect();
        eprintln!(
            "| `{}` | {} |",
            COORDINATE_NAMES[BALANCED[k]],
            cells.join(" | ")
        );
    }
}

/// First-peak medial force of each step with the reserves at strength `reserve_nm`.
fn first_peaks(trial: &str, reserve_nm: f64) -> Vec<(u32, f64, u32)> {
    let rec = Recording::load(&data(trial)).unwrap();
    let mut cfg = Config::default();
    rec.manifest.apply_to(&mut cfg);
    cfg.solver.reserve_strength_nm = reserve_nm;
    let result = analyze::analyze(&cfg, &rec).unwrap();
    result
        .steps
        .iter()
        .map(|s| (s.leg, s.peak1_medial_n, s.quality))
        .collect()
}

fn check_trial(trial: &str, old_rule_steps: usize) {
    let (frames, steps) = measure(trial);
    let all = summarise(&frames, &steps, None);
    for leg in Leg::BOTH {
        print_table(
            &format!("{trial}, {}", leg.name()),
            &summarise(&frames, &steps, Some(leg)),
        );
    }
    // Why the flag used to be raised: four small quadratic shares summing past 1 N·m…
    assert_eq!(all.steps_over_old_rule, old_rule_steps, "{trial}");
    // …while no reserve came near its own strength, no coordinate's moment came near its
    // muscles' capacity, and no coordinate left the fitted range.
    assert!(
        all.activation_peak < 0.2,
        "{trial}: |ρ| {}",
        all.activation_peak
    );
    for (k, row) in all.cells.iter().enumerate() {
        for c in row {
            let name = COORDINATE_NAMES[BALANCED[k]];
            assert!(c.frames > 0);
            assert!(c.reserve_max_nm < 1.0, "{trial} {name}: {c:?}");
            assert!(c.demand_max < 0.6, "{trial} {name}: {c:?}");
            assert_eq!(c.clamped, 0, "{trial} {name}: {c:?}");
        }
    }
    // With the flag at |ρ| > 1, no step of the trial is flagged.
    let default = first_peaks(trial, 5.0);
    assert_eq!(default.len(), steps.len());
    for (leg, peak, quality) in &default {
        assert_eq!(
            quality & flags::RESERVES_USED,
            0,
            "{trial} leg {leg}: {peak:.0} N"
        );
    }
    // What the reserves cost the contact force: reserves a tenth as strong carry a hundredth
    // of the moment (R²·λ/2), and the first peaks barely move.
    let stiff = first_peaks(trial, 0.5);
    let mut worst = 0.0f64;
    for ((leg, a, _), (_, b, _)) in default.iter().zip(&stiff) {
        let change = 100.0 * (b - a) / a;
        eprintln!(
            "{trial} leg {leg}: first-peak medial {a:.1} N with R = 5 N·m, {b:.1} N with R = 0.5 N·m ({change:+.2} %)"
        );
        worst = worst.max(change.abs());
    }
    assert!(
        worst < 1.0,
        "{trial}: reserves move a first peak by {worst:.2} %"
    );
}

#[test]
fn subject01_reserves_carry_only_their_quadratic_share() {
    check_trial("opensim-subject01/trial.toml", 2);
}

#[test]
fn vicon_reserves_carry_only_their_quadratic_share() {
    check_trial("vicon-walking/trial.toml", 4);
}
