//! The service's per-beat work allocates nothing: a watchdog ping to
//! systemd and a log line, with and without the journal's level prefix.
//! Both run on the calling thread, and only its allocations are counted:
//! on a loaded machine the test harness's own thread, waiting on the test,
//! allocated a few times inside the count (4 allocations in 1 run of 3).

mod common;

use common::counting::{ALLOCS, COUNTING, Counting, FREES, count_this_thread_only, settle};

use std::os::fd::AsRawFd;
use std::os::unix::net::UnixDatagram;
use std::sync::atomic::Ordering;
use std::time::Duration;

use egonav::runtime::notify::Notifier;

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn pings_and_log_lines_allocate_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("notify.sock");
    let manager = UnixDatagram::bind(&path).unwrap();
    let n = Notifier::connect(path.as_os_str(), Some(Duration::from_millis(200))).unwrap();
    // The log lines go to /dev/null for the count (they bypass the harness's capture).
    let null = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/null")
        .unwrap();
    let saved = unsafe { libc::dup(2) };
    assert!(saved >= 0);
    assert_eq!(unsafe { libc::dup2(null.as_raw_fd(), 2) }, 2);
    let mut buf = [0u8; 32];
    let mut pings = 0;
    // Warm-up: stderr's lock and the socket, once each.
    n.ping().unwrap();
    pings += (manager.recv(&mut buf).unwrap() == 10) as u32;
    egonav::log::warning!("warm-up {}", 0);
    count_this_thread_only();
    settle();
    COUNTING.store(true, Ordering::SeqCst);
    for i in 0..1000u32 {
        n.ping().unwrap();
        let got = manager.recv(&mut buf).unwrap();
        pings += (&buf[..got] == b"WATCHDOG=1") as u32;
        egonav::log::set_journal(i % 2 == 0);
        egonav::log::error!("line {i}: stage {} busy {:.1} ms", "predict", 41.5);
        egonav::log::warning!("line {i}");
    }
    COUNTING.store(false, Ordering::SeqCst);
    egonav::log::set_journal(false);
    assert_eq!(unsafe { libc::dup2(saved, 2) }, 2);
    let (allocs, frees) = (ALLOCS.load(Ordering::SeqCst), FREES.load(Ordering::SeqCst));
    assert_eq!(pings, 1001);
    assert_eq!((allocs, frees), (0, 0), "1000 pings and 2000 log lines");
}
