//! The learned forecaster of the people around the wearer: its model file
//! and its features, defined once here for the trainer and the runtime.
//!
//! A small multilayer perceptron (ReLU hidden layers, a linear head) per
//! tracked person: one inference per track per frame, a few thousand
//! multiply-adds, so ten tracks cost microseconds. Its head is a correction
//! to constant velocity (as the wearer's CXA's is): a head of zeros is the
//! constant-velocity forecast, so training starts from the strongest simple
//! predictor.
//!
//! Features are drawn in a frame turned so the person's velocity points
//! along +z, so a model learns one way of walking for every heading; the
//! trainer mirrors samples across that axis. The person's reaction to the
//! wearer is in the inputs: where the wearer is, how they move now, and the
//! velocity the last cue asked of them (`forecast::Wearer`).
//!
//! File: the model container of `model/mod.rs` (magic, version, length,
//! postcard payload, CRC32) with its own magic, `EGONAVP\0`, so a people
//! model given where the wearer's model belongs (or the other way round) is
//! refused by name, not half decoded.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{ModelError, Norm, Tensor, quantize_rows};
use crate::forecast::{
    FORECAST_DT_S, FORECAST_STEPS, GroundSample, PersonForecast, TrackEstimate, Wearer,
};

pub const MAGIC: [u8; 8] = *b"EGONAVP\0";
pub const VERSION: u16 = 1;
/// History steps read, `HIST_DT_S` apart (2 s).
pub const HIST_STEPS: usize = 5;
pub const HIST_DT_S: f32 = 0.4;
/// Features per track: velocity (2), history offsets (2 × `HIST_STEPS`),
/// history length (1), the wearer's position, velocity and asked velocity
/// relative to the person (6), the track's position and velocity
/// uncertainty (2).
pub const INPUTS: usize = 2 + 2 * HIST_STEPS + 1 + 6 + 2;
/// The head: a correction (x, z) at each forecast step.
pub const OUTPUTS: usize = 2 * FORECAST_STEPS;
/// Hidden layers allowed, and their widths.
const MAX_LAYERS: usize = 4;
pub const MAX_WIDTH: usize = 256;
/// Below this speed a person's heading is no frame to draw features in.
const TURN_MIN_MPS: f32 = 0.05;

/// The architecture: hidden layer widths (the head is `OUTPUTS` wide).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeopleSpec {
    pub hidden: Vec<u32>,
}

impl PeopleSpec {
    /// `[rows][cols]` of every layer, the head last.
    pub fn layers(&self) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        let mut cols = INPUTS;
        for &h in &self.hidden {
            out.push((h as usize, cols));
            cols = h as usize;
        }
        out.push((OUTPUTS, cols));
        out
    }

    pub fn parameters(&self) -> usize {
        self.layers().iter().map(|(r, c)| r * c + r).sum()
    }
}

/// Tensor names of layer `i`.
pub fn weight_name(i: usize) -> String {
    format!("l{i}.w")
}
pub fn bias_name(i: usize) -> String {
    format!("l{i}.b")
}

/// Everything the runtime needs to run a people forecaster.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeopleFile {
    pub spec: PeopleSpec,
    /// Normalisation of the `INPUTS` features.
    pub norm_in: Norm,
    /// The head's outputs are multiplied by these, metres.
    pub out_scale: Vec<f32>,
    pub tensors: BTreeMap<String, Tensor>,
    /// What it was trained on and how.
    pub provenance: String,
}

impl PeopleFile {
    pub fn validate(&self) -> Result<(), String> {
        let n = self.spec.hidden.len();
        if n > MAX_LAYERS {
            return Err(format!("spec.hidden: at most {MAX_LAYERS} layers, got {n}"));
        }
        if let Some(w) = self
            .spec
            .hidden
            .iter()
            .find(|&&w| w < 2 || w as usize > MAX_WIDTH)
        {
            return Err(format!("spec.hidden: widths are 2 to {MAX_WIDTH}, got {w}"));
        }
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        if self.norm_in.mean.len() != INPUTS
            || self.norm_in.std.len() != INPUTS
            || !finite(&self.norm_in.mean)
            || self
                .norm_in
                .std
                .iter()
                .any(|s| !(s.is_finite() && *s > 0.0))
        {
            return Err(format!(
                "norm_in: {INPUTS} finite means and positive stds expected"
            ));
        }
        if self.out_scale.len() != OUTPUTS || !finite(&self.out_scale) {
            return Err(format!("out_scale: {OUTPUTS} finite values expected"));
        }
        let layers = self.spec.layers();
        for (i, &(rows, cols)) in layers.iter().enumerate() {
            let w = weight_name(i);
            match self.tensors.get(&w) {
                Some(Tensor::F32 { shape, data })
                    if shape[..] == [rows as u32, cols as u32] && finite(data) => {}
                Some(Tensor::I8 {
                    rows: r,
                    cols: c,
                    data,
                    scales,
                }) if (*r as usize, *c as usize) == (rows, cols)
                    && data.len() == rows * cols
                    && scales.len() == rows
                    && finite(scales) => {}
                Some(_) => {
                    return Err(format!(
                        "tensor {w}: expected finite [{rows}, {cols}] weights"
                    ));
                }
                None => return Err(format!("tensor {w}: missing")),
            }
            let b = bias_name(i);
            match self.tensors.get(&b) {
                Some(Tensor::F32 { shape, data }) if shape[..] == [rows as u32] && finite(data) => {
                }
                Some(_) => return Err(format!("tensor {b}: expected finite [{rows}] f32")),
                None => return Err(format!("tensor {b}: missing")),
            }
        }
        if self.tensors.len() != 2 * layers.len() {
            return Err(format!(
                "{} tensors for {} layers (each has a weight and a bias)",
                self.tensors.len(),
                layers.len()
            ));
        }
        Ok(())
    }

    pub fn to_bytes(&self) -> Result<Vec<u8>, String> {
        let payload = postcard::to_stdvec(self).map_err(|e| e.to_string())?;
        Ok(super::container(MAGIC, VERSION, &payload))
    }

    /// Decodes and validates; `name` is used in errors.
    pub fn from_bytes(bytes: &[u8], name: &str) -> Result<PeopleFile, ModelError> {
        let err = |msg: String| ModelError {
            file: name.to_string(),
            msg,
        };
        if bytes.len() >= 8 && bytes[..8] == super::MAGIC {
            return Err(err(
                "a wearer model (CXA-Transformer), not a people forecaster".into(),
            ));
        }
        let (version, payload) = super::open_container(bytes, MAGIC, name)?;
        if version != VERSION {
            return Err(err(format!(
                "people model format version {version}, this build reads version {VERSION}"
            )));
        }
        let m: PeopleFile =
            postcard::from_bytes(payload).map_err(|e| err(format!("cannot decode: {e}")))?;
        m.validate().map_err(err)?;
        Ok(m)
    }

    /// Reads a people model: a regular file of at most `MAX_MODEL_BYTES`.
    pub fn load(path: &Path) -> Result<PeopleFile, ModelError> {
        let (bytes, name) = super::read_file(path)?;
        PeopleFile::from_bytes(&bytes, &name)
    }

    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        super::write_file(path, self.to_bytes())
    }

    /// The hidden layers' weights in int8 per output channel; the head
    /// stays f32 (its outputs are metres, and it is the smallest matrix).
    pub fn quantized(&self) -> PeopleFile {
        let mut m = self.clone();
        let head = self.spec.hidden.len();
        for i in 0..head {
            if let Some(t @ Tensor::F32 { .. }) = m.tensors.get_mut(&weight_name(i)) {
                let Tensor::F32 { shape, data } = &*t else {
                    continue;
                };
                let (rows, cols) = (shape[0] as usize, shape[1] as usize);
                let (q, scales) = quantize_rows(data, rows, cols);
                *t = Tensor::I8 {
                    rows: rows as u32,
                    cols: cols as u32,
                    data: q,
                    scales,
                };
            }
        }
        m
    }

    /// The reference forward pass in f32 (int8 weights dequantised): the
    /// trainer's evaluation and the engine's test oracle. Allocates.
    pub fn forward_f32(&self, x: &[f32; INPUTS]) -> [f32; OUTPUTS] {
        let mut h: Vec<f32> = x
            .iter()
            .zip(self.norm_in.mean.iter().zip(&self.norm_in.std))
            .map(|(v, (m, s))| (v - m) / s)
            .collect();
        let layers = self.spec.layers();
        for (i, &(rows, cols)) in layers.iter().enumerate() {
            let w = &self.tensors[&weight_name(i)];
            let Tensor::F32 { data: b, .. } = &self.tensors[&bias_name(i)] else {
                unreachable!("validated: biases are f32")
            };
            let at = |r: usize, c: usize| match w {
                Tensor::F32 { data, .. } => data[r * cols + c],
                Tensor::I8 { data, scales, .. } => data[r * cols + c] as f32 * scales[r],
            };
            let mut y: Vec<f32> = (0..rows)
                .map(|r| b[r] + (0..cols).map(|c| at(r, c) * h[c]).sum::<f32>())
                .collect();
            if i + 1 < layers.len() {
                y.iter_mut().for_each(|v| *v = v.max(0.0));
            }
            h = y;
        }
        let mut out = [0.0; OUTPUTS];
        for (o, (v, s)) in out.iter_mut().zip(h.iter().zip(&self.out_scale)) {
            *o = v * s;
        }
        out
    }
}

/// The frame the features are drawn in: turned so the person's velocity
/// points along +z (world-stable x, z otherwise).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Turn {
    cos: f32,
    sin: f32,
}

impl Turn {
    pub fn of(vel: [f32; 2]) -> Turn {
        let s = vel[0].hypot(vel[1]);
        if s < TURN_MIN_MPS || !s.is_finite() {
            return Turn { cos: 1.0, sin: 0.0 };
        }
        // Heading θ from +z towards +x: cos θ = vz / s, sin θ = vx / s.
        Turn {
            cos: vel[1] / s,
            sin: vel[0] / s,
        }
    }
    /// World → features.
    pub fn to_features(&self, v: [f32; 2]) -> [f32; 2] {
        [
            v[0] * self.cos - v[1] * self.sin,
            v[0] * self.sin + v[1] * self.cos,
        ]
    }
    /// Features → world.
    pub fn back(&self, v: [f32; 2]) -> [f32; 2] {
        [
            v[0] * self.cos + v[1] * self.sin,
            -v[0] * self.sin + v[1] * self.cos,
        ]
    }
}

/// Position of `history` (oldest first, times in µs) at `t_us`,
/// interpolated; None before its first sample.
fn history_at(history: &[GroundSample], t_us: u64) -> Option<[f32; 2]> {
    let first = history.first()?;
    if t_us < first.t_us {
        return None;
    }
    let i = history.partition_point(|s| s.t_us <= t_us);
    if i >= history.len() {
        return history.last().map(|s| s.rel);
    }
    let (a, b) = (history[i - 1], history[i]);
    let f = (t_us - a.t_us) as f32 / (b.t_us - a.t_us).max(1) as f32;
    Some([
        a.rel[0] + f * (b.rel[0] - a.rel[0]),
        a.rel[1] + f * (b.rel[1] - a.rel[1]),
    ])
}

/// The features of one track on this frame, and the frame they are drawn in.
/// Where the history does not reach back, constant velocity stands in for
/// it (and the history-length feature says how far it reaches).
pub fn features(
    wearer: &Wearer,
    now: &TrackEstimate,
    history: &[GroundSample],
) -> ([f32; INPUTS], Turn) {
    let turn = Turn::of(now.vel);
    let mut x = [0.0; INPUTS];
    let v = turn.to_features(now.vel);
    x[..2].copy_from_slice(&v);
    let dt_us = (HIST_DT_S * 1e6) as u64;
    for k in 0..HIST_STEPS {
        let back = (k + 1) as f32 * HIST_DT_S;
        let off = wearer
            .t_us
            .checked_sub((k as u64 + 1) * dt_us)
            .and_then(|t| history_at(history, t))
            .map(|p| turn.to_features([p[0] - now.pos[0], p[1] - now.pos[1]]))
            .unwrap_or([-v[0] * back, -v[1] * back]);
        x[2 + 2 * k..4 + 2 * k].copy_from_slice(&off);
    }
    let reach_s = history
        .first()
        .map_or(0.0, |s| wearer.t_us.saturating_sub(s.t_us) as f32 * 1e-6);
    x[2 + 2 * HIST_STEPS] = (reach_s / (HIST_STEPS as f32 * HIST_DT_S)).clamp(0.0, 1.0);
    let i = 3 + 2 * HIST_STEPS;
    x[i..i + 2].copy_from_slice(&turn.to_features([-now.pos[0], -now.pos[1]]));
    x[i + 2..i + 4].copy_from_slice(&turn.to_features(wearer.vel));
    x[i + 4..i + 6].copy_from_slice(&turn.to_features(wearer.plan));
    x[i + 6] = now.pos_sd;
    x[i + 7] = now.vel_sd;
    (x, turn)
}

/// The forecast from a head's corrections (in the features' frame) over
/// constant velocity; the uncertainty is constant velocity's.
pub fn decode(now: &TrackEstimate, turn: Turn, head: &[f32; OUTPUTS], out: &mut PersonForecast) {
    out.id = now.id;
    out.now = now.pos;
    out.now_sd = now.pos_sd;
    for k in 0..FORECAST_STEPS {
        let t = (k + 1) as f32 * FORECAST_DT_S;
        let d = turn.back([head[2 * k], head[2 * k + 1]]);
        out.at[k] = [
            now.pos[0] + now.vel[0] * t + d[0],
            now.pos[1] + now.vel[1] * t + d[1],
        ];
        out.sd[k] = now.pos_sd.hypot(now.vel_sd * t);
    }
}

/// A model of the given widths with small random weights and a zero head
/// (the constant-velocity forecast), for tests and the trainer's start.
pub fn random(hidden: &[u32], seed: u64) -> PeopleFile {
    let spec = PeopleSpec {
        hidden: hidden.to_vec(),
    };
    let mut rng = super::random::SplitMix(seed);
    let layers = spec.layers();
    let mut tensors = BTreeMap::new();
    for (i, &(rows, cols)) in layers.iter().enumerate() {
        let head = i + 1 == layers.len();
        let a = (6.0 / cols as f32).sqrt();
        let data = (0..rows * cols)
            .map(|_| if head { 0.0 } else { a * rng.unit() })
            .collect();
        tensors.insert(
            weight_name(i),
            Tensor::F32 {
                shape: vec![rows as u32, cols as u32],
                data,
            },
        );
        tensors.insert(
            bias_name(i),
            Tensor::F32 {
                shape: vec![rows as u32],
                data: vec![0.0; rows],
            },
        );
    }
    PeopleFile {
        spec,
        norm_in: Norm::identity(INPUTS),
        out_scale: vec![1.0; OUTPUTS],
        tensors,
        provenance: format!("random (seed {seed})"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track() -> TrackEstimate {
        TrackEstimate {
            id: 4,
            pos: [1.0, 5.0],
            vel: [-1.0, 0.0],
            pos_sd: 0.1,
            vel_sd: 0.2,
            unseen_s: 0.0,
        }
    }

    #[test]
    fn the_turn_puts_the_velocity_on_z_and_back() {
        let t = Turn::of([-1.0, 0.0]);
        let v = t.to_features([-1.0, 0.0]);
        assert!(v[0].abs() < 1e-6 && (v[1] - 1.0).abs() < 1e-6, "{v:?}");
        let w = t.back(t.to_features([0.3, -2.0]));
        assert!(
            (w[0] - 0.3).abs() < 1e-6 && (w[1] + 2.0).abs() < 1e-6,
            "{w:?}"
        );
        assert_eq!(Turn::of([0.0, 0.0]).to_features([0.3, 0.4]), [0.3, 0.4]);
    }

    #[test]
    fn features_read_the_history_and_stand_in_constant_velocity_before_it() {
        let now = track();
        let w = Wearer {
            t_us: 10_000_000,
            vel: [0.0, 1.2],
            plan: [0.5, 1.0],
            odo: [0.0; 2],
        };
        // 1 s of history, the person walking -x at 1 m/s.
        let h: Vec<GroundSample> = (0..=10)
            .map(|i| GroundSample {
                t_us: 9_000_000 + i * 100_000,
                rel: [1.0 + 1.0 - i as f32 * 0.1, 5.0],
            })
            .collect();
        let (x, turn) = features(&w, &now, &h);
        assert_eq!(turn, Turn::of(now.vel));
        // Velocity on +z; 0.4 s back the person was 0.4 m behind (on -z).
        assert!((x[1] - 1.0).abs() < 1e-5 && x[0].abs() < 1e-5, "{x:?}");
        assert!((x[3] + 0.4).abs() < 1e-4 && x[2].abs() < 1e-4, "{x:?}");
        // 2 s back is before the history: constant velocity says 2 m.
        assert!((x[11] + 2.0).abs() < 1e-4, "{x:?}");
        assert!((x[12] - 0.5).abs() < 1e-5, "{}", x[12]);
        // The wearer is at -pos, turned: 5 m to the person's right (+x
        // turned is... checked against the turn itself).
        assert_eq!([x[13], x[14]], turn.to_features([-1.0, -5.0]));
        assert_eq!([x[15], x[16]], turn.to_features(w.vel));
        assert_eq!([x[17], x[18]], turn.to_features(w.plan));
        assert_eq!([x[19], x[20]], [0.1, 0.2]);
    }

    #[test]
    fn a_zero_head_is_constant_velocity() {
        let now = track();
        let mut f = PersonForecast::default();
        decode(&now, Turn::of(now.vel), &[0.0; OUTPUTS], &mut f);
        let mut cv = PersonForecast::default();
        crate::forecast::Forecast::forecast(
            &mut crate::forecast::ConstantVelocity,
            &Wearer::default(),
            &now,
            &[],
            &mut cv,
        );
        for k in 0..FORECAST_STEPS {
            assert!((f.at[k][0] - cv.at[k][0]).abs() < 1e-5);
            assert!((f.at[k][1] - cv.at[k][1]).abs() < 1e-5);
        }
        assert_eq!(f.sd, cv.sd);
        let m = random(&[16, 16], 3);
        assert_eq!(m.forward_f32(&[0.5; INPUTS]), [0.0; OUTPUTS]);
    }

    #[test]
    fn files_round_trip_and_bad_ones_are_refused_by_name() {
        let mut m = random(&[8], 1);
        if let Some(Tensor::F32 { data, .. }) = m.tensors.get_mut(&weight_name(1)) {
            data.iter_mut()
                .enumerate()
                .for_each(|(i, v)| *v = i as f32 * 1e-3);
        }
        let q = m.quantized();
        let bytes = q.to_bytes().unwrap();
        let back = PeopleFile::from_bytes(&bytes, "p.egm").unwrap();
        assert_eq!(back, q);
        let x = [0.3; INPUTS];
        let (a, b) = (m.forward_f32(&x), q.forward_f32(&x));
        assert!(
            a.iter().zip(&b).all(|(a, b)| (a - b).abs() < 0.02),
            "{a:?} {b:?}"
        );
        let mut bad = bytes.clone();
        let n = bad.len();
        bad[n - 10] ^= 1;
        let e = PeopleFile::from_bytes(&bad, "p.egm")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("p.egm: ") && e.contains("CRC"), "{e}");
        let mut wide = m.clone();
        wide.spec.hidden = vec![9];
        let e = PeopleFile::from_bytes(&wide.to_bytes().unwrap(), "w.egm").unwrap_err();
        assert!(e.to_string().contains("l0.w"), "{e}");
        let mut spec = crate::model::ModelSpec::paper();
        spec.d_model = 8;
        spec.ff = 8;
        spec.modalities.clear();
        let cxa = crate::model::ModelFile::random(&spec, 1);
        let e = PeopleFile::from_bytes(&cxa.to_bytes().unwrap(), "c.egm").unwrap_err();
        assert!(e.to_string().contains("not a people forecaster"), "{e}");
    }
}
