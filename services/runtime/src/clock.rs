//! CLOCK_MONOTONIC in nanoseconds, absolute-deadline sleep and timer slack.

/// Monotonic time, ns. A vDSO read, not a system call.
#[inline]
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until the monotonic clock reads `deadline_ns` (TIMER_ABSTIME, so no drift).
/// Returns early on a signal; callers re-check their shutdown flag and deadline.
#[inline]
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec { tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t, tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long };
    // SAFETY: `ts` is a valid timespec; the remainder pointer may be null with TIMER_ABSTIME.
    unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
}

/// Sets this thread's timer slack (PR_SET_TIMERSLACK), so sleeps end within ~`ns` of the
/// deadline instead of the default 50 µs. Returns false if the kernel refused.
pub fn set_timer_slack_ns(ns: u64) -> bool {
    // SAFETY: prctl with PR_SET_TIMERSLACK takes one unsigned long argument.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0) == 0 }
}

/// Locks this process's pages in memory, now and to come (mlockall), so that no page
/// fault stalls the loop. Needs CAP_IPC_LOCK or a large enough RLIMIT_MEMLOCK
/// (systemd: `LimitMEMLOCK=infinity`).
pub fn lock_memory() -> std::io::Result<()> {
    // SAFETY: mlockall takes flags only.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 { Ok(()) } else { Err(std::io::Error::last_os_error()) }
}

/// Asks for SCHED_FIFO at `priority` for this thread. Returns false if not permitted.
pub fn set_fifo_priority(priority: i32) -> bool {
    let param = libc::sched_param { sched_priority: priority };
    // SAFETY: `param` is a valid sched_param; pid 0 is the calling thread.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
}
