//! The on-device CXA-Transformer: the forward pass of a model file in f32 (the
//! reference) or int8, with every buffer sized from the spec and allocated at
//! load, so `predict` allocates nothing. It reads only `model`, `predict`'s
//! types and `cpu`; it must not import the window, the guide or the outputs.
//!
//! Per prediction: each stream (Y, then the modalities) is embedded and run
//! through its Pre-LN encoder over the T_obs tokens (all tokens share one pass
//! over each weight matrix); the streams are fused; the decoder then emits the
//! T_pred poses greedily, with the cross-attention keys/values of the fused
//! memory computed once and a key/value cache for its self-attention.
//!
//! With `split_onto`, every large matrix (by rows) and the attention heads
//! are shared with a worker on the other core (`split`); each output is
//! computed by the same code either way, so one core and two give the same bits.

pub mod kernels;
pub(crate) mod linear;
mod ops;
pub mod split;

use crate::model::{Fusion, Modality, ModelFile, Output, PosEncoding, Tensor, arch::sinusoid};
use crate::predict::{MAX_OBS, ModelInput, Path, PredictError, Predictor};
use kernels::Kernels;
use linear::{Linear, Scratch};
use ops::{AttnKv, Bufs, add, attention, feed_forward, layer_norm};
use split::{Exec, PerPart, SplitOut, Worker, range};

const LN_EPS: f32 = 1e-5;
/// Attention is split by heads from this many query·key·feature products on
/// (below it the hand-over costs more than the work).
const ATTN_SPLIT_MIN: usize = 4096;

/// The attention scratch of `Buffers`, borrowed field by field so the other
/// buffers stay usable alongside.
macro_rules! bufs {
    ($b:expr) => {
        Bufs {
            q: &mut $b.q,
            k: &mut $b.k,
            v: &mut $b.v,
            att: &mut $b.att,
            proj: &mut $b.proj,
            scores: &mut $b.scores,
            s: &mut $b.scratch,
        }
    };
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    F32,
    Int8,
}

impl Precision {
    /// The precision a model file is run at: int8 when it holds int8 weights.
    pub fn of(model: &ModelFile) -> Precision {
        if model
            .tensors
            .values()
            .any(|t| matches!(t, Tensor::I8 { .. }))
        {
            Precision::Int8
        } else {
            Precision::F32
        }
    }
}

struct Ln {
    g: Box<[f32]>,
    b: Box<[f32]>,
}

struct Attn {
    q: Linear,
    k: Linear,
    v: Linear,
    o: Linear,
}

struct EncLayer {
    ln1: Ln,
    attn: Attn,
    ln2: Ln,
    ff1: Linear,
    ff2: Linear,
}

struct Stream {
    embed: Linear,
    pos: Box<[f32]>,
    layers: Vec<EncLayer>,
    ln: Ln,
}

struct DecLayer {
    ln1: Ln,
    self_attn: Attn,
    ln2: Ln,
    cross: Attn,
    ln3: Ln,
    ff1: Linear,
    ff2: Linear,
}

enum Fuse {
    Cxa(Vec<(Ln, Attn)>),
    Linear(Linear),
    Avg,
    Max,
}

/// Activation buffers, all allocated at load.
struct Buffers {
    x_in: Box<[f32]>,
    e: Vec<Box<[f32]>>,
    h: Box<[f32]>,
    q: Box<[f32]>,
    k: Box<[f32]>,
    v: Box<[f32]>,
    att: Box<[f32]>,
    proj: Box<[f32]>,
    /// Softmax weights, one buffer per part (heads split between cores).
    scores: PerPart<Box<[f32]>>,
    ff: Box<[f32]>,
    fused: Box<[f32]>,
    cat: Box<[f32]>,
    tok: Box<[f32]>,
    out7: [f32; 7],
    /// Per decoder layer: self-attention K/V cache (t_pred tokens), cross K/V (t_obs tokens).
    self_k: Vec<Box<[f32]>>,
    self_v: Vec<Box<[f32]>>,
    cross_k: Vec<Box<[f32]>>,
    cross_v: Vec<Box<[f32]>>,
    scratch: Scratch,
}

/// A normalisation as the engine keeps it: (mean, std) per feature.
type MeanStd = (Box<[f32]>, Box<[f32]>);

/// Where the time of the last prediction went.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Timing {
    /// Encoders, fusion and the decoder's cross-attention keys/values.
    pub encoder: std::time::Duration,
    /// The T_pred greedy decoder steps.
    pub decoder: std::time::Duration,
}

pub struct Engine {
    name: &'static str,
    ex: Exec,
    d: usize,
    heads: usize,
    t_obs: usize,
    t_pred: usize,
    code_dim: usize,
    modalities: Vec<Modality>,
    norm_y: MeanStd,
    norms: Vec<MeanStd>,
    streams: Vec<Stream>,
    fuse: Fuse,
    dec_embed: Linear,
    dec_pos: Box<[f32]>,
    dec: Vec<DecLayer>,
    dec_ln: Ln,
    head: Linear,
    /// `Output::CvResidual`: the head corrects constant velocity.
    residual: bool,
    b: Buffers,
    weight_bytes: usize,
    bytes_per_prediction: usize,
    step_bytes: usize,
    timing: Timing,
    /// The core `split_onto` was given (the worker may not have been needed).
    split_wanted: Option<usize>,
}

fn f32s(m: &ModelFile, name: &str) -> Box<[f32]> {
    match m.tensors.get(name) {
        Some(Tensor::F32 { data, .. }) => data.clone().into_boxed_slice(),
        // validate() guarantees presence; only matrices may be int8.
        _ => Box::new([]),
    }
}

fn zbuf(n: usize) -> Box<[f32]> {
    vec![0.0; n].into_boxed_slice()
}

impl Engine {
    /// Builds an engine for a validated model file. `kernels` is normally `kernels::detect()`.
    pub fn new(m: &ModelFile, precision: Precision, kernels: Kernels) -> Result<Engine, String> {
        m.validate()?;
        let s = &m.spec;
        let int8 = precision == Precision::Int8;
        let (d, ff, t_obs, t_pred) = (
            s.d_model as usize,
            s.ff as usize,
            s.t_obs as usize,
            s.t_pred as usize,
        );
        let lin = |name: &str| {
            Linear::pack(
                &m.tensors[&format!("{name}.w")],
                &f32s(m, &format!("{name}.b")),
                int8,
            )
        };
        let ln = |name: &str| Ln {
            g: f32s(m, &format!("{name}.g")),
            b: f32s(m, &format!("{name}.b")),
        };
        let attn = |name: &str| Attn {
            q: lin(&format!("{name}.q")),
            k: lin(&format!("{name}.k")),
            v: lin(&format!("{name}.v")),
            o: lin(&format!("{name}.o")),
        };
        let pos_table = |name: &str, n: usize| match s.pos {
            PosEncoding::Learned => f32s(m, name),
            PosEncoding::Sinusoidal => (0..n * d).map(|i| sinusoid(i / d, i % d, d)).collect(),
        };
        let mut names = vec!["y"];
        names.extend(s.modalities.iter().map(|m| m.name()));
        let streams = names
            .iter()
            .map(|st| Stream {
                embed: lin(&format!("{st}.embed")),
                pos: pos_table(&format!("{st}.pos"), t_obs),
                layers: (0..s.enc_layers)
                    .map(|i| {
                        let l = format!("{st}.l{i}");
                        EncLayer {
                            ln1: ln(&format!("{l}.ln1")),
                            attn: attn(&format!("{l}.attn")),
                            ln2: ln(&format!("{l}.ln2")),
                            ff1: lin(&format!("{l}.ff1")),
                            ff2: lin(&format!("{l}.ff2")),
                        }
                    })
                    .collect(),
                ln: ln(&format!("{st}.ln")),
            })
            .collect::<Vec<_>>();
        let fuse = match s.fusion {
            Fusion::Cxa => Fuse::Cxa(
                s.modalities
                    .iter()
                    .map(|md| {
                        (
                            ln(&format!("fuse.{}.ln", md.name())),
                            attn(&format!("fuse.{}.attn", md.name())),
                        )
                    })
                    .collect(),
            ),
            Fusion::Linear => Fuse::Linear(lin("fuse.lin")),
            Fusion::AvgPool => Fuse::Avg,
            Fusion::MaxPool => Fuse::Max,
        };
        let dec = (0..s.dec_layers)
            .map(|i| {
                let l = format!("dec.l{i}");
                DecLayer {
                    ln1: ln(&format!("{l}.ln1")),
                    self_attn: attn(&format!("{l}.self")),
                    ln2: ln(&format!("{l}.ln2")),
                    cross: attn(&format!("{l}.cross")),
                    ln3: ln(&format!("{l}.ln3")),
                    ff1: lin(&format!("{l}.ff1")),
                    ff2: lin(&format!("{l}.ff2")),
                }
            })
            .collect::<Vec<_>>();
        let n_streams = streams.len();
        let max_in = s
            .modalities
            .iter()
            .map(|md| md.dim(s.code_dim as usize))
            .max()
            .unwrap_or(0)
            .max(7);
        let max_cols = max_in.max(ff).max(d * n_streams);
        let max_rows = ff.max(d);
        let tm = t_obs.max(t_pred);
        let nl = dec.len();
        let b = Buffers {
            x_in: zbuf(t_obs * max_in),
            e: (0..n_streams).map(|_| zbuf(t_obs * d)).collect(),
            h: zbuf(tm * d),
            q: zbuf(tm * d),
            k: zbuf(tm * d),
            v: zbuf(tm * d),
            att: zbuf(tm * d),
            proj: zbuf(tm * d),
            scores: PerPart::new(zbuf(tm), zbuf(tm)),
            ff: zbuf(tm * ff),
            fused: zbuf(t_obs * d),
            cat: zbuf(t_obs * d * n_streams),
            tok: zbuf(d),
            out7: [0.0; 7],
            self_k: (0..nl).map(|_| zbuf(t_pred * d)).collect(),
            self_v: (0..nl).map(|_| zbuf(t_pred * d)).collect(),
            cross_k: (0..nl).map(|_| zbuf(t_obs * d)).collect(),
            cross_v: (0..nl).map(|_| zbuf(t_obs * d)).collect(),
            scratch: Scratch::new(tm, max_cols, max_rows),
        };
        let norm = |n: &crate::model::Norm| {
            (
                n.mean.clone().into_boxed_slice(),
                n.std.clone().into_boxed_slice(),
            )
        };
        let mut e = Engine {
            name: if int8 { "cxa-int8" } else { "cxa-f32" },
            ex: Exec::new(kernels),
            d,
            heads: s.heads as usize,
            t_obs,
            t_pred,
            code_dim: s.code_dim as usize,
            modalities: s.modalities.clone(),
            norm_y: norm(&m.norm_y),
            norms: m.norm.iter().map(norm).collect(),
            streams,
            fuse,
            dec_embed: lin("dec.embed"),
            dec_pos: pos_table("dec.pos", t_pred),
            dec,
            dec_ln: ln("dec.ln"),
            head: lin("dec.head"),
            residual: s.output == Output::CvResidual,
            b,
            weight_bytes: 0,
            bytes_per_prediction: 0,
            step_bytes: 0,
            timing: Timing::default(),
            split_wanted: None,
        };
        e.weight_bytes = e.linears().map(Linear::weight_bytes).sum();
        // Every matrix once, and the decoder's per-step matrices (all but
        // the cross-attention K/V, computed once) again on each later step.
        let per_step: usize = e
            .dec
            .iter()
            .flat_map(|l| {
                let (a, c) = (&l.self_attn, &l.cross);
                [&a.q, &a.k, &a.v, &a.o, &c.q, &c.o, &l.ff1, &l.ff2]
            })
            .chain([&e.dec_embed, &e.head])
            .map(Linear::weight_bytes)
            .sum();
        e.bytes_per_prediction = e.weight_bytes + (t_pred - 1) * per_step;
        e.step_bytes = per_step;
        Ok(e)
    }

    pub(crate) fn kernels(&self) -> &'static str {
        self.ex.kernels.name
    }
    /// Bytes of packed weight matrices (each read at least once per prediction).
    pub fn weight_bytes(&self) -> usize {
        self.weight_bytes
    }
    /// Bytes of weights read per prediction: the decoder's are read on every step.
    pub fn bytes_per_prediction(&self) -> usize {
        self.bytes_per_prediction
    }
    /// Bytes of weights one decoder step reads (again on every step).
    pub fn decoder_step_bytes(&self) -> usize {
        self.step_bytes
    }
    /// The encoder / decoder split of the last prediction's time.
    pub fn timing(&self) -> Timing {
        self.timing
    }

    /// Shares every prediction with a worker pinned to `core` (started here,
    /// once); `None` goes back to one core. Results do not change. A model
    /// with no step large enough to share (`Linear::chunks`,
    /// `ATTN_SPLIT_MIN`) stays on one core: no idle thread.
    pub fn split_onto(&mut self, core: Option<usize>) -> std::io::Result<()> {
        self.ex.worker = None;
        self.split_wanted = core;
        let d = self.d;
        let useful = self.linears().any(|l| l.chunks() > 1)
            || (self.heads >= 2 && self.t_obs * self.t_obs * d >= ATTN_SPLIT_MIN);
        if let Some(c) = core.filter(|_| useful) {
            self.ex.worker = Some(Worker::start(c)?);
        }
        Ok(())
    }
    /// Keeps the split even when the worker is late (tests that must run
    /// the two-core path on a loaded machine).
    pub fn split_strict(&mut self) {
        self.ex.strict = true;
    }
    /// Times the worker was late `split::STRIKES` times within `split::BENCH`
    /// and the engine fell back to one core for `split::BENCH` (a loaded
    /// machine; never on an idle board).
    pub fn split_fallbacks(&self) -> u64 {
        self.ex.late()
    }
    /// The worker's core, and whether it is pinned there, when split.
    pub fn split(&self) -> Option<(usize, bool)> {
        self.ex.worker.as_ref().map(|w| (w.core(), w.pinned()))
    }
    /// "avx512vnni kernels on 2 cores (worker on core 0)" or "avx2 kernels
    /// on 1 core", for summaries.
    pub fn describe(&self) -> String {
        match (self.split(), self.split_wanted) {
            (Some((c, pinned)), _) => format!(
                "{} kernels on 2 cores (worker on core {c}{})",
                self.kernels(),
                if pinned { "" } else { ", not pinned" }
            ),
            (None, Some(c)) => format!(
                "{} kernels on 1 core (no step large enough to share with core {c})",
                self.kernels()
            ),
            (None, None) => format!("{} kernels on 1 core", self.kernels()),
        }
    }

    fn linears(&self) -> impl Iterator<Item = &Linear> {
        fn attn(a: &Attn) -> [&Linear; 4] {
            [&a.q, &a.k, &a.v, &a.o]
        }
        let mut v: Vec<&Linear> = Vec::new();
        for s in &self.streams {
            v.push(&s.embed);
            for l in &s.layers {
                v.extend(attn(&l.attn));
                v.push(&l.ff1);
                v.push(&l.ff2);
            }
        }
        match &self.fuse {
            Fuse::Cxa(blocks) => blocks.iter().for_each(|(_, a)| v.extend(attn(a))),
            Fuse::Linear(l) => v.push(l),
            _ => {}
        }
        v.push(&self.dec_embed);
        for l in &self.dec {
            v.extend(attn(&l.self_attn));
            v.extend(attn(&l.cross));
            v.push(&l.ff1);
            v.push(&l.ff2);
        }
        v.push(&self.head);
        v.into_iter()
    }

    /// Copies one modality of the input, normalised, into `x_in` (`[t_obs][dim]`).
    fn load_input(
        &mut self,
        which: Option<usize>,
        input: &ModelInput,
    ) -> Result<usize, PredictError> {
        let t_obs = self.t_obs;
        let (mean, std, dim) = match which {
            None => (&self.norm_y.0, &self.norm_y.1, 7),
            Some(i) => (
                &self.norms[i].0,
                &self.norms[i].1,
                self.modalities[i].dim(self.code_dim),
            ),
        };
        for t in 0..t_obs {
            let goal;
            let src: &[f32] = match which.map(|i| self.modalities[i]) {
                None => &input.y[t],
                Some(Modality::Goal) => {
                    goal = crate::io::goal_row(&input.y[t], input.goal);
                    &goal
                }
                Some(Modality::Center) => &input.centers[t],
                Some(Modality::Box) => &input.boxes[t],
                Some(Modality::Pose) => &input.keypoints[t],
                Some(Modality::Semantics) => match &input.semantics {
                    Some(s) if input.code_dim == self.code_dim => &s[t][..dim],
                    _ => return Err(PredictError::BadInput("model needs scene semantics codes")),
                },
                Some(Modality::Depth) => match &input.depth {
                    Some(s) if input.code_dim == self.code_dim => &s[t][..dim],
                    _ => return Err(PredictError::BadInput("model needs scene depth codes")),
                },
            };
            let dst = &mut self.b.x_in[t * dim..(t + 1) * dim];
            for j in 0..dim {
                dst[j] = (src[j] - mean[j]) / std[j];
            }
        }
        Ok(dim)
    }

    fn run(&mut self, input: &ModelInput, out: &mut Path) -> Result<(), PredictError> {
        if input.t_obs != self.t_obs {
            return Err(PredictError::BadInput(
                "observed ticks differ from the model's t_obs",
            ));
        }
        let (d, t_obs, t_pred) = (self.d, self.t_obs, self.t_pred);
        let started = std::time::Instant::now();
        // Encoders.
        for si in 0..self.streams.len() {
            let dim = self.load_input(si.checked_sub(1), input)?;
            let ex = &self.ex;
            let b = &mut self.b;
            let st = &self.streams[si];
            let e = &mut b.e[si];
            st.embed
                .forward(ex, &b.x_in[..t_obs * dim], t_obs, e, &mut b.scratch);
            for (x, p) in e.iter_mut().zip(st.pos.iter()) {
                *x += p;
            }
            for l in &st.layers {
                layer_norm(&e[..t_obs * d], d, &l.ln1, &mut b.h);
                attention(
                    ex,
                    &l.attn,
                    &b.h[..t_obs * d],
                    t_obs,
                    AttnKv::Compute {
                        src: &b.h[..t_obs * d],
                        n: t_obs,
                    },
                    self.heads,
                    d,
                    bufs!(b),
                );
                add(&mut e[..t_obs * d], &b.proj[..t_obs * d]);
                layer_norm(&e[..t_obs * d], d, &l.ln2, &mut b.h);
                feed_forward(
                    ex,
                    &l.ff1,
                    &l.ff2,
                    &b.h[..t_obs * d],
                    t_obs,
                    &mut b.ff,
                    &mut b.proj,
                    &mut b.scratch,
                );
                add(&mut e[..t_obs * d], &b.proj[..t_obs * d]);
            }
            let (ln, tmp) = (&st.ln, &mut b.h);
            layer_norm(&e[..t_obs * d], d, ln, tmp);
            e[..t_obs * d].copy_from_slice(&tmp[..t_obs * d]);
        }
        let ex = &self.ex;
        // Fusion.
        {
            let b = &mut self.b;
            let n = t_obs * d;
            b.fused[..n].copy_from_slice(&b.e[0][..n]);
            match &self.fuse {
                Fuse::Cxa(blocks) => {
                    for (i, (ln, at)) in blocks.iter().enumerate() {
                        layer_norm(&b.fused[..n], d, ln, &mut b.h);
                        attention(
                            ex,
                            at,
                            &b.h[..n],
                            t_obs,
                            AttnKv::Compute {
                                src: &b.e[i + 1][..n],
                                n: t_obs,
                            },
                            self.heads,
                            d,
                            bufs!(b),
                        );
                        add(&mut b.fused[..n], &b.proj[..n]);
                    }
                }
                Fuse::Avg | Fuse::Max => {
                    let avg = matches!(self.fuse, Fuse::Avg);
                    for e in &b.e[1..] {
                        for (f, x) in b.fused[..n].iter_mut().zip(e.iter()) {
                            *f = if avg { *f + x } else { f.max(*x) };
                        }
                    }
                    if avg {
                        let inv = 1.0 / b.e.len() as f32;
                        b.fused[..n].iter_mut().for_each(|f| *f *= inv);
                    }
                }
                Fuse::Linear(l) => {
                    let ns = b.e.len();
                    for t in 0..t_obs {
                        for (si, e) in b.e.iter().enumerate() {
                            b.cat[(t * ns + si) * d..(t * ns + si + 1) * d]
                                .copy_from_slice(&e[t * d..(t + 1) * d]);
                        }
                    }
                    l.forward(ex, &b.cat[..n * ns], t_obs, &mut b.fused, &mut b.scratch);
                    b.fused[..n].iter_mut().for_each(|f| *f = f.max(0.0));
                }
            }
        }
        // Decoder: cross-attention K/V of the memory once per prediction.
        {
            let b = &mut self.b;
            for (li, l) in self.dec.iter().enumerate() {
                l.cross.k.forward(
                    ex,
                    &b.fused[..t_obs * d],
                    t_obs,
                    &mut b.cross_k[li],
                    &mut b.scratch,
                );
                l.cross.v.forward(
                    ex,
                    &b.fused[..t_obs * d],
                    t_obs,
                    &mut b.cross_v[li],
                    &mut b.scratch,
                );
            }
        }
        // Start token: the last observed pose (normalised).
        let (my, sy) = (&self.norm_y.0, &self.norm_y.1);
        for j in 0..7 {
            self.b.out7[j] = (input.y[t_obs - 1][j] - my[j]) / sy[j];
        }
        // CvResidual: the last observed step in the walking plane (x, z),
        // normalised; height and orientation held, as the fallback does.
        let mut step_cv = [0f32; 7];
        if self.residual {
            for j in [0, 2] {
                step_cv[j] = (input.y[t_obs - 1][j] - input.y[t_obs - 2][j]) / sy[j];
            }
        }
        let decoding = std::time::Instant::now();
        self.timing.encoder = decoding - started;
        out.len = 0;
        out.toward_goal = input.goal.is_some() && self.modalities.contains(&Modality::Goal);
        for step in 0..t_pred {
            let b = &mut self.b;
            self.dec_embed
                .forward(ex, &b.out7, 1, &mut b.tok, &mut b.scratch);
            for (x, p) in b
                .tok
                .iter_mut()
                .zip(&self.dec_pos[step * d..(step + 1) * d])
            {
                *x += p;
            }
            for (li, l) in self.dec.iter().enumerate() {
                // Self-attention over the tokens so far (cache this token's K/V).
                layer_norm(&b.tok, d, &l.ln1, &mut b.h);
                l.self_attn.k.forward(
                    ex,
                    &b.h[..d],
                    1,
                    &mut b.self_k[li][step * d..(step + 1) * d],
                    &mut b.scratch,
                );
                l.self_attn.v.forward(
                    ex,
                    &b.h[..d],
                    1,
                    &mut b.self_v[li][step * d..(step + 1) * d],
                    &mut b.scratch,
                );
                attention(
                    ex,
                    &l.self_attn,
                    &b.h[..d],
                    1,
                    AttnKv::Cached {
                        k: &b.self_k[li][..(step + 1) * d],
                        v: &b.self_v[li][..(step + 1) * d],
                        n: step + 1,
                    },
                    self.heads,
                    d,
                    bufs!(b),
                );
                add(&mut b.tok, &b.proj[..d]);
                // Cross-attention to the fused memory.
                layer_norm(&b.tok, d, &l.ln2, &mut b.h);
                attention(
                    ex,
                    &l.cross,
                    &b.h[..d],
                    1,
                    AttnKv::Cached {
                        k: &b.cross_k[li][..t_obs * d],
                        v: &b.cross_v[li][..t_obs * d],
                        n: t_obs,
                    },
                    self.heads,
                    d,
                    bufs!(b),
                );
                add(&mut b.tok, &b.proj[..d]);
                layer_norm(&b.tok, d, &l.ln3, &mut b.h);
                feed_forward(
                    ex,
                    &l.ff1,
                    &l.ff2,
                    &b.h[..d],
                    1,
                    &mut b.ff,
                    &mut b.proj,
                    &mut b.scratch,
                );
                add(&mut b.tok, &b.proj[..d]);
            }
            layer_norm(&b.tok, d, &self.dec_ln, &mut b.h);
            let prev = b.out7;
            self.head
                .forward(ex, &b.h[..d], 1, &mut b.out7, &mut b.scratch);
            if self.residual {
                for j in 0..7 {
                    b.out7[j] += prev[j] + step_cv[j];
                }
            }
            // The raw (normalised) output is the next step's input, as in greedy training.
            let mut pose = [0f32; 7];
            for j in 0..7 {
                pose[j] = b.out7[j] * sy[j] + my[j];
            }
            let qn =
                (pose[3] * pose[3] + pose[4] * pose[4] + pose[5] * pose[5] + pose[6] * pose[6])
                    .sqrt();
            if !(qn.is_finite() && qn > 1e-6) || pose.iter().any(|v| !v.is_finite()) {
                return Err(PredictError::BadOutput("non-finite or degenerate pose"));
            }
            let sign = if pose[6] < 0.0 { -1.0 } else { 1.0 };
            for q in &mut pose[3..7] {
                *q *= sign / qn;
            }
            out.poses[step] = pose;
            out.len = step + 1;
        }
        self.timing.decoder = decoding.elapsed();
        Ok(())
    }
}

impl Predictor for Engine {
    fn name(&self) -> &'static str {
        self.name
    }
    fn predict(&mut self, input: &ModelInput, out: &mut Path) -> Result<(), PredictError> {
        let r = self.run(input, out);
        if r.is_err() {
            out.len = 0;
        }
        r
    }
}
