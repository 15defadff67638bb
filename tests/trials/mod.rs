//! Validation on the real recordings in data/: the marker pipeline against OpenSim IK, genu's
//! quasi-static knee moments against OpenSim ID, and the offline analysis end to end.
//! Figures are printed (run with `--nocapture`) so the README's numbers can be rerun.

use std::path::{Path, PathBuf};

use genu_client::formats::stream::TrialSample;
use genu_client::formats::trial::Table;
use genu_client::formats::trial::mot::{parse_table, read_table, write_sto};
use genu_client::offline::analyze;
use genu_client::offline::recording::Recording;
use genu_client::offline::validation::metrics::pearson;
use genu_daemon::config::Config;
use genu_daemon::mechanics::{LegPoses, Pose, joint_angles};
use genu_schemas::{Leg, Segment};

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(rel)
}

fn column(t: &Table, name: &str) -> Vec<f64> {
    t.column(name).unwrap_or_else(|| panic!("no column {name}"))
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

fn rms(a: &[f64], b: &[f64]) -> f64 {
    (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
}

/// Joint angles (deg) of the published kinematics frames, on the recording's time axis.
fn marker_angles(rec: &Recording, leg: Leg) -> (Vec<f64>, [Vec<f64>; 3]) {
    let mut t = Vec::new();
    let mut out: [Vec<f64>; 3] = Default::default();
    for s in rec.samples() {
        if let TrialSample::Kinematics(k) = s {
            let [a, b, c] = Segment::of_leg(leg);
            let need = Segment::Pelvis.bit() | a.bit() | b.bit() | c.bit();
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
            out[0].push(j.hip_flexion.to_degrees());
            out[1].push(j.knee_flexion().to_degrees());
            out[2].push(j.ankle_angle.to_degrees());
        }
    }
    (t, out)
}

#[test]
fn subject01_marker_knee_flexion_follows_opensim_ik() {
    let rec = Recording::load(&data("opensim-subject01/trial.toml")).unwrap();
    let ik = read_table(&data("opensim-subject01/subject01_walk1_ik.mot")).unwrap();
    let ik_t = column(&ik, "time");
    for (leg, sfx) in [(Leg::Right, "r"), (Leg::Left, "l")] {
        let (t, [hip, knee, ankle]) = marker_angles(&rec, leg);
        assert!(t.len() > 140, "{}", t.len());
        let ours = |series: &[f64]| {
            ik_t.iter()
                .map(|x| interp(&t, series, *x))
                .collect::<Vec<_>>()
        };
        // knee_angle is negative in flexion; IK is in degrees.
        let ik_knee: Vec<f64> = column(&ik, &format!("knee_angle_{sfx}"))
            .iter()
            .map(|v| -v)
            .collect();
        let knee = ours(&knee);
        let (knee_rms, knee_r) = (
            rms(&knee, &ik_knee),
            pearson(&knee, &ik_knee).unwrap_or(f64::NAN),
        );
        let hip = ours(&hip);
        let ik_hip = column(&ik, &format!("hip_flexion_{sfx}"));
        let ankle = ours(&ankle);
        let ik_ankle = column(&ik, &format!("ankle_angle_{sfx}"));
        eprintln!(
            "subject01 {}: knee flexion RMS {knee_rms:.2}° r {knee_r:.3}; hip flexion RMS {:.2}° r {:.3}; ankle RMS {:.2}° r {:.3}",
            leg.name(),
            rms(&hip, &ik_hip),
            pearson(&hip, &ik_hip).unwrap_or(f64::NAN),
            rms(&ankle, &ik_ankle),
            pearson(&ankle, &ik_ankle).unwrap_or(f64::NAN)
        );
        assert!(
            knee_rms <= 5.0,
            "{} knee flexion RMS {knee_rms:.2}°",
            leg.name()
        );
        assert!(knee_r >= 0.95, "{} knee flexion r {knee_r:.3}", leg.name());
    }
}

#[test]
fn subject01_stance_knee_flexion_moment_follows_opensim_id() {
    let mut cfg = Config::default();
    let rec = Recording::load(&data("opensim-subject01/trial.toml")).unwrap();
    rec.manifest.apply_to(&mut cfg);
    let result = analyze::analyze(&cfg, &rec).unwrap();
    let id = read_table(&data("opensim-subject01/subject01_walk1_id.sto")).unwrap();
    let id_t = column(&id, "time");
    let id_knee = column(&id, "knee_angle_r_moment");
    let t: Vec<f64> = result
        .frames
        .iter()
        .map(|f| result.time_s(f.t_source_ns))
        .collect();
    let r = &|f: &genu_schemas::KneeLoadFrame| f.legs[Leg::Right.index()];
    let kfm: Vec<f64> = result.frames.iter().map(|f| r(f).kfm_nm).collect();
    let stance: Vec<f64> = result
        .frames
        .iter()
        .map(|f| f64::from(r(f).stance))
        .collect();
    let (mut ours, mut theirs) = (Vec::new(), Vec::new());
    for (k, x) in id_t.iter().enumerate() {
        if interp(&t, &stance, *x) > 0.99 {
            ours.push(interp(&t, &kfm, *x));
            // ID's generalised force is the internal (muscle) moment about knee_angle; with
            // knee_angle negative in flexion, quasi-statically it equals the external KFM.
            theirs.push(id_knee[k]);
        }
    }
    assert!(ours.len() > 30, "{} stance samples", ours.len());
    let (rr, e) = (
        pearson(&ours, &theirs).unwrap_or(f64::NAN),
        rms(&ours, &theirs),
    );
    eprintln!(
        "subject01 right stance: KFM vs ID knee_angle_r_moment r {rr:.3}, RMS {e:.1} N·m (n {})",
        ours.len()
    );
    assert!(rr >= 0.9, "r {rr:.3}");

    // KAM over the right stance shows the usual double hump: two peaks with a valley between.
    let kam: Vec<f64> = result
        .frames
        .iter()
        .filter(|f| r(f).stance == 1)
        .map(|f| r(f).kam_nm)
        .collect();
    let n = kam.len();
    let (first, second) = (&kam[..n / 2], &kam[n / 2..]);
    let p1 = first.iter().cloned().fold(f64::MIN, f64::max);
    let p2 = second.iter().cloned().fold(f64::MIN, f64::max);
    let i1 = first.iter().position(|v| *v == p1).unwrap_or(0);
    let i2 = n / 2 + second.iter().position(|v| *v == p2).unwrap_or(0);
    let valley = kam[i1..=i2].iter().cloned().fold(f64::MAX, f64::min);
    eprintln!("subject01 right stance KAM: peaks {p1:.1} / {p2:.1} N·m, valley {valley:.1} N·m");
    assert!(
        valley < 0.9 * p1.min(p2),
        "no double hump: {p1} {valley} {p2}"
    );
}

#[test]
fn analyze_writes_an_sto_its_own_reader_reads_back() {
    let mut cfg = Config::default();
    let rec = Recording::load(&data("opensim-subject01/trial.toml")).unwrap();
    rec.manifest.apply_to(&mut cfg);
    let result = analyze::analyze(&cfg, &rec).unwrap();
    let table = result.sto_table();
    let mut bytes = Vec::new();
    write_sto(&mut bytes, &table).unwrap();
    let back = parse_table(std::str::from_utf8(&bytes).unwrap(), "frames.sto").unwrap();
    assert_eq!(back.labels, table.labels);
    assert_eq!(back.rows, table.rows);
    assert!(back.in_degrees);
    assert_eq!(back.rows.len(), result.frames.len());
    assert_eq!(result.frames.len(), 1501, "one frame per plate sample");
}

#[test]
fn subject01_right_stance_loads_are_physiological() {
    let mut cfg = Config::default();
    let rec = Recording::load(&data("opensim-subject01/trial.toml")).unwrap();
    rec.manifest.apply_to(&mut cfg);
    let result = analyze::analyze(&cfg, &rec).unwrap();
    let bw = cfg.body_weight_n();
    let right: Vec<_> = result
        .steps
        .iter()
        .filter(|s| s.leg == Leg::Right as u32)
        .collect();
    assert_eq!(right.len(), 1, "one right stance on plate 1");
    let step = right[0];
    let frames: Vec<_> = result
        .frames
        .iter()
        .filter(|f| f.t_source_ns >= step.t_heel_strike_ns && f.t_source_ns <= step.t_toe_off_ns)
        .map(|f| f.legs[Leg::Right.index()])
        .collect();
    let peak_total = frames.iter().map(|l| l.total_n).fold(0.0, f64::max);
    let at_peak1 = result
        .frames
        .iter()
        .find(|f| f.t_source_ns == step.t_peak1_ns)
        .map(|f| f.legs[Leg::Right.index()])
        .unwrap();
    eprintln!(
        "subject01 right stance {:.3}–{:.3} s: total peak {:.0} N ({:.2} BW); first medial peak {:.0} N ({:.2} BW) with lateral {:.0} N; second {:.0} N ({:.2} BW)",
        result.time_s(step.t_heel_strike_ns),
        result.time_s(step.t_toe_off_ns),
        peak_total,
        peak_total / bw,
        step.peak1_medial_n,
        step.peak1_medial_n / bw,
        at_peak1.lateral_n,
        step.peak2_medial_n,
        step.peak2_medial_n / bw
    );
    assert!(
        (1.5..=4.0).contains(&(peak_total / bw)),
        "total peak {:.2} BW",
        peak_total / bw
    );
    assert!(at_peak1.medial_n > at_peak1.lateral_n, "{at_peak1:?}");
}

#[test]
fn moving_the_contact_points_medially_lowers_the_first_peak_by_ftot_over_d() {
    // Lerner et al. 2015: 41 N of medial force per mm of medio-lateral contact-point shift.
    let rec = Recording::load(&data("opensim-subject01/trial.toml")).unwrap();
    let run = |medial_mm: f64, lateral_mm: f64| {
        let mut cfg = Config::default();
        rec.manifest.apply_to(&mut cfg);
        cfg.subject.knee.medial_offset_mm = medial_mm;
        cfg.subject.knee.lateral_offset_mm = lateral_mm;
        let result = analyze::analyze(&cfg, &rec).unwrap();
        let step = *result
            .steps
            .iter()
            .find(|s| s.leg == Leg::Right as u32)
            .unwrap();
        let at_peak = result
            .frames
            .iter()
            .find(|f| f.t_source_ns == step.t_peak1_ns)
            .map(|f| f.legs[Leg::Right.index()])
            .unwrap();
        (step.peak1_medial_n, at_peak.total_n)
    };
    let (base, total) = run(20.0, 20.0);
    // 1 mm medially: the medial point 1 mm further from the knee centre, the lateral 1 mm nearer.
    let (shifted, _) = run(21.0, 19.0);
    let drop = base - shifted;
    let expected = total * 0.001 / 0.040;
    eprintln!(
        "contact points 1 mm medial: first-peak medial force {base:.0} → {shifted:.0} N, drop {drop:.1} N/mm; F_tot/d = {expected:.1} N/mm (Lerner 2015: 41 N/mm)"
    );
    assert!(
        (drop - expected).abs() <= 0.1 * expected,
        "drop {drop:.1} vs {expected:.1}"
    );
}

#[test]
fn the_warm_envelope_stays_inside_the_exact_one_and_meets_it_when_not_flagged() {
    // The exact envelope (min and max F_M over cost ≤ (1+ε)·optimum) is a second-order cone
    // program; Clarabel solves it from scratch at oracle tolerances. The warm envelope must
    // never be wider than it (its bounds are feasible, within-budget activations), and where
    // it is not flagged approximate it must be within its own tolerance (5 % of the bound's
    // distance from the optimum, or 1 N) of it.
    use genu_daemon::qp::clarabel::near_optimal_minimum;
    use genu_daemon::qp::{ActiveSetSolver, QpStatus, Start};
    use genu_daemon::static_opt::StaticOptimisation;

    let rec = Recording::load(&data("vicon-walking/trial.toml")).unwrap();
    let mut cfg = Config::default();
    rec.manifest.apply_to(&mut cfg);
    let epsilon = cfg.estimators.envelope_epsilon;
    let model = cfg.load_muscle_model("", "<defaults>", None).unwrap();
    let mut pipeline = genu_daemon::pipeline::Pipeline::with_model(&cfg, model.clone()).unwrap();
    let mut statics = StaticOptimisation::new(&cfg, model).unwrap();
    let geometry = *pipeline.contact_geometry();
    let mut exact_solver = ActiveSetSolver::new();
    let (mut checked, mut flagged, mut worst_outside, mut worst_unflagged) = (0, 0, 0.0f64, 0.0f64);
    let mut leg_frames = 0usize;
    for s in rec.samples() {
        match s {
            TrialSample::Kinematics(k) => pipeline.push_kinematics(&k),
            TrialSample::Plates(f) => {
                pipeline.process_plates(&f);
                for leg in Leg::BOTH {
                    let Some(input) = pipeline.last_static_inputs()[leg.index()] else {
                        statics.leg_unloaded(leg);
                        continue;
                    };
                    let solution = statics.solve_leg(leg, &input, &geometry, &mut || false);
                    leg_frames += 1;
                    // Every 13th leg-frame: about 800 checks spread over the whole trial.
                    if !leg_frames.is_multiple_of(13) {
                        continue;
                    }
                    let p = statics.problem(leg).clone();
                    assert_eq!(
                        exact_solver.solve(&p, Start::Cold, &mut || false),
                        QpStatus::Optimal
                    );
                    let optimum = p.objective(exact_solver.x());
                    let budget = (1.0 + epsilon) * optimum;
                    let gradient = p.in_row(0).to_vec();
                    let offset = -p.b_in()[0];
                    let negated: Vec<f64> = gradient.iter().map(|g| -g).collect();
                    let (Some(low), Some(high)) = (
                        near_optimal_minimum(&p, &gradient, budget).unwrap(),
                        near_optimal_minimum(&p, &negated, budget).unwrap(),
                    ) else {
                        panic!("the exact envelope did not solve at t = {}", f.t_ns);
                    };
                    let (exact_min, exact_max) = (low + offset, -high + offset);
                    let (min, max) = solution.envelope_n;
                    let medial = solution.contact.medial_n;
                    // Clarabel's own accuracy at these tolerances, in newtons.
                    let slack = 1e-6 * (1.0 + exact_max.abs());
                    let outside = (exact_min - min).max(max - exact_max);
                    worst_outside = worst_outside.max(outside);
                    assert!(
                        outside <= slack,
                        "warm envelope [{min:.3}, {max:.3}] is outside the exact [{exact_min:.3}, {exact_max:.3}]"
                    );
                    assert!(min <= medial + 1e-9 && medial <= max + 1e-9);
                    checked += 1;
                    if solution.envelope_approximate {
                        flagged += 1;
                        continue;
                    }
                    for (bound, exact) in [(min, exact_min), (max, exact_max)] {
                        let error = (bound - exact).abs();
                        let allowed = (0.05 * (exact - medial).abs()).max(1.0) + slack;
                        worst_unflagged = worst_unflagged.max(error / allowed);
                        assert!(
                            error <= allowed,
                            "unflagged bound {bound:.3} vs exact {exact:.3} (optimum's F_M {medial:.3})"
                        );
                    }
                }
            }
        }
    }
    eprintln!(
        "envelope vs exact SOCP on {checked} leg-frames: {flagged} flagged approximate ({:.1} %); \
         worst excursion outside {worst_outside:.2e} N; worst unflagged error {:.0} % of its tolerance",
        100.0 * flagged as f64 / checked as f64,
        100.0 * worst_unflagged
    );
    assert!(checked > 500, "{checked}");
    // The flag is a warning, not the normal state.
    assert!(flagged * 4 < checked, "{flagged} of {checked} flagged");
}

#[test]
fn the_default_pose_conditioning_keeps_the_peaks_of_zero_lag_processing() {
    // Against the same trial filtered forwards and backwards (no lag), the default's peaks
    // stay within 1 %; a 15 Hz pose filter lags the force path and lifts the first peaks.
    use genu_client::bench::conditioning::compare;

    let rec = Recording::load(&data("vicon-walking/trial.toml")).unwrap();
    let mut cfg = Config::default();
    rec.manifest.apply_to(&mut cfg);
    let model = cfg.load_muscle_model("", "<defaults>", None).unwrap();
    let samples = rec.samples();
    let default = compare(&cfg, &model, &samples).unwrap();
    eprintln!("default conditioning against zero lag: {default:?}");
    assert!(default.steps >= 10, "{default:?}");
    for p in [
        default.peak1_medial,
        default.peak1_total,
        default.peak2_medial,
        default.peak_kam,
    ] {
        assert!(p.mean_pct.abs() < 1.0, "{default:?}");
    }
    let mut slow = cfg.clone();
    slow.signals.kinematics_cutoff_hz = 15.0;
    let slow = compare(&slow, &model, &samples).unwrap();
    eprintln!("15 Hz poses against zero lag: {slow:?}");
    assert!(slow.peak1_medial.mean_pct > 1.5, "{slow:?}");
    assert!(slow.residual_rms_n > default.residual_rms_n, "{slow:?}");
}

/// A clock that says the budget is spent on the frames it is told to, and never otherwise.
struct SpentOn(bool);

impl genu_daemon::pipeline::FrameClock for SpentOn {
    fn budget_spent(&mut self) -> bool {
        self.0
    }

    fn now_ns(&mut self) -> u64 {
        0
    }
}

#[test]
fn a_held_solve_stays_near_the_full_one_at_the_peaks() {
    // How good the fallback's estimate is, and the step scoring built on it (docs/signals.md,
    // "Step summaries"). Every 10th plate frame's budget is spent at once: its solve is held
    // wherever it needed a working-set change, as a preempted or slow frame's is live. The
    // held medial force is compared with the unhurried pipeline's on the same frame, and each
    // hurried step with the unhurried one.
    use genu_daemon::gait::FALLBACK_PEAK_WINDOW_NS;
    use genu_daemon::pipeline::Pipeline;
    use genu_schemas::flags;

    let rec = Recording::load(&data("vicon-walking/trial.toml")).unwrap();
    let mut cfg = Config::default();
    rec.manifest.apply_to(&mut cfg);
    let model = cfg.load_muscle_model("", "<defaults>", None).unwrap();
    let mut full = Pipeline::with_model(&cfg, model.clone()).unwrap();
    let mut hurried = Pipeline::with_model(&cfg, model).unwrap();
    let (mut errors_pct, mut plate) = (Vec::new(), 0u64);
    let (mut full_steps, mut hurried_steps) = (Vec::new(), Vec::new());
    for s in rec.samples() {
        match s {
            TrialSample::Kinematics(k) => {
                full.push_kinematics(&k);
                hurried.push_kinematics(&k);
            }
            TrialSample::Plates(f) => {
                let a = full.process_plates(&f);
                let b = hurried.process_plates_within(&f, &mut SpentOn(plate % 10 == 0));
                plate += 1;
                full_steps.extend(a.steps.iter().flatten().copied());
                hurried_steps.extend(b.steps.iter().flatten().copied());
                for (la, lb) in a.frame.legs.iter().zip(&b.frame.legs) {
                    if lb.solver.status == flags::SOLVER_HELD && la.medial_n > 100.0 {
                        let pct = 100.0 * (lb.medial_n - la.medial_n) / la.medial_n;
                        errors_pct.push((a.frame.t_source_ns, pct.abs()));
                    }
                }
            }
        }
    }
    let near_peak = |t: u64| {
        full_steps.iter().any(|s| {
            [s.t_peak1_ns, s.t_peak2_ns]
                .iter()
                .any(|&p| t.abs_diff(p) <= FALLBACK_PEAK_WINDOW_NS)
        })
    };
    let mut all: Vec<f64> = errors_pct.iter().map(|e| e.1).collect();
    all.sort_by(f64::total_cmp);
    let at_peaks = errors_pct
        .iter()
        .filter(|e| near_peak(e.0))
        .fold(0.0f64, |m, e| m.max(e.1));
    eprintln!(
        "held frames {}: medial vs the full solve p50 {:.2} %, p99 {:.2} %, max {:.1} %; \
         within 20 ms of a peak max {at_peaks:.2} %",
        all.len(),
        all[all.len() / 2],
        all[all.len() * 99 / 100],
        all[all.len() - 1],
    );
    assert!(all.len() > 100, "{}", all.len());

    // Each step: flagged when a fallback frame is near a peak, else scored with the
    // unhurried step's peaks (to rounding: the warm starts after a held frame differ).
    assert_eq!(full_steps.len(), hurried_steps.len());
    let (mut scored, mut with_fallbacks) = (0, 0);
    for (a, b) in full_steps.iter().zip(&hurried_steps) {
        assert_eq!(a.quality & flags::SOLVER_FALLBACK, 0);
        with_fallbacks += usize::from(b.fallback_frames > 0);
        if b.quality & flags::SOLVER_FALLBACK == 0 {
            scored += 1;
            for (x, y) in [
                (a.peak1_medial_n, b.peak1_medial_n),
                (a.peak2_medial_n, b.peak2_medial_n),
                (a.peak1_total_n, b.peak1_total_n),
            ] {
                assert!(
                    (x - y).abs() <= 1e-3 * x.abs(),
                    "step {}: {x} vs {y}",
                    a.step_index
                );
            }
        }
    }
    eprintln!(
        "steps {}: {with_fallbacks} with held frames, {scored} scored (their peaks as unhurried)",
        full_steps.len()
    );
    // Every step has held frames at this rate; those that keep them off the peaks are scored.
    assert!(with_fallbacks == full_steps.len() && scored > 0);
}

#[test]
fn the_first_peak_published_while_the_foot_is_down_is_the_steps_first_peak() {
    // Each stance's early first peak (P/first_peaks) against its toe-off StepEvent, on every
    // bundled trial: the same value on every clean step, and how long after the peak it came.
    use genu_client::feedback::scoring::Exclusion;
    use genu_daemon::pipeline::Pipeline;

    let (mut clean, mut confirm_ms) = (0, Vec::new());
    for trial in [
        "opensim-subject01/trial.toml",
        "vicon-walking/trial.toml",
        "plug-in-gait/trial.toml",
    ] {
        let rec = Recording::load(&data(trial)).unwrap();
        let mut cfg = Config::default();
        rec.manifest.apply_to(&mut cfg);
        let model = cfg.load_muscle_model("", "<defaults>", None).unwrap();
        let mut pipeline = Pipeline::with_model(&cfg, model).unwrap();
        let (mut early, mut steps) = (Vec::new(), Vec::new());
        for s in rec.samples() {
            match s {
                TrialSample::Kinematics(k) => pipeline.push_kinematics(&k),
                TrialSample::Plates(f) => {
                    let out = pipeline.process_plates(&f);
                    early.extend(out.first_peaks.iter().flatten().copied());
                    steps.extend(out.steps.iter().flatten().copied());
                }
            }
        }
        for s in steps.iter().filter(|s| Exclusion::of(s.quality).is_none()) {
            let e = early
                .iter()
                .find(|e| e.leg == s.leg && e.step_index == s.step_index)
                .unwrap_or_else(|| panic!("{trial}: clean step {s:?} had no early first peak"));
            eprintln!(
                "{trial} leg {} step {}: early {:.1} N at {:.3} s (confirmed {:.0} ms later), \
                 toe-off {:.1} N at {:.3} s; total {:.1} vs {:.1} N",
                s.leg,
                s.step_index,
                e.peak1_medial_n,
                e.t_peak1_ns as f64 * 1e-9,
                (e.t_confirmed_ns - e.t_peak1_ns) as f64 * 1e-6,
                s.peak1_medial_n,
                s.t_peak1_ns as f64 * 1e-9,
                e.peak1_total_n,
                s.peak1_total_n,
            );
            assert_eq!(
                e.peak1_medial_n, s.peak1_medial_n,
                "{trial}: {e:?} vs {s:?}"
            );
            assert_eq!(e.t_peak1_ns, s.t_peak1_ns, "{trial}");
            assert!(e.t_confirmed_ns < s.t_toe_off_ns, "{trial}");
            clean += 1;
            confirm_ms.push((e.t_confirmed_ns - e.t_peak1_ns) as f64 * 1e-6);
        }
    }
    confirm_ms.sort_by(f64::total_cmp);
    eprintln!(
        "{clean} clean steps; peak → confirmed median {:.0} ms, max {:.0} ms",
        confirm_ms[confirm_ms.len() / 2],
        confirm_ms[confirm_ms.len() - 1]
    );
    assert!(clean >= 15, "{clean}");
    assert!(confirm_ms[confirm_ms.len() - 1] < 150.0);
}
