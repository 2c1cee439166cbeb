//! The scene autoencoders: the runtime encoder computes what burn trained,
//! refuses what it cannot encode, allocates nothing, and the codes carry the
//! map (reconstruction beats a per-cell baseline by a margin: 3 points of
//! pixel accuracy, 15% of depth error; measured 94.5% vs 82.0% and 0.42 m vs
//! 0.79 m on the rendered maps).
#![cfg(feature = "train")]

mod common;

use std::path::Path;

use egonav::data::{SceneSeq, Split};
use egonav::frame::{DEPTH_NONE, SceneMap, SemanticClass, TrackState};
use egonav::model::random::SplitMix;
use egonav::model::scene::{EncoderScratch, Input, Layer, MapKind, NoReturn, SceneEncoder};
use egonav::sim::camera::{Agent, Layout, MAP_H, MAP_W, Wearer, render_maps};
use egonav::train::scene_ae::{
    AeConfig, AeTrainer, Recon, distinct_maps, encode_samples, per_cell_baseline,
};

// Counts allocations per thread, for the allocation-free encode.
#[global_allocator]
static GLOBAL: common::counting::ThreadCounting = common::counting::ThreadCounting;

/// Rendered maps of random corridors with pillars and people: (semantics, depth).
fn rendered(n: usize, seed: u64) -> (Vec<SceneMap>, Vec<SceneMap>) {
    let cam = egonav::frame::Camera::default();
    let mut rng = SplitMix(seed);
    let (mut sem, mut dep) = (Vec::new(), Vec::new());
    for _ in 0..n {
        let half = 1.5 + 2.5 * (rng.unit() + 1.0) / 2.0;
        let mut walls = vec![[-half, -5.0, -half, 40.0], [half, -5.0, half, 40.0]];
        if rng.unit() > 0.3 {
            let z = 6.0 + 10.0 * (rng.unit() + 1.0);
            walls.push([-half, z, half, z]);
        }
        let pillars = (0..(rng.next_u64() % 3))
            .map(|_| [half * 0.8 * rng.unit(), 4.0 + 8.0 * (rng.unit() + 1.0), 0.3])
            .collect();
        let agents: Vec<Agent> = (0..(rng.next_u64() % 4))
            .map(|id| Agent {
                id: id as u32,
                x: half * 0.8 * rng.unit(),
                z: 2.0 + 5.0 * (rng.unit() + 1.0),
                heading: 0.0,
                phase: 0.0,
                radius: 0.25,
            })
            .collect();
        let wearer = Wearer {
            x: half * 0.5 * rng.unit(),
            z: 0.0,
            heading: 0.5 * rng.unit(),
            bob: 0.0,
        };
        let (s, d) = render_maps(
            &cam,
            &wearer.pose(TrackState::Tracking),
            &Layout { walls, pillars },
            &agents,
        );
        sem.push(s);
        dep.push(d);
    }
    (sem, dep)
}

/// Uniformly random cells (the encoder must agree on any valid map).
fn noise(kind: MapKind, n: usize, seed: u64) -> Vec<SceneMap> {
    let mut rng = SplitMix(seed);
    (0..n)
        .map(|_| {
            let mut cells = heapless::Vec::new();
            for _ in 0..MAP_W as usize * MAP_H as usize {
                let v = rng.next_u64();
                let c = match kind {
                    MapKind::Semantics => (v % SemanticClass::COUNT as u64) as u8,
                    MapKind::Depth if v.is_multiple_of(5) => DEPTH_NONE,
                    MapKind::Depth => (v % 255) as u8,
                };
                cells.push(c).unwrap();
            }
            SceneMap {
                width: MAP_W,
                height: MAP_H,
                cells,
            }
        })
        .collect()
}

fn small(kind: MapKind) -> AeConfig {
    // Narrow channels and code: the tests check the arithmetic, not capacity.
    AeConfig {
        channels: vec![8, 16, 16],
        code_dim: 96,
        hidden: 128,
        batch: 16,
        lr: 3e-3,
        ..AeConfig::new(kind, MAP_W, MAP_H)
    }
}

fn refs(v: &[SceneMap]) -> Vec<&SceneMap> {
    v.iter().collect()
}

#[test]
fn runtime_encoder_computes_the_burn_codes() {
    let (sem, dep) = rendered(32, 1);
    for (kind, maps, input) in [
        (MapKind::Semantics, &sem, None),
        (MapKind::Depth, &dep, None),
        (
            MapKind::Depth,
            &dep,
            Some(Input::Depth {
                scale: 0.1,
                no_return: NoReturn::Value(-1.0),
            }),
        ),
    ] {
        let mut cfg = AeConfig {
            code_dim: 648,
            ..small(kind)
        };
        if let Some(i) = input {
            cfg.input = i;
        }
        let mut tr = AeTrainer::new(cfg);
        for _ in 0..3 {
            tr.step(&refs(&maps[..16])).unwrap();
        }
        let ae = tr.valid();
        let enc = ae.export("test".into());
        enc.validate().unwrap();
        assert_eq!(enc.code_dim, 648);
        let probe: Vec<SceneMap> = noise(kind, 4, 7)
            .into_iter()
            .chain(maps[16..20].iter().cloned())
            .collect();
        let want = ae.codes(&refs(&probe)).unwrap();
        let mut scratch = EncoderScratch::new(&enc);
        let mut got = vec![0f32; 648];
        let mut worst = 0f32;
        for (m, w) in probe.iter().zip(&want) {
            enc.encode(m, &mut scratch, &mut got).unwrap();
            for (a, b) in got.iter().zip(w) {
                worst = worst.max((a - b).abs() / b.abs().max(1.0));
            }
        }
        assert!(
            worst < 1e-4,
            "{kind:?} {input:?}: runtime and burn codes differ by {worst}"
        );
        // A model file carries it as postcard.
        let bytes = postcard::to_stdvec(&enc).unwrap();
        assert_eq!(postcard::from_bytes::<SceneEncoder>(&bytes).unwrap(), enc);
    }
}

#[test]
fn training_lowers_the_loss_on_a_fixed_batch() {
    let (sem, dep) = rendered(16, 2);
    for (kind, maps) in [(MapKind::Semantics, &sem), (MapKind::Depth, &dep)] {
        let mut tr = AeTrainer::new(small(kind));
        let batch = refs(maps);
        let before = tr.valid().loss_on(&batch).unwrap();
        for _ in 0..15 {
            tr.step(&batch).unwrap();
        }
        let after = tr.valid().loss_on(&batch).unwrap();
        assert!(
            after < 0.7 * before,
            "{kind:?}: loss {before:.4} -> {after:.4}"
        );
    }
}

#[test]
fn encode_refuses_wrong_maps_and_bad_encoders_without_panicking() {
    let sem_in = Input::OneHot {
        classes: SemanticClass::COUNT,
    };
    let enc = SceneEncoder::random(sem_in, MAP_W, MAP_H, &[8, 8], 64, 3);
    enc.validate().unwrap();
    let mut scratch = EncoderScratch::new(&enc);
    let mut out = vec![0f32; 64];
    let good = noise(MapKind::Semantics, 1, 1).pop().unwrap();
    enc.encode(&good, &mut scratch, &mut out).unwrap();

    let mut wrong = good.clone();
    wrong.width = 27;
    wrong.height = 48;
    assert!(
        enc.encode(&wrong, &mut scratch, &mut out)
            .unwrap_err()
            .contains("size")
    );
    let mut short = good.clone();
    short.cells.truncate(100);
    assert!(enc.encode(&short, &mut scratch, &mut out).is_err());
    let mut bad_class = good.clone();
    bad_class.cells[5] = 9;
    assert!(
        enc.encode(&bad_class, &mut scratch, &mut out)
            .unwrap_err()
            .contains("class")
    );
    assert!(enc.encode(&good, &mut scratch, &mut [0f32; 10]).is_err());
    let other = SceneEncoder::random(sem_in, 8, 8, &[4], 64, 3);
    let mut tiny = EncoderScratch::new(&other);
    assert!(
        enc.encode(&good, &mut tiny, &mut out)
            .unwrap_err()
            .contains("scratch")
    );

    // Broken files: validate names the fault, encode refuses, nothing panics.
    let mut cases: Vec<(SceneEncoder, &str)> = Vec::new();
    let mut e = enc.clone();
    if let Layer::Conv { weight, .. } = &mut e.layers[0] {
        weight.pop();
    }
    cases.push((e, "layer 0: convolution weight"));
    let mut e = enc.clone();
    if let Layer::Dense { bias, .. } = e.layers.last_mut().unwrap() {
        bias[0] = f32::NAN;
    }
    cases.push((e, "non-finite"));
    let mut e = enc.clone();
    e.code_dim = 65;
    cases.push((e, "code_dim"));
    let mut e = enc.clone();
    e.layers.swap(0, 2);
    cases.push((e, "layer 0"));
    let mut e = enc.clone();
    e.width = 40;
    cases.push((e, "dense inputs"));
    let mut e = enc.clone();
    e.input = Input::OneHot { classes: 3 };
    cases.push((e, "in_ch"));
    let mut e = enc.clone();
    e.layers.clear();
    cases.push((e, "no layers"));
    let mut e = enc.clone();
    if let Layer::Conv { kernel, .. } = &mut e.layers[1] {
        *kernel = 0;
    }
    cases.push((e, "layer 1"));
    for (e, what) in &cases {
        let msg = e.validate().unwrap_err();
        assert!(msg.contains(what), "`{msg}` should mention `{what}`");
        let mut s = EncoderScratch::new(e);
        let mut out = vec![0f32; e.code_dim as usize];
        let r = e.encode(&good, &mut s, &mut out);
        // Shape faults are refused; a NaN weight is validate's to catch.
        assert!(
            r.is_err() || what == &"non-finite",
            "{what}: encode accepted a broken encoder"
        );
    }
    // Garbage bytes do not decode into an encoder.
    assert!(postcard::from_bytes::<SceneEncoder>(&[1, 2, 3, 250, 250]).is_err());
}

/// The int8 dense layer: a third of the bytes or less, codes within 1 % of
/// the f32 encoder's (relative L2), and its own shape faults are named.
#[test]
fn an_int8_dense_layer_encodes_like_f32_in_a_third_of_the_bytes() {
    let (sem, dep) = rendered(8, 5);
    let inputs = [
        Input::OneHot {
            classes: SemanticClass::COUNT,
        },
        Input::Depth {
            scale: 0.2,
            no_return: NoReturn::Channel,
        },
    ];
    for (input, maps) in inputs.into_iter().zip([&sem, &dep]) {
        let f = SceneEncoder::random(input, MAP_W, MAP_H, &[16, 32, 32], 648, 9);
        let q = f.quantized();
        q.validate().unwrap();
        assert!(matches!(q.layers.last(), Some(Layer::DenseI8 { .. })));
        assert!(
            q.weight_bytes() * 3 < f.weight_bytes(),
            "{} vs {} bytes",
            q.weight_bytes(),
            f.weight_bytes()
        );
        let back: SceneEncoder = postcard::from_bytes(&postcard::to_allocvec(&q).unwrap()).unwrap();
        assert_eq!(back, q);
        let (mut sf, mut sq) = (EncoderScratch::new(&f), EncoderScratch::new(&q));
        let (mut a, mut b) = (vec![0f32; 648], vec![0f32; 648]);
        for m in maps {
            f.encode(m, &mut sf, &mut a).unwrap();
            q.encode(m, &mut sq, &mut b).unwrap();
            let err: f32 = a
                .iter()
                .zip(&b)
                .map(|(x, y)| (x - y).powi(2))
                .sum::<f32>()
                .sqrt();
            let mag: f32 = a.iter().map(|x| x * x).sum::<f32>().sqrt();
            assert!(
                mag > 0.0 && err < 0.01 * mag,
                "int8 code off by {err} (norm {mag})"
            );
            assert_ne!(
                a, b,
                "quantisation changed nothing: is the int8 layer used?"
            );
        }
        let mut bad = q.clone();
        if let Some(Layer::DenseI8 { scales, .. }) = bad.layers.last_mut() {
            scales.pop();
        }
        assert!(bad.validate().unwrap_err().contains("scales"));
        let mut out = vec![0f32; 648];
        assert!(
            bad.encode(&maps[0], &mut EncoderScratch::new(&bad), &mut out)
                .is_err()
        );
        let mut bad = q.clone();
        if let Some(Layer::DenseI8 { scales, .. }) = bad.layers.last_mut() {
            scales[3] = f32::INFINITY;
        }
        assert!(bad.validate().unwrap_err().contains("non-finite"));
    }
}

#[test]
fn encode_allocates_nothing() {
    let (sem, dep) = rendered(4, 3);
    let encs = [
        SceneEncoder::random(
            Input::OneHot {
                classes: SemanticClass::COUNT,
            },
            MAP_W,
            MAP_H,
            &[16, 32, 32],
            648,
            1,
        ),
        SceneEncoder::random(
            Input::Depth {
                scale: 0.2,
                no_return: NoReturn::Channel,
            },
            MAP_W,
            MAP_H,
            &[16, 32, 32],
            648,
            2,
        ),
    ];
    let encs = [
        encs[0].clone(),
        encs[1].clone(),
        encs[0].quantized(),
        encs[1].quantized(),
    ];
    for (enc, maps) in encs.iter().zip([&sem, &dep, &sem, &dep]) {
        enc.validate().unwrap();
        let mut scratch = EncoderScratch::new(enc);
        let mut out = vec![0f32; 648];
        enc.encode(&maps[0], &mut scratch, &mut out).unwrap();
        let wrong = &noise(MapKind::Semantics, 1, 0)[0];
        let before = common::counting::thread_allocs();
        for m in maps {
            enc.encode(m, &mut scratch, &mut out).unwrap();
        }
        // Refusals do not allocate either.
        let _ = enc.encode(wrong, &mut scratch, &mut [0f32; 3]);
        assert_eq!(
            common::counting::thread_allocs(),
            before,
            "encode allocated"
        );
        assert!(out.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn reconstruction_beats_the_per_cell_baseline() {
    let (sem, dep) = rendered(320, 4);
    let (train_n, test_n) = (256, 64);
    for (kind, maps) in [(MapKind::Semantics, &sem), (MapKind::Depth, &dep)] {
        let (train, test) = (
            refs(&maps[..train_n]),
            refs(&maps[train_n..train_n + test_n]),
        );
        let mut tr = AeTrainer::new(AeConfig {
            batch: 32,
            ..small(kind)
        });
        tr.set_prior(&train);
        for e in 0..6 {
            tr.epoch(&train, e).unwrap();
        }
        let got = tr.valid().reconstruct(&test).unwrap();
        let base = per_cell_baseline(kind, &train, &test);
        eprintln!(
            "{kind:?} rendered: autoencoder {}; per-cell baseline {}",
            got.summary(kind),
            base.summary(kind)
        );
        assert_beats_baseline(kind, &got, &base);
    }
}

/// The same on the synthetic dataset's maps, when it is on this machine.
#[test]
fn reconstruction_beats_the_baseline_on_egd_full() {
    let dir = Path::new("/tmp/egd-full");
    if !dir.join("manifest.toml").exists() {
        eprintln!("skipped: no /tmp/egd-full");
        return;
    }
    let load = |split, n| egonav::train::cli::load_split(dir, split, n).unwrap();
    let (train, test) = (load(Split::Train, 200), load(Split::Test, 40));
    for kind in [MapKind::Semantics, MapKind::Depth] {
        let (tr_maps, te_maps) = (distinct_maps(&train, kind), distinct_maps(&test, kind));
        if tr_maps.is_empty() || te_maps.is_empty() {
            continue;
        }
        let mut tr = AeTrainer::new(AeConfig {
            batch: 32,
            ..small(kind)
        });
        let fit = &tr_maps[..tr_maps.len().min(256)];
        tr.set_prior(fit);
        for e in 0..6 {
            tr.epoch(fit, e).unwrap();
        }
        let got = tr.valid().reconstruct(&te_maps).unwrap();
        let base = per_cell_baseline(kind, fit, &te_maps);
        eprintln!(
            "{kind:?} egd-full: autoencoder {}; per-cell baseline {}",
            got.summary(kind),
            base.summary(kind)
        );
        assert_beats_baseline(kind, &got, &base);
        // And the dataset's samples take the runtime encoder's codes.
        let enc = tr.valid().export("test".into());
        let mut some = test[..4].to_vec();
        let first = match kind {
            MapKind::Semantics => &some[0].semantics,
            MapKind::Depth => &some[0].depth,
        };
        let SceneSeq::Maps(m0) = first.clone() else {
            continue;
        };
        let (s, d) = match kind {
            MapKind::Semantics => (Some(&enc), None),
            MapKind::Depth => (None, Some(&enc)),
        };
        encode_samples(&mut some, s, d).unwrap();
        let seq = match kind {
            MapKind::Semantics => &some[0].semantics,
            MapKind::Depth => &some[0].depth,
        };
        let SceneSeq::Codes(c) = seq else {
            panic!("{kind:?} maps left in place")
        };
        let mut want = vec![0f32; enc.code_dim as usize];
        enc.encode(&m0[0], &mut EncoderScratch::new(&enc), &mut want)
            .unwrap();
        assert_eq!(c[0], want);
    }
}

#[test]
fn encode_samples_swaps_maps_for_the_runtime_codes() {
    use egonav::data::{Meta, Sample};
    let (sem, dep) = rendered(9, 5);
    let sample = |i: usize| Sample {
        meta: Meta {
            source: "test".into(),
            scene: "corridor".into(),
            episode: 0,
            split: Split::Train,
            t0_us: 0,
            id: format!("s{i}"),
        },
        dt: 0.5,
        t_obs: 3,
        poses: vec![[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]; 10],
        people: Vec::new(),
        semantics: SceneSeq::Maps(sem[3 * i..3 * i + 3].to_vec()),
        depth: if i == 1 {
            SceneSeq::Absent
        } else {
            SceneSeq::Maps(dep[3 * i..3 * i + 3].to_vec())
        },
        degraded_ticks: 0,
        truth: None,
        goal: None,
        later: None,
    };
    let mut samples: Vec<Sample> = (0..3).map(sample).collect();
    let enc = SceneEncoder::random(
        Input::OneHot {
            classes: SemanticClass::COUNT,
        },
        MAP_W,
        MAP_H,
        &[8, 8, 8],
        648,
        9,
    );
    encode_samples(&mut samples, Some(&enc), None).unwrap();
    let mut scratch = EncoderScratch::new(&enc);
    let mut want = vec![0f32; 648];
    for (i, s) in samples.iter().enumerate() {
        let SceneSeq::Codes(c) = &s.semantics else {
            panic!("sample {i}: semantics maps left")
        };
        for (t, code) in c.iter().enumerate() {
            enc.encode(&sem[3 * i + t], &mut scratch, &mut want)
                .unwrap();
            assert_eq!(code, &want);
        }
        s.check(3, 7, 648).unwrap();
        // No depth encoder: depth stays as it was.
        assert_eq!(
            s.depth.form(),
            if i == 1 {
                egonav::data::SceneForm::Absent
            } else {
                egonav::data::SceneForm::Maps
            }
        );
    }
    // A map the encoder cannot take is an error naming the sample.
    let mut bad = vec![sample(0)];
    if let SceneSeq::Maps(m) = &mut bad[0].semantics {
        m[1].cells[0] = 7;
    }
    assert!(
        encode_samples(&mut bad, Some(&enc), None)
            .unwrap_err()
            .contains("s0")
    );
}

/// Semantics: 3 points of pixel accuracy over the per-cell baseline; depth:
/// at most 0.85× its error.
fn assert_beats_baseline(kind: MapKind, got: &Recon, base: &Recon) {
    match kind {
        MapKind::Semantics => assert!(got.accuracy > base.accuracy + 0.03, "{got:?} vs {base:?}"),
        MapKind::Depth => assert!(
            got.depth_mae_m < 0.85 * base.depth_mae_m,
            "{got:?} vs {base:?}"
        ),
    }
}
