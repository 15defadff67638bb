//! The trial readers on the real bundled recordings: happy-path numbers checked against what
//! the files are known to hold, then many deterministic truncations and corruptions of the
//! same files, each of which must give `Ok` or a clean `Err` naming the file, never a panic
//! (docs/reliability.md). Runs in CI without a fuzzer; `fuzz/` explores further.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::data;

use std::panic::{AssertUnwindSafe, catch_unwind};

use genu_client::formats::trial::{
    LabConvention, ReadError, Table, grf_from_table, parse_c3d, parse_table, parse_trc, read_c3d,
    read_table, read_trc, write_sto,
};

const G: f64 = 9.81;
/// subject01 (OpenSim example data, scaled model).
const SUBJECT01_KG: f64 = 72.6;
/// walking_1.c3d holds no mass; the mean total vertical force says about 62.6 kg.
const VICON_KG: f64 = 62.6;

fn text(rel: &str) -> String {
    std::fs::read_to_string(data(rel)).unwrap()
}

const TRC: &str = "opensim-subject01/subject01_walk1.trc";
const STATIC_TRC: &str = "opensim-subject01/subject01_static.trc";
const GRF: &str = "opensim-subject01/subject01_walk1_grf.mot";
const IK: &str = "opensim-subject01/subject01_walk1_ik.mot";
const ID: &str = "opensim-subject01/subject01_walk1_id.sto";
const C3D: &str = "vicon-walking/walking_1.c3d";

// --- happy paths ------------------------------------------------------------------------------

#[test]
fn subject01_trc_markers_in_metres_and_genu_lab() {
    let m = read_trc(&data(TRC), LabConvention::YUpOpenSim).unwrap();
    assert_eq!(m.labels.len(), 41);
    assert_eq!(m.frames.len(), 151);
    assert_eq!(m.time_s.len(), 151);
    assert_eq!(m.rate_hz, 60.0);
    // File: R.ASIS = (617.24762, 1055.27502, 170.78198) mm, X fwd / Y up / Z right
    // → genu (x, −z, y) in m.
    let rasis = m.frames[0][m.index_of("R.ASIS").unwrap()];
    let want = [0.617_247_62, -0.170_781_98, 1.055_275_02];
    for k in 0..3 {
        assert!((rasis[k] - want[k]).abs() < 1e-9, "{rasis:?}");
    }
    // Right is −Y in genu's lab when walking +X: R.ASIS is to the right of L.ASIS.
    let lasis = m.frames[0][m.index_of("L.ASIS").unwrap()];
    assert!(rasis[1] < lasis[1]);
    assert!(
        m.frames
            .iter()
            .flatten()
            .all(|p| p.iter().all(|v| v.is_finite()))
    );

    let s = read_trc(&data(STATIC_TRC), LabConvention::YUpOpenSim).unwrap();
    assert_eq!(s.frames.len(), 300);
    assert!(s.index_of("R.Knee.Lat").is_some() && s.index_of("R.Ankle.Med").is_some());
}

#[test]
fn subject01_grf_mot_two_plates_body_weight_up() {
    let table = read_table(&data(GRF)).unwrap();
    assert_eq!(table.rows.len(), 1501);
    let f = grf_from_table(&table, LabConvention::YUpOpenSim, GRF).unwrap();
    assert_eq!(f.plates.len(), 2);
    assert!((f.rate_hz - 600.0).abs() < 0.5, "{}", f.rate_hz);
    assert_eq!(f.time_s.len(), 1501);
    let bw = SUBJECT01_KG * G;
    for (i, p) in f.plates.iter().enumerate() {
        let peak = p.force_n.iter().map(|v| v[2]).fold(f64::MIN, f64::max);
        assert!(
            (1.0..=1.3).contains(&(peak / bw)),
            "plate {i}: peak {peak} N = {} BW",
            peak / bw
        );
        // Loaded COPs lie on the floor (OpenSim y ≈ 0 → genu z ≈ 0).
        for (force, cop) in p.force_n.iter().zip(&p.cop_m) {
            if force[2] > 50.0 {
                assert!(cop[2].abs() < 0.05, "{cop:?}");
            }
        }
    }
    // The first plate is the unprefixed one: its first vertical force is the file's
    // ground_force_vy of row 1 (745.466 N).
    assert!((f.plates[0].force_n[0][2] - 745.466_114_2).abs() < 1e-6);
    // Free moment = ground_torque_y (OpenSim vertical).
    assert!((f.plates[0].free_moment_nm[0] - 13.537_834_45).abs() < 1e-9);
}

#[test]
fn ik_mot_and_id_sto_parse() {
    let ik = read_table(&data(IK)).unwrap();
    assert_eq!(ik.name, "Coordinates");
    assert!(ik.in_degrees);
    assert_eq!(ik.rows.len(), 73);
    let knee = ik.column("knee_angle_r").unwrap();
    assert!(knee.iter().all(|v| (-90.0..=10.0).contains(v)), "{knee:?}");

    let id = read_table(&data(ID)).unwrap();
    assert!(!id.in_degrees);
    assert_eq!(id.rows.len(), 73);
    assert_eq!(id.labels.len(), 24);
    assert!(id.column("knee_angle_r_moment").is_some());
    assert!(id.column("no_such_column").is_none());
}

/// Stance count with a 20 N off / 30 N on hysteresis and a 0.2 s minimum (c3d.md: a plain
/// 20 N threshold gives 1–5-sample blips at toe-off).
fn stances(fz: &[f64], rate_hz: f64) -> Vec<(usize, usize)> {
    let (mut on, mut start, mut out) = (false, 0, Vec::new());
    for (i, &f) in fz.iter().enumerate() {
        if !on && f > 30.0 {
            (on, start) = (true, i);
        } else if on && f < 20.0 {
            on = false;
            if (i - start) as f64 / rate_hz >= 0.2 {
                out.push((start, i));
            }
        }
    }
    out
}

#[test]
fn vicon_c3d_markers_plates_and_origin_fix() {
    let c = read_c3d(&data(C3D)).unwrap();
    assert_eq!(c.markers.labels.len(), 34);
    assert_eq!(c.markers.labels[0], "RASI");
    assert_eq!(c.markers.rate_hz, 200.0);
    assert_eq!(c.markers.frames.len(), 1732);
    assert_eq!(c.analog_rate_hz, 1000.0);
    assert_eq!(c.forces.rate_hz, 1000.0);
    assert_eq!(c.forces.time_s.len(), 1732 * 5);
    assert_eq!(c.forces.plates.len(), 2);
    assert_eq!(c.plate_corners_m.len(), 2);
    // Markers in metres: the pelvis is about 1 m up.
    let rasi = c.markers.frames[0][0];
    assert!((0.8..1.2).contains(&rasi[2]), "{rasi:?}");

    let bw = VICON_KG * G;
    for (i, p) in c.forces.plates.iter().enumerate() {
        let fz: Vec<f64> = p.force_n.iter().map(|f| f[2]).collect();
        let peak = fz.iter().copied().fold(f64::MIN, f64::max);
        assert!(
            (1.0..=1.3).contains(&(peak / bw)),
            "plate {i}: {peak} N = {} BW",
            peak / bw
        );
        let steps = stances(&fz, c.analog_rate_hz);
        assert!(steps.len() >= 5, "plate {i}: {} stances", steps.len());

        // COP on its plate while loaded (stance threshold 20 N).
        let cs = c.plate_corners_m[i];
        let lo = |k: usize| cs.iter().map(|c| c[k]).fold(f64::MAX, f64::min);
        let hi = |k: usize| cs.iter().map(|c| c[k]).fold(f64::MIN, f64::max);
        let loaded: Vec<usize> = (0..p.len()).filter(|&j| fz[j] >= 20.0).collect();
        let inside = loaded
            .iter()
            .filter(|&&j| {
                let cop = p.cop_m[j];
                (0..2).all(|k| cop[k] >= lo(k) && cop[k] <= hi(k))
            })
            .count();
        let pct = 100.0 * inside as f64 / loaded.len() as f64;
        assert!(
            pct >= 99.0,
            "plate {i}: COP on the plate for {pct:.2} % of loaded samples"
        );
        // Unloaded: the plate centre.
        let centre = [0, 1, 2].map(|k| cs.iter().map(|c| c[k]).sum::<f64>() / 4.0);
        let unloaded = (0..p.len()).find(|&j| fz[j].abs() < 5.0).unwrap();
        assert!((0..3).all(|k| (p.cop_m[unloaded][k] - centre[k]).abs() < 1e-12));
    }
    for plate in 1..=2 {
        assert!(
            c.notes.iter().any(|n| n
                .starts_with(&format!("plate {plate}: with FORCE_PLATFORM:ORIGIN"))
                && n.contains("negated ORIGIN")),
            "{:#?}",
            c.notes
        );
    }
    // Free moment: plate 2's is a few N·m. Plate 1's Mz1 channel does not carry the moment of
    // the shear forces about the sensor origin that Mx1/My1 imply (its Mz fits Fx, Fy and the
    // COP with R² 0.29, plate 2's with 0.97), so its free moment comes out at 10–50 N·m; the
    // reader reports that rather than hide it.
    let median_abs = |p: usize| {
        let s = &c.forces.plates[p];
        let mut v: Vec<f64> = (0..s.len())
            .filter(|&j| s.force_n[j][2] >= 20.0)
            .map(|j| s.free_moment_nm[j].abs())
            .collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    assert!(median_abs(1) < 5.0, "plate 2 median |Tz| {}", median_abs(1));
    assert!(
        c.notes
            .iter()
            .any(|n| n.starts_with("plate 1: median |free moment|"))
    );
    assert!(
        !c.notes
            .iter()
            .any(|n| n.starts_with("plate 2: median |free moment|"))
    );
}

#[test]
fn sto_write_read_round_trip_is_exact() {
    let table = Table {
        name: "genu analyze".to_owned(),
        header: vec![
            ("DataType".to_owned(), "double".to_owned()),
            (
                String::new(),
                "Units are S.I. units (second, meters, Newtons, ...)".to_owned(),
            ),
        ],
        in_degrees: false,
        labels: vec!["time".into(), "medial_n".into(), "kam_nm".into()],
        rows: (0..200)
            .map(|i| {
                let t = i as f64 / 600.0;
                vec![
                    t,
                    1_234.567_890_123 * (t * 7.0).sin(),
                    -1e-9 * i as f64 + 1e20 * t,
                ]
            })
            .collect(),
    };
    let mut out = Vec::new();
    write_sto(&mut out, &table).unwrap();
    let back = parse_table(std::str::from_utf8(&out).unwrap(), "rt.sto").unwrap();
    assert_eq!(back, table);

    // A real file survives read → write → read unchanged.
    let id = read_table(&data(ID)).unwrap();
    let mut out = Vec::new();
    write_sto(&mut out, &id).unwrap();
    assert_eq!(
        parse_table(std::str::from_utf8(&out).unwrap(), "id.sto").unwrap(),
        id
    );

    // A ragged table is refused, not written.
    let mut bad = table.clone();
    bad.rows[3].pop();
    assert!(write_sto(&mut Vec::new(), &bad).is_err());
}

// --- corruptions ------------------------------------------------------------------------------

/// Runs `parse` and checks the outcome is `Ok` or an `Err` naming `origin`; a panic is
/// reported with the case that caused it.
fn check<T>(case: &str, origin: &str, parse: impl FnOnce() -> Result<T, ReadError>) -> bool {
    match catch_unwind(AssertUnwindSafe(parse)) {
        Ok(Ok(_)) => true,
        Ok(Err(e)) => {
            let msg = e.to_string();
            assert!(
                msg.starts_with(origin),
                "{case}: error does not name the file: {msg}"
            );
            false
        }
        Err(_) => panic!("{case}: the reader panicked"),
    }
}

/// A small deterministic generator (64-bit LCG), so every run tries the same corruptions.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        self.0 >> 33
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Line-level corruptions of a text file: truncation at every `step` lines and inside lines,
/// deleted and duplicated lines, numbers replaced with NaN text or junk, counts edited.
fn text_corruptions(original: &str, step: usize, seed: u64) -> Vec<(String, String)> {
    let lines: Vec<&str> = original.split_inclusive('\n').collect();
    let mut out = Vec::new();
    for n in (0..lines.len()).step_by(step) {
        out.push((format!("first {n} lines"), lines[..n].concat()));
        let cut = lines[..n].concat().len() + lines[n].len() / 2;
        out.push((
            format!("cut inside line {}", n + 1),
            original[..cut].to_owned(),
        ));
    }
    let mut rng = Lcg(seed);
    for _ in 0..60 {
        let k = rng.below(lines.len());
        let mut del = lines.clone();
        del.remove(k);
        out.push((format!("line {} deleted", k + 1), del.concat()));
        let mut dup = lines.clone();
        dup.insert(k, lines[k]);
        out.push((format!("line {} duplicated", k + 1), dup.concat()));
        // Replace one cell of one line with NaN text, junk or an empty cell.
        let cells: Vec<&str> = lines[k].split('\t').collect();
        let c = rng.below(cells.len());
        for repl in ["NaN", "1.2.3", "", "-inf", "1e999"] {
            let mut cs = cells.clone();
            cs[c] = repl;
            let mut l = lines.clone();
            let joined = cs.join("\t");
            l[k] = &joined;
            out.push((
                format!("line {} cell {} = {repl:?}", k + 1, c + 1),
                l.concat(),
            ));
        }
    }
    // Header counts off by one either way (TRC NumFrames, MOT nRows/nColumns).
    for (from, to) in [
        ("\t151\t41\t", "\t150\t41\t"),
        ("\t151\t41\t", "\t152\t41\t"),
        ("\t151\t41\t", "\t151\t40\t"),
        ("\t300\t", "\t299\t"),
        ("nRows=1501", "nRows=1500"),
        ("nRows=73", "nRows=74"),
        ("nColumns=19", "nColumns=18"),
        ("nColumns=24", "nColumns=25"),
        ("endheader", "endhead"),
        ("inDegrees=yes", "inDegrees=maybe"),
        ("\tmm\t", "\tfurlongs\t"),
    ] {
        if original.contains(from) {
            out.push((format!("{from:?} → {to:?}"), original.replacen(from, to, 1)));
        }
    }
    out.push(("CRLF".into(), original.replace('\n', "\r\n")));
    out.push(("empty".into(), String::new()));
    out
}

#[test]
fn trc_corruptions_never_panic_and_truncation_is_an_error() {
    for rel in [TRC, STATIC_TRC] {
        let original = text(rel);
        let lines = original.split_inclusive('\n').count();
        for (case, t) in text_corruptions(&original, 7, 1) {
            let ok = check(&case, rel, || parse_trc(&t, rel, LabConvention::YUpOpenSim));
            // Losing whole data rows must never pass silently.
            if let Some(rest) = case.strip_prefix("first ") {
                let n: usize = rest.split(' ').next().unwrap().parse().unwrap();
                assert!(!ok || n >= lines - 1, "{rel}: {case} parsed");
            }
        }
    }
    // The error says where: a TRC cut after 100 of its 151 frames.
    let original = text(TRC);
    let cut: String = original.split_inclusive('\n').take(6 + 100).collect();
    let e = parse_trc(&cut, TRC, LabConvention::YUpOpenSim)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("NumFrames") && e.contains("151") && e.contains("100"),
        "{e}"
    );
}

#[test]
fn mot_and_sto_corruptions_never_panic_and_truncation_is_an_error() {
    for rel in [GRF, IK, ID] {
        let original = text(rel);
        let lines = original.split_inclusive('\n').count();
        let step = if rel == GRF { 53 } else { 5 };
        for (case, t) in text_corruptions(&original, step, 2) {
            let ok = check(&case, rel, || {
                let table = parse_table(&t, rel)?;
                if rel == GRF {
                    grf_from_table(&table, LabConvention::YUpOpenSim, rel)?;
                }
                Ok(())
            });
            if let Some(rest) = case.strip_prefix("first ") {
                let n: usize = rest.split(' ').next().unwrap().parse().unwrap();
                assert!(!ok || n >= lines - 1, "{rel}: {case} parsed");
            }
        }
    }
    let e = parse_table(&text(GRF).replacen("nRows=1501", "nRows=1502", 1), GRF)
        .unwrap_err()
        .to_string();
    assert!(e.starts_with(&format!("{GRF}:3: nRows:")), "{e}");
}

/// A valid C3D cut down to its first `frames` frames (header last frame rewritten), so the
/// many corruptions below each parse a small file. Knows the layout of this Intel, float file.
fn shrunk_c3d(bytes: &[u8], frames: usize) -> Vec<u8> {
    let word = |i: usize| u16::from_le_bytes([bytes[2 * i - 2], bytes[2 * i - 1]]) as usize;
    let (points, analog, first, data_block) = (word(2), word(3), word(4), word(9));
    let frame_bytes = (4 * points + analog) * 4;
    let end = (data_block - 1) * 512 + frames * frame_bytes;
    let mut out = bytes[..end].to_vec();
    out[8..10].copy_from_slice(&((first + frames - 1) as u16).to_le_bytes());
    out
}

#[test]
fn c3d_truncations_are_errors_naming_the_byte() {
    let full = std::fs::read(data(C3D)).unwrap();
    let small = shrunk_c3d(&full, 40);
    let parsed = parse_c3d(&small, C3D).unwrap();
    assert_eq!(parsed.markers.frames.len(), 40);
    assert_eq!(parsed.forces.time_s.len(), 200);
    // Every truncation of the small file is an error (its data end is its file end); finely
    // in the header and parameters, coarser through the data.
    let mut cuts: Vec<usize> = (0..12_288.min(small.len())).step_by(97).collect();
    cuts.extend((12_288..small.len()).step_by(1_009));
    for cut in cuts {
        let ok = check(&format!("small cut at {cut}"), C3D, || {
            parse_c3d(&small[..cut], C3D)
        });
        assert!(!ok, "truncated at byte {cut} of {} but parsed", small.len());
    }
    // The real file, truncated through its data section.
    for cut in (1_000..full.len()).step_by(250_007) {
        assert!(!check(&format!("full cut at {cut}"), C3D, || parse_c3d(
            &full[..cut],
            C3D
        )));
    }
    let e = parse_c3d(&full[..full.len() / 2], C3D)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with(&format!("{C3D}: byte ")) && e.contains("truncated"),
        "{e}"
    );
}

#[test]
fn c3d_corruptions_never_panic() {
    let full = std::fs::read(data(C3D)).unwrap();
    let small = shrunk_c3d(&full, 20);
    let data_start = (u16::from_le_bytes([small[16], small[17]]) as usize - 1) * 512;
    let mut rng = Lcg(3);
    let mut cases: Vec<(String, Vec<u8>)> = Vec::new();
    // Single byte flips and overwrites, weighted to the header and parameter section where a
    // byte changes the meaning of everything after it.
    for _ in 0..1500 {
        let at = if rng.below(4) == 0 {
            rng.below(small.len())
        } else {
            rng.below(data_start)
        };
        let mut b = small.clone();
        let v = match rng.below(4) {
            0 => b[at] ^ (1 << rng.below(8)),
            1 => 0,
            2 => 0xff,
            _ => rng.below(256) as u8,
        };
        b[at] = v;
        cases.push((format!("byte {at} = 0x{v:02x}"), b));
    }
    // Header words set to extremes.
    for w in 1..=12 {
        for v in [0u16, 1, 0x7fff, 0x8000, 0xffff] {
            let mut b = small.clone();
            b[2 * w - 2..2 * w].copy_from_slice(&v.to_le_bytes());
            cases.push((format!("header word {w} = {v}"), b));
        }
    }
    // Runs of bytes zeroed or duplicated.
    for _ in 0..100 {
        let at = rng.below(data_start);
        let len = 1 + rng.below(64);
        let mut b = small.clone();
        let end = (at + len).min(b.len());
        b[at..end].fill(0);
        cases.push((format!("bytes {at}..{end} zeroed"), b));
        let mut d = small.clone();
        let chunk = small[at..end].to_vec();
        d.splice(at..at, chunk);
        cases.push((format!("bytes {at}..{end} duplicated"), d));
    }
    for (case, bytes) in cases {
        check(&case, C3D, || parse_c3d(&bytes, C3D));
    }
}
