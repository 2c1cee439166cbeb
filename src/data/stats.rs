//! Plausibility statistics of a dataset: is the world one people could walk
//! in? Walking speeds, body overlaps, wall crossings, how the wearer's path
//! bends around what is in its way, and how many people a sample shows (the
//! paper's Fig. 6a). Computed from the samples' ground truth where present.
//!
//! The same numbers calibrate the synthetic world against real walkers
//! ([`Plausibility::calibration`], `egonav-train stats A --against B`): one
//! measure for both datasets, from the wearer's poses and the ground truth.

use std::fmt::Write as _;

use super::eth_ucy::cv_errors;
use super::{Sample, SceneForm};
use crate::frame::MAX_PEOPLE;
use crate::sim::world::force::segments_cross;

/// Overlap tolerated before two bodies count as interpenetrating (m).
pub(crate) const OVERLAP_TOLERANCE: f32 = 0.02;

/// A tick-to-tick speed below this counts as standing (m/s): annotation
/// jitter of a standing ETH/UCY pedestrian stays under it.
pub const STANDING_MPS: f32 = 0.2;
/// Turn rates are taken only between two steps walked at least this fast
/// (m/s): the direction of a near-standing step is noise.
pub(crate) const TURNING_MPS: f32 = 0.5;
/// "Near" for the people-per-frame count: centres within this of the wearer (m).
pub(crate) const NEAR_M: f32 = 5.0;

/// What stood in the wearer's way at t0: a round obstacle, an oncoming
/// person, a person walking the same way, or nothing.
pub(crate) const WAY: [&str; 4] = [
    "obstacle ahead",
    "oncoming person ahead",
    "person ahead, same way",
    "way clear",
];

/// How the wearer's path went, for one kind of situation at t0.
#[derive(Clone, Debug, Default)]
pub(crate) struct Bend {
    /// |heading change| over the sample (degrees).
    pub turn: Vec<f32>,
    /// Largest sideways offset of the future path from the straight line
    /// along the t0 heading, over the next 5 m (m).
    pub(crate) lateral: Vec<f32>,
    /// The thing in the way was passed without touching it.
    pub(crate) avoided: u64,
    /// The wearer got ahead of the person walking the same way by the last tick.
    pub(crate) overtook: u64,
}

/// The nearest thing in the wearer's way: distance ahead, kind (index into
/// [`WAY`]), its centre at every tick, its radius.
type InWay = (f32, usize, Vec<Option<[f32; 2]>>, f32);

#[derive(Clone, Debug, Default)]
pub struct Plausibility {
    pub samples: u64,
    pub(crate) with_truth: u64,
    pub pedestrian_speeds: Vec<f32>,
    pub wearer_speeds: Vec<f32>,
    /// Smallest centre distance minus the two radii seen at any tick (m).
    pub min_gap: Option<f32>,
    /// Smallest centre-to-centre distance, and the two radii of that pair summed (m).
    pub(crate) min_centre: Option<(f32, f32)>,
    /// Pairs at a tick closer than the radii minus [`OVERLAP_TOLERANCE`].
    pub overlaps: u64,
    /// Tick-to-tick movements crossing a wall, and positions inside an obstacle.
    pub wall_crossings: u64,
    pub inside_obstacles: u64,
    /// The wearer's path by what stood in its way at t0 (the last observed tick).
    pub(crate) bends: [Bend; 4],
    pub people_hist: [u64; MAX_PEOPLE + 1],
    pub semantics: [u64; 3],
    pub depth: [u64; 3],
    /// The wearer's |acceleration| at every inner tick (second difference, m/s²).
    pub(crate) wearer_accels: Vec<f32>,
    /// |Change of walking direction| between consecutive steps both at least
    /// [`TURNING_MPS`] (deg/s).
    pub(crate) wearer_turn_rates: Vec<f32>,
    /// Distance to the nearest person at t0 (m; infinite when nobody is in
    /// the ground truth's range).
    pub nearest: Vec<f32>,
    /// People within [`NEAR_M`] at t0, and people the camera detected at t0,
    /// summed over samples with ground truth.
    pub(crate) near_people: u64,
    pub(crate) seen_people: u64,
    /// Constant velocity's ADE and FDE summed over the samples ([`cv_errors`]).
    pub(crate) cv_sum: [f64; 2],
    pub(crate) cv_n: u64,
    /// Its ADE summed over the samples whose wearer walks at every step (no
    /// stop, no start: what is left is the bending of the path).
    pub(crate) cv_walking_sum: f64,
    pub(crate) cv_walking_n: u64,
}

fn form_index(m: SceneForm) -> usize {
    match m {
        SceneForm::Absent => 0,
        SceneForm::Codes => 1,
        SceneForm::Maps => 2,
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

pub(crate) fn mean(v: &[f32]) -> f32 {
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
        self.semantics[form_index(s.semantics.form())] += 1;
        self.depth[form_index(s.depth.form())] += 1;
        let cv = cv_errors(s);
        if let Some((a, f)) = cv {
            self.cv_sum[0] += a as f64;
            self.cv_sum[1] += f as f64;
            self.cv_n += 1;
        }
        let Some(t) = &s.truth else { return };
        self.with_truth += 1;
        let dt = s.dt;
        let n = t.wearer.len();
        let steps: Vec<[f32; 2]> = t
            .wearer
            .windows(2)
            .map(|w| [w[1][0] - w[0][0], w[1][1] - w[0][1]])
            .collect();
        for d in &steps {
            self.wearer_speeds.push(d[0].hypot(d[1]) / dt);
        }
        if let Some((a, _)) = cv
            && steps.iter().all(|d| d[0].hypot(d[1]) >= TURNING_MPS * dt)
        {
            self.cv_walking_sum += a as f64;
            self.cv_walking_n += 1;
        }
        for d in steps.windows(2) {
            let (a, b) = (d[0], d[1]);
            self.wearer_accels
                .push((b[0] - a[0]).hypot(b[1] - a[1]) / (dt * dt));
            if a[0].hypot(a[1]).min(b[0].hypot(b[1])) >= TURNING_MPS * dt {
                let turn = crate::geom::wrap_pi(b[0].atan2(b[1]) - a[0].atan2(a[1]));
                self.wearer_turn_rates.push(turn.abs().to_degrees() / dt);
            }
        }
        let k0 = s.t_obs().saturating_sub(1).min(n - 1);
        let me = [t.wearer[k0][0], t.wearer[k0][1]];
        let dists = t
            .people
            .iter()
            .filter_map(|p| p.xz[k0].map(|q| (q[0] - me[0]).hypot(q[1] - me[1])));
        let (mut nearest, mut near) = (f32::INFINITY, 0u64);
        for d in dists {
            nearest = nearest.min(d);
            near += (d <= NEAR_M) as u64;
        }
        self.nearest.push(nearest);
        self.near_people += near;
        self.seen_people += s
            .people
            .iter()
            .filter(|p| p.obs.get(k0).is_some_and(|o| o.is_some()))
            .count() as u64;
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
                    let centre = ((pa[0] - pb[0]).powi(2) + (pa[1] - pb[1]).powi(2)).sqrt();
                    if self.min_centre.is_none_or(|(c, _)| centre < c) {
                        self.min_centre = Some((centre, ra + rb));
                    }
                    let gap = centre - ra - rb;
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
        self.bend(s, t);
    }

    fn bend(&mut self, s: &Sample, t: &super::Truth) {
        let n = t.wearer.len();
        let k0 = s.t_obs().saturating_sub(1).min(n - 1);
        let [wx, wz, wh] = t.wearer[k0];
        let (sh, ch) = wh.sin_cos();
        let frame = |q: [f32; 2]| {
            let (dx, dz) = (q[0] - wx, q[1] - wz);
            (dx * sh + dz * ch, dx * ch - dz * sh)
        };
        let rw = t.wearer_radius;
        let in_way = |q: [f32; 2], r: f32| {
            let (ahead, lat) = frame(q);
            (0.3..4.0).contains(&ahead) && lat.abs() < r + rw + 0.3
        };
        // The nearest thing in the way, as (kind, centre per future tick, radius).
        let mut best: Option<InWay> = None;
        let mut consider = |kind: usize, q: [f32; 2], track: Vec<Option<[f32; 2]>>, r: f32| {
            let d = frame(q).0;
            if best.as_ref().is_none_or(|b| d < b.0) {
                best = Some((d, kind, track, r));
            }
        };
        for o in &t.obstacles {
            if in_way([o[0], o[1]], o[2]) {
                consider(0, [o[0], o[1]], vec![Some([o[0], o[1]]); n], o[2]);
            }
        }
        for p in &t.people {
            let Some(q) = p.xz[k0] else { continue };
            if !in_way(q, p.radius) {
                continue;
            }
            let v = match (
                k0.checked_sub(1).and_then(|i| p.xz[i]),
                p.xz.get(k0 + 1).copied().flatten(),
            ) {
                (Some(a), _) => [q[0] - a[0], q[1] - a[1]],
                (None, Some(b)) => [b[0] - q[0], b[1] - q[1]],
                _ => [0.0, 0.0],
            };
            let speed = (v[0] * v[0] + v[1] * v[1]).sqrt();
            let along = v[0] * sh + v[1] * ch;
            let kind = if speed > 0.1 && along < -0.3 * speed {
                1
            } else if speed > 0.1 && along > 0.5 * speed {
                2
            } else {
                0
            };
            consider(kind, q, p.xz.clone(), p.radius);
        }
        let kind = best.as_ref().map_or(3, |b| b.1);
        let lateral = t.wearer[k0 + 1..]
            .iter()
            .map(|p| frame([p[0], p[1]]))
            .filter(|(ahead, _)| *ahead <= 5.0)
            .map(|(_, lat)| lat.abs())
            .fold(0.0, f32::max);
        let turn = crate::geom::wrap_pi(t.wearer[n - 1][2] - t.wearer[0][2])
            .abs()
            .to_degrees();
        let b = &mut self.bends[kind];
        b.turn.push(turn);
        b.lateral.push(lateral);
        if let Some((_, _, track, r)) = best {
            let clear = (k0 + 1..n).all(|i| {
                track[i].is_none_or(|q| {
                    let w = t.wearer[i];
                    ((q[0] - w[0]).powi(2) + (q[1] - w[1]).powi(2)).sqrt()
                        >= r + rw - OVERLAP_TOLERANCE
                })
            });
            b.avoided += clear as u64;
            if kind == 2
                && let Some(q) = track[n - 1]
            {
                let w = t.wearer[n - 1];
                let (sl, cl) = w[2].sin_cos();
                // Ahead of the person along the wearer's own heading at the end?
                if (w[0] - q[0]) * sl + (w[1] - q[1]) * cl > 0.0 {
                    b.overtook += 1;
                }
            }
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
        let (c, rr) = self.min_centre.unwrap_or((f32::NAN, f32::NAN));
        let _ = writeln!(
            o,
            "closest bodies: centres {c:.3} m apart (radii sum {rr:.2} m); min surface gap {:.3} m; interpenetrations (> {OVERLAP_TOLERANCE} m): {}",
            self.min_gap.unwrap_or(f32::NAN),
            self.overlaps
        );
        let _ = writeln!(
            o,
            "walls: tick-to-tick crossings {}; positions inside obstacles {}",
            self.wall_crossings, self.inside_obstacles
        );
        for (what, b) in WAY.iter().zip(&self.bends) {
            let (mut t, mut l) = (b.turn.clone(), b.lateral.clone());
            let n = t.len();
            let _ = write!(
                o,
                "wearer, {what} (n = {n}): heading change mean {:.1}° p90 {:.1}°; sideways over the next 5 m mean {:.2} m p90 {:.2} m",
                mean(&t),
                percentile(&mut t, 90.0),
                mean(&l),
                percentile(&mut l, 90.0),
            );
            if b.avoided > 0 || (n > 0 && what != &WAY[3]) {
                let _ = write!(
                    o,
                    "; passed without contact {:.0}%",
                    100.0 * b.avoided as f32 / n.max(1) as f32
                );
            }
            if what == &WAY[2] {
                let _ = write!(
                    o,
                    "; overtook {:.0}%",
                    100.0 * b.overtook as f32 / n.max(1) as f32
                );
            }
            let _ = writeln!(o);
        }
        for (what, v) in self.calibration() {
            let _ = writeln!(o, "{what}: {v:.3}");
        }
        o
    }
}

/// Standard deviation of `v` (population); NaN for an empty set.
fn spread(v: &[f32]) -> f32 {
    let m = mean(v);
    mean(&v.iter().map(|x| (x - m) * (x - m)).collect::<Vec<_>>()).sqrt()
}

impl Plausibility {
    /// The rows that calibrate the world against real walkers: (what, value).
    /// Kinematics over every tick of every sample, people at t0 (the last
    /// observed tick), constant velocity on the poses at 2 Hz.
    pub(crate) fn calibration(&self) -> Vec<(String, f32)> {
        let frac = |a: u64| a as f32 / self.with_truth.max(1) as f32;
        let standing = self
            .wearer_speeds
            .iter()
            .filter(|&&v| v < STANDING_MPS)
            .count() as f32
            / self.wearer_speeds.len().max(1) as f32;
        let in_way = self.bends[..3].iter().map(|b| b.turn.len() as u64).sum();
        let cv = |i: usize| (self.cv_sum[i] / self.cv_n.max(1) as f64) as f32;
        vec![
            ("wearer speed, mean (m/s)".into(), mean(&self.wearer_speeds)),
            ("wearer speed, sd (m/s)".into(), spread(&self.wearer_speeds)),
            (
                "wearer acceleration magnitude, mean (m/s²)".into(),
                mean(&self.wearer_accels),
            ),
            (
                format!("wearer turn rate magnitude, mean (deg/s; steps ≥ {TURNING_MPS} m/s)"),
                mean(&self.wearer_turn_rates),
            ),
            (
                format!("time standing (share of steps < {STANDING_MPS} m/s)"),
                standing,
            ),
            (
                "nearest person at t0, median (m)".into(),
                percentile(&mut self.nearest.clone(), 50.0),
            ),
            (
                format!("people within {NEAR_M} m at t0, mean"),
                frac(self.near_people),
            ),
            (
                format!("people detected by the camera at t0, mean (≤ {MAX_PEOPLE})"),
                frac(self.seen_people),
            ),
            (
                "obstacle or person in the way at t0 (share)".into(),
                frac(in_way),
            ),
            ("constant velocity ADE (m)".into(), cv(0)),
            ("constant velocity FDE (m)".into(), cv(1)),
            (
                format!(
                    "constant velocity ADE, wearer walking throughout (m; steps ≥ {TURNING_MPS} m/s)"
                ),
                (self.cv_walking_sum / self.cv_walking_n.max(1) as f64) as f32,
            ),
        ]
    }

    /// `self` against `other` as a Markdown table, with `self / other` per row.
    pub(crate) fn compare(&self, other: &Plausibility, names: [&str; 2]) -> String {
        let mut o = String::new();
        let _ = writeln!(o, "| statistic | {} | {} | ratio |", names[0], names[1]);
        let _ = writeln!(o, "|---|---|---|---|");
        let _ = writeln!(
            o,
            "| samples with ground truth | {} | {} | |",
            self.with_truth, other.with_truth
        );
        for ((what, a), (_, b)) in self.calibration().into_iter().zip(other.calibration()) {
            let fmt = |v: f32| {
                if v.is_infinite() {
                    "none near".to_string()
                } else {
                    format!("{v:.3}")
                }
            };
            let _ = writeln!(o, "| {what} | {} | {} | {:.2} |", fmt(a), fmt(b), a / b);
        }
        o
    }
}
