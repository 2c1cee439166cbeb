//! A linear layer packed once for the kernels (rows padded to `K_ALIGN`),
//! in f32 or int8 (per-output-channel weights, per-token activations).

use super::kernels::{K_ALIGN, Kernels, pad_k};
use crate::model::Tensor;

pub enum Packed {
    F32(Box<[f32]>),
    I8 { w: Box<[i8]>, scales: Box<[f32]> },
}

pub struct Linear {
    pub rows: usize,
    pub cols: usize,
    pub k_pad: usize,
    pub w: Packed,
    pub bias: Box<[f32]>,
}

/// Reusable buffers for `Linear::forward`, sized for the largest layer.
pub struct Scratch {
    xf: Box<[f32]>,
    xq: Box<[i8]>,
    xs: Box<[f32]>,
    acc: Box<[i32]>,
}

impl Scratch {
    pub fn new(max_tokens: usize, max_cols: usize, max_rows: usize) -> Self {
        let kp = pad_k(max_cols);
        Scratch {
            xf: vec![0.0; max_tokens * kp].into_boxed_slice(),
            xq: vec![0; max_tokens * kp].into_boxed_slice(),
            xs: vec![0.0; max_tokens].into_boxed_slice(),
            acc: vec![0; max_tokens * max_rows].into_boxed_slice(),
        }
    }
}

impl Linear {
    /// Packs `[rows][cols]` weights (f32 or int8) and a bias; `int8` quantises f32 weights.
    pub fn pack(w: &Tensor, b: &[f32], int8: bool) -> Linear {
        let (rows, cols) = match w {
            Tensor::F32 { shape, .. } => (shape[0] as usize, shape[1] as usize),
            Tensor::I8 { rows, cols, .. } => (*rows as usize, *cols as usize),
        };
        let k_pad = pad_k(cols);
        let packed = match (w, int8) {
            (Tensor::F32 { data, .. }, false) => {
                let mut p = vec![0f32; rows * k_pad];
                for r in 0..rows {
                    p[r * k_pad..r * k_pad + cols].copy_from_slice(&data[r * cols..(r + 1) * cols]);
                }
                Packed::F32(p.into_boxed_slice())
            }
            (Tensor::I8 { data, scales, .. }, true) => {
                let mut p = vec![0i8; rows * k_pad];
                for r in 0..rows {
                    p[r * k_pad..r * k_pad + cols].copy_from_slice(&data[r * cols..(r + 1) * cols]);
                }
                Packed::I8 {
                    w: p.into_boxed_slice(),
                    scales: scales.clone().into_boxed_slice(),
                }
            }
            (Tensor::F32 { data, .. }, true) => {
                let (q, scales) = crate::model::quantize_rows(data, rows, cols);
                let mut p = vec![0i8; rows * k_pad];
                for r in 0..rows {
                    p[r * k_pad..r * k_pad + cols].copy_from_slice(&q[r * cols..(r + 1) * cols]);
                }
                Packed::I8 {
                    w: p.into_boxed_slice(),
                    scales: scales.into_boxed_slice(),
                }
            }
            (Tensor::I8 { data, scales, .. }, false) => {
                let mut p = vec![0f32; rows * k_pad];
                for r in 0..rows {
                    for c in 0..cols {
                        p[r * k_pad + c] = data[r * cols + c] as f32 * scales[r];
                    }
                }
                Packed::F32(p.into_boxed_slice())
            }
        };
        Linear {
            rows,
            cols,
            k_pad,
            w: packed,
            bias: b.to_vec().into_boxed_slice(),
        }
    }

    pub fn weight_bytes(&self) -> usize {
        match &self.w {
            Packed::F32(w) => w.len() * 4,
            Packed::I8 { w, scales } => w.len() + scales.len() * 4,
        }
    }

    /// `out[t][o] = Σ_c W[o][c] · x[t][c] + b[o]` for `tokens` rows of `x`
    /// (`x` is `[tokens][cols]`, `out` is `[tokens][rows]`, both dense).
    pub fn forward(&self, k: &Kernels, x: &[f32], tokens: usize, out: &mut [f32], s: &mut Scratch) {
        let (cols, kp, rows) = (self.cols, self.k_pad, self.rows);
        match &self.w {
            Packed::F32(w) => {
                for t in 0..tokens {
                    let dst = &mut s.xf[t * kp..(t + 1) * kp];
                    dst[..cols].copy_from_slice(&x[t * cols..(t + 1) * cols]);
                    dst[cols..].fill(0.0);
                }
                (k.gemm_f32)(
                    w,
                    rows,
                    kp,
                    &s.xf[..tokens * kp],
                    tokens,
                    &mut out[..tokens * rows],
                );
                for t in 0..tokens {
                    for (o, b) in out[t * rows..(t + 1) * rows]
                        .iter_mut()
                        .zip(self.bias.iter())
                    {
                        *o += b;
                    }
                }
            }
            Packed::I8 { w, scales } => {
                for t in 0..tokens {
                    let src = &x[t * cols..(t + 1) * cols];
                    let amax = src.iter().fold(0f32, |a, v| a.max(v.abs()));
                    let sc = if amax > 0.0 { amax / 127.0 } else { 1.0 };
                    s.xs[t] = sc;
                    let inv = 1.0 / sc;
                    let dst = &mut s.xq[t * kp..(t + 1) * kp];
                    for (d, v) in dst[..cols].iter_mut().zip(src) {
                        *d = (v * inv).round().clamp(-127.0, 127.0) as i8;
                    }
                    dst[cols..].fill(0);
                }
                (k.gemm_i8)(
                    w,
                    rows,
                    kp,
                    &s.xq[..tokens * kp],
                    tokens,
                    &mut s.acc[..tokens * rows],
                );
                for t in 0..tokens {
                    let xs = s.xs[t];
                    let acc = &s.acc[t * rows..(t + 1) * rows];
                    let dst = &mut out[t * rows..(t + 1) * rows];
                    for o in 0..rows {
                        dst[o] = acc[o] as f32 * (scales[o] * xs) + self.bias[o];
                    }
                }
            }
        }
        debug_assert_eq!(kp % K_ALIGN, 0);
    }
}
