//! C3D reader: any bytes give `Ok` or a clean `Err` naming the file, and an `Ok` is
//! self-consistent (one time per frame or sample, every plate on the analog time axis).
#![no_main]

use genu_client::formats::trial::parse_c3d;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    match parse_c3d(data, "fuzz.c3d") {
        Ok(c) => {
            assert_eq!(c.markers.frames.len(), c.markers.time_s.len());
            assert!(c.markers.frames.iter().all(|f| f.len() == c.markers.labels.len()));
            assert!(c.forces.plates.iter().all(|p| p.len() == c.forces.time_s.len()));
            assert_eq!(c.plate_corners_m.len(), c.forces.plates.len());
            assert!(c.model_outputs.iter().all(|o| o.values.len() == c.markers.time_s.len()));
        }
        Err(e) => assert!(e.to_string().starts_with("fuzz.c3d")),
    }
});
