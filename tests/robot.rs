//! The robot sink (docs/robot.md): its lines on shipped recordings (base
//! frame, units, the steering law, zero on STOP), zero velocity within
//! `[input] max_gap_ms` of the last accepted frame in a live run whose
//! frames stop, readers that lag or are absent, and its config keys.

use std::fs::{self, File};
use std::io::{BufReader, Read};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::Path;
use std::process::Command;
use std::sync::Arc;
use std::time::Duration;

use egonav::config::Config;
use egonav::frame::Frame;
use egonav::frame::codec::{RecordingReader, RecordingWriter};
use egonav::guide::Guide;
use egonav::output::robot::{self, RobotConfig, RobotOut, RobotSink};
use egonav::output::{CueSink, JsonLines, Tee};
use egonav::predict::cv::ConstantVelocity;
use egonav::runtime::{self, Clock, Mode, MonotonicClock, Source};

/// One robot line, parsed.
#[derive(Debug, Clone)]
struct Line {
    t_us: u64,
    kind: String,
    frame: String,
    state: String,
    linear: f64,
    angular: f64,
    reason: String,
    /// Velocity lines: the live bearing steered by (null when zero).
    bearing: Option<f64>,
    waypoints: Vec<[f64; 2]>,
}

fn field<'a>(l: &'a str, key: &str) -> &'a str {
    let pat = format!("\"{key}\":");
    let rest = &l[l.find(&pat).unwrap_or_else(|| panic!("no {key} in {l}")) + pat.len()..];
    let end = rest.find([',', '}']).unwrap();
    rest[..end].trim_matches('"')
}

fn parse(l: &str) -> Line {
    assert!(
        l.starts_with("{\"t\":") && l.ends_with('}'),
        "not a whole line: {l}"
    );
    let waypoints = match l.find("\"waypoints\":[") {
        Some(i) => {
            let s = &l[i + 13..l.len() - 2];
            s.split("],[")
                .filter(|p| !p.is_empty())
                .map(|p| {
                    let mut xy = p.trim_matches(['[', ']']).split(',');
                    let x = xy.next().unwrap().parse().unwrap();
                    let y = xy.next().unwrap().parse().unwrap();
                    [x, y]
                })
                .collect()
        }
        None => Vec::new(),
    };
    Line {
        t_us: (field(l, "t").parse::<f64>().unwrap() * 1e6).round() as u64,
        kind: field(l, "type").into(),
        frame: field(l, "frame").into(),
        state: field(l, "state").into(),
        linear: field(l, "linear_x").parse().unwrap(),
        angular: field(l, "angular_z").parse().unwrap(),
        reason: field(l, "reason").into(),
        bearing: l
            .contains("\"bearing_deg\":")
            .then(|| field(l, "bearing_deg").parse().ok())
            .flatten(),
        waypoints,
    }
}

fn lines(text: &str) -> Vec<Line> {
    text.lines().map(parse).collect()
}

fn directional(s: &str) -> bool {
    matches!(s, "ON" | "BEAR" | "TURN" | "BACK")
}

#[test]
fn replay_lines_are_in_the_base_frame_follow_the_cue_and_are_zero_on_stop() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = RobotConfig::default();
    for rec in ["corridor", "turn"] {
        let out = dir.path().join(format!("{rec}.robot"));
        let cues = dir.path().join(format!("{rec}.cues"));
        let run = Command::new(env!("CARGO_BIN_EXE_egonav"))
            .args(["replay", &format!("sim-inputs/{rec}.egr"), "--robot-out"])
            .arg(&out)
            .arg("--cues-out")
            .arg(&cues)
            .output()
            .unwrap();
        assert!(run.status.success(), "{run:?}");
        let err = String::from_utf8_lossy(&run.stderr);
        let preds: usize = err
            .split("predictions: ")
            .nth(1)
            .and_then(|s| s.split(' ').next())
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("{err}"));
        assert!(err.contains("robot: "), "{err}");
        assert!(err.contains(" 0 dropped for a lagging reader"), "{err}");
        let ls = lines(&fs::read_to_string(&out).unwrap());
        let cmds: Vec<&Line> = ls.iter().filter(|l| l.kind == "cmd").collect();
        let paths: Vec<&Line> = ls.iter().filter(|l| l.kind == "path").collect();
        // A path line per prediction; a velocity line at least every 100 ms of the walk.
        assert_eq!(paths.len(), preds, "{rec}");
        let span = cmds.last().unwrap().t_us - cmds[0].t_us;
        assert!(
            cmds.len() as u64 >= span / 100_000,
            "{rec}: {} lines",
            cmds.len()
        );
        for w in cmds.windows(2) {
            assert!(w[1].t_us >= w[0].t_us, "{rec}: time runs back: {w:?}");
            assert!(w[1].t_us - w[0].t_us <= 100_000, "{rec}: a gap: {w:?}");
        }
        let mut moving = 0;
        let law = |b: f64| {
            let err = -b.to_radians();
            let w = (f64::from(cfg.angular_gain) * err).clamp(-1.0, 1.0);
            (f64::from(cfg.linear_mps) * err.cos().max(0.0), w)
        };
        // A walk that ends while moving ends with a zero line, and only it.
        let end = ls.iter().filter(|l| l.reason == robot::END).count();
        let last = ls.last().unwrap();
        assert!(
            end == 0 || (end == 1 && last.reason == robot::END),
            "{rec}: {last:?}"
        );
        assert_eq!((last.linear, last.angular), (0.0, 0.0), "{rec}: {last:?}");
        for l in ls.iter().filter(|l| l.reason != robot::END) {
            assert_eq!(l.frame, "base_link");
            assert!(
                (0.0..=f64::from(cfg.linear_mps)).contains(&l.linear),
                "{rec}: {l:?}"
            );
            assert!(
                l.angular.abs() <= f64::from(cfg.max_angular_rps) + 1e-9,
                "{l:?}"
            );
            if directional(&l.state) {
                assert_eq!(l.reason, robot::GUIDE, "{rec}: {l:?}");
                assert!(l.linear > 0.0, "{rec}: {l:?}");
                // The proportional law on the live bearing (positive right, so angular z < 0).
                if l.kind == "cmd" {
                    let (v, w) = law(l.bearing.expect("a moving line has its bearing"));
                    assert!((l.angular - w).abs() < 1e-3, "{rec}: {l:?}, want {w}");
                    assert!((l.linear - v).abs() < 1e-3, "{rec}: {l:?}, want {v}");
                }
                moving += 1;
            } else {
                assert_eq!((l.linear, l.angular), (0.0, 0.0), "{rec}: {l:?}");
                assert_eq!(l.reason, l.state, "{rec}: {l:?}");
                assert!(
                    l.waypoints.is_empty(),
                    "{rec}: waypoints while stopped: {l:?}"
                );
            }
        }
        assert!(moving > 20, "{rec}: {moving} moving lines");
        // At each cue event: STOP is zero at once; a direction steers by the
        // guide's live bearing (smoothed and world-stable, so not the event's
        // to the degree), turning to the cued side.
        let evs = fs::read_to_string(&cues).unwrap();
        let (mut stops, mut sided_cues) = (0, 0);
        for e in evs.lines() {
            let t = (field(e, "t").parse::<f64>().unwrap() * 1e6).round() as u64;
            let state = field(e, "state");
            let l = cmds
                .iter()
                .find(|l| l.t_us == t)
                .unwrap_or_else(|| panic!("{rec}: no velocity line at the cue {e}"));
            assert_eq!(l.state, state, "{rec}: {e}");
            if state == "STOP" {
                assert_eq!((l.linear, l.angular), (0.0, 0.0));
                stops += 1;
            }
            if directional(state) {
                let b: f64 = field(e, "bearing_deg").parse().unwrap();
                if b.abs() > 5.0 {
                    assert_eq!(l.angular < 0.0, b > 0.0, "{rec}: {e}: {l:?}");
                    sided_cues += 1;
                }
            }
        }
        assert!(stops >= 1, "{rec}: no STOP");
        assert!(sided_cues >= 1, "{rec}: no cue to a side");
        // Waypoints: metres ahead at walking pace (0.1-3 m/s over 0.5 s),
        // and on the side the robot turns to (y left, angular z left).
        let mut sided = 0;
        for p in paths.iter().filter(|p| !p.waypoints.is_empty()) {
            let [x, y] = p.waypoints[0];
            assert!((0.05..1.5).contains(&x) && y.abs() < x, "{rec}: {p:?}");
            let last = p.waypoints.last().unwrap();
            assert!(last[0] > x, "{rec}: the path goes forward: {p:?}");
            if p.angular.abs() > 0.3 {
                assert_eq!(last[1] > 0.0, p.angular > 0.0, "{rec}: {p:?}");
                sided += 1;
            }
        }
        if rec == "turn" {
            assert!(sided >= 1, "no turning path checked");
        }
    }
}

/// Frames of corridor.egr up to `until_us`, over a socket at twice real
/// time, then nothing for 1.5 s, then the socket closes: the robot stands
/// within `max_gap_ms` of the last frame, and stays standing.
#[test]
fn frames_that_stop_give_zero_velocity_within_max_gap_of_the_last_frame() {
    let cfg = Config::load(Path::new("firmware-config/default.toml")).unwrap();
    let max_gap_us = u64::from(cfg.input.max_gap_ms) * 1000;
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("camera.sock");
    let listener = UnixListener::bind(&sock).unwrap();
    let mut rec = RecordingReader::open(BufReader::new(
        File::open("sim-inputs/corridor.egr").unwrap(),
    ))
    .unwrap();
    let header = rec.header().clone();
    let mut frames = Vec::new();
    let mut f = Frame::empty();
    while rec.next_frame(&mut f).unwrap() {
        if f.t_us > 7_000_000 {
            break;
        }
        frames.push(f.clone());
    }
    let last_frame = frames.last().unwrap().t_us;
    let feeder = std::thread::spawn(move || {
        let (conn, _) = listener.accept().unwrap();
        let mut w = RecordingWriter::new(conn, &header).unwrap();
        let mut prev = frames[0].t_us;
        for f in &frames {
            std::thread::sleep(Duration::from_micros((f.t_us - prev) / 2));
            prev = f.t_us;
            w.write_frame(f).unwrap();
            w.flush().unwrap();
        }
        std::thread::sleep(Duration::from_millis(1500));
    });
    let out = dir.path().join("robot.jsonl");
    let rcfg = RobotConfig::default();
    let robot = RobotSink::open(&rcfg, &RobotOut::File(out.clone()), false).unwrap();
    let reader = RecordingReader::open(Source::Socket(sock).open().unwrap()).unwrap();
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::default());
    let (report, sink) = runtime::run(
        reader,
        "socket".into(),
        &cfg,
        Box::new(ConstantVelocity),
        Tee(JsonLines::new(Vec::new()), robot),
        clock,
        Mode::Live,
    );
    feeder.join().unwrap();
    let Tee(_, robot) = sink;
    assert_eq!(robot.summary().dropped, 0);
    assert_eq!(report.ingest.rejected, 0);
    let cmds: Vec<Line> = lines(&fs::read_to_string(&out).unwrap())
        .into_iter()
        .filter(|l| l.kind == "cmd")
        .collect();
    let last_moving = cmds
        .iter()
        .rfind(|l| l.linear > 0.0)
        .expect("the robot never moved");
    assert!(
        last_moving.t_us <= last_frame + u64::from(rcfg.stale_ms) * 1000,
        "moved {} µs after the last frame",
        last_moving.t_us - last_frame
    );
    let first_zero = cmds
        .iter()
        .find(|l| l.t_us > last_moving.t_us)
        .expect("no line after the robot last moved");
    assert_eq!((first_zero.linear, first_zero.angular), (0.0, 0.0));
    let after = first_zero.t_us.saturating_sub(last_frame);
    assert!(
        after <= max_gap_us,
        "first zero {after} µs after the last frame (max_gap {max_gap_us} µs): {first_zero:?}"
    );
    // Time goes on without frames: a line every tick, zero from the first zero on.
    let late: Vec<&Line> = cmds.iter().filter(|l| l.t_us > last_frame).collect();
    assert!(
        late.iter()
            .filter(|l| l.t_us >= first_zero.t_us)
            .all(|l| l.linear == 0.0 && l.angular == 0.0)
    );
    let in_second = late
        .iter()
        .filter(|l| l.t_us <= last_frame + 1_000_000)
        .count();
    assert!(
        in_second >= 10,
        "{in_second} lines in the second after the frames stopped"
    );
    assert!(late.iter().any(|l| l.reason == robot::STALE), "{late:?}");
    eprintln!(
        "last frame {:.3} s, last moving line {:.3} s, first zero {:.3} s ({} ms after, {}), {in_second} zero lines in the next second",
        last_frame as f64 / 1e6,
        last_moving.t_us as f64 / 1e6,
        first_zero.t_us as f64 / 1e6,
        after / 1000,
        first_zero.reason
    );
}

/// Counts whole lines read from `s` until EOF.
fn read_all(mut s: UnixStream) -> Vec<Line> {
    let mut buf = Vec::new();
    s.read_to_end(&mut buf).unwrap();
    let text = String::from_utf8(buf).unwrap();
    // A line the sink was writing when it closed may end half-way.
    let whole = &text[..text.rfind('\n').map_or(0, |i| i + 1)];
    lines(whole)
}

#[test]
fn a_lagging_reader_loses_whole_lines_and_blocks_no_one() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("robot.sock");
    let cfg = RobotConfig::default();
    let mut sink = RobotSink::open(&cfg, &RobotOut::Socket(sock.clone()), false).unwrap();
    let guide = Guide::new(
        &Config::load(Path::new("firmware-config/default.toml"))
            .unwrap()
            .cues,
    );
    let step = 50_000u64;
    // No reader: lines go nowhere, nothing waits.
    for k in 0..100 {
        sink.advance(k * step, &guide).unwrap();
    }
    let fast = UnixStream::connect(&sock).unwrap();
    let slow = UnixStream::connect(&sock).unwrap();
    let gone = UnixStream::connect(&sock).unwrap();
    let reader = std::thread::spawn(move || read_all(fast));
    sink.advance(100 * step, &guide).unwrap();
    drop(gone);
    let start = std::time::Instant::now();
    // 30,000 lines (about 4 MB): far beyond the slow reader's socket and buffer.
    let n = 30_000u64;
    for k in 1..n {
        sink.advance((100 + k) * step, &guide).unwrap();
        if k % 200 == 0 {
            // Let the fast reader's thread run on a loaded machine.
            std::thread::yield_now();
        }
    }
    let took = start.elapsed();
    sink.flush().unwrap();
    let sum = sink.summary().clone();
    drop(sink);
    assert!(!sock.exists(), "the socket is removed at the end");
    let got_fast = reader.join().unwrap();
    let got_slow = read_all(slow);
    assert_eq!(sum.readers, 3);
    assert_eq!(sum.gone, 1, "{sum:?}");
    assert_eq!(sum.cmd_lines, 100 + n);
    assert!(sum.dropped > 0, "{sum:?}");
    assert!((got_slow.len() as u64) < n, "{} lines", got_slow.len());
    // Every line each reader was given arrived whole, in order, or was counted.
    let given = 2 * n;
    assert_eq!(
        got_fast.len() as u64 + got_slow.len() as u64 + sum.dropped + sum.unsent,
        given,
        "{sum:?}"
    );
    for got in [&got_fast, &got_slow] {
        for w in got.windows(2) {
            assert!(w[1].t_us > w[0].t_us);
        }
    }
    eprintln!(
        "{n} lines in {took:?}: fast reader {}, slow reader {}, dropped {}, unsent {}",
        got_fast.len(),
        got_slow.len(),
        sum.dropped,
        sum.unsent
    );
}

#[test]
fn a_reader_beyond_the_fourth_is_closed_at_once_and_a_run_ending_while_moving_ends_at_zero() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("robot.sock");
    let cfg = Config::load(Path::new("firmware-config/default.toml")).unwrap();
    let mut sink = RobotSink::open(
        &RobotConfig::default(),
        &RobotOut::Socket(sock.clone()),
        false,
    )
    .unwrap();
    let readers: Vec<_> = (0..=robot::MAX_READERS)
        .map(|_| {
            let c = UnixStream::connect(&sock).unwrap();
            std::thread::spawn(move || read_all(c))
        })
        .collect();
    // A guide in ON: a straight walk and a prediction along it.
    let rec = RecordingReader::open(BufReader::new(
        File::open("sim-inputs/corridor.egr").unwrap(),
    ))
    .unwrap();
    let (report, sink_back) = runtime::run(
        rec,
        "corridor".into(),
        &cfg,
        Box::new(ConstantVelocity),
        std::mem::replace(
            &mut sink,
            RobotSink::open(
                &RobotConfig::default(),
                &RobotOut::File(dir.path().join("x")),
                false,
            )
            .unwrap(),
        ),
        Arc::new(egonav::runtime::VirtualClock::default()),
        Mode::Replay,
    );
    assert!(report.sink_error.is_none());
    let sum = sink_back.summary().clone();
    drop(sink_back);
    assert_eq!(
        (sum.readers, sum.refused),
        (robot::MAX_READERS as u64, 1),
        "{sum:?}"
    );
    assert_eq!((sum.dropped, sum.unsent), (0, 0), "{sum:?}");
    let got: Vec<Vec<Line>> = readers.into_iter().map(|r| r.join().unwrap()).collect();
    assert_eq!(
        got.iter().filter(|g| g.is_empty()).count(),
        1,
        "one reader refused"
    );
    for g in got.iter().filter(|g| !g.is_empty()) {
        // corridor.egr ends in ON: the last line stops the robot.
        let last = g.last().unwrap();
        assert_eq!(
            (last.linear, last.angular, last.reason.as_str()),
            (0.0, 0.0, robot::END)
        );
        assert!(g[g.len() - 2].linear > 0.0, "{:?}", &g[g.len() - 2]);
    }
}

#[test]
fn the_steering_law_turns_toward_the_bearing_within_its_limits() {
    let cfg = RobotConfig::default();
    let c = robot::steer(&cfg, 20.0);
    assert!(c.angular_z < 0.0, "a bearing to the right turns clockwise");
    assert!((c.angular_z - (-1.5 * 20f32.to_radians())).abs() < 1e-6);
    assert!((c.linear_x - 0.5 * 20f32.to_radians().cos()).abs() < 1e-6);
    let c = robot::steer(&cfg, -60.0);
    assert_eq!(c.angular_z, cfg.max_angular_rps, "clamped");
    assert!(c.linear_x < 0.5 * 0.51, "slower while turning");
    let c = robot::steer(&cfg, 150.0);
    assert_eq!(c.linear_x, 0.0, "turning back is on the spot");
    assert_eq!(c.angular_z, -cfg.max_angular_rps);
}

#[test]
fn robot_section_parses_and_names_bad_keys() {
    let base = fs::read_to_string("firmware-config/default.toml").unwrap();
    let text = format!(
        "{base}\n[output.robot]\nout = \"stdout\"\nlinear_mps = 0.8\nframe = \"base_footprint\"\n"
    );
    let cfg = Config::parse(&text, Path::new("x.toml")).unwrap();
    let r = cfg.output.robot.unwrap();
    assert_eq!((r.out.as_str(), r.linear_mps), ("stdout", 0.8));
    assert_eq!(r.cmd_hz, 20.0);
    for (extra, key) in [
        ("cmd_hz = 0.0", "output.robot.cmd_hz"),
        ("linear_mps = -1.0", "output.robot.linear_mps"),
        ("max_angular_rps = 9.0", "output.robot.max_angular_rps"),
        ("angular_gain = 0.0", "output.robot.angular_gain"),
        ("frame = \"base link\"", "output.robot.frame"),
        ("out = \"\"", "output.robot.out"),
        // Must leave 100 ms below [input] max_gap_ms (500).
        ("stale_ms = 450", "output.robot.stale_ms"),
        ("speed = 1.0", "output.robot.speed"),
    ] {
        let e = Config::parse(
            &format!("{base}\n[output.robot]\n{extra}\n"),
            Path::new("x.toml"),
        )
        .unwrap_err();
        assert_eq!(e.key, key, "{e}");
        assert_eq!(e.to_string().lines().count(), 1, "{e}");
    }
}

#[test]
fn a_robot_on_stdout_needs_the_cue_log_elsewhere_and_a_file_in_the_way_is_kept() {
    let dir = tempfile::tempdir().unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_egonav"))
        .args(["replay", "sim-inputs/corridor.egr", "--robot-out", "stdout"])
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2), "{run:?}");
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("--cues-out"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    let cues = dir.path().join("cues.jsonl");
    let run = Command::new(env!("CARGO_BIN_EXE_egonav"))
        .args(["replay", "sim-inputs/corridor.egr", "--robot-out", "stdout"])
        .arg("--cues-out")
        .arg(&cues)
        .output()
        .unwrap();
    assert!(run.status.success(), "{run:?}");
    let ls = lines(&String::from_utf8(run.stdout).unwrap());
    assert!(ls.iter().any(|l| l.kind == "path") && ls.len() > 100);
    // A regular file where the socket should be is not replaced.
    let plain = dir.path().join("not-a-socket");
    fs::write(&plain, "keep").unwrap();
    let e = RobotSink::open(
        &RobotConfig::default(),
        &RobotOut::Socket(plain.clone()),
        false,
    )
    .err()
    .unwrap();
    assert!(e.contains("not a socket"), "{e}");
    assert_eq!(fs::read_to_string(&plain).unwrap(), "keep");
}

/// `egonav run` with `[output.robot] out = "stdout"`: frames of corridor.egr
/// paced into stdin, then a second without frames, then EOF. The lines come
/// on stdout (the cue log in its file), moving first, zero at the end.
#[test]
fn egonav_run_sends_the_robot_lines_the_profile_asks_for() {
    use std::process::Stdio;
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("cfg.toml");
    let text = fs::read_to_string("firmware-config/default.toml")
        .unwrap()
        .replace(
            "path = \"../models/cxa-int8.egm\"",
            &format!(
                "path = \"{}/models/cxa-int8.egm\"",
                env!("CARGO_MANIFEST_DIR")
            ),
        );
    fs::write(&cfg, format!("{text}\n[output.robot]\nout = \"stdout\"\n")).unwrap();
    let cues = dir.path().join("cues.jsonl");
    let mut child = Command::new(env!("CARGO_BIN_EXE_egonav"))
        .args(["run", "--input", "-", "--config"])
        .arg(&cfg)
        .arg("--cues-out")
        .arg(&cues)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let feeder = std::thread::spawn(move || {
        let mut rec = RecordingReader::open(BufReader::new(
            File::open("sim-inputs/corridor.egr").unwrap(),
        ))
        .unwrap();
        let header = rec.header().clone();
        let mut w = RecordingWriter::new(&mut stdin, &header).unwrap();
        let mut f = Frame::empty();
        let mut prev = None;
        while rec.next_frame(&mut f).unwrap() && f.t_us <= 7_000_000 {
            std::thread::sleep(Duration::from_micros((f.t_us - prev.unwrap_or(f.t_us)) / 2));
            prev = Some(f.t_us);
            w.write_frame(&f).unwrap();
            w.flush().unwrap();
        }
        std::thread::sleep(Duration::from_secs(1));
        prev.unwrap()
    });
    let last_frame = feeder.join().unwrap();
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("robot: ") && err.contains("lines to stdout"),
        "{err}"
    );
    let ls = lines(&String::from_utf8(out.stdout).unwrap());
    assert!(ls.iter().any(|l| l.kind == "path"), "{err}");
    assert!(ls.iter().any(|l| l.linear > 0.0), "never moved: {err}");
    let last = ls.iter().rfind(|l| l.kind == "cmd").unwrap();
    assert!(last.t_us > last_frame + 500_000, "{last:?}");
    assert_eq!((last.linear, last.angular), (0.0, 0.0), "{last:?}");
    assert!(
        fs::read_to_string(&cues)
            .unwrap()
            .contains("\"state\":\"ON\"")
    );
}

/// The wearer's pause reaches the robot: from the pause to the resume every
/// velocity line is zero (the reason "paused" where the guide itself gives
/// a direction), and the robot moves before the pause and again after the
/// resume (a replay with `--controls`, times from the first frame).
#[test]
fn a_pause_stands_the_robot_until_the_resume() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("corridor.robot");
    let controls = dir.path().join("controls.txt");
    fs::write(&controls, "6.0 pause\n9.0 resume\n").unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_egonav"))
        .args(["replay", "sim-inputs/corridor.egr", "--robot-out"])
        .arg(&out)
        .arg("--cues-out")
        .arg(dir.path().join("cues"))
        .arg("--controls")
        .arg(&controls)
        .output()
        .unwrap();
    assert!(run.status.success(), "{run:?}");
    let ls = lines(&fs::read_to_string(&out).unwrap());
    let cmds: Vec<&Line> = ls.iter().filter(|l| l.kind == "cmd").collect();
    let t0 = ls[0].t_us;
    let during: Vec<&&Line> = cmds
        .iter()
        .filter(|l| l.t_us > t0 + 6_000_000 && l.t_us < t0 + 9_000_000)
        .collect();
    assert!(during.len() >= 20, "{} lines while paused", during.len());
    for l in &during {
        assert!(l.linear == 0.0 && l.angular == 0.0, "{l:?}");
        assert!(
            l.reason == robot::PAUSED || !directional(&l.state),
            "a direction while paused: {l:?}"
        );
    }
    assert!(
        during.iter().any(|l| l.reason == robot::PAUSED),
        "no line says paused"
    );
    let moving = |from: u64, to: u64| {
        cmds.iter()
            .any(|l| l.t_us >= t0 + from && l.t_us < t0 + to && l.linear > 0.0)
    };
    assert!(
        moving(0, 6_000_000),
        "the robot never moved before the pause"
    );
    assert!(
        moving(9_000_000, u64::MAX / 2),
        "the robot never moved after the resume"
    );
}
