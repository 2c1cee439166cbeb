//! The oracle bound of issue 25: the planner given the true future of the
//! people the camera has seen, through the people model's forecast trait,
//! so the loop measures how much any forecast of the others could gain over
//! constant velocity before a learned one is built.
//!
//! The truth is the world's own: every `FORK_S` the walk's world is cloned
//! and run on `HORIZON_S` with the wearer holding its velocity. On a
//! replayed crowd (nobody reacts) that is exactly what the people will do;
//! on the social-force and ORCA crowds it is what they will do if the
//! wearer holds its course, the best a forecast made now can know. Only the
//! forecasts are true: the runtime's tracks, ranges and ids stay as the
//! noisy perception gives them, and a track the oracle cannot place on a
//! walker (an id the tracker has switched away, re-identified by the people
//! model) gets the nearest walker within `MATCH_M`, else constant velocity.

use std::sync::{Arc, Mutex};

use crate::forecast::{
    ConstantVelocity, FORECAST_DT_S, FORECAST_STEPS, Forecast, GroundSample, PersonForecast,
    TrackEstimate, Wearer,
};
use crate::model::people;
use crate::sim::world::noise::NoiseState;
use crate::sim::world::{PHYSICS_HZ, World};

/// The world is run ahead this often, seconds of walk.
pub const FORK_S: f32 = 0.4;
/// And this far: the forecasts' 4 s, from a frame up to `FORK_S` (plus the
/// camera stack's latency) after the fork.
const HORIZON_S: f32 = 5.5;
/// A track with no known walker takes the nearest within this, metres.
const MATCH_M: f32 = 1.0;
/// The standard deviation the oracle gives its positions, metres.
const SD_M: f32 = 0.05;

/// What the oracle knows at one frame's capture.
#[derive(Clone, Debug, Default)]
pub struct Capture {
    /// Walk time of the capture, seconds.
    pub t_s: f32,
    pub wearer: [f32; 2],
    /// The SLAM frame's yaw offset as `NoiseState::to_slam_orientation` applies it.
    pub to_slam: [f32; 4],
    /// Tracker id and true walker id.
    pub ids: Vec<(u32, u32)>,
}

impl Capture {
    pub fn of(world: &World, noise: &NoiseState, t_s: f32) -> Capture {
        let a = noise.to_slam_orientation([1.0, 0.0]);
        let b = noise.to_slam_orientation([0.0, 1.0]);
        Capture {
            t_s,
            wearer: world.walkers[0].pos,
            to_slam: [a[0], b[0], a[1], b[1]],
            ids: noise.track_ids().collect(),
        }
    }

    fn rotate(&self, v: [f32; 2]) -> [f32; 2] {
        let m = self.to_slam;
        [m[0] * v[0] + m[1] * v[1], m[2] * v[0] + m[3] * v[1]]
    }

    /// The inverse rotation (SLAM orientation to the world's).
    fn unrotate(&self, v: [f32; 2]) -> [f32; 2] {
        let m = self.to_slam;
        [m[0] * v[0] + m[2] * v[1], m[1] * v[0] + m[3] * v[1]]
    }
}

#[derive(Default)]
struct Truth {
    /// Walk time of each path's first sample; samples are 1/PHYSICS_HZ apart.
    t0_s: f32,
    /// Per walker id, its world positions from `t0_s` on.
    paths: Vec<(u32, Vec<[f32; 2]>)>,
    /// The frame being judged.
    frame: Capture,
}

impl Truth {
    fn at(&self, path: &[[f32; 2]], t_s: f32) -> [f32; 2] {
        let x = ((t_s - self.t0_s) * PHYSICS_HZ).max(0.0);
        let i = (x.floor() as usize).min(path.len() - 1);
        let j = (i + 1).min(path.len() - 1);
        let f = (x - i as f32).clamp(0.0, 1.0);
        [
            path[i][0] + f * (path[j][0] - path[i][0]),
            path[i][1] + f * (path[j][1] - path[i][1]),
        ]
    }

    /// The path of the walker a track stands for.
    fn path_of(&self, est: &TrackEstimate) -> Option<&[[f32; 2]]> {
        let f = &self.frame;
        let truth = f
            .ids
            .iter()
            .find(|(id, _)| *id == est.id)
            .map_or(est.id, |&(_, t)| t);
        if let Some((_, p)) = self
            .paths
            .iter()
            .find(|(w, p)| *w == truth && !p.is_empty())
        {
            return Some(p);
        }
        // The estimate's place in the world, and the walker nearest it.
        let d = f.unrotate(est.pos);
        let at = [f.wearer[0] + d[0], f.wearer[1] + d[1]];
        self.paths
            .iter()
            .filter(|(_, p)| !p.is_empty())
            .map(|(_, p)| {
                let q = self.at(p, f.t_s);
                ((q[0] - at[0]).hypot(q[1] - at[1]), p)
            })
            .filter(|(d, _)| *d <= MATCH_M)
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, p)| p.as_slice())
    }
}

/// The true futures, shared between the loop (which runs the world ahead
/// and says which frame is judged) and the runtime's guide (which asks).
#[derive(Clone, Default)]
pub struct TrueFutures(Arc<Mutex<Truth>>);

impl TrueFutures {
    /// Runs a clone of `world` on with the wearer (walker 0) at `vel`.
    pub fn fork(&self, world: &World, vel: [f32; 2], t_s: f32) {
        let mut w = world.clone();
        let dt = 1.0 / PHYSICS_HZ;
        let steps = (HORIZON_S * PHYSICS_HZ).ceil() as usize;
        let mut paths: Vec<(u32, Vec<[f32; 2]>)> =
            w.walkers[1..].iter().map(|p| (p.id, vec![p.pos])).collect();
        let p0 = w.walkers[0].pos;
        for k in 1..=steps {
            w.walkers[0].vel = vel;
            w.step(dt);
            let t = k as f32 * dt;
            let me = &mut w.walkers[0];
            me.pos = [p0[0] + vel[0] * t, p0[1] + vel[1] * t];
            me.vel = vel;
            for p in &w.walkers[1..] {
                match paths.iter_mut().find(|(id, _)| *id == p.id) {
                    Some((_, v)) => v.push(p.pos),
                    // Someone joining a replay later: held at where they
                    // appear for the steps before (never read: they are not
                    // in view before they exist).
                    None => paths.push((p.id, vec![p.pos; k + 1])),
                }
            }
        }
        let mut t = self.0.lock().unwrap_or_else(|e| e.into_inner());
        t.t0_s = t_s;
        t.paths = paths;
    }

    /// The frame the guide judges next was captured as `c` says.
    pub fn judge(&self, c: Capture) {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).frame = c;
    }
}

impl Forecast for TrueFutures {
    fn name(&self) -> &'static str {
        "oracle (the world's future)"
    }

    fn forecast(
        &mut self,
        wearer: &Wearer,
        now: &TrackEstimate,
        history: &[GroundSample],
        out: &mut PersonForecast,
    ) {
        let t = self.0.lock().unwrap_or_else(|e| e.into_inner());
        let Some(path) = t.path_of(now) else {
            return ConstantVelocity.forecast(wearer, now, history, out);
        };
        let f = &t.frame;
        let rel = |s: f32| {
            let q = t.at(path, f.t_s + s);
            f.rotate([q[0] - f.wearer[0], q[1] - f.wearer[1]])
        };
        out.id = now.id;
        out.now = rel(0.0);
        out.now_sd = SD_M;
        for k in 0..FORECAST_STEPS {
            out.at[k] = rel((k + 1) as f32 * FORECAST_DT_S);
            out.sd[k] = SD_M;
        }
    }
}

/// Errors of a forecaster of the people against the world's future (the
/// oracle's) now and at 1, 2 and 3 s ahead: sums of displacement errors
/// (metres) and counts, for the forecaster and for constant velocity on
/// the same tracks (the runtime's own, as the noisy perception gives them).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PeopleErrors {
    pub n: [u64; 4],
    pub model: [f64; 4],
    pub cv: [f64; 4],
}

impl PeopleErrors {
    pub fn add(&mut self, o: &PeopleErrors) {
        for k in 0..4 {
            self.n[k] += o.n[k];
            self.model[k] += o.model[k];
            self.cv[k] += o.cv[k];
        }
    }
}

/// Training samples for the people forecaster from the runtime's own
/// tracks: per sample the features (`model::people::features`) and the
/// head that would have given the true future (its correction over
/// constant velocity), `INPUTS + OUTPUTS` floats; one per track every
/// `FORK_S` at most.
#[derive(Default)]
pub struct Harvest {
    pub samples: Vec<f32>,
    last: Vec<(u32, u64)>,
}

/// The magic of a harvest file; then u32 LE `INPUTS`, u32 LE `OUTPUTS`,
/// then the samples as f32 LE.
pub const HARVEST_MAGIC: [u8; 8] = *b"EGONAVH\0";

impl Harvest {
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(16 + 4 * self.samples.len());
        b.extend_from_slice(&HARVEST_MAGIC);
        b.extend_from_slice(&(people::INPUTS as u32).to_le_bytes());
        b.extend_from_slice(&(people::OUTPUTS as u32).to_le_bytes());
        for v in &self.samples {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b
    }
}

/// A forecaster of the people scored as it runs: every forecast of a track
/// seen on the frame and placed on a walker is compared with the walker's
/// true future (and, with a harvest, kept as a training sample). The
/// forecasts it gives are the inner forecaster's.
pub struct Scored {
    inner: Box<dyn Forecast + Send>,
    truth: TrueFutures,
    errors: Arc<Mutex<PeopleErrors>>,
    harvest: Option<Arc<Mutex<Harvest>>>,
}

impl Scored {
    pub fn new(
        inner: Box<dyn Forecast + Send>,
        truth: TrueFutures,
        errors: Arc<Mutex<PeopleErrors>>,
        harvest: Option<Arc<Mutex<Harvest>>>,
    ) -> Scored {
        Scored {
            inner,
            truth,
            errors,
            harvest,
        }
    }
}

impl Forecast for Scored {
    fn name(&self) -> &'static str {
        self.inner.name()
    }

    fn forecast(
        &mut self,
        wearer: &Wearer,
        now: &TrackEstimate,
        history: &[GroundSample],
        out: &mut PersonForecast,
    ) {
        self.inner.forecast(wearer, now, history, out);
        if now.unseen_s > 0.0 {
            return;
        }
        let mut cv = PersonForecast::default();
        ConstantVelocity.forecast(wearer, now, history, &mut cv);
        let t = self.truth.0.lock().unwrap_or_else(|e| e.into_inner());
        let Some(path) = t.path_of(now) else {
            return;
        };
        let f = &t.frame;
        let mut e = self.errors.lock().unwrap_or_else(|e| e.into_inner());
        for k in 0..4 {
            let s = k as f32;
            let q = t.at(path, f.t_s + s);
            let truth = f.rotate([q[0] - f.wearer[0], q[1] - f.wearer[1]]);
            let err = |pf: &PersonForecast| {
                let (p, _) = pf.at_time(s);
                (p[0] - truth[0]).hypot(p[1] - truth[1]) as f64
            };
            e.n[k] += 1;
            e.model[k] += err(out);
            e.cv[k] += err(&cv);
        }
        let Some(h) = &self.harvest else {
            return;
        };
        let mut h = h.lock().unwrap_or_else(|e| e.into_inner());
        let every_us = (FORK_S * 1e6) as u64 - 1_000;
        match h.last.iter_mut().find(|(id, _)| *id == now.id) {
            Some((_, t)) if wearer.t_us.saturating_sub(*t) < every_us => return,
            Some((_, t)) => *t = wearer.t_us,
            None => h.last.push((now.id, wearer.t_us)),
        }
        let (x, turn) = people::features(wearer, now, history);
        let mut head = [0.0f32; people::OUTPUTS];
        for k in 0..FORECAST_STEPS {
            let s = (k + 1) as f32 * FORECAST_DT_S;
            let q = t.at(path, f.t_s + s);
            let truth = f.rotate([q[0] - f.wearer[0], q[1] - f.wearer[1]]);
            let d = turn.to_features([
                truth[0] - (now.pos[0] + now.vel[0] * s),
                truth[1] - (now.pos[1] + now.vel[1] * s),
            ]);
            head[2 * k] = d[0];
            head[2 * k + 1] = d[1];
        }
        if x.iter().chain(&head).all(|v| v.is_finite()) {
            h.samples.extend_from_slice(&x);
            h.samples.extend_from_slice(&head);
        }
    }
}
