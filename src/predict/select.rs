//! Which predictor a run uses: the model a config names, run by the engine
//! with constant velocity behind it (`Fallback`, arbitrated), or constant
//! velocity alone with the reason. The policy lives here so every binary and
//! test chooses the same way; it takes plain values, not the config type, so
//! `predict` does not import `config`.

use std::path::PathBuf;
use std::time::Duration;

use crate::model::ModelFile;
use crate::predict::Forecaster;
use crate::predict::arbiter::ArbiterConfig;
use crate::predict::cv::ConstantVelocity;
use crate::predict::engine::{Engine, Precision, kernels};
use crate::predict::fallback::Fallback;

/// What the config asks of the predictor.
pub struct Wanted<'a> {
    /// The model file (resolved against the project root), if any.
    pub model: Option<PathBuf>,
    /// The window's observed and predicted ticks the model must be made for.
    pub t_obs: usize,
    pub t_pred: usize,
    pub arbiter: &'a ArbiterConfig,
    /// The board's cores: with two, the engine shares each prediction with the first.
    pub cores: &'a [usize],
    /// Arrival to cues, per prediction.
    pub budget: Duration,
    /// The people forecaster's model file, if any (`[model] people`).
    pub people: Option<PathBuf>,
}

/// The planner's forecaster of the people around: the model `path` names
/// (arbitrated per track against constant velocity), or None with the
/// reason; one line for the run's notes either way.
pub fn select_people(
    path: Option<&std::path::Path>,
) -> (Option<Box<dyn crate::forecast::Forecast + Send>>, String) {
    let Some(path) = path else {
        return (None, "people: constant velocity".into());
    };
    match crate::predict::people::load(path) {
        Ok(f) => (
            Some(Box::new(f)),
            format!("people: learned, {}", path.display()),
        ),
        Err(e) => (
            None,
            format!("people model {e}; people forecast with constant velocity"),
        ),
    }
}

/// The predictor with its model's scene encoders, and one line for the
/// run's notes saying what it is (or why the model is not in use).
pub fn select(w: &Wanted) -> (Forecaster, String) {
    let (people, people_note) = select_people(w.people.as_deref());
    let (mut f, note) = select_wearer(w);
    f.people = people;
    (f, format!("{note}; {people_note}"))
}

fn select_wearer(w: &Wanted) -> (Forecaster, String) {
    let cv = |why: String| -> (Forecaster, String) {
        (
            Box::new(ConstantVelocity).into(),
            format!("{why}; predicting with constant velocity"),
        )
    };
    let Some(path) = &w.model else {
        return cv("no model in the config".into());
    };
    if !path.exists() {
        return cv(format!("model {} not found", path.display()));
    }
    let model = match ModelFile::load(path) {
        Ok(m) => m,
        Err(e) => return cv(format!("model {e}")),
    };
    if model.spec.t_obs as usize != w.t_obs || model.spec.t_pred as usize != w.t_pred {
        return cv(format!(
            "model {}: made for t_obs {} / t_pred {}, the config's window is {} / {}",
            path.display(),
            model.spec.t_obs,
            model.spec.t_pred,
            w.t_obs,
            w.t_pred
        ));
    }
    let precision = Precision::of(&model);
    match Engine::new(&model, precision, kernels::detect()) {
        Ok(mut e) => {
            // Two cores in the profile: the worker shares each prediction
            // from the first (ingest) core; the predict thread has the last.
            if let [first, _] = w.cores[..]
                && let Err(err) = e.split_onto(Some(first))
            {
                crate::log::warning!(
                    "engine worker on core {first}: {err}; predicting on one core"
                );
            }
            let maps: Vec<&str> = model.scene.iter().map(|s| s.kind().name()).collect();
            let note = format!(
                "model {} ({:?}, {}, {:.1} MB of weights{}; {})",
                path.display(),
                precision,
                e.describe(),
                e.weight_bytes() as f64 / 1e6,
                if maps.is_empty() {
                    String::new()
                } else {
                    format!(", encodes {} maps", maps.join(" and "))
                },
                model.provenance
            );
            let predictor = Fallback::new(Box::new(e), w.budget).with_arbiter(w.arbiter);
            let scene = model.scene;
            (
                Forecaster {
                    predictor: Box::new(predictor),
                    scene,
                    people: None,
                },
                note,
            )
        }
        Err(e) => cv(format!("model {}: {e}", path.display())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_people_model_is_used_when_it_loads_and_named_when_it_does_not() {
        let dir = std::env::temp_dir().join(format!("egonav-select-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let good = dir.join("people.egm");
        crate::model::people::random(&[8], 1)
            .quantized()
            .save(&good)
            .unwrap();
        let (f, note) = select_people(Some(&good));
        assert!(f.is_some() && note.starts_with("people: learned"), "{note}");
        let bad = dir.join("bad.egm");
        std::fs::write(&bad, b"EGONAVP\0garbage").unwrap();
        let (f, note) = select_people(Some(&bad));
        assert!(f.is_none(), "{note}");
        assert!(
            note.contains("bad.egm") && note.ends_with("people forecast with constant velocity"),
            "{note}"
        );
        let (f, note) = select_people(None);
        assert!(f.is_none() && note == "people: constant velocity");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
