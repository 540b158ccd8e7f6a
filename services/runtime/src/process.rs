//! Signals to child processes.

/// Sends SIGTERM to `pid`. Returns false if the process is gone.
pub fn terminate(pid: u32) -> bool {
    // SAFETY: kill(2) with a plain pid and signal number has no memory effects.
    unsafe { libc::kill(pid as libc::pid_t, libc::SIGTERM) == 0 }
}

/// Restores SIGPIPE's default (Rust ignores it), so a printing command piped into
/// `head` ends quietly, as other command-line tools do, instead of failing to print.
pub fn default_sigpipe() {
    // SAFETY: signal(2) with a standard signal and SIG_DFL has no memory effects.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
}

/// Sends SIGKILL to `pid` (tests of crash recovery).
pub fn kill(pid: u32) -> bool {
    // SAFETY: as above.
    unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) == 0 }
}

/// Whether `fd` is a terminal and this process is in its foreground process group (so a
/// live status line may be drawn there without overwriting another program's output).
pub fn in_foreground(fd: i32) -> bool {
    // SAFETY: isatty, tcgetpgrp and getpgrp read process state only.
    unsafe { libc::isatty(fd) == 1 && libc::tcgetpgrp(fd) == libc::getpgrp() }
}

/// Makes the child that `command` starts receive SIGTERM when this process dies, however
/// it dies (SIGKILL included), so a killed supervisor never leaves its children running
/// unsupervised (Linux `PR_SET_PDEATHSIG`). A child whose parent is already gone by the
/// time it starts does not start. Call from the thread that outlives the children: the
/// kernel sends the signal when the forking thread exits.
pub fn die_with_parent(command: &mut std::process::Command) {
    use std::os::unix::process::CommandExt;
    let parent = std::process::id() as libc::pid_t;
    // SAFETY: the closure runs in the child between fork and exec and calls only
    // async-signal-safe functions (prctl, getppid); the error it may return is made from a
    // raw code and allocates nothing.
    unsafe {
        command.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            if libc::getppid() != parent {
                return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
            }
            Ok(())
        });
    }
}
