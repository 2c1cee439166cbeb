//! Proptest strategies for whole frames, shared by the recording and the
//! validation properties; each says how wide its values range (`Space`).

use std::ops::Range;

use egonav::frame::{
    Frame, KEYPOINTS, Keypoint, MAX_PEOPLE, Person, Scene, SceneMap, TrackState, WearerPose,
};
use proptest::prelude::*;

/// The ranges a property draws from.
#[derive(Clone)]
pub struct Space {
    /// Every float of the frame (positions, boxes, keypoints, codes).
    pub value: BoxedStrategy<f32>,
    pub track_ids: BoxedStrategy<u32>,
    pub t_us: BoxedStrategy<u64>,
    /// The orientation quaternion (e.g. any four values, or near unit).
    pub orientation: BoxedStrategy<[f32; 4]>,
    /// Scene code lengths, map cell counts, and the map sides' modulus.
    pub code_len: Range<usize>,
    pub map_cells: Range<usize>,
    pub map_side_mod: u16,
}

pub fn person(s: &Space) -> impl Strategy<Value = Person> + use<> {
    let v = s.value.clone();
    (
        s.track_ids.clone(),
        proptest::array::uniform2(v.clone()),
        proptest::array::uniform4(v.clone()),
        // A Vec, not `uniform26`: array value trees live on the stack.
        proptest::collection::vec((v.clone(), v.clone(), v), KEYPOINTS),
    )
        .prop_map(|(track_id, center, bbox, kps)| Person {
            track_id,
            center,
            bbox,
            keypoints: kps
                .into_iter()
                .map(|(x, y, conf)| Keypoint { x, y, conf })
                .collect::<Vec<_>>()
                .try_into()
                .unwrap(),
        })
}

pub fn scene(s: &Space) -> impl Strategy<Value = Scene> + use<> {
    let side = |v: u8, m: u16| (u16::from(v) % m) as u8;
    let m = s.map_side_mod;
    prop_oneof![
        Just(Scene::Absent),
        proptest::collection::vec(s.value.clone(), s.code_len.clone())
            .prop_map(|v| Scene::Code(heapless::Vec::from_slice(&v).unwrap())),
        (
            any::<u8>(),
            any::<u8>(),
            proptest::collection::vec(any::<u8>(), s.map_cells.clone())
        )
            .prop_map(move |(w, h, c)| Scene::Map(SceneMap {
                width: side(w, m),
                height: side(h, m),
                cells: heapless::Vec::from_slice(&c).unwrap(),
            })),
    ]
}

pub fn frame(s: &Space) -> impl Strategy<Value = Frame> + use<> {
    let state = prop_oneof![
        Just(TrackState::Tracking),
        Just(TrackState::Relocalising),
        Just(TrackState::Lost),
    ];
    (
        s.t_us.clone(),
        proptest::array::uniform3(s.value.clone()),
        s.orientation.clone(),
        state,
        proptest::collection::vec(person(s), 0..=MAX_PEOPLE),
        scene(s),
        scene(s),
    )
        .prop_map(
            |(t_us, position, orientation, state, people, semantics, depth)| Frame {
                t_us,
                pose: WearerPose {
                    position,
                    orientation,
                    state,
                },
                people: heapless::Vec::from_slice(&people).unwrap(),
                semantics,
                depth,
            },
        )
}
