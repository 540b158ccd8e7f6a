//! One SubDevice's EtherCAT SubDevice Controller (ETG.1000.4 §6, as an ET1100 lays out its
//! registers): memory, station address, the AL state machine, the SII EEPROM, sync
//! managers (two mailboxes, two process data buffers), FMMUs and the process data
//! watchdog. What runs behind it (CoE, the drive) is the application's.

use crate::frame::Access;

/// Registers (0x0000-0x0fff) and process memory (0x1000-).
pub const MEMORY: usize = 0x2000;

pub mod reg {
    pub const TYPE: u16 = 0x0000;
    pub const FMMU_COUNT: u16 = 0x0004;
    pub const SM_COUNT: u16 = 0x0005;
    pub const RAM_KIB: u16 = 0x0006;
    pub const PORTS: u16 = 0x0007;
    pub const FEATURES: u16 = 0x0008;
    pub const STATION_ADDRESS: u16 = 0x0010;
    pub const STATION_ALIAS: u16 = 0x0012;
    pub const DL_STATUS: u16 = 0x0110;
    pub const AL_CONTROL: u16 = 0x0120;
    pub const AL_STATUS: u16 = 0x0130;
    pub const AL_STATUS_CODE: u16 = 0x0134;
    pub const PDI_CONTROL: u16 = 0x0140;
    pub const WATCHDOG_DIVIDER: u16 = 0x0400;
    pub const WATCHDOG_PD: u16 = 0x0420;
    pub const WATCHDOG_STATUS: u16 = 0x0440;
    pub const SII_CONFIG: u16 = 0x0500;
    pub const SII_CONTROL: u16 = 0x0502;
    pub const SII_ADDRESS: u16 = 0x0504;
    pub const SII_DATA: u16 = 0x0508;
    pub const FMMU: u16 = 0x0600;
    pub const SM: u16 = 0x0800;
    pub const DC_RECEIVE_TIMES: u16 = 0x0900;
}

/// AL states (ETG.1000.6 §6.4.1).
pub mod al {
    pub const INIT: u8 = 1;
    pub const PRE_OP: u8 = 2;
    pub const BOOT: u8 = 3;
    pub const SAFE_OP: u8 = 4;
    pub const OP: u8 = 8;
    pub const ERROR: u16 = 0x10;
    /// AL status codes (ETG.1000.6 Table 11).
    pub const INVALID_STATE_CHANGE: u16 = 0x0011;
    pub const UNKNOWN_STATE: u16 = 0x0012;
    pub const BOOTSTRAP_NOT_SUPPORTED: u16 = 0x0013;
    pub const INVALID_MAILBOX_CONFIG: u16 = 0x0016;
    pub const WATCHDOG: u16 = 0x001B;
    pub const INVALID_OUTPUT_CONFIG: u16 = 0x001D;
    pub const INVALID_INPUT_CONFIG: u16 = 0x001E;
}

/// Sync manager status bit: the mailbox holds a message.
const SM_MAILBOX_FULL: u8 = 0x08;
const SM_ENABLE: u8 = 0x01;
const SII_READ: u16 = 0x0100;
/// Read-only in the control/status word: 8-byte reads, and the EEPROM's address size.
const SII_READ_8: u16 = 0x0040;

/// Where the SII puts the buffers (its sync manager category says so too).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Buffer {
    pub start: u16,
    pub len: u16,
}

#[derive(Debug)]
pub struct Esc {
    mem: Vec<u8>,
    sii: Vec<u8>,
    /// The sync managers' status bytes are the ESC's, whatever the MainDevice writes there.
    sm_status: [u8; 4],
    mailbox_out: Buffer,
    mailbox_in: Buffer,
    /// A request the MainDevice completed in the out mailbox, for the application.
    request: Option<Vec<u8>>,
    /// Process data lengths the application's PDO mapping asks for (outputs, inputs).
    pub process_data: (u16, u16),
    outputs_written: bool,
}

impl Esc {
    /// `sii` as the EEPROM's bytes; the mailboxes where it says they are.
    pub fn new(sii: Vec<u8>, mailbox_out: Buffer, mailbox_in: Buffer) -> Self {
        let mut mem = vec![0; MEMORY];
        mem[reg::TYPE as usize] = 0x11; // ET1100's layout
        mem[reg::FMMU_COUNT as usize] = 8;
        mem[reg::SM_COUNT as usize] = 8;
        mem[reg::RAM_KIB as usize] = (MEMORY / 1024) as u8;
        // Ports 0 and 1 are MII; 2 and 3 not implemented.
        mem[reg::PORTS as usize] = 0x0f;
        // No distributed clocks (bit 2 clear), FMMU bytewise.
        put16(&mut mem, reg::FEATURES, 0x0000);
        put16(&mut mem, reg::AL_STATUS, u16::from(al::INIT));
        // The station alias, loaded from EEPROM word 4 at power-up as an ESC does.
        put16(&mut mem, reg::STATION_ALIAS, get16(&sii, 8));
        put16(&mut mem, reg::WATCHDOG_DIVIDER, 2498);
        put16(&mut mem, reg::WATCHDOG_PD, 1000);
        put16(&mut mem, reg::SII_CONTROL, SII_READ_8);
        mem[reg::PDI_CONTROL as usize] = 0x05;
        let mut esc = Self { mem, sii, sm_status: [0; 4], mailbox_out, mailbox_in, request: None, process_data: (0, 0), outputs_written: false };
        esc.set_ports(true, false);
        esc
    }

    /// DL status (0x0110): which ports have a link and communication. Port 0 faces the
    /// MainDevice; port 1 the next SubDevice, open on the last one.
    pub fn set_ports(&mut self, link0: bool, link1: bool) {
        let mut dl = 0u16;
        if link0 {
            // Port 0: physical link (bit 4), loop open (bit 8 clear), communication (bit 9).
            dl |= 0x0010 | 0x0200;
        } else {
            dl |= 0x0100;
        }
        if link1 {
            dl |= 0x0020 | 0x0800;
        } else {
            // Port 1 closed: loop closed, no communication.
            dl |= 0x0400;
        }
        // Ports 2 and 3: no link, closed.
        dl |= 0x1000 | 0x4000;
        put16(&mut self.mem, reg::DL_STATUS, dl | 0x0001);
    }

    pub fn station_address(&self) -> u16 {
        get16(&self.mem, reg::STATION_ADDRESS)
    }

    pub fn al_state(&self) -> u8 {
        (get16(&self.mem, reg::AL_STATUS) & 0x0f) as u8
    }

    /// A physical access (auto-increment, configured or broadcast): returns the working
    /// counter's increment. `or` is broadcast reading: the data of all SubDevices ORed.
    pub fn physical(&mut self, access: Access, ado: u16, data: &mut [u8], or: bool) -> u16 {
        let start = usize::from(ado);
        let end = (start + data.len()).min(MEMORY);
        if start >= MEMORY {
            return 0;
        }
        let n = end - start;
        let incoming = if access == Access::ReadWrite { Some(data[..n].to_vec()) } else { None };
        let mut wkc = 0;
        if access != Access::Write {
            for (d, m) in data[..n].iter_mut().zip(&self.mem[start..end]) {
                *d = if or { *d | *m } else { *m };
            }
            self.after_read(start, end);
            wkc += 1;
        }
        match access {
            Access::Write => {
                self.write(start, &data[..n]);
                wkc += 1;
            }
            Access::ReadWrite => {
                self.write(start, incoming.as_deref().unwrap_or_default());
                wkc += 2;
            }
            Access::Read => {}
        }
        wkc
    }

    /// A logical access through the active FMMUs: the working counter's increment (1 per
    /// read mapping hit, 2 per write).
    pub fn logical(&mut self, access: Access, address: u32, data: &mut [u8]) -> u16 {
        let (mut read, mut wrote) = (false, false);
        for f in 0..8u16 {
            let at = usize::from(reg::FMMU + 16 * f);
            if self.mem[at + 12] & 1 == 0 {
                continue;
            }
            let logical = u32::from_le_bytes(self.mem[at..at + 4].try_into().expect("4"));
            let len = u32::from(get16(&self.mem, reg::FMMU + 16 * f + 4));
            let physical = usize::from(get16(&self.mem, reg::FMMU + 16 * f + 8));
            let kind = self.mem[at + 11];
            // The overlap of the datagram's range and the mapping's.
            let lo = address.max(logical);
            let hi = (address + data.len() as u32).min(logical + len);
            if lo >= hi {
                continue;
            }
            let (d0, d1) = ((lo - address) as usize, (hi - address) as usize);
            let p0 = physical + (lo - logical) as usize;
            let p1 = p0 + (d1 - d0);
            if p1 > MEMORY {
                continue;
            }
            if kind & 1 != 0 && access != Access::Write {
                data[d0..d1].copy_from_slice(&self.mem[p0..p1]);
                self.after_read(p0, p1);
                read = true;
            }
            if kind & 2 != 0 && access != Access::Read {
                let bytes = data[d0..d1].to_vec();
                self.write(p0, &bytes);
                wrote = true;
            }
        }
        u16::from(read) + 2 * u16::from(wrote)
    }

    fn write(&mut self, start: usize, bytes: &[u8]) {
        let end = start + bytes.len();
        let al_control_before = get16(&self.mem, reg::AL_CONTROL);
        self.mem[start..end].copy_from_slice(bytes);
        let touches = |lo: u16, len: u16| start < usize::from(lo + len) && usize::from(lo) < end;
        // Status, and the ESC's own registers, are read-only.
        for (i, s) in self.sm_status.iter().enumerate() {
            self.mem[usize::from(reg::SM) + 8 * i + 5] = *s;
        }
        if touches(reg::AL_CONTROL, 2) {
            let requested = get16(&self.mem, reg::AL_CONTROL);
            let _ = al_control_before;
            self.request_state(requested);
        }
        if touches(reg::SII_CONTROL, 2) {
            self.sii_command();
        }
        let out = self.mailbox_out;
        if self.sm_enabled(0) && end >= usize::from(out.start + out.len) && start < usize::from(out.start + out.len) {
            self.request = Some(self.mem[usize::from(out.start)..usize::from(out.start + out.len)].to_vec());
        }
        if let Some(b) = self.buffer(2)
            && start < usize::from(b.start + b.len)
            && usize::from(b.start) < end
        {
            self.outputs_written = true;
        }
    }

    fn after_read(&mut self, start: usize, end: usize) {
        let inbox = self.mailbox_in;
        // The MainDevice read the in mailbox to its last byte: empty again.
        if self.sm_status[1] & SM_MAILBOX_FULL != 0 && end >= usize::from(inbox.start + inbox.len) && start < usize::from(inbox.start + inbox.len) {
            self.set_sm_status(1, self.sm_status[1] & !SM_MAILBOX_FULL);
        }
    }

    fn set_sm_status(&mut self, sm: usize, status: u8) {
        self.sm_status[sm] = status;
        self.mem[usize::from(reg::SM) + 8 * sm + 5] = status;
    }

    fn sm_enabled(&self, sm: u16) -> bool {
        self.mem[usize::from(reg::SM + 8 * sm + 6)] & SM_ENABLE != 0
    }

    /// Sync manager `sm`'s buffer as configured, if enabled.
    pub fn buffer(&self, sm: u16) -> Option<Buffer> {
        self.sm_enabled(sm).then(|| Buffer { start: get16(&self.mem, reg::SM + 8 * sm), len: get16(&self.mem, reg::SM + 8 * sm + 2) })
    }

    /// The MainDevice's completed mailbox request, once.
    pub fn take_request(&mut self) -> Option<Vec<u8>> {
        self.request.take()
    }

    /// Puts a reply in the in mailbox (its length is the buffer's).
    pub fn reply(&mut self, bytes: &[u8]) {
        let b = self.mailbox_in;
        let n = bytes.len().min(usize::from(b.len));
        let start = usize::from(b.start);
        self.mem[start..start + usize::from(b.len)].fill(0);
        self.mem[start..start + n].copy_from_slice(&bytes[..n]);
        self.set_sm_status(1, self.sm_status[1] | SM_MAILBOX_FULL);
    }

    /// Whether the MainDevice wrote the outputs since the last call.
    pub fn take_outputs_written(&mut self) -> bool {
        std::mem::take(&mut self.outputs_written)
    }

    pub fn outputs(&self) -> &[u8] {
        match self.buffer(2) {
            Some(b) => &self.mem[usize::from(b.start)..usize::from(b.start + b.len)],
            None => &[],
        }
    }

    pub fn set_inputs(&mut self, bytes: &[u8]) {
        if let Some(b) = self.buffer(3) {
            let n = bytes.len().min(usize::from(b.len));
            let start = usize::from(b.start);
            self.mem[start..start + n].copy_from_slice(&bytes[..n]);
        }
    }

    /// The process data watchdog's time, s (0: off).
    pub fn watchdog_s(&self) -> f64 {
        let divider = f64::from(get16(&self.mem, reg::WATCHDOG_DIVIDER)) + 2.0;
        f64::from(get16(&self.mem, reg::WATCHDOG_PD)) * divider * 40e-9
    }

    /// The watchdog expired in OP: back to SAFE-OP with the error flag (ETG.1000.6 §6.4.1).
    pub fn watchdog_expired(&mut self) {
        if self.al_state() == al::OP {
            put16(&mut self.mem, reg::WATCHDOG_STATUS, 0);
            self.set_al(al::SAFE_OP, Some(al::WATCHDOG));
        }
    }

    fn set_al(&mut self, state: u8, error: Option<u16>) {
        let code = error.unwrap_or(0);
        put16(&mut self.mem, reg::AL_STATUS, u16::from(state) | if error.is_some() { al::ERROR } else { 0 });
        put16(&mut self.mem, reg::AL_STATUS_CODE, code);
    }

    fn request_state(&mut self, control: u16) {
        let status = get16(&self.mem, reg::AL_STATUS);
        let current = (status & 0x0f) as u8;
        let acknowledge = control & al::ERROR != 0;
        let wanted = (control & 0x0f) as u8;
        if status & al::ERROR != 0 && !acknowledge && wanted != al::INIT {
            // An error stays until acknowledged (or INIT is asked for).
            return;
        }
        let ok = |s: &mut Self, state: u8| s.set_al(state, None);
        match (current, wanted) {
            (_, al::INIT) => {
                self.sm_status = [0; 4];
                ok(self, al::INIT)
            }
            (_, al::BOOT) => self.set_al(current, Some(al::BOOTSTRAP_NOT_SUPPORTED)),
            (al::INIT | al::PRE_OP | al::SAFE_OP | al::OP, al::PRE_OP) => {
                if current == al::INIT && !self.mailboxes_configured() {
                    self.set_al(current, Some(al::INVALID_MAILBOX_CONFIG));
                } else {
                    ok(self, al::PRE_OP)
                }
            }
            (al::PRE_OP | al::SAFE_OP | al::OP, al::SAFE_OP) => match self.process_data_error() {
                Some(code) if current == al::PRE_OP => self.set_al(current, Some(code)),
                _ => ok(self, al::SAFE_OP),
            },
            (al::SAFE_OP | al::OP, al::OP) => ok(self, al::OP),
            (_, al::PRE_OP | al::SAFE_OP | al::OP) => self.set_al(current, Some(al::INVALID_STATE_CHANGE)),
            _ => self.set_al(current, Some(al::UNKNOWN_STATE)),
        }
    }

    fn mailboxes_configured(&self) -> bool {
        self.buffer(0) == Some(self.mailbox_out) && self.buffer(1) == Some(self.mailbox_in)
    }

    fn process_data_error(&self) -> Option<u16> {
        let (out_len, in_len) = self.process_data;
        if self.buffer(2).map_or(0, |b| b.len) != out_len {
            return Some(al::INVALID_OUTPUT_CONFIG);
        }
        if self.buffer(3).map_or(0, |b| b.len) != in_len {
            return Some(al::INVALID_INPUT_CONFIG);
        }
        None
    }

    fn sii_command(&mut self) {
        let control = get16(&self.mem, reg::SII_CONTROL);
        if control & SII_READ != 0 {
            let word = u32::from_le_bytes(self.mem[usize::from(reg::SII_ADDRESS)..usize::from(reg::SII_ADDRESS) + 4].try_into().expect("4"));
            let at = 2 * word as usize;
            let mut data = [0xffu8; 8];
            for (i, d) in data.iter_mut().enumerate() {
                if let Some(b) = self.sii.get(at + i) {
                    *d = *b;
                }
            }
            let d = usize::from(reg::SII_DATA);
            self.mem[d..d + 8].copy_from_slice(&data);
        }
        // Done at once: not busy (bit 15), no error bits, the command bits cleared.
        put16(&mut self.mem, reg::SII_CONTROL, SII_READ_8);
    }
}

pub fn get16(mem: &[u8], at: u16) -> u16 {
    u16::from_le_bytes([mem[usize::from(at)], mem[usize::from(at) + 1]])
}

pub fn put16(mem: &mut [u8], at: u16, v: u16) {
    mem[usize::from(at)..usize::from(at) + 2].copy_from_slice(&v.to_le_bytes());
}
