//! The recording file format, which is also the live wire format.
//!
//! STUB: interface fixed, body to be written.

use std::io::{Read, Write};

use serde::{Deserialize, Serialize};

use crate::frame::{Camera, Frame};

pub const MAGIC: [u8; 8] = *b"EGONAVR\0";
pub const VERSION: u16 = 1;

/// The recording's header: what produced it and the shape of its frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub version: u16,
    pub camera: Camera,
    pub keypoints: u16,
    pub max_people: u16,
    pub code_dim: u16,
    pub source: String,
}

/// A recording or stream that cannot be read past a point.
#[derive(Debug)]
pub struct CodecError {
    /// Byte offset where the damage starts.
    pub offset: u64,
    /// Index of the frame being read (None while reading the header).
    pub frame: Option<u64>,
    pub kind: CodecErrorKind,
}

#[derive(Debug)]
pub enum CodecErrorKind {
    Io(std::io::Error),
    BadMagic,
    UnsupportedVersion(u16),
    Truncated,
    BadCrc,
    BadFraming,
    Decode(postcard::Error),
    TooLong,
}

pub struct RecordingWriter<W: Write> {
    _w: W,
}

impl<W: Write> RecordingWriter<W> {
    pub fn new(_w: W, _header: &Header) -> Result<Self, CodecError> {
        todo!()
    }
    pub fn write_frame(&mut self, _frame: &Frame) -> Result<(), CodecError> {
        todo!()
    }
    pub fn finish(self) -> Result<W, CodecError> {
        todo!()
    }
}

pub struct RecordingReader<R: Read> {
    _r: R,
}

impl<R: Read> RecordingReader<R> {
    pub fn open(_r: R) -> Result<Self, CodecError> {
        todo!()
    }
    pub fn header(&self) -> &Header {
        todo!()
    }
    /// Reads the next frame into `out`. Ok(false) at a clean end of input.
    pub fn next_frame(&mut self, _out: &mut Frame) -> Result<bool, CodecError> {
        todo!()
    }
}

// TEMP shim until the codec body lands.
impl core::fmt::Display for CodecError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "byte {}: {:?}", self.offset, self.kind)
    }
}
