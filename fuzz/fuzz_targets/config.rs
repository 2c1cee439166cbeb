//! Board profile parsing and validation (`Config::parse`, what
//! `--config FILE` runs), on arbitrary UTF-8 text. A profile that validates
//! then builds the validator and the window the runtime builds from it.
#![no_main]

use std::path::Path;

use egonav::config::Config;
use egonav::frame::MAX_CODE;
use egonav::frame::validate::Validator;
use egonav::window::Window;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match Config::parse(text, Path::new("fuzz.toml")) {
        Ok(cfg) => {
            let _ = cfg.model_path(Path::new("firmware-config/fuzz.toml"));
            let _ = Validator::new(&cfg.camera, &cfg.input).with_code_dim(MAX_CODE);
            let _ = Window::new(&cfg.window, MAX_CODE);
        }
        Err(e) => {
            let _ = e.to_string();
        }
    }
});
