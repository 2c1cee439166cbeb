//! The per-frame path of the predict+cue thread, in one place:
//! window → predictor → guide → sink. Owns every buffer it uses, so after
//! construction a frame costs no allocation. After each frame or time step the
//! sink's renderers are advanced to that time on the frame clock (they keep
//! their own fixed tick inside), with the guide's live bearing. No direction
//! leaves it from input older than the input's gap limit, judged on the run's
//! clock at emission (the recorded clock unless `with_run_clock`).

use std::io;
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::frame::validate::Quality;
use crate::frame::{Frame, Micros};
use crate::guide::{Events, Guide};
use crate::output::CueSink;
use crate::predict::{Path, Predictor};
use crate::runtime::Clock;
use crate::runtime::stats::PredictStats;
use crate::window::Window;

/// Which latency the frame budget applies to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Deadline {
    /// Arrival at ingest to cues out (live and paced replay).
    EndToEnd,
    /// Window + prediction + cues only (fast replay, where frames wait in the queue by design).
    Stage,
}

pub struct Pipeline<S: CueSink> {
    window: Window,
    predictor: Box<dyn Predictor + Send>,
    guide: Guide,
    sink: S,
    path: Path,
    events: Events,
    budget: Duration,
    deadline: Deadline,
    stats: PredictStats,
    sink_error: Option<io::Error>,
    last_t: Micros,
    /// The predictor of the newest path (directional cues name it).
    source: Option<&'static str>,
    /// The clock ages are judged on (None: the recorded clock, `last_t`).
    run_clock: Option<Arc<dyn Clock>>,
    /// When the newest accepted frame was captured, on that clock.
    input_at: Option<Micros>,
    /// The oldest input a direction may come from, microseconds.
    max_age_us: Micros,
}

/// Directions are judged against the input validator's default gap limit
/// until `with_run_clock` says otherwise.
const DEFAULT_MAX_AGE_US: Micros = 500_000;

/// Why a direction was withheld for old input.
pub const TOO_OLD: &str = "input too old";

impl<S: CueSink> Pipeline<S> {
    pub fn new(
        window: Window,
        predictor: Box<dyn Predictor + Send>,
        guide: Guide,
        sink: S,
        budget: Duration,
        deadline: Deadline,
    ) -> Self {
        Pipeline {
            window,
            predictor,
            guide,
            sink,
            path: Path::default(),
            events: Events::new(),
            budget,
            deadline,
            stats: PredictStats::default(),
            sink_error: None,
            last_t: 0,
            source: None,
            run_clock: None,
            input_at: None,
            max_age_us: DEFAULT_MAX_AGE_US,
        }
    }

    /// Judges the age of input on `clock` (live and paced runs: capture
    /// times come with `on_frame_captured`), allowing `max_age_us`.
    pub fn with_run_clock(mut self, clock: Option<Arc<dyn Clock>>, max_age_us: Micros) -> Self {
        self.run_clock = clock;
        self.max_age_us = max_age_us;
        self
    }

    /// How old the newest accepted input is now, on the run's clock.
    fn input_age(&self) -> Option<Micros> {
        let now = self.run_clock.as_ref().map_or(self.last_t, |c| c.now());
        self.input_at.map(|at| now.saturating_sub(at))
    }

    /// Whether a frame captured at `captured` (run clock) is too old to direct by.
    pub fn too_old(&self, captured: Micros) -> bool {
        let now = self.run_clock.as_ref().map_or(self.last_t, |c| c.now());
        now.saturating_sub(captured) > self.max_age_us
    }

    /// The navigation app's goal (see `Guide::set_goal`).
    pub fn set_goal(&mut self, goal: Option<[f32; 2]>) {
        self.window.set_goal(goal);
        self.guide.set_goal(goal);
    }

    /// The wearer's control at `t` (frame clock; not before the newest
    /// time seen): the outputs play on to it, then apply it.
    pub fn control(&mut self, t: Micros, action: crate::output::Action) {
        let t = t.max(self.last_t);
        self.render(t);
        if let Err(e) = self.sink.control(t, action, &self.guide) {
            self.sink_error.get_or_insert(e);
        }
    }

    pub fn predictor_name(&self) -> &'static str {
        self.predictor.name()
    }

    pub fn predictor_summary(&self) -> String {
        self.predictor.describe()
    }

    /// The predictor's online score against the recorded future, if it keeps one.
    pub fn predictor_score(&self) -> Option<crate::predict::arbiter::Score> {
        self.predictor.score()
    }

    /// The window's account of the scene maps (see `Window::scene_note`).
    pub fn scene_note(&self) -> Option<String> {
        self.window.scene_note()
    }

    /// One accepted frame on the recorded clock. `arrival` is when ingest received it.
    pub fn on_frame(&mut self, frame: &Frame, quality: Quality, arrival: Instant) {
        self.on_frame_captured(frame, quality, arrival, frame.t_us);
    }

    /// One accepted frame, captured at `captured` on the run's clock.
    pub fn on_frame_captured(
        &mut self,
        frame: &Frame,
        quality: Quality,
        arrival: Instant,
        captured: Micros,
    ) {
        let start = Instant::now();
        let now = frame.t_us;
        self.last_t = now;
        self.input_at = Some(captured);
        if self.stats.frames == 0 {
            self.stats.cues.start(self.guide.state(), now);
        }
        self.stats.frames += 1;
        self.sink.on_frame(frame);
        // on_frame runs the guide's timeouts up to `now` itself.
        self.guide.on_frame(now, frame, quality, &mut self.events);
        if self.window.push(frame, quality) {
            let input = self.window.input();
            let ok = self.predictor.predict(input, &mut self.path).is_ok();
            self.source = ok.then(|| self.predictor.source());
            self.stats.predictions += 1;
            if !ok {
                self.stats.predict_failures += 1;
            }
            let path = if ok { Some(&self.path) } else { None };
            self.guide.on_prediction(now, input, path, &mut self.events);
            self.drain();
            self.render(now);
            let stage = start.elapsed();
            let e2e = arrival.elapsed();
            self.stats.stage.record(stage);
            self.stats.end_to_end.record(e2e);
            let measured = if self.deadline == Deadline::Stage {
                stage
            } else {
                e2e
            };
            if measured > self.budget {
                self.stats.deadline_misses += 1;
            }
            let path = if ok { Some(&self.path) } else { None };
            self.sink
                .on_prediction(now, self.window.input(), path, stage);
        } else {
            self.drain();
            self.render(now);
        }
    }

    /// Time passing without frames (`now` on the frame clock).
    pub fn on_time(&mut self, now: Micros) {
        if now > self.last_t {
            self.last_t = now;
        }
        self.guide.on_time(now, &mut self.events);
        self.drain();
        self.render(now);
    }

    /// The watchdog saw a stall: FAIL now (`now` on the frame clock).
    pub fn on_stall(&mut self, now: Micros) {
        let now = now.max(self.last_t);
        self.last_t = now;
        self.guide.on_stall(now, &mut self.events);
        self.drain();
        self.render(now);
    }

    /// A frame arrived too old to direct by (a backlog after the process
    /// stalled): not used, FAIL now (`now` on the frame clock).
    pub fn on_stale(&mut self, now: Micros) {
        let now = now.max(self.last_t);
        self.last_t = now;
        self.stats.stale_frames += 1;
        self.guide.fail_now(now, TOO_OLD, &mut self.events);
        self.drain();
        self.render(now);
    }

    /// Whether the sink still has a working safety output (`CueSink::alive`).
    pub fn outputs_alive(&self) -> bool {
        self.sink.alive()
    }

    pub fn stats(&self) -> &PredictStats {
        &self.stats
    }

    /// Time of the newest frame or tick seen, on the frame clock.
    pub fn last_time(&self) -> Micros {
        self.last_t
    }

    fn drain(&mut self) {
        // A direction, new or held, from input older than the limit: FAIL
        // instead (the renderers read the guide's state, so it changes too).
        let directing = self.guide.state().is_directional()
            || self.events.iter().any(|e| e.state.is_directional());
        if directing && self.input_age().is_some_and(|a| a > self.max_age_us) {
            self.events.retain(|e| !e.state.is_directional());
            self.stats.stale_directions += 1;
            let t = self.last_t;
            self.guide.fail_now(t, TOO_OLD, &mut self.events);
        }
        for ev in self.events.iter() {
            let mut ev = *ev;
            if ev.state.is_directional() {
                ev.by = self.source;
            }
            let ev = &ev;
            self.stats.cues.on_event(ev.state, ev.t_us);
            if let Err(e) = self.sink.emit(ev) {
                self.sink_error.get_or_insert(e);
            }
        }
        self.events.clear();
    }

    /// Lets the sink's renderers play on to `now` (the frame clock, so a
    /// replay renders the same patterns whatever its pace).
    fn render(&mut self, now: Micros) {
        if let Err(e) = self.sink.advance(now, &self.guide) {
            self.sink_error.get_or_insert(e);
        }
    }

    /// Flushes the sink and hands back the statistics, the sink and its first
    /// error. A sink that fails is still called: `Outputs` keeps each of its
    /// channels' errors apart, so one failing output silences no other.
    pub fn finish(mut self) -> (PredictStats, S, Option<io::Error>) {
        self.stats.cues.close(self.last_t);
        if let Err(e) = self.sink.flush() {
            self.sink_error.get_or_insert(e);
        }
        (self.stats, self.sink, self.sink_error)
    }
}
