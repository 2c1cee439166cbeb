//! Online arbitration and `--score`: a model that predicts worse than
//! constant velocity is set aside for constant velocity, and taken back when
//! it predicts better; the score of a scripted walk equals the hand-computed
//! error.

use std::io::Cursor;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use egonav::config::Config;
use egonav::frame::codec::{RecordingReader, RecordingWriter};
use egonav::frame::{Camera, Frame, TrackState, WearerPose};
use egonav::output::JsonLines;
use egonav::predict::arbiter::{Arbiter, ArbiterConfig, CV, MODEL, Source, USED};
use egonav::predict::cv::ConstantVelocity;
use egonav::predict::fallback::Fallback;
use egonav::predict::{ModelInput, Path as Forecast, PredictError, Predictor};
use egonav::runtime::{self, Clock, Mode, Report, VirtualClock};
use egonav::sim::scripted::{self, Script};

/// A walker accelerating along z from rest: z(t) = a t² / 2.
fn z(t: f32) -> f32 {
    0.5 * 0.05 * t * t
}

fn input_at(k: u64) -> ModelInput {
    let mut inp = ModelInput::zeroed(3, 7, 0.5);
    inp.t0_us = k * 500_000;
    let t = |i: u64| (k + i - 2) as f32 * 0.5;
    for i in 0..3 {
        inp.y[i as usize] = [0.0, 0.0, z(t(i)) - z(t(0)), 0.0, 0.0, 0.0, 1.0];
    }
    inp
}

/// The exact future of `input_at(k)` in its frame.
fn exact(k: u64) -> Forecast {
    let mut p = Forecast::default();
    let t = |j: u64| (k + j) as f32 * 0.5;
    let base = z((k - 2) as f32 * 0.5);
    for j in 1..=7 {
        p.poses[(j - 1) as usize] = [0.0, 0.0, z(t(j)) - base, 0.0, 0.0, 0.0, 1.0];
    }
    p.len = 7;
    p
}

/// Standing still where the last observed tick was.
fn stand_still(input: &ModelInput) -> Forecast {
    let mut p = Forecast::default();
    for s in 0..input.t_pred {
        p.poses[s] = input.y[input.t_obs - 1];
    }
    p.len = input.t_pred;
    p
}

/// The source chosen at each tick 10..130 of the accelerating walk, for a
/// model given by `model(k, input)`, and the arbiter afterwards.
fn walk(
    cfg: &ArbiterConfig,
    model: impl Fn(u64, &ModelInput) -> Forecast,
) -> (Vec<(u64, Source)>, Arbiter) {
    let mut a = Arbiter::new(cfg);
    let mut cv_path = Forecast::default();
    let mut chosen = Vec::new();
    for k in 10..130u64 {
        let inp = input_at(k);
        ConstantVelocity.predict(&inp, &mut cv_path).unwrap();
        let source = a.preferred();
        a.on_prediction(&inp, source, Some(&model(k, &inp)), Some(&cv_path));
        chosen.push((k, source));
    }
    (chosen, a)
}

/// Standing still for the first 30 s, then the exact future.
fn bad_then_good(k: u64, inp: &ModelInput) -> Forecast {
    if k < 70 { stand_still(inp) } else { exact(k) }
}

fn first(chosen: &[(u64, Source)], from: u64, source: Source) -> u64 {
    chosen
        .iter()
        .find(|c| c.0 >= from && c.1 == source)
        .expect("never chosen")
        .0
}

#[test]
fn a_walk_starts_on_constant_velocity_and_the_model_is_used_once_it_is_better() {
    // A bad model is never used; taken back within 15 s of predicting well:
    // 3.5 s until its standing-still paths are all scored, then its running
    // error (each error clipped to 0.3 m/s) decays with tau_s = 8 s below
    // constant velocity's.
    let (chosen, a) = walk(&ArbiterConfig::default(), bad_then_good);
    assert!(
        chosen
            .iter()
            .filter(|c| c.0 < 70)
            .all(|c| c.1 == Source::ConstantVelocity),
        "{chosen:?}"
    );
    let back = first(&chosen, 70, Source::Model);
    assert!(back <= 70 + 30, "took the good model only at tick {back}");
    assert_eq!(chosen.last().unwrap().1, Source::Model);
    assert_eq!(a.switches, 1, "{chosen:?}");
    assert!(a.score.ade_m[USED] < a.score.ade_m[MODEL]);
    // A model that is good from the start is used once three step pairs are
    // scored: within 1.5 s of the first prediction.
    let (chosen, a) = walk(&ArbiterConfig::default(), |k, _| exact(k));
    assert!(first(&chosen, 10, Source::Model) <= 13, "{chosen:?}");
    assert_eq!(a.switches, 1, "{chosen:?}");
    assert!(a.score.ade_m[USED] < a.score.ade_m[CV]);
}

#[test]
fn a_bad_model_is_set_aside_for_constant_velocity_and_a_good_one_taken_back() {
    let cfg = ArbiterConfig {
        start_on_cv: false,
        ..ArbiterConfig::default()
    };
    let (chosen, a) = walk(&cfg, bad_then_good);
    assert_eq!(
        chosen[0].1,
        Source::Model,
        "no switch before the first errors are known"
    );
    // Set aside within 3 s (three scored pairs, then one tick to decide).
    let to_cv = first(&chosen, 10, Source::ConstantVelocity);
    assert!(
        to_cv <= 16,
        "switched to constant velocity only at tick {to_cv}"
    );
    assert!(
        chosen
            .iter()
            .filter(|c| (to_cv..70).contains(&c.0))
            .all(|c| c.1 == Source::ConstantVelocity),
        "{chosen:?}"
    );
    let back = first(&chosen, 70, Source::Model);
    assert!(
        back <= 70 + 30,
        "took the good model back only at tick {back}"
    );
    assert_eq!(a.switches, 2, "{chosen:?}");
    // The used path is scored as what was used.
    assert!(a.score.n > 100);
    assert!(a.score.ade_m[USED] < a.score.ade_m[MODEL]);
}

/// Predicts standing still (the worst sensible model for a walker).
struct StandStill;
impl Predictor for StandStill {
    fn name(&self) -> &'static str {
        "stand-still"
    }
    fn predict(&mut self, input: &ModelInput, out: &mut Forecast) -> Result<(), PredictError> {
        *out = stand_still(input);
        Ok(())
    }
}

/// A straight walk along z at 1 m/s, 15 Hz, 12 s.
fn straight_walk() -> Vec<u8> {
    let cam = Camera::default();
    let mut w =
        RecordingWriter::new(Vec::new(), &scripted::header(Script::Corridor, &cam)).unwrap();
    for k in 0..180u64 {
        let t_us = 1_000_000 + k * 1_000_000 / 15;
        let f = Frame::bare(
            t_us,
            WearerPose {
                position: [0.0, 0.0, (t_us - 1_000_000) as f32 * 1e-6],
                orientation: [0.0, 0.0, 0.0, 1.0],
                state: TrackState::Tracking,
            },
        );
        w.write_frame(&f).unwrap();
    }
    w.finish().unwrap()
}

/// The scripted straight walk replayed with the standing-still model behind
/// the runtime's fallback and `cfg`'s arbitration.
fn replay_straight_walk(cfg: &Config) -> (Report, JsonLines<Vec<u8>>) {
    let predictor =
        Fallback::new(Box::new(StandStill), Duration::from_secs(1)).with_arbiter(&cfg.arbiter);
    let reader = RecordingReader::open(Cursor::new(straight_walk())).unwrap();
    let clock: Arc<dyn Clock> = Arc::new(VirtualClock::default());
    runtime::run(
        reader,
        "walk".into(),
        cfg,
        Box::new(predictor),
        JsonLines::new(Vec::new()),
        clock,
        Mode::Replay,
    )
}

#[test]
fn the_score_of_a_scripted_walk_equals_the_hand_computed_error() {
    let mut cfg = Config::load(Path::new("firmware-config/default.toml")).unwrap();
    cfg.arbiter.enabled = false;
    let (report, _) = replay_straight_walk(&cfg);
    let s = report.score.expect("a score");
    // Ticks at 2 Hz over 12 s, the first after 1.5 s of history, the last
    // scored 3.5 s before the end.
    assert!(s.n >= 14, "{} predictions scored", s.n);
    let mean = |sums: &[f64; 3], row| s.mean(sums, row).unwrap();
    // Standing still at 1 m/s: step j is 0.5 j m off; ADE = 0.5 · mean(1..7) = 2 m, FDE 3.5 m.
    assert!((mean(&s.ade_m, MODEL) - 2.0).abs() < 1e-3, "{s}");
    assert!((mean(&s.fde_m, MODEL) - 3.5).abs() < 1e-3, "{s}");
    assert!((mean(&s.ade_m, USED) - 2.0).abs() < 1e-3, "{s}");
    // Constant velocity is exact on a straight walk at constant speed.
    assert!(mean(&s.ade_m, CV) < 1e-3, "{s}");
    assert!(mean(&s.fde_m, CV) < 1e-3, "{s}");
    assert!(mean(&s.heading_deg, CV) < 1e-3, "{s}");
}

#[test]
fn with_arbitration_the_walk_is_guided_by_constant_velocity() {
    let cfg = Config::load(Path::new("firmware-config/default.toml")).unwrap();
    let (report, sink) = replay_straight_walk(&cfg);
    let s = report.score.unwrap();
    assert!(s.ade_m[USED] < 0.5 * s.ade_m[MODEL], "{s}");
    assert!(
        report.predictor_summary.contains("0 switches"),
        "{}",
        report.predictor_summary
    );
    // The cue log names the predictor behind each direction.
    let log = String::from_utf8(sink.into_inner()).unwrap();
    assert!(
        log.lines()
            .any(|l| l.contains("\"by\":\"constant-velocity\"")),
        "{log}"
    );
}
