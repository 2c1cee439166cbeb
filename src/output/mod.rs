//! The output stage: cue events in, what the wearer feels and hears (and the
//! logs and pictures a person reads afterwards) out. It owns the cue-sink
//! trait, the fan-out (`fanout::Outputs`), the renderers (`haptic`, `audio`,
//! `speech`: pure schedulers on the frame clock), the devices they write
//! through small traits (`pwm`, `wav`, `player`, `alsa`, `tts`, `log`), the
//! replay picture (`plot`, a tee sink), the robot base (`robot`, a tee sink
//! of velocity commands and waypoints), each with its config section, and
//! `build`, which makes the outputs a config names. It must not reach back
//! into the runtime, the window or the predictor: it sees only events,
//! frames and predicted paths.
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

#[cfg(feature = "alsa")]
pub mod alsa;
pub mod audio;
pub mod build;
pub mod control;
pub(crate) mod fallback;
pub(crate) mod fanout;
pub mod haptic;
pub mod log;
pub mod pace;
pub mod player;
pub(crate) mod playing;
pub mod plot;
pub mod pwm;
pub mod robot;
pub mod speech;
pub mod tts;
pub mod wav;

use std::io::{self, Write};
use std::time::Duration;

use crate::frame::{Frame, Micros};
use crate::guide::{CueEvent, Guide};
use crate::predict::{ModelInput, Path};

pub use audio::{AudioConfig, AudioOut, AudioRenderer};
pub use build::{OutputConfig, UserConfig};
pub use control::{Action, ControlConfig};
pub use fanout::Outputs;
pub(crate) use haptic::MAX_MOTORS;
pub use haptic::{HapticConfig, HapticLayout, HapticRenderer, MotorOut};
pub use plot::PlotRecorder;
pub use pwm::PwmConfig;
pub use robot::{RobotConfig, RobotOut, RobotSink};
pub use speech::{Speaker, SpeechConfig, SpeechOut, Verbosity};

pub trait CueSink {
    fn emit(&mut self, ev: &CueEvent) -> io::Result<()>;
    fn flush(&mut self) -> io::Result<()>;
    /// Time has reached `now` (frame clock); `guide` has the live bearing.
    fn advance(&mut self, _now: Micros, _guide: &Guide) -> io::Result<()> {
        Ok(())
    }
    /// The wearer's control `action` at `now` (frame clock), `guide` as it is then.
    fn control(&mut self, _now: Micros, _action: Action, _guide: &Guide) -> io::Result<()> {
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
    /// Whether the sink can still reach the wearer: false once every safety
    /// channel (haptics, audio) it had has failed, so the service's watchdog
    /// stops its pings. A sink with none (a log, a picture) is always alive.
    fn alive(&self) -> bool {
        true
    }
}

/// Whether `program` can be started: a path to an executable file, or a
/// name found on `PATH`. Checked at start, so a missing helper is one
/// warning and its channel is off, instead of errors during the walk.
pub(crate) fn find_program(program: &str) -> bool {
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

impl<S: CueSink + ?Sized> CueSink for Box<S> {
    fn emit(&mut self, ev: &CueEvent) -> io::Result<()> {
        (**self).emit(ev)
    }
    fn flush(&mut self) -> io::Result<()> {
        (**self).flush()
    }
    fn advance(&mut self, now: Micros, guide: &Guide) -> io::Result<()> {
        (**self).advance(now, guide)
    }
    fn control(&mut self, now: Micros, action: Action, guide: &Guide) -> io::Result<()> {
        (**self).control(now, action, guide)
    }
    fn on_frame(&mut self, frame: &Frame) {
        (**self).on_frame(frame)
    }
    fn on_prediction(
        &mut self,
        t_us: Micros,
        input: &ModelInput,
        path: Option<&Path>,
        latency: Duration,
    ) {
        (**self).on_prediction(t_us, input, path, latency)
    }
    fn alive(&self) -> bool {
        (**self).alive()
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
    /// `{"t":12.500000,"control":"pause"}`; a heading adds what is said.
    fn control(&mut self, now: Micros, action: Action, guide: &Guide) -> io::Result<()> {
        let w = &mut self.w;
        write!(
            w,
            "{{\"t\":{}.{:06},\"control\":\"{}\"",
            now / 1_000_000,
            now % 1_000_000,
            action.name()
        )?;
        if action == Action::Heading {
            write!(w, ",\"say\":\"{}\"", control::heading(now, guide))?;
        }
        w.write_all(b"}\n")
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

/// Two sinks fed the same calls, the first first (e.g. the wearer's outputs
/// and the replay picture). Errors of both are reported, the first's first.
pub struct Tee<A, B>(pub A, pub B);

impl<A: CueSink, B: CueSink> CueSink for Tee<A, B> {
    fn emit(&mut self, ev: &CueEvent) -> io::Result<()> {
        let a = self.0.emit(ev);
        let b = self.1.emit(ev);
        a.and(b)
    }
    fn flush(&mut self) -> io::Result<()> {
        let a = self.0.flush();
        let b = self.1.flush();
        a.and(b)
    }
    fn advance(&mut self, now: Micros, guide: &Guide) -> io::Result<()> {
        let a = self.0.advance(now, guide);
        let b = self.1.advance(now, guide);
        a.and(b)
    }
    fn control(&mut self, now: Micros, action: Action, guide: &Guide) -> io::Result<()> {
        let a = self.0.control(now, action, guide);
        let b = self.1.control(now, action, guide);
        a.and(b)
    }
    fn on_frame(&mut self, frame: &Frame) {
        self.0.on_frame(frame);
        self.1.on_frame(frame);
    }
    fn on_prediction(
        &mut self,
        t_us: Micros,
        input: &ModelInput,
        path: Option<&Path>,
        latency: Duration,
    ) {
        self.0.on_prediction(t_us, input, path, latency);
        self.1.on_prediction(t_us, input, path, latency);
    }
    fn alive(&self) -> bool {
        self.0.alive() && self.1.alive()
    }
}

/// A sink that may be absent (an output the flags did not ask for).
impl<S: CueSink> CueSink for Option<S> {
    fn emit(&mut self, ev: &CueEvent) -> io::Result<()> {
        self.as_mut().map_or(Ok(()), |s| s.emit(ev))
    }
    fn flush(&mut self) -> io::Result<()> {
        self.as_mut().map_or(Ok(()), |s| s.flush())
    }
    fn advance(&mut self, now: Micros, guide: &Guide) -> io::Result<()> {
        self.as_mut().map_or(Ok(()), |s| s.advance(now, guide))
    }
    fn control(&mut self, now: Micros, action: Action, guide: &Guide) -> io::Result<()> {
        self.as_mut()
            .map_or(Ok(()), |s| s.control(now, action, guide))
    }
    fn on_frame(&mut self, frame: &Frame) {
        if let Some(s) = self {
            s.on_frame(frame);
        }
    }
    fn on_prediction(
        &mut self,
        t_us: Micros,
        input: &ModelInput,
        path: Option<&Path>,
        latency: Duration,
    ) {
        if let Some(s) = self {
            s.on_prediction(t_us, input, path, latency);
        }
    }
    fn alive(&self) -> bool {
        self.as_ref().is_none_or(|s| s.alive())
    }
}
