//! The ETH/UCY egocentric benchmark on small hand-made ETH-format files:
//! projection through the virtual chest camera, headings, the 2 Hz
//! resampling with the true (ETH) step length, parse errors that name the
//! file and line, the converter's dataset folders; and, when the shared data
//! is present, one real test recording against the constant-velocity reference.
//! (Moved from tests/eth_ucy.rs: the converter's internals; the `egonav-train
//! eth-ucy` binary test stays there.)

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::data::Split;
use crate::data::eth_ucy::{
    ConvertConfig, ETH_STEP_S, SceneGeometry, choose_walkers, convert_scene, cv_errors, headings,
    parse_obstacles, parse_obstacles_str, parse_tracks, parse_tracks_str, recording_samples,
    reference_cv, resample, walk_frames,
};
use crate::data::format::{Manifest, check_count};
use crate::frame::Camera;

/// `frame ped x y` lines, tab-separated like the standard files.
fn lines(rows: &[(u32, u32, f32, f32)]) -> String {
    let mut s = String::new();
    for (f, p, x, y) in rows {
        writeln!(s, "{f}.0\t{p}.0\t{x:.4}\t{y:.4}").unwrap();
    }
    s
}

/// Walker `ped` from `(x0, y0)` with velocity `(vx, vy)` m/s over `steps`
/// annotation steps of 0.4 s (10 frame ids each).
fn walker(ped: u32, x0: f32, y0: f32, vx: f32, vy: f32, steps: u32) -> Vec<(u32, u32, f32, f32)> {
    (0..=steps)
        .map(|i| {
            let t = 0.4 * i as f32;
            (10 * i, ped, x0 + vx * t, y0 + vy * t)
        })
        .collect()
}

fn sorted(mut rows: Vec<(u32, u32, f32, f32)>) -> Vec<(u32, u32, f32, f32)> {
    rows.sort_by_key(|r| (r.0, r.1));
    rows
}

fn samples_of(text: &str, geo: &SceneGeometry) -> Vec<crate::data::Sample> {
    let rec = parse_tracks_str("hand.txt", text, 0.4).unwrap();
    let mut out = Vec::new();
    let st = recording_samples(
        &rec,
        geo,
        &ConvertConfig::default(),
        Split::Test,
        0,
        &mut out,
    );
    assert_eq!(st.mismatches, 0);
    out
}

#[test]
fn person_straight_ahead_at_3m_lands_at_the_centre_column() {
    let cam = Camera::default();
    // The wearer walks +y (floor +z); a second walker keeps 3 m ahead on the same line.
    let rows = sorted(
        [
            walker(1, 2.0, 1.0, 0.0, 1.2, 20),
            walker(2, 2.0, 4.0, 0.0, 1.2, 20),
        ]
        .concat(),
    );
    let samples = samples_of(&lines(&rows), &SceneGeometry::default());
    let mine: Vec<_> = samples.iter().filter(|s| s.meta.episode == 0).collect();
    assert!(!mine.is_empty());
    for s in mine {
        assert_eq!(s.people.len(), 1, "{}", s.meta.id);
        for o in s.people[0].obs.iter() {
            let o = o.as_ref().expect("seen at every tick");
            // The chest sways 0.02 rad with the gait: ±2.8 px at 3 m.
            assert!((o.center[0] - cam.cx).abs() < 4.0, "{:?}", o.center);
            // The centre is midway between neck (1.50 m) and hip (0.94 m): 0.08 m below a 1.3 m camera.
            let v = cam.cy + cam.fy * (1.3 - 0.5 * (1.50 + 0.94)) / 3.0;
            assert!(
                (o.center[1] - v).abs() < 1.5,
                "v {} expected {v}",
                o.center[1]
            );
            // Head to toe: 1.72 m tall at 3 m; a foot swung back towards the
            // camera reaches lower in the image.
            let (top, bottom) = (
                cam.cy + cam.fy * (1.3 - 1.72) / 3.0,
                cam.cy + cam.fy * 1.3 / 3.0,
            );
            assert!(
                (o.bbox[1] - top).abs() < 6.0
                    && o.bbox[3] > bottom - 2.0
                    && o.bbox[3] < bottom + 15.0,
                "{:?}",
                o.bbox
            );
        }
        // The wearer walks forward: 0.6 m per tick along camera z.
        let z9 = s.poses[9][2];
        assert!((z9 - 9.0 * 0.6).abs() < 0.05, "{z9}");
        // Sideways only by the chest's 0.02 rad sway of the first pose's axes.
        assert!(s.poses[9][0].abs() < 0.02 * 5.4 + 0.01, "{:?}", s.poses[9]);
        assert!((s.dt - 0.5).abs() < 1e-6);
    }
}

#[test]
fn world_to_floor_mapping_is_not_mirrored() {
    let cam = Camera::default();
    // The wearer walks +x; one person 3 m ahead, one 3 m ahead and 1 m to the
    // walker's right, which on a y-up map is -y.
    let rows = sorted(
        [
            walker(1, 0.0, 5.0, 1.2, 0.0, 20),
            walker(2, 3.0, 5.0, 1.2, 0.0, 20),
            walker(3, 3.0, 4.0, 1.2, 0.0, 20),
        ]
        .concat(),
    );
    let samples = samples_of(&lines(&rows), &SceneGeometry::default());
    let s = samples.iter().find(|s| s.meta.episode == 0).unwrap();
    assert_eq!(s.people.len(), 2);
    let us: Vec<f32> = s
        .people
        .iter()
        .map(|t| t.obs[2].as_ref().unwrap().center[0])
        .collect();
    let (ahead, right) = (
        us.iter().cloned().fold(f32::MAX, f32::min),
        us.iter().cloned().fold(f32::MIN, f32::max),
    );
    assert!((ahead - cam.cx).abs() < 4.0, "{us:?}");
    let expect = cam.cx + cam.fx * 1.0 / 3.0;
    assert!((right - expect).abs() < 6.0, "{us:?}, expected {expect}");
    // Ground truth in the wearer's floor frame: the right-hand person at x ≈ +1.
    let t = s.truth.as_ref().unwrap();
    let xs: Vec<f32> = t
        .people
        .iter()
        .filter_map(|p| p.xz[0])
        .map(|p| p[0])
        .collect();
    assert!(xs.iter().any(|x| (x - 1.0).abs() < 0.1), "{xs:?}");
}

#[test]
fn heading_from_smoothed_velocity() {
    let dt = 0.5;
    // No heading at a track's first tick: it would need the next position.
    let east: Vec<[f32; 2]> = (0..5).map(|i| [0.6 * i as f32, 0.0]).collect();
    let h = headings(&east, dt);
    assert_eq!(h[0], None);
    for h in &h[1..] {
        assert!(
            (h.unwrap() - std::f32::consts::FRAC_PI_2).abs() < 1e-5,
            "{h:?}"
        );
    }
    let south: Vec<[f32; 2]> = (0..5).map(|i| [0.0, -0.6 * i as f32]).collect();
    for h in &headings(&south, dt)[1..] {
        assert!(
            (h.unwrap().abs() - std::f32::consts::PI).abs() < 1e-5,
            "{h:?}"
        );
    }
    // Standing at first, then walking +z, then stopping: none while standing
    // (tick 4 is the first step), then the walking heading held.
    let mut p = vec![[1.0, 1.0]; 4];
    p.extend((1..5).map(|i| [1.0, 1.0 + 0.6 * i as f32]));
    p.extend(vec![[1.0, 3.4]; 4]);
    let h = headings(&p, dt);
    assert!(h[..4].iter().all(|h| h.is_none()), "{h:?}");
    for h in &h[4..] {
        assert!(h.unwrap().abs() < 1e-5, "{h:?}");
    }
    // A zig-zag of ±0.1 m around a +x walk is smoothed over the last second
    // (tick 1 has half a second of history only).
    let zig: Vec<[f32; 2]> = (0..9)
        .map(|i| [0.6 * i as f32, if i % 2 == 0 { 0.1 } else { -0.1 }])
        .collect();
    for h in &headings(&zig, dt)[2..] {
        assert!(
            (h.unwrap() - std::f32::consts::FRAC_PI_2).abs() < 0.2,
            "{h:?}"
        );
    }
    // Causal: a heading never sees a later position.
    let base = headings(&zig, dt);
    for k in 0..zig.len() - 1 {
        let mut turned = zig.clone();
        turned[k + 1..].iter_mut().for_each(|p| p[1] += 5.0);
        assert_eq!(
            headings(&turned, dt)[..=k],
            base[..=k],
            "tick {k} saw the future"
        );
    }
}

/// Variant `turn` of a small scene, identical in both variants up to
/// annotation step 8 (3.2 s): wearer 1 walks +y throughout; person 2 stands
/// in view, then walks +x or -x; person 3 stands 2 s, then walks +y, then
/// keeps on or turns +x.
fn diverging_scene(turn: bool) -> String {
    let sign = if turn { -1.0 } else { 1.0 };
    let mut rows = walker(1, 0.0, 0.0, 0.0, 1.2, 20);
    rows.extend((0..=20u32).map(|i| {
        let walked = 0.4 * i.saturating_sub(8) as f32;
        (10 * i, 2, 1.0 + sign * 1.2 * walked, 6.0)
    }));
    rows.extend((0..=20u32).map(|i| {
        let t = 0.4 * i.saturating_sub(5) as f32;
        let (x, y) = if i <= 8 || !turn {
            (-1.5, 8.0 + 1.2 * t)
        } else {
            (-1.5 + 1.2 * (t - 1.2), 8.0 + 1.2 * 1.2)
        };
        (10 * i, 3, x, y)
    }));
    lines(&sorted(rows))
}

#[test]
fn observations_never_depend_on_the_future() {
    let (a, b) = (
        samples_of(&diverging_scene(false), &SceneGeometry::default()),
        samples_of(&diverging_scene(true), &SceneGeometry::default()),
    );
    // Tick 6 (3.0 s) is the last one both variants share.
    let shared = |s: &&crate::data::Sample| s.meta.t0_us <= 1_000_000 + 6 * 500_000;
    let early: Vec<_> = a.iter().filter(shared).collect();
    for s in &early {
        let t = b.iter().find(|t| t.meta.id == s.meta.id).unwrap();
        // Standing person 2 is in view; its heading may not come from its walk.
        assert!(!s.people.is_empty(), "{}", s.meta.id);
        assert_eq!(s.observed(), t.observed(), "{}", s.meta.id);
        assert_eq!(s.people, t.people, "{}", s.meta.id);
        assert_eq!(s.semantics, t.semantics, "{}", s.meta.id);
        assert_eq!(s.depth, t.depth, "{}", s.meta.id);
    }
    // Wearer 1's windows ending at ticks 3..=6 (its first tick has no
    // heading); standing 2 and 3 are not the wearer before they walk.
    let ids: Vec<_> = early.iter().map(|s| s.meta.id.as_str()).collect();
    // (Ids count ticks of the frame clock, which starts 1 s = 2 ticks early.)
    assert_eq!(ids, ["hand/0/5", "hand/0/6", "hand/0/7", "hand/0/8"]);
    assert_eq!(b.iter().filter(shared).count(), 4);
    // Person 3 (track 2) stands until 2.0 s: as the wearer it starts at its
    // first heading, tick 5, so its first window ends at tick 7.
    let first = a
        .iter()
        .filter(|s| s.meta.episode == 2)
        .map(|s| s.meta.t0_us)
        .min()
        .unwrap();
    assert_eq!(first, 1_000_000 + 7 * 500_000);
    // The camera-rate walks obey the same rule: frames up to 3.2 s agree.
    let rec = |turn| parse_tracks_str("hand.txt", &diverging_scene(turn), 0.4).unwrap();
    let cfg = ConvertConfig::default();
    let walks: Vec<Vec<crate::frame::Frame>> = [false, true]
        .iter()
        .map(|t| walk_frames(&rec(*t), &SceneGeometry::default(), &cfg, 15.0, 0, 0.0))
        .collect();
    let upto = |f: &&crate::frame::Frame| f.t_us <= 1_000_000 + 3_200_000;
    let n = walks[0].iter().filter(upto).count();
    // From its first heading (1/15 s) to 3.2 s.
    assert_eq!(n, 48);
    assert_eq!(walks[0][..n], walks[1][..n]);
    assert_ne!(walks[0][n..], walks[1][n..]);
}

#[test]
fn camera_rate_walks_of_the_longest_tracks() {
    // Walkers of 8, 16 and 20 s; the longest two of at least 10 s are chosen.
    let rows = sorted(
        [
            walker(4, 0.5, 4.0, 0.0, 1.0, 20),
            walker(7, -3.0, 0.0, 0.0, 1.0, 40),
            walker(9, 0.0, 0.0, 0.0, 1.0, 50),
        ]
        .concat(),
    );
    let rec = parse_tracks_str("hand.txt", &lines(&rows), 0.4).unwrap();
    let chosen = choose_walkers(&rec, 15.0, 5, 10.0);
    let peds: Vec<u32> = chosen.iter().map(|c| c.ped).collect();
    assert_eq!(peds, [9, 7]);
    // 20 s of track, less the first 1/15 s without a heading.
    assert!((chosen[0].seconds - (20.0 - 1.0 / 15.0)).abs() < 1e-6);
    let cfg = ConvertConfig::default();
    let f = walk_frames(
        &rec,
        &SceneGeometry::default(),
        &cfg,
        15.0,
        chosen[0].track,
        0.0,
    );
    assert_eq!(f.len(), 300);
    for w in f.windows(2) {
        let dt = w[1].t_us - w[0].t_us;
        assert!((66_666..=66_667).contains(&dt), "{dt}");
    }
    assert!(
        f.iter()
            .all(|f| matches!(f.semantics, crate::frame::Scene::Map(_)))
    );
    assert!(f.iter().any(|f| !f.people.is_empty()));
    // Capped at 5 s: 76 frames.
    let f = walk_frames(
        &rec,
        &SceneGeometry::default(),
        &cfg,
        15.0,
        chosen[0].track,
        5.0,
    );
    assert_eq!(f.len(), 76);
}

#[test]
fn the_annotation_step_is_taken_along_each_track() {
    // PETS09-S2L1-like: tracks on alternating odd and even frame ids, each
    // advancing by 2, so the file's frame ids advance by 1.
    let mut rows: Vec<_> = (0..20).map(|i| (2 * i, 1, 0.3 * i as f32, 0.0)).collect();
    rows.extend((0..20).map(|i| (2 * i + 1, 2, 0.0, 0.3 * i as f32)));
    let rec = parse_tracks_str("pets.txt", &lines(&sorted(rows)), 2.0 / 7.0).unwrap();
    assert_eq!(rec.frame_step, 2.0);
    let t = resample(&rec, 0.5);
    // One track each, not broken at every step: 19 steps of 2/7 s = 5.43 s.
    assert_eq!(t.len(), 2);
    assert_eq!(t[0].pos.len(), 11);
}

fn temp_file(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn resampling_to_2hz_with_the_true_step_length() {
    let d = tempfile::tempdir().unwrap();
    // 0.5 m per annotation step, frames 0..=100 (10 steps).
    let rows: Vec<_> = (0..=10).map(|i| (10 * i, 7, 0.5 * i as f32, 2.0)).collect();
    let text = lines(&rows);
    // Standard file: 0.4 s per step, so 1.25 m/s and ticks 0..=8 (0 to 4.0 s).
    let rec = parse_tracks(&temp_file(d.path(), "crowds_zara01.txt", &text)).unwrap();
    assert!((rec.step_s - 0.4).abs() < 1e-12);
    assert_eq!(rec.frame_step, 10.0);
    let t = resample(&rec, 0.5);
    assert_eq!(t.len(), 1);
    assert_eq!((t[0].k0, t[0].pos.len()), (0, 9));
    for (k, p) in t[0].pos.iter().enumerate() {
        assert!(
            (p[0] - 0.625 * k as f32).abs() < 1e-4 && (p[1] - 2.0).abs() < 1e-6,
            "{k}: {p:?}"
        );
    }
    // biwi_eth: a step is 0.4·10/6 s, so 0.75 m/s and ticks 0..=13 (0 to 6.67 s).
    let rec = parse_tracks(&temp_file(d.path(), "biwi_eth_train.txt", &text)).unwrap();
    assert!((rec.step_s - ETH_STEP_S).abs() < 1e-12 && (ETH_STEP_S - 2.0 / 3.0).abs() < 1e-9);
    let t = resample(&rec, 0.5);
    assert_eq!((t[0].k0, t[0].pos.len()), (0, 14));
    for (k, p) in t[0].pos.iter().enumerate() {
        assert!((p[0] - 0.375 * k as f32).abs() < 1e-4, "{k}: {p:?}");
    }
    // A track starting off the grid (frame 7 → 0.28 s) starts at the next tick, 0.5 s.
    let rows: Vec<_> = (0..=10).map(|i| (7 + 10 * i, 1, i as f32, 0.0)).collect();
    let rec = parse_tracks_str("x.txt", &lines(&rows), 0.4).unwrap();
    let t = resample(&rec, 0.5);
    assert_eq!(t[0].k0, 1);
    assert!((t[0].pos[0][0] - (0.5 - 0.28) / 0.4).abs() < 1e-4);
    // A gap of 3 steps breaks the track in two; nothing is invented across it.
    let mut rows: Vec<_> = (0..=10).map(|i| (10 * i, 1, i as f32, 0.0)).collect();
    rows.extend((14..=24).map(|i| (10 * i, 1, i as f32, 0.0)));
    let rec = parse_tracks_str("gap.txt", &lines(&rows), 0.4).unwrap();
    let t = resample(&rec, 0.5);
    assert_eq!(t.len(), 2);
    assert!(t[0].end() <= t[1].k0);
}

#[test]
fn samples_per_track_and_stride() {
    // One wearer with 20 ticks (0..=9.5 s).
    let rows: Vec<_> = (0..=24).map(|i| (10 * i, 1, 0.0, 0.5 * i as f32)).collect();
    let text = lines(&rows);
    let rec = parse_tracks_str("one.txt", &text, 0.4).unwrap();
    assert_eq!(resample(&rec, 0.5)[0].pos.len(), 20);
    let mut out = Vec::new();
    recording_samples(
        &rec,
        &SceneGeometry::default(),
        &ConvertConfig::default(),
        Split::Train,
        0,
        &mut out,
    );
    // The first tick has no heading (it would need the future), so 19 ticks: 10 windows.
    assert_eq!(out.len(), 10);
    for s in &out {
        s.check(3, 7, 648).unwrap();
        let (ade, fde) = cv_errors(s).unwrap();
        assert!(ade < 1e-3 && fde < 1e-3, "straight walk: {ade} {fde}");
    }
    let cfg = ConvertConfig {
        stride: 2,
        ..ConvertConfig::default()
    };
    let mut out = Vec::new();
    recording_samples(
        &rec,
        &SceneGeometry::default(),
        &cfg,
        Split::Train,
        0,
        &mut out,
    );
    assert_eq!(out.len(), 5);
    // Too short a track (9 ticks) gives nothing.
    let rec = parse_tracks_str("short.txt", &lines(&rows[..11]), 0.4).unwrap();
    let mut out = Vec::new();
    recording_samples(
        &rec,
        &SceneGeometry::default(),
        &ConvertConfig::default(),
        Split::Train,
        0,
        &mut out,
    );
    assert!(out.is_empty());
}

#[test]
fn walls_show_in_the_maps_and_hide_people() {
    // A wall across the path 1.6 m ahead of the wearer (walking +y at 0.25 m/s:
    // a wearer needs a heading), a person 4 m ahead behind it (shuffling at
    // 0.15 m/s: too slow for a heading, so facing the wearer).
    let geo = parse_obstacles_str(
        "obst.txt",
        "l\t-5\t-3.5\t5\t-3.5\t1\n-\nl\t-9\t-9\t9\t-9\t1\n",
    )
    .unwrap();
    assert_eq!(geo.layout.walls.len(), 1);
    assert_eq!(geo.boundary.len(), 1);
    let rows = sorted(
        [
            walker(1, 0.0, -5.5, 0.0, 0.25, 20),
            walker(2, 0.0, -1.5, 0.0, 0.15, 20),
        ]
        .concat(),
    );
    let samples = samples_of(&lines(&rows), &geo);
    let s = samples.iter().find(|s| s.meta.episode == 0).unwrap();
    assert!(s.people.is_empty(), "seen through a wall: {:?}", s.people);
    let crate::data::SceneSeq::Maps(m) = &s.semantics else {
        panic!("no maps")
    };
    let wall = crate::frame::SemanticClass::Wall as u8;
    assert!(m[0].cells.iter().filter(|c| **c == wall).count() > 100);
    assert!(!s.truth.as_ref().unwrap().walls.is_empty());
}

#[test]
fn malformed_input_names_file_and_line() {
    let d = tempfile::tempdir().unwrap();
    let good = "0\t1\t1.0\t2.0\n10\t1\t1.5\t2.0\n";
    let cases = [
        ("three.txt", format!("{good}20\t1\t2.0\n"), 3, "4 columns"),
        (
            "five.txt",
            format!("0\t1\t1.0\t2.0\t0.3\n{good}"),
            1,
            "found 5",
        ),
        (
            "nan.txt",
            format!("{good}20\t1\tNaN\t2.0\n"),
            3,
            "not a finite",
        ),
        (
            "inf.txt",
            format!("{good}\n\n20\t1\t1.0\tinf\n"),
            5,
            "not a finite",
        ),
        (
            "word.txt",
            format!("frame\tped\tx\ty\n{good}"),
            1,
            "not a number",
        ),
        (
            "neg.txt",
            format!("{good}20\t-1\t1.0\t2.0\n"),
            3,
            "non-negative",
        ),
        ("frac.txt", format!("{good}20\t1.5\t1.0\t2.0\n"), 3, "whole"),
    ];
    for (name, text, line, why) in cases {
        let p = temp_file(d.path(), name, &text);
        let e = parse_tracks(&p).unwrap_err();
        let m = e.to_string();
        assert_eq!(e.line, Some(line), "{m}");
        assert!(
            m.contains(name) && m.contains(&format!("line {line}")) && m.contains(why),
            "{m}"
        );
    }
    let e = parse_tracks(&temp_file(d.path(), "empty.txt", "\n\n")).unwrap_err();
    assert!(e.to_string().contains("empty.txt"), "{e}");
    let e = parse_tracks(&d.path().join("absent.txt")).unwrap_err();
    assert!(e.to_string().contains("absent.txt"), "{e}");
    for (text, line) in [
        ("l\t0\t0\t1\t1\t1\np\t1\t2\n", 2),
        ("c\t0\t0\n", 1),
        ("c\t0\t0\tnan\n", 1),
        ("l\t0\t0\t1\n", 1),
        ("c\t0\t0\t-1\n", 1),
    ] {
        let p = temp_file(d.path(), "obstacles_world.txt", text);
        let e = parse_obstacles(&p).unwrap_err();
        assert_eq!(e.line, Some(line), "{e}");
        assert!(e.to_string().contains("obstacles_world.txt"), "{e}");
    }
}

#[test]
fn converter_writes_a_dataset_per_scene_and_part() {
    let data = tempfile::tempdir().unwrap();
    let out = tempfile::tempdir().unwrap();
    let rows = sorted(
        [
            walker(1, 2.0, 1.0, 0.0, 1.2, 14),
            walker(2, 2.0, 4.0, 0.3, 1.0, 14),
        ]
        .concat(),
    );
    let text = lines(&rows);
    for (part, file) in [
        ("train", "crowds_zara02_train.txt"),
        ("val", "crowds_zara02_val.txt"),
        ("test", "crowds_zara01.txt"),
    ] {
        let dir = data.path().join("zz").join(part);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(file), &text).unwrap();
    }
    std::fs::create_dir_all(data.path().join("maps/zara")).unwrap();
    std::fs::write(
        data.path().join("maps/zara/obstacles_world.txt"),
        "c\t9\t9\t0.5\n-\n",
    )
    .unwrap();
    let reps = convert_scene(
        data.path(),
        "zz",
        out.path(),
        &ConvertConfig::default(),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(reps.len(), 3);
    // 14 steps of 0.4 s = 5.6 s: ticks 0..=11, headings from tick 1, so
    // 11 - 10 + 1 = 2 windows per walker.
    for r in &reps {
        assert_eq!(r.coverage.samples, 4, "{}", r.part);
        assert_eq!(r.wearers, 2);
    }
    let dir = out.path().join("zz");
    let m = Manifest::load(&dir).unwrap();
    assert_eq!(m.source, "eth-ucy");
    assert_eq!(m.splits.len(), 2);
    for split in [Split::Train, Split::Test] {
        let (mut r, n) = m.open_split(&dir, split).unwrap();
        let mut k = 0;
        while let Some(s) = r.next_sample().unwrap() {
            assert_eq!(s.meta.split, split);
            k += 1;
        }
        check_count(&r, n).unwrap();
        assert_eq!(k, 4);
    }
    let val = Manifest::load(&dir.join("val")).unwrap();
    assert_eq!(val.splits[0].file, "val.egd");
    assert_eq!(val.splits[0].samples, 4);
    assert!(val.settings.contains("part=val"));
}

#[test]
fn shared_zara1_test_split_matches_the_cv_reference() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/eth_ucy");
    if !root.join("zara1/test/crowds_zara01.txt").is_file() {
        println!(
            "note: {} absent, skipping the real-data check",
            root.display()
        );
        return;
    }
    let rec = parse_tracks(&root.join("zara1/test/crowds_zara01.txt")).unwrap();
    let geo = parse_obstacles(&root.join("maps/zara/obstacles_world.txt")).unwrap();
    assert!(!geo.layout.walls.is_empty() && !geo.layout.pillars.is_empty());
    let mut out = Vec::new();
    let st = recording_samples(
        &rec,
        &geo,
        &ConvertConfig::default(),
        Split::Test,
        0,
        &mut out,
    );
    assert_eq!(st.mismatches, 0);
    let (ra, rf, rn) = reference_cv("zara1").unwrap();
    let n = out.len() as f64;
    assert!(
        (n - rn as f64).abs() < 0.1 * rn as f64,
        "{n} windows, reference {rn}"
    );
    let (mut ade, mut fde) = (0.0, 0.0);
    let mut seen = 0;
    for s in &out {
        s.check(3, 7, 648).unwrap();
        let (a, f) = cv_errors(s).unwrap();
        ade += a as f64 / n;
        fde += f as f64 / n;
        seen += s.people.iter().any(|t| t.obs.iter().any(|o| o.is_some())) as usize;
    }
    println!("zara1 test: {n} windows, CV ADE/FDE {ade:.3}/{fde:.3} (reference {ra}/{rf}, {rn})");
    assert!((ade - ra).abs() < 0.25 * ra && (fde - rf).abs() < 0.25 * rf);
    // A busy street: most wearers see someone.
    assert!(seen as f64 > 0.5 * n, "{seen} of {n}");
}

mod fuzz {
    use super::*;
    use proptest::prelude::*;

    fn row() -> impl Strategy<Value = String> {
        prop_oneof![
            8 => (0u32..60, 0u32..4, -20.0f32..20.0, -20.0f32..20.0)
                .prop_map(|(f, p, x, y)| format!("{}\t{p}.0\t{x}\t{y}", 10 * f)),
            1 => "[ -~\t]{0,30}",
            1 => (0u32..600, 0u32..4).prop_map(|(f, p)| format!("{f}\t{p}\t1e9\t0")),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        #[test]
        fn any_text_is_a_result_never_a_panic(rows in proptest::collection::vec(row(), 0..60)) {
            let text = rows.join("\n");
            if let Ok(rec) = parse_tracks_str("fuzz.txt", &text, 0.4) {
                let cfg = ConvertConfig { maps: false, ..ConvertConfig::default() };
                let mut out = Vec::new();
                let st = recording_samples(&rec, &SceneGeometry::default(), &cfg, Split::Train, 0, &mut out);
                prop_assert_eq!(st.mismatches, 0);
                for s in &out {
                    prop_assert!(s.check(3, 7, 648).is_ok());
                }
            }
            let _ = parse_obstacles_str("fuzz_obstacles.txt", &text);
        }
    }
}
