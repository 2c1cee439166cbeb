//! Shared fixtures: long synthetic walks and in-memory recordings.
#![allow(dead_code)]

pub mod counting;
pub mod strategy;
// The long walk is drawn by the sim's virtual camera (feature `data`).
#[cfg(feature = "data")]
mod walk;
#[cfg(feature = "data")]
#[allow(unused_imports)] // not every test uses the walk
pub use walk::*;

use egonav::frame::codec::{Header, RecordingWriter, VERSION};
use egonav::frame::{Camera, Frame, KEYPOINTS, MAX_CODE, MAX_PEOPLE};

pub fn header(source: &str) -> Header {
    Header {
        version: VERSION,
        camera: Camera::default(),
        keypoints: KEYPOINTS as u16,
        max_people: MAX_PEOPLE as u16,
        code_dim: MAX_CODE as u16,
        source: source.to_string(),
    }
}

pub fn encode(header: &Header, frames: &[Frame]) -> Vec<u8> {
    let mut w = RecordingWriter::new(Vec::new(), header).expect("header");
    for f in frames {
        w.write_frame(f).expect("frame");
    }
    w.finish().expect("finish")
}

/// The trainer's model options at test size (d 16, one layer each, one
/// epoch, raw loss, residual output).
#[cfg(feature = "train")]
pub fn tiny_model_args() -> egonav::train::cli::ModelArgs {
    egonav::train::cli::ModelArgs {
        d_model: 16,
        ff: 32,
        heads: 2,
        enc_layers: 1,
        dec_layers: 1,
        pos: "sinusoidal".into(),
        output: "residual".into(),
        epochs: 1,
        batch: 32,
        lr: 1e-3,
        lr_final: None,
        loss: "raw".into(),
        seed: 1,
        dropout: 0.0,
        mirror: false,
        select: false,
        goal_from: "app".into(),
        goal_drop: 0.2,
    }
}
