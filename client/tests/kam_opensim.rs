//! genu's knee adduction moment on subject01 against OpenSim's (issue 13, part 7;
//! docs/validation.md, "KAM against OpenSim").
//!
//! `data/opensim-subject01/subject01_walk1_knee_mechanics.csv` gives, per 60 Hz frame, the
//! scaled model's knee centre (the tibia origin) and tibia axes at the IK pose, and OpenSim's
//! GRF-only KAM and KFM about that centre in those axes. genu's moment about the model's
//! centre in the model's axes, from genu's own plate data, must equal the CSV's: that checks
//! the GRF, COP and free moment, the lab conversion and the moment definition (KAM = s·x̂·M,
//! KFM = −ẑ·M, docs/conventions.md) in one go. What is left between genu's KAM and OpenSim's
//! is then the knee frame alone: where the knee centre is and how the shank axes are turned.
//! The tests split it, frame by frame, into a centre part and an axes part.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::data;

use genu_client::offline::recording::Recording;
use genu_daemon::mechanics::{Pose, Wrench, knee_moments};
use genu_schemas::{Leg, Segment};
use nalgebra::{Matrix3, Vector3};

/// The knee-mechanics CSV: `#` comment lines, a header, then numbers.
struct KneeMechanics {
    labels: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl KneeMechanics {
    fn read() -> KneeMechanics {
        let path = data("opensim-subject01/subject01_walk1_knee_mechanics.csv");
        let text = std::fs::read_to_string(path).unwrap();
        let mut lines = text.lines().filter(|l| !l.starts_with('#'));
        let labels = lines
            .next()
            .unwrap()
            .split(',')
            .map(str::to_string)
            .collect();
        let rows = lines
            .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
            .collect();
        KneeMechanics { labels, rows }
    }

    fn get(&self, row: usize, name: &str) -> f64 {
        let i = self.labels.iter().position(|l| l == name).unwrap();
        self.rows[row][i]
    }

    /// A lab vector, from OpenSim's lab (X forward, Y up, Z right) into genu's Z-up lab:
    /// (x, y, z) → (x, −z, y), the `y_up_opensim` mapping of docs/calibration.md.
    fn lab(&self, row: usize, prefix: &str) -> Vector3<f64> {
        let v = |c: &str| self.get(row, &format!("{prefix}{c}"));
        Vector3::new(v("x"), -v("z"), v("y"))
    }

    /// The model's knee frame: origin at the tibia origin, columns the tibia's x, y, z.
    fn knee(&self, row: usize, sfx: &str) -> Pose {
        Pose {
            origin_m: self.lab(row, &format!("knee_{sfx}_")),
            rotation: Matrix3::from_columns(&[
                self.lab(row, &format!("tibia_{sfx}_axisx_")),
                self.lab(row, &format!("tibia_{sfx}_axisy_")),
                self.lab(row, &format!("tibia_{sfx}_axisz_")),
            ]),
        }
    }
}

/// One 60 Hz frame of a stance.
#[derive(Debug, Clone, Copy)]
struct Frame {
    t_s: f64,
    vertical_n: f64,
    /// KAM with genu's centre and axes (a), the model's centre and genu's axes (b), genu's
    /// centre and the model's axes (c), the model's centre and axes (d); OpenSim's (csv).
    kam: [f64; 4],
    kam_csv: f64,
    /// KFM with the model's centre and axes, and OpenSim's.
    kfm_model: f64,
    kfm_csv: f64,
    /// genu's knee centre less the model's, in the model's tibia frame, mm: anterior,
    /// superior, lateral (s·z).
    offset_mm: [f64; 3],
    /// The part of a − b from the offset's lateral and superior components (genu's axes).
    centre_lateral_nm: f64,
    centre_superior_nm: f64,
    /// Rotation of genu's shank about the model's tibia long axis, deg (z turned towards x).
    axial_deg: f64,
}

/// The leg's stance frames within [t0, t1] (a step of `genu analyze`), from the recording's
/// own calibration and plate data.
fn stance(rec: &Recording, csv: &KneeMechanics, leg: Leg, t0: f64, t1: f64) -> Vec<Frame> {
    let (sfx, plate) = match leg {
        Leg::Right => ("r", 0),
        Leg::Left => ("l", 1),
    };
    let s = leg.side_sign();
    let nearest = |times: &[f64], t: f64| {
        times
            .iter()
            .enumerate()
            .min_by(|a, b| (a.1 - t).abs().total_cmp(&(b.1 - t).abs()))
            .unwrap()
            .0
    };
    let mut out = Vec::new();
    for row in 0..csv.rows.len() {
        let t = csv.get(row, "time");
        if t < t0 || t > t1 {
            continue;
        }
        // The TRC's times are rounded to 1 ms, the MOT's to 0.1 ms: the nearest frame and
        // sample are the CSV's instant.
        let k = nearest(&rec.markers.time_s, t);
        let i = nearest(&rec.forces.time_s, t);
        assert!(
            (rec.markers.time_s[k] - t).abs() < 1e-3 && (rec.forces.time_s[i] - t).abs() < 1e-3
        );
        let poses = rec.calibration.poses(&rec.markers.frames[k], 0, 0);
        let shank = Segment::of_leg(leg)[1];
        assert!(poses.valid_mask & shank.bit() != 0, "{t}");
        let genu = Pose::from_wire(&poses.segments[shank.index()]);
        let model = csv.knee(row, sfx);
        let p = &rec.forces.plates[plate];
        let mut load = Wrench::default();
        load.add_plate(
            Vector3::from(p.force_n[i]),
            Vector3::from(p.cop_m[i]),
            p.free_moment_nm[i],
        );
        let with = |centre: &Pose, axes: &Pose| {
            knee_moments(
                leg,
                &Pose {
                    origin_m: centre.origin_m,
                    rotation: axes.rotation,
                },
                &load,
            )
        };
        let kam = [
            with(&genu, &genu).kam_nm,
            with(&model, &genu).kam_nm,
            with(&genu, &model).kam_nm,
            with(&model, &model).kam_nm,
        ];
        let offset = genu.origin_m - model.origin_m;
        let in_model = model.rotation.transpose() * offset;
        // KAM is linear in the centre: moving it by δ adds −s·x̂·(δ × F) (x̂ genu's). Split δ
        // along genu's own superior and lateral axes (an anterior shift adds nothing to KAM).
        let (y, z) = (genu.rotation.column(1), genu.rotation.column(2));
        let part =
            |delta: Vector3<f64>| -s * genu.rotation.column(0).dot(&delta.cross(&load.force_n));
        let z_in_model = model.rotation.transpose() * z;
        out.push(Frame {
            t_s: t,
            vertical_n: p.force_n[i][2],
            kam,
            kam_csv: csv.get(row, &format!("{sfx}_ext_KAM_Nm")),
            kfm_model: with(&model, &model).kfm_nm,
            kfm_csv: csv.get(row, &format!("{sfx}_ext_KFM_Nm")),
            offset_mm: [in_model.x * 1e3, in_model.y * 1e3, s * in_model.z * 1e3],
            centre_lateral_nm: part(z * z.dot(&offset)),
            centre_superior_nm: part(y * y.dot(&offset)),
            axial_deg: z_in_model.x.atan2(z_in_model.z).to_degrees(),
        });
    }
    out
}

/// The complete stances of `genu analyze` on subject01 (steps.csv): right and left.
const STANCES: [(Leg, f64, f64); 2] = [(Leg::Right, 0.6317, 1.4150), (Leg::Left, 1.2583, 2.0233)];

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0.0), |(s, n), x| (s + x, n + 1.0));
    s / n
}

#[test]
fn genu_reproduces_opensims_knee_moments_in_the_models_knee_frame() {
    let rec = Recording::load(&data("opensim-subject01/trial.toml")).unwrap();
    let csv = KneeMechanics::read();
    for (leg, t0, t1) in STANCES {
        let frames = stance(&rec, &csv, leg, t0, t1);
        assert!(frames.len() > 40, "{}", frames.len());
        let (mut kam, mut kfm) = (0.0f64, 0.0f64);
        for f in frames.iter().filter(|f| f.vertical_n > 200.0) {
            kam = kam.max((f.kam[3] - f.kam_csv).abs());
            kfm = kfm.max((f.kfm_model - f.kfm_csv).abs());
        }
        eprintln!(
            "{}: genu's moments in the model's knee frame vs OpenSim's (vertical GRF > 200 N): KAM within {kam:.3} N·m, KFM within {kfm:.3} N·m",
            leg.name()
        );
        // The residue is the CSV's six printed decimals and the plate file's time stamps.
        assert!(kam < 0.05 && kfm < 0.05, "KAM {kam}, KFM {kfm}");
    }
}

#[test]
fn the_kam_difference_is_the_knee_centre_and_the_shank_axes() {
    let rec = Recording::load(&data("opensim-subject01/trial.toml")).unwrap();
    let csv = KneeMechanics::read();
    for (leg, t0, t1) in STANCES {
        let f = stance(&rec, &csv, leg, t0, t1);
        let peak = |k: usize| {
            f.iter()
                .max_by(|a, b| a.kam[k].total_cmp(&b.kam[k]))
                .map(|x| (x.kam[k], x.t_s))
                .unwrap()
        };
        let (genu_peak, genu_t) = peak(0);
        let (csv_peak, csv_t) = f
            .iter()
            .max_by(|a, b| a.kam_csv.total_cmp(&b.kam_csv))
            .map(|x| (x.kam_csv, x.t_s))
            .unwrap();
        // Each part averaged over both orders of substitution, so the two add up to a − d.
        let centre = |x: &Frame| 0.5 * ((x.kam[0] - x.kam[1]) + (x.kam[2] - x.kam[3]));
        let axes = |x: &Frame| 0.5 * ((x.kam[0] - x.kam[2]) + (x.kam[1] - x.kam[3]));
        let total = mean(f.iter().map(|x| x.kam[0] - x.kam_csv));
        let centre_mean = mean(f.iter().map(centre));
        let axes_mean = mean(f.iter().map(axes));
        let lateral_nm = mean(f.iter().map(|x| x.centre_lateral_nm));
        let superior_nm = mean(f.iter().map(|x| x.centre_superior_nm));
        let offset = |c: usize| mean(f.iter().map(|x| x.offset_mm[c]));
        let axial = mean(f.iter().map(|x| x.axial_deg));
        let at_genu_peak = f.iter().find(|x| x.t_s == genu_t).unwrap();
        eprintln!(
            "{} stance {t0:.3}–{t1:.3} s, {} frames at 60 Hz:\n  \
             peak KAM: genu {genu_peak:.2} N·m at {genu_t:.3} s, OpenSim {csv_peak:.2} N·m at {csv_t:.3} s; \
             model's centre + genu's axes {:.2}, genu's centre + model's axes {:.2}, both {:.2}\n  \
             mean over stance: genu − OpenSim {total:+.2} N·m = centre {centre_mean:+.2} (lateral {lateral_nm:+.2}, superior {superior_nm:+.2}) + axes {axes_mean:+.2}\n  \
             at genu's peak: genu − OpenSim {:+.2} N·m = centre {:+.2} + axes {:+.2}; shank turned {:+.1}° about its long axis, KFM {:.1} N·m\n  \
             genu's knee centre − model's (tibia frame, mean): anterior {:+.1} mm, superior {:+.1} mm, lateral {:+.1} mm; axial rotation {axial:+.1}°",
            leg.name(),
            f.len(),
            peak(1).0,
            peak(2).0,
            peak(3).0,
            at_genu_peak.kam[0] - at_genu_peak.kam_csv,
            centre(at_genu_peak),
            axes(at_genu_peak),
            at_genu_peak.axial_deg,
            at_genu_peak.kfm_model,
            offset(0),
            offset(1),
            offset(2),
        );
        // The two parts are the whole of genu − (genu in the model's frame); what is left to
        // OpenSim is the CSV's rounding and the low-load ends of the stance.
        let residue = mean(f.iter().map(|x| x.kam[3] - x.kam_csv));
        eprintln!("  model's frame − OpenSim, mean {residue:+.3} N·m");
        assert!(residue.abs() < 0.05, "{residue}");
        assert!((centre_mean + axes_mean + residue - total).abs() < 1e-9);
        // The figures docs/validation.md gives; if the calibration changes they must be
        // measured again.
        let within = |x: f64, want: f64, tol: f64| (x - want).abs() <= tol;
        match leg {
            Leg::Right => {
                assert!(
                    within(genu_peak, 17.84, 0.3) && within(csv_peak, 12.26, 0.01),
                    "{genu_peak} {csv_peak}"
                );
                assert!(within(total, 5.03, 0.3), "{total}");
                assert!(
                    within(centre_mean, 4.05, 0.3) && within(axes_mean, 0.97, 0.3),
                    "{centre_mean} {axes_mean}"
                );
                assert!(within(offset(2), 6.1, 1.0), "lateral {}", offset(2));
                // At the first peak the axes dominate: the shank turned ~7° about its axis
                // while KFM is near its peak.
                assert!(
                    axes(at_genu_peak) > centre(at_genu_peak),
                    "{at_genu_peak:?}"
                );
            }
            Leg::Left => {
                assert!(
                    within(genu_peak, 42.32, 0.5) && within(csv_peak, 25.90, 0.01),
                    "{genu_peak} {csv_peak}"
                );
                assert!(within(total, 8.13, 0.4), "{total}");
                assert!(
                    within(centre_mean, 6.65, 0.4) && within(axes_mean, 1.49, 0.4),
                    "{centre_mean} {axes_mean}"
                );
                assert!(within(offset(2), 13.7, 1.5), "lateral {}", offset(2));
            }
        }
    }
}

#[test]
fn the_first_medial_peak_with_the_models_knee_frame() {
    // genu's pipeline with each shank pose replaced by the model's knee frame at the same
    // instant (the CSV's rows are the TRC's frames): KAM then is OpenSim's, and the first
    // medial peak shows what the knee-frame definition is worth in contact force.
    use genu_client::formats::stream::TrialSample;
    use genu_client::offline::analysis;
    use genu_client::offline::analyze;
    use genu_daemon::config::Config;

    let rec = Recording::load(&data("opensim-subject01/trial.toml")).unwrap();
    let csv = KneeMechanics::read();
    let mut cfg = Config::default();
    rec.manifest.apply_to(&mut cfg);
    let model = cfg.load_muscle_model("", "<defaults>", None).unwrap();
    let mut samples = rec.samples();
    for s in &mut samples {
        if let TrialSample::Kinematics(k) = s {
            let t = rec.recording_time_s(k.t_ns);
            let row = (0..csv.rows.len())
                .min_by(|a, b| {
                    (csv.get(*a, "time") - t)
                        .abs()
                        .total_cmp(&(csv.get(*b, "time") - t).abs())
                })
                .unwrap();
            for (leg, sfx) in [(Leg::Right, "r"), (Leg::Left, "l")] {
                let shank = Segment::of_leg(leg)[1];
                if k.valid_mask & shank.bit() != 0 {
                    k.segments[shank.index()] = csv.knee(row, sfx).to_wire();
                }
            }
        }
    }
    let ours = analyze::analyze(&cfg, &rec).unwrap();
    let theirs = analysis::run(&cfg, model, &samples, rec.time_origin_s).unwrap();
    for leg in Leg::BOTH {
        let step = |a: &analysis::Analysis| *a.steps.iter().find(|s| s.leg == leg as u32).unwrap();
        let (a, b) = (step(&ours), step(&theirs));
        // The first hump itself: the largest medial force in the first 30 % of stance, with
        // the frame it is in.
        let hump = |r: &analysis::Analysis, st: &genu_schemas::StepEvent| {
            let end = st.t_heel_strike_ns + (st.t_toe_off_ns - st.t_heel_strike_ns) * 3 / 10;
            *r.frames
                .iter()
                .filter(|f| f.t_source_ns >= st.t_heel_strike_ns && f.t_source_ns <= end)
                .max_by(|x, y| {
                    x.legs[leg.index()]
                        .medial_n
                        .total_cmp(&y.legs[leg.index()].medial_n)
                })
                .unwrap()
        };
        let (ha, hb) = (hump(&ours, &a), hump(&theirs, &b));
        let (la, lb) = (ha.legs[leg.index()], hb.legs[leg.index()]);
        // KAM enters the split directly, ΔKAM/d (d = 40 mm, no plateau tilt); the rest of the
        // change is the muscles', whose external moments and angles move with the shank too.
        let via_split = (la.kam_nm - lb.kam_nm) / 0.040;
        eprintln!(
            "{}: first hump {:.0} N at {:.3} s with genu's knee frame (KAM {:.2} N·m), {:.0} N at {:.3} s with the model's (KAM {:.2} N·m): {:+.0} N, ΔKAM/d {:+.0} N; \
             step first peaks (0–50 %) {:.0} / {:.0} N",
            leg.name(),
            la.medial_n,
            ours.time_s(ha.t_source_ns),
            la.kam_nm,
            lb.medial_n,
            theirs.time_s(hb.t_source_ns),
            lb.kam_nm,
            la.medial_n - lb.medial_n,
            via_split,
            a.peak1_medial_n,
            b.peak1_medial_n,
        );
        assert_eq!(ha.t_source_ns, hb.t_source_ns);
        if leg == Leg::Right {
            // docs/validation.md's figures.
            assert!((la.medial_n - 1358.1).abs() < 2.0, "{}", la.medial_n);
            assert!((lb.medial_n - 1179.1).abs() < 15.0, "{}", lb.medial_n);
            assert!((via_split - 202.0).abs() < 20.0, "{via_split}");
        }
    }
}
