//! Validation of decoded frames, once, at the boundary.
//!
//! STUB: interface fixed, body to be written.

use serde::Deserialize;

use crate::config::Invalid;
use crate::frame::{Camera, Frame, Micros};

/// `[input]` section: what counts as a broken or degraded input stream.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InputConfig {
    /// A gap between frames longer than this flags a time jump (the window restarts).
    pub max_gap_ms: u32,
    /// A pose step faster than this flags a pose jump (SLAM relocalisation).
    pub max_speed_mps: f32,
    /// |‖q‖ − 1| above this is an error; below it the quaternion is renormalised.
    pub quaternion_tolerance: f32,
}

impl Default for InputConfig {
    fn default() -> Self {
        InputConfig {
            max_gap_ms: 500,
            max_speed_mps: 5.0,
            quaternion_tolerance: 0.01,
        }
    }
}

impl InputConfig {
    pub fn validate(&self) -> Result<(), Invalid> {
        crate::config::in_range("max_gap_ms", self.max_gap_ms, 50, 10_000)?;
        crate::config::in_range("max_speed_mps", self.max_speed_mps, 0.5, 50.0)?;
        crate::config::in_range("quaternion_tolerance", self.quaternion_tolerance, 1e-6, 0.5)?;
        Ok(())
    }
}

/// Flags on an accepted frame that is not fully trustworthy.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Quality(pub u8);

impl Quality {
    pub const GOOD: Quality = Quality(0);
    pub const RELOCALISING: u8 = 1 << 0;
    pub const LOST: u8 = 1 << 1;
    pub const TIME_JUMP: u8 = 1 << 2;
    pub const POSE_JUMP: u8 = 1 << 3;
    pub const KEYPOINTS_CLIPPED: u8 = 1 << 4;
    pub const QUATERNION_RENORMALISED: u8 = 1 << 5;

    pub fn has(self, flag: u8) -> bool {
        self.0 & flag != 0
    }
    /// The pose of this frame cannot be used (tracker lost or jumped).
    pub fn pose_unusable(self) -> bool {
        self.has(Self::LOST) || self.has(Self::POSE_JUMP)
    }
    pub fn is_good(self) -> bool {
        self.0 == 0
    }
}

/// A rejected frame: which frame, which field, what is wrong.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameError {
    pub index: u64,
    pub field: Field,
    pub kind: ErrorKind,
}

/// Path to a field of a frame, e.g. `people[2].keypoints[5].x`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Field {
    pub name: &'static str,
    pub person: Option<u8>,
    pub item: Option<u16>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ErrorKind {
    NotFinite,
    ZeroQuaternion,
    NonUnitQuaternion { norm: f32 },
    TimeBackwards { prev_us: Micros },
    TimeRepeated,
    DuplicateTrackId { id: u32 },
    TooManyPeople { count: usize },
    OutOfRange,
}

/// Stateful checker for one input stream (remembers the previous frame).
pub struct Validator {
    _camera: Camera,
    _cfg: InputConfig,
}

impl Validator {
    pub fn new(camera: &Camera, cfg: &InputConfig) -> Self {
        Validator {
            _camera: *camera,
            _cfg: cfg.clone(),
        }
    }

    /// Checks (and, for repairable problems, repairs) frame number `index`.
    pub fn check(&mut self, _index: u64, _frame: &mut Frame) -> Result<Quality, FrameError> {
        todo!("frame validation")
    }
}

// TEMP shim until the validation body lands.
impl Validator {
    pub fn with_code_dim(self, _k: usize) -> Self {
        self
    }
}
impl core::fmt::Display for FrameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "frame {}: {}: {:?}",
            self.index, self.field.name, self.kind
        )
    }
}
impl core::fmt::Display for Quality {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        const NAMES: [(u8, &str); 6] = [
            (Quality::RELOCALISING, "relocalising"),
            (Quality::LOST, "tracker lost"),
            (Quality::TIME_JUMP, "time jump"),
            (Quality::POSE_JUMP, "pose jump"),
            (Quality::KEYPOINTS_CLIPPED, "keypoints clipped"),
            (Quality::QUATERNION_RENORMALISED, "quaternion renormalised"),
        ];
        if self.is_good() {
            return write!(f, "good");
        }
        let mut first = true;
        for (flag, name) in NAMES {
            if self.has(flag) {
                write!(f, "{}{name}", if first { "" } else { ", " })?;
                first = false;
            }
        }
        Ok(())
    }
}
