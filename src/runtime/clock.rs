//! The clock is an argument: live runs read the monotonic clock, replays and
//! tests a virtual one, and the same loop runs on either.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use crate::frame::Micros;

pub trait Clock: Send + Sync {
    /// Microseconds since an arbitrary, fixed origin.
    fn now(&self) -> Micros;
    /// Blocks until `now() >= t`.
    fn sleep_until(&self, t: Micros);
}

/// The machine's monotonic clock.
pub struct MonotonicClock {
    origin: Instant,
}

impl Default for MonotonicClock {
    fn default() -> Self {
        MonotonicClock {
            origin: Instant::now(),
        }
    }
}

impl Clock for MonotonicClock {
    fn now(&self) -> Micros {
        self.origin.elapsed().as_micros() as Micros
    }
    fn sleep_until(&self, t: Micros) {
        let now = self.now();
        if t > now {
            std::thread::sleep(Duration::from_micros(t - now));
        }
    }
}

/// A clock that only moves when told to (or when slept on): deterministic tests.
#[derive(Default)]
pub struct VirtualClock {
    now: AtomicU64,
}

impl VirtualClock {
    pub fn advance(&self, d: Duration) {
        self.now.fetch_add(d.as_micros() as u64, Ordering::SeqCst);
    }
}

impl Clock for VirtualClock {
    fn now(&self) -> Micros {
        self.now.load(Ordering::SeqCst)
    }
    fn sleep_until(&self, t: Micros) {
        self.now.fetch_max(t, Ordering::SeqCst);
    }
}
