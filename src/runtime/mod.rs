//! The real-time loop: an ingest thread (decode, validate) and a predict+cue
//! thread, joined by a bounded channel.
//!
//! Overload policy: on live input and paced replay the newest frame wins: when
//! the queue is full the oldest queued frame is dropped and counted. A fast
//! replay instead blocks the reader (no frame is ever dropped), which keeps its
//! output identical run after run.

pub mod clock;
pub mod pipeline;
pub mod source;
pub mod stats;

use std::fmt::{self, Write as _};
use std::io::Read;
use std::sync::{Arc, Barrier};
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, TrySendError};

use crate::config::Config;
use crate::frame::codec::{CodecError, CodecErrorKind, RecordingReader};
use crate::frame::validate::{FrameError, Quality, Validator};
use crate::frame::{Frame, Micros};
use crate::guide::Guide;
use crate::predict::Predictor;
use crate::sink::CueSink;
use crate::window::Window;

pub use clock::{Clock, MonotonicClock, VirtualClock};
pub use pipeline::{Deadline, Pipeline};
pub use source::Source;
pub use stats::{Histogram, IngestStats, PredictStats};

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
    },
    Rejected,
    /// Start-up only: exercises the channel's blocking paths (see `warm_up_receiver`).
    Warm,
    End,
}

/// crossbeam allocates a thread's wait context and the channel's waiter slot
/// on the first blocking send or receive. Both threads block once here, at
/// start-up, so that a wait in the middle of a run allocates nothing.
fn warm_up_receiver(rx: &Receiver<Msg>, ready: &Barrier) {
    let _ = rx.recv_timeout(WARM_WAIT);
    ready.wait();
}

fn warm_up_sender(tx: &Sender<Msg>, ready: &Barrier) {
    ready.wait();
    for _ in 0..QUEUE {
        let _ = tx.try_send(Msg::Warm);
    }
    let _ = tx.send_timeout(Msg::Warm, WARM_WAIT);
}

const WARM_WAIT: Duration = Duration::from_millis(2);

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
}

/// Runs a whole stream through the pipeline; returns when the input ends.
pub fn run<R, S>(
    mut reader: RecordingReader<R>,
    source: String,
    cfg: &Config,
    mut predictor: Box<dyn Predictor + Send>,
    sink: S,
    clock: Arc<dyn Clock>,
    mode: Mode,
) -> (Report, S)
where
    R: Read + Send + 'static,
    S: CueSink + Send + 'static,
{
    let budget = Duration::from_secs_f32(cfg.board.frame_budget_ms / 1000.0);
    let code_dim = reader.header().code_dim as usize;
    let window = Window::new(&cfg.window, code_dim).with_scene_encoders(predictor.take_scene_encoders());
    let guide = Guide::with_camera(&cfg.cues, &cfg.camera);
    let deadline = if mode == Mode::Replay {
        Deadline::Stage
    } else {
        Deadline::EndToEnd
    };
    let mut pipeline = Pipeline::new(window, predictor, guide, sink, budget, deadline);
    let predictor_name = pipeline.predictor_name();
    let mut validator = Validator::new(&cfg.camera, &cfg.input).with_code_dim(code_dim);
    let ingest_core = cfg.board.cores[0];
    let predict_core = *cfg.board.cores.last().unwrap_or(&ingest_core);

    let (tx, rx) = crossbeam_channel::bounded::<Msg>(QUEUE);
    let rx_drop = rx.clone();
    let ingest_clock = clock.clone();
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
            let mut frame = Frame::bare(
                0,
                crate::frame::WearerPose {
                    position: [0.0; 3],
                    orientation: [0.0, 0.0, 0.0, 1.0],
                    state: crate::frame::TrackState::Lost,
                },
            );
            let mut index = 0u64;
            let mut pace: Option<(Micros, Micros)> = None;
            loop {
                let t0 = Instant::now();
                match reader.next_frame(&mut frame) {
                    Ok(true) => {}
                    Ok(false) => break,
                    Err(e) => {
                        let fatal = mode != Mode::Live
                            || matches!(e.kind, CodecErrorKind::Io(_) | CodecErrorKind::Truncated);
                        if fatal {
                            damage = Some(e);
                            break;
                        }
                        st.resyncs += 1;
                        continue;
                    }
                }
                let decode = t0.elapsed();
                st.frames_read += 1;
                let this = index;
                index += 1;
                if mode == Mode::RealtimeReplay {
                    let (rec0, run0) = *pace.get_or_insert((frame.t_us, ingest_clock.now()));
                    ingest_clock.sleep_until(run0 + frame.t_us.saturating_sub(rec0));
                }
                let arrival = Instant::now();
                let t1 = arrival;
                let msg = match validator.check(this, &mut frame) {
                    Ok(quality) => {
                        st.accepted += 1;
                        if !quality.is_good() {
                            st.degraded += 1;
                        }
                        st.decode.record(decode + t1.elapsed());
                        Msg::Frame {
                            frame: frame.clone(),
                            quality,
                            arrival,
                        }
                    }
                    Err(e) => {
                        st.rejected += 1;
                        keep_error(&mut rejected, &e);
                        Msg::Rejected
                    }
                };
                if !send(&tx, &rx_drop, msg, mode, &mut st) {
                    break;
                }
            }
            let _ = tx.send(Msg::End);
            (st, rejected, damage, pinned)
        })
        .expect("spawning the ingest thread");

    let predict_clock = clock.clone();
    let predict = std::thread::Builder::new()
        .name("egonav-predict".into())
        .spawn(move || {
            let pinned = pin_to(predict_core);
            warm_up_receiver(&rx, &empty_done);
            full_done.wait();
            predict_loop(&mut pipeline, &rx, mode, &*predict_clock);
            let summary = (pipeline.predictor_summary(), pipeline.scene_note());
            (pipeline.finish(), summary, pinned)
        })
        .expect("spawning the predict thread");

    let (ingest_stats, rejected, damage, pin_a) = ingest
        .join()
        .unwrap_or_else(|_| (IngestStats::default(), heapless::Vec::new(), None, false));
    let ((predict_stats, sink, sink_error), (predictor_summary, scene_note), pin_b) = match predict.join() {
        Ok(v) => v,
        Err(_) => panic!("the predict thread panicked"),
    };
    let report = Report {
        source,
        mode,
        predictor: predictor_name,
        notes: scene_note.into_iter().collect(),
        predictor_summary,
        budget_ms: cfg.board.frame_budget_ms,
        ingest: ingest_stats,
        predict: predict_stats,
        rejected,
        damage,
        sink_error,
        pin_failures: (!pin_a) as u32 + (!pin_b) as u32,
    };
    (report, sink)
}

fn predict_loop<S: CueSink>(
    p: &mut Pipeline<S>,
    rx: &Receiver<Msg>,
    mode: Mode,
    clock: &dyn Clock,
) {
    // On live input, map the local clock onto the frame clock at the newest frame,
    // so timeouts (FAIL) fire when frames stop arriving.
    let mut anchor: Option<(Micros, Micros)> = None;
    loop {
        let msg = if mode == Mode::Live {
            match rx.recv_timeout(IDLE_POLL) {
                Ok(m) => m,
                Err(RecvTimeoutError::Timeout) => {
                    if let Some((frame_t, local_t)) = anchor {
                        p.on_time(frame_t + clock.now().saturating_sub(local_t));
                    }
                    continue;
                }
                Err(RecvTimeoutError::Disconnected) => return,
            }
        } else {
            match rx.recv() {
                Ok(m) => m,
                Err(_) => return,
            }
        };
        match msg {
            Msg::Frame {
                frame,
                quality,
                arrival,
            } => {
                anchor = Some((frame.t_us, clock.now()));
                p.on_frame(&frame, quality, arrival);
            }
            Msg::Rejected | Msg::Warm => {}
            Msg::End => return,
        }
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

/// Pins the calling thread to `core`; false when the OS refused.
pub fn pin_to(core: usize) -> bool {
    // SAFETY: cpu_set_t is plain data; CPU_SET bounds-checks against its size.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if core >= libc::CPU_SETSIZE as usize {
            return false;
        }
        libc::CPU_SET(core, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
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
        if let Some(d) = &self.damage {
            writeln!(f, "  input damaged: {d}")?;
        }
        writeln!(
            f,
            "predictions: {} ({} failed): {}",
            p.predictions, p.predict_failures, self.predictor_summary
        )?;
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
