//! The clock genu stamps with: CLOCK_MONOTONIC in nanoseconds (and a thread's CPU clock,
//! for budgets that must not count preemption).
//!
//! It is system-wide, so a time stamped in one process (a publisher's `t_ns`, genud's
//! `t_publish_ns`) can be compared with a reading in another to measure latency.

/// CLOCK_MONOTONIC, ns.
#[inline]
pub fn monotonic_ns() -> u64 {
    clock_ns(libc::CLOCK_MONOTONIC)
}

/// CPU time the calling thread has run, ns (CLOCK_THREAD_CPUTIME_ID). A system call, not a
/// vDSO read like [`monotonic_ns`]: about 1 µs on a VM.
pub fn thread_cpu_ns() -> u64 {
    clock_ns(libc::CLOCK_THREAD_CPUTIME_ID)
}

#[inline]
fn clock_ns(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; both clocks used here always exist on
    // Linux, so the call cannot fail.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
}

#[cfg(test)]
mod tests {
    #[test]
    fn is_monotonic() {
        let a = super::monotonic_ns();
        let b = super::monotonic_ns();
        assert!(b >= a && a > 0);
    }
}
