//! Frame validation: one test per error and flag, each checking the kind and
//! that the message names the frame and the field; plus garbage never panics.

mod common;

use std::fmt::Write as _;

use egonav::frame::validate::{ErrorKind, Field, FrameError, InputConfig, Quality, Validator};
use egonav::frame::{
    Camera, Frame, KEYPOINTS, Keypoint, MAX_PEOPLE, Person, Scene, SceneMap, TrackState, WearerPose,
};
use proptest::prelude::*;

// Counts allocations per thread, to check the per-frame path does not allocate.
#[global_allocator]
static GLOBAL: common::counting::ThreadCounting = common::counting::ThreadCounting;

fn allocs() -> u64 {
    common::counting::thread_allocs()
}

fn pose() -> WearerPose {
    WearerPose {
        position: [0.0, 0.0, 0.0],
        orientation: [0.0, 0.0, 0.0, 1.0],
        state: TrackState::Tracking,
    }
}

fn person(track_id: u32) -> Person {
    let mut keypoints = [Keypoint {
        x: 0.0,
        y: 0.0,
        conf: 0.0,
    }; KEYPOINTS];
    for (k, kp) in keypoints.iter_mut().enumerate() {
        *kp = Keypoint {
            x: 120.0 + k as f32,
            y: 60.0 + 5.0 * k as f32,
            conf: 0.9,
        };
    }
    Person {
        track_id,
        center: [150.0, 140.0],
        bbox: [100.0, 50.0, 200.0, 260.0],
        keypoints,
    }
}

fn frame(t_us: u64, people: usize) -> Frame {
    let mut f = Frame::bare(t_us, pose());
    for i in 0..people {
        f.people.push(person(i as u32 + 1)).unwrap();
    }
    f
}

fn validator() -> Validator {
    Validator::new(&Camera::default(), &InputConfig::default())
}

/// Runs `check` on a fresh validator and expects an error.
fn reject(index: u64, f: &mut Frame) -> FrameError {
    let mut v = validator();
    match v.check(index, f) {
        Err(e) => e,
        Ok(q) => panic!("frame accepted with {q:?}, expected an error"),
    }
}

/// Asserts the one-line message names the frame and the field path.
fn assert_names(e: &FrameError, index: u64, field: &str) {
    let msg = e.to_string();
    assert!(!msg.contains('\n'), "{msg}");
    let want = format!("frame {index}: {field}: ");
    assert!(msg.starts_with(&want), "{msg:?} should start with {want:?}");
}

#[test]
fn good_frame_is_accepted_unflagged() {
    let mut v = validator();
    let mut f = frame(1_000, 3);
    let before = f.clone();
    assert_eq!(v.check(0, &mut f), Ok(Quality::GOOD));
    assert_eq!(f, before);
    let mut f = frame(34_000, 3);
    assert_eq!(v.check(1, &mut f), Ok(Quality::GOOD));
}

#[test]
fn nan_in_pose_position() {
    let mut f = frame(1, 0);
    f.pose.position[1] = f32::NAN;
    let e = reject(3, &mut f);
    assert_eq!(e.kind, ErrorKind::NotFinite);
    assert_eq!(e.field, Field::item("pose.position", 1));
    assert_eq!(e.to_string(), "frame 3: pose.position[1]: not finite");
}

#[test]
fn inf_in_orientation() {
    let mut f = frame(1, 0);
    f.pose.orientation[2] = f32::INFINITY;
    let e = reject(4, &mut f);
    assert_eq!(e.kind, ErrorKind::NotFinite);
    assert_names(&e, 4, "pose.orientation[2]");
}

#[test]
fn nan_in_keypoint_names_person_and_keypoint() {
    let mut f = frame(1, 3);
    f.people[2].keypoints[5].x = f32::NAN;
    let e = reject(12, &mut f);
    assert_eq!(e.kind, ErrorKind::NotFinite);
    assert_eq!(
        e.to_string(),
        "frame 12: people[2].keypoints[5].x: not finite"
    );

    let mut f = frame(1, 2);
    f.people[1].keypoints[25].y = f32::NEG_INFINITY;
    assert_names(&reject(13, &mut f), 13, "people[1].keypoints[25].y");

    let mut f = frame(1, 1);
    f.people[0].keypoints[0].conf = f32::NAN;
    let e = reject(14, &mut f);
    assert_eq!(e.kind, ErrorKind::NotFinite);
    assert_names(&e, 14, "people[0].keypoints[0].conf");
}

#[test]
fn nan_in_center_and_bbox() {
    let mut f = frame(1, 2);
    f.people[1].center[0] = f32::NAN;
    let e = reject(5, &mut f);
    assert_eq!(e.kind, ErrorKind::NotFinite);
    assert_names(&e, 5, "people[1].center[0]");

    let mut f = frame(1, 1);
    f.people[0].bbox[3] = f32::INFINITY;
    let e = reject(6, &mut f);
    assert_eq!(e.kind, ErrorKind::NotFinite);
    assert_names(&e, 6, "people[0].bbox[3]");
}

#[test]
fn nan_in_scene_code() {
    let mut f = frame(1, 0);
    let mut code = heapless::Vec::new();
    for i in 0..10 {
        code.push(i as f32).unwrap();
    }
    code[7] = f32::NAN;
    f.depth = Scene::Code(code);
    let e = reject(8, &mut f);
    assert_eq!(e.kind, ErrorKind::NotFinite);
    assert_names(&e, 8, "depth.code[7]");
}

#[test]
fn zero_quaternion_is_an_error() {
    let mut f = frame(1, 0);
    f.pose.orientation = [0.0; 4];
    let e = reject(2, &mut f);
    assert_eq!(e.kind, ErrorKind::ZeroQuaternion);
    assert_names(&e, 2, "pose.orientation");
}

#[test]
fn slightly_non_unit_quaternion_is_renormalised() {
    let mut v = validator();
    let mut f = frame(1, 0);
    f.pose.orientation = [0.0, 0.0, 0.1, 1.0]; // norm ≈ 1.005, within 0.01
    let q = v.check(0, &mut f).unwrap();
    assert!(q.has(Quality::QUATERNION_RENORMALISED), "{q:?}");
    let n: f32 = f.pose.orientation.iter().map(|c| c * c).sum::<f32>().sqrt();
    assert!((n - 1.0).abs() < 1e-6, "{n}");
}

#[test]
fn unit_quaternion_up_to_rounding_is_not_flagged() {
    let mut v = validator();
    let mut f = frame(1, 0);
    // A 90° yaw as a text log rounds it to 6 digits (‖q‖ − 1 ≈ 4e-7).
    let h = (std::f32::consts::FRAC_1_SQRT_2 * 1e6).round() / 1e6;
    f.pose.orientation = [0.0, 0.0, h, h];
    assert_eq!(v.check(0, &mut f), Ok(Quality::GOOD));
}

#[test]
fn non_unit_quaternion_beyond_tolerance_is_an_error() {
    let mut f = frame(1, 0);
    f.pose.orientation = [0.0, 0.0, 0.0, 1.2];
    let e = reject(9, &mut f);
    match e.kind {
        ErrorKind::NonUnitQuaternion { norm } => assert!((norm - 1.2).abs() < 1e-6),
        k => panic!("{k:?}"),
    }
    assert_names(&e, 9, "pose.orientation");
    // The rejected frame is left as it came.
    assert_eq!(f.pose.orientation, [0.0, 0.0, 0.0, 1.2]);
}

#[test]
fn keypoints_outside_image_are_clipped() {
    let mut v = validator();
    let mut f = frame(1, 2);
    f.people[1].keypoints[3].x = -4.0; // a detector's slightly-out-of-image joint
    f.people[1].keypoints[4].y = 275.0;
    f.people[0].keypoints[6] = Keypoint {
        x: -900.0, // not found: position ignored, nothing to clip
        y: 0.0,
        conf: 0.0,
    };
    let q = v.check(0, &mut f).unwrap();
    assert_eq!(q, Quality(Quality::KEYPOINTS_CLIPPED));
    assert_eq!(f.people[1].keypoints[3].conf, 0.0);
    assert_eq!(f.people[1].keypoints[4].conf, 0.0);
    assert_eq!(f.people[1].keypoints[5].conf, 0.9);
    assert_eq!(f.people[0].keypoints[3].conf, 0.9);
}

#[test]
fn keypoint_confidence_out_of_range() {
    for bad in [-0.1, 1.5] {
        let mut f = frame(1, 1);
        f.people[0].keypoints[3].conf = bad;
        let e = reject(21, &mut f);
        assert_eq!(e.kind, ErrorKind::OutOfRange);
        assert_names(&e, 21, "people[0].keypoints[3].conf");
    }
}

#[test]
fn centre_far_outside_image() {
    let mut f = frame(1, 2);
    f.people[1].center = [150.0, 1000.0]; // image is 270 high
    let e = reject(7, &mut f);
    assert_eq!(e.kind, ErrorKind::OutOfRange);
    assert_names(&e, 7, "people[1].center[1]");
}

#[test]
fn bbox_far_outside_image() {
    let mut f = frame(1, 1);
    f.people[0].bbox = [100.0, 50.0, 2000.0, 260.0];
    let e = reject(7, &mut f);
    assert_eq!(e.kind, ErrorKind::OutOfRange);
    assert_names(&e, 7, "people[0].bbox[2]");
}

#[test]
fn bbox_partly_outside_image_is_fine() {
    let mut v = validator();
    let mut f = frame(1, 1);
    f.people[0].bbox = [-30.0, 50.0, 60.0, 300.0];
    assert_eq!(v.check(0, &mut f), Ok(Quality::GOOD));
}

#[test]
fn inverted_bbox() {
    let mut f = frame(1, 2);
    f.people[1].bbox = [200.0, 50.0, 100.0, 260.0];
    let e = reject(30, &mut f);
    assert_eq!(e.kind, ErrorKind::InvertedBox);
    assert_names(&e, 30, "people[1].bbox");

    let mut f = frame(1, 1);
    f.people[0].bbox = [100.0, 260.0, 200.0, 50.0];
    assert_eq!(reject(31, &mut f).kind, ErrorKind::InvertedBox);
}

#[test]
fn too_many_people_message() {
    // A heapless frame cannot hold more than MAX_PEOPLE, so the codec reports
    // this at decode time (tests/recording.rs); the kind's message names `people`.
    let e = FrameError {
        index: 40,
        field: Field::frame("people"),
        kind: ErrorKind::TooManyPeople {
            count: MAX_PEOPLE + 1,
        },
    };
    assert_names(&e, 40, "people");
    assert!(e.to_string().contains("6 people, more than 5"), "{e}");
}

#[test]
fn duplicate_track_id() {
    let mut f = frame(1, 3);
    f.people[2].track_id = f.people[0].track_id;
    let e = reject(11, &mut f);
    assert_eq!(
        e.kind,
        ErrorKind::DuplicateTrackId {
            id: f.people[0].track_id
        }
    );
    assert_names(&e, 11, "people[2].track_id");
}

#[test]
fn time_backwards() {
    let mut v = validator();
    v.check(0, &mut frame(50_000, 0)).unwrap();
    let e = v.check(1, &mut frame(40_000, 0)).unwrap_err();
    assert_eq!(e.kind, ErrorKind::TimeBackwards { prev_us: 50_000 });
    assert_names(&e, 1, "t_us");
}

#[test]
fn time_repeated() {
    let mut v = validator();
    v.check(0, &mut frame(50_000, 0)).unwrap();
    let e = v.check(1, &mut frame(50_000, 0)).unwrap_err();
    assert_eq!(e.kind, ErrorKind::TimeRepeated);
    assert_names(&e, 1, "t_us");
}

#[test]
fn time_jump_is_flagged() {
    let mut v = validator();
    assert_eq!(v.check(0, &mut frame(1_000_000, 0)), Ok(Quality::GOOD));
    // Default max gap 500 ms.
    assert_eq!(v.check(1, &mut frame(1_500_000, 0)), Ok(Quality::GOOD));
    let q = v.check(2, &mut frame(2_000_001, 0)).unwrap();
    assert_eq!(q, Quality(Quality::TIME_JUMP));
}

#[test]
fn pose_jump_is_flagged() {
    let mut v = validator();
    v.check(0, &mut frame(1_000_000, 0)).unwrap();
    // 0.1 m in 33 ms ≈ 3 m/s: a walker.
    let mut f = frame(1_033_000, 0);
    f.pose.position = [0.0, 0.0, 0.1];
    assert_eq!(v.check(1, &mut f), Ok(Quality::GOOD));
    // 1 m in 33 ms ≈ 30 m/s: SLAM relocalised.
    let mut f = frame(1_066_000, 0);
    f.pose.position = [1.0, 0.0, 0.1];
    let q = v.check(2, &mut f).unwrap();
    assert_eq!(q, Quality(Quality::POSE_JUMP));
    assert!(q.pose_unusable());
}

#[test]
fn tracker_states_are_flagged() {
    let mut v = validator();
    let mut f = frame(1_000, 0);
    f.pose.state = TrackState::Relocalising;
    assert_eq!(v.check(0, &mut f), Ok(Quality(Quality::RELOCALISING)));
    let mut f = frame(2_000, 0);
    f.pose.state = TrackState::Lost;
    let q = v.check(1, &mut f).unwrap();
    assert_eq!(q, Quality(Quality::LOST));
    assert!(q.pose_unusable());
}

#[test]
fn first_frame_has_no_previous() {
    // Any timestamp and position are fine for the first frame, including 0.
    let mut v = validator();
    let mut f = frame(0, 0);
    f.pose.position = [1e4, -1e4, 3.0];
    assert_eq!(v.check(0, &mut f), Ok(Quality::GOOD));
}

#[test]
fn rejected_frame_does_not_become_previous() {
    let mut v = validator();
    v.check(0, &mut frame(1_000_000, 0)).unwrap();
    let mut bad = frame(2_000_000, 1);
    bad.pose.position = [100.0, 0.0, 0.0];
    bad.people[0].keypoints[0].x = f32::NAN;
    assert!(v.check(1, &mut bad).is_err());
    // Were the rejected frame remembered, this would go backwards in time and
    // jump 100 m; against frame 0 it is a normal step.
    let mut f = frame(1_033_000, 0);
    f.pose.position = [0.05, 0.0, 0.0];
    assert_eq!(v.check(2, &mut f), Ok(Quality::GOOD));
}

fn code(n: usize) -> Scene {
    let mut v = heapless::Vec::new();
    for i in 0..n {
        v.push(i as f32 * 0.01).unwrap();
    }
    Scene::Code(v)
}

#[test]
fn scene_code_length_must_match_code_dim() {
    let mut v = validator().with_code_dim(16);
    let mut f = frame(1, 0);
    f.semantics = code(16);
    f.depth = code(16);
    assert_eq!(v.check(0, &mut f), Ok(Quality::GOOD));

    let mut f = frame(2, 0);
    f.semantics = code(15);
    let e = v.check(1, &mut f).unwrap_err();
    assert_eq!(e.kind, ErrorKind::OutOfRange);
    assert_names(&e, 1, "semantics.code");

    let mut f = frame(3, 0);
    f.depth = code(17);
    let e = v.check(2, &mut f).unwrap_err();
    assert_eq!(e.kind, ErrorKind::OutOfRange);
    assert_names(&e, 2, "depth.code");

    // Without a code dim any length passes.
    let mut f = frame(1, 0);
    f.semantics = code(3);
    assert_eq!(validator().check(0, &mut f), Ok(Quality::GOOD));
}

fn map(width: u8, height: u8, cells: &[u8]) -> Scene {
    Scene::Map(SceneMap {
        width,
        height,
        cells: heapless::Vec::from_slice(cells).unwrap(),
    })
}

#[test]
fn scene_map_shape_must_match_cells() {
    let mut v = validator();
    let mut f = frame(1, 0);
    f.semantics = map(3, 2, &[0, 1, 2, 3, 4, 0]);
    f.depth = map(2, 2, &[0, 10, 254, 255]);
    assert_eq!(v.check(0, &mut f), Ok(Quality::GOOD));

    let mut f = frame(1, 0);
    f.semantics = map(3, 3, &[0; 6]);
    let e = reject(17, &mut f);
    assert_eq!(
        e.kind,
        ErrorKind::MapShape {
            width: 3,
            height: 3,
            cells: 6
        }
    );
    assert_names(&e, 17, "semantics.cells");

    // 255 × 255 can never fit MAX_MAP_CELLS.
    let mut f = frame(1, 0);
    f.depth = map(255, 255, &[0; 16]);
    let e = reject(18, &mut f);
    assert!(matches!(e.kind, ErrorKind::MapShape { .. }), "{e}");
    assert_names(&e, 18, "depth.cells");
}

#[test]
fn semantic_cell_must_be_a_class() {
    let mut f = frame(1, 0);
    f.semantics = map(3, 2, &[0, 1, 2, 3, 5, 0]);
    let e = reject(19, &mut f);
    assert_eq!(e.kind, ErrorKind::BadSemanticClass { value: 5 });
    assert_names(&e, 19, "semantics.cells[4]");
}

#[test]
fn check_and_display_do_not_allocate() {
    struct Buf {
        b: [u8; 256],
        n: usize,
    }
    impl std::fmt::Write for Buf {
        fn write_str(&mut self, s: &str) -> std::fmt::Result {
            let end = self.n + s.len();
            self.b.get_mut(self.n..end).ok_or(std::fmt::Error)?;
            self.b[self.n..end].copy_from_slice(s.as_bytes());
            self.n = end;
            Ok(())
        }
    }
    let mut v = validator().with_code_dim(8);
    let mut good = frame(1_000, 5);
    good.semantics = code(8);
    let mut bad = frame(2_000, 3);
    bad.people[2].keypoints[5].x = f32::NAN;
    let mut buf = Buf { b: [0; 256], n: 0 };

    let before = allocs();
    let q = v.check(0, &mut good);
    let e = v.check(1, &mut bad).unwrap_err();
    write!(buf, "{e}").unwrap();
    let after = allocs();

    assert_eq!(q, Ok(Quality::GOOD));
    assert_eq!(after - before, 0, "check/Display allocated");
    assert_eq!(
        std::str::from_utf8(&buf.b[..buf.n]).unwrap(),
        "frame 1: people[2].keypoints[5].x: not finite"
    );
}

// ---- garbage never panics ----

/// Frames with garbage where garbage can be: non-finite and huge floats,
/// few track ids (so duplicates occur), small maps of any shape, near-unit
/// and arbitrary quaternions.
fn any_frame() -> impl Strategy<Value = Frame> {
    let value = prop_oneof![
        proptest::num::f32::ANY,
        Just(f32::NAN),
        Just(f32::INFINITY),
        Just(f32::MAX),
        -600.0f32..600.0,
        0.0f32..=1.0,
    ]
    .boxed();
    let orientation = prop_oneof![
        proptest::array::uniform4(value.clone()),
        (-0.02f32..0.02).prop_map(|e| [0.0, 0.0, 0.0, 1.0 + e]),
    ];
    common::strategy::frame(&common::strategy::Space {
        value,
        track_ids: (0u32..4).boxed(),
        t_us: (0u64..3_000_000).boxed(),
        orientation: orientation.boxed(),
        code_len: 0..24,
        map_cells: 0..64,
        map_side_mod: 10,
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn garbage_frames_never_panic(frames in proptest::collection::vec(any_frame(), 1..6), dim in 0usize..24) {
        let cam = Camera::default();
        let mut v = Validator::new(&cam, &InputConfig::default()).with_code_dim(dim);
        for (i, mut f) in frames.into_iter().enumerate() {
            match v.check(i as u64, &mut f) {
                Ok(_) => {
                    // What passed is what the rest of the runtime may trust.
                    let p = &f.pose;
                    prop_assert!(p.position.iter().all(|c| c.is_finite()));
                    let n: f32 = p.orientation.iter().map(|c| c * c).sum::<f32>().sqrt();
                    prop_assert!((n - 1.0).abs() < 1e-3, "norm {}", n);
                    for person in &f.people {
                        for kp in &person.keypoints {
                            prop_assert!((0.0..=1.0).contains(&kp.conf));
                            if kp.conf > 0.0 {
                                prop_assert!((0.0..=cam.width as f32).contains(&kp.x));
                                prop_assert!((0.0..=cam.height as f32).contains(&kp.y));
                            }
                        }
                        prop_assert!(person.bbox[0] <= person.bbox[2] && person.bbox[1] <= person.bbox[3]);
                    }
                }
                Err(e) => {
                    let msg = e.to_string();
                    let prefix = format!("frame {i}: ");
                    prop_assert!(msg.starts_with(&prefix), "{}", msg);
                    prop_assert!(!msg.contains('\n'));
                }
            }
        }
    }
}
