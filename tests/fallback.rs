//! Output fallback (docs/faults.md, "Output fallback"): a PWM path that
//! fails hands the cues to audio on standby, heard in the WAV from the
//! failure on (a STOP burst after it), said once by speech and listed in the
//! summary; audio that fails hands over to haptics the same way; with both
//! gone `alive` is false and one log line says so. Live, the build puts the
//! channel the wearer turned off on standby when the config has both.

use std::f32::consts::TAU;
use std::fs;
use std::io::{self, BufReader, Cursor};
use std::path::Path;
use std::process::Command;
use std::sync::{Arc, Mutex};

use egonav::config::Config;
use egonav::frame::codec::RecordingReader;
use egonav::guide::{CueEvent, CueState, Guide};
use egonav::output::speech::Limits;
use egonav::output::wav::{WavWriter, read_stereo};
use egonav::output::{AudioOut, AudioRenderer, HapticRenderer, MotorOut};
use egonav::output::{CueSink, JsonLines, Outputs, Speaker, SpeechOut, Verbosity};
use egonav::predict::cv::ConstantVelocity;
use egonav::runtime::{self, Clock, Mode, VirtualClock};

const RATE: u32 = 16_000;

fn config() -> Config {
    Config::load(Path::new("firmware-config/default.toml")).unwrap()
}

/// The cue events, and the first `advance` (where the WAV starts).
#[derive(Default)]
struct Log {
    events: Vec<CueEvent>,
    origin: Option<u64>,
}

#[derive(Clone, Default)]
struct Probe(Arc<Mutex<Log>>);

impl CueSink for Probe {
    fn emit(&mut self, ev: &CueEvent) -> io::Result<()> {
        self.0.lock().unwrap().events.push(*ev);
        Ok(())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
    fn advance(&mut self, now: u64, _: &Guide) -> io::Result<()> {
        self.0.lock().unwrap().origin.get_or_insert(now);
        Ok(())
    }
}

/// Motor levels as they were set: (time, levels).
type Levels = Vec<(u64, Vec<f32>)>;

/// Motors that work for `ok` writes, then fail like a PWM sysfs write (EIO).
#[derive(Clone)]
struct Motors {
    ok: usize,
    set: Arc<Mutex<Levels>>,
    failed_at: Arc<Mutex<Option<u64>>>,
}

impl Motors {
    fn failing_after(ok: usize) -> Motors {
        Motors {
            ok,
            set: Arc::default(),
            failed_at: Arc::default(),
        }
    }
}

impl MotorOut for Motors {
    fn set(&mut self, t_us: u64, levels: &[f32]) -> io::Result<()> {
        let mut set = self.set.lock().unwrap();
        if set.len() >= self.ok {
            self.failed_at.lock().unwrap().get_or_insert(t_us);
            return Err(io::Error::other("duty_cycle: Input/output error"));
        }
        set.push((t_us, levels.to_vec()));
        Ok(())
    }
}

/// Sound that plays `ok` samples (stereo pairs), then fails like a device unplugged.
struct Sound {
    ok: usize,
    samples: Arc<Mutex<Vec<i16>>>,
}

impl AudioOut for Sound {
    fn write(&mut self, s: &[i16]) -> io::Result<()> {
        let mut got = self.samples.lock().unwrap();
        if got.len() / 2 + s.len() / 2 > self.ok {
            return Err(io::Error::other("audio device unplugged"));
        }
        got.extend_from_slice(s);
        Ok(())
    }
}

#[derive(Clone, Default)]
struct Said(Arc<Mutex<Vec<(u64, &'static str)>>>);

impl SpeechOut for Said {
    fn say(&mut self, t: u64, p: &'static str, _: bool) -> io::Result<()> {
        self.0.lock().unwrap().push((t, p));
        Ok(())
    }
}

fn speaker() -> Speaker {
    Speaker::new(Verbosity::Normal, Limits::default())
}

fn haptics() -> HapticRenderer {
    HapticRenderer::new(config().output.haptic.as_ref().unwrap())
}

/// corridor.egr through the outputs (recorded clock, constant velocity).
fn replay(outs: Outputs) -> Outputs {
    let file = BufReader::new(fs::File::open("sim-inputs/corridor.egr").unwrap());
    let reader = RecordingReader::open(file).unwrap();
    let clock: Arc<dyn Clock> = Arc::new(VirtualClock::default());
    let (_, outs) = runtime::run(
        reader,
        "corridor".into(),
        &config(),
        Box::new(ConstantVelocity),
        outs,
        clock,
        Mode::Replay,
    );
    outs
}

/// Power of the mono mix at `freq` over samples [a, b) (Goertzel), per sample.
fn tone(s: &[i16], freq: f32, a: usize, b: usize) -> f64 {
    let b = b.min(s.len() / 2);
    let w = TAU * freq / RATE as f32;
    let c = 2.0 * w.cos() as f64;
    let (mut s1, mut s2) = (0.0f64, 0.0f64);
    for i in a..b {
        let x = (s[2 * i] as f64 + s[2 * i + 1] as f64) / 2.0;
        let s0 = x + c * s1 - s2;
        s2 = s1;
        s1 = s0;
    }
    (s1 * s1 + s2 * s2 - c * s1 * s2) / ((b - a).max(1) as f64).powi(2)
}

fn stops(log: &Log) -> Vec<u64> {
    log.events
        .iter()
        .filter(|e| e.state == CueState::Stop)
        .map(|e| e.t_us)
        .collect()
}

#[test]
fn a_failing_pwm_hands_its_cues_to_audio_on_standby() {
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("walk.wav");
    let probe = Probe::default();
    let said = Said::default();
    // 200 motor frames at 100 Hz from the first cue (3.5 s): fails at about 5.5 s.
    let motors = Motors::failing_after(200);
    let outs = Outputs::new()
        .with_events(probe.clone())
        .with_haptic(haptics(), motors.clone())
        .with_audio_standby(
            AudioRenderer::new(RATE, 0.7),
            WavWriter::create(&wav, RATE).unwrap(),
        )
        .with_speech(speaker(), said.clone());
    let outs = replay(outs);
    let failed = motors.failed_at.lock().unwrap().expect("the motors failed");
    let log = std::mem::take(&mut *probe.0.lock().unwrap());
    let origin = log.origin.unwrap();
    let stops = stops(&log);
    assert!(
        stops.iter().any(|&t| t > failed + 1_000_000),
        "a STOP after the failure at {failed}: {stops:?}"
    );
    // Nothing reached the motors after the failure.
    assert_eq!(motors.set.lock().unwrap().len(), 200);
    let (rate, s) = read_stereo(&fs::read(&wav).unwrap()).unwrap();
    assert_eq!(rate, RATE);
    let at = |t: u64| ((t - origin) as u128 * RATE as u128 / 1_000_000) as usize;
    // On standby the WAV kept time in silence, up to the frame before the failure.
    let quiet = at(failed - 100_000);
    assert!(
        s.len() / 2 > at(stops[stops.len() - 1]),
        "the WAV covers the walk"
    );
    assert!(
        s[..2 * quiet].iter().all(|&v| v == 0),
        "standby audio played"
    );
    // From the failure on, the cues are heard: each STOP's 700 Hz burst.
    for &t in stops.iter().filter(|&&t| t > failed) {
        let burst = tone(&s, 700.0, at(t), at(t + 460_000));
        let before = tone(&s, 700.0, at(t - 300_000), at(t));
        assert!(
            burst > 1e5,
            "no STOP burst at {t} after the hand-over: {burst}"
        );
        assert!(before < burst / 100.0, "{before} before the STOP at {t}");
    }
    let summary = outs.summary();
    assert!(outs.alive(), "audio still works");
    assert_eq!(summary.failed.len(), 1, "{:?}", summary.failed);
    assert!(
        summary.failed[0].contains("haptics"),
        "{:?}",
        summary.failed
    );
    assert_eq!(summary.handovers.len(), 1, "{:?}", summary.handovers);
    let h = &summary.handovers[0];
    assert!(
        h.contains("haptics failed at") && h.ends_with("its cues go to audio"),
        "{h}"
    );
    let text = summary.to_string();
    assert!(
        text.contains("output hand-over: haptics failed at"),
        "{text}"
    );
    // Said once, at the failure, and listed with what speech said.
    let said = said.0.lock().unwrap();
    let told: Vec<_> = said
        .iter()
        .filter(|(_, p)| *p == "haptics failed, using sound")
        .collect();
    assert_eq!(told.len(), 1, "{said:?}");
    assert!(
        told[0].0 >= failed && told[0].0 < failed + 100_000,
        "{told:?}"
    );
    assert!(text.contains("\"haptics failed, using sound\""), "{text}");
    eprintln!(
        "haptics failed at {:.3} s, said at {:.3} s; STOP bursts heard at {:?} s",
        failed as f64 / 1e6,
        told[0].0 as f64 / 1e6,
        stops
            .iter()
            .filter(|&&t| t > failed)
            .map(|&t| t as f64 / 1e6)
            .collect::<Vec<_>>()
    );
}

#[test]
fn failing_audio_hands_its_cues_to_haptics_on_standby() {
    let probe = Probe::default();
    let said = Said::default();
    let motors = Motors::failing_after(usize::MAX);
    let samples = Arc::new(Mutex::new(Vec::new()));
    // Four seconds of sound from the first frame (1.23 s): fails at about 5.2 s.
    let sound = Sound {
        ok: 4 * RATE as usize,
        samples: samples.clone(),
    };
    let outs = Outputs::new()
        .with_events(probe.clone())
        .with_haptic_standby(haptics(), motors.clone())
        .with_audio(AudioRenderer::new(RATE, 0.7), sound)
        .with_speech(speaker(), said.clone());
    let outs = replay(outs);
    let log = std::mem::take(&mut *probe.0.lock().unwrap());
    let failed = log.origin.unwrap() + 4_000_000;
    let set = motors.set.lock().unwrap();
    // On standby the motors were never touched; from the failure on they play.
    let first = set.first().expect("the motors took over").0;
    assert!(
        first + 100_000 >= failed && first < failed + 100_000,
        "first motor frame at {first}, audio failed at about {failed}"
    );
    let stops = stops(&log);
    let after: Vec<u64> = stops.iter().copied().filter(|&t| t > failed).collect();
    assert!(!after.is_empty(), "a STOP after the failure: {stops:?}");
    for &t in &after {
        // STOP: three 100 ms pulses in its first second, on both sides.
        let mut pulses = 0;
        let mut on = false;
        for (_, l) in set.iter().filter(|(ts, _)| *ts >= t && *ts < t + 1_000_000) {
            let now_on = l.iter().all(|&x| x > 0.5);
            if now_on && !on {
                pulses += 1;
            }
            on = now_on;
        }
        assert_eq!(pulses, 3, "STOP at {t} on the motors after the hand-over");
    }
    assert!(outs.alive());
    let summary = outs.summary();
    assert_eq!(summary.handovers.len(), 1, "{:?}", summary.handovers);
    assert!(
        summary.handovers[0].contains("audio failed at")
            && summary.handovers[0].ends_with("its cues go to haptics"),
        "{:?}",
        summary.handovers
    );
    let said = said.0.lock().unwrap();
    let n = said
        .iter()
        .filter(|(_, p)| *p == "sound failed, using haptics")
        .count();
    assert_eq!(n, 1, "{said:?}");
}

/// Haptics fail at about 5.5 s, then the audio that took over at about 9.2 s.
fn both_fail() -> (Outputs, Vec<(u64, &'static str)>) {
    let said = Said::default();
    let outs = Outputs::new()
        .with_events(JsonLines::new(io::sink()))
        .with_haptic(haptics(), Motors::failing_after(200))
        .with_audio_standby(
            AudioRenderer::new(RATE, 0.7),
            Sound {
                ok: 8 * RATE as usize,
                samples: Arc::default(),
            },
        )
        .with_speech(speaker(), said.clone());
    let outs = replay(outs);
    let said = said.0.lock().unwrap().clone();
    (outs, said)
}

#[test]
fn with_both_safety_channels_failed_alive_is_false_and_one_line_says_so() {
    if std::env::var_os("EGONAV_FALLBACK_CHILD").is_some() {
        let (outs, said) = both_fail();
        assert!(!outs.alive());
        let s = outs.summary();
        assert_eq!(s.failed.len(), 2, "{:?}", s.failed);
        assert_eq!(s.handovers.len(), 2, "{:?}", s.handovers);
        assert!(
            s.handovers[1].starts_with("no safety output left at"),
            "{:?}",
            s.handovers
        );
        let count = |p: &str| said.iter().filter(|(_, q)| *q == p).count();
        assert_eq!(count("haptics failed, using sound"), 1, "{said:?}");
        assert_eq!(count("haptics and sound failed"), 1, "{said:?}");
        return;
    }
    // In a child process, to read its log (stderr) whole.
    let run = Command::new(std::env::current_exe().unwrap())
        .args([
            "with_both_safety_channels_failed_alive_is_false_and_one_line_says_so",
            "--exact",
            "--nocapture",
        ])
        .env("EGONAV_FALLBACK_CHILD", "1")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    let lines: Vec<&str> = err
        .lines()
        .filter(|l| l.contains("no safety output left"))
        .collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(
        lines[0].starts_with("egonav: no safety output left at "),
        "{err}"
    );
    assert_eq!(err.matches("egonav: output hand-over:").count(), 1, "{err}");
}

#[test]
fn alive_until_the_last_safety_channel_fails() {
    // No safety channel at all (a log, a picture): nothing to lose.
    let outs = Outputs::new().with_events(JsonLines::new(Vec::new()));
    assert!(outs.alive());
    // Haptics alone, failing: not alive after.
    let outs = replay(
        Outputs::new()
            .with_events(JsonLines::new(io::sink()))
            .with_haptic(haptics(), Motors::failing_after(10)),
    );
    assert!(!outs.alive());
    assert!(
        outs.summary().handovers[0].contains("(haptics failed)"),
        "{:?}",
        outs.summary().handovers
    );
    // Both primary, haptics failing: audio goes on, alive.
    let dir = tempfile::tempdir().unwrap();
    let outs = replay(
        Outputs::new()
            .with_events(JsonLines::new(io::sink()))
            .with_haptic(haptics(), Motors::failing_after(10))
            .with_audio(
                AudioRenderer::new(RATE, 0.7),
                WavWriter::create(&dir.path().join("a.wav"), RATE).unwrap(),
            ),
    );
    assert!(outs.alive());
}

// ---- the build: the channel the wearer turned off is on standby ----

fn fake_chip(root: &Path) {
    let chip = root.join("pwmchip0");
    for c in [0, 1] {
        let d = chip.join(format!("pwm{c}"));
        fs::create_dir_all(&d).unwrap();
        for f in ["period", "duty_cycle", "enable"] {
            fs::write(d.join(f), "").unwrap();
        }
    }
    fs::write(chip.join("export"), "").unwrap();
}

fn board(dir: &Path, user: &str) -> Config {
    fake_chip(dir);
    let text = fs::read_to_string("firmware-config/default.toml")
        .unwrap()
        .replace(
            "# [output.haptic.pwm]\n# root = \"/sys/class/pwm\"\n# chip = 0\n# channels = [0, 1]",
            &format!(
                "[output.haptic.pwm]\nroot = \"{}\"\nchip = 0\nchannels = [0, 1]",
                dir.display()
            ),
        )
        .replace(
            "[user]\nhaptic = true\naudio = true\n",
            &format!("[output.audio]\nsample_rate = 16000\nplayer = [\"sh\", \"-c\", \"cat > /dev/null\"]\n\n[user]\n{user}\n"),
        );
    Config::parse(&text, Path::new("board.toml")).unwrap()
}

#[test]
fn the_build_keeps_the_channel_the_wearer_turned_off_on_standby() {
    use egonav::output::build;
    for (user, standby) in [
        ("haptic = true\naudio = false", Some("audio player sh")),
        ("haptic = false\naudio = true", Some("haptics ")),
        ("haptic = true\naudio = true", None),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let cfg = board(dir.path(), user);
        assert!(cfg.output.haptic.as_ref().unwrap().pwm.is_some(), "{user}");
        let outs = build::build(
            &cfg.output,
            &cfg.user,
            &cfg.control,
            true,
            JsonLines::new(Cursor::new(Vec::new())),
            "mem",
            None,
        )
        .unwrap();
        let s = &outs.summary().standby;
        match standby {
            Some(name) => {
                assert_eq!(s.len(), 1, "{user}: {s:?}");
                assert!(s[0].starts_with(name), "{user}: {s:?}");
                // The watchdog can stop motors that may take over.
                assert!(build::watchdog_motors(&cfg.output, &cfg.user, true).is_some());
            }
            None => assert!(s.is_empty(), "{user}: {s:?}"),
        }
        assert!(outs.alive());
    }
}
