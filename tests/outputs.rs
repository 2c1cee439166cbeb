//! Output ends and the replay tools: the sysfs PWM sink against a fake tree,
//! speech rate limits on the virtual clock, the motor and speech logs, the
//! config's output and user sections, and `egonav replay` printing the
//! hazard-to-STOP summary and writing the WAV and SVG.

use std::fs;
use std::io;
use std::path::Path;
use std::process::Command;

use egonav::config::Config;
use egonav::guide::CueState;
use egonav::output::PwmConfig;
use egonav::output::log::{MotorLog, SpeechLog};
use egonav::output::pwm::SysfsPwm;
use egonav::output::speech::Limits;
use egonav::output::{MotorOut, Speaker, SpeechOut, Verbosity};

const S: u64 = 1_000_000;
const MS: u64 = 1000;

// ---- sysfs PWM ----

fn fake_chip(root: &Path, channels: &[u32]) {
    let chip = root.join("pwmchip0");
    fs::create_dir_all(&chip).unwrap();
    fs::write(chip.join("export"), "").unwrap();
    for c in channels {
        let d = chip.join(format!("pwm{c}"));
        fs::create_dir_all(&d).unwrap();
        for f in ["period", "duty_cycle", "enable"] {
            fs::write(d.join(f), "").unwrap();
        }
    }
}

fn read(root: &Path, ch: u32, file: &str) -> String {
    fs::read_to_string(root.join(format!("pwmchip0/pwm{ch}/{file}"))).unwrap()
}

fn pwm_cfg(root: &Path, channels: Vec<u32>) -> PwmConfig {
    PwmConfig {
        root: root.to_owned(),
        chip: 0,
        channels,
        period_ns: 40_000,
    }
}

#[test]
fn sysfs_pwm_writes_period_duty_and_enable() {
    let dir = tempfile::tempdir().unwrap();
    fake_chip(dir.path(), &[0, 3]);
    let mut pwm = SysfsPwm::open(&pwm_cfg(dir.path(), vec![0, 3])).unwrap();
    for ch in [0, 3] {
        assert_eq!(read(dir.path(), ch, "period"), "40000\n");
        assert_eq!(read(dir.path(), ch, "duty_cycle"), "0\n");
        assert_eq!(read(dir.path(), ch, "enable"), "1\n");
    }
    pwm.set(0, &[0.5, 1.0]).unwrap();
    assert_eq!(read(dir.path(), 0, "duty_cycle"), "20000\n");
    assert_eq!(read(dir.path(), 3, "duty_cycle"), "40000\n");
    // A shorter number replaces a longer one whole.
    pwm.set(10 * MS, &[0.3, 0.0]).unwrap();
    assert_eq!(read(dir.path(), 0, "duty_cycle"), "12000\n");
    assert_eq!(read(dir.path(), 3, "duty_cycle"), "0\n");
    // Out-of-range and NaN levels are clamped, never written as garbage.
    pwm.set(20 * MS, &[f32::NAN, 7.0]).unwrap();
    assert_eq!(read(dir.path(), 0, "duty_cycle"), "0\n");
    assert_eq!(read(dir.path(), 3, "duty_cycle"), "40000\n");
    drop(pwm);
    for ch in [0, 3] {
        assert_eq!(
            read(dir.path(), ch, "duty_cycle"),
            "0\n",
            "motors off at the end"
        );
        assert_eq!(read(dir.path(), ch, "enable"), "0\n");
    }
}

#[test]
fn sysfs_pwm_exports_a_missing_channel_and_reports_a_missing_chip() {
    let dir = tempfile::tempdir().unwrap();
    fake_chip(dir.path(), &[0]);
    // No kernel behind the fake tree: the export is written, then the channel stays missing.
    let err = match SysfsPwm::open(&pwm_cfg(dir.path(), vec![0, 1])) {
        Err(e) => e,
        Ok(_) => panic!("channel 1 does not exist"),
    };
    assert!(err.to_string().contains("pwm1"), "{err}");
    assert_eq!(
        fs::read_to_string(dir.path().join("pwmchip0/export")).unwrap(),
        "1\n"
    );
    let err = match SysfsPwm::open(&PwmConfig {
        chip: 4,
        ..pwm_cfg(dir.path(), vec![0])
    }) {
        Err(e) => e,
        Ok(_) => panic!("no chip 4"),
    };
    assert!(err.to_string().contains("pwmchip4"), "{err}");
}

#[test]
fn motor_log_writes_only_changes() {
    let mut log = MotorLog::new(Vec::new());
    log.set(0, &[0.0, 0.0]).unwrap();
    log.set(10 * MS, &[0.0, 0.0]).unwrap();
    log.set(20 * MS, &[0.8, 0.0]).unwrap();
    log.set(30 * MS, &[0.8, 0.0]).unwrap();
    log.set(140 * MS, &[0.0, 0.0]).unwrap();
    let text = String::from_utf8(log.into_inner()).unwrap();
    assert_eq!(text, "0.000000 0 0\n0.020000 800 0\n0.140000 0 0\n");
}

// ---- speech ----

#[derive(Default)]
struct Said(Vec<(u64, &'static str, bool)>);

impl SpeechOut for Said {
    fn say(&mut self, t: u64, p: &'static str, i: bool) -> io::Result<()> {
        self.0.push((t, p, i));
        Ok(())
    }
}

/// Feeds events and lets time run in 10 ms steps to `end`.
fn speak(
    v: Verbosity,
    events: &[(u64, CueState, Option<f32>)],
    end: u64,
) -> Vec<(u64, &'static str, bool)> {
    let mut sp = Speaker::new(v, Limits::default());
    let mut out = Said::default();
    let mut i = 0;
    let mut t = 0;
    while t <= end {
        while i < events.len() && events[i].0 <= t {
            let (te, s, b) = events[i];
            sp.on_event(te, s, b);
            i += 1;
        }
        sp.advance(t, &mut out).unwrap();
        t += 10 * MS;
    }
    out.0
}

#[test]
fn speech_waits_for_the_earcon_and_keeps_5_s_between_utterances() {
    let said = speak(
        Verbosity::Normal,
        &[
            (0, CueState::Turn, Some(-70.0)),
            (S, CueState::Turn, Some(70.0)),
            (2 * S, CueState::Back, Some(150.0)),
        ],
        12 * S,
    );
    // "turn left" after the 100 ms earcon; "turn right" was replaced by the
    // newer "turn around", said 5 s after the first utterance.
    assert_eq!(
        said,
        vec![
            (100 * MS, "turn left", false),
            (5_100 * MS, "turn around", false)
        ]
    );
}

#[test]
fn stop_interrupts_clears_the_queue_and_is_always_said() {
    let said = speak(
        Verbosity::Normal,
        &[
            (0, CueState::Turn, Some(-70.0)),
            (S, CueState::Uncertain, None),
            (2 * S, CueState::Stop, None),
            (3 * S, CueState::On, Some(0.0)),
            (4 * S, CueState::Stop, None),
        ],
        20 * S,
    );
    assert_eq!(
        said,
        vec![
            (100 * MS, "turn left", false),
            // The 460 ms burst first, then the word, inside the 5 s gap.
            (2_460 * MS, "stop", true),
            // UNCERTAIN was cleared by STOP; ON says nothing at normal verbosity.
            (4_460 * MS, "stop", true),
        ]
    );
}

#[test]
fn the_same_message_at_most_every_15_s() {
    let mut ev = Vec::new();
    // Left and right alternate every 3 s for 40 s.
    for k in 0..14u64 {
        let b = if k % 2 == 0 { -70.0 } else { 70.0 };
        ev.push((k * 3 * S, CueState::Turn, Some(b)));
    }
    let said = speak(Verbosity::Normal, &ev, 45 * S);
    for w in said.windows(2) {
        assert!(w[1].0 - w[0].0 >= 5 * S, "{said:?}");
    }
    for (i, a) in said.iter().enumerate() {
        for b in &said[i + 1..] {
            if a.1 == b.1 {
                assert!(b.0 - a.0 >= 15 * S, "{a:?} then {b:?}");
            }
        }
    }
    assert!(said.len() >= 3, "{said:?}");
}

#[test]
fn verbosity_and_repeat_last() {
    let ev = [
        (0, CueState::Bear, Some(30.0)),
        (6 * S, CueState::Turn, Some(70.0)),
        (12 * S, CueState::Fail, None),
        (30 * S, CueState::On, Some(0.0)),
    ];
    let quiet: Vec<_> = speak(Verbosity::Alarms, &ev, 40 * S)
        .iter()
        .map(|s| s.1)
        .collect();
    assert_eq!(quiet, vec!["guidance paused", "guidance resumed"]);
    let verbose: Vec<_> = speak(Verbosity::Verbose, &ev, 40 * S)
        .iter()
        .map(|s| s.1)
        .collect();
    assert_eq!(
        verbose,
        vec![
            "bear right",
            "turn right",
            "guidance paused",
            "guidance resumed"
        ]
    );
    assert!(speak(Verbosity::Off, &ev, 40 * S).is_empty());

    let mut sp = Speaker::new(Verbosity::Normal, Limits::default());
    let mut out = Said::default();
    sp.on_event(0, CueState::Turn, Some(-70.0));
    sp.advance(S, &mut out).unwrap();
    // Asked for again 6 s later: said, although within 15 s of the first time.
    sp.repeat_last(6 * S);
    sp.advance(6 * S, &mut out).unwrap();
    assert_eq!(
        out.0,
        vec![(100 * MS, "turn left", false), (6 * S, "turn left", false)]
    );
}

#[test]
fn speech_log_is_one_json_object_per_phrase() {
    let mut log = SpeechLog::new(Vec::new());
    log.say(2_460_000, "stop", true).unwrap();
    assert_eq!(
        String::from_utf8(log.into_inner()).unwrap(),
        "{\"t\":2.460000,\"say\":\"stop\",\"interrupt\":true}\n"
    );
}

// ---- config ----

#[test]
fn output_and_user_sections_parse_and_name_bad_keys() {
    let full = fs::read_to_string("firmware-config/default.toml").unwrap();
    let cfg = Config::parse(&full, Path::new("default.toml")).unwrap();
    assert_eq!(cfg.user.verbosity, Verbosity::Normal);
    // The profile up to its speech and user sections, to add them here.
    let base = full[..full.find("\n# Text to speech").unwrap()].to_string();
    let cfg = Config::parse(&base, Path::new("default.toml")).unwrap();
    let h = cfg.output.haptic.as_ref().unwrap();
    assert_eq!(h.tick_hz, 100.0);
    assert!(h.pwm.is_none() || h.pwm.as_ref().unwrap().channels.len() == 2);
    assert!(cfg.user.haptic && cfg.user.audio);
    let text = format!(
        "{base}\n[user]\nverbosity = \"alarms\"\nintensity = 0.5\n[output.speech]\ncommand = \"espeak-ng\"\nargs = [\"-s\", \"160\"]\n"
    );
    let cfg = Config::parse(&text, Path::new("x.toml")).unwrap();
    assert_eq!(cfg.user.verbosity, Verbosity::Alarms);
    assert_eq!(
        cfg.output.speech.unwrap().command.as_deref(),
        Some("espeak-ng")
    );
    for (extra, key) in [
        ("[user]\nintensity = 1.5\n", "user.intensity"),
        (
            "[output.speech]\nmin_gap_s = 0.1\n",
            "output.speech.min_gap_s",
        ),
        (
            "[output.speech]\nsame_gap_s = 1.0\n",
            "output.speech.same_gap_s",
        ),
    ] {
        let e = Config::parse(&format!("{base}\n{extra}"), Path::new("x.toml")).unwrap_err();
        assert_eq!(e.key, key, "{e}");
    }
    let bad_pwm = base.replace("tick_hz = 100.0", "tick_hz = 5.0");
    let e = Config::parse(&bad_pwm, Path::new("x.toml")).unwrap_err();
    assert_eq!(e.key, "output.haptic.tick_hz", "{e}");
    let bad_pwm = format!("{base}\n[output.haptic.pwm]\nchannels = [0]\n");
    let e = Config::parse(&bad_pwm, Path::new("x.toml")).unwrap_err();
    assert_eq!(e.key, "output.haptic.pwm.channels", "{e}");
}

// ---- the CLI ----

#[test]
fn replay_prints_counts_and_hazard_to_stop_and_writes_wav_and_svg() {
    let dir = tempfile::tempdir().unwrap();
    for rec in ["corridor", "turn"] {
        let wav = dir.path().join(format!("{rec}.wav"));
        let svg = dir.path().join(format!("{rec}.svg"));
        let out = Command::new(env!("CARGO_BIN_EXE_egonav"))
            .args(["replay", &format!("sim-inputs/{rec}.egr"), "--audio-out"])
            .arg(&wav)
            .arg("--plot")
            .arg(&svg)
            .output()
            .unwrap();
        assert!(out.status.success(), "{out:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("STOP      entered"), "{err}");
        assert!(err.contains("hazard to STOP: STOP at"), "{err}");
        assert!(err.contains("cue events per state: FAIL"), "{err}");
        assert!(err.contains("after the hazard came into view"), "{err}");
        let bytes = fs::read(&wav).unwrap();
        assert_eq!(&bytes[0..4], b"RIFF");
        assert!(bytes.len() > 100_000);
        let text = fs::read_to_string(&svg).unwrap();
        assert!(text.starts_with("<svg"));
        assert!(text.trim_end().ends_with("</svg>"));
        // One predicted path per prediction, and the STOPs marked.
        assert!(text.matches("<polyline").count() >= 30, "{rec}");
        assert!(text.contains("STOP "), "{rec}");
        assert!(text.contains("latency per prediction"), "{rec}");
    }
}

#[test]
fn speech_command_gets_each_phrase_on_its_own_thread() {
    use egonav::output::tts::SpeechCommand;
    let dir = tempfile::tempdir().unwrap();
    let said = dir.path().join("said.txt");
    // The phrase arrives as the last argument: `$0` of the shell's script.
    let script = format!("echo \"$0\" >> '{}'", said.display());
    let mut tts = SpeechCommand::spawn("sh", &["-c".to_string(), script]).unwrap();
    tts.say(0, "turn left", false).unwrap();
    tts.say(S, "stop", true).unwrap();
    drop(tts); // joins the thread after the last utterance
    let text = fs::read_to_string(&said).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert!(lines.contains(&"stop"), "{text:?}");
    // "turn left" may have been cut off by the interrupting STOP, never reordered after it.
    assert_eq!(lines.last(), Some(&"stop"), "{text:?}");
}

#[test]
fn a_missing_speech_command_is_not_an_error_for_the_caller() {
    use egonav::output::tts::SpeechCommand;
    let mut tts = SpeechCommand::spawn("/nonexistent/espeak-ng", &[]).unwrap();
    // The predict thread must carry on: every call succeeds (a full queue drops).
    for k in 0..100 {
        tts.say(k * S, "stop", true).unwrap();
    }
}

#[test]
fn pipe_player_streams_the_samples_to_its_program() {
    use egonav::output::AudioOut;
    use egonav::output::player::PipePlayer;
    let dir = tempfile::tempdir().unwrap();
    let pcm = dir.path().join("out.pcm");
    let argv = vec![
        "sh".to_string(),
        "-c".to_string(),
        format!("cat > '{}'", pcm.display()),
    ];
    let mut p = PipePlayer::spawn(&argv).unwrap();
    let samples: Vec<i16> = (0..2000).map(|i| (i * 7 - 5000) as i16).collect();
    p.write(&samples).unwrap();
    let dropped = p.dropped();
    drop(p);
    assert_eq!(dropped, 0);
    let bytes = fs::read(&pcm).unwrap();
    let got: Vec<i16> = bytes
        .chunks_exact(2)
        .map(|c| i16::from_le_bytes([c[0], c[1]]))
        .collect();
    assert_eq!(got, samples);
    assert!(PipePlayer::spawn(&[]).is_err());
}
