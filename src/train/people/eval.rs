//! Offline accuracy of people forecasters: displacement at 1, 2 and 3 s and
//! the mean displacement up to 3 s, of constant velocity and of model files
//! given the same `TrackEstimate`, on the same drawn samples.

use crate::forecast::{ConstantVelocity, Forecast, PersonForecast};
use crate::model::people::{PeopleFile, decode};

use super::samples::{Drawn, truth_at};

/// Times of the mean displacement up to 3 s: every 0.2 s.
const ADE_DT_S: f32 = 0.2;
const ADE_POINTS: usize = 15;

/// Sums of errors (metres) over samples.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Errors {
    pub n: u64,
    pub at: [f64; 3],
    pub ade3: f64,
}

impl Errors {
    pub fn add(&mut self, f: &PersonForecast, d: &Drawn) {
        let err = |t: f32| {
            let (p, _) = f.at_time(t);
            let q = truth_at(d, t);
            ((p[0] - q[0]).hypot(p[1] - q[1])) as f64
        };
        self.n += 1;
        for (k, a) in self.at.iter_mut().enumerate() {
            *a += err((k + 1) as f32);
        }
        self.ade3 += (1..=ADE_POINTS)
            .map(|j| err(j as f32 * ADE_DT_S))
            .sum::<f64>()
            / ADE_POINTS as f64;
    }

    /// Mean errors at 1, 2, 3 s and ADE up to 3 s.
    pub fn means(&self) -> [f64; 4] {
        let n = self.n.max(1) as f64;
        [
            self.at[0] / n,
            self.at[1] / n,
            self.at[2] / n,
            self.ade3 / n,
        ]
    }
}

/// Constant velocity's forecast of a drawn sample.
pub fn cv_forecast(d: &Drawn) -> PersonForecast {
    let mut f = PersonForecast::default();
    ConstantVelocity.forecast(&d.wearer, &d.est, &d.history, &mut f);
    f
}

/// A model's forecast of a drawn sample, as the runtime makes it
/// (`features` were drawn with the sample; the head through `decode`).
pub fn model_forecast(m: &PeopleFile, d: &Drawn) -> PersonForecast {
    let head = m.forward_f32(&d.x);
    let mut f = PersonForecast::default();
    decode(&d.est, d.turn, &head, &mut f);
    f
}

/// One row of the table.
#[derive(Clone, Debug)]
pub struct Row {
    pub scene: String,
    pub predictor: String,
    pub errors: Errors,
}

/// The Markdown table: per scene, constant velocity first, each model with
/// its ADE up to 3 s against constant velocity's.
pub fn table(rows: &[Row]) -> String {
    let mut s = String::from(
        "| scene | samples | predictor | 1 s (m) | 2 s (m) | 3 s (m) | ADE ≤3 s (m) | ADE vs CV |\n|---|---:|---|---:|---:|---:|---:|---:|\n",
    );
    let mut cv = f64::NAN;
    for r in rows {
        let m = r.errors.means();
        let vs = if r.predictor == "constant velocity" {
            cv = m[3];
            "".to_string()
        } else {
            format!("{:+.1} %", 100.0 * (m[3] / cv - 1.0))
        };
        s += &format!(
            "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {} |\n",
            r.scene, r.errors.n, r.predictor, m[0], m[1], m[2], m[3], vs
        );
    }
    s
}
