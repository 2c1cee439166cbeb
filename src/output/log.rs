//! Text logs of what the renderers would drive, for boards without the
//! hardware and for tests: motor levels on change, phrases as said. Lines are
//! written with `write!` into the caller's writer, so logging allocates nothing.

use std::io::{self, Write};

use crate::frame::Micros;
use crate::output::{MAX_MOTORS, MotorOut, SpeechOut};

fn write_t<W: Write>(w: &mut W, t: Micros) -> io::Result<()> {
    write!(w, "{}.{:06}", t / 1_000_000, t % 1_000_000)
}

/// One line per change of any motor's level: `t m0 m1 ...` (levels in per mille).
pub struct MotorLog<W: Write> {
    w: W,
    last: [u16; MAX_MOTORS],
    started: bool,
}

impl<W: Write> MotorLog<W> {
    pub fn new(w: W) -> Self {
        MotorLog {
            w,
            last: [0; MAX_MOTORS],
            started: false,
        }
    }
    pub fn into_inner(self) -> W {
        self.w
    }
}

impl<W: Write> MotorOut for MotorLog<W> {
    fn set(&mut self, t_us: Micros, levels: &[f32]) -> io::Result<()> {
        let n = levels.len().min(MAX_MOTORS);
        let mut q = [0u16; MAX_MOTORS];
        for (qi, l) in q.iter_mut().zip(&levels[..n]) {
            *qi = (l.clamp(0.0, 1.0) * 1000.0).round() as u16;
        }
        if self.started && q[..n] == self.last[..n] {
            return Ok(());
        }
        self.started = true;
        self.last[..n].copy_from_slice(&q[..n]);
        write_t(&mut self.w, t_us)?;
        for v in &q[..n] {
            write!(self.w, " {v}")?;
        }
        self.w.write_all(b"\n")
    }
    fn flush(&mut self) -> io::Result<()> {
        self.w.flush()
    }
}

/// One JSON object per phrase: `{"t":1.500000,"say":"stop","interrupt":true}`.
pub struct SpeechLog<W: Write> {
    w: W,
}

impl<W: Write> SpeechLog<W> {
    pub fn new(w: W) -> Self {
        SpeechLog { w }
    }
    pub fn into_inner(self) -> W {
        self.w
    }
}

impl<W: Write> SpeechOut for SpeechLog<W> {
    fn say(&mut self, t_us: Micros, phrase: &'static str, interrupt: bool) -> io::Result<()> {
        self.w.write_all(b"{\"t\":")?;
        write_t(&mut self.w, t_us)?;
        // Phrases are the renderer's own constants: no quoting needed.
        writeln!(self.w, ",\"say\":\"{phrase}\",\"interrupt\":{interrupt}}}")
    }
    fn flush(&mut self) -> io::Result<()> {
        self.w.flush()
    }
}
