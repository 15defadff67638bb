//! Test fixtures for the end-to-end tests: real `genud` and `genu` processes over real
//! iceoryx2 shared memory, each test in its own domain prefix. A test that stops its
//! processes cleanly checks that the prefix left nothing behind (`Domain::assert_clean`); if it
//! ends early, every child is killed and the prefix's files are removed anyway.

#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

pub mod browser;
pub mod craft;
pub mod python;

use std::io::Read;

use iceoryx2::prelude::SemanticString;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::Once;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// Builds the binaries once per test process, in the profile the tests run in, so the tests
/// never run a stale genud.
fn build_binaries() {
    static BUILD: Once = Once::new();
    BUILD.call_once(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.args([
            "build",
            "--quiet",
            "-p",
            "genud",
            "-p",
            "genu-client",
            "--bins",
        ]);
        if !cfg!(debug_assertions) {
            cmd.arg("--release");
        }
        let status = cmd
            .status()
            .expect("cannot run cargo build for the binaries");
        assert!(status.success(), "building genud and genu failed");
    });
}

/// Path of a workspace binary built in the release profile, for tests whose claim is about
/// the product's speed (the 10 kHz load test): built once per test process.
pub fn release_bin(name: &str) -> PathBuf {
    static BUILD: Once = Once::new();
    BUILD.call_once(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let status = Command::new(cargo)
            .args([
                "build",
                "--quiet",
                "--release",
                "-p",
                "genud",
                "-p",
                "genu-client",
            ])
            .arg("--bins")
            .status()
            .expect("cannot run cargo build --release for the binaries");
        assert!(status.success(), "building genud and genu (release) failed");
    });
    let exe = std::env::current_exe().unwrap();
    // target/<profile>/deps/<test> → target/release/<name>
    let target = exe.parent().unwrap().parent().unwrap().parent().unwrap();
    let path = target.join("release").join(name);
    assert!(path.exists(), "{} missing", path.display());
    path
}

/// Path of a workspace binary (`genud` or `genu`).
pub fn bin(name: &str) -> PathBuf {
    build_binaries();
    // Test executables live in target/<profile>/deps; binaries one level up.
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap().parent().unwrap();
    let path = dir.join(name);
    assert!(path.exists(), "{} missing", path.display());
    path
}

/// A private iceoryx2 domain for one test. Dropping it removes the domain's files, a safety net
/// for a test that failed before `assert_clean`.
pub struct Domain {
    pub prefix: String,
}

impl Domain {
    pub fn new(test: &str) -> Domain {
        static N: AtomicU32 = AtomicU32::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let short: String = test
            .chars()
            .filter(|c| c.is_ascii_alphanumeric())
            .take(10)
            .collect();
        let prefix = format!("t{}x{n}{short}", std::process::id());
        let d = Domain { prefix };
        d.remove_files();
        d
    }

    /// Where iceoryx2 puts this domain's files: `/dev/shm` (shared memory; POSIX shm is
    /// always there on Linux) and the config's root, service and node directories. Node
    /// details sit one level deeper, in `<node dir>/<node id>/`, a directory whose name has
    /// no prefix.
    fn dirs(&self) -> (Vec<PathBuf>, PathBuf) {
        let cfg = genu_schemas::services::config_for_prefix(&self.prefix).unwrap();
        let path = |p: &[u8]| PathBuf::from(String::from_utf8_lossy(p).into_owned());
        let g = &cfg.global;
        let node_dir = path(g.node_dir().as_bytes());
        let flat = vec![
            PathBuf::from("/dev/shm"),
            path(g.root_path().as_bytes()),
            path(g.service_dir().as_bytes()),
            node_dir.clone(),
        ];
        (flat, node_dir)
    }

    /// Every file or directory of this domain that exists now.
    pub fn leftovers(&self) -> Vec<PathBuf> {
        let file_prefix = format!("{}_", self.prefix);
        let (flat, node_dir) = self.dirs();
        let mut found = Vec::new();
        for dir in &flat {
            found.extend(matching(dir, &file_prefix));
        }
        for sub in subdirs(&node_dir) {
            found.extend(matching(&sub, &file_prefix));
        }
        found.sort();
        found.dedup();
        found
    }

    fn remove_files(&self) {
        let file_prefix = format!("{}_", self.prefix);
        let (flat, node_dir) = self.dirs();
        for dir in &flat {
            remove_all(&matching(dir, &file_prefix));
        }
        // A node directory is one node's, and a node is in one domain, so a directory holding
        // this domain's files is this domain's: empty it and remove it. Directories without
        // them are left alone, even empty ones (another domain's node may be filling it).
        for sub in subdirs(&node_dir) {
            let mine = matching(&sub, &file_prefix);
            if !mine.is_empty() {
                remove_all(&mine);
                let _ = std::fs::remove_dir(&sub);
            }
        }
    }

    /// Panics naming every file this domain left behind. Call it once every process of the
    /// domain has exited cleanly: a clean exit must leave nothing (docs/reliability.md, "Shared memory and
    /// users").
    pub fn assert_clean(&self) {
        let left = self.leftovers();
        assert!(
            left.is_empty(),
            "prefix {} left {} file(s) behind:\n{}",
            self.prefix,
            left.len(),
            left.iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join("\n")
        );
    }

    /// `genud` in this domain with extra arguments.
    pub fn genud(&self, extra: &[&str]) -> Proc {
        self.genud_logging("warn", extra)
    }

    /// `genud` in this domain logging at `GENU_LOG=level`.
    pub fn genud_logging(&self, level: &str, extra: &[&str]) -> Proc {
        let mut cmd = Command::new(bin("genud"));
        cmd.args(["--prefix", &self.prefix]).args(extra);
        cmd.env("GENU_LOG", level);
        Proc::spawn("genud", cmd)
    }

    /// `genu <verb> ... --prefix P`.
    pub fn genu(&self, args: &[&str]) -> Proc {
        let mut cmd = Command::new(bin("genu"));
        cmd.args(args).args(["--prefix", &self.prefix]);
        Proc::spawn("genu", cmd)
    }

    /// Runs `genu <verb> ... --prefix P` to completion (watchdog: `timeout`).
    pub fn genu_output(&self, args: &[&str], timeout: Duration) -> Output {
        self.genu(args).wait_output(timeout)
    }

    /// `genu status --json`, parsed.
    pub fn status(&self) -> serde_json::Value {
        self.try_status()
            .unwrap_or_else(|e| panic!("status failed: {e}"))
    }

    /// `genu status --json`, parsed, or its stderr when no report came.
    fn try_status(&self) -> Result<serde_json::Value, String> {
        let out = self.genu_output(&["status", "--json"], Duration::from_secs(10));
        if out.status.success() {
            Ok(serde_json::from_slice(&out.stdout).unwrap())
        } else {
            Err(String::from_utf8_lossy(&out.stderr).into_owned())
        }
    }

    /// Polls status until `pred` holds (or panics after `timeout`). A poll that gets no report
    /// is retried too: a genud that is still starting on a loaded machine can take longer than
    /// one `genu status` waits.
    pub fn status_until(
        &self,
        timeout: Duration,
        pred: impl Fn(&serde_json::Value) -> bool,
    ) -> serde_json::Value {
        let deadline = Instant::now() + timeout;
        loop {
            let last = match self.try_status() {
                Ok(s) if pred(&s) => return s,
                Ok(s) => s.to_string(),
                Err(e) => format!("no report: {e}"),
            };
            assert!(
                Instant::now() < deadline,
                "status never satisfied the condition: {last}"
            );
            std::thread::sleep(Duration::from_millis(300));
        }
    }
}

impl Drop for Domain {
    fn drop(&mut self) {
        self.remove_files();
    }
}

/// Entries of `dir` whose names start with `file_prefix`.
fn matching(dir: &Path, file_prefix: &str) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(file_prefix))
        .map(|e| e.path())
        .collect()
}

fn remove_all(paths: &[PathBuf]) {
    for p in paths {
        if p.is_dir() {
            let _ = std::fs::remove_dir_all(p);
        } else {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// Subdirectories of `dir` (iceoryx2's per-node directories).
fn subdirs(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect()
}

/// A child process that is killed when dropped, so a failing test leaves nothing running.
pub struct Proc {
    pub name: &'static str,
    pub child: Option<Child>,
}

impl Proc {
    fn spawn(name: &'static str, mut cmd: Command) -> Proc {
        cmd.stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        let child = cmd
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        Proc {
            name,
            child: Some(child),
        }
    }

    pub fn pid(&self) -> i32 {
        self.child.as_ref().unwrap().id() as i32
    }

    pub fn signal(&self, sig: i32) {
        // SAFETY: kill(2) on a child we own and have not reaped.
        unsafe { libc::kill(self.pid(), sig) };
    }

    pub fn is_running(&mut self) -> bool {
        matches!(self.child.as_mut().unwrap().try_wait(), Ok(None))
    }

    /// Waits for exit; kills the child if it outlives `timeout` (the watchdog).
    pub fn wait_output(mut self, timeout: Duration) -> Output {
        let mut child = self.child.take().unwrap();
        let deadline = Instant::now() + timeout;
        // Drain pipes on threads so a chatty child cannot block on a full pipe. A test may
        // have taken a pipe to read it live; that one comes back empty.
        fn drain(pipe: Option<impl Read + Send + 'static>) -> std::thread::JoinHandle<Vec<u8>> {
            std::thread::spawn(move || {
                let mut v = Vec::new();
                if let Some(mut p) = pipe {
                    let _ = p.read_to_end(&mut v);
                }
                v
            })
        }
        let out_t = drain(child.stdout.take());
        let err_t = drain(child.stderr.take());
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                let _ = child.wait();
                let stderr = err_t.join().unwrap();
                panic!(
                    "{} did not finish within {timeout:?}; stderr: {}",
                    self.name,
                    String::from_utf8_lossy(&stderr)
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        Output {
            status,
            stdout: out_t.join().unwrap(),
            stderr: err_t.join().unwrap(),
        }
    }

    /// SIGTERM, then wait for a clean exit.
    pub fn terminate(self, timeout: Duration) -> Output {
        self.signal(libc::SIGTERM);
        self.wait_output(timeout)
    }

    /// SIGTERM, and panic unless the process exits with status 0 (its stderr in the message).
    pub fn stop(self) -> Output {
        let name = self.name;
        let out = self.terminate(Duration::from_secs(20));
        assert!(
            out.status.success(),
            "{name} did not stop cleanly: {:?} {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
        out
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// A parsed CSV written by `genu record`: header comments skipped, one map per row.
pub struct Csv {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
    pub comments: Vec<String>,
}

impl Csv {
    pub fn read(path: &Path) -> Csv {
        let text =
            std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut comments = Vec::new();
        let mut lines = text.lines().filter(|l| {
            if let Some(c) = l.strip_prefix('#') {
                comments.push(c.trim().to_string());
                false
            } else {
                !l.is_empty()
            }
        });
        let header = lines
            .next()
            .unwrap_or("")
            .split(',')
            .map(String::from)
            .collect();
        let rows = lines
            .map(|l| l.split(',').map(String::from).collect())
            .collect();
        Csv {
            header,
            rows,
            comments,
        }
    }

    pub fn col(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    }

    pub fn f64s(&self, name: &str) -> Vec<f64> {
        let i = self.col(name);
        self.rows.iter().map(|r| r[i].parse().unwrap()).collect()
    }

    pub fn u64s(&self, name: &str) -> Vec<u64> {
        let i = self.col(name);
        self.rows.iter().map(|r| r[i].parse().unwrap()).collect()
    }
}

/// A scratch directory removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> TempDir {
        static N: AtomicU32 = AtomicU32::new(0);
        let p = std::env::temp_dir().join(format!(
            "genu-test-{}-{}-{tag}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&p).unwrap();
        TempDir(p)
    }

    pub fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Held by a test that compares latencies, and by the tests that load both cores for many
/// seconds (real-time replays through several processes): the test harness runs a binary's
/// tests in parallel, and on a 2-core machine such a neighbour triples a p99.
pub fn timing_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    // A test that panicked while holding it poisons nothing another test relies on.
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// `genu analyze TRIAL --out DIR --config CONFIG` (no IPC, so no prefix); its steps.csv.
pub fn analyze_steps(trial: &Path, config: &Path, out: &Path) -> Csv {
    let an = Command::new(bin("genu"))
        .arg("analyze")
        .arg(trial)
        .arg("--out")
        .arg(out)
        .arg("--config")
        .arg(config)
        .output()
        .unwrap();
    assert!(
        an.status.success(),
        "{}",
        String::from_utf8_lossy(&an.stderr)
    );
    Csv::read(&out.join("steps.csv"))
}

/// Parses "sent N plate frames" from `genu replay`'s stderr.
pub fn plates_sent(stderr: &[u8]) -> u64 {
    let text = String::from_utf8_lossy(stderr);
    let after = text
        .split("sent ")
        .nth(1)
        .unwrap_or_else(|| panic!("no summary in: {text}"));
    after.split_whitespace().next().unwrap().parse().unwrap()
}

/// Starts genud and waits until it reports status (so its subscriptions exist).
pub fn start_genud(d: &Domain, extra: &[&str]) -> Proc {
    let g = d.genud(extra);
    d.status_until(Duration::from_secs(20), |_| true);
    g
}

/// Starts a recorder and waits until its CSV header is on disk (it is subscribed by then).
/// Starts a recorder writing `frames.csv` and `steps.csv` in `tmp`: (recorder, frames, steps).
pub fn record_in(d: &Domain, tmp: &TempDir, idle_s: &str) -> (Proc, PathBuf, PathBuf) {
    let frames = tmp.path("frames.csv");
    let steps = tmp.path("steps.csv");
    let recorder = start_recorder(d, &frames, &steps, idle_s);
    (recorder, frames, steps)
}

pub fn start_recorder(d: &Domain, frames: &Path, steps: &Path, idle_s: &str) -> Proc {
    let r = d.genu(&[
        "record",
        "--out",
        frames.to_str().unwrap(),
        "--steps-out",
        steps.to_str().unwrap(),
        "--idle-timeout",
        idle_s,
    ]);
    let deadline = Instant::now() + Duration::from_secs(20);
    while !std::fs::read_to_string(frames).is_ok_and(|t| t.contains("t_s,leg")) {
        assert!(Instant::now() < deadline, "recorder never started");
        std::thread::sleep(Duration::from_millis(50));
    }
    r
}

/// genud's receive→publish p99 (ns): the median of three 1-second status windows, so one
/// noisy window cannot decide.
pub fn p99_of_three_windows(d: &Domain) -> u64 {
    let mut v: Vec<u64> = (0..3)
        .map(|_| {
            std::thread::sleep(Duration::from_millis(1100));
            d.status()["latency_p99_ns"].as_u64().unwrap()
        })
        .collect();
    v.sort_unstable();
    v[1]
}

/// True when a latency `measured` is unchanged from `baseline` within the noise of a busy
/// 2-core machine: under 3× the baseline, or under the baseline + 300 µs when it is small. A
/// hot thread that waited on a client would miss this by orders of magnitude (a stopped
/// subscriber for seconds).
pub fn within_noise(baseline_ns: u64, measured_ns: u64) -> bool {
    measured_ns < (3 * baseline_ns).max(baseline_ns + 300_000)
}
