//! A wake-up that another thread sends to a loop sleeping on a file descriptor (Linux
//! eventfd), so a loop can sleep on its own port and on work handed to it at once.

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::time::Duration;

#[derive(Debug)]
pub struct Wakeup {
    fd: OwnedFd,
}

impl Wakeup {
    pub fn new() -> std::io::Result<Self> {
        // SAFETY: eventfd(2) with valid flags; the result is checked before use.
        let fd = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
        if fd < 0 {
            return Err(std::io::Error::last_os_error());
        }
        // SAFETY: `fd` is a new descriptor that nothing else owns.
        Ok(Self { fd: unsafe { OwnedFd::from_raw_fd(fd) } })
    }

    /// Wakes the sleeper (or its next sleep). Never blocks.
    pub fn notify(&self) {
        let one: u64 = 1;
        // SAFETY: writes 8 bytes from a live u64 to our own eventfd; a full counter (EAGAIN)
        // still leaves it readable, which is all a wake-up needs.
        let _ = unsafe { libc::write(self.fd.as_raw_fd(), (&one as *const u64).cast(), 8) };
    }

    /// Sleeps until `other` is readable, a [`Self::notify`], or `timeout`; then clears the
    /// wake-ups (not `other`: its owner drains it). True if either woke it.
    pub fn wait_with(&self, other: RawFd, timeout: Duration) -> bool {
        let woken = wait_any(&[self.fd.as_raw_fd(), other], timeout) != 0;
        self.clear();
        woken
    }

    /// As [`Self::wait_with`], but looking without a sleep until `until_ns` (monotonic),
    /// yielding the core between looks: a wake-up is seen within a system call rather than
    /// a scheduler's wake-up, and a task woken on this core still runs at once. True if
    /// either woke it.
    pub fn poll_with(&self, other: RawFd, until_ns: u64) -> bool {
        let fds = [self.fd.as_raw_fd(), other];
        let woken = loop {
            if wait_any(&fds, Duration::ZERO) != 0 {
                break true;
            }
            if crate::monotonic_ns() >= until_ns {
                break false;
            }
            // SAFETY: takes no arguments.
            unsafe { libc::sched_yield() };
        };
        self.clear();
        woken
    }

    fn clear(&self) {
        let mut count = 0u64;
        // SAFETY: reads 8 bytes into a live u64 from our own non-blocking eventfd.
        let _ = unsafe { libc::read(self.fd.as_raw_fd(), (&mut count as *mut u64).cast(), 8) };
    }
}

/// Most descriptors [`wait_any`] takes.
pub const MAX_FDS: usize = 4;

/// Sleeps until one of `fds` (at most [`MAX_FDS`]) is readable or `timeout`; returns a
/// bit per descriptor that is. Allocates nothing.
pub fn wait_any(fds: &[RawFd], timeout: Duration) -> u32 {
    let n = fds.len().min(MAX_FDS);
    let mut polled = [libc::pollfd { fd: -1, events: 0, revents: 0 }; MAX_FDS];
    for (p, fd) in polled.iter_mut().zip(&fds[..n]) {
        *p = libc::pollfd { fd: *fd, events: libc::POLLIN, revents: 0 };
    }
    let ts = libc::timespec { tv_sec: timeout.as_secs() as libc::time_t, tv_nsec: timeout.subsec_nanos() as libc::c_long };
    // SAFETY: `n` live pollfds and a live timespec; no signal mask is changed.
    let ready = unsafe { libc::ppoll(polled.as_mut_ptr(), n as libc::nfds_t, &ts, std::ptr::null()) };
    if ready <= 0 {
        return 0;
    }
    polled[..n].iter().enumerate().filter(|(_, p)| p.revents != 0).fold(0, |bits, (i, _)| bits | 1 << i)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    #[test]
    fn a_notify_ends_the_sleep_and_is_cleared() {
        let w = std::sync::Arc::new(Wakeup::new().unwrap());
        let other = Wakeup::new().unwrap();
        let t = Instant::now();
        assert!(!w.wait_with(other.fd.as_raw_fd(), Duration::from_millis(30)));
        assert!(t.elapsed() >= Duration::from_millis(25), "slept {:?} with nothing to wake it", t.elapsed());
        let from = std::sync::Arc::clone(&w);
        let h = std::thread::spawn(move || from.notify());
        h.join().unwrap();
        let t = Instant::now();
        assert!(w.wait_with(other.fd.as_raw_fd(), Duration::from_secs(5)));
        assert!(t.elapsed() < Duration::from_secs(4), "a notify did not wake it");
        // Cleared: the next sleep lasts its timeout again.
        let t = Instant::now();
        w.wait_with(other.fd.as_raw_fd(), Duration::from_millis(30));
        assert!(t.elapsed() >= Duration::from_millis(25));
    }

    #[test]
    fn a_poll_ends_at_its_time_or_at_once_on_a_wake_up() {
        let (w, other) = (Wakeup::new().unwrap(), Wakeup::new().unwrap());
        let until = crate::monotonic_ns() + 2_000_000;
        assert!(!w.poll_with(other.fd.as_raw_fd(), until));
        assert!(crate::monotonic_ns() >= until);
        other.notify();
        let later = crate::monotonic_ns() + 5_000_000_000;
        assert!(w.poll_with(other.fd.as_raw_fd(), later), "the other's wake-up ends it");
        w.notify();
        assert!(w.poll_with(Wakeup::new().unwrap().fd.as_raw_fd(), later), "its own ends it");
        // Its own was cleared; the other's is its owner's to drain.
        assert!(!w.poll_with(Wakeup::new().unwrap().fd.as_raw_fd(), crate::monotonic_ns()));
    }

    #[test]
    fn wait_any_says_which_is_ready() {
        let (a, b) = (Wakeup::new().unwrap(), Wakeup::new().unwrap());
        let fds = [a.fd.as_raw_fd(), b.fd.as_raw_fd()];
        assert_eq!(wait_any(&fds, Duration::from_millis(5)), 0);
        b.notify();
        assert_eq!(wait_any(&fds, Duration::from_secs(5)), 0b10);
    }
}
