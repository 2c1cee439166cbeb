//! The wearer's outputs as one `CueSink`: each cue event goes to the event
//! log and to the haptic, audio and speech renderers at its exact time, and
//! `advance` lets them play on to `now` with the guide's live bearing.
//!
//! Everything is built at start-up (renderer buffers, the plot's tables, the
//! STOP records), so playing cues on the predict thread allocates nothing.
//! It also keeps what a person wants to know after a replay: entries per
//! state and, for each STOP, how long after the hazard came into view it fired.

use std::fmt;
use std::io;
use std::time::Duration;

use crate::frame::{Frame, Micros};
use crate::guide::{CueEvent, CueState, Guide, HazardView};
use crate::plot::PlotRecorder;
use crate::predict::{ModelInput, Path};
use crate::render::haptic::turn_ahead;
use crate::render::{AudioOut, AudioRenderer, HapticRenderer, MotorOut, Speaker, SpeechOut};
use crate::sink::CueSink;

/// STOP records kept for the summary.
const STOPS: usize = 64;
/// Phrases kept for the summary.
const PHRASES: usize = 64;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StopRecord {
    pub t_us: Micros,
    pub reason: &'static str,
    /// The hazard detector's view right after the STOP (filled on the next `advance`).
    pub hazard: Option<HazardView>,
}

impl StopRecord {
    /// Seconds from the hazard coming into view to the STOP.
    pub fn hazard_to_stop_s(&self) -> Option<f64> {
        let since = self.hazard?.since_us?;
        Some(self.t_us.saturating_sub(since) as f64 / 1e6)
    }
}

/// What the outputs saw over a run.
#[derive(Clone, Debug, Default)]
pub struct OutputSummary {
    pub entries: [u32; 8],
    pub stops: heapless::Vec<StopRecord, STOPS>,
    pub stops_dropped: u32,
    /// What speech said, and when.
    pub phrases: heapless::Vec<(Micros, &'static str), PHRASES>,
    pub phrases_dropped: u32,
}

impl fmt::Display for OutputSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "cue events per state:")?;
        for (i, s) in CueState::ALL.iter().enumerate() {
            write!(f, " {} {}", s.name(), self.entries[i])?;
        }
        writeln!(f)?;
        if self.stops.is_empty() {
            writeln!(f, "hazard to STOP: no STOP")?;
        }
        for s in &self.stops {
            write!(
                f,
                "hazard to STOP: STOP at {:.3} s ({})",
                s.t_us as f64 / 1e6,
                s.reason
            )?;
            match s.hazard_to_stop_s() {
                Some(d) => write!(f, ", {d:.3} s after the hazard came into view")?,
                None => write!(f, ", hazard onset unknown")?,
            }
            if let Some(t) = s.hazard.and_then(|h| h.ttc_s) {
                write!(f, ", time to contact {t:.2} s")?;
            }
            if let Some(d) = s.hazard.and_then(|h| h.free_m) {
                write!(f, ", free path {d:.2} m")?;
            }
            writeln!(f)?;
        }
        if self.stops_dropped > 0 {
            writeln!(f, "  ({} more STOPs not listed)", self.stops_dropped)?;
        }
        if !self.phrases.is_empty() {
            write!(f, "speech ({} phrases):", self.phrases.len())?;
            for (t, p) in &self.phrases {
                write!(f, " {:.3} s \"{p}\";", *t as f64 / 1e6)?;
            }
            writeln!(f)?;
        }
        Ok(())
    }
}

#[derive(Default)]
pub struct Outputs {
    events: Option<Box<dyn CueSink + Send>>,
    haptic: Option<(HapticRenderer, Box<dyn MotorOut + Send>)>,
    audio: Option<(AudioRenderer, Box<dyn AudioOut + Send>)>,
    speech: Option<(Speaker, Box<dyn SpeechOut + Send>)>,
    plot: Option<PlotRecorder>,
    paused: bool,
    summary: OutputSummary,
    /// STOP records still waiting for the hazard view.
    unfilled: usize,
}

fn index_of(s: CueState) -> usize {
    CueState::ALL.iter().position(|&x| x == s).unwrap_or(0)
}

impl Outputs {
    pub fn new() -> Self {
        Outputs::default()
    }
    pub fn with_events(mut self, s: impl CueSink + Send + 'static) -> Self {
        self.events = Some(Box::new(s));
        self
    }
    pub fn with_haptic(mut self, r: HapticRenderer, out: impl MotorOut + Send + 'static) -> Self {
        self.haptic = Some((r, Box::new(out)));
        self
    }
    pub fn with_audio(mut self, r: AudioRenderer, out: impl AudioOut + Send + 'static) -> Self {
        self.audio = Some((r, Box::new(out)));
        self
    }
    pub fn with_speech(mut self, s: Speaker, out: impl SpeechOut + Send + 'static) -> Self {
        self.speech = Some((s, Box::new(out)));
        self
    }
    pub fn with_plot(mut self, p: PlotRecorder) -> Self {
        self.plot = Some(p);
        self
    }
    /// Paused (user setting): events are still logged, nothing is played.
    pub fn paused(mut self, paused: bool) -> Self {
        self.paused = paused;
        self
    }

    pub fn summary(&self) -> &OutputSummary {
        &self.summary
    }

    pub fn plot(&self) -> Option<&PlotRecorder> {
        self.plot.as_ref()
    }

    /// The wearer pressed repeat-last.
    pub fn repeat_last(&mut self, t_us: Micros) {
        if let Some((s, _)) = &mut self.speech {
            s.repeat_last(t_us);
        }
    }

    /// Takes the plot recorder and summary out (after `finish`).
    pub fn into_parts(self) -> (Option<PlotRecorder>, OutputSummary) {
        (self.plot, self.summary)
    }
}

impl CueSink for Outputs {
    fn emit(&mut self, ev: &CueEvent) -> io::Result<()> {
        let mut first_err = None;
        let mut note = |r: io::Result<()>| {
            if let Err(e) = r {
                first_err.get_or_insert(e);
            }
        };
        if let Some(s) = &mut self.events {
            note(s.emit(ev));
        }
        self.summary.entries[index_of(ev.state)] += 1;
        if ev.state == CueState::Stop {
            let rec = StopRecord {
                t_us: ev.t_us,
                reason: ev.reason,
                hazard: None,
            };
            if self.summary.stops.push(rec).is_ok() {
                self.unfilled += 1;
            } else {
                self.summary.stops_dropped += 1;
            }
        }
        if let Some(p) = &mut self.plot {
            p.on_event(ev.t_us, ev.state);
        }
        if !self.paused {
            if let Some((r, out)) = &mut self.haptic {
                note(r.on_event(ev.t_us, ev.state, ev.bearing_deg, out.as_mut()));
            }
            if let Some((r, out)) = &mut self.audio {
                note(r.on_event(ev.t_us, ev.state, ev.bearing_deg, out.as_mut()));
            }
            if let Some((s, _)) = &mut self.speech {
                s.on_event(ev.t_us, ev.state, ev.bearing_deg);
            }
        }
        first_err.map_or(Ok(()), Err)
    }

    fn advance(&mut self, now: Micros, guide: &Guide) -> io::Result<()> {
        if self.unfilled > 0 {
            let n = self.summary.stops.len();
            for s in &mut self.summary.stops[n - self.unfilled..] {
                s.hazard = Some(guide.hazard());
            }
            self.unfilled = 0;
        }
        if let Some(s) = &mut self.events {
            s.advance(now, guide)?;
        }
        if self.paused {
            return Ok(());
        }
        let bearing = guide.bearing_deg();
        let last = guide.last_frame_us();
        if let Some((r, out)) = &mut self.haptic {
            r.advance(now, bearing, last, out.as_mut())?;
        }
        if let Some((r, out)) = &mut self.audio {
            r.advance(now, bearing, last, out.as_mut())?;
        }
        if let Some((s, out)) = &mut self.speech
            && let Some(said) = s.advance(now, out.as_mut())?
            && self.summary.phrases.push(said).is_err()
        {
            self.summary.phrases_dropped += 1;
        }
        Ok(())
    }

    fn on_frame(&mut self, frame: &Frame) {
        if let Some(s) = &mut self.events {
            s.on_frame(frame);
        }
        if let Some(p) = &mut self.plot {
            p.on_frame(frame);
        }
    }

    fn on_prediction(
        &mut self,
        t_us: Micros,
        input: &ModelInput,
        path: Option<&Path>,
        latency: Duration,
    ) {
        if let Some(s) = &mut self.events {
            s.on_prediction(t_us, input, path, latency);
        }
        if let (Some((r, _)), Some(path), false) = (&mut self.haptic, path, self.paused)
            && let Some(side) = turn_ahead(input, path)
        {
            r.preview(t_us, side);
        }
        if let Some(p) = &mut self.plot {
            let us = latency.as_micros().min(u32::MAX as u128) as u32;
            p.on_prediction(t_us, input, path, us);
        }
    }

    fn flush(&mut self) -> io::Result<()> {
        let mut first_err = None;
        let mut note = |r: io::Result<()>| {
            if let Err(e) = r {
                first_err.get_or_insert(e);
            }
        };
        if let Some(s) = &mut self.events {
            note(s.flush());
        }
        if let Some((_, out)) = &mut self.haptic {
            note(out.flush());
        }
        if let Some((_, out)) = &mut self.audio {
            note(out.flush());
        }
        if let Some((_, out)) = &mut self.speech {
            note(out.flush());
        }
        first_err.map_or(Ok(()), Err)
    }
}
