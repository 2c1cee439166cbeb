//! The TISS loader on small pickles made by `tests/fixtures/make_tiss_fixture.py`
//! in the README's structure: numpy arrays (protocols 2, 4, 5) and plain lists
//! load to the same samples; a missing key or a wrong shape is an error that
//! names the file and the sample id; random bytes never panic.

use std::path::PathBuf;

use egonav::data::tiss::{load, load_bytes, unpickle};
use egonav::data::{Sample, SceneSeq, Split};
use proptest::prelude::*;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn loaded(name: &str) -> Vec<Sample> {
    load(&fixture(name), Split::Train).unwrap_or_else(|e| panic!("{e}"))
}

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() < 1e-4
}

#[test]
fn numpy_fixture_loads_into_samples() {
    let s = loaded("tiss_numpy.pkl");
    assert_eq!(s.len(), 2);
    assert_eq!(s[0].meta.id, "seq01_000");
    assert_eq!(s[1].meta.id, "seq01_001");
    assert_eq!(s[0].meta.source, "tiss");
    for x in &s {
        x.check(3, 7, 8).unwrap();
        assert!(close(x.dt, 0.5), "dt {}", x.dt);
        // Relative to the first pose.
        assert!(x.poses[0][..3].iter().all(|v| v.abs() < 1e-6));
        assert!(close(x.poses[0][6], 1.0));
    }
    // Straight walk: 0.6 m per tick along camera z.
    let p = &s[0].poses;
    for (i, q) in p.iter().enumerate() {
        assert!(close(q[2], 0.6 * i as f32), "tick {i}: {q:?}");
        assert!(close(q[0], 0.0));
    }
    // The turning walker ends up right of straight ahead (+x), yawed right.
    let last = s[1].poses[9];
    assert!(last[0] > 0.5, "{last:?}");
    let yaw = 2.0 * last[4].atan2(last[6]);
    assert!(close(yaw, 0.2 * 0.5 * 9.0), "yaw {yaw}");
    assert!(s[0].people.is_empty());
    // Person indices 0 then 1 whatever the dict order; index 1 unseen at tick 0.
    let people = &s[1].people;
    assert_eq!(people.len(), 2);
    let o = people[0].obs[2].as_ref().unwrap();
    assert_eq!(o.center, [204.0, 140.0]);
    assert_eq!(o.bbox, [194.0, 100.0, 214.0, 180.0]);
    assert_eq!(o.keypoints[1], [204.5, 103.0]);
    assert!(people[1].obs[0].is_none());
    assert_eq!(people[1].obs[1].as_ref().unwrap().center, [302.0, 150.0]);
    match (&s[1].semantics, &s[1].depth) {
        (SceneSeq::Codes(a), SceneSeq::Codes(b)) => {
            assert_eq!(a.len(), 3);
            assert_eq!(a[0].len(), 8);
            assert!(close(a[2][3], 3.0 + 0.25 + 0.03));
            assert!(close(b[1][0], 4.125));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn lists_and_other_protocols_load_the_same() {
    let base = loaded("tiss_numpy.pkl");
    for name in ["tiss_lists.pkl", "tiss_numpy_p2.pkl", "tiss_numpy_p5.pkl"] {
        let s = loaded(name);
        assert_eq!(s.len(), base.len(), "{name}");
        for (a, b) in s.iter().zip(&base) {
            assert_eq!(a.meta.id, b.meta.id, "{name}");
            assert_eq!(a.people, b.people, "{name}");
            assert_eq!(a.semantics, b.semantics, "{name}");
            for (p, q) in a.poses.iter().zip(&b.poses) {
                assert!(
                    p.iter().zip(q).all(|(x, y)| close(*x, *y)),
                    "{name}: {p:?} {q:?}"
                );
            }
        }
    }
}

#[test]
fn missing_key_names_file_and_sample() {
    let e = load(&fixture("tiss_missing_key.pkl"), Split::Test).unwrap_err();
    let m = e.to_string();
    assert!(m.contains("tiss_missing_key.pkl"), "{m}");
    assert_eq!(e.sample.as_deref(), Some("seq01_001"), "{m}");
    assert!(m.contains("depth_encoding"), "{m}");
}

#[test]
fn wrong_shapes_name_file_and_sample() {
    let e = load(&fixture("tiss_bad_shape.pkl"), Split::Test).unwrap_err();
    let m = e.to_string();
    assert!(
        m.contains("tiss_bad_shape.pkl") && m.contains("seq01_001"),
        "{m}"
    );
    assert!(
        m.contains("camera_wearer_traj") && m.contains("(9, 8)"),
        "{m}"
    );
    let e = load(&fixture("tiss_bad_keypoints.pkl"), Split::Test).unwrap_err();
    let m = e.to_string();
    assert!(m.contains("seq01_000") && m.contains("keypoints"), "{m}");
}

#[test]
fn truncated_and_foreign_pickles_are_errors() {
    let bytes = std::fs::read(fixture("tiss_numpy.pkl")).unwrap();
    for cut in [0, 1, 10, bytes.len() / 2, bytes.len() - 1] {
        let e = load_bytes("x.pkl", &bytes[..cut], Split::Train).unwrap_err();
        assert!(e.to_string().starts_with("x.pkl: "), "{e}");
    }
    // A pickle of a list, not a dict of samples.
    let e = load_bytes("y.pkl", b"\x80\x04]\x94.", Split::Train).unwrap_err();
    assert!(e.to_string().contains("dict"), "{e}");
    assert!(unpickle(b"\x80\x04\x8e\xff\xff\xff\xff\xff\xff\xff\x7f").is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]
    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        let _ = load_bytes("r.pkl", &bytes, Split::Train);
    }

    #[test]
    fn damaged_fixture_never_panics(at in 0usize..4403, v in any::<u8>(), cut in 0usize..4403) {
        let mut bytes = std::fs::read(fixture("tiss_numpy.pkl")).unwrap();
        let at = at % bytes.len();
        bytes[at] = v;
        bytes.truncate(cut.max(at + 1));
        let _ = load_bytes("d.pkl", &bytes, Split::Train);
    }
}

#[test]
fn shared_reference_bomb_is_an_error() {
    // l = []; l = [l, l]; ... 40 times: 2^40 nodes if expanded naively.
    let mut p = vec![0x80, 4, b']', b'q', 0];
    for i in 0..40u8 {
        p.extend([b'h', i, b'h', i, 0x86, b'q', i + 1]);
    }
    p.push(b'.');
    let e = unpickle(&p).unwrap_err();
    assert!(e.contains("too many"), "{e}");
}

#[test]
fn converted_dataset_reads_back_the_same_samples() {
    use egonav::data::format::{Manifest, check_count};
    let dir = tempfile::tempdir().unwrap();
    let counts = egonav::data::tiss::convert(
        &[
            (fixture("tiss_numpy.pkl"), Split::Train),
            (fixture("tiss_lists.pkl"), Split::Test),
        ],
        dir.path(),
    )
    .unwrap();
    assert_eq!(counts, vec![(Split::Train, 2), (Split::Test, 2)]);
    let m = Manifest::load(dir.path()).unwrap();
    assert_eq!((m.source.as_str(), m.code_dim), ("tiss", 8));
    let (mut r, n) = m.open_split(dir.path(), Split::Train).unwrap();
    let back: Vec<Sample> = std::iter::from_fn(|| r.next_sample().unwrap()).collect();
    check_count(&r, n).unwrap();
    assert_eq!(back, loaded("tiss_numpy.pkl"));
}

#[test]
fn numpy_1_module_path_loads_too() {
    // numpy 1.x (as the 2022 TISS files would be) names the reconstructor
    // `numpy.core.multiarray`, numpy 2 `numpy._core.multiarray`.
    let bytes = std::fs::read(fixture("tiss_numpy_p2.pkl")).unwrap();
    let text = bytes.clone();
    let from = b"numpy._core.multiarray\n_reconstruct";
    let to = b"numpy.core.multiarray\n_reconstruct";
    let mut out = Vec::new();
    let mut i = 0;
    let mut n = 0;
    while i < text.len() {
        if text[i..].starts_with(from) {
            out.extend_from_slice(to);
            i += from.len();
            n += 1;
        } else {
            out.push(text[i]);
            i += 1;
        }
    }
    assert!(n > 0);
    let s = load_bytes("np1.pkl", &out, Split::Train).unwrap();
    assert_eq!(s, loaded("tiss_numpy_p2.pkl"));
}

#[test]
fn tiss_samples_draw() {
    for s in loaded("tiss_numpy.pkl") {
        let svg = egonav::data::picture::sample_svg(&s, &egonav::frame::Camera::default());
        assert!(svg.contains("semantics code, 8 values"), "{svg}");
    }
}

/// Bytes that look like a pickle: a protocol header, then opcodes this reader
/// knows with short arguments, so the fuzzing gets past the first byte.
fn pickle_like() -> impl Strategy<Value = Vec<u8>> {
    let op = prop_oneof![
        Just(vec![b'}']),
        Just(vec![b']']),
        Just(vec![b')']),
        Just(vec![b'(']),
        Just(vec![b'N']),
        Just(vec![b's']),
        Just(vec![b'u']),
        Just(vec![b'a']),
        Just(vec![b'e']),
        Just(vec![b't']),
        Just(vec![0x85]),
        Just(vec![0x86]),
        Just(vec![0x87]),
        Just(vec![0x94]),
        Just(vec![b'R']),
        Just(vec![b'b']),
        Just(vec![0x93]),
        Just(vec![b'.']),
        any::<u8>().prop_map(|v| vec![b'K', v]),
        any::<u8>().prop_map(|v| vec![b'h', v % 8]),
        any::<[u8; 8]>().prop_map(|v| [&[b'G'][..], &v].concat()),
        "[a-z_.]{0,12}".prop_map(|s| [&[0x8c, s.len() as u8][..], s.as_bytes()].concat()),
        Just([&[0x8c, 5][..], b"numpy"].concat()),
        Just([&[0x8c, 5][..], b"dtype"].concat()),
        Just([&[0x8c, 12][..], b"_reconstruct"].concat()),
        Just([&[0x8c, 2][..], b"f4"].concat()),
        proptest::collection::vec(any::<u8>(), 0..12).prop_map(|b| [
            &[b'C', b.len() as u8][..],
            &b
        ]
        .concat()),
    ];
    proptest::collection::vec(op, 0..80).prop_map(|ops| [vec![0x80, 4], ops.concat()].concat())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]
    #[test]
    fn pickle_like_bytes_never_panic(bytes in pickle_like()) {
        let _ = load_bytes("p.pkl", &bytes, Split::Train);
    }
}

/// `egonav-train tiss`: the pickles of a folder, split by file name, into a
/// dataset directory that `DatasetReader` and `stats` read; a pickle whose
/// name says no split is an error naming it.
#[cfg(feature = "train")]
#[test]
fn tiss_command_converts_a_folder_of_pickles() {
    use egonav::data::format::{DatasetReader, Manifest};
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("tiss");
    std::fs::create_dir_all(&data).unwrap();
    std::fs::copy(fixture("tiss_numpy.pkl"), data.join("tiss_train.pkl")).unwrap();
    std::fs::copy(fixture("tiss_lists.pkl"), data.join("TISS_test.pickle")).unwrap();
    std::fs::write(data.join("README.txt"), "not a pickle").unwrap();
    let out = dir.path().join("out");
    let run = |args: &[&std::ffi::OsStr]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_egonav-train"))
            .args(args)
            .output()
            .unwrap();
        (
            o.status.success(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let (ok, stdout, stderr) = run(&[
        "tiss".as_ref(),
        "--data".as_ref(),
        data.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert!(ok, "{stdout}{stderr}");
    assert!(
        stdout.contains("train: 2 samples") && stdout.contains("test: 2 samples"),
        "{stdout}"
    );
    let m = Manifest::load(&out).unwrap();
    assert_eq!(m.source, "tiss");
    assert_eq!(
        m.settings,
        "train from tiss_train.pkl; test from TISS_test.pickle"
    );
    let mut r = DatasetReader::open(&out.join("train.egd")).unwrap();
    assert_eq!(r.header().split, Split::Train);
    let back: Vec<Sample> = std::iter::from_fn(|| r.next_sample().unwrap()).collect();
    assert_eq!(back, loaded("tiss_numpy.pkl"));
    let test = egonav::train::cli::load_split(&out, Split::Test, 0).unwrap();
    assert_eq!(test.len(), 2);
    assert!(test.iter().all(|s| s.meta.split == Split::Test));
    let (ok, stdout, stderr) = run(&["stats".as_ref(), out.as_os_str()]);
    assert!(ok, "{stdout}{stderr}");
    assert!(
        stdout.contains("source tiss")
            && stdout.contains("train: 2 samples")
            && stdout.contains("test: 2 samples"),
        "{stdout}"
    );
    // A pickle that names no split.
    std::fs::copy(fixture("tiss_numpy.pkl"), data.join("extra.pkl")).unwrap();
    let (ok, _, stderr) = run(&[
        "tiss".as_ref(),
        "--data".as_ref(),
        data.as_os_str(),
        "--out".as_ref(),
        dir.path().join("o2").as_os_str(),
    ]);
    assert!(
        !ok && stderr.contains("extra.pkl: the name must contain `train` or `test`"),
        "{stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
}
