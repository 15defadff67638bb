//! `genu track`'s tracker on an arbitrary marker stream: layouts (the vicon-walking preset's
//! names, or raw bytes that may be torn, overlong or not UTF-8) and marker frames (positions
//! near a standing pose or raw bits, arbitrary valid masks, layout ids and counts), with
//! recalibrations. A short live calibration lets the input reach tracking. Every marker frame
//! gives one kinematics frame with its seq and time, and every valid segment is finite.
#![no_main]

use std::sync::OnceLock;

use genu_client::body::marker_sets::{RawMarkerSet, load_marker_set};
use genu_client::live::track::{CalibrationSource, Tracker};
use genu_fuzz::Bytes;
use genu_schemas::{MAX_MARKERS, MarkerFrame, MarkerLayout};
use libfuzzer_sys::fuzz_target;

fn names() -> &'static Vec<String> {
    static NAMES: OnceLock<Vec<String>> = OnceLock::new();
    NAMES.get_or_init(|| set().marker_names())
}

fn set() -> RawMarkerSet {
    load_marker_set("vicon-walking", std::path::Path::new(".")).expect("the preset parses")
}

fuzz_target!(|data: &[u8]| {
    let mut b = Bytes::new(data);
    let mut tracker = Tracker::new(set(), CalibrationSource::Live { seconds: 0.1 });
    let good = MarkerLayout::from_names(names()).expect("the preset's names fit a layout");
    let mut t_ns = 0u64;
    let mut seq = 0u64;
    while !b.is_empty() {
        match b.u8() % 8 {
            0 => {
                let _ = tracker.on_layout(&good);
            }
            1 => {
                let mut raw = good;
                raw.layout_id = u64::from_le_bytes(b.array());
                raw.marker_count = u32::from(b.u8()) * 2;
                let at = usize::from(b.u8()) % MAX_MARKERS;
                raw.names[at] = b.array();
                let _ = tracker.on_layout(&raw);
            }
            2 => {
                let _ = tracker.recalibrate(f64::from(b.u8()) / 100.0);
            }
            _ => {
                let mut f = MarkerFrame::for_layout(&good, seq, t_ns);
                if b.u8() < 16 {
                    f.layout_id = u64::from_le_bytes(b.array());
                    f.marker_count = u32::from_le_bytes(b.array());
                }
                let mask: [u8; 8] = b.array();
                for i in 0..good.marker_count as usize {
                    if mask[i % 8] & (1 << (i / 8 % 8)) == 0 {
                        continue;
                    }
                    // A marker on a 1 m grid by index, moved by the input, or raw bits.
                    let tag = b.u8();
                    let base = [(i % 5) as f64 * 0.1, (i / 5 % 5) as f64 * 0.1, (i / 25) as f64 * 0.3];
                    let p = if tag < 240 {
                        let d: [u8; 3] = b.array();
                        base.iter().zip(d).map(|(v, d)| v + f64::from(d as i8) * 1e-3).collect::<Vec<_>>()
                    } else {
                        (0..3).map(|_| f64::from_bits(u64::from_le_bytes(b.array()))).collect()
                    };
                    f.set(i, [p[0], p[1], p[2]]);
                }
                let (pose, _) = tracker.on_frame(&f);
                assert_eq!((pose.seq, pose.t_ns), (f.seq, f.t_ns));
                for (i, s) in pose.segments.iter().enumerate() {
                    if pose.valid_mask & (1 << i) != 0 {
                        assert!(s.origin_m.iter().chain(&s.rotation).all(|v| v.is_finite()), "{s:?}");
                    }
                }
                seq += 1;
                t_ns += 10_000_000;
            }
        }
    }
});
