//! Config parser: any UTF-8 gives a config or an error naming its origin, as genud's
//! `resolve` sees it (parse, validate, load the muscle model). A config that passes must also
//! build a pipeline that takes a frame without panicking.
#![no_main]

use genu_daemon::config::Config;
use genu_daemon::pipeline::Pipeline;
use genu_schemas::ForcePlateFrame;
use libfuzzer_sys::fuzz_target;

const ORIGIN: &str = "<fuzz>";

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let cfg = match Config::from_toml(text, ORIGIN) {
        Ok(cfg) => cfg,
        Err(e) => {
            assert!(e.to_string().starts_with(ORIGIN), "{e}");
            return;
        }
    };
    // genud validates again after its command-line overrides; with none it must agree.
    if let Err(e) = cfg.validate(text, ORIGIN) {
        panic!("from_toml accepted what validate rejects: {e}");
    }
    let _ = cfg.hash();
    // A model path would make the fuzzer read files named by its input; the embedded model
    // still checks every `[weights]` name.
    if cfg.subject.model.is_some() {
        return;
    }
    let model = match cfg.load_muscle_model(text, ORIGIN, None) {
        Ok(model) => model,
        Err(e) => {
            assert!(e.to_string().starts_with(ORIGIN), "{e}");
            return;
        }
    };
    if let Ok(mut pipeline) = Pipeline::with_model(&cfg, model) {
        let frame = ForcePlateFrame {
            t_ns: 1_000_000_000,
            plate_count: 2,
            ..ForcePlateFrame::default()
        };
        let out = pipeline.process_plates(&frame);
        assert_eq!(out.frame.seq, frame.seq);
    }
});
