//! A headless Chromium driven over the Chrome DevTools Protocol, for tests that need a real
//! browser to load a page, read its DOM and screenshot it.
//!
//! A [`Browser`] owns one Chromium process tree (its own process group) and one scratch
//! directory holding the `--user-data-dir` profile, Chromium's `$HOME` and `$TMPDIR`, and its
//! stdout/stderr log. Dropping it SIGKILLs the group (and the crashpad handlers, which leave the
//! group), waits until none of its processes is alive and removes the directory. A [`Page`] is
//! one tab of that browser and borrows it, so a page can never outlive its browser; several
//! pages may be open at once.
//!
//! The protocol runs over `--remote-debugging-pipe`: Chromium reads NUL-terminated JSON
//! commands from its fd 3 and writes NUL-terminated JSON responses and events to its fd 4. No
//! port is opened, so tests running side by side cannot reach each other's browser. Pages use
//! flattened sessions (`Target.attachToTarget {flatten: true}`): page commands go down the same
//! pipe carrying a `sessionId`.
//!
//! Assumes Linux, a Chromium new enough for `--headless` to be the new headless mode (Debian's
//! `chromium` package; `$GENU_CHROMIUM` overrides the search of `PATH`), and that running it
//! with `--no-sandbox` is acceptable (the tests may run as root, where the sandbox refuses to
//! start). One command is in flight at a time: a call waits for the response carrying its id,
//! and events (which no test here needs) are read and dropped.

use std::cell::RefCell;
use std::fs::File;
use std::io::{BufRead, BufReader, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde_json::{Value, json};

use super::TempDir;

/// How long one protocol command may take before the browser counts as hung. Generous: a
/// cold start on a loaded 2-core machine takes a few seconds, and nothing here is timed.
const CALL_TIMEOUT: Duration = Duration::from_secs(30);

/// How long a navigation may take to reach `document.readyState == 'complete'`.
const LOAD_TIMEOUT: Duration = Duration::from_secs(30);

/// How long [`Browser`]'s drop waits for the SIGKILLed group to disappear.
const KILL_TIMEOUT: Duration = Duration::from_secs(10);

/// How many of Chromium's last log lines a failure message quotes.
const LOG_TAIL_LINES: usize = 20;

/// The profile's directory (`--user-data-dir`) inside the scratch directory.
const PROFILE: &str = "profile";

/// One headless Chromium process tree and its scratch directory.
pub struct Browser {
    conn: RefCell<Conn>,
    pgid: libc::pid_t,
    profile: PathBuf,
    version: String,
    reader: Option<JoinHandle<()>>,
    // Declared last so it is removed after the drop body has killed the processes using it.
    dir: TempDir,
}

/// The pipe ends the tests hold, and the child (to report how it died).
struct Conn {
    to_chromium: File,
    from_chromium: Receiver<Result<Value, String>>,
    next_id: u64,
    child: Child,
    log: PathBuf,
}

/// One tab of a [`Browser`], attached through its own flattened session.
pub struct Page<'b> {
    browser: &'b Browser,
    target_id: String,
    session_id: String,
}

impl Browser {
    /// Starts a headless Chromium and checks that it answers over the pipe.
    ///
    /// Panics with a clear message when no chromium is found, or when it does not start (the
    /// message quotes the end of its log).
    pub fn launch() -> Browser {
        let exe = genu_client::bench::chromium::find().unwrap_or_else(|| {
            panic!(
                "headless Chromium not found (looked for $GENU_CHROMIUM, chromium, \
                 chromium-browser): run scripts/test, or: apt-get install chromium"
            )
        });
        let dir = TempDir::new("chromium");
        let profile = dir.path(PROFILE);
        let log = dir.path("chromium.log");
        let log_file = File::create(&log).unwrap();

        // Two pipes: commands to Chromium's fd 3, messages from its fd 4. All four ends are
        // close-on-exec, so a process another test spawns meanwhile cannot inherit them (an
        // inherited write end would keep our reader from ever seeing EOF).
        let (cmd_read, cmd_write) = cloexec_pipe();
        let (msg_read, msg_write) = cloexec_pipe();
        // The child's ends must not already be fd 3 or 4: dup2(fd, fd) is a no-op that leaves
        // close-on-exec set, and dup2-ing onto 3 could close the end meant for 4. Moving them to
        // fd 5 or above rules out both.
        let cmd_read = above_four(cmd_read);
        let msg_write = above_four(msg_write);
        let (child_in, child_out) = (cmd_read.as_raw_fd(), msg_write.as_raw_fd());

        let mut cmd = Command::new(&exe);
        cmd.args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--no-first-run",
            "--no-default-browser-check",
            "--disable-extensions",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-crash-reporter",
            "--disable-breakpad",
            "--hide-scrollbars",
            "--mute-audio",
            "--remote-debugging-pipe",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg("about:blank")
        // Chromium writes under $HOME (a dconf cache, and a crash-report database in
        // ~/.config/chromium whatever the flags say); pointing HOME at the scratch directory
        // keeps the real one untouched, lets drop remove everything it wrote, and puts the
        // directory's name on the crashpad handlers' command lines (see drop).
        .env("HOME", &dir.0)
        // The process singleton puts its socket in a fresh directory under $TMPDIR, removed
        // only on a clean exit; SIGKILL would leave one in /tmp per browser.
        .env("TMPDIR", &dir.0)
        .stdin(Stdio::null())
        .stdout(log_file.try_clone().unwrap())
        .stderr(log_file)
        // Its own process group, so drop can kill the browser and every helper it started
        // with one kill(-pgid), however they are parented by then.
        .process_group(0);
        // SAFETY: the closure runs in the forked child before exec, where only
        // async-signal-safe calls are allowed: it calls dup2 only (and reads errno on failure),
        // allocates nothing and takes no locks. The fds it names stay open in the parent until
        // spawn returns, so they are valid in the child.
        unsafe {
            cmd.pre_exec(move || {
                // dup2 clears close-on-exec on the new descriptor, so only 3 and 4 survive exec.
                if libc::dup2(child_in, 3) < 0 || libc::dup2(child_out, 4) < 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = cmd
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {}: {e}", exe.display()));
        // Close our copies of the child's ends: once Chromium dies, its fd 4 is the only write
        // end left, so the reader sees EOF, and writes to a dead Chromium fail with EPIPE.
        drop(cmd_read);
        drop(msg_write);

        let pgid = libc::pid_t::try_from(child.id()).unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        let reader = std::thread::Builder::new()
            .name("chromium-pipe".into())
            .spawn(move || read_messages(File::from(msg_read), &tx))
            .unwrap();
        let mut browser = Browser {
            conn: RefCell::new(Conn {
                to_chromium: File::from(cmd_write),
                from_chromium: rx,
                next_id: 0,
                child,
                log,
            }),
            pgid,
            profile,
            version: String::new(),
            reader: Some(reader),
            dir,
        };
        // The first answer proves the pipe works both ways; its product string goes into
        // failure messages and the report.
        let v = browser.call(None, "Browser.getVersion", json!({}));
        browser.version = v["product"].as_str().unwrap_or("?").to_string();
        browser
    }

    /// Opens a new tab of viewport `size` (CSS pixels, device scale factor 1) at `url` and
    /// waits until its document has loaded (`readyState == 'complete'`; a page holding an
    /// EventSource open still gets there).
    pub fn open(&self, url: &str, size: (u32, u32)) -> Page<'_> {
        let created = self.call(None, "Target.createTarget", json!({"url": "about:blank"}));
        let target_id = created["targetId"].as_str().unwrap().to_string();
        let attached = self.call(
            None,
            "Target.attachToTarget",
            json!({"targetId": target_id, "flatten": true}),
        );
        let session_id = attached["sessionId"].as_str().unwrap().to_string();
        let page = Page {
            browser: self,
            target_id,
            session_id,
        };
        // The viewport is set before navigating so the page's first layout already has it.
        page.call(
            "Emulation.setDeviceMetricsOverride",
            json!({"width": size.0, "height": size.1, "deviceScaleFactor": 1, "mobile": false}),
        );
        let nav = page.call("Page.navigate", json!({"url": url}));
        if let Some(e) = nav.get("errorText").and_then(Value::as_str) {
            panic!(
                "{}",
                self.failure(&format!("navigating to {url} failed: {e}"))
            );
        }
        // Page.navigate answers once the new document has committed, so from here on
        // evaluate runs in that document, not in the about:blank it replaced.
        if let Err(e) = page.wait_for("document.readyState == 'complete'", LOAD_TIMEOUT) {
            panic!("{}", self.failure(&format!("{url} did not load: {e}")));
        }
        page
    }

    /// Chromium's product string from `Browser.getVersion`, e.g. `Chrome/156.0.8078.149`
    /// (new headless mode says Chrome, not HeadlessChrome).
    pub fn version(&self) -> &str {
        &self.version
    }

    /// The `--user-data-dir` this browser runs with; unique to it, so it names its processes.
    pub fn user_data_dir(&self) -> &Path {
        &self.profile
    }

    /// The scratch directory (profile and log), removed on drop.
    pub fn dir(&self) -> &Path {
        &self.dir.0
    }

    /// The browser's process group id (its first process's pid).
    pub fn pgid(&self) -> libc::pid_t {
        self.pgid
    }

    /// Sends one command and waits for its response. Err carries a protocol error (the
    /// command was refused, e.g. evaluate while a navigation tears the context down); a dead
    /// or silent browser panics, since no test can continue from that.
    fn try_call(
        &self,
        session: Option<&str>,
        method: &str,
        params: Value,
    ) -> Result<Value, String> {
        let mut conn = self.conn.borrow_mut();
        conn.next_id += 1;
        let id = conn.next_id;
        let mut msg = json!({"id": id, "method": method, "params": params});
        if let Some(s) = session {
            msg["sessionId"] = s.into();
        }
        // serde_json escapes control characters inside strings, so the only NUL is ours.
        let mut bytes = serde_json::to_vec(&msg).unwrap();
        bytes.push(0);
        if let Err(e) = conn.to_chromium.write_all(&bytes) {
            let why = format!("cannot send {method}: {e}");
            drop(conn);
            panic!("{}", self.failure(&why));
        }
        let deadline = Instant::now() + CALL_TIMEOUT;
        let why = loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match conn.from_chromium.recv_timeout(left) {
                Ok(Ok(mut m)) if m["id"] == id => {
                    return match m.get("error") {
                        Some(e) => Err(format!(
                            "{method}: {}",
                            e["message"].as_str().unwrap_or("?")
                        )),
                        None => Ok(m["result"].take()),
                    };
                }
                // Events, and answers to commands nobody waits for (a closing page's).
                Ok(Ok(_)) => {}
                Ok(Err(e)) => break e,
                Err(RecvTimeoutError::Timeout) => {
                    break format!("no answer to {method} within {CALL_TIMEOUT:?}");
                }
                Err(RecvTimeoutError::Disconnected) => {
                    break format!("the DevTools pipe closed while waiting for {method}");
                }
            }
        };
        drop(conn);
        panic!("{}", self.failure(&why));
    }

    /// [`Self::try_call`], panicking on a protocol error too.
    fn call(&self, session: Option<&str>, method: &str, params: Value) -> Value {
        self.try_call(session, method, params)
            .unwrap_or_else(|e| panic!("{}", self.failure(&e)))
    }

    /// A failure message: what went wrong, whether Chromium is still running, and the end of
    /// its log (where it says why it died or refused).
    fn failure(&self, what: &str) -> String {
        let (state, log) = match self.conn.try_borrow_mut() {
            Ok(mut c) => {
                let state = match c.child.try_wait() {
                    Ok(Some(status)) => format!("chromium exited: {status}"),
                    Ok(None) => "chromium still running".to_string(),
                    Err(e) => format!("chromium state unknown: {e}"),
                };
                (state, c.log.clone())
            }
            Err(_) => (
                "chromium state unknown".to_string(),
                self.dir.path("chromium.log"),
            ),
        };
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        let tail = lines[lines.len().saturating_sub(LOG_TAIL_LINES)..].join("\n");
        let version = if self.version.is_empty() {
            "chromium"
        } else {
            &self.version
        };
        format!(
            "{version}: {what} ({state}); last lines of {}:\n{tail}",
            log.display()
        )
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        // SAFETY: kill has no memory-safety preconditions; a negative pid names our group,
        // which only this browser's processes are in.
        unsafe { libc::kill(-self.pgid, libc::SIGKILL) };
        let conn = self.conn.get_mut();
        let _ = conn.child.wait();
        // wait() covers the browser only. Its helpers (zygotes, renderers, GPU and network
        // services) are in the group but not our children, and the two crashpad handlers
        // Chromium 156 starts even with --disable-crash-reporter setsid() out of the group;
        // they are found by the scratch directory on their command line (their --database is
        // under our $HOME). Wait until none of them is alive, so nothing still writes into the
        // directory TempDir is about to remove.
        let marker = self.dir.0.to_string_lossy().into_owned();
        let deadline = Instant::now() + KILL_TIMEOUT;
        let mut left = live_processes(self.pgid, &marker);
        while !left.is_empty() && Instant::now() < deadline {
            for &pid in &left {
                // SAFETY: as above; pid is a live process of this browser, found just now.
                unsafe { libc::kill(pid, libc::SIGKILL) };
            }
            std::thread::sleep(Duration::from_millis(10));
            left = live_processes(self.pgid, &marker);
        }
        if !left.is_empty() {
            let msg = format!("chromium processes {left:?} survived SIGKILL for {KILL_TIMEOUT:?}");
            if std::thread::panicking() {
                eprintln!("{msg}");
            } else {
                panic!("{msg}");
            }
            return;
        }
        // Every writer of the message pipe is dead, so the reader is at EOF and exits.
        if let Some(r) = self.reader.take() {
            let _ = r.join();
        }
    }
}

impl Page<'_> {
    /// Evaluates `js` in the page (`Runtime.evaluate`, `returnByValue`, promises awaited) and
    /// returns its value as JSON (`undefined` as null). Err carries the exception's text, or
    /// the protocol error when the page could not evaluate at all.
    pub fn eval(&self, js: &str) -> Result<Value, String> {
        let mut r = self.try_call(
            "Runtime.evaluate",
            json!({"expression": js, "returnByValue": true, "awaitPromise": true}),
        )?;
        if let Some(ex) = r.get("exceptionDetails") {
            // The exception's description has the message and stack; text alone is often
            // just "Uncaught".
            let text = ex["exception"]["description"]
                .as_str()
                .or_else(|| ex["text"].as_str())
                .unwrap_or("exception");
            return Err(text.to_string());
        }
        let result = &mut r["result"];
        if let Some(u) = result.get("unserializableValue") {
            return Err(format!("{js} evaluated to {u}, which JSON cannot hold"));
        }
        Ok(result
            .get_mut("value")
            .map(Value::take)
            .unwrap_or(Value::Null))
    }

    /// Polls the boolean expression `js` every 50 ms until it is `true`. Err after `timeout`
    /// says what it evaluated to last (a value, or an exception's text).
    pub fn wait_for(&self, js: &str, timeout: Duration) -> Result<(), String> {
        let deadline = Instant::now() + timeout;
        loop {
            let last = match self.eval(js) {
                Ok(Value::Bool(true)) => return Ok(()),
                Ok(v) => format!("it was {v}"),
                Err(e) => format!("it threw {e}"),
            };
            if Instant::now() >= deadline {
                return Err(format!(
                    "`{js}` was not true within {timeout:?}; last {last}"
                ));
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Writes a PNG screenshot of the viewport (`Page.captureScreenshot`) to `path`; returns
    /// its size in bytes.
    pub fn screenshot(&self, path: &Path) -> usize {
        let r = self.call("Page.captureScreenshot", json!({"format": "png"}));
        let data = r["data"].as_str().unwrap_or_default();
        let png = base64_decode(data)
            .unwrap_or_else(|e| panic!("Page.captureScreenshot sent bad base64: {e}"));
        std::fs::write(path, &png).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        png.len()
    }

    /// A protocol command in this page's session; panics on any error.
    pub fn call(&self, method: &str, params: Value) -> Value {
        self.browser.call(Some(&self.session_id), method, params)
    }

    fn try_call(&self, method: &str, params: Value) -> Result<Value, String> {
        self.browser
            .try_call(Some(&self.session_id), method, params)
    }
}

impl Drop for Page<'_> {
    fn drop(&mut self) {
        // Close the tab so a long test opening many pages does not pile them up. Sent without
        // waiting for the answer (a later call skips it), so a page dropped while a failure
        // unwinds cannot panic again or hang on a dead browser.
        if let Ok(mut conn) = self.browser.conn.try_borrow_mut() {
            conn.next_id += 1;
            let msg = json!({
                "id": conn.next_id,
                "method": "Target.closeTarget",
                "params": {"targetId": self.target_id},
            });
            let mut bytes = serde_json::to_vec(&msg).unwrap();
            bytes.push(0);
            let _ = conn.to_chromium.write_all(&bytes);
        }
    }
}

/// Decodes standard base64 (`A–Z a–z 0–9 + /`, `=` padding required), as CDP sends binary
/// data. Err names the first thing wrong.
pub fn base64_decode(text: &str) -> Result<Vec<u8>, String> {
    fn sextet(c: u8) -> Option<u32> {
        match c {
            b'A'..=b'Z' => Some(u32::from(c - b'A')),
            b'a'..=b'z' => Some(u32::from(c - b'a') + 26),
            b'0'..=b'9' => Some(u32::from(c - b'0') + 52),
            b'+' => Some(62),
            b'/' => Some(63),
            _ => None,
        }
    }
    let bytes = text.as_bytes();
    if !bytes.len().is_multiple_of(4) {
        return Err(format!("length {} is not a multiple of 4", bytes.len()));
    }
    let mut out = Vec::with_capacity(bytes.len() / 4 * 3);
    let quads = bytes.len() / 4;
    for (q, quad) in bytes.chunks_exact(4).enumerate() {
        // Padding is allowed only at the very end: "xx==" or "xxx=".
        let pad = match quad {
            [_, _, b'=', b'='] => 2,
            [_, _, _, b'='] => 1,
            _ => 0,
        };
        if pad > 0 && q + 1 != quads {
            return Err(format!("padding inside the text, at quad {q}"));
        }
        let mut n = 0u32;
        for (i, &c) in quad[..4 - pad].iter().enumerate() {
            let s = sextet(c).ok_or_else(|| format!("byte {c:#04x} at {}", q * 4 + i))?;
            n |= s << (18 - 6 * i);
        }
        let [_, b0, b1, b2] = n.to_be_bytes();
        out.extend_from_slice(&[b0, b1, b2][..3 - pad]);
    }
    Ok(out)
}

/// A pipe whose both ends are close-on-exec: (read, write).
fn cloexec_pipe() -> (OwnedFd, OwnedFd) {
    let mut fds = [0; 2];
    // SAFETY: fds is a writable array of two ints, as pipe2 requires.
    let r = unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) };
    assert_eq!(r, 0, "pipe2: {}", std::io::Error::last_os_error());
    // SAFETY: pipe2 just opened both descriptors and nothing else owns them.
    unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) }
}

/// A close-on-exec duplicate of `fd` numbered 5 or above; the original is closed.
fn above_four(fd: OwnedFd) -> OwnedFd {
    // SAFETY: fcntl on a descriptor we own; F_DUPFD_CLOEXEC only opens a new one.
    let n = unsafe { libc::fcntl(fd.as_raw_fd(), libc::F_DUPFD_CLOEXEC, 5) };
    assert!(
        n >= 5,
        "fcntl(F_DUPFD_CLOEXEC): {}",
        std::io::Error::last_os_error()
    );
    // SAFETY: fcntl just opened n and nothing else owns it.
    unsafe { OwnedFd::from_raw_fd(n) }
}

/// The reader thread: splits Chromium's fd 4 stream on NUL and forwards each parsed message.
/// Ends at EOF (Chromium is gone), on a read error, or when the browser is dropped.
fn read_messages(from: File, tx: &Sender<Result<Value, String>>) {
    let mut r = BufReader::new(from);
    let mut buf = Vec::new();
    loop {
        buf.clear();
        match r.read_until(0, &mut buf) {
            Ok(0) => return,
            Ok(_) => {}
            Err(e) => {
                let _ = tx.send(Err(format!("reading the DevTools pipe: {e}")));
                return;
            }
        }
        if buf.pop() != Some(0) {
            // EOF in the middle of a message: Chromium died while writing it.
            return;
        }
        let msg = serde_json::from_slice(&buf).map_err(|e| {
            let start = String::from_utf8_lossy(&buf[..buf.len().min(200)]).into_owned();
            format!("unparsable DevTools message ({e}): {start}")
        });
        if tx.send(msg).is_err() {
            return;
        }
    }
}

/// Live (not zombie) processes that are in process group `pgid` or have `marker` on their
/// command line, from `/proc`.
pub fn live_processes(pgid: libc::pid_t, marker: &str) -> Vec<libc::pid_t> {
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    let me = std::process::id();
    entries
        .filter_map(|e| {
            let pid: libc::pid_t = e.ok()?.file_name().to_str()?.parse().ok()?;
            if u32::try_from(pid) == Ok(me) {
                return None;
            }
            let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
            // "pid (comm) state ppid pgrp ...": comm may hold spaces and parentheses, so
            // split after its last ')'.
            let mut fields = stat.rsplit_once(')')?.1.split_whitespace();
            let state = fields.next()?;
            let pgrp: libc::pid_t = fields.nth(1)?.parse().ok()?;
            if state == "Z" || state == "X" {
                return None;
            }
            if pgrp == pgid {
                return Some(pid);
            }
            let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
            String::from_utf8_lossy(&cmdline)
                .contains(marker)
                .then_some(pid)
        })
        .collect()
}
