//! SIGINT and SIGTERM, read by genu's processes themselves.
//!
//! iceoryx2 0.10 keeps one slot for the last signal it caught, and it catches SIGCONT too: a
//! service manager's stop (SIGTERM, then SIGCONT so that a stopped process can act on it)
//! overwrote the SIGTERM before genud looked, and genud ran on (6 of 118 tries). Reading the
//! slot also empties it, so two readers (a loop's check, then a wait) could take it from each
//! other, and a command went on until its next check, or for ever. Here a termination request
//! sets a flag that no later signal and no reader clears. [`Session::open`](crate::ports::Session::open)
//! installs it for every genu process.

use std::sync::atomic::{AtomicBool, Ordering};

/// Set by the handler on SIGINT or SIGTERM; never cleared.
static TERMINATION: AtomicBool = AtomicBool::new(false);

/// The handler: one atomic store, which is async-signal-safe.
extern "C" fn on_termination(_signal: libc::c_int) {
    TERMINATION.store(true, Ordering::Release);
}

/// Takes SIGINT and SIGTERM over from whatever handler is installed. Call it after
/// iceoryx2's handler exists (a node's first wait installs it), or iceoryx2 installs its own
/// over this one. Without `SA_RESTART`, so a blocking wait returns early.
pub fn install() -> std::io::Result<()> {
    for signal in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: a zeroed sigaction is a valid value to fill in; the handler only stores an
        // atomic, and `sigemptyset`/`sigaction` get pointers to live locals.
        let failed = unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_termination as *const () as libc::sighandler_t;
            libc::sigemptyset(&mut action.sa_mask);
            libc::sigaction(signal, &action, std::ptr::null_mut()) != 0
        };
        if failed {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// True once SIGINT or SIGTERM has arrived, whatever came after it.
pub fn termination_requested() -> bool {
    TERMINATION.load(Ordering::Acquire)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_later_signal_does_not_undo_a_termination_request() {
        install().unwrap_or_else(|e| panic!("{e}"));
        // SAFETY: raise(3) to this process; SIGTERM now only sets the flag.
        unsafe {
            libc::raise(libc::SIGTERM);
            libc::raise(libc::SIGCONT);
        }
        assert!(termination_requested());
    }
}
