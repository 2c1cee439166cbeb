//! Audio beacon and earcons of `cues.md`, synthesised sample by sample
//! (sines, envelopes, equal-power stereo pan), so the board needs no sample
//! files and a replay renders the same bytes every time.
//!
//! The beacon sits at the live target bearing (pan = sin(error)), with one
//! timbre per zone and a beat rate of 1/2/4 per second for ON/BEAR/TURN (BACK
//! keeps 4 with its own low sound). UNCERTAIN is a neutral centred beat 14 dB
//! down; STOP (5 pulses at 700 Hz) and FAIL (three falling notes) are centred.
//! Samples are rendered in fixed blocks into a buffer allocated at start-up.

use std::f32::consts::{FRAC_PI_4, TAU};
use std::io;

use crate::frame::Micros;
use crate::guide::CueState;
use crate::output::control::Gate;
use crate::output::pace::{BEAT_AUDIO_LEVEL, BEAT_HZ, BEAT_US, beats_in};
use crate::output::playing::{Playing, freshness};

use serde::Deserialize;

use crate::check::{Invalid, in_range};

/// Stereo frames rendered per block.
const BLOCK: usize = 256;

/// Interleaved stereo 16-bit samples out (a WAV file, a sound device).
pub trait AudioOut {
    fn write(&mut self, stereo: &[i16]) -> io::Result<()>;
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// One sound inside a pattern period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Note {
    pub(crate) at_ms: u32,
    pub(crate) dur_ms: u32,
    pub(crate) freq_hz: f32,
    /// Linear amplitude before the volume setting.
    pub(crate) level: f32,
    /// Weight of the third harmonic: the zone timbre.
    pub third: f32,
    /// Follows the bearing (else centred).
    pub panned: bool,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Sound {
    pub(crate) period_ms: u32,
    pub notes: &'static [Note],
}

const fn n(at_ms: u32, dur_ms: u32, freq_hz: f32, level: f32, third: f32, panned: bool) -> Note {
    Note {
        at_ms,
        dur_ms,
        freq_hz,
        level,
        third,
        panned,
    }
}

/// -14 dB.
const QUIET: f32 = 0.1995;

const ON: &[Note] = &[n(0, 90, 880.0, 0.5, 0.0, true)];
const BEAR: &[Note] = &[
    n(0, 80, 660.0, 0.5, 0.25, true),
    n(500, 80, 660.0, 0.5, 0.25, true),
];
const TURN: &[Note] = &[
    n(0, 70, 523.0, 0.5, 0.5, true),
    n(250, 70, 523.0, 0.5, 0.5, true),
    n(500, 70, 523.0, 0.5, 0.5, true),
    n(750, 70, 523.0, 0.5, 0.5, true),
];
const BACK: &[Note] = &[
    n(0, 90, 392.0, 0.55, 0.8, true),
    n(250, 90, 392.0, 0.55, 0.8, true),
    n(500, 90, 392.0, 0.55, 0.8, true),
    n(750, 90, 392.0, 0.55, 0.8, true),
];
const WAIT: &[Note] = &[
    n(0, 60, 600.0, 0.25, 0.0, false),
    n(160, 60, 600.0, 0.25, 0.0, false),
];
const UNCERTAIN: &[Note] = &[n(0, 120, 600.0, 0.5 * QUIET, 0.0, false)];
/// Five 60 ms pulses at 700 Hz, 40 ms apart: 500 ms, then the word "stop".
const STOP: &[Note] = &[
    n(0, 60, 700.0, 0.8, 0.2, false),
    n(100, 60, 700.0, 0.8, 0.2, false),
    n(200, 60, 700.0, 0.8, 0.2, false),
    n(300, 60, 700.0, 0.8, 0.2, false),
    n(400, 60, 700.0, 0.8, 0.2, false),
];
const FAIL: &[Note] = &[
    n(0, 150, 880.0, 0.6, 0.0, false),
    n(200, 150, 660.0, 0.6, 0.0, false),
    n(400, 150, 495.0, 0.6, 0.0, false),
];

/// The control acknowledgement: two 40 ms notes 20 ms apart, centred, above
/// every cue's pitch; rising when something comes on (resume, unmute,
/// louder), falling when it goes off or down, one note for the rest.
const ACK_UP: &[Note] = &[
    n(0, 40, 1320.0, 0.35, 0.0, false),
    n(60, 40, 1760.0, 0.35, 0.0, false),
];
const ACK_DOWN: &[Note] = &[
    n(0, 40, 1760.0, 0.35, 0.0, false),
    n(60, 40, 1320.0, 0.35, 0.0, false),
];
const ACK_ONE: &[Note] = &[n(0, 40, 1568.0, 0.35, 0.0, false)];

/// The acknowledgement's direction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Ack {
    Up,
    Down,
    One,
}

impl Ack {
    fn notes(self) -> &'static [Note] {
        match self {
            Ack::Up => ACK_UP,
            Ack::Down => ACK_DOWN,
            Ack::One => ACK_ONE,
        }
    }
}

/// Length of the earcon that opens a state's sound, ms (speech waits for it).
pub(crate) const STOP_BURST_MS: u32 = 460;
pub(crate) const FAIL_FIGURE_MS: u32 = 550;

/// The sound of a state.
pub(crate) fn sound(state: CueState) -> Sound {
    let (period_ms, notes) = match state {
        CueState::On => (1000, ON),
        CueState::Bear => (1000, BEAR),
        CueState::Turn => (1000, TURN),
        CueState::Back => (1000, BACK),
        CueState::Wait => (2000, WAIT),
        CueState::Uncertain => (1000, UNCERTAIN),
        CueState::Stop => (2000, STOP),
        CueState::Fail => (10_000, FAIL),
    };
    Sound { period_ms, notes }
}

/// Equal-power gains (left, right) for a pan in [-1, 1].
pub fn pan_gains(pan: f32) -> (f32, f32) {
    let a = (pan.clamp(-1.0, 1.0) + 1.0) * FRAC_PI_4;
    (a.cos(), a.sin())
}

/// Ramp in and out, so notes do not click.
const RAMP_S: f32 = 0.005;

pub struct AudioRenderer {
    rate: u32,
    volume: f32,
    playing: Option<Playing>,
    /// Sample index of `playing.since_us`.
    start_n: u64,
    pan: f32,
    last_input_us: Option<Micros>,
    /// Frame-clock time of sample 0, set by the first call.
    origin: Option<Micros>,
    /// Samples rendered so far.
    done: u64,
    /// Timeline samples never written, over clock jumps (the file's k-th
    /// sample is timeline sample k + skipped).
    skipped: u64,
    buf: Box<[i16]>,
    /// Paused or muted: only the alarms kept on play.
    gate: Gate,
    /// Heartbeat period in samples, on a grid from the first cue's sample.
    beat: Option<u64>,
    beat_origin: Option<u64>,
    /// A control acknowledgement playing from this sample.
    ack: Option<(u64, Ack)>,
}

impl AudioRenderer {
    pub fn new(sample_rate: u32, volume: f32) -> Self {
        AudioRenderer {
            rate: sample_rate.clamp(8000, 192_000),
            volume: if volume.is_finite() {
                volume.clamp(0.0, 1.0)
            } else {
                0.0
            },
            playing: None,
            start_n: 0,
            pan: 0.0,
            last_input_us: None,
            origin: None,
            done: 0,
            skipped: 0,
            buf: vec![0i16; 2 * BLOCK].into_boxed_slice(),
            gate: Gate::default(),
            beat: None,
            beat_origin: None,
            ack: None,
        }
    }

    /// The heartbeat every `period_us` (see `pace`).
    pub fn with_heartbeat(mut self, period_us: Micros) -> Self {
        self.beat = Some((period_us as u128 * self.rate as u128 / 1_000_000).max(1) as u64);
        self
    }

    pub(crate) fn set_gate(&mut self, gate: Gate) {
        self.gate = gate;
    }

    pub(crate) fn volume(&self) -> f32 {
        self.volume
    }

    pub(crate) fn set_volume(&mut self, v: f32) {
        self.volume = if v.is_finite() {
            v.clamp(0.0, 1.0)
        } else {
            0.0
        };
    }

    /// Renders up to `now`, then plays the current cue again from its start.
    pub(crate) fn repeat(&mut self, now: Micros, out: &mut dyn AudioOut) -> io::Result<()> {
        let n = self.samples_at(now);
        self.render_to(n, out)?;
        if let Some(p) = &mut self.playing {
            p.since_us = now;
            self.start_n = n.max(self.done);
        }
        Ok(())
    }

    /// Renders up to `now`, then the acknowledgement from there.
    pub(crate) fn ack(&mut self, now: Micros, ack: Ack, out: &mut dyn AudioOut) -> io::Result<()> {
        let n = self.samples_at(now);
        self.render_to(n, out)?;
        self.ack = Some((n.max(self.done), ack));
        Ok(())
    }

    /// Samples due by frame-clock time `t`.
    fn samples_at(&mut self, t: Micros) -> u64 {
        let origin = *self.origin.get_or_insert(t);
        (t.saturating_sub(origin) as u128 * self.rate as u128 / 1_000_000) as u64
    }

    /// A cue event: renders the old sound up to its time, then starts the new one there.
    pub fn on_event(
        &mut self,
        t_us: Micros,
        state: CueState,
        bearing_deg: Option<f32>,
        out: &mut dyn AudioOut,
    ) -> io::Result<()> {
        let n = self.samples_at(t_us);
        self.render_to(n, out)?;
        self.playing = Some(Playing::from_event(t_us, state, bearing_deg));
        self.start_n = n.max(self.done);
        self.beat_origin.get_or_insert(self.start_n);
        if let Some(b) = bearing_deg.filter(|b| b.is_finite()) {
            self.pan = b.to_radians().sin();
        }
        Ok(())
    }

    /// Renders up to `now` with the live bearing.
    pub fn advance(
        &mut self,
        now: Micros,
        bearing_deg: Option<f32>,
        last_input_us: Option<Micros>,
        out: &mut dyn AudioOut,
    ) -> io::Result<()> {
        if let Some(b) = bearing_deg.filter(|b| b.is_finite()) {
            self.pan = b.to_radians().sin();
        }
        self.last_input_us = last_input_us;
        let n = self.samples_at(now);
        self.render_to(n, out)
    }

    fn render_to(&mut self, end: u64, out: &mut dyn AudioOut) -> io::Result<()> {
        // A clock jump must not write hours of sound in one call: beyond 10 s
        // behind, the file skips ahead (and from then on runs late by the skip).
        let max = 10 * self.rate as u64;
        if end.saturating_sub(self.done) > max {
            let skip = end - self.done - max;
            self.done += skip;
            self.skipped += skip;
        }
        while self.done < end {
            let k = ((end - self.done) as usize).min(BLOCK);
            for i in 0..k {
                let (l, r) = self.sample(self.done + i as u64);
                self.buf[2 * i] = to_i16(l);
                self.buf[2 * i + 1] = to_i16(r);
            }
            out.write(&self.buf[..2 * k])?;
            self.done += k as u64;
        }
        Ok(())
    }

    fn t_of(&self, n: u64) -> Micros {
        self.origin.unwrap_or(0) + (n as u128 * 1_000_000 / self.rate as u128) as Micros
    }

    fn sample(&self, k: u64) -> (f32, f32) {
        let (mut l, mut r) = self.cue_sample(k);
        let mut add = |notes: &[Note], phase: u64| {
            if let Some(v) = self.note_at(notes, phase) {
                let g = v * self.volume * std::f32::consts::FRAC_1_SQRT_2;
                l += g;
                r += g;
            }
        };
        if let (Some(period), Some(origin), Some(play)) =
            (self.beat, self.beat_origin, self.playing)
            && !self.gate.quiet
            && beats_in(play.state)
            && k >= origin
        {
            const BEAT: &[Note] = &[n(
                0,
                (BEAT_US / 1000) as u32,
                BEAT_HZ,
                BEAT_AUDIO_LEVEL,
                0.0,
                false,
            )];
            add(BEAT, (k - origin) % period);
        }
        if let Some((from, ack)) = self.ack
            && k >= from
        {
            add(ack.notes(), k - from);
        }
        (l, r)
    }

    /// A centred note sounding at `phase` samples into `notes`, before the volume.
    fn note_at(&self, notes: &[Note], phase: u64) -> Option<f32> {
        let rate = self.rate as u64;
        notes.iter().find_map(|note| {
            let at = note.at_ms as u64 * rate / 1000;
            let len = note.dur_ms as u64 * rate / 1000;
            if phase < at || phase >= at + len {
                return None;
            }
            let t = (phase - at) as f32 / self.rate as f32;
            let dur = len as f32 / self.rate as f32;
            let env = (t / RAMP_S).min((dur - t) / RAMP_S).clamp(0.0, 1.0);
            Some((TAU * note.freq_hz * t).sin() * env * note.level)
        })
    }

    fn cue_sample(&self, n: u64) -> (f32, f32) {
        let Some(play) = self.playing.filter(|p| self.gate.allows(p.state)) else {
            return (0.0, 0.0);
        };
        let snd = sound(play.state);
        let rate = self.rate as u64;
        let period = snd.period_ms as u64 * rate / 1000;
        let phase = n.saturating_sub(self.start_n) % period.max(1);
        for note in snd.notes {
            let at = note.at_ms as u64 * rate / 1000;
            let len = note.dur_ms as u64 * rate / 1000;
            if phase < at || phase >= at + len {
                continue;
            }
            let k = (phase - at) as f32;
            let t = k / self.rate as f32;
            let dur = len as f32 / self.rate as f32;
            let env = (t / RAMP_S).min((dur - t) / RAMP_S).clamp(0.0, 1.0);
            let w = TAU * note.freq_hz * t;
            let v = (w.sin() + note.third * (3.0 * w).sin()) / (1.0 + note.third);
            let mut a = v * env * note.level * self.volume;
            if !note.panned {
                // Centred: the same on both sides, at the power of one side of a centred pan.
                let g = std::f32::consts::FRAC_1_SQRT_2;
                return (a * g, a * g);
            }
            a *= freshness(self.t_of(n), self.last_input_us);
            let (gl, gr) = pan_gains(self.pan);
            return (a * gl, a * gr);
        }
        (0.0, 0.0)
    }
}

fn to_i16(v: f32) -> i16 {
    (v.clamp(-1.0, 1.0) * 32767.0) as i16
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AudioConfig {
    pub sample_rate: u32,
    /// Overall volume in [0, 1].
    #[serde(default = "one")]
    pub volume: f32,
    /// Live runs: a program playing raw 16-bit stereo PCM from stdin, with its
    /// arguments (e.g. `["aplay", "-q", "-t", "raw", "-f", "S16_LE", "-c", "2", "-r", "16000"]`).
    #[serde(default)]
    pub player: Option<Vec<String>>,
    /// Live runs, builds with the `alsa` feature: the ALSA PCM device to play
    /// on (e.g. `"default"`, `"plughw:CARD=Device"`); used instead of `player`.
    #[serde(default)]
    pub device: Option<String>,
}

impl AudioConfig {
    /// `[output.audio]`: rate, volume, and a player or device that can be named.
    pub(crate) fn validate(&self) -> Result<(), Invalid> {
        in_range("sample_rate", self.sample_rate, 8000, 192_000)?;
        in_range("volume", self.volume, 0.0, 1.0)?;
        if self
            .player
            .as_ref()
            .is_some_and(|p| p.is_empty() || p[0].trim().is_empty())
        {
            return Err(Invalid::new(
                "player",
                "must name a program, or be left out",
            ));
        }
        if let Some(d) = &self.device
            && (d.trim().is_empty()
                || d.trim() != d
                || d.len() > 256
                || d.chars().any(char::is_control))
        {
            return Err(Invalid::new(
                "device",
                format!(
                    "must be an ALSA device name (1 to 256 characters, no control \
                     characters or surrounding spaces), or be left out; got {d:?}"
                ),
            ));
        }
        Ok(())
    }
}

fn one() -> f32 {
    1.0
}
