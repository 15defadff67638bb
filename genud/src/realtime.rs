//! Optional real-time settings for the hot thread (`[realtime]`): CPU pinning, SCHED_FIFO and
//! memory locking. Each is best effort: when the OS refuses (no CAP_SYS_NICE, a container),
//! genud logs a warning and carries on with normal scheduling.

use genu_daemon::config::RealtimeConfig;

/// Applies the settings to the calling thread (and, for `lock_memory`, the process).
pub fn apply(cfg: &RealtimeConfig) {
    if let Some(cpu) = cfg.cpu {
        // SAFETY: cpu_set_t is plain data; CPU_SET bounds-checks against its size;
        // sched_setaffinity(0, ..) targets the calling thread.
        let rc = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if rc == 0 {
            tracing::info!(cpu, "hot thread pinned");
        } else {
            tracing::warn!(cpu, error = %std::io::Error::last_os_error(), "cannot pin the hot thread; continuing unpinned");
        }
    }
    if let Some(priority) = cfg.sched_fifo_priority {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: `param` is a valid sched_param; pid 0 is the calling thread.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if rc == 0 {
            tracing::info!(priority, "hot thread runs SCHED_FIFO");
        } else {
            tracing::warn!(priority, error = %std::io::Error::last_os_error(), "cannot set SCHED_FIFO; continuing with normal scheduling");
        }
    }
    if cfg.lock_memory {
        // SAFETY: mlockall takes flags only.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if rc == 0 {
            tracing::info!("memory locked");
        } else {
            tracing::warn!(error = %std::io::Error::last_os_error(), "cannot lock memory; continuing");
        }
    }
}
