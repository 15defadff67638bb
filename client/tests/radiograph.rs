//! The radiograph models against the study's reported behaviour (Asseln et al. 2020), on
//! legs built for a neutral alignment and 2–8° of varus and valgus, plus the example files in
//! `data/radiograph/` and the `genu radiograph` command end to end.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;
use std::process::Command;

use genu_client::offline::radiograph::construct::{self, LegShape};
use genu_client::offline::radiograph::{Model, Radiograph, Side, Stance, evaluate, landmarks};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn leg(varus_deg: f64) -> Radiograph {
    construct::build(LegShape {
        side: Side::Right,
        mass_kg: 80.0,
        height_m: 1.75,
        varus_deg,
    })
}

fn medial_ratio(model: Model, stance: Stance, varus_deg: f64) -> f64 {
    let r = evaluate(&leg(varus_deg), model, stance).unwrap();
    r.medial_ratio_pct.unwrap()
}

/// The varus angle where the medial ratio crosses 50 %, by bisection on built legs.
fn balance_deg(model: Model) -> f64 {
    let (mut lo, mut hi) = (-8.0, 8.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if medial_ratio(model, Stance::TwoLeg, mid) < 50.0 {
            lo = mid
        } else {
            hi = mid
        }
    }
    0.5 * (lo + hi)
}

/// The study's nine patients (Table 2): name, side, mass, height, varus (valgus negative).
const PATIENTS: [(&str, Side, f64, f64, f64); 9] = [
    ("K1L", Side::Left, 105.0, 1.77, 3.0),
    ("K2L", Side::Left, 92.0, 1.71, 5.0),
    ("K3R", Side::Right, 97.9, 1.75, 3.5),
    ("K4R", Side::Right, 100.6, 1.70, -4.5),
    ("K5R", Side::Right, 96.0, 1.75, 1.0),
    ("K6L", Side::Left, 83.0, 1.74, -4.0),
    ("K7L", Side::Left, 69.1, 1.66, 6.5),
    ("K8L", Side::Left, 79.0, 1.74, 4.0),
    ("K9L", Side::Left, 109.1, 1.66, 7.0),
];

fn example_files() -> Vec<(String, String)> {
    let header = |what: &str| {
        format!(
            "{what}\nBuilt by genu's leg construction (client/src/offline/radiograph/construct.rs), not read off a radiograph:\n\
             a typical knee of this size and alignment (data/radiograph/README.md). Regenerate with\n\
             GENU_WRITE_RADIOGRAPH=1 cargo test -p genu-client --test radiograph."
        )
    };
    let mut files = vec![(
        "neutral.toml".to_string(),
        construct::to_toml(
            &leg(0.0),
            0.15,
            &header("A neutral right leg: 80 kg, 1.75 m, 0° mechanical axis."),
        ),
    )];
    for (name, side, mass_kg, height_m, varus_deg) in PATIENTS {
        let mut r = construct::build(LegShape {
            side,
            mass_kg,
            height_m,
            varus_deg,
        });
        r.patient = Some(name.to_string());
        let what = format!(
            "The study's patient {name} (Asseln et al. 2020, Table 2): {} leg, {mass_kg} kg, {height_m} m, {:.1}° {}.",
            side.name(),
            varus_deg.abs(),
            if varus_deg >= 0.0 { "varus" } else { "valgus" }
        );
        files.push((
            format!("{name}.toml"),
            construct::to_toml(&r, 0.15, &header(&what)),
        ));
    }
    files
}

#[test]
fn data_radiograph_files_are_their_construction() {
    let dir = repo().join("data/radiograph");
    for (name, text) in example_files() {
        let path = dir.join(&name);
        if std::env::var_os("GENU_WRITE_RADIOGRAPH").is_some() {
            std::fs::write(&path, &text).unwrap();
        }
        let on_disk = std::fs::read_to_string(&path).unwrap_or_default();
        assert_eq!(
            on_disk, text,
            "{name} differs from its construction; regenerate (see its header)"
        );
    }
}

#[test]
fn two_leg_medial_ratio_rises_with_varus_and_balances_near_the_studys_angles() {
    let angles = [-8.0, -6.0, -4.0, -2.0, 0.0, 2.0, 4.0, 6.0, 8.0];
    let mut table = String::from("varus°  Kettelkamp medial %  Minns medial %\n");
    for model in [Model::Kettelkamp, Model::Minns] {
        let ratios: Vec<f64> = angles
            .iter()
            .map(|&a| medial_ratio(model, Stance::TwoLeg, a))
            .collect();
        for pair in ratios.windows(2) {
            assert!(
                pair[1] >= pair[0],
                "{model:?}: medial ratio falls with varus: {ratios:?}"
            );
        }
        assert!(
            ratios[0] < 50.0 && ratios[8] > 50.0,
            "{model:?}: {ratios:?}"
        );
    }
    for a in angles {
        table.push_str(&format!(
            "{a:+5.1}  {:>19.1}  {:>14.1}\n",
            medial_ratio(Model::Kettelkamp, Stance::TwoLeg, a),
            medial_ratio(Model::Minns, Stance::TwoLeg, a)
        ));
    }
    let (k, m) = (balance_deg(Model::Kettelkamp), balance_deg(Model::Minns));
    println!(
        "{table}balance: Kettelkamp {k:.2}° varus (study 1.8°), Minns {m:.2}° varus (study 3.2°)"
    );
    // Our legs stand with the ankle under the hip and a knee symmetric about G, so both
    // models balance about 1.7° short of the study's regression lines; the gap between the
    // models (the patellar tendon's lateral pull in Minns) is the study's 1.4° to within 0.5°.
    assert!((k - 1.8).abs() < 2.0, "Kettelkamp balances at {k:.2}°");
    assert!((m - 3.2).abs() < 2.0, "Minns balances at {m:.2}°");
    assert!(
        ((m - k) - 1.4).abs() < 0.5,
        "Minns − Kettelkamp = {:.2}°",
        m - k
    );
}

#[test]
fn one_leg_stance_loads_only_the_medial_compartment_over_the_studys_patient_range() {
    // The study's patients ran from 4.5° valgus to 7° varus (Table 2).
    for varus in [-4.5, -2.0, 0.0, 2.0, 4.0, 7.0] {
        for model in [Model::Kettelkamp, Model::Minns] {
            let r = evaluate(&leg(varus), model, Stance::OneLeg).unwrap();
            let (lateral, medial) = (r.lateral.unwrap(), r.medial.unwrap());
            assert!(
                lateral.lift_off && lateral.force_n == 0.0,
                "{model:?} {varus}°: lateral {lateral:?}"
            );
            assert!(lateral.ligament_n > 0.0 && medial.force_n > r.resultant_n * 0.999);
        }
    }
}

#[test]
fn maquets_one_leg_resultant_is_the_studys_2_7_to_3_0_body_weights_for_a_neutral_leg() {
    for (height_m, varus) in [
        (1.60, 0.0),
        (1.75, 0.0),
        (1.90, 0.0),
        (1.75, -1.0),
        (1.75, -2.0),
    ] {
        let r = construct::build(LegShape {
            side: Side::Left,
            mass_kg: 85.0,
            height_m,
            varus_deg: varus,
        });
        let x = evaluate(&r, Model::Maquet, Stance::OneLeg).unwrap();
        let bw = x.resultant_bw_pct / 100.0;
        println!("Maquet, {height_m} m, {varus:+.1}° varus: R = {bw:.2} BW");
        assert!((2.7..=3.0).contains(&bw), "R = {bw:.3} BW");
    }
}

#[test]
fn the_study_resultants_for_two_leg_stance_come_back() {
    // Table 4: Kettelkamp's two-leg resultant is 42.9 %BW and Minns' 90.1–90.4 %BW for every
    // patient without lift-off: (R − W) and (R − W) + PT cos φ cos ψ.
    let k = evaluate(&leg(3.0), Model::Kettelkamp, Stance::TwoLeg).unwrap();
    let m = evaluate(&leg(3.0), Model::Minns, Stance::TwoLeg).unwrap();
    assert!(
        (k.resultant_bw_pct - 42.9).abs() < 0.5,
        "{}",
        k.resultant_bw_pct
    );
    assert!(
        (m.resultant_bw_pct - 90.2).abs() < 0.6,
        "{}",
        m.resultant_bw_pct
    );
}

#[test]
fn the_cli_prints_all_three_models_and_draws_the_diagram() {
    let out = std::env::temp_dir().join(format!("genu-radiograph-{}.png", std::process::id()));
    let run = Command::new(env!("CARGO_BIN_EXE_genu"))
        .args(["radiograph", "--model", "all", "--plot"])
        .arg(&out)
        .arg(repo().join("data/radiograph/K3R.toml"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&run.stderr)
    );
    for row in [
        "Maquet      one-leg",
        "Kettelkamp  one-leg",
        "Kettelkamp  two-leg",
        "Minns       one-leg",
        "Minns       two-leg",
    ] {
        assert!(stdout.contains(row), "{row} missing:\n{stdout}");
    }
    let png = std::fs::read(&out).unwrap();
    let _ = std::fs::remove_file(&out);
    assert!(
        png.starts_with(b"\x89PNG") && png.len() > 20_000,
        "{} bytes",
        png.len()
    );
    let json = Command::new(env!("CARGO_BIN_EXE_genu"))
        .args([
            "radiograph",
            "--json",
            "--stance",
            "two-leg",
            "--model",
            "minns",
        ])
        .arg(repo().join("data/radiograph/K4R.toml"))
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    assert_eq!(v["format"], "genu-radiograph/1");
    let result = &v["results"][0];
    assert_eq!(result["model"], "minns");
    // K4R stands in 4.5° valgus: the lateral compartment carries most of the load (the
    // study's K4R lifted the medial side off altogether).
    assert!(
        result["medial_ratio_pct"].as_f64().unwrap() < 30.0,
        "{result}"
    );
}

#[test]
fn a_missing_landmark_or_a_bad_click_is_one_clear_line() {
    let text = std::fs::read_to_string(repo().join("data/radiograph/neutral.toml")).unwrap();
    let cases = [
        (text.replace("T_L = ", "# T_L = "), "needs landmark T_L"),
        (
            text.replace("side = \"right\"", "side = \"left\""),
            "T_M: lies lateral of T_L for a left leg",
        ),
        (
            text.replace(
                &text
                    .lines()
                    .find(|l| l.starts_with("H = "))
                    .unwrap()
                    .to_string(),
                "H = { circle = [[10, 10], [20, 20], [30, 30]] }",
            ),
            "landmarks.H: the three circle points are collinear",
        ),
        (text.replace("mm_per_px = 0.15\n", ""), "needs mm_per_px"),
        (
            text.replace("mass_kg = 80", "mass_kg = -80"),
            "subject.mass_kg",
        ),
        (
            text.replace("F = [867.8, 2814.3]", "F = [867.8, 3700.0]"),
            "F: lies below G",
        ),
    ];
    for (file, expected) in cases {
        let path =
            std::env::temp_dir().join(format!("genu-radiograph-bad-{}.toml", std::process::id()));
        std::fs::write(&path, file).unwrap();
        let run = Command::new(env!("CARGO_BIN_EXE_genu"))
            .args(["radiograph"])
            .arg(&path)
            .output()
            .unwrap();
        let _ = std::fs::remove_file(&path);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(
            !run.status.success(),
            "accepted a file that should fail with {expected}"
        );
        assert!(
            stderr.contains(expected) && stderr.lines().count() == 1,
            "{stderr}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
}

#[test]
fn example_files_read_back_to_their_construction() {
    let r = landmarks::read(&repo().join("data/radiograph/K6L.toml")).unwrap();
    let built = construct::build(LegShape {
        side: Side::Left,
        mass_kg: 83.0,
        height_m: 1.74,
        varus_deg: -4.0,
    });
    for (m, p) in built.landmarks.iter() {
        let q = r.landmarks.get(m).unwrap();
        // Pixel rounding (0.1 px at 0.15 mm/px) and the file's offset.
        let (dp, dq) = (
            p - built
                .landmarks
                .get(genu_client::offline::radiograph::Mark::G)
                .unwrap(),
            q - r
                .landmarks
                .get(genu_client::offline::radiograph::Mark::G)
                .unwrap(),
        );
        assert!((dp - dq).norm() < 5e-5, "{m:?}: {dp:?} vs {dq:?}");
    }
}

/// Runs `genu radiograph` on `text` written to a temporary file named `name`.
fn run_on(text: &str, name: &str, args: &[&str]) -> std::process::Output {
    let dir = std::env::temp_dir().join(format!("genu-radiograph-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_genu"))
        .arg("radiograph")
        .args(args)
        .arg(&path)
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    out
}

fn example(name: &str) -> String {
    std::fs::read_to_string(repo().join("data/radiograph").join(name)).unwrap()
}

fn without_line(text: &str, prefix: &str) -> String {
    text.lines()
        .filter(|l| !l.starts_with(prefix))
        .map(|l| format!("{l}\n"))
        .collect()
}

#[test]
fn without_h_contra_one_leg_stance_warns_on_stderr_and_in_the_json() {
    let k3r = example("K3R.toml");
    let args = ["--model", "maquet", "--stance", "one-leg", "--json"];
    let with = run_on(&k3r, "K3R.toml", &args);
    let without = run_on(&without_line(&k3r, "H_contra"), "K3R-no-contra.toml", &args);
    let json = |o: &std::process::Output| -> serde_json::Value {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let (a, b) = (json(&with), json(&without));
    let pct = |v: &serde_json::Value| v["results"][0]["resultant_bw_pct"].as_f64().unwrap();
    println!(
        "Maquet one-leg K3R: {:.0} %BW with H_contra, {:.0} %BW without",
        pct(&a),
        pct(&b)
    );
    assert!(with.stderr.is_empty() && a["warnings"].as_array().unwrap().is_empty());
    let stderr = String::from_utf8_lossy(&without.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.starts_with("warning: ")
            && stderr.contains("K3R-no-contra.toml: no H_contra")
            && stderr.contains("one-leg load is too high"),
        "{stderr}"
    );
    assert_eq!(
        b["warnings"][0].as_str().unwrap(),
        stderr.trim_end().trim_start_matches("warning: ")
    );
    assert_eq!(b["results"][0]["gravity_line"], "table-one-d");
    assert!(pct(&b) > 1.4 * pct(&a));
}

#[test]
fn the_lift_off_note_appears_only_when_a_compartment_lifts_off() {
    let neutral = example("neutral.toml");
    let note = "off: the compartment lifts off";
    let two_leg = run_on(
        &neutral,
        "n.toml",
        &["--model", "kettelkamp", "--stance", "two-leg"],
    );
    let stdout = String::from_utf8_lossy(&two_leg.stdout);
    assert!(
        two_leg.status.success() && !stdout.contains(note),
        "{stdout}"
    );
    let one_leg = run_on(
        &neutral,
        "n.toml",
        &["--model", "kettelkamp", "--stance", "one-leg"],
    );
    let stdout = String::from_utf8_lossy(&one_leg.stdout);
    assert!(
        stdout.contains(" off ") && stdout.contains(note),
        "{stdout}"
    );
}

#[test]
fn with_model_all_a_missing_landmark_skips_only_the_models_that_need_it() {
    let text = without_line(&without_line(&example("neutral.toml"), "C_A"), "C_B");
    let all = run_on(&text, "n.toml", &["--model", "all"]);
    let stdout = String::from_utf8_lossy(&all.stdout);
    assert!(
        all.status.success(),
        "{}",
        String::from_utf8_lossy(&all.stderr)
    );
    assert!(
        stdout.contains("Kettelkamp  -        not computed: missing landmarks C_A, C_B"),
        "{stdout}"
    );
    assert!(
        stdout.contains("Maquet      one-leg") && stdout.contains("Minns       two-leg"),
        "{stdout}"
    );
    let json = run_on(&text, "n.toml", &["--model", "all", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    assert_eq!(v["not_computed"][0]["model"], "kettelkamp");
    assert_eq!(
        v["not_computed"][0]["reason"],
        "not computed: missing landmarks C_A, C_B"
    );
    assert_eq!(v["results"].as_array().unwrap().len(), 3);
    let alone = run_on(&text, "n.toml", &["--model", "kettelkamp"]);
    let stderr = String::from_utf8_lossy(&alone.stderr);
    assert!(!alone.status.success(), "{stderr}");
    assert!(
        stderr.contains("Kettelkamp needs landmarks C_A, C_B") && stderr.lines().count() == 1,
        "{stderr}"
    );
}

#[test]
fn the_patient_and_the_anatomical_angle_from_f_are_reported() {
    let run = run_on(&example("K3R.toml"), "K3R.toml", &["--json"]);
    let v: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(v["patient"], "K3R");
    let ama = v["anatomical_mechanical_deg"].as_f64().unwrap();
    let (mech, anat) = (
        v["varus_deg"].as_f64().unwrap(),
        v["anatomical_varus_deg"].as_f64().unwrap(),
    );
    assert!((ama - 6.0).abs() < 0.1, "{ama}");
    assert!((mech - anat - ama).abs() < 0.2, "{mech} {anat} {ama}");
    let text = run_on(&example("K3R.toml"), "K3R.toml", &[]);
    let stdout = String::from_utf8_lossy(&text.stdout);
    assert!(
        stdout.starts_with("K3R, ") && stdout.contains("anatomical (F) 2.5° valgus"),
        "{stdout}"
    );
}

/// A trial manifest's head, to which a `[subject.knee]` fragment is appended.
const MANIFEST_HEAD: &str = r#"[trial]
name = "walk"
markers = "walk.trc"
forces = "walk.mot"
lab = "y_up_opensim"
marker_set = "opensim-subject01"

[subject]
mass_kg = 97.9
height_m = 1.75

[plates]
mapping = "auto"
"#;

#[test]
fn subject_knee_from_the_example_files_is_their_construction() {
    use genu_client::offline::radiograph::knee;
    for (name, _, _, height_m, varus_deg) in PATIENTS {
        let r = landmarks::read(&repo().join(format!("data/radiograph/{name}.toml"))).unwrap();
        let k = knee::measure(&r).unwrap();
        // construct.rs: contact points A and B a quarter of the plateau (0.045 of body
        // height) either side of G; the files' 0.1 px rounding at 0.15 mm/px is ≤ 0.02 mm.
        let quarter_mm = 0.045 * height_m * 1e3 / 4.0;
        for (got, what) in [(k.medial.mm, "medial"), (k.lateral.mm, "lateral")] {
            assert!(
                (got - quarter_mm).abs() < 0.05,
                "{name} {what}: {got} vs {quarter_mm}"
            );
        }
        assert!(
            (k.varus_deg - varus_deg).abs() < 0.01,
            "{name}: {}",
            k.varus_deg
        );
        assert!(
            (k.plateau_tilt_deg - varus_deg / 2.0).abs() < 0.005,
            "{name}"
        );
        let text = knee::to_toml(&r, &k);
        let cfg = genu_daemon::config::Config::from_toml(&text, "knee.toml").unwrap();
        assert!((cfg.subject.knee.medial_offset_mm - quarter_mm).abs() < 0.05);
        assert!((cfg.subject.knee.plateau_tilt_deg - varus_deg / 2.0).abs() < 0.01);
    }
}

#[test]
fn subject_knee_file_is_a_manifests_a_subject_files_and_a_configs_subject_knee() {
    let dir = std::env::temp_dir().join(format!("genu-subject-knee-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("knee.toml");
    let run = Command::new(env!("CARGO_BIN_EXE_genu"))
        .args(["radiograph", "--model", "kettelkamp", "--subject-knee"])
        .arg(&out)
        .arg(repo().join("data/radiograph/K4R.toml"))
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let text = std::fs::read_to_string(&out).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        text.contains("K4R.toml") && text.contains("B, the medial contact point"),
        "{text}"
    );
    assert!(
        text.contains("4.50° valgus") && text.contains("plateau_tilt_deg = -2.25"),
        "{text}"
    );

    let cfg = genu_daemon::config::Config::from_toml(&text, "knee.toml").unwrap();
    let subject = genu_daemon::subject::SubjectSettings::from_toml(&text, "knee.toml").unwrap();
    assert_eq!(subject.knee.as_ref(), Some(&cfg.subject.knee));
    // Appended to a manifest, as `cat knee.toml >> TRIAL.toml` would.
    let manifest = format!("{MANIFEST_HEAD}\n{text}");
    let m = genu_client::offline::manifest::Manifest::from_toml(&manifest, "TRIAL.toml").unwrap();
    assert_eq!(m.subject.knee.as_ref(), Some(&cfg.subject.knee));
    let mut applied = genu_daemon::config::Config::default();
    m.apply_to(&mut applied);
    assert_eq!(applied.subject.knee, cfg.subject.knee);
    applied.validate("", "TRIAL.toml").unwrap();
}

#[test]
fn subject_knee_from_a_contact_point_beyond_the_bounds_is_one_line_naming_it() {
    // B moved 70 mm medial of G (about 470 px at 0.15 mm/px): beyond the config's 60 mm.
    let text = example("neutral.toml");
    let b = text.lines().find(|l| l.starts_with("B = ")).unwrap();
    let g = text.lines().find(|l| l.starts_with("G = ")).unwrap();
    let g_xy: Vec<f64> = g[5..g.len() - 1]
        .split(", ")
        .map(|v| v.parse().unwrap())
        .collect();
    let moved = format!("B = [{:.1}, {:.1}]", g_xy[0] + 70.0 / 0.15, g_xy[1]);
    let text = text.replace(b, &moved);
    let dir = std::env::temp_dir().join(format!("genu-subject-knee-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("knee.toml");
    let run = run_on(
        &text,
        "far.toml",
        &["--subject-knee", out.to_str().unwrap()],
    );
    let _ = std::fs::remove_dir_all(&dir);
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("landmarks.B") && err.contains("(0, 60] mm"),
        "{err}"
    );
}
