//! Prints the fault table of `docs/faults.md`: every fault class of
//! `runtime::faults::TABLE` on every shipped recording, replayed with the
//! default profile (constant velocity predicting: FAIL, its timing and
//! recovery do not depend on the predictor).
//!
//! `cargo run --release --example fault_table`

use std::path::Path;

use egonav::config::Config;
use egonav::frame::Frame;
use egonav::frame::codec::RecordingReader;
use egonav::predict::cv::ConstantVelocity;
use egonav::runtime::faults::{TABLE, outcome};

fn main() {
    let cfg = Config::load(Path::new("firmware-config/default.toml")).expect("default profile");
    let mut names: Vec<_> = std::fs::read_dir("sim-inputs")
        .expect("sim-inputs/")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "egr"))
        .collect();
    names.sort();
    println!(
        "| fault | recording | FAIL after the last good frame (s) | guidance back after the fault (s) | directional while stale (s) | rejected | clock resets | outputs failed |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for path in &names {
        let (header, frames) = read(path);
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        for (spec, _) in TABLE {
            let o = outcome(
                &name,
                &header,
                &frames,
                spec,
                &cfg,
                Box::new(ConstantVelocity),
            )
            .expect("fault spec");
            let s = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{v:.3}"));
            println!(
                "| `{spec}` | {name} | {} | {} | {:.3} | {} | {} | {} |",
                s(o.fail_after_s),
                s(o.resumed_after_s),
                o.stale_directional_s,
                o.rejected,
                o.clock_resets,
                o.output_failures
            );
        }
    }
}

fn read(path: &Path) -> (egonav::frame::codec::Header, Vec<Frame>) {
    let mut r =
        RecordingReader::open(std::fs::File::open(path).expect("recording")).expect("header");
    let mut f = Frame::empty();
    let mut frames = Vec::new();
    while r.next_frame(&mut f).expect("frame") {
        frames.push(f.clone());
    }
    (r.header().clone(), frames)
}
