//! The board package's pieces agree with each other and with the runtime:
//! the packaged profile loads with `Config`, configures two safety channels
//! and names a shipped model where the package puts it, and the unit runs
//! the binary, profile and environment file the package installs
//! (`[package.metadata.deb]`). scripts/package.sh builds and unpacks the
//! real packages.

use std::path::Path;
use std::process::Command;

use egonav::config::Config;

/// `[package.metadata.deb] assets`: (source, installed path) pairs.
fn assets() -> Vec<(String, String)> {
    let text = std::fs::read_to_string("Cargo.toml").unwrap();
    let manifest: toml::Table = toml::from_str(&text).unwrap();
    let deb = &manifest["package"]["metadata"]["deb"];
    deb["assets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| {
            let (src, dst) = (a[0].as_str().unwrap(), a[1].as_str().unwrap());
            // A destination ending in `/` is a folder: the file keeps its name.
            let name = Path::new(src).file_name().unwrap().to_str().unwrap();
            let dst = match dst.strip_suffix('/') {
                Some(dir) => format!("/{dir}/{name}"),
                None => format!("/{dst}"),
            };
            (src.to_string(), dst)
        })
        .collect()
}

fn installed(src: &str) -> String {
    let all = assets();
    let found = all.iter().find(|(s, _)| s == src);
    found
        .unwrap_or_else(|| panic!("{src} is not packaged: {all:?}"))
        .1
        .clone()
}

#[test]
fn the_packaged_profile_loads_and_names_a_shipped_model_where_the_package_puts_it() {
    let cfg = Config::load(Path::new("packaging/board.toml")).unwrap();
    assert_eq!(installed("packaging/board.toml"), "/etc/egonav/board.toml");
    let model = cfg.model_path(Path::new("/etc/egonav/board.toml")).unwrap();
    assert!(model.is_absolute(), "{}", model.display());
    let shipped = format!("models/{}", model.file_name().unwrap().to_str().unwrap());
    assert!(Path::new(&shipped).is_file(), "{shipped}");
    assert_eq!(Path::new(&installed(&shipped)), model);
    // Every shipped model is packaged.
    for m in std::fs::read_dir("models").unwrap() {
        let p = m.unwrap().path();
        if p.extension().is_some_and(|e| e == "egm") {
            installed(p.to_str().unwrap());
        }
    }
}

#[test]
fn the_packaged_profile_has_haptics_and_audio_as_the_shipped_profiles_do() {
    let pkg = Config::load(Path::new("packaging/board.toml")).unwrap();
    let haptic = Config::load(Path::new("firmware-config/default.toml")).unwrap();
    let audio = Config::load(Path::new("firmware-config/audio.toml")).unwrap();
    // Two channels that can carry STOP and FAIL: the motors on PWM, sound on a player.
    let h = pkg.output.haptic.as_ref().expect("[output.haptic]");
    let pwm = h.pwm.as_ref().expect("[output.haptic.pwm]");
    assert_eq!(pwm.channels.len(), h.motors as usize);
    let a = pkg.output.audio.as_ref().expect("[output.audio]");
    assert_eq!(a.player.as_ref().expect("a player")[0], "aplay");
    assert!(pkg.user.haptic && pkg.user.audio);
    // The rest as the shipped profiles have it.
    let mut h_rest = h.clone();
    h_rest.pwm = None;
    assert_eq!(Some(&h_rest), haptic.output.haptic.as_ref());
    let a_ship = audio.output.audio.as_ref().unwrap();
    assert_eq!(
        (a.sample_rate, a.volume),
        (a_ship.sample_rate, a_ship.volume)
    );
    assert_eq!(
        pkg.output.speech.as_ref().unwrap().command,
        audio.output.speech.as_ref().unwrap().command
    );
    assert_eq!(pkg.board.cores, haptic.board.cores);
    assert_eq!(pkg.board.frame_budget_ms, haptic.board.frame_budget_ms);
    assert!(pkg.board.lock_memory);
    assert_eq!(pkg.camera, haptic.camera);
    assert_eq!(pkg.input, haptic.input);
    assert_eq!(pkg.window, haptic.window);
    assert_eq!(pkg.cues, haptic.cues);
    assert_eq!(pkg.user, haptic.user);
}

#[test]
fn the_unit_runs_what_the_package_installs() {
    let unit = std::fs::read_to_string("packaging/egonav.service").unwrap();
    let value = |key: &str| {
        let line = unit.lines().find(|l| l.starts_with(&format!("{key}=")));
        line.unwrap_or_else(|| panic!("no {key}= in the unit"))
            .split_once('=')
            .unwrap()
            .1
    };
    let exec: Vec<&str> = value("ExecStart").split_whitespace().collect();
    assert_eq!(exec[0], installed("target/release/egonav"));
    assert_eq!(exec[1], "run");
    let config = exec.iter().position(|&a| a == "--config").unwrap() + 1;
    assert_eq!(exec[config], installed("packaging/board.toml"));
    let input = exec.iter().position(|&a| a == "--input").unwrap() + 1;
    assert_eq!(exec[input], "${EGONAV_INPUT}");
    assert_eq!(
        value("EnvironmentFile"),
        installed("packaging/egonav.default")
    );
    let env = std::fs::read_to_string("packaging/egonav.default").unwrap();
    assert!(
        env.lines().any(|l| l.starts_with("EGONAV_INPUT=/")),
        "{env}"
    );
    assert_eq!(
        installed("packaging/egonav.service"),
        "/usr/lib/systemd/system/egonav.service"
    );
    assert_eq!(value("Type"), "notify");
    assert_eq!(value("Restart"), "always");
    assert_eq!(value("User"), "egonav");
    assert_eq!(value("RuntimeDirectory"), "egonav");
    // The watchdog timeout is longer than the runtime's stall limit (one
    // frame budget), so only a stall that lasts kills the service.
    let cfg = Config::load(Path::new("packaging/board.toml")).unwrap();
    let secs: f32 = value("WatchdogSec").trim_end_matches('s').parse().unwrap();
    assert!(secs * 1000.0 > 10.0 * cfg.board.frame_budget_ms, "{secs}");
}

#[test]
fn the_packaged_profile_replays_a_shipped_recording_with_its_model() {
    // The packaged text, its model read from the repo's models/ (the same file).
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("board.toml");
    let text = std::fs::read_to_string("packaging/board.toml")
        .unwrap()
        .replace(
            "/usr/share/egonav/models/",
            &format!("{}/models/", env!("CARGO_MANIFEST_DIR")),
        );
    std::fs::write(&cfg, text).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_egonav"))
        .args([
            "replay",
            "sim-inputs/corridor.egr",
            "--config",
            cfg.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("predictor cxa-int8"), "{err}");
    assert!(String::from_utf8_lossy(&o.stdout).lines().count() > 2);
}
