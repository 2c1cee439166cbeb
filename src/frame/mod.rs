//! One camera frame's features as the upstream camera stack hands them over.
//! It owns `Frame`, its validation and its wire format; it imports nothing of
//! the crate but `check`, so every stage can read frames.
//!
//! Everything here is fixed capacity (heapless), so a frame costs no allocation
//! to decode, copy or queue. `validate` checks a decoded frame once at the
//! boundary; `codec` is the recording file format, which is also the live wire
//! format.

pub mod codec;
pub mod inspect;
pub mod validate;

use serde::{Deserialize, Serialize};

/// Tracked people kept per frame (the paper keeps the 5 nearest).
pub const MAX_PEOPLE: usize = 5;
/// Body keypoints per person (AlphaPose / Halpe-26 layout).
pub const KEYPOINTS: usize = 26;
/// Capacity of a precomputed scene code (the paper's k = 648).
pub const MAX_CODE: usize = 648;
/// Capacity of a low-resolution scene map in cells (48 × 27 = the 480 × 270 image / 10).
pub const MAX_MAP_CELLS: usize = 48 * 27;

/// Microseconds on a monotonic clock (the camera stack's for frames, ours for cues).
pub(crate) type Micros = u64;

/// State of the upstream SLAM/VIO tracker for this frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum TrackState {
    Tracking,
    Relocalising,
    Lost,
}

/// Camera-to-world pose from SLAM/VIO. Camera axes follow ORB-SLAM / OpenCV:
/// x right, y down, z forward. `orientation` is a unit quaternion in TUM order
/// `[qx, qy, qz, qw]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WearerPose {
    pub position: [f32; 3],
    pub orientation: [f32; 4],
    pub state: TrackState,
}

/// One body keypoint in image pixels with the detector's confidence in [0, 1].
/// A keypoint the detector did not find has confidence 0 (its x, y are ignored).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Keypoint {
    pub x: f32,
    pub y: f32,
    pub conf: f32,
}

/// A tracked nearby person in image pixels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Person {
    /// Persistent across frames while the tracker keeps the person.
    pub track_id: u32,
    /// Centre body point (mid of neck and hip, as in the paper).
    pub center: [f32; 2],
    /// `[x_min, y_min, x_max, y_max]`.
    pub bbox: [f32; 4],
    pub keypoints: [Keypoint; KEYPOINTS],
}

/// Semantic classes of the low-resolution semantic map.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum SemanticClass {
    Floor = 0,
    Wall = 1,
    Obstacle = 2,
    Person = 3,
    Other = 4,
}

impl SemanticClass {
    pub const COUNT: u8 = 5;
}

/// A low-resolution map, row-major. For semantics a cell is a `SemanticClass`;
/// for depth a cell is metres × 10 (0.1 m steps, 0–25.4 m), 255 = no return.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneMap {
    pub width: u8,
    pub height: u8,
    pub cells: heapless::Vec<u8, MAX_MAP_CELLS>,
}

/// Depth cell value meaning "no return / beyond range".
pub const DEPTH_NONE: u8 = 255;
/// Metres per depth cell unit.
pub(crate) const DEPTH_UNIT_M: f32 = 0.1;

/// Scene semantics or depth for one frame: a precomputed k-dim code, a
/// low-resolution map for the model's scene encoder, or nothing.
// Fixed capacity on purpose: boxing the code would allocate per frame.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
pub enum Scene {
    #[default]
    Absent,
    Code(heapless::Vec<f32, MAX_CODE>),
    Map(SceneMap),
}

/// One camera frame's features.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// Capture time on the camera stack's monotonic clock.
    pub t_us: Micros,
    pub pose: WearerPose,
    pub people: heapless::Vec<Person, MAX_PEOPLE>,
    pub semantics: Scene,
    pub depth: Scene,
}

impl Frame {
    /// A frame to decode into: time 0, tracker lost, nothing seen.
    pub fn empty() -> Self {
        Frame::bare(
            0,
            WearerPose {
                position: [0.0; 3],
                orientation: [0.0, 0.0, 0.0, 1.0],
                state: TrackState::Lost,
            },
        )
    }

    /// A frame with a pose and nothing else.
    pub fn bare(t_us: Micros, pose: WearerPose) -> Self {
        Frame {
            t_us,
            pose,
            people: heapless::Vec::new(),
            semantics: Scene::Absent,
            depth: Scene::Absent,
        }
    }
}

/// Pinhole intrinsics and image size of the chest camera.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    pub width: u32,
    pub height: u32,
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
}

impl Default for Camera {
    /// The paper's 480 × 270 frames with a GoPro-like ~120° horizontal field of view.
    fn default() -> Self {
        Camera {
            width: 480,
            height: 270,
            fx: 138.6,
            fy: 138.6,
            cx: 240.0,
            cy: 135.0,
        }
    }
}
