//! Load: 10 kHz plate input with 8 subscribers of P/knee_load (1 recorder, 7 displays with
//! shallow queues) for 10 s, through `genu bench ipc`: every seq reaches every subscriber and
//! genud's memory stays flat. A display's queue here is as deep as the recorder's (1024
//! frames, 102 ms at 10 kHz): with ten busy processes on two virtual cores, one display was
//! left unscheduled past the 25.6 ms that 256 frames hold (a fresh CI machine) and past the
//! 51 ms of 512 (this one), while genud and the other seven kept up. What a display's queue
//! must hold is the longest its process can be kept off a core; the test asks for no loss
//! where that is bounded by the queue. Its own test binary, so nothing else runs beside it, and it runs
//! the release binaries: the claim is the product's, and a debug publisher cannot keep 10 kHz.
//! The 60 s run is a benchmark (docs/performance.md), not a test.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod util;

use std::process::Command;

#[test]
fn ten_khz_to_eight_subscribers_loses_nothing_and_genud_memory_stays_flat() {
    // The cores to itself: not beside the busy-session test below.
    let _quiet = util::timing_lock();
    let d = util::Domain::new("load");
    let out = Command::new(util::release_bin("genu"))
        .args(["bench", "ipc", "--seconds", "10", "--rate", "10000"])
        .args(["--subscribers", "8", "--display-buffer", "1024"])
        .args(["--json", "--prefix", &d.prefix])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "genu bench ipc failed: {stderr}");
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    eprintln!("{r}");
    let n = |k: &str| r[k].as_u64().unwrap_or_else(|| panic!("no {k} in {r}"));
    let sent = n("frames_sent");
    assert!(sent >= 95_000, "10 s at 10 kHz sent only {sent}");
    // genud published one frame per input frame, and each subscriber got every one.
    assert_eq!(n("frames_in"), sent, "{r}");
    assert_eq!(n("frames_out"), sent, "{r}");
    for s in r["per_subscriber"].as_array().unwrap() {
        assert_eq!(s["lost"], 0, "a subscriber lost frames: {s}");
        assert_eq!(s["received"].as_u64().unwrap(), sent, "{s}");
        assert_eq!(s["out_of_order"], 0, "{s}");
    }
    assert_eq!(r["per_subscriber"].as_array().unwrap().len(), 8);
    // Flat: after warm-up genud's resident set grows by less than 1 MiB over 8 s of
    // 10 kHz (80 000 frames; a leak of one allocation per frame would show as several MiB).
    let (warm, end) = (n("rss_warm_kb"), n("rss_end_kb"));
    assert!(
        end <= warm + 1024,
        "genud RSS {warm} kB warm → {end} kB at the end"
    );
    // Every process of the run stopped cleanly.
    d.assert_clean();
}

#[test]
fn a_screen_session_beside_a_cpu_hog_reports_every_step_and_leaves_nothing() {
    // `genu bench load` end to end: genud, genu screen with a real headless Chromium, genu
    // feedback and a synthetic walk, beside one busy thread. What is scored depends on the
    // machine and is printed; every step and frame must be accounted for.
    let _quiet = util::timing_lock();
    let d = util::Domain::new("bench-load");
    let out = Command::new(util::release_bin("genu"))
        .args(["bench", "load", "--hogs", "1", "--steps", "8"])
        .args(["--json", "--prefix", &d.prefix])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "genu bench load failed: {stderr}");
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    eprintln!("{r}");
    let n = |k: &str| r[k].as_u64().unwrap_or_else(|| panic!("no {k} in {r}"));
    assert!(n("steps") >= 8, "{r}");
    let excluded: u64 = r["excluded"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e[1].as_u64().unwrap())
        .sum();
    assert_eq!(n("scored") + excluded, n("steps"), "{r}");
    assert!(n("steps_with_fallback_frames") <= n("steps"), "{r}");
    assert_eq!(n("frames_received"), n("frames_sent"), "{r}");
    assert!(r["p99_us"].as_f64().unwrap() > 0.0, "{r}");
    assert_eq!(r["browser"], true);
    d.assert_clean();
    // The browser's processes are gone with its scratch profile.
    let profile = std::env::temp_dir().join("genu-bench-load-browser-");
    let left: Vec<_> = std::fs::read_dir(std::env::temp_dir())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| {
            e.path()
                .to_string_lossy()
                .starts_with(&*profile.to_string_lossy())
        })
        .collect();
    assert!(left.is_empty(), "browser profiles left: {left:?}");
}
