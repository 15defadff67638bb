//! Every long-running genu process stops on SIGINT and SIGTERM, whenever they come: 20 runs
//! per command, each signalled at a random moment in its first 600 ms (start-up included),
//! alternating the two signals. Each must exit on its own (no SIGKILL), cleanly, and leave
//! nothing of its domain in /dev/shm. The time from the signal to the exit is printed
//! (`cargo test --test signals -- --nocapture`); the bound asserted is only "stops", 2 s.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod util;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use util::Domain;

/// How long a signalled process may take before it counts as not stopping.
const STOP_LIMIT: Duration = Duration::from_secs(2);

struct XorShift(u64);

impl XorShift {
    fn below(&mut self, n: u64) -> u64 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.0 = x;
        x % n
    }
}

/// Starts `genu ARGS --prefix P` (or genud), signals it after a random delay, and returns the
/// time from the signal to its exit.
fn signalled_stop(d: &Domain, program: &str, args: &[&str], signal: i32, delay: Duration) -> f64 {
    let mut cmd = Command::new(util::bin(program));
    util::python::python().environment(&mut cmd);
    cmd.args(args)
        .args(["--prefix", &d.prefix])
        .env("GENU_LOG", "error")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let mut child = cmd.spawn().unwrap();
    std::thread::sleep(delay);
    // SAFETY: kill(2) on our own child, not yet reaped.
    unsafe { libc::kill(child.id() as i32, signal) };
    let sent = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let ms = sent.elapsed().as_secs_f64() * 1e3;
            let mut err = String::new();
            if let Some(mut e) = child.stderr.take() {
                std::io::Read::read_to_string(&mut e, &mut err).unwrap();
            }
            // Before its handler is in place a process dies of the signal itself, which is
            // also a stop; after it, it exits 0.
            let by_signal = std::os::unix::process::ExitStatusExt::signal(&status);
            assert!(
                status.success() || by_signal == Some(signal),
                "{program} {args:?} after {delay:?} and signal {signal}: {status:?}\n{err}"
            );
            return ms;
        }
        if sent.elapsed() > STOP_LIMIT {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "{program} {args:?} did not stop within {STOP_LIMIT:?} of signal {signal} sent {delay:?} after its start"
            );
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn every_long_running_command_stops_on_sigint_and_sigterm_at_any_moment() {
    let commands: [(&str, &[&str]); 8] = [
        ("genud", &[]),
        ("genu", &["replay", "--synthetic"]),
        ("genu", &["record", "--out", "/dev/null"]),
        ("genu", &["feedback", "--plain"]),
        ("genu", &["screen", "--listen", "127.0.0.1:0"]),
        ("genu", &["status", "--timeout", "30"]),
        ("genu", &["lsl", "out"]),
        (
            "genu",
            &[
                "lsl",
                "in",
                "--markers",
                "none",
                "--forces",
                "name='none here'",
            ],
        ),
    ];
    let mut rng = XorShift(0x51c0_de5e_ed00_0001);
    for (program, args) in commands {
        let d = Domain::new("signals");
        let mut stops_ms = Vec::new();
        for run in 0..20 {
            let signal = if run % 2 == 0 {
                libc::SIGINT
            } else {
                libc::SIGTERM
            };
            let delay = Duration::from_millis(rng.below(600));
            stops_ms.push(signalled_stop(&d, program, args, signal, delay));
        }
        stops_ms.sort_by(f64::total_cmp);
        eprintln!(
            "{program} {args:?}: signal → exit over 20 runs p50 {:.0} ms, max {:.0} ms",
            stops_ms[10], stops_ms[19]
        );
        d.assert_clean();
    }
}
