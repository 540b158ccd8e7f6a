//! systemd's readiness and watchdog protocol (`sd_notify(3)`): `READY=1` once a service is
//! set up, `WATCHDOG=1` at half the unit's `WatchdogSec=` from the loop it vouches for, so
//! a loop that hangs is killed and restarted. Outside systemd (no `NOTIFY_SOCKET`) it does
//! nothing. Hand-written rather than the `sd-notify` crate: that opens a socket per
//! message, and a hard loop must not allocate; this one is opened once, non-blocking.

use std::os::linux::net::SocketAddrExt;
use std::os::unix::net::{SocketAddr, UnixDatagram};

/// The service manager's socket, if there is one.
#[derive(Debug)]
pub struct Notifier {
    socket: UnixDatagram,
    /// Watchdog pings this often, ns (half of `WATCHDOG_USEC`); none without a watchdog.
    ping_every_ns: Option<u64>,
    next_ping_ns: u64,
}

impl Notifier {
    /// From `NOTIFY_SOCKET` (a path, or `@name` in the abstract namespace) and
    /// `WATCHDOG_USEC` / `WATCHDOG_PID`, as systemd sets them.
    pub fn from_env() -> Option<Self> {
        let path = std::env::var_os("NOTIFY_SOCKET")?;
        let path = path.to_str()?;
        let address = match path.strip_prefix('@') {
            Some(name) => SocketAddr::from_abstract_name(name.as_bytes()).ok()?,
            None => SocketAddr::from_pathname(path).ok()?,
        };
        let socket = UnixDatagram::unbound().ok()?;
        socket.connect_addr(&address).ok()?;
        socket.set_nonblocking(true).ok()?;
        let for_us = std::env::var("WATCHDOG_PID").ok().and_then(|p| p.parse::<u32>().ok()).is_none_or(|p| p == std::process::id());
        let usec = std::env::var("WATCHDOG_USEC").ok().and_then(|u| u.parse::<u64>().ok()).filter(|&u| u > 0 && for_us);
        Some(Self { socket, ping_every_ns: usec.map(|u| u * 1000 / 2), next_ping_ns: 0 })
    }

    /// The service is set up.
    pub fn ready(&self) {
        let _ = self.socket.send(b"READY=1");
    }

    /// The service is stopping.
    pub fn stopping(&self) {
        let _ = self.socket.send(b"STOPPING=1");
    }

    /// From the loop, each round: pings the watchdog when one is due. Never blocks (a full
    /// socket drops the ping), never allocates.
    #[inline]
    pub fn alive(&mut self, now_ns: u64) {
        if let Some(every) = self.ping_every_ns
            && now_ns >= self.next_ping_ns
        {
            let _ = self.socket.send(b"WATCHDOG=1");
            self.next_ping_ns = now_ns + every;
        }
    }
}

/// [`Notifier::alive`] on an optional notifier.
#[inline]
pub fn alive(n: &mut Option<Notifier>, now_ns: u64) {
    if let Some(n) = n {
        n.alive(now_ns);
    }
}
