//! Outcome measures of one walk: contacts (bodies touching) and near misses
//! (centres closer than `NEAR_M`) with the time each person had been in the
//! camera's view, stopped time, and the STOPs with their timing.
//!
//! Why contacts are counted as episodes per person and not per step: one
//! bump that lasts half a second is one collision for the wearer.

use serde::{Deserialize, Serialize};

use crate::sim::world::World;

/// Bodies closer than this (surface to surface) touch: the world keeps
/// bodies from overlapping, so a sighted walker's contacts end at a gap of
/// about 0; the margin counts them too.
pub const CONTACT_GAP_M: f32 = 0.01;
/// Centres closer than this are a near miss.
pub const NEAR_M: f32 = 0.6;
/// A contact or near miss ends once the gap is this much wider again.
const RELEASE_M: f32 = 0.1;
/// Visibility gaps shorter than this count as still in view.
const VIEW_GAP_S: f32 = 1.0;
/// Below this speed the wearer counts as stopped, m/s.
pub const STOPPED_MPS: f32 = 0.1;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Contact {
    pub t_s: f32,
    pub pos: [f32; 2],
    pub id: u32,
    /// How long the person had been in the camera's view before, seconds (0: never seen).
    pub in_view_s: f32,
    /// The wearer's speed, m/s, and where the other was, degrees off the
    /// wearer's heading (positive right): who walked into whom.
    #[serde(default)]
    pub speed: f32,
    #[serde(default)]
    pub bearing_deg: f32,
    /// The cue shown (index in `CueState::ALL`, -1: none).
    #[serde(default)]
    pub cue: i8,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StopInfo {
    pub t_s: f32,
    pub reason: String,
    pub ttc_s: Option<f32>,
    /// Seconds from the hazard coming into view to the STOP.
    pub hazard_to_stop_s: Option<f32>,
    /// "in time", "sudden", "LATE" (person STOPs), none for an obstacle.
    pub timing: Option<String>,
    /// The wearer's speed when it fired, m/s.
    #[serde(default)]
    pub speed: f32,
}

/// Contact and visibility bookkeeping over a walk.
#[derive(Default)]
pub struct Tracker {
    touching: Vec<u32>,
    near: Vec<u32>,
    /// id → (first seen in the current run of visibility, last seen), seconds.
    seen: Vec<(u32, f32, f32)>,
    pub collisions: Vec<Contact>,
    pub near_misses: Vec<Contact>,
    pub path_m: f32,
    pub stopped_s: f32,
    /// The cue shown now (index in `CueState::ALL`, -1: none).
    pub cue: i8,
}

impl Tracker {
    /// The people the camera saw at `t_s` (their track ids are walker ids).
    pub fn saw(&mut self, t_s: f32, ids: impl Iterator<Item = u32>) {
        for id in ids {
            match self.seen.iter_mut().find(|s| s.0 == id) {
                Some(s) => {
                    if t_s - s.2 > VIEW_GAP_S {
                        s.1 = t_s;
                    }
                    s.2 = t_s;
                }
                None => self.seen.push((id, t_s, t_s)),
            }
        }
    }

    fn in_view_s(&self, id: u32, t_s: f32) -> f32 {
        self.seen
            .iter()
            .find(|s| s.0 == id && t_s - s.2 <= VIEW_GAP_S)
            .map_or(0.0, |s| t_s - s.1)
    }

    /// After a physics step of `dt` at `t_s`: the wearer (walker 0) against everyone.
    pub fn observe(&mut self, w: &World, t_s: f32, dt: f32, moved_m: f32, speed: f32) {
        self.path_m += moved_m;
        if speed < STOPPED_MPS {
            self.stopped_s += dt;
        }
        let me = &w.walkers[0];
        for o in &w.walkers[1..] {
            let d = (o.pos[0] - me.pos[0]).hypot(o.pos[1] - me.pos[1]);
            let gap = d - o.radius - me.radius;
            let contact = Contact {
                t_s,
                pos: [0.5 * (o.pos[0] + me.pos[0]), 0.5 * (o.pos[1] + me.pos[1])],
                id: o.id,
                in_view_s: self.in_view_s(o.id, t_s),
                speed,
                bearing_deg: crate::geom::wrap_pi(
                    (o.pos[0] - me.pos[0]).atan2(o.pos[1] - me.pos[1]) - me.heading,
                )
                .to_degrees(),
                cue: self.cue,
            };
            if gap < CONTACT_GAP_M {
                if !self.touching.contains(&o.id) {
                    self.touching.push(o.id);
                    self.collisions.push(contact.clone());
                }
            } else if gap > CONTACT_GAP_M + RELEASE_M {
                self.touching.retain(|&i| i != o.id);
            }
            if d < NEAR_M {
                if !self.near.contains(&o.id) {
                    self.near.push(o.id);
                    self.near_misses.push(contact);
                }
            } else if d > NEAR_M + RELEASE_M {
                self.near.retain(|&i| i != o.id);
            }
        }
    }
}
