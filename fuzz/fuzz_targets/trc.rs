//! TRC reader: any bytes give `Ok` or a clean `Err` naming the file, and an `Ok` is
//! self-consistent (one time per frame, one position per marker).
#![no_main]

use genu_client::formats::trial::{LabConvention, parse_trc};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    match parse_trc(&text, "fuzz.trc", LabConvention::YUpOpenSim) {
        Ok(m) => {
            assert_eq!(m.frames.len(), m.time_s.len());
            assert!(m.frames.iter().all(|f| f.len() == m.labels.len()));
            assert!(m.rate_hz.is_finite() && m.rate_hz > 0.0);
        }
        Err(e) => assert!(e.to_string().starts_with("fuzz.trc")),
    }
});
