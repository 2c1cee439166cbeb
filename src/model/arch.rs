//! The CXA-Transformer's architecture as data: which streams, layers and
//! tensors a spec implies. The engine and the trainer both derive their
//! parameter lists from `ModelSpec::tensor_shapes`, so they cannot disagree.
//!
//! Choices where the paper is silent (documented in docs/model.md): a separate
//! decoder embedding of poses; the start token is the last observed pose;
//! sinusoidal positions by default; quaternions with w ≥ 0; CXA uses standard
//! multi-head attention with an output projection.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::io::{B_DIM, C_DIM, G_DIM, MAX_OBS, MAX_PRED, P_DIM};

/// An input stream besides the wearer's own poses Y.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Modality {
    /// People's centre points C (10).
    Center,
    /// People's boxes B (20).
    Box,
    /// People's 26-keypoint poses P (260).
    Pose,
    /// Scene semantics codes S (k).
    Semantics,
    /// Scene depth codes D (k).
    Depth,
    /// The navigation app's goal G (4, `io::goal_row`): the goal-aware model.
    Goal,
}

impl Modality {
    /// The map kind whose codes feed this stream (S, D), if any.
    pub(crate) fn map(self) -> Option<super::scene::MapKind> {
        match self {
            Modality::Semantics => Some(super::scene::MapKind::Semantics),
            Modality::Depth => Some(super::scene::MapKind::Depth),
            _ => None,
        }
    }

    pub fn dim(self, code_dim: usize) -> usize {
        match self {
            Modality::Center => C_DIM,
            Modality::Box => B_DIM,
            Modality::Pose => P_DIM,
            Modality::Goal => G_DIM,
            Modality::Semantics | Modality::Depth => code_dim,
        }
    }
    /// Tensor-name prefix of the stream.
    pub fn name(self) -> &'static str {
        match self {
            Modality::Center => "c",
            Modality::Box => "b",
            Modality::Pose => "p",
            Modality::Semantics => "s",
            Modality::Depth => "d",
            Modality::Goal => "g",
        }
    }
}

/// How the encoded streams are fused (the paper's Table II).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Fusion {
    /// Cascaded cross-attention (Algorithm 1).
    Cxa,
    AvgPool,
    MaxPool,
    /// Concatenate the streams per token, linear layer, ReLU.
    Linear,
}

/// What the decoder's head predicts at each step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Output {
    /// The next pose itself (the paper).
    Absolute,
    /// A correction to constant velocity: next = previous + last observed step
    /// in the walking plane (height and orientation held) + head. A head of
    /// zeros is exactly the straight-line fallback, so training starts from the strongest simple
    /// predictor instead of relearning it (see docs/model.md).
    CvResidual,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum PosEncoding {
    Sinusoidal,
    Learned,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelSpec {
    pub d_model: u32,
    pub ff: u32,
    pub heads: u32,
    pub enc_layers: u32,
    pub dec_layers: u32,
    pub t_obs: u32,
    pub t_pred: u32,
    /// Streams after Y, in fusion order (the paper: people, then scene).
    pub modalities: Vec<Modality>,
    pub fusion: Fusion,
    pub pos: PosEncoding,
    /// Floats per scene code (the paper's k = 648).
    pub code_dim: u32,
    pub output: Output,
}

impl ModelSpec {
    /// The paper's model: d 512, FF 2048, 4 heads, 3 Pre-LN layers per stream,
    /// 3 decoder layers, Y + P + S, cascaded cross-attention.
    pub fn paper() -> Self {
        ModelSpec {
            d_model: 512,
            ff: 2048,
            heads: 4,
            enc_layers: 3,
            dec_layers: 3,
            t_obs: 3,
            t_pred: 7,
            modalities: vec![Modality::Pose, Modality::Semantics],
            fusion: Fusion::Cxa,
            pos: PosEncoding::Sinusoidal,
            code_dim: 648,
            output: Output::Absolute,
        }
    }

    pub(crate) fn validate(&self) -> Result<(), String> {
        let r = |name: &str, v: u32, lo: u32, hi: u32| {
            if v < lo || v > hi {
                Err(format!(
                    "spec.{name}: must be between {lo} and {hi}, got {v}"
                ))
            } else {
                Ok(())
            }
        };
        r("d_model", self.d_model, 8, 4096)?;
        r("ff", self.ff, 8, 16384)?;
        r("heads", self.heads, 1, 64)?;
        r("enc_layers", self.enc_layers, 1, 12)?;
        r("dec_layers", self.dec_layers, 1, 12)?;
        r("t_obs", self.t_obs, 2, MAX_OBS as u32)?;
        r("t_pred", self.t_pred, 1, MAX_PRED as u32)?;
        if !self.d_model.is_multiple_of(self.heads) {
            return Err(format!(
                "spec: d_model {} is not a multiple of heads {}",
                self.d_model, self.heads
            ));
        }
        if self.modalities.len() > 4 {
            return Err("spec.modalities: at most 4 besides Y".into());
        }
        for (i, m) in self.modalities.iter().enumerate() {
            if self.modalities[..i].contains(m) {
                return Err(format!("spec.modalities: {m:?} twice"));
            }
        }
        if self.modalities.iter().any(|m| m.map().is_some()) {
            r("code_dim", self.code_dim, 1, crate::frame::MAX_CODE as u32)?;
        }
        Ok(())
    }

    /// Name → shape of every tensor of this architecture.
    pub fn tensor_shapes(&self) -> BTreeMap<String, Vec<u32>> {
        let d = self.d_model;
        let mut t = BTreeMap::new();
        let mut lin = |t: &mut BTreeMap<String, Vec<u32>>, name: &str, out: u32, inp: u32| {
            t.insert(format!("{name}.w"), vec![out, inp]);
            t.insert(format!("{name}.b"), vec![out]);
        };
        let ln = |t: &mut BTreeMap<String, Vec<u32>>, name: &str| {
            t.insert(format!("{name}.g"), vec![d]);
            t.insert(format!("{name}.b"), vec![d]);
        };
        let attn =
            |t: &mut Shapes, lin: &mut dyn FnMut(&mut Shapes, &str, u32, u32), name: &str| {
                for p in ["q", "k", "v", "o"] {
                    lin(t, &format!("{name}.{p}"), d, d);
                }
            };
        let mut streams = vec![("y".to_string(), 7u32)];
        streams.extend(
            self.modalities
                .iter()
                .map(|m| (m.name().to_string(), m.dim(self.code_dim as usize) as u32)),
        );
        for (s, dim) in &streams {
            lin(&mut t, &format!("{s}.embed"), d, *dim);
            if self.pos == PosEncoding::Learned {
                t.insert(format!("{s}.pos"), vec![self.t_obs, d]);
            }
            for i in 0..self.enc_layers {
                let l = format!("{s}.l{i}");
                ln(&mut t, &format!("{l}.ln1"));
                attn(&mut t, &mut lin, &format!("{l}.attn"));
                ln(&mut t, &format!("{l}.ln2"));
                lin(&mut t, &format!("{l}.ff1"), self.ff, d);
                lin(&mut t, &format!("{l}.ff2"), d, self.ff);
            }
            ln(&mut t, &format!("{s}.ln"));
        }
        match self.fusion {
            Fusion::Cxa => {
                for m in &self.modalities {
                    ln(&mut t, &format!("fuse.{}.ln", m.name()));
                    attn(&mut t, &mut lin, &format!("fuse.{}.attn", m.name()));
                }
            }
            Fusion::Linear => lin(
                &mut t,
                "fuse.lin",
                d,
                d * (1 + self.modalities.len() as u32),
            ),
            Fusion::AvgPool | Fusion::MaxPool => {}
        }
        lin(&mut t, "dec.embed", d, 7);
        if self.pos == PosEncoding::Learned {
            t.insert("dec.pos".into(), vec![self.t_pred, d]);
        }
        for i in 0..self.dec_layers {
            let l = format!("dec.l{i}");
            ln(&mut t, &format!("{l}.ln1"));
            attn(&mut t, &mut lin, &format!("{l}.self"));
            ln(&mut t, &format!("{l}.ln2"));
            attn(&mut t, &mut lin, &format!("{l}.cross"));
            ln(&mut t, &format!("{l}.ln3"));
            lin(&mut t, &format!("{l}.ff1"), self.ff, d);
            lin(&mut t, &format!("{l}.ff2"), d, self.ff);
        }
        ln(&mut t, "dec.ln");
        lin(&mut t, "dec.head", 7, d);
        t
    }

    /// Parameters of the architecture.
    pub fn parameters(&self) -> usize {
        self.tensor_shapes()
            .values()
            .map(|s| s.iter().map(|&d| d as usize).product::<usize>())
            .sum()
    }
}

/// Tensor name → shape.
pub(crate) type Shapes = BTreeMap<String, Vec<u32>>;

/// Linear weight matrices.
pub(crate) fn is_matrix(name: &str) -> bool {
    name.ends_with(".w")
}

/// Matrices the int8 file stores quantised: all but the input embeddings and
/// the output head, which are tiny (≤ 1 % of the weights) and where int8 error
/// hurts most (raw inputs; the predicted pose itself, fed back every step).
pub(crate) fn is_quantised(name: &str) -> bool {
    is_matrix(name) && !name.ends_with(".embed.w") && name != "dec.head.w"
}

/// The sinusoidal position table entry (Vaswani et al.).
pub fn sinusoid(pos: usize, i: usize, d: usize) -> f32 {
    let pair = (i / 2) as f32;
    let angle = pos as f32 / 10000f32.powf(2.0 * pair / d as f32);
    if i.is_multiple_of(2) {
        angle.sin()
    } else {
        angle.cos()
    }
}
