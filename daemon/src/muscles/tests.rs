//! Tests of loading and evaluating the muscle model, and of the Thelen 2003 functions.

#![allow(clippy::unwrap_used, clippy::expect_used)]
use super::*;

fn model() -> MuscleModel {
    MuscleModel::embedded().unwrap()
}

fn state<'a>(model: &MuscleModel, leg: Leg, out: &'a LegMuscles, name: &str) -> &'a MuscleState {
    let i = model
        .muscles(leg)
        .iter()
        .position(|m| m.name == name)
        .unwrap();
    &out.states[i]
}

#[test]
fn embedded_model_has_43_muscles_per_leg() {
    let m = model();
    assert_eq!(m.muscles(Leg::Right).len(), 43);
    assert_eq!(m.muscles(Leg::Left).len(), 43);
    assert!(m.checks().len() >= 10);
}

#[test]
fn reproduces_opensim_check_points_within_fit_tolerance() {
    let m = model();
    let mut out = LegMuscles::default();
    let (mut worst_arm, mut worst_w, mut worst_cos) = (0.0f64, 0.0f64, 0.0f64);
    let mut compared = 0;
    for c in m.checks() {
        let clamped = m.evaluate(
            c.leg,
            &c.q_rad,
            QuadricepsLine::PerMuscle,
            &Scaling::NONE,
            &mut out,
        );
        assert_eq!(clamped, 0, "check states lie inside the fitted ranges");
        for (i, arms, u, cos) in &c.values {
            let s = &out.states[*i];
            for (fitted, exact) in s.moment_arms_m.iter().zip(arms.iter()) {
                if exact.is_finite() {
                    worst_arm = worst_arm.max((fitted - exact).abs());
                    compared += 1;
                }
            }
            if u.is_finite() {
                worst_w = worst_w.max((s.knee_frontal_moment_arm_m - cos * u).abs());
                worst_cos = worst_cos.max((s.knee_axial_cosine - cos).abs());
            }
        }
    }
    assert!(compared > 1000, "{compared}");
    eprintln!(
        "check points: {compared} moment arms, worst {:.3} mm; worst w {:.3} mm; worst c {:.4}",
        worst_arm * 1e3,
        worst_w * 1e3,
        worst_cos
    );
    // The export's held-out targets: moment arms max 2 mm; the knee line's w max 2 mm and c
    // max 0.055 (rect_fem at its conditional path point, models/README.md).
    assert!(worst_arm <= 0.002, "worst moment-arm error {worst_arm} m");
    assert!(
        worst_w <= 0.002,
        "worst frontal moment arm error {worst_w} m"
    );
    assert!(worst_cos <= 0.055, "worst axial cosine error {worst_cos}");
}

#[test]
fn signs_follow_gait2392() {
    let m = model();
    let mut out = LegMuscles::default();
    // Mid-stance-like pose: hip 10° flexed, knee 20° flexed, ankle 5° dorsiflexed.
    let q = [0.17, 0.0, 0.0, -0.35, 0.09];
    for leg in Leg::BOTH {
        m.evaluate(leg, &q, QuadricepsLine::PerMuscle, &Scaling::NONE, &mut out);
        let sfx = if leg == Leg::Right { "_r" } else { "_l" };
        let s = |n: &str| *state(&m, leg, &out, &format!("{n}{sfx}"));
        for ext in ["vas_med", "vas_int", "vas_lat", "rect_fem"] {
            assert!(s(ext).moment_arms_m[KNEE] > 0.0, "{ext} extends the knee");
        }
        for flex in [
            "semimem", "semiten", "bifemlh", "bifemsh", "med_gas", "lat_gas",
        ] {
            assert!(s(flex).moment_arms_m[KNEE] < 0.0, "{flex} flexes the knee");
        }
        assert!(s("soleus").moment_arms_m[4] < 0.0, "soleus plantarflexes");
        for g in ["glut_med1", "glut_med2", "glut_med3"] {
            assert!(s(g).moment_arms_m[1] < 0.0, "{g} abducts");
        }
        for med in ["semimem", "semiten", "grac"] {
            assert!(s(med).knee_medial_offset_m > 0.0, "{med} passes medially");
        }
        for lat in ["bifemlh", "bifemsh", "tfl"] {
            assert!(s(lat).knee_medial_offset_m < 0.0, "{lat} passes laterally");
        }
        assert!(s("vas_med").knee_medial_offset_m > s("vas_lat").knee_medial_offset_m);
        for name in ["vas_lat", "semimem", "med_gas"] {
            assert!(
                s(name).knee_axial_cosine > 0.5,
                "{name} compresses the knee"
            );
        }
        // Where the line is steep, w = c·u carries u's side.
        for name in ["semimem", "grac", "med_gas"] {
            assert!(s(name).knee_frontal_moment_arm_m > 0.0, "{name}");
        }
        for name in ["bifemlh", "tfl", "lat_gas"] {
            assert!(s(name).knee_frontal_moment_arm_m < 0.0, "{name}");
        }
    }
}

#[test]
fn left_and_right_are_anatomically_equal() {
    let m = model();
    let (mut right, mut left) = (LegMuscles::default(), LegMuscles::default());
    for q in [
        [0.0; 5],
        [0.5, -0.2, 0.3, -1.2, 0.2],
        [-0.3, 0.15, -0.2, -0.1, -0.4],
    ] {
        m.evaluate(
            Leg::Right,
            &q,
            QuadricepsLine::PerMuscle,
            &Scaling::NONE,
            &mut right,
        );
        m.evaluate(
            Leg::Left,
            &q,
            QuadricepsLine::PerMuscle,
            &Scaling::NONE,
            &mut left,
        );
        for (i, r) in m.muscles(Leg::Right).iter().enumerate() {
            let twin = r.name.trim_end_matches("_r").to_string() + "_l";
            let l = state(&m, Leg::Left, &left, &twin);
            let a = &right.states[i];
            for j in 0..5 {
                assert!(
                    (a.moment_arms_m[j] - l.moment_arms_m[j]).abs() < 1e-3,
                    "{} {j}",
                    r.name
                );
            }
            assert!(
                (a.knee_medial_offset_m - l.knee_medial_offset_m).abs() < 1e-3,
                "{}",
                r.name
            );
        }
    }
}

#[test]
fn patellar_tendon_option_gives_the_quadriceps_one_line() {
    let m = model();
    let mut own = LegMuscles::default();
    let mut tendon = LegMuscles::default();
    let q = [0.1, 0.0, 0.0, -0.5, 0.0];
    m.evaluate(
        Leg::Right,
        &q,
        QuadricepsLine::PerMuscle,
        &Scaling::NONE,
        &mut own,
    );
    m.evaluate(
        Leg::Right,
        &q,
        QuadricepsLine::PatellarTendon,
        &Scaling::NONE,
        &mut tendon,
    );
    let quads: Vec<usize> = (0..own.count)
        .filter(|&i| m.muscles(Leg::Right)[i].group == MuscleGroup::Quadriceps)
        .collect();
    assert_eq!(quads.len(), 4);
    let u0 = tendon.states[quads[0]].knee_medial_offset_m;
    assert!(
        quads
            .iter()
            .all(|&i| (tendon.states[i].knee_medial_offset_m - u0).abs() < 1e-15)
    );
    let f: f64 = quads
        .iter()
        .map(|&i| own.states[i].max_isometric_force_n)
        .sum();
    let mean: f64 = quads
        .iter()
        .map(|&i| own.states[i].max_isometric_force_n * own.states[i].knee_medial_offset_m)
        .sum::<f64>()
        / f;
    assert!((u0 - mean).abs() < 1e-12);
    let c0 = tendon.states[quads[0]].knee_axial_cosine;
    assert!((tendon.states[quads[0]].knee_frontal_moment_arm_m - c0 * u0).abs() < 1e-15);
    // Everything else is untouched.
    let semimem = m
        .muscles(Leg::Right)
        .iter()
        .position(|x| x.name == "semimem_r")
        .unwrap();
    assert_eq!(own.states[semimem], tendon.states[semimem]);
}

#[test]
fn scaling_multiplies_by_segment_ratios() {
    let m = model();
    let base = *m.segments(Leg::Right);
    let subject = SegmentLengths {
        thigh_length_m: base.thigh_length_m * 1.1,
        shank_length_m: base.shank_length_m * 0.9,
    };
    let s = Scaling::from_lengths(&base, &subject);
    let (mut a, mut b) = (LegMuscles::default(), LegMuscles::default());
    let q = [0.2, 0.0, 0.0, -0.3, 0.1];
    m.evaluate(
        Leg::Right,
        &q,
        QuadricepsLine::PerMuscle,
        &Scaling::NONE,
        &mut a,
    );
    m.evaluate(Leg::Right, &q, QuadricepsLine::PerMuscle, &s, &mut b);
    let i = m
        .muscles(Leg::Right)
        .iter()
        .position(|x| x.name == "semimem_r")
        .unwrap();
    assert!((b.states[i].moment_arms_m[0] - 1.1 * a.states[i].moment_arms_m[0]).abs() < 1e-12);
    assert!(
        (b.states[i].moment_arms_m[KNEE] - 1.0 * a.states[i].moment_arms_m[KNEE]).abs() < 1e-12
    );
    assert!(
        (b.states[i].knee_medial_offset_m - 0.9 * a.states[i].knee_medial_offset_m).abs() < 1e-12
    );
    assert_eq!(b.states[i].knee_axial_cosine, a.states[i].knee_axial_cosine);
}

#[test]
fn malformed_models_give_clear_errors() {
    let good = EMBEDDED_MODEL;
    let cases: Vec<(String, &str)> = vec![
        ("{".to_string(), "line"),
        (
            good.replacen("genu-muscle-model/2", "genu-muscle-model/9", 1),
            "format",
        ),
        (good[..good.len() / 2].to_string(), "EOF"),
        (
            good.replacen("\"leg\": \"right\"", "\"leg\": \"middle\"", 1),
            "leg",
        ),
        (
            good.replacen(
                "\"hip_flexion\",\"hip_adduction\"",
                "\"hip_flexion\",\"hip_abduction\"",
                1,
            ),
            "coordinates",
        ),
        (
            good.replacen(
                "\"max_isometric_force_n\": 819",
                "\"max_isometric_force_n\": -819",
                1,
            ),
            "max_isometric_force_n",
        ),
        (
            "{\"format\": \"genu-muscle-model/2\"}".to_string(),
            "missing field",
        ),
    ];
    for (text, expect) in cases {
        assert_ne!(text, good, "the corruption for {expect:?} did not apply");
        let Err(err) = MuscleModel::from_json(&text, "bad.json") else {
            panic!("a model corrupted at {expect:?} loaded");
        };
        let err = err.to_string();
        assert!(err.contains("bad.json"), "{err}");
        assert!(err.contains(expect), "expected {expect:?} in: {err}");
    }
    let Err(err) = MuscleModel::from_file(std::path::Path::new("/nonexistent/model.json")) else {
        panic!("a missing file loaded");
    };
    let err = err.to_string();
    assert!(err.contains("/nonexistent/model.json"), "{err}");
}

/// A `/1` model: one knee-only muscle per leg.
fn small_model_json() -> String {
    // One knee-only muscle per leg: r = 0.04 + 0.01·x, u = 0.02, c = 0.9 − 0.05·x², where
    // x = (q − (−0.5))/0.5 normalises knee_angle over [−1, 0].
    let muscle = |name: &str, leg: &str| {
        format!(
            r#"{{"name":"{name}","leg":"{leg}","group":"quadriceps","max_isometric_force_n":1000,
            "crosses":["knee_angle"],
            "moment_arms":{{"knee_angle":{{"vars":["knee_angle"],"center":[-0.5],"half_range":[0.5],"exponents":[[0],[1]],"coefficients":[0.04,0.01]}}}},
            "knee_line":{{"medial_offset_m":{{"vars":["knee_angle"],"center":[-0.5],"half_range":[0.5],"exponents":[[0]],"coefficients":[0.02]}},
                          "axial_cosine":{{"vars":["knee_angle"],"center":[-0.5],"half_range":[0.5],"exponents":[[0],[2]],"coefficients":[0.9,-0.05]}},
                          "frontal_moment_arm_m":{{"vars":["knee_angle"],"center":[-0.5],"half_range":[0.5],"exponents":[[0]],"coefficients":[0.018]}}}}}}"#
        )
    };
    format!(
        r#"{{"format":"genu-muscle-model/1","provenance":{{}},
        "coordinates":["hip_flexion","hip_adduction","hip_rotation","knee_angle","ankle_angle"],
        "segments":{{"right":{{"thigh_length_m":0.4,"shank_length_m":0.4}},"left":{{"thigh_length_m":0.4,"shank_length_m":0.4}}}},
        "muscles":[{},{}]}}"#,
        muscle("vas_r", "right"),
        muscle("vas_l", "left")
    )
}

#[test]
fn small_model_evaluates_exactly() {
    let text = small_model_json();
    let m = MuscleModel::from_json(&text, "small").unwrap();
    let mut out = LegMuscles::default();
    m.evaluate(
        Leg::Left,
        &[0.0, 0.0, 0.0, -0.25, 0.0],
        QuadricepsLine::PerMuscle,
        &Scaling::NONE,
        &mut out,
    );
    let s = out.states[0];
    // x = 0.5
    assert!((s.moment_arms_m[KNEE] - 0.045).abs() < 1e-15);
    assert!((s.knee_medial_offset_m - 0.02).abs() < 1e-15);
    assert!((s.knee_axial_cosine - (0.9 - 0.05 * 0.25)).abs() < 1e-15);
    assert!((s.knee_frontal_moment_arm_m - 0.018).abs() < 1e-15);
    assert_eq!(s.moment_arms_m[0], 0.0);
    assert_eq!(out.count, 1);
    // Outside the fitted knee range [−1, 0] rad the value is held at the edge and flagged.
    let clamped = m.evaluate(
        Leg::Right,
        &[0.0, 0.0, 0.0, -2.0, 0.0],
        QuadricepsLine::PerMuscle,
        &Scaling::NONE,
        &mut out,
    );
    assert_eq!(clamped, 1 << KNEE);
    assert!((out.states[0].moment_arms_m[KNEE] - 0.03).abs() < 1e-15);
    assert_eq!(
        m.evaluate(
            Leg::Right,
            &[f64::NAN; 5],
            QuadricepsLine::PerMuscle,
            &Scaling::NONE,
            &mut out
        ),
        0b11111
    );
    assert!(out.states[0].moment_arms_m[KNEE].is_finite());
    // A normalisation that disagrees with the rest is refused.
    let clash = text.replacen(
        "\"center\":[-0.5],\"half_range\":[0.5],\"exponents\":[[0],[1]]",
        "\"center\":[-0.4],\"half_range\":[0.5],\"exponents\":[[0],[1]]",
        1,
    );
    let err = MuscleModel::from_json(&clash, "clash")
        .unwrap_err()
        .to_string();
    assert!(err.contains("normalisation"), "{err}");
}

// ---------------------------------------------------------------- lengths

fn muscle_index(m: &MuscleModel, leg: Leg, name: &str) -> usize {
    m.muscles(leg).iter().position(|x| x.name == name).unwrap()
}

#[test]
fn lengths_match_opensim_at_check_points() {
    let m = model();
    assert!(m.has_physiology());
    let mut out = LegMuscles::default();
    let (mut worst, mut compared) = (0.0f64, 0);
    for c in m.checks() {
        m.evaluate(
            c.leg,
            &c.q_rad,
            QuadricepsLine::PerMuscle,
            &Scaling::NONE,
            &mut out,
        );
        for ((i, ..), exact) in c.values.iter().zip(&c.musculotendon_length_m) {
            worst = worst.max((out.states[*i].musculotendon_length_m - exact).abs());
            compared += 1;
        }
    }
    assert_eq!(compared, 32 * 43);
    eprintln!(
        "check points: {compared} lengths, worst {:.3} mm",
        worst * 1e3
    );
    // The export's held-out target: max 2 mm (models/README.md).
    assert!(worst <= 0.002, "worst l_MT error {worst} m");
}

/// −∂l_MT/∂q of the fitted length, by central differences, against the fitted moment arms.
/// The two are fitted independently, each to ≤ 2 mm of its own quantity; a low-degree length
/// fit that meets its target can still have a derivative several mm off (models/README.md).
#[test]
fn length_derivative_agrees_with_moment_arms() {
    let m = model();
    let (mut plus, mut minus, mut at) = Default::default();
    let h = 1e-6;
    let mut diffs = Vec::new();
    for c in m.checks() {
        let eval = |q: &[f64; 5], out: &mut LegMuscles| {
            m.evaluate(c.leg, q, QuadricepsLine::PerMuscle, &Scaling::NONE, out)
        };
        eval(&c.q_rad, &mut at);
        for j in 0..5 {
            let (mut qp, mut qm) = (c.q_rad, c.q_rad);
            qp[j] += h;
            qm[j] -= h;
            assert_eq!(eval(&qp, &mut plus) | eval(&qm, &mut minus), 0);
            for (i, muscle) in m.muscles(c.leg).iter().enumerate() {
                if muscle.crosses_mask & (1 << j) != 0 {
                    let dl = (plus.states[i].musculotendon_length_m
                        - minus.states[i].musculotendon_length_m)
                        / (2.0 * h);
                    diffs.push((-dl - at.states[i].moment_arms_m[j]).abs());
                }
            }
        }
    }
    diffs.sort_by(f64::total_cmp);
    let (median, max) = (diffs[diffs.len() / 2], diffs[diffs.len() - 1]);
    eprintln!(
        "−dL/dq vs r over {} values: median {:.3} mm, max {:.3} mm",
        diffs.len(),
        median * 1e3,
        max * 1e3
    );
    assert!(median <= 0.001, "median {median} m");
    assert!(max <= 0.012, "max {max} m");
}

#[test]
fn lengths_are_skipped_when_not_asked_for() {
    let m = model();
    let mut out = LegMuscles::default();
    let q = [0.1, 0.0, 0.0, -0.3, 0.1];
    let selected = MuscleOutputs {
        coordinates: 0b1_1011,
        medial_offset: false,
    };
    let (r, p, s) = (QuadricepsLine::PerMuscle, Scaling::NONE, Leg::Right);
    m.evaluate_selected(s, &q, r, &p, selected, &mut out);
    assert!(
        out.as_slice()
            .iter()
            .all(|x| x.musculotendon_length_m.is_nan())
    );
    let without = out.states;
    m.evaluate_with_lengths(s, &q, r, &p, selected, &mut out);
    assert!(
        out.as_slice()
            .iter()
            .all(|x| x.musculotendon_length_m > 0.0)
    );
    // Everything else is the same as without lengths.
    for (a, b) in without.iter().zip(out.states.iter()).take(out.count) {
        assert_eq!(
            a.moment_arms_m.map(f64::to_bits),
            b.moment_arms_m.map(f64::to_bits)
        );
        assert_eq!(a.knee_frontal_moment_arm_m, b.knee_frontal_moment_arm_m);
    }
    m.evaluate(s, &q, r, &p, &mut out);
    let full = out.states[muscle_index(&m, s, "med_gas_r")].musculotendon_length_m;
    m.evaluate_with_lengths(s, &q, r, &p, selected, &mut out);
    assert_eq!(
        full,
        out.states[muscle_index(&m, s, "med_gas_r")].musculotendon_length_m
    );
}

#[test]
fn physiology_parameters_come_from_the_model() {
    let m = model();
    let gas = &m.muscles(Leg::Left)[muscle_index(&m, Leg::Left, "med_gas_l")];
    let t = gas.thelen2003.unwrap();
    // gait2392_thelen2003muscle.osim, med_gas_l.
    assert_eq!(t.optimal_fiber_length_m, 0.06);
    assert_eq!(t.tendon_slack_length_m, 0.39);
    assert_eq!(t.max_contraction_velocity_per_s, 10.0);
    assert_eq!(
        (t.af, t.flen, t.kshape_active, t.kshape_passive),
        (0.3, 1.8, 0.5, 4.0)
    );
    assert!(m.muscles(Leg::Right).iter().all(|x| x.thelen2003.is_some()));
}

/// The model with the first muscle's `musculotendon_length_m` removed.
fn without_first_length(good: &str) -> String {
    let mut doc: serde_json::Value = serde_json::from_str(good).unwrap();
    let first = &mut doc["muscles"][0];
    first
        .as_object_mut()
        .unwrap()
        .remove("musculotendon_length_m");
    doc.to_string()
}

#[test]
fn version_1_files_load_without_physiology_and_version_2_requires_it() {
    // The small /1 model of small_model_evaluates_exactly, rebuilt here.
    let good = EMBEDDED_MODEL;
    let v1 = MuscleModel::from_json(&small_model_json(), "v1").unwrap();
    assert!(!v1.has_physiology());
    let mut out = LegMuscles::default();
    v1.evaluate(
        Leg::Right,
        &[0.0; 5],
        QuadricepsLine::PerMuscle,
        &Scaling::NONE,
        &mut out,
    );
    assert!(out.states[0].musculotendon_length_m.is_nan());
    assert!(v1.muscles(Leg::Right)[0].thelen2003.is_none());
    let cases = [
        (
            good.replacen("\"thelen2003\"", "\"thelen2003_x\"", 1),
            "unknown field",
        ),
        (
            without_first_length(good),
            "musculotendon_length_m: missing",
        ),
        (
            good.replacen(
                "\"optimal_fiber_length_m\": ",
                "\"optimal_fiber_length_m\": -",
                1,
            ),
            "thelen2003: optimal_fiber_length_m",
        ),
        (good.replacen("\"flen\": 1.", "\"flen\": 0.", 1), "flen"),
        (
            good.replacen("genu-muscle-model/2", "genu-muscle-model/1", 1),
            "set \"format\" to \"genu-muscle-model/2\"",
        ),
    ];
    for (text, expect) in cases {
        assert_ne!(text, good, "the corruption for {expect:?} did not apply");
        let err = MuscleModel::from_json(&text, "bad.json")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("bad.json") && err.contains(expect),
            "expected {expect:?} in: {err}"
        );
        if expect != "unknown field" {
            assert!(
                err.contains("muscle glut_med1_r"),
                "names the muscle: {err}"
            );
        }
    }
}

// ---------------------------------------------------------------- Thelen 2003 curves

/// med_gas_r's parameters in gait2392_thelen2003muscle.osim.
fn med_gas() -> Thelen2003 {
    Thelen2003 {
        optimal_fiber_length_m: 0.06,
        tendon_slack_length_m: 0.39,
        pennation_angle_at_optimal_rad: 0.29670597,
        max_contraction_velocity_per_s: 10.0,
        kshape_active: 0.5,
        kshape_passive: 4.0,
        fmax_muscle_strain: 0.6,
        fmax_tendon_strain: 0.033,
        af: 0.3,
        flen: 1.8,
        fv_linear_extrap_threshold: 0.95,
        maximum_pennation_angle_rad: 1.4706289056333368,
    }
}

#[test]
fn curves_have_their_defining_values() {
    use physiology::*;
    let p = med_gas();
    p.validate().unwrap();
    assert_eq!(active_force_length(&p, 1.0), 1.0);
    assert_eq!(force_velocity(&p, 0.0), 1.0);
    assert_eq!(passive_force_length(&p, 1.0), 0.0);
    assert!((passive_force_length(&p, 1.0 + p.fmax_muscle_strain) - 1.0).abs() < 1e-12);
    assert_eq!(force_velocity(&p, -1.0), 0.0);
    assert_eq!(force_velocity(&p, -3.0), 0.0);
    // Continuity at 0 and where the eccentric branch turns linear (fV = 0.95·Flen).
    let e = 1e-9;
    assert!(
        (force_velocity(&p, e) - 1.0).abs() < 1e-7 && (force_velocity(&p, -e) - 1.0).abs() < 1e-7
    );
    let k = (2.0 + 2.0 / p.af) / (p.flen - 1.0);
    let f = p.fv_linear_extrap_threshold * p.flen;
    let v0 = (f - 1.0) / (k * (p.flen - f));
    assert!((force_velocity(&p, v0 - e) - force_velocity(&p, v0 + e)).abs() < 1e-7);
    // Thelen's eccentric slope at 0 is twice the concentric one: 2(1 + 1/A_f) against 1 + 1/A_f.
    let h = 1e-7;
    let (conc, ecc) = (
        (1.0 - force_velocity(&p, -h)) / h,
        (force_velocity(&p, h) - 1.0) / h,
    );
    assert!((conc - (1.0 + 1.0 / p.af)).abs() < 1e-4 && (ecc - 2.0 * conc).abs() < 1e-3);
}

/// Values OpenSim 4.6 prints for med_gas_r (`Thelen2003Muscle::printCurveToCSVFile`, a = 1;
/// six significant digits, inputs included, hence the tolerances).
#[test]
fn curves_match_opensim() {
    use physiology::*;
    let p = med_gas();
    for (l, fal) in [
        (0.0, 0.135335),
        (0.40404, 0.491479),
        (0.808081, 0.928982),
        (1.21212, 0.91394),
        (1.61616, 0.467989),
    ] {
        assert!((active_force_length(&p, l) - fal).abs() < 1e-5, "fL({l})");
    }
    for (l, fpe) in [
        (0.94, 0.0),
        (1.01273, 0.00165215),
        (1.30364, 0.122586),
        (1.59455, 0.963623),
    ] {
        assert!((passive_force_length(&p, l) - fpe).abs() < 5e-5, "fPE({l})");
    }
    for (v, fv) in [
        (-1.2, 0.0),
        (-0.715152, 0.0841791),
        (-0.230303, 0.435429),
        (0.0121212, 1.09286),
        (0.254545, 1.5871),
        (0.618182, 1.69606),
        (0.739394, 1.71123),
        (1.2, 1.76175),
    ] {
        assert!(
            (force_velocity(&p, v) - fv).abs() < 5e-5,
            "fV({v}) = {} not {fv}",
            force_velocity(&p, v)
        );
    }
}

/// OpenSim 4.6's `calcInextensibleTendonActiveFiberForce(state, 1)` for med_gas_r at poses
/// of gait2392 (l_MT and l̇_MT from `getLength`, `getLengtheningSpeed`): F / F0.
#[test]
fn strength_matches_opensim_rigid_tendon_force() {
    let p = med_gas();
    for (l_mt, v_mt, f_over_f0) in [
        (0.4507072309249722, 0.0, 0.9552753443705622),
        (
            0.4529950888019784,
            -0.003692141171138738,
            0.9240323654346837,
        ),
        (
            0.41913914835591437,
            -0.06830490120692129,
            0.4009364197363867,
        ),
        (0.4679307733791199, 0.11648529948676707, 1.204543095199341),
        (0.4690838624976325, 0.2282364682706025, 1.2535599140504918),
        (0.4507072309249722, -0.37025844583612094, 0.1306886952370388),
    ] {
        let s = physiology::strength(&p, 1558.0, l_mt, v_mt);
        assert!(!s.length_clamped && !s.velocity_clamped);
        assert!(
            (s.active_n / 1558.0 - f_over_f0).abs() < 1e-6,
            "{l_mt} {v_mt}: {}",
            s.active_n / 1558.0
        );
    }
}

#[test]
fn curves_are_monotonic_where_they_should_be() {
    use physiology::*;
    let p = med_gas();
    let grid = |lo: f64, hi: f64| (0..=400).map(move |i| lo + (hi - lo) * f64::from(i) / 400.0);
    let rising = |f: &dyn Fn(f64) -> f64, lo, hi| {
        grid(lo, hi)
            .zip(grid(lo, hi).skip(1))
            .all(|(a, b)| f(b) >= f(a))
    };
    assert!(rising(&|l| active_force_length(&p, l), 0.3, 1.0));
    assert!(rising(&|l| -active_force_length(&p, l), 1.0, 2.0));
    assert!(rising(&|l| passive_force_length(&p, l), 0.3, 2.0));
    assert!(rising(&|v| force_velocity(&p, v), -1.5, 1.5));
    // Fibre length rises with l_MT, and pennation falls.
    assert!(rising(&|l| fiber_length(&p, l).normalized, 0.41, 0.5));
    assert!(rising(&|l| fiber_length(&p, l).cos_pennation, 0.41, 0.5));
}

#[test]
fn fiber_length_clamps_out_of_domain_paths() {
    use physiology::*;
    let p = med_gas();
    let short = fiber_length(&p, 0.3);
    assert!(short.clamped && short.normalized > 0.0 && short.cos_pennation > 0.0);
    let long = fiber_length(&p, 10.0);
    assert!(long.clamped && long.normalized == MAX_NORMALIZED_FIBER_LENGTH);
    let nan = fiber_length(&p, f64::NAN);
    assert!(nan.clamped && nan.normalized == 1.0);
    let fine = fiber_length(&p, 0.4507072309249722);
    assert!(!fine.clamped && (fine.normalized - 1.053181).abs() < 1e-5);
    let (v, clamped) = normalized_fiber_velocity(&p, &fine, 100.0);
    assert!(clamped && v == MAX_NORMALIZED_FIBER_SPEED);
}

mod proptests {
    use super::*;
    use proptest::prelude::*;

    fn parameters() -> impl Strategy<Value = Thelen2003> {
        (
            (0.01f64..0.6, 0.0f64..0.5, 0.0f64..0.5, 1.0f64..20.0),
            (
                0.1f64..1.0,
                1.0f64..8.0,
                0.2f64..1.0,
                0.1f64..1.0,
                1.05f64..2.0,
                0.0f64..1.0,
            ),
        )
            .prop_map(
                |((l0, lts, alpha, vmax), (ka, kp, e0, af, flen, t))| Thelen2003 {
                    optimal_fiber_length_m: l0,
                    tendon_slack_length_m: lts,
                    pennation_angle_at_optimal_rad: alpha,
                    max_contraction_velocity_per_s: vmax,
                    kshape_active: ka,
                    kshape_passive: kp,
                    fmax_muscle_strain: e0,
                    fmax_tendon_strain: 0.033,
                    af,
                    flen,
                    // strictly between 1/flen and 1, as `validate` requires
                    fv_linear_extrap_threshold: 1.0 / flen + (1.0 - 1.0 / flen) * (0.01 + 0.98 * t),
                    maximum_pennation_angle_rad: 1.4706289056333368,
                },
            )
    }

    proptest! {
        #[test]
        fn strength_is_finite_and_bounded(
            p in parameters(),
            f0 in 1.0f64..10_000.0,
            l_mt in prop::num::f64::NORMAL | prop::num::f64::ZERO | prop::num::f64::SUBNORMAL,
            v_mt in prop::num::f64::NORMAL | prop::num::f64::ZERO,
        ) {
            prop_assert!(p.validate().is_ok());
            let s = physiology::strength(&p, f0, l_mt, v_mt);
            for x in [s.active_n, s.passive_n, s.normalized_fiber_length, s.normalized_fiber_velocity, s.cos_pennation] {
                prop_assert!(x.is_finite(), "{s:?}");
            }
            prop_assert!(s.active_n >= 0.0 && s.passive_n >= 0.0);
            prop_assert!(s.active_n <= f0 * physiology::max_force_velocity(&p) * (1.0 + 1e-12), "{s:?}");
        }

        #[test]
        fn strength_is_finite_for_gait_ranges(
            l_mt in 0.0f64..1.0,
            v_mt in -2.0f64..2.0,
        ) {
            let s = physiology::strength(&med_gas(), 1558.0, l_mt, v_mt);
            prop_assert!(s.active_n.is_finite() && s.passive_n.is_finite());
            prop_assert!(s.active_n <= 1558.0 * physiology::max_force_velocity(&med_gas()));
        }
    }
}

#[test]
fn thelen2003_with_a_model_without_physiology_is_an_error_naming_the_fix() {
    use crate::config::{Config, MusclePhysiology};
    use crate::static_opt::{StaticOptError, StaticOptimisation};
    let v1 = MuscleModel::from_json(&small_model_json(), "v1").unwrap();
    let mut cfg = Config::default();
    cfg.solver.muscle_physiology = MusclePhysiology::Thelen2003;
    let err = StaticOptimisation::new(&cfg, v1.clone()).err().unwrap();
    assert!(matches!(err, StaticOptError::NoPhysiology), "{err}");
    // `ideal` is fine with it.
    assert!(StaticOptimisation::new(&Config::default(), v1).is_ok());
    // Through the config file: the key, its line and the fix.
    let dir = std::env::temp_dir().join(format!("genu-flv-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("v1.json"), small_model_json()).unwrap();
    let text = "[subject]\nmass_kg = 70\nmodel = \"v1.json\"\n\n[solver]\nmuscle_physiology = \"thelen2003\"\n";
    let cfg = Config::from_toml(text, "genu.toml").unwrap();
    let msg = cfg
        .load_muscle_model(text, "genu.toml", Some(&dir))
        .unwrap_err()
        .to_string();
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(
        msg.contains("genu.toml:6")
            && msg.contains("solver.muscle_physiology")
            && msg.contains("genu-muscle-model/2")
            && msg.contains("\"ideal\""),
        "{msg}"
    );
}

#[test]
fn the_upper_gluteus_maximus_routed_along_the_band_takes_the_tfls_knee_line() {
    let m = model();
    let q = [0.3, -0.05, 0.0, -0.4, 0.1];
    for leg in Leg::BOTH {
        let mut out = LegMuscles::default();
        m.evaluate(leg, &q, QuadricepsLine::PerMuscle, &Scaling::NONE, &mut out);
        let before = out.clone();
        route_iliotibial_band(m.muscles(leg), &mut out);
        let index = |prefix: &str| {
            m.muscles(leg)
                .iter()
                .position(|mu| mu.name.starts_with(prefix))
                .expect("gait2392 has it")
        };
        let tfl = out.states[index("tfl_")];
        assert!(
            tfl.knee_frontal_moment_arm_m < -0.02,
            "the band passes laterally"
        );
        for upper in ["glut_max1_", "glut_max2_"] {
            let (s, was) = (out.states[index(upper)], before.states[index(upper)]);
            assert_eq!(
                was.knee_axial_cosine, 0.0,
                "{upper} ends on the femur in gait2392"
            );
            assert_eq!(s.moment_arms_m[KNEE], tfl.moment_arms_m[KNEE]);
            assert_eq!(s.knee_axial_cosine, tfl.knee_axial_cosine);
            assert_eq!(s.knee_frontal_moment_arm_m, tfl.knee_frontal_moment_arm_m);
            // Its hip moment arms are its own.
            assert_eq!(s.moment_arms_m[..KNEE], was.moment_arms_m[..KNEE]);
        }
        // The lower bundle and every other muscle are untouched.
        for (i, (s, was)) in out.as_slice().iter().zip(before.as_slice()).enumerate() {
            let name = &m.muscles(leg)[i].name;
            if !(name.starts_with("glut_max1_") || name.starts_with("glut_max2_")) {
                assert_eq!(s, was, "{name}");
            }
        }
    }
}
