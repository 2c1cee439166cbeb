//! The ALSA sound sink (feature `alsa`): `cargo test --features alsa --test alsa_sink`.
//! No sound card needed: a device that cannot be opened must be one line
//! naming it, never a panic, and the runtime goes on without sound; ALSA's
//! `null` device (alsa-lib's own config) stands in for a card.
#![cfg(feature = "alsa")]

use std::process::{Command, Stdio};

use egonav::output::AudioOut;
use egonav::output::alsa::AlsaSink;

const NO_SUCH: &str = "egonav-no-such-device";

#[test]
fn a_nonexistent_device_is_one_clear_line_naming_it() {
    let e = AlsaSink::open(NO_SUCH, 16_000)
        .err()
        .expect("a nonexistent device must not open");
    let msg = e.to_string();
    assert!(msg.contains(&format!("ALSA device \"{NO_SUCH}\"")), "{msg}");
    assert!(msg.contains("cannot open"), "{msg}");
    assert!(!msg.contains('\n'), "{msg}");
}

#[test]
fn a_name_alsa_cannot_take_is_an_error_not_a_panic() {
    let e = AlsaSink::open("de\0fault", 16_000)
        .err()
        .expect("must fail");
    assert!(e.to_string().contains("bad name"), "{e}");
}

#[test]
fn the_null_device_takes_the_samples_without_dropping() {
    let mut s = match AlsaSink::open("null", 16_000) {
        Ok(s) => s,
        // An alsa-lib without its config files has no `null`: nothing to test.
        Err(e) => return eprintln!("skipped: {e}"),
    };
    let samples: Vec<i16> = (0..4000).map(|i| (i * 7 - 5000) as i16).collect();
    for _ in 0..4 {
        s.write(&samples).unwrap();
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert_eq!(s.dropped(), 0);
    drop(s);
}

#[test]
fn a_live_run_with_a_missing_device_says_so_and_runs_without_sound() {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string("firmware-config/audio.toml")
        .unwrap()
        .replace(
            "volume = 0.7",
            &format!("volume = 0.7\ndevice = \"{NO_SUCH}\""),
        );
    assert!(text.contains(NO_SUCH));
    let cfg = dir.path().join("audio.toml");
    std::fs::write(&cfg, text).unwrap();
    let bytes = std::fs::read("sim-inputs/turn.egr").unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_egonav"))
        .args(["run", "--input", "-", "--config"])
        .arg(&cfg)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(&bytes).unwrap();
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let line = err
        .lines()
        .find(|l| l.contains(NO_SUCH))
        .unwrap_or_else(|| panic!("no line names the device: {err}"));
    assert!(line.contains("running without sound"), "{line}");
    assert!(
        !err.contains("ALSA lib"),
        "alsa-lib's own lines leak: {err}"
    );
    assert!(err.contains("frames: 300 read"), "{err}");
}
