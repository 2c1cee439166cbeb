//! Cue outputs behind one trait.
//!
//! STUB: interface fixed, body to be written.

use std::io::{self, Write};

use crate::guide::CueEvent;

pub trait CueSink {
    fn emit(&mut self, ev: &CueEvent) -> io::Result<()>;
    fn flush(&mut self) -> io::Result<()>;
}

/// Discards cues.
pub struct NullSink;

impl CueSink for NullSink {
    fn emit(&mut self, _ev: &CueEvent) -> io::Result<()> {
        Ok(())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// One JSON object per cue per line.
pub struct JsonLines<W: Write> {
    w: W,
}

impl<W: Write> JsonLines<W> {
    pub fn new(w: W) -> Self {
        JsonLines { w }
    }
}

impl<W: Write> CueSink for JsonLines<W> {
    fn emit(&mut self, _ev: &CueEvent) -> io::Result<()> {
        todo!()
    }
    fn flush(&mut self) -> io::Result<()> {
        self.w.flush()
    }
}
