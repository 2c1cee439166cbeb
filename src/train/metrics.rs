//! The paper's errors (Section IV-B): E-MSE over the whole predicted
//! trajectory (7 ticks × 7 pose values), P-MSE and O-MSE over positions and
//! quaternions, F-MSE at the final tick, MSE at 1.0–3.0 s; plus ADE/FDE in
//! metres on the walking plane and the final heading error in degrees.

use crate::geom::{iso_of7, wrap_pi, yaw_of};
use crate::predict::Pose7;

#[derive(Clone, Debug, Default)]
pub(crate) struct Metrics {
    n: usize,
    e: f64,
    p: f64,
    o: f64,
    f: f64,
    at: Vec<f64>,
    ade: f64,
    fde: f64,
    heading: f64,
}

/// One row of a results table.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Summary {
    pub n: usize,
    pub e_mse: f64,
    pub(crate) p_mse: f64,
    pub(crate) o_mse: f64,
    pub(crate) f_mse: f64,
    /// MSE at 1.0, 1.5, 2.0, 2.5, 3.0 s (ticks 2..=6 at 2 Hz).
    pub(crate) mse_at: Vec<f64>,
    pub ade_m: f64,
    pub fde_m: f64,
    pub heading_deg: f64,
}

fn sq(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| ((x - y) as f64).powi(2)).sum()
}

impl Metrics {
    /// Adds one prediction against the truth (same frame, quaternions with w ≥ 0).
    pub(crate) fn add(&mut self, pred: &[Pose7], truth: &[Pose7]) {
        let k = pred.len().min(truth.len());
        if k == 0 {
            return;
        }
        if self.at.len() < k {
            self.at.resize(k, 0.0);
        }
        self.n += 1;
        let (mut e, mut p, mut o, mut ade) = (0.0, 0.0, 0.0, 0.0);
        for t in 0..k {
            let (a, b) = (&pred[t], &truth[t]);
            let pe = sq(&a[..3], &b[..3]);
            let oe = sq(&a[3..], &b[3..]);
            e += pe + oe;
            p += pe;
            o += oe;
            self.at[t] += (pe + oe) / 7.0;
            ade += (((a[0] - b[0]) as f64).powi(2) + ((a[2] - b[2]) as f64).powi(2)).sqrt();
        }
        self.e += e / (7 * k) as f64;
        self.p += p / (3 * k) as f64;
        self.o += o / (4 * k) as f64;
        let (a, b) = (&pred[k - 1], &truth[k - 1]);
        self.f += (sq(&a[..3], &b[..3]) + sq(&a[3..], &b[3..])) / 7.0;
        self.ade += ade / k as f64;
        self.fde += (((a[0] - b[0]) as f64).powi(2) + ((a[2] - b[2]) as f64).powi(2)).sqrt();
        let dy = wrap_pi(yaw_of(&iso_of7(a).rotation) - yaw_of(&iso_of7(b).rotation));
        self.heading += (dy as f64).to_degrees().abs();
    }

    pub(crate) fn summary(&self) -> Summary {
        let n = self.n.max(1) as f64;
        Summary {
            n: self.n,
            e_mse: self.e / n,
            p_mse: self.p / n,
            o_mse: self.o / n,
            f_mse: self.f / n,
            mse_at: (2..=6)
                .map(|t| self.at.get(t - 1).map_or(f64::NAN, |v| v / n))
                .collect(),
            ade_m: self.ade / n,
            fde_m: self.fde / n,
            heading_deg: self.heading / n,
        }
    }
}

impl Summary {
    /// Field-wise mean of several runs' summaries.
    pub(crate) fn mean(runs: &[Summary]) -> Summary {
        let n = runs.len().max(1) as f64;
        let avg = |f: fn(&Summary) -> f64| runs.iter().map(f).sum::<f64>() / n;
        let k = runs.first().map_or(0, |r| r.mse_at.len());
        Summary {
            n: runs.first().map_or(0, |r| r.n),
            e_mse: avg(|s| s.e_mse),
            p_mse: avg(|s| s.p_mse),
            o_mse: avg(|s| s.o_mse),
            f_mse: avg(|s| s.f_mse),
            mse_at: (0..k)
                .map(|i| runs.iter().map(|r| r.mse_at[i]).sum::<f64>() / n)
                .collect(),
            ade_m: avg(|s| s.ade_m),
            fde_m: avg(|s| s.fde_m),
            heading_deg: avg(|s| s.heading_deg),
        }
    }

    pub(crate) const HEADER: &'static str = "| method | n | P-MSE | O-MSE | E-MSE | F-MSE | MSE@1.0s | MSE@1.5s | MSE@2.0s | MSE@2.5s | MSE@3.0s | ADE m | FDE m | heading ° |";

    pub(crate) fn row(&self, name: &str) -> String {
        let mut s = format!(
            "| {name} | {} | {:.3e} | {:.3e} | {:.3e} | {:.3e} |",
            self.n, self.p_mse, self.o_mse, self.e_mse, self.f_mse
        );
        for v in &self.mse_at {
            s += &format!(" {v:.3e} |");
        }
        s += &format!(
            " {:.3} | {:.3} | {:.1} |",
            self.ade_m, self.fde_m, self.heading_deg
        );
        s
    }
}
