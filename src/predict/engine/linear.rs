//! A linear layer packed once for the kernels (rows padded to `K_ALIGN`,
//! the matrix on 64-byte cache lines), in f32 or int8 (per-output-channel
//! weights, per-token activations). On two cores a matrix is cut into
//! chunks of contiguous rows, so whichever core takes a chunk streams it
//! front to back.

use super::kernels::{K_ALIGN, pad_k};
use super::split::{Exec, PerPart, SplitOut, range};
use crate::model::Tensor;

/// A matrix is split between the cores only from this size on: below it the
/// hand-over (about a microsecond) costs more than half the rows save.
pub(crate) const SPLIT_MIN_BYTES: usize = 96 * 1024;
/// Bytes of weights per chunk of a split matrix (at most 8 chunks): enough
/// that claiming one is cheap, few enough that a stalled worker holds little.
const CHUNK_BYTES: usize = 64 * 1024;
/// Chunks cut at multiples of 16 rows: their outputs never share a cache line.
const GRAIN: usize = 16;

const ROUND: f32 = 12_582_912.0;

/// Element types a zeroed allocation is a valid value of.
pub(crate) trait Zeroable: Copy {}
impl Zeroable for f32 {}
impl Zeroable for i8 {}
impl Zeroable for i32 {}

#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Line([u8; 64]);

/// A zero-initialised buffer starting on a cache line (a `Box<[T]>` only
/// guarantees `T`'s alignment, and a 64-byte load across two lines costs two).
pub(crate) struct Aligned<T> {
    lines: Box<[Line]>,
    len: usize,
    _t: std::marker::PhantomData<T>,
}

impl<T: Zeroable> Aligned<T> {
    pub(crate) fn zeroed(len: usize) -> Self {
        let bytes = len * std::mem::size_of::<T>();
        Aligned {
            lines: vec![Line([0; 64]); bytes.div_ceil(64)].into_boxed_slice(),
            len,
            _t: std::marker::PhantomData,
        }
    }
}

impl<T: Zeroable> std::ops::Deref for Aligned<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        // SAFETY: the lines hold at least `len` T's, aligned (64 ≥ align of T),
        // initialised (zero is a valid T, `Zeroable`).
        unsafe { std::slice::from_raw_parts(self.lines.as_ptr() as *const T, self.len) }
    }
}

impl<T: Zeroable> std::ops::DerefMut for Aligned<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        // SAFETY: as above, and `&mut self` is exclusive.
        unsafe { std::slice::from_raw_parts_mut(self.lines.as_mut_ptr() as *mut T, self.len) }
    }
}

pub(crate) enum Packed {
    F32(Aligned<f32>),
    I8 { w: Aligned<i8>, scales: Box<[f32]> },
}

pub(crate) struct Linear {
    pub rows: usize,
    pub cols: usize,
    pub(crate) k_pad: usize,
    pub w: Packed,
    pub bias: Box<[f32]>,
}

/// Reusable buffers for `Linear::forward`, sized for the largest layer.
pub(crate) struct Scratch {
    xf: Aligned<f32>,
    xq: Aligned<i8>,
    xs: Box<[f32]>,
    /// Each part's kernel output for its rows, `[tokens][its rows]`.
    acc: PerPart<Acc>,
}

pub(crate) struct Acc {
    i: Box<[i32]>,
    f: Box<[f32]>,
}

impl Scratch {
    pub(crate) fn new(max_tokens: usize, max_cols: usize, max_rows: usize) -> Self {
        let kp = pad_k(max_cols);
        let acc = || Acc {
            i: vec![0; max_tokens * max_rows].into_boxed_slice(),
            f: vec![0.0; max_tokens * max_rows].into_boxed_slice(),
        };
        Scratch {
            xf: Aligned::zeroed(max_tokens * kp),
            xq: Aligned::zeroed(max_tokens * kp),
            xs: vec![0.0; max_tokens].into_boxed_slice(),
            acc: PerPart::new(acc(), acc()),
        }
    }
}

impl Linear {
    /// Packs `[rows][cols]` weights (f32 or int8) and a bias; `int8` quantises f32 weights.
    pub(crate) fn pack(w: &Tensor, b: &[f32], int8: bool) -> Linear {
        let (rows, cols) = match w {
            Tensor::F32 { shape, .. } => (shape[0] as usize, shape[1] as usize),
            Tensor::I8 { rows, cols, .. } => (*rows as usize, *cols as usize),
        };
        let k_pad = pad_k(cols);
        let packed = match (w, int8) {
            (Tensor::F32 { data, .. }, false) => {
                let mut p = Aligned::zeroed(rows * k_pad);
                for r in 0..rows {
                    p[r * k_pad..r * k_pad + cols].copy_from_slice(&data[r * cols..(r + 1) * cols]);
                }
                Packed::F32(p)
            }
            (Tensor::I8 { data, scales, .. }, true) => {
                let mut p = Aligned::zeroed(rows * k_pad);
                for r in 0..rows {
                    p[r * k_pad..r * k_pad + cols].copy_from_slice(&data[r * cols..(r + 1) * cols]);
                }
                Packed::I8 {
                    w: p,
                    scales: scales.clone().into_boxed_slice(),
                }
            }
            (Tensor::F32 { data, .. }, true) => {
                let (q, scales) = crate::model::quantize_rows(data, rows, cols);
                let mut p = Aligned::zeroed(rows * k_pad);
                for r in 0..rows {
                    p[r * k_pad..r * k_pad + cols].copy_from_slice(&q[r * cols..(r + 1) * cols]);
                }
                Packed::I8 {
                    w: p,
                    scales: scales.into_boxed_slice(),
                }
            }
            (Tensor::I8 { data, scales, .. }, false) => {
                let mut p = Aligned::zeroed(rows * k_pad);
                for r in 0..rows {
                    for c in 0..cols {
                        p[r * k_pad + c] = data[r * cols + c] as f32 * scales[r];
                    }
                }
                Packed::F32(p)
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

    pub(crate) fn weight_bytes(&self) -> usize {
        match &self.w {
            Packed::F32(w) => w.len() * 4,
            Packed::I8 { w, scales } => w.len() + scales.len() * 4,
        }
    }

    /// Into how many row chunks a split engine cuts this matrix (1: not split).
    pub(crate) fn chunks(&self) -> usize {
        let bytes = self.weight_bytes();
        if bytes < SPLIT_MIN_BYTES || self.rows < 2 * GRAIN {
            return 1;
        }
        (bytes / CHUNK_BYTES).clamp(2, 8).min(self.rows / GRAIN)
    }

    /// `out[t][o] = Σ_c W[o][c] · x[t][c] + b[o]` for `tokens` rows of `x`
    /// (`x` is `[tokens][cols]`, `out` is `[tokens][rows]`, both dense).
    /// Activations are prepared once here; each chunk then runs the kernel
    /// over its rows and writes its columns of `out`.
    pub(crate) fn forward(
        &self,
        ex: &Exec,
        x: &[f32],
        tokens: usize,
        out: &mut [f32],
        s: &mut Scratch,
    ) {
        let (cols, kp, rows) = (self.cols, self.k_pad, self.rows);
        let k = ex.kernels;
        let Scratch { xf, xq, xs, acc } = s;
        let out = SplitOut::new(&mut out[..tokens * rows], tokens, rows);
        match &self.w {
            Packed::F32(w) => {
                for t in 0..tokens {
                    let dst = &mut xf[t * kp..(t + 1) * kp];
                    dst[..cols].copy_from_slice(&x[t * cols..(t + 1) * cols]);
                    dst[cols..].fill(0.0);
                }
                let xf = &xf[..tokens * kp];
                ex.run(self.chunks(), acc, |c, chunks, a| {
                    let (r0, r1) = range(rows, chunks, c, GRAIN);
                    let n = r1 - r0;
                    (k.gemm_f32)(
                        &w[r0 * kp..r1 * kp],
                        n,
                        kp,
                        xf,
                        tokens,
                        &mut a.f[..tokens * n],
                    );
                    for t in 0..tokens {
                        // SAFETY: the chunks' row ranges are disjoint.
                        let dst = unsafe { out.cols(t, r0, r1) };
                        for ((d, v), b) in dst.iter_mut().zip(&a.f[t * n..]).zip(&self.bias[r0..r1])
                        {
                            *d = v + b;
                        }
                    }
                });
            }
            Packed::I8 { w, scales } => {
                for t in 0..tokens {
                    let src = &x[t * cols..(t + 1) * cols];
                    let amax = src.iter().fold(0f32, |a, v| a.max(v.abs()));
                    let sc = if amax > 0.0 { amax / 127.0 } else { 1.0 };
                    xs[t] = sc;
                    let inv = 1.0 / sc;
                    let dst = &mut xq[t * kp..(t + 1) * kp];
                    for (d, v) in dst[..cols].iter_mut().zip(src) {
                        // Adding 1.5 · 2^23 rounds to an integer (ties to even)
                        // in plain f32 arithmetic: no libm call per element,
                        // and the loop vectorises.
                        let r = ((v * inv).clamp(-127.0, 127.0) + ROUND) - ROUND;
                        *d = r as i8;
                    }
                    dst[cols..].fill(0);
                }
                let (xq, xs) = (&xq[..tokens * kp], &xs[..tokens]);
                ex.run(self.chunks(), acc, |c, chunks, a| {
                    let (r0, r1) = range(rows, chunks, c, GRAIN);
                    let n = r1 - r0;
                    (k.gemm_i8)(
                        &w[r0 * kp..r1 * kp],
                        n,
                        kp,
                        xq,
                        tokens,
                        &mut a.i[..tokens * n],
                    );
                    for (t, &sx) in xs.iter().enumerate() {
                        // SAFETY: the chunks' row ranges are disjoint.
                        let dst = unsafe { out.cols(t, r0, r1) };
                        let src = &a.i[t * n..(t + 1) * n];
                        for (o, d) in dst.iter_mut().enumerate() {
                            *d = src[o] as f32 * (scales[r0 + o] * sx) + self.bias[r0 + o];
                        }
                    }
                });
            }
        }
        debug_assert_eq!(kp % K_ALIGN, 0);
    }
}
