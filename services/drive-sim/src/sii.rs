//! The SubDevice Information EEPROM (ETG.2010): the fixed header (identity, mailboxes,
//! protocols) and the categories a MainDevice configures the SubDevice from (strings,
//! general, FMMUs, sync managers, PDOs).

use crate::drive::Axis;
use crate::esc::Buffer;

/// Category types.
const STRINGS: u16 = 10;
const GENERAL: u16 = 30;
const FMMU: u16 = 40;
const SYNC_MANAGER: u16 = 41;
const TX_PDO: u16 = 50;
const RX_PDO: u16 = 51;
const END: u16 = 0xffff;
/// Mailbox protocols: CoE.
const PROTOCOL_COE: u16 = 0x0004;

/// The EEPROM's bytes for `axis`'s drive.
pub fn image(axis: &Axis, out: Buffer, inbox: Buffer, outputs_at: u16, inputs_at: u16) -> Vec<u8> {
    let id = axis.spec.identity;
    let mut w = [0u16; 0x40];
    // Words 0-7: the ESC's configuration (PDI control, sync impulse, alias) and checksum.
    w[0] = 0x0c05;
    w[1] = 0x0000;
    w[4] = axis.spec.alias;
    for (at, v) in [(0x08, id.vendor), (0x0a, id.product), (0x0c, id.revision), (0x0e, id.serial)] {
        w[at] = v as u16;
        w[at + 1] = (v >> 16) as u16;
    }
    // Bootstrap mailboxes as the standard ones (no bootstrap is offered).
    w[0x14] = out.start;
    w[0x15] = out.len;
    w[0x16] = inbox.start;
    w[0x17] = inbox.len;
    w[0x18] = out.start;
    w[0x19] = out.len;
    w[0x1a] = inbox.start;
    w[0x1b] = inbox.len;
    w[0x1c] = PROTOCOL_COE;
    // EEPROM size in KiBit - 1, and the layout's version.
    w[0x3e] = 1;
    w[0x3f] = 1;
    w[7] = checksum(&w[..7]);
    let mut bytes: Vec<u8> = w.iter().flat_map(|v| v.to_le_bytes()).collect();

    let name = axis.spec.name.as_bytes();
    let strings = [name, b"Drives", b"CiA 402 drive"];
    let mut cat = vec![strings.len() as u8];
    for s in strings {
        cat.push(s.len() as u8);
        cat.extend_from_slice(s);
    }
    category(&mut bytes, STRINGS, &cat);
    // General (string indices, 1-based): group 2, no image, order 1 (what a MainDevice
    // calls the device's name), name 3 (its description); CoE details (SDO, SDO info);
    // ports 0 and 1 MII.
    let mut general = vec![0u8; 32];
    general[0] = 2;
    general[2] = 1;
    general[3] = 3;
    general[5] = 0x01 | 0x02;
    general[14..16].copy_from_slice(&0x0011u16.to_le_bytes());
    category(&mut bytes, GENERAL, &general);
    // FMMU 0: outputs, 1: inputs, 2: mailbox status.
    category(&mut bytes, FMMU, &[0x01, 0x02, 0x03, 0xff]);
    let (out_len, in_len) = axis.process_data_len();
    let mut sms = Vec::new();
    for (start, len, control, enable, kind) in [
        (out.start, out.len, 0x26u8, 0x01u8, 1u8),
        (inbox.start, inbox.len, 0x22, 0x01, 2),
        (outputs_at, out_len, 0x64, 0x01, 3),
        (inputs_at, in_len, 0x20, 0x01, 4),
    ] {
        sms.extend_from_slice(&start.to_le_bytes());
        sms.extend_from_slice(&len.to_le_bytes());
        sms.extend_from_slice(&[control, 0, enable, kind]);
    }
    category(&mut bytes, SYNC_MANAGER, &sms);
    category(&mut bytes, RX_PDO, &pdo(0x1600, 2, &[(0x6040, 0, 16), (0x6071, 0, 16)]));
    category(&mut bytes, TX_PDO, &pdo(0x1a00, 3, &[(0x6041, 0, 16), (0x6064, 0, 32), (0x606c, 0, 32), (0x6077, 0, 16), (0x603f, 0, 16)]));
    bytes.extend_from_slice(&END.to_le_bytes());
    bytes.extend_from_slice(&[0xff; 2]);
    bytes
}

/// A PDO's entry in the SII: index, entries, sync manager, then each entry's
/// index, subindex, name, data type and bit length.
fn pdo(index: u16, sm: u8, entries: &[(u16, u8, u8)]) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(&index.to_le_bytes());
    b.push(entries.len() as u8);
    b.push(sm);
    b.extend_from_slice(&[0, 0]);
    b.extend_from_slice(&0u16.to_le_bytes());
    for &(i, s, bits) in entries {
        b.extend_from_slice(&i.to_le_bytes());
        b.push(s);
        b.push(0);
        b.push(if bits == 32 { 0x04 } else { 0x03 });
        b.push(bits);
        b.extend_from_slice(&0u16.to_le_bytes());
    }
    b
}

fn category(bytes: &mut Vec<u8>, kind: u16, data: &[u8]) {
    let mut data = data.to_vec();
    if data.len() % 2 == 1 {
        data.push(0);
    }
    bytes.extend_from_slice(&kind.to_le_bytes());
    bytes.extend_from_slice(&((data.len() / 2) as u16).to_le_bytes());
    bytes.extend(data);
}

/// CRC-8 (polynomial 0x07, initial 0xff) over words 0-6, as ETG.2010 §2.1 asks.
fn checksum(words: &[u16]) -> u16 {
    let mut crc: u8 = 0xff;
    for b in words.iter().flat_map(|w| w.to_le_bytes()) {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 { (crc << 1) ^ 0x07 } else { crc << 1 };
        }
    }
    u16::from(crc)
}
