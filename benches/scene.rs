//! `cargo bench --bench scene`: one scene map through the runtime encoder
//! (default architecture, k = 648), semantics and depth, with the dense
//! layer in f32 and in int8 (what `egonav quantize` ships).

use criterion::{Criterion, criterion_group, criterion_main};
use egonav::frame::{SceneMap, SemanticClass, TrackState};
use egonav::model::scene::{
    DEFAULT_CHANNELS, DEFAULT_CODE_DIM, DEFAULT_DEPTH_SCALE, EncoderScratch, Input, NoReturn,
    SceneEncoder,
};
use egonav::sim::camera::{Agent, Layout, MAP_H, MAP_W, Wearer, render_maps};

fn maps() -> (SceneMap, SceneMap) {
    let layout = Layout {
        walls: vec![
            [-2.0, -5.0, -2.0, 30.0],
            [2.0, -5.0, 2.0, 30.0],
            [-2.0, 12.0, 2.0, 12.0],
        ],
        pillars: vec![[0.5, 6.0, 0.3]],
    };
    let agents = [Agent {
        id: 1,
        x: -0.5,
        z: 4.0,
        heading: 0.0,
        phase: 0.0,
        radius: 0.25,
    }];
    let wearer = Wearer {
        x: 0.0,
        z: 0.0,
        heading: 0.1,
        bob: 0.0,
    };
    render_maps(
        &egonav::frame::Camera::default(),
        &wearer.pose(TrackState::Tracking),
        &layout,
        &agents,
    )
}

fn bench(c: &mut Criterion) {
    let (sem, dep) = maps();
    let inputs = [
        (
            "semantics",
            Input::OneHot {
                classes: SemanticClass::COUNT,
            },
            sem,
        ),
        (
            "depth",
            Input::Depth {
                scale: DEFAULT_DEPTH_SCALE,
                no_return: NoReturn::Channel,
            },
            dep,
        ),
    ];
    for (name, input, map) in inputs {
        let f32_enc =
            SceneEncoder::random(input, MAP_W, MAP_H, &DEFAULT_CHANNELS, DEFAULT_CODE_DIM, 1);
        for (precision, enc) in [
            ("f32", f32_enc.clone()),
            ("int8 dense", f32_enc.quantized()),
        ] {
            enc.validate().unwrap();
            let mut scratch = EncoderScratch::new(&enc);
            let mut out = vec![0f32; DEFAULT_CODE_DIM];
            let label = format!(
                "scene encode {name} {precision} ({} MACs, {} kB)",
                enc.macs(),
                enc.weight_bytes() / 1000
            );
            c.bench_function(&label, |b| {
                b.iter(|| enc.encode(&map, &mut scratch, &mut out).unwrap())
            });
        }
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
