//! The watchdog: each stage marks when it starts and ends a piece of work
//! (ingest: decode and validate one frame; predict: one frame or tick
//! through window, predictor, guide and outputs). A third thread checks the
//! marks; a stage busy past the stall limit (one frame budget) is a stall:
//! counted, handed at once to the `on_stall` hook (which can silence the
//! devices while the stuck thread cannot), and turned into FAIL by the
//! predict thread as soon as it runs again, so no direction from a pipeline
//! that just stalled reaches the wearer.
//!
//! It watches paced runs only (live, `--realtime`): a fast replay runs on
//! the recorded clock, where a wall-clock stall means nothing, and must give
//! the same cues however the machine is loaded.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::frame::Micros;
use crate::output::MotorOut;
use crate::runtime::Clock;

/// Called from the watchdog thread when a stage stalls: the stage's name and how long it has been busy.
pub type OnStall = Box<dyn FnMut(&'static str, Duration) + Send>;

/// The live run's stall hook: motors off at once, through the watchdog's own
/// handle on them (a stuck predict thread cannot stop a direction it left on,
/// this thread can), and one line on stderr for each of the first three stalls.
pub fn motors_off(mut motors: Option<impl MotorOut + Send + 'static>) -> OnStall {
    let mut said = 0u32;
    Box::new(move |stage, busy| {
        if let Some(m) = motors.as_mut() {
            let _ = m.set(0, &[0.0; 16]);
        }
        said += 1;
        if said <= 3 {
            crate::log::error!(
                "watchdog: the {stage} stage was busy {:.0} ms, past the frame budget; motors off, cues to FAIL{}",
                busy.as_secs_f64() * 1e3,
                if said == 3 {
                    " (further stalls are counted in the summary)"
                } else {
                    ""
                }
            );
        }
    })
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    Ingest = 0,
    Predict = 1,
}

impl Stage {
    pub fn name(self) -> &'static str {
        match self {
            Stage::Ingest => "ingest",
            Stage::Predict => "predict",
        }
    }
}

/// The marks the stages leave, shared with the watchdog thread.
#[derive(Default)]
pub struct Heartbeat {
    /// Local clock at the start of the current piece of work, plus one (0: idle).
    busy_since: [AtomicU64; 2],
    /// A stall the predict thread has not yet turned into FAIL.
    pending: AtomicBool,
    stalls: [AtomicU32; 2],
    longest_us: [AtomicU64; 2],
    stop: AtomicBool,
}

impl Heartbeat {
    pub fn busy(&self, s: Stage, now: Micros) {
        self.busy_since[s as usize].store(now + 1, Ordering::Release);
    }

    /// The stage finished its piece of work, which took from its `busy` mark to `now`.
    pub fn idle(&self, s: Stage, now: Micros) {
        let since = self.busy_since[s as usize].swap(0, Ordering::AcqRel);
        if since > 0 {
            self.longest_us[s as usize].fetch_max(now.saturating_sub(since - 1), Ordering::Relaxed);
        }
    }

    /// Whether a stall happened since the last call (for the predict thread).
    pub fn take_stall(&self) -> bool {
        self.pending.swap(false, Ordering::AcqRel)
    }

    pub fn stalls(&self, s: Stage) -> u32 {
        self.stalls[s as usize].load(Ordering::Relaxed)
    }

    /// The longest piece of work seen, microseconds.
    pub fn longest_us(&self, s: Stage) -> u64 {
        self.longest_us[s as usize].load(Ordering::Relaxed)
    }
}

/// The watchdog thread; stops when dropped.
pub struct Watchdog {
    beat: Arc<Heartbeat>,
    thread: Option<JoinHandle<()>>,
}

impl Watchdog {
    /// Checks `beat` every quarter of `limit` on `clock`.
    pub fn start(
        beat: Arc<Heartbeat>,
        limit: Duration,
        clock: Arc<dyn Clock>,
        mut on_stall: Option<OnStall>,
    ) -> Watchdog {
        let b = beat.clone();
        let limit_us = limit.as_micros() as Micros;
        let poll = (limit / 4).clamp(Duration::from_millis(1), Duration::from_millis(10));
        let thread = std::thread::Builder::new()
            .name("egonav-watchdog".into())
            .spawn(move || {
                // Which piece of work (its start mark) was already reported, per stage.
                let mut reported = [0u64; 2];
                while !b.stop.load(Ordering::Acquire) {
                    std::thread::sleep(poll);
                    let now = clock.now();
                    for s in [Stage::Ingest, Stage::Predict] {
                        let since = b.busy_since[s as usize].load(Ordering::Acquire);
                        if since == 0 || since == reported[s as usize] {
                            continue;
                        }
                        let busy = now.saturating_sub(since - 1);
                        if busy > limit_us {
                            reported[s as usize] = since;
                            b.stalls[s as usize].fetch_add(1, Ordering::Relaxed);
                            b.pending.store(true, Ordering::Release);
                            if let Some(f) = on_stall.as_mut() {
                                f(s.name(), Duration::from_micros(busy));
                            }
                        }
                    }
                }
            })
            .ok();
        Watchdog { beat, thread }
    }
}

impl Drop for Watchdog {
    fn drop(&mut self) {
        self.beat.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
