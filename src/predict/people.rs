//! The learned forecaster of the people around, in the runtime: the
//! multilayer perceptron of `model::people` on the engine's packed kernels
//! (int8 hidden layers), arbitrated per track against constant velocity.
//!
//! Why per track and online: every person's future is seen a moment later,
//! so each forecast is scored against where the person then is, and a track
//! the model forecasts worse than constant velocity gets constant velocity.
//! Unlike the wearer's own forecast (whose future the cues make), nobody's
//! future here is made by the forecast in use, so the score is fair. It
//! reaches the guide as a `forecast::Forecast` trait object, never as an
//! import.

use crate::forecast::{
    ConstantVelocity, FORECAST_DT_S, FORECAST_STEPS, Forecast, GroundSample, PersonForecast,
    TrackEstimate, Wearer,
};
use crate::frame::MAX_PEOPLE;
use crate::model::people::{self, INPUTS, OUTPUTS, PeopleFile};

use super::engine::kernels::Kernels;
use super::engine::linear::{Linear, Scratch};
use super::engine::split::Exec;

/// Tracks scored at once (the people model holds as many: a frame's and as
/// many coasting).
const SLOTS: usize = 2 * MAX_PEOPLE;
/// A forecast is kept for scoring this often per track, seconds.
const KEEP_EVERY_S: f32 = FORECAST_DT_S;
/// Forecasts held per track: each is scored until its last step.
const PENDING: usize = FORECAST_STEPS + 1;
/// Weight of the past in the running error (per scored step).
const DECAY: f32 = 0.97;
/// Scored steps before a track's errors decide (the model until then).
pub const MIN_SCORED: u32 = 4;

/// The perceptron on the engine's kernels: no allocation per call.
pub struct PeopleNet {
    layers: Vec<Linear>,
    mean: Box<[f32]>,
    inv_std: Box<[f32]>,
    out_scale: Box<[f32]>,
    exec: Exec,
    scratch: Scratch,
    a: Box<[f32]>,
    b: Box<[f32]>,
}

impl PeopleNet {
    /// Packs a validated file: int8 tensors run on the int8 kernels, f32 on f32.
    pub fn new(m: &PeopleFile, kernels: Kernels) -> PeopleNet {
        let layers: Vec<Linear> = (0..m.spec.layers().len())
            .map(|i| {
                let w = &m.tensors[&people::weight_name(i)];
                let b = match &m.tensors[&people::bias_name(i)] {
                    crate::model::Tensor::F32 { data, .. } => data.as_slice(),
                    crate::model::Tensor::I8 { .. } => &[],
                };
                let int8 = matches!(w, crate::model::Tensor::I8 { .. });
                Linear::pack(w, b, int8)
            })
            .collect();
        let widest = layers
            .iter()
            .map(|l| l.rows.max(l.cols))
            .max()
            .unwrap_or(INPUTS)
            .max(INPUTS);
        PeopleNet {
            layers,
            mean: m.norm_in.mean.clone().into_boxed_slice(),
            inv_std: m.norm_in.std.iter().map(|s| 1.0 / s).collect(),
            out_scale: m.out_scale.clone().into_boxed_slice(),
            exec: Exec::new(kernels),
            scratch: Scratch::new(1, widest, widest),
            a: vec![0.0; widest].into_boxed_slice(),
            b: vec![0.0; widest].into_boxed_slice(),
        }
    }

    /// The head for one track's features.
    pub fn head(&mut self, x: &[f32; INPUTS], out: &mut [f32; OUTPUTS]) {
        for (i, v) in x.iter().enumerate() {
            self.a[i] = (v - self.mean[i]) * self.inv_std[i];
        }
        let n = self.layers.len();
        let mut cols = INPUTS;
        for (i, l) in self.layers.iter().enumerate() {
            l.forward(
                &self.exec,
                &self.a[..cols],
                1,
                &mut self.b[..l.rows],
                &mut self.scratch,
            );
            if i + 1 < n {
                self.b[..l.rows].iter_mut().for_each(|v| *v = v.max(0.0));
            }
            std::mem::swap(&mut self.a, &mut self.b);
            cols = l.rows;
        }
        for (k, o) in out.iter_mut().enumerate() {
            *o = self.a[k] * self.out_scale[k];
        }
    }
}

/// One kept forecast: both forecasters' positions on the ground (a
/// forecast's positions plus the wearer's odometry when it was made).
#[derive(Clone, Copy)]
struct Kept {
    t_us: u64,
    scored: usize,
    start: [f32; 2],
    cv: [[f32; 2]; FORECAST_STEPS],
    model: [[f32; 2]; FORECAST_STEPS],
}

struct Slot {
    id: u32,
    last_us: u64,
    kept: heapless::Deque<Kept, PENDING>,
    /// Running errors (metres, decayed) and how many steps were scored.
    err_cv: f32,
    err_model: f32,
    scored: u32,
}

/// What `Learned` did, for summaries and tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Tally {
    /// Forecasts given from the model, and from constant velocity.
    pub model: u64,
    pub cv: u64,
}

/// The learned forecaster, arbitrated per track: a track starts on the
/// model (it beat constant velocity on the held-out scenes) and goes to
/// constant velocity while its scored errors say constant velocity does
/// better, after `min_scored` scored steps.
pub struct Learned {
    net: PeopleNet,
    slots: heapless::Vec<Slot, SLOTS>,
    min_scored: u32,
    head: [f32; OUTPUTS],
    tally: Tally,
}

impl Learned {
    /// `min_scored`: `MIN_SCORED` but in tests.
    pub fn new(m: &PeopleFile, kernels: Kernels, min_scored: u32) -> Learned {
        Learned {
            net: PeopleNet::new(m, kernels),
            slots: heapless::Vec::new(),
            min_scored,
            head: [0.0; OUTPUTS],
            tally: Tally::default(),
        }
    }

    pub fn tally(&self) -> Tally {
        self.tally
    }

    fn slot(&mut self, id: u32, now_us: u64) -> usize {
        if let Some(i) = self.slots.iter().position(|s| s.id == id) {
            return i;
        }
        let fresh = Slot {
            id,
            last_us: now_us,
            kept: heapless::Deque::new(),
            err_cv: 0.0,
            err_model: 0.0,
            scored: 0,
        };
        match self.slots.push(fresh) {
            Ok(()) => self.slots.len() - 1,
            Err(fresh) => {
                // Full: the longest unseen track gives up its slot.
                let (i, _) = self
                    .slots
                    .iter()
                    .enumerate()
                    .min_by_key(|(_, s)| s.last_us)
                    .unwrap_or((0, &self.slots[0]));
                self.slots[i] = fresh;
                i
            }
        }
    }
}

/// Position of a kept forecast `s` seconds after it was made (between
/// steps linearly from `start`).
fn kept_at(path: &[[f32; 2]; FORECAST_STEPS], start: [f32; 2], s: f32) -> [f32; 2] {
    let x = (s / FORECAST_DT_S).clamp(0.0, FORECAST_STEPS as f32);
    let k = (x.floor() as usize).min(FORECAST_STEPS - 1);
    let f = x - k as f32;
    let a = if k == 0 { start } else { path[k - 1] };
    let b = path[k];
    [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]
}

/// The people forecaster a model file names, or why there is none.
pub fn load(path: &std::path::Path) -> Result<Learned, String> {
    let m = PeopleFile::load(path).map_err(|e| e.to_string())?;
    Ok(Learned::new(
        &m,
        super::engine::kernels::detect(),
        MIN_SCORED,
    ))
}

impl Forecast for Learned {
    fn name(&self) -> &'static str {
        "learned (per track against constant velocity)"
    }

    fn forecast(
        &mut self,
        wearer: &Wearer,
        now: &TrackEstimate,
        history: &[GroundSample],
        out: &mut PersonForecast,
    ) {
        let mut cv = PersonForecast::default();
        ConstantVelocity.forecast(wearer, now, history, &mut cv);
        let (x, turn) = people::features(wearer, now, history);
        if x.iter().any(|v| !v.is_finite()) {
            *out = cv;
            self.tally.cv += 1;
            return;
        }
        self.net.head(&x, &mut self.head);
        let mut model = PersonForecast::default();
        people::decode(now, turn, &self.head, &mut model);
        if model.at.iter().flatten().any(|v| !v.is_finite()) {
            *out = cv;
            self.tally.cv += 1;
            return;
        }
        let t = wearer.t_us;
        let i = self.slot(now.id, t);
        let s = &mut self.slots[i];
        let odo = wearer.odo;
        let ground = |p: [f32; 2]| [p[0] + odo[0], p[1] + odo[1]];
        if now.unseen_s <= 0.0 {
            // Seen on this frame: score what was forecast of it before.
            s.last_us = t;
            let here = ground(now.pos);
            for k in s.kept.iter_mut() {
                let age = t.saturating_sub(k.t_us) as f32 * 1e-6;
                let step = ((age / FORECAST_DT_S) as usize).min(FORECAST_STEPS);
                if step <= k.scored {
                    continue;
                }
                k.scored = step;
                let start = k.start;
                let e = |path: &[[f32; 2]; FORECAST_STEPS]| {
                    let q = kept_at(path, start, age);
                    (q[0] - here[0]).hypot(q[1] - here[1])
                };
                let (ec, em) = (e(&k.cv), e(&k.model));
                s.err_cv = s.err_cv * DECAY + ec;
                s.err_model = s.err_model * DECAY + em;
                s.scored += 1;
            }
            while s.kept.front().is_some_and(|k| k.scored >= FORECAST_STEPS) {
                s.kept.pop_front();
            }
            let due = s
                .kept
                .back()
                .is_none_or(|k| t.saturating_sub(k.t_us) as f32 * 1e-6 >= KEEP_EVERY_S - 1e-3);
            if due {
                if s.kept.is_full() {
                    s.kept.pop_front();
                }
                let mut kept = Kept {
                    t_us: t,
                    scored: 0,
                    start: ground(now.pos),
                    cv: [[0.0; 2]; FORECAST_STEPS],
                    model: [[0.0; 2]; FORECAST_STEPS],
                };
                for j in 0..FORECAST_STEPS {
                    kept.cv[j] = ground(cv.at[j]);
                    kept.model[j] = ground(model.at[j]);
                }
                let _ = s.kept.push_back(kept);
            }
        }
        let use_model = s.scored < self.min_scored || s.err_model <= s.err_cv;
        if use_model {
            *out = model;
            self.tally.model += 1;
        } else {
            *out = cv;
            self.tally.cv += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Tensor;
    use crate::predict::engine::kernels;

    /// A model whose head adds `dx` metres per second of forecast along the
    /// features' x (sideways of the person's walk), whatever the input.
    fn drifting(dx: f32) -> PeopleFile {
        let mut m = people::random(&[8], 1);
        if let Some(Tensor::F32 { data, .. }) = m.tensors.get_mut(&people::bias_name(1)) {
            for k in 0..FORECAST_STEPS {
                data[2 * k] = dx * (k + 1) as f32 * FORECAST_DT_S;
            }
        }
        m
    }

    fn walker(id: u32, t_s: f32) -> (Wearer, TrackEstimate, Vec<GroundSample>) {
        // Walking +z at 1 m/s, 3 m to the right; the wearer stands.
        let at = |s: f32| [3.0, 2.0 + s];
        let t_us = (t_s * 1e6) as u64;
        let h = (0..=20)
            .filter_map(|i| {
                let s = t_s - 0.1 * (20 - i) as f32;
                (s >= 0.0).then(|| GroundSample {
                    t_us: (s * 1e6) as u64,
                    rel: at(s),
                })
            })
            .collect();
        let now = TrackEstimate {
            id,
            pos: at(t_s),
            vel: [0.0, 1.0],
            pos_sd: 0.1,
            vel_sd: 0.1,
            unseen_s: 0.0,
        };
        (
            Wearer {
                t_us,
                ..Wearer::default()
            },
            now,
            h,
        )
    }

    #[test]
    fn the_engine_runs_the_file_as_the_reference_does() {
        let mut m = people::random(&[32, 16], 7);
        for (name, t) in m.tensors.iter_mut() {
            if let Tensor::F32 { data, .. } = t
                && name.ends_with(".b")
            {
                data.iter_mut()
                    .enumerate()
                    .for_each(|(i, v)| *v = 0.01 * i as f32);
            }
        }
        if let Some(Tensor::F32 { data, .. }) = m.tensors.get_mut(&people::weight_name(2)) {
            data.iter_mut()
                .enumerate()
                .for_each(|(i, v)| *v = ((i % 7) as f32 - 3.0) * 0.05);
        }
        let x: [f32; INPUTS] = core::array::from_fn(|i| (i as f32 * 0.37).sin());
        for (file, tol) in [(m.clone(), 1e-4), (m.quantized(), 0.03)] {
            let want = file.forward_f32(&x);
            let mut net = PeopleNet::new(&file, kernels::detect());
            let mut got = [0.0; OUTPUTS];
            net.head(&x, &mut got);
            let worst = want
                .iter()
                .zip(&got)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f32::max);
            let scale = want.iter().map(|v| v.abs()).fold(0.0, f32::max);
            assert!(scale > 0.05, "a degenerate check: {want:?}");
            assert!(worst <= tol * scale.max(1.0), "{worst} of {scale}");
        }
    }

    #[test]
    fn a_track_the_model_forecasts_badly_goes_to_constant_velocity() {
        // The model says every walker drifts 1 m/s sideways; this one walks
        // straight, so after a few scored steps constant velocity takes over.
        let mut f = Learned::new(&drifting(1.0), kernels::detect(), 4);
        let mut out = PersonForecast::default();
        let (w, now, h) = walker(1, 2.0);
        f.forecast(&w, &now, &h, &mut out);
        assert!(
            (out.at[4][0] - now.pos[0]).abs() > 1.5,
            "the model first: {out:?}"
        );
        for i in 1..=20 {
            let (w, now, h) = walker(1, 2.0 + 0.1 * i as f32);
            f.forecast(&w, &now, &h, &mut out);
        }
        assert!(
            (out.at[4][0] - 3.0).abs() < 1e-4,
            "constant velocity after scoring: {out:?}"
        );
        let t = f.tally();
        assert!(t.model >= 1 && t.cv >= 1, "{t:?}");
        // A track the model gets right (a sideways walker) keeps the model.
        let mut g = Learned::new(&drifting(0.0), kernels::detect(), 4);
        for i in 0..=20 {
            let (w, now, h) = walker(2, 2.0 + 0.1 * i as f32);
            g.forecast(&w, &now, &h, &mut out);
        }
        assert_eq!(g.tally().cv, 0, "ties keep the model");
    }

    #[test]
    fn more_tracks_than_slots_evict_the_longest_unseen() {
        let mut f = Learned::new(&drifting(0.0), kernels::detect(), 4);
        let mut out = PersonForecast::default();
        for id in 0..(SLOTS as u32 + 3) {
            let (w, now, h) = walker(id, 2.0 + 0.01 * id as f32);
            f.forecast(&w, &now, &h, &mut out);
        }
        assert_eq!(f.slots.len(), SLOTS);
        assert!(f.slots.iter().all(|s| s.id >= 3));
    }
}
