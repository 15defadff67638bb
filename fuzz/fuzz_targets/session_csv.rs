//! The session report's readers of steps.csv and frames.csv: any UTF-8 gives rows or an
//! error naming the file, and parsed steps can be summarised.
#![no_main]

use genu_client::feedback::scoring::Metric;
use genu_client::offline::report::{self, ReportSettings};
use libfuzzer_sys::fuzz_target;

const PATH: &str = "<fuzz>.csv";

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match report::parse_steps(text, PATH) {
        Ok(rows) => {
            let settings = ReportSettings {
                metric: Metric::FirstPeak,
                baseline_steps: 3,
                target_change_pct: -15.0,
                baseline: None,
            };
            let _ = report::summarise(&rows, &settings);
        }
        Err(e) => assert!(e.to_string().starts_with(PATH), "{e}"),
    }
    if let Err(e) = report::parse_frames(text, PATH) {
        assert!(e.to_string().starts_with(PATH), "{e}");
    }
});
