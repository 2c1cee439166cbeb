//! The wearer's outputs as one `CueSink`: each cue event goes to the event
//! log and to the haptic, audio and speech renderers at its exact time, and
//! `advance` lets them play on to `now` with the guide's live bearing.
//!
//! Everything is built at start-up (renderer buffers, the STOP records), so playing cues on the predict thread allocates nothing.
//! It also keeps what a person wants to know after a replay: entries per
//! state and, for each STOP, how long after the hazard came into view it fired.
//! When a safety channel (haptics, audio) fails, its cues go to the other,
//! started from standby if the wearer had it off (`fallback`); `alive` says
//! whether any is left.

use std::fmt;
use std::io;
use std::time::Duration;

use crate::frame::{Frame, Micros};
use crate::guide::{CueEvent, CueState, Guide, HazardView};
use crate::output::audio::Ack;
use crate::output::control::{self, Action, ControlConfig, Gate};
use crate::output::fallback::{self, AudioGate, MotorGate};
use crate::output::haptic::turn_ahead;
use crate::output::pace::ChangeBudget;
use crate::output::{
    AudioOut, AudioRenderer, CueSink, HapticRenderer, MotorOut, Speaker, SpeechOut,
};
use crate::predict::{ModelInput, Path};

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
    /// Seconds from the hazard coming into view to the STOP: for a person,
    /// since the one nearest to contact has been in the path approaching
    /// (time to contact under 6 s); for an obstacle, since depth showed one near.
    pub(crate) fn hazard_to_stop_s(&self) -> Option<f64> {
        let h = self.hazard?;
        let since = if h.ttc_s.is_some() {
            h.person_since_us
        } else {
            h.since_us
        }?;
        Some(self.t_us.saturating_sub(since) as f64 / 1e6)
    }

    /// For a STOP for a person: in time (time to contact at least
    /// `STOP_TTC_S`), sudden (less, but within `SEE_AND_JUDGE_S` of the person
    /// coming into view: no device could have been earlier) or late.
    pub(crate) fn timing(&self) -> Option<StopTiming> {
        let ttc = self.hazard?.ttc_s?;
        if f64::from(ttc) >= STOP_TTC_S - 5e-3 {
            return Some(StopTiming::InTime);
        }
        Some(match self.hazard_to_stop_s() {
            Some(d) if d > SEE_AND_JUDGE_S => StopTiming::Late,
            _ => StopTiming::Sudden,
        })
    }
}

/// The time to contact a STOP must leave the wearer, seconds.
pub(crate) const STOP_TTC_S: f64 = 2.0;
/// The time the runtime needs to see a hazard and judge it, seconds.
pub(crate) const SEE_AND_JUDGE_S: f64 = 0.5;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum StopTiming {
    InTime,
    Sudden,
    Late,
}

impl StopTiming {
    pub(crate) fn name(self) -> &'static str {
        match self {
            StopTiming::InTime => "in time",
            StopTiming::Sudden => "sudden",
            StopTiming::Late => "LATE",
        }
    }
}

/// What the outputs saw over a run.
#[derive(Clone, Debug, Default)]
pub struct OutputSummary {
    pub entries: [u32; 8],
    pub stops: heapless::Vec<StopRecord, STOPS>,
    pub(crate) stops_dropped: u32,
    /// What speech said, and when.
    pub phrases: heapless::Vec<(Micros, &'static str), PHRASES>,
    pub(crate) phrases_dropped: u32,
    /// Outputs that failed during the run (name: error), and outputs that
    /// were off from the start (a helper program missing).
    pub failed: Vec<String>,
    pub off: Vec<String>,
    /// Safety channels built on standby (the wearer had them off), and the
    /// hand-overs when a safety channel failed (or that none was left).
    pub standby: Vec<String>,
    pub handovers: Vec<String>,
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
            if let Some(t) = s.timing() {
                write!(f, ": {}", t.name())?;
            }
            writeln!(f)?;
        }
        if self.stops_dropped > 0 {
            writeln!(f, "  ({} more STOPs not listed)", self.stops_dropped)?;
        }
        for o in &self.off {
            writeln!(f, "output off: {o}")?;
        }
        for o in &self.failed {
            writeln!(f, "output failed: {o}")?;
        }
        for o in &self.standby {
            writeln!(f, "output on standby: {o}")?;
        }
        for o in &self.handovers {
            writeln!(f, "output hand-over: {o}")?;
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

/// The outputs, each with its own error state: one that fails is named
/// once on stderr, counted, and left alone; the others keep running, and the
/// safety outputs (haptics, audio) never wait on the log.
#[derive(Default)]
pub struct Outputs {
    events: Option<Box<dyn CueSink + Send>>,
    haptic: Option<(HapticRenderer, Box<dyn MotorOut + Send>)>,
    audio: Option<(AudioRenderer, Box<dyn AudioOut + Send>)>,
    speech: Option<(Speaker, Box<dyn SpeechOut + Send>)>,
    paused: bool,
    /// Live controls: audio and speech muted, the alarms a pause or mute
    /// keeps on, the wearer's intensity (scaling each renderer's own) and its step.
    muted: bool,
    keep: (bool, bool),
    level: f32,
    step: f32,
    /// The renderers' intensity and volume at level 1 (taken at the first change).
    base: Option<(f32, f32)>,
    repeat_speech: bool,
    /// Direction changes over the budget wait here.
    changes: ChangeBudget,
    /// Per channel (`Channel` order): its name for the user, and whether it failed.
    names: [Option<String>; 4],
    failed: [bool; 4],
    /// Per channel: on standby (renders, plays nothing), and failed but not
    /// yet handed over (`hand_over` does it, with the time).
    standby: [bool; 4],
    to_hand: [bool; 4],
    /// "No safety channel left" has been said.
    none_left: bool,
    first_failure: Option<io::Error>,
    summary: OutputSummary,
    /// STOP records still waiting for the hazard view.
    unfilled: usize,
}

/// The outputs that can fail, for `Outputs::named`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Channel {
    Log = 0,
    Haptic = 1,
    Audio = 2,
    Speech = 3,
}

impl Channel {
    const DEFAULT_NAMES: [&'static str; 4] = ["cue log", "haptics", "audio", "speech"];
}

fn index_of(s: CueState) -> usize {
    CueState::ALL.iter().position(|&x| x == s).unwrap_or(0)
}

impl Outputs {
    pub fn new() -> Self {
        Outputs {
            level: 1.0,
            step: ControlConfig::default().intensity_step,
            keep: (true, true),
            repeat_speech: true,
            ..Outputs::default()
        }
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
    /// Haptics on standby: felt only once audio fails.
    pub fn with_haptic_standby(
        mut self,
        r: HapticRenderer,
        out: impl MotorOut + Send + 'static,
    ) -> Self {
        self.standby[Channel::Haptic as usize] = true;
        self.with_haptic(r, out)
    }
    /// Audio on standby: heard only once haptics fail.
    pub fn with_audio_standby(
        mut self,
        r: AudioRenderer,
        out: impl AudioOut + Send + 'static,
    ) -> Self {
        self.standby[Channel::Audio as usize] = true;
        self.with_audio(r, out)
    }
    pub fn with_speech(mut self, s: Speaker, out: impl SpeechOut + Send + 'static) -> Self {
        self.speech = Some((s, Box::new(out)));
        self
    }
    /// Names a channel for the user, e.g. `cue log out.jsonl` or `haptics /sys/class/pwm/pwmchip0`.
    pub(crate) fn named(mut self, ch: Channel, name: impl Into<String>) -> Self {
        self.names[ch as usize] = Some(name.into());
        self
    }
    /// A channel the config asks for that cannot run (a helper program is
    /// missing): said once at start by the caller, and listed in the summary.
    pub(crate) fn off(mut self, what: impl Into<String>) -> Self {
        self.summary.off.push(what.into());
        self
    }

    fn name(&self, ch: Channel) -> &str {
        self.names[ch as usize]
            .as_deref()
            .unwrap_or(Channel::DEFAULT_NAMES[ch as usize])
    }

    /// Records a channel's result: its first error is said at once, once, and
    /// the channel is not used again.
    fn note(&mut self, ch: Channel, r: io::Result<()>) {
        if let Err(e) = r
            && !self.failed[ch as usize]
        {
            self.failed[ch as usize] = true;
            let line = format!("{}: {e}", self.name(ch));
            crate::log::error!("output failed: {line}; the other outputs go on");
            self.first_failure
                .get_or_insert_with(|| io::Error::new(e.kind(), line.clone()));
            self.summary.failed.push(line);
            self.to_hand[ch as usize] = matches!(ch, Channel::Haptic | Channel::Audio);
        }
    }

    fn has(&self, ch: Channel) -> bool {
        match ch {
            Channel::Haptic => self.haptic.is_some(),
            Channel::Audio => self.audio.is_some(),
            _ => false,
        }
    }

    /// A standby whose partner was never built (its program missing) is the
    /// primary from the start; listed in the summary either way.
    pub(crate) fn settle_standby(mut self) -> Self {
        for (ch, other) in [
            (Channel::Haptic, Channel::Audio),
            (Channel::Audio, Channel::Haptic),
        ] {
            if !self.standby[ch as usize] {
                continue;
            }
            if self.has(other) {
                let line = format!("{} (plays if {} fail)", self.name(ch), self.name(other));
                self.summary.standby.push(line);
            } else {
                self.standby[ch as usize] = false;
                crate::log::warning!(
                    "{} is not running: {} (standby) take its cues",
                    Channel::DEFAULT_NAMES[other as usize],
                    self.name(ch)
                );
            }
        }
        self
    }

    /// After a safety channel failed: the other takes its cues (from
    /// standby, in the state it is in), said once by speech and in the
    /// summary; with none left, one line says so and `alive` turns false.
    fn hand_over(&mut self, now: Micros) {
        for (ch, other, phrase, alone) in [
            (
                Channel::Haptic,
                Channel::Audio,
                fallback::HAPTICS_TO_SOUND,
                fallback::HAPTICS_GONE,
            ),
            (
                Channel::Audio,
                Channel::Haptic,
                fallback::SOUND_TO_HAPTICS,
                fallback::SOUND_GONE,
            ),
        ] {
            if !std::mem::take(&mut self.to_hand[ch as usize]) {
                continue;
            }
            let at = now as f64 / 1e6;
            if self.has(other) && self.live(other) {
                self.standby[other as usize] = false;
                let line = format!(
                    "{} failed at {at:.3} s; its cues go to {}",
                    self.name(ch),
                    self.name(other)
                );
                crate::log::warning!("output hand-over: {line}");
                self.summary.handovers.push(line);
                self.announce(now, phrase);
            } else if !self.alive() && !self.none_left {
                self.none_left = true;
                let line = format!(
                    "no safety output left at {at:.3} s ({} failed): the wearer gets no cues",
                    if self.has(other) {
                        "haptics and audio"
                    } else {
                        Channel::DEFAULT_NAMES[ch as usize]
                    }
                );
                crate::log::error!("{line}");
                self.summary.handovers.push(line);
                let said = if self.has(other) {
                    fallback::BOTH_GONE
                } else {
                    alone
                };
                self.announce(now, said);
            }
        }
    }

    /// Says a fallback phrase at once (not through the cue phrases' rate limits).
    fn announce(&mut self, now: Micros, phrase: &'static str) {
        if self.live(Channel::Speech)
            && let Some((_, out)) = &mut self.speech
        {
            let r = out.say(now, phrase, false);
            if r.is_ok() && self.summary.phrases.push((now, phrase)).is_err() {
                self.summary.phrases_dropped += 1;
            }
            self.note(Channel::Speech, r);
        }
    }

    fn live(&self, ch: Channel) -> bool {
        !self.failed[ch as usize]
    }

    /// Paused (user setting): events are still logged, nothing is played.
    pub(crate) fn paused(mut self, paused: bool) -> Self {
        self.paused = paused;
        self
    }

    /// The wearer's controls (`[control]`, `[user]`): call after the
    /// renderers are added; their intensities are the scale's top.
    pub fn with_controls(mut self, c: &ControlConfig, intensity: f32, repeat_speech: bool) -> Self {
        self.keep = (c.keep_stop, c.keep_fail);
        self.step = c.intensity_step;
        self.repeat_speech = repeat_speech;
        self.base = None;
        self.set_level(intensity);
        self.gates();
        self
    }

    /// At most `per_min` direction changes a minute (see `pace::ChangeBudget`).
    pub fn with_change_budget(mut self, per_min: u32) -> Self {
        self.changes = ChangeBudget::new(per_min);
        self
    }

    fn set_level(&mut self, v: f32) {
        let base = *self.base.get_or_insert((
            self.haptic.as_ref().map_or(1.0, |(r, _)| r.intensity()),
            self.audio.as_ref().map_or(1.0, |(r, _)| r.volume()),
        ));
        self.level = v.clamp(0.0, 1.0);
        if let Some((r, _)) = &mut self.haptic {
            r.set_intensity(base.0 * self.level);
        }
        if let Some((r, _)) = &mut self.audio {
            r.set_volume(base.1 * self.level);
        }
    }

    /// What each renderer may play now.
    fn gates(&mut self) {
        let gate = |quiet| Gate {
            quiet,
            keep_stop: self.keep.0,
            keep_fail: self.keep.1,
        };
        let (felt, heard) = (gate(self.paused), gate(self.paused || self.muted));
        if let Some((r, _)) = &mut self.haptic {
            r.set_gate(felt);
        }
        if let Some((r, _)) = &mut self.audio {
            r.set_gate(heard);
        }
        if let Some((s, _)) = &mut self.speech {
            s.set_gate(heard);
        }
    }

    pub fn summary(&self) -> &OutputSummary {
        &self.summary
    }

    /// The summary, after the run.
    pub fn into_summary(self) -> OutputSummary {
        self.summary
    }
}

impl Outputs {
    /// A cue event the budget let through, to every channel.
    fn play(&mut self, ev: &CueEvent) {
        if self.live(Channel::Log)
            && let Some(s) = &mut self.events
        {
            let r = s.emit(ev);
            self.note(Channel::Log, r);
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
        // Paused or muted, the renderers still follow the cues (the gates
        // silence them), so a resume plays the state the guide is in.
        if self.live(Channel::Haptic)
            && let Some((r, out)) = &mut self.haptic
        {
            let standby = self.standby[Channel::Haptic as usize];
            let out = &mut MotorGate {
                out: out.as_mut(),
                standby,
            };
            let res = r.on_event(ev.t_us, ev.state, ev.bearing_deg, out);
            self.note(Channel::Haptic, res);
            self.hand_over(ev.t_us);
        }
        if self.live(Channel::Audio)
            && let Some((r, out)) = &mut self.audio
        {
            let standby = self.standby[Channel::Audio as usize];
            let out = &mut AudioGate {
                out: out.as_mut(),
                standby,
            };
            let res = r.on_event(ev.t_us, ev.state, ev.bearing_deg, out);
            self.note(Channel::Audio, res);
            self.hand_over(ev.t_us);
        }
        if let Some((s, _)) = &mut self.speech {
            s.on_event(ev.t_us, ev.state, ev.bearing_deg);
        }
    }

    /// The acknowledgement of a control: an earcon unless audio is muted or
    /// absent, else a haptic tick.
    fn acknowledge(&mut self, now: Micros, ack: Ack) {
        let playing = |ch: Channel, outs: &Self| outs.live(ch) && !outs.standby[ch as usize];
        if !self.muted
            && playing(Channel::Audio, self)
            && let Some((r, out)) = &mut self.audio
        {
            let res = r.ack(now, ack, out.as_mut());
            self.note(Channel::Audio, res);
        } else if playing(Channel::Haptic, self)
            && let Some((r, out)) = &mut self.haptic
        {
            let res = r.ack(now, out.as_mut());
            self.note(Channel::Haptic, res);
        }
    }
}

impl CueSink for Outputs {
    fn emit(&mut self, ev: &CueEvent) -> io::Result<()> {
        if self.changes.admit(ev) {
            self.play(ev);
        }
        Ok(())
    }

    fn control(&mut self, now: Micros, action: Action, guide: &Guide) -> io::Result<()> {
        if self.live(Channel::Log)
            && let Some(s) = &mut self.events
        {
            let r = s.control(now, action, guide);
            self.note(Channel::Log, r);
        }
        let ack = match action {
            Action::Pause | Action::Resume | Action::TogglePause => {
                self.paused = match action {
                    Action::Pause => true,
                    Action::Resume => false,
                    _ => !self.paused,
                };
                if self.paused { Ack::Down } else { Ack::Up }
            }
            Action::Mute | Action::Unmute | Action::ToggleMute => {
                self.muted = match action {
                    Action::Mute => true,
                    Action::Unmute => false,
                    _ => !self.muted,
                };
                if self.muted { Ack::Down } else { Ack::Up }
            }
            Action::IntensityUp => {
                self.set_level(self.level + self.step);
                Ack::Up
            }
            Action::IntensityDown => {
                self.set_level(self.level - self.step);
                Ack::Down
            }
            Action::Repeat => {
                if self.live(Channel::Haptic)
                    && let Some((r, out)) = &mut self.haptic
                {
                    let standby = self.standby[Channel::Haptic as usize];
                    let out = &mut MotorGate {
                        out: out.as_mut(),
                        standby,
                    };
                    let res = r.repeat(now, out);
                    self.note(Channel::Haptic, res);
                }
                if self.live(Channel::Audio)
                    && let Some((r, out)) = &mut self.audio
                {
                    let standby = self.standby[Channel::Audio as usize];
                    let out = &mut AudioGate {
                        out: out.as_mut(),
                        standby,
                    };
                    let res = r.repeat(now, out);
                    self.note(Channel::Audio, res);
                }
                if let (Some((s, _)), true) = (&mut self.speech, self.repeat_speech) {
                    s.repeat_last(now);
                }
                Ack::One
            }
            Action::Verbosity(v) => {
                if let Some((s, _)) = &mut self.speech {
                    s.set_verbosity(v.unwrap_or_else(|| control::next_verbosity(s.verbosity())));
                }
                Ack::One
            }
            Action::Heading => {
                if let Some((s, _)) = &mut self.speech {
                    s.say_asked(now, control::heading(now, guide));
                }
                Ack::One
            }
        };
        self.gates();
        self.acknowledge(now, ack);
        Ok(())
    }

    fn advance(&mut self, now: Micros, guide: &Guide) -> io::Result<()> {
        if let Some(ev) = self.changes.release(now) {
            self.play(&ev);
        }
        if self.unfilled > 0 {
            let n = self.summary.stops.len();
            for s in &mut self.summary.stops[n - self.unfilled..] {
                s.hazard = Some(guide.hazard());
            }
            self.unfilled = 0;
        }
        if self.live(Channel::Log)
            && let Some(s) = &mut self.events
        {
            let r = s.advance(now, guide);
            self.note(Channel::Log, r);
        }
        let bearing = guide.bearing_deg();
        let last = guide.last_frame_us();
        if self.live(Channel::Haptic)
            && let Some((r, out)) = &mut self.haptic
        {
            let standby = self.standby[Channel::Haptic as usize];
            let out = &mut MotorGate {
                out: out.as_mut(),
                standby,
            };
            let res = r.advance(now, bearing, last, out);
            self.note(Channel::Haptic, res);
            self.hand_over(now);
        }
        if self.live(Channel::Audio)
            && let Some((r, out)) = &mut self.audio
        {
            let standby = self.standby[Channel::Audio as usize];
            let out = &mut AudioGate {
                out: out.as_mut(),
                standby,
            };
            let res = r.advance(now, bearing, last, out);
            self.note(Channel::Audio, res);
            self.hand_over(now);
        }
        if self.live(Channel::Speech)
            && let Some((s, out)) = &mut self.speech
        {
            match s.advance(now, out.as_mut()) {
                Ok(Some(said)) => {
                    if self.summary.phrases.push(said).is_err() {
                        self.summary.phrases_dropped += 1;
                    }
                }
                Ok(None) => {}
                Err(e) => self.note(Channel::Speech, Err(e)),
            }
        }
        Ok(())
    }

    fn on_frame(&mut self, frame: &Frame) {
        if let Some(s) = &mut self.events {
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
        if let Some(s) = &mut self.events {
            s.on_prediction(t_us, input, path, latency);
        }
        if let (Some((r, _)), Some(path), false) = (&mut self.haptic, path, self.paused)
            && let Some(side) = turn_ahead(input, path)
        {
            r.preview(t_us, side);
        }
    }

    /// Flushes every live channel; the first failure of the run, if any.
    fn flush(&mut self) -> io::Result<()> {
        if self.live(Channel::Log)
            && let Some(s) = &mut self.events
        {
            let r = s.flush();
            self.note(Channel::Log, r);
        }
        if self.live(Channel::Haptic)
            && let Some((_, out)) = &mut self.haptic
        {
            let r = out.flush();
            self.note(Channel::Haptic, r);
        }
        if self.live(Channel::Audio)
            && let Some((_, out)) = &mut self.audio
        {
            let r = out.flush();
            self.note(Channel::Audio, r);
        }
        if self.live(Channel::Speech)
            && let Some((_, out)) = &mut self.speech
        {
            let r = out.flush();
            self.note(Channel::Speech, r);
        }
        match &self.first_failure {
            Some(e) => Err(io::Error::new(e.kind(), e.to_string())),
            None => Ok(()),
        }
    }

    /// A safety channel (haptics or audio) still works, or none was built.
    fn alive(&self) -> bool {
        let (h, a) = (self.has(Channel::Haptic), self.has(Channel::Audio));
        !(h || a) || (h && self.live(Channel::Haptic)) || (a && self.live(Channel::Audio))
    }
}
