//! The learned baselines: each one overfits a small set of curved walks well
//! below constant velocity, and predicts finite poses of the right shape
//! whatever streams the features carry.
//! (Moved from tests/baselines.rs: the baselines are the trainer's internals.)

use crate::train::baselines::conv::ConvDeconv;
use crate::train::baselines::lstm::{LipLstm, TripleLstm};
use crate::train::baselines::{Baseline, FitOptions, score};
use crate::train::features::Features;

const T_OBS: usize = 3;
const T_PRED: usize = 7;

fn unit(state: &mut u64) -> f32 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (*state >> 40) as f32 / (1u64 << 24) as f32
}

/// `n` walks at 2 Hz along arcs of varying speed and turn rate, in the frame
/// of the first observed pose (heading about +y, quaternion w ≥ 0). Each
/// modality of `dims` carries features tied to the walk (speed, turn rate)
/// plus noise, as people and scene codes would.
fn walks(n: usize, dims: &[usize], seed: u64) -> Features {
    let mut rng = seed;
    let mut f = Features {
        n,
        t_obs: T_OBS,
        t_pred: T_PRED,
        y: Vec::new(),
        mods: vec![Vec::new(); dims.len()],
        dims: dims.to_vec(),
        target: Vec::new(),
    };
    for _ in 0..n {
        let v = 0.6 + 0.8 * unit(&mut rng);
        let w = -0.6 + 1.2 * unit(&mut rng);
        let (mut x, mut z, mut th) = (0f32, 0f32, 0f32);
        for t in 0..T_OBS + T_PRED {
            let pose = [
                x,
                0.02 * (t as f32 * 3.0).sin(),
                z,
                0.0,
                (th / 2.0).sin(),
                0.0,
                (th / 2.0).cos(),
            ];
            if t < T_OBS {
                f.y.extend_from_slice(&pose);
            } else {
                f.target.extend_from_slice(&pose);
            }
            th += w * 0.5;
            x += v * 0.5 * th.sin();
            z += v * 0.5 * th.cos();
        }
        for (m, &d) in f.mods.iter_mut().zip(dims) {
            for _ in 0..T_OBS {
                for j in 0..d {
                    let signal = if j % 2 == 0 { v } else { w };
                    m.push(signal + 0.1 * unit(&mut rng));
                }
            }
        }
    }
    f
}

/// Constant velocity, pose by pose (quaternions too; `score` renormalises):
/// the floor a learned baseline must beat on arcs.
fn constant_velocity(f: &Features) -> Vec<f32> {
    let mut out = Vec::new();
    for i in 0..f.n {
        let last = &f.y[(i * T_OBS + T_OBS - 1) * 7..][..7];
        let prev = &f.y[(i * T_OBS + T_OBS - 2) * 7..][..7];
        for k in 1..=T_PRED {
            out.extend((0..7).map(|j| last[j] + k as f32 * (last[j] - prev[j])));
        }
    }
    out
}

fn overfits(mut b: impl Baseline, epochs: usize, lr: f64) {
    let f = walks(32, &[10], 7);
    let floor = score(&constant_velocity(&f), &f).e_mse;
    let mut lines = 0;
    b.fit(
        &f,
        &FitOptions {
            epochs,
            batch: 8,
            lr,
            seed: 3,
        },
        &mut |_| lines += 1,
    )
    .unwrap();
    assert_eq!(lines, epochs, "one progress line per epoch");
    let pred = b.predict(&f);
    let e = score(&pred, &f).e_mse;
    eprintln!("{}: E-MSE {e:.5} vs constant velocity {floor:.5}", b.name());
    assert!(
        e < 0.3 * floor,
        "{}: E-MSE {e} not well below constant velocity ({floor})",
        b.name()
    );
}

#[test]
fn conv_deconv_overfits() {
    overfits(ConvDeconv::new(&[8, 16]), 150, 3e-3);
}

#[test]
fn triple_lstm_overfits() {
    overfits(TripleLstm::new(16), 150, 1e-2);
}

#[test]
fn lip_lstm_overfits() {
    overfits(LipLstm::new(16), 150, 1e-2);
}

/// Fits briefly on features with `dims` modalities and predicts unseen ones.
fn shapes(mut b: impl Baseline) {
    for dims in [&[][..], &[10], &[20, 6], &[10, 6, 5]] {
        let train = walks(6, dims, 1);
        let test = walks(5, dims, 2);
        b.fit(
            &train,
            &FitOptions {
                epochs: 2,
                batch: 4,
                lr: 1e-3,
                seed: 1,
            },
            &mut |_| {},
        )
        .unwrap();
        let p = b.predict(&test);
        assert_eq!(p.len(), test.n * T_PRED * 7, "{} with {dims:?}", b.name());
        assert!(
            p.iter().all(|v| v.is_finite()),
            "{} with {dims:?}",
            b.name()
        );
        let empty = walks(0, dims, 3);
        assert!(b.predict(&empty).is_empty());
    }
}

#[test]
fn predictions_have_the_right_shape() {
    shapes(ConvDeconv::new(&[4, 8, 8]));
    shapes(TripleLstm::new(8));
    shapes(LipLstm::new(8));
}

#[test]
fn fitting_nothing_is_an_error() {
    let empty = walks(0, &[10], 1);
    assert!(
        ConvDeconv::default()
            .fit(&empty, &FitOptions::default(), &mut |_| {})
            .is_err()
    );
    assert!(
        LipLstm::default()
            .fit(&empty, &FitOptions::default(), &mut |_| {})
            .is_err()
    );
}

#[test]
#[should_panic(expected = "other streams")]
fn predicting_on_other_streams_panics() {
    let mut b = LipLstm::new(4);
    b.fit(
        &walks(4, &[10], 1),
        &FitOptions {
            epochs: 1,
            batch: 4,
            lr: 1e-3,
            seed: 1,
        },
        &mut |_| {},
    )
    .unwrap();
    b.predict(&walks(4, &[20], 1));
}

#[test]
fn unfitted_holds_the_last_pose() {
    let f = walks(3, &[], 1);
    let p = TripleLstm::new(4).predict(&f);
    let last = &f.y[(T_OBS - 1) * 7..T_OBS * 7];
    assert_eq!(&p[..7], last);
    assert_eq!(&p[6 * 7..7 * 7], last);
}

/// `TimeConv` with `Conv1d`'s weights rearranged computes `Conv1d`.
#[test]
fn time_conv_is_conv1d() {
    use crate::train::Backend;
    use crate::train::baselines::conv::TimeConv;
    use burn::module::Param;
    use burn::nn::PaddingConfig1d;
    use burn::nn::conv::Conv1dConfig;
    use burn::tensor::{Distribution, Tensor};

    let dev = Default::default();
    let (c_in, c_out, k) = (5, 4, 3);
    let conv = Conv1dConfig::new(c_in, c_out, k)
        .with_padding(PaddingConfig1d::Explicit(1, 1))
        .init::<Backend>(&dev);
    let mut tc = TimeConv::<Backend>::new(c_in, c_out, k, (1, 1), &dev);
    // [out, in, k] -> [k * in, out], kernel tap major.
    let w = conv
        .weight
        .val()
        .permute([2, 1, 0])
        .reshape([k * c_in, c_out]);
    tc.lin.weight = Param::from_tensor(w);
    // A fresh Param: cloning a lazy one may initialise it anew.
    tc.lin.bias = conv.bias.as_ref().map(|b| Param::from_tensor(b.val()));
    let x = Tensor::<Backend, 3>::random([2, 3, c_in], Distribution::Normal(0.0, 1.0), &dev);
    let want = conv.forward(x.clone().swap_dims(1, 2)).swap_dims(1, 2);
    let got = tc.forward(x);
    assert_eq!(got.dims(), [2, 3, c_out]);
    let err: f32 = (got - want).abs().max().into_scalar();
    assert!(err < 1e-5, "max difference {err}");
}
