//! The `egonav` binary as a user meets it: the README's run command, and one
//! clear line and a non-zero exit for every unusable file.

use std::process::{Command, Output};

fn egonav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_egonav"))
        .args(args)
        .output()
        .expect("run egonav")
}

/// `egonav replay RECORDING --config CFG`.
fn replay_with(recording: &str, cfg: &std::path::Path) -> Output {
    egonav(&["replay", recording, "--config", cfg.to_str().unwrap()])
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn replay_of_a_shipped_recording_prints_cues_and_summaries() {
    let o = egonav(&["replay", "sim-inputs/corridor.egr"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("cue timeline"), "{err}");
    assert!(err.contains("predict+cues per pred"), "{err}");
    assert!(err.contains("deadline:"), "{err}");
    // The default profile names the shipped int8 model, and the runtime says how it fared.
    assert!(err.contains("predictor cxa-int8"), "{err}");
    assert!(err.contains("predictions by the model"), "{err}");
    // It reads the recording's semantic maps through its own encoder, and
    // the model makes every forecast asked of it, in time (the arbiter
    // starts each walk on constant velocity: those are counted apart).
    assert!(err.contains("encodes semantics maps"), "{err}");
    assert!(err.contains("(0 model failures, 0 over the"), "{err}");
    let out = String::from_utf8(o.stdout).unwrap();
    assert!(out.lines().count() > 2, "{out}");
    assert!(
        out.lines()
            .all(|l| l.starts_with("{\"t\":") && l.ends_with('}')),
        "{out}"
    );
}

#[test]
fn cues_out_writes_the_events_to_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("cues.jsonl");
    let o = egonav(&[
        "replay",
        "sim-inputs/turn.egr",
        "--cues-out",
        f.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(o.stdout.is_empty());
    let text = std::fs::read_to_string(&f).unwrap();
    assert!(text.lines().count() > 2);
}

fn one_line_failure(args: &[&str], code: i32, needles: &[&str]) {
    let o = egonav(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(code), "{args:?}: {err}");
    assert_eq!(err.lines().count(), 1, "one clear line expected: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: `{n}` missing from: {err}");
    }
}

#[test]
fn missing_recording_is_one_line() {
    one_line_failure(&["replay", "no/such.egr"], 2, &["no/such.egr"]);
}

#[test]
fn a_file_that_is_not_a_recording_is_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("notes.egr");
    std::fs::write(&f, b"this is not a recording at all").unwrap();
    one_line_failure(&["replay", f.to_str().unwrap()], 2, &["notes.egr", "magic"]);
    one_line_failure(
        &["inspect", f.to_str().unwrap()],
        2,
        &["notes.egr", "magic"],
    );
}

#[test]
fn a_bad_config_is_one_line_naming_file_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let c = dir.path().join("board.toml");
    let text = std::fs::read_to_string("firmware-config/default.toml")
        .unwrap()
        .replace("t_obs = 3", "t_obs = 99");
    std::fs::write(&c, text).unwrap();
    one_line_failure(
        &[
            "replay",
            "sim-inputs/corridor.egr",
            "--config",
            c.to_str().unwrap(),
        ],
        2,
        &["board.toml", "window.t_obs"],
    );
}

#[test]
fn a_truncated_recording_replays_its_prefix_then_fails() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("cut.egr");
    let bytes = std::fs::read("sim-inputs/corridor.egr").unwrap();
    std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
    let o = egonav(&["replay", f.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(err.contains("input damaged: byte"), "{err}");
    assert!(err.contains("cue timeline"), "{err}");
}

#[test]
fn inspect_describes_a_recording() {
    let o = egonav(&["inspect", "sim-inputs/corridor.egr"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8(o.stdout).unwrap();
    assert!(out.contains("frames: 300"), "{out}");
    assert!(out.contains("rate 15.00 Hz"), "{out}");
    assert!(out.contains("validation: 0 rejected"), "{out}");
    assert!(out.contains("camera: 480x270"), "{out}");
}

#[test]
fn live_run_on_stdin_reads_a_recording_stream() {
    use std::io::Write;
    use std::process::Stdio;
    let bytes = std::fs::read("sim-inputs/turn.egr").unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_egonav"))
        .args(["run", "--input", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(&bytes).unwrap();
    let o = child.wait_with_output().unwrap();
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("frames: 300 read"), "{err}");
}

/// A project folder with a board profile naming `models/m.egm`, holding `model`.
fn project_with_model(model: Option<&egonav::model::ModelFile>) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("firmware-config")).unwrap();
    std::fs::create_dir_all(dir.path().join("models")).unwrap();
    let text = std::fs::read_to_string("firmware-config/default.toml")
        .unwrap()
        .replace("models/cxa-int8.egm", "models/m.egm");
    std::fs::write(dir.path().join("firmware-config/board.toml"), text).unwrap();
    if let Some(m) = model {
        m.save(&dir.path().join("models/m.egm")).unwrap();
    }
    dir
}

fn small_spec(modalities: Vec<egonav::model::Modality>) -> egonav::model::ModelSpec {
    use egonav::model::{Fusion, ModelSpec, PosEncoding};
    ModelSpec {
        d_model: 32,
        ff: 64,
        heads: 4,
        enc_layers: 1,
        dec_layers: 1,
        t_obs: 3,
        t_pred: 7,
        modalities,
        fusion: Fusion::Cxa,
        pos: PosEncoding::Sinusoidal,
        code_dim: 648,
        output: egonav::model::Output::CvResidual,
    }
}

#[test]
fn replay_runs_the_model_named_in_the_config_after_quantize() {
    use egonav::model::{Modality, ModelFile};
    let dir = project_with_model(None);
    let f32_path = dir.path().join("models/f32.egm");
    ModelFile::random(&small_spec(vec![Modality::Pose]), 1)
        .save(&f32_path)
        .unwrap();
    let q = egonav(&[
        "quantize",
        f32_path.to_str().unwrap(),
        dir.path().join("models/m.egm").to_str().unwrap(),
    ]);
    assert!(q.status.success(), "{}", stderr(&q));
    assert!(stderr(&q).contains("int8"), "{}", stderr(&q));
    let cfg = dir.path().join("firmware-config/board.toml");
    let o = replay_with("sim-inputs/corridor.egr", &cfg);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("predictor cxa-int8"), "{err}");
    assert!(err.contains("Int8, "), "{err}");
    // The model ran for every prediction (the recording has what it needs);
    // being random, it predicts far worse than constant velocity, and the
    // arbiter, which starts the walk on constant velocity, never takes it.
    let line = err.lines().find(|l| l.starts_with("predictions:")).unwrap();
    assert!(line.contains("(0 model failures, 0 over"), "{line}");
    assert!(line.contains(": 0 predictions by the model"), "{line}");
    assert!(
        line.contains("arbitration: constant-velocity chosen over the model"),
        "{line}"
    );
    assert!(line.contains(" 0 switches"), "{line}");
}

#[test]
fn a_model_without_its_inputs_falls_back_to_constant_velocity_per_prediction() {
    use egonav::model::{Modality, ModelFile};
    // The shipped recordings carry scene maps, not codes: a model needing codes cannot run.
    let dir = project_with_model(Some(&ModelFile::random(
        &small_spec(vec![Modality::Semantics]),
        2,
    )));
    let cfg = dir.path().join("firmware-config/board.toml");
    let o = replay_with("sim-inputs/turn.egr", &cfg);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    let line = err.lines().find(|l| l.starts_with("predictions:")).unwrap();
    assert!(line.contains(" 0 predictions by the model"), "{line}");
    assert!(!line.contains(" 0 by constant velocity"), "{line}");
}

#[test]
fn a_damaged_model_is_named_and_constant_velocity_takes_over() {
    use egonav::model::{Modality, ModelFile};
    let dir = project_with_model(Some(&ModelFile::random(
        &small_spec(vec![Modality::Pose]),
        3,
    )));
    let path = dir.path().join("models/m.egm");
    let mut bytes = std::fs::read(&path).unwrap();
    let n = bytes.len();
    bytes[n / 2] ^= 0x40;
    std::fs::write(&path, bytes).unwrap();
    let cfg = dir.path().join("firmware-config/board.toml");
    let o = replay_with("sim-inputs/corridor.egr", &cfg);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("m.egm: CRC mismatch") && err.contains("predicting with constant velocity"),
        "{err}"
    );
}

/// No STOP on the shipped recordings is late: every STOP for a person leaves
/// at least 2 s to contact, unless the person became a hazard less than
/// 0.5 s before it (sudden: no device could be earlier).
#[test]
fn no_stop_on_the_shipped_recordings_is_late() {
    let mut person_stops = 0;
    for r in ["corridor", "turn", "crowd-plaza", "crowd-mall-corridor"] {
        let o = egonav(&["replay", &format!("sim-inputs/{r}.egr")]);
        let err = stderr(&o);
        assert!(o.status.success(), "{err}");
        for l in err
            .lines()
            .filter(|l| l.starts_with("hazard to STOP: STOP at"))
        {
            if l.contains("person approaching") {
                person_stops += 1;
                assert!(
                    l.ends_with(": in time") || l.ends_with(": sudden"),
                    "{r}: {l}"
                );
            }
        }
    }
    assert!(person_stops >= 10, "{person_stops} STOPs for people");
}

/// The first directional cue's bearing of a replay of `corridor.egr` with `args`.
fn first_bearing(args: &[&str]) -> f64 {
    let mut all = vec!["replay", "sim-inputs/corridor.egr"];
    all.extend_from_slice(args);
    let o = egonav(&all);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8(o.stdout).unwrap();
    out.lines()
        .find_map(|l| {
            let v = l.split("\"bearing_deg\":").nth(1)?.split(',').next()?;
            v.parse().ok()
        })
        .unwrap_or_else(|| panic!("no directional cue: {out}"))
}

#[test]
fn a_goal_points_the_cues_at_it_and_a_bad_one_is_named() {
    // The walk heads along +z from near the origin: a goal 30 m to either
    // side is a turn that way (positive bearings are to the right).
    assert!(first_bearing(&["--goal", "30,5"]) > 45.0);
    assert!(first_bearing(&["--goal=-30,5"]) < -45.0);
    assert!(first_bearing(&[]).abs() < 20.0);
    // The same goal from a file of changes; a line that does not parse is
    // named and changes nothing.
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("goals.txt");
    std::fs::write(&f, "north\n30 5\n").unwrap();
    let path = f.to_str().unwrap();
    assert!(first_bearing(&["--goals", path]) > 45.0);
    let o = egonav(&["replay", "sim-inputs/corridor.egr", "--goals", path]);
    assert!(
        stderr(&o).contains("goals.txt: line 1: `north`"),
        "{}",
        stderr(&o)
    );
    one_line_failure(
        &["replay", "sim-inputs/corridor.egr", "--goal", "nan,1"],
        2,
        &["--goal nan,1"],
    );
}
