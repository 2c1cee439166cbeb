//! Motors on Linux sysfs PWM: `root/pwmchipN/pwmM/{period,duty_cycle,enable}`.
//!
//! Every file is opened once at start (exporting channels that are not yet
//! there), so a tick only writes a few digits with `pwrite` at offset 0 into
//! a stack buffer: no allocation, no open on the hot path, and only channels
//! whose duty changed are written. The root is configurable so tests can run
//! against a fake tree in a temporary directory.

use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

use crate::frame::Micros;
use crate::output::{MAX_MOTORS, MotorOut};

use serde::Deserialize;

use crate::check::{Invalid, in_range};

struct Channel {
    duty: File,
    enable: File,
    last_ns: Option<u32>,
}

pub struct SysfsPwm {
    channels: heapless::Vec<Channel, MAX_MOTORS>,
    period_ns: u32,
}

/// Writes `v` as decimal text with a newline at offset 0, trimming a regular file to it.
fn put(f: &File, v: u32) -> io::Result<()> {
    let mut buf = [0u8; 12];
    let mut cur = io::Cursor::new(&mut buf[..]);
    writeln!(cur, "{v}")?;
    let n = cur.position() as usize;
    f.write_all_at(&buf[..n], 0)?;
    // A real sysfs attribute takes each write as a whole; a plain file (the
    // test tree) would keep a longer old value's tail.
    let _ = f.set_len(n as u64);
    Ok(())
}

fn open_rw(p: &Path) -> io::Result<File> {
    OpenOptions::new()
        .write(true)
        .open(p)
        .map_err(|e| io::Error::new(e.kind(), format!("{}: {e}", p.display())))
}

impl SysfsPwm {
    /// Opens (exporting if needed) one channel per motor, sets the period,
    /// zero duty, and enables them.
    pub fn open(cfg: &PwmConfig) -> io::Result<Self> {
        let chip: PathBuf = cfg.root.join(format!("pwmchip{}", cfg.chip));
        if !chip.is_dir() {
            return Err(io::Error::new(
                io::ErrorKind::NotFound,
                format!("{}: no such PWM chip", chip.display()),
            ));
        }
        let mut channels = heapless::Vec::new();
        for &c in &cfg.channels {
            let dir = chip.join(format!("pwm{c}"));
            if !dir.is_dir() {
                put(&open_rw(&chip.join("export"))?, c)?;
            }
            // The kernel may need a moment to create an exported channel's files.
            let mut tries = 0;
            while !dir.join("duty_cycle").exists() && tries < 50 {
                std::thread::sleep(std::time::Duration::from_millis(2));
                tries += 1;
            }
            let duty = open_rw(&dir.join("duty_cycle"))?;
            // Duty must not exceed the period while the period changes.
            put(&duty, 0)?;
            put(&open_rw(&dir.join("period"))?, cfg.period_ns)?;
            let enable = open_rw(&dir.join("enable"))?;
            put(&enable, 1)?;
            if channels
                .push(Channel {
                    duty,
                    enable,
                    last_ns: Some(0),
                })
                .is_err()
            {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidInput,
                    "too many PWM channels",
                ));
            }
        }
        Ok(SysfsPwm {
            channels,
            period_ns: cfg.period_ns,
        })
    }

    /// Zero duty and disable every channel (end of run).
    pub(crate) fn stop(&mut self) -> io::Result<()> {
        for ch in &mut self.channels {
            put(&ch.duty, 0)?;
            put(&ch.enable, 0)?;
            ch.last_ns = None;
        }
        Ok(())
    }
}

impl MotorOut for SysfsPwm {
    fn set(&mut self, _t_us: Micros, levels: &[f32]) -> io::Result<()> {
        for (ch, &l) in self.channels.iter_mut().zip(levels) {
            let l = if l.is_finite() {
                l.clamp(0.0, 1.0)
            } else {
                0.0
            };
            let ns = (l as f64 * self.period_ns as f64).round() as u32;
            if ch.last_ns != Some(ns) {
                put(&ch.duty, ns)?;
                ch.last_ns = Some(ns);
            }
        }
        Ok(())
    }
}

impl Drop for SysfsPwm {
    fn drop(&mut self) {
        // Motors must not keep buzzing after the runtime is gone.
        if self.channels.iter().any(|c| c.last_ns.is_some()) {
            let _ = self.stop();
        }
    }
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

impl PwmConfig {
    /// One channel per motor, and a period a PWM chip can take.
    pub(crate) fn validate(&self, motors: u32) -> Result<(), Invalid> {
        if self.channels.len() != motors as usize {
            return Err(Invalid::new(
                "channels",
                format!(
                    "must list one channel per motor ({}), got {}",
                    motors,
                    self.channels.len()
                ),
            ));
        }
        in_range("period_ns", self.period_ns, 1000, 100_000_000)
    }
}

fn sys_pwm() -> PathBuf {
    PathBuf::from("/sys/class/pwm")
}

fn pwm_period() -> u32 {
    40_000
}
