//! The synthetic egocentric crowd world: social-force pedestrians walking to
//! goals, alone and in groups, stopping now and then, on floor plans like the
//! paper's collection sites, and a camera wearer who walks among them with the
//! same behaviour. Speeds, stops, company and crowd sizes are calibrated
//! against real ETH/UCY walkers (`docs/calibration.md`).
//! It exists because TISS cannot be downloaded: it gives every modality the
//! model uses, with ground truth, deterministically for a seed.
//!
//! [`World`] is the physics; [`Episode`] puts the chest camera of `sim::camera`
//! on the wearer and turns the world into `Frame`s (plus ground-truth
//! snapshots for the dataset's statistics).

mod episode;
pub mod force;
pub mod layout;
pub mod noise;
pub mod orca;
pub mod replay;
pub mod rng;

pub use episode::{Episode, EpisodeConfig, MapPolicy};
pub use force::SocialParams;
pub use layout::{SceneKind, Site};
pub use noise::{NoiseConfig, NoiseState, Perception};
pub use orca::{OrcaCrowd, OrcaParams};
pub use replay::{ReplayCrowd, ReplayRecording, ReplayTrack};
pub use rng::Rng;

use crate::sim::camera::Agent;
use crate::truth::{Snapshot, SnapshotPerson};

pub(crate) type V2 = [f32; 2];

pub(crate) fn add(a: V2, b: V2) -> V2 {
    [a[0] + b[0], a[1] + b[1]]
}
pub(crate) fn sub(a: V2, b: V2) -> V2 {
    [a[0] - b[0], a[1] - b[1]]
}
pub(crate) fn scale(a: V2, s: f32) -> V2 {
    [a[0] * s, a[1] * s]
}
pub(crate) fn dot(a: V2, b: V2) -> f32 {
    a[0] * b[0] + a[1] * b[1]
}
pub(crate) fn len(a: V2) -> f32 {
    dot(a, a).sqrt()
}

/// Body radius of every simulated person (shoulder half-width plus a margin).
pub const BODY_RADIUS: f32 = 0.25;
/// Gait cycle length: one left and one right step.
const STRIDE_M: f32 = 1.4;
/// Physics steps per second (frames are rendered at their own rate).
pub const PHYSICS_HZ: f32 = 30.0;

/// One simulated person. Index 0 of [`World::walkers`] is the camera wearer.
#[derive(Clone, Debug)]
pub struct Walker {
    pub id: u32,
    pub pos: V2,
    pub vel: V2,
    pub heading: f32,
    pub phase: f32,
    pub radius: f32,
    /// Preferred speed (m/s).
    pub v0: f32,
    pub goal: V2,
    pub goal_region: usize,
    /// Index into [`World::groups`].
    pub group: Option<u32>,
    /// Index of the walker it is following, if any.
    pub leader: Option<usize>,
    /// Best distance to the goal so far and when it was reached, to re-goal a stuck walker.
    best_dist: f32,
    best_t: f32,
    /// Standing still until this time (s); 0 while walking.
    pause_until: f32,
}

impl Walker {
    /// Standing still at time `t` (a stop, not a walker held up by others).
    pub fn paused(&self, t: f32) -> bool {
        self.pause_until > t
    }
}

/// How walker 0, the camera wearer, lives in the world.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WearerRole {
    /// Like everyone else: sometimes with company, sometimes stopping (the
    /// datasets: real wearers do both).
    Pedestrian,
    /// Alone and never stopping of its own accord: a wearer steered or moved
    /// from outside (the closed loop).
    Driven,
}

/// What the physics did, over the whole run, for the plausibility checks.
#[derive(Clone, Debug, Default)]
pub struct WorldStats {
    pub steps: u64,
    /// Smallest centre distance minus the two radii over all pairs and steps (m; < 0 = overlap).
    pub min_gap: f32,
    /// Steps in which someone's movement crossed a wall segment.
    pub wall_crossings: u64,
    /// Smallest distance of a body surface to a wall or obstacle (m; < 0 = inside).
    pub min_wall_gap: f32,
    pub regoals: u64,
}

/// Who moves the people of a [`World`] (dispatched in [`World::step`]).
#[derive(Clone, Debug, Default)]
pub enum Crowd {
    /// The project's social force (`force`), calibrated on ETH/UCY.
    #[default]
    SocialForce,
    /// ORCA (reciprocal velocity obstacles, `orca`): the same walkers and
    /// goals, another way of avoiding.
    Orca(OrcaCrowd),
    /// Recorded real people (`replay`), not reacting to anyone.
    Replay(ReplayCrowd),
}

#[derive(Clone)]
pub struct World {
    pub site: Site,
    pub wearer_role: WearerRole,
    /// Index 0 is the wearer; the others are the people present now. Their
    /// ids are stable; their indices are too, except in a replayed crowd,
    /// where people join and leave as their recorded tracks start and end.
    pub walkers: Vec<Walker>,
    pub groups: Vec<Vec<usize>>,
    pub params: SocialParams,
    pub time: f32,
    pub stats: WorldStats,
    pub crowd: Crowd,
    rng: Rng,
}

/// Preferred walking speed ~ N(1.35, 0.2) m/s, clipped to a walking range.
fn preferred_speed(rng: &mut Rng) -> f32 {
    (1.35 + 0.2 * rng.normal()).clamp(0.9, 1.7)
}

/// Goals the wearer draws before walking to the farthest roughly ahead:
/// real recorded walkers cross a scene, they rarely turn back.
const WEARER_GOAL_PICKS: usize = 8;

fn point_in(rng: &mut Rng, r: &[f32; 4]) -> V2 {
    [rng.range(r[0], r[2]), rng.range(r[1], r[3])]
}

impl World {
    /// A world on `site` with `crowd` pedestrians (None: drawn from the
    /// site's range), the wearer [`WearerRole::Driven`].
    pub fn new(site: Site, seed: u64, crowd: Option<usize>) -> World {
        World::with_role(site, seed, crowd, WearerRole::Driven)
    }

    /// A world whose wearer lives in it as `role` says.
    pub fn with_role(site: Site, seed: u64, crowd: Option<usize>, role: WearerRole) -> World {
        let mut rng = Rng::new(seed);
        let n = crowd.unwrap_or_else(|| {
            // Skewed to the sparse end: most walks meet a few people, some a crowd.
            let (lo, hi) = site.crowd;
            let u = rng.f32();
            lo + ((hi - lo) as f32 * u * u).round() as usize
        });
        let mut w = World {
            site,
            wearer_role: role,
            walkers: Vec::new(),
            groups: Vec::new(),
            params: SocialParams::default(),
            time: 0.0,
            stats: WorldStats {
                min_gap: f32::INFINITY,
                min_wall_gap: f32::INFINITY,
                ..Default::default()
            },
            crowd: Crowd::SocialForce,
            rng,
        };
        // The wearer first, so it always gets a place.
        let mut id = match role {
            WearerRole::Pedestrian if w.rng.chance(w.site.group_share) => {
                let size = 2 + w.rng.below(2);
                w.spawn_group(0, size) as u32
            }
            _ => w.spawn_solo(0) as u32,
        }
        .max(1);
        if !w.walkers.is_empty() {
            w.regoal(0);
            w.stats.regoals = 0;
        }
        let crowd_end = n + (id - 1) as usize;
        let mut tries = 0;
        while (w.walkers.len() - 1) < crowd_end && tries < 4 * n + 20 {
            tries += 1;
            let left = crowd_end - (w.walkers.len() - 1);
            let size = if left >= 2 && w.rng.chance(w.site.group_share) {
                2 + w.rng.below(2.min(left - 1))
            } else {
                1
            };
            let made = if size == 1 {
                w.spawn_solo(id) as usize
            } else {
                w.spawn_group(id, size)
            };
            id += made as u32;
        }
        // Some are already standing when the recording starts (the share of
        // time stopped, for stops of the mean length).
        let (lo, hi) = w.site.pause_s;
        let stop = w.site.pauses_per_min / 60.0 * 0.5 * (lo + hi);
        for i in 0..w.walkers.len() {
            let lead = w.mates(i)[0] == i;
            if lead && w.may_pause(i) && w.rng.chance(stop / (1.0 + stop)) {
                let until = w.rng.range(0.0, hi);
                w.stop_until(i, until);
            }
        }
        w
    }

    /// A world built by hand (tests): walkers as given, no groups, and no
    /// stops of their own (`stop_until` makes one).
    pub fn with_walkers(mut site: Site, seed: u64, walkers: Vec<Walker>) -> World {
        site.pauses_per_min = 0.0;
        site.pause_at_goal = 0.0;
        World {
            site,
            wearer_role: WearerRole::Driven,
            walkers,
            groups: Vec::new(),
            params: SocialParams::default(),
            time: 0.0,
            stats: WorldStats {
                min_gap: f32::INFINITY,
                min_wall_gap: f32::INFINITY,
                ..Default::default()
            },
            crowd: Crowd::SocialForce,
            rng: Rng::new(seed),
        }
    }

    /// A walker at `pos` heading for `goal` at speed `v0` (for hand-built worlds).
    pub fn walker(id: u32, pos: V2, goal: V2, v0: f32) -> Walker {
        let d = sub(goal, pos);
        let heading = d[0].atan2(d[1]);
        Walker {
            id,
            pos,
            vel: scale([heading.sin(), heading.cos()], v0),
            heading,
            phase: 0.0,
            radius: BODY_RADIUS,
            v0,
            goal,
            goal_region: usize::MAX,
            group: None,
            leader: None,
            best_dist: f32::INFINITY,
            best_t: 0.0,
            pause_until: 0.0,
        }
    }

    /// Is a body of radius r at p clear of walls, pillars and the walkers
    /// before index `others` (a group's own members are placed closer)?
    fn free(&self, p: V2, r: f32, others: usize) -> bool {
        let l = &self.site.layout;
        l.walls
            .iter()
            .all(|s| len(sub(p, force::closest_on_segment(p, s))) > r + 0.15)
            && l.pillars
                .iter()
                .all(|o| len(sub(p, [o[0], o[1]])) > o[2] + r + 0.15)
            && self.walkers[..others.min(self.walkers.len())]
                .iter()
                .all(|w| len(sub(p, w.pos)) > w.radius + r + 0.3)
    }

    fn random_free_point(&mut self) -> Option<V2> {
        for _ in 0..200 {
            let k = self.rng.below(self.site.spawn.len());
            let reg = self.site.spawn[k];
            let p = point_in(&mut self.rng, &reg);
            if self.free(p, BODY_RADIUS, usize::MAX) {
                return Some(p);
            }
        }
        None
    }

    /// A goal region other than `not`, and a point in it.
    fn pick_goal(&mut self, not: usize) -> (usize, V2) {
        let n = self.site.goals.len();
        let mut k = self.rng.below(n);
        if n > 1 && k == not {
            k = (k + 1 + self.rng.below(n - 1)) % n;
        }
        let reg = self.site.goals[k];
        (k, point_in(&mut self.rng, &reg))
    }

    /// The goal region nearest a point (a new walker's "origin", not to be its goal).
    fn nearest_region(&self, p: V2) -> usize {
        let mut best = (f32::INFINITY, usize::MAX);
        for (k, r) in self.site.goals.iter().enumerate() {
            let c = [0.5 * (r[0] + r[2]), 0.5 * (r[1] + r[3])];
            let d = len(sub(c, p));
            if d < best.0 {
                best = (d, k);
            }
        }
        best.1
    }

    fn spawn_solo(&mut self, id: u32) -> bool {
        let Some(p) = self.random_free_point() else {
            return false;
        };
        let near = self.nearest_region(p);
        let (k, goal) = self.pick_goal(near);
        let v0 = preferred_speed(&mut self.rng);
        let mut w = World::walker(id, p, goal, v0);
        w.goal_region = k;
        w.phase = self.rng.range(0.0, std::f32::consts::TAU);
        // Start at a random fraction of the preferred speed: the warm-up settles it.
        w.vel = scale(w.vel, self.rng.range(0.3, 1.0));
        self.walkers.push(w);
        true
    }

    /// A group walks side by side: members placed beside the first, one goal, the slowest speed.
    fn spawn_group(&mut self, id: u32, size: usize) -> usize {
        let Some(p) = self.random_free_point() else {
            return 0;
        };
        let near = self.nearest_region(p);
        let (k, goal) = self.pick_goal(near);
        let v0 = (0..size)
            .map(|_| preferred_speed(&mut self.rng))
            .fold(f32::INFINITY, f32::min);
        let d = sub(goal, p);
        let h = d[0].atan2(d[1]);
        let side = [h.cos(), -h.sin()];
        let g = self.groups.len() as u32;
        let first = self.walkers.len();
        let mut members = Vec::new();
        for m in 0..size {
            let q = add(p, scale(side, 0.7 * m as f32));
            if m > 0 && !self.free(q, BODY_RADIUS, first) {
                break;
            }
            let mut w = World::walker(id + m as u32, q, add(goal, scale(side, 0.7 * m as f32)), v0);
            w.goal_region = k;
            w.group = Some(g);
            w.phase = self.rng.range(0.0, std::f32::consts::TAU);
            members.push(self.walkers.len());
            self.walkers.push(w);
        }
        if members.len() == 1 {
            self.walkers[members[0]].group = None;
        } else {
            self.groups.push(members.clone());
        }
        members.len()
    }

    /// Walker i and its group mates (i alone when it walks alone), in group order.
    fn mates(&self, i: usize) -> Vec<usize> {
        match self.walkers[i].group {
            Some(g) => self.groups[g as usize].clone(),
            None => vec![i],
        }
    }

    fn may_pause(&self, i: usize) -> bool {
        let driven = self.wearer_role == WearerRole::Driven;
        !(driven && self.mates(i).contains(&0))
    }

    /// Walker i and its mates stand still until time `until` (s), then walk
    /// on to a new goal.
    pub fn stop_until(&mut self, i: usize, until: f32) {
        for m in self.mates(i) {
            self.walkers[m].pause_until = until;
        }
    }

    /// A new goal for walker i's group, chosen by its first member (the
    /// wearer, in the wearer's group).
    fn regoal(&mut self, i: usize) {
        let i = self.mates(i)[0];
        self.stats.regoals += 1;
        let mut pick = self.pick_goal(self.walkers[i].goal_region);
        if i == 0 {
            // The wearer walks somewhere, not to the nearest shop front and
            // back: of several picks, the farthest roughly ahead, so its walks
            // have long stretches and few about-turns.
            let w = &self.walkers[i];
            let (p, h) = (w.pos, w.heading);
            let score = |g: V2| {
                let d = sub(g, p);
                len(d) * (1.5 + dot(d, [h.sin(), h.cos()]) / len(d).max(1e-6))
            };
            for _ in 1..WEARER_GOAL_PICKS {
                let other = self.pick_goal(self.walkers[i].goal_region);
                if score(other.1) > score(pick.1) {
                    pick = other;
                }
            }
        }
        let (k, goal) = pick;
        let mates = self.mates(i);
        let t = self.time;
        for (n, m) in mates.into_iter().enumerate() {
            let w = &mut self.walkers[m];
            // Mates aim at points side by side, so they do not fight over one spot.
            w.goal = add(goal, [0.5 * n as f32, 0.0]);
            w.goal_region = k;
            w.best_dist = f32::INFINITY;
            w.best_t = t;
        }
    }

    /// Advances the world by `dt` seconds (in physics steps of at most 1/PHYSICS_HZ).
    pub fn step(&mut self, dt: f32) {
        let n = (dt * PHYSICS_HZ).ceil().max(1.0) as usize;
        let h = dt / n as f32;
        for _ in 0..n {
            self.step_once(h);
        }
    }

    fn step_once(&mut self, dt: f32) {
        let old: Vec<V2> = self.walkers.iter().map(|w| w.pos).collect();
        // The crowd's state is taken out for the step, so it can move the walkers.
        match std::mem::take(&mut self.crowd) {
            Crowd::SocialForce => {
                self.social_motion(&old, dt);
                self.after_motion(&old, dt);
            }
            Crowd::Orca(o) => {
                o.motion(self, &old, dt);
                self.after_motion(&old, dt);
                self.crowd = Crowd::Orca(o);
            }
            Crowd::Replay(mut r) => {
                r.step(self, dt);
                self.crowd = Crowd::Replay(r);
            }
        }
    }

    /// The social force moves everyone (the wearer too: the closed loop
    /// overwrites a driven wearer after the step).
    fn social_motion(&mut self, old: &[V2], dt: f32) {
        let p = self.params.clone();
        let count = self.walkers.len();
        let mut acc = Vec::with_capacity(count);
        for i in 0..count {
            let noise = [
                p.fluctuation * self.rng.normal(),
                p.fluctuation * self.rng.normal(),
            ];
            acc.push(force::acceleration(self, i, noise, &p));
        }
        for (w, (a, leader)) in self.walkers.iter_mut().zip(&acc) {
            w.leader = *leader;
            let mut v = add(w.vel, scale(*a, dt));
            let vmax = p.max_speed_factor * w.v0;
            let s = len(v);
            if s > vmax {
                v = scale(v, vmax / s);
            }
            w.vel = v;
            w.pos = add(w.pos, scale(v, dt));
        }
        self.constrain(old, dt);
    }

    /// What follows the motion of a walking crowd (social force, ORCA):
    /// the clock, gait and heading, the statistics, and arrivals, stops and
    /// new goals.
    fn after_motion(&mut self, old: &[V2], dt: f32) {
        let count = self.walkers.len();
        self.time += dt;
        self.stats.steps += 1;
        for (i, w) in self.walkers.iter_mut().enumerate() {
            let moved = len(sub(w.pos, old[i]));
            w.phase = (w.phase + std::f32::consts::TAU * moved / STRIDE_M) % std::f32::consts::TAU;
            w.heading = force::ease_heading(w.heading, w.vel, dt);
        }
        self.record_stats(old);
        let (lo, hi) = self.site.pause_s;
        let stop_chance = self.site.pauses_per_min / 60.0 * dt;
        for i in 0..count {
            let t = self.time;
            let w = &mut self.walkers[i];
            if w.pause_until > 0.0 {
                if t < w.pause_until {
                    w.best_t = t;
                    continue;
                }
                // The stop is over: the group walks on to somewhere new.
                let mates = self.mates(i);
                for &m in &mates {
                    self.walkers[m].pause_until = 0.0;
                }
                self.regoal(mates[0]);
                continue;
            }
            let d = len(sub(w.goal, w.pos));
            if d + 0.5 < w.best_dist {
                w.best_dist = d;
                w.best_t = t;
            }
            let (arrived, stuck) = (d < 0.7, t - w.best_t > 8.0);
            let lead = self.mates(i)[0] == i;
            if arrived || stuck {
                if arrived && self.may_pause(i) && self.rng.chance(self.site.pause_at_goal) {
                    let until = t + self.rng.range(lo, hi);
                    self.stop_until(i, until);
                } else {
                    self.regoal(i);
                }
            } else if lead && self.may_pause(i) && self.rng.chance(stop_chance) {
                let until = t + self.rng.range(lo, hi);
                self.stop_until(i, until);
            }
        }
    }

    /// Bodies cannot overlap and nobody walks through a wall: the forces
    /// make this rare, the constraint makes it never.
    fn constrain(&mut self, old: &[V2], dt: f32) {
        let count = self.walkers.len();
        for _ in 0..3 {
            for i in 0..count {
                for j in i + 1..count {
                    let (a, b) = (self.walkers[i].pos, self.walkers[j].pos);
                    let r = sub(a, b);
                    let d = len(r);
                    let want = self.walkers[i].radius + self.walkers[j].radius;
                    if d < want {
                        let n = if d > 1e-6 {
                            scale(r, 1.0 / d)
                        } else {
                            [1.0, 0.0]
                        };
                        let push = 0.5 * (want - d) + 1e-4;
                        self.walkers[i].pos = add(a, scale(n, push));
                        self.walkers[j].pos = sub(b, scale(n, push));
                    }
                }
            }
            for w in self.walkers.iter_mut() {
                for s in &self.site.layout.walls {
                    let q = force::closest_on_segment(w.pos, s);
                    let r = sub(w.pos, q);
                    let d = len(r);
                    if d < w.radius && d > 1e-6 {
                        w.pos = add(q, scale(r, (w.radius + 1e-4) / d));
                    }
                }
                for o in &self.site.layout.pillars {
                    let r = sub(w.pos, [o[0], o[1]]);
                    let d = len(r);
                    let want = o[2] + w.radius;
                    if d < want && d > 1e-6 {
                        w.pos = add([o[0], o[1]], scale(r, (want + 1e-4) / d));
                    }
                }
            }
        }
        for (w, o) in self.walkers.iter_mut().zip(old) {
            // A push that would carry someone through a wall is undone.
            if self
                .site
                .layout
                .walls
                .iter()
                .any(|s| force::segments_cross(*o, w.pos, s))
            {
                w.pos = *o;
                w.vel = [0.0, 0.0];
            } else {
                w.vel = scale(sub(w.pos, *o), 1.0 / dt.max(1e-6));
                let s = len(w.vel);
                let vmax = self.params.max_speed_factor * w.v0;
                if s > vmax {
                    w.vel = scale(w.vel, vmax / s);
                }
            }
        }
    }

    fn record_stats(&mut self, old: &[V2]) {
        let l = &self.site.layout;
        for (i, w) in self.walkers.iter().enumerate() {
            for o in &self.walkers[i + 1..] {
                let g = len(sub(w.pos, o.pos)) - w.radius - o.radius;
                self.stats.min_gap = self.stats.min_gap.min(g);
            }
            for s in &l.walls {
                let g = len(sub(w.pos, force::closest_on_segment(w.pos, s))) - w.radius;
                self.stats.min_wall_gap = self.stats.min_wall_gap.min(g);
                if force::segments_cross(old[i], w.pos, s) {
                    self.stats.wall_crossings += 1;
                }
            }
            for o in &l.pillars {
                let g = len(sub(w.pos, [o[0], o[1]])) - o[2] - w.radius;
                self.stats.min_wall_gap = self.stats.min_wall_gap.min(g);
            }
        }
    }

    pub fn wearer(&self) -> &Walker {
        &self.walkers[0]
    }

    /// Everyone but the wearer, as bodies for the camera, within `range` metres of the wearer.
    pub fn agents(&self, range: f32) -> Vec<Agent> {
        let me = self.wearer().pos;
        self.walkers[1..]
            .iter()
            .filter(|w| len(sub(w.pos, me)) <= range)
            .map(|w| Agent {
                id: w.id,
                x: w.pos[0],
                z: w.pos[1],
                heading: w.heading,
                phase: w.phase,
                radius: w.radius,
            })
            .collect()
    }

    /// Ground truth for the dataset: the wearer and the people within `range`.
    pub fn snapshot(&self, range: f32) -> Snapshot {
        let me = self.wearer();
        Snapshot {
            wearer: [me.pos[0], me.pos[1], me.heading],
            wearer_radius: me.radius,
            people: self.walkers[1..]
                .iter()
                .filter(|w| len(sub(w.pos, me.pos)) <= range)
                .map(|w| SnapshotPerson {
                    id: w.id,
                    pos: w.pos,
                    radius: w.radius,
                })
                .collect(),
            goal: Some(me.goal),
        }
    }
}
