//! The dataset: samples built from frames through the runtime's window, the
//! streaming file format (round trip, damage detection that names the file
//! and record), the manifest, and byte-for-byte reproducible generation.

use std::collections::HashMap;
use std::io::Cursor;

use egonav::data::build::{BuildConfig, Origin, SampleBuilder, quality_of, samples_from_frames};
use egonav::data::format::{
    DataErrorKind, DatasetReader, DatasetWriter, FileHeader, Manifest, check_count,
};
use egonav::data::synth::{GenConfig, episode_samples, file_header, generate};
use egonav::data::{Sample, SceneSeq, Split};
use egonav::frame::{Camera, Frame, Scene};
use egonav::geom::{iso_of7, pose7_of};
use egonav::predict::ModelInput;
use egonav::sim::scripted::{Script, frames as scripted_frames};
use egonav::sim::world::{Episode, EpisodeConfig, MapPolicy, NoiseConfig, SceneKind};
use egonav::window::{Window, WindowConfig};

fn origin(scene: &str) -> Origin {
    Origin {
        source: "test".into(),
        scene: scene.into(),
        episode: 1,
        split: Split::Train,
    }
}

fn small_gen(seed: u64) -> GenConfig {
    GenConfig {
        seed,
        train: 30,
        test: 10,
        episode_s: 12.0,
        stride: 2,
        ..GenConfig::default()
    }
}

/// The window's inputs at every tick it completes an observation, by t0.
fn window_inputs(frames: &[Frame]) -> HashMap<u64, ModelInput> {
    let mut w = Window::new(&WindowConfig::default(), 648);
    let mut out = HashMap::new();
    let mut prev = None;
    for f in frames {
        let q = quality_of(f, prev, 500_000);
        if prev.is_none_or(|p| f.t_us > p) {
            prev = Some(f.t_us);
        }
        if w.push(f, q) {
            out.insert(w.input().t0_us, w.input().clone());
        }
    }
    out
}

fn close(a: &[f32], b: &[f32], tol: f32) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

#[test]
fn samples_are_the_windows_inputs_plus_the_future_in_the_same_frame() {
    for script in Script::ALL {
        let frames = scripted_frames(script, &Camera::default());
        let inputs = window_inputs(&frames);
        let samples = samples_from_frames(frames.clone(), BuildConfig::default(), origin("s"));
        // 20 s at 2 Hz: 40 ticks, a sample at each of the 31 that have 2 before and 7 after.
        assert!(samples.len() >= 29, "{script:?}: {} samples", samples.len());
        for s in &samples {
            assert_eq!(s.poses.len(), 10);
            assert_eq!(s.observed().len(), 3);
            assert!(
                close(&s.poses[0], &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], 1e-6),
                "first pose is the origin"
            );
            let inp = &inputs[&s.meta.t0_us];
            for i in 0..3 {
                assert_eq!(s.poses[i], inp.y[i], "observed pose {i} is the window's");
                assert_eq!(s.c_row(i), inp.centers[i]);
                assert_eq!(s.b_row(i), inp.boxes[i]);
                assert_eq!(s.p_row(i), inp.keypoints[i]);
            }
            assert_eq!(s.people.len(), inp.people);
            assert!(matches!(&s.semantics, SceneSeq::Maps(m) if m.len() == 3));
            assert!(matches!(&s.depth, SceneSeq::Maps(m) if m.len() == 3));
            // Walking on: the future covers 3.5 s of walking from the last observed pose.
            let d = ((s.poses[9][0] - s.poses[2][0]).powi(2)
                + (s.poses[9][2] - s.poses[2][2]).powi(2))
            .sqrt();
            assert!(d > 2.5, "{:?}", s.poses);
        }
        // The future is in the frame of the inputs: sample k's poses equal
        // sample k+1's, carried over by the pose of k+1's origin in k's frame.
        for w in samples.windows(2) {
            let (a, b) = (&w[0], &w[1]);
            assert_eq!(b.meta.t0_us, a.meta.t0_us + 500_000);
            let shift = iso_of7(&a.poses[1]);
            for j in 0..9 {
                let carried = pose7_of(&(shift * iso_of7(&b.poses[j])));
                let mut c = carried;
                if c[6] < 0.0 {
                    c[3..].iter_mut().for_each(|v| *v = -*v);
                }
                assert!(
                    close(&c, &a.poses[j + 1], 2e-4),
                    "tick {j}: {c:?} vs {:?}",
                    a.poses[j + 1]
                );
            }
        }
    }
}

#[test]
fn scene_maps_come_from_the_frame_nearest_each_tick() {
    let frames = scripted_frames(Script::Turn, &Camera::default());
    let samples = samples_from_frames(frames.clone(), BuildConfig::default(), origin("turn"));
    let s = &samples[5];
    let SceneSeq::Maps(maps) = &s.semantics else {
        panic!("maps expected")
    };
    for (i, m) in maps.iter().enumerate() {
        let t = s.meta.t0_us - (2 - i as u64) * 500_000;
        let after = frames.iter().position(|f| f.t_us >= t).unwrap();
        let near =
            if frames[after].t_us == t || t - frames[after - 1].t_us >= frames[after].t_us - t {
                &frames[after]
            } else {
                &frames[after - 1]
            };
        let Scene::Map(want) = &near.semantics else {
            panic!()
        };
        assert_eq!(m, want, "tick {i}");
    }
}

#[test]
fn stride_and_tracking_loss() {
    let frames = scripted_frames(Script::Corridor, &Camera::default());
    let all = samples_from_frames(frames.clone(), BuildConfig::default(), origin("c"));
    let cfg = BuildConfig {
        stride: 3,
        ..BuildConfig::default()
    };
    let some = samples_from_frames(frames, cfg, origin("c"));
    assert_eq!(some.len(), all.len().div_ceil(3));
    assert_eq!(some[1].meta.t0_us, all[3].meta.t0_us);

    // With tracking loss, no sample spans a lost frame and none is mismatched.
    let ecfg = EpisodeConfig {
        scene: SceneKind::CounterFlow,
        seed: 9,
        seconds: 60.0,
        maps: MapPolicy::Never,
        noise: NoiseConfig {
            loss_per_min: 10.0,
            ..NoiseConfig::default()
        },
        ..EpisodeConfig::default()
    };
    let mut b = SampleBuilder::new(BuildConfig::default(), origin("cf"), (vec![], vec![]));
    let mut out = Vec::new();
    let mut lost = Vec::new();
    for f in Episode::new(&ecfg) {
        if f.pose.state == egonav::frame::TrackState::Lost {
            lost.push(f.t_us);
        }
        b.push(&f, None, &mut out);
    }
    assert!(!lost.is_empty());
    assert_eq!(b.stats.mismatches, 0);
    assert!(!out.is_empty() && out.len() < 111);
    for s in &out {
        let (from, to) = (s.meta.t0_us - 1_000_000, s.meta.t0_us + 3_500_000);
        assert!(
            !lost.iter().any(|t| *t > from && *t < to),
            "sample at {} spans a lost frame",
            s.meta.t0_us
        );
    }
}

fn some_samples() -> Vec<Sample> {
    let (s, _, _) = episode_samples(&small_gen(4), Split::Train, 0);
    s
}

fn encode(samples: &[Sample]) -> Vec<u8> {
    let h = file_header(&small_gen(4), Split::Train);
    let mut w = DatasetWriter::new(Vec::new(), &h, "mem.egd").unwrap();
    for s in samples {
        w.write(s).unwrap();
    }
    w.finish().unwrap().0
}

#[test]
fn round_trip_sample_by_sample() {
    let samples = some_samples();
    assert!(samples.len() >= 5);
    assert!(samples.iter().all(|s| s.truth.is_some()));
    let bytes = encode(&samples);
    let mut r = DatasetReader::new(Cursor::new(&bytes), "mem.egd").unwrap();
    assert_eq!(r.header().scenes.len(), 4);
    let mut back = Vec::new();
    while let Some(s) = r.next_sample().unwrap() {
        back.push(s);
    }
    assert_eq!(back, samples);
    let f = r.footer().unwrap();
    assert_eq!(f.samples, samples.len() as u64);
    assert_eq!(
        f.per_scene,
        vec![(samples[0].meta.scene.clone(), samples.len() as u64)]
    );
    // Reading past the end stays at the end.
    assert!(r.next_sample().unwrap().is_none());
}

#[test]
fn damaged_files_give_errors_naming_file_and_record() {
    let samples = some_samples();
    let bytes = encode(&samples[..4]);
    let read_all = |b: &[u8]| -> Result<usize, egonav::data::format::DataError> {
        let mut r = DatasetReader::new(Cursor::new(b), "damaged.egd")?;
        let mut n = 0;
        while r.next_sample()?.is_some() {
            n += 1;
        }
        Ok(n)
    };
    assert_eq!(read_all(&bytes).unwrap(), 4);
    // Record boundaries, to know which record each cut falls in.
    let mut starts = Vec::new();
    let mut at = 18 + u32::from_le_bytes(bytes[10..14].try_into().unwrap()) as usize;
    while at < bytes.len() {
        starts.push(at);
        at += 9 + u32::from_le_bytes(bytes[at + 1..at + 5].try_into().unwrap()) as usize;
    }
    assert_eq!(starts.len(), 5, "4 samples and the end record");
    // Every truncation is an error, never a panic and never a silently shorter set.
    for cut in (0..bytes.len())
        .step_by(7)
        .chain([bytes.len() - 1, starts[2], starts[4]])
    {
        let e = read_all(&bytes[..cut]).expect_err("truncated file must not read cleanly");
        assert!(e.to_string().contains("damaged.egd"), "{e}");
        if cut >= starts[0] {
            let rec = starts.iter().rposition(|&s| s <= cut).unwrap() as u64;
            assert_eq!(e.record, Some(rec), "cut at {cut}: {e}");
            assert!(
                matches!(e.kind, DataErrorKind::Truncated),
                "cut at {cut}: {e}"
            );
        }
    }
    // A flipped byte inside record 2.
    let mut bad = bytes.clone();
    bad[starts[2] + 30] ^= 0x40;
    let e = read_all(&bad).unwrap_err();
    assert_eq!(e.record, Some(2));
    assert!(matches!(e.kind, DataErrorKind::BadCrc));
    assert!(e.to_string().contains("damaged.egd: record 2"), "{e}");
    // A length that would be a huge allocation.
    let mut bad = bytes.clone();
    bad[starts[1] + 1..starts[1] + 5].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(matches!(
        read_all(&bad).unwrap_err().kind,
        DataErrorKind::TooLong(_)
    ));
    // Magic, version, trailing bytes.
    let mut bad = bytes.clone();
    bad[0] = b'X';
    assert!(matches!(
        read_all(&bad).unwrap_err().kind,
        DataErrorKind::BadMagic
    ));
    let mut bad = bytes.clone();
    bad[8] = 9;
    assert!(matches!(
        read_all(&bad).unwrap_err().kind,
        DataErrorKind::UnsupportedVersion(9)
    ));
    let mut bad = bytes.clone();
    bad.push(0);
    assert!(matches!(
        read_all(&bad).unwrap_err().kind,
        DataErrorKind::TrailingData
    ));
    // A well-framed record whose sample has the wrong shape.
    let mut short = samples[0].clone();
    short.poses.truncate(8);
    let body = postcard::to_stdvec(&short).unwrap();
    let mut bad = bytes[..starts[1]].to_vec();
    bad.push(1);
    bad.extend_from_slice(&(body.len() as u32).to_le_bytes());
    bad.extend_from_slice(&crc32fast::hash(&body).to_le_bytes());
    bad.extend_from_slice(&body);
    let e = read_all(&bad).unwrap_err();
    assert_eq!(e.record, Some(1));
    assert!(matches!(e.kind, DataErrorKind::Invalid(_)), "{e}");
    // And the writer refuses such a sample in the first place.
    let h: FileHeader = file_header(&small_gen(4), Split::Train);
    let mut w = DatasetWriter::new(Vec::new(), &h, "w.egd").unwrap();
    assert!(w.write(&short).is_err());
}

#[test]
fn gen_is_byte_for_byte_reproducible_and_checked_by_its_manifest() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let c = tempfile::tempdir().unwrap();
    let ra = generate(&small_gen(21), a.path(), &mut |_, _, _| {}).unwrap();
    let two_threads = GenConfig {
        jobs: 2,
        ..small_gen(21)
    };
    generate(&two_threads, b.path(), &mut |_, _, _| {}).unwrap();
    generate(&small_gen(22), c.path(), &mut |_, _, _| {}).unwrap();
    assert_eq!(ra[0].1.samples, 30);
    assert_eq!(ra[1].1.samples, 10);
    for f in ["train.egd", "test.egd", "manifest.toml"] {
        let x = std::fs::read(a.path().join(f)).unwrap();
        let y = std::fs::read(b.path().join(f)).unwrap();
        assert!(x == y, "{f} differs between two runs with one seed");
    }
    assert_ne!(
        std::fs::read(a.path().join("train.egd")).unwrap(),
        std::fs::read(c.path().join("train.egd")).unwrap()
    );

    let m = Manifest::load(a.path()).unwrap();
    assert_eq!(m.split(Split::Train).unwrap().samples, 30);
    assert_eq!(m.scenes.len(), 4);
    let (mut r, expected) = m.open_split(a.path(), Split::Test).unwrap();
    let mut ids = Vec::new();
    while let Some(s) = r.next_sample().unwrap() {
        assert_eq!(s.meta.split, Split::Test);
        ids.push(s.meta.id);
    }
    check_count(&r, expected).unwrap();
    // Train and test never share an episode.
    let (mut tr, _) = m.open_split(a.path(), Split::Train).unwrap();
    let mut train_eps = Vec::new();
    while let Some(s) = tr.next_sample().unwrap() {
        train_eps.push(s.meta.episode);
    }
    let (mut te, _) = m.open_split(a.path(), Split::Test).unwrap();
    while let Some(s) = te.next_sample().unwrap() {
        assert!(!train_eps.contains(&s.meta.episode));
    }
    // A manifest that promises more than the file holds.
    let text = std::fs::read_to_string(a.path().join("manifest.toml")).unwrap();
    let lie = text.replacen("samples = 10\n", "samples = 11\n", 1);
    assert_ne!(lie, text);
    std::fs::write(a.path().join("manifest.toml"), &lie).unwrap();
    let m = Manifest::load(a.path()).unwrap();
    let (mut r, expected) = m.open_split(a.path(), Split::Test).unwrap();
    while r.next_sample().unwrap().is_some() {}
    let e = check_count(&r, expected).unwrap_err();
    assert!(e.to_string().contains("test.egd"), "{e}");
    std::fs::write(a.path().join("manifest.toml"), format!("bogus = 1\n{text}")).unwrap();
    assert!(Manifest::load(a.path()).is_err());
    // A missing file names itself.
    let e = DatasetReader::open(&a.path().join("nope.egd"))
        .err()
        .unwrap();
    assert!(e.to_string().contains("nope.egd"));
}

#[test]
fn gen_without_maps_writes_no_scene_streams() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = GenConfig {
        maps: false,
        ..small_gen(23)
    };
    generate(&cfg, dir.path(), &mut |_, _, _| {}).unwrap();
    let m = Manifest::load(dir.path()).unwrap();
    assert_eq!(m.semantics, egonav::data::SceneForm::Absent);
    assert!(m.settings.contains("maps=off"), "{}", m.settings);
    let (mut r, _) = m.open_split(dir.path(), Split::Train).unwrap();
    let mut n = 0;
    while let Some(s) = r.next_sample().unwrap() {
        assert_eq!(s.semantics, SceneSeq::Absent);
        assert_eq!(s.depth, SceneSeq::Absent);
        assert!(s.truth.is_some());
        n += 1;
    }
    assert_eq!(n, 30);
}

#[test]
fn a_samples_goals_are_where_the_walk_ends_and_where_it_is_nine_seconds_on() {
    let frames = scripted_frames(Script::Turn, &Camera::default());
    let samples = samples_from_frames(frames.clone(), BuildConfig::default(), origin("turn"));
    assert!(samples.len() > 10);
    let world = |f: &Frame| {
        let (p, q) = (f.pose.position, f.pose.orientation);
        iso_of7(&[p[0], p[1], p[2], q[0], q[1], q[2], q[3]])
    };
    // The camera's pose at time t, interpolated as the window does.
    let at = |t: u64| -> Option<nalgebra::Isometry3<f32>> {
        let b = frames.iter().position(|f| f.t_us >= t)?;
        if frames[b].t_us == t {
            return Some(world(&frames[b]));
        }
        let a = &frames[b.checked_sub(1)?];
        let alpha = (t - a.t_us) as f32 / (frames[b].t_us - a.t_us) as f32;
        Some(world(a).lerp_slerp(&world(&frames[b]), alpha))
    };
    // Where the camera is at t in the frame of its pose at `t_first`,
    // walking plane (x, z).
    let local = |t_first: u64, t: u64| -> Option<[f32; 2]> {
        let o = at(t_first)?;
        let mut g = at(t)?.translation.vector;
        g.y = o.translation.vector.y;
        let l = o.inverse_transform_point(&nalgebra::Point3::from(g));
        Some([l.x, l.z])
    };
    let last_t = frames.last().unwrap().t_us / 500_000 * 500_000;
    let mut checked = 0;
    for s in &samples {
        let first = s.meta.t0_us - 1_000_000;
        let (Some(goal), Some(later)) = (s.goal, s.later) else {
            panic!("{}: no goal", s.meta.id)
        };
        let want_later = local(first, (s.meta.t0_us + 9_000_000).min(last_t));
        let want_end = local(first, last_t);
        if let (Some(wl), Some(we)) = (want_later, want_end) {
            assert!(
                close(&later, &wl, 2e-3),
                "{}: later {later:?} vs {wl:?}",
                s.meta.id
            );
            assert!(
                close(&goal, &we, 2e-3),
                "{}: goal {goal:?} vs {we:?}",
                s.meta.id
            );
            checked += 1;
        }
    }
    assert!(checked > 10, "{checked} samples checked");
    // The runtime's window puts the app's goal in the same frame.
    let end = at(last_t).unwrap().translation.vector;
    let mut w = Window::new(&WindowConfig::default(), 648);
    w.set_goal(Some([end.x, end.z]));
    let mut prev = None;
    let mut same = 0;
    for f in &frames {
        let q = quality_of(f, prev, 500_000);
        prev = Some(f.t_us);
        if w.push(f, q)
            && let Some(s) = samples.iter().find(|s| s.meta.t0_us == w.input().t0_us)
        {
            let g = w.input().goal.expect("the window carries the goal");
            assert!(close(&g, &s.goal.unwrap(), 2e-3), "{g:?} vs {:?}", s.goal);
            same += 1;
        }
    }
    assert!(same > 10);
    // The token the model reads points from each observed pose to the goal.
    let s = &samples[0];
    let g = s.g_row(2);
    let (dx, dz) = (
        s.goal.unwrap()[0] - s.poses[2][0],
        s.goal.unwrap()[1] - s.poses[2][2],
    );
    assert!((g[0] - dx / dx.hypot(dz)).abs() < 1e-5 && g[3] == 1.0);
}
