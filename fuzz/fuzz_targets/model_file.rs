//! Model file loading (`ModelFile::from_bytes`, what the runtime's model
//! loader and `egonav quantize` run) and, for a file that loads, what
//! `egonav`'s `choose_predictor` does next: `validate()`, then
//! `Engine::new` at the file's precision (int8 if any tensor is int8) with
//! the detected kernels, then one prediction on zeroed inputs.
//!
//! Input starting with the model magic is loaded as it is. Any other input
//! is a payload that `egonav_fuzz::model_file_bytes` wraps with a header and
//! a correct CRC (first byte: format version 2, 3 or 4), so the fuzzer
//! reaches the postcard decoder and the validation behind the CRC.
//!
//! Run with `-rss_limit_mb=2048 -malloc_limit_mb=2048`: a length field that
//! makes a small input allocate gigabytes is a finding.
#![no_main]

use egonav::frame::MAX_CODE;
use egonav::model::{MAGIC, Modality, ModelFile};
use egonav::predict::engine::{Engine, Precision, kernels};
use egonav::predict::{ModelInput, Path, Predictor};
use egonav_fuzz::{model_file_bytes, starts_with_magic};
use libfuzzer_sys::fuzz_target;

fn load(bytes: &[u8]) {
    let model = match ModelFile::from_bytes(bytes, "fuzz.egm") {
        Ok(m) => m,
        Err(e) => {
            let _ = e.to_string();
            return;
        }
    };
    model
        .validate()
        .expect("from_bytes returned a model that does not validate");
    let _ = model.weight_bytes();
    let precision = Precision::of(&model);
    let mut engine = match Engine::new(&model, precision, kernels::detect()) {
        Ok(e) => e,
        Err(e) => panic!("Engine::new refused a model from_bytes accepted: {e}"),
    };
    let s = &model.spec;
    let mut input = Box::new(ModelInput::zeroed(s.t_obs as usize, s.t_pred as usize, 0.5));
    input.code_dim = s.code_dim as usize;
    if s.modalities.contains(&Modality::Semantics) {
        input.semantics = Some([[0.0; MAX_CODE]; egonav::predict::MAX_OBS]);
    }
    if s.modalities.contains(&Modality::Depth) {
        input.depth = Some([[0.0; MAX_CODE]; egonav::predict::MAX_OBS]);
    }
    let mut path = Path::default();
    let _ = engine.predict(&input, &mut path);
}

fuzz_target!(|data: &[u8]| {
    if starts_with_magic(data, &MAGIC) {
        load(data);
    } else {
        let mut file = Vec::new();
        model_file_bytes(data, &mut file);
        load(&file);
    }
});
