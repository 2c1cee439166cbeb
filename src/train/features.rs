//! Samples as the model's dense inputs: Y and each modality per observed tick,
//! the future poses as targets, and the training-set normalisation. The rows
//! are the ones the runtime window builds (`Sample::c_row`/`b_row`/`p_row`),
//! so the trained model sees at run time exactly what it saw here.

use crate::data::{Sample, SceneSeq};
use crate::model::{Modality, Norm};

/// Sets every sample's goal (what the goal stream reads) by `from`: `app`
/// keeps `Sample::goal`, `later` takes `Sample::later`, `none` clears it.
pub fn choose_goals(samples: &mut [Sample], from: &str) -> Result<(), String> {
    for s in samples.iter_mut() {
        s.goal = match from {
            "app" => s.goal,
            "later" => s.later,
            "none" => None,
            _ => return Err(format!("--goal-from {from}: app, later or none")),
        };
    }
    Ok(())
}

/// Withholds the goal of about `frac` of the samples, chosen by a hash of
/// their index (the same samples every run).
pub fn drop_goals(samples: &mut [Sample], frac: f64) {
    for (i, s) in samples.iter_mut().enumerate() {
        let h = crate::model::random::SplitMix(i as u64 ^ 0x9e37_79b9).next_u64();
        if ((h >> 11) as f64 / (1u64 << 53) as f64) < frac {
            s.goal = None;
        }
    }
}

/// A dataset held as flat row-major arrays.
pub struct Features {
    pub n: usize,
    pub t_obs: usize,
    pub t_pred: usize,
    /// `[n][t_obs][7]`
    pub y: Vec<f32>,
    /// Per modality `[n][t_obs][dim]`.
    pub mods: Vec<Vec<f32>>,
    pub dims: Vec<usize>,
    /// `[n][t_pred][7]`
    pub target: Vec<f32>,
}

/// Why a sample cannot feed a model with these modalities.
pub fn missing(s: &Sample, modalities: &[Modality], code_dim: usize) -> Option<&'static str> {
    for m in modalities {
        let seq = match m {
            Modality::Semantics => &s.semantics,
            Modality::Depth => &s.depth,
            _ => continue,
        };
        match seq {
            SceneSeq::Codes(c) if c.len() >= s.t_obs() && c.iter().all(|r| r.len() == code_dim) => {
            }
            SceneSeq::Codes(_) => return Some("scene codes of the wrong size"),
            _ => return Some("no scene codes (maps need the scene encoder)"),
        }
    }
    None
}

impl Features {
    pub fn new(
        samples: &[Sample],
        modalities: &[Modality],
        code_dim: usize,
        t_obs: usize,
        t_pred: usize,
    ) -> Features {
        let dims: Vec<usize> = modalities.iter().map(|m| m.dim(code_dim)).collect();
        let mut f = Features {
            n: samples.len(),
            t_obs,
            t_pred,
            y: Vec::with_capacity(samples.len() * t_obs * 7),
            mods: dims
                .iter()
                .map(|d| Vec::with_capacity(samples.len() * t_obs * d))
                .collect(),
            dims: dims.clone(),
            target: Vec::with_capacity(samples.len() * t_pred * 7),
        };
        for s in samples {
            for p in &s.observed()[..t_obs] {
                f.y.extend_from_slice(p);
            }
            for p in &s.future()[..t_pred] {
                f.target.extend_from_slice(p);
            }
            for (mi, m) in modalities.iter().enumerate() {
                for t in 0..t_obs {
                    let out = &mut f.mods[mi];
                    match m {
                        Modality::Center => out.extend_from_slice(&s.c_row(t)),
                        Modality::Box => out.extend_from_slice(&s.b_row(t)),
                        Modality::Pose => out.extend_from_slice(&s.p_row(t)),
                        Modality::Goal => out.extend_from_slice(&s.g_row(t)),
                        Modality::Semantics | Modality::Depth => {
                            let seq = if *m == Modality::Semantics {
                                &s.semantics
                            } else {
                                &s.depth
                            };
                            match seq {
                                SceneSeq::Codes(c) => out.extend_from_slice(&c[t][..code_dim]),
                                _ => out.extend(std::iter::repeat_n(0.0, code_dim)),
                            }
                        }
                    }
                }
            }
        }
        f
    }

    /// Feature-wise mean and std over all samples and ticks (std floored so a
    /// feature that never varies, such as an empty person slot, maps to 0).
    pub(crate) fn norm_of(data: &[f32], dim: usize) -> Norm {
        let rows = (data.len() / dim).max(1) as f64;
        let mut mean = vec![0f64; dim];
        let mut sq = vec![0f64; dim];
        for r in data.chunks_exact(dim) {
            for j in 0..dim {
                mean[j] += r[j] as f64;
                sq[j] += (r[j] as f64) * (r[j] as f64);
            }
        }
        let mut n = Norm {
            mean: vec![0.0; dim],
            std: vec![1.0; dim],
        };
        for j in 0..dim {
            let m = mean[j] / rows;
            let var = (sq[j] / rows - m * m).max(0.0);
            n.mean[j] = m as f32;
            n.std[j] = if var.sqrt() < 1e-6 {
                1.0
            } else {
                (var.sqrt() as f32).max(1e-3)
            };
        }
        n
    }

    /// Normalisation of Y (observed and future poses together) and of each modality.
    pub fn norms(&self) -> (Norm, Vec<Norm>) {
        let mut all_y = self.y.clone();
        all_y.extend_from_slice(&self.target);
        let ny = Features::norm_of(&all_y, 7);
        let nm = self
            .mods
            .iter()
            .zip(&self.dims)
            .map(|(d, &dim)| Features::norm_of(d, dim))
            .collect();
        (ny, nm)
    }

    /// Rows `idx` of one array, normalised: `[idx.len()][rows_per][dim]` flat.
    pub(crate) fn gather(
        data: &[f32],
        rows_per: usize,
        dim: usize,
        idx: &[usize],
        norm: &Norm,
    ) -> Vec<f32> {
        let per = rows_per * dim;
        let mut out = Vec::with_capacity(idx.len() * per);
        for &i in idx {
            for (j, v) in data[i * per..(i + 1) * per].iter().enumerate() {
                let k = j % dim;
                out.push((v - norm.mean[k]) / norm.std[k]);
            }
        }
        out
    }
}
