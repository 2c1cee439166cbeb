//! One prediction on two cores: a persistent worker, pinned to the other core
//! and started once, shares every split step with the caller. A step is cut
//! into chunks (row ranges, or heads) that both threads claim from one atomic
//! counter, so a worker the OS has descheduled (or that is still waking)
//! delays a step by one chunk at most: the caller takes the rest. The worker
//! spins briefly between steps (a prediction is a few hundred of them,
//! microseconds apart) and parks between predictions. No step spawns, locks
//! or allocates: a job is a function pointer and a context pointer.

use std::cell::UnsafeCell;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU64, AtomicUsize, Ordering::*};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long the worker spins for the next step before it parks.
const SPIN: Duration = Duration::from_micros(200);

/// `call(ctx, chunk, part)`: part 0 is the caller, part 1 the worker.
type Call = unsafe fn(*const (), usize, usize);

struct Shared {
    /// `seq << 32 | chunks << 16 | next chunk` of the current job, in one
    /// word: claiming a chunk is a compare-exchange that also proves the job
    /// (and its chunk count) is still the current one.
    work: AtomicU64,
    /// Chunks of the current job finished.
    finished: AtomicUsize,
    /// The current job (written before `work` publishes it).
    call: AtomicPtr<()>,
    ctx: AtomicPtr<()>,
    sleeping: AtomicBool,
    stop: AtomicBool,
    panicked: AtomicBool,
}

/// The other core's worker (see the module doc).
pub struct Worker {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    seq: std::cell::Cell<u64>,
    core: usize,
    pinned: bool,
}

unsafe fn trampoline<F: Fn(usize, usize) + Sync>(ctx: *const (), chunk: usize, part: usize) {
    // SAFETY: `ctx` is the `&F` of a job whose `join` is still waiting (a
    // chunk was claimed, so the job has not finished).
    unsafe { (*(ctx as *const F))(chunk, part) }
}

/// Claims the next chunk of job `seq`, if it is still current and has one
/// left. A claim that succeeds means the job's `join` is still waiting, so
/// the `call`/`ctx` read after seeing `seq` belong to it.
fn claim(s: &Shared, seq: u64) -> Option<usize> {
    let mut v = s.work.load(Acquire);
    loop {
        let (c, chunks) = ((v & 0xffff) as usize, ((v >> 16) & 0xffff) as usize);
        if v >> 32 != seq || c >= chunks {
            return None;
        }
        match s.work.compare_exchange_weak(v, v + 1, AcqRel, Acquire) {
            Ok(_) => return Some(c),
            Err(now) => v = now,
        }
    }
}

impl Worker {
    /// Starts the worker on `core` (pinning is best effort: `pinned()` says).
    pub fn start(core: usize) -> std::io::Result<Worker> {
        let shared = Arc::new(Shared {
            work: AtomicU64::new(0),
            finished: AtomicUsize::new(0),
            call: AtomicPtr::new(std::ptr::null_mut()),
            ctx: AtomicPtr::new(std::ptr::null_mut()),
            sleeping: AtomicBool::new(false),
            stop: AtomicBool::new(false),
            panicked: AtomicBool::new(false),
        });
        let (s, pin) = (shared.clone(), Arc::new(AtomicBool::new(false)));
        let (pin2, started) = (pin.clone(), Arc::new(std::sync::Barrier::new(2)));
        let started2 = started.clone();
        let thread = std::thread::Builder::new()
            .name("egonav-engine".into())
            .spawn(move || {
                pin2.store(crate::cpu::pin_to(core), SeqCst);
                started2.wait();
                run(&s)
            })?;
        started.wait();
        Ok(Worker {
            shared,
            thread: Some(thread),
            seq: std::cell::Cell::new(0),
            core,
            pinned: pin.load(SeqCst),
        })
    }

    pub(crate) fn core(&self) -> usize {
        self.core
    }
    pub(crate) fn pinned(&self) -> bool {
        self.pinned
    }

    /// Runs `f(chunk, part)` for every chunk in `0..chunks`, each once, on
    /// this thread (part 0) and the worker (part 1); returns when all are
    /// done, with how long this thread waited for the worker's last chunk
    /// (zero when it did not wait). Panics (after all are done) if the
    /// worker's part panicked.
    pub fn join<F: Fn(usize, usize) + Sync>(&self, chunks: usize, f: &F) -> Duration {
        let s = &*self.shared;
        // 32 bits that wrap: sequence numbers are only compared for equality.
        let seq = self.seq.get().wrapping_add(1) & 0xffff_ffff;
        self.seq.set(seq);
        assert!(chunks < 1 << 16);
        // The previous job is finished (its join returned): a late reader of
        // these cannot claim a chunk of it any more.
        s.call.store(trampoline::<F> as Call as *mut (), Relaxed);
        s.ctx.store(f as *const F as *mut (), Relaxed);
        s.finished.store(0, Relaxed);
        s.work.store(seq << 32 | (chunks as u64) << 16, SeqCst);
        // SeqCst against the worker's `sleeping` store then `work` load: one
        // of the two sees the other.
        if s.sleeping.load(SeqCst)
            && let Some(t) = &self.thread
        {
            t.thread().unpark();
        }
        // Waits even if a chunk here unwinds: the worker may still run `f`.
        struct Wait<'a>(&'a Shared, usize);
        impl Drop for Wait<'_> {
            fn drop(&mut self) {
                let mut n = 0u32;
                while self.0.finished.load(Acquire) < self.1 {
                    n = n.wrapping_add(1);
                    if n.is_multiple_of(4096) {
                        std::thread::yield_now();
                    } else {
                        std::hint::spin_loop();
                    }
                }
            }
        }
        let wait = Wait(s, chunks);
        while let Some(c) = claim(s, seq) {
            let _done = Done(&s.finished);
            f(c, 0);
        }
        let waited = if s.finished.load(Acquire) < chunks {
            let t = Instant::now();
            drop(wait);
            t.elapsed()
        } else {
            Duration::ZERO
        };
        if s.panicked.load(Acquire) {
            panic!("the engine's worker thread panicked");
        }
        waited
    }
}

/// Counts a chunk finished when dropped, also when the chunk unwinds.
struct Done<'a>(&'a AtomicUsize);
impl Drop for Done<'_> {
    fn drop(&mut self) {
        self.0.fetch_add(1, Release);
    }
}

fn run(s: &Shared) {
    let mut seen = 0u64;
    loop {
        let mut since = Instant::now();
        let mut n = 0u32;
        let seq = loop {
            let seq = s.work.load(Acquire) >> 32;
            if seq != seen {
                break seq;
            }
            if s.stop.load(Acquire) {
                return;
            }
            n = n.wrapping_add(1);
            if !n.is_multiple_of(256) {
                std::hint::spin_loop();
                continue;
            }
            if since.elapsed() < SPIN {
                continue;
            }
            s.sleeping.store(true, SeqCst);
            if s.work.load(SeqCst) >> 32 == seen && !s.stop.load(SeqCst) {
                std::thread::park();
            }
            s.sleeping.store(false, SeqCst);
            since = Instant::now();
        };
        seen = seq;
        // Read after seeing `seq` (Acquire); if the job has moved on, the
        // claim below fails and these are not used.
        let (call, ctx) = (s.call.load(Relaxed), s.ctx.load(Relaxed));
        while let Some(c) = claim(s, seq) {
            // SAFETY: `call` was stored from a `Call` for this job (the claim
            // succeeded, so the job is current and its `join` waits for us).
            let call: Call = unsafe { std::mem::transmute::<*mut (), Call>(call) };
            let r = catch_unwind(AssertUnwindSafe(|| unsafe { call(ctx, c, 1) }));
            if r.is_err() {
                s.panicked.store(true, Release);
            }
            drop(Done(&s.finished));
        }
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.shared.stop.store(true, SeqCst);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

/// Per-part state (scratch) that a split step hands each part exclusively.
pub struct PerPart<T>([UnsafeCell<T>; 2]);

// SAFETY: part p's cell is only reached through `Exec::run`, which gives it to
// the one thread running as part p.
unsafe impl<T: Send> Sync for PerPart<T> {}

impl<T> PerPart<T> {
    pub fn new(a: T, b: T) -> Self {
        PerPart([UnsafeCell::new(a), UnsafeCell::new(b)])
    }
    /// # Safety
    /// No other reference to part `p` may be live (`Exec::run` hands each
    /// part to the one thread running it).
    #[allow(clippy::mut_from_ref)]
    unsafe fn part(&self, p: usize) -> &mut T {
        unsafe { &mut *self.0[p].get() }
    }
    pub(crate) fn first(&mut self) -> &mut T {
        self.0[0].get_mut()
    }
}

/// A `[tokens][cols]` output that the parts of a split step fill in
/// disjoint column ranges (output rows of a matrix, or heads).
pub(crate) struct SplitOut<'a, T> {
    ptr: *mut T,
    tokens: usize,
    cols: usize,
    _out: std::marker::PhantomData<&'a mut [T]>,
}

// SAFETY: parts write disjoint ranges (the contract of `cols`).
unsafe impl<T: Send> Sync for SplitOut<'_, T> {}

impl<'a, T> SplitOut<'a, T> {
    pub(crate) fn new(out: &'a mut [T], tokens: usize, cols: usize) -> Self {
        assert!(out.len() >= tokens * cols);
        SplitOut {
            ptr: out.as_mut_ptr(),
            tokens,
            cols,
            _out: std::marker::PhantomData,
        }
    }
    /// Columns `c0..c1` of token `t`.
    ///
    /// # Safety
    /// Ranges held at the same time (by the chunks running concurrently, or
    /// by one chunk) must not overlap.
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn cols(&self, t: usize, c0: usize, c1: usize) -> &mut [T] {
        assert!(t < self.tokens && c0 <= c1 && c1 <= self.cols);
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(t * self.cols + c0), c1 - c0) }
    }
}

/// A worker this late with its last chunk (descheduled by the OS, most
/// likely) `STRIKES` times within `BENCH` sends the engine back to one core
/// for `BENCH`: on a loaded machine two cores that wait on each other are
/// slower than one. One late step alone does not (a quiet machine has an
/// interrupt or a steal now and then: 1 in about 20,000 steps here, and a
/// second on one core for each would lose most of the split).
pub const STRIKES: u32 = 3;
pub(crate) const LATE: Duration = Duration::from_micros(250);
pub const BENCH: Duration = Duration::from_secs(1);

/// The kernels and, when the prediction is split, the worker.
pub struct Exec {
    pub kernels: super::kernels::Kernels,
    pub worker: Option<Worker>,
    /// One core until then (the worker was `LATE`).
    benched_until: std::cell::Cell<Option<Instant>>,
    /// Times the engine went back to one core (for summaries).
    late: std::cell::Cell<u64>,
    /// Late steps since `strikes_since`.
    strikes: std::cell::Cell<(u32, Option<Instant>)>,
    /// Never go back to one core (tests that must exercise the split).
    pub(crate) strict: bool,
}

impl Exec {
    pub fn new(kernels: super::kernels::Kernels) -> Exec {
        Exec {
            kernels,
            worker: None,
            benched_until: std::cell::Cell::new(None),
            late: std::cell::Cell::new(0),
            strikes: std::cell::Cell::new((0, None)),
            strict: false,
        }
    }

    /// Times the worker was late and the engine went back to one core for a while.
    pub fn late(&self) -> u64 {
        self.late.get()
    }

    /// Runs `f(chunk, chunks, state)` over a step cut into `chunks` pieces,
    /// `state` being the running thread's own: on this thread alone as one
    /// piece when there is no worker, `chunks` is 1 or the worker is benched;
    /// else shared.
    pub fn run<T: Send, F: Fn(usize, usize, &mut T) + Sync>(
        &self,
        chunks: usize,
        per: &mut PerPart<T>,
        f: F,
    ) {
        match &self.worker {
            Some(w) if chunks > 1 && !self.benched() => {
                let per = &*per;
                // SAFETY: part 0 is this thread and part 1 the worker, and
                // each runs one chunk at a time.
                let waited = w.join(chunks, &|c, p| f(c, chunks, unsafe { per.part(p) }));
                if waited > LATE && !self.strict {
                    let now = Instant::now();
                    let n = match self.strikes.get() {
                        (n, Some(t0)) if now.duration_since(t0) < BENCH => n + 1,
                        _ => 1,
                    };
                    let since = if n == 1 {
                        now
                    } else {
                        self.strikes.get().1.unwrap_or(now)
                    };
                    if n >= STRIKES {
                        self.late.set(self.late.get() + 1);
                        self.benched_until.set(Some(now + BENCH));
                        self.strikes.set((0, None));
                    } else {
                        self.strikes.set((n, Some(since)));
                    }
                }
            }
            _ => f(0, 1, per.first()),
        }
    }

    fn benched(&self) -> bool {
        match self.benched_until.get() {
            None => false,
            Some(t) if Instant::now() < t => true,
            Some(_) => {
                self.benched_until.set(None);
                false
            }
        }
    }
}

/// Piece `c` of `chunks` of `0..n`, cut at multiples of `grain` (so pieces
/// do not share the cache lines of their outputs).
pub fn range(n: usize, chunks: usize, c: usize, grain: usize) -> (usize, usize) {
    let cut = |i: usize| ((n * i / chunks).div_ceil(grain) * grain).min(n);
    (cut(c), cut(c + 1))
}
