//! A counting global allocator for the allocation-free proofs.
#![allow(dead_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

pub struct Counting;

pub static COUNTING: AtomicBool = AtomicBool::new(false);
pub static ALLOCS: AtomicU64 = AtomicU64::new(0);
pub static FREES: AtomicU64 = AtomicU64::new(0);
/// Set by `count_this_thread_only`: only the marked thread is counted.
static ONE_THREAD: AtomicBool = AtomicBool::new(false);

thread_local! {
    static THIS_THREAD: Cell<bool> = const { Cell::new(false) };
}

/// From now on only the calling thread's allocations count: for a proof
/// about work done on one thread, which the test harness's own threads
/// (waiting on the test, a slow machine's timers) must not disturb.
pub fn count_this_thread_only() {
    THIS_THREAD.with(|t| t.set(true));
    ONE_THREAD.store(true, Ordering::SeqCst);
}

fn counts() -> bool {
    COUNTING.load(Ordering::Relaxed)
        && (!ONE_THREAD.load(Ordering::Relaxed) || THIS_THREAD.try_with(Cell::get).unwrap_or(false))
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if counts() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        if counts() {
            FREES.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if counts() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(p, l, n) }
    }
}

/// Waits (at most 2 s) for 10 ms in which no thread of the process
/// allocates or frees. The test harness runs tests on several threads: one
/// that just ended may still be freeing, and the harness reporting it,
/// while the next one starts to count.
pub fn settle() {
    for _ in 0..200 {
        let (a, f) = (ALLOCS.load(Ordering::SeqCst), FREES.load(Ordering::SeqCst));
        COUNTING.store(true, Ordering::SeqCst);
        std::thread::sleep(std::time::Duration::from_millis(10));
        COUNTING.store(false, Ordering::SeqCst);
        if (ALLOCS.load(Ordering::SeqCst), FREES.load(Ordering::SeqCst)) == (a, f) {
            return;
        }
    }
}

/// What `drive` counted after the warm-up.
pub struct Counted {
    pub allocs: u64,
    pub frees: u64,
    /// Predictions and frames after the warm-up.
    pub predictions: u64,
    pub frames: u64,
}

/// Decodes, validates and runs a recording through the pipeline on this
/// thread, with time passing between frames; from the `warm`-th prediction on,
/// every allocation and free of the process is counted.
pub fn drive<S: egonav::output::CueSink>(
    p: &mut egonav::runtime::Pipeline<S>,
    bytes: Vec<u8>,
    cfg: &egonav::config::Config,
    warm: u64,
) -> Counted {
    use egonav::frame::Frame;
    let mut reader =
        egonav::frame::codec::RecordingReader::open(std::io::Cursor::new(bytes)).unwrap();
    let code_dim = reader.header().code_dim as usize;
    let mut validator =
        egonav::frame::validate::Validator::new(&cfg.camera, &cfg.input).with_code_dim(code_dim);
    let mut frame = Frame::empty();
    let (mut index, mut start, mut frames) = (0u64, None, 0u64);
    while reader.next_frame(&mut frame).expect("valid recording") {
        let q = validator.check(index, &mut frame).expect("valid frame");
        index += 1;
        p.on_frame(&frame, q, std::time::Instant::now());
        p.on_time(frame.t_us + 10_000);
        match start {
            None if p.stats().predictions >= warm => {
                // Warm-up over: from here on nothing may allocate or free.
                start = Some(p.stats().predictions);
                settle();
                ALLOCS.store(0, Ordering::SeqCst);
                FREES.store(0, Ordering::SeqCst);
                COUNTING.store(true, Ordering::SeqCst);
            }
            Some(_) => frames += 1,
            None => {}
        }
    }
    COUNTING.store(false, Ordering::SeqCst);
    Counted {
        allocs: ALLOCS.load(Ordering::SeqCst),
        frees: FREES.load(Ordering::SeqCst),
        predictions: p.stats().predictions - start.expect("warm-up finished"),
        frames,
    }
}

/// A global allocator that counts per thread, always on: for checks on one
/// thread while the test harness's other threads allocate as they please.
pub struct ThreadCounting;

thread_local! {
    static THREAD_ALLOCS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

unsafe impl GlobalAlloc for ThreadCounting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let _ = THREAD_ALLOCS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}

/// Allocations made so far on this thread (with `ThreadCounting` installed).
pub fn thread_allocs() -> u64 {
    THREAD_ALLOCS.with(|c| c.get())
}
