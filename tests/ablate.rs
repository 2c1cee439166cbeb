//! `ablate` end to end on a tiny synthetic set: the tables, CSV and charts
//! are written, its constant-velocity row is the runtime fallback's error on
//! the same samples, and a second run reuses the cached rows.
#![cfg(feature = "train")]

mod common;

use egonav::data::Split;
use egonav::data::synth::{GenConfig, generate};
use egonav::predict::cv::ConstantVelocity;
use egonav::train::ablate::{AblateArgs, ablate};
use egonav::train::cli::load_split;

#[test]
fn ablate_writes_tables_and_charts_and_resumes_from_its_rows() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("synth");
    generate(&GenConfig { seed: 9, train: 120, test: 40, ..GenConfig::default() }, &data, &mut |_, _, _| {}).unwrap();
    let out = dir.path().join("out");
    let model = common::tiny_model_args();
    let args = AblateArgs {
        data: vec![data.clone()],
        out: out.clone(),
        tables: vec![1, 2],
        modalities: vec!["pose".into()],
        model,
        baseline_epochs: 1,
        gpr_points: 40,
        skip: vec![],
        scene_epochs: 1,
        limit: 0,
        test_limit: 0,
        train_stride: 1,
        ensemble: 1,
        mirror_test: false,
    };
    ablate(&args).unwrap();
    let o = out.join("synth");
    for f in ["table1.md", "table2.md", "tables.csv", "fig6b-horizon.svg", "fig7-0-xz.svg", "fig7-2-zy.svg", "training-cxa-cxa-yp.svg"] {
        let p = o.join(f);
        assert!(p.exists() && std::fs::metadata(&p).unwrap().len() > 100, "{} missing or empty", p.display());
    }
    let t2 = std::fs::read_to_string(o.join("table2.md")).unwrap();
    for name in ["cascaded cross-attention", "average pooling", "max pooling", "linear + ReLU"] {
        assert!(t2.contains(name), "{t2}");
    }
    // The CV row equals the runtime fallback on the test split.
    let test = load_split(&data, Split::Test, 0).unwrap();
    let (cv, _) = egonav::train::eval::evaluate(&mut ConstantVelocity, &test);
    let csv = std::fs::read_to_string(o.join("tables.csv")).unwrap();
    let row: Vec<&str> = csv.lines().find(|l| l.starts_with("1,constant velocity,")).unwrap().split(',').collect();
    let e: f64 = row[5].parse().unwrap();
    assert!((e - cv.e_mse).abs() < 1e-6 * cv.e_mse, "CV row (f32 paths) {e} vs runtime {}", cv.e_mse);
    assert_eq!(row[2].parse::<usize>().unwrap(), test.len());
    // A second run reuses every cached row (none is rewritten).
    let stamp = |k: &str| std::fs::metadata(o.join("rows").join(format!("{k}.toml"))).unwrap().modified().unwrap();
    let before: Vec<_> = ["cv", "random", "gpr", "cxa-cxa-yp", "cxa-max-yp"].iter().map(|k| stamp(k)).collect();
    ablate(&args).unwrap();
    let after: Vec<_> = ["cv", "random", "gpr", "cxa-cxa-yp", "cxa-max-yp"].iter().map(|k| stamp(k)).collect();
    assert_eq!(before, after);
    // Test-time mirroring changes the CXA rows' labels, so those rows (and
    // only those) are scored again, from the trained models.
    let mirrored = AblateArgs { mirror_test: true, ..args.clone() };
    ablate(&mirrored).unwrap();
    let again: Vec<_> = ["cv", "random", "gpr", "cxa-cxa-yp", "cxa-max-yp"].iter().map(|k| stamp(k)).collect();
    assert_eq!(again[..3], after[..3]);
    assert!(again[3] != after[3] && again[4] != after[4]);
    let t1 = std::fs::read_to_string(o.join("table1.md")).unwrap();
    assert!(t1.contains("CXA-Transformer Y+P (test-time mirroring) |"), "{t1}");
    // Scene rows: maps become codes through autoencoders trained on the set;
    // two seeds per row, scored by their mean forecast; two datasets (the
    // same files under a second name) give the averaged table.
    let second = dir.path().join("again");
    std::os::unix::fs::symlink(&data, &second).unwrap();
    let scene = AblateArgs { data: vec![data.clone(), second], out: dir.path().join("scene"), tables: vec![2], modalities: vec!["semantics".into()], ensemble: 2, ..args };
    ablate(&scene).unwrap();
    let o = dir.path().join("scene").join("synth");
    assert!(o.join("scene-encoders.postcard").exists());
    assert!(o.join("runs/cxa-max-ys-s2/model.egm").exists());
    let t2 = std::fs::read_to_string(o.join("table2.md")).unwrap();
    assert_eq!(t2.lines().filter(|l| l.contains("Y+S (mean of 2 seeds) |")).count(), 4, "{t2}");
    assert!(!t2.contains("skipped"), "{t2}");
    let avg = std::fs::read_to_string(dir.path().join("scene/table2-average.md")).unwrap();
    assert!(avg.contains("| synth ADE m | synth E-MSE | again ADE m |"), "{avg}");
    assert_eq!(avg.lines().filter(|l| l.contains("(mean of 2 seeds) |")).count(), 4, "{avg}");
    assert!(avg.lines().any(|l| l.starts_with("| cascaded cross-attention Y+S") && l.ends_with("| +0.0 % | +0.0 % |")), "{avg}");
    assert!(!dir.path().join("scene/table1-average.md").exists());
}
