//! The two LSTM encoder-decoder baselines.
//!
//! - **Triple-Stream LSTM**: one LSTM encoder per stream — Y, the first
//!   modality (people in the paper's runs), the rest (scene) — at most three;
//!   a fourth or later modality is concatenated per tick onto the third
//!   stream. The encoders' final hidden states are merged by one fully
//!   connected layer and their cell states by another; the pair initialises
//!   the decoder.
//! - **LIP-LSTM** (Qiu et al. 2021): Y and every modality concatenated per
//!   tick into one LSTM encoder whose final state initialises the decoder.
//!
//! Both decode the 7 future steps greedily and autoregressively, in training
//! as in inference: each step is fed its previous output, the first the last
//! observed pose (zero displacement). A linear head on the decoder's hidden
//! state gives the step's *increment*, added to the previous output
//! (normalised displacement from the last observed pose), so the decoder
//! learns velocities rather than positions. On the overfit test (4 seeds)
//! this ended ~2.5× lower than regressing the displacement directly for
//! LIP-LSTM and level for the Triple-Stream LSTM.

use burn::module::Module;
use burn::nn::{Linear, LinearConfig, Lstm, LstmConfig, LstmState};
use burn::tensor::backend::Backend as BackendT;
use burn::tensor::{Tensor, TensorData};

use super::learned::{self, Net, Stats, stream_dims};
use super::{Baseline, FitOptions};
use crate::train::features::Features;
use crate::train::{AutodiffBackend, Backend};

fn lstm<B: BackendT>(i: usize, h: usize, dev: &B::Device) -> Lstm<B> {
    LstmConfig::new(i, h, true).init(dev)
}

/// The decoder shared by both baselines.
#[derive(Module, Debug)]
pub(crate) struct Decoder<B: BackendT> {
    pub lstm: Lstm<B>,
    pub head: Linear<B>,
    /// The normalised zero displacement (the last observed pose), `[7]`.
    pub start: Tensor<B, 1>,
    pub t_pred: usize,
}

impl<B: BackendT> Decoder<B> {
    fn new(hidden: usize, s: &Stats, dev: &B::Device) -> Self {
        let z: Vec<f32> = (0..7).map(|k| -s.disp.mean[k] / s.disp.std[k]).collect();
        Decoder {
            lstm: lstm(7, hidden, dev),
            head: LinearConfig::new(hidden, 7).init(dev),
            start: Tensor::from_data(TensorData::new(z, [7]), dev),
            t_pred: s.t_pred,
        }
    }

    /// `[batch, t_pred, 7]` normalised displacements from the initial state.
    fn forward(&self, mut state: LstmState<B, 2>) -> Tensor<B, 3> {
        let b = state.hidden.dims()[0];
        let mut prev = self.start.clone().reshape([1, 1, 7]).repeat_dim(0, b);
        let mut outs = Vec::with_capacity(self.t_pred);
        for _ in 0..self.t_pred {
            let (_, next) = self.lstm.forward(prev.clone(), Some(state));
            let o = prev + self.head.forward(next.hidden.clone()).reshape([b, 1, 7]);
            state = next;
            outs.push(o.clone());
            prev = o;
        }
        Tensor::cat(outs, 1)
    }
}

/// Y, the first modality, the rest concatenated: at most three streams.
fn triple<B: BackendT>(inputs: &[Tensor<B, 3>]) -> Vec<Tensor<B, 3>> {
    let mut s: Vec<Tensor<B, 3>> = inputs.iter().take(2).cloned().collect();
    if inputs.len() > 2 {
        s.push(Tensor::cat(inputs[2..].to_vec(), 2));
    }
    s
}

#[derive(Module, Debug)]
pub(crate) struct TripleNet<B: BackendT> {
    pub enc: Vec<Lstm<B>>,
    pub(crate) fc_h: Linear<B>,
    pub(crate) fc_c: Linear<B>,
    pub dec: Decoder<B>,
}

impl<B: BackendT> TripleNet<B> {
    pub(crate) fn new(dims: &[usize], hidden: usize, s: &Stats, dev: &B::Device) -> Self {
        let mut streams: Vec<usize> = dims.iter().take(2).copied().collect();
        if dims.len() > 2 {
            streams.push(dims[2..].iter().sum());
        }
        let merged = hidden * streams.len();
        TripleNet {
            enc: streams.iter().map(|&d| lstm(d, hidden, dev)).collect(),
            fc_h: LinearConfig::new(merged, hidden).init(dev),
            fc_c: LinearConfig::new(merged, hidden).init(dev),
            dec: Decoder::new(hidden, s, dev),
        }
    }
}

impl<B: BackendT> Net<B> for TripleNet<B> {
    fn forward(&self, inputs: &[Tensor<B, 3>]) -> Tensor<B, 3> {
        let (hs, cs): (Vec<_>, Vec<_>) = self
            .enc
            .iter()
            .zip(triple(inputs))
            .map(|(l, x)| {
                let (_, st) = l.forward(x, None);
                (st.hidden, st.cell)
            })
            .unzip();
        let h = self.fc_h.forward(Tensor::cat(hs, 1));
        let c = self.fc_c.forward(Tensor::cat(cs, 1));
        self.dec.forward(LstmState::new(c, h))
    }
}

#[derive(Module, Debug)]
pub(crate) struct LipNet<B: BackendT> {
    pub enc: Lstm<B>,
    pub dec: Decoder<B>,
}

impl<B: BackendT> LipNet<B> {
    pub(crate) fn new(dims: &[usize], hidden: usize, s: &Stats, dev: &B::Device) -> Self {
        LipNet {
            enc: lstm(dims.iter().sum(), hidden, dev),
            dec: Decoder::new(hidden, s, dev),
        }
    }
}

impl<B: BackendT> Net<B> for LipNet<B> {
    fn forward(&self, inputs: &[Tensor<B, 3>]) -> Tensor<B, 3> {
        let (_, st) = self.enc.forward(Tensor::cat(inputs.to_vec(), 2), None);
        self.dec.forward(st)
    }
}

/// A baseline around one of the LSTM nets: the same fit and predict, only
/// the network differs.
macro_rules! lstm_baseline {
    ($(#[$doc:meta])* $name:ident, $net:ident, $label:literal) => {
        $(#[$doc])*
        pub struct $name {
            pub hidden: usize,
            fitted: Option<($net<Backend>, Stats)>,
        }

        impl $name {
            pub(crate) fn new(hidden: usize) -> Self {
                $name { hidden, fitted: None }
            }
        }

        impl Default for $name {
            fn default() -> Self {
                $name::new(128)
            }
        }

        impl Baseline for $name {
            fn name(&self) -> String {
                $label.into()
            }

            fn fit(
                &mut self,
                train: &Features,
                opts: &FitOptions,
                progress: &mut dyn FnMut(&str),
            ) -> Result<(), String> {
                let dev = Default::default();
                <AutodiffBackend as BackendT>::seed(&dev, opts.seed);
                let stats = Stats::of(train);
                let net = $net::<AutodiffBackend>::new(&stream_dims(train), self.hidden, &stats, &dev);
                let net = learned::train(net, train, &stats, opts, &self.name(), progress)?;
                self.fitted = Some((net, stats));
                Ok(())
            }

            fn predict(&self, f: &Features) -> Vec<f32> {
                learned::predict(self.fitted.as_ref(), f)
            }
        }
    };
}

lstm_baseline!(
    /// The Triple-Stream LSTM baseline.
    TripleLstm,
    TripleNet,
    "Triple-Stream LSTM"
);
lstm_baseline!(
    /// The LIP-LSTM baseline.
    LipLstm,
    LipNet,
    "LIP-LSTM"
);
