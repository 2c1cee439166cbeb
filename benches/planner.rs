//! `cargo bench --bench planner`: the planner guide's cost per frame
//! (`Guide::on_frame` with `[cues] guide = "planner"`: the people model's
//! filters, the constant-velocity forecasts and every candidate's rollout)
//! at 5 and 10 tracks, against the looming guide on the same frames. Ten
//! tracks are five people in view and five coasting: two groups of five
//! seen on alternate frames. The frame budget is 33 ms; the planner must
//! stay under a tenth of it. `planner-learned` is the planner with the
//! learned people forecaster (`models/people-int8.egm`, or a seeded 128×128
//! one), and `predict_step` the whole step of a frame that carries a
//! prediction: the shipped CXA's int8 forward and that guide's frame at 10
//! tracks.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use egonav::frame::validate::Quality;
use egonav::frame::{Camera, Frame, KEYPOINTS, Keypoint, Person, TrackState, WearerPose};
use egonav::guide::{CueConfig, Events, Guide, GuideKind};
use egonav::model::ModelFile;
use egonav::model::people::{self, PeopleFile};
use egonav::predict::engine::{Engine, Precision, kernels};
use egonav::predict::people::{Learned, MIN_SCORED};
use egonav::predict::{ModelInput, Path as WearerPath, Predictor};

const FRAME_US: u64 = 66_667;

/// The box of a person at ground point `p` seen by a camera at `w` facing +z.
fn person(id: u32, w: [f32; 2], p: [f32; 2]) -> Person {
    let cam = Camera::default();
    let (x, z) = (p[0] - w[0], (p[1] - w[1]).max(1.0));
    let u = cam.cx + cam.fx * x / z;
    let feet = (cam.cy + cam.fy * 1.3 / z).min(cam.height as f32 - 2.0);
    let head = (cam.cy - cam.fy * 0.4 / z).max(2.0);
    let half = 0.5 * cam.fx * 0.45 / z;
    Person {
        track_id: id,
        center: [u, 0.5 * (feet + head)],
        bbox: [u - half, head, u + half, feet],
        keypoints: [Keypoint {
            x: 0.0,
            y: 0.0,
            conf: 0.0,
        }; KEYPOINTS],
    }
}

/// Frame `k` of a walk at 1.2 m/s through people walking towards the wearer
/// (their positions repeat every 40 frames, so the walk can go on for ever).
fn frame(k: u64, tracks: u32, f: &mut Frame) {
    let t = k as f32 * FRAME_US as f32 * 1e-6;
    let w = [0.0, 1.2 * t];
    f.t_us = 1_000_000 + k * FRAME_US;
    f.pose = WearerPose {
        position: [w[0], 0.0, w[1]],
        orientation: [0.0, 0.0, 0.0, 1.0],
        state: TrackState::Tracking,
    };
    f.people.clear();
    let group = if tracks > 5 { (k % 2) as u32 } else { 0 };
    let phase = (k % 40) as f32 * FRAME_US as f32 * 1e-6;
    for i in 0..5u32 {
        let id = group * 5 + i + 100 * (k / 40) as u32;
        let lane = -2.0 + i as f32 + 0.5 * group as f32;
        let p = [lane, w[1] + 6.0 + 2.0 * group as f32 - 0.8 * phase];
        let _ = f.people.push(person(id, w, p));
    }
}

/// The shipped people model, or seeded weights of its size.
fn people_model() -> PeopleFile {
    let shipped = std::path::Path::new("models/people-int8.egm");
    match PeopleFile::load(shipped) {
        Ok(m) => m,
        Err(_) => people::random(&[128, 128], 1).quantized(),
    }
}

fn guide(kind: GuideKind, learned: bool) -> Guide {
    let cfg = CueConfig {
        guide: kind,
        ..CueConfig::default()
    };
    let mut g = Guide::new(&cfg).with_goal([0.0, 1.0e4]);
    if learned {
        let f = Learned::new(&people_model(), kernels::detect(), MIN_SCORED);
        g = g.with_forecast(Box::new(f), true);
    }
    g
}

fn bare() -> Frame {
    Frame::bare(
        0,
        WearerPose {
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
            state: TrackState::Tracking,
        },
    )
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("guide_on_frame");
    for (name, kind, learned) in [
        ("planner", GuideKind::Planner, false),
        ("planner-learned", GuideKind::Planner, true),
        ("looming", GuideKind::Looming, false),
    ] {
        for tracks in [5u32, 10] {
            let mut guide = guide(kind, learned);
            let mut out = Events::new();
            let mut f = bare();
            let mut k = 0u64;
            // Warm: every track has its history.
            for _ in 0..90 {
                frame(k, tracks, &mut f);
                guide.on_frame(f.t_us, &f, Quality::GOOD, &mut out);
                out.clear();
                k += 1;
            }
            g.bench_with_input(BenchmarkId::new(name, tracks), &tracks, |b, &n| {
                b.iter(|| {
                    frame(k, n, &mut f);
                    guide.on_frame(f.t_us, &f, Quality::GOOD, &mut out);
                    out.clear();
                    k += 1;
                })
            });
        }
    }
    g.finish();

    // The whole step: the wearer's forecast by the shipped int8 model, then
    // the planner with the learned people forecaster at 10 tracks.
    let m =
        ModelFile::load(std::path::Path::new("models/cxa-int8.egm")).expect("models/cxa-int8.egm");
    let mut engine = Engine::new(&m, Precision::of(&m), kernels::detect()).expect("engine");
    let spec = &m.spec;
    let mut input = ModelInput::zeroed(spec.t_obs as usize, spec.t_pred as usize, 0.5);
    for t in 0..input.t_obs {
        input.y[t] = [0.0, 0.0, 0.6 * t as f32, 0.0, 0.0, 0.0, 1.0];
    }
    input.semantics = Some([[0.1; egonav::frame::MAX_CODE]; egonav::predict::MAX_OBS]);
    input.code_dim = spec.code_dim as usize;
    let mut path = WearerPath::default();
    let mut guide = guide(GuideKind::Planner, true);
    let mut out = Events::new();
    let mut f = bare();
    let mut k = 0u64;
    for _ in 0..90 {
        frame(k, 10, &mut f);
        guide.on_frame(f.t_us, &f, Quality::GOOD, &mut out);
        out.clear();
        k += 1;
    }
    c.bench_function("predict_step/cxa-int8+planner-learned/10", |b| {
        b.iter(|| {
            let _ = engine.predict(&input, &mut path);
            frame(k, 10, &mut f);
            guide.on_frame(f.t_us, &f, Quality::GOOD, &mut out);
            out.clear();
            k += 1;
        })
    });
}

criterion_group! {
    name = planner_bench;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(2)).warm_up_time(std::time::Duration::from_millis(300));
    targets = bench
}
criterion_main!(planner_bench);
