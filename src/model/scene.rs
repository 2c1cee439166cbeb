//! The scene encoder: one low-resolution semantic or depth map to the k-dim
//! code the model's S or D stream consumes, on the board, in plain Rust.
//!
//! The paper (Qiu et al., RA-L 2022, §IV-A) trains one autoencoder per map
//! kind (PSPNet masks, Monodepth2 depth) and feeds the model only the
//! encoder's k = 648 codes; it gives no architecture. Ours is the encoder half
//! of `train::scene_ae`: the map as channels (one-hot classes, or scaled
//! metres plus a no-return flag), three 3×3 stride-2 convolutions with ReLU
//! (48×27 → 24×14 → 12×7 → 6×4) and one dense layer to k. k keeps the paper's
//! 648 so a model trained on TISS codes and one trained on our maps have the
//! same input width (648 = 48·27/2 also happens to be half a map's cells).
//!
//! Layouts (not PyTorch's): activations are height × width × channel,
//! convolution weights `[ky][kx][in][out]`, dense weights `[in][out]` over the
//! HWC-flattened input, so every inner loop is a contiguous multiply-add over
//! output channels. `encode` allocates nothing; its working memory is an
//! [`EncoderScratch`] built once per encoder.

use std::fmt;

use serde::{Deserialize, Serialize};

use super::random::SplitMix;
use crate::frame::{DEPTH_NONE, DEPTH_UNIT_M, MAX_CODE, MAX_MAP_CELLS, SceneMap, SemanticClass};

/// The paper's code width k.
pub const DEFAULT_CODE_DIM: usize = 648;
/// Output channels of the three convolutions.
pub const DEFAULT_CHANNELS: [u16; 3] = [16, 32, 32];
/// Depth input: scaled value = metres × this (25.4 m → 5.08).
pub const DEFAULT_DEPTH_SCALE: f32 = 0.2;

/// Limits that keep a hostile file from asking for absurd memory.
const MAX_CHANNELS: usize = 1024;
const MAX_KERNEL: usize = 15;
const MAX_ACTIVATION: usize = 1 << 22;

/// Which map an encoder reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum MapKind {
    Semantics,
    Depth,
}

impl MapKind {
    pub fn name(self) -> &'static str {
        match self {
            MapKind::Semantics => "semantics",
            MapKind::Depth => "depth",
        }
    }
}

/// How a depth cell without a return enters the network.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum NoReturn {
    /// A second 0/1 channel; the value channel is 0 there.
    Channel,
    /// The value channel takes this value; no extra channel.
    Value(f32),
}

/// A map cell as input channels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Input {
    /// Semantics: one channel per class, 1 at the cell's class. (A learned
    /// class embedding would be a 1×1 convolution of this, which the first
    /// convolution already subsumes.)
    OneHot { classes: u8 },
    /// Depth: metres × `scale`.
    Depth { scale: f32, no_return: NoReturn },
}

impl Input {
    pub(crate) fn kind(&self) -> MapKind {
        match self {
            Input::OneHot { .. } => MapKind::Semantics,
            Input::Depth { .. } => MapKind::Depth,
        }
    }

    pub(crate) fn channels(&self) -> usize {
        match self {
            Input::OneHot { classes } => *classes as usize,
            Input::Depth {
                no_return: NoReturn::Channel,
                ..
            } => 2,
            Input::Depth {
                no_return: NoReturn::Value(_),
                ..
            } => 1,
        }
    }

    /// Writes one cell's `channels()` values.
    #[inline]
    pub(crate) fn write_cell(&self, cell: u8, out: &mut [f32]) -> Result<(), &'static str> {
        match *self {
            Input::OneHot { classes } => {
                if cell >= classes {
                    return Err("semantic map cell is not a class the encoder knows");
                }
                out.fill(0.0);
                out[cell as usize] = 1.0;
            }
            Input::Depth { scale, no_return } => {
                let none = cell == DEPTH_NONE;
                let v = if none {
                    0.0
                } else {
                    cell as f32 * DEPTH_UNIT_M * scale
                };
                match no_return {
                    NoReturn::Channel => {
                        out[0] = v;
                        out[1] = if none { 1.0 } else { 0.0 };
                    }
                    NoReturn::Value(n) => out[0] = if none { n } else { v },
                }
            }
        }
        Ok(())
    }
}

/// One layer; ReLU after it where `relu`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Layer {
    /// Square `kernel`, zero padding `pad` on every side, cross-correlation
    /// (PyTorch's/burn's Conv2d). `weight` is `[ky][kx][in_ch][out_ch]`.
    Conv {
        in_ch: u16,
        out_ch: u16,
        kernel: u8,
        stride: u8,
        pad: u8,
        relu: bool,
        weight: Vec<f32>,
        bias: Vec<f32>,
    },
    /// Over the HWC-flattened input; `weight` is `[inputs][outputs]`.
    Dense {
        inputs: u32,
        outputs: u32,
        relu: bool,
        weight: Vec<f32>,
        bias: Vec<f32>,
    },
    /// `Dense` with int8 weights, one scale per output (`w ≈ q · scale`):
    /// a quarter of the memory of the layer that holds most of an encoder's
    /// parameters. Activations stay f32.
    DenseI8 {
        inputs: u32,
        outputs: u32,
        relu: bool,
        weight: Vec<i8>,
        scales: Vec<f32>,
        bias: Vec<f32>,
    },
}

/// The encoder half of a scene autoencoder. Validate once after loading
/// ([`SceneEncoder::validate`]); `encode` then cannot fail on its own account.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneEncoder {
    /// Map size it was trained on; other sizes are refused.
    pub width: u8,
    pub height: u8,
    /// Also says the map kind ([`Input::kind`]).
    pub input: Input,
    pub layers: Vec<Layer>,
    /// Width of the code: the last layer's output (HWC-flattened).
    pub code_dim: u32,
    /// What it was trained on (free text).
    pub provenance: String,
}

/// What is wrong with an encoder's shapes (no allocation, for `encode`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum ShapeError {
    MapSize,
    InputChannels,
    NoLayers,
    /// Layer index, then what.
    Layer(usize, &'static str),
    CodeDim {
        got: usize,
        want: usize,
    },
}

impl fmt::Display for ShapeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ShapeError::MapSize => write!(f, "map size must be 1..={MAX_MAP_CELLS} cells"),
            ShapeError::InputChannels => write!(f, "input: one-hot needs at least 1 class"),
            ShapeError::NoLayers => write!(f, "no layers"),
            ShapeError::Layer(i, what) => write!(f, "layer {i}: {what}"),
            ShapeError::CodeDim { got, want } => write!(
                f,
                "last layer gives {got} values but code_dim is {want} (1..={MAX_CODE})"
            ),
        }
    }
}

impl ShapeError {
    fn as_str(self) -> &'static str {
        match self {
            ShapeError::MapSize => "scene encoder: bad map size",
            ShapeError::InputChannels => "scene encoder: bad input encoding",
            ShapeError::NoLayers => "scene encoder: no layers",
            ShapeError::Layer(_, what) => what,
            ShapeError::CodeDim { .. } => "scene encoder: last layer width is not code_dim",
        }
    }
}

/// Activation sizes of a well-formed encoder.
struct Walk {
    /// Largest activation (input included), in floats.
    max: usize,
}

/// A dense layer's lengths (`[weights, biases, scales]`, scales = outputs
/// for an f32 layer) against the values it receives.
fn dense_shape(
    ni: usize,
    no: usize,
    [weights, biases, scales]: [usize; 3],
    receives: usize,
) -> Result<(), &'static str> {
    if ni != receives {
        return Err("dense inputs differ from the values it receives");
    }
    if no == 0 || no > MAX_ACTIVATION {
        return Err("dense outputs out of range");
    }
    if ni.checked_mul(no).is_none_or(|n| n != weights) {
        return Err("dense weight is not inputs × outputs long");
    }
    if biases != no {
        return Err("dense bias is not outputs long");
    }
    if scales != no {
        return Err("dense scales are not outputs long");
    }
    Ok(())
}

/// Output size of a convolution along one axis.
pub(crate) fn conv_out(n: usize, kernel: usize, stride: usize, pad: usize) -> usize {
    (n + 2 * pad - kernel) / stride + 1
}

impl SceneEncoder {
    pub(crate) fn kind(&self) -> MapKind {
        self.input.kind()
    }

    fn walk(&self) -> Result<Walk, ShapeError> {
        let (w, h) = (self.width as usize, self.height as usize);
        if w == 0 || h == 0 || w * h > MAX_MAP_CELLS {
            return Err(ShapeError::MapSize);
        }
        let c = self.input.channels();
        if c == 0 {
            return Err(ShapeError::InputChannels);
        }
        if self.layers.is_empty() {
            return Err(ShapeError::NoLayers);
        }
        let (mut h, mut w, mut c, mut flat) = (h, w, c, false);
        let mut max = h * w * c;
        for (i, l) in self.layers.iter().enumerate() {
            let e = |what| ShapeError::Layer(i, what);
            match l {
                Layer::Conv {
                    in_ch,
                    out_ch,
                    kernel,
                    stride,
                    pad,
                    weight,
                    bias,
                    ..
                } => {
                    let (ic, oc, k, s, p) = (
                        *in_ch as usize,
                        *out_ch as usize,
                        *kernel as usize,
                        *stride as usize,
                        *pad as usize,
                    );
                    if flat {
                        return Err(e("convolution after a dense layer"));
                    }
                    if ic != c {
                        return Err(e("convolution in_ch differs from the channels it receives"));
                    }
                    if oc == 0 || oc > MAX_CHANNELS {
                        return Err(e("convolution out_ch must be 1..=1024"));
                    }
                    if k == 0 || k > MAX_KERNEL || s == 0 || p >= k {
                        return Err(e(
                            "convolution needs kernel 1..=15, stride ≥ 1, pad < kernel",
                        ));
                    }
                    if h + 2 * p < k || w + 2 * p < k {
                        return Err(e("convolution kernel larger than its padded input"));
                    }
                    if weight.len() != k * k * ic * oc {
                        return Err(e("convolution weight is not kernel² × in_ch × out_ch long"));
                    }
                    if bias.len() != oc {
                        return Err(e("convolution bias is not out_ch long"));
                    }
                    (h, w, c) = (conv_out(h, k, s, p), conv_out(w, k, s, p), oc);
                }
                Layer::Dense {
                    inputs,
                    outputs,
                    weight,
                    bias,
                    ..
                } => {
                    let no = *outputs as usize;
                    let n = [weight.len(), bias.len(), no];
                    dense_shape(*inputs as usize, no, n, h * w * c).map_err(e)?;
                    (h, w, c, flat) = (1, 1, no, true);
                }
                Layer::DenseI8 {
                    inputs,
                    outputs,
                    weight,
                    scales,
                    bias,
                    ..
                } => {
                    let no = *outputs as usize;
                    let n = [weight.len(), bias.len(), scales.len()];
                    dense_shape(*inputs as usize, no, n, h * w * c).map_err(e)?;
                    (h, w, c, flat) = (1, 1, no, true);
                }
            }
            let n = h * w * c;
            if n > MAX_ACTIVATION {
                return Err(e("activation too large"));
            }
            max = max.max(n);
        }
        let got = h * w * c;
        let want = self.code_dim as usize;
        if got != want || want == 0 || want > MAX_CODE {
            return Err(ShapeError::CodeDim { got, want });
        }
        Ok(Walk { max })
    }

    /// Shapes, limits and finite numbers; the error names what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        let name = self.kind().name();
        self.walk()
            .map_err(|e| format!("{name} scene encoder: {e}"))?;
        match self.input {
            Input::OneHot { classes } if classes < SemanticClass::COUNT => {
                return Err(format!(
                    "{name} scene encoder: one-hot over {classes} classes, the maps have {}",
                    SemanticClass::COUNT
                ));
            }
            Input::Depth { scale, no_return } => {
                let nv = match no_return {
                    NoReturn::Value(v) => v,
                    NoReturn::Channel => 0.0,
                };
                if !(scale.is_finite() && scale > 0.0 && nv.is_finite()) {
                    return Err(format!(
                        "{name} scene encoder: depth scale must be finite and > 0, no-return value finite"
                    ));
                }
            }
            _ => {}
        }
        for (i, l) in self.layers.iter().enumerate() {
            let (w, b): (&[f32], &[f32]) = match l {
                Layer::Conv { weight, bias, .. } | Layer::Dense { weight, bias, .. } => {
                    (weight, bias)
                }
                Layer::DenseI8 { scales, bias, .. } => (scales, bias),
            };
            if w.iter().chain(b).any(|v| !v.is_finite()) {
                return Err(format!(
                    "{name} scene encoder: layer {i}: non-finite weight"
                ));
            }
        }
        Ok(())
    }

    /// Multiply-adds of one encode (dense count; the one-hot input and ReLU
    /// zeros are skipped at run time, so the real cost is lower).
    pub fn macs(&self) -> usize {
        let (mut h, mut w) = (self.height as usize, self.width as usize);
        let mut n = 0;
        for l in &self.layers {
            match l {
                Layer::Conv {
                    in_ch,
                    out_ch,
                    kernel,
                    stride,
                    pad,
                    ..
                } => {
                    let (k, s, p) = (*kernel as usize, *stride as usize, *pad as usize);
                    (h, w) = (conv_out(h, k, s, p), conv_out(w, k, s, p));
                    n += h * w * k * k * *in_ch as usize * *out_ch as usize;
                }
                Layer::Dense {
                    inputs, outputs, ..
                }
                | Layer::DenseI8 {
                    inputs, outputs, ..
                } => n += *inputs as usize * *outputs as usize,
            }
        }
        n
    }

    /// Parameter count.
    pub fn params(&self) -> usize {
        self.layers
            .iter()
            .map(|l| match l {
                Layer::Conv { weight, bias, .. } | Layer::Dense { weight, bias, .. } => {
                    weight.len() + bias.len()
                }
                Layer::DenseI8 { weight, bias, .. } => weight.len() + bias.len(),
            })
            .sum()
    }

    /// Bytes of weights, scales and biases as stored.
    pub fn weight_bytes(&self) -> usize {
        self.layers
            .iter()
            .map(|l| match l {
                Layer::Conv { weight, bias, .. } | Layer::Dense { weight, bias, .. } => {
                    4 * (weight.len() + bias.len())
                }
                Layer::DenseI8 {
                    weight,
                    scales,
                    bias,
                    ..
                } => weight.len() + 4 * (scales.len() + bias.len()),
            })
            .sum()
    }

    /// The same encoder with its dense layers in int8 (symmetric, one scale
    /// per output); convolutions stay f32 (3 % of the default encoder's weights).
    pub fn quantized(&self) -> SceneEncoder {
        let mut e = self.clone();
        for l in &mut e.layers {
            if let Layer::Dense {
                inputs,
                outputs,
                relu,
                weight,
                bias,
            } = l
            {
                let no = *outputs as usize;
                let mut scales = vec![0f32; no];
                for row in weight.chunks_exact(no) {
                    for (s, v) in scales.iter_mut().zip(row) {
                        *s = s.max(v.abs());
                    }
                }
                scales.iter_mut().for_each(|s| *s /= 127.0);
                let q = weight
                    .chunks_exact(no)
                    .flat_map(|row| {
                        row.iter()
                            .zip(&scales)
                            .map(|(v, s)| super::quantize_value(*v, *s))
                    })
                    .collect();
                *l = Layer::DenseI8 {
                    inputs: *inputs,
                    outputs: *outputs,
                    relu: *relu,
                    weight: q,
                    scales,
                    bias: std::mem::take(bias),
                };
            }
        }
        e
    }

    /// Encodes one map into `out` (`code_dim` long). Refuses a map of another
    /// size or with a cell the input encoding does not know; allocates nothing.
    pub fn encode(
        &self,
        map: &SceneMap,
        scratch: &mut EncoderScratch,
        out: &mut [f32],
    ) -> Result<(), &'static str> {
        let walk = self.walk().map_err(ShapeError::as_str)?;
        let (w, h) = (self.width as usize, self.height as usize);
        if map.width != self.width || map.height != self.height || map.cells.len() != w * h {
            return Err("scene map size differs from the scene encoder's");
        }
        if out.len() != self.code_dim as usize {
            return Err("code output is not code_dim long");
        }
        if scratch.a.len() < walk.max || scratch.b.len() < walk.max {
            return Err("scratch was built for another scene encoder");
        }
        let c = self.input.channels();
        let (mut src, mut dst) = (&mut scratch.a[..], &mut scratch.b[..]);
        for (i, &cell) in map.cells.iter().enumerate() {
            self.input.write_cell(cell, &mut src[i * c..(i + 1) * c])?;
        }
        let (mut h, mut w, mut c) = (h, w, c);
        for l in &self.layers {
            match l {
                Layer::Conv {
                    out_ch,
                    kernel,
                    stride,
                    pad,
                    relu,
                    weight,
                    bias,
                    ..
                } => {
                    let (oc, k, s, p) = (
                        *out_ch as usize,
                        *kernel as usize,
                        *stride as usize,
                        *pad as usize,
                    );
                    let (oh, ow) = (conv_out(h, k, s, p), conv_out(w, k, s, p));
                    conv(
                        &src[..h * w * c],
                        h,
                        w,
                        c,
                        weight,
                        bias,
                        oc,
                        k,
                        s,
                        p,
                        &mut dst[..oh * ow * oc],
                    );
                    if *relu {
                        relu_in_place(&mut dst[..oh * ow * oc]);
                    }
                    (h, w, c) = (oh, ow, oc);
                }
                Layer::Dense {
                    inputs,
                    outputs,
                    relu,
                    weight,
                    bias,
                } => {
                    let (ni, no) = (*inputs as usize, *outputs as usize);
                    dense(&src[..ni], weight, bias, &mut dst[..no]);
                    if *relu {
                        relu_in_place(&mut dst[..no]);
                    }
                    (h, w, c) = (1, 1, no);
                }
                Layer::DenseI8 {
                    inputs,
                    outputs,
                    relu,
                    weight,
                    scales,
                    bias,
                } => {
                    let (ni, no) = (*inputs as usize, *outputs as usize);
                    dense_i8(&src[..ni], weight, scales, bias, &mut dst[..no]);
                    if *relu {
                        relu_in_place(&mut dst[..no]);
                    }
                    (h, w, c) = (1, 1, no);
                }
            }
            std::mem::swap(&mut src, &mut dst);
        }
        out.copy_from_slice(&src[..h * w * c]);
        Ok(())
    }

    /// The default architecture with seeded random weights (benches, tests).
    pub fn random(
        input: Input,
        width: u8,
        height: u8,
        channels: &[u16],
        code_dim: usize,
        seed: u64,
    ) -> SceneEncoder {
        let mut rng = SplitMix(seed);
        let mut uniform = |n: usize, fan_in: usize| -> Vec<f32> {
            let bound = (3.0 / fan_in as f32).sqrt();
            (0..n).map(|_| bound * rng.unit()).collect()
        };
        let (mut h, mut w, mut c) = (height as usize, width as usize, input.channels());
        let mut layers = Vec::new();
        for &oc in channels {
            let oc = oc as usize;
            layers.push(Layer::Conv {
                in_ch: c as u16,
                out_ch: oc as u16,
                kernel: 3,
                stride: 2,
                pad: 1,
                relu: true,
                weight: uniform(9 * c * oc, 9 * c),
                bias: uniform(oc, 9 * c).iter().map(|v| 0.1 * v).collect(),
            });
            (h, w, c) = (conv_out(h, 3, 2, 1), conv_out(w, 3, 2, 1), oc);
        }
        let ni = h * w * c;
        layers.push(Layer::Dense {
            inputs: ni as u32,
            outputs: code_dim as u32,
            relu: false,
            weight: uniform(ni * code_dim, ni),
            bias: vec![0.0; code_dim],
        });
        SceneEncoder {
            width,
            height,
            input,
            layers,
            code_dim: code_dim as u32,
            provenance: format!("random weights, seed {seed} (not trained)"),
        }
    }
}

/// Working memory of [`SceneEncoder::encode`]: two activation buffers.
pub struct EncoderScratch {
    a: Vec<f32>,
    b: Vec<f32>,
}

impl EncoderScratch {
    /// Sized for `enc` (empty for an encoder that does not validate; `encode`
    /// then refuses it).
    pub fn new(enc: &SceneEncoder) -> EncoderScratch {
        let n = enc.walk().map_or(0, |w| w.max);
        EncoderScratch {
            a: vec![0.0; n],
            b: vec![0.0; n],
        }
    }
}

#[inline]
fn relu_in_place(x: &mut [f32]) {
    for v in x {
        *v = v.max(0.0);
    }
}

/// HWC convolution; zero inputs (one-hot, ReLU) are skipped.
#[allow(clippy::too_many_arguments)]
fn conv(
    src: &[f32],
    h: usize,
    w: usize,
    ic: usize,
    weight: &[f32],
    bias: &[f32],
    oc: usize,
    k: usize,
    s: usize,
    p: usize,
    dst: &mut [f32],
) {
    let ow = conv_out(w, k, s, p);
    for (o_idx, o) in dst.chunks_exact_mut(oc).enumerate() {
        let (oy, ox) = (o_idx / ow, o_idx % ow);
        o.copy_from_slice(bias);
        for ky in 0..k {
            let iy = (oy * s + ky).wrapping_sub(p);
            if iy >= h {
                continue;
            }
            for kx in 0..k {
                let ix = (ox * s + kx).wrapping_sub(p);
                if ix >= w {
                    continue;
                }
                let x = &src[(iy * w + ix) * ic..][..ic];
                let wk = &weight[(ky * k + kx) * ic * oc..][..ic * oc];
                for (&xv, wr) in x.iter().zip(wk.chunks_exact(oc)) {
                    if xv != 0.0 {
                        axpy(xv, wr, o);
                    }
                }
            }
        }
    }
}

fn dense(x: &[f32], weight: &[f32], bias: &[f32], o: &mut [f32]) {
    o.copy_from_slice(bias);
    for (&xv, wr) in x.iter().zip(weight.chunks_exact(o.len())) {
        if xv != 0.0 {
            axpy(xv, wr, o);
        }
    }
}

fn dense_i8(x: &[f32], weight: &[i8], scales: &[f32], bias: &[f32], o: &mut [f32]) {
    o.fill(0.0);
    for (&xv, wr) in x.iter().zip(weight.chunks_exact(o.len())) {
        if xv != 0.0 {
            for (y, &q) in o.iter_mut().zip(wr) {
                *y += xv * q as f32;
            }
        }
    }
    for ((y, s), b) in o.iter_mut().zip(scales).zip(bias) {
        *y = *y * s + b;
    }
}

#[inline]
fn axpy(a: f32, x: &[f32], y: &mut [f32]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += a * x;
    }
}
