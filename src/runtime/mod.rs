//! The real-time loop: an ingest thread (decode, validate) and a predict+cue
//! thread, joined by a bounded channel. Owns the board's flow (source →
//! validate → window → predict → guide → output) with a passed-in clock,
//! its stats, faults, watchdog and the goal input; must not import the
//! tooling (data, sim, train), and no stage imports it.
//!
//! Overload policy: on live input and paced replay the newest frame wins: when
//! the queue is full the oldest queued frame is dropped and counted. A fast
//! replay instead blocks the reader (no frame is ever dropped), which keeps its
//! output identical run after run. Paced runs also judge each frame's age from
//! its capture (`CaptureClock`): a backlog older than `[input] max_gap_ms`,
//! left after the process was stopped, is drained unused behind a FAIL.

pub mod clock;
pub mod controls;
pub mod faults;
pub mod goals;
pub mod gpio;
pub mod notify;
pub mod pipeline;
pub mod source;
pub mod stats;
pub mod watchdog;

use std::fmt::{self, Write as _};
use std::io::{self, Read};
use std::path::Path;
use std::sync::{Arc, Barrier};
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError, Select, Sender, TrySendError};

use crate::config::Config;
use crate::cpu::pin_to;
use crate::frame::codec::{CodecError, CodecErrorKind, RecordingReader};
use crate::frame::validate::{FrameError, Quality, Validator};
use crate::frame::{Frame, Micros};
use crate::guide::Guide;
use crate::output::CueSink;
use crate::predict::Forecaster;
use crate::window::Window;

pub use clock::{CaptureClock, Clock, MonotonicClock, VirtualClock};
pub use pipeline::{Deadline, Pipeline};
pub use source::Source;
pub use stats::{Histogram, IngestStats, PredictStats};
pub use watchdog::{Heartbeat, OnStall, Stage, Watchdog};

/// How a run treats time and overload.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Recorded clock, as fast as possible, lossless.
    Replay,
    /// Recorded clock paced against the run's clock; newest frame wins.
    RealtimeReplay,
    /// Live stream: damaged frames are skipped (resync), FAIL on silence; newest frame wins.
    Live,
}

impl Mode {
    /// A replay, paced at the recorded rate or as fast as possible.
    pub fn replay(realtime: bool) -> Mode {
        if realtime {
            Mode::RealtimeReplay
        } else {
            Mode::Replay
        }
    }
}

/// Frames the channel holds between the two threads.
pub const QUEUE: usize = 4;
/// How often the predict thread wakes without frames in live mode (for FAIL timing).
const IDLE_POLL: Duration = Duration::from_millis(50);
/// Rejected-frame messages kept for the report.
const KEEP_ERRORS: usize = 5;

pub type ErrorLine = heapless::String<192>;

// Frames travel by value: boxing them would allocate per frame.
#[allow(clippy::large_enum_variant)]
enum Msg {
    Frame {
        frame: Frame,
        quality: Quality,
        arrival: Instant,
        /// When it was captured, on the run's clock (see `CaptureClock`).
        captured: Micros,
    },
    /// A rejected frame; its time on the stream's timeline when the time itself was sound.
    Rejected {
        t_us: Option<Micros>,
    },
    /// Start-up only: exercises the channel's blocking paths (see `warm_up_receiver`).
    Warm,
    End,
}

/// crossbeam allocates a thread's wait context and the channel's waiter slot
/// on the first blocking send or receive. Both threads register a wait here,
/// at start-up, so that a wait in the middle of a run allocates nothing. A
/// select with a zero timeout registers and returns at once, whatever the
/// machine's load; a timed `recv_timeout` does not: it spins and yields
/// before it registers, and a loaded machine's yields outlast a short
/// timeout (seen: the first wait of a run then allocated, one run in ten
/// under load).
fn warm_up_receiver(rx: &Receiver<Msg>, ready: &Barrier) {
    let mut sel = Select::new();
    sel.recv(rx);
    // The channel is empty (the sender waits at `ready`): this times out.
    if let Ok(op) = sel.select_timeout(Duration::ZERO) {
        let _ = op.recv(rx);
    }
    drop(sel);
    ready.wait();
}

fn warm_up_sender(tx: &Sender<Msg>, ready: &Barrier) {
    ready.wait();
    for _ in 0..QUEUE {
        let _ = tx.try_send(Msg::Warm);
    }
    let mut sel = Select::new();
    sel.send(tx);
    // The channel is full (the receiver waits at the next barrier).
    if let Ok(op) = sel.select_timeout(Duration::ZERO) {
        let _ = op.send(tx, Msg::Warm);
    }
}

/// What a run did.
pub struct Report {
    pub source: String,
    pub mode: Mode,
    pub predictor: &'static str,
    pub notes: Vec<String>,
    /// The predictor's own account of the run (e.g. how often it fell back).
    pub predictor_summary: String,
    pub budget_ms: f32,
    pub ingest: IngestStats,
    pub predict: PredictStats,
    /// The first rejected frames' errors.
    pub rejected: heapless::Vec<ErrorLine, KEEP_ERRORS>,
    /// Where a recording stopped being readable.
    pub damage: Option<CodecError>,
    pub sink_error: Option<std::io::Error>,
    /// Threads that could not be pinned to their configured core.
    pub pin_failures: u32,
    /// Stalls the watchdog saw, ingest and predict (paced runs only).
    pub stalls: [u32; 2],
    /// The predictions scored against the recorded future (model runs).
    pub score: Option<crate::predict::arbiter::Score>,
}

impl Report {
    /// The run's exit code (0 ok; 3 a recording damaged part-way; 2 a live
    /// source that was lost for good; 1 an output failed), with the line to
    /// say when the summary has not said it already.
    pub fn exit_code(&self, name: &str) -> (u8, Option<String>) {
        if self.damage.is_some() {
            (3, None)
        } else if self.ingest.gave_up {
            let line = format!("{name}: the source was lost and did not come back");
            (2, Some(line))
        } else if self.sink_error.is_some() {
            (1, None)
        } else {
            (0, None)
        }
    }
}

impl Report {
    /// The online scores (`--score`: printed, `--score-json`: written);
    /// the error names the file that could not be written.
    pub fn write_score(&self, print: bool, json: Option<&Path>, name: &str) -> Result<(), String> {
        if !print && json.is_none() {
            return Ok(());
        }
        match &self.score {
            Some(s) if print => eprint!("{s}"),
            Some(_) => {}
            None => eprintln!("score: no model in use, nothing to compare with constant velocity"),
        }
        if let (Some(path), Some(s)) = (json, &self.score) {
            crate::file::write_atomic(path, s.json(name).as_bytes())
                .map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
        }
        Ok(())
    }
}

/// Opens the live source again after it closed or failed.
pub type Reopen<R> = Box<dyn FnMut() -> io::Result<R> + Send>;

/// Runs a whole stream through the pipeline; returns when the input ends.
pub fn run<R, S>(
    reader: RecordingReader<R>,
    source: String,
    cfg: &Config,
    predictor: impl Into<Forecaster>,
    sink: S,
    clock: Arc<dyn Clock>,
    mode: Mode,
) -> (Report, S)
where
    R: Read + Send + 'static,
    S: CueSink + Send + 'static,
{
    run_with(
        reader,
        Hooks::default(),
        source,
        cfg,
        predictor,
        sink,
        clock,
        mode,
    )
}

/// What a live caller adds to a run.
pub struct Hooks<R> {
    /// Opens the source again after it closed, failed or refused.
    pub reopen: Option<Reopen<R>>,
    /// Told at once when a stage stalls (see `watchdog`).
    pub on_stall: Option<OnStall>,
    /// The navigation app's goal changes (see `goals`).
    pub goals: Option<goals::Goals>,
    /// systemd's notification socket (live runs; see `notify`).
    pub notify: Option<notify::Notifier>,
    /// The wearer's controls (see `controls`).
    pub controls: Option<controls::Controls>,
}

impl<R> Default for Hooks<R> {
    fn default() -> Self {
        Hooks {
            reopen: None,
            on_stall: None,
            goals: None,
            notify: None,
            controls: None,
        }
    }
}

/// `run` with `hooks`. On live input with `reopen`: when the source closes,
/// fails or refuses, it is opened again with backoff (`[input] reconnect_*`)
/// while the guide, seeing no frames, raises FAIL; frames flowing again
/// resume guidance.
#[allow(clippy::too_many_arguments)]
pub fn run_with<R, S>(
    reader: RecordingReader<R>,
    hooks: Hooks<R>,
    source: String,
    cfg: &Config,
    predictor: impl Into<Forecaster>,
    sink: S,
    clock: Arc<dyn Clock>,
    mode: Mode,
) -> (Report, S)
where
    R: Read + Send + 'static,
    S: CueSink + Send + 'static,
{
    let Hooks {
        mut reopen,
        on_stall,
        goals,
        mut notify,
        mut controls,
    } = hooks;
    let Forecaster {
        predictor,
        scene,
        people,
    } = predictor.into();
    if mode != Mode::Live {
        reopen = None;
        notify = None;
    }
    if mode == Mode::Live
        && cfg.board.lock_memory
        && let Err(e) = crate::cpu::lock_memory()
    {
        crate::log::warning!(
            "[board] lock_memory: cannot lock the program's pages ({e}); they fault in on first use (raise LimitMEMLOCK)"
        );
    }
    let beat = Arc::new(Heartbeat::default());
    let watchdog = (mode != Mode::Replay).then(|| {
        let limit = Duration::from_secs_f32(cfg.board.frame_budget_ms / 1000.0);
        Watchdog::start(beat.clone(), limit, clock.clone(), on_stall, notify)
    });
    let (ingest_beat, predict_beat) = (beat.clone(), beat.clone());
    let input_cfg = cfg.input.clone();
    let budget = Duration::from_secs_f32(cfg.board.frame_budget_ms / 1000.0);
    let code_dim = reader.header().code_dim as usize;
    let window = Window::new(&cfg.window, code_dim).with_scene_encoders(scene);
    let mut guide = Guide::with_camera(&cfg.cues, &cfg.camera).with_max_fps(cfg.input.max_fps);
    if let Some(f) = people {
        // A learned forecast may add a STOP, never remove one.
        guide = guide.with_forecast(f, true);
    }
    let deadline = if mode == Mode::Replay {
        Deadline::Stage
    } else {
        Deadline::EndToEnd
    };
    // Paced runs judge the age of input on the run's clock; a fast replay on
    // the recorded one (so its cues do not depend on the machine's speed).
    let age_clock = (mode != Mode::Replay).then(|| clock.clone());
    let max_age_us = u64::from(cfg.input.max_gap_ms) * 1000;
    let mut pipeline = Pipeline::new(window, predictor, guide, sink, budget, deadline)
        .with_run_clock(age_clock, max_age_us);
    let predictor_name = pipeline.predictor_name();
    let mut validator = Validator::new(&cfg.camera, &cfg.input).with_code_dim(code_dim);
    let ingest_core = cfg.board.cores[0];
    let predict_core = *cfg.board.cores.last().unwrap_or(&ingest_core);

    let (tx, rx) = crossbeam_channel::bounded::<Msg>(QUEUE);
    let rx_drop = rx.clone();
    let ingest_clock = clock.clone();
    let source_name = source.clone();
    // First: the receiver blocks on the empty channel; second: the sender on the full one.
    let (empty_done, full_done) = (Arc::new(Barrier::new(2)), Arc::new(Barrier::new(2)));
    let (empty_a, full_a) = (empty_done.clone(), full_done.clone());

    let ingest = std::thread::Builder::new()
        .name("egonav-ingest".into())
        .spawn(move || {
            let pinned = pin_to(ingest_core);
            warm_up_sender(&tx, &empty_a);
            full_a.wait();
            let mut st = IngestStats::default();
            let mut rejected = heapless::Vec::<ErrorLine, KEEP_ERRORS>::new();
            let mut damage = None;
            let mut notes: Vec<String> = Vec::new();
            let mut frame = Frame::empty();
            let mut index = 0u64;
            let mut pace: Option<(Micros, Micros)> = None;
            let mut reader = reader;
            let mut connected = true;
            let mut capture = CaptureClock::default();
            // The reconnect give-up counts from the last frame read.
            let mut last_frame_at = ingest_clock.now();
            let mut resets = 0;
            loop {
                ingest_beat.idle(Stage::Ingest, ingest_clock.now());
                if !connected {
                    // Live source lost: connect again with backoff.
                    let Some(reopen) = reopen.as_mut() else { break };
                    st.disconnects += 1;
                    let down = ingest_clock.now();
                    connected = reconnect(
                        &mut reader,
                        reopen,
                        &input_cfg,
                        code_dim,
                        &*ingest_clock,
                        last_frame_at,
                        &source_name,
                        &mut notes,
                    );
                    st.disconnected_us += ingest_clock.now().saturating_sub(down);
                    capture.forget();
                    if !connected {
                        st.gave_up = true;
                        break;
                    }
                    continue;
                }
                let t0 = Instant::now();
                let read = reader.next_frame(&mut frame);
                ingest_beat.busy(Stage::Ingest, ingest_clock.now());
                match read {
                    Ok(true) => {}
                    Ok(false) if reopen.is_some() => {
                        crate::log::warning!("{source_name}: closed; reconnecting");
                        connected = false;
                        continue;
                    }
                    Ok(false) => break,
                    Err(e) => {
                        let fatal = mode != Mode::Live
                            || matches!(e.kind, CodecErrorKind::Io(_) | CodecErrorKind::Truncated);
                        if fatal && reopen.is_some() {
                            crate::log::warning!("{source_name}: {e}; reconnecting");
                            keep_note(&mut notes, format_args!("{source_name}: {e}"));
                            connected = false;
                            continue;
                        }
                        if fatal {
                            damage = Some(e);
                            break;
                        }
                        st.resyncs += 1;
                        continue;
                    }
                }
                st.frames_read += 1;
                last_frame_at = ingest_clock.now();
                let this = index;
                index += 1;
                let raw_t = frame.t_us;
                let checked = validator.check(this, &mut frame);
                let decode = t0.elapsed();
                ingest_beat.idle(Stage::Ingest, ingest_clock.now());
                // Paced replay: wait for the frame's time on the stream's
                // timeline (a frame whose time is wrong is not waited for).
                let on_time = match &checked {
                    Ok(_) => Some(frame.t_us),
                    Err(e) if !e.is_time() => Some(validator.on_timeline(raw_t)),
                    Err(_) => None,
                };
                if mode == Mode::RealtimeReplay
                    && let Some(t) = on_time
                {
                    let (rec0, run0) = *pace.get_or_insert((t, ingest_clock.now()));
                    ingest_clock.sleep_until(run0 + t.saturating_sub(rec0));
                }
                let arrival = Instant::now();
                if validator.resets() != resets {
                    resets = validator.resets();
                    capture.forget();
                }
                let msg = match checked {
                    Ok(quality) => {
                        st.accepted += 1;
                        if !quality.is_good() {
                            st.degraded += 1;
                            for (k, (flag, _)) in Quality::FLAGS.iter().enumerate() {
                                st.flagged[k] += quality.has(*flag) as u64;
                            }
                        }
                        st.decode.record(decode);
                        Msg::Frame {
                            frame: frame.clone(),
                            quality,
                            arrival,
                            captured: capture.captured(frame.t_us, ingest_clock.now()),
                        }
                    }
                    Err(e) => {
                        st.rejected += 1;
                        keep_error(&mut rejected, &e);
                        Msg::Rejected { t_us: on_time }
                    }
                };
                if !send(&tx, &rx_drop, msg, mode, &mut st) {
                    break;
                }
            }
            st.clock_resets = validator.resets();
            let _ = tx.send(Msg::End);
            (st, rejected, damage, pinned, notes)
        })
        .expect("spawning the ingest thread");

    let predict_clock = clock.clone();
    // A replay's clock steps this far, at least, for a frame whose time is unsound.
    let frame_us = (1e6 / cfg.input.max_fps) as Micros;
    let predict = std::thread::Builder::new()
        .name("egonav-predict".into())
        .spawn(move || {
            let pinned = pin_to(predict_core);
            warm_up_receiver(&rx, &empty_done);
            full_done.wait();
            // Both threads are up and warmed: a live run is ready.
            predict_beat.set_running();
            let goals = goals.as_ref();
            predict_loop(
                &mut pipeline,
                &rx,
                goals,
                controls.as_mut(),
                mode,
                &*predict_clock,
                &predict_beat,
                frame_us,
            );
            if let Some(n) = controls.as_ref().map(|c| c.left()).filter(|&n| n > 0) {
                eprintln!(
                    "egonav: controls: {n} action(s) timed after the recording's end, not applied"
                );
            }
            let summary = (
                pipeline.predictor_summary(),
                pipeline.scene_note(),
                pipeline.predictor_score(),
            );
            (pipeline.finish(), summary, pinned)
        })
        .expect("spawning the predict thread");

    let (ingest_stats, rejected, damage, pin_a, ingest_notes) =
        ingest.join().unwrap_or_else(|_| {
            (
                IngestStats::default(),
                heapless::Vec::new(),
                None,
                false,
                vec!["the ingest thread panicked".into()],
            )
        });
    let ((predict_stats, sink, sink_error), (predictor_summary, scene_note, score), pin_b) =
        match predict.join() {
            Ok(v) => v,
            Err(_) => panic!("the predict thread panicked"),
        };
    drop(watchdog);
    let stalls = [beat.stalls(Stage::Ingest), beat.stalls(Stage::Predict)];
    let report = Report {
        source,
        mode,
        predictor: predictor_name,
        notes: scene_note.into_iter().chain(ingest_notes).collect(),
        predictor_summary,
        budget_ms: cfg.board.frame_budget_ms,
        ingest: ingest_stats,
        predict: predict_stats,
        rejected,
        damage,
        sink_error,
        pin_failures: (!pin_a) as u32 + (!pin_b) as u32,
        stalls,
        score,
    };
    (report, sink)
}

#[allow(clippy::too_many_arguments)] // the loop's inputs, its clock and its heartbeat
fn predict_loop<S: CueSink>(
    p: &mut Pipeline<S>,
    rx: &Receiver<Msg>,
    goals: Option<&goals::Goals>,
    mut controls: Option<&mut controls::Controls>,
    mode: Mode,
    clock: &dyn Clock,
    beat: &Heartbeat,
    frame_us: Micros,
) {
    // Live, time moves with the local clock, not with arrivals: every
    // `IDLE_POLL` the frame clock, mapped onto the local clock at the newest
    // accepted frame, is run forward, whatever arrives (or not) meanwhile, so
    // FAIL comes on time even under a stream of rejected frames. A replay
    // has only the recorded clock: an accepted frame or a rejected one whose
    // time is sound moves it, and one whose time is not (frozen, zero,
    // absurd) moves it by the stream's frame interval, as a live clock
    // would have moved, so those too end in FAIL.
    let mut anchor: Option<(Micros, Micros)> = None;
    let mut step = Step {
        prev: None,
        us: frame_us,
        min: frame_us,
    };
    let poll = IDLE_POLL.as_micros() as Micros;
    let mut next_tick = clock.now() + poll;
    loop {
        let msg = if mode == Mode::Live {
            let wait = next_tick.saturating_sub(clock.now()).min(poll);
            match rx.recv_timeout(Duration::from_micros(wait)) {
                Ok(m) => Some(m),
                Err(RecvTimeoutError::Timeout) => None,
                Err(RecvTimeoutError::Disconnected) => return,
            }
        } else {
            match rx.recv() {
                Ok(m) => Some(m),
                Err(_) => return,
            }
        };
        beat.busy(Stage::Predict, clock.now());
        for goal in goals.into_iter().flat_map(|g| g.try_iter()) {
            p.set_goal(goal);
        }
        if beat.take_stall() {
            let now = anchor.map_or(p.last_time(), |(f, l)| f + clock.now().saturating_sub(l));
            p.on_stall(now);
        }
        if let Some(c) = controls.as_deref_mut() {
            let now = anchor.map_or(p.last_time(), |(f, l)| f + clock.now().saturating_sub(l));
            c.apply_live(p, now);
            let t = match &msg {
                Some(Msg::Frame { frame, .. }) => Some(frame.t_us),
                Some(Msg::Rejected { t_us }) => *t_us,
                _ => None,
            };
            if let Some(t) = t {
                c.apply_due(p, t);
            }
        }
        match msg {
            Some(Msg::Frame {
                frame,
                quality,
                arrival,
                captured,
            }) if mode != Mode::Replay => {
                // The frame clock maps onto the run's at capture, so time
                // runs on from when the newest frame was taken, not read.
                anchor = Some((frame.t_us, captured));
                if p.too_old(captured) {
                    // A backlog (the process was stopped, or starved): drained,
                    // not replayed; FAIL until fresh frames come.
                    p.on_stale(frame.t_us + clock.now().saturating_sub(captured));
                } else {
                    p.on_frame_captured(&frame, quality, arrival, captured);
                }
            }
            Some(Msg::Frame {
                frame,
                quality,
                arrival,
                ..
            }) => {
                step.sound(frame.t_us);
                p.on_frame(&frame, quality, arrival)
            }
            Some(Msg::Rejected { t_us: Some(t) }) if mode != Mode::Live => {
                step.sound(t);
                p.on_time(t)
            }
            Some(Msg::Rejected { t_us: None }) if mode != Mode::Live => {
                p.on_time(p.last_time().saturating_add(step.us))
            }
            Some(Msg::End) => return,
            _ => {}
        }
        // No safety output left: the service's watchdog pings stop, and
        // systemd restarts the service (docs/service.md).
        if !p.outputs_alive() && !beat.outputs_lost() {
            beat.set_outputs_lost();
        }
        if mode == Mode::Live {
            let now = clock.now();
            if now >= next_tick {
                if let Some((frame_t, local_t)) = anchor {
                    p.on_time(frame_t + now.saturating_sub(local_t));
                }
                next_tick = now + poll;
            }
        }
        beat.idle(Stage::Predict, clock.now());
    }
}

/// A replay's frame interval, from the frames whose time is sound.
struct Step {
    prev: Option<Micros>,
    us: Micros,
    min: Micros,
}

impl Step {
    fn sound(&mut self, t: Micros) {
        if let Some(p) = self.prev.filter(|&p| t > p) {
            self.us = (t - p).max(self.min);
        }
        self.prev = Some(t);
    }
}

/// Opens a live source (the first time), trying again after `reconnect_ms`
/// doubling to `reconnect_max_ms`; None when there is nothing to open or
/// `reconnect_give_up_s` passed. The first failure is said at once on
/// stderr, naming `source`, and kept in `notes`.
pub fn connect<R: Read>(
    reopen: Option<&mut Reopen<R>>,
    cfg: &crate::frame::validate::InputConfig,
    clock: &dyn Clock,
    source: &str,
    notes: &mut Vec<String>,
) -> Option<RecordingReader<R>> {
    let reopen = reopen?;
    retry(cfg, clock, clock.now(), source, notes, false, || {
        let r = reopen().map_err(|e| e.to_string())?;
        RecordingReader::open(r).map_err(|e| e.to_string())
    })
}

/// Connects `reader` to its live source again (keeping its buffers), as
/// `connect` does, after one wait; a stream whose header changes the scene
/// code size is refused like a failed connection. False when it gave up.
#[allow(clippy::too_many_arguments)] // the retry's settings and where to say why
fn reconnect<R: Read>(
    reader: &mut RecordingReader<R>,
    reopen: &mut Reopen<R>,
    cfg: &crate::frame::validate::InputConfig,
    code_dim: usize,
    clock: &dyn Clock,
    since: Micros,
    source: &str,
    notes: &mut Vec<String>,
) -> bool {
    retry(cfg, clock, since, source, notes, true, || {
        let r = reopen().map_err(|e| e.to_string())?;
        reader.reopen(r).map_err(|e| e.to_string())?;
        match reader.header().code_dim as usize {
            k if k == code_dim => Ok(()),
            k => Err(format!("scene code dim {k} instead of {code_dim}")),
        }
    })
    .is_some()
}

/// `attempt` until it succeeds, with the backoff of `[input]`, giving up
/// `reconnect_give_up_s` after `since` (the last frame, or the start): a
/// deadline on time without frames, however the attempts fail. Each new
/// reason an attempt fails for is said (a few times at most).
fn retry<T>(
    cfg: &crate::frame::validate::InputConfig,
    clock: &dyn Clock,
    since: Micros,
    source: &str,
    notes: &mut Vec<String>,
    wait_first: bool,
    mut attempt: impl FnMut() -> Result<T, String>,
) -> Option<T> {
    let start = since;
    let mut wait = u64::from(cfg.reconnect_ms) * 1000;
    let mut said = 0u32;
    let mut last_why = String::new();
    let give_up = (cfg.reconnect_give_up_s as f64 * 1e6) as u64;
    let mut wait_now = wait_first;
    loop {
        if wait_now {
            // Not past the deadline: the last attempt is made at it.
            let mut until = clock.now() + wait;
            if give_up > 0 {
                until = until.min(start.saturating_add(give_up));
            }
            clock.sleep_until(until);
            wait = (wait * 2).min(u64::from(cfg.reconnect_max_ms) * 1000);
        }
        wait_now = true;
        let why = match attempt() {
            Ok(v) => return Some(v),
            Err(why) => why,
        };
        if why != last_why && said < 4 {
            crate::log::warning!("{source}: cannot connect ({why}); retrying");
            keep_note(
                notes,
                format_args!("{source}: cannot connect ({why}); retried"),
            );
            said += 1;
            last_why = why;
        }
        if give_up > 0 && clock.now().saturating_sub(start) >= give_up {
            keep_note(
                notes,
                format_args!(
                    "{source}: gave up after {} s without frames",
                    cfg.reconnect_give_up_s
                ),
            );
            return None;
        }
    }
}

/// Notes from the ingest thread for the summary (a few; a flapping link must not grow them).
fn keep_note(notes: &mut Vec<String>, line: fmt::Arguments) {
    if notes.len() < 16 {
        notes.push(line.to_string());
    }
}

/// Sends by the mode's overload policy; false when the receiver is gone.
fn send(tx: &Sender<Msg>, rx: &Receiver<Msg>, msg: Msg, mode: Mode, st: &mut IngestStats) -> bool {
    if mode == Mode::Replay {
        return tx.send(msg).is_ok();
    }
    let mut msg = msg;
    loop {
        match tx.try_send(msg) {
            Ok(()) => return true,
            Err(TrySendError::Disconnected(_)) => return false,
            Err(TrySendError::Full(m)) => {
                // Newest wins: drop the oldest queued frame.
                if let Ok(Msg::Frame { .. }) = rx.try_recv() {
                    st.dropped += 1;
                }
                msg = m;
            }
        }
    }
}

fn keep_error(kept: &mut heapless::Vec<ErrorLine, KEEP_ERRORS>, e: &FrameError) {
    if kept.is_full() {
        return;
    }
    let mut line = ErrorLine::new();
    let _ = write!(line, "{e}");
    let _ = kept.push(line);
}

impl Report {
    /// Why a run made no prediction, from what ingest saw.
    pub fn why_no_prediction(&self) -> String {
        let i = &self.ingest;
        let flag = |name: &str| {
            Quality::FLAGS
                .iter()
                .position(|(_, n)| *n == name)
                .map_or(0, |k| i.flagged[k])
        };
        let unusable = flag("pose jump").max(flag("tracker lost"));
        if i.accepted == 0 {
            "no frame was accepted (see the rejected frames above)".into()
        } else if unusable * 2 >= i.accepted {
            format!(
                "{} of {} accepted frames had an unusable pose (pose jump {}, tracker lost {}); \
                 the window needs consecutive usable poses (positions far from the origin, \
                 or faster than [input] max_speed_mps, count as jumps)",
                unusable,
                i.accepted,
                flag("pose jump"),
                flag("tracker lost")
            )
        } else if flag("time jump") * 2 >= i.accepted {
            "most frames came after a gap longer than [input] max_gap_ms, which restarts the window"
                .into()
        } else {
            "the stream was shorter than the window's observed history".into()
        }
    }
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let i = &self.ingest;
        let p = &self.predict;
        writeln!(
            f,
            "egonav summary: {} ({:?}, predictor {})",
            self.source, self.mode, self.predictor
        )?;
        for n in &self.notes {
            writeln!(f, "  note: {n}")?;
        }
        writeln!(
            f,
            "frames: {} read, {} accepted ({} degraded), {} rejected, {} dropped, {} resyncs",
            i.frames_read, i.accepted, i.degraded, i.rejected, i.dropped, i.resyncs
        )?;
        for e in &self.rejected {
            writeln!(f, "  rejected: {e}")?;
        }
        if i.degraded > 0 {
            write!(f, "  degraded:")?;
            let mut sep = " ";
            for (k, (_, name)) in Quality::FLAGS.iter().enumerate() {
                if i.flagged[k] > 0 {
                    write!(f, "{sep}{name} {}", i.flagged[k])?;
                    sep = ", ";
                }
            }
            writeln!(f)?;
        }
        if i.clock_resets > 0 {
            writeln!(
                f,
                "  camera clock reset {} time(s); the window restarted each time",
                i.clock_resets
            )?;
        }
        if i.disconnects > 0 {
            writeln!(
                f,
                "  source lost {} time(s), {:.3} s without it{}",
                i.disconnects,
                i.disconnected_us as f64 / 1e6,
                if i.gave_up { "; gave up" } else { "" }
            )?;
        }
        if let Some(d) = &self.damage {
            writeln!(f, "  input damaged: {d}")?;
        }
        writeln!(
            f,
            "predictions: {} ({} failed): {}",
            p.predictions, p.predict_failures, self.predictor_summary
        )?;
        if p.predictions == 0 {
            writeln!(f, "  no prediction made: {}", self.why_no_prediction())?;
        }
        if p.stale_frames + p.stale_directions > 0 {
            writeln!(
                f,
                "  input older than [input] max_gap_ms: {} frame(s) not used, {} direction(s) turned into FAIL",
                p.stale_frames, p.stale_directions
            )?;
        }
        writeln!(f, "cue timeline ({} events):", p.cues.events)?;
        write!(f, "{}", p.cues)?;
        writeln!(f, "latency:")?;
        writeln!(f, "  ingest per frame      {}", i.decode)?;
        writeln!(f, "  predict+cues per pred {}", p.stage)?;
        writeln!(f, "  arrival→cues per pred {}", p.end_to_end)?;
        let which = if self.mode == Mode::Replay {
            "predict+cues"
        } else {
            "arrival→cues"
        };
        writeln!(
            f,
            "deadline: {} of {} predictions over the {:.1} ms budget ({which})",
            p.deadline_misses, p.predictions, self.budget_ms
        )?;
        if self.stalls.iter().any(|&n| n > 0) {
            writeln!(
                f,
                "  watchdog: {} ingest and {} predict stall(s) past the budget; FAIL each time",
                self.stalls[0], self.stalls[1]
            )?;
        }
        if self.pin_failures > 0 {
            writeln!(
                f,
                "  note: {} thread(s) could not be pinned to their configured core",
                self.pin_failures
            )?;
        }
        if let Some(e) = &self.sink_error {
            writeln!(f, "  cue output failed: {e}")?;
        }
        Ok(())
    }
}
