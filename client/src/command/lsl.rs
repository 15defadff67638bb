//! `genu lsl`: runs the Python package's LSL bridges (`python -m genu.lsl`), so that LSL
//! support costs the Rust build nothing: liblsl comes with `pylsl`, not with a C++ build.
//! The interpreter is `$GENU_PYTHON` (default `python3`); it must have the repository's
//! `python/` package with `pylsl` installed. The bridge replaces this process, so signals and
//! the exit status are the bridge's own. The command line is parsed here first (clap, from
//! `cli::LslArgs`), so `--help` and a mistyped option need no Python; the words after `lsl`
//! then go on unchanged.

use std::os::unix::process::CommandExt;
use std::process::Command;

use anyhow::bail;

use crate::cli::LslArgs;

/// `python -m genu.lsl`, with SIGINT's default action until the bridge captures it (Python
/// would raise KeyboardInterrupt), after checking that the package and pylsl import. The
/// interpreter starts with SIGINT and SIGTERM blocked (`run`): one that came while Python
/// started up is held, and takes its default action here, instead of failing the start-up with
/// "Fatal Python error".
const LAUNCH: &str = "import signal, sys\n\
signal.signal(signal.SIGINT, signal.SIG_DFL)\n\
signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})\n\
try:\n    import genu.lsl, pylsl\n\
except ImportError as e:\n    \
sys.exit(f'genu: genu lsl runs the Python package: {sys.executable} cannot import genu.lsl and \
pylsl ({e}); install them with `{sys.executable} -m pip install ./python pylsl` from the \
repository, or set GENU_PYTHON to an interpreter that has them')\n\
import runpy\n\
runpy.run_module('genu.lsl', run_name='__main__', alter_sys=True)\n";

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
    // One interpreter start, which checks the imports itself (a missing package is one line
    // that says what to install, not a traceback): a separate check took a second in which
    // this process sat waiting and a SIGTERM did not end the bridge.
    let mut cmd = Command::new(&python);
    cmd.args(["-c", LAUNCH]).args(&args);
    // SAFETY: the hook runs between fork and exec (here: just before exec, in this process)
    // and calls only sigemptyset, sigaddset and sigprocmask, which are async-signal-safe.
    unsafe {
        cmd.pre_exec(|| {
            let mut set: libc::sigset_t = std::mem::zeroed();
            libc::sigemptyset(&mut set);
            libc::sigaddset(&mut set, libc::SIGINT);
            libc::sigaddset(&mut set, libc::SIGTERM);
            if libc::sigprocmask(libc::SIG_BLOCK, &set, std::ptr::null_mut()) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let err = cmd.exec();
    bail!(
        "genu lsl runs the Python package, but {python:?} cannot be started ({err}); \
         set GENU_PYTHON to a Python 3 interpreter with ./python and pylsl installed"
    )
}
