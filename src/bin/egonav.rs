//! `egonav`: the runtime. Replays recordings, runs on live frames, inspects files.
//! Summaries go to stderr; cue events (JSON lines) to stdout or `--cues-out`.

use std::fs::File;
use std::io::{self, BufWriter, LineWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use clap::{Parser, Subcommand};

use egonav::config::{AudioConfig, Config};
use egonav::frame::Frame;
use egonav::frame::codec::RecordingReader;
use egonav::frame::validate::Validator;
use egonav::model::ModelFile;
use egonav::plot::PlotRecorder;
use egonav::predict::Predictor;
use egonav::predict::cv::ConstantVelocity;
use egonav::predict::engine::{Engine, Precision, kernels};
use egonav::predict::fallback::Fallback;
use egonav::render::MotorOut;
use egonav::render::speech::Limits;
use egonav::render::{AudioRenderer, HapticRenderer, Speaker};
use egonav::runtime::faults::Faults;
use egonav::runtime::{self, Clock, Mode, MonotonicClock, Source};
#[cfg(feature = "alsa")]
use egonav::sink::alsa::AlsaSink;
use egonav::sink::log::SpeechLog;
use egonav::sink::outputs::Channel;
use egonav::sink::player::PipePlayer;
use egonav::sink::pwm::SysfsPwm;
use egonav::sink::speech::SpeechCommand;
use egonav::sink::wav::WavWriter;
use egonav::sink::{CueSink, JsonLines, Outputs, find_program};

#[derive(Parser)]
#[command(
    name = "egonav",
    version,
    about = "Egocentric trajectory forecasting and guidance cues for a wearable board"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Replay a recording through the whole pipeline (recorded clock).
    Replay {
        recording: PathBuf,
        #[arg(long, default_value = "firmware-config/default.toml")]
        config: PathBuf,
        /// Pace frames at their recorded rate instead of as fast as possible.
        #[arg(long)]
        realtime: bool,
        /// Write cue events (JSON lines) here instead of stdout.
        #[arg(long)]
        cues_out: Option<PathBuf>,
        /// Render the audio beacon and earcons of the whole walk to this WAV file.
        #[arg(long)]
        audio_out: Option<PathBuf>,
        /// Draw the walk top-down with predicted paths, cue states and latency (SVG).
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Inject faults, e.g. `stall@5+2,nan@9+1:position,reset@12,overrun@15+1:80`
        /// (kinds and arguments: docs/faults.md).
        #[arg(long)]
        faults: Option<String>,
        /// Score every prediction against the recorded future: ADE, FDE and
        /// final heading error of the path used, the model alone and constant velocity.
        #[arg(long)]
        score: bool,
        /// The same scores as JSON, for scripts.
        #[arg(long)]
        score_json: Option<PathBuf>,
    },
    /// Run on live frames: `-` (stdin), a Unix socket path, or a serial device path.
    Run {
        #[arg(long)]
        input: String,
        #[arg(long, default_value = "firmware-config/default.toml")]
        config: PathBuf,
        #[arg(long)]
        cues_out: Option<PathBuf>,
    },
    /// Quantise a model file's weight matrices to int8 (the file a board ships).
    Quantize { input: PathBuf, output: PathBuf },
    /// Print a recording's header, frame count, duration, rate and validation problems.
    Inspect {
        recording: PathBuf,
        #[arg(long, default_value = "firmware-config/default.toml")]
        config: PathBuf,
    },
}

/// Exit codes: 2 unusable input or config, 3 recording damaged part-way, 1 output failed.
fn main() -> ExitCode {
    match Cli::parse().cmd {
        Cmd::Replay {
            recording,
            config,
            realtime,
            cues_out,
            audio_out,
            plot,
            faults,
            score,
            score_json,
        } => {
            let faults = match faults.as_deref().map(Faults::parse).transpose() {
                Ok(f) => f,
                Err(e) => return fail(2, &e),
            };
            let mode = if realtime {
                Mode::RealtimeReplay
            } else {
                Mode::Replay
            };
            let source = Source::File(recording.clone());
            let extras = Extras {
                audio_out: audio_out.as_deref(),
                plot: plot.as_deref(),
                faults: faults.as_ref(),
                score,
                score_json: score_json.as_deref(),
            };
            go(
                &config,
                &source,
                &recording.display().to_string(),
                mode,
                cues_out.as_deref(),
                extras,
            )
        }
        Cmd::Run {
            input,
            config,
            cues_out,
        } => match Source::parse(&input) {
            Ok(source) => go(
                &config,
                &source,
                &input,
                Mode::Live,
                cues_out.as_deref(),
                Extras::default(),
            ),
            Err(e) => fail(2, &e),
        },
        Cmd::Inspect { recording, config } => inspect(&recording, &config),
        Cmd::Quantize { input, output } => quantize(&input, &output),
    }
}

fn fail(code: u8, line: &str) -> ExitCode {
    eprintln!("egonav: {line}");
    ExitCode::from(code)
}

/// Replay-only outputs.
#[derive(Default)]
struct Extras<'a> {
    audio_out: Option<&'a Path>,
    plot: Option<&'a Path>,
    faults: Option<&'a Faults>,
    score: bool,
    score_json: Option<&'a Path>,
}

/// The wearer's outputs the config and flags ask for: audio to a WAV file
/// (replay), haptics on sysfs PWM and speech through its command (live only,
/// so a replay on a desk drives no hardware), a plot recorder.
fn outputs(
    cfg: &Config,
    mode: Mode,
    events: impl CueSink + Send + 'static,
    log_name: &str,
    extras: &Extras,
) -> Result<Outputs, String> {
    let u = &cfg.user;
    let mut out = Outputs::new()
        .with_events(events)
        .named(Channel::Log, format!("cue log {log_name}"))
        .paused(u.paused);
    if let Some(p) = extras.audio_out {
        let (rate, volume) = cfg
            .output
            .audio
            .as_ref()
            .map_or((16_000, 0.7), |a| (a.sample_rate, a.volume));
        let wav = WavWriter::create(p, rate)
            .map_err(|e| format!("{}: cannot create: {e}", p.display()))?;
        out = out
            .with_audio(AudioRenderer::new(rate, volume * u.intensity), wav)
            .named(Channel::Audio, format!("audio {}", p.display()));
    }
    if mode == Mode::Live {
        if let Some(a) = cfg.output.audio.as_ref().filter(|_| u.audio) {
            out = live_audio(out, a, a.volume * u.intensity)?;
        }
        if let Some(h) = cfg.output.haptic.as_ref().filter(|_| u.haptic)
            && let Some(pwm) = &h.pwm
        {
            let dev = SysfsPwm::open(pwm).map_err(|e| format!("haptics: {e}"))?;
            let mut r = HapticRenderer::new(h);
            r.set_intensity(h.intensity * u.intensity);
            out = out
                .with_haptic(r, dev)
                .named(Channel::Haptic, format!("haptics {}", pwm.root.display()));
        }
        if let Some(sp) = cfg.output.speech.as_ref().filter(|_| u.speech) {
            let limits = Limits {
                min_gap_us: (sp.min_gap_s as f64 * 1e6) as u64,
                same_gap_us: (sp.same_gap_s as f64 * 1e6) as u64,
            };
            let speaker = Speaker::new(u.verbosity, limits);
            out = match &sp.command {
                Some(cmd) if !find_program(cmd) => {
                    eprintln!("egonav: speech: `{cmd}` not found; running without speech");
                    out.off(format!("speech (`{cmd}` not found)"))
                }
                Some(cmd) => {
                    let tts = SpeechCommand::spawn(cmd, &sp.args)
                        .map_err(|e| format!("speech: {cmd}: {e}"))?;
                    out.with_speech(speaker, tts)
                        .named(Channel::Speech, format!("speech {cmd}"))
                }
                // No program: the phrases are logged on stderr.
                None => out.with_speech(speaker, SpeechLog::new(io::stderr())),
            };
        }
    }
    if mode != Mode::Live
        && let Some(sp) = cfg.output.speech.as_ref().filter(|_| u.speech)
    {
        // A replay says nothing aloud; the summary lists what would have been said.
        let limits = Limits {
            min_gap_us: (sp.min_gap_s as f64 * 1e6) as u64,
            same_gap_us: (sp.same_gap_s as f64 * 1e6) as u64,
        };
        out = out.with_speech(
            Speaker::new(u.verbosity, limits),
            SpeechLog::new(io::sink()),
        );
    }
    if extras.plot.is_some() {
        // Two hours of walk; beyond that the picture keeps the first two.
        out = out.with_plot(PlotRecorder::with_capacity_s(7200));
    }
    Ok(out)
}

/// Live sound: the ALSA device when the build has the `alsa` feature and the
/// config names one (a device that cannot be opened is one line, and the run
/// goes on without sound), else the player program, else none.
fn live_audio(out: Outputs, a: &AudioConfig, volume: f32) -> Result<Outputs, String> {
    let renderer = AudioRenderer::new(a.sample_rate, volume);
    #[cfg(feature = "alsa")]
    if let Some(d) = &a.device {
        return Ok(match AlsaSink::open(d, a.sample_rate) {
            Ok(dev) => out.with_audio(renderer, dev),
            Err(e) => {
                eprintln!("egonav: audio: {e}; running without sound");
                out
            }
        });
    }
    #[cfg(not(feature = "alsa"))]
    if a.device.is_some() {
        eprintln!(
            "egonav: audio: `[output.audio] device` needs a build with the `alsa` feature; {}",
            if a.player.is_some() {
                "playing through `player`"
            } else {
                "running without sound"
            }
        );
    }
    match a.player.as_deref() {
        Some([prog, ..]) if !find_program(prog) => {
            eprintln!("egonav: audio: player `{prog}` not found; running without sound");
            Ok(out.off(format!("audio (player `{prog}` not found)")))
        }
        Some(argv) => {
            let dev = PipePlayer::spawn(argv).map_err(|e| format!("audio: {e}"))?;
            Ok(out
                .with_audio(renderer, dev)
                .named(Channel::Audio, format!("audio player {}", argv.join(" "))))
        }
        None => Ok(out),
    }
}

fn go(
    config: &Path,
    source: &Source,
    name: &str,
    mode: Mode,
    cues_out: Option<&Path>,
    extras: Extras,
) -> ExitCode {
    let cfg = match Config::load(config) {
        Ok(c) => c,
        Err(e) => return fail(2, &e.to_string()),
    };
    // The plot is written at the end: a folder that is not there is said now.
    if let Some(p) = extras.plot {
        let dir = p
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        if !dir.is_dir() {
            return fail(2, &format!("{}: no folder {}", p.display(), dir.display()));
        }
    }
    let mut notes = Vec::new();
    let mut t0_us = 0;
    // A live socket or serial device is waited for, and opened again
    // whenever it closes; a file or stdin is read once.
    let mut reopen: Option<runtime::Reopen<Box<dyn Read + Send>>> = match source {
        Source::Socket(_) | Source::Serial(_) if mode == Mode::Live => {
            let s = source.clone();
            Some(Box::new(move || s.open()))
        }
        _ => None,
    };
    let reader = if reopen.is_some() {
        let clock = MonotonicClock::default();
        match runtime::connect(reopen.as_mut(), &cfg.input, &clock, name, &mut notes) {
            Some(r) => r,
            None => return fail(2, &format!("{name}: no connection; gave up")),
        }
    } else {
        let input = match source.open() {
            Ok(r) => r,
            Err(e) => return fail(2, &format!("{name}: cannot open: {e}")),
        };
        let reader = match RecordingReader::open(input) {
            Ok(r) => r,
            Err(e) => return fail(2, &format!("{name}: {e}")),
        };
        match extras.faults {
            Some(f) => match f.apply_to_recording(reader) {
                Ok((r, t0, note)) => {
                    t0_us = t0;
                    notes.push(note);
                    r
                }
                Err(e) => return fail(3, &format!("{name}: {e}")),
            },
            None => reader,
        }
    };
    if reader.header().camera != cfg.camera {
        notes.push(format!("{name}: recording camera {:?} differs from the config's [camera]; validating against the config", reader.header().camera));
    }
    let (mut predictor, note) = choose_predictor(&cfg, config);
    notes.push(note);
    if let Some(f) = extras.faults {
        predictor = f.wrap_predictor(predictor, t0_us);
    }
    let sink: Box<dyn Write + Send> = match cues_out {
        Some(p) => match File::create(p) {
            Ok(f) if mode == Mode::Live => Box::new(LineWriter::new(f)),
            Ok(f) => Box::new(BufWriter::new(f)),
            Err(e) => return fail(2, &format!("{}: cannot create: {e}", p.display())),
        },
        None if mode == Mode::Live => Box::new(LineWriter::new(io::stdout())),
        None => Box::new(BufWriter::new(io::stdout())),
    };
    let log_name = cues_out.map_or("stdout".to_string(), |p| p.display().to_string());
    let log = JsonLines::new(sink);
    let outs = match extras.faults {
        Some(f) => outputs(&cfg, mode, f.wrap_log(log, t0_us), &log_name, &extras),
        None => outputs(&cfg, mode, log, &log_name, &extras),
    };
    let outs = match outs {
        Ok(o) => o,
        Err(e) => return fail(2, &e),
    };
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::default());
    // The watchdog's own handle on the motors: a stuck predict thread cannot
    // stop a direction it left on, this thread can.
    let mut motors = match &cfg.output.haptic {
        Some(h) if mode == Mode::Live && cfg.user.haptic => {
            h.pwm.as_ref().and_then(|p| SysfsPwm::open(p).ok())
        }
        _ => None,
    };
    let mut said = 0u32;
    let on_stall: runtime::OnStall = Box::new(move |stage, busy| {
        if let Some(m) = motors.as_mut() {
            let _ = m.set(0, &[0.0; 16]);
        }
        said += 1;
        if said <= 3 {
            eprintln!(
                "egonav: watchdog: the {stage} stage was busy {:.0} ms, past the frame budget; motors off, cues to FAIL{}",
                busy.as_secs_f64() * 1e3,
                if said == 3 {
                    " (further stalls are counted in the summary)"
                } else {
                    ""
                }
            );
        }
    });
    let hooks = runtime::Hooks {
        reopen,
        on_stall: Some(on_stall),
    };
    let (mut report, outs) = runtime::run_with(
        reader,
        hooks,
        source.describe(),
        &cfg,
        predictor,
        outs,
        clock,
        mode,
    );
    report.notes.extend(notes);
    eprint!("{report}");
    let (plot, summary) = outs.into_parts();
    eprint!("{summary}");
    if let Some(p) = extras.audio_out {
        eprintln!("audio: {}", p.display());
    }
    if extras.score || extras.score_json.is_some() {
        match &report.score {
            Some(s) if extras.score => eprint!("{s}"),
            Some(_) => {}
            None => eprintln!("score: no model in use, nothing to compare with constant velocity"),
        }
        if let (Some(path), Some(s)) = (extras.score_json, &report.score)
            && let Err(e) = egonav::file::write_atomic(path, score_json(name, s).as_bytes())
        {
            return fail(1, &format!("{}: cannot write: {e}", path.display()));
        }
    }
    if let (Some(path), Some(plot)) = (extras.plot, plot) {
        if let Err(e) = egonav::file::write_atomic(path, plot.svg(name).as_bytes()) {
            return fail(1, &format!("{}: cannot write: {e}", path.display()));
        }
        eprintln!(
            "plot: {} ({} predictions drawn)",
            path.display(),
            plot.predictions().len()
        );
    }
    if report.damage.is_some() {
        ExitCode::from(3)
    } else if report.ingest.gave_up {
        fail(
            2,
            &format!("{name}: the source was lost and did not come back"),
        )
    } else if report.sink_error.is_some() {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}

/// `replay --score-json`: one object, the three rows with their means.
fn score_json(name: &str, s: &egonav::predict::arbiter::Score) -> String {
    use egonav::predict::arbiter::{CV, MODEL, USED};
    let row = |r: usize| {
        let v = |sums: &[f64; 3]| {
            s.mean(sums, r)
                .map_or("null".to_string(), |m| format!("{m:.6}"))
        };
        format!(
            "{{\"ade_m\":{},\"fde_m\":{},\"final_heading_deg\":{}}}",
            v(&s.ade_m),
            v(&s.fde_m),
            v(&s.heading_deg)
        )
    };
    format!(
        "{{\"recording\":\"{}\",\"predictions\":{},\"used\":{},\"model\":{},\"constant_velocity\":{}}}\n",
        name.replace('\\', "\\\\").replace('"', "\\\""),
        s.n,
        row(USED),
        row(MODEL),
        row(CV)
    )
}

/// The model named in the config (constant velocity behind it), or constant
/// velocity alone with the reason.
fn choose_predictor(cfg: &Config, config_file: &Path) -> (Box<dyn Predictor + Send>, String) {
    let cv = |why: String| -> (Box<dyn Predictor + Send>, String) {
        (
            Box::new(ConstantVelocity),
            format!("{why}; predicting with constant velocity"),
        )
    };
    let Some(path) = cfg.model_path(config_file) else {
        return cv("no model in the config".into());
    };
    if !path.exists() {
        return cv(format!("model {} not found", path.display()));
    }
    let model = match ModelFile::load(&path) {
        Ok(m) => m,
        Err(e) => return cv(format!("model {e}")),
    };
    if model.spec.t_obs as usize != cfg.window.t_obs
        || model.spec.t_pred as usize != cfg.window.t_pred
    {
        return cv(format!(
            "model {}: made for t_obs {} / t_pred {}, the config's window is {} / {}",
            path.display(),
            model.spec.t_obs,
            model.spec.t_pred,
            cfg.window.t_obs,
            cfg.window.t_pred
        ));
    }
    let precision = Precision::of(&model);
    match Engine::new(&model, precision, kernels::detect()) {
        Ok(mut e) => {
            // Two cores in the profile: the worker shares each prediction
            // from the first (ingest) core; the predict thread has the last.
            if let [first, _] = cfg.board.cores[..]
                && let Err(err) = e.split_onto(Some(first))
            {
                eprintln!("egonav: engine worker on core {first}: {err}; predicting on one core");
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
            let budget = Duration::from_secs_f32(cfg.board.frame_budget_ms / 1000.0);
            (
                Box::new(Fallback::new(Box::new(e), budget).with_arbiter(&cfg.arbiter)),
                note,
            )
        }
        Err(e) => cv(format!("model {}: {e}", path.display())),
    }
}

fn quantize(input: &Path, output: &Path) -> ExitCode {
    if input == output || egonav::file::same_file(input, output) {
        return fail(
            2,
            &format!(
                "{}: the output must not be the input (it is written whole, then renamed)",
                output.display()
            ),
        );
    }
    let m = match ModelFile::load(input) {
        Ok(m) => m,
        Err(e) => return fail(2, &e.to_string()),
    };
    let q = m.quantized();
    if let Err(e) = q.save(output) {
        return fail(2, &e.to_string());
    }
    eprintln!(
        "{} ({:.2} MB of weights) -> {} ({:.2} MB, int8 per output channel)",
        input.display(),
        m.weight_bytes() as f64 / 1e6,
        output.display(),
        q.weight_bytes() as f64 / 1e6
    );
    ExitCode::SUCCESS
}

fn inspect(recording: &Path, config: &Path) -> ExitCode {
    let cfg = match Config::load(config) {
        Ok(c) => c,
        Err(e) => return fail(2, &e.to_string()),
    };
    let file: Box<dyn Read> = match File::open(recording) {
        Ok(f) => Box::new(io::BufReader::new(f)),
        Err(e) => return fail(2, &format!("{}: cannot open: {e}", recording.display())),
    };
    let mut reader = match RecordingReader::open(file) {
        Ok(r) => r,
        Err(e) => return fail(2, &format!("{}: {e}", recording.display())),
    };
    let h = reader.header().clone();
    let mut validator = Validator::new(&cfg.camera, &cfg.input).with_code_dim(h.code_dim as usize);
    let mut frame = Frame::empty();
    let (mut n, mut first, mut last, mut rejected, mut degraded) = (0u64, None, 0u64, 0u64, 0u64);
    let mut problems = Vec::new();
    let mut damage = None;
    loop {
        match reader.next_frame(&mut frame) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => {
                damage = Some(e);
                break;
            }
        }
        first.get_or_insert(frame.t_us);
        last = frame.t_us;
        match validator.check(n, &mut frame) {
            Ok(q) if !q.is_good() => {
                degraded += 1;
                if problems.len() < 10 {
                    problems.push(format!("frame {n}: degraded ({})", q));
                }
            }
            Ok(_) => {}
            Err(e) => {
                rejected += 1;
                if problems.len() < 10 {
                    problems.push(e.to_string());
                }
            }
        }
        n += 1;
    }
    let dur = first.map_or(0.0, |f| (last - f) as f64 / 1e6);
    let mut out = io::stdout().lock();
    let _ = writeln!(out, "recording: {}", recording.display());
    let _ = writeln!(out, "format version: {}", h.version);
    let _ = writeln!(out, "source: {}", h.source);
    let c = h.camera;
    let _ = writeln!(
        out,
        "camera: {}x{} fx {} fy {} cx {} cy {}",
        c.width, c.height, c.fx, c.fy, c.cx, c.cy
    );
    let _ = writeln!(
        out,
        "features: {} keypoints, up to {} people, scene code dim {}",
        h.keypoints, h.max_people, h.code_dim
    );
    let rate = if dur > 0.0 {
        (n.saturating_sub(1)) as f64 / dur
    } else {
        0.0
    };
    let _ = writeln!(out, "frames: {n}, duration {dur:.3} s, rate {rate:.2} Hz");
    let _ = writeln!(out, "validation: {rejected} rejected, {degraded} degraded");
    for p in &problems {
        let _ = writeln!(out, "  {p}");
    }
    if let Some(e) = damage {
        let _ = writeln!(out, "damaged: {e}");
        return ExitCode::from(3);
    }
    ExitCode::SUCCESS
}
