//! A radiograph landmark file (any UTF-8) gives landmarks or an error naming the file, and
//! every model then gives forces or an error naming the landmark: never a panic, never a
//! non-finite force.
#![no_main]

use genu_client::offline::radiograph::{Model, Stance, evaluate, landmarks};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(r) = landmarks::parse(text, "<fuzz>.toml") else { return };
    for model in Model::ALL {
        for stance in Stance::BOTH {
            if let Ok(x) = evaluate(&r, model, stance) {
                assert!(x.resultant_n.is_finite(), "{model:?} {stance:?}: {x:?}");
            }
        }
    }
});
