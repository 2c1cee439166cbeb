//! Cue outputs behind one trait.
//!
//! `JsonLines` is the log and replay format: one JSON object per cue, written
//! by hand with `write!` so emitting allocates nothing and the text is
//! byte-for-byte deterministic (time as exact integer microseconds printed as
//! seconds, bearing to 0.1°, `null` when there is none), which lets recorded
//! runs be diffed.
//!
//! Renderers need more than events: `advance` lets time run to `now` with the
//! guide's live (world-stable) bearing, and `on_frame` / `on_prediction` let
//! a sink draw the walk. All default to nothing, so a plain log ignores them.
//! `Outputs` plays events on haptics, audio and speech (`outputs.rs`); the
//! hardware and file ends are `pwm`, `wav`, `speech`, `log`, the `player`
//! pipe and (feature `alsa`) the `alsa` sound device.

#[cfg(feature = "alsa")]
pub mod alsa;
pub mod log;
pub mod outputs;
pub mod player;
pub mod pwm;
pub mod speech;
pub mod wav;

use std::io::{self, Write};
use std::time::Duration;

use crate::frame::{Frame, Micros};
use crate::guide::{CueEvent, Guide};
use crate::predict::{ModelInput, Path};

pub use outputs::Outputs;

pub trait CueSink {
    fn emit(&mut self, ev: &CueEvent) -> io::Result<()>;
    fn flush(&mut self) -> io::Result<()>;
    /// Time has reached `now` (frame clock); `guide` has the live bearing.
    fn advance(&mut self, _now: Micros, _guide: &Guide) -> io::Result<()> {
        Ok(())
    }
    /// Every accepted frame, before the guide sees it.
    fn on_frame(&mut self, _frame: &Frame) {}
    /// Every prediction with its compute latency (window + predictor + cues).
    fn on_prediction(
        &mut self,
        _t_us: Micros,
        _input: &ModelInput,
        _path: Option<&Path>,
        _latency: Duration,
    ) {
    }
}

/// Whether `program` can be started: a path to an executable file, or a
/// name found on `PATH`. Checked at start, so a missing helper is one
/// warning and its channel is off, instead of errors during the walk.
pub fn find_program(program: &str) -> bool {
    use std::os::unix::fs::PermissionsExt;
    let runnable = |p: &std::path::Path| {
        std::fs::metadata(p).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
    };
    if program.contains('/') {
        return runnable(std::path::Path::new(program));
    }
    std::env::var_os("PATH")
        .is_some_and(|paths| std::env::split_paths(&paths).any(|d| runnable(&d.join(program))))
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

    pub fn into_inner(self) -> W {
        self.w
    }
}

impl<W: Write> CueSink for JsonLines<W> {
    fn emit(&mut self, ev: &CueEvent) -> io::Result<()> {
        let w = &mut self.w;
        write!(
            w,
            "{{\"t\":{}.{:06},\"state\":\"{}\",\"bearing_deg\":",
            ev.t_us / 1_000_000,
            ev.t_us % 1_000_000,
            ev.state.name()
        )?;
        match ev.bearing_deg {
            // JSON has no NaN; a bearing that rounds to zero prints without a sign.
            Some(b) if b.is_finite() => {
                let b = if b.abs() < 0.05 { 0.0 } else { b };
                write!(w, "{b:.1}")?
            }
            _ => w.write_all(b"null")?,
        }
        w.write_all(b",\"reason\":\"")?;
        write_escaped(w, ev.reason)?;
        if let Some(by) = ev.by {
            w.write_all(b"\",\"by\":\"")?;
            write_escaped(w, by)?;
        }
        w.write_all(b"\"}\n")
    }
    fn flush(&mut self) -> io::Result<()> {
        self.w.flush()
    }
}

fn write_escaped<W: Write>(w: &mut W, s: &str) -> io::Result<()> {
    for c in s.chars() {
        match c {
            '"' => w.write_all(b"\\\"")?,
            '\\' => w.write_all(b"\\\\")?,
            c if (c as u32) < 0x20 => write!(w, "\\u{:04x}", c as u32)?,
            c => write!(w, "{c}")?,
        }
    }
    Ok(())
}
