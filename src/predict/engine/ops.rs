//! The engine's building blocks on flat f32 buffers: residual add, layer
//! norm, multi-head attention and the feed-forward block, each writing into
//! scratch the engine allocated at load, so a forward pass allocates nothing.

use super::*;

pub(super) fn add(x: &mut [f32], y: &[f32]) {
    for (a, b) in x.iter_mut().zip(y) {
        *a += b;
    }
}

pub(super) fn layer_norm(x: &[f32], d: usize, ln: &Ln, out: &mut [f32]) {
    for (xi, oi) in x.chunks_exact(d).zip(out.chunks_exact_mut(d)) {
        let mean = xi.iter().sum::<f32>() / d as f32;
        let var = xi.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / d as f32;
        let inv = 1.0 / (var + LN_EPS).sqrt();
        for j in 0..d {
            oi[j] = (xi[j] - mean) * inv * ln.g[j] + ln.b[j];
        }
    }
}

pub(super) struct Bufs<'a> {
    pub(super) q: &'a mut [f32],
    pub(super) k: &'a mut [f32],
    pub(super) v: &'a mut [f32],
    pub(super) att: &'a mut [f32],
    pub(super) proj: &'a mut [f32],
    pub(super) scores: &'a mut PerPart<Box<[f32]>>,
    pub(super) s: &'a mut Scratch,
}

pub(super) enum AttnKv<'a> {
    /// Project keys and values from `src` (`n` tokens).
    Compute { src: &'a [f32], n: usize },
    /// Keys and values already projected (`n` tokens).
    Cached {
        k: &'a [f32],
        v: &'a [f32],
        n: usize,
    },
}

/// Multi-head attention of `tq` query tokens; the result (after W_o) lands in
/// `b.proj`. Split engines share the heads between the cores.
#[allow(clippy::too_many_arguments)]
pub(super) fn attention(
    ex: &Exec,
    a: &Attn,
    xq: &[f32],
    tq: usize,
    kv: AttnKv<'_>,
    heads: usize,
    d: usize,
    b: Bufs<'_>,
) {
    a.q.forward(ex, xq, tq, b.q, b.s);
    let (keys, vals, n): (&[f32], &[f32], usize) = match kv {
        AttnKv::Compute { src, n } => {
            a.k.forward(ex, src, n, b.k, b.s);
            a.v.forward(ex, src, n, b.v, b.s);
            (&b.k[..n * d], &b.v[..n * d], n)
        }
        AttnKv::Cached { k, v, n } => (k, v, n),
    };
    let dh = d / heads;
    let scale = 1.0 / (dh as f32).sqrt();
    let q = &b.q[..tq * d];
    let att = SplitOut::new(&mut b.att[..tq * d], tq, d);
    let chunks = if tq * n * d >= ATTN_SPLIT_MIN {
        heads
    } else {
        1
    };
    ex.run(chunks, b.scores, |c, chunks, scores| {
        let (h0, h1) = range(heads, chunks, c, 1);
        for t in 0..tq {
            // SAFETY: the chunks' head ranges (columns) are disjoint.
            let out = unsafe { att.cols(t, h0 * dh, h1 * dh) };
            for h in h0..h1 {
                let qh = &q[t * d + h * dh..t * d + (h + 1) * dh];
                let mut max = f32::NEG_INFINITY;
                for j in 0..n {
                    let kh = &keys[j * d + h * dh..j * d + (h + 1) * dh];
                    let s = qh.iter().zip(kh).map(|(x, y)| x * y).sum::<f32>() * scale;
                    scores[j] = s;
                    max = max.max(s);
                }
                let mut sum = 0.0;
                for s in &mut scores[..n] {
                    *s = (*s - max).exp();
                    sum += *s;
                }
                let inv = 1.0 / sum;
                let oh = &mut out[(h - h0) * dh..(h - h0 + 1) * dh];
                oh.fill(0.0);
                for j in 0..n {
                    let w = scores[j] * inv;
                    let vh = &vals[j * d + h * dh..j * d + (h + 1) * dh];
                    for (o, v) in oh.iter_mut().zip(vh) {
                        *o += w * v;
                    }
                }
            }
        }
    });
    a.o.forward(ex, &b.att[..tq * d], tq, b.proj, b.s);
}

/// ReLU feed-forward of `t` tokens: `ff2(relu(ff1(x)))` into `out`.
#[allow(clippy::too_many_arguments)]
pub(super) fn feed_forward(
    k: &Exec,
    ff1: &Linear,
    ff2: &Linear,
    x: &[f32],
    t: usize,
    hidden: &mut [f32],
    out: &mut [f32],
    s: &mut Scratch,
) {
    ff1.forward(k, x, t, hidden, s);
    hidden[..t * ff1.rows]
        .iter_mut()
        .for_each(|v| *v = v.max(0.0));
    ff2.forward(k, &hidden[..t * ff1.rows], t, out, s);
}

// The window never produces more observed ticks than this; keep the engine in step.
const _: () = assert!(MAX_OBS >= 3);
