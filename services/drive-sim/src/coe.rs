//! CANopen over EtherCAT (ETG.1000.6 §5.6): the mailbox header, and an SDO server over an
//! object dictionary (expedited and normal transfers, complete access refused).

use std::collections::BTreeMap;

/// Mailbox type of CoE.
const MAILBOX_COE: u8 = 3;
/// CoE services.
const SDO_REQUEST: u16 = 2;
const SDO_RESPONSE: u16 = 3;

/// SDO abort codes (CiA 301 §7.2.4.3.17).
pub mod abort {
    pub const TOGGLE: u32 = 0x0503_0000;
    pub const UNKNOWN_COMMAND: u32 = 0x0504_0001;
    pub const UNSUPPORTED_ACCESS: u32 = 0x0601_0000;
    pub const READ_ONLY: u32 = 0x0601_0002;
    pub const NO_OBJECT: u32 = 0x0602_0000;
    pub const LENGTH: u32 = 0x0607_0010;
    pub const NO_SUBINDEX: u32 = 0x0609_0011;
    pub const VALUE_RANGE: u32 = 0x0609_0030;
    pub const STATE: u32 = 0x0800_0022;
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Entry {
    pub value: Vec<u8>,
    pub writable: bool,
}

/// The device's rule for a download (state, range): an abort code if it refuses.
pub type Check<'a> = &'a dyn Fn(u16, u8, &[u8]) -> Result<(), u32>;

/// Objects by (index, subindex).
#[derive(Debug, Clone, Default)]
pub struct Dictionary {
    pub entries: BTreeMap<(u16, u8), Entry>,
}

impl Dictionary {
    pub fn ro(&mut self, index: u16, sub: u8, value: impl Into<Vec<u8>>) {
        self.entries.insert((index, sub), Entry { value: value.into(), writable: false });
    }

    pub fn rw(&mut self, index: u16, sub: u8, value: impl Into<Vec<u8>>) {
        self.entries.insert((index, sub), Entry { value: value.into(), writable: true });
    }

    pub fn get(&self, index: u16, sub: u8) -> Option<&[u8]> {
        self.entries.get(&(index, sub)).map(|e| e.value.as_slice())
    }

    pub fn u32(&self, index: u16, sub: u8) -> u32 {
        let v = self.get(index, sub).unwrap_or_default();
        let mut b = [0u8; 4];
        b[..v.len().min(4)].copy_from_slice(&v[..v.len().min(4)]);
        u32::from_le_bytes(b)
    }

    /// Sets a value the device itself changes (read-only ones too).
    pub fn set(&mut self, index: u16, sub: u8, value: &[u8]) {
        if let Some(e) = self.entries.get_mut(&(index, sub)) {
            e.value.clear();
            e.value.extend_from_slice(value);
        }
    }

    fn upload(&self, index: u16, sub: u8) -> Result<&[u8], u32> {
        match self.entries.get(&(index, sub)) {
            Some(e) => Ok(&e.value),
            None if self.entries.range((index, 0)..=(index, 255)).next().is_some() => Err(abort::NO_SUBINDEX),
            None => Err(abort::NO_OBJECT),
        }
    }

    /// A download the `check` accepts (the device's own rule: state, range).
    fn download(&mut self, index: u16, sub: u8, data: &[u8], check: Check) -> Result<(), u32> {
        let e = match self.entries.get(&(index, sub)) {
            Some(e) => e,
            None if self.entries.range((index, 0)..=(index, 255)).next().is_some() => return Err(abort::NO_SUBINDEX),
            None => return Err(abort::NO_OBJECT),
        };
        if !e.writable {
            return Err(abort::READ_ONLY);
        }
        if data.len() < e.value.len() {
            return Err(abort::LENGTH);
        }
        check(index, sub, &data[..e.value.len()])?;
        let n = e.value.len();
        self.set(index, sub, &data[..n]);
        Ok(())
    }
}

/// What a mailbox request did, for the device to act on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Done {
    Read(u16, u8),
    Wrote(u16, u8),
    Refused(u16, u8, u32),
    Ignored,
}

/// Answers one mailbox request (`mailbox`: the out mailbox's bytes); the reply's bytes,
/// if any.
pub fn serve(dict: &mut Dictionary, mailbox: &[u8], check: Check) -> (Option<Vec<u8>>, Done) {
    if mailbox.len() < 6 + 2 + 8 {
        return (None, Done::Ignored);
    }
    let len = usize::from(u16::from_le_bytes([mailbox[0], mailbox[1]]));
    let kind = mailbox[5] & 0x0f;
    let counter = mailbox[5] & 0x70;
    if kind != MAILBOX_COE || len < 10 || 6 + len > mailbox.len() {
        return (None, Done::Ignored);
    }
    let coe = u16::from_le_bytes([mailbox[6], mailbox[7]]);
    if coe >> 12 != SDO_REQUEST {
        return (None, Done::Ignored);
    }
    let sdo = &mailbox[8..6 + len];
    let (command, index, sub) = (sdo[0], u16::from_le_bytes([sdo[1], sdo[2]]), sdo[3]);
    let complete_access = command & 0x10 != 0;
    let mut body = Vec::with_capacity(16);
    let done = match command >> 5 {
        _ if complete_access => {
            push_abort(&mut body, index, sub, abort::UNSUPPORTED_ACCESS);
            Done::Refused(index, sub, abort::UNSUPPORTED_ACCESS)
        }
        // Initiate upload.
        2 => match dict.upload(index, sub) {
            Ok(v) if v.len() <= 4 => {
                let unused = (4 - v.len()) as u8;
                body.push(0x40 | 0x02 | 0x01 | (unused << 2));
                push_address(&mut body, index, sub);
                let mut d = [0u8; 4];
                d[..v.len()].copy_from_slice(v);
                body.extend_from_slice(&d);
                Done::Read(index, sub)
            }
            Ok(v) => {
                body.push(0x40 | 0x01);
                push_address(&mut body, index, sub);
                body.extend_from_slice(&(v.len() as u32).to_le_bytes());
                body.extend_from_slice(v);
                Done::Read(index, sub)
            }
            Err(code) => {
                push_abort(&mut body, index, sub, code);
                Done::Refused(index, sub, code)
            }
        },
        // Initiate download.
        1 => {
            let expedited = command & 0x02 != 0;
            let data: &[u8] = if expedited {
                let n = if command & 0x01 != 0 { 4 - usize::from((command >> 2) & 0x03) } else { 4 };
                &sdo[4..4 + n]
            } else {
                let size = u32::from_le_bytes(sdo[4..8].try_into().expect("4")) as usize;
                sdo.get(8..8 + size).unwrap_or_default()
            };
            match dict.download(index, sub, data, check) {
                Ok(()) => {
                    body.push(0x60);
                    push_address(&mut body, index, sub);
                    body.extend_from_slice(&[0; 4]);
                    Done::Wrote(index, sub)
                }
                Err(code) => {
                    push_abort(&mut body, index, sub, code);
                    Done::Refused(index, sub, code)
                }
            }
        }
        _ => {
            push_abort(&mut body, index, sub, abort::UNKNOWN_COMMAND);
            Done::Refused(index, sub, abort::UNKNOWN_COMMAND)
        }
    };
    let mut reply = Vec::with_capacity(8 + body.len());
    reply.extend_from_slice(&((2 + body.len()) as u16).to_le_bytes());
    reply.extend_from_slice(&[0, 0, 0]);
    reply.push(MAILBOX_COE | counter);
    reply.extend_from_slice(&(SDO_RESPONSE << 12).to_le_bytes());
    reply.extend(body);
    (Some(reply), done)
}

fn push_address(body: &mut Vec<u8>, index: u16, sub: u8) {
    body.extend_from_slice(&index.to_le_bytes());
    body.push(sub);
}

fn push_abort(body: &mut Vec<u8>, index: u16, sub: u8, code: u32) {
    body.push(0x80);
    push_address(body, index, sub);
    body.extend_from_slice(&code.to_le_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(sdo: &[u8]) -> Vec<u8> {
        let mut m = Vec::new();
        m.extend_from_slice(&((2 + sdo.len()) as u16).to_le_bytes());
        m.extend_from_slice(&[0, 0, 0, MAILBOX_COE | 0x10]);
        m.extend_from_slice(&(SDO_REQUEST << 12).to_le_bytes());
        m.extend_from_slice(sdo);
        m.resize(128, 0);
        m
    }

    fn accept(_: u16, _: u8, _: &[u8]) -> Result<(), u32> {
        Ok(())
    }

    #[test]
    fn expedited_and_normal_uploads_downloads_and_aborts() {
        let mut d = Dictionary::default();
        d.ro(0x1018, 1, 0x0000_0abcu32.to_le_bytes());
        d.ro(0x1008, 0, b"apdl drive".to_vec());
        d.rw(0x6060, 0, [0u8]);
        let (r, done) = serve(&mut d, &request(&[0x40, 0x18, 0x10, 1, 0, 0, 0, 0]), &accept);
        let r = r.unwrap();
        assert_eq!(done, Done::Read(0x1018, 1));
        assert_eq!(r[5], MAILBOX_COE | 0x10, "the counter is echoed");
        assert_eq!(&r[8..16], &[0x43, 0x18, 0x10, 1, 0xbc, 0x0a, 0, 0]);
        let (r, _) = serve(&mut d, &request(&[0x40, 0x08, 0x10, 0, 0, 0, 0, 0]), &accept);
        let r = r.unwrap();
        assert_eq!(r[8], 0x41);
        assert_eq!(&r[12..16], &10u32.to_le_bytes());
        assert_eq!(&r[16..26], b"apdl drive");
        // One byte, expedited: n = 3 unused.
        let (_, done) = serve(&mut d, &request(&[0x2f, 0x60, 0x60, 0, 10, 0, 0, 0]), &accept);
        assert_eq!(done, Done::Wrote(0x6060, 0));
        assert_eq!(d.get(0x6060, 0), Some(&[10u8][..]));
        let (r, done) = serve(&mut d, &request(&[0x2f, 0x18, 0x10, 1, 1, 0, 0, 0]), &accept);
        assert_eq!(done, Done::Refused(0x1018, 1, abort::READ_ONLY));
        assert_eq!(r.unwrap()[8], 0x80);
        let (_, done) = serve(&mut d, &request(&[0x40, 0x00, 0x20, 0, 0, 0, 0, 0]), &accept);
        assert_eq!(done, Done::Refused(0x2000, 0, abort::NO_OBJECT));
        let (_, done) = serve(&mut d, &request(&[0x40, 0x18, 0x10, 9, 0, 0, 0, 0]), &accept);
        assert_eq!(done, Done::Refused(0x1018, 9, abort::NO_SUBINDEX));
        let refuse = |_: u16, _: u8, _: &[u8]| Err(abort::VALUE_RANGE);
        let (_, done) = serve(&mut d, &request(&[0x2f, 0x60, 0x60, 0, 3, 0, 0, 0]), &refuse);
        assert_eq!(done, Done::Refused(0x6060, 0, abort::VALUE_RANGE));
        assert_eq!(d.get(0x6060, 0), Some(&[10u8][..]), "refused, unchanged");
    }
}
