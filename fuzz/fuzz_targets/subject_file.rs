//! The subject file's parser: any UTF-8 gives a subject file or an error naming the file, and
//! a subject file writes as TOML that reads back to the same file.
#![no_main]

use genu_client::feedback::scoring::SubjectFile;
use libfuzzer_sys::fuzz_target;

const PATH: &str = "<fuzz>.toml";

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match SubjectFile::from_toml(text, PATH) {
        Ok(file) => {
            let back = SubjectFile::from_toml(&file.to_toml(), PATH)
                .unwrap_or_else(|e| panic!("a written subject file does not read back: {e}"));
            assert_eq!(back, file);
        }
        Err(e) => assert!(e.to_string().starts_with(PATH), "{e}"),
    }
});
