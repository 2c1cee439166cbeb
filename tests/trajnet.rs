//! TrajNet conversion on a small inline Stanford-Drone-like fixture: the step
//! length from each file (frame-id step over the folder's frame rate, PETS'
//! 2/7 s), the wearer speed rule, the time split into train and val, the
//! licences in the manifest, errors naming file and line; and, when the
//! shared data is present, the real files' step lengths.

use std::fmt::Write as _;
use std::path::Path;

use egonav::data::eth_ucy::ConvertConfig;
use egonav::data::format::{Manifest, check_count};
use egonav::data::trajnet::{self, config, convert, parse_str, split_in_time};
use egonav::data::{SceneSeq, Split};

/// `frame ped x y`, space-separated as in the TrajNet files; `ids` frame ids
/// per 0.4 s annotation step, from `f0`, 20 annotations per track as in TrajNet.
fn track(
    ped: u32,
    f0: u32,
    ids: u32,
    x0: f32,
    y0: f32,
    vx: f32,
    vy: f32,
) -> Vec<(u32, u32, f32, f32)> {
    (0..20)
        .map(|i| {
            let t = 0.4 * i as f32;
            (f0 + ids * i, ped, x0 + vx * t, y0 + vy * t)
        })
        .collect()
}

fn text(mut rows: Vec<(u32, u32, f32, f32)>) -> String {
    rows.sort_by_key(|r| (r.0, r.1));
    let mut s = String::new();
    for (f, p, x, y) in rows {
        writeln!(s, "{f} {p} {x:.2} {y:.2}").unwrap();
    }
    s
}

/// Two walkers, a person standing ahead of them, a cyclist; and a later walker
/// whose track lies mostly in the last fifth of the recording.
fn stanford() -> String {
    text(
        [
            track(1, 0, 12, 0.0, 0.0, 0.0, 1.2),
            track(2, 0, 12, 1.0, -2.0, 0.0, 1.1),
            track(3, 0, 12, 0.5, 12.0, 0.0, 0.0),
            track(4, 0, 12, -3.0, 0.0, 0.0, 5.0),
            track(5, 700, 12, 0.0, 0.0, 1.2, 0.0),
        ]
        .concat(),
    )
}

#[test]
fn step_length_from_the_file_and_its_frame_rate() {
    let rec = parse_str("stanford/x.txt", &stanford(), 30.0).unwrap();
    assert_eq!(rec.frame_step, 12.0);
    assert!((rec.step_s - 0.4).abs() < 1e-12);
    // PETS09-S2L1: tracks on odd and even ids, 2 apart, at 7 fps.
    let mut rows = track(1, 0, 2, 0.0, 0.0, 0.0, 1.0);
    rows.extend(track(2, 1, 2, 3.0, 0.0, 0.0, 1.0));
    let rec = parse_str("mot/pets.txt", &text(rows), 7.0).unwrap();
    assert_eq!(rec.frame_step, 2.0);
    assert!((rec.step_s - 2.0 / 7.0).abs() < 1e-12);
}

#[test]
fn the_time_split_shares_no_moment() {
    let rec = parse_str("x.txt", &stanford(), 30.0).unwrap();
    let (a, b) = split_in_time(&rec, 0.2);
    assert_eq!(a.rows.len() + b.rows.len(), rec.rows.len());
    let last_train = a.rows.iter().map(|r| r.frame).fold(f64::MIN, f64::max);
    let first_val = b.rows.iter().map(|r| r.frame).fold(f64::MAX, f64::min);
    // The cut at 80 % of frames 0..=928.
    assert!(
        last_train < 742.4 && first_val >= 742.4,
        "{last_train} {first_val}"
    );
    assert_eq!(a.name, rec.name);
}

#[test]
fn converter_writes_train_and_val_with_licences() {
    let data = tempfile::tempdir().unwrap();
    let out = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(data.path().join("stanford")).unwrap();
    std::fs::write(data.path().join("stanford/gates_9.txt"), stanford()).unwrap();
    let mut rows = track(1, 0, 2, 0.0, 0.0, 0.0, 1.0);
    rows.extend(track(2, 1, 2, 0.5, 3.0, 0.0, 1.0));
    // A later walker, so the first two lie before the val cut.
    rows.extend(track(3, 200, 2, 0.0, 0.0, 1.0, 0.0));
    std::fs::create_dir_all(data.path().join("mot")).unwrap();
    std::fs::write(data.path().join("mot/PETS09-S2L1.txt"), text(rows)).unwrap();
    let cfg = config(&ConvertConfig::default());
    let reps = convert(data.path(), out.path(), &cfg, &mut |_| {}).unwrap();
    assert_eq!(reps.len(), 2);
    let (train, val) = (&reps[0], &reps[1]);
    // gates_9: walkers 1 and 2 (7.6 s: ticks 0..=15, headings from tick 1,
    // 6 windows each); 3 stands and 4 cycles at 5 m/s, so neither is the wearer.
    let g = &train.recordings[0];
    assert_eq!(g.name, "gates_9");
    assert_eq!((g.coverage.samples, g.wearers), (12, 2));
    assert_eq!((g.tracks.long, g.tracks.no_start, g.tracks.fast), (4, 1, 1));
    // PETS: 19 steps of 2/7 s = 5.4 s, ticks 0..=10 (11), headings from tick 1: one window each.
    let p = &train.recordings[1];
    assert_eq!(
        (p.name.as_str(), p.coverage.samples, p.wearers),
        ("PETS09-S2L1", 2, 2)
    );
    // Walker 5 of gates_9 and walker 3 of PETS are (mostly) after the cut:
    // their samples are in val only.
    assert_eq!(val.recordings[0].wearers, 1);
    assert_eq!(
        (
            val.recordings[1].coverage.samples,
            val.recordings[1].wearers
        ),
        (1, 1)
    );
    assert!(val.coverage.samples > 0);
    let m = Manifest::load(out.path()).unwrap();
    assert_eq!(m.source, "trajnet");
    assert!(
        m.settings.contains("SDD:CC-BY-NC-SA-3.0") && m.settings.contains("PETS2009"),
        "{}",
        m.settings
    );
    let (mut r, n) = m.open_split(out.path(), Split::Train).unwrap();
    let mut k = 0;
    while let Some(s) = r.next_sample().unwrap() {
        s.check(3, 7, 648).unwrap();
        assert_eq!(s.meta.source, "trajnet");
        // Maps of the open floor: floor and people, never walls or obstacles.
        let SceneSeq::Maps(maps) = &s.semantics else {
            panic!("no maps")
        };
        let wall = egonav::frame::SemanticClass::Wall as u8;
        let obstacle = egonav::frame::SemanticClass::Obstacle as u8;
        assert!(
            maps.iter()
                .flat_map(|m| &m.cells)
                .all(|c| *c != wall && *c != obstacle)
        );
        k += 1;
    }
    check_count(&r, n).unwrap();
    assert_eq!(k, 14);
    let v = Manifest::load(&out.path().join("val")).unwrap();
    assert_eq!(v.splits[0].file, "val.egd");
    assert_eq!(v.splits[0].samples, val.coverage.samples);
    assert!(v.settings.contains("part=val") && v.settings.contains("licences="));
}

#[test]
fn bad_files_are_named_with_their_line() {
    let data = tempfile::tempdir().unwrap();
    let out = tempfile::tempdir().unwrap();
    let e = convert(
        data.path(),
        out.path(),
        &config(&ConvertConfig::default()),
        &mut |_| {},
    )
    .unwrap_err();
    assert!(e.to_string().contains("no stanford/"), "{e}");
    std::fs::create_dir_all(data.path().join("crowds")).unwrap();
    std::fs::write(data.path().join("crowds/a.txt"), "0 1 1.0 2.0\n10 1 1.5\n").unwrap();
    let e = convert(
        data.path(),
        out.path(),
        &config(&ConvertConfig::default()),
        &mut |_| {},
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("a.txt: line 2: expected 4 columns"),
        "{e}"
    );
}

#[cfg(feature = "train")]
#[test]
fn trajnet_subcommand_prints_a_summary() {
    let data = tempfile::tempdir().unwrap();
    let out = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(data.path().join("stanford")).unwrap();
    std::fs::write(data.path().join("stanford/gates_9.txt"), stanford()).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_egonav-train"))
        .args(["trajnet", "--no-maps", "--data"])
        .arg(data.path())
        .arg("--out")
        .arg(out.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("train: 12 samples, 2 wearers"), "{stdout}");
    assert!(stdout.contains("gates_9"), "{stdout}");
    assert!(Manifest::load(&out.path().join("val")).is_ok());
}

#[test]
fn shared_trajnet_files_have_their_true_step() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/trajnet");
    if !root.join("mot/PETS09-S2L1.txt").is_file() {
        println!(
            "note: {} absent, skipping the real-data check",
            root.display()
        );
        return;
    }
    for (path, fps) in trajnet::files(&root).unwrap() {
        let text = std::fs::read_to_string(&path).unwrap();
        let rec = parse_str(&path.display().to_string(), &text, fps).unwrap();
        let pets = path.ends_with("mot/PETS09-S2L1.txt");
        let want = if pets { 2.0 / 7.0 } else { 0.4 };
        assert!(
            (rec.step_s - want).abs() < 1e-9,
            "{}: {}",
            path.display(),
            rec.step_s
        );
        if pets {
            assert_eq!(rec.frame_step, 2.0);
        }
    }
}
