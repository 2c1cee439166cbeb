//! Board profiles: the shipped ones load; every kind of mistake names the file and key.

use std::path::Path;

use egonav::config::Config;
use egonav::output::HapticLayout;

const DEFAULT: &str = include_str!("../firmware-config/default.toml");

fn parse(text: &str) -> Result<Config, egonav::config::ConfigError> {
    Config::parse(text, Path::new("board.toml"))
}

fn err_of(text: &str) -> String {
    match parse(text) {
        Ok(_) => panic!("config should have been rejected:\n{text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn shipped_profiles_load() {
    for f in ["firmware-config/default.toml", "firmware-config/audio.toml"] {
        let cfg = Config::load(Path::new(f)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(cfg.board.cores.len(), 2, "{f}");
        assert_eq!((cfg.window.t_obs, cfg.window.t_pred), (3, 7), "{f}");
        assert_eq!(cfg.window.tick_hz, 2.0, "{f}");
        assert_eq!((cfg.camera.width, cfg.camera.height), (480, 270), "{f}");
    }
    let d = Config::load(Path::new("firmware-config/default.toml")).unwrap();
    let h = d.output.haptic.expect("default has haptics");
    assert_eq!((h.layout, h.motors), (HapticLayout::Pair, 2));
    let a = Config::load(Path::new("firmware-config/audio.toml")).unwrap();
    assert!(a.output.audio.is_some() && a.output.haptic.is_none());
}

#[test]
fn unknown_top_level_key_is_named() {
    let e = err_of(&format!("{DEFAULT}\nbogus = 1\n"));
    assert!(e.contains("board.toml") && e.contains("`bogus`"), "{e}");
}

#[test]
fn unknown_nested_key_is_named_with_its_section() {
    let text = DEFAULT.replace("t_pred = 7", "t_pred = 7\nt_future = 7");
    let e = err_of(&text);
    assert!(
        e.contains("board.toml") && e.contains("`window.t_future`"),
        "{e}"
    );
    assert!(e.contains("line"), "should give the line: {e}");
}

#[test]
fn wrong_type_is_named() {
    let text = DEFAULT.replace("t_obs = 3", "t_obs = \"three\"");
    let e = err_of(&text);
    assert!(e.contains("`window.t_obs`"), "{e}");
}

#[test]
fn out_of_range_values_are_named() {
    let cases = [
        ("t_obs = 3", "t_obs = 40", "window.t_obs"),
        (
            "frame_budget_ms = 33.0",
            "frame_budget_ms = 0.0",
            "board.frame_budget_ms",
        ),
        ("width = 480", "width = 4", "camera.width"),
        ("cx = 240.0", "cx = 900.0", "camera.cx"),
        (
            "intensity = 0.8",
            "intensity = 1.5",
            "output.haptic.intensity",
        ),
        ("motors = 2", "motors = 3", "output.haptic.motors"),
        ("max_gap_ms = 500", "max_gap_ms = 1", "input.max_gap_ms"),
        (
            "on_axis_deg = 10.0",
            "on_axis_deg = 40.0",
            "cues.on_axis_deg",
        ),
        ("cores = [0, 1]", "cores = []", "board.cores"),
    ];
    for (from, to, key) in cases {
        assert!(DEFAULT.contains(from), "fixture lacks {from}");
        let e = err_of(&DEFAULT.replace(from, to));
        assert!(
            e.contains(&format!("`{key}`")) && e.contains("board.toml"),
            "{to}: {e}"
        );
    }
}

#[test]
fn missing_section_and_bad_syntax_are_reported() {
    let e = err_of("[camera]\nwidth = 480\n");
    assert!(e.contains("board"), "{e}");
    let e = err_of("[board\nname = 1");
    assert!(e.starts_with("board.toml:"), "{e}");
}

#[test]
fn missing_file_names_the_file() {
    let e = Config::load(Path::new("no/such/board.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no/such/board.toml") && e.contains("cannot read"),
        "{e}"
    );
}

#[test]
fn a_relative_model_path_is_resolved_from_the_profiles_folder() {
    let cfg = parse(DEFAULT).unwrap();
    let p = cfg
        .model_path(Path::new("/opt/egonav/firmware-config/default.toml"))
        .unwrap();
    assert_eq!(
        p,
        Path::new("/opt/egonav/firmware-config/../models/cxa-int8.egm")
    );
    let beside = parse(&DEFAULT.replace("../models/", "")).unwrap();
    let p = beside
        .model_path(Path::new("/etc/egonav/board.toml"))
        .unwrap();
    assert_eq!(p, Path::new("/etc/egonav/cxa-int8.egm"));
    let absolute = parse(&DEFAULT.replace("../models/", "/usr/share/egonav/models/")).unwrap();
    let p = absolute
        .model_path(Path::new("/etc/egonav/board.toml"))
        .unwrap();
    assert_eq!(p, Path::new("/usr/share/egonav/models/cxa-int8.egm"));
    // A profile named without a folder: from the working directory.
    let p = cfg.model_path(Path::new("board.toml")).unwrap();
    assert_eq!(p, Path::new("../models/cxa-int8.egm"));
}

#[test]
fn audio_device_is_checked_and_player_still_loads() {
    const AUDIO: &str = include_str!("../firmware-config/audio.toml");
    let with = |extra: &str| AUDIO.replace("volume = 0.7", &format!("volume = 0.7\n{extra}"));
    let a = parse(&with("device = \"plughw:CARD=Device\"")).unwrap();
    let audio = a.output.audio.unwrap();
    assert_eq!(audio.device.as_deref(), Some("plughw:CARD=Device"));
    assert_eq!(audio.player, None);
    let both = parse(&with("device = \"default\"\nplayer = [\"aplay\"]")).unwrap();
    assert!(both.output.audio.unwrap().player.is_some());
    for bad in ["\"\"", "\" default\"", "\"a\\u0000b\"", "\"a\\nb\""] {
        let e = err_of(&with(&format!("device = {bad}")));
        assert!(e.contains("`output.audio.device`"), "{bad}: {e}");
    }
}
