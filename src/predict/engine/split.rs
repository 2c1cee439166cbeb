//! One prediction on two cores: a persistent worker, pinned to the other core
//! and started once, takes part 1 of every split step while the caller runs
//! part 0. It spins briefly between steps (a prediction is a few hundred of
//! them, microseconds apart) and parks between predictions. No step spawns,
//! locks or allocates: a job is a function pointer and a context pointer in
//! a slot, published by a sequence number.

use std::cell::UnsafeCell;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::*};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long the worker spins for the next step before it parks.
const SPIN: Duration = Duration::from_micros(200);

#[derive(Clone, Copy)]
struct Job {
    call: unsafe fn(*const (), usize),
    ctx: *const (),
}

struct Shared {
    /// Jobs posted; the worker runs job `seq` when it sees it change.
    seq: AtomicU64,
    /// Jobs the worker has finished.
    done: AtomicU64,
    job: UnsafeCell<Job>,
    sleeping: AtomicBool,
    stop: AtomicBool,
    panicked: AtomicBool,
}

// SAFETY: `job` is written only by the owner while the worker is idle (done ==
// seq) and read by the worker only after it sees the new `seq` (Acquire after
// the owner's SeqCst store); the context it points to outlives the job
// because `join` waits for `done` before returning.
unsafe impl Sync for Shared {}
unsafe impl Send for Shared {}

/// The other core's worker (see the module doc).
pub struct Worker {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    core: usize,
    pinned: bool,
}

unsafe fn trampoline<F: Fn(usize) + Sync>(ctx: *const (), part: usize) {
    // SAFETY: `ctx` is the `&F` that `join` published and is still waiting on.
    unsafe { (*(ctx as *const F))(part) }
}

fn nop(_: usize) {}

impl Worker {
    /// Starts the worker on `core` (pinning is best effort: `pinned()` says).
    pub fn start(core: usize) -> std::io::Result<Worker> {
        let shared = Arc::new(Shared {
            seq: AtomicU64::new(0),
            done: AtomicU64::new(0),
            job: UnsafeCell::new(Job {
                call: trampoline::<fn(usize)>,
                ctx: std::ptr::null(),
            }),
            sleeping: AtomicBool::new(false),
            stop: AtomicBool::new(false),
            panicked: AtomicBool::new(false),
        });
        let (s, pin) = (shared.clone(), Arc::new(AtomicBool::new(false)));
        let pin2 = pin.clone();
        let thread = std::thread::Builder::new()
            .name("egonav-engine".into())
            .spawn(move || {
                pin2.store(crate::runtime::pin_to(core), SeqCst);
                run(&s)
            })?;
        let mut w = Worker {
            shared,
            thread: Some(thread),
            core,
            pinned: false,
        };
        // One job first: the thread is up and pinned before the first prediction.
        w.join(&nop);
        w.pinned = pin.load(SeqCst);
        Ok(w)
    }

    pub fn core(&self) -> usize {
        self.core
    }
    pub fn pinned(&self) -> bool {
        self.pinned
    }

    /// Runs `f(0)` here and `f(1)` on the worker; returns when both are done.
    /// Panics (after both are done) if the worker's part panicked.
    pub fn join<F: Fn(usize) + Sync>(&self, f: &F) {
        let s = &*self.shared;
        // SAFETY: the worker is idle (every earlier join waited for `done`),
        // so nobody reads the slot while it is written.
        unsafe {
            *s.job.get() = Job {
                call: trampoline::<F>,
                ctx: f as *const F as *const (),
            }
        };
        let seq = s.seq.fetch_add(1, SeqCst) + 1;
        if s.sleeping.load(SeqCst)
            && let Some(t) = &self.thread
        {
            t.thread().unpark();
        }
        // Waits even if part 0 unwinds: the worker may still be reading `f`.
        struct Wait<'a>(&'a Shared, u64);
        impl Drop for Wait<'_> {
            fn drop(&mut self) {
                let mut n = 0u32;
                while self.0.done.load(Acquire) < self.1 {
                    n = n.wrapping_add(1);
                    if n % 1024 == 0 {
                        std::thread::yield_now();
                    } else {
                        std::hint::spin_loop();
                    }
                }
            }
        }
        let wait = Wait(s, seq);
        f(0);
        drop(wait);
        if s.panicked.load(Acquire) {
            panic!("the engine's worker thread panicked");
        }
    }
}

fn run(s: &Shared) {
    let mut seen = 0u64;
    loop {
        let mut since = Instant::now();
        let mut n = 0u32;
        let seq = loop {
            let seq = s.seq.load(Acquire);
            if seq != seen {
                break seq;
            }
            if s.stop.load(Acquire) {
                return;
            }
            n = n.wrapping_add(1);
            if n % 256 != 0 {
                std::hint::spin_loop();
                continue;
            }
            if since.elapsed() < SPIN {
                continue;
            }
            // Park; the owner unparks after posting if it sees `sleeping`
            // (SeqCst on both sides: one of us sees the other's store).
            s.sleeping.store(true, SeqCst);
            if s.seq.load(SeqCst) == seen && !s.stop.load(SeqCst) {
                std::thread::park();
            }
            s.sleeping.store(false, SeqCst);
            since = Instant::now();
        };
        seen = seq;
        // SAFETY: published before `seq` (see `Shared`).
        let job = unsafe { *s.job.get() };
        if !job.ctx.is_null() {
            // SAFETY: `ctx` is live until `done` reaches `seq`.
            let r = catch_unwind(AssertUnwindSafe(|| unsafe { (job.call)(job.ctx, 1) }));
            if r.is_err() {
                s.panicked.store(true, Release);
            }
        }
        s.done.store(seq, Release);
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
// exactly one running part.
unsafe impl<T: Send> Sync for PerPart<T> {}

impl<T> PerPart<T> {
    pub fn new(a: T, b: T) -> Self {
        PerPart([UnsafeCell::new(a), UnsafeCell::new(b)])
    }
    /// SAFETY: no other reference to part `p` may be live.
    unsafe fn part(&self, p: usize) -> &mut T {
        unsafe { &mut *self.0[p].get() }
    }
    pub fn first(&mut self) -> &mut T {
        self.0[0].get_mut()
    }
}

/// A `[tokens][cols]` output that the parts of a split step fill in
/// disjoint column ranges (output rows of a matrix, or heads).
pub struct SplitOut<'a, T> {
    ptr: *mut T,
    tokens: usize,
    cols: usize,
    _out: std::marker::PhantomData<&'a mut [T]>,
}

// SAFETY: parts write disjoint ranges (the contract of `cols`).
unsafe impl<T: Send> Sync for SplitOut<'_, T> {}

impl<'a, T> SplitOut<'a, T> {
    pub fn new(out: &'a mut [T], tokens: usize, cols: usize) -> Self {
        assert!(out.len() >= tokens * cols);
        SplitOut {
            ptr: out.as_mut_ptr(),
            tokens,
            cols,
            _out: std::marker::PhantomData,
        }
    }
    /// Columns `c0..c1` of token `t`.
    /// SAFETY: ranges held by concurrently running parts must not overlap.
    pub unsafe fn cols(&self, t: usize, c0: usize, c1: usize) -> &mut [T] {
        assert!(t < self.tokens && c0 <= c1 && c1 <= self.cols);
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(t * self.cols + c0), c1 - c0) }
    }
}

/// The kernels and, when the prediction is split, the worker.
pub struct Exec {
    pub kernels: super::kernels::Kernels,
    pub worker: Option<Worker>,
}

impl Exec {
    /// Runs `f(part, parts, state)` for each part: on this thread alone
    /// (`parts` 1) unless `split` and a worker is there (`parts` 2).
    pub fn run<T: Send, F: Fn(usize, usize, &mut T) + Sync>(
        &self,
        split: bool,
        per: &mut PerPart<T>,
        f: F,
    ) {
        match &self.worker {
            Some(w) if split => {
                let per = &*per;
                // SAFETY: `join` calls part 0 and part 1 once each.
                w.join(&|p| f(p, 2, unsafe { per.part(p) }));
            }
            _ => f(0, 1, per.first()),
        }
    }
}

/// Part `p` of `parts` of `0..n`, cut at a multiple of `grain` (so parts
/// do not share the cache lines of their outputs).
pub fn range(n: usize, parts: usize, p: usize, grain: usize) -> (usize, usize) {
    if parts == 1 {
        return (0, n);
    }
    let cut = (n / 2).div_ceil(grain) * grain;
    let cut = cut.min(n);
    if p == 0 { (0, cut) } else { (cut, n) }
}
