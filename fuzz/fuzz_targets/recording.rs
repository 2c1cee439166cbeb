//! The recording reader as `egonav replay` and `inspect` use it: open, then
//! `next_frame` until the end or the first error, every decoded frame
//! through the validator (default config's camera and input settings, the
//! header's code_dim).
//!
//! Input starting with the recording magic is read as it is. Any other
//! input is a list of frame bodies (u16 LE length + postcard bytes) that
//! `egonav_fuzz::frame_stream` wraps with a valid header and correct CRCs,
//! so the postcard decoder and the validator see fuzzed frames.
#![no_main]

use egonav::frame::codec::{MAGIC, RecordingReader};
use egonav::frame::validate::Validator;
use egonav::frame::{Frame, TrackState, WearerPose};
use egonav_fuzz::{default_config, frame_stream, starts_with_magic};
use libfuzzer_sys::fuzz_target;

fn read_all(bytes: &[u8]) {
    let mut reader = match RecordingReader::open(bytes) {
        Ok(r) => r,
        Err(e) => {
            let _ = e.to_string();
            return;
        }
    };
    let cfg = default_config();
    let code_dim = reader.header().code_dim as usize;
    let mut validator = Validator::new(&cfg.camera, &cfg.input).with_code_dim(code_dim);
    let mut frame = Frame::bare(
        0,
        WearerPose {
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
            state: TrackState::Lost,
        },
    );
    let mut frames = 0u64;
    loop {
        match reader.next_frame(&mut frame) {
            Ok(true) => {
                frames += 1;
                // Every frame is a non-empty record plus its delimiter.
                assert!(
                    frames <= bytes.len() as u64,
                    "more frames than input bytes: the reader is not making progress"
                );
                match validator.check(frames - 1, &mut frame) {
                    Ok(q) => {
                        let _ = q.to_string();
                    }
                    Err(e) => {
                        let _ = e.to_string();
                    }
                }
            }
            Ok(false) => break,
            Err(e) => {
                let _ = e.to_string();
                break;
            }
        }
    }
    assert!(
        reader.offset() <= bytes.len() as u64,
        "offset past the end of input"
    );
}

fuzz_target!(|data: &[u8]| {
    if starts_with_magic(data, &MAGIC) {
        read_all(data);
    } else {
        let mut stream = Vec::new();
        frame_stream(data, &mut stream);
        read_all(&stream);
    }
});
