//! A crowd of real people: recorded ETH/UCY or TrajNet tracks replayed as
//! the world's walkers, non-reactive (they walk through a wearer who is in
//! their way, so this crowd is pessimistic). The tracks come on the 30 Hz
//! physics grid (`data::crowd` reads the files); this module only plays them.
//!
//! People exist only while their track runs: each step, `World::walkers`
//! is the wearer and the people present now, so the camera, the contacts and
//! everything else that reads the walkers never sees an absent person.

use std::sync::Arc;

use super::{BODY_RADIUS, PHYSICS_HZ, STRIDE_M, Site, V2, Walker, World, force, len, sub};
use crate::sim::camera::Layout;

/// One person's track on the physics grid: position at recording tick
/// `k0 + i` for every `i` (tick k is at `k / PHYSICS_HZ` s of the recording).
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayTrack {
    /// The walker id (unique in the recording, never 0: that is the wearer).
    pub id: u32,
    /// The recording's pedestrian id.
    pub ped: u32,
    pub k0: i64,
    pub pos: Vec<V2>,
}

impl ReplayTrack {
    pub fn end(&self) -> i64 {
        self.k0 + self.pos.len() as i64
    }
}

/// A recording ready to replay: its people and its site's geometry.
#[derive(Clone, Debug)]
pub struct ReplayRecording {
    pub name: String,
    /// Obstacle segments as walls, circles as pillars (TrajNet: none, open floor).
    pub layout: Layout,
    /// The annotated area's boundary segments (a closed outline; empty: the
    /// tracks' bounding box is the area).
    pub boundary: Vec<[f32; 4]>,
    pub tracks: Vec<ReplayTrack>,
    /// The 1 m floor cells someone walked through, sorted: the boundary
    /// alone would let a walk start inside a building whose outline the
    /// map leaves open (zara's shop front).
    walked: Vec<(i32, i32)>,
}

/// Side of a [`ReplayRecording`]'s walked-floor cells, metres.
const CELL_M: f32 = 1.0;

fn cell(p: V2) -> (i32, i32) {
    (
        (p[0] / CELL_M).floor() as i32,
        (p[1] / CELL_M).floor() as i32,
    )
}

impl ReplayRecording {
    /// A recording; `tracks` are sorted by start here.
    pub fn new(
        name: String,
        layout: Layout,
        boundary: Vec<[f32; 4]>,
        mut tracks: Vec<ReplayTrack>,
    ) -> ReplayRecording {
        tracks.sort_by_key(|t| (t.k0, t.id));
        let mut walked: Vec<(i32, i32)> = tracks
            .iter()
            .flat_map(|t| t.pos.iter().map(|&p| cell(p)))
            .collect();
        walked.sort_unstable();
        walked.dedup();
        ReplayRecording {
            name,
            layout,
            boundary,
            tracks,
            walked,
        }
    }

    /// Did someone walk within about a metre of `p` (its cell or the eight around it)?
    pub fn walked_near(&self, p: V2) -> bool {
        let (x, z) = cell(p);
        (-1..=1).any(|dx| (-1..=1).any(|dz| self.walked.binary_search(&(x + dx, z + dz)).is_ok()))
    }

    /// A recorded position (track `i % tracks`, sample `j % its length`).
    pub fn sample(&self, i: usize, j: usize) -> Option<V2> {
        let t = self.tracks.get(i % self.tracks.len().max(1))?;
        t.pos.get(j % t.pos.len().max(1)).copied()
    }

    /// The first tick anyone is present and one past the last.
    pub fn ticks(&self) -> (i64, i64) {
        let lo = self.tracks.iter().map(|t| t.k0).min().unwrap_or(0);
        let hi = self.tracks.iter().map(|t| t.end()).max().unwrap_or(0);
        (lo, hi)
    }

    /// The tracks' bounding box `[x0, z0, x1, z1]`.
    pub fn extent(&self) -> [f32; 4] {
        let mut b = [
            f32::INFINITY,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NEG_INFINITY,
        ];
        for p in self.tracks.iter().flat_map(|t| &t.pos) {
            b = [
                b[0].min(p[0]),
                b[1].min(p[1]),
                b[2].max(p[0]),
                b[3].max(p[1]),
            ];
        }
        b
    }

    /// Is `p` inside the annotated area, `margin` metres from its edge? The
    /// boundary by ray crossing (odd: inside); without one, the tracks' extent.
    pub fn in_area(&self, p: V2, margin: f32) -> bool {
        if self.boundary.is_empty() {
            let b = self.extent();
            return p[0] > b[0] + margin
                && p[0] < b[2] - margin
                && p[1] > b[1] + margin
                && p[1] < b[3] - margin;
        }
        let crossings = self
            .boundary
            .iter()
            .filter(|s| {
                let (a, b) = ([s[0], s[1]], [s[2], s[3]]);
                (a[1] > p[1]) != (b[1] > p[1])
                    && p[0] < a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
            })
            .count();
        crossings % 2 == 1
            && self
                .boundary
                .iter()
                .all(|s| len(sub(p, force::closest_on_segment(p, s))) > margin)
    }

    /// The site the replay walks on: the recording's walls and pillars, no
    /// goal regions (the recorded people have their own).
    pub fn site(&self) -> Site {
        Site {
            kind: None,
            name: self.name.clone(),
            layout: self.layout.clone(),
            goals: Vec::new(),
            doors: Vec::new(),
            spawn: Vec::new(),
            crowd: (0, 0),
            group_share: 0.0,
            pauses_per_min: 0.0,
            pause_at_goal: 0.0,
            pause_s: (10.0, 40.0),
        }
    }
}

/// Below this speed (m/s) a heading from velocity is noise: the last one is kept.
const MIN_HEADING_SPEED: f32 = 0.2;

/// The replay's state inside a [`World`].
#[derive(Clone, Debug)]
pub struct ReplayCrowd {
    rec: Arc<ReplayRecording>,
    /// Recording tick at world time 0.
    tick0: i64,
    /// Physics ticks played since world time 0 (fractional if a step is not 1/PHYSICS_HZ).
    played: f64,
    /// Per track: heading, gait phase, last position (None: not present last step).
    state: Vec<(f32, f32, Option<V2>)>,
}

impl ReplayCrowd {
    pub fn recording(&self) -> &ReplayRecording {
        &self.rec
    }

    /// The recording tick at the world's present time.
    pub fn tick(&self) -> f64 {
        self.tick0 as f64 + self.played
    }

    pub(super) fn step(&mut self, w: &mut World, dt: f32) {
        self.played += dt as f64 * PHYSICS_HZ as f64;
        // Steps of exactly 1/PHYSICS_HZ land on the grid; f32 rounding must not
        // put a sample a hair off it.
        let r = self.played.round();
        if (self.played - r).abs() < 1e-4 {
            self.played = r;
        }
        w.time += dt;
        w.stats.steps += 1;
        self.place(w, dt);
    }

    /// Walker 0 kept, the others set to the people present at the current tick.
    fn place(&mut self, w: &mut World, dt: f32) {
        let tick = self.tick();
        let k = tick.floor() as i64;
        let frac = (tick - k as f64) as f32;
        w.walkers.truncate(1);
        for (t, st) in self.rec.tracks.iter().zip(self.state.iter_mut()) {
            if t.k0 > k {
                st.2 = None;
                continue;
            }
            let i = (k - t.k0) as usize;
            let last = t.pos.len() - 1;
            if i > last || (i == last && frac > 0.0) {
                st.2 = None;
                continue;
            }
            let a = t.pos[i];
            let b = t.pos[(i + 1).min(last)];
            let pos = [a[0] + (b[0] - a[0]) * frac, a[1] + (b[1] - a[1]) * frac];
            // The velocity of the recorded segment (the last one at the track's end).
            let (p, q) = if i < last {
                (a, b)
            } else {
                (t.pos[last.saturating_sub(1)], a)
            };
            let vel = [(q[0] - p[0]) * PHYSICS_HZ, (q[1] - p[1]) * PHYSICS_HZ];
            let walking = len(vel) >= MIN_HEADING_SPEED;
            match st.2 {
                None => {
                    if walking {
                        st.0 = vel[0].atan2(vel[1]);
                    }
                }
                Some(prev) => {
                    if walking {
                        st.0 = force::ease_heading(st.0, vel, dt);
                    }
                    let moved = len(sub(pos, prev));
                    st.1 =
                        (st.1 + std::f32::consts::TAU * moved / STRIDE_M) % std::f32::consts::TAU;
                }
            }
            st.2 = Some(pos);
            let mut walker = World::walker(t.id, pos, pos, len(vel).max(0.5));
            walker.vel = vel;
            walker.heading = st.0;
            walker.phase = st.1;
            walker.radius = BODY_RADIUS;
            w.walkers.push(walker);
        }
    }
}

/// The first heading a track walks in (a person standing when they appear
/// faces the way they will go; a track that never walks faces +z).
fn first_heading(t: &ReplayTrack) -> f32 {
    t.pos
        .windows(2)
        .map(|p| {
            [
                (p[1][0] - p[0][0]) * PHYSICS_HZ,
                (p[1][1] - p[0][1]) * PHYSICS_HZ,
            ]
        })
        .find(|v| len(*v) >= MIN_HEADING_SPEED)
        .map_or(0.0, |v| v[0].atan2(v[1]))
}

impl World {
    /// A world of `rec`'s people from recording tick `tick0` on, and `wearer`
    /// as walker 0 (its id should be 0).
    /// The name of the recording a replayed crowd plays (None: simulated people).
    pub fn replayed(&self) -> Option<&str> {
        match &self.crowd {
            super::Crowd::Replay(c) => Some(&c.rec.name),
            _ => None,
        }
    }

    pub fn replay(rec: Arc<ReplayRecording>, tick0: i64, wearer: Walker) -> World {
        let mut w = World::with_walkers(rec.site(), 0, vec![wearer]);
        let state = rec
            .tracks
            .iter()
            .map(|t| {
                (
                    first_heading(t),
                    (t.id as f32) % std::f32::consts::TAU,
                    None,
                )
            })
            .collect();
        let mut crowd = ReplayCrowd {
            rec,
            tick0,
            played: 0.0,
            state,
        };
        crowd.place(&mut w, 1.0 / PHYSICS_HZ);
        w.crowd = super::Crowd::Replay(crowd);
        w
    }
}
