//! The live frame decoder with resynchronisation, as the runtime's ingest
//! loop runs it in `Mode::Live` (src/runtime/mod.rs): after a damaged frame
//! (any error but Io or Truncated) it counts a resync and keeps reading.
//!
//! The stream is a valid header (`egonav_fuzz::live_header`) then the fuzz
//! input as the frames part. It is read twice: in one piece, and in small
//! pieces of 1..=64 bytes as a socket or serial port delivers them. Checks:
//! the loop ends (bounded at 100 000 calls), every non-final call consumes
//! input, counters stay consistent, and both reads give the same frames and
//! errors at the same offsets.
#![no_main]

use std::io::Read;

use egonav::frame::codec::{CodecErrorKind, MAX_FRAME_BYTES, RecordingReader, encode_frame};
use egonav::frame::validate::Validator;
use egonav::frame::{Frame, TrackState, WearerPose};
use egonav_fuzz::{Chunked, default_config, live_header};
use libfuzzer_sys::fuzz_target;

const MAX_CALLS: usize = 100_000;

/// What one `next_frame` call gave: a frame's wire bytes, or an error's
/// kind, offset and frame index.
#[derive(Debug, PartialEq)]
enum Event {
    Frame(Vec<u8>),
    Error(String, u64, Option<u64>),
}

fn live_loop<R: Read>(r: R, len: u64, record: bool) -> Vec<Event> {
    let mut reader = RecordingReader::open(r).expect("the live header is valid");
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
    let mut events = Vec::new();
    let mut buf = vec![0u8; MAX_FRAME_BYTES];
    let (mut read, mut resyncs, mut index) = (0u64, 0u64, 0u64);
    let mut calls = 0;
    loop {
        calls += 1;
        assert!(
            calls <= MAX_CALLS,
            "live loop still running after {MAX_CALLS} next_frame calls on {len} bytes"
        );
        let before = reader.offset();
        match reader.next_frame(&mut frame) {
            Ok(true) => {
                assert!(reader.offset() > before, "a frame consumed no input");
                read += 1;
                if record {
                    let n = encode_frame(&frame, &mut buf).expect("a decoded frame re-encodes");
                    events.push(Event::Frame(buf[..n].to_vec()));
                }
                match validator.check(index, &mut frame) {
                    Ok(q) => {
                        let _ = q.to_string();
                    }
                    Err(e) => {
                        let _ = e.to_string();
                    }
                }
                index += 1;
            }
            Ok(false) => break,
            Err(e) => {
                let _ = e.to_string();
                if record {
                    let kind = format!("{:?}", e.kind);
                    let kind = kind.split(['(', ' ']).next().unwrap_or("").to_string();
                    events.push(Event::Error(kind, e.offset, e.frame));
                }
                if matches!(e.kind, CodecErrorKind::Io(_) | CodecErrorKind::Truncated) {
                    break;
                }
                assert!(
                    reader.offset() > before,
                    "a damaged frame consumed no input"
                );
                resyncs += 1;
            }
        }
        assert!(reader.offset() <= len, "offset past the end of input");
    }
    assert!(
        reader.frames_damaged() >= resyncs,
        "fewer damaged frames than resyncs"
    );
    assert!(
        reader.frames_read() >= read + resyncs,
        "frames_read lost records"
    );
    events
}

fuzz_target!(|data: &[u8]| {
    let mut stream = live_header().to_vec();
    stream.extend_from_slice(data);
    let len = stream.len() as u64;
    let whole = live_loop(&stream[..], len, true);
    let seed = data.iter().fold(0x9E37_79B9_7F4A_7C15u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01B3)
    });
    let pieces = live_loop(Chunked::new(&stream, seed, 64), len, true);
    assert_eq!(whole, pieces, "decoding depends on how the input arrives");
});
