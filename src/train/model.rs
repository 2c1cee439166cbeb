//! The CXA-Transformer in burn, parameter for parameter the architecture of
//! `model::arch` (same tensors, same names on export), so the engine runs
//! exactly what was trained. Decoding is greedy and autoregressive in training
//! as in inference (the paper found greedy training better): each step feeds
//! the previous step's raw output back, and gradients flow through it.

use burn::module::{Module, Param};
use burn::nn::{Dropout, DropoutConfig, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::activation::{relu, softmax};
use burn::tensor::backend::Backend;
use burn::tensor::{Tensor, TensorData};

use crate::model::arch::sinusoid;
use crate::model::{Fusion, ModelSpec, Output, PosEncoding};

#[derive(Module, Debug)]
pub struct Attn<B: Backend> {
    pub q: Linear<B>,
    pub k: Linear<B>,
    pub v: Linear<B>,
    pub o: Linear<B>,
}

#[derive(Module, Debug)]
pub struct EncLayer<B: Backend> {
    pub ln1: LayerNorm<B>,
    pub attn: Attn<B>,
    pub ln2: LayerNorm<B>,
    pub ff1: Linear<B>,
    pub ff2: Linear<B>,
}

#[derive(Module, Debug)]
pub struct Stream<B: Backend> {
    pub embed: Linear<B>,
    pub pos: Option<Param<Tensor<B, 2>>>,
    pub layers: Vec<EncLayer<B>>,
    pub ln: LayerNorm<B>,
}

#[derive(Module, Debug)]
pub struct FuseBlock<B: Backend> {
    pub ln: LayerNorm<B>,
    pub attn: Attn<B>,
}

#[derive(Module, Debug)]
pub struct DecLayer<B: Backend> {
    pub ln1: LayerNorm<B>,
    pub self_attn: Attn<B>,
    pub ln2: LayerNorm<B>,
    pub cross: Attn<B>,
    pub ln3: LayerNorm<B>,
    pub ff1: Linear<B>,
    pub ff2: Linear<B>,
}

#[derive(Module, Debug)]
pub struct Cxa<B: Backend> {
    /// Y first, then the modalities in fusion order.
    pub streams: Vec<Stream<B>>,
    pub fuse: Vec<FuseBlock<B>>,
    pub(crate) fuse_lin: Option<Linear<B>>,
    pub(crate) dec_embed: Linear<B>,
    pub(crate) dec_pos: Option<Param<Tensor<B, 2>>>,
    pub dec: Vec<DecLayer<B>>,
    pub(crate) dec_ln: LayerNorm<B>,
    pub head: Linear<B>,
    pub d: usize,
    pub heads: usize,
    pub t_pred: usize,
    /// 0 CXA, 1 average pooling, 2 max pooling, 3 linear + ReLU.
    pub fusion: usize,
    /// `Output::CvResidual`.
    pub residual: bool,
    /// Active only on an autodiff backend (training); no parameters, so the
    /// export is unchanged.
    pub drop: Dropout,
}

fn lin<B: Backend>(i: usize, o: usize, dev: &burn::tensor::Device<B>) -> Linear<B> {
    LinearConfig::new(i, o).init(dev)
}

fn ln<B: Backend>(d: usize, dev: &burn::tensor::Device<B>) -> LayerNorm<B> {
    LayerNormConfig::new(d).with_epsilon(1e-5).init(dev)
}

fn attn<B: Backend>(d: usize, dev: &burn::tensor::Device<B>) -> Attn<B> {
    Attn {
        q: lin(d, d, dev),
        k: lin(d, d, dev),
        v: lin(d, d, dev),
        o: lin(d, d, dev),
    }
}

fn learned_pos<B: Backend>(
    n: usize,
    d: usize,
    dev: &burn::tensor::Device<B>,
) -> Param<Tensor<B, 2>> {
    Param::from_tensor(Tensor::random(
        [n, d],
        burn::tensor::Distribution::Normal(0.0, 0.02),
        dev,
    ))
}

pub(crate) fn fusion_code(f: Fusion) -> usize {
    match f {
        Fusion::Cxa => 0,
        Fusion::AvgPool => 1,
        Fusion::MaxPool => 2,
        Fusion::Linear => 3,
    }
}

impl<B: Backend> Cxa<B> {
    pub fn new(spec: &ModelSpec, dev: &burn::tensor::Device<B>) -> Self {
        let (d, ff) = (spec.d_model as usize, spec.ff as usize);
        let learned = spec.pos == PosEncoding::Learned;
        let mut dims = vec![7usize];
        dims.extend(
            spec.modalities
                .iter()
                .map(|m| m.dim(spec.code_dim as usize)),
        );
        let streams = dims
            .iter()
            .map(|&dim| Stream {
                embed: lin(dim, d, dev),
                pos: learned.then(|| learned_pos(spec.t_obs as usize, d, dev)),
                layers: (0..spec.enc_layers)
                    .map(|_| EncLayer {
                        ln1: ln(d, dev),
                        attn: attn(d, dev),
                        ln2: ln(d, dev),
                        ff1: lin(d, ff, dev),
                        ff2: lin(ff, d, dev),
                    })
                    .collect(),
                ln: ln(d, dev),
            })
            .collect();
        let fuse = if spec.fusion == Fusion::Cxa {
            spec.modalities
                .iter()
                .map(|_| FuseBlock {
                    ln: ln(d, dev),
                    attn: attn(d, dev),
                })
                .collect()
        } else {
            Vec::new()
        };
        let fuse_lin =
            (spec.fusion == Fusion::Linear).then(|| lin(d * (1 + spec.modalities.len()), d, dev));
        Cxa {
            streams,
            fuse,
            fuse_lin,
            dec_embed: lin(7, d, dev),
            dec_pos: learned.then(|| learned_pos(spec.t_pred as usize, d, dev)),
            dec: (0..spec.dec_layers)
                .map(|_| DecLayer {
                    ln1: ln(d, dev),
                    self_attn: attn(d, dev),
                    ln2: ln(d, dev),
                    cross: attn(d, dev),
                    ln3: ln(d, dev),
                    ff1: lin(d, ff, dev),
                    ff2: lin(ff, d, dev),
                })
                .collect(),
            dec_ln: ln(d, dev),
            head: if spec.output == Output::CvResidual {
                // Zero head: the untrained model is constant velocity.
                let mut h = lin(d, 7, dev);
                h.weight = Param::from_tensor(Tensor::zeros([d, 7], dev));
                h.bias = Some(Param::from_tensor(Tensor::zeros([7], dev)));
                h
            } else {
                lin(d, 7, dev)
            },
            d,
            heads: spec.heads as usize,
            t_pred: spec.t_pred as usize,
            fusion: fusion_code(spec.fusion),
            residual: spec.output == Output::CvResidual,
            drop: DropoutConfig::new(0.0).init(),
        }
    }

    pub fn with_dropout(mut self, p: f64) -> Self {
        self.drop = DropoutConfig::new(p).init();
        self
    }

    fn positions(
        &self,
        learned: &Option<Param<Tensor<B, 2>>>,
        n: usize,
        dev: &burn::tensor::Device<B>,
    ) -> Tensor<B, 3> {
        let d = self.d;
        let p = match learned {
            Some(p) => p.val().slice([0..n, 0..d]),
            None => {
                let v: Vec<f32> = (0..n * d).map(|i| sinusoid(i / d, i % d, d)).collect();
                Tensor::from_data(TensorData::new(v, [n, d]), dev)
            }
        };
        p.reshape([1, n, d])
    }

    /// `x` split into heads: `[b, t, d]` to `[b, heads, t, d / heads]`.
    fn heads(&self, x: Tensor<B, 3>) -> Tensor<B, 4> {
        let [b, t, _] = x.dims();
        x.reshape([b, t, self.heads, self.d / self.heads])
            .swap_dims(1, 2)
    }

    /// Scaled dot-product attention of per-head `q` `[b, h, tq, dh]` over
    /// `k`, `v` `[b, h, tk, dh]` (plus an additive mask `[tq, tk]`), heads
    /// merged back: `[b, tq, d]`. By broadcast products and sums rather than
    /// batched matrix products: with a few tokens these are `b·h` products
    /// of a few rows each, which cost the ndarray backend more than the
    /// arithmetic (issue 16; docs/trainer-speed.md).
    fn attend(
        &self,
        q: Tensor<B, 4>,
        k: Tensor<B, 4>,
        v: Tensor<B, 4>,
        mask: Option<Tensor<B, 2>>,
    ) -> Tensor<B, 3> {
        let [b, h, tq, dh] = q.dims();
        let tk = k.dims()[2];
        // [b, h, tq, 1, dh] · [b, h, 1, tk, dh], summed over dh: [b, h, tq, tk].
        let mut s = (q.reshape([b, h, tq, 1, dh]) * k.reshape([b, h, 1, tk, dh]))
            .sum_dim(4)
            .reshape([b, h, tq, tk])
            / (dh as f32).sqrt();
        if let Some(m) = mask {
            s = s + m.reshape([1, 1, tq, tk]);
        }
        let p = softmax(s, 3).reshape([b, h, tq, tk, 1]);
        (p * v.reshape([b, h, 1, tk, dh]))
            .sum_dim(3)
            .reshape([b, h, tq, dh])
            .swap_dims(1, 2)
            .reshape([b, tq, self.d])
    }

    fn mha(&self, a: &Attn<B>, xq: Tensor<B, 3>, xkv: Tensor<B, 3>, causal: bool) -> Tensor<B, 3> {
        let [_, tq, _] = xq.dims();
        let tk = xkv.dims()[1];
        let q = self.heads(lin3(&a.q, xq));
        let k = self.heads(lin3(&a.k, xkv.clone()));
        let v = self.heads(lin3(&a.v, xkv));
        let mask = causal.then(|| {
            let mask: Vec<f32> = (0..tq * tk)
                .map(|i| if i % tk > i / tk { -1e9 } else { 0.0 })
                .collect();
            Tensor::<B, 2>::from_data(TensorData::new(mask, [tq, tk]), &q.device())
        });
        lin3(&a.o, self.attend(q, k, v, mask))
    }

    fn ff(l1: &Linear<B>, l2: &Linear<B>, x: Tensor<B, 3>) -> Tensor<B, 3> {
        lin3(l2, relu(lin3(l1, x)))
    }

    /// The encoder streams and their fusion: the decoder's memory `[batch, t_obs, d]`.
    fn encode(&self, inputs: &[Tensor<B, 3>]) -> Tensor<B, 3> {
        let dev = inputs[0].device();
        let t_obs = inputs[0].dims()[1];
        let mut enc = Vec::with_capacity(self.streams.len());
        for (s, x) in self.streams.iter().zip(inputs) {
            let mut e = self
                .drop
                .forward(lin3(&s.embed, x.clone()) + self.positions(&s.pos, t_obs, &dev));
            for l in &s.layers {
                let h = l.ln1.forward(e.clone());
                e = e + self.drop.forward(self.mha(&l.attn, h.clone(), h, false));
                e = e.clone()
                    + self
                        .drop
                        .forward(Self::ff(&l.ff1, &l.ff2, l.ln2.forward(e)));
            }
            enc.push(s.ln.forward(e));
        }
        match self.fusion {
            0 => {
                let mut f = enc[0].clone();
                for (blk, e) in self.fuse.iter().zip(&enc[1..]) {
                    let q = blk.ln.forward(f.clone());
                    f = f + self.drop.forward(self.mha(&blk.attn, q, e.clone(), false));
                }
                f
            }
            1 => Tensor::stack::<4>(enc, 0).mean_dim(0).squeeze_dim::<3>(0),
            2 => Tensor::stack::<4>(enc, 0).max_dim(0).squeeze_dim::<3>(0),
            _ => relu(lin3(
                self.fuse_lin.as_ref().expect("linear fusion layer"),
                Tensor::cat(enc, 2),
            )),
        }
    }

    /// What both decodes start from: the encoded memory, the first decoder
    /// token (the last observed pose) and, with the CV residual, the last
    /// observed step in the walking plane (x, z) that each output adds.
    #[allow(clippy::type_complexity)]
    fn decode_start(
        &self,
        inputs: &[Tensor<B, 3>],
    ) -> (Tensor<B, 3>, Tensor<B, 3>, Option<Tensor<B, 3>>) {
        let dev = inputs[0].device();
        let [b, t_obs, _] = inputs[0].dims();
        let fused = self.encode(inputs);
        let y = &inputs[0];
        let token = y.clone().slice([0..b, t_obs - 1..t_obs, 0..7]);
        let step_cv = self.residual.then(|| {
            let keep = Tensor::<B, 1>::from_data(
                TensorData::new(vec![1f32, 0., 1., 0., 0., 0., 0.], [7]),
                &dev,
            )
            .reshape([1, 1, 7]);
            (token.clone() - y.clone().slice([0..b, t_obs - 2..t_obs - 1, 0..7])) * keep
        });
        (fused, token, step_cv)
    }

    /// [`Cxa::forward`] with a key/value cache: each step feeds only the new
    /// token through the decoder, attending to the cached keys and values of
    /// the earlier ones, and the cross-attention's keys and values of the
    /// memory are computed once. Causal attention makes it the same function
    /// (tests/train_backend.rs) at a quarter of the decoder's work, but the
    /// trainer does not use it: on burn 0.21's ndarray autodiff its gradients
    /// are wrong (the output head's gradient was a quarter of the finite
    /// difference; LibTorch's was right), so training keeps the uncached
    /// decode on every backend (docs/trainer-speed.md).
    pub fn forward_cached(&self, inputs: &[Tensor<B, 3>]) -> Tensor<B, 3> {
        let dev = inputs[0].device();
        let (fused, mut token, step_cv) = self.decode_start(inputs);
        let pos = self.positions(&self.dec_pos, self.t_pred, &dev);
        let cross: Vec<(Tensor<B, 4>, Tensor<B, 4>)> = self
            .dec
            .iter()
            .map(|l| {
                (
                    self.heads(lin3(&l.cross.k, fused.clone())),
                    self.heads(lin3(&l.cross.v, fused.clone())),
                )
            })
            .collect();
        let mut cache: Vec<Option<(Tensor<B, 4>, Tensor<B, 4>)>> = vec![None; self.dec.len()];
        let mut outs = Vec::with_capacity(self.t_pred);
        for step in 0..self.t_pred {
            let mut x = self.drop.forward(
                lin3(&self.dec_embed, token.clone())
                    + pos.clone().slice([0..1, step..step + 1, 0..self.d]),
            );
            for (i, l) in self.dec.iter().enumerate() {
                let h = l.ln1.forward(x.clone());
                let q = self.heads(lin3(&l.self_attn.q, h.clone()));
                let (k, v) = (
                    self.heads(lin3(&l.self_attn.k, h.clone())),
                    self.heads(lin3(&l.self_attn.v, h)),
                );
                let (k, v) = match cache[i].take() {
                    Some((kc, vc)) => (Tensor::cat(vec![kc, k], 2), Tensor::cat(vec![vc, v], 2)),
                    None => (k, v),
                };
                cache[i] = Some((k.clone(), v.clone()));
                x = x + self
                    .drop
                    .forward(lin3(&l.self_attn.o, self.attend(q, k, v, None)));
                let h = l.ln2.forward(x.clone());
                let q = self.heads(lin3(&l.cross.q, h));
                let (mk, mv) = &cross[i];
                x = x + self.drop.forward(lin3(
                    &l.cross.o,
                    self.attend(q, mk.clone(), mv.clone(), None),
                ));
                x = x.clone()
                    + self
                        .drop
                        .forward(Self::ff(&l.ff1, &l.ff2, l.ln3.forward(x)));
            }
            let mut o = lin3(&self.head, self.dec_ln.forward(x));
            if let Some(cv) = &step_cv {
                o = o + token.clone() + cv.clone();
            }
            token = o.clone();
            outs.push(o);
        }
        Tensor::cat(outs, 1)
    }

    /// `inputs[0]` is Y `[batch, t_obs, 7]`, then each modality `[batch, t_obs, dim]`,
    /// all normalised. Returns the normalised predicted poses `[batch, t_pred, 7]`.
    /// Every decode step runs all the tokens so far through the decoder.
    pub fn forward(&self, inputs: &[Tensor<B, 3>]) -> Tensor<B, 3> {
        let dev = inputs[0].device();
        let b = inputs[0].dims()[0];
        let (fused, mut tokens, step_cv) = self.decode_start(inputs);
        let mut outs = Vec::with_capacity(self.t_pred);
        for step in 0..self.t_pred {
            let n = step + 1;
            let mut x = self.drop.forward(
                lin3(&self.dec_embed, tokens.clone()) + self.positions(&self.dec_pos, n, &dev),
            );
            for l in &self.dec {
                let h = l.ln1.forward(x.clone());
                x = x + self
                    .drop
                    .forward(self.mha(&l.self_attn, h.clone(), h, true));
                let h = l.ln2.forward(x.clone());
                x = x + self
                    .drop
                    .forward(self.mha(&l.cross, h, fused.clone(), false));
                x = x.clone()
                    + self
                        .drop
                        .forward(Self::ff(&l.ff1, &l.ff2, l.ln3.forward(x)));
            }
            let last = self.dec_ln.forward(x.slice([0..b, step..n, 0..self.d]));
            let mut o = lin3(&self.head, last);
            if let Some(cv) = &step_cv {
                o = o + tokens.clone().slice([0..b, step..n, 0..7]) + cv.clone();
            }
            tokens = Tensor::cat(vec![tokens, o.clone()], 1);
            outs.push(o);
        }
        Tensor::cat(outs, 1)
    }
}

/// A linear layer on `[b, t, d_in]` as one `[b·t, d_in]` matrix product: burn
/// runs a rank-3 input as `b` small products, and its weight gradient as `b`
/// products summed (issue 16).
fn lin3<B: Backend>(l: &Linear<B>, x: Tensor<B, 3>) -> Tensor<B, 3> {
    let [b, t, i] = x.dims();
    let y = l.forward(x.reshape([b * t, i]));
    let o = y.dims()[1];
    y.reshape([b, t, o])
}
