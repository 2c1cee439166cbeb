//! Samples for training and evaluation, one type for every data source (the
//! synthetic world, TISS, ETH/UCY), so the trainer and the metrics never care
//! where a sample came from. Tooling (feature `data`): it must not import
//! `guide`, `output`, `runtime` or `train`, and nothing on the board imports it.
//!
//! A [`Sample`] is what the paper's model sees and must predict: T_obs = 3
//! observed and T_pred = 7 future ticks at 2 Hz. Synthetic samples are built
//! from `Frame`s through the runtime's own `Window` ([`build`]), so training
//! sees exactly what the board will see. [`format`] is the on-disk dataset.

pub mod build;
pub mod crowd;
pub mod eth_ucy;
pub mod format;
pub(crate) mod mirror;
pub mod picture;
mod rle;
pub mod stats;
pub mod synth;
pub mod tiss;
pub mod trajnet;

use serde::{Deserialize, Serialize};

use crate::frame::{KEYPOINTS, MAX_CODE, MAX_MAP_CELLS, MAX_PEOPLE, SceneMap};
use crate::io::{B_DIM, C_DIM, P_DIM};
use crate::predict::Pose7;
pub use crate::truth::{Snapshot, SnapshotPerson};

/// Observed ticks (the paper: 1.5 s).
pub const T_OBS: usize = 3;
/// Predicted ticks (the paper: 3.5 s).
pub const T_PRED: usize = 7;
pub(crate) const TICK_HZ: f32 = 2.0;
/// The paper's scene code width k.
pub const CODE_DIM: usize = MAX_CODE;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Train,
    Test,
}

impl Split {
    pub const ALL: [Split; 2] = [Split::Train, Split::Test];
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Test => "test",
        }
    }
}

/// Where a sample came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    /// `synthetic`, `tiss`, `eth-ucy`, `recording`.
    pub source: String,
    pub scene: String,
    /// Seed of a synthetic episode, or a recording / sequence number.
    pub episode: u64,
    pub split: Split,
    /// Time of the newest observed tick on the source's clock.
    pub t0_us: u64,
    /// Unique within a dataset: `scene/episode/tick` or the source's own sample id.
    pub id: String,
}

/// One person at one observed tick, in image pixels. A keypoint the detector
/// did not find is `[0, 0]` (the model's input convention).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    pub center: [f32; 2],
    pub bbox: [f32; 4],
    pub keypoints: [[f32; 2]; KEYPOINTS],
}

/// A nearby person over the observed ticks; `None` where the person was not seen.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Track {
    pub obs: Vec<Option<Observation>>,
}

/// Scene semantics or depth over the observed ticks.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
pub enum SceneSeq {
    #[default]
    Absent,
    /// k-dim codes per tick (TISS' autoencoder codes).
    Codes(Vec<Vec<f32>>),
    /// Low-resolution maps per tick (what a scene encoder turns into codes).
    Maps(#[serde(with = "rle")] Vec<SceneMap>),
}

impl SceneSeq {
    pub fn form(&self) -> SceneForm {
        match self {
            SceneSeq::Absent => SceneForm::Absent,
            SceneSeq::Codes(_) => SceneForm::Codes,
            SceneSeq::Maps(_) => SceneForm::Maps,
        }
    }
}

/// What form a scene stream takes in a dataset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SceneForm {
    Absent,
    Codes,
    Maps,
}

/// Ground truth on the floor plane, where a source has it (the synthetic
/// world; ETH/UCY). Coordinates: metres in the floor frame of the wearer's
/// body at the first observed tick, x right, z forward; headings in radians,
/// positive to the right.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Truth {
    /// Wearer `[x, z, heading]` at every tick (observed then future).
    pub wearer: Vec<[f32; 3]>,
    pub(crate) wearer_radius: f32,
    pub people: Vec<TruthTrack>,
    /// Walls `[x0, z0, x1, z1]` and round obstacles `[x, z, r]` near the wearer.
    pub walls: Vec<[f32; 4]>,
    pub obstacles: Vec<[f32; 3]>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TruthTrack {
    pub id: u32,
    pub radius: f32,
    /// Position at every tick; None where the person was out of range.
    pub xz: Vec<Option<[f32; 2]>>,
}

/// One training/evaluation example.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    pub meta: Meta,
    /// Seconds between ticks (0.5).
    pub dt: f32,
    pub t_obs: u8,
    /// Wearer poses at the `t_obs` observed then the future ticks, relative to
    /// the first observed pose (camera axes: x right, y down, z forward; `w ≥ 0`).
    pub poses: Vec<Pose7>,
    /// Up to 5 people; slot n is the same track at every tick (the window's slots).
    pub people: Vec<Track>,
    pub semantics: SceneSeq,
    pub depth: SceneSeq,
    /// Observed ticks built from degraded frames (tracker relocalising, ...).
    pub degraded_ticks: u8,
    pub truth: Option<Truth>,
    /// The goal as a navigation app would give it, in the first observed
    /// pose's frame (walking plane x, z): the synthetic wearer's own goal,
    /// a real track's end (`SampleBuilder::close`). None: unknown.
    pub goal: Option<[f32; 2]>,
    /// Where the wearer is 9 s after the newest observed tick (the walk's
    /// end if sooner), same frame: more than an app knows (docs/model.md).
    pub later: Option<[f32; 2]>,
}

impl Sample {
    pub(crate) fn t_obs(&self) -> usize {
        self.t_obs as usize
    }
    pub(crate) fn t_pred(&self) -> usize {
        self.poses.len().saturating_sub(self.t_obs())
    }
    pub fn observed(&self) -> &[Pose7] {
        &self.poses[..self.t_obs().min(self.poses.len())]
    }
    pub(crate) fn future(&self) -> &[Pose7] {
        &self.poses[self.t_obs().min(self.poses.len())..]
    }

    /// The goal token G of observed tick i (`io::goal_row`).
    pub fn g_row(&self, i: usize) -> [f32; crate::io::G_DIM] {
        let p = self
            .poses
            .get(i)
            .copied()
            .unwrap_or([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        crate::io::goal_row(&p, self.goal)
    }

    /// The paper's C vector of observed tick i (5 slots × (x, y), zero padded).
    pub fn c_row(&self, i: usize) -> [f32; C_DIM] {
        let mut r = [0.0; C_DIM];
        for (s, t) in self.people.iter().take(MAX_PEOPLE).enumerate() {
            if let Some(Some(o)) = t.obs.get(i) {
                r[2 * s..2 * s + 2].copy_from_slice(&o.center);
            }
        }
        r
    }

    /// The paper's B vector of observed tick i (5 slots × box).
    pub fn b_row(&self, i: usize) -> [f32; B_DIM] {
        let mut r = [0.0; B_DIM];
        for (s, t) in self.people.iter().take(MAX_PEOPLE).enumerate() {
            if let Some(Some(o)) = t.obs.get(i) {
                r[4 * s..4 * s + 4].copy_from_slice(&o.bbox);
            }
        }
        r
    }

    /// The paper's P vector of observed tick i (5 slots × 26 keypoints × (x, y)).
    pub fn p_row(&self, i: usize) -> [f32; P_DIM] {
        let mut r = [0.0; P_DIM];
        for (s, t) in self.people.iter().take(MAX_PEOPLE).enumerate() {
            if let Some(Some(o)) = t.obs.get(i) {
                for (j, k) in o.keypoints.iter().enumerate() {
                    let at = 2 * KEYPOINTS * s + 2 * j;
                    r[at..at + 2].copy_from_slice(k);
                }
            }
        }
        r
    }

    /// Shape and number checks a file's record must pass before anyone uses it.
    pub fn check(&self, t_obs: usize, t_pred: usize, code_dim: usize) -> Result<(), String> {
        if self.t_obs() != t_obs || self.poses.len() != t_obs + t_pred {
            return Err(format!(
                "expected {t_obs}+{t_pred} poses, found t_obs {} and {} poses",
                self.t_obs,
                self.poses.len()
            ));
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(format!("bad tick period {}", self.dt));
        }
        if let Some((i, _)) = self
            .poses
            .iter()
            .enumerate()
            .find(|(_, p)| p.iter().any(|v| !v.is_finite()))
        {
            return Err(format!("pose {i} is not finite"));
        }
        if self.people.len() > MAX_PEOPLE {
            return Err(format!(
                "{} people, at most {MAX_PEOPLE}",
                self.people.len()
            ));
        }
        for (s, t) in self.people.iter().enumerate() {
            if t.obs.len() != t_obs {
                return Err(format!(
                    "person {s}: {} ticks, expected {t_obs}",
                    t.obs.len()
                ));
            }
            for o in t.obs.iter().flatten() {
                let finite = o.center.iter().chain(&o.bbox).all(|v| v.is_finite())
                    && o.keypoints.iter().flatten().all(|v| v.is_finite());
                if !finite {
                    return Err(format!("person {s}: non-finite pixels"));
                }
            }
        }
        for (name, seq) in [("semantics", &self.semantics), ("depth", &self.depth)] {
            match seq {
                SceneSeq::Absent => {}
                SceneSeq::Codes(c) => {
                    if c.len() != t_obs || c.iter().any(|v| v.len() != code_dim) {
                        return Err(format!("{name}: expected {t_obs} codes of {code_dim}"));
                    }
                    if c.iter().flatten().any(|v| !v.is_finite()) {
                        return Err(format!("{name}: non-finite code"));
                    }
                }
                SceneSeq::Maps(m) => {
                    let bad = m.iter().any(|m| {
                        m.width as usize * m.height as usize != m.cells.len()
                            || m.cells.len() > MAX_MAP_CELLS
                    });
                    if m.len() != t_obs || bad {
                        return Err(format!("{name}: expected {t_obs} well-formed maps"));
                    }
                }
            }
        }
        if let Some(t) = &self.truth {
            let n = t_obs + t_pred;
            if t.wearer.len() != n || t.people.iter().any(|p| p.xz.len() != n) {
                return Err(format!("truth: expected {n} ticks"));
            }
        }
        Ok(())
    }
}
