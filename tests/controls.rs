//! The wearer's controls end to end: each action timed in a replay
//! (`--controls`) and heard in the rendered WAV (`--audio-out`); each action
//! sent over the control socket during a live `run` with `egonav ctl`, its
//! reply and its line in the cue log; the heartbeat's ticks at their period
//! in the WAV; the cue-rate budget in the cue log.

use std::os::unix::net::UnixListener;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use egonav::frame::Camera;
use egonav::frame::codec::RecordingWriter;
use egonav::sim::scripted::{self, Script};

const RATE: usize = 16_000;

fn egonav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_egonav"))
        .args(args)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The default profile with `extra` appended (and the model found from anywhere).
fn profile(dir: &Path, name: &str, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string("firmware-config/default.toml")
        .unwrap()
        .replace(
            "path = \"models/cxa-int8.egm\"",
            &format!(
                "path = \"{}/models/cxa-int8.egm\"",
                env!("CARGO_MANIFEST_DIR")
            ),
        );
    // The profile's own [control] section is its last: a test's replaces it.
    let text = match text.find("\n[control]\n") {
        Some(at) if extra.contains("[control]") => &text[..at],
        _ => &text[..],
    };
    let p = dir.join(name);
    std::fs::write(&p, format!("{text}\n{extra}\n")).unwrap();
    p
}

/// Replays corridor.egr with `controls` (none if empty) and `cfg`; the
/// WAV's left+right samples per frame (mono sums), the cue log, stderr.
fn replay(dir: &Path, tag: &str, cfg: &Path, controls: &str) -> (Vec<f32>, String, String) {
    let wav = dir.join(format!("{tag}.wav"));
    let log = dir.join(format!("{tag}.jsonl"));
    let mut args = vec![
        "replay".to_string(),
        "sim-inputs/corridor.egr".into(),
        "--config".into(),
        cfg.display().to_string(),
        "--audio-out".into(),
        wav.display().to_string(),
        "--cues-out".into(),
        log.display().to_string(),
    ];
    if !controls.is_empty() {
        let c = dir.join(format!("{tag}.controls"));
        std::fs::write(&c, controls).unwrap();
        args.push("--controls".into());
        args.push(c.display().to_string());
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = egonav(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    (
        samples(&std::fs::read(&wav).unwrap()),
        std::fs::read_to_string(&log).unwrap(),
        stderr(&o),
    )
}

/// Interleaved 16-bit stereo after the `data` chunk header, as |L| + |R|.
fn samples(wav: &[u8]) -> Vec<f32> {
    let at = wav.windows(4).position(|w| w == b"data").unwrap() + 8;
    wav[at..]
        .chunks_exact(4)
        .map(|c| {
            let l = i16::from_le_bytes([c[0], c[1]]) as f32;
            let r = i16::from_le_bytes([c[2], c[3]]) as f32;
            l.abs() + r.abs()
        })
        .collect()
}

fn span(s: &[f32], from_s: f64, to_s: f64) -> &[f32] {
    let a = (from_s * RATE as f64) as usize;
    let b = ((to_s * RATE as f64) as usize).min(s.len());
    &s[a..b]
}

fn loud(s: &[f32]) -> f32 {
    s.iter().cloned().fold(0.0, f32::max)
}

fn rms(s: &[f32]) -> f64 {
    (s.iter().map(|&v| (v as f64).powi(2)).sum::<f64>() / s.len() as f64).sqrt()
}

// corridor.egr on the default profile, in seconds from its first frame (at
// 1.234567 s of the recording's clock; the WAV's sample 0 and the zero of
// `--controls` times): ON at 2.267 (the beacon beats at 2.267, 3.267, ...),
// STOP at 6.667 (a 460 ms burst every 2 s), BEAR at 9.4, STOP at 11.133,
// ON at 13.333. The tests check the baseline says so where they rely on it.

#[test]
fn mute_silences_audio_until_unmute_except_the_stop_kept_on() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = profile(dir.path(), "p.toml", "");
    let (base, log, _) = replay(dir.path(), "base", &cfg, "");
    assert!(log.contains("\"t\":7.901233,\"state\":\"STOP\""), "{log}");
    assert!(loud(span(&base, 3.2, 3.4)) > 1000.0, "the baseline beacon");
    let (muted, log, _) = replay(dir.path(), "mute", &cfg, "3.0 mute\n8.0 unmute\n");
    assert!(
        log.contains("{\"t\":4.234567,\"control\":\"mute\"}"),
        "{log}"
    );
    assert!(
        log.contains("{\"t\":9.234567,\"control\":\"unmute\"}"),
        "{log}"
    );
    // Nothing from the mute to the STOP (the mute's acknowledgement is on
    // haptics, audio being muted), the STOP burst, nothing again after it.
    assert_eq!(loud(span(&muted, 3.0, 6.66)), 0.0);
    assert!(loud(span(&muted, 6.67, 7.1)) > 1000.0, "STOP stays on");
    assert_eq!(loud(span(&muted, 7.14, 8.0)), 0.0);
    // Unmuted: the rising acknowledgement at once, then the sound again.
    assert!(loud(span(&muted, 8.0, 8.04)) > 500.0);
    assert_eq!(span(&muted, 8.2, 18.0), span(&base, 8.2, 18.0));
    // With keep_stop = false the STOP is silent too.
    let cfg = profile(dir.path(), "q.toml", "[control]\nkeep_stop = false");
    let (muted, _, _) = replay(dir.path(), "mute2", &cfg, "3.0 mute\n8.0 unmute\n");
    assert_eq!(loud(span(&muted, 3.0, 8.0)), 0.0);
}

#[test]
fn pause_stops_the_beacons_not_the_stop_and_resume_brings_them_back() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = profile(dir.path(), "p.toml", "");
    let (base, _, _) = replay(dir.path(), "base", &cfg, "");
    let (paused, log, err) = replay(dir.path(), "pause", &cfg, "3.0 pause\n8.0 resume\n");
    assert!(
        log.contains("{\"t\":4.234567,\"control\":\"pause\"}"),
        "{log}"
    );
    // The falling acknowledgement, then no beacon (the baseline beats at 3.267).
    assert!(loud(span(&paused, 3.0, 3.1)) > 500.0);
    assert!(loud(span(&base, 3.11, 6.66)) > 1000.0);
    assert_eq!(loud(span(&paused, 3.11, 6.66)), 0.0);
    assert!(loud(span(&paused, 6.67, 7.1)) > 1000.0, "STOP stays on");
    assert_eq!(span(&paused, 8.2, 18.0), span(&base, 8.2, 18.0));
    // "stop" is still said while paused.
    assert!(err.contains("\"stop\""), "{err}");
}

#[test]
fn repeat_plays_the_last_cue_again_from_its_start() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = profile(dir.path(), "p.toml", "");
    let (base, _, _) = replay(dir.path(), "base", &cfg, "");
    let (rep, log, _) = replay(dir.path(), "repeat", &cfg, "3.5 repeat\n");
    assert!(
        log.contains("{\"t\":4.734567,\"control\":\"repeat\"}"),
        "{log}"
    );
    // The baseline's ON beacon beats at 3.267 and 4.267 (90 ms each);
    // repeated at 3.5, it beats at 3.5 (heard past the 40 ms
    // acknowledgement), 4.5 and 5.5.
    assert!(loud(span(&base, 3.267, 3.35)) > 1000.0);
    assert_eq!(loud(span(&base, 3.4, 4.2)), 0.0);
    assert!(loud(span(&rep, 3.545, 3.585)) > 1000.0);
    assert!(loud(span(&rep, 4.5, 4.58)) > 1000.0);
    assert_eq!(loud(span(&rep, 4.6, 5.4)), 0.0);
    assert_eq!(loud(span(&base, 4.4, 5.2)), 0.0);
}

#[test]
fn intensity_down_lowers_the_rms_by_the_step_and_up_restores_it() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = profile(dir.path(), "p.toml", "");
    let (base, _, _) = replay(dir.path(), "base", &cfg, "");
    let (down, _, _) = replay(
        dir.path(),
        "down",
        &cfg,
        "0 intensity down\n12 intensity up\n",
    );
    // From 1.0 to 0.75 (the default step 0.25), then back.
    let ratio = rms(span(&down, 0.2, 12.0)) / rms(span(&base, 0.2, 12.0));
    assert!((ratio - 0.75).abs() < 0.005, "{ratio}");
    let ratio = rms(span(&down, 12.2, 20.0)) / rms(span(&base, 12.2, 20.0));
    assert!((ratio - 1.0).abs() < 0.005, "{ratio}");
    // Clamped at 0: four steps down silence the sound, a fifth changes nothing.
    let down5 = "0 intensity down\n0.1 intensity down\n0.2 intensity down\n0.3 intensity down\n0.4 intensity down\n";
    let (quiet, log, _) = replay(dir.path(), "quiet", &cfg, down5);
    assert_eq!(log.matches("intensity down").count(), 5);
    assert_eq!(loud(span(&quiet, 1.0, 20.0)), 0.0);
}

#[test]
fn heading_says_the_cued_direction_or_no_direction_and_verbosity_changes_what_is_said() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = profile(dir.path(), "p.toml", "");
    let (_, log, err) = replay(
        dir.path(),
        "heading",
        &cfg,
        "1.0 heading\n3.0 heading\n7.0 heading\n",
    );
    // Before any direction, in ON (bearing 0.1°), in STOP (at 6.667).
    assert!(
        log.contains("{\"t\":2.234567,\"control\":\"heading\",\"say\":\"no direction\"}"),
        "{log}"
    );
    assert!(
        log.contains("{\"t\":4.234567,\"control\":\"heading\",\"say\":\"heading 12 o'clock\"}"),
        "{log}"
    );
    assert!(
        log.contains("{\"t\":8.234567,\"control\":\"heading\",\"say\":\"no direction\"}"),
        "{log}"
    );
    assert!(err.contains("\"heading 12 o'clock\""), "{err}");
    assert!(err.contains("\"no direction\""), "{err}");
    let (_, _, base) = replay(dir.path(), "base", &cfg, "");
    let (_, _, verbose) = replay(dir.path(), "verbose", &cfg, "0 verbosity verbose\n");
    assert!(!base.contains("\"on course\""), "{base}");
    assert!(verbose.contains("\"on course\""), "{verbose}");
    let (_, _, off) = replay(dir.path(), "off", &cfg, "0 verbosity off\n");
    assert!(!off.contains("speech ("), "{off}");
}

#[test]
fn a_bad_controls_line_is_named_and_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = profile(dir.path(), "p.toml", "");
    let (_, log, err) = replay(dir.path(), "bad", &cfg, "2 jump\n3 mute\n");
    assert!(
        err.contains("bad.controls: line 1: unknown action \"jump\"; actions: pause"),
        "{err}"
    );
    assert!(log.contains("\"control\":\"mute\""), "{log}");
    assert!(!log.contains("jump"));
}

/// Onsets (sample index) of sound after silence of at least `gap` samples.
fn onsets(s: &[f32], gap: usize) -> Vec<usize> {
    let mut out = Vec::new();
    let mut quiet = gap;
    for (i, &v) in s.iter().enumerate() {
        if v > 0.0 {
            if quiet >= gap {
                out.push(i);
            }
            quiet = 0;
        } else {
            quiet += 1;
        }
    }
    out
}

#[test]
fn the_heartbeat_ticks_at_its_period_in_the_wav() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = profile(dir.path(), "p.toml", "");
    let (base, _, _) = replay(dir.path(), "base", &cfg, "");
    let beat = profile(dir.path(), "beat.toml", "");
    let text = std::fs::read_to_string(&beat).unwrap();
    let on = "[output.heartbeat]\nperiod_s = 2.0\nhaptic = true\naudio = true";
    let text = text.replace(
        "[output.heartbeat]\nperiod_s = 5.0\nhaptic = true\naudio = false",
        on,
    );
    assert!(
        text.contains(on),
        "the default profile's heartbeat section changed"
    );
    std::fs::write(&beat, text).unwrap();
    let (with, _, _) = replay(dir.path(), "beat", &beat, "");
    assert_eq!(with.len(), base.len());
    // The renderer is deterministic and mixes by addition: the difference is the ticks.
    let diff: Vec<f32> = with
        .iter()
        .zip(&base)
        .map(|(a, b)| if (a - b).abs() > 2.0 { 1.0 } else { 0.0 })
        .collect();
    let got = onsets(&diff, RATE / 10);
    // Every 2 s from the first cue (ON at 2.267 s from the first frame) to
    // the end of the walk (18.7 s), each 40 ms long.
    let first = (3.501233 - 1.234567) * RATE as f64;
    let want: Vec<usize> = (0..=8).map(|k| first as usize + 2 * k * RATE).collect();
    assert_eq!(got.len(), want.len(), "{got:?}");
    for (g, w) in got.iter().zip(&want) {
        assert!(g.abs_diff(*w) <= RATE / 200, "onset at {g}, want {w}");
    }
    let tick = &diff[want[1]..want[1] + RATE / 10];
    let len = tick.iter().rposition(|&v| v > 0.0).unwrap();
    assert!(
        (RATE * 35 / 1000..=RATE * 40 / 1000).contains(&len),
        "{len} samples"
    );
}

/// Direction changes (between ON, BEAR, TURN, BACK) in a cue log.
fn direction_changes(log: &str) -> Vec<f64> {
    let mut prev = "";
    let mut out = Vec::new();
    for l in log.lines().filter(|l| l.contains("\"state\"")) {
        let state = l
            .split("\"state\":\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap();
        let t: f64 = l[5..].split(',').next().unwrap().parse().unwrap();
        let dir = |s: &str| matches!(s, "ON" | "BEAR" | "TURN" | "BACK");
        if dir(state) && dir(prev) {
            out.push(t);
        }
        prev = if l.contains("\"state\"") { state } else { prev };
    }
    out
}

#[test]
fn the_change_budget_holds_direction_changes_to_k_a_minute_never_stop() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = profile(dir.path(), "p.toml", "");
    let wav = dir.path().join("x.wav");
    let run = |cfg: &Path| {
        let o = egonav(&[
            "replay",
            "sim-inputs/turn.egr",
            "--config",
            cfg.to_str().unwrap(),
            "--audio-out",
            wav.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        String::from_utf8(o.stdout).unwrap()
    };
    let base = run(&cfg);
    let budget = profile(dir.path(), "b.toml", "[output.budget]\nchanges_per_min = 2");
    let held = run(&budget);
    let (b, h) = (direction_changes(&base), direction_changes(&held));
    assert!(b.len() >= 4, "{base}");
    assert_eq!(h.len(), 2, "{held}");
    let stops = |log: &str| log.matches("\"STOP\"").count();
    assert_eq!(stops(&base), stops(&held), "STOP is never held");
    assert_eq!(
        base.matches("UNCERTAIN").count(),
        held.matches("UNCERTAIN").count()
    );
}

fn ctl(sock: &Path, action: &str) -> Output {
    let mut args = vec!["ctl"];
    args.extend(action.split(' '));
    args.extend(["--socket", sock.to_str().unwrap()]);
    egonav(&args)
}

#[test]
fn every_action_over_the_socket_during_a_live_run_is_replied_to_and_logged() {
    let dir = tempfile::tempdir().unwrap();
    let camera = dir.path().join("camera.sock");
    let control = dir.path().join("control.sock");
    let log = dir.path().join("cues.jsonl");
    let cfg = profile(
        dir.path(),
        "live.toml",
        &format!("[control]\nsocket = \"{}\"", control.display()),
    )
    .display()
    .to_string();
    let cfg_text = std::fs::read_to_string(&cfg).unwrap().replace(
        "quaternion_tolerance = 0.01",
        "quaternion_tolerance = 0.01\nreconnect_give_up_s = 0.5",
    );
    std::fs::write(&cfg, cfg_text).unwrap();
    let listener = UnixListener::bind(&camera).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_egonav"))
        .args([
            "run",
            "--input",
            camera.to_str().unwrap(),
            "--config",
            &cfg,
            "--cues-out",
            log.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The camera connection, or the run's early exit (never a hang).
    listener.set_nonblocking(true).unwrap();
    let mut child = child;
    let until = Instant::now() + Duration::from_secs(10);
    let conn = loop {
        match listener.accept() {
            Ok((c, _)) => break c,
            Err(_) if Instant::now() < until => {
                if let Some(status) = child.try_wait().unwrap() {
                    let mut err = String::new();
                    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err)
                        .unwrap();
                    panic!("egonav run exited {status}: {err}");
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => panic!("no camera connection in 10 s: {e}"),
        }
    };
    conn.set_nonblocking(false).unwrap();
    let cam = Camera::default();
    let mut w = RecordingWriter::new(conn, &scripted::header(Script::Corridor, &cam)).unwrap();
    let frames = scripted::frames(Script::Corridor, &cam);
    let actions = [
        "heading",
        "pause",
        "resume",
        "mute",
        "unmute",
        "repeat",
        "intensity down",
        "intensity up",
        "verbosity verbose",
        "verbosity",
        "toggle-pause",
        "toggle-mute",
    ];
    let started = Instant::now();
    let (mut sent, mut replies) = (0, Vec::new());
    for (i, f) in frames.iter().enumerate().take(240) {
        w.write_frame(f).unwrap();
        w.flush().unwrap();
        std::thread::sleep(Duration::from_millis(15));
        // From frame 60 on (guidance running), an action every 10 frames.
        if i >= 60 && i % 10 == 0 && sent < actions.len() {
            assert!(
                control.exists(),
                "no control socket after {:?}",
                started.elapsed()
            );
            let o = ctl(&control, actions[sent]);
            replies.push((
                actions[sent],
                o.status.code(),
                String::from_utf8_lossy(&o.stdout).into_owned(),
            ));
            sent += 1;
        }
    }
    let bad = ctl(&control, "launch");
    drop(w);
    drop(listener);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(sent, actions.len());
    for (a, code, reply) in &replies {
        assert_eq!(*code, Some(0), "{a}: {reply}");
        assert_eq!(reply.trim(), format!("ok {a}"), "{a}");
    }
    assert_eq!(bad.status.code(), Some(2));
    let bad_reply = String::from_utf8_lossy(&bad.stdout);
    assert!(
        bad_reply.starts_with("error: unknown action \"launch\"; actions: pause, resume"),
        "{bad_reply}"
    );
    assert_eq!(bad_reply.lines().count(), 1);
    // Each action is in the cue log, in order, at increasing times; the bad one is not.
    let log = std::fs::read_to_string(&log).unwrap();
    let got: Vec<(&str, f64)> = log
        .lines()
        .filter_map(|l| {
            let a = l.split("\"control\":\"").nth(1)?.split('"').next()?;
            let t: f64 = l[5..]
                .split(',')
                .next()?
                .trim_end_matches('}')
                .parse()
                .ok()?;
            Some((a, t))
        })
        .collect();
    assert_eq!(
        got.iter().map(|g| g.0).collect::<Vec<_>>(),
        actions,
        "{log}"
    );
    assert!(got.windows(2).all(|w| w[0].1 <= w[1].1), "{got:?}");
    assert!(!log.contains("launch"));
    // The heading was asked in ON: said, and logged with what was said.
    assert!(
        log.contains("\"control\":\"heading\",\"say\":\"heading"),
        "{log}"
    );
    assert!(err.contains("\"say\":\"heading"), "{err}");
    // The socket is gone with the run, and ctl says so in one line.
    assert!(!control.exists());
    let absent = ctl(&control, "pause");
    assert_eq!(absent.status.code(), Some(1));
    let line = String::from_utf8_lossy(&absent.stderr);
    assert_eq!(line.lines().count(), 1, "{line}");
    assert!(line.contains(control.to_str().unwrap()), "{line}");
}

#[test]
fn the_control_section_parses_and_a_bad_entry_names_its_key() {
    use egonav::config::Config;
    use egonav::output::Action;
    let base = std::fs::read_to_string("firmware-config/default.toml").unwrap();
    // The profile's [control] section (its last) and heartbeat, replaced below.
    let beat = "[output.heartbeat]\nperiod_s = 5.0\nhaptic = true\naudio = false\n";
    assert!(base.contains(beat));
    let base = base[..base.find("\n[control]\n").unwrap()].replace(beat, "");
    let good = format!(
        "{base}\n[control]\nsocket = \"/tmp/x.sock\"\nkeep_fail = false\n\
         [[control.gpio]]\nline = 17\naction = \"toggle-pause\"\n\
         [[control.gpio]]\nchip = 1\nline = 4\naction = \"intensity up\"\nactive_low = false\n"
    );
    let cfg = Config::parse(&good, Path::new("p.toml")).unwrap();
    assert_eq!(cfg.control.socket(), Some(Path::new("/tmp/x.sock")));
    assert!(cfg.control.keep_stop && !cfg.control.keep_fail);
    let b: Vec<_> = cfg.control.buttons().collect();
    assert_eq!(
        b,
        vec![
            (0, 17, true, Action::TogglePause),
            (1, 4, false, Action::IntensityUp)
        ]
    );
    let off = format!("{base}\n[control]\nsocket = \"\"\n");
    assert_eq!(
        Config::parse(&off, Path::new("p.toml"))
            .unwrap()
            .control
            .socket(),
        None
    );
    for (extra, key, what) in [
        (
            "[[control.gpio]]\nline = 3\naction = \"fly\"\n",
            "control.gpio",
            "unknown action \"fly\"",
        ),
        (
            "[control]\nintensity_step = 0\n",
            "control.intensity_step",
            "",
        ),
        ("[control]\nvolume = 1\n", "control", "volume"),
        (
            "[output.heartbeat]\nperiod_s = 0.1\n",
            "output.heartbeat.period_s",
            "",
        ),
        (
            "[output.budget]\nchanges_per_min = 100\n",
            "output.budget.changes_per_min",
            "",
        ),
    ] {
        let e = Config::parse(&format!("{base}\n{extra}"), Path::new("p.toml")).unwrap_err();
        assert!(e.key.starts_with(key), "{extra}: {e}");
        assert!(e.to_string().contains(what), "{e}");
    }
}

/// Motor frames as played, for the haptic side of the controls.
#[derive(Clone, Default)]
struct Motors(std::sync::Arc<std::sync::Mutex<Vec<(u64, f32)>>>);

impl egonav::output::MotorOut for Motors {
    fn set(&mut self, t_us: u64, levels: &[f32]) -> std::io::Result<()> {
        let m = levels.iter().cloned().fold(0.0, f32::max);
        self.0.lock().unwrap().push((t_us, m));
        Ok(())
    }
}

#[test]
fn on_haptics_pause_keeps_only_stop_and_a_muted_ack_is_a_double_tick() {
    use egonav::config::Config;
    use egonav::guide::{CueEvent, CueState, Guide};
    use egonav::output::{Action, CueSink, HapticConfig, HapticLayout, HapticRenderer, Outputs};
    let cfg = Config::load(Path::new("firmware-config/default.toml")).unwrap();
    let guide = Guide::with_camera(&cfg.cues, &cfg.camera);
    let pair = HapticConfig {
        layout: HapticLayout::Pair,
        motors: 2,
        intensity: 1.0,
        tick_hz: 100.0,
        blend: true,
        on_tick: false,
        pwm: None,
    };
    let motors = Motors::default();
    let mut outs = Outputs::new()
        .with_haptic(HapticRenderer::new(&pair), motors.clone())
        .with_controls(&egonav::output::ControlConfig::default(), 1.0, true);
    let ev = |t: u64, state| CueEvent {
        t_us: t,
        state,
        bearing_deg: state.is_directional().then_some(30.0),
        reason: "test",
        by: None,
    };
    let s = 1_000_000;
    let felt = |from: u64, to: u64| {
        let m = motors.0.lock().unwrap();
        m.iter()
            .filter(|(t, _)| (from..to).contains(t))
            .map(|x| x.1)
            .fold(0.0, f32::max)
    };
    // ON is silent: the muted acknowledgement (no audio here) is two 20 ms
    // front ticks 60 ms apart, and nothing else.
    outs.emit(&ev(0, CueState::On)).unwrap();
    outs.advance(s, &guide).unwrap();
    outs.control(s, Action::Mute, &guide).unwrap();
    outs.advance(2 * s, &guide).unwrap();
    // From the first tick after the action (ticks up to `s` were played).
    let t1 = motors
        .0
        .lock()
        .unwrap()
        .iter()
        .find(|x| x.1 > 0.0)
        .unwrap()
        .0;
    assert!((s..=s + 10_000).contains(&t1), "{t1}");
    assert!(felt(t1, t1 + 20_000) > 0.5);
    assert_eq!(felt(t1 + 20_000, t1 + 60_000), 0.0);
    assert!(felt(t1 + 60_000, t1 + 80_000) > 0.5);
    assert_eq!(felt(t1 + 80_000, 2 * s), 0.0);
    // Paused: BEAR is not felt, STOP is; resumed, BEAR again.
    outs.control(2 * s, Action::Pause, &guide).unwrap();
    outs.emit(&ev(3 * s, CueState::Bear)).unwrap();
    outs.advance(5 * s, &guide).unwrap();
    assert_eq!(felt(2 * s + 100_000, 5 * s), 0.0, "BEAR while paused");
    outs.emit(&ev(5 * s, CueState::Stop)).unwrap();
    outs.advance(6 * s, &guide).unwrap();
    assert!(felt(5 * s, 6 * s) > 0.9, "STOP while paused");
}
