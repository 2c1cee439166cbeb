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
//!
//! Under systemd it also speaks for the run (`notify`): READY once the
//! stages are up, then a WATCHDOG ping every half timeout, but only while
//! no stage is stalled and a safety output is left, so systemd restarts a
//! runtime that hangs or can no longer reach the wearer.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::frame::Micros;
use crate::output::MotorOut;
use crate::runtime::Clock;
use crate::runtime::notify::Notifier;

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
    /// Both stages are up and warmed (the run guides from here on).
    running: AtomicBool,
    /// No output is left that can carry a safety state to the wearer.
    outputs_lost: AtomicBool,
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

    /// The stages are up and warmed: the watchdog tells systemd READY.
    pub fn set_running(&self) {
        self.running.store(true, Ordering::Release);
    }

    pub fn running(&self) -> bool {
        self.running.load(Ordering::Acquire)
    }

    /// No safety output channel is left (set from the predict side): the
    /// watchdog pings stop for good, and systemd restarts the service.
    pub fn set_outputs_lost(&self) {
        self.outputs_lost.store(true, Ordering::Release);
    }

    pub fn outputs_lost(&self) -> bool {
        self.outputs_lost.load(Ordering::Acquire)
    }
}

/// The watchdog thread; stops when dropped.
pub struct Watchdog {
    beat: Arc<Heartbeat>,
    thread: Option<JoinHandle<()>>,
}

impl Watchdog {
    /// Checks `beat` every quarter of `limit` (1 to 10 ms) on `clock`; with
    /// `notify`, says READY once `beat` is running and pings at its period.
    pub fn start(
        beat: Arc<Heartbeat>,
        limit: Duration,
        clock: Arc<dyn Clock>,
        mut on_stall: Option<OnStall>,
        notify: Option<Notifier>,
    ) -> Watchdog {
        let b = beat.clone();
        let limit_us = limit.as_micros() as Micros;
        let poll = (limit / 4).clamp(Duration::from_millis(1), Duration::from_millis(10));
        let thread = std::thread::Builder::new()
            .name("egonav-watchdog".into())
            .spawn(move || {
                // Which piece of work (its start mark) was already reported, per stage.
                let mut reported = [0u64; 2];
                let mut pings = Pings::new(notify);
                while !b.stop.load(Ordering::Acquire) {
                    std::thread::sleep(poll);
                    let now = clock.now();
                    let mut stalled = false;
                    for s in [Stage::Ingest, Stage::Predict] {
                        let since = b.busy_since[s as usize].load(Ordering::Acquire);
                        if since == 0 {
                            continue;
                        }
                        let busy = now.saturating_sub(since - 1);
                        stalled |= busy > limit_us;
                        if busy > limit_us && since != reported[s as usize] {
                            reported[s as usize] = since;
                            b.stalls[s as usize].fetch_add(1, Ordering::Relaxed);
                            b.pending.store(true, Ordering::Release);
                            if let Some(f) = on_stall.as_mut() {
                                f(s.name(), Duration::from_micros(busy));
                            }
                        }
                    }
                    pings.check(&b, now, stalled);
                }
            })
            .ok();
        Watchdog { beat, thread }
    }
}

/// The systemd side of the watchdog thread.
struct Pings {
    notify: Option<Notifier>,
    every_us: Micros,
    ready: bool,
    next: Micros,
    said_lost: bool,
}

impl Pings {
    fn new(notify: Option<Notifier>) -> Pings {
        let every = notify.as_ref().and_then(Notifier::ping_every);
        Pings {
            every_us: every.map_or(0, |d| d.as_micros() as Micros),
            notify,
            ready: false,
            next: 0,
            said_lost: false,
        }
    }

    fn check(&mut self, beat: &Heartbeat, now: Micros, stalled: bool) {
        let Some(n) = &self.notify else { return };
        if !self.ready {
            if !beat.running() {
                return;
            }
            self.ready = true;
            if let Err(e) = n.ready() {
                crate::log::warning!("systemd notify: READY: {e}");
            }
            self.next = now;
        }
        if self.every_us == 0 || now < self.next || stalled {
            return;
        }
        if beat.outputs_lost() {
            if !self.said_lost {
                self.said_lost = true;
                crate::log::error!(
                    "no output is left for the safety cues; watchdog pings to systemd stopped (it restarts the service)"
                );
            }
            return;
        }
        // A refused ping is not retried: systemd acts on the missing ones.
        let _ = n.ping();
        // On the period's own beat (a late poll does not push the next one
        // later), unless pings were held back past a whole period.
        self.next = if now >= self.next + self.every_us {
            now + self.every_us
        } else {
            self.next + self.every_us
        };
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
