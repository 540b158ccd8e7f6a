//! Where the sentences come from: a UDP port (AIS-catcher, rtl_ais and shore gateways send
//! there, 10110 by convention), a TCP server the node connects to (reconnecting with
//! back-off), or a file replayed as fast as it reads or paced by its tag-block times.

use std::io::Read;
use std::net::{SocketAddr, TcpStream, ToSocketAddrs, UdpSocket};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use crate::nmea::MAX_LINE;

#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    Udp(SocketAddr),
    Tcp(String),
    File { path: PathBuf, paced: bool },
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Udp(a) => write!(f, "udp {a}"),
            Self::Tcp(a) => write!(f, "tcp {a}"),
            Self::File { path, paced } => write!(f, "{} ({})", path.display(), if *paced { "paced" } else { "as fast as it reads" }),
        }
    }
}

/// Bytes in, lines out; a line longer than [`MAX_LINE`] is cut off and its rest dropped,
/// so no sender can make the node hold more than that.
#[derive(Debug, Default)]
pub struct Lines {
    line: Vec<u8>,
    overlong: bool,
}

impl Lines {
    pub fn push(&mut self, bytes: &[u8], mut each: impl FnMut(&str)) {
        for &b in bytes {
            if b == b'\n' || b == b'\r' {
                if !self.line.is_empty() && !self.overlong {
                    each(&String::from_utf8_lossy(&self.line));
                }
                self.line.clear();
                self.overlong = false;
            } else if self.line.len() < MAX_LINE {
                self.line.push(b);
            } else {
                // Passed on as one line over the limit, which the framer refuses and counts.
                if !self.overlong {
                    self.line.push(b);
                    each(&String::from_utf8_lossy(&self.line));
                }
                self.overlong = true;
            }
        }
    }

    /// The last line of a stream that ended without a newline.
    pub fn finish(&mut self, each: impl FnMut(&str)) {
        self.push(b"\n", each);
    }
}

/// What a source says besides its lines.
#[derive(Debug, Clone, PartialEq)]
pub enum Event<'a> {
    Line(&'a str),
    /// Connected to a TCP feed, or lost it (with why).
    Connected(String),
    Lost(String),
    /// Listening (UDP) or reading (a file): lines may come from now on.
    Ready,
    /// A file's end.
    Ended,
}

/// How long a read waits before the caller checks whether it should stop.
const POLL: Duration = Duration::from_millis(200);
/// Reconnection back-off of a TCP feed.
const BACKOFF_FIRST: Duration = Duration::from_millis(500);
const BACKOFF_MAX: Duration = Duration::from_secs(30);

/// Reads `source` until `stop()` says so (or a file ends), passing each event on.
pub fn read(source: &Source, stop: impl Fn() -> bool, mut on: impl FnMut(Event<'_>)) -> std::io::Result<()> {
    let mut lines = Lines::default();
    let mut buf = vec![0u8; 65_536];
    match source {
        Source::Udp(addr) => {
            let socket = UdpSocket::bind(addr)?;
            socket.set_read_timeout(Some(POLL))?;
            on(Event::Ready);
            while !stop() {
                match socket.recv(&mut buf) {
                    Ok(n) => {
                        lines.push(&buf[..n], |l| on(Event::Line(l)));
                        // A datagram is whole: its last line needs no newline.
                        lines.finish(|l| on(Event::Line(l)));
                    }
                    Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted) => {}
                    Err(e) => return Err(e),
                }
            }
        }
        Source::Tcp(address) => {
            let mut backoff = BACKOFF_FIRST;
            while !stop() {
                let stream = address.to_socket_addrs().and_then(|mut a| {
                    let a = a.next().ok_or_else(|| std::io::Error::new(std::io::ErrorKind::NotFound, "no address"))?;
                    TcpStream::connect_timeout(&a, Duration::from_secs(2))
                });
                let mut stream = match stream {
                    Ok(s) => s,
                    Err(e) => {
                        on(Event::Lost(format!("{address}: {e}; retrying in {backoff:?}")));
                        let until = Instant::now() + backoff;
                        while Instant::now() < until && !stop() {
                            std::thread::sleep(Duration::from_millis(50));
                        }
                        backoff = (backoff * 2).min(BACKOFF_MAX);
                        continue;
                    }
                };
                stream.set_read_timeout(Some(POLL))?;
                on(Event::Connected(address.clone()));
                backoff = BACKOFF_FIRST;
                lines = Lines::default();
                while !stop() {
                    match stream.read(&mut buf) {
                        Ok(0) => {
                            on(Event::Lost(format!("{address}: the feed closed the connection")));
                            break;
                        }
                        Ok(n) => lines.push(&buf[..n], |l| on(Event::Line(l))),
                        Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted) => {}
                        Err(e) => {
                            on(Event::Lost(format!("{address}: {e}")));
                            break;
                        }
                    }
                }
            }
        }
        Source::File { path, paced } => {
            let text = std::fs::read(path)?;
            on(Event::Ready);
            let mut pace = Pace::default();
            for raw in text.split(|&b| b == b'\n') {
                if stop() {
                    break;
                }
                let mut one = Vec::new();
                lines.push(raw, |l| one.push(l.to_owned()));
                lines.finish(|l| one.push(l.to_owned()));
                for l in &one {
                    if *paced {
                        pace.wait(l, &stop);
                    }
                    on(Event::Line(l));
                }
            }
            on(Event::Ended);
        }
    }
    Ok(())
}

/// Replays a file in its own time: a line with a tag-block time waits until as long after
/// the first such line as its time says.
#[derive(Debug, Default)]
struct Pace {
    first: Option<(f64, Instant)>,
}

impl Pace {
    fn wait(&mut self, line: &str, stop: &impl Fn() -> bool) {
        let Some(t) = tag_time(line) else { return };
        let (t0, at) = *self.first.get_or_insert((t, Instant::now()));
        let due = at + Duration::from_secs_f64((t - t0).clamp(0.0, 86_400.0));
        while Instant::now() < due && !stop() {
            std::thread::sleep((due - Instant::now()).min(POLL));
        }
    }
}

/// The `c:` time of a line's tag block, unchecked (pacing only; the decoder checks it).
fn tag_time(line: &str) -> Option<f64> {
    let tag = line.strip_prefix('\\')?.split('\\').next()?;
    let body = tag.split('*').next()?;
    body.split(',').find_map(|f| f.strip_prefix("c:")?.parse::<f64>().ok()).map(|v| if v > 1e11 { v / 1000.0 } else { v })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_split_on_any_line_end_and_overlong_ones_are_cut() {
        let mut l = Lines::default();
        let mut out = Vec::new();
        l.push(b"a\r\nb\nc", |s| out.push(s.to_owned()));
        l.push(b"d\n", |s| out.push(s.to_owned()));
        assert_eq!(out, ["a", "b", "cd"]);
        out.clear();
        l.push(&vec![b'x'; 10_000], |s| out.push(s.to_owned()));
        l.push(b"\nok\n", |s| out.push(s.to_owned()));
        assert_eq!(out.len(), 2);
        assert_eq!(out[0].len(), MAX_LINE + 1);
        assert_eq!(out[1], "ok");
    }

    /// A TCP feed that closes after each line: every line arrives, and the reader
    /// reconnects each time, until told to stop.
    #[test]
    fn a_tcp_feed_is_read_across_reconnections() {
        use std::io::Write;
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let address = listener.local_addr().unwrap().to_string();
        let server = std::thread::spawn(move || {
            for i in 0..3 {
                let (mut s, _) = listener.accept().unwrap();
                s.write_all(format!("line {i}\r\n").as_bytes()).unwrap();
            }
        });
        let stop = std::sync::atomic::AtomicBool::new(false);
        let (mut lines, mut connects) = (Vec::new(), 0);
        read(&Source::Tcp(address), || stop.load(std::sync::atomic::Ordering::Relaxed), |e| match e {
            Event::Line(l) => {
                lines.push(l.to_owned());
                if lines.len() == 3 {
                    stop.store(true, std::sync::atomic::Ordering::Relaxed);
                }
            }
            Event::Connected(_) => connects += 1,
            _ => {}
        })
        .unwrap();
        server.join().unwrap();
        assert_eq!(lines, ["line 0", "line 1", "line 2"]);
        assert_eq!(connects, 3);
    }

    #[test]
    fn the_pace_comes_from_the_tag_block() {
        assert_eq!(tag_time("\\s:r,c:1700000001*00\\!AIVDM"), Some(1_700_000_001.0));
        assert_eq!(tag_time("\\c:1700000001500*00\\!AIVDM"), Some(1_700_000_001.5));
        assert_eq!(tag_time("!AIVDM"), None);
    }
}
