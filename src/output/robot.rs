//! A robot base as a sink (paper Section IV-F: the forecaster on a robot at
//! chest height): the guide's cue turned into a velocity command, and the
//! forecast path as waypoints, in the base frame (REP-103: x forward, y
//! left, z up), as JSON lines on a Unix socket, stdout or a file.
//!
//! The one safety rule: a command moves only while the guide points and its
//! newest frame is fresher than `stale_ms`; anything else is zero, never the
//! last command. It is checked on every `advance` (live every 50 ms), so
//! zero goes out even when no frame and no prediction come. A slow or absent
//! reader never blocks the runtime: each reader has a fixed buffer filled
//! with whole lines and drained by non-blocking writes; a line that does not
//! fit is dropped for that reader and counted. Lines are formatted into a
//! fixed buffer, so after start-up a line costs no allocation.

use std::fmt::{self, Write as _};
use std::fs::File;
use std::io::{self, Write};
use std::os::unix::fs::{FileTypeExt, PermissionsExt};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path as FsPath, PathBuf};
use std::time::{Duration, Instant};

use nalgebra::Point3;
use serde::Deserialize;

use crate::check::{Invalid, in_range};
use crate::frame::Micros;
use crate::geom::iso_of7;
use crate::guide::{CueEvent, CueState, Guide};
use crate::output::CueSink;
use crate::output::control::Action;
use crate::predict::{ModelInput, Path};

/// Readers a socket serves at once; one more is closed at once (counted).
pub const MAX_READERS: usize = 4;
/// Each reader's buffer: about 400 lines, 20 s of commands.
const READER_BUF: usize = 64 * 1024;
/// The longest line (a path line with 16 waypoints is under 700 bytes).
const LINE_MAX: usize = 2048;
/// Waypoints further than this are not sent (an insane path ends there).
const FAR_M: f32 = 1000.0;
/// How long the end of a run waits for readers to take what is buffered.
const DRAIN: Duration = Duration::from_secs(1);

/// `[output.robot]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// A Unix socket path the sink listens on (live runs), or "stdout".
    pub out: String,
    /// Most velocity lines per second while the command holds; a change of
    /// state or reason goes out at once.
    pub cmd_hz: f32,
    /// Forward speed when heading straight at the cue, m/s.
    pub linear_mps: f32,
    /// Angular speed per radian of bearing error, 1/s.
    pub angular_gain: f32,
    /// Angular speed limit, rad/s.
    pub max_angular_rps: f32,
    /// A frame older than this stops the robot, ms (below `[input] max_gap_ms`).
    pub stale_ms: u32,
    /// The base frame's name, written in every line.
    pub frame: String,
}

impl Default for RobotConfig {
    fn default() -> Self {
        RobotConfig {
            out: "/run/egonav/robot.sock".into(),
            cmd_hz: 20.0,
            linear_mps: 0.5,
            angular_gain: 1.5,
            max_angular_rps: 1.0,
            stale_ms: 250,
            frame: "base_link".into(),
        }
    }
}

/// What `stale_ms` must leave below `[input] max_gap_ms`: one live tick (50
/// ms) and as much again for scheduling.
pub(crate) const STALE_MARGIN_MS: u32 = 100;

impl RobotConfig {
    pub(crate) fn validate(&self) -> Result<(), Invalid> {
        if self.out.trim().is_empty() || self.out.chars().any(char::is_control) {
            return Err(Invalid::new(
                "out",
                format!("must be a socket path or \"stdout\", got {:?}", self.out),
            ));
        }
        in_range("cmd_hz", self.cmd_hz, 1.0, 100.0)?;
        in_range("linear_mps", self.linear_mps, 0.0, 3.0)?;
        in_range("angular_gain", self.angular_gain, 0.05, 20.0)?;
        in_range("max_angular_rps", self.max_angular_rps, 0.05, 6.0)?;
        in_range("stale_ms", self.stale_ms, 20, 5000)?;
        let name_ok = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '/';
        if self.frame.is_empty() || self.frame.len() > 64 || !self.frame.chars().all(name_ok) {
            return Err(Invalid::new(
                "frame",
                format!(
                    "must be 1 to 64 letters, digits, '_' or '/', got {:?}",
                    self.frame
                ),
            ));
        }
        Ok(())
    }

    /// `stale_ms` against the input's gap limit (the acceptance rule: zero
    /// within `max_gap_ms` of the last accepted frame).
    pub(crate) fn fits_gap(&self, max_gap_ms: u32) -> Result<(), Invalid> {
        if self.stale_ms.saturating_add(STALE_MARGIN_MS) > max_gap_ms {
            return Err(Invalid::new(
                "stale_ms",
                format!(
                    "must be at least {STALE_MARGIN_MS} ms below [input] max_gap_ms ({max_gap_ms}), got {}",
                    self.stale_ms
                ),
            ));
        }
        Ok(())
    }
}

/// Where the lines go.
pub enum RobotOut {
    /// Listen on this Unix socket path (a stale socket there is replaced).
    Socket(PathBuf),
    Stdout,
    /// A regular file (replays).
    File(PathBuf),
}

impl RobotOut {
    /// "stdout", else a socket path (the config's `out`).
    pub fn from_config(out: &str) -> RobotOut {
        if out == "stdout" {
            RobotOut::Stdout
        } else {
            RobotOut::Socket(PathBuf::from(out))
        }
    }

    /// "stdout", else a file path (`--robot-out`).
    pub fn from_flag(out: &FsPath) -> RobotOut {
        if out == FsPath::new("stdout") {
            RobotOut::Stdout
        } else {
            RobotOut::File(out.to_owned())
        }
    }

    pub fn is_stdout(&self) -> bool {
        matches!(self, RobotOut::Stdout)
    }
}

/// One velocity command in the base frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    /// m/s forward.
    pub linear_x: f32,
    /// rad/s, positive counter-clockwise (to the left).
    pub angular_z: f32,
    /// "guide" when moving; else why it is zero.
    pub reason: &'static str,
}

impl Command {
    const fn zero(reason: &'static str) -> Command {
        Command {
            linear_x: 0.0,
            angular_z: 0.0,
            reason,
        }
    }
    pub fn is_zero(&self) -> bool {
        self.linear_x == 0.0 && self.angular_z == 0.0
    }
}

/// Why a command is zero, besides a non-directional state (its name).
pub const PAUSED: &str = "paused";
pub const NO_INPUT: &str = "no input";
pub const STALE: &str = "stale input";
pub const NO_BEARING: &str = "no bearing";
pub const GUIDE: &str = "guide";
/// The last line of a run that ended while moving.
pub const END: &str = "end of run";

/// What the robot sink did over a run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RobotSummary {
    pub cmd_lines: u64,
    pub path_lines: u64,
    /// Lines dropped for a lagging reader (per reader, summed).
    pub dropped: u64,
    /// Lines still buffered when the run ended and no reader took them.
    pub unsent: u64,
    pub readers: u64,
    /// Readers closed at once: `MAX_READERS` already connected.
    pub refused: u64,
    /// Readers that went away (closed, or a write error).
    pub gone: u64,
    pub to: String,
}

impl fmt::Display for RobotSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "robot: {} lines to {} ({} velocity, {} path)",
            self.cmd_lines + self.path_lines,
            self.to,
            self.cmd_lines,
            self.path_lines
        )?;
        if self.readers > 0 || self.refused > 0 {
            write!(f, ", {} reader(s)", self.readers)?;
        }
        if self.refused > 0 {
            write!(f, ", {} refused (at most {MAX_READERS})", self.refused)?;
        }
        write!(
            f,
            ", {} dropped for a lagging reader",
            self.dropped + self.unsent
        )?;
        writeln!(f)
    }
}

/// A line being formatted (fixed capacity: formatting never allocates).
struct LineBuf {
    buf: [u8; LINE_MAX],
    len: usize,
}

impl fmt::Write for LineBuf {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let b = s.as_bytes();
        let end = self.len + b.len();
        if end > LINE_MAX {
            return Err(fmt::Error);
        }
        self.buf[self.len..end].copy_from_slice(b);
        self.len = end;
        Ok(())
    }
}

enum Conn {
    Stream(UnixStream),
    Stdout,
    File(File),
}

impl Conn {
    /// One write that never waits (a file is always ready).
    fn try_write(&mut self, b: &[u8]) -> io::Result<usize> {
        match self {
            Conn::Stream(s) => s.write(b),
            Conn::File(f) => f.write(b),
            Conn::Stdout => {
                let mut p = libc::pollfd {
                    fd: libc::STDOUT_FILENO,
                    events: libc::POLLOUT,
                    revents: 0,
                };
                // SAFETY: one valid pollfd, no timeout.
                let ready = unsafe { libc::poll(&mut p, 1, 0) };
                if ready < 0 {
                    return Err(io::Error::last_os_error());
                }
                if ready == 0 || p.revents & libc::POLLOUT == 0 {
                    if p.revents & (libc::POLLERR | libc::POLLHUP) != 0 {
                        return Err(io::Error::from(io::ErrorKind::BrokenPipe));
                    }
                    return Err(io::Error::from(io::ErrorKind::WouldBlock));
                }
                // Ready for writing means room for PIPE_BUF bytes in a pipe.
                let n = b.len().min(libc::PIPE_BUF);
                // SAFETY: `b` is valid for `n` bytes.
                let w = unsafe { libc::write(libc::STDOUT_FILENO, b.as_ptr().cast(), n) };
                if w < 0 {
                    Err(io::Error::last_os_error())
                } else {
                    Ok(w as usize)
                }
            }
        }
    }
}

/// One reader: its connection and its buffer of whole lines not yet written.
struct Slot {
    conn: Option<Conn>,
    buf: Box<[u8]>,
    start: usize,
    end: usize,
}

impl Slot {
    fn new() -> Slot {
        Slot {
            conn: None,
            buf: vec![0u8; READER_BUF].into_boxed_slice(),
            start: 0,
            end: 0,
        }
    }

    /// Writes what is buffered until the reader would block; false when the
    /// reader has gone (the slot is free again).
    fn pump(&mut self) -> bool {
        let Some(c) = &mut self.conn else {
            return true;
        };
        while self.start < self.end {
            match c.try_write(&self.buf[self.start..self.end]) {
                Ok(0) => return self.close(),
                Ok(n) => self.start += n,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(_) => return self.close(),
            }
        }
        if self.start == self.end {
            self.start = 0;
            self.end = 0;
        }
        true
    }

    fn close(&mut self) -> bool {
        self.conn = None;
        self.start = 0;
        self.end = 0;
        false
    }

    /// Queues a whole line, or drops it (false) when the reader lags.
    fn push(&mut self, line: &[u8]) -> bool {
        if self.buf.len() - (self.end - self.start) < line.len() {
            return false;
        }
        if self.end + line.len() > self.buf.len() {
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
        }
        self.buf[self.end..self.end + line.len()].copy_from_slice(line);
        self.end += line.len();
        true
    }

    fn buffered_lines(&self) -> u64 {
        self.buf[self.start..self.end]
            .iter()
            .filter(|&&b| b == b'\n')
            .count() as u64
    }
}

/// The readers: a listening socket's (up to `MAX_READERS`), or stdout, or a file.
struct Readers {
    listener: Option<UnixListener>,
    socket: Option<PathBuf>,
    slots: Vec<Slot>,
}

impl Readers {
    fn open(out: &RobotOut) -> Result<Readers, String> {
        let mut r = Readers {
            listener: None,
            socket: None,
            slots: Vec::new(),
        };
        match out {
            RobotOut::Socket(p) => {
                // A socket left by an earlier run is replaced; anything else is not touched.
                if let Ok(m) = std::fs::symlink_metadata(p) {
                    if !m.file_type().is_socket() {
                        return Err(format!(
                            "robot: {}: exists and is not a socket; not replaced",
                            p.display()
                        ));
                    }
                    let _ = std::fs::remove_file(p);
                }
                let l = UnixListener::bind(p)
                    .map_err(|e| format!("robot: {}: cannot listen: {e}", p.display()))?;
                l.set_nonblocking(true)
                    .map_err(|e| format!("robot: {}: {e}", p.display()))?;
                // Readers in the service's group (a ROS bridge) may connect.
                let _ = std::fs::set_permissions(p, std::fs::Permissions::from_mode(0o660));
                r.listener = Some(l);
                r.socket = Some(p.clone());
                r.slots = (0..MAX_READERS).map(|_| Slot::new()).collect();
            }
            RobotOut::Stdout => {
                let mut s = Slot::new();
                s.conn = Some(Conn::Stdout);
                r.slots.push(s);
            }
            RobotOut::File(p) => {
                let f = File::create(p)
                    .map_err(|e| format!("robot: {}: cannot create: {e}", p.display()))?;
                let mut s = Slot::new();
                s.conn = Some(Conn::File(f));
                r.slots.push(s);
            }
        }
        Ok(r)
    }

    /// Takes readers waiting on the socket.
    fn accept(&mut self, sum: &mut RobotSummary) {
        let Some(l) = &self.listener else {
            return;
        };
        while let Ok((s, _)) = l.accept() {
            match self.slots.iter_mut().find(|s| s.conn.is_none()) {
                Some(slot) if s.set_nonblocking(true).is_ok() => {
                    slot.conn = Some(Conn::Stream(s));
                    sum.readers += 1;
                }
                // Closed at once (dropped): every slot is taken.
                _ => sum.refused += 1,
            }
        }
    }

    fn send(&mut self, line: &[u8], sum: &mut RobotSummary) {
        self.accept(sum);
        for slot in &mut self.slots {
            if slot.conn.is_none() {
                continue;
            }
            if !slot.pump() {
                sum.gone += 1;
                continue;
            }
            if !slot.push(line) {
                sum.dropped += 1;
            }
            if !slot.pump() {
                sum.gone += 1;
            }
        }
    }

    /// End of the run: lets readers take what is buffered, for at most `DRAIN`.
    fn drain(&mut self, sum: &mut RobotSummary) {
        let until = Instant::now() + DRAIN;
        loop {
            let mut left = false;
            for slot in &mut self.slots {
                if !slot.pump() {
                    sum.gone += 1;
                }
                left |= slot.conn.is_some() && slot.end > slot.start;
            }
            if !left || Instant::now() >= until {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        for slot in &mut self.slots {
            if slot.conn.is_some() {
                sum.unsent += slot.buffered_lines();
            }
            if let Some(Conn::File(f)) = &mut slot.conn {
                let _ = f.flush();
            }
        }
    }
}

impl Drop for Readers {
    fn drop(&mut self) {
        if let Some(p) = &self.socket {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// The robot sink (see the module docs).
pub struct RobotSink {
    cfg: RobotConfig,
    stale_us: Micros,
    cmd_gap_us: Micros,
    paused: bool,
    readers: Readers,
    line: LineBuf,
    /// The command of the newest `advance`, and its state.
    cmd: Command,
    state: CueState,
    /// The guide's live bearing the command steers by, degrees (positive right).
    bearing: Option<f32>,
    /// Time, state and reason of the newest velocity line.
    sent: Option<(Micros, CueState, &'static str)>,
    sum: RobotSummary,
}

impl RobotSink {
    /// The sink on `out`; `paused` is the wearer's `[user] paused`.
    pub fn open(cfg: &RobotConfig, out: &RobotOut, paused: bool) -> Result<RobotSink, String> {
        let readers = Readers::open(out)?;
        let to = match out {
            RobotOut::Socket(p) => format!("socket {}", p.display()),
            RobotOut::Stdout => "stdout".into(),
            RobotOut::File(p) => p.display().to_string(),
        };
        Ok(RobotSink {
            cfg: cfg.clone(),
            stale_us: u64::from(cfg.stale_ms) * 1000,
            cmd_gap_us: (1e6 / f64::from(cfg.cmd_hz.max(1.0))) as Micros,
            paused,
            readers,
            line: LineBuf {
                buf: [0; LINE_MAX],
                len: 0,
            },
            cmd: Command::zero(NO_INPUT),
            state: CueState::Fail,
            bearing: None,
            sent: None,
            sum: RobotSummary {
                to,
                ..RobotSummary::default()
            },
        })
    }

    /// Guidance paused or resumed (a paused robot stands).
    pub fn set_paused(&mut self, paused: bool) {
        self.paused = paused;
    }

    pub fn summary(&self) -> &RobotSummary {
        &self.sum
    }

    /// The command the guide gives at `now`.
    pub fn command(&self, now: Micros, guide: &Guide) -> Command {
        if self.paused {
            return Command::zero(PAUSED);
        }
        let Some(last) = guide.last_frame_us() else {
            return Command::zero(NO_INPUT);
        };
        if now.saturating_sub(last) > self.stale_us {
            return Command::zero(STALE);
        }
        let state = guide.state();
        if !state.is_directional() {
            return Command::zero(state.name());
        }
        let Some(b) = guide.bearing_deg().filter(|b| b.is_finite()) else {
            return Command::zero(NO_BEARING);
        };
        steer(&self.cfg, b)
    }

    fn send_line(&mut self) {
        let n = self.line.len;
        self.readers.send(&self.line.buf[..n], &mut self.sum);
    }

    fn write_head(&mut self, t: Micros, kind: &str, age_us: Option<Micros>) -> fmt::Result {
        let c = self.cmd;
        self.line.len = 0;
        write!(
            self.line,
            "{{\"t\":{}.{:06},\"type\":\"{kind}\",\"frame\":\"{}\",\"state\":\"{}\",\"linear_x\":{:.3},\"angular_z\":{:.3},\"reason\":\"{}\"",
            t / 1_000_000,
            t % 1_000_000,
            self.cfg.frame,
            self.state.name(),
            unsigned_zero(c.linear_x),
            unsigned_zero(c.angular_z),
            c.reason
        )?;
        if kind == "cmd" {
            match self.bearing.filter(|_| !c.is_zero()) {
                Some(b) => write!(self.line, ",\"bearing_deg\":{:.2}", unsigned_zero(b)),
                None => self.line.write_str(",\"bearing_deg\":null"),
            }?;
            match age_us {
                Some(a) => write!(self.line, ",\"input_age_ms\":{}", a / 1000),
                None => self.line.write_str(",\"input_age_ms\":null"),
            }?;
        }
        Ok(())
    }
}

/// The proportional law: turn toward the bearing (degrees, positive right),
/// at the cruise speed scaled by the cosine of the error (none past 90°:
/// turn on the spot).
pub fn steer(cfg: &RobotConfig, bearing_deg: f32) -> Command {
    // REP-103: positive angular z is to the left, the bearing is positive right.
    let err = -bearing_deg.to_radians();
    let w = (cfg.angular_gain * err).clamp(-cfg.max_angular_rps, cfg.max_angular_rps);
    let v = cfg.linear_mps * err.cos().max(0.0);
    Command {
        linear_x: v,
        angular_z: w,
        reason: GUIDE,
    }
}

/// No "-0.000" in the lines.
fn unsigned_zero(v: f32) -> f32 {
    if v.abs() < 5e-4 { 0.0 } else { v }
}

impl CueSink for RobotSink {
    fn emit(&mut self, _ev: &CueEvent) -> io::Result<()> {
        Ok(())
    }

    /// The wearer's pause reaches the robot too: a paused robot stands.
    fn control(&mut self, now: Micros, action: Action, guide: &Guide) -> io::Result<()> {
        match action {
            Action::Pause => self.set_paused(true),
            Action::Resume => self.set_paused(false),
            Action::TogglePause => self.set_paused(!self.paused),
            _ => return Ok(()),
        }
        // Said at once, not at the next command's time.
        self.sent = None;
        self.advance(now, guide)
    }

    fn advance(&mut self, now: Micros, guide: &Guide) -> io::Result<()> {
        self.cmd = self.command(now, guide);
        self.state = guide.state();
        self.bearing = guide.bearing_deg();
        let due = match self.sent {
            None => true,
            Some((t, s, r)) => {
                s != self.state
                    || r != self.cmd.reason
                    || now.checked_sub(t).is_none_or(|d| d >= self.cmd_gap_us)
            }
        };
        if !due {
            return Ok(());
        }
        let age = guide.last_frame_us().map(|l| now.saturating_sub(l));
        if self.write_head(now, "cmd", age).is_ok() && self.line.write_str("}\n").is_ok() {
            self.send_line();
            self.sum.cmd_lines += 1;
            self.sent = Some((now, self.state, self.cmd.reason));
        }
        Ok(())
    }

    fn on_prediction(
        &mut self,
        t_us: Micros,
        input: &ModelInput,
        path: Option<&Path>,
        _latency: Duration,
    ) {
        if self.write_head(t_us, "path", None).is_err() {
            return;
        }
        let ok = write!(self.line, ",\"dt_s\":{:.3},\"waypoints\":[", input.dt).is_ok()
            && self.waypoints(input, path).is_ok()
            && self.line.write_str("]}\n").is_ok();
        if ok {
            self.send_line();
            self.sum.path_lines += 1;
        }
    }

    /// The end of the run: a robot left moving gets a zero command, then
    /// the readers take what is buffered.
    fn flush(&mut self) -> io::Result<()> {
        if let Some((t, _, _)) = self.sent.filter(|_| !self.cmd.is_zero()) {
            self.cmd = Command::zero(END);
            if self.write_head(t, "cmd", None).is_ok() && self.line.write_str("}\n").is_ok() {
                self.send_line();
                self.sum.cmd_lines += 1;
            }
        }
        self.readers.drain(&mut self.sum);
        Ok(())
    }
}

impl RobotSink {
    /// The path's positions in the base frame at the newest observed tick
    /// (where the robot is now), metres; none while the command is zero, so
    /// a consumer that follows waypoints stops too.
    fn waypoints(&mut self, input: &ModelInput, path: Option<&Path>) -> fmt::Result {
        let (Some(path), Some(last), false) = (path, input.observed().last(), self.cmd.is_zero())
        else {
            return Ok(());
        };
        let to_base = iso_of7(last).inverse();
        for (k, p) in path.poses().iter().enumerate() {
            // Camera axes (x right, y down, z forward) to REP-103 (x forward, y left).
            let q = to_base * Point3::new(p[0], p[1], p[2]);
            let (x, y) = (q.z, -q.x);
            if !(x.is_finite() && y.is_finite()) || x.abs() > FAR_M || y.abs() > FAR_M {
                break;
            }
            if k > 0 {
                self.line.write_str(",")?;
            }
            write!(
                self.line,
                "[{:.3},{:.3}]",
                unsigned_zero(x),
                unsigned_zero(y)
            )?;
        }
        Ok(())
    }
}
