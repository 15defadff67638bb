//! `genu lsl`: runs the Python package's LSL bridges (`python -m genu.lsl`), so that LSL
//! support costs the Rust build nothing: liblsl comes with `pylsl`, not with a C++ build.
//! The interpreter is `$GENU_PYTHON` (default `python3`); it must have the repository's
//! `python/` package with `pylsl` installed. The bridge replaces this process, so signals and
//! the exit status are the bridge's own. The command line is parsed here first (clap, from
//! `cli::LslArgs`), so `--help` and a mistyped option need no Python; the words after `lsl`
//! then go on unchanged.

use std::os::unix::process::CommandExt;
use std::process::{Command, Stdio};

use anyhow::bail;

use crate::cli::LslArgs;

/// The interpreter the bridges run under.
pub fn python() -> String {
    std::env::var("GENU_PYTHON").unwrap_or_else(|_| "python3".to_string())
}

pub fn run(_parsed: LslArgs) -> anyhow::Result<()> {
    let python = python();
    // The words after `lsl`, as typed: Python parses them again, with the same rules.
    let args: Vec<String> = std::env::args()
        .skip_while(|a| a != "lsl")
        .skip(1)
        .collect();
    // Checked first, so a missing package is one line that says what to install, not a
    // Python traceback.
    let check = Command::new(&python)
        .args(["-c", "import genu.lsl, pylsl"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status();
    match check {
        Ok(s) if s.success() => {}
        Ok(_) => bail!(
            "genu lsl runs the Python package: {python} cannot import genu.lsl and pylsl; \
             install them with `{python} -m pip install ./python pylsl` from the repository, \
             or set GENU_PYTHON to an interpreter that has them"
        ),
        Err(e) => bail!(
            "genu lsl runs the Python package, but {python:?} cannot be started ({e}); \
             set GENU_PYTHON to a Python 3 interpreter with ./python and pylsl installed"
        ),
    }
    let err = Command::new(&python)
        .args(["-m", "genu.lsl"])
        .args(&args)
        .exec();
    bail!("cannot run {python} -m genu.lsl: {err}")
}
