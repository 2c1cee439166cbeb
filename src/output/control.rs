//! What the wearer can do while walking (`[control]`): the actions, their
//! one-line text form (the control socket, `egonav ctl`, replay's
//! `--controls`, GPIO buttons all speak it), and what stays on while paused.
//! An `Action` is a small `Copy` value, so it crosses to the predict thread
//! and is applied there without allocation (`CueSink::control`).

use std::fmt;
use std::path::PathBuf;

use serde::Deserialize;

use crate::check::{Invalid, in_range};
use crate::frame::Micros;
use crate::guide::{CueState, Guide};
use crate::output::Verbosity;
use crate::output::playing::freshness;

/// One control action.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    Pause,
    Resume,
    /// Pause or resume, whichever is not the case (one button).
    TogglePause,
    Mute,
    Unmute,
    ToggleMute,
    /// The last cue again (its pattern from the start) and the last phrase.
    Repeat,
    IntensityUp,
    IntensityDown,
    /// A verbosity level, or the next one (None: off → alarms → normal → verbose → off).
    Verbosity(Option<Verbosity>),
    /// "Where am I heading?": the cued direction in words, or "no direction".
    Heading,
}

/// The action words, as the error reply lists them.
pub const ACTIONS: &str = "pause, resume, toggle-pause, mute, unmute, toggle-mute, repeat, \
     intensity up, intensity down, verbosity [off|alarms|normal|verbose], heading";

impl Action {
    /// Parses one line: words separated by spaces (or `-`), any case.
    pub fn parse(line: &str) -> Result<Action, String> {
        let mut buf = [""; 3];
        let mut n = 0;
        for w in line.split(|c: char| c.is_whitespace() || c == '-' || c == '_') {
            if w.is_empty() {
                continue;
            }
            if n == buf.len() {
                return Err(unknown(line));
            }
            buf[n] = w;
            n += 1;
        }
        let lower = |s: &str, want: &str| s.eq_ignore_ascii_case(want);
        let a = match &buf[..n] {
            [w] if lower(w, "pause") => Action::Pause,
            [w] if lower(w, "resume") => Action::Resume,
            [t, w] if lower(t, "toggle") && lower(w, "pause") => Action::TogglePause,
            [w] if lower(w, "mute") => Action::Mute,
            [w] if lower(w, "unmute") => Action::Unmute,
            [t, w] if lower(t, "toggle") && lower(w, "mute") => Action::ToggleMute,
            [w] if lower(w, "repeat") => Action::Repeat,
            [i, d] if lower(i, "intensity") && lower(d, "up") => Action::IntensityUp,
            [i, d] if lower(i, "intensity") && lower(d, "down") => Action::IntensityDown,
            [v] if lower(v, "verbosity") => Action::Verbosity(None),
            [v, l] if lower(v, "verbosity") => {
                let level = match l.to_ascii_lowercase().as_str() {
                    "off" => Verbosity::Off,
                    "alarms" => Verbosity::Alarms,
                    "normal" => Verbosity::Normal,
                    "verbose" => Verbosity::Verbose,
                    _ => return Err(unknown(line)),
                };
                Action::Verbosity(Some(level))
            }
            [w] if lower(w, "heading") => Action::Heading,
            _ => return Err(unknown(line)),
        };
        Ok(a)
    }

    /// Its canonical text (what `parse` reads back, the reply and the log say).
    pub fn name(self) -> &'static str {
        match self {
            Action::Pause => "pause",
            Action::Resume => "resume",
            Action::TogglePause => "toggle-pause",
            Action::Mute => "mute",
            Action::Unmute => "unmute",
            Action::ToggleMute => "toggle-mute",
            Action::Repeat => "repeat",
            Action::IntensityUp => "intensity up",
            Action::IntensityDown => "intensity down",
            Action::Verbosity(None) => "verbosity",
            Action::Verbosity(Some(Verbosity::Off)) => "verbosity off",
            Action::Verbosity(Some(Verbosity::Alarms)) => "verbosity alarms",
            Action::Verbosity(Some(Verbosity::Normal)) => "verbosity normal",
            Action::Verbosity(Some(Verbosity::Verbose)) => "verbosity verbose",
            Action::Heading => "heading",
        }
    }
}

impl fmt::Display for Action {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

fn unknown(line: &str) -> String {
    let shown: String = line.trim().chars().take(40).collect();
    format!("unknown action {shown:?}; actions: {ACTIONS}")
}

/// `[control]`: the local control channel and what a pause leaves on.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// The control socket of live runs (a Unix socket, mode 0600); `""`: none.
    pub socket: PathBuf,
    /// STOP still plays while paused or muted.
    pub keep_stop: bool,
    /// FAIL still plays while paused or muted.
    pub keep_fail: bool,
    /// How much `intensity up` / `down` changes `[user] intensity`.
    pub intensity_step: f32,
    /// GPIO buttons: a line of a GPIO chip per action.
    pub gpio: Vec<GpioButton>,
}

/// The packaged service's socket.
pub const DEFAULT_SOCKET: &str = "/run/egonav/control.sock";

impl Default for ControlConfig {
    fn default() -> Self {
        ControlConfig {
            socket: PathBuf::from(DEFAULT_SOCKET),
            keep_stop: true,
            keep_fail: true,
            intensity_step: 0.25,
            gpio: Vec::new(),
        }
    }
}

/// `[[control.gpio]]`: a button on line `line` of `/dev/gpiochip<chip>`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpioButton {
    #[serde(default)]
    pub chip: u32,
    pub line: u32,
    /// The action's text, as on the socket (e.g. `"toggle-pause"`).
    pub action: String,
    /// The button pulls the line low when pressed (the usual pull-up wiring).
    #[serde(default = "yes")]
    pub active_low: bool,
}

fn yes() -> bool {
    true
}

impl ControlConfig {
    pub(crate) fn validate(&self) -> Result<(), Invalid> {
        in_range("intensity_step", self.intensity_step, 0.01, 1.0)?;
        let s = self.socket.as_os_str();
        if s.len() > 100 {
            // sun_path holds 108 bytes.
            return Err(Invalid::new(
                "socket",
                "a Unix socket path must be under 100 bytes",
            ));
        }
        for (i, b) in self.gpio.iter().enumerate() {
            if let Err(e) = Action::parse(&b.action) {
                return Err(Invalid::new("gpio", format!("entry {}: {e}", i + 1)));
            }
            in_range("gpio line", b.line, 0, 511)?;
            in_range("gpio chip", b.chip, 0, 63)?;
            if self.gpio[..i]
                .iter()
                .any(|o| o.chip == b.chip && o.line == b.line)
            {
                return Err(Invalid::new(
                    "gpio",
                    format!(
                        "entry {}: chip {} line {} is listed twice",
                        i + 1,
                        b.chip,
                        b.line
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The socket to listen on, if any.
    pub fn socket(&self) -> Option<&std::path::Path> {
        (!self.socket.as_os_str().is_empty()).then_some(self.socket.as_path())
    }

    /// The buttons as (chip, line, active_low, action), checked by `validate`.
    pub fn buttons(&self) -> impl Iterator<Item = (u32, u32, bool, Action)> + '_ {
        self.gpio.iter().filter_map(|b| {
            Action::parse(&b.action)
                .ok()
                .map(|a| (b.chip, b.line, b.active_low, a))
        })
    }
}

/// What a renderer may play: everything, or (paused, muted) only the
/// alarms the config keeps on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Gate {
    pub quiet: bool,
    pub keep_stop: bool,
    pub keep_fail: bool,
}

impl Gate {
    pub(crate) fn allows(self, s: CueState) -> bool {
        !self.quiet
            || (s == CueState::Stop && self.keep_stop)
            || (s == CueState::Fail && self.keep_fail)
    }
}

/// The next verbosity of the cycle.
pub(crate) fn next_verbosity(v: Verbosity) -> Verbosity {
    match v {
        Verbosity::Off => Verbosity::Alarms,
        Verbosity::Alarms => Verbosity::Normal,
        Verbosity::Normal => Verbosity::Verbose,
        Verbosity::Verbose => Verbosity::Off,
    }
}

/// The answer to "where am I heading?": the cued bearing as a clock hour
/// (12 ahead, 3 right), or "no direction".
pub fn heading_phrase(bearing_deg: Option<f32>) -> &'static str {
    const HOURS: [&str; 12] = [
        "heading 12 o'clock",
        "heading 1 o'clock",
        "heading 2 o'clock",
        "heading 3 o'clock",
        "heading 4 o'clock",
        "heading 5 o'clock",
        "heading 6 o'clock",
        "heading 7 o'clock",
        "heading 8 o'clock",
        "heading 9 o'clock",
        "heading 10 o'clock",
        "heading 11 o'clock",
    ];
    match bearing_deg.filter(|b| b.is_finite()) {
        Some(b) => HOURS[((b.rem_euclid(360.0) / 30.0).round() as usize) % 12],
        None => NO_DIRECTION,
    }
}

pub const NO_DIRECTION: &str = "no direction";

/// The heading the guide cues at `now`: only a direction shown from fresh
/// input (the renderers' own fade limit), never one from stale input.
pub(crate) fn heading(now: Micros, guide: &Guide) -> &'static str {
    let fresh = freshness(now, guide.last_frame_us()) > 0.0;
    heading_phrase(guide.bearing_deg().filter(|_| fresh))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_action_reads_back_from_its_name() {
        let all = [
            Action::Pause,
            Action::Resume,
            Action::TogglePause,
            Action::Mute,
            Action::Unmute,
            Action::ToggleMute,
            Action::Repeat,
            Action::IntensityUp,
            Action::IntensityDown,
            Action::Verbosity(None),
            Action::Verbosity(Some(Verbosity::Off)),
            Action::Verbosity(Some(Verbosity::Alarms)),
            Action::Verbosity(Some(Verbosity::Normal)),
            Action::Verbosity(Some(Verbosity::Verbose)),
            Action::Heading,
        ];
        for a in all {
            assert_eq!(Action::parse(a.name()), Ok(a), "{a}");
        }
        assert_eq!(Action::parse("  Intensity-UP "), Ok(Action::IntensityUp));
        assert_eq!(Action::parse("toggle_pause"), Ok(Action::TogglePause));
        for bad in [
            "",
            "x",
            "pause now",
            "intensity",
            "verbosity loud",
            "a b c d",
        ] {
            let e = Action::parse(bad).unwrap_err();
            assert!(e.starts_with("unknown action"), "{bad}: {e}");
            assert!(e.contains("actions: pause, resume"), "{e}");
        }
    }

    #[test]
    fn headings_are_clock_hours_and_none_is_no_direction() {
        assert_eq!(heading_phrase(Some(0.0)), "heading 12 o'clock");
        assert_eq!(heading_phrase(Some(89.0)), "heading 3 o'clock");
        assert_eq!(heading_phrase(Some(-90.0)), "heading 9 o'clock");
        assert_eq!(heading_phrase(Some(-14.0)), "heading 12 o'clock");
        assert_eq!(heading_phrase(Some(-16.0)), "heading 11 o'clock");
        assert_eq!(heading_phrase(Some(180.0)), "heading 6 o'clock");
        assert_eq!(heading_phrase(None), NO_DIRECTION);
        assert_eq!(heading_phrase(Some(f32::NAN)), NO_DIRECTION);
    }

    #[test]
    fn the_gate_keeps_only_the_alarms_it_is_told_to() {
        let open = Gate::default();
        assert!(CueState::ALL.iter().all(|&s| open.allows(s)));
        let paused = Gate {
            quiet: true,
            keep_stop: true,
            keep_fail: false,
        };
        for &s in &CueState::ALL {
            assert_eq!(paused.allows(s), s == CueState::Stop, "{s:?}");
        }
    }

    #[test]
    fn gpio_buttons_need_a_known_action_and_a_line_of_their_own() {
        let mut c = ControlConfig {
            gpio: vec![
                GpioButton {
                    chip: 0,
                    line: 17,
                    action: "toggle-pause".into(),
                    active_low: true,
                },
                GpioButton {
                    chip: 0,
                    line: 27,
                    action: "repeat".into(),
                    active_low: true,
                },
            ],
            ..ControlConfig::default()
        };
        assert!(c.validate().is_ok());
        let got: Vec<_> = c.buttons().collect();
        assert_eq!(
            got,
            vec![
                (0, 17, true, Action::TogglePause),
                (0, 27, true, Action::Repeat)
            ]
        );
        c.gpio[1].line = 17;
        assert!(c.validate().unwrap_err().msg.contains("listed twice"));
        c.gpio[1].line = 27;
        c.gpio[1].action = "jump".into();
        assert!(
            c.validate()
                .unwrap_err()
                .msg
                .contains("entry 2: unknown action")
        );
    }
}
