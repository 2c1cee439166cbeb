//! 1D Conv-DeConv (Yagi et al., CVPR 2018), adapted to any set of streams.
//!
//! - One encoder per stream (Y, then each modality): 1D convolutions over
//!   time, kernel 3, channels `[32, 64, 128, 128]` by default, ReLU. Yagi's
//!   convolutions shrink a 10-step input; with `t_obs = 3` there is nothing to
//!   shrink, so they are padded to keep the length.
//! - The streams' channels are concatenated and mixed by a 1×1 convolution.
//! - A transposed-convolution stack (kernel 3, stride 1, channels mirroring
//!   the encoder's: 128, 64, 32) grows the time axis: an unpadded layer adds
//!   2 steps, so 3 → 5 → 7; layers past `t_pred` are padded to keep the
//!   length, extra layers are added if the default ones cannot reach it, and
//!   an odd overshoot is cropped. Growing the axis by transposed convolutions
//!   keeps the model fully convolutional, as in the original.
//! - A final 1×1 convolution gives 7 values per step: the normalised
//!   displacement from the last observed pose.
//!
//! No batch norm: the stacks are shallow and the inputs normalised.
//!
//! The convolutions are [`TimeConv`]s, shifted copies of the input times one
//! matrix: burn-ndarray's `Conv1d`/`ConvTranspose1d` trained at ~3 samples/s
//! on the paper's inputs here, these at ~150 (opt-level 1). A stride-1
//! transposed convolution with kernel `k` is a convolution of the input
//! zero-padded by `k − 1` on both sides (flipped kernel), so the function
//! class is the same.

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::Tensor;
use burn::tensor::activation::relu;
use burn::tensor::backend::Backend as BackendT;

use super::learned::{self, Net, Stats};
use super::{Baseline, FitOptions};
use crate::train::features::Features;
use crate::train::{AutodiffBackend, Backend};

/// A stride-1 convolution over time on `[batch, time, channels]`, zero
/// padding `pad` (before, after), as the `kernel` shifted copies of the input
/// side by side times one weight matrix.
#[derive(Module, Debug)]
pub(crate) struct TimeConv<B: BackendT> {
    pub lin: Linear<B>,
    pub kernel: usize,
    pub(crate) pad: (usize, usize),
}

impl<B: BackendT> TimeConv<B> {
    pub(crate) fn new(
        c_in: usize,
        c_out: usize,
        kernel: usize,
        pad: (usize, usize),
        dev: &B::Device,
    ) -> Self {
        TimeConv {
            lin: LinearConfig::new(c_in * kernel, c_out).init(dev),
            kernel,
            pad,
        }
    }

    /// Output length `t + pad.0 + pad.1 - kernel + 1`.
    pub(crate) fn forward(&self, x: Tensor<B, 3>) -> Tensor<B, 3> {
        let [b, t, c] = x.dims();
        let dev = x.device();
        let mut parts = Vec::with_capacity(3);
        if self.pad.0 > 0 {
            parts.push(Tensor::zeros([b, self.pad.0, c], &dev));
        }
        parts.push(x);
        if self.pad.1 > 0 {
            parts.push(Tensor::zeros([b, self.pad.1, c], &dev));
        }
        let x = if parts.len() == 1 {
            parts.pop().expect("input")
        } else {
            Tensor::cat(parts, 1)
        };
        if self.kernel == 1 {
            return self.lin.forward(x);
        }
        let out = t + self.pad.0 + self.pad.1 + 1 - self.kernel;
        let cols = (0..self.kernel)
            .map(|j| x.clone().slice([0..b, j..j + out, 0..c]))
            .collect();
        self.lin.forward(Tensor::cat(cols, 2))
    }
}

#[derive(Module, Debug)]
pub(crate) struct ConvNet<B: BackendT> {
    /// Per stream, the convolutions in order.
    pub enc: Vec<Vec<TimeConv<B>>>,
    pub mix: TimeConv<B>,
    pub dec: Vec<TimeConv<B>>,
    pub out: TimeConv<B>,
    pub t_pred: usize,
}

impl<B: BackendT> ConvNet<B> {
    pub(crate) fn new(
        dims: &[usize],
        channels: &[usize],
        t_obs: usize,
        t_pred: usize,
        dev: &B::Device,
    ) -> Self {
        let enc = dims
            .iter()
            .map(|&d| {
                let mut c_in = d;
                channels
                    .iter()
                    .map(|&c| {
                        let l = TimeConv::new(c_in, c, 3, (1, 1), dev);
                        c_in = c;
                        l
                    })
                    .collect()
            })
            .collect();
        let top = *channels.last().expect("at least one channel count");
        let mix = TimeConv::new(top * dims.len(), top, 1, (0, 0), dev);
        let mut dec_ch: Vec<usize> = channels.iter().rev().skip(1).copied().collect();
        let growing = t_pred.saturating_sub(t_obs).div_ceil(2);
        while dec_ch.len() < growing {
            dec_ch.push(*dec_ch.last().unwrap_or(&top));
        }
        let (mut len, mut c_in) = (t_obs, top);
        let dec = dec_ch
            .iter()
            .map(|&c| {
                // Transposed, unpadded: a full convolution (+2 steps); padded: same length.
                let grow = len < t_pred;
                let l = TimeConv::new(c_in, c, 3, if grow { (2, 2) } else { (1, 1) }, dev);
                len += if grow { 2 } else { 0 };
                c_in = c;
                l
            })
            .collect();
        let out = TimeConv::new(c_in, 7, 1, (0, 0), dev);
        ConvNet {
            enc,
            mix,
            dec,
            out,
            t_pred,
        }
    }
}

impl<B: BackendT> Net<B> for ConvNet<B> {
    fn forward(&self, inputs: &[Tensor<B, 3>]) -> Tensor<B, 3> {
        let streams = self
            .enc
            .iter()
            .zip(inputs)
            .map(|(layers, x)| layers.iter().fold(x.clone(), |h, l| relu(l.forward(h))))
            .collect();
        let mut h = relu(self.mix.forward(Tensor::cat(streams, 2)));
        for l in &self.dec {
            h = relu(l.forward(h));
        }
        let o = self.out.forward(h);
        let [b, _, c] = o.dims();
        o.slice([0..b, 0..self.t_pred, 0..c])
    }
}

/// The 1D Conv-DeConv baseline.
pub(crate) struct ConvDeconv {
    /// Encoder channels per stream; the decoder mirrors them.
    pub channels: Vec<usize>,
    fitted: Option<(ConvNet<Backend>, Stats)>,
}

impl ConvDeconv {
    pub(crate) fn new(channels: &[usize]) -> Self {
        assert!(
            !channels.is_empty(),
            "1D Conv-DeConv needs at least one convolution"
        );
        ConvDeconv {
            channels: channels.to_vec(),
            fitted: None,
        }
    }
}

impl Default for ConvDeconv {
    fn default() -> Self {
        ConvDeconv::new(&[32, 64, 128, 128])
    }
}

impl Baseline for ConvDeconv {
    fn name(&self) -> String {
        "1D Conv-DeConv".into()
    }

    fn fit(
        &mut self,
        train: &Features,
        opts: &FitOptions,
        progress: &mut dyn FnMut(&str),
    ) -> Result<(), String> {
        let dev = Default::default();
        <AutodiffBackend as BackendT>::seed(&dev, opts.seed);
        let net = ConvNet::<AutodiffBackend>::new(
            &learned::stream_dims(train),
            &self.channels,
            train.t_obs,
            train.t_pred,
            &dev,
        );
        let stats = Stats::of(train);
        let net = learned::train(net, train, &stats, opts, &self.name(), progress)?;
        self.fitted = Some((net, stats));
        Ok(())
    }

    fn predict(&self, f: &Features) -> Vec<f32> {
        learned::predict(self.fitted.as_ref(), f)
    }
}
