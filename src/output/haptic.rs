//! Haptic patterns of `cues.md` for a belt of N motors or the 2-actuator
//! board, and the scheduler that plays them as motor intensity frames at a
//! fixed tick.
//!
//! A pattern is a table of pulses per period, started at the cue event's
//! exact time; the tick grid restarts there too and every pulse edge is a
//! multiple of 10 ms, so at 100 Hz each edge lands exactly on a tick. The
//! guide already changes zones only on pulse boundaries; the renderer keeps
//! that by restarting the pattern only at events. Where a directional pulse
//! goes is fixed at the pulse's start, so a pulse never slides between motors.
//! Non-directional states (STOP, UNCERTAIN, FAIL, WAIT) use only places that
//! are mirror-symmetric, so they cannot point anywhere. A turn preview (a
//! prediction sees the heading change by more than 45° 2.5–3.5 s ahead) is
//! laid over ON and BEAR only.

use std::io;

use crate::frame::Micros;
use crate::geom::{iso_of7, yaw_of};
use crate::guide::CueState;
use crate::output::control::Gate;
use crate::output::pace::{BEAT_HAPTIC_LEVEL, BEAT_US, ON_TICK_PERIOD_US, beats_in};
use crate::output::playing::{Playing, freshness};
use crate::predict::{ModelInput, Path};
use serde::Deserialize;

use crate::check::{Invalid, in_range};
use crate::output::PwmConfig;

/// Largest belt the renderer keeps buffers for.
pub(crate) const MAX_MOTORS: usize = 32;

/// Most time one call renders; older ticks of a clock jump are skipped.
const MAX_CATCHUP_US: Micros = 10_000_000;

/// Where one pulse is felt.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Place {
    /// The motor(s) at the target bearing.
    Bearing,
    /// The bearing, held to the guide's chosen side (BACK: the shorter turn).
    TurnSide,
    /// The front motor (both actuators on the pair).
    Front,
    /// Every motor within ±60° of the front.
    FrontArc,
    /// The motors nearest ±90°, both at once.
    BothSides,
    /// Every motor.
    All,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Pulse {
    pub(crate) at_ms: u32,
    pub(crate) dur_ms: u32,
    pub(crate) level: f32,
    pub place: Place,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Pattern {
    pub(crate) period_ms: u32,
    pub pulses: &'static [Pulse],
}

const fn p(at_ms: u32, dur_ms: u32, level: f32, place: Place) -> Pulse {
    Pulse {
        at_ms,
        dur_ms,
        level,
        place,
    }
}

const BEAR: &[Pulse] = &[p(0, 120, 1.0, Place::Bearing)];
const TURN: &[Pulse] = &[
    p(0, 150, 1.0, Place::Bearing),
    p(300, 150, 1.0, Place::Bearing),
];
const BACK: &[Pulse] = &[
    p(0, 400, 1.0, Place::TurnSide),
    p(800, 400, 1.0, Place::TurnSide),
];
const WAIT: &[Pulse] = &[p(0, 80, 0.4, Place::Front), p(160, 80, 0.4, Place::Front)];
const STOP: &[Pulse] = &[
    p(0, 100, 1.0, Place::FrontArc),
    p(200, 100, 1.0, Place::FrontArc),
    p(400, 100, 1.0, Place::FrontArc),
];
const UNCERTAIN: &[Pulse] = &[p(0, 300, 0.3, Place::BothSides)];
const FAIL: &[Pulse] = &[
    p(0, 200, 1.0, Place::All),
    p(300, 200, 0.66, Place::All),
    p(600, 200, 0.33, Place::All),
];

/// The spec's pattern for a state (ON is silent; the heartbeat of `pace`
/// is laid over every state but FAIL when configured).
pub(crate) fn pattern(state: CueState) -> Pattern {
    let (period_ms, pulses) = match state {
        CueState::On => (3000, &[][..]),
        CueState::Bear => (1000, BEAR),
        CueState::Turn => (1000, TURN),
        CueState::Back => (2000, BACK),
        CueState::Wait => (2000, WAIT),
        CueState::Stop => (1000, STOP),
        CueState::Uncertain => (3000, UNCERTAIN),
        CueState::Fail => (10_000, FAIL),
    };
    Pattern { period_ms, pulses }
}

/// A motor driver: receives every tick's intensities in [0, 1], one per motor.
pub trait MotorOut {
    fn set(&mut self, t_us: Micros, levels: &[f32]) -> io::Result<()>;
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// Motor geometry: the pair (0 left, 1 right) or a belt (motor 0 front, clockwise).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Layout {
    Pair,
    Belt(usize),
}

pub struct HapticRenderer {
    layout: Layout,
    intensity: f32,
    blend: bool,
    /// Heartbeat period, on a grid from the first event.
    beat: Option<Micros>,
    beat_origin: Option<Micros>,
    /// Paused: only the alarms kept on play.
    gate: Gate,
    /// A control acknowledgement from this time.
    ack: Option<Micros>,
    tick_us: Micros,

    playing: Option<Playing>,
    bearing_deg: Option<f32>,
    last_input_us: Option<Micros>,
    /// Next tick to render; the grid restarts at every event.
    next_tick: Micros,
    /// The pulse whose place is latched: (cycle, index within the pattern).
    latched: Option<(u64, usize)>,
    weights: [f32; MAX_MOTORS],
    /// Belt without blending: the motor shown, for switch hysteresis.
    motor: Option<usize>,
    frame: [f32; MAX_MOTORS],
    /// A turn preview playing: start (on the tick grid) and side.
    preview: Option<(Micros, i8)>,
    last_preview: Option<Micros>,
}

/// Turn preview: 3 × 80 ms on the turn side, at most every 5 s.
const PREVIEW: [(u32, u32); 3] = [(0, 80), (160, 80), (320, 80)];
const PREVIEW_LEN_US: Micros = 400_000;
const PREVIEW_EVERY_US: Micros = 5_000_000;
/// The predicted heading change 2.5–3.5 s ahead that asks for a preview, degrees.
const PREVIEW_YAW_DEG: f32 = 45.0;

/// The side (-1 left, +1 right) of a turn coming up: the predicted yaw 2.5 to
/// 3.5 s ahead, relative to the wearer now, beyond 45°.
pub fn turn_ahead(input: &ModelInput, path: &Path) -> Option<i8> {
    let cur = input.observed().last()?;
    if !input.dt.is_finite() || input.dt <= 0.0 || !cur.iter().all(|v| v.is_finite()) {
        return None;
    }
    let now = iso_of7(cur).rotation;
    let mut best: Option<f32> = None;
    for (k, p) in path.poses().iter().enumerate() {
        let ahead = (k + 1) as f32 * input.dt;
        if !(2.5 - 1e-3..=3.5 + 1e-3).contains(&ahead) || !p.iter().all(|v| v.is_finite()) {
            continue;
        }
        let yaw = yaw_of(&(now.inverse() * iso_of7(p).rotation)).to_degrees();
        if yaw.abs() > best.map_or(0.0, f32::abs) {
            best = Some(yaw);
        }
    }
    let yaw = best?;
    (yaw.abs() > PREVIEW_YAW_DEG).then_some(if yaw < 0.0 { -1 } else { 1 })
}

impl HapticRenderer {
    pub fn new(cfg: &HapticConfig) -> Self {
        let layout = match cfg.layout {
            HapticLayout::Pair => Layout::Pair,
            HapticLayout::Belt => Layout::Belt((cfg.motors as usize).clamp(3, MAX_MOTORS)),
        };
        let hz = if cfg.tick_hz.is_finite() && cfg.tick_hz > 0.0 {
            cfg.tick_hz
        } else {
            100.0
        };
        HapticRenderer {
            layout,
            intensity: cfg.intensity.clamp(0.0, 1.0),
            blend: cfg.blend,
            beat: cfg.on_tick.then_some(ON_TICK_PERIOD_US),
            beat_origin: None,
            gate: Gate::default(),
            ack: None,
            tick_us: ((1e6 / hz as f64).round() as Micros).max(1),
            playing: None,
            bearing_deg: None,
            last_input_us: None,
            next_tick: 0,
            latched: None,
            weights: [0.0; MAX_MOTORS],
            motor: None,
            frame: [0.0; MAX_MOTORS],
            preview: None,
            last_preview: None,
        }
    }

    pub(crate) fn motors(&self) -> usize {
        match self.layout {
            Layout::Pair => 2,
            Layout::Belt(n) => n,
        }
    }

    /// The heartbeat every `period_us` (see `pace`).
    pub fn with_heartbeat(mut self, period_us: Micros) -> Self {
        self.beat = Some(period_us.max(1));
        self
    }

    pub(crate) fn set_gate(&mut self, gate: Gate) {
        self.gate = gate;
    }

    pub(crate) fn intensity(&self) -> f32 {
        self.intensity
    }

    /// Plays up to `now`, then the current cue again from its start.
    pub(crate) fn repeat(&mut self, now: Micros, out: &mut dyn MotorOut) -> io::Result<()> {
        if let Some(p) = self.playing {
            self.on_event(now, p.state, None, out)?;
        }
        Ok(())
    }

    /// Plays up to `now`, then the acknowledgement from the next tick.
    pub(crate) fn ack(&mut self, now: Micros, out: &mut dyn MotorOut) -> io::Result<()> {
        if self.playing.is_some() {
            self.run(now, false, out)?;
        }
        self.ack = Some(self.next_tick.max(now));
        Ok(())
    }

    /// Scales every pulse (user setting); 0 silences the haptics.
    pub(crate) fn set_intensity(&mut self, v: f32) {
        self.intensity = if v.is_finite() {
            v.clamp(0.0, 1.0)
        } else {
            0.0
        };
    }

    /// A cue event at its time: plays the old pattern up to it, then starts
    /// the new one (and a fresh tick grid) exactly there.
    pub fn on_event(
        &mut self,
        t_us: Micros,
        state: CueState,
        bearing_deg: Option<f32>,
        out: &mut dyn MotorOut,
    ) -> io::Result<()> {
        if self.playing.is_some() {
            self.run(t_us, false, out)?;
        }
        let t = t_us.max(self.next_tick.saturating_sub(self.tick_us));
        self.beat_origin.get_or_insert(t);
        let mut play = Playing::from_event(t, state, bearing_deg);
        if bearing_deg.is_none()
            && let Some(p) = self.playing.filter(|p| p.state == state)
        {
            // A repeat keeps the side the guide chose.
            play.side = p.side;
        }
        self.playing = Some(play);
        if bearing_deg.is_some() {
            self.bearing_deg = bearing_deg;
        }
        self.latched = None;
        self.next_tick = t;
        if !previewable(state) {
            self.preview = None;
        }
        Ok(())
    }

    /// A prediction sees a turn coming on `side`: plays the preview from the
    /// next tick, in ON and BEAR only (TURN and BACK already say it; the
    /// non-directional states must not point), at most every 5 s.
    pub fn preview(&mut self, t_us: Micros, side: i8) {
        let Some(play) = self.playing else {
            return;
        };
        if !previewable(play.state)
            || self
                .last_preview
                .is_some_and(|l| t_us.saturating_sub(l) < PREVIEW_EVERY_US)
        {
            return;
        }
        let start = self.next_tick.max(t_us);
        self.preview = Some((start, if side < 0 { -1 } else { 1 }));
        self.last_preview = Some(start);
    }

    /// Time has reached `now`; `bearing_deg` is the guide's live bearing and
    /// `last_input_us` its newest frame (directional pulses fade without frames).
    pub fn advance(
        &mut self,
        now: Micros,
        bearing_deg: Option<f32>,
        last_input_us: Option<Micros>,
        out: &mut dyn MotorOut,
    ) -> io::Result<()> {
        if bearing_deg.is_some_and(f32::is_finite) {
            self.bearing_deg = bearing_deg;
        }
        self.last_input_us = last_input_us;
        if self.playing.is_none() {
            return Ok(());
        }
        self.run(now, true, out)
    }

    /// Renders every tick before `until` (or at it, if `inclusive`).
    fn run(&mut self, until: Micros, inclusive: bool, out: &mut dyn MotorOut) -> io::Result<()> {
        // A clock jump (hours between two calls) must not make one call spin:
        // skip to the last `MAX_CATCHUP_US` on the same grid.
        let behind = until.saturating_sub(self.next_tick);
        if behind > MAX_CATCHUP_US {
            let skip = (behind - MAX_CATCHUP_US) / self.tick_us * self.tick_us;
            self.next_tick = self.next_tick.saturating_add(skip);
        }
        while self.next_tick < until || (inclusive && self.next_tick == until) {
            let t = self.next_tick;
            let n = self.motors();
            self.render_at(t);
            out.set(t, &self.frame[..n])?;
            self.next_tick = t.saturating_add(self.tick_us);
        }
        Ok(())
    }

    /// The intensities at `t` (also what the scheduler sends at each tick).
    pub fn frame_at(&mut self, t: Micros) -> &[f32] {
        self.render_at(t);
        &self.frame[..self.motors()]
    }

    fn render_at(&mut self, t: Micros) {
        let n = self.motors();
        self.frame[..n].fill(0.0);
        let Some(play) = self.playing else {
            return;
        };
        if self.gate.allows(play.state) {
            self.render_pattern(t, play);
        }
        let front = |frame: &mut [f32], layout: Layout, g: f32| {
            let k = if layout == Layout::Pair { 2 } else { 1 };
            for v in &mut frame[..k] {
                *v = v.max(g.clamp(0.0, 1.0));
            }
        };
        if let (Some(period), Some(origin)) = (self.beat, self.beat_origin)
            && !self.gate.quiet
            && beats_in(play.state)
            && t.saturating_sub(origin) % period < BEAT_US
        {
            front(
                &mut self.frame,
                self.layout,
                BEAT_HAPTIC_LEVEL * self.intensity,
            );
        }
        if let Some(from) = self.ack.filter(|&a| t >= a) {
            // Two 20 ms front ticks 60 ms apart.
            let ph = t - from;
            if ph < 20_000 || (60_000..80_000).contains(&ph) {
                front(&mut self.frame, self.layout, 0.7 * self.intensity.max(0.3));
            } else if ph >= 80_000 {
                self.ack = None;
            }
        }
        if let Some((start, side)) = self.preview {
            if t >= start + PREVIEW_LEN_US {
                self.preview = None;
            } else if t >= start {
                let ph = t - start;
                let on = PREVIEW
                    .iter()
                    .any(|&(a, d)| ph >= a as Micros * 1000 && ph < (a + d) as Micros * 1000);
                if on {
                    let g = self.intensity * freshness(t, self.last_input_us);
                    let m = self.side_motor(side);
                    self.frame[m] = self.frame[m].max(g.clamp(0.0, 1.0));
                }
            }
        }
    }

    /// The motor of a side: the pair's actuator, or the belt's nearest to ±90°.
    fn side_motor(&self, side: i8) -> usize {
        match self.layout {
            Layout::Pair => (side > 0) as usize,
            Layout::Belt(n) => {
                let k = (90.0 / (360.0 / n as f32)).round() as usize % n;
                if side > 0 { k } else { (n - k) % n }
            }
        }
    }

    fn render_pattern(&mut self, t: Micros, play: Playing) {
        let n = self.motors();
        let pat = pattern(play.state);
        let period = pat.period_ms as Micros * 1000;
        let since = t.saturating_sub(play.since_us);
        let (cycle, phase) = (since / period, since % period);
        let active = pat.pulses.iter().enumerate().find(|(_, p)| {
            let at = p.at_ms as Micros * 1000;
            phase >= at && phase < at + p.dur_ms as Micros * 1000
        });
        let Some((idx, pulse)) = active else {
            return;
        };
        if self.latched != Some((cycle, idx)) {
            self.latched = Some((cycle, idx));
            self.place(pulse.place, play.side);
        }
        let mut gain = pulse.level * self.intensity;
        if play.state.is_directional() {
            gain *= freshness(t, self.last_input_us);
        }
        for i in 0..n {
            self.frame[i] = (self.weights[i] * gain).clamp(0.0, 1.0);
        }
    }

    /// Fills `weights` for a pulse's place.
    fn place(&mut self, place: Place, side: i8) {
        let n = self.motors();
        let w = &mut self.weights;
        w.fill(0.0);
        let bearing = self.bearing_deg.filter(|b| b.is_finite());
        match (self.layout, place) {
            (_, Place::All) => w[..n].fill(1.0),
            (Layout::Pair, Place::Front | Place::FrontArc | Place::BothSides) => w[..2].fill(1.0),
            (Layout::Pair, Place::Bearing) => {
                let right = bearing.map_or(side > 0, |b| b >= 0.0);
                w[right as usize] = 1.0;
            }
            (Layout::Pair, Place::TurnSide) => w[(side > 0) as usize] = 1.0,
            (Layout::Belt(_), Place::Front) => w[0] = 1.0,
            (Layout::Belt(n), Place::FrontArc) => {
                for (i, wi) in w[..n].iter_mut().enumerate() {
                    if wrap_deg(i as f32 * 360.0 / n as f32).abs() <= 60.0 + 1e-3 {
                        *wi = 1.0;
                    }
                }
            }
            (Layout::Belt(n), Place::BothSides) => {
                let spacing = 360.0 / n as f32;
                // Nearest to +90° and its mirror image, so the pair is symmetric.
                let k = (90.0 / spacing).round() as usize % n;
                w[k] = 1.0;
                w[(n - k) % n] = 1.0;
            }
            (Layout::Belt(_), Place::Bearing | Place::TurnSide) => {
                let Some(mut b) = bearing else {
                    return;
                };
                if place == Place::TurnSide && (b < 0.0) != (side < 0) {
                    b = 179.0 * side as f32;
                }
                self.belt_at(b);
            }
        }
    }

    /// Belt weights for a bearing: blended between the two neighbouring
    /// motors, or one motor switched only a quarter spacing past the midpoint.
    fn belt_at(&mut self, b_deg: f32) {
        let Layout::Belt(n) = self.layout else {
            return;
        };
        let spacing = 360.0 / n as f32;
        let f = wrap_deg(b_deg).rem_euclid(360.0) / spacing;
        if self.blend {
            let lo = (f.floor() as usize) % n;
            let hi = (lo + 1) % n;
            let frac = f - f.floor();
            self.weights[lo] = 1.0 - frac;
            self.weights[hi] += frac;
            self.motor = Some(if frac < 0.5 { lo } else { hi });
            return;
        }
        let nearest = (f.round() as usize) % n;
        let m = match self.motor {
            Some(m) => {
                let off = wrap_deg((f - m as f32) * spacing).abs() / spacing;
                if off > 0.75 { nearest } else { m }
            }
            None => nearest,
        };
        self.motor = Some(m);
        self.weights[m] = 1.0;
    }
}

fn previewable(s: CueState) -> bool {
    matches!(s, CueState::On | CueState::Bear)
}

fn wrap_deg(a: f32) -> f32 {
    let a = a.rem_euclid(360.0);
    if a > 180.0 { a - 360.0 } else { a }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HapticLayout {
    /// Two actuators, left and right (the minimum board).
    Pair,
    /// A belt of `motors` evenly spaced motors, motor 0 at the front.
    Belt,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HapticConfig {
    pub layout: HapticLayout,
    pub motors: u32,
    /// Overall intensity in [0, 1].
    #[serde(default = "one")]
    pub intensity: f32,
    /// Motor frames per second of the pattern scheduler.
    #[serde(default = "hundred")]
    pub tick_hz: f32,
    /// Belt: a bearing between two motors drives both (else one motor, switched with hysteresis).
    #[serde(default = "yes")]
    pub blend: bool,
    /// The heartbeat on haptics every 3 s (the old ON tick, now
    /// `[output.heartbeat]` with `period_s = 3`, `haptic = true`).
    #[serde(default)]
    pub on_tick: bool,
    /// Linux sysfs PWM channels driving the motors (none: the log sink only).
    #[serde(default)]
    pub pwm: Option<PwmConfig>,
}

impl HapticConfig {
    /// `[output.haptic]` and its `pwm` table, with the section of a problem.
    pub(crate) fn validate(&self) -> Result<(), (&'static str, Invalid)> {
        let hap = |r: Result<(), Invalid>| r.map_err(|i| ("output.haptic", i));
        match self.layout {
            HapticLayout::Pair if self.motors != 2 => {
                return hap(Err(Invalid::new(
                    "motors",
                    format!("layout \"pair\" has 2 motors, got {}", self.motors),
                )));
            }
            HapticLayout::Belt => hap(in_range("motors", self.motors, 3, 32))?,
            _ => {}
        }
        hap(in_range("intensity", self.intensity, 0.0, 1.0))?;
        hap(in_range("tick_hz", self.tick_hz, 10.0, 1000.0))?;
        if let Some(p) = &self.pwm {
            p.validate(self.motors)
                .map_err(|i| ("output.haptic.pwm", i))?;
        }
        Ok(())
    }
}

fn one() -> f32 {
    1.0
}

fn hundred() -> f32 {
    100.0
}

fn yes() -> bool {
    true
}
