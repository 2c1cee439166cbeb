//! egonav as a systemd service: log levels as journal prefixes when stderr is
//! the journal's stream, and plain `egonav: ...` lines anywhere else.

use std::fs::File;
use std::io::Read;
use std::os::unix::fs::MetadataExt;
use std::process::{Command, Stdio};

/// Runs `egonav ARGS` with stderr on a pipe whose `DEVICE:INODE` goes into
/// `JOURNAL_STREAM` (or a wrong one), as systemd does for a service.
fn stderr_as_service(args: &[&str], right_stream: bool) -> String {
    let (mut reader, writer) = std::io::pipe().unwrap();
    let meta = File::from(std::os::fd::OwnedFd::from(writer.try_clone().unwrap()))
        .metadata()
        .unwrap();
    let ino = if right_stream {
        meta.ino()
    } else {
        meta.ino() + 1
    };
    let mut child = Command::new(env!("CARGO_BIN_EXE_egonav"))
        .args(args)
        .env("JOURNAL_STREAM", format!("{}:{ino}", meta.dev()))
        .stdout(Stdio::null())
        .stderr(writer)
        .spawn()
        .unwrap();
    let mut err = String::new();
    reader.read_to_string(&mut err).unwrap();
    child.wait().unwrap();
    err
}

#[test]
fn lines_carry_their_level_for_the_journal_when_stderr_is_its_stream() {
    let args = [
        "replay",
        "no/such.egr",
        "--config",
        "firmware-config/default.toml",
    ];
    let err = stderr_as_service(&args, true);
    let line = err.lines().next().unwrap_or("");
    // An unusable input is an error (3), and the journal names the program.
    assert!(line.starts_with("<3>no/such.egr"), "{err}");
    // The same run with stderr redirected elsewhere (a stale JOURNAL_STREAM) stays plain.
    let plain = stderr_as_service(&args, false);
    assert!(plain.starts_with("egonav: no/such.egr"), "{plain}");
    let o = Command::new(env!("CARGO_BIN_EXE_egonav"))
        .args(args)
        .env_remove("JOURNAL_STREAM")
        .output()
        .unwrap();
    assert_eq!(String::from_utf8_lossy(&o.stderr), plain);
}

#[test]
fn a_warning_is_level_4_and_the_summary_stays_unprefixed() {
    // A goals file with a line that does not parse: one warning, the run goes on.
    let dir = tempfile::tempdir().unwrap();
    let goals = dir.path().join("goals.txt");
    std::fs::write(&goals, "north\n30 5\n").unwrap();
    let args = [
        "replay",
        "sim-inputs/corridor.egr",
        "--goals",
        goals.to_str().unwrap(),
    ];
    let err = stderr_as_service(&args, true);
    let warning = err.lines().find(|l| l.contains("goals.txt: line 1"));
    assert!(warning.is_some_and(|l| l.starts_with("<4>")), "{err}");
    // The summary is not a log line: no level, the journal's default (info).
    assert!(
        err.lines().any(|l| l.starts_with("egonav summary: ")),
        "{err}"
    );
}

// ---- systemd notify: READY and the watchdog's pings ----

use std::os::unix::net::{UnixDatagram, UnixListener};
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use egonav::frame::Frame;
use egonav::frame::codec::{RecordingReader, RecordingWriter};
use egonav::runtime::notify::Notifier;
use egonav::runtime::{Clock, Heartbeat, Stage, VirtualClock, Watchdog};

/// The next datagram within `wait`, as text; None when none came.
fn next_msg(sock: &UnixDatagram, wait: Duration) -> Option<String> {
    sock.set_read_timeout(Some(wait)).unwrap();
    let mut buf = [0u8; 64];
    match sock.recv(&mut buf) {
        Ok(n) => Some(String::from_utf8_lossy(&buf[..n]).into_owned()),
        Err(e)
            if matches!(
                e.kind(),
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
            ) =>
        {
            None
        }
        Err(e) => panic!("{e}"),
    }
}

/// Long enough for the watchdog thread (polling every 10 ms) to act, even on a loaded machine.
const ACT: Duration = Duration::from_millis(1500);
/// How long to watch for a datagram that must not come.
const QUIET: Duration = Duration::from_millis(150);

#[test]
fn the_watchdog_says_ready_then_pings_at_half_the_timeout_only_while_no_stage_stalls() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("notify.sock");
    let manager = UnixDatagram::bind(&path).unwrap();
    // systemd's WatchdogSec=200ms: a ping every 100 ms, on the run's clock.
    let n = Notifier::connect(path.as_os_str(), Some(Duration::from_millis(200))).unwrap();
    assert_eq!(n.ping_every(), Some(Duration::from_millis(100)));
    let beat = Arc::new(Heartbeat::default());
    let clock = Arc::new(VirtualClock::default());
    let limit = Duration::from_millis(40);
    let _dog = Watchdog::start(beat.clone(), limit, clock.clone(), None, Some(n));
    // Not READY (nor pinging) before the stages are up.
    clock.advance(Duration::from_millis(500));
    assert_eq!(next_msg(&manager, QUIET), None);
    beat.set_running();
    assert_eq!(next_msg(&manager, ACT).as_deref(), Some("READY=1"));
    assert_eq!(next_msg(&manager, ACT).as_deref(), Some("WATCHDOG=1"));
    // The next one at the period on the run's clock, not before.
    clock.advance(Duration::from_millis(99));
    assert_eq!(next_msg(&manager, QUIET), None);
    clock.advance(Duration::from_millis(1));
    assert_eq!(next_msg(&manager, ACT).as_deref(), Some("WATCHDOG=1"));
    // A stage stuck past the stall limit: no ping, however long it stays stuck.
    beat.busy(Stage::Predict, clock.now());
    clock.advance(Duration::from_millis(50));
    let t0 = Instant::now();
    while beat.stalls(Stage::Predict) == 0 && t0.elapsed() < ACT {
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(beat.stalls(Stage::Predict), 1);
    for _ in 0..3 {
        clock.advance(Duration::from_millis(100));
        assert_eq!(next_msg(&manager, QUIET), None);
    }
    // The stage moves again: the pings resume at once.
    beat.idle(Stage::Predict, clock.now());
    assert_eq!(next_msg(&manager, ACT).as_deref(), Some("WATCHDOG=1"));
    // The ingest stage stuck counts the same.
    beat.busy(Stage::Ingest, clock.now());
    clock.advance(Duration::from_millis(150));
    assert_eq!(next_msg(&manager, QUIET), None);
    beat.idle(Stage::Ingest, clock.now());
    assert_eq!(next_msg(&manager, ACT).as_deref(), Some("WATCHDOG=1"));
    // No safety output left: the pings stop for good (systemd restarts the service).
    beat.set_outputs_lost();
    for _ in 0..3 {
        clock.advance(Duration::from_millis(100));
        assert_eq!(next_msg(&manager, QUIET), None);
    }
}

#[test]
fn without_a_watchdog_timeout_only_ready_is_said() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("notify.sock");
    let manager = UnixDatagram::bind(&path).unwrap();
    let n = Notifier::connect(path.as_os_str(), None).unwrap();
    assert_eq!(n.ping_every(), None);
    let beat = Arc::new(Heartbeat::default());
    let clock = Arc::new(VirtualClock::default());
    let _dog = Watchdog::start(
        beat.clone(),
        Duration::from_millis(40),
        clock.clone(),
        None,
        Some(n),
    );
    beat.set_running();
    assert_eq!(next_msg(&manager, ACT).as_deref(), Some("READY=1"));
    clock.advance(Duration::from_secs(10));
    assert_eq!(next_msg(&manager, QUIET), None);
}

#[test]
fn the_notify_socket_may_be_abstract_and_must_be_absolute() {
    use std::os::linux::net::SocketAddrExt;
    let name = format!("egonav-test-{}", std::process::id());
    let addr = std::os::unix::net::SocketAddr::from_abstract_name(name.as_bytes()).unwrap();
    let manager = UnixDatagram::bind_addr(&addr).unwrap();
    let n = Notifier::connect(format!("@{name}").as_ref(), None).unwrap();
    n.ready().unwrap();
    assert_eq!(next_msg(&manager, ACT).as_deref(), Some("READY=1"));
    for bad in ["", "relative/notify.sock"] {
        assert!(Notifier::connect(bad.as_ref(), None).is_err(), "{bad:?}");
    }
    // Nothing listening there.
    let dir = tempfile::tempdir().unwrap();
    assert!(Notifier::connect(dir.path().join("none").as_os_str(), None).is_err());
}

/// The default profile, its model named absolutely, giving up 0.5 s after the camera stops.
fn live_profile(dir: &Path) -> std::path::PathBuf {
    let cfg = dir.join("cfg.toml");
    let text = std::fs::read_to_string("firmware-config/default.toml")
        .unwrap()
        .replace(
            "path = \"../models/cxa-int8.egm\"",
            &format!(
                "path = \"{}/models/cxa-int8.egm\"",
                env!("CARGO_MANIFEST_DIR")
            ),
        )
        .replace(
            "quaternion_tolerance = 0.01",
            "quaternion_tolerance = 0.01\nreconnect_give_up_s = 0.5",
        );
    std::fs::write(&cfg, text).unwrap();
    cfg
}

/// Serves `secs` of the corridor recording on `listener` at its recorded rate.
fn serve_corridor(listener: UnixListener, secs: f32) {
    let mut r = RecordingReader::open(File::open("sim-inputs/corridor.egr").unwrap()).unwrap();
    let header = r.header().clone();
    let (conn, _) = listener.accept().unwrap();
    let mut w = RecordingWriter::new(conn, &header).unwrap();
    let mut f = Frame::empty();
    let start = Instant::now();
    let mut t0 = None;
    while r.next_frame(&mut f).unwrap() {
        let t = Duration::from_micros(f.t_us - *t0.get_or_insert(f.t_us));
        if t.as_secs_f32() > secs {
            break;
        }
        if let Some(wait) = t.checked_sub(start.elapsed()) {
            std::thread::sleep(wait);
        }
        if w.write_frame(&f).and_then(|_| w.flush()).is_err() {
            break;
        }
    }
}

/// `egonav run` on a socket fed for `secs` with the notify socket and
/// `env`; the datagrams it sent, each with when it came.
fn live_run_messages(env: &[(&str, &str)], secs: f32) -> (Vec<(Instant, String)>, String) {
    let dir = tempfile::tempdir().unwrap();
    let notify = dir.path().join("notify.sock");
    let manager = UnixDatagram::bind(&notify).unwrap();
    let sock = dir.path().join("camera.sock");
    let listener = UnixListener::bind(&sock).unwrap();
    let cfg = live_profile(dir.path());
    let feeder = std::thread::spawn(move || serve_corridor(listener, secs));
    let child = Command::new(env!("CARGO_BIN_EXE_egonav"))
        .args([
            "run",
            "--input",
            sock.to_str().unwrap(),
            "--config",
            cfg.to_str().unwrap(),
        ])
        .env("NOTIFY_SOCKET", &notify)
        .envs(env.iter().copied())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut got = Vec::new();
    let deadline = Instant::now() + Duration::from_secs_f32(secs + 20.0);
    while let Some(m) = next_msg(&manager, Duration::from_secs(3)) {
        got.push((Instant::now(), m));
        assert!(Instant::now() < deadline, "{got:?}");
    }
    feeder.join().unwrap();
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{err}");
    (got, err)
}

#[test]
fn a_live_run_under_systemd_says_ready_and_pings_at_half_watchdog_usec() {
    // WatchdogSec=0.3 s: pings every 150 ms while the camera streams for 3 s.
    let (got, err) = live_run_messages(&[("WATCHDOG_USEC", "300000")], 3.0);
    let texts: Vec<&str> = got.iter().map(|(_, m)| m.as_str()).collect();
    assert_eq!(texts.first(), Some(&"READY=1"), "{texts:?}\n{err}");
    assert!(texts[1..].iter().all(|&m| m == "WATCHDOG=1"), "{texts:?}");
    let pings: Vec<Instant> = got[1..].iter().map(|(t, _)| *t).collect();
    let mut gaps: Vec<f32> = pings
        .windows(2)
        .map(|w| (w[1] - w[0]).as_secs_f32())
        .collect();
    gaps.sort_by(f32::total_cmp);
    // 3 s of stream and the 0.5 s give-up: about 23 pings; never faster than the period.
    assert!(pings.len() >= 12, "{} pings: {gaps:?}", pings.len());
    assert!(gaps[0] >= 0.13, "{gaps:?}");
    let median = gaps[gaps.len() / 2];
    eprintln!(
        "{} pings, gaps {:.3} to {:.3} s, median {median:.3} s",
        pings.len(),
        gaps[0],
        gaps[gaps.len() - 1]
    );
    assert!((0.14..0.2).contains(&median), "median {median} s: {gaps:?}");
}

#[test]
fn a_watchdog_meant_for_another_process_or_a_replay_is_not_pinged() {
    // WATCHDOG_PID names another process (systemd's NotifyAccess=all case): READY only.
    let (got, err) = live_run_messages(&[("WATCHDOG_USEC", "300000"), ("WATCHDOG_PID", "1")], 1.0);
    let texts: Vec<&str> = got.iter().map(|(_, m)| m.as_str()).collect();
    assert_eq!(texts, ["READY=1"], "{err}");
    // A replay is not a service's run: nothing is said.
    let dir = tempfile::tempdir().unwrap();
    let notify = dir.path().join("notify.sock");
    let manager = UnixDatagram::bind(&notify).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_egonav"))
        .args(["replay", "sim-inputs/corridor.egr", "--realtime"])
        .env("NOTIFY_SOCKET", &notify)
        .env("WATCHDOG_USEC", "300000")
        .output()
        .unwrap();
    assert!(o.status.success());
    assert_eq!(next_msg(&manager, QUIET), None);
}

#[test]
fn a_manager_that_reads_nothing_never_blocks_the_watchdog() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("notify.sock");
    let _manager = UnixDatagram::bind(&path).unwrap();
    let n = Notifier::connect(path.as_os_str(), Some(Duration::from_secs(1))).unwrap();
    // Its queue fills; the next ping is refused at once instead of waiting.
    let refused = (0..100_000).find_map(|_| n.ping().err());
    let e = refused.expect("the queue never filled");
    assert_eq!(e.kind(), std::io::ErrorKind::WouldBlock, "{e}");
}

/// A sink whose safety outputs are all gone (`CueSink::alive` false once
/// it has had `after` events, from then on): the runtime tells the
/// heartbeat, and the watchdog's pings stop, so systemd restarts the service.
struct DiesAfter {
    after: usize,
    seen: usize,
    died: Arc<std::sync::Mutex<Option<Instant>>>,
}

impl egonav::output::CueSink for DiesAfter {
    fn emit(&mut self, _: &egonav::guide::CueEvent) -> std::io::Result<()> {
        self.seen += 1;
        if self.seen == self.after {
            *self.died.lock().unwrap() = Some(Instant::now());
        }
        Ok(())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
    fn alive(&self) -> bool {
        self.seen < self.after
    }
}

#[test]
fn a_live_run_whose_outputs_all_fail_stops_pinging() {
    // The datagrams that came, each with when, the events and when the sink died.
    let run = |after: usize| {
        let dir = tempfile::tempdir().unwrap();
        let notify = dir.path().join("notify.sock");
        let manager = UnixDatagram::bind(&notify).unwrap();
        // Read as they come: a datagram socket queues only a few.
        let listen = std::thread::spawn(move || {
            let mut got = Vec::new();
            while let Some(m) = next_msg(&manager, Duration::from_secs(2)) {
                got.push((Instant::now(), m));
            }
            got
        });
        let sock = dir.path().join("camera.sock");
        let listener = UnixListener::bind(&sock).unwrap();
        let feeder = std::thread::spawn(move || serve_corridor(listener, 6.0));
        let stream = std::os::unix::net::UnixStream::connect(&sock).unwrap();
        let reader = RecordingReader::open(stream).unwrap();
        let cfg = egonav::config::Config::load(Path::new("firmware-config/default.toml")).unwrap();
        let n = Notifier::connect(notify.as_os_str(), Some(Duration::from_millis(200))).unwrap();
        let hooks = egonav::runtime::Hooks {
            notify: Some(n),
            ..Default::default()
        };
        let clock: Arc<dyn Clock> = Arc::new(egonav::runtime::MonotonicClock::default());
        let died = Arc::new(std::sync::Mutex::new(None));
        let (_, sink) = egonav::runtime::run_with(
            reader,
            hooks,
            "socket".into(),
            &cfg,
            Box::new(egonav::predict::cv::ConstantVelocity),
            DiesAfter {
                after,
                seen: 0,
                died: died.clone(),
            },
            clock,
            egonav::runtime::Mode::Live,
        );
        feeder.join().unwrap();
        let died = *died.lock().unwrap();
        (listen.join().unwrap(), sink.seen, died)
    };
    let pings = |got: &[(Instant, String)]| got.iter().filter(|(_, m)| m == "WATCHDOG=1").count();
    // Outputs working throughout: READY, then a ping every 100 ms of the 6 s.
    let (ok, seen, _) = run(usize::MAX);
    assert_eq!(ok.first().map(|m| m.1.as_str()), Some("READY=1"), "{ok:?}");
    assert!(seen >= 1, "{seen} events");
    assert!(
        pings(&ok) >= 40,
        "{} pings with working outputs",
        pings(&ok)
    );
    // Gone at the first cue event: pings before it, none after (a ping
    // already on its way at that moment aside), though the run goes on.
    let (lost, _, died) = run(1);
    let died = died.expect("no cue event in 6 s");
    let before = lost
        .iter()
        .filter(|(t, m)| m == "WATCHDOG=1" && *t < died)
        .count();
    let after: Vec<f32> = lost
        .iter()
        .filter(|(t, m)| m == "WATCHDOG=1" && *t >= died)
        .map(|(t, _)| (*t - died).as_secs_f32())
        .collect();
    assert!(
        before >= 1,
        "no ping before the outputs were lost: {lost:?}"
    );
    assert!(
        after.iter().all(|&s| s < 0.15),
        "pings after the outputs were lost, s after: {after:?}"
    );
}
