//! Board profiles (`firmware-config/*.toml`) as typed, validated config.
//!
//! Each stage owns its section's type and range checks (`InputConfig`,
//! `WindowConfig`, `CueConfig`); this module parses the file once, rejects
//! unknown keys and wrong types, and turns every problem into one
//! `ConfigError` naming the file and the dotted key.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::frame::Camera;
use crate::frame::validate::InputConfig;
use crate::guide::CueConfig;
use crate::window::WindowConfig;

/// A range or consistency problem in one section, `key` relative to it.
#[derive(Debug, Clone, PartialEq)]
pub struct Invalid {
    pub key: &'static str,
    pub msg: String,
}

impl Invalid {
    pub fn new(key: &'static str, msg: impl Into<String>) -> Self {
        Invalid {
            key,
            msg: msg.into(),
        }
    }
}

/// Checks `lo <= v <= hi` for a config value.
pub fn in_range<T: PartialOrd + fmt::Display + Copy>(
    key: &'static str,
    v: T,
    lo: T,
    hi: T,
) -> Result<(), Invalid> {
    if v >= lo && v <= hi {
        Ok(())
    } else {
        Err(Invalid::new(
            key,
            format!("must be between {lo} and {hi}, got {v}"),
        ))
    }
}

/// The whole board profile.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub board: BoardConfig,
    #[serde(default)]
    pub camera: Camera,
    #[serde(default)]
    pub input: InputConfig,
    #[serde(default)]
    pub window: WindowConfig,
    #[serde(default)]
    pub model: ModelConfig,
    #[serde(default)]
    pub arbiter: crate::predict::arbiter::ArbiterConfig,
    #[serde(default)]
    pub cues: CueConfig,
    #[serde(default)]
    pub output: OutputConfig,
    #[serde(default)]
    pub user: UserConfig,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoardConfig {
    pub name: String,
    /// CPU cores the runtime may use (ingest on the first, predict+cues on the last).
    pub cores: Vec<usize>,
    /// Time from a frame's arrival to its cues, per prediction, in ms.
    pub frame_budget_ms: f32,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[derive(Default)]
pub struct ModelConfig {
    /// Model file, relative to the config file's folder's parent (the project root) when relative.
    pub path: Option<PathBuf>,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct OutputConfig {
    pub haptic: Option<HapticConfig>,
    pub audio: Option<AudioConfig>,
    pub speech: Option<SpeechConfig>,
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
    /// ON: the optional 60 ms front tick every 3 s.
    #[serde(default)]
    pub on_tick: bool,
    /// Linux sysfs PWM channels driving the motors (none: the log sink only).
    #[serde(default)]
    pub pwm: Option<PwmConfig>,
}

/// `/sys/class/pwm/pwmchipN/pwmM/{period,duty_cycle,enable}`, one channel per motor.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PwmConfig {
    #[serde(default = "sys_pwm")]
    pub root: PathBuf,
    #[serde(default)]
    pub chip: u32,
    /// PWM channel of each motor, in motor order.
    pub channels: Vec<u32>,
    /// PWM period, nanoseconds (default 40 µs: 25 kHz, above hearing).
    #[serde(default = "pwm_period")]
    pub period_ns: u32,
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

/// Text to speech: a command run per phrase on its own thread, or a log.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpeechConfig {
    /// Program given each phrase as its last argument (e.g. `espeak-ng`); none: phrases are logged.
    pub command: Option<String>,
    pub args: Vec<String>,
    /// Least time between two utterances, seconds.
    pub min_gap_s: f32,
    /// Least time before the same message again, seconds.
    pub same_gap_s: f32,
}

impl Default for SpeechConfig {
    fn default() -> Self {
        SpeechConfig {
            command: None,
            args: Vec::new(),
            min_gap_s: 5.0,
            same_gap_s: 15.0,
        }
    }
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
    pub verbosity: crate::render::Verbosity,
    /// A button replays the last phrase.
    pub repeat_last: bool,
    /// Start paused: outputs silent (the state machine still runs and logs).
    pub paused: bool,
}

impl Default for UserConfig {
    fn default() -> Self {
        UserConfig {
            haptic: true,
            audio: true,
            speech: true,
            intensity: 1.0,
            verbosity: crate::render::Verbosity::Normal,
            repeat_last: true,
            paused: false,
        }
    }
}

fn yes() -> bool {
    true
}

fn hundred() -> f32 {
    100.0
}

fn sys_pwm() -> PathBuf {
    PathBuf::from("/sys/class/pwm")
}

fn pwm_period() -> u32 {
    40_000
}

fn one() -> f32 {
    1.0
}

/// A config file that cannot be used: the file, the dotted key, what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    pub file: PathBuf,
    pub key: String,
    pub msg: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.key.is_empty() {
            write!(f, "{}: {}", self.file.display(), self.msg)
        } else {
            write!(
                f,
                "{}: key `{}`: {}",
                self.file.display(),
                self.key,
                self.msg
            )
        }
    }
}

impl std::error::Error for ConfigError {}

impl Config {
    /// Reads, parses and validates a board profile.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: path.to_owned(),
            key: String::new(),
            msg: format!("cannot read: {e}"),
        })?;
        Config::parse(&text, path)
    }

    /// Parses and validates a profile's text; `file` is only used in errors.
    pub fn parse(text: &str, file: &Path) -> Result<Config, ConfigError> {
        let err = |key: String, msg: String| ConfigError {
            file: file.to_owned(),
            key,
            msg,
        };
        let de = toml::Deserializer::parse(text)
            .map_err(|e| err(String::new(), one_line(&e.to_string())))?;
        let cfg: Config = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            let inner = e.into_inner();
            let msg = inner.message().to_string();
            // serde_path_to_error's path already ends in an unknown key's name.
            let key = match unknown_field(&msg) {
                Some(name) if path == "." || path.is_empty() => name.to_string(),
                _ => path,
            };
            let line = inner.span().map(|s| line_of(text, s.start));
            let msg = match line {
                Some(l) => format!("{} (line {l})", one_line(&msg)),
                None => one_line(&msg),
            };
            err(key, msg)
        })?;
        cfg.validate()
            .map_err(|(section, inv)| err(format!("{section}.{}", inv.key), inv.msg))?;
        Ok(cfg)
    }

    fn validate(&self) -> Result<(), (&'static str, Invalid)> {
        let b = &self.board;
        let board = |r: Result<(), Invalid>| r.map_err(|i| ("board", i));
        board(in_range("frame_budget_ms", b.frame_budget_ms, 1.0, 1000.0))?;
        if b.cores.is_empty() || b.cores.len() > 2 {
            return Err((
                "board",
                Invalid::new(
                    "cores",
                    format!("must list 1 or 2 cores, got {}", b.cores.len()),
                ),
            ));
        }
        let c = &self.camera;
        let cam = |r: Result<(), Invalid>| r.map_err(|i| ("camera", i));
        cam(in_range("width", c.width, 16, 8192))?;
        cam(in_range("height", c.height, 16, 8192))?;
        cam(in_range("fx", c.fx, 1.0, 1e5))?;
        cam(in_range("fy", c.fy, 1.0, 1e5))?;
        cam(in_range("cx", c.cx, 0.0, c.width as f32))?;
        cam(in_range("cy", c.cy, 0.0, c.height as f32))?;
        self.input.validate().map_err(|i| ("input", i))?;
        self.window.validate().map_err(|i| ("window", i))?;
        self.arbiter.validate().map_err(|i| ("arbiter", i))?;
        self.cues.validate().map_err(|i| ("cues", i))?;
        if let Some(h) = &self.output.haptic {
            let hap = |r: Result<(), Invalid>| r.map_err(|i| ("output.haptic", i));
            match h.layout {
                HapticLayout::Pair if h.motors != 2 => {
                    return Err((
                        "output.haptic",
                        Invalid::new(
                            "motors",
                            format!("layout \"pair\" has 2 motors, got {}", h.motors),
                        ),
                    ));
                }
                HapticLayout::Belt => hap(in_range("motors", h.motors, 3, 32))?,
                _ => {}
            }
            hap(in_range("intensity", h.intensity, 0.0, 1.0))?;
            hap(in_range("tick_hz", h.tick_hz, 10.0, 1000.0))?;
            if let Some(p) = &h.pwm {
                let pwm = |r: Result<(), Invalid>| r.map_err(|i| ("output.haptic.pwm", i));
                if p.channels.len() != h.motors as usize {
                    return Err((
                        "output.haptic.pwm",
                        Invalid::new(
                            "channels",
                            format!(
                                "must list one channel per motor ({}), got {}",
                                h.motors,
                                p.channels.len()
                            ),
                        ),
                    ));
                }
                pwm(in_range("period_ns", p.period_ns, 1000, 100_000_000))?;
            }
        }
        if let Some(a) = &self.output.audio {
            let au = |r: Result<(), Invalid>| r.map_err(|i| ("output.audio", i));
            au(in_range("sample_rate", a.sample_rate, 8000, 192_000))?;
            au(in_range("volume", a.volume, 0.0, 1.0))?;
            if a.player
                .as_ref()
                .is_some_and(|p| p.is_empty() || p[0].trim().is_empty())
            {
                return Err((
                    "output.audio",
                    Invalid::new("player", "must name a program, or be left out"),
                ));
            }
            if let Some(d) = &a.device
                && (d.trim().is_empty()
                    || d.trim() != d
                    || d.len() > 256
                    || d.chars().any(char::is_control))
            {
                return Err((
                    "output.audio",
                    Invalid::new(
                        "device",
                        format!(
                            "must be an ALSA device name (1 to 256 characters, no control \
                             characters or surrounding spaces), or be left out; got {d:?}"
                        ),
                    ),
                ));
            }
        }
        if let Some(sp) = &self.output.speech {
            let spk = |r: Result<(), Invalid>| r.map_err(|i| ("output.speech", i));
            spk(in_range("min_gap_s", sp.min_gap_s, 0.5, 60.0))?;
            spk(in_range("same_gap_s", sp.same_gap_s, sp.min_gap_s, 600.0))?;
            if sp.command.as_deref().is_some_and(|c| c.trim().is_empty()) {
                return Err((
                    "output.speech",
                    Invalid::new("command", "must name a program, or be left out"),
                ));
            }
        }
        let user = |r: Result<(), Invalid>| r.map_err(|i| ("user", i));
        user(in_range("intensity", self.user.intensity, 0.0, 1.0))?;
        Ok(())
    }

    /// The model path resolved against the project root (the config folder's parent).
    pub fn model_path(&self, config_file: &Path) -> Option<PathBuf> {
        let p = self.model.path.as_ref()?;
        if p.is_absolute() {
            return Some(p.clone());
        }
        let root = config_file
            .parent()
            .and_then(Path::parent)
            .unwrap_or(Path::new("."));
        Some(root.join(p))
    }
}

fn unknown_field(msg: &str) -> Option<&str> {
    let rest = msg.strip_prefix("unknown field `")?;
    rest.split('`').next()
}

fn line_of(text: &str, byte: usize) -> usize {
    text.as_bytes()[..byte.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}
