//! The shipped recordings are what the generator makes, and each one drives the
//! cue machine through the states its scene is about.

use std::path::Path;

use egonav::frame::Camera;
use egonav::sim::scripted::{self, Script};

#[test]
fn shipped_recordings_match_the_generator_byte_for_byte() {
    let cam = Camera::default();
    for s in Script::ALL {
        let path = Path::new("sim-inputs").join(s.file_name());
        let shipped = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let made = scripted::write(s, &cam, Vec::new()).unwrap();
        assert!(
            shipped == made,
            "{} differs from `cargo run --example make_sim_inputs`",
            path.display()
        );
    }
}

#[test]
fn scripted_people_are_tracked_with_persistent_ids_and_valid_boxes() {
    let cam = Camera::default();
    let frames = scripted::frames(Script::Corridor, &cam);
    let with_people = frames.iter().filter(|f| !f.people.is_empty()).count();
    assert!(
        with_people > frames.len() / 2,
        "{with_people} of {} frames see people",
        frames.len()
    );
    for f in &frames {
        for p in &f.people {
            assert!(p.bbox[0] <= p.bbox[2] && p.bbox[1] <= p.bbox[3]);
            assert!(p.center[0] >= 0.0 && p.center[0] < 480.0);
        }
    }
    // The person on the collision course (id 2) grows in the image as they approach.
    let h = |f: &egonav::frame::Frame| {
        f.people
            .iter()
            .find(|p| p.track_id == 2)
            .map(|p| p.bbox[3] - p.bbox[1])
    };
    let early = frames.iter().find_map(h).unwrap();
    let late = frames
        .iter()
        .take(15 * 8)
        .filter_map(h)
        .next_back()
        .unwrap();
    assert!(late > 2.0 * early, "box height {early} -> {late}");
}
