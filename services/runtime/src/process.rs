//! Signals to child processes.

/// Sends SIGTERM to `pid`. Returns false if the process is gone.
pub fn terminate(pid: u32) -> bool {
    // SAFETY: kill(2) with a plain pid and signal number has no memory effects.
    unsafe { libc::kill(pid as libc::pid_t, libc::SIGTERM) == 0 }
}

/// Sends SIGKILL to `pid` (tests of crash recovery).
pub fn kill(pid: u32) -> bool {
    // SAFETY: as above.
    unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) == 0 }
}
