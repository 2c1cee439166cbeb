//! Samples of the people forecaster from real tracks: each person at each
//! 0.4 s tick, seen from one of the people near them (the stand-in wearer),
//! with the noise and short history of the runtime's tracker put on at draw
//! time. Inputs go through `model::people::features`, as on the device.

use std::path::Path;

use crate::data::eth_ucy::{Recording, TickTrack, parse_tracks, resample};
use crate::data::trajnet;
use crate::forecast::{FORECAST_DT_S, FORECAST_STEPS, GroundSample, TrackEstimate, Wearer};
use crate::model::people::{INPUTS, OUTPUTS, Turn, features};
use crate::sim::world::rng::Rng;

/// The tick of the samples: ETH/UCY's annotation step, the forecast's step.
pub const TICK_S: f64 = FORECAST_DT_S as f64;
const TICK_US: u64 = (FORECAST_DT_S as f64 * 1e6) as u64;
/// History kept: up to 3 s (7 ticks).
pub const MAX_PAST: usize = 7;
/// The stand-in wearer is one of this many nearest others, within this range.
const WEARER_CANDIDATES: usize = 3;
const WEARER_RANGE_M: f32 = 10.0;
/// Ticks over which the wearer's next velocity (the cue's ask) is taken.
const PLAN_TICKS: usize = 3;
/// The last fifth in time of each recording is validation.
pub const VAL_FRACTION: f64 = trajnet::VAL_FRACTION;

/// The four shared scenes and their whole test recordings.
pub const SCENES: [(&str, &str); 4] = [
    ("eth", "eth/test/biwi_eth.txt"),
    ("hotel", "hotel/test/biwi_hotel.txt"),
    ("zara1", "zara1/test/crowds_zara01.txt"),
    ("zara2", "zara2/test/crowds_zara02.txt"),
];
/// Training-only recordings (never a held-out scene), already cut in time
/// by the benchmark: the `_val` file is the recording's end, validation.
pub const EXTRA: [&str; 4] = [
    "univ/train/crowds_zara03_train.txt",
    "univ/val/crowds_zara03_val.txt",
    "univ/train/uni_examples_train.txt",
    "univ/val/uni_examples_val.txt",
];

/// One recording as parsed: which scene it belongs to (`eth` ... `zara2`,
/// `trajnet`, or `extra`), its file (relative name) and hash.
#[derive(Clone, Debug)]
pub struct Source {
    pub scene: String,
    /// The whole of the file is validation (a `_val` part).
    pub val_only: bool,
    pub file: String,
    pub sha256: String,
    pub rec: Recording,
}

/// Reads the recordings: ETH/UCY's scenes and extras under `eth_ucy`, and
/// TrajNet's files under `trajnet` if given.
pub fn load(eth_ucy: &Path, trajnet_dir: Option<&Path>) -> Result<Vec<Source>, String> {
    let mut out = Vec::new();
    let files = SCENES
        .iter()
        .map(|(s, f)| (*s, *f))
        .chain(EXTRA.iter().map(|f| ("extra", *f)));
    for (scene, file) in files {
        let path = eth_ucy.join(file);
        let rec = parse_tracks(&path).map_err(|e| e.to_string())?;
        out.push(Source {
            scene: scene.into(),
            val_only: scene == "extra" && file.ends_with("_val.txt"),
            file: format!("eth_ucy/{file}"),
            sha256: super::super::sha256::file_hex(&path)?,
            rec,
        });
    }
    if let Some(dir) = trajnet_dir {
        for (path, fps) in trajnet::files(dir).map_err(|e| e.to_string())? {
            let name = path.display().to_string();
            let text =
                std::fs::read_to_string(&path).map_err(|e| format!("{name}: cannot read: {e}"))?;
            let rec = trajnet::parse_str(&name, &text, fps).map_err(|e| e.to_string())?;
            let rel = path
                .strip_prefix(dir)
                .unwrap_or(&path)
                .display()
                .to_string();
            out.push(Source {
                scene: "trajnet".into(),
                val_only: false,
                file: format!("trajnet/{rel}"),
                sha256: super::super::sha256::file_hex(&path)?,
                rec,
            });
        }
    }
    Ok(out)
}

/// One person P at one tick, seen from the stand-in wearer W; world metres.
#[derive(Clone, Debug, PartialEq)]
pub struct Raw {
    /// P at ticks `tick - past ..= tick + FORECAST_STEPS`.
    pub p: Vec<[f32; 2]>,
    pub past: usize,
    /// W at ticks `tick - 1 ..= tick + PLAN_TICKS`.
    pub w: [[f32; 2]; PLAN_TICKS + 2],
    pub tick: i64,
}

/// Every sample of a recording's tracks: each person at each tick with at
/// least one past tick and the forecast's 10 future ticks, and a stand-in
/// wearer present from the tick before to `PLAN_TICKS` after (one of the
/// nearest `WEARER_CANDIDATES` within `WEARER_RANGE_M`, drawn with `rng`).
/// No such person, no sample.
pub(crate) fn raw_samples(tracks: &[TickTrack], rng: &mut Rng) -> Vec<Raw> {
    let Some(lo) = tracks.iter().map(|t| t.k0).min() else {
        return Vec::new();
    };
    let hi = tracks
        .iter()
        .map(|t| t.k0 + t.pos.len() as i64)
        .max()
        .unwrap_or(lo);
    let mut by_tick: Vec<Vec<usize>> = vec![Vec::new(); (hi - lo) as usize];
    for (j, t) in tracks.iter().enumerate() {
        for k in 0..t.pos.len() {
            by_tick[(t.k0 - lo) as usize + k].push(j);
        }
    }
    let mut out = Vec::new();
    let mut near: Vec<(f32, usize)> = Vec::new();
    for (pi, p) in tracks.iter().enumerate() {
        let n = p.pos.len();
        if n < FORECAST_STEPS + 2 {
            continue;
        }
        for i in 1..n - FORECAST_STEPS {
            let tick = p.k0 + i as i64;
            let here = p.pos[i];
            near.clear();
            for &j in &by_tick[(tick - lo) as usize] {
                let w = &tracks[j];
                if j == pi || w.at(tick - 1).is_none() || w.at(tick + PLAN_TICKS as i64).is_none() {
                    continue;
                }
                let q = w.at(tick).unwrap_or(here);
                let d = (q[0] - here[0]).hypot(q[1] - here[1]);
                if d <= WEARER_RANGE_M {
                    near.push((d, j));
                }
            }
            if near.is_empty() {
                continue;
            }
            near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let pick = near[rng.below(near.len().min(WEARER_CANDIDATES))].1;
            let w = &tracks[pick];
            let mut wp = [[0.0; 2]; PLAN_TICKS + 2];
            for (k, v) in wp.iter_mut().enumerate() {
                *v = w.at(tick - 1 + k as i64).unwrap_or(here);
            }
            let past = i.min(MAX_PAST);
            out.push(Raw {
                p: p.pos[i - past..=i + FORECAST_STEPS].to_vec(),
                past,
                w: wp,
                tick,
            });
        }
    }
    out
}

/// A source's samples, cut in time: `(train, val)`, the validation part
/// the last `VAL_FRACTION` (a track across the cut is two tracks, so no
/// moment is in both), or all of a `_val` part.
pub fn split_samples(src: &Source, rng: &mut Rng) -> (Vec<Raw>, Vec<Raw>) {
    let rec = &src.rec;
    if src.val_only {
        return (Vec::new(), all_samples(rec, rng));
    }
    if src.scene == "extra" {
        return (all_samples(rec, rng), Vec::new());
    }
    let (a, b) = trajnet::split_in_time(rec, VAL_FRACTION);
    let part = |r: &Recording, rng: &mut Rng| {
        if r.rows.is_empty() {
            Vec::new()
        } else {
            raw_samples(&resample(r, TICK_S), rng)
        }
    };
    (part(&a, rng), part(&b, rng))
}

/// All of a recording's samples (a held-out scene is tested on all of it).
pub fn all_samples(rec: &Recording, rng: &mut Rng) -> Vec<Raw> {
    raw_samples(&resample(rec, TICK_S), rng)
}

/// How a sample is drawn: the tracker's noise scale `s` (0: the clean
/// positions and the whole history) and whether it may be mirrored.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Draw {
    pub noise: f32,
    pub mirror: bool,
}

/// A drawn sample: what the runtime would give the forecaster, the
/// features and the training target, and the truth.
#[derive(Clone, Debug)]
pub struct Drawn {
    pub wearer: Wearer,
    pub est: TrackEstimate,
    pub history: Vec<GroundSample>,
    pub x: [f32; INPUTS],
    pub turn: Turn,
    /// The head that makes `decode` give the true future exactly.
    pub y: [f32; OUTPUTS],
    /// P's true position now and at each forecast step, relative to W now.
    pub now: [f32; 2],
    pub truth: [[f32; 2]; FORECAST_STEPS],
}

/// Position noise along a track: AR(1) per axis, ρ per tick, stationary σ.
const NOISE_RHO: f32 = 0.7;

/// Draws one sample of `r` (see the module docs and `docs/people-forecaster.md`).
pub fn draw(r: &Raw, how: Draw, rng: &mut Rng) -> Drawn {
    let s = how.noise.max(0.0);
    let flip = how.mirror && rng.chance(0.5);
    let m = |v: [f32; 2]| if flip { [-v[0], v[1]] } else { v };
    let origin = m(r.w[1]);
    let rel = |v: [f32; 2]| {
        let v = m(v);
        [v[0] - origin[0], v[1] - origin[1]]
    };
    // History kept: 1 ..= past ticks (all of it when clean).
    let keep = if s > 0.0 {
        1 + rng.below(r.past)
    } else {
        r.past
    };
    let sigma = if s > 0.0 {
        rng.range(0.0, s * 0.3)
    } else {
        0.0
    };
    let mut e = [sigma * rng.normal(), sigma * rng.normal()];
    let innov = sigma * (1.0 - NOISE_RHO * NOISE_RHO).sqrt();
    let t_now = (r.tick + 1_000) as u64 * TICK_US;
    let mut history = Vec::with_capacity(keep + 1);
    for (k, &p) in r.p[r.past - keep..=r.past].iter().enumerate() {
        if k > 0 {
            e = [
                NOISE_RHO * e[0] + innov * rng.normal(),
                NOISE_RHO * e[1] + innov * rng.normal(),
            ];
        }
        let q = rel(p);
        history.push(GroundSample {
            t_us: t_now - (keep - k) as u64 * TICK_US,
            rel: [q[0] + e[0], q[1] + e[1]],
        });
    }
    let pos = history[keep].rel;
    let back = keep.min(2);
    let old = history[keep - back].rel;
    let dt = back as f32 * FORECAST_DT_S;
    let vs = s * 0.15;
    let est = TrackEstimate {
        id: 1,
        pos,
        vel: [
            (pos[0] - old[0]) / dt + vs * rng.normal(),
            (pos[1] - old[1]) / dt + vs * rng.normal(),
        ],
        pos_sd: sigma + 0.05,
        vel_sd: 0.1 + sigma / 0.8,
        unseen_s: 0.0,
    };
    let (w0, w1, w3) = (m(r.w[0]), m(r.w[1]), m(r.w[1 + PLAN_TICKS]));
    let ws = s * 0.1;
    let plan_s = PLAN_TICKS as f32 * FORECAST_DT_S;
    let wearer = Wearer {
        t_us: t_now,
        vel: [
            (w1[0] - w0[0]) / FORECAST_DT_S + ws * rng.normal(),
            (w1[1] - w0[1]) / FORECAST_DT_S + ws * rng.normal(),
        ],
        plan: [
            (w3[0] - w1[0]) / plan_s + ws * rng.normal(),
            (w3[1] - w1[1]) / plan_s + ws * rng.normal(),
        ],
        odo: w1,
    };
    let (x, turn) = features(&wearer, &est, &history);
    let now = rel(r.p[r.past]);
    let mut truth = [[0.0; 2]; FORECAST_STEPS];
    let mut y = [0.0; OUTPUTS];
    for k in 0..FORECAST_STEPS {
        truth[k] = rel(r.p[r.past + 1 + k]);
        let t = (k + 1) as f32 * FORECAST_DT_S;
        let d = turn.to_features([
            truth[k][0] - (est.pos[0] + est.vel[0] * t),
            truth[k][1] - (est.pos[1] + est.vel[1] * t),
        ]);
        y[2 * k..2 * k + 2].copy_from_slice(&d);
    }
    Drawn {
        wearer,
        est,
        history,
        x,
        turn,
        y,
        now,
        truth,
    }
}

/// The true position at `t` seconds ahead (interpolated between ticks; now
/// at 0, held after the last step).
pub fn truth_at(d: &Drawn, t: f32) -> [f32; 2] {
    let x = (t / FORECAST_DT_S).max(0.0);
    let k = (x.floor() as usize).min(FORECAST_STEPS);
    let f = if k == FORECAST_STEPS {
        0.0
    } else {
        x - k as f32
    };
    let pt = |i: usize| {
        if i == 0 {
            d.now
        } else {
            d.truth[(i - 1).min(FORECAST_STEPS - 1)]
        }
    };
    let (a, b) = (pt(k), pt(k + 1));
    [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]
}
