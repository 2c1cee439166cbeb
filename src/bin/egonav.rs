//! `egonav`: the runtime. Replays recordings, runs on live frames, inspects files.
//! Summaries go to stderr; cue events (JSON lines) to stdout or `--cues-out`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use clap::{Parser, Subcommand};

use egonav::config::Config;
use egonav::model::ModelFile;
use egonav::output::{self, CueSink, Tee};
use egonav::predict::select::select;
use egonav::runtime::faults::Faults;
use egonav::runtime::{self, Mode, MonotonicClock, Source, goals::GoalArgs};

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
        #[command(flatten)]
        extras: Extras,
    },
    /// Run on live frames: `-` (stdin), a Unix socket path, or a serial device path.
    Run {
        #[arg(long)]
        input: String,
        #[arg(long, default_value = "firmware-config/default.toml")]
        config: PathBuf,
        #[arg(long)]
        cues_out: Option<PathBuf>,
        #[command(flatten)]
        goal: GoalArgs,
    },
    /// Send one control action to a running egonav (`pause`, `resume`,
    /// `mute`, `unmute`, `repeat`, `intensity up`, `intensity down`,
    /// `verbosity [LEVEL]`, `heading`, `toggle-pause`, `toggle-mute`) and
    /// print its reply. Exit 0 on `ok`, 2 on an error reply, 1 without a socket.
    Ctl {
        #[arg(required = true, num_args = 1..=3)]
        action: Vec<String>,
        #[arg(long, default_value = egonav::output::control::DEFAULT_SOCKET)]
        socket: PathBuf,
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
    // Under systemd: log levels as journal prefixes (src/log.rs).
    egonav::log::init_from_env();
    match Cli::parse().cmd {
        Cmd::Replay {
            recording,
            config,
            realtime,
            cues_out,
            extras,
        } => {
            let mode = Mode::replay(realtime);
            let name = recording.display().to_string();
            let source = Source::File(recording);
            go(&config, &source, &name, mode, cues_out.as_deref(), &extras)
        }
        Cmd::Run {
            input,
            config,
            cues_out,
            goal,
        } => match Source::parse(&input) {
            Ok(source) => go(
                &config,
                &source,
                &input,
                Mode::Live,
                cues_out.as_deref(),
                &Extras {
                    goal,
                    ..Extras::default()
                },
            ),
            Err(e) => fail(2, &e),
        },
        Cmd::Inspect { recording, config } => inspect(&recording, &config),
        Cmd::Ctl { action, socket } => ctl(&action.join(" "), &socket),
        Cmd::Quantize { input, output } => match ModelFile::quantize_file(&input, &output) {
            Ok(line) => {
                eprintln!("{line}");
                ExitCode::SUCCESS
            }
            Err(e) => fail(2, &e),
        },
    }
}

fn fail(code: u8, line: &str) -> ExitCode {
    egonav::log::error!("{line}");
    ExitCode::from(code)
}

/// Replay-only outputs and checks, and the goal (live too).
#[derive(clap::Args, Default)]
struct Extras {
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
    /// Write the robot base's velocity commands and waypoints (JSON lines,
    /// docs/robot.md) to this file, or `stdout`.
    #[arg(long)]
    robot_out: Option<PathBuf>,
    #[command(flatten)]
    goal: GoalArgs,
    /// Apply control actions at their times: `T_SECONDS ACTION` lines, T
    /// on the recording's clock from its first frame (e.g. `12.5 mute`).
    #[arg(long)]
    controls: Option<PathBuf>,
}

/// `egonav ctl`.
fn ctl(action: &str, socket: &Path) -> ExitCode {
    use egonav::runtime::controls::{CtlError, request};
    match request(socket, action) {
        Ok(reply) => {
            println!("{reply}");
            ExitCode::from(if reply.starts_with("ok") { 0 } else { 2 })
        }
        Err(CtlError::NoSocket(line)) => fail(1, &line),
        Err(CtlError::Io(line)) => fail(2, &line),
    }
}

fn go(
    config: &Path,
    source: &Source,
    name: &str,
    mode: Mode,
    cues_out: Option<&Path>,
    extras: &Extras,
) -> ExitCode {
    let faults = match extras.faults.as_deref().map(Faults::parse).transpose() {
        Ok(f) => f,
        Err(e) => return fail(2, &e),
    };
    let cfg = match Config::load(config) {
        Ok(c) => c,
        Err(e) => return fail(2, &e.to_string()),
    };
    // No output may destroy an input or another output (devices may be shared).
    let model = cfg.model_path(config);
    let mut inputs = vec![("the config", config)];
    if let Source::File(p) = source {
        inputs.push(("the recording", p.as_path()));
    }
    if let Some(m) = model.as_deref() {
        inputs.push(("the model", m));
    }
    if let Some(g) = extras.goal.goals.as_deref() {
        inputs.push(("the goals file", g));
    }
    if let Some(c) = extras.controls.as_deref() {
        inputs.push(("the controls file", c));
    }
    let outputs: Vec<(&str, &Path)> = [
        ("--cues-out", cues_out),
        ("--audio-out", extras.audio_out.as_deref()),
        ("--plot", extras.plot.as_deref()),
        ("--score-json", extras.score_json.as_deref()),
        (
            "--robot-out",
            extras
                .robot_out
                .as_deref()
                .filter(|p| *p != Path::new("stdout")),
        ),
    ]
    .into_iter()
    .filter_map(|(k, p)| p.map(|p| (k, p)))
    .collect();
    if let Err(e) = egonav::file::check_outputs(&inputs, &outputs) {
        return fail(2, &e);
    }
    // The plot is written at the end: a folder that is not there is said now.
    let missing = extras
        .plot
        .as_deref()
        .and_then(egonav::file::missing_folder);
    if let Some(e) = missing {
        return fail(2, &e);
    }
    let live = mode == Mode::Live;
    let robot_out = extras.robot_out.as_deref();
    if cues_out.is_none() && output::build::robot_on_stdout(&cfg.output, live, robot_out) {
        return fail(
            2,
            "the robot output is on stdout, where the cue log goes too: give --cues-out",
        );
    }
    let mut notes = Vec::new();
    let runtime::source::Opened {
        reader,
        reopen,
        t0_us,
    } = match source.open_run(live, &cfg, name, faults.as_ref(), &mut notes) {
        Ok(o) => o,
        Err((code, e)) => return fail(code, &e),
    };
    let (mut forecaster, note) = select(&cfg.predictor(config));
    notes.push(note);
    if let Some(f) = &faults {
        forecaster.predictor = f.wrap_predictor(forecaster.predictor, t0_us);
    }
    // Paced runs flush the log per event (a pipe would hold them to the end).
    let (log, log_name) = match output::build::event_log(cues_out, mode != Mode::Replay) {
        Ok(l) => l,
        Err(e) => return fail(2, &e),
    };
    let events: Box<dyn CueSink + Send> = match &faults {
        Some(f) => Box::new(f.wrap_log(log, t0_us)),
        None => Box::new(log),
    };
    let (out, user, wav) = (&cfg.output, &cfg.user, extras.audio_out.as_deref());
    let plot = extras.plot.as_ref().map(|_| output::build::plot_recorder());
    let robot = match output::build::robot(out, user, live, robot_out) {
        Ok(r) => r,
        Err(e) => return fail(2, &e),
    };
    let ctl = &cfg.control;
    let outs = match output::build::build(out, user, ctl, live, events, &log_name, wav) {
        Ok(o) => Tee(Tee(o, plot), robot),
        Err(e) => return fail(2, &e),
    };
    let motors = output::build::watchdog_motors(out, user, live);
    let on_stall = Some(runtime::watchdog::motors_off(motors));
    let goals = match extras.goal.open() {
        Ok(g) => g,
        Err(e) => return fail(2, &e),
    };
    // Under systemd (`Type=notify`): READY and the watchdog's pings.
    let notify = match live.then(runtime::notify::Notifier::from_env) {
        Some(Ok(n)) => n,
        Some(Err(e)) => {
            egonav::log::warning!("systemd notify: {e}; running without it");
            None
        }
        None => None,
    };
    // Live: the control socket (a run goes on without it, said once);
    // a replay: the timed actions of `--controls`.
    let mut _socket = None;
    let controls = if let Some(path) = extras.controls.as_deref() {
        match runtime::controls::read_timed(path) {
            Ok(list) => Some(runtime::controls::Controls::timed(list)),
            Err(e) => return fail(2, &e),
        }
    } else if live && (ctl.socket().is_some() || !ctl.gpio.is_empty()) {
        let (tx, rx) = crossbeam_channel::bounded(runtime::controls::QUEUE);
        runtime::gpio::start(ctl, &tx);
        if let Some(path) = ctl.socket() {
            match runtime::controls::listen(path, tx) {
                Ok(s) => _socket = Some(s),
                Err(e) => egonav::log::warning!("control: {e}; running without the control socket"),
            }
        }
        Some(runtime::controls::Controls::live(rx))
    } else {
        None
    };
    let hooks = runtime::Hooks {
        reopen,
        on_stall,
        goals,
        notify,
        controls,
    };
    let (mut report, outs) = runtime::run_with(
        reader,
        hooks,
        source.describe(),
        &cfg,
        forecaster,
        outs,
        Arc::new(MonotonicClock::default()),
        mode,
    );
    report.notes.extend(notes);
    eprint!("{report}");
    let Tee(Tee(outs, plot), robot) = outs;
    eprint!("{}", outs.into_summary());
    if let Some(r) = &robot {
        eprint!("{}", r.summary());
    }
    if let Some(p) = &extras.audio_out {
        eprintln!("audio: {}", p.display());
    }
    if let Err(e) = report.write_score(extras.score, extras.score_json.as_deref(), name) {
        return fail(1, &e);
    }
    if let (Some(path), Some(plot)) = (&extras.plot, plot) {
        match plot.write(path, name) {
            Ok(line) => eprintln!("{line}"),
            Err(e) => return fail(1, &e),
        }
    }
    match report.exit_code(name) {
        (0, _) => ExitCode::SUCCESS,
        (code, Some(line)) => fail(code, &line),
        (code, None) => ExitCode::from(code),
    }
}

fn inspect(recording: &Path, config: &Path) -> ExitCode {
    let cfg = match Config::load(config) {
        Ok(c) => c,
        Err(e) => return fail(2, &e.to_string()),
    };
    let found = match egonav::frame::inspect::inspect_file(recording, &cfg.camera, &cfg.input) {
        Ok(f) => f,
        Err(e) => return fail(2, &e),
    };
    print!("recording: {}\n{found}", recording.display());
    if found.damage.is_some() {
        return ExitCode::from(3);
    }
    ExitCode::SUCCESS
}
