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
    generate(
        &GenConfig {
            seed: 9,
            train: 120,
            test: 40,
            ..GenConfig::default()
        },
        &data,
        &mut |_, _, _| {},
    )
    .unwrap();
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
        extra_data: vec![],
        init: None,
    };
    ablate(&args).unwrap();
    let o = out.join("synth");
    for f in [
        "table1.md",
        "table2.md",
        "tables.csv",
        "fig6b-horizon.svg",
        "fig7-0-xz.svg",
        "fig7-2-zy.svg",
        "training-cxa-cxa-yp.svg",
    ] {
        let p = o.join(f);
        assert!(
            p.exists() && std::fs::metadata(&p).unwrap().len() > 100,
            "{} missing or empty",
            p.display()
        );
    }
    let t2 = std::fs::read_to_string(o.join("table2.md")).unwrap();
    for name in [
        "cascaded cross-attention",
        "average pooling",
        "max pooling",
        "linear + ReLU",
    ] {
        assert!(t2.contains(name), "{t2}");
    }
    // The CV row equals the runtime fallback on the test split.
    let test = load_split(&data, Split::Test, 0).unwrap();
    let (cv, _) = egonav::train::eval::evaluate(&mut ConstantVelocity, &test);
    let csv = std::fs::read_to_string(o.join("tables.csv")).unwrap();
    let row: Vec<&str> = csv
        .lines()
        .find(|l| l.starts_with("1,constant velocity,"))
        .unwrap()
        .split(',')
        .collect();
    let e: f64 = row[5].parse().unwrap();
    assert!(
        (e - cv.e_mse).abs() < 1e-6 * cv.e_mse,
        "CV row (f32 paths) {e} vs runtime {}",
        cv.e_mse
    );
    assert_eq!(row[2].parse::<usize>().unwrap(), test.len());
    // A second run reuses every cached row (none is rewritten).
    let stamp = |k: &str| {
        std::fs::metadata(o.join("rows").join(format!("{k}.toml")))
            .unwrap()
            .modified()
            .unwrap()
    };
    let before: Vec<_> = ["cv", "random", "gpr", "cxa-cxa-yp", "cxa-max-yp"]
        .iter()
        .map(|k| stamp(k))
        .collect();
    ablate(&args).unwrap();
    let after: Vec<_> = ["cv", "random", "gpr", "cxa-cxa-yp", "cxa-max-yp"]
        .iter()
        .map(|k| stamp(k))
        .collect();
    assert_eq!(before, after);
    // Test-time mirroring changes the CXA rows' labels, so those rows (and
    // only those) are scored again, from the trained models.
    let mirrored = AblateArgs {
        mirror_test: true,
        ..args.clone()
    };
    ablate(&mirrored).unwrap();
    let again: Vec<_> = ["cv", "random", "gpr", "cxa-cxa-yp", "cxa-max-yp"]
        .iter()
        .map(|k| stamp(k))
        .collect();
    assert_eq!(again[..3], after[..3]);
    assert!(again[3] != after[3] && again[4] != after[4]);
    let t1 = std::fs::read_to_string(o.join("table1.md")).unwrap();
    assert!(
        t1.contains("CXA-Transformer Y+P (test-time mirroring) |"),
        "{t1}"
    );
    // Scene rows: maps become codes through autoencoders trained on the set;
    // two seeds per row, scored by their mean forecast; two datasets (the
    // same files under a second name) give the averaged table.
    let second = dir.path().join("again");
    std::os::unix::fs::symlink(&data, &second).unwrap();
    let scene = AblateArgs {
        data: vec![data.clone(), second],
        out: dir.path().join("scene"),
        tables: vec![2],
        modalities: vec!["semantics".into()],
        ensemble: 2,
        ..args
    };
    ablate(&scene).unwrap();
    let o = dir.path().join("scene").join("synth");
    assert!(o.join("scene-encoders.postcard").exists());
    assert!(o.join("runs/cxa-max-ys-s2/model.egm").exists());
    let t2 = std::fs::read_to_string(o.join("table2.md")).unwrap();
    assert_eq!(
        t2.lines()
            .filter(|l| l.contains("Y+S (mean of 2 seeds) |"))
            .count(),
        4,
        "{t2}"
    );
    assert!(!t2.contains("skipped"), "{t2}");
    let avg = std::fs::read_to_string(dir.path().join("scene/table2-average.md")).unwrap();
    assert!(
        avg.contains("| synth ADE m | synth E-MSE | again ADE m |"),
        "{avg}"
    );
    assert_eq!(
        avg.lines()
            .filter(|l| l.contains("(mean of 2 seeds) |"))
            .count(),
        4,
        "{avg}"
    );
    assert!(
        avg.lines()
            .any(|l| l.starts_with("| cascaded cross-attention Y+S")
                && l.ends_with("| +0.0 % | +0.0 % |")),
        "{avg}"
    );
    assert!(!dir.path().join("scene/table1-average.md").exists());
}

/// The leave-one-scene-out recipe as one resumable command: every CXA row
/// fine-tuned from a pretrained model, each fold's training set with extra
/// training data added; the tables say so, the cached rows are reused on a
/// rerun and made again when the recipe changes, and a row whose
/// architecture is not the init model's is refused up front.
#[test]
fn ablate_fine_tunes_from_an_init_model_with_extra_training_data() {
    use egonav::data::format::Manifest;
    use egonav::train::cli::DataArg;
    let dir = tempfile::tempdir().unwrap();
    let (fold, extra) = (dir.path().join("fold"), dir.path().join("extra"));
    generate(
        &GenConfig {
            seed: 41,
            train: 60,
            test: 20,
            ..GenConfig::default()
        },
        &fold,
        &mut |_, _, _| {},
    )
    .unwrap();
    generate(
        &GenConfig {
            seed: 42,
            train: 40,
            test: 10,
            ..GenConfig::default()
        },
        &extra,
        &mut |_, _, _| {},
    )
    .unwrap();
    let mut m = Manifest::load(&extra).unwrap();
    m.splits.retain(|s| s.split == Split::Train);
    m.save(&extra).unwrap();
    // The pretrained model: a CXA Y+P run on the fold alone.
    let pre = dir.path().join("pre");
    let base = AblateArgs {
        data: vec![fold.clone()],
        out: pre.clone(),
        tables: vec![1],
        modalities: vec!["pose".into()],
        model: common::tiny_model_args(),
        baseline_epochs: 1,
        gpr_points: 40,
        skip: ["random", "gpr", "convdeconv", "triple", "lip"]
            .map(String::from)
            .to_vec(),
        scene_epochs: 1,
        limit: 0,
        test_limit: 0,
        train_stride: 1,
        ensemble: 1,
        mirror_test: false,
        extra_data: vec![],
        init: None,
    };
    ablate(&base).unwrap();
    let init = pre.join("fold/runs/cxa-cxa-yp/model.egm");
    let out = dir.path().join("fine");
    let args = AblateArgs {
        out: out.clone(),
        extra_data: vec![DataArg::parse(&format!("{}:0.5", extra.display())).unwrap()],
        init: Some(init.clone()),
        ..base.clone()
    };
    ablate(&args).unwrap();
    let o = out.join("fold");
    let t1 = std::fs::read_to_string(o.join("table1.md")).unwrap();
    assert!(
        t1.contains("Training: fine-tuned from cxa-cxa-yp/model.egm (sha256 "),
        "{t1}"
    );
    assert!(
        t1.contains("extra training data extra (synthetic, manifest sha256 ")
            && t1.contains(", weight 0.5)"),
        "{t1}"
    );
    assert!(
        t1.contains("| CXA-Transformer Y+P (fine-tuned from cxa-cxa-yp/model.egm) |"),
        "{t1}"
    );
    let model = egonav::model::ModelFile::load(&o.join("runs/cxa-cxa-yp/model.egm")).unwrap();
    let p = &model.provenance;
    assert!(
        p.contains("egonav-train on fold (synthetic, manifest sha256 ")
            && p.contains(" + extra (synthetic,")
            && p.contains("80 train samples"),
        "{p}"
    );
    assert!(p.contains("fine-tuned from cxa-cxa-yp/model.egm"), "{p}");
    assert!(!p.contains(dir.path().to_str().unwrap()), "{p}");
    // Resumable: a rerun reuses every row.
    let stamp = |k: &str| {
        std::fs::metadata(o.join("rows").join(format!("{k}.toml")))
            .unwrap()
            .modified()
            .unwrap()
    };
    let before = [stamp("cv"), stamp("cxa-cxa-yp")];
    ablate(&args).unwrap();
    assert_eq!(before, [stamp("cv"), stamp("cxa-cxa-yp")]);
    // Another extra weight is another recipe: the rows are made again (the
    // CXA run directory then refuses a different run).
    let heavier = AblateArgs {
        extra_data: vec![DataArg::parse(&format!("{}:2", extra.display())).unwrap()],
        ..args.clone()
    };
    let e = ablate(&heavier).unwrap_err();
    assert!(
        e.contains("a different run lives here") && e.contains("`data`"),
        "{e}"
    );
    assert!(stamp("cv") != before[0]);
    // Table II's other fusions cannot start from a CXA model.
    let e = ablate(&AblateArgs {
        tables: vec![2],
        ..args.clone()
    })
    .unwrap_err();
    assert!(
        e.contains("row cxa-avg-yp: --init cxa-cxa-yp/model.egm: its `fusion` is"),
        "{e}"
    );
}
