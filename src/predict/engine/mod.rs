//! The on-device CXA-Transformer engine (f32 reference and int8), fixed memory.

pub mod kernels;
