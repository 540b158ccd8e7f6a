//! The site's AIS node: NMEA 0183 AIS from a receiver (UDP, TCP or a file), decoded, kept
//! as a vessel table and published on Zenoh (`apdl/ais/vessels/<mmsi>`).
//!
//! * [`nmea`]: framing, checksums, tag blocks, multi-sentence messages.
//! * [`decode`]: the bits (`nmea-parser`), every value checked, every skip counted.
//! * [`table`]: the vessels by MMSI, static and dynamic data merged.
//! * [`feed`]: UDP, TCP with reconnection, file replay.
//! * [`node`]: the process.

pub mod decode;
pub mod feed;
pub mod nmea;
pub mod node;
pub mod table;
