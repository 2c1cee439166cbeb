//! The fault table on every shipped recording: no panic, FAIL where the
//! fault makes the input invalid or stale, within `fail_after_s` of the last
//! good frame, never a directional cue on stale input, and a failing log
//! counted. `docs/faults.md` has the measured figures
//! (`cargo run --release --example fault_table`).

use std::path::Path;

use egonav::config::Config;
use egonav::frame::Frame;
use egonav::frame::codec::RecordingReader;
use egonav::predict::cv::ConstantVelocity;
use egonav::runtime::faults::{TABLE, outcome};

#[test]
fn every_fault_class_on_every_shipped_recording() {
    let cfg = Config::load(Path::new("firmware-config/default.toml")).unwrap();
    let fail_after = f64::from(cfg.cues.fail_after_s);
    let mut checked = 0;
    for name in [
        "corridor.egr",
        "turn.egr",
        "crowd-plaza.egr",
        "crowd-mall-corridor.egr",
    ] {
        let path = Path::new("sim-inputs").join(name);
        let mut r = RecordingReader::open(std::fs::File::open(&path).unwrap()).unwrap();
        let mut f = Frame::empty();
        let mut frames = Vec::new();
        while r.next_frame(&mut f).unwrap() {
            frames.push(f.clone());
        }
        for (spec, must_fail) in TABLE {
            let o = outcome(
                name,
                r.header(),
                &frames,
                spec,
                &cfg,
                Box::new(ConstantVelocity),
            )
            .unwrap();
            let what = format!("{spec} on {name}: {o:?}");
            assert_eq!(
                o.stale_directional_s, 0.0,
                "a direction on stale input: {what}"
            );
            match must_fail {
                Some(true) => {
                    let after = o.fail_after_s.unwrap_or_else(|| panic!("no FAIL: {what}"));
                    assert!(after <= fail_after + 1e-6, "FAIL late: {what}");
                }
                Some(false) => assert!(
                    o.fail_after_s.is_none_or(|s| s > 3.0),
                    "FAIL for a fault that leaves the input usable: {what}"
                ),
                None => {}
            }
            if spec.starts_with("log-error") {
                assert_eq!(o.output_failures, 1, "{what}");
            }
            if spec.starts_with("reset") || spec == "jump@8:120" {
                assert_eq!(o.clock_resets, 1, "{what}");
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 4 * TABLE.len());
}
