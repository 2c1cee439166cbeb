//! Board profiles (`firmware-config/*.toml`) as typed, validated config.
//!
//! Each stage owns its section's type and range checks (`InputConfig`,
//! `WindowConfig`, `ArbiterConfig`, `CueConfig`, `OutputConfig` and
//! `UserConfig`, with the shared checks of `crate::check`); this module only
//! aggregates them: it parses the file once, rejects unknown keys and wrong
//! types, and turns every problem into one `ConfigError` naming the file and
//! the dotted key. It holds no stage's logic, and no stage imports it (only
//! the runtime, the tooling and the binaries do).

use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::check::{Invalid, in_range};
use crate::frame::Camera;
use crate::frame::validate::InputConfig;
use crate::guide::CueConfig;
use crate::output::{ControlConfig, OutputConfig, UserConfig};
use crate::window::WindowConfig;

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
    #[serde(default)]
    pub control: ControlConfig,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoardConfig {
    pub name: String,
    /// CPU cores the runtime may use (ingest on the first, predict+cues on the last).
    pub cores: Vec<usize>,
    /// Time from a frame's arrival to its cues, per prediction, in ms.
    pub frame_budget_ms: f32,
    /// Live runs lock the program's pages in memory at start (`mlockall`),
    /// so the code of a path first run in a fault (a reconnect, a FAIL) is
    /// not paged in at that moment: no page-fault stall on the fail-safe
    /// path, and a resident size that stays flat. Needs `LimitMEMLOCK` (or
    /// root); refused, the run says so once and goes on.
    #[serde(default)]
    pub lock_memory: bool,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[derive(Default)]
pub struct ModelConfig {
    /// Model file; a relative path is from the profile's own folder (so a
    /// profile and its model move together, and `/etc/egonav/board.toml`
    /// names its model absolutely).
    pub path: Option<PathBuf>,
    /// The people forecaster's model file (`egonav-train people-train`),
    /// resolved the same way; without one the planner forecasts the people
    /// around with constant velocity.
    pub people: Option<PathBuf>,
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
        crate::guide::window_fits(self.cues.ttc_window_s, self.input.max_fps)
            .map_err(|i| ("cues", i))?;
        self.output.validate()?;
        if let Some(r) = &self.output.robot {
            r.fits_gap(self.input.max_gap_ms)
                .map_err(|i| ("output.robot", i))?;
        }
        self.user.validate().map_err(|i| ("user", i))?;
        self.control.validate().map_err(|i| ("control", i))?;
        Ok(())
    }

    /// What the predictor must be (`predict::select` chooses it).
    pub fn predictor(&self, config_file: &Path) -> crate::predict::select::Wanted<'_> {
        crate::predict::select::Wanted {
            model: self.model_path(config_file),
            t_obs: self.window.t_obs,
            t_pred: self.window.t_pred,
            arbiter: &self.arbiter,
            cores: &self.board.cores,
            budget: std::time::Duration::from_secs_f32(self.board.frame_budget_ms / 1000.0),
            people: self.model.people.as_ref().map(|p| resolve(p, config_file)),
        }
    }

    /// The model path, a relative one resolved from the profile's folder.
    pub fn model_path(&self, config_file: &Path) -> Option<PathBuf> {
        self.model.path.as_ref().map(|p| resolve(p, config_file))
    }
}

/// A path from a profile: absolute, or relative to the profile's folder.
fn resolve(p: &Path, config_file: &Path) -> PathBuf {
    if p.is_absolute() {
        return p.to_path_buf();
    }
    config_file.parent().unwrap_or(Path::new(".")).join(p)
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
