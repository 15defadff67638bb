//! Browser tests: a real headless Chromium (`util::browser`) loading pages, reading their DOM
//! and screenshotting them. Needs Debian's `chromium` package (or `$GENU_CHROMIUM`).
//! Timings go to stderr (`cargo test --test screen -- --nocapture`); none is asserted.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod util;

use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::json;

use util::TempDir;
use util::browser::{Browser, base64_decode, live_processes};

/// A `data:` URL holding `html`, every byte but letters and digits percent-encoded (a raw `#`
/// would end the document at a fragment, a raw `%` would start an escape).
fn data_url(html: &str) -> String {
    let mut url = String::from("data:text/html;charset=utf-8,");
    for b in html.bytes() {
        if b.is_ascii_alphanumeric() {
            url.push(char::from(b));
        } else {
            url.push_str(&format!("%{b:02X}"));
        }
    }
    url
}

/// The harness's own pieces first (the base64 decoder), then one page end to end: its script
/// changes the DOM after 300 ms, the test waits for that, reads values back, screenshots the
/// 1920×1080 viewport, and after the browser is dropped checks that no process and no file of
/// it is left.
#[test]
fn headless_chromium_reads_a_pages_dom_and_screenshots_it() {
    let start = Instant::now();

    // RFC 4648's test vectors, the two characters that differ between alphabets, and the
    // malformed inputs the decoder must refuse.
    for (text, bytes) in [
        ("", &b""[..]),
        ("Zg==", b"f"),
        ("Zm8=", b"fo"),
        ("Zm9v", b"foo"),
        ("Zm9vYg==", b"foob"),
        ("Zm9vYmE=", b"fooba"),
        ("Zm9vYmFy", b"foobar"),
        ("+/8A", &[0xfb, 0xff, 0x00]),
        (
            "iVBORw0KGgo=",
            &[0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'],
        ),
    ] {
        assert_eq!(base64_decode(text).unwrap(), bytes, "decoding {text:?}");
    }
    for bad in ["Zg=", "Zg==Zg==", "Zm9-", "Z===", "Zm9v\n"] {
        assert!(base64_decode(bad).is_err(), "{bad:?} decoded");
    }

    let tmp = TempDir::new("screen");
    let browser = Browser::launch();
    let launched = start.elapsed();
    let profile = browser.user_data_dir().to_path_buf();
    let dir = browser.dir().to_path_buf();
    let pgid = browser.pgid();
    assert!(
        browser.version().starts_with("Chrome/"),
        "{}",
        browser.version()
    );

    let html = "<!doctype html><title>genu</title>\
        <body style='margin:0;background:rgb(10,20,30);color:white;font:40px sans-serif'>\
        <p id=out>waiting</p>\
        <script>\
        const t0 = performance.now();\
        setTimeout(() => {\
          window.after = performance.now() - t0;\
          document.getElementById('out').textContent = 'ready ' + 6 * 7;\
        }, 300);\
        </script>";
    let page = browser.open(&data_url(html), (1920, 1080));
    let opened = start.elapsed();

    page.wait_for(
        "document.getElementById('out').textContent == 'ready 42'",
        Duration::from_secs(10),
    )
    .unwrap();
    let seen = start.elapsed();
    let v = page
        .eval(
            "({text: document.getElementById('out').textContent, after: window.after, \
              w: innerWidth, h: innerHeight, dpr: devicePixelRatio, \
              visibility: document.visibilityState, focus: document.hasFocus(), \
              ua: navigator.userAgent})",
        )
        .unwrap();
    eprintln!("{}: page state {v}", browser.version());
    assert_eq!(v["text"], "ready 42");
    assert!(v["after"].as_f64().unwrap() >= 299.0, "{v}");
    assert_eq!(
        (&v["w"], &v["h"], &v["dpr"]),
        (&json!(1920), &json!(1080), &json!(1))
    );
    // A promise is awaited; undefined comes back as null; an exception and a condition that
    // never holds come back as errors saying what happened.
    assert_eq!(
        page.eval("new Promise(r => setTimeout(() => r([1, 'two']), 10))")
            .unwrap(),
        json!([1, "two"])
    );
    assert_eq!(page.eval("undefined").unwrap(), json!(null));
    let e = page.eval("no_such_name + 1").unwrap_err();
    assert!(e.contains("ReferenceError"), "{e}");
    let e = page
        .wait_for("document.title == 'other'", Duration::from_millis(200))
        .unwrap_err();
    assert!(e.contains("was false"), "{e}");

    let png_path = tmp.path("page.png");
    let n = page.screenshot(&png_path);
    let shot = start.elapsed();
    let png = std::fs::read(&png_path).unwrap();
    assert_eq!(n, png.len());
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "not a PNG");
    // The first chunk is IHDR: length, type, then width and height big-endian.
    assert_eq!(&png[12..16], b"IHDR");
    let width = u32::from_be_bytes(png[16..20].try_into().unwrap());
    let height = u32::from_be_bytes(png[20..24].try_into().unwrap());
    assert_eq!((width, height), (1920, 1080));

    drop(page);
    drop(browser);
    let dropped = start.elapsed();
    assert!(!dir.exists(), "{} left behind", dir.display());
    let marker = dir.to_string_lossy();
    assert_eq!(live_processes(pgid, &marker), Vec::<i32>::new());
    // The same, asked independently: the browser and its helpers carry --user-data-dir, the
    // crashpad handlers only the scratch directory (their --database).
    for pattern in [
        format!("user-data-dir={}", profile.display()),
        marker.into_owned(),
    ] {
        let pgrep = Command::new("pgrep")
            .args(["-a", "-f", &pattern])
            .output()
            .unwrap();
        // pgrep exits 1 when nothing matched.
        assert_eq!(
            pgrep.status.code(),
            Some(1),
            "chromium left running: {}",
            String::from_utf8_lossy(&pgrep.stdout)
        );
    }
    eprintln!(
        "launch {launched:?}, page loaded {opened:?}, text seen {seen:?}, \
         screenshot ({n} bytes) {shot:?}, all gone {dropped:?}"
    );
}
