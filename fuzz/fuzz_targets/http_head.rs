//! The patient screen's request reader and parser: any bytes, arriving in any chunks, give a
//! head or an error, and a parsed head routes to one of the screen's routes.
#![no_main]

use std::io::Read;

use genu_client::live::screen::http::{self, MAX_HEAD_BYTES};
use libfuzzer_sys::fuzz_target;

/// Hands out the input a few bytes at a time, as a socket may; the first byte sets how many.
struct Chunks<'a>(&'a [u8], usize);

impl Read for Chunks<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.1.min(self.0.len()).min(buf.len());
        buf[..n].copy_from_slice(&self.0[..n]);
        self.0 = &self.0[n..];
        Ok(n)
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&chunk, rest)) = data.split_first() else {
        return;
    };
    let chunk = usize::from(chunk).max(1);
    if let Ok(head) = http::read_head(&mut Chunks(rest, chunk)) {
        assert!(head.ends_with(b"\r\n\r\n"));
        assert!(head.len() <= MAX_HEAD_BYTES + 1024);
        if let Ok(r) = http::parse_head(&head) {
            assert!(r.path.starts_with('/'));
            let _ = r.route();
        }
    }
    let _ = http::parse_head(rest);
});
