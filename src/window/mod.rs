//! The observation window: resamples the pose stream to exact ticks and builds
//! the model inputs as the paper defines them. It must not import `guide`,
//! `output`, `runtime` or the tooling (`data`, `sim`, `train`).
//!
//! The model was trained on poses sampled at 2 Hz, while the camera stack
//! delivers frames at 10–30 Hz with jitter. The window therefore resamples to
//! ticks that sit at fixed multiples of the tick period on the frame clock
//! (tick k at `k × period`), so the same stream gives the same ticks whatever
//! its frame rate or start time:
//!
//! - a tick's **pose** is interpolated between the two frames bracketing it
//!   (the last frame before the tick and the first at or after it): linear
//!   for position, slerp for orientation (sign-aligned first, since q and −q
//!   are the same rotation). A tick exactly on the first frame of a history
//!   takes that frame's pose.
//! - a tick's **people and scene** come from whichever bracketing frame is
//!   nearer in time (ties go to the later frame). They are not interpolated:
//!   track ids appear and vanish between frames, and blending two boxes of
//!   different people would make one that nobody wears.
//! - a tick is **complete** when a frame at or after it has arrived; a frame
//!   that crosses several ticks (a gap) completes them all, and `push`
//!   reports only the latest.
//!
//! The observation handed to the predictor ([`ModelInput`]) follows Section
//! III of the paper: poses relative to the first observed tick
//! (`T0⁻¹ Ti`, quaternion with `w ≥ 0`), nearby people as pixel tracks in five
//! fixed slots, scene codes per tick. See [`Window::push`] for the details.
//!
//! A time jump or an unusable pose restarts the history, because an
//! observation spanning a jump would show a teleport that no walker makes.
//!
//! Scene maps (a board with a segmentation network sends maps, not codes)
//! become codes through the model file's scene encoders
//! ([`Window::with_scene_encoders`]). A frame's map is kept, not encoded, until
//! a tick takes its context from that frame: at 2 Hz ticks and 15–30 Hz frames
//! most maps are never needed, and each encode costs about 0.1 ms.
//!
//! Everything is allocated in [`Window::new`] and `with_scene_encoders`;
//! `push` copies into fixed buffers only.

pub(crate) mod build;
pub(crate) mod interp;

use nalgebra::Isometry3;
use serde::Deserialize;

use crate::check::Invalid;
use crate::frame::validate::Quality;
use crate::frame::{Frame, MAX_CODE, MAX_PEOPLE, Person, Scene, SceneMap};
use crate::model::scene::{EncoderScratch, MapKind, SceneEncoder};
use crate::predict::{MAX_OBS, MAX_PRED, ModelInput};

/// `[window]` section.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WindowConfig {
    /// History and prediction rate (2 Hz in the paper).
    pub tick_hz: f32,
    /// Observed ticks (3 in the paper).
    pub t_obs: usize,
    /// Predicted ticks (7 in the paper).
    pub t_pred: usize,
}

impl Default for WindowConfig {
    fn default() -> Self {
        WindowConfig {
            tick_hz: 2.0,
            t_obs: 3,
            t_pred: 7,
        }
    }
}

impl WindowConfig {
    pub(crate) fn validate(&self) -> Result<(), Invalid> {
        crate::check::in_range("tick_hz", self.tick_hz, 0.5, 10.0)?;
        crate::check::in_range("t_obs", self.t_obs, 2, crate::predict::MAX_OBS)?;
        crate::check::in_range("t_pred", self.t_pred, 1, crate::predict::MAX_PRED)?;
        Ok(())
    }
}

/// A scene code as kept per frame and per tick; only `code_dim` floats are
/// copied, the rest stays zero.
#[derive(Clone)]
struct Code {
    present: bool,
    /// A frame's map waits in its sample to be encoded (frames only).
    pending: bool,
    v: [f32; MAX_CODE],
}

impl Code {
    const NONE: Code = Code {
        present: false,
        pending: false,
        v: [0.0; MAX_CODE],
    };

    /// A code of the model's width is taken as it is; a map is kept in `map`
    /// for the encoder when there is one. Anything else (no encoder, a code
    /// of another width, which belongs to another model) counts as absent.
    fn load(&mut self, scene: &Scene, dim: usize, encodes: bool, map: &mut SceneMap) {
        self.present = false;
        self.pending = false;
        match scene {
            Scene::Code(c) if dim > 0 && c.len() == dim => {
                self.v[..dim].copy_from_slice(c);
                self.present = true;
            }
            Scene::Map(m) if encodes => {
                map.clone_from(m);
                self.pending = true;
            }
            _ => {}
        }
    }

    fn copy_from(&mut self, other: &Code, dim: usize) {
        self.present = other.present;
        self.pending = false;
        if other.present {
            self.v[..dim].copy_from_slice(&other.v[..dim]);
        }
    }
}

/// The model's scene encoders, each with its working memory, by map kind
/// (semantics, depth), and what became of the maps they were given.
struct Encoders {
    enc: [Option<(SceneEncoder, EncoderScratch)>; 2],
    encoded: [u32; 2],
    refused: [u32; 2],
    /// The last refusal: why, and the map's width and height.
    last_refusal: [Option<(&'static str, u8, u8)>; 2],
}

impl Encoders {
    fn slot(kind: MapKind) -> usize {
        match kind {
            MapKind::Semantics => 0,
            MapKind::Depth => 1,
        }
    }

    const NONE: Encoders = Encoders {
        enc: [None, None],
        encoded: [0; 2],
        refused: [0; 2],
        last_refusal: [None; 2],
    };

    fn has(&self, kind: MapKind) -> bool {
        self.enc[Self::slot(kind)].is_some()
    }

    /// Encodes a sample's waiting maps. A map the encoder refuses (another
    /// size, an unknown class) leaves the code absent.
    fn resolve(&mut self, s: &mut KeptFrame, dim: usize) {
        let codes = [&mut s.ctx.semantics, &mut s.ctx.depth];
        for (slot, (code, map)) in codes.into_iter().zip(&s.maps).enumerate() {
            if !code.pending {
                continue;
            }
            code.pending = false;
            let Some((e, scratch)) = &mut self.enc[slot] else {
                code.present = false;
                continue;
            };
            match e.encode(map, scratch, &mut code.v[..dim]) {
                Ok(()) => {
                    code.present = true;
                    self.encoded[slot] += 1;
                }
                Err(why) => {
                    code.present = false;
                    self.refused[slot] += 1;
                    self.last_refusal[slot] = Some((why, map.width, map.height));
                }
            }
        }
    }

    /// One line per encoder: maps encoded, and refused with the last reason.
    fn note(&self) -> Option<String> {
        let mut lines = Vec::new();
        for (slot, kind) in [MapKind::Semantics, MapKind::Depth].into_iter().enumerate() {
            let Some((e, _)) = &self.enc[slot] else {
                continue;
            };
            let mut line = format!("{} maps: {} encoded", kind.name(), self.encoded[slot]);
            if let Some((why, w, h)) = self.last_refusal[slot] {
                line += &format!(
                    ", {} refused ({why}: the last was {w}×{h}, the encoder takes {}×{}); ticks without a code fall back to constant velocity",
                    self.refused[slot], e.width, e.height
                );
            }
            lines.push(line);
        }
        (!lines.is_empty()).then(|| lines.join("; "))
    }
}

/// What a tick takes from its nearest frame.
#[derive(Clone)]
struct Context {
    people: heapless::Vec<Person, MAX_PEOPLE>,
    semantics: Code,
    depth: Code,
}

impl Context {
    const EMPTY: Context = Context {
        people: heapless::Vec::new(),
        semantics: Code::NONE,
        depth: Code::NONE,
    };

    fn copy_from(&mut self, other: &Context, dim: usize) {
        self.people.clone_from(&other.people);
        self.semantics.copy_from(&other.semantics, dim);
        self.depth.copy_from(&other.depth, dim);
    }
}

/// An accepted frame, kept until the next one so ticks between them can be built.
#[derive(Clone)]
struct KeptFrame {
    t_us: u64,
    pose: Isometry3<f64>,
    /// The frame's quality was not good (jump flags that only describe the
    /// link to a forgotten history are masked out).
    degraded: bool,
    ctx: Context,
    /// The frame's semantic and depth maps while their codes are pending.
    maps: [SceneMap; 2],
}

/// A completed tick.
#[derive(Clone)]
struct Tick {
    pose: Isometry3<f64>,
    degraded: bool,
    ctx: Context,
}

/// The resampler's state, boxed so a `Window` stays cheap to move.
struct History {
    /// Two slots so the incoming frame is written in place next to the previous one.
    samples: [KeptFrame; 2],
    /// Slot of the previous frame of this history, if any.
    prev: Option<usize>,
    /// Ring of completed ticks, tick k at `k % MAX_OBS`.
    ticks: [Tick; MAX_OBS],
    /// Consecutive completed ticks held (≤ MAX_OBS), ending at `last_k`.
    filled: usize,
    last_k: u64,
    /// First tick not yet completed.
    next_k: u64,
}

impl History {
    fn restart(&mut self) {
        self.prev = None;
        self.filled = 0;
        self.last_k = 0;
        self.next_k = 0;
    }
}

/// The window's resolved (clamped) configuration.
#[derive(Clone, Copy)]
struct Shape {
    period_us: u64,
    t_obs: usize,
    t_pred: usize,
    dt: f32,
    code_dim: usize,
}

pub struct Window {
    shape: Shape,
    /// Time of the last frame pushed (also across internal restarts), so
    /// out-of-order frames stay ignored after a jump.
    last_t_us: Option<u64>,
    hist: Box<History>,
    input: ModelInput,
    encoders: Encoders,
    /// The navigation app's goal, world (SLAM) x, z.
    goal: Option<[f32; 2]>,
}

impl Window {
    /// `code_dim`: floats per scene code in use (from the recording header / model).
    pub fn new(cfg: &WindowConfig, code_dim: usize) -> Self {
        // Ranges are checked by `validate`; clamping here only keeps a bad
        // config from turning into an out-of-bounds index later.
        let hz = f64::from(cfg.tick_hz);
        let period_us = if hz.is_finite() && hz > 0.0 {
            ((1e6 / hz).round() as u64).max(1)
        } else {
            500_000
        };
        let t_obs = cfg.t_obs.clamp(1, MAX_OBS);
        let t_pred = cfg.t_pred.min(MAX_PRED);
        // dt from the rounded period, so it is the spacing the ticks really have.
        let dt = (period_us as f64 * 1e-6) as f32;
        let code_dim = code_dim.min(MAX_CODE);
        let map = SceneMap {
            width: 0,
            height: 0,
            cells: heapless::Vec::new(),
        };
        let sample = KeptFrame {
            t_us: 0,
            pose: Isometry3::identity(),
            degraded: false,
            ctx: Context::EMPTY,
            maps: [map.clone(), map],
        };
        let tick = Tick {
            pose: Isometry3::identity(),
            degraded: false,
            ctx: Context::EMPTY,
        };
        let hist = Box::new(History {
            samples: [sample.clone(), sample],
            prev: None,
            ticks: core::array::from_fn(|_| tick.clone()),
            filled: 0,
            last_k: 0,
            next_k: 0,
        });
        let mut input = ModelInput::zeroed(t_obs, t_pred, dt);
        input.code_dim = code_dim;
        Window {
            shape: Shape {
                period_us,
                t_obs,
                t_pred,
                dt,
                code_dim,
            },
            last_t_us: None,
            hist,
            input,
            encoders: Encoders::NONE,
            goal: None,
        }
    }

    /// The navigation app's goal (world x, z; None: no goal). Observations
    /// from the next tick on carry it in their frame (`ModelInput::goal`).
    pub fn set_goal(&mut self, goal: Option<[f32; 2]>) {
        self.goal = goal.filter(|g| g.iter().all(|v| v.is_finite()));
    }

    /// Encodes the frames' scene maps with these encoders (the model file's,
    /// already validated) into codes of their width, which becomes the
    /// window's code width. Frames that carry codes still use them when they
    /// have that width.
    pub fn with_scene_encoders(mut self, encoders: Vec<SceneEncoder>) -> Self {
        for e in encoders {
            let dim = (e.code_dim as usize).min(MAX_CODE);
            self.shape.code_dim = dim;
            self.input.code_dim = dim;
            let (slot, scratch) = (Encoders::slot(e.kind()), EncoderScratch::new(&e));
            self.encoders.enc[slot] = Some((e, scratch));
        }
        self
    }

    /// Adds an accepted frame. Returns true when a new tick completed and
    /// `input()` holds a full observation ending at that tick.
    ///
    /// - Frames not later than the previous one are ignored (false).
    /// - `TIME_JUMP` restarts the history with this frame as its first; the
    ///   flag then no longer makes the frame degraded, since the gap it
    ///   reports is not inside any observation.
    /// - `LOST` / `POSE_JUMP` (or a non-finite pose) restart the history and
    ///   the frame is dropped: its pose is not one to build ticks from.
    /// - Any other non-good quality (e.g. `RELOCALISING`) is used, and makes
    ///   the ticks it brackets count in `degraded_ticks`.
    /// - A gap crossing several ticks completes all of them; true is returned
    ///   once, for the latest.
    pub fn push(&mut self, frame: &Frame, quality: Quality) -> bool {
        if self.last_t_us.is_some_and(|t| frame.t_us <= t) {
            return false;
        }
        self.last_t_us = Some(frame.t_us);

        let Some(pose) = interp::finite_pose(&frame.pose) else {
            self.hist.restart();
            return false;
        };
        if quality.pose_unusable() {
            self.hist.restart();
            return false;
        }
        if quality.has(Quality::TIME_JUMP) {
            self.hist.restart();
        }
        let starts = self.hist.prev.is_none();
        let effective = if starts {
            Quality(quality.0 & !Quality::TIME_JUMP)
        } else {
            quality
        };

        let shape = self.shape;
        let dim = shape.code_dim;
        let h = &mut *self.hist;
        let enc = &mut self.encoders;
        let cur = h.prev.map_or(0, |p| 1 - p);
        {
            let s = &mut h.samples[cur];
            s.t_us = frame.t_us;
            s.pose = pose;
            s.degraded = !effective.is_good();
            s.ctx.people.clone_from(&frame.people);
            let [sem, depth] = &mut s.maps;
            s.ctx
                .semantics
                .load(&frame.semantics, dim, enc.has(MapKind::Semantics), sem);
            s.ctx
                .depth
                .load(&frame.depth, dim, enc.has(MapKind::Depth), depth);
        }

        let period = shape.period_us;
        let last_k = frame.t_us / period;
        let completed = match h.prev {
            None => {
                // Only a tick exactly on the first frame can be built from it alone.
                let on_tick = frame.t_us.is_multiple_of(period);
                if on_tick {
                    enc.resolve(&mut h.samples[cur], dim);
                    let s = &h.samples[cur];
                    let t = &mut h.ticks[(last_k % MAX_OBS as u64) as usize];
                    t.pose = s.pose;
                    t.degraded = s.degraded;
                    t.ctx.copy_from(&s.ctx, dim);
                    h.filled = 1;
                    h.last_k = last_k;
                }
                h.next_k = last_k.saturating_add(1);
                on_tick
            }
            Some(p) if last_k >= h.next_k => {
                let crossed = (last_k - h.next_k).saturating_add(1);
                // Ticks older than the observation are never read: skip them.
                let first = h
                    .next_k
                    .max(last_k.saturating_add(1).saturating_sub(shape.t_obs as u64));
                let (t_prev, t_cur) = (h.samples[p].t_us, h.samples[cur].t_us);
                // The nearer frame gives a tick its context (ties: the later).
                let prev_nearer = |k: u64| k * period - t_prev < t_cur - k * period;
                // Encode only the maps a tick takes.
                if prev_nearer(first) {
                    enc.resolve(&mut h.samples[p], dim);
                }
                if !prev_nearer(last_k) {
                    enc.resolve(&mut h.samples[cur], dim);
                }
                let (prev, curs) = (&h.samples[p], &h.samples[cur]);
                for k in first..=last_k {
                    let t_k = k * period;
                    let t = &mut h.ticks[(k % MAX_OBS as u64) as usize];
                    let before = t_k - prev.t_us;
                    let alpha = before as f64 / (curs.t_us - prev.t_us) as f64;
                    t.pose = interp::interpolate(&prev.pose, &curs.pose, alpha);
                    t.degraded = prev.degraded || curs.degraded;
                    let nearest = if prev_nearer(k) { prev } else { curs };
                    t.ctx.copy_from(&nearest.ctx, dim);
                }
                h.filled = (h.filled as u64)
                    .saturating_add(crossed)
                    .min(MAX_OBS as u64) as usize;
                h.last_k = last_k;
                h.next_k = last_k.saturating_add(1);
                true
            }
            Some(_) => false,
        };
        h.prev = Some(cur);

        if completed && h.filled >= shape.t_obs {
            build::fill(&mut self.input, &h.ticks, h.last_k, &shape, self.goal);
            true
        } else {
            false
        }
    }

    pub fn input(&self) -> &ModelInput {
        &self.input
    }

    /// What the scene encoders did with the frames' maps (None without
    /// encoders), for the end-of-run summary; not for the hot path.
    pub fn scene_note(&self) -> Option<String> {
        self.encoders.note()
    }

    /// Forgets the history (after a time or pose jump). `push` already
    /// restarts on the jump flags; this is for a new stream, whose clock may
    /// start over, so the last frame time is forgotten too.
    pub fn reset(&mut self) {
        self.hist.restart();
        self.last_t_us = None;
        let s = self.shape;
        self.input = ModelInput::zeroed(s.t_obs, s.t_pred, s.dt);
        self.input.code_dim = s.code_dim;
    }
}
