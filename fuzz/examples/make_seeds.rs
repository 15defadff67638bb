//! Writes the pipeline targets' seeds: two gait cycles of a subject standing on two plates,
//! encoded in the targets' input format (see `genu_fuzz`), so that fuzzing starts from
//! inputs that reach stance detection, static optimisation and step events.
//!
//! `cargo run --release --example make_seeds` from `fuzz/`.

use std::f64::consts::PI;

/// A plausible-quantity field: tag 0, then `value / scale` as an `i16`.
fn quantity(out: &mut Vec<u8>, value: f64, scale: f64) {
    out.push(0);
    let q = (value / scale)
        .round()
        .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16;
    out.extend_from_slice(&q.to_le_bytes());
}

/// A regular clock tick: seq + 1, t + one period, no jitter.
fn tick(out: &mut Vec<u8>) {
    out.extend_from_slice(&[0, 0, 0]);
}

/// A kinematics frame, every segment valid, the standing pose with the thighs flexed by
/// `hip` and the shanks and feet by `hip − knee` about the lab Y axis (rad).
fn kinematics(out: &mut Vec<u8>, hip: f64, knee: f64) {
    tick(out);
    out.push(0); // all segments valid
    let step = PI / 128.0;
    let pitch = |a: f64| ((a / step).round() as i8) as u8;
    for segment in 0..7 {
        let a = match segment {
            0 => 0.0,
            1 | 4 => hip,
            _ => hip - knee,
        };
        out.push(0); // an exact rotation
        out.extend_from_slice(&[0; 6]); // at the standing origin
        out.extend_from_slice(&[0, pitch(a), 0]);
    }
}

/// A plate frame with 2 plates: `fz` N under each standing foot, COPs 5 cm ahead of the
/// ankles.
fn plates(out: &mut Vec<u8>, fz: [f64; 2]) {
    tick(out);
    out.push(2);
    for (f, y) in fz.into_iter().zip([-0.085, 0.085]) {
        quantity(out, 0.0, 0.05);
        quantity(out, 0.0, 0.05);
        quantity(out, f, 0.1);
        quantity(out, 0.05, 1e-4);
        quantity(out, y, 1e-4);
        quantity(out, 0.0, 1e-4);
        quantity(out, 0.0, 1e-3);
        out.push(0);
    }
}

/// Loading of one stance at fraction `s` of it: a double hump of about 1 BW.
fn stance_force(s: f64) -> f64 {
    if (0.0..=1.0).contains(&s) {
        700.0 * (PI * s).sin() * (1.0 + 0.15 * (3.0 * PI * s).sin())
    } else {
        0.0
    }
}

fn main() -> std::io::Result<()> {
    // 1.2 s cycles at 100 Hz kinematics, ten plate frames per pose; the right stance takes
    // the first 60 % of a cycle, the left starts half a cycle later (10 % double support at
    // each end). Two cycles complete a stance of each leg.
    let (poses_per_cycle, cycles) = (120, 2);
    let mut plate_input = Vec::new();
    let mut kinematics_input = Vec::new();
    for k in 0..poses_per_cycle * cycles {
        let phase = (k % poses_per_cycle) as f64 / poses_per_cycle as f64;
        let hip = 0.35 * (2.0 * PI * phase).cos();
        let knee = 0.1 + 0.45 * (0.5 - 0.5 * (2.0 * PI * (phase - 0.7)).cos()).powi(2);
        let right = |p: f64| stance_force(p / 0.6);
        let left = |p: f64| stance_force(((p + 0.5) % 1.0) / 0.6);

        plate_input.push(7); // one kinematics record
        kinematics(&mut plate_input, hip, knee);
        // Ten plate frames per pose, as two records of one frame repeated five times.
        for j in 0..2 {
            let p = phase + j as f64 / (2.0 * poses_per_cycle as f64);
            plate_input.push(4 << 3);
            plates(&mut plate_input, [right(p), left(p)]);
        }

        let load = u8::from(right(phase) > 0.0) | (u8::from(left(phase) > 0.0) << 1);
        kinematics_input.push(load);
        kinematics(&mut kinematics_input, hip, knee);
    }
    std::fs::create_dir_all("seeds/plate_frame")?;
    std::fs::create_dir_all("seeds/kinematics_frame")?;
    std::fs::write("seeds/plate_frame/gait.bin", &plate_input)?;
    std::fs::write("seeds/kinematics_frame/gait.bin", &kinematics_input)?;
    println!(
        "plate_frame: {} bytes, kinematics_frame: {} bytes",
        plate_input.len(),
        kinematics_input.len()
    );
    Ok(())
}
