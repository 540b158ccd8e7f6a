//! The segment: the SubDevices in ring order, each datagram passed through them as a
//! frame passes real ones (addressing, working counter), and what their applications do
//! between frames.

use crate::drive::{Axis, Drives};
use crate::esc::{Buffer, Esc, al};
use crate::frame::{self, Access, Command, Datagram, FrameError};
use crate::sii;

/// Mailboxes and process data buffers, where the SII puts them.
pub const MAILBOX_OUT: Buffer = Buffer { start: 0x1000, len: 128 };
pub const MAILBOX_IN: Buffer = Buffer { start: 0x1080, len: 128 };
pub const OUTPUTS_AT: u16 = 0x1100;
pub const INPUTS_AT: u16 = 0x1180;
/// Periods a silence is caught up by at most (beyond the watchdog's, the drives have
/// stopped anyway).
const MAX_CATCH_UP: u64 = 1000;

#[derive(Debug)]
pub struct Segment {
    pub escs: Vec<Esc>,
    pub drives: Drives,
    /// Frames that were not EtherCAT or did not parse, for the emulator's log.
    pub bad_frames: u64,
    /// Seconds since the outputs were last written, per SubDevice (the watchdog).
    silent_s: [f64; 2],
    /// When the last cycle ran: the drives run in real time, and periods without a frame
    /// go on with the last outputs.
    last_cycle: Option<std::time::Instant>,
}

impl Segment {
    pub fn new(drives: Drives) -> Self {
        let escs = drives
            .axes
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let mut e = Esc::new(sii::image(a, MAILBOX_OUT, MAILBOX_IN, OUTPUTS_AT, INPUTS_AT), MAILBOX_OUT, MAILBOX_IN);
                e.process_data = a.process_data_len();
                e.set_ports(true, i + 1 < drives.axes.len());
                e
            })
            .collect();
        Self { escs, drives, bad_frames: 0, silent_s: [0.0; 2], last_cycle: None }
    }

    /// Passes one frame through the segment, in place; whether it was EtherCAT to answer.
    pub fn frame(&mut self, bytes: &mut [u8]) -> Result<(), FrameError> {
        let escs = &mut self.escs;
        let result = frame::process(bytes, |d| datagram(escs, d));
        if result.is_err() {
            self.bad_frames += 1;
        }
        self.after_frame();
        result
    }

    /// Mailboxes answered; a cycle run when every drive in SAFE-OP or OP had its outputs
    /// written.
    fn after_frame(&mut self) {
        for (esc, axis) in self.escs.iter_mut().zip(self.drives.axes.iter_mut()) {
            if let Some(request) = esc.take_request()
                && let Some(reply) = axis.mailbox(&request)
            {
                esc.reply(&reply);
            }
            axis.process_data = esc.al_state() >= al::SAFE_OP;
            esc.process_data = axis.process_data_len();
        }
        let written: Vec<bool> = self.escs.iter_mut().map(Esc::take_outputs_written).collect();
        let cyclic = self.escs.iter().all(|e| e.al_state() >= al::SAFE_OP);
        if cyclic && written.iter().any(|&w| w) {
            let outputs = [outputs_if_op(&self.escs[0]), outputs_if_op(&self.escs[1])];
            // Periods that passed without a frame: the last outputs acted meanwhile.
            let now = std::time::Instant::now();
            let missed = self.last_cycle.map_or(0, |t| ((now - t).as_secs_f64() / self.drives.period_s()).round() as u64).saturating_sub(1);
            for _ in 0..missed.min(MAX_CATCH_UP) {
                self.drives.step();
            }
            self.last_cycle = Some(now);
            self.drives.cycle([&outputs[0], &outputs[1]]);
            self.silent_s = [0.0; 2];
            for (esc, axis) in self.escs.iter_mut().zip(&self.drives.axes) {
                esc.set_inputs(&axis.inputs());
            }
        }
    }

    /// Time passes with no frame: the process data watchdog (the drive then stops itself).
    pub fn idle(&mut self, dt_s: f64) {
        for (i, esc) in self.escs.iter_mut().enumerate() {
            if esc.al_state() != al::OP {
                self.silent_s[i] = 0.0;
                continue;
            }
            self.silent_s[i] += dt_s;
            let limit = esc.watchdog_s();
            if limit > 0.0 && self.silent_s[i] >= limit {
                esc.watchdog_expired();
                let axis: &mut Axis = &mut self.drives.axes[i];
                // CiA 402: loss of the process data is a communication fault (0x8700 sync
                // controller / 0x8100 communication).
                axis.fault(0x8100);
            }
        }
    }
}

/// Outside OP the outputs are not valid (ETG.1000.6): the drive sees a zero controlword.
fn outputs_if_op(esc: &Esc) -> Vec<u8> {
    if esc.al_state() == al::OP { esc.outputs().to_vec() } else { vec![0; esc.outputs().len()] }
}

fn datagram(escs: &mut [Esc], d: &mut Datagram) {
    let Some(command) = Command::from_u8(d.command) else { return };
    let adp = u16::from_le_bytes([d.address[0], d.address[1]]);
    let ado = u16::from_le_bytes([d.address[2], d.address[3]]);
    let logical = u32::from_le_bytes(*d.address);
    let access = command.access();
    let mut wkc = 0u16;
    use Command::*;
    match command {
        Nop => {}
        Aprd | Apwr | Aprw => {
            let mut position = adp;
            for esc in escs.iter_mut() {
                if position == 0 {
                    wkc += esc.physical(access, ado, d.data, false);
                }
                position = position.wrapping_add(1);
            }
            d.address[..2].copy_from_slice(&position.to_le_bytes());
        }
        Fprd | Fpwr | Fprw => {
            for esc in escs.iter_mut().filter(|e| e.station_address() == adp) {
                wkc += esc.physical(access, ado, d.data, false);
            }
        }
        Brd | Bwr | Brw => {
            // Broadcast reads OR every SubDevice's data into the frame's.
            for esc in escs.iter_mut() {
                wkc += esc.physical(access, ado, d.data, true);
            }
            let position = adp.wrapping_add(escs.len() as u16);
            d.address[..2].copy_from_slice(&position.to_le_bytes());
        }
        Lrd | Lwr | Lrw => {
            for esc in escs.iter_mut() {
                wkc += esc.logical(access, logical, d.data);
            }
        }
        Armw | Frmw => {
            // The addressed SubDevice reads; every other writes what it read.
            let mut position = adp;
            for esc in escs.iter_mut() {
                let addressed = if command == Armw { position == 0 } else { esc.station_address() == adp };
                wkc += esc.physical(if addressed { Access::Read } else { Access::Write }, ado, d.data, false);
                position = position.wrapping_add(1);
            }
            if command == Armw {
                d.address[..2].copy_from_slice(&position.to_le_bytes());
            }
        }
    }
    d.wkc = d.wkc.wrapping_add(wkc);
}
