//! The processes a whole-system bench starts and stops (`genu bench ipc`, `genu bench load`):
//! a child that is stopped if the bench ends early, genud started and heard from, its last
//! status, and what `genu replay` says it sent.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};

use genu_schemas::DaemonStatus;
use genu_schemas::ports::{Inbox, Session};

/// What a whole-system bench works with: its domain prefix (a private one per run unless
/// given), both binaries, its own node, and genud's status.
pub struct BenchSession {
    pub prefix: String,
    pub genud_bin: PathBuf,
    pub genu_bin: PathBuf,
    pub session: Session,
    pub status: Inbox<DaemonStatus>,
}

impl BenchSession {
    /// Opens the bench `name` ("genu-bench-ipc") on `prefix`, else on `name-<pid>`.
    pub fn open(prefix: Option<&str>, name: &str) -> anyhow::Result<BenchSession> {
        let prefix =
            prefix.map_or_else(|| format!("{name}-{}", std::process::id()), str::to_string);
        let genud_bin = super::demo::genud_path()?;
        let genu_bin = std::env::current_exe().context("cannot find the genu binary's path")?;
        let session = Session::open(&prefix, name)?;
        let status = session
            .inbox::<DaemonStatus>(4, 1)
            .context("cannot subscribe to status")?;
        Ok(BenchSession {
            prefix,
            genud_bin,
            genu_bin,
            session,
            status,
        })
    }
}

/// A child process that is stopped (SIGTERM, then SIGKILL) if the bench ends early.
pub struct Spawned {
    pub name: &'static str,
    pub child: Child,
}

impl Spawned {
    pub fn start(name: &'static str, cmd: &mut Command) -> anyhow::Result<Spawned> {
        let child = cmd
            .stdin(Stdio::null())
            .spawn()
            .with_context(|| format!("cannot start {name}"))?;
        Ok(Spawned { name, child })
    }

    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    pub fn terminate(&self) {
        // SAFETY: kill(2) on our own child, not yet reaped (Child::wait has not returned).
        unsafe { libc::kill(self.pid(), libc::SIGTERM) };
    }

    /// Waits up to `timeout` for the exit; kills the child past it.
    pub fn wait(&mut self, timeout: Duration) -> anyhow::Result<std::process::ExitStatus> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait()? {
                return Ok(status);
            }
            if Instant::now() >= deadline {
                let _ = self.child.kill();
                let _ = self.child.wait();
                bail!("{} did not exit within {timeout:?}; killed", self.name);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Spawned {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            self.terminate();
            let deadline = Instant::now() + Duration::from_secs(3);
            while Instant::now() < deadline {
                if !matches!(self.child.try_wait(), Ok(None)) {
                    return;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// genud's resident set, kB, from /proc.
pub fn rss_kb(pid: i32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// genud on `prefix`, started and heard from (its first status).
pub fn start_genud(
    genud_bin: &Path,
    prefix: &str,
    wait: &str,
    config: Option<&Path>,
    session: &Session,
    status: &Inbox<DaemonStatus>,
) -> anyhow::Result<Spawned> {
    let mut genud_cmd = Command::new(genud_bin);
    genud_cmd.args(["--prefix", prefix, "--wait", wait]);
    if let Some(config) = config {
        genud_cmd.arg("--config").arg(config);
    }
    let genud = Spawned::start(
        "genud",
        genud_cmd.env("GENU_LOG", "error").stdout(Stdio::null()),
    )?;
    if status
        .next_within(session, Duration::from_secs(20))?
        .is_none()
    {
        bail!("genud sent no status within 20 s");
    }
    Ok(genud)
}

/// genud's newest status, waiting up to 1.5 s for one more.
pub fn last_status_of(
    session: &Session,
    status: &Inbox<DaemonStatus>,
) -> anyhow::Result<Option<DaemonStatus>> {
    let mut last_status = None;
    if let Some(s) = status.next_within(session, Duration::from_millis(1500))? {
        last_status = Some(s);
    }
    while let Some(s) = status.try_next()? {
        last_status = Some(s);
    }
    Ok(last_status)
}

/// Frames sent and the largest lateness, ms, from replay's closing line ("replay: sent N
/// plate frames and M kinematics frames (max lateness X ms)").
pub fn parse_replay(stderr: &str) -> anyhow::Result<(u64, f64)> {
    let line = stderr
        .lines()
        .rev()
        .find(|l| l.starts_with("replay: sent "))
        .with_context(|| format!("the publisher did not report what it sent: {stderr:?}"))?;
    let sent = line
        .trim_start_matches("replay: sent ")
        .split_whitespace()
        .next()
        .and_then(|n| n.parse().ok())
        .with_context(|| format!("no frame count in {line:?}"))?;
    let late = line
        .split("max lateness ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(f64::NAN);
    Ok((sent, late))
}

/// Prints a bench's `report`: one JSON object on a line with `--json`, else as `table` draws it.
pub fn print_report<R: serde::Serialize>(
    json: bool,
    report: &R,
    table: fn(&mut std::io::StdoutLock<'static>, &R) -> std::io::Result<()>,
) -> anyhow::Result<()> {
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    if json {
        writeln!(stdout, "{}", serde_json::to_string(report)?)?;
    } else {
        table(&mut stdout, report)?;
    }
    Ok(())
}
