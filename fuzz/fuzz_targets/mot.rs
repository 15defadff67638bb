//! OpenSim table reader, GRF extraction and STO writer: any bytes give `Ok` or a clean `Err`
//! naming the file; a table that parses writes back as an STO that parses to the same table.
#![no_main]

use genu_client::formats::trial::{LabConvention, grf_from_table, parse_table, write_sto};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let table = match parse_table(&text, "fuzz.mot") {
        Ok(t) => t,
        Err(e) => {
            assert!(e.to_string().starts_with("fuzz.mot"));
            return;
        }
    };
    assert!(table.rows.iter().all(|r| r.len() == table.labels.len()));
    match grf_from_table(&table, LabConvention::YUpOpenSim, "fuzz.mot") {
        Ok(f) => assert!(f.plates.iter().all(|p| p.len() == f.time_s.len())),
        Err(e) => assert!(e.to_string().starts_with("fuzz.mot")),
    }
    // Round trip: whatever parsed must write and read back unchanged (an empty name is
    // written as `genu`).
    let mut out = Vec::new();
    if write_sto(&mut out, &table).is_err() {
        return;
    }
    let back = parse_table(&String::from_utf8_lossy(&out), "fuzz.sto").expect("own STO parses");
    assert_eq!(back.labels, table.labels);
    assert_eq!(back.header, table.header);
    assert_eq!(back.in_degrees, table.in_degrees);
    if !table.name.is_empty() {
        assert_eq!(back.name, table.name);
    }
    assert_eq!(back.rows.len(), table.rows.len());
    for (a, b) in back.rows.iter().zip(&table.rows) {
        for (x, y) in a.iter().zip(b) {
            assert!(x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()), "{x} != {y}");
        }
    }
});
