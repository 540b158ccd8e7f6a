//! Which CPUs a process may run on (sched_setaffinity): the hard loop's two processes on
//! one core, everything else on the others, as the systemd units place them.

use std::os::unix::process::CommandExt;
use std::process::Command;

fn set_of(cpus: &[usize]) -> libc::cpu_set_t {
    // SAFETY: cpu_set_t is plain bits; CPU_ZERO and CPU_SET only write inside it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_ZERO(&mut set);
        for &c in cpus.iter().filter(|&&c| c < libc::CPU_SETSIZE as usize) {
            libc::CPU_SET(c, &mut set);
        }
        set
    }
}

fn apply(set: &libc::cpu_set_t) -> std::io::Result<()> {
    // SAFETY: `set` is a valid cpu_set_t of the size passed; pid 0 is the calling thread.
    if unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), set) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// The CPUs this thread may run on.
pub fn allowed() -> std::io::Result<Vec<usize>> {
    // SAFETY: as in `set_of`; sched_getaffinity writes at most the size passed.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok((0..libc::CPU_SETSIZE as usize).filter(|&c| libc::CPU_ISSET(c, &set)).collect())
    }
}

/// The CPUs this thread may run on, if `cpu` is one of them; else why not.
pub fn allowed_with(cpu: usize) -> Result<Vec<usize>, String> {
    let allowed = allowed().map_err(|e| format!("reading this process's CPUs: {e}"))?;
    if allowed.contains(&cpu) { Ok(allowed) } else { Err(format!("this process may run on CPUs {} only", list(&allowed))) }
}

/// Confines the calling thread (and what it starts from now on) to `cpus`.
pub fn confine_self(cpus: &[usize]) -> std::io::Result<()> {
    apply(&set_of(cpus))
}

/// This thread confined to some CPUs until dropped, then given back the ones it had.
#[derive(Debug)]
pub struct Confined(Vec<usize>);

impl Confined {
    pub fn to(cpus: &[usize]) -> std::io::Result<Self> {
        let before = allowed()?;
        confine_self(cpus)?;
        Ok(Self(before))
    }
}

impl Drop for Confined {
    fn drop(&mut self) {
        let _ = confine_self(&self.0);
    }
}

/// Confines the process `command` starts to `cpus`, from before its first instruction
/// (so also each restart made from the same command).
pub fn confine(command: &mut Command, cpus: &[usize]) {
    let set = set_of(cpus);
    // SAFETY: the closure makes one system call (async-signal-safe) and allocates nothing.
    unsafe { command.pre_exec(move || apply(&set)) };
}

/// `cpus` as the kernel lists them: `0-3,6`.
pub fn list(cpus: &[usize]) -> String {
    let mut out = Vec::new();
    let mut i = 0;
    while i < cpus.len() {
        let mut j = i;
        while j + 1 < cpus.len() && cpus[j + 1] == cpus[j] + 1 {
            j += 1;
        }
        out.push(if j > i { format!("{}-{}", cpus[i], cpus[j]) } else { cpus[i].to_string() });
        i = j + 1;
    }
    out.join(",")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_read_as_the_kernels() {
        assert_eq!(list(&[0, 1, 2, 3, 6]), "0-3,6");
        assert_eq!(list(&[1]), "1");
        assert_eq!(list(&[0, 2]), "0,2");
    }

    #[test]
    fn a_cpu_outside_the_allowed_ones_is_named_as_such() {
        let cpus = allowed().unwrap();
        assert_eq!(allowed_with(cpus[0]).unwrap(), cpus);
        let e = allowed_with(libc::CPU_SETSIZE as usize).unwrap_err();
        assert!(e.contains(&format!("may run on CPUs {} only", list(&cpus))), "{e}");
    }

    #[test]
    fn a_confined_child_runs_only_where_it_was_put() {
        let cpus = allowed().unwrap();
        let last = *cpus.last().unwrap();
        let mut c = Command::new("grep");
        c.args(["Cpus_allowed_list", "/proc/self/status"]);
        confine(&mut c, &[last]);
        let out = String::from_utf8(c.output().unwrap().stdout).unwrap();
        assert_eq!(out.split_whitespace().last(), Some(last.to_string().as_str()), "{out}");
        // This process is untouched.
        assert_eq!(allowed().unwrap(), cpus);
    }

    #[test]
    fn a_confined_thread_gets_its_cpus_back() {
        std::thread::spawn(|| {
            let cpus = allowed().unwrap();
            {
                let _c = Confined::to(&cpus[..1]).unwrap();
                assert_eq!(allowed().unwrap(), cpus[..1]);
            }
            assert_eq!(allowed().unwrap(), cpus);
        })
        .join()
        .unwrap();
    }
}
