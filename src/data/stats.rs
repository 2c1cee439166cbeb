//! Plausibility statistics of a dataset: is the world one people could walk
//! in? Walking speeds, body overlaps, wall crossings, how the wearer's path
//! bends around what is in its way, and how many people a sample shows (the
//! paper's Fig. 6a). Computed from the samples' ground truth where present.

use std::fmt::Write as _;

use super::{Modality, Sample};
use crate::frame::MAX_PEOPLE;
use crate::sim::world::force::segments_cross;

/// Overlap tolerated before two bodies count as interpenetrating (m).
pub const OVERLAP_TOLERANCE: f32 = 0.02;

#[derive(Clone, Debug, Default)]
pub struct Plausibility {
    pub samples: u64,
    pub with_truth: u64,
    pub pedestrian_speeds: Vec<f32>,
    pub wearer_speeds: Vec<f32>,
    /// Smallest centre distance minus the two radii seen at any tick (m).
    pub min_gap: Option<f32>,
    /// Pairs at a tick closer than the radii minus [`OVERLAP_TOLERANCE`].
    pub overlaps: u64,
    /// Tick-to-tick movements crossing a wall, and positions inside an obstacle.
    pub wall_crossings: u64,
    pub inside_obstacles: u64,
    /// Per sample: |heading change| over the sample (degrees) and the largest
    /// deviation of the path from the straight line between its ends (m),
    /// split by whether something stood in the wearer's way at t0.
    pub turn_blocked: Vec<f32>,
    pub turn_clear: Vec<f32>,
    pub deviation_blocked: Vec<f32>,
    pub deviation_clear: Vec<f32>,
    pub people_hist: [u64; MAX_PEOPLE + 1],
    pub semantics: [u64; 3],
    pub depth: [u64; 3],
}

fn modality_index(m: Modality) -> usize {
    match m {
        Modality::Absent => 0,
        Modality::Codes => 1,
        Modality::Maps => 2,
    }
}

/// The p-th percentile (0-100) of `v` (sorted in place); NaN for an empty set.
pub fn percentile(v: &mut [f32], p: f32) -> f32 {
    if v.is_empty() {
        return f32::NAN;
    }
    v.sort_by(f32::total_cmp);
    let i = ((p / 100.0) * (v.len() - 1) as f32).round() as usize;
    v[i.min(v.len() - 1)]
}

pub fn mean(v: &[f32]) -> f32 {
    if v.is_empty() {
        f32::NAN
    } else {
        v.iter().sum::<f32>() / v.len() as f32
    }
}

impl Plausibility {
    pub fn add(&mut self, s: &Sample) {
        self.samples += 1;
        self.people_hist[s.people.len().min(MAX_PEOPLE)] += 1;
        self.semantics[modality_index(s.semantics.modality())] += 1;
        self.depth[modality_index(s.depth.modality())] += 1;
        let Some(t) = &s.truth else { return };
        self.with_truth += 1;
        let dt = s.dt;
        let n = t.wearer.len();
        for w in t.wearer.windows(2) {
            let d = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
            self.wearer_speeds.push(d / dt);
        }
        for p in &t.people {
            for w in p.xz.windows(2) {
                if let (Some(a), Some(b)) = (w[0], w[1]) {
                    let d = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
                    self.pedestrian_speeds.push(d / dt);
                }
            }
        }
        // Bodies at every tick: the wearer plus the people present.
        for i in 0..n {
            let mut bodies: Vec<([f32; 2], f32)> =
                vec![([t.wearer[i][0], t.wearer[i][1]], t.wearer_radius)];
            bodies.extend(
                t.people
                    .iter()
                    .filter_map(|p| p.xz[i].map(|q| (q, p.radius))),
            );
            for (a, (pa, ra)) in bodies.iter().enumerate() {
                for (pb, rb) in &bodies[a + 1..] {
                    let gap = ((pa[0] - pb[0]).powi(2) + (pa[1] - pb[1]).powi(2)).sqrt() - ra - rb;
                    self.min_gap = Some(self.min_gap.map_or(gap, |g| g.min(gap)));
                    if gap < -OVERLAP_TOLERANCE {
                        self.overlaps += 1;
                    }
                }
                for o in &t.obstacles {
                    let d = ((pa[0] - o[0]).powi(2) + (pa[1] - o[1]).powi(2)).sqrt();
                    if d < o[2] + ra - OVERLAP_TOLERANCE {
                        self.inside_obstacles += 1;
                    }
                }
            }
            if i + 1 < n {
                let mut paths: Vec<([f32; 2], [f32; 2])> = vec![(
                    [t.wearer[i][0], t.wearer[i][1]],
                    [t.wearer[i + 1][0], t.wearer[i + 1][1]],
                )];
                paths.extend(
                    t.people
                        .iter()
                        .filter_map(|p| Some((p.xz[i]?, p.xz[i + 1]?))),
                );
                for (a, b) in paths {
                    self.wall_crossings +=
                        t.walls.iter().filter(|w| segments_cross(a, b, w)).count() as u64;
                }
            }
        }
        // Bending: something within 4 m ahead of the wearer's body at t0 and near its line?
        let k0 = s.t_obs().saturating_sub(1).min(n - 1);
        let [wx, wz, wh] = t.wearer[k0];
        let (sh, ch) = wh.sin_cos();
        let in_way = |q: [f32; 2], r: f32| {
            let (dx, dz) = (q[0] - wx, q[1] - wz);
            let ahead = dx * sh + dz * ch;
            let lat = dx * ch - dz * sh;
            (0.3..4.0).contains(&ahead) && lat.abs() < r + t.wearer_radius + 0.3
        };
        let blocked = t.obstacles.iter().any(|o| in_way([o[0], o[1]], o[2]))
            || t.people
                .iter()
                .any(|p| p.xz[k0].is_some_and(|q| in_way(q, p.radius)));
        let turn = crate::geom::wrap_pi(t.wearer[n - 1][2] - t.wearer[0][2])
            .abs()
            .to_degrees();
        let (a, b) = (t.wearer[0], t.wearer[n - 1]);
        let chord = [b[0] - a[0], b[1] - a[1]];
        let cl = (chord[0] * chord[0] + chord[1] * chord[1]).sqrt();
        let dev = if cl < 1e-3 {
            0.0
        } else {
            t.wearer
                .iter()
                .map(|p| ((p[0] - a[0]) * chord[1] - (p[1] - a[1]) * chord[0]).abs() / cl)
                .fold(0.0, f32::max)
        };
        if blocked {
            self.turn_blocked.push(turn);
            self.deviation_blocked.push(dev);
        } else {
            self.turn_clear.push(turn);
            self.deviation_clear.push(dev);
        }
    }

    /// The report `egonav-train stats` prints.
    pub fn report(&self) -> String {
        let mut o = String::new();
        let _ = writeln!(
            o,
            "samples: {} ({} with ground truth)",
            self.samples, self.with_truth
        );
        let total = self.samples.max(1) as f32;
        let _ = write!(o, "people per sample (0..=5):");
        for (k, c) in self.people_hist.iter().enumerate() {
            let _ = write!(o, "  {k}: {c} ({:.1}%)", 100.0 * *c as f32 / total);
        }
        let _ = writeln!(o);
        let names = ["absent", "codes", "maps"];
        for (what, c) in [("semantics", &self.semantics), ("depth", &self.depth)] {
            let _ = write!(o, "{what}:");
            for (n, c) in names.iter().zip(c.iter()) {
                let _ = write!(o, " {n} {c}");
            }
            let _ = writeln!(o);
        }
        if self.with_truth == 0 {
            let _ = writeln!(o, "no ground truth: motion statistics unavailable");
            return o;
        }
        for (what, v) in [
            ("pedestrian", &self.pedestrian_speeds),
            ("wearer", &self.wearer_speeds),
        ] {
            let mut v = v.clone();
            let _ = writeln!(
                o,
                "{what} speed (m/s, per 0.5 s tick, n = {}): mean {:.2}  p5 {:.2}  p25 {:.2}  median {:.2}  p75 {:.2}  p95 {:.2}",
                v.len(),
                mean(&v),
                percentile(&mut v, 5.0),
                percentile(&mut v, 25.0),
                percentile(&mut v, 50.0),
                percentile(&mut v, 75.0),
                percentile(&mut v, 95.0),
            );
        }
        let _ = writeln!(
            o,
            "closest bodies: min surface gap {:.3} m; interpenetrations (> {OVERLAP_TOLERANCE} m): {}",
            self.min_gap.unwrap_or(f32::NAN),
            self.overlaps
        );
        let _ = writeln!(
            o,
            "walls: tick-to-tick crossings {}; positions inside obstacles {}",
            self.wall_crossings, self.inside_obstacles
        );
        for (what, turn, dev) in [
            (
                "something in the way at t0",
                &self.turn_blocked,
                &self.deviation_blocked,
            ),
            ("way clear at t0", &self.turn_clear, &self.deviation_clear),
        ] {
            let (mut t, mut d) = (turn.clone(), dev.clone());
            let _ = writeln!(
                o,
                "wearer path, {what} (n = {}): heading change mean {:.1}° p90 {:.1}°; deviation from chord mean {:.2} m p90 {:.2} m",
                t.len(),
                mean(&t),
                percentile(&mut t, 90.0),
                mean(&d),
                percentile(&mut d, 90.0),
            );
        }
        o
    }
}
