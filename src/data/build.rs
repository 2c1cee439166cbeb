//! Samples from a stream of frames, through the runtime's own [`Window`]: the
//! observed part of a sample is `Window::input()` at the tick it completes,
//! so training and the board share one definition of the model inputs. The
//! future is the next `t_pred` tick poses, resampled by the window's rule
//! (lerp + slerp between bracketing frames) and expressed relative to the same
//! first observed pose. Scene maps and ground truth (which the window does not
//! carry) are taken per tick from the nearest frame, again by the window's rule.

use std::collections::VecDeque;

use nalgebra::Isometry3;

use crate::window::interp::interpolate;

use crate::frame::validate::Quality;
use crate::frame::{Frame, KEYPOINTS, Scene, SceneMap, TrackState};
use crate::geom::{self, wrap_pi};
use crate::predict::{ModelInput, Pose7};
use crate::window::build::goal_in;
use crate::window::{Window, WindowConfig};

use super::{
    Meta, Observation, Sample, SceneSeq, Snapshot, SnapshotPerson, Split, T_OBS, T_PRED, TICK_HZ,
    Track, Truth, TruthTrack,
};

#[derive(Clone, Debug)]
pub struct BuildConfig {
    pub t_obs: usize,
    pub t_pred: usize,
    pub tick_hz: f32,
    /// Floats per scene code the window reads from `Scene::Code` frames.
    pub code_dim: usize,
    /// A sample every `stride` ticks (1: every tick).
    pub stride: usize,
    /// A frame gap longer than this is a time jump (restart), as the validator's `max_gap_ms`.
    pub max_gap_us: u64,
    /// Ground-truth people further than this from the wearer are left out (m).
    pub truth_range: f32,
}

impl Default for BuildConfig {
    fn default() -> Self {
        BuildConfig {
            t_obs: T_OBS,
            t_pred: T_PRED,
            tick_hz: TICK_HZ,
            code_dim: super::CODE_DIM,
            stride: 1,
            max_gap_us: 500_000,
            truth_range: 12.0,
        }
    }
}

/// Where a stream's samples come from (copied into each sample's `Meta`).
#[derive(Clone, Debug)]
pub struct Origin {
    pub source: String,
    pub scene: String,
    pub episode: u64,
    pub split: Split,
}

/// The quality flags the validator would give a frame, from its tracker
/// state and the gap to the previous frame (the builder does not depend on
/// the validator, whose other checks cannot fail on generated frames).
pub fn quality_of(frame: &Frame, prev_t_us: Option<u64>, max_gap_us: u64) -> Quality {
    let mut q = 0;
    match frame.pose.state {
        TrackState::Tracking => {}
        TrackState::Relocalising => q |= Quality::RELOCALISING,
        TrackState::Lost => q |= Quality::LOST,
    }
    if prev_t_us.is_some_and(|p| frame.t_us > p && frame.t_us - p > max_gap_us) {
        q |= Quality::TIME_JUMP;
    }
    Quality(q)
}

/// A completed tick as the builder keeps it.
#[derive(Clone)]
struct TickRec {
    k: u64,
    pose: Isometry3<f64>,
    sem: Option<SceneMap>,
    dep: Option<SceneMap>,
    truth: Option<Snapshot>,
}

struct Prev {
    t_us: u64,
    pose: Isometry3<f64>,
    sem: Option<SceneMap>,
    dep: Option<SceneMap>,
    truth: Option<Snapshot>,
}

/// The observed part of a sample, waiting for its future ticks.
struct Pending {
    k: u64,
    seg: u64,
    poses: Vec<Pose7>,
    people: Vec<Track>,
    semantics: Option<Vec<Vec<f32>>>,
    depth: Option<Vec<Vec<f32>>>,
    degraded: u8,
}

/// Counters of what the builder did with a stream.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct BuildStats {
    pub frames: u64,
    /// Ticks at which the window had a full observation.
    pub observations: u64,
    pub samples: u64,
    /// Observations dropped because the stream restarted before their future was complete.
    pub(crate) cut_short: u64,
    /// Observations whose last pose disagreed with the builder's own resampling (should stay 0).
    pub mismatches: u64,
}

pub struct SampleBuilder {
    cfg: BuildConfig,
    origin: Origin,
    window: Window,
    period_us: u64,
    statics: (Vec<[f32; 4]>, Vec<[f32; 3]>),
    last_t_us: Option<u64>,
    prev: Option<Prev>,
    next_k: u64,
    seg: u64,
    ticks: VecDeque<TickRec>,
    pending: VecDeque<Pending>,
    /// Every tick's world position (x, z of the frame pose), for the goals.
    route: Vec<(u64, [f32; 2])>,
    /// Samples made and not yet given their goals (`close`).
    open: Vec<Open>,
    pub stats: BuildStats,
}

/// A sample waiting for its goals: index in the caller's `out`, first
/// observed pose, newest observed tick, the wearer's own goal if known.
type Open = (usize, Isometry3<f64>, u64, Option<[f32; 2]>);

/// `Sample::later` is the wearer's position this many ticks (9 s at 2 Hz)
/// after the newest observed tick.
pub(crate) const LATER_TICKS: u64 = 18;

/// The window's own pose rules, so samples and the runtime agree to the bit.
fn finite_pose(frame: &Frame) -> Option<Isometry3<f64>> {
    crate::window::interp::finite_pose(&frame.pose)
}

fn relative(origin_inv: &Isometry3<f64>, pose: &Isometry3<f64>) -> Pose7 {
    let rel = (origin_inv * pose).cast::<f32>();
    let mut p = geom::pose7_of(&rel);
    if p[6] < 0.0 {
        for v in &mut p[3..7] {
            *v = -*v;
        }
    }
    p
}

fn map_of(s: &Scene) -> Option<SceneMap> {
    match s {
        Scene::Map(m) => Some(m.clone()),
        _ => None,
    }
}

/// Ground truth a fraction `alpha` of the way between two snapshots; people
/// in only one of them are taken from the nearer.
fn blend(a: &Snapshot, b: &Snapshot, alpha: f32) -> Snapshot {
    let lerp = |x: f32, y: f32| x + (y - x) * alpha;
    let near = if alpha < 0.5 { a } else { b };
    let mut people = Vec::with_capacity(near.people.len());
    for p in &near.people {
        let other = if alpha < 0.5 { &b.people } else { &a.people };
        let q = other
            .binary_search_by_key(&p.id, |q| q.id)
            .ok()
            .map(|i| other[i]);
        let pos = match q {
            Some(q) => {
                let (pa, pb) = if alpha < 0.5 {
                    (p.pos, q.pos)
                } else {
                    (q.pos, p.pos)
                };
                [lerp(pa[0], pb[0]), lerp(pa[1], pb[1])]
            }
            None => p.pos,
        };
        people.push(SnapshotPerson { pos, ..*p });
    }
    let dh = wrap_pi(b.wearer[2] - a.wearer[2]);
    Snapshot {
        wearer: [
            lerp(a.wearer[0], b.wearer[0]),
            lerp(a.wearer[1], b.wearer[1]),
            wrap_pi(a.wearer[2] + alpha * dh),
        ],
        wearer_radius: a.wearer_radius,
        people,
        goal: if alpha < 0.5 { a.goal } else { b.goal },
    }
}

impl SampleBuilder {
    /// `statics`: walls and round obstacles of the world (for the ground
    /// truth), empty when the source has none.
    pub fn new(cfg: BuildConfig, origin: Origin, statics: (Vec<[f32; 4]>, Vec<[f32; 3]>)) -> Self {
        let wcfg = WindowConfig {
            tick_hz: cfg.tick_hz,
            t_obs: cfg.t_obs,
            t_pred: cfg.t_pred,
        };
        let window = Window::new(&wcfg, cfg.code_dim);
        let hz = f64::from(cfg.tick_hz);
        let period_us = if hz.is_finite() && hz > 0.0 {
            ((1e6 / hz).round() as u64).max(1)
        } else {
            500_000
        };
        SampleBuilder {
            cfg,
            origin,
            window,
            period_us,
            statics,
            last_t_us: None,
            prev: None,
            next_k: 0,
            seg: 0,
            ticks: VecDeque::new(),
            pending: VecDeque::new(),
            route: Vec::new(),
            open: Vec::new(),
            stats: BuildStats::default(),
        }
    }

    /// Gives the samples made so far their goals, once the walk is over
    /// (the goals look beyond each sample's horizon): `goal` is the
    /// wearer's own goal where the source knows one (the synthetic world),
    /// else where the walk ends; `later` is where the wearer is
    /// `LATER_TICKS` after the newest observed tick, or the walk's end if
    /// it ends sooner. `out` is the vector every `push` appended to.
    pub fn close(&mut self, out: &mut [Sample]) {
        let Some(&(_, end)) = self.route.last() else {
            return;
        };
        for (i, origin, k, own) in self.open.drain(..) {
            let Some(s) = out.get_mut(i) else { continue };
            let at = k + LATER_TICKS;
            let later = self
                .route
                .iter()
                .find(|(t, _)| *t >= at)
                .map_or(end, |r| r.1);
            s.goal = Some(goal_in(&origin, own.unwrap_or(end)));
            s.later = Some(goal_in(&origin, later));
        }
    }

    fn restart(&mut self) {
        self.prev = None;
        self.ticks.clear();
        self.stats.cut_short += self.pending.len() as u64;
        self.pending.clear();
        self.seg += 1;
    }

    /// Adds a frame (and its ground truth, if any); finished samples are appended to `out`.
    pub fn push(&mut self, frame: &Frame, truth: Option<&Snapshot>, out: &mut Vec<Sample>) {
        self.stats.frames += 1;
        let quality = quality_of(frame, self.last_t_us, self.cfg.max_gap_us);
        let completed = self.resample(frame, truth, quality);
        for &k in &completed {
            if let Some(t) = self.ticks.iter().rev().find(|t| t.k == k) {
                let v = t.pose.translation.vector;
                self.route.push((k, [v.x as f32, v.z as f32]));
            }
        }
        if self.window.push(frame, quality) {
            self.observe();
        }
        for k in completed {
            self.finish(k, out);
        }
    }

    /// The window's resampling, for the absolute tick poses, maps and truth.
    /// Returns the ticks completed by this frame.
    fn resample(&mut self, frame: &Frame, truth: Option<&Snapshot>, quality: Quality) -> Vec<u64> {
        if self.last_t_us.is_some_and(|t| frame.t_us <= t) {
            return Vec::new();
        }
        self.last_t_us = Some(frame.t_us);
        let Some(pose) = finite_pose(frame) else {
            self.restart();
            return Vec::new();
        };
        if quality.pose_unusable() || quality.has(Quality::TIME_JUMP) {
            self.restart();
            if quality.pose_unusable() {
                return Vec::new();
            }
        }
        let cur = Prev {
            t_us: frame.t_us,
            pose,
            sem: map_of(&frame.semantics),
            dep: map_of(&frame.depth),
            truth: truth.cloned(),
        };
        let p = self.period_us;
        let last_k = frame.t_us / p;
        let mut done = Vec::new();
        match &self.prev {
            None => {
                if frame.t_us.is_multiple_of(p) {
                    self.ticks.push_back(TickRec {
                        k: last_k,
                        pose,
                        sem: cur.sem.clone(),
                        dep: cur.dep.clone(),
                        truth: cur.truth.clone(),
                    });
                    done.push(last_k);
                }
                self.next_k = last_k + 1;
            }
            Some(prev) if last_k >= self.next_k => {
                for k in self.next_k..=last_k {
                    let t_k = k * p;
                    let before = t_k - prev.t_us;
                    let after = cur.t_us - t_k;
                    let alpha = before as f64 / (cur.t_us - prev.t_us) as f64;
                    let near = if before < after { prev } else { &cur };
                    let truth = match (&prev.truth, &cur.truth) {
                        (Some(a), Some(b)) => Some(blend(a, b, alpha as f32)),
                        _ => near.truth.clone(),
                    };
                    self.ticks.push_back(TickRec {
                        k,
                        pose: interpolate(&prev.pose, &cur.pose, alpha),
                        sem: near.sem.clone(),
                        dep: near.dep.clone(),
                        truth,
                    });
                    done.push(k);
                }
                self.next_k = last_k + 1;
            }
            Some(_) => {}
        }
        let keep = self.cfg.t_obs + self.cfg.t_pred + 1;
        while self.ticks.len() > keep {
            self.ticks.pop_front();
        }
        self.prev = Some(cur);
        done
    }

    /// The window has a full observation: keep it until its future arrives.
    fn observe(&mut self) {
        let input: &ModelInput = self.window.input();
        let n = self.cfg.t_obs;
        let k = input.t0_us / self.period_us;
        self.stats.observations += 1;
        if !(self.stats.observations - 1).is_multiple_of(self.cfg.stride.max(1) as u64) {
            return;
        }
        let people = (0..input.people)
            .map(|s| Track {
                obs: (0..n)
                    .map(|i| {
                        let bbox: [f32; 4] = input.boxes[i][4 * s..4 * s + 4].try_into().ok()?;
                        if bbox.iter().all(|v| *v == 0.0) {
                            return None;
                        }
                        let center = input.centers[i][2 * s..2 * s + 2].try_into().ok()?;
                        let kp = &input.keypoints[i][2 * KEYPOINTS * s..2 * KEYPOINTS * (s + 1)];
                        let keypoints = core::array::from_fn(|j| [kp[2 * j], kp[2 * j + 1]]);
                        Some(Observation {
                            center,
                            bbox,
                            keypoints,
                        })
                    })
                    .collect(),
            })
            .collect();
        let codes = |c: &Option<[[f32; crate::frame::MAX_CODE]; crate::predict::MAX_OBS]>| {
            c.as_ref().map(|rows| {
                rows[..n]
                    .iter()
                    .map(|r| r[..input.code_dim].to_vec())
                    .collect()
            })
        };
        self.pending.push_back(Pending {
            k,
            seg: self.seg,
            poses: input.observed().to_vec(),
            people,
            semantics: codes(&input.semantics),
            depth: codes(&input.depth),
            degraded: input.degraded_ticks as u8,
        });
    }

    fn finish(&mut self, completed: u64, out: &mut Vec<Sample>) {
        let (n, m) = (self.cfg.t_obs, self.cfg.t_pred);
        while let Some(p) = self.pending.front() {
            if p.seg != self.seg {
                self.pending.pop_front();
                self.stats.cut_short += 1;
                continue;
            }
            if p.k + m as u64 > completed {
                break;
            }
            let p = self.pending.pop_front().expect("front exists");
            let first = p.k + 1 - n as u64;
            let ticks: Vec<&TickRec> = (first..=p.k + m as u64)
                .filter_map(|k| self.ticks.iter().find(|t| t.k == k))
                .collect();
            if ticks.len() != n + m {
                self.stats.cut_short += 1;
                continue;
            }
            let inv = ticks[0].pose.inverse();
            let check = relative(&inv, &ticks[n - 1].pose);
            let last = p.poses[n - 1];
            if check.iter().zip(&last).any(|(a, b)| (a - b).abs() > 1e-3) {
                self.stats.mismatches += 1;
                continue;
            }
            let mut poses = p.poses;
            poses.extend(ticks[n..].iter().map(|t| relative(&inv, &t.pose)));
            let semantics = match p.semantics {
                Some(c) => SceneSeq::Codes(c),
                None => maps(ticks[..n].iter().map(|t| t.sem.as_ref())),
            };
            let depth = match p.depth {
                Some(c) => SceneSeq::Codes(c),
                None => maps(ticks[..n].iter().map(|t| t.dep.as_ref())),
            };
            let truth = self.truth(&ticks);
            let own = ticks[n - 1].truth.as_ref().and_then(|t| t.goal);
            self.open.push((out.len(), ticks[0].pose, p.k, own));
            self.stats.samples += 1;
            out.push(Sample {
                meta: Meta {
                    source: self.origin.source.clone(),
                    scene: self.origin.scene.clone(),
                    episode: self.origin.episode,
                    split: self.origin.split,
                    t0_us: p.k * self.period_us,
                    id: format!("{}/{}/{}", self.origin.scene, self.origin.episode, p.k),
                },
                dt: (self.period_us as f64 * 1e-6) as f32,
                t_obs: n as u8,
                poses,
                people: p.people,
                semantics,
                depth,
                degraded_ticks: p.degraded,
                truth,
                goal: None,
                later: None,
            });
        }
    }

    /// Ground truth in the floor frame of the wearer's body at the first observed tick.
    fn truth(&self, ticks: &[&TickRec]) -> Option<Truth> {
        let snaps: Option<Vec<&Snapshot>> = ticks.iter().map(|t| t.truth.as_ref()).collect();
        let snaps = snaps?;
        let [x0, z0, h0] = snaps[0].wearer;
        let (s, c) = h0.sin_cos();
        let local = |p: [f32; 2]| {
            let (dx, dz) = (p[0] - x0, p[1] - z0);
            [dx * c - dz * s, dx * s + dz * c]
        };
        let wearer = snaps
            .iter()
            .map(|sn| {
                let l = local([sn.wearer[0], sn.wearer[1]]);
                [l[0], l[1], wrap_pi(sn.wearer[2] - h0)]
            })
            .collect();
        let range = self.cfg.truth_range;
        let mut ids: Vec<(u32, f32)> = Vec::new();
        for sn in &snaps {
            for p in &sn.people {
                let d =
                    ((p.pos[0] - sn.wearer[0]).powi(2) + (p.pos[1] - sn.wearer[1]).powi(2)).sqrt();
                if d <= range && !ids.iter().any(|(i, _)| *i == p.id) {
                    ids.push((p.id, p.radius));
                }
            }
        }
        ids.sort_by_key(|(i, _)| *i);
        let people = ids
            .into_iter()
            .map(|(id, radius)| TruthTrack {
                id,
                radius,
                xz: snaps
                    .iter()
                    .map(|sn| {
                        sn.people
                            .binary_search_by_key(&id, |p| p.id)
                            .ok()
                            .map(|i| local(sn.people[i].pos))
                    })
                    .collect(),
            })
            .collect();
        let reach = range + 8.0;
        let walls = self
            .statics
            .0
            .iter()
            .filter(|w| {
                let q = crate::sim::world::force::closest_on_segment([x0, z0], w);
                ((q[0] - x0).powi(2) + (q[1] - z0).powi(2)).sqrt() <= reach
            })
            .map(|w| {
                let (a, b) = (local([w[0], w[1]]), local([w[2], w[3]]));
                [a[0], a[1], b[0], b[1]]
            })
            .collect();
        let obstacles = self
            .statics
            .1
            .iter()
            .filter(|o| ((o[0] - x0).powi(2) + (o[1] - z0).powi(2)).sqrt() <= reach)
            .map(|o| {
                let l = local([o[0], o[1]]);
                [l[0], l[1], o[2]]
            })
            .collect();
        Some(Truth {
            wearer,
            wearer_radius: snaps[0].wearer_radius,
            people,
            walls,
            obstacles,
        })
    }
}

fn maps<'a>(it: impl Iterator<Item = Option<&'a SceneMap>>) -> SceneSeq {
    let v: Option<Vec<SceneMap>> = it.map(|m| m.cloned()).collect();
    v.map_or(SceneSeq::Absent, SceneSeq::Maps)
}

/// All samples of a frame stream (no ground truth), `cfg.stride` ticks apart.
pub fn samples_from_frames(
    frames: impl IntoIterator<Item = Frame>,
    cfg: BuildConfig,
    origin: Origin,
) -> Vec<Sample> {
    let mut b = SampleBuilder::new(cfg, origin, (Vec::new(), Vec::new()));
    let mut out = Vec::new();
    for f in frames {
        b.push(&f, None, &mut out);
    }
    b.close(&mut out);
    out
}
