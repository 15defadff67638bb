//! The Python interpreter the Python tests run, with the repository's `python/` package.
//!
//! The interpreter is `GENU_PYTHON` when set, else the repository's `.venv` (which `scripts/test`
//! makes). It must have iceoryx2 0.10.0 and pylsl (the LSL tests'); without them the tests
//! fail, saying how to make it, rather than pass without having run.
//!
//! The package under test is the working tree's `python/`, put first on `PYTHONPATH`, not a
//! copy `pip install ./python` made in the venv: that copy is a snapshot of the day it was
//! installed, and a test of it would pass on stale code after `python/` changed. (`scripts/test`
//! still installs it, which is what proves `pip install ./python` works.)

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;

use super::Proc;

/// How to make an interpreter the tests accept (one line, in every failure).
const HOW_TO: &str = "run scripts/test, or: python3 -m venv .venv && .venv/bin/pip install \
     iceoryx2==0.10.0 pylsl ./python (or set GENU_PYTHON to a python that has them)";

/// The checked interpreter and the package directory it imports `genu` from.
pub struct Python {
    pub exe: PathBuf,
    pub package_dir: PathBuf,
}

/// The repository root (the root package's manifest directory).
pub fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The interpreter, checked once per test process; panics with [`HOW_TO`] when there is none
/// with iceoryx2 0.10.0 and pylsl, or when `genu` would not be imported from the working tree.
pub fn python() -> &'static Python {
    static PYTHON: OnceLock<Python> = OnceLock::new();
    PYTHON.get_or_init(|| {
        let exe = match std::env::var_os("GENU_PYTHON") {
            Some(p) => PathBuf::from(p),
            None => repo().join(".venv/bin/python"),
        };
        let py = Python {
            exe,
            package_dir: repo().join("python"),
        };
        let probe = py
            .command()
            .args([
                "-c",
                "import importlib.metadata as m, iceoryx2, pylsl, genu; \
                 print(m.version('iceoryx2')); print(genu.__file__)",
            ])
            .output();
        let out = match probe {
            Ok(out) => out,
            Err(e) => panic!("no Python at {} ({e}): {HOW_TO}", py.exe.display()),
        };
        let stdout = String::from_utf8_lossy(&out.stdout);
        let mut lines = stdout.lines();
        let (version, genu_file) = (lines.next(), lines.next());
        if !out.status.success() || version != Some("0.10.0") {
            let why = String::from_utf8_lossy(&out.stderr);
            let why = why.lines().last().unwrap_or("").trim();
            panic!(
                "{} has no iceoryx2 0.10.0 and pylsl ({}): {HOW_TO}",
                py.exe.display(),
                version.map_or(why.to_string(), |v| format!("it has {v}"))
            );
        }
        // PYTHONPATH comes before site-packages; this only fails if the directory is gone.
        let file = PathBuf::from(genu_file.unwrap_or(""));
        assert!(
            file.starts_with(&py.package_dir),
            "{} imports genu from {}, not from {}",
            py.exe.display(),
            file.display(),
            py.package_dir.display()
        );
        py
    })
}

impl Python {
    /// The interpreter with `python/` first on `PYTHONPATH` and no bytecode written into the
    /// working tree.
    pub fn command(&self) -> Command {
        let mut cmd = Command::new(&self.exe);
        self.environment(&mut cmd);
        cmd
    }

    /// Gives `cmd` (this interpreter, or `genu lsl`, which starts it) the working tree's
    /// package first on `PYTHONPATH`, no bytecode in the tree, and `GENU_PYTHON`.
    pub fn environment(&self, cmd: &mut Command) {
        let mut path = std::ffi::OsString::from(&self.package_dir);
        if let Some(rest) = std::env::var_os("PYTHONPATH").filter(|p| !p.is_empty()) {
            path.push(":");
            path.push(rest);
        }
        cmd.env("PYTHONPATH", path)
            .env("PYTHONDONTWRITEBYTECODE", "1")
            .env("PYTHONUNBUFFERED", "1")
            .env("GENU_PYTHON", &self.exe);
    }

    /// Runs `python ARGS` to completion, stdin closed.
    pub fn output(&self, args: &[&str]) -> Output {
        self.command()
            .args(args)
            .stdin(Stdio::null())
            .output()
            .unwrap_or_else(|e| panic!("cannot run {}: {e}", self.exe.display()))
    }

    /// `python python/tests/SCRIPT ARGS` as a child that is killed if the test fails, its
    /// stdin a pipe the test may write to or close.
    pub fn spawn_test_script(&self, script: &str, args: &[&str]) -> Proc {
        let mut cmd = self.command();
        cmd.arg(self.package_dir.join("tests").join(script))
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        let child = cmd
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {script}: {e}"));
        Proc {
            name: "python",
            child: Some(child),
        }
    }
}
