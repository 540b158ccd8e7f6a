//! Signals to child processes.

/// `pid` as one process's id: kill(2) takes 0 for this process group and a negative one
/// (`u32::MAX` cast) for every process of the user.
fn one_process(pid: u32) -> Option<libc::pid_t> {
    libc::pid_t::try_from(pid).ok().filter(|&p| p > 0)
}

/// Sends SIGTERM to `pid`. Returns false if the process is gone, or `pid` names none.
pub fn terminate(pid: u32) -> bool {
    // SAFETY: kill(2) with one positive pid and a signal number has no memory effects.
    one_process(pid).is_some_and(|p| unsafe { libc::kill(p, libc::SIGTERM) == 0 })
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
    one_process(pid).is_some_and(|p| unsafe { libc::kill(p, libc::SIGKILL) == 0 })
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

/// The child of `parent` started as `<program> <role> ...` (as `apdl up` starts its
/// plant, controller and bridge), from the kernel's own list of each thread's children:
/// no pattern over command lines, so nothing else can match. None if there is none, or
/// if it is still starting: its arguments appear only once its exec is done, a moment
/// after `spawn` returns.
pub fn child_of(parent: u32, role: &str) -> Option<u32> {
    let tasks = std::fs::read_dir(format!("/proc/{parent}/task")).ok()?;
    tasks
        .filter_map(|t| std::fs::read_to_string(t.ok()?.path().join("children")).ok())
        .flat_map(|list| list.split_whitespace().filter_map(|p| p.parse::<u32>().ok()).collect::<Vec<_>>())
        .find(|pid| {
            let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            cmdline.split(|&b| b == 0).nth(1) == Some(role.as_bytes())
        })
}

/// Raises this process's soft limit of open files to its hard limit (a router holds a
/// descriptor per connection, a flood's included). Returns the limit now in force.
pub fn raise_open_file_limit() -> std::io::Result<u64> {
    let mut limit = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: getrlimit/setrlimit with a live rlimit and a standard resource.
    unsafe {
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut limit) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        if limit.rlim_cur < limit.rlim_max {
            limit.rlim_cur = limit.rlim_max;
            if libc::setrlimit(libc::RLIMIT_NOFILE, &limit) != 0 {
                return Err(std::io::Error::last_os_error());
            }
        }
    }
    Ok(limit.rlim_cur)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_a_child_by_its_role() {
        let mut child = std::process::Command::new("sleep").arg("30").spawn().unwrap();
        let me = std::process::id();
        let started = std::time::Instant::now();
        while child_of(me, "30").is_none() && started.elapsed() < std::time::Duration::from_secs(5) {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        assert_eq!(child_of(me, "30"), Some(child.id()));
        assert_eq!(child_of(me, "3"), None, "the whole argument, not a part of it");
        assert_eq!(child_of(me, "sleep"), None, "the argument after the program");
        kill(child.id());
        let _ = child.wait();
        assert_eq!(child_of(me, "30"), None);
    }

    #[test]
    fn signals_only_one_process() {
        // 0 is this process group, u32::MAX (-1) every process of the user: neither is sent.
        assert!(!terminate(0) && !terminate(u32::MAX) && !kill(0) && !kill(u32::MAX));
        assert!(!terminate(i32::MAX as u32), "no such process");
    }
}
