//! No allocation on the hot path with the robot sink on: the same walk as
//! `no_alloc_outputs.rs`, the wearer's outputs (audio on standby beside the
//! haptics) teed with the robot sink on a Unix socket that a reader drains.
//! (One test per binary: the test harness's own thread allocates while it reports.)

mod common;

use common::counting::{Counting, drive};

use std::io::Read;
use std::os::unix::net::UnixStream;
use std::time::Duration;

use egonav::config::Config;
use egonav::guide::Guide;
use egonav::output::log::MotorLog;
use egonav::output::robot::{RobotConfig, RobotOut, RobotSink};
use egonav::output::wav::WavWriter;
use egonav::output::{AudioRenderer, HapticRenderer, JsonLines, Outputs, Tee};
use egonav::predict::cv::ConstantVelocity;
use egonav::runtime::{Deadline, Pipeline};
use egonav::window::Window;

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn the_robot_sink_allocates_nothing_for_1000_predictions() {
    let cfg = Config::load(std::path::Path::new("firmware-config/default.toml")).unwrap();
    let frames = common::long_walk(540.0, 15);
    let bytes = common::encode(&common::header("no-alloc walk"), &frames);
    drop(frames);
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("robot.sock");
    let robot = RobotSink::open(
        &RobotConfig::default(),
        &RobotOut::Socket(sock.clone()),
        false,
    )
    .unwrap();
    let mut conn = UnixStream::connect(&sock).unwrap();
    // The reader drains into a fixed buffer (allocating nothing while counted).
    let reader = std::thread::spawn(move || {
        let mut buf = vec![0u8; 1 << 16];
        let (mut bytes, mut lines) = (0u64, 0u64);
        while let Ok(n) = conn.read(&mut buf) {
            if n == 0 {
                break;
            }
            bytes += n as u64;
            lines += buf[..n].iter().filter(|&&b| b == b'\n').count() as u64;
        }
        (bytes, lines)
    });
    let outputs = Outputs::new()
        .with_events(JsonLines::new(std::io::sink()))
        .with_haptic(
            HapticRenderer::new(cfg.output.haptic.as_ref().unwrap()),
            MotorLog::new(std::io::sink()),
        )
        .with_audio_standby(
            AudioRenderer::new(16_000, 0.7),
            WavWriter::create(&dir.path().join("walk.wav"), 16_000).unwrap(),
        );
    let mut p = Pipeline::new(
        Window::new(&cfg.window, egonav::frame::MAX_CODE),
        Box::new(ConstantVelocity),
        Guide::with_camera(&cfg.cues, &cfg.camera),
        Tee(outputs, robot),
        Duration::from_millis(33),
        Deadline::Stage,
    );
    let c = drive(&mut p, bytes, &cfg, 20);
    let (_, outs, err) = p.finish();
    assert!(err.is_none(), "{err:?}");
    let Tee(_, robot) = outs;
    let sum = robot.summary().clone();
    drop(robot);
    let (bytes, lines) = reader.join().unwrap();
    assert!(c.predictions >= 1000, "only {} predictions", c.predictions);
    assert!(sum.path_lines >= 1000 && sum.cmd_lines > 7_500, "{sum:?}");
    assert_eq!(
        lines,
        sum.cmd_lines + sum.path_lines - sum.dropped - sum.unsent
    );
    assert!(bytes > 1_000_000, "{bytes} bytes");
    assert_eq!(
        (c.allocs, c.frees),
        (0, 0),
        "allocations / frees on the hot path"
    );
}
