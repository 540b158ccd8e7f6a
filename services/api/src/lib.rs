//! The remote API: the protobuf messages of `proto/apdl/v1` (generated with prost and
//! protox at build time), the key expressions, and conversions to the core's types.

pub mod convert;
pub mod keys;
pub mod sequence;

/// Generated from `proto/apdl/v1/apdl.proto`.
#[allow(missing_debug_implementations, clippy::all)]
pub mod v1 {
    include!(concat!(env!("OUT_DIR"), "/apdl.v1.rs"));
}

pub use prost::{DecodeError, Message};

/// The compiled `FileDescriptorSet` of `proto/apdl/v1`, for self-describing recordings (MCAP).
pub const FILE_DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/apdl_v1_descriptor.bin"));
