//! EtherCAT frames (ETG.1000.4 §5): an Ethernet frame of EtherType 0x88A4 whose payload is
//! a 2-byte header and a chain of datagrams, each read or written in place as the frame
//! passes the SubDevices, and returned.

use thiserror::Error;

pub const ETHERTYPE: u16 = 0x88A4;
const ETHERNET_HEADER: usize = 14;
const DATAGRAM_HEADER: usize = 10;
/// EtherCAT header type 1: datagrams.
const TYPE_DATAGRAMS: u16 = 1;

/// A datagram's command (ETG.1000.4 Table 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    Nop,
    /// Auto-increment (position) addressing.
    Aprd,
    Apwr,
    Aprw,
    /// Configured station address.
    Fprd,
    Fpwr,
    Fprw,
    Brd,
    Bwr,
    Brw,
    /// Logical addressing, through the FMMUs.
    Lrd,
    Lwr,
    Lrw,
    /// Read at one SubDevice, written to all others (distributed clocks).
    Armw,
    Frmw,
}

/// What a command does to memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    Read,
    Write,
    ReadWrite,
}

impl Command {
    pub fn from_u8(c: u8) -> Option<Self> {
        use Command::*;
        Some(match c {
            0 => Nop,
            1 => Aprd,
            2 => Apwr,
            3 => Aprw,
            4 => Fprd,
            5 => Fpwr,
            6 => Fprw,
            7 => Brd,
            8 => Bwr,
            9 => Brw,
            10 => Lrd,
            11 => Lwr,
            12 => Lrw,
            13 => Armw,
            14 => Frmw,
            _ => return None,
        })
    }

    pub fn access(self) -> Access {
        use Command::*;
        match self {
            Nop | Aprd | Fprd | Brd | Lrd => Access::Read,
            Apwr | Fpwr | Bwr | Lwr => Access::Write,
            Aprw | Fprw | Brw | Lrw | Armw | Frmw => Access::ReadWrite,
        }
    }
}

#[derive(Debug, Error, PartialEq, Eq)]
pub enum FrameError {
    #[error("not an EtherCAT frame (EtherType {0:#06x})")]
    NotEtherCat(u16),
    #[error("frame too short ({0} bytes)")]
    Short(usize),
    #[error("EtherCAT header type {0} is not datagrams")]
    Type(u16),
    #[error("datagram {0} runs past the frame's end")]
    Truncated(usize),
}

/// One datagram, borrowed from its frame: its command, its 32-bit address (ADP and ADO, or
/// the logical address), its data and its working counter, each changed in place.
#[derive(Debug)]
pub struct Datagram<'a> {
    pub command: u8,
    pub address: &'a mut [u8; 4],
    pub data: &'a mut [u8],
    pub wkc: u16,
}

/// Calls `each` on every datagram of `frame`, in order, writing back the working counters.
/// The frame is returned by its sender's rule: the first SubDevice sets the locally
/// administered bit of the source MAC.
pub fn process(frame: &mut [u8], mut each: impl FnMut(&mut Datagram)) -> Result<(), FrameError> {
    if frame.len() < ETHERNET_HEADER + 2 {
        return Err(FrameError::Short(frame.len()));
    }
    let ethertype = u16::from_be_bytes([frame[12], frame[13]]);
    if ethertype != ETHERTYPE {
        return Err(FrameError::NotEtherCat(ethertype));
    }
    let header = u16::from_le_bytes([frame[14], frame[15]]);
    if header >> 12 != TYPE_DATAGRAMS {
        return Err(FrameError::Type(header >> 12));
    }
    let end = (ETHERNET_HEADER + 2 + usize::from(header & 0x07ff)).min(frame.len());
    let mut at = ETHERNET_HEADER + 2;
    let mut n = 0;
    loop {
        if at + DATAGRAM_HEADER + 2 > end {
            return Err(FrameError::Truncated(n));
        }
        let flags = u16::from_le_bytes([frame[at + 6], frame[at + 7]]);
        let len = usize::from(flags & 0x07ff);
        let more = flags & 0x8000 != 0;
        if at + DATAGRAM_HEADER + len + 2 > end {
            return Err(FrameError::Truncated(n));
        }
        let (head, rest) = frame[at..].split_at_mut(DATAGRAM_HEADER);
        let (data, tail) = rest.split_at_mut(len);
        let wkc = u16::from_le_bytes([tail[0], tail[1]]);
        let command = head[0];
        let address: &mut [u8; 4] = (&mut head[2..6]).try_into().expect("4 bytes");
        let mut d = Datagram { command, address, data, wkc };
        each(&mut d);
        tail[..2].copy_from_slice(&d.wkc.to_le_bytes());
        at += DATAGRAM_HEADER + len + 2;
        n += 1;
        if !more {
            break;
        }
    }
    frame[6] |= 0x02;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(datagrams: &[(u8, u32, &[u8])]) -> Vec<u8> {
        let mut body = Vec::new();
        for (i, (cmd, addr, data)) in datagrams.iter().enumerate() {
            body.push(*cmd);
            body.push(i as u8);
            body.extend_from_slice(&addr.to_le_bytes());
            let more = if i + 1 < datagrams.len() { 0x8000 } else { 0 };
            body.extend_from_slice(&(data.len() as u16 | more).to_le_bytes());
            body.extend_from_slice(&[0, 0]);
            body.extend_from_slice(data);
            body.extend_from_slice(&[0, 0]);
        }
        let mut f = vec![0xff; 6];
        f.extend_from_slice(&[0x10; 6]);
        f.extend_from_slice(&ETHERTYPE.to_be_bytes());
        f.extend_from_slice(&(body.len() as u16 | 0x1000).to_le_bytes());
        f.extend(body);
        f
    }

    #[test]
    fn every_datagram_is_visited_and_its_counter_written_back() {
        let mut f = frame(&[(7, 0x0130_0000, &[0, 0]), (12, 0x1234, &[1, 2, 3])]);
        let mut seen = Vec::new();
        process(&mut f, |d| {
            seen.push((d.command, d.data.len()));
            d.data[0] = 9;
            d.wkc += 2;
        })
        .unwrap();
        assert_eq!(seen, [(7, 2), (12, 3)]);
        assert_eq!(f[6], 0x12, "the source MAC's locally administered bit");
        // First datagram: header 10, data 2, then its counter.
        assert_eq!(&f[16 + 10..16 + 14], &[9, 0, 2, 0]);
    }

    #[test]
    fn a_truncated_or_foreign_frame_is_refused() {
        let mut f = frame(&[(1, 0, &[0; 8])]);
        f.truncate(f.len() - 4);
        assert_eq!(process(&mut f, |_| {}), Err(FrameError::Truncated(0)));
        let mut ip = frame(&[(1, 0, &[0])]);
        ip[12] = 0x08;
        ip[13] = 0x00;
        assert_eq!(process(&mut ip, |_| {}), Err(FrameError::NotEtherCat(0x0800)));
        assert_eq!(process(&mut [0u8; 10], |_| {}), Err(FrameError::Short(10)));
    }
}
