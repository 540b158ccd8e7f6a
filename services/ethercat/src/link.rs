//! The MainDevice's side of the wire: a raw socket for EtherCAT's EtherType on one
//! interface, and the TX/RX task that moves ethercrab's frames over it. ethercrab's own
//! task (`ethercrab::std::tx_rx_task`) ends for good on the first frame it cannot decode
//! (a late reply after a PDU timeout is one): this one counts such frames and goes on.

use std::io;
use std::os::fd::{AsFd, AsRawFd, BorrowedFd, RawFd};
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::task::{Context, Poll};

use async_io::Async;
use ethercrab::{PduRx, PduTx};
use futures_lite::{AsyncRead, AsyncWrite};
use std::io::{Read as _, Write as _};

const ETHERTYPE: u16 = 0x88a4;

/// Counters of the link, read by the driver for telemetry and the summary.
#[derive(Debug, Default)]
pub struct LinkCounters {
    pub sent: AtomicU64,
    pub received: AtomicU64,
    /// Frames ethercrab could not match or decode (late, duplicated, corrupt): skipped.
    pub bad_frames: AtomicU64,
    pub send_errors: AtomicU64,
}

/// An AF_PACKET socket bound to one interface, for EtherCAT frames only.
#[derive(Debug)]
pub struct RawSocket {
    fd: RawFd,
}

// The one place this crate speaks to the kernel directly: socket(2), bind(2), read(2),
// write(2) and close(2) on a descriptor this type owns.
#[allow(unsafe_code)]
impl RawSocket {
    pub fn open(interface: &str) -> io::Result<Self> {
        let index = interface_index(interface)?;
        let protocol = ETHERTYPE.to_be() as i32;
        // SAFETY: plain syscalls; the descriptor is owned by the value returned.
        let fd = unsafe { libc::socket(libc::AF_PACKET, libc::SOCK_RAW | libc::SOCK_NONBLOCK | libc::SOCK_CLOEXEC, protocol) };
        if fd < 0 {
            return Err(io::Error::last_os_error());
        }
        let socket = Self { fd };
        let address = libc::sockaddr_ll {
            sll_family: libc::AF_PACKET as u16,
            sll_protocol: ETHERTYPE.to_be(),
            sll_ifindex: index as i32,
            sll_hatype: 0,
            sll_pkttype: 0,
            sll_halen: 0,
            sll_addr: [0; 8],
        };
        // SAFETY: `address` is a valid sockaddr_ll of the size given.
        let bound = unsafe { libc::bind(fd, (&raw const address).cast(), std::mem::size_of::<libc::sockaddr_ll>() as libc::socklen_t) };
        if bound < 0 {
            return Err(io::Error::last_os_error());
        }
        Ok(socket)
    }
}

// Through a shared reference too, as a TcpStream reads and writes: the descriptor is the
// kernel's to serialise.
#[allow(unsafe_code)]
impl io::Read for &RawSocket {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        // SAFETY: `buf` is valid for `buf.len()` bytes.
        let n = unsafe { libc::read(self.fd, buf.as_mut_ptr().cast(), buf.len()) };
        if n < 0 { Err(io::Error::last_os_error()) } else { Ok(n as usize) }
    }
}

#[allow(unsafe_code)]
impl io::Write for &RawSocket {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        // SAFETY: `buf` is valid for `buf.len()` bytes.
        let n = unsafe { libc::write(self.fd, buf.as_ptr().cast(), buf.len()) };
        if n < 0 { Err(io::Error::last_os_error()) } else { Ok(n as usize) }
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl io::Read for RawSocket {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        (&*self).read(buf)
    }
}

impl io::Write for RawSocket {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        (&*self).write(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

#[allow(unsafe_code)]
impl RawSocket {
    /// Waits until a frame can be read, or `timeout` has passed (ppoll(2): to the ns).
    pub fn wait_readable(&self, timeout: std::time::Duration) {
        let mut fd = libc::pollfd { fd: self.fd, events: libc::POLLIN, revents: 0 };
        let t = libc::timespec { tv_sec: timeout.as_secs() as libc::time_t, tv_nsec: libc::c_long::from(timeout.subsec_nanos() as i32) };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask.
        unsafe { libc::ppoll(&raw mut fd, 1, &raw const t, std::ptr::null()) };
    }
}

impl AsRawFd for RawSocket {
    fn as_raw_fd(&self) -> RawFd {
        self.fd
    }
}

#[allow(unsafe_code)]
impl AsFd for RawSocket {
    fn as_fd(&self) -> BorrowedFd<'_> {
        // SAFETY: the descriptor lives as long as `self`.
        unsafe { BorrowedFd::borrow_raw(self.fd) }
    }
}

// SAFETY: reading and writing never close or replace the descriptor.
#[allow(unsafe_code)]
unsafe impl async_io::IoSafe for RawSocket {}

#[allow(unsafe_code)]
impl Drop for RawSocket {
    fn drop(&mut self) {
        // SAFETY: the descriptor is this value's own and closed once.
        unsafe { libc::close(self.fd) };
    }
}

/// The interface's index, or why there is none.
pub fn interface_index(interface: &str) -> io::Result<u32> {
    let name = std::ffi::CString::new(interface).map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "an interface name has no NUL"))?;
    #[allow(unsafe_code)]
    // SAFETY: `name` is a valid C string.
    let index = unsafe { libc::if_nametoindex(name.as_ptr()) };
    if index == 0 {
        return Err(io::Error::new(io::ErrorKind::NotFound, format!("no network interface `{interface}`")));
    }
    Ok(index)
}

/// Moves frames between ethercrab and the socket until ethercrab asks it to end. One
/// buffer, reused: nothing is allocated per frame.
pub struct TxRx<'sto> {
    socket: Async<RawSocket>,
    tx: PduTx<'sto>,
    rx: PduRx<'sto>,
    buf: Vec<u8>,
    counters: Arc<LinkCounters>,
}

impl std::fmt::Debug for TxRx<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TxRx").field("counters", &self.counters).finish_non_exhaustive()
    }
}

impl<'sto> TxRx<'sto> {
    pub fn new(interface: &str, tx: PduTx<'sto>, rx: PduRx<'sto>, counters: Arc<LinkCounters>) -> io::Result<Self> {
        Ok(Self { socket: Async::new(RawSocket::open(interface)?)?, tx, rx, buf: vec![0; 1518], counters })
    }
}

impl TxRx<'_> {
    // The cyclic exchange's turns, without async-io's reactor (it allocates as it goes: its
    // timer map, its list of wakers), never blocking.

    /// Sends what ethercrab queued; false if a send failed (the frame is queued again).
    pub fn send(&mut self) -> bool {
        let socket = self.socket.get_ref();
        while let Some(frame) = self.tx.next_sendable_frame() {
            let sent = frame.send_blocking(|data| match (&mut &*socket).write(data) {
                Ok(n) if n == data.len() => Ok(n),
                Ok(n) => Err(ethercrab::error::Error::PartialSend { len: data.len(), sent: n }),
                Err(_) => Err(ethercrab::error::Error::SendFrame),
            });
            if sent.is_ok() {
                self.counters.sent.fetch_add(1, Ordering::Relaxed);
            } else {
                // Queued again by ethercrab: tried again shortly, until the deadline.
                self.counters.send_errors.fetch_add(1, Ordering::Relaxed);
                return false;
            }
        }
        true
    }

    /// Takes every frame that has come back.
    pub fn receive(&mut self) {
        let socket = self.socket.get_ref();
        loop {
            match (&mut &*socket).read(&mut self.buf) {
                Ok(n) => match self.rx.receive_frame(&self.buf[..n]) {
                    Ok(ethercrab::ReceiveAction::Processed) => {
                        self.counters.received.fetch_add(1, Ordering::Relaxed);
                    }
                    Ok(ethercrab::ReceiveAction::Ignored) => {}
                    Err(_) => {
                        self.counters.bad_frames.fetch_add(1, Ordering::Relaxed);
                    }
                },
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return,
                Err(_) => {
                    self.counters.bad_frames.fetch_add(1, Ordering::Relaxed);
                    return;
                }
            }
        }
    }

    /// Waits for a frame to read, at most `timeout`.
    pub fn wait_readable(&self, timeout: std::time::Duration) {
        self.socket.get_ref().wait_readable(timeout);
    }
}

impl Future for TxRx<'_> {
    type Output = ();

    fn poll(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<()> {
        let this = self.get_mut();
        this.tx.replace_waker(cx.waker());
        if this.tx.should_exit() {
            return Poll::Ready(());
        }
        while let Some(frame) = this.tx.next_sendable_frame() {
            let socket = &mut this.socket;
            let sent = frame.send_blocking(|data| match Pin::new(&mut *socket).poll_write(cx, data) {
                Poll::Ready(Ok(n)) if n == data.len() => Ok(n),
                Poll::Ready(Ok(n)) => Err(ethercrab::error::Error::PartialSend { len: data.len(), sent: n }),
                Poll::Ready(Err(_)) => Err(ethercrab::error::Error::SendFrame),
                Poll::Pending => Ok(0),
            });
            if sent.is_ok() {
                this.counters.sent.fetch_add(1, Ordering::Relaxed);
            } else {
                // ethercrab queues the frame again: trying it at once would spin (a link
                // that is down fails every send). The socket's writability or the frame's
                // own timeout wakes this again; a frame that never goes out times out in
                // ethercrab, as a lost one would.
                this.counters.send_errors.fetch_add(1, Ordering::Relaxed);
                break;
            }
        }
        loop {
            match Pin::new(&mut this.socket).poll_read(cx, &mut this.buf) {
                Poll::Ready(Ok(n)) => match this.rx.receive_frame(&this.buf[..n]) {
                    Ok(ethercrab::ReceiveAction::Processed) => {
                        this.counters.received.fetch_add(1, Ordering::Relaxed);
                    }
                    Ok(ethercrab::ReceiveAction::Ignored) => {}
                    Err(_) => {
                        this.counters.bad_frames.fetch_add(1, Ordering::Relaxed);
                    }
                },
                // The link is down (ENETDOWN, say): the next frame to send wakes this again.
                Poll::Ready(Err(_)) => {
                    this.counters.bad_frames.fetch_add(1, Ordering::Relaxed);
                    return Poll::Pending;
                }
                Poll::Pending => return Poll::Pending,
            }
        }
    }
}
