//! The closed loop: a simulated blind wearer walks through the crowd world
//! on nothing but egonav's cues, so guidance can be judged by its outcome
//! (collisions, near misses, time to goal, stopped time, STOP timing).
//!
//! Each walk has a start, a goal and a seed (`plan`). The cues come from the
//! real runtime (`runtime::Pipeline`: window, predictor, guide, the same
//! profile as `egonav run`), fed by the chest camera at camera rate on the
//! simulated clock, with the walk's goal handed to the guide as the
//! navigation app would (`Guide::with_goal`). The wearer (walker 0) is moved
//! kinematically by `wearer::Wearer` after each world step, so the other
//! pedestrians keep reacting to it through the social force. Baselines on
//! the same walk: no guidance (straight at the goal, blind), and the sighted
//! walker (the world's own agent).

mod crowd;
pub mod felt;
mod metrics;
mod oracle;
mod perceive;
pub mod picture;
#[cfg(feature = "train")]
pub mod report;
mod wearer;

use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::config::Config;
use crate::forecast::Forecast;
use crate::frame::validate::Validator;
use crate::frame::{Frame, MAX_CODE, Micros, Scene};
use crate::geom::bearing;
use crate::guide::{CueState, Guide, GuideKind};
use crate::model::ModelFile;
use crate::model::people::PeopleFile;
use crate::output::build::haptic_renderer;
use crate::output::{AudioRenderer, HapticConfig, HapticLayout, Outputs, Tee};
use crate::predict::Forecaster;
use crate::predict::cv::ConstantVelocity;
use crate::predict::engine::{Engine, Precision, kernels};
use crate::predict::fallback::Fallback;
use crate::predict::people::{Learned, MIN_SCORED};
use crate::runtime::pipeline::{Deadline, Pipeline};
use crate::sim::camera::{Wearer as CameraPose, observe_people_seen, render_maps};
use crate::sim::world::force::{closest_on_segment, segments_cross};
use crate::sim::world::noise::NoiseState;
use crate::sim::world::{NoiseConfig, PHYSICS_HZ, Rng, SceneKind, Site, World};
use crate::window::Window;

pub use crowd::CrowdKind;
pub use felt::{Felt, Percept};
pub use metrics::{CONTACT_GAP_M, Contact, NEAR_M, StopInfo, Tracker};
pub use oracle::{Capture, HARVEST_MAGIC, Harvest, PeopleErrors, Scored, TrueFutures};
pub use perceive::{PerceiveSink, Perceived};
pub use wearer::{Sense, Wearer, WearerConfig};

/// What guides the wearer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Guidance {
    /// Straight at the true goal, blind, never stopping, no delay, no veer.
    Blind,
    /// The same wearer with no device, walking towards its own goal: its
    /// aim error, bias and veer, re-orienting every few seconds (the
    /// baseline of the warning mode, where the wearer steers itself).
    Unaided,
    /// The navigation app alone: the runtime with its hazard cues off
    /// (`cues.hazards = false`), so only the goal's bearing; the same
    /// wearer, perception and localisation as the guided walks.
    AppOnly,
    /// The runtime with constant velocity as its only predictor.
    RuntimeCv,
    /// The runtime with the model (constant velocity behind it).
    RuntimeModel,
    /// The runtime on constant velocity with the people model and planner
    /// of issue 24 (`cues.guide = "planner"`), whatever the profile says.
    Planner,
    /// The oracle bound of issue 25: the same planner, forecasting the
    /// people it tracks with the world's own future (`oracle`).
    PlannerOracle,
    /// The same planner with the learned people forecaster of
    /// `LoopConfig::people` (arbitrated per track against constant velocity).
    PlannerLearned,
    /// The same planner (people on constant velocity) with the goal-aware
    /// model forecasting the wearer towards the goal: its way is a
    /// candidate the planner takes where clear and cheaper. Not arbitrated:
    /// the candidate is judged for clearance, not trusted for it.
    PlannerGoal,
    /// The warning mode of issue 24: the runtime's planner with no goal, the
    /// wearer walking to its own goal as `Unaided` does and heeding what the
    /// device says (STOP, WAIT, a BEAR away); constant velocity forecasts
    /// the wearer's way.
    Warn,
    /// The warning mode with the model forecasting the wearer's way
    /// (constant velocity behind it, as in `RuntimeModel`).
    WarnModel,
    /// The runtime on constant velocity fed the truth of what the camera
    /// sees (clean detections, exact pose, no latency): the same guide and
    /// wearer, perception taken out.
    Oracle,
    /// The world's own agent, seeing everyone.
    Sighted,
}

impl Guidance {
    /// The modes a run makes unless told otherwise.
    pub const DEFAULT: [Guidance; 7] = [
        Guidance::Blind,
        Guidance::Unaided,
        Guidance::AppOnly,
        Guidance::RuntimeCv,
        Guidance::RuntimeModel,
        Guidance::Oracle,
        Guidance::Sighted,
    ];
    pub const ALL: [Guidance; 13] = [
        Guidance::Blind,
        Guidance::Unaided,
        Guidance::AppOnly,
        Guidance::RuntimeCv,
        Guidance::RuntimeModel,
        Guidance::Planner,
        Guidance::PlannerOracle,
        Guidance::PlannerLearned,
        Guidance::PlannerGoal,
        Guidance::Warn,
        Guidance::WarnModel,
        Guidance::Oracle,
        Guidance::Sighted,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Guidance::Blind => "no-guidance",
            Guidance::Unaided => "unaided",
            Guidance::AppOnly => "app-only",
            Guidance::RuntimeCv => "runtime-cv",
            Guidance::RuntimeModel => "runtime-model",
            Guidance::Planner => "runtime-planner",
            Guidance::PlannerOracle => "runtime-planner-oracle",
            Guidance::PlannerLearned => "runtime-planner-learned",
            Guidance::PlannerGoal => "runtime-planner-goal",
            Guidance::Warn => "runtime-warn",
            Guidance::WarnModel => "runtime-warn-model",
            Guidance::Oracle => "oracle-cue",
            Guidance::Sighted => "sighted",
        }
    }

    pub fn from_name(s: &str) -> Option<Guidance> {
        Guidance::ALL.into_iter().find(|g| g.name() == s)
    }

    /// The warning mode: the device knows no goal, the wearer walks its own.
    pub fn warns_only(self) -> bool {
        matches!(self, Guidance::Warn | Guidance::WarnModel)
    }

    pub fn uses_runtime(self) -> bool {
        matches!(
            self,
            Guidance::AppOnly
                | Guidance::RuntimeCv
                | Guidance::RuntimeModel
                | Guidance::Planner
                | Guidance::PlannerOracle
                | Guidance::PlannerLearned
                | Guidance::PlannerGoal
                | Guidance::Warn
                | Guidance::WarnModel
                | Guidance::Oracle
        )
    }
}

/// Settings shared by every walk of a run.
#[derive(Clone)]
pub struct LoopConfig {
    /// The board profile (window, cues, camera, arbiter), as `egonav run` reads it.
    pub runtime: Config,
    /// The model for `Guidance::RuntimeModel` and the other modes that
    /// forecast the wearer with it (None: constant velocity stands in).
    pub model: Option<Folds<ModelFile>>,
    pub wearer: WearerConfig,
    pub fps: u32,
    /// Crowd simulated before the walk, the wearer held at the start, seconds.
    pub warmup_s: f32,
    /// The last part of the warm-up the runtime already sees (device switched on, wearer standing).
    pub ready_s: f32,
    /// A walk not at the goal after this many times the sighted walking time of its straight line ends.
    pub timeout_factor: f32,
    /// Within this of the goal the walk has arrived, metres.
    pub arrive_m: f32,
    /// Straight-line length of planned walks, metres.
    pub walk_m: [f32; 2],
    /// People in a site's world (None: drawn from the site's range).
    pub crowd_size: Option<usize>,
    /// Who the people are: social force, ORCA or a replayed recording.
    pub crowd: CrowdKind,
    /// The camera stack's imperfections (`Perception` presets).
    pub noise: NoiseConfig,
    /// Give the guide the goal (false: the guide aims along the forecast, as before issue 18).
    pub use_goal: bool,
    /// The people forecaster of `Guidance::PlannerLearned`.
    pub people: Option<PeopleModels>,
    /// Constant velocity's forecasts count for its safety too (the
    /// runtime's rule); false: the learned forecasts alone.
    pub people_union: bool,
    /// Score the planner's people forecasts against the world's future (the
    /// oracle's forks: slow).
    pub people_score: bool,
    /// With `people_score`: keep the runtime's tracks and their true
    /// futures as training samples, a file per walk in this folder
    /// (`<fold>-<walk seed>.bin`, `Harvest`).
    pub people_harvest: Option<std::path::PathBuf>,
}

/// The models of a run: one, or one per fold of leave-one-scene-out, each
/// used on the replayed recordings of the scene it never saw (and `ship`
/// on simulated crowds).
#[derive(Clone, Debug)]
pub enum Folds<T> {
    One(Arc<T>),
    Each(Vec<(String, Arc<T>)>),
}

/// The learned people forecasters of a run.
pub type PeopleModels = Folds<PeopleFile>;

/// The fold a recording belongs to: its ETH/UCY scene, else TrajNet.
pub fn fold_of(recording: &str) -> &'static str {
    let base = recording.rsplit('/').next().unwrap_or(recording);
    match base {
        b if b.starts_with("biwi_eth") => "eth",
        b if b.starts_with("biwi_hotel") => "hotel",
        b if b.starts_with("crowds_zara01") => "zara1",
        b if b.starts_with("crowds_zara02") => "zara2",
        _ => "trajnet",
    }
}

/// The folder of fold `f` in a folder of folds.
pub fn fold_dir(f: &str) -> String {
    if f == "ship" {
        f.to_string()
    } else {
        format!("fold-{f}")
    }
}

impl<T> Folds<T> {
    pub fn one(m: T) -> Self {
        Folds::One(Arc::new(m))
    }

    /// A model file, or a folder of folds (`fold-<scene>/FILE`, and
    /// `ship/FILE` for simulated crowds), each read by `read`.
    pub fn load(
        path: &std::path::Path,
        file: &str,
        read: impl Fn(&std::path::Path) -> Result<T, String>,
    ) -> Result<Self, String> {
        if !path.is_dir() {
            return Ok(Folds::one(read(path)?));
        }
        let mut folds = Vec::new();
        for f in ["eth", "hotel", "zara1", "zara2", "trajnet", "ship"] {
            let p = path.join(fold_dir(f)).join(file);
            if p.exists() {
                folds.push((f.to_string(), Arc::new(read(&p)?)));
            }
        }
        if folds.is_empty() {
            return Err(format!(
                "{}: no fold-<scene>/{file} or ship/{file} in it",
                path.display()
            ));
        }
        Ok(Folds::Each(folds))
    }

    /// The first of the folds `need` that has no model, as its file's place.
    pub fn missing(&self, need: &[&str], file: &str) -> Option<String> {
        let Folds::Each(folds) = self else {
            return None;
        };
        need.iter()
            .find(|f| !folds.iter().any(|(g, _)| g == *f))
            .map(|f| format!("no model for fold `{f}` ({}/{file})", fold_dir(f)))
    }

    /// The model for a walk in `world`, or why there is none.
    fn for_world(&self, world: &World) -> Result<&T, String> {
        match self {
            Folds::One(m) => Ok(m),
            Folds::Each(folds) => {
                let want = world.replayed().map_or("ship", fold_of);
                folds
                    .iter()
                    .find(|(f, _)| f == want)
                    .map(|(_, m)| &**m)
                    .ok_or_else(|| format!("no model of fold `{want}`"))
            }
        }
    }
}

impl LoopConfig {
    pub fn new(runtime: Config, model: Option<ModelFile>) -> Self {
        LoopConfig {
            runtime,
            model: model.map(Folds::one),
            wearer: WearerConfig::default(),
            fps: 15,
            warmup_s: 6.0,
            ready_s: 2.5,
            timeout_factor: 3.0,
            arrive_m: 0.8,
            walk_m: [10.0, 22.0],
            crowd_size: None,
            crowd: CrowdKind::SocialForce,
            noise: NoiseConfig::default(),
            use_goal: true,
            people: None,
            people_union: true,
            people_score: false,
            people_harvest: None,
        }
    }
}

/// The outcome of one walk under one guidance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WalkResult {
    pub scene: String,
    pub seed: u64,
    pub guidance: String,
    pub start: [f32; 2],
    pub goal: [f32; 2],
    /// The goal the walk had to reach: the navigation app's (the true one
    /// off by the app's error), the true one for the walkers without a device.
    #[serde(default)]
    pub target: [f32; 2],
    pub straight_m: f32,
    pub arrived: bool,
    /// Time to the goal, or walked before the timeout, seconds.
    pub time_s: f32,
    pub path_m: f32,
    pub stopped_s: f32,
    pub reaction_s: f32,
    pub cue_changes: u32,
    pub collisions: Vec<Contact>,
    pub near_misses: Vec<Contact>,
    pub stops: Vec<StopInfo>,
    /// Walk time in each cue state, in the order of `CueState::ALL`, seconds.
    #[serde(default)]
    pub state_s: [f32; 8],
    /// Per frame: t (s), x, z, cue state index in `CueState::ALL` (-1: none).
    pub trace: Vec<[f32; 4]>,
    /// The learned people forecasts against the world's future
    /// (`runtime-planner-learned` with `LoopConfig::people_score`).
    #[serde(default)]
    pub people_errors: Option<PeopleErrors>,
    /// The others' paths (for the picture; not kept in the cache).
    #[serde(skip)]
    pub others: Vec<(u32, Vec<[f32; 2]>)>,
}

/// The walk of `seed` on `scene`: the world (wearer at the start) and a goal
/// the straight line to which is clear of walls and pillars (the navigation
/// app's route is assumed to give such a leg), or None if none was found.
pub fn plan(scene: SceneKind, seed: u64, cfg: &LoopConfig) -> Option<(World, [f32; 2])> {
    if let CrowdKind::Replay(recs) = &cfg.crowd {
        return crowd::plan_replay(recs, seed, cfg);
    }
    let mut seeds = Rng::new(seed ^ scene.tag());
    let world_seed = seeds.next_u64();
    let mut rng = seeds.fork(7);
    let mut world = World::new(Site::new(scene), world_seed, cfg.crowd_size);
    if let CrowdKind::Orca = cfg.crowd {
        world = world.with_orca();
    }
    let start = world.walkers.first()?.pos;
    let mut candidates = vec![world.walkers[0].goal];
    let regions: Vec<[f32; 4]> = world
        .site
        .goals
        .iter()
        .chain(world.site.spawn.iter())
        .copied()
        .collect();
    if regions.is_empty() {
        return None;
    }
    for _ in 0..60 {
        let r = regions[rng.below(regions.len())];
        candidates.push([rng.range(r[0], r[2]), rng.range(r[1], r[3])]);
    }
    let [lo, hi] = cfg.walk_m;
    for c in candidates {
        let d = [c[0] - start[0], c[1] - start[1]];
        let len = d[0].hypot(d[1]);
        if !(len.is_finite() && len >= lo) {
            continue;
        }
        let k = len.min(hi) / len;
        let goal = [start[0] + d[0] * k, start[1] + d[1] * k];
        // The goal keeps clear of walls by more than the STOP distance, or
        // the depth STOP would hold the wearer short of it for ever.
        let far = cfg.runtime.cues.stop_free_m + 1.0;
        if clear_line(&world.site, start, goal, 0.5) && clear_line(&world.site, goal, goal, far) {
            return Some((world, goal));
        }
    }
    None
}

/// Whether the segment from `a` to `b` keeps `margin` from every wall and pillar.
fn clear_line(site: &Site, a: [f32; 2], b: [f32; 2], margin: f32) -> bool {
    let len = (b[0] - a[0]).hypot(b[1] - a[1]);
    let n = (len / 0.2).ceil().max(1.0) as usize;
    (0..=n).all(|i| {
        let s = i as f32 / n as f32;
        let p = [a[0] + (b[0] - a[0]) * s, a[1] + (b[1] - a[1]) * s];
        let l = &site.layout;
        l.walls.iter().all(|w| {
            let q = closest_on_segment(p, w);
            (p[0] - q[0]).hypot(p[1] - q[1]) > margin
        }) && l
            .pillars
            .iter()
            .all(|o| (p[0] - o[0]).hypot(p[1] - o[1]) > o[2] + margin)
    })
}

/// The predictor `guidance` runs. The compute budget is set far out of
/// reach: a model benched for running slow on a busy machine would make the
/// walk depend on the machine's load (the runtime's latency is measured by
/// its own benches, not here).
fn predictor(g: Guidance, model: Option<&ModelFile>, cfg: &LoopConfig) -> Forecaster {
    let arbiter = match g {
        Guidance::PlannerGoal => crate::predict::arbiter::ArbiterConfig {
            enabled: false,
            ..Default::default()
        },
        _ => cfg.runtime.arbiter.clone(),
    };
    match (g, model) {
        (Guidance::RuntimeModel | Guidance::WarnModel | Guidance::PlannerGoal, Some(m)) => {
            match Engine::new(m, Precision::of(m), kernels::detect()) {
                Ok(e) => Forecaster {
                    predictor: Box::new(
                        Fallback::new(Box::new(e), Duration::from_secs(3600))
                            .with_arbiter(&arbiter),
                    ),
                    scene: m.scene.clone(),
                    people: None,
                },
                Err(_) => Box::new(ConstantVelocity).into(),
            }
        }
        _ => Box::new(ConstantVelocity).into(),
    }
}

/// The runtime as `egonav run` builds it, with its own validator, and the
/// board's output stage rendering into what the wearer feels.
struct Device {
    pipeline: Pipeline<Tee<PerceiveSink, Outputs>>,
    validator: Validator,
    seen: PerceiveSink,
    felt: Felt,
    index: u64,
}

/// The profile's board as the wearer meets it: its haptics (a pair or a
/// belt) or, on a board with audio alone, its sound; the loop renders them
/// whatever the profile says about PWM or players. The bool: a pair (a side
/// and a zone, not a bearing).
fn board(rt: &Config, origin_us: Micros) -> (Outputs, Felt, bool) {
    let u = &rt.user;
    let pair = || HapticConfig {
        layout: HapticLayout::Pair,
        motors: 2,
        intensity: 0.8,
        tick_hz: 100.0,
        blend: true,
        on_tick: false,
        pwm: None,
    };
    match (&rt.output.haptic, &rt.output.audio) {
        (None, Some(a)) => {
            let felt = Felt::audio(a.sample_rate, origin_us);
            let r = AudioRenderer::new(a.sample_rate, a.volume * u.intensity);
            (Outputs::new().with_audio(r, felt.clone()), felt, false)
        }
        (h, _) => {
            let h = h.clone().unwrap_or_else(pair);
            let felt = Felt::haptic(h.motors as usize, h.intensity * u.intensity);
            let r = haptic_renderer(&h, u);
            let coarse = h.layout == HapticLayout::Pair;
            (Outputs::new().with_haptic(r, felt.clone()), felt, coarse)
        }
    }
}

impl Device {
    /// `people`: the planner's forecaster of the people around (None: the
    /// runtime's constant velocity), `union` as `Guide::with_forecast`'s.
    fn new(
        g: Guidance,
        cfg: &LoopConfig,
        model: Option<&ModelFile>,
        goal: [f32; 2],
        people: Option<Box<dyn Forecast + Send>>,
        union: bool,
    ) -> (Device, bool) {
        let mut rt = cfg.runtime.clone();
        match g {
            Guidance::AppOnly => rt.cues.hazards = false,
            Guidance::Planner
            | Guidance::PlannerOracle
            | Guidance::PlannerLearned
            | Guidance::PlannerGoal
            | Guidance::Warn
            | Guidance::WarnModel => rt.cues.guide = GuideKind::Planner,
            _ => {}
        }
        // The warning mode's device knows nothing of the wearer's goal.
        let use_goal = cfg.use_goal && !g.warns_only();
        let Forecaster {
            predictor: p,
            scene,
            ..
        } = predictor(g, model, cfg);
        let window = Window::new(&rt.window, MAX_CODE).with_scene_encoders(scene);
        let mut guide = Guide::with_camera(&rt.cues, &rt.camera).with_max_fps(rt.input.max_fps);
        if let Some(f) = people {
            guide = guide.with_forecast(f, union);
        }
        let seen = PerceiveSink::default();
        let (outputs, felt, coarse) = board(&rt, T0_US);
        let budget = Duration::from_secs(3600);
        let sink = Tee(seen.clone(), outputs);
        let mut pipeline = Pipeline::new(window, p, guide, sink, budget, Deadline::Stage);
        // The window and the guide both take the goal (`Pipeline::set_goal`).
        pipeline.set_goal(use_goal.then_some(goal));
        let dev = Device {
            pipeline,
            validator: Validator::new(&rt.camera, &rt.input).with_code_dim(MAX_CODE),
            seen,
            felt,
            index: 0,
        };
        (dev, coarse)
    }

    fn on_frame(&mut self, mut frame: Frame) {
        let i = self.index;
        self.index += 1;
        let t = frame.t_us;
        match self.validator.check(i, &mut frame) {
            Ok(q) => self.pipeline.on_frame(&frame, q, Instant::now()),
            Err(_) => self.pipeline.on_time(t),
        }
    }
}

/// Frame clock at the first frame the device sees.
const T0_US: Micros = 1_000_000;
/// People further than this are not rendered (as in `Episode`).
const VIEW_RANGE_M: f32 = 26.0;

/// Pushes the kinematic wearer out of walls and pillars, and back if its
/// step crossed a wall (the world's own constraint for its walkers).
fn keep_out_of_walls(site: &Site, old: [f32; 2], mut p: [f32; 2], r: f32) -> [f32; 2] {
    let l = &site.layout;
    for s in &l.walls {
        let q = closest_on_segment(p, s);
        let d = (p[0] - q[0]).hypot(p[1] - q[1]);
        if d < r && d > 1e-6 {
            let k = (r + 1e-4) / d;
            p = [q[0] + (p[0] - q[0]) * k, q[1] + (p[1] - q[1]) * k];
        }
    }
    for o in &l.pillars {
        let d = (p[0] - o[0]).hypot(p[1] - o[1]);
        let want = o[2] + r;
        if d < want && d > 1e-6 {
            let k = (want + 1e-4) / d;
            p = [o[0] + (p[0] - o[0]) * k, o[1] + (p[1] - o[1]) * k];
        }
    }
    if l.walls.iter().any(|s| segments_cross(old, p, s)) {
        old
    } else {
        p
    }
}

/// A blind walker cannot walk through someone: after a contact it is held
/// at the other's surface (the contact itself has been counted).
fn keep_out_of_people(w: &World, mut p: [f32; 2]) -> [f32; 2] {
    let r = w.walkers[0].radius;
    for o in &w.walkers[1..] {
        let d = (p[0] - o.pos[0]).hypot(p[1] - o.pos[1]);
        let want = r + o.radius;
        if d < want && d > 1e-6 {
            let k = want / d;
            p = [
                o.pos[0] + (p[0] - o.pos[0]) * k,
                o.pos[1] + (p[1] - o.pos[1]) * k,
            ];
        }
    }
    p
}

fn state_index(s: Option<CueState>) -> f32 {
    s.and_then(|s| CueState::ALL.iter().position(|&x| x == s))
        .map_or(-1.0, |i| i as f32)
}

/// A frame on its way from the camera stack to the runtime.
struct InFlight {
    due_s: f32,
    frame: Frame,
    /// The truth at its capture, for the oracle's forecasts.
    capture: Option<Capture>,
}

/// One walk: `world` with the wearer (walker 0) at the start, `goal`, under
/// `guidance`; `seed` draws the wearer's reaction delay, aim errors and
/// veer, and the perception's noise. Deterministic for its inputs.
pub fn run(
    mut world: World,
    goal: [f32; 2],
    guidance: Guidance,
    cfg: &LoopConfig,
    scene: &str,
    seed: u64,
) -> WalkResult {
    let dt = 1.0 / PHYSICS_HZ;
    let fps = cfg.fps.clamp(1, PHYSICS_HZ as u32);
    let per_frame = (PHYSICS_HZ / fps as f32).round().max(1.0) as u64;
    let frame_dt = per_frame as f32 * dt;
    let frame_us = 1_000_000 / fps as u64;
    let start = world.walkers[0].pos;
    let h0 = bearing(goal[0] - start[0], goal[1] - start[1]);
    let v0 = world.walkers[0].v0;
    let straight = (goal[0] - start[0]).hypot(goal[1] - start[1]);
    let max_s = cfg.timeout_factor * straight / v0.max(0.3) + 10.0;
    // The no-guidance walker is the kinder baseline: no veer, no error.
    let wearer_cfg = if guidance == Guidance::Blind {
        WearerConfig {
            veer_deg: 0.0,
            ..cfg.wearer.clone()
        }
    } else {
        cfg.wearer.clone()
    };
    // The oracle's runtime sees the truth of the camera's view.
    let perception = if guidance == Guidance::Oracle {
        NoiseConfig::default()
    } else {
        cfg.noise.clone()
    };
    let mut noise = NoiseState::new(&perception, Rng::new(seed).fork(1));
    let latency_s = noise.latency_s();
    // The navigation app's goal: the true goal off by the app's own
    // localisation error (the oracle's too: the app is not the camera),
    // handed to the runtime in the SLAM frame its poses are in. A walk
    // arrives at the goal the app gives (the no-guidance walker at the true
    // one), so the app's error is the app's, not the guide's.
    let app_goal = |n: &NoiseState| {
        let e = n.app_error();
        [goal[0] + e[0], goal[1] + e[1]]
    };
    let mut target = match guidance {
        Guidance::Blind | Guidance::Unaided | Guidance::Warn | Guidance::WarnModel => goal,
        Guidance::Oracle => app_goal(&NoiseState::new(&cfg.noise, Rng::new(seed).fork(1))),
        _ => app_goal(&noise),
    };
    let mut epoch = noise.epoch();
    let scoring =
        matches!(guidance, Guidance::Planner | Guidance::PlannerLearned) && cfg.people_score;
    let harvest = cfg
        .people_harvest
        .as_ref()
        .filter(|_| scoring)
        .map(|_| Arc::new(std::sync::Mutex::new(Harvest::default())));
    let fold = world.replayed().map_or("synth", fold_of);
    let oracle = (guidance == Guidance::PlannerOracle || scoring).then(TrueFutures::default);
    let people_errors = std::sync::Arc::new(std::sync::Mutex::new(PeopleErrors::default()));
    let mut next_fork_s = f32::NEG_INFINITY;
    let (mut device, coarse) = match guidance.uses_runtime() {
        true => {
            let people: Option<Box<dyn Forecast + Send>> = match (guidance, &cfg.people) {
                (Guidance::PlannerOracle, _) => oracle.clone().map(|o| Box::new(o) as _),
                (Guidance::PlannerLearned, Some(m)) => m.for_world(&world).ok().map(|f| {
                    Box::new(Learned::new(f, kernels::detect(), MIN_SCORED))
                        as Box<dyn Forecast + Send>
                }),
                _ => None,
            };
            let people = match &oracle {
                Some(o) if scoring => {
                    let inner =
                        people.unwrap_or_else(|| Box::new(crate::forecast::ConstantVelocity));
                    Some(Box::new(Scored::new(
                        inner,
                        o.clone(),
                        people_errors.clone(),
                        harvest.clone(),
                    )) as Box<dyn Forecast + Send>)
                }
                _ => people,
            };
            let union = guidance != Guidance::PlannerLearned || cfg.people_union;
            let model = cfg.model.as_ref().and_then(|m| m.for_world(&world).ok());
            let (d, coarse) =
                Device::new(guidance, cfg, model, noise.to_slam(target), people, union);
            (Some(d), coarse)
        }
        false => (None, false),
    };
    let mut wearer =
        Wearer::new(&wearer_cfg, seed ^ 0x7765_6172, start, h0, v0).with_coarse_cues(coarse);
    world.set_sighted_wearer(guidance == Guidance::Sighted);
    let mut in_flight: std::collections::VecDeque<InFlight> = std::collections::VecDeque::new();
    let mut tracker = Tracker::default();
    let mut trace = Vec::with_capacity(((max_s + 1.0) * fps as f32) as usize);
    let mut others: Vec<(u32, Vec<[f32; 2]>)> = world.walkers[1..]
        .iter()
        .map(|w| (w.id, Vec::new()))
        .collect();
    let mut stops: Vec<StopInfo> = Vec::new();
    let mut events_seen = 0;

    let warm_steps = (cfg.warmup_s.max(0.0) * PHYSICS_HZ).round() as u64;
    let ready_from = warm_steps.saturating_sub((cfg.ready_s.max(0.0) * PHYSICS_HZ).round() as u64);
    let walk_steps = (max_s * PHYSICS_HZ).ceil() as u64;
    let mut frame_k: u64 = 0;
    let mut arrived = false;
    let mut time_s = max_s;
    let radius = world.walkers[0].radius;
    // Walk time of frame-clock time 0 (frame k is captured at walk time
    // `clock_s + t_us`), for the percepts the board renders on that clock.
    // Frames are taken on every `per_frame`-th step from `ready_from` on.
    let first_k = ready_from.next_multiple_of(per_frame);
    let clock_s = (first_k as f32 - warm_steps as f32) * dt - T0_US as f32 * 1e-6;
    // The frame clock at the walk's first frame: events before are the warm-up's.
    let walk0_us = T0_US + warm_steps.saturating_sub(first_k).div_ceil(per_frame) * frame_us;
    let mut vel = [0.0f32; 2];
    let mut vis = heapless::Vec::new();

    for k in 0..warm_steps + walk_steps {
        let walking = k >= warm_steps;
        let t_s = (k as f32 - warm_steps as f32) * dt;
        let old = world.walkers[0].pos;
        if !walking {
            pin(&mut world, start, h0);
            world.step(dt);
            pin(&mut world, start, h0);
        } else if guidance == Guidance::Sighted {
            world.walkers[0].goal = target;
            world.step(dt);
            world.walkers[0].goal = target;
        } else {
            let w0 = &mut world.walkers[0];
            w0.vel = [
                wearer.speed * wearer.heading.sin(),
                wearer.speed * wearer.heading.cos(),
            ];
            world.step(dt);
            let p = wearer.pos;
            let to_goal = bearing(goal[0] - p[0], goal[1] - p[1]);
            match guidance {
                Guidance::Blind => wearer.steer_blind(to_goal),
                Guidance::Unaided | Guidance::Warn | Guidance::WarnModel => {
                    wearer.steer_own(t_s, to_goal)
                }
                _ => {}
            }
            let v = wearer.step(t_s, dt);
            let p = keep_out_of_walls(&world.site, old, wearer.pos, radius);
            wearer.pos = p;
            let w0 = &mut world.walkers[0];
            w0.pos = p;
            w0.vel = v;
            w0.heading = wearer.heading;
            let moved = (p[0] - old[0]).hypot(p[1] - old[1]);
            w0.phase = (w0.phase + std::f32::consts::TAU * moved / 1.4) % std::f32::consts::TAU;
        }
        if walking {
            let me = &world.walkers[0];
            let moved = (me.pos[0] - old[0]).hypot(me.pos[1] - old[1]);
            vel = if guidance == Guidance::Sighted {
                me.vel
            } else {
                [
                    wearer.speed * wearer.heading.sin(),
                    wearer.speed * wearer.heading.cos(),
                ]
            };
            tracker.observe(&world, t_s, dt, moved, vel);
            if guidance != Guidance::Sighted {
                let p = keep_out_of_people(&world, wearer.pos);
                wearer.pos = p;
                world.walkers[0].pos = p;
            }
        }
        let runtime_frame = device.is_some() && k >= ready_from;
        if k % per_frame == 0 && (walking || runtime_frame) {
            let t_us = T0_US + frame_k * frame_us;
            frame_k += 1;
            let me = &world.walkers[0];
            let truth = CameraPose {
                x: me.pos[0],
                z: me.pos[1],
                heading: me.heading + 0.02 * me.phase.sin(),
                bob: 0.015 * (2.0 * me.phase).sin(),
            };
            let true_pose = noise.camera_pose(&truth, me.phase);
            let agents = world.agents(VIEW_RANGE_M);
            let cam = &cfg.runtime.camera;
            let mut people =
                observe_people_seen(cam, &true_pose, &agents, &world.site.layout, &mut vis);
            if walking {
                tracker.saw(t_s, people.iter().map(|p| p.track_id));
                // By id: a replayed crowd's people join and leave.
                for w in &world.walkers[1..] {
                    match others.iter_mut().find(|o| o.0 == w.id) {
                        Some(o) => o.1.push(w.pos),
                        None => others.push((w.id, vec![w.pos])),
                    }
                }
            }
            if let Some(dev) = device.as_mut() {
                let frame_s = frame_k as f32 * frame_dt;
                let pose = noise.pose(
                    truth.x,
                    truth.z,
                    truth.heading,
                    truth.bob,
                    frame_s,
                    frame_dt,
                );
                noise.detect(cam, frame_s, &mut people, &vis);
                let capture = oracle.as_ref().map(|o| {
                    if t_s >= next_fork_s {
                        o.fork(&world, world.walkers[0].vel, t_s);
                        next_fork_s = t_s + oracle::FORK_S;
                    }
                    Capture::of(&world, &noise, t_s)
                });
                let (s, d) = render_maps(cam, &true_pose, &world.site.layout, &agents);
                // After a re-initialisation the app registers its goal in
                // the new map, with a new error of its own (the warning
                // mode has no app: its wearer's goal is its own).
                if noise.epoch() != epoch && !guidance.warns_only() {
                    epoch = noise.epoch();
                    target = app_goal(&noise);
                    dev.pipeline
                        .set_goal(cfg.use_goal.then(|| noise.to_slam(target)));
                }
                in_flight.push_back(InFlight {
                    due_s: t_s + latency_s,
                    frame: Frame {
                        t_us,
                        pose,
                        people,
                        semantics: Scene::Map(s),
                        depth: Scene::Map(d),
                    },
                    capture,
                });
            }
        }
        // Frames reach the runtime after the camera stack's latency; what
        // the board renders on their clock reaches the wearer that much later.
        if let Some(dev) = device.as_mut() {
            while in_flight.front().is_some_and(|f| f.due_s <= t_s + 1e-4) {
                let Some(f) = in_flight.pop_front() else {
                    break;
                };
                if let (Some(o), Some(c)) = (&oracle, f.capture) {
                    o.judge(c);
                }
                dev.on_frame(f.frame);
                let seen = dev.seen.0.borrow();
                for e in &seen.events[events_seen..] {
                    if e.0 >= walk0_us && matches!(e.1, CueState::Stop | CueState::Wait) {
                        stops.push(StopInfo {
                            t_s,
                            reason: String::new(),
                            ttc_s: None,
                            hazard_to_stop_s: None,
                            timing: None,
                            speed: vel[0].hypot(vel[1]),
                            state: e.1.name().to_string(),
                            truth: tracker.truth(&world, vel, t_s),
                        });
                    }
                }
                events_seen = seen.events.len();
                if walking {
                    match wearer_cfg.sense {
                        Sense::Exact => wearer.perceive(
                            t_s,
                            seen.state.unwrap_or(CueState::Fail),
                            seen.bearing_deg,
                        ),
                        Sense::Rendered => {
                            for p in dev.felt.take() {
                                let at = clock_s + p.t_us as f32 * 1e-6 + latency_s;
                                wearer.perceive(at.max(0.0), p.state, p.rel_deg);
                            }
                        }
                    }
                } else {
                    dev.felt.take();
                }
            }
        }
        if walking && k % per_frame == 0 {
            let st = device.as_ref().and_then(|d| d.seen.0.borrow().state);
            tracker.cue = state_index(st) as i8;
            let p = me_pos(&world);
            trace.push([t_s, p[0], p[1], state_index(st)]);
        }
        if walking {
            let p = me_pos(&world);
            if (target[0] - p[0]).hypot(target[1] - p[1]) < cfg.arrive_m {
                arrived = true;
                time_s = t_s + dt;
                break;
            }
        }
    }

    let cue_changes = match device {
        Some(d) => {
            let (_, sink, _) = d.pipeline.finish();
            let p = sink.0.0.borrow();
            // The runtime's own record of each STOP (as the replay summary
            // keeps it), beside the truth recorded when it fired.
            let mut own = p.stops.iter().filter(|s| s.t_us >= walk0_us);
            for st in stops.iter_mut().filter(|s| s.state == "STOP") {
                let Some(s) = own.next() else { break };
                st.reason = s.reason.to_string();
                st.ttc_s = s.hazard.and_then(|h| h.ttc_s);
                st.hazard_to_stop_s = s.hazard_to_stop_s().map(|v| v as f32);
                st.timing = s.timing().map(|t| t.name().to_string());
            }
            p.events.iter().filter(|e| e.0 >= walk0_us).count() as u32
        }
        None => 0,
    };
    let mut state_s = [0.0f32; 8];
    for w in trace.windows(2) {
        if let Ok(i) = usize::try_from(w[0][3] as i64) {
            state_s[i.min(7)] += w[1][0] - w[0][0];
        }
    }
    let result = WalkResult {
        scene: scene.to_string(),
        seed,
        guidance: guidance.name().to_string(),
        start,
        goal,
        target,
        straight_m: straight,
        arrived,
        time_s,
        path_m: tracker.path_m,
        stopped_s: tracker.stopped_s,
        reaction_s: if guidance.uses_runtime() {
            wearer.delay_s()
        } else {
            0.0
        },
        cue_changes,
        collisions: tracker.collisions,
        near_misses: tracker.near_misses,
        stops,
        state_s,
        trace,
        others,
        people_errors: scoring.then(|| *people_errors.lock().unwrap_or_else(|e| e.into_inner())),
    };
    if let (Some(dir), Some(h)) = (&cfg.people_harvest, &harvest) {
        let h = h.lock().unwrap_or_else(|e| e.into_inner());
        let path = dir.join(format!("{fold}-{seed}.bin"));
        if let Err(e) = crate::file::write_atomic(&path, &h.to_bytes()) {
            crate::log::warning!("{}: cannot write the harvest: {e}", path.display());
        }
    }
    result
}

fn me_pos(w: &World) -> [f32; 2] {
    w.walkers[0].pos
}

/// Holds the wearer at the start, facing the goal, before the walk.
fn pin(w: &mut World, start: [f32; 2], heading: f32) {
    let me = &mut w.walkers[0];
    me.pos = start;
    me.vel = [0.0, 0.0];
    me.heading = heading;
}

/// A planned walk under one guidance (None: no clear walk for this seed).
pub fn walk(
    scene: SceneKind,
    seed: u64,
    guidance: Guidance,
    cfg: &LoopConfig,
) -> Option<WalkResult> {
    let (world, goal) = plan(scene, seed, cfg)?;
    Some(run(world, goal, guidance, cfg, scene.name(), seed))
}
