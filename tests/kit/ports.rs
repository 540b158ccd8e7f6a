//! Ports for the tests' Zenoh endpoints, never fixed numbers: two suite runs at once (or
//! two tests of one run) never meet on one.

use std::fs::{File, OpenOptions};
use std::net::TcpListener;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU32, Ordering};

/// Below Linux's ephemeral range (32768-60999), so no outgoing connection holds one.
const FIRST: u32 = 20_000;
const COUNT: u32 = 12_000;

/// The reservations this test process holds until it exits.
static HELD: Mutex<Vec<File>> = Mutex::new(Vec::new());
static NEXT: AtomicU32 = AtomicU32::new(0);

/// A TCP port that no other test holds and nothing listens on: reserved for this test
/// process's life by a lock on a file of its own (released by the kernel however the
/// process ends), so a concurrent run skips it even before its station listens.
pub fn free_port() -> u16 {
    let dir = std::env::temp_dir().join("apdl-test-ports");
    std::fs::create_dir_all(&dir).unwrap();
    // Processes start at different places, so they seldom even try the same port.
    let start = std::process::id().wrapping_mul(7919) % COUNT;
    for _ in 0..COUNT {
        let port = FIRST + (start + NEXT.fetch_add(1, Ordering::Relaxed)) % COUNT;
        let Ok(lock) = OpenOptions::new().create(true).truncate(false).write(true).open(dir.join(port.to_string())) else {
            continue;
        };
        if lock.try_lock().is_err() || TcpListener::bind(("0.0.0.0", port as u16)).is_err() {
            continue;
        }
        HELD.lock().unwrap().push(lock);
        return port as u16;
    }
    panic!("no free port in {FIRST}..{}", FIRST + COUNT);
}

/// A loopback endpoint on a port of [`free_port`].
pub fn free_endpoint() -> String {
    format!("tcp/127.0.0.1:{}", free_port())
}
