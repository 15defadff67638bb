//! Browser tests: a real headless Chromium (`util::browser`) loading pages, reading their DOM
//! and screenshotting them, first a plain page (the harness), then the patient screen of
//! `genu screen` fed by real genud and replay processes. Needs Debian's `chromium` package (or
//! `$GENU_CHROMIUM`). Timings go to stderr (`cargo test --test screen -- --nocapture`); none
//! is asserted. The screen's screenshots are kept in `target/tmp/screen/` to look at.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod util;

use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::json;

use util::browser::{Browser, Page, base64_decode, live_processes};
use util::{Domain, Proc, TempDir, start_genud};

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

/// Starts `genu screen` on `listen` (port 0: a free one) and returns it with its page's URL,
/// read from the line it prints once it serves.
fn start_screen(d: &Domain, listen: &str, args: &[&str]) -> (Proc, String) {
    use std::io::BufRead;
    let mut all = vec!["screen", "--listen", listen];
    all.extend_from_slice(args);
    let mut screen = d.genu(&all);
    let out = screen.child.as_mut().unwrap().stdout.take().unwrap();
    let mut lines = std::io::BufReader::new(out).lines();
    let first = lines.next().expect("genu screen printed nothing").unwrap();
    // "genu screen: serving http://127.0.0.1:PORT/ for prefix P; Ctrl-C to stop"
    let url = first
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .unwrap_or_else(|| panic!("no URL in {first:?}"))
        .to_string();
    // Keep reading, so the screen never blocks on a full pipe.
    std::thread::spawn(move || lines.for_each(drop));
    (screen, url)
}

/// The page's state as the test reads it: the badge, the bar, steps seen, and the strip's
/// scored steps (on, off) over both legs.
fn page_state(page: &Page) -> serde_json::Value {
    page.eval(
        "(() => { const strip = [...document.querySelectorAll('.strip .step')]; \
           const c = document.getElementById('trace'); \
           return { badge: document.getElementById('badge').dataset.connection, \
             bar: document.getElementById('bar').dataset.state, \
             number: document.getElementById('number').textContent, \
             steps: Number(document.body.dataset.steps), \
             on: strip.filter(s => s.dataset.state == 'on').length, \
             off: strip.filter(s => s.dataset.state == 'off').length, \
             trace_points: Number(c.dataset.points || 0), \
             trace_baseline: c.dataset.baseline }; })()",
    )
    .unwrap()
}

/// Waits until the page's `js` holds, failing with the page's state.
fn wait_page(page: &Page, js: &str, timeout: Duration, what: &str) {
    if let Err(e) = page.wait_for(js, timeout) {
        panic!("{what}: {e}; page {}", page_state(page));
    }
}

/// Where the screenshots are kept for people to look at.
fn screenshot_dir() -> std::path::PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("screen");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Replays `stances` synthetic stances (both legs counted) at twice real time.
fn replay(d: &Domain, stances: &str, thrust: bool) -> Proc {
    let mut args = vec!["replay", "--synthetic", "--steps", stances, "--speed", "2"];
    if thrust {
        args.push("--medial-thrust");
    }
    d.genu(&args)
}

/// genud, `genu screen` and a synthetic subject walking normally, then with a medial thrust,
/// watched through a real browser's DOM: steps arrive, the bar turns from off target to on
/// target, the trace has its baseline, and the badge follows genud's death and restart.
#[test]
fn the_patient_screen_shows_thrust_steps_on_target_and_follows_the_daemon() {
    let start = Instant::now();
    let d = Domain::new("screen");
    let tmp = TempDir::new("screen-e2e");
    let shots = screenshot_dir();
    // A loaded test machine can overrun the 100 µs budget, and a step with a fallback solve
    // is excluded: give the solver room, this test is about the screen.
    let config = tmp.path("genu.toml");
    std::fs::write(&config, "[solver]\nbudget_us = 1000000\n").unwrap();
    let config = config.to_str().unwrap().to_string();
    let mut genud = start_genud(&d, &["--config", &config]);
    let steps_csv = tmp.path("steps.csv");
    let (screen, url) = start_screen(
        &d,
        "127.0.0.1:0",
        &[
            "--baseline-steps",
            "5",
            "--target",
            "-15",
            "--steps-out",
            steps_csv.to_str().unwrap(),
        ],
    );
    let browser = Browser::launch();
    let page = browser.open(&url, (1920, 1080));
    // genud reports, but nobody walks yet.
    wait_page(
        &page,
        "document.getElementById('badge').dataset.connection == 'stale'",
        Duration::from_secs(10),
        "the badge says data stale before anyone walks",
    );

    // Normal walking: 5 baseline steps per leg, then about 10 scored per leg, off target.
    let normal = replay(&d, "30", false);
    wait_page(
        &page,
        "document.getElementById('bar').dataset.state == 'off' \
         && document.getElementById('badge').dataset.connection == 'alive'",
        Duration::from_secs(60),
        "a normal step is scored off target",
    );
    // The bar eases to its new width in 0.25 s; let it land before the picture.
    std::thread::sleep(Duration::from_millis(600));
    page.screenshot(&shots.join("screen-normal.png"));
    assert!(normal.wait_output(Duration::from_secs(60)).status.success());
    let after_normal = page_state(&page);
    eprintln!("after normal walking: {after_normal}");
    let (on, off) = (
        after_normal["on"].as_u64().unwrap(),
        after_normal["off"].as_u64().unwrap(),
    );
    assert!(
        off >= 12 && on * 10 <= off,
        "normal steps: {on} on, {off} off"
    );
    assert!(after_normal["trace_points"].as_u64().unwrap() > 5);
    assert_eq!(after_normal["trace_baseline"], "yes");

    // Medial thrust: the first-peak medial force drops by about a sixth, past the target.
    let thrust = replay(&d, "30", true);
    let steps_before = after_normal["steps"].as_u64().unwrap();
    wait_page(
        &page,
        &format!(
            "Number(document.body.dataset.steps) > {steps_before} + 4 \
             && document.getElementById('bar').dataset.state == 'on'"
        ),
        Duration::from_secs(60),
        "a thrust step is scored on target",
    );
    std::thread::sleep(Duration::from_millis(600));
    page.screenshot(&shots.join("screen-thrust.png"));
    assert!(thrust.wait_output(Duration::from_secs(60)).status.success());
    let after_thrust = page_state(&page);
    eprintln!("after thrust walking: {after_thrust}");
    // The strip's last 20 steps per leg are now mostly thrust steps.
    let (on, off) = (
        after_thrust["on"].as_u64().unwrap(),
        after_thrust["off"].as_u64().unwrap(),
    );
    assert!(on >= 16 && on > 3 * off, "after thrust: {on} on, {off} off");

    // genud dies: the badge says so; a new genud and walking make it alive again.
    genud.signal(libc::SIGKILL);
    let _ = genud.wait_output(Duration::from_secs(10));
    let killed = Instant::now();
    wait_page(
        &page,
        "document.getElementById('badge').dataset.connection == 'no-daemon'",
        Duration::from_secs(10),
        "the badge says no daemon after genud was killed",
    );
    let no_daemon_after = killed.elapsed();
    page.screenshot(&shots.join("screen-no-daemon.png"));
    genud = start_genud(&d, &["--config", &config]);
    let restarted = Instant::now();
    let walking = replay(&d, "8", false);
    wait_page(
        &page,
        "document.getElementById('badge').dataset.connection == 'alive'",
        Duration::from_secs(30),
        "the badge says alive after genud restarted",
    );
    let alive_after = restarted.elapsed();
    assert!(
        walking
            .wait_output(Duration::from_secs(60))
            .status
            .success()
    );

    // A second browser, opened late, draws the session at once from its first view.
    let second = browser.open(&url, (1280, 720));
    wait_page(
        &second,
        &format!(
            "Number(document.body.dataset.steps) == {}",
            page_state(&page)["steps"]
        ),
        Duration::from_secs(10),
        "a second browser shows the same steps",
    );
    drop(second);

    // genu screen itself stops and comes back on the same address: the page says it lost
    // the server, then reconnects by itself.
    let out = screen.stop();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    wait_page(
        &page,
        "document.getElementById('badge').dataset.connection == 'offline'",
        Duration::from_secs(10),
        "the badge says no connection to genu screen once it stopped",
    );
    let address = url.trim_start_matches("http://").trim_end_matches('/');
    let (screen, again) = start_screen(&d, address, &[]);
    assert_eq!(again, url);
    let back = Instant::now();
    wait_page(
        &page,
        "document.getElementById('badge').dataset.connection != 'offline'",
        Duration::from_secs(10),
        "the page reconnects to a restarted genu screen",
    );
    let reconnected_after = back.elapsed();

    drop(page);
    drop(browser);
    let out = screen.stop();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    genud.stop();
    d.assert_clean();
    // Every step the screen scored went to its steps.csv as it came.
    let logged = util::Csv::read(&steps_csv).rows.len() as u64;
    assert!(
        logged >= after_thrust["steps"].as_u64().unwrap(),
        "{logged} steps logged"
    );
    eprintln!(
        "screen e2e: no daemon shown {no_daemon_after:?} after the kill, alive {alive_after:?} \
         after the restart, page reconnected {reconnected_after:?} after genu screen came back, \
         {logged} steps, {:?} in all; screenshots in {}",
        start.elapsed(),
        shots.display()
    );
}

/// CLOCK_REALTIME − CLOCK_MONOTONIC, ns: maps the page's wall-clock times onto genu's clock.
fn realtime_minus_monotonic_ns() -> i128 {
    let read = |clock| {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `ts` is a valid, writable timespec and both clocks exist on Linux.
        unsafe { libc::clock_gettime(clock, &mut ts) };
        ts.tv_sec as i128 * 1_000_000_000 + ts.tv_nsec as i128
    };
    read(libc::CLOCK_REALTIME) - read(libc::CLOCK_MONOTONIC)
}

/// Each stance's first peak reaches the page while the foot is still down: drawn before its
/// step's toe-off, with the value the step then has. Prints how long after the peak (on the
/// plate clock, the synthetic publisher's acquisition stamps) the page drew it.
#[test]
fn the_first_peak_is_drawn_while_the_foot_is_down() {
    use genu_schemas::ports::Session;
    use genu_schemas::{FirstPeakEvent, StepEvent};

    let d = Domain::new("early");
    let tmp = TempDir::new("screen-early");
    let config = tmp.path("genu.toml");
    std::fs::write(&config, "[solver]\nbudget_us = 1000000\n").unwrap();
    let genud = start_genud(&d, &["--config", config.to_str().unwrap()]);
    let (screen, url) = start_screen(&d, "127.0.0.1:0", &["--baseline-steps", "2"]);
    let browser = Browser::launch();
    let page = browser.open(&url, (1280, 800));
    let session = Session::open(&d.prefix, "early-test").unwrap();
    let early = session.inbox::<FirstPeakEvent>(64, 0).unwrap();
    let steps = session.inbox::<StepEvent>(64, 0).unwrap();
    let walk = d.genu(&["replay", "--synthetic", "--steps", "16"]);
    let (mut peaks, mut stepped) = (Vec::new(), Vec::new());
    let until = Instant::now() + Duration::from_secs(60);
    while stepped.len() < 16 && Instant::now() < until {
        let _ = steps.wait(Duration::from_millis(50));
        while let Some(e) = early.try_next().unwrap() {
            peaks.push(e);
        }
        while let Some(s) = steps.try_next().unwrap() {
            stepped.push(s);
        }
    }
    assert!(walk.wait_output(Duration::from_secs(30)).status.success());
    let shown = page.eval("window.genuEarlyShownAt").unwrap();
    let offset_ns = realtime_minus_monotonic_ns();
    let mut after_peak_ms = Vec::new();
    for (key, at_ms) in shown.as_object().unwrap() {
        let mut it = key.split(' ');
        let leg = if it.next() == Some("left") { 1 } else { 0 };
        let index: u64 = it.next().unwrap().parse().unwrap();
        let e = peaks
            .iter()
            .find(|e| e.leg == leg && e.step_index == index)
            .unwrap_or_else(|| panic!("the page drew {key}, which genud never published"));
        let s = stepped
            .iter()
            .find(|s| s.leg == leg && s.step_index == index)
            .unwrap_or_else(|| panic!("{key} never stepped"));
        let drawn_ns = (at_ms.as_f64().unwrap() * 1e6) as i128 - offset_ns;
        assert!(
            drawn_ns < s.t_toe_off_ns as i128,
            "{key} drawn after its toe-off"
        );
        assert_eq!(e.peak1_medial_n, s.peak1_medial_n, "{key}");
        after_peak_ms.push((drawn_ns - e.t_peak1_ns as i128) as f64 * 1e-6);
    }
    after_peak_ms.sort_by(f64::total_cmp);
    eprintln!(
        "first peak → drawn, ms, {} stances: {after_peak_ms:.0?}",
        after_peak_ms.len()
    );
    // Two baseline steps per leg, then every stance is shown early.
    assert!(
        after_peak_ms.len() >= 8,
        "{} shown early",
        after_peak_ms.len()
    );
    drop(page);
    drop(browser);
    screen.stop();
    genud.stop();
    drop((early, steps, session));
    d.assert_clean();
}
