//! From the config's `[output.*]` and `[user]` sections to the running
//! outputs: which renderers, on which devices, for a live run or a replay.
//! The binary asks for what a config names; the choices live here.

use std::fs::File;
use std::io::{self, BufWriter, LineWriter, Write};
use std::path::Path;

use serde::Deserialize;

use crate::check::{Invalid, in_range};
#[cfg(feature = "alsa")]
use crate::output::alsa::AlsaSink;
use crate::output::control::ControlConfig;
use crate::output::fanout::Channel;
use crate::output::log::SpeechLog;
use crate::output::pace::{BudgetConfig, HeartbeatConfig};
use crate::output::player::PipePlayer;
use crate::output::pwm::SysfsPwm;
use crate::output::robot::{RobotConfig, RobotOut, RobotSink};
use crate::output::tts::SpeechCommand;
use crate::output::wav::WavWriter;
use crate::output::{
    AudioConfig, AudioOut, AudioRenderer, CueSink, HapticConfig, HapticRenderer, JsonLines,
    Outputs, PlotRecorder, Speaker, SpeechConfig, Verbosity, find_program,
};

#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct OutputConfig {
    pub haptic: Option<HapticConfig>,
    pub audio: Option<AudioConfig>,
    pub speech: Option<SpeechConfig>,
    pub robot: Option<RobotConfig>,
    pub heartbeat: HeartbeatConfig,
    pub budget: BudgetConfig,
}

/// `[user]`: what the wearer may change (the on-axis width is `cues.on_axis_deg`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UserConfig {
    /// Channels on or off.
    pub haptic: bool,
    pub audio: bool,
    pub speech: bool,
    /// Scales haptic intensity and audio volume, [0, 1].
    pub intensity: f32,
    pub verbosity: Verbosity,
    /// A button replays the last phrase.
    pub repeat_last: bool,
    /// Start paused, as the `pause` control: outputs silent but for the
    /// alarms `[control]` keeps on (the state machine still runs and logs).
    pub paused: bool,
}

impl Default for UserConfig {
    fn default() -> Self {
        UserConfig {
            haptic: true,
            audio: true,
            speech: true,
            intensity: 1.0,
            verbosity: Verbosity::Normal,
            repeat_last: true,
            paused: false,
        }
    }
}

impl OutputConfig {
    /// Each device section, with the dotted section of a problem.
    pub(crate) fn validate(&self) -> Result<(), (&'static str, Invalid)> {
        if let Some(h) = &self.haptic {
            h.validate()?;
        }
        if let Some(a) = &self.audio {
            a.validate().map_err(|i| ("output.audio", i))?;
        }
        if let Some(sp) = &self.speech {
            sp.validate().map_err(|i| ("output.speech", i))?;
        }
        if let Some(r) = &self.robot {
            r.validate().map_err(|i| ("output.robot", i))?;
        }
        self.heartbeat
            .validate()
            .map_err(|i| ("output.heartbeat", i))?;
        self.budget.validate().map_err(|i| ("output.budget", i))?;
        Ok(())
    }
}

impl UserConfig {
    pub(crate) fn validate(&self) -> Result<(), Invalid> {
        in_range("intensity", self.intensity, 0.0, 1.0)
    }
}

/// The wearer's outputs the config and flags ask for: audio to a WAV file
/// (`audio_out`, replay), haptics on sysfs PWM and speech through its command
/// (`live` only, so a replay on a desk drives no hardware), cue events to
/// `events` (named `log_name` in messages); `ctl`: what the wearer's
/// controls do. Live, when the config has both haptics and audio and the
/// wearer turned one off, that one is built on standby: it plays only if
/// the other fails.
pub fn build(
    out: &OutputConfig,
    u: &UserConfig,
    ctl: &ControlConfig,
    live: bool,
    events: impl CueSink + Send + 'static,
    log_name: &str,
    audio_out: Option<&Path>,
) -> Result<Outputs, String> {
    let mut outs = Outputs::new()
        .with_events(events)
        .named(Channel::Log, format!("cue log {log_name}"))
        .paused(u.paused);
    if let Some(p) = audio_out {
        let (rate, volume) = out
            .audio
            .as_ref()
            .map_or((16_000, 0.7), |a| (a.sample_rate, a.volume));
        let wav = WavWriter::create(p, rate)
            .map_err(|e| format!("{}: cannot create: {e}", p.display()))?;
        outs = outs
            .with_audio(audio_renderer(rate, volume, &out.heartbeat), wav)
            .named(Channel::Audio, format!("audio {}", p.display()));
    }
    if live {
        let (haptic, audio) = (live_haptic(out, u), live_audio_wanted(out, u));
        if let Some((a, standby)) = out.audio.as_ref().zip(audio) {
            outs = live_audio(outs, a, &out.heartbeat, standby)?;
        }
        if let Some((h, standby)) = out.haptic.as_ref().zip(haptic)
            && let Some(pwm) = &h.pwm
        {
            let dev = SysfsPwm::open(pwm).map_err(|e| format!("haptics: {e}"))?;
            // At its own intensity: the wearer's scales it in `Outputs`.
            let r = with_beat(HapticRenderer::new(h), &out.heartbeat);
            outs = if standby {
                outs.with_haptic_standby(r, dev)
            } else {
                outs.with_haptic(r, dev)
            }
            .named(Channel::Haptic, format!("haptics {}", pwm.root.display()));
        }
        outs = outs.settle_standby();
        if let Some(sp) = out.speech.as_ref().filter(|_| u.speech) {
            outs = live_speech(outs, sp, u, &out.budget)?;
        }
    } else if let Some(sp) = out.speech.as_ref().filter(|_| u.speech) {
        // A replay says nothing aloud; the summary lists what would have been said.
        outs = outs.with_speech(speaker(sp, u, &out.budget), SpeechLog::new(io::sink()));
    }
    Ok(outs
        .with_controls(ctl, u.intensity, u.repeat_last)
        .with_change_budget(out.budget.changes_per_min))
}

/// The audio renderer at its own volume (the wearer's intensity scales it
/// in `Outputs`), with the heartbeat when `[output.heartbeat] audio`.
fn audio_renderer(rate: u32, volume: f32, hb: &HeartbeatConfig) -> AudioRenderer {
    let r = AudioRenderer::new(rate, volume);
    if hb.audio {
        r.with_heartbeat(hb.period_us())
    } else {
        r
    }
}

/// The haptic heartbeat when `[output.heartbeat] haptic`.
fn with_beat(r: HapticRenderer, hb: &HeartbeatConfig) -> HapticRenderer {
    if hb.haptic {
        r.with_heartbeat(hb.period_us())
    } else {
        r
    }
}

fn speaker(sp: &SpeechConfig, u: &UserConfig, b: &BudgetConfig) -> Speaker {
    Speaker::new(u.verbosity, sp.limits()).with_budget(b.phrases_per_min)
}

/// Live haptics: None (not built), or whether on standby (the wearer has
/// them off, audio on, and the config has both).
fn live_haptic(out: &OutputConfig, u: &UserConfig) -> Option<bool> {
    let pwm = out.haptic.as_ref().is_some_and(|h| h.pwm.is_some());
    match (pwm, u.haptic) {
        (false, _) => None,
        (true, true) => Some(false),
        (true, false) => (u.audio && out.audio.is_some()).then_some(true),
    }
}

/// Live audio: as `live_haptic`, the other way round.
fn live_audio_wanted(out: &OutputConfig, u: &UserConfig) -> Option<bool> {
    let pwm = out.haptic.as_ref().is_some_and(|h| h.pwm.is_some());
    match (out.audio.is_some(), u.audio) {
        (false, _) => None,
        (true, true) => Some(false),
        (true, false) => (u.haptic && pwm).then_some(true),
    }
}

/// The cue event log (JSON lines) to `path` or stdout, and its name for
/// messages: line-buffered in paced runs (`live`: live and `--realtime`), so
/// each cue is out at once, also into a pipe; block-buffered in a fast replay.
pub fn event_log(
    path: Option<&Path>,
    live: bool,
) -> Result<(JsonLines<Box<dyn Write + Send>>, String), String> {
    let w: Box<dyn Write + Send> = match path {
        Some(p) => match File::create(p) {
            Ok(f) if live => Box::new(LineWriter::new(f)),
            Ok(f) => Box::new(BufWriter::new(f)),
            Err(e) => return Err(format!("{}: cannot create: {e}", p.display())),
        },
        None if live => Box::new(LineWriter::new(io::stdout())),
        None => Box::new(BufWriter::new(io::stdout())),
    };
    let name = path.map_or("stdout".to_string(), |p| p.display().to_string());
    Ok((JsonLines::new(w), name))
}

/// The haptic renderer at the config's intensity scaled by the wearer's
/// (the closed loop's felt cues; the board's scale lives in `Outputs`).
#[cfg(feature = "data")]
pub(crate) fn haptic_renderer(h: &HapticConfig, u: &UserConfig) -> HapticRenderer {
    let mut r = HapticRenderer::new(h);
    r.set_intensity(h.intensity * u.intensity);
    r
}

/// The robot sink: live, on `[output.robot] out` when the section is there;
/// in a replay, on `--robot-out` (a file or "stdout") with the section's
/// speeds and gains, or the defaults. None when neither asks for it.
pub fn robot(
    out: &OutputConfig,
    u: &UserConfig,
    live: bool,
    flag: Option<&Path>,
) -> Result<Option<RobotSink>, String> {
    let to = match (flag, &out.robot) {
        (Some(p), _) => RobotOut::from_flag(p),
        (None, Some(r)) if live => RobotOut::from_config(&r.out),
        _ => return Ok(None),
    };
    let cfg = out.robot.clone().unwrap_or_default();
    RobotSink::open(&cfg, &to, u.paused).map(Some)
}

/// Whether the robot's lines go to stdout (the cue log must then go elsewhere).
pub fn robot_on_stdout(out: &OutputConfig, live: bool, flag: Option<&Path>) -> bool {
    match (flag, &out.robot) {
        (Some(p), _) => RobotOut::from_flag(p).is_stdout(),
        (None, Some(r)) if live => RobotOut::from_config(&r.out).is_stdout(),
        _ => false,
    }
}

/// The replay picture's recorder: two hours of walk; beyond that the
/// picture keeps the first two.
pub fn plot_recorder() -> PlotRecorder {
    PlotRecorder::with_capacity_s(7200)
}

/// The watchdog's own handle on the motors (live runs with haptics on PWM):
/// a stuck predict thread cannot stop a direction it left on, the watchdog can.
pub fn watchdog_motors(out: &OutputConfig, u: &UserConfig, live: bool) -> Option<SysfsPwm> {
    match &out.haptic {
        Some(_) if live && live_haptic(out, u).is_some() => out
            .haptic
            .as_ref()?
            .pwm
            .as_ref()
            .and_then(|p| SysfsPwm::open(p).ok()),
        _ => None,
    }
}

/// Live speech: the configured program (a missing one is one line, and the
/// run goes on without speech), or the phrases logged on stderr.
fn live_speech(
    outs: Outputs,
    sp: &SpeechConfig,
    u: &UserConfig,
    b: &BudgetConfig,
) -> Result<Outputs, String> {
    let speaker = speaker(sp, u, b);
    Ok(match &sp.command {
        Some(cmd) if !find_program(cmd) => {
            crate::log::warning!("speech: `{cmd}` not found; running without speech");
            outs.off(format!("speech (`{cmd}` not found)"))
        }
        Some(cmd) => {
            let tts =
                SpeechCommand::spawn(cmd, &sp.args).map_err(|e| format!("speech: {cmd}: {e}"))?;
            outs.with_speech(speaker, tts)
                .named(Channel::Speech, format!("speech {cmd}"))
        }
        // No program: the phrases are logged on stderr.
        None => outs.with_speech(speaker, SpeechLog::new(io::stderr())),
    })
}

fn add_audio(
    out: Outputs,
    r: AudioRenderer,
    dev: impl AudioOut + Send + 'static,
    standby: bool,
) -> Outputs {
    if standby {
        out.with_audio_standby(r, dev)
    } else {
        out.with_audio(r, dev)
    }
}

/// Live sound: the ALSA device when the build has the `alsa` feature and the
/// config names one (a device that cannot be opened is one line, and the run
/// goes on without sound), else the player program, else none.
fn live_audio(
    out: Outputs,
    a: &AudioConfig,
    hb: &HeartbeatConfig,
    standby: bool,
) -> Result<Outputs, String> {
    let renderer = audio_renderer(a.sample_rate, a.volume, hb);
    #[cfg(feature = "alsa")]
    if let Some(d) = &a.device {
        return Ok(match AlsaSink::open(d, a.sample_rate) {
            Ok(dev) => add_audio(out, renderer, dev, standby),
            Err(e) => {
                crate::log::error!("audio: {e}; running without sound");
                out
            }
        });
    }
    #[cfg(not(feature = "alsa"))]
    if a.device.is_some() {
        let (level, then) = if a.player.is_some() {
            (crate::log::Level::Warning, "playing through `player`")
        } else {
            (crate::log::Level::Error, "running without sound")
        };
        crate::log::line(
            level,
            format_args!(
                "audio: `[output.audio] device` needs a build with the `alsa` feature; {then}"
            ),
        );
    }
    match a.player.as_deref() {
        Some([prog, ..]) if !find_program(prog) => {
            crate::log::error!("audio: player `{prog}` not found; running without sound");
            Ok(out.off(format!("audio (player `{prog}` not found)")))
        }
        Some(argv) => {
            let dev = PipePlayer::spawn(argv).map_err(|e| format!("audio: {e}"))?;
            Ok(add_audio(out, renderer, dev, standby)
                .named(Channel::Audio, format!("audio player {}", argv.join(" "))))
        }
        None => Ok(out),
    }
}
