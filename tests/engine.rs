//! The CXA engine against a naive reference forward pass written from the
//! architecture's definition (no cache, full causal decoder recomputed each
//! step), for every fusion variant; int8 against f32; the model file's checks.

use std::collections::BTreeMap;

use egonav::model::arch::sinusoid;
use egonav::model::{Fusion, Modality, ModelFile, ModelSpec, Norm, Output, PosEncoding, Tensor};
use egonav::predict::engine::{Engine, Precision, kernels};
use egonav::predict::{ModelInput, Path, Predictor};

fn small(fusion: Fusion, modalities: Vec<Modality>, pos: PosEncoding) -> ModelSpec {
    ModelSpec {
        d_model: 32,
        ff: 48,
        heads: 4,
        enc_layers: 2,
        dec_layers: 2,
        t_obs: 3,
        t_pred: 7,
        modalities,
        fusion,
        pos,
        code_dim: 40,
        output: Output::Absolute,
    }
}

fn input(spec: &ModelSpec) -> ModelInput {
    let mut rng = egonav::model::random::SplitMix(99);
    let mut m = ModelInput::zeroed(spec.t_obs as usize, spec.t_pred as usize, 0.5);
    for t in 0..m.t_obs {
        let a = 0.1 * t as f32;
        m.y[t] = [
            0.05 * t as f32,
            0.01,
            0.6 * t as f32,
            0.0,
            (a / 2.0).sin(),
            0.0,
            (a / 2.0).cos(),
        ];
        m.keypoints[t].iter_mut().for_each(|v| *v = rng.unit());
        m.centers[t].iter_mut().for_each(|v| *v = rng.unit());
        m.boxes[t].iter_mut().for_each(|v| *v = rng.unit());
    }
    let mut codes = [[0f32; egonav::frame::MAX_CODE]; egonav::predict::MAX_OBS];
    codes.iter_mut().flatten().for_each(|v| *v = rng.unit());
    m.semantics = Some(codes);
    m.depth = Some(codes);
    m.code_dim = spec.code_dim as usize;
    m.goal = Some([-2.0, 9.0]);
    m
}

#[test]
fn a_goal_aware_model_reads_the_goal_and_says_so() {
    let spec = small(
        Fusion::Cxa,
        vec![Modality::Pose, Modality::Goal],
        PosEncoding::Sinusoidal,
    );
    let m = model(&spec, 7);
    let mut e = Engine::new(&m, Precision::F32, kernels::detect()).unwrap();
    let mut inp = input(&spec);
    let (mut left, mut right, mut none) = (Path::default(), Path::default(), Path::default());
    e.predict(&inp, &mut left).unwrap();
    inp.goal = Some([6.0, 4.0]);
    e.predict(&inp, &mut right).unwrap();
    inp.goal = None;
    e.predict(&inp, &mut none).unwrap();
    assert!(left.toward_goal && right.toward_goal && !none.toward_goal);
    assert!(
        max_rel_err(&left, right.poses()) > 1e-3,
        "the goal changed nothing"
    );
    // A model without the goal stream never claims the goal.
    let plain = model(
        &small(Fusion::Cxa, vec![Modality::Pose], PosEncoding::Sinusoidal),
        7,
    );
    let mut e = Engine::new(&plain, Precision::F32, kernels::detect()).unwrap();
    inp.goal = Some([6.0, 4.0]);
    e.predict(&inp, &mut none).unwrap();
    assert!(!none.toward_goal);
}

/// A model with non-trivial normalisation and LayerNorm parameters.
fn model(spec: &ModelSpec, seed: u64) -> ModelFile {
    let mut m = ModelFile::random(spec, seed);
    let mut rng = egonav::model::random::SplitMix(seed + 1);
    for (name, t) in m.tensors.iter_mut() {
        if let Tensor::F32 { data, .. } = t
            && name.ends_with(".g")
        {
            data.iter_mut().for_each(|v| *v = 1.0 + 0.2 * rng.unit());
        }
    }
    m.norm_y = Norm {
        mean: vec![0.1, 0.0, 1.0, 0.0, 0.0, 0.0, 0.9],
        std: vec![0.5, 0.1, 1.5, 0.1, 0.2, 0.1, 0.1],
    };
    for n in &mut m.norm {
        n.mean.iter_mut().for_each(|v| *v = 0.1 * rng.unit());
        n.std.iter_mut().for_each(|v| *v = 1.0 + 0.5 * rng.unit());
    }
    m
}

// ---- the reference: plain vectors, no buffers, no cache ----

type Mat = Vec<Vec<f32>>;

struct Ref<'a> {
    m: &'a ModelFile,
}

impl Ref<'_> {
    fn t(&self, name: &str) -> &[f32] {
        match &self.m.tensors[name] {
            Tensor::F32 { data, .. } => data,
            Tensor::I8 { .. } => panic!("reference runs on f32 files"),
        }
    }
    fn linear(&self, name: &str, x: &Mat) -> Mat {
        let w = self.t(&format!("{name}.w"));
        let b = self.t(&format!("{name}.b"));
        let cols = x[0].len();
        x.iter()
            .map(|r| {
                (0..b.len())
                    .map(|o| b[o] + (0..cols).map(|c| w[o * cols + c] * r[c]).sum::<f32>())
                    .collect()
            })
            .collect()
    }
    fn ln(&self, name: &str, x: &Mat) -> Mat {
        let (g, b) = (self.t(&format!("{name}.g")), self.t(&format!("{name}.b")));
        x.iter()
            .map(|r| {
                let n = r.len() as f32;
                let mean = r.iter().sum::<f32>() / n;
                let var = r.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / n;
                r.iter()
                    .enumerate()
                    .map(|(j, v)| (v - mean) / (var + 1e-5).sqrt() * g[j] + b[j])
                    .collect()
            })
            .collect()
    }
    fn mha(&self, name: &str, xq: &Mat, xkv: &Mat, causal: bool) -> Mat {
        let (q, k, v) = (
            self.linear(&format!("{name}.q"), xq),
            self.linear(&format!("{name}.k"), xkv),
            self.linear(&format!("{name}.v"), xkv),
        );
        let d = q[0].len();
        let heads = self.m.spec.heads as usize;
        let dh = d / heads;
        let mut out = vec![vec![0f32; d]; xq.len()];
        for (i, qi) in q.iter().enumerate() {
            for h in 0..heads {
                let n = if causal { i + 1 } else { k.len() };
                let s: Vec<f32> = (0..n)
                    .map(|j| {
                        (0..dh)
                            .map(|c| qi[h * dh + c] * k[j][h * dh + c])
                            .sum::<f32>()
                            / (dh as f32).sqrt()
                    })
                    .collect();
                let mx = s.iter().cloned().fold(f32::MIN, f32::max);
                let e: Vec<f32> = s.iter().map(|x| (x - mx).exp()).collect();
                let z: f32 = e.iter().sum();
                for c in 0..dh {
                    out[i][h * dh + c] = (0..n).map(|j| e[j] / z * v[j][h * dh + c]).sum();
                }
            }
        }
        self.linear(&format!("{name}.o"), &out)
    }
    fn add(a: &Mat, b: &Mat) -> Mat {
        a.iter()
            .zip(b)
            .map(|(x, y)| x.iter().zip(y).map(|(p, q)| p + q).collect())
            .collect()
    }
    fn ff(&self, l: &str, x: &Mat) -> Mat {
        let h: Mat = self
            .linear(&format!("{l}.ff1"), x)
            .into_iter()
            .map(|r| r.into_iter().map(|v| v.max(0.0)).collect())
            .collect();
        self.linear(&format!("{l}.ff2"), &h)
    }
    fn pos(&self, name: &str, n: usize) -> Mat {
        let d = self.m.spec.d_model as usize;
        match self.m.spec.pos {
            PosEncoding::Sinusoidal => (0..n)
                .map(|t| (0..d).map(|i| sinusoid(t, i, d)).collect())
                .collect(),
            PosEncoding::Learned => self.t(name).chunks(d).take(n).map(|c| c.to_vec()).collect(),
        }
    }
    fn encode(&self, s: &str, x: Mat) -> Mat {
        let p = self.pos(&format!("{s}.pos"), x.len());
        let mut e = Self::add(&self.linear(&format!("{s}.embed"), &x), &p);
        for i in 0..self.m.spec.enc_layers {
            let l = format!("{s}.l{i}");
            e = Self::add(
                &e,
                &self.mha(
                    &format!("{l}.attn"),
                    &self.ln(&format!("{l}.ln1"), &e),
                    &self.ln(&format!("{l}.ln1"), &e),
                    false,
                ),
            );
            e = Self::add(&e, &self.ff(&l, &self.ln(&format!("{l}.ln2"), &e)));
        }
        self.ln(&format!("{s}.ln"), &e)
    }
    fn predict(&self, input: &ModelInput) -> Vec<[f32; 7]> {
        let spec = &self.m.spec;
        let t_obs = spec.t_obs as usize;
        let norm = |x: &[f32], n: &Norm| -> Vec<f32> {
            x.iter()
                .zip(&n.mean)
                .zip(&n.std)
                .map(|((v, m), s)| (v - m) / s)
                .collect()
        };
        let y: Mat = (0..t_obs)
            .map(|t| norm(&input.y[t], &self.m.norm_y))
            .collect();
        let mut streams = vec![self.encode("y", y)];
        for (i, md) in spec.modalities.iter().enumerate() {
            let k = spec.code_dim as usize;
            let x: Mat = (0..t_obs)
                .map(|t| {
                    let raw: Vec<f32> = match md {
                        Modality::Center => input.centers[t].to_vec(),
                        Modality::Box => input.boxes[t].to_vec(),
                        Modality::Pose => input.keypoints[t].to_vec(),
                        Modality::Semantics => input.semantics.as_ref().unwrap()[t][..k].to_vec(),
                        Modality::Depth => input.depth.as_ref().unwrap()[t][..k].to_vec(),
                        Modality::Goal => egonav::io::goal_row(&input.y[t], input.goal).to_vec(),
                    };
                    norm(&raw, &self.m.norm[i])
                })
                .collect();
            streams.push(self.encode(md.name(), x));
        }
        let fused = match spec.fusion {
            Fusion::Cxa => {
                let mut f = streams[0].clone();
                for (i, md) in spec.modalities.iter().enumerate() {
                    let q = self.ln(&format!("fuse.{}.ln", md.name()), &f);
                    f = Self::add(
                        &f,
                        &self.mha(
                            &format!("fuse.{}.attn", md.name()),
                            &q,
                            &streams[i + 1],
                            false,
                        ),
                    );
                }
                f
            }
            Fusion::AvgPool => (0..t_obs)
                .map(|t| {
                    (0..streams[0][0].len())
                        .map(|j| {
                            streams.iter().map(|s| s[t][j]).sum::<f32>() / streams.len() as f32
                        })
                        .collect()
                })
                .collect(),
            Fusion::MaxPool => (0..t_obs)
                .map(|t| {
                    (0..streams[0][0].len())
                        .map(|j| streams.iter().map(|s| s[t][j]).fold(f32::MIN, f32::max))
                        .collect()
                })
                .collect(),
            Fusion::Linear => {
                let cat: Mat = (0..t_obs)
                    .map(|t| streams.iter().flat_map(|s| s[t].clone()).collect())
                    .collect();
                self.linear("fuse.lin", &cat)
                    .into_iter()
                    .map(|r| r.into_iter().map(|v| v.max(0.0)).collect())
                    .collect()
            }
        };
        let mut tokens: Mat = vec![norm(&input.y[t_obs - 1], &self.m.norm_y)];
        let mut out = Vec::new();
        for step in 0..spec.t_pred as usize {
            let p = self.pos("dec.pos", tokens.len());
            let mut x = Self::add(&self.linear("dec.embed", &tokens), &p);
            for i in 0..spec.dec_layers {
                let l = format!("dec.l{i}");
                let h = self.ln(&format!("{l}.ln1"), &x);
                x = Self::add(&x, &self.mha(&format!("{l}.self"), &h, &h, true));
                x = Self::add(
                    &x,
                    &self.mha(
                        &format!("{l}.cross"),
                        &self.ln(&format!("{l}.ln2"), &x),
                        &fused,
                        false,
                    ),
                );
                x = Self::add(&x, &self.ff(&l, &self.ln(&format!("{l}.ln3"), &x)));
            }
            let last = self.ln("dec.ln", &vec![x[step].clone()]);
            let mut o = self.linear("dec.head", &last).remove(0);
            if spec.output == Output::CvResidual {
                // Previous token + the last observed step in x-z + head.
                let prev = tokens[step].clone();
                for j in 0..7 {
                    let step_cv = if j == 0 || j == 2 {
                        (input.y[t_obs - 1][j] - input.y[t_obs - 2][j]) / self.m.norm_y.std[j]
                    } else {
                        0.0
                    };
                    o[j] += prev[j] + step_cv;
                }
            }
            tokens.push(o.clone());
            let mut pose = [0f32; 7];
            for j in 0..7 {
                pose[j] = o[j] * self.m.norm_y.std[j] + self.m.norm_y.mean[j];
            }
            let qn = pose[3..].iter().map(|v| v * v).sum::<f32>().sqrt()
                * if pose[6] < 0.0 { -1.0 } else { 1.0 };
            pose[3..].iter_mut().for_each(|v| *v /= qn);
            out.push(pose);
        }
        out
    }
}

fn max_rel_err(a: &Path, b: &[[f32; 7]]) -> f32 {
    let mut worst = 0f32;
    for (p, q) in a.poses().iter().zip(b) {
        for j in 0..7 {
            worst = worst.max((p[j] - q[j]).abs() / (q[j].abs().max(0.1)));
        }
    }
    worst
}

#[test]
fn f32_engine_equals_the_reference_for_every_fusion_position_encoding_and_output() {
    let cases = [
        (Fusion::Cxa, vec![Modality::Pose, Modality::Semantics]),
        (Fusion::Cxa, vec![Modality::Box, Modality::Depth]),
        (Fusion::Cxa, vec![]),
        (Fusion::AvgPool, vec![Modality::Center, Modality::Semantics]),
        (Fusion::MaxPool, vec![Modality::Pose, Modality::Depth]),
        (Fusion::Linear, vec![Modality::Pose, Modality::Semantics]),
        (Fusion::Cxa, vec![Modality::Pose, Modality::Goal]),
    ];
    let outputs = [Output::Absolute, Output::CvResidual];
    for (pos, output) in [PosEncoding::Sinusoidal, PosEncoding::Learned]
        .into_iter()
        .zip(outputs)
    {
        for (fusion, mods) in &cases {
            let spec = ModelSpec {
                output,
                ..small(*fusion, mods.clone(), pos)
            };
            let m = model(&spec, 5);
            let inp = input(&spec);
            let want = Ref { m: &m }.predict(&inp);
            for ks in kernels::available() {
                let mut e = Engine::new(&m, Precision::F32, ks).unwrap();
                let mut out = Path::default();
                e.predict(&inp, &mut out).unwrap();
                assert_eq!(out.len, 7);
                let err = max_rel_err(&out, &want);
                assert!(
                    err < 1e-4,
                    "{fusion:?} {mods:?} {pos:?} {output:?} kernels {}: relative error {err}",
                    ks.name
                );
            }
        }
    }
}

#[test]
fn int8_engine_is_the_same_on_every_kernel_and_close_to_f32() {
    let spec = small(
        Fusion::Cxa,
        vec![Modality::Pose, Modality::Semantics],
        PosEncoding::Sinusoidal,
    );
    let m = model(&spec, 11);
    let q = m.quantized();
    let inp = input(&spec);
    let mut f = Engine::new(&m, Precision::F32, kernels::SCALAR).unwrap();
    let mut a = Path::default();
    f.predict(&inp, &mut a).unwrap();
    let mut reference: Option<Path> = None;
    for ks in kernels::available() {
        let mut e = Engine::new(&q, Precision::Int8, ks).unwrap();
        let mut b = Path::default();
        e.predict(&inp, &mut b).unwrap();
        // Integer products are exact and the f32 epilogue is shared: bit for bit.
        match &reference {
            None => reference = Some(b),
            Some(r) => assert_eq!(r, &b, "int8 output differs on kernels {}", ks.name),
        }
        assert!(
            e.weight_bytes() * 3 < f.weight_bytes(),
            "int8 weights {} vs f32 {}",
            e.weight_bytes(),
            f.weight_bytes()
        );
    }
    let b = reference.unwrap();
    let (mut err2, mut mag2) = (0f32, 0f32);
    for (p, r) in b.poses().iter().zip(a.poses()) {
        for j in 0..3 {
            err2 += (p[j] - r[j]).powi(2);
            mag2 += (r[j] - inp.y[2][j]).powi(2);
        }
    }
    let rel = (err2 / mag2).sqrt();
    println!("int8 vs f32: relative RMS position error {rel:.4}");
    // A gross int8 bug (scale, sign, padding) gives errors of order 1. Random,
    // untrained weights at d 32 amplify quantisation noise (measured here: 0.085
    // at d 32, 0.053 at d 128, 0.044 at d 256); the accuracy bar for a trained
    // model is the evaluation's E-MSE, not this.
    assert!(rel < 0.15, "int8 vs f32 relative RMS position error {rel}");
}

/// Two cores for one prediction: every kernel set, both precisions, a model
/// wide enough that its matrices and its encoder attention heads are split
/// (d 512) and with small matrices that are not (the embeddings).
#[test]
fn two_cores_give_the_one_core_result() {
    let spec = ModelSpec {
        d_model: 512,
        ff: 512,
        enc_layers: 1,
        dec_layers: 1,
        ..small(Fusion::Cxa, vec![Modality::Pose], PosEncoding::Sinusoidal)
    };
    let m = model(&spec, 21);
    let q = m.quantized();
    let inp = input(&spec);
    let other = 0;
    for ks in kernels::available() {
        for (file, prec) in [(&m, Precision::F32), (&q, Precision::Int8)] {
            let mut one = Engine::new(file, prec, ks).unwrap();
            let mut two = Engine::new(file, prec, ks).unwrap();
            two.split_onto(Some(other)).unwrap();
            two.split_strict();
            assert_eq!(two.split().map(|s| s.0), Some(other));
            assert!(two.describe().contains("2 cores"), "{}", two.describe());
            let (mut a, mut b) = (Path::default(), Path::default());
            one.predict(&inp, &mut a).unwrap();
            // Several predictions: the worker parks and wakes between them.
            for round in 0..3 {
                if round == 2 {
                    std::thread::sleep(std::time::Duration::from_millis(5));
                }
                b = Path::default();
                two.predict(&inp, &mut b).unwrap();
            }
            assert_eq!(b.len, 7);
            match prec {
                Precision::Int8 => assert_eq!(a, b, "int8 on {}: two cores differ", ks.name),
                Precision::F32 => {
                    for (p, r) in b.poses().iter().zip(a.poses()) {
                        for j in 0..7 {
                            assert!(
                                (p[j] - r[j]).abs() <= 1e-6,
                                "f32 on {}: {p:?} vs {r:?}",
                                ks.name
                            );
                        }
                    }
                }
            }
            // And back to one core.
            two.split_onto(None).unwrap();
            assert!(two.split().is_none());
            let mut c = Path::default();
            two.predict(&inp, &mut c).unwrap();
            assert_eq!(a, c, "{prec:?} on {} after leaving the split", ks.name);
        }
    }
}

/// The worker's protocol: every chunk of every step runs exactly once, the
/// pieces of `range` tile the rows, and a panicking chunk fails the step
/// instead of hanging it.
#[test]
fn worker_runs_every_chunk_once_and_reports_a_panic() {
    use egonav::predict::engine::split::{Worker, range};
    use std::sync::atomic::{AtomicUsize, Ordering::SeqCst};
    let w = Worker::start(0).unwrap();
    for step in 0..2000usize {
        let chunks = 1 + step % 17;
        let hits: Vec<AtomicUsize> = (0..chunks).map(|_| AtomicUsize::new(0)).collect();
        let parts = [AtomicUsize::new(0), AtomicUsize::new(0)];
        w.join(chunks, &|c, p| {
            hits[c].fetch_add(1, SeqCst);
            parts[p].fetch_add(1, SeqCst);
        });
        assert!(hits.iter().all(|h| h.load(SeqCst) == 1), "step {step}");
        assert_eq!(parts[0].load(SeqCst) + parts[1].load(SeqCst), chunks);
        let n = 100 + step % 900;
        let mut next = 0;
        for c in 0..chunks {
            let (a, b) = range(n, chunks, c, 16);
            assert!(
                a == next && b >= a && (b == n || b % 16 == 0),
                "{n} {chunks} {c}: {a}..{b}"
            );
            next = b;
        }
        assert_eq!(next, n);
    }
    // Whichever part takes chunk 0 waits for the other part to take one:
    // both threads run chunks of one step (no timing involved).
    let seen = [AtomicUsize::new(0), AtomicUsize::new(0)];
    w.join(4, &|c, p| {
        seen[p].fetch_add(1, SeqCst);
        if c == 0 {
            while seen[1 - p].load(SeqCst) == 0 {
                std::hint::spin_loop();
            }
        }
    });
    assert!(
        seen.iter().all(|s| s.load(SeqCst) > 0),
        "both parts ran chunks"
    );
    // One chunk failing, on whichever thread took it; then every chunk
    // failing (this thread's first among them).
    for bad in [Some(5), None] {
        let w = Worker::start(0).unwrap();
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            w.join(8, &|c, _| {
                assert!(bad.is_some_and(|b| c != b), "chunk {c} fails");
            })
        }));
        assert!(r.is_err(), "a failed chunk must fail the step ({bad:?})");
    }
}

/// A worker late with its chunk (here: it sleeps) `STRIKES` times in a row
/// sends the engine back to one core for a while: the next step runs here, as
/// one piece. Fewer late steps keep the split (an interrupt now and then on a
/// quiet machine).
#[test]
fn a_late_worker_sends_the_engine_back_to_one_core() {
    use egonav::predict::engine::split::{Exec, PerPart, STRIKES, Worker};
    use std::sync::atomic::{AtomicUsize, Ordering::SeqCst};
    let mut ex = Exec::new(kernels::detect());
    ex.worker = Some(Worker::start(0).unwrap());
    // Each part's state is its own number.
    let mut per = PerPart::new(0usize, 1usize);
    for strike in 1..=STRIKES {
        let seen = [AtomicUsize::new(0), AtomicUsize::new(0)];
        ex.run(4, &mut per, |c, chunks, who| {
            // Still split: the earlier late steps did not bench the worker.
            assert_eq!(chunks, 4, "strike {strike}");
            let p = *who;
            seen[p].fetch_add(1, SeqCst);
            if c == 0 {
                while seen[1 - p].load(SeqCst) == 0 {
                    std::hint::spin_loop();
                }
            }
            if p == 1 {
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
        });
        assert_eq!(ex.late(), u64::from(strike == STRIKES), "strike {strike}");
    }
    let calls = AtomicUsize::new(0);
    ex.run(4, &mut per, |c, chunks, who| {
        assert_eq!((c, chunks, *who), (0, 1, 0));
        calls.fetch_add(1, SeqCst);
    });
    assert_eq!(calls.load(SeqCst), 1);
}

/// A model too small for any step to be shared keeps to one core and says so.
#[test]
fn a_small_model_starts_no_worker() {
    let spec = small(Fusion::Cxa, vec![Modality::Pose], PosEncoding::Sinusoidal);
    let mut e = Engine::new(&model(&spec, 2), Precision::Int8, kernels::detect()).unwrap();
    e.split_onto(Some(0)).unwrap();
    assert!(e.split().is_none());
    assert!(
        e.describe().contains("1 core (no step large enough"),
        "{}",
        e.describe()
    );
}

#[test]
fn bytes_per_prediction_count_the_decoder_on_every_step() {
    let spec = small(Fusion::Cxa, vec![Modality::Pose], PosEncoding::Sinusoidal);
    let e = Engine::new(&model(&spec, 2), Precision::F32, kernels::SCALAR).unwrap();
    let (d, ff) = (32usize, 48usize);
    // Per decoder layer and step: self q k v o, cross q o (d×d), ff1 (ff×d),
    // ff2 (d×ff, K padded to 64); the start-token embedding (d×32) and the
    // head (7×d).
    let layer = 6 * d * d + ff * d + d * 64;
    let step = 2 * layer + d * 32 + 7 * d;
    assert_eq!(e.bytes_per_prediction(), e.weight_bytes() + 6 * step * 4);
    let mut e = e;
    let mut out = Path::default();
    e.predict(&input(&spec), &mut out).unwrap();
    let t = e.timing();
    assert!(
        t.encoder > std::time::Duration::ZERO && t.decoder > std::time::Duration::ZERO,
        "{t:?}"
    );
}

#[test]
fn a_model_needing_scene_codes_refuses_input_without_them() {
    let spec = small(
        Fusion::Cxa,
        vec![Modality::Semantics],
        PosEncoding::Sinusoidal,
    );
    let mut e = Engine::new(&model(&spec, 1), Precision::F32, kernels::detect()).unwrap();
    let mut inp = input(&spec);
    inp.semantics = None;
    let mut out = Path::default();
    assert!(e.predict(&inp, &mut out).is_err());
    assert_eq!(out.len, 0, "a failed prediction leaves no path");
}

// ---- the model file ----

#[test]
fn model_file_round_trips_and_checks_itself() {
    let spec = small(Fusion::Cxa, vec![Modality::Pose], PosEncoding::Sinusoidal);
    let m = model(&spec, 3);
    let bytes = m.to_bytes().unwrap();
    assert_eq!(ModelFile::from_bytes(&bytes, "m.egm").unwrap(), m);
    let q = m.quantized();
    assert_eq!(
        ModelFile::from_bytes(&q.to_bytes().unwrap(), "q.egm").unwrap(),
        q
    );

    let err = |b: &[u8]| ModelFile::from_bytes(b, "bad.egm").unwrap_err().to_string();
    assert!(err(b"hello").contains("bad magic"));
    let mut flipped = bytes.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x10;
    assert!(err(&flipped).contains("CRC"), "{}", err(&flipped));
    assert!(err(&bytes[..bytes.len() - 10]).contains("truncated"));
    let mut v = bytes.clone();
    v[8] = 9;
    assert!(err(&v).contains("version 9"));
}

/// Version 3 carries the scene encoders; a version 2 file (the same payload
/// without that last field) still loads, with none.
#[test]
fn model_file_carries_scene_encoders_and_reads_versions_2_and_3() {
    use egonav::model::scene::{Input, MapKind, SceneEncoder};
    let spec = small(
        Fusion::Cxa,
        vec![Modality::Pose, Modality::Semantics],
        PosEncoding::Sinusoidal,
    );
    let mut m = model(&spec, 3);
    let enc = SceneEncoder::random(Input::OneHot { classes: 5 }, 4, 2, &[4], 40, 1);
    m.scene = vec![enc.clone()];
    let back = ModelFile::from_bytes(&m.to_bytes().unwrap(), "m.egm").unwrap();
    assert_eq!(back.encoder(MapKind::Semantics), Some(&enc));
    assert_eq!(back.encoder(MapKind::Depth), None);

    // Version 4 adds the int8 dense layer (what `quantized` writes); a
    // version 3 file, with f32 encoders only, reads unchanged.
    let q = m.quantized();
    assert!(matches!(
        q.scene[0].layers.last(),
        Some(egonav::model::scene::Layer::DenseI8 { .. })
    ));
    assert_eq!(
        ModelFile::from_bytes(&q.to_bytes().unwrap(), "q.egm").unwrap(),
        q
    );
    let mut v3 = m.to_bytes().unwrap();
    v3[8..10].copy_from_slice(&3u16.to_le_bytes());
    assert_eq!(ModelFile::from_bytes(&v3, "v3.egm").unwrap(), m);

    m.scene.clear();
    let v3 = m.to_bytes().unwrap();
    // v2: version 2, payload without the trailing empty Vec (one 0 byte).
    let payload = &v3[18..v3.len() - 4];
    assert_eq!(payload.last(), Some(&0));
    let payload = &payload[..payload.len() - 1];
    let mut v2 = v3[..8].to_vec();
    v2.extend_from_slice(&2u16.to_le_bytes());
    v2.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    v2.extend_from_slice(payload);
    v2.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
    assert_eq!(ModelFile::from_bytes(&v2, "old.egm").unwrap(), m);

    // Checked against the model: a stream it has, its code width, one per kind.
    let with = |scene: Vec<SceneEncoder>| {
        let mut x = m.clone();
        x.scene = scene;
        invalid(&x)
    };
    let depth = SceneEncoder::random(
        Input::Depth {
            scale: 0.2,
            no_return: egonav::model::scene::NoReturn::Channel,
        },
        4,
        2,
        &[4],
        40,
        2,
    );
    assert!(with(vec![depth]).contains("no depth stream"));
    let narrow = SceneEncoder::random(Input::OneHot { classes: 5 }, 4, 2, &[4], 32, 1);
    assert!(with(vec![narrow]).contains("32-dim codes, the model reads 40"));
    assert!(with(vec![enc.clone(), enc.clone()]).contains("second semantics"));
    let mut broken = enc.clone();
    broken.code_dim = 41;
    assert!(with(vec![broken]).contains("scene[0]: semantics scene encoder"));
}

fn invalid(m: &ModelFile) -> String {
    ModelFile::from_bytes(&m.to_bytes().unwrap(), "x.egm")
        .unwrap_err()
        .to_string()
}

#[test]
fn model_file_validation_names_the_tensor() {
    let spec = small(Fusion::Cxa, vec![Modality::Pose], PosEncoding::Sinusoidal);
    let base = model(&spec, 3);
    let mut m = base.clone();
    m.tensors.remove("dec.l1.ff2.w");
    assert!(
        invalid(&m).contains("`dec.l1.ff2.w` missing"),
        "{}",
        invalid(&m)
    );
    let mut m = base.clone();
    m.tensors.insert(
        "y.embed.w".into(),
        Tensor::F32 {
            shape: vec![32, 6],
            data: vec![0.0; 192],
        },
    );
    assert!(
        invalid(&m).contains("`y.embed.w`: shape"),
        "{}",
        invalid(&m)
    );
    let mut m = base.clone();
    if let Some(Tensor::F32 { data, .. }) = m.tensors.get_mut("p.l0.ff1.b") {
        data[3] = f32::NAN;
    }
    assert!(
        invalid(&m).contains("`p.l0.ff1.b`: non-finite"),
        "{}",
        invalid(&m)
    );
    let mut m = base.clone();
    m.tensors.insert(
        "extra.w".into(),
        Tensor::F32 {
            shape: vec![1, 1],
            data: vec![0.0],
        },
    );
    assert!(
        invalid(&m).contains("`extra.w` is not part"),
        "{}",
        invalid(&m)
    );
    let mut m = base.quantized();
    if let Some(Tensor::I8 { data, .. }) = m.tensors.get_mut("y.l0.attn.q.w") {
        data[0] = -128;
    }
    assert!(invalid(&m).contains("-128"), "{}", invalid(&m));
    let mut m = base.clone();
    m.norm_y.std[2] = 0.0;
    assert!(invalid(&m).contains("std"), "{}", invalid(&m));
    let mut m = base.clone();
    m.spec.heads = 5;
    assert!(invalid(&m).contains("heads"), "{}", invalid(&m));
    let _: BTreeMap<String, Vec<u32>> = spec.tensor_shapes();
}

#[test]
fn paper_spec_has_the_documented_size() {
    // ~43 M parameters for d 512, FF 2048, 3 streams × 3 layers, 3 decoder layers.
    let n = ModelSpec::paper().parameters();
    assert!((43_000_000..44_500_000).contains(&n), "{n}");
}
