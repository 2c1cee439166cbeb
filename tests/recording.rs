//! The recording / live wire format: round trips, damage (truncation, bit
//! flips, garbage, over-long records) reported at the right frame and byte,
//! resynchronisation, header errors, and random input never panicking.

mod common;

use std::io::{self, Cursor, Read};

use egonav::frame::codec::{
    CodecError, CodecErrorKind, Header, MAGIC, MAX_FRAME_BYTES, MAX_FRAME_POSTCARD,
    RecordingReader, RecordingWriter, VERSION, encode_frame, encode_header,
};
use egonav::frame::{
    Camera, Frame, KEYPOINTS, Keypoint, MAX_CODE, MAX_MAP_CELLS, MAX_PEOPLE, Person, Scene,
    SceneMap, TrackState, WearerPose,
};
use proptest::prelude::*;
use serde::Serialize;

// Counts allocations per thread, to check the per-frame path does not allocate.
#[global_allocator]
static GLOBAL: common::counting::ThreadCounting = common::counting::ThreadCounting;

fn allocs() -> u64 {
    common::counting::thread_allocs()
}

fn header() -> Header {
    Header::new(Camera::default(), 32, "tests/recording.rs")
}

fn person(id: u32, seed: f32) -> Person {
    let mut keypoints = [Keypoint {
        x: 0.0,
        y: 0.0,
        conf: 0.0,
    }; KEYPOINTS];
    for (k, kp) in keypoints.iter_mut().enumerate() {
        *kp = Keypoint {
            x: seed + k as f32 * 3.25,
            y: 270.0 - seed - k as f32,
            conf: (k % 11) as f32 / 10.0,
        };
    }
    Person {
        track_id: id.wrapping_mul(1_000_003),
        center: [seed, seed * 0.5],
        bbox: [seed - 10.0, seed - 20.0, seed + 10.0, seed + 20.0],
        keypoints,
    }
}

fn code(n: usize, seed: f32) -> Scene {
    Scene::Code((0..n).map(|i| seed * i as f32 - 1.0).collect())
}

fn map(w: u8, h: u8, seed: u8) -> Scene {
    Scene::Map(SceneMap {
        width: w,
        height: h,
        cells: (0..usize::from(w) * usize::from(h))
            .map(|i| (i as u8).wrapping_mul(seed))
            .collect(),
    })
}

/// Varied frames: 0–5 people, codes, maps, absent scenes, every tracker state,
/// and one frame at the largest size the types allow.
fn frames() -> Vec<Frame> {
    let states = [
        TrackState::Tracking,
        TrackState::Relocalising,
        TrackState::Lost,
    ];
    let mut out = Vec::new();
    for i in 0..40u32 {
        let s = i as f32;
        let pose = WearerPose {
            position: [s * 0.1, -s, 1e-3 * s],
            orientation: [0.0, (s * 0.1).sin(), 0.0, (s * 0.1).cos()],
            state: states[i as usize % 3],
        };
        let mut f = Frame::bare(
            1_000_000 + u64::from(i) * 33_333 + u64::from(i / 7) * (1 << 40),
            pose,
        );
        for p in 0..(i as usize % (MAX_PEOPLE + 1)) {
            f.people
                .push(person(p as u32 + i, 20.0 + s + p as f32))
                .unwrap();
        }
        f.semantics = match i % 4 {
            0 => Scene::Absent,
            1 => code(32, s),
            2 => map(48, 27, i as u8 | 1),
            _ => map(3, 1, 0),
        };
        f.depth = match i % 3 {
            0 => map(12, 7, 7),
            1 => Scene::Absent,
            _ => code(32, -s),
        };
        out.push(f);
    }
    // The largest frame: every Vec full, every varint long.
    let mut big = Frame::bare(
        u64::MAX,
        WearerPose {
            position: [f32::MAX; 3],
            orientation: [0.5; 4],
            state: TrackState::Lost,
        },
    );
    for p in 0..MAX_PEOPLE {
        big.people.push(person(u32::MAX - p as u32, 1.0)).unwrap();
    }
    big.semantics = code(MAX_CODE, 1.0);
    big.depth = code(MAX_CODE, 2.0);
    out.insert(17, big);
    let mut big_map = out[3].clone();
    big_map.depth = map(48, 27, 255);
    assert_eq!(48 * 27, MAX_MAP_CELLS);
    out.insert(5, big_map);
    out
}

/// A recording of `frames` and where each frame's record starts and ends.
struct Rec {
    bytes: Vec<u8>,
    header_len: usize,
    starts: Vec<usize>,
    ends: Vec<usize>,
}

fn record(frames: &[Frame]) -> Rec {
    let mut w = RecordingWriter::new(Vec::new(), &header()).unwrap();
    let header_len = w.offset() as usize;
    let (mut starts, mut ends) = (Vec::new(), Vec::new());
    for f in frames {
        starts.push(w.offset() as usize);
        w.write_frame(f).unwrap();
        ends.push(w.offset() as usize);
    }
    assert_eq!(w.frames_written(), frames.len() as u64);
    Rec {
        bytes: w.finish().unwrap(),
        header_len,
        starts,
        ends,
    }
}

fn wire(f: &Frame) -> Vec<u8> {
    let mut buf = vec![0; MAX_FRAME_BYTES];
    let n = encode_frame(f, &mut buf).unwrap();
    buf.truncate(n);
    buf
}

/// Reads frames until the first error or the end.
fn read_all(bytes: &[u8]) -> (Vec<Frame>, Option<CodecError>) {
    let mut r = RecordingReader::open(bytes).unwrap();
    let mut out = Vec::new();
    let mut f = empty();
    loop {
        match r.next_frame(&mut f) {
            Ok(true) => out.push(f.clone()),
            Ok(false) => return (out, None),
            Err(e) => return (out, Some(e)),
        }
    }
}

fn empty() -> Frame {
    Frame::bare(
        0,
        WearerPose {
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
            state: TrackState::Tracking,
        },
    )
}

#[test]
fn largest_frame_fits_the_bounds() {
    let big = &frames()[18];
    assert_eq!(big.t_us, u64::MAX);
    let n = postcard::to_stdvec(big).unwrap().len();
    assert!(n <= MAX_FRAME_POSTCARD, "{n} > {MAX_FRAME_POSTCARD}");
    assert!(wire(big).len() <= MAX_FRAME_BYTES);
}

#[test]
fn round_trip_header_and_frames() {
    let frames = frames();
    let rec = record(&frames);
    assert_eq!(&rec.bytes[..8], &MAGIC);
    assert_eq!(&rec.bytes[8..10], &VERSION.to_le_bytes());

    let mut r = RecordingReader::open(rec.bytes.as_slice()).unwrap();
    assert_eq!(r.header(), &header());
    assert_eq!(r.offset(), rec.header_len as u64);
    let mut f = empty();
    for (i, want) in frames.iter().enumerate() {
        assert!(r.next_frame(&mut f).unwrap(), "frame {i}");
        assert_eq!(&f, want, "frame {i}");
        // Byte-exact: the decoded frame encodes to the very same record.
        assert_eq!(
            wire(&f),
            &rec.bytes[rec.starts[i]..rec.ends[i]],
            "frame {i}"
        );
        assert_eq!(r.frames_read(), i as u64 + 1);
        assert_eq!(r.offset(), rec.ends[i] as u64);
    }
    assert!(!r.next_frame(&mut f).unwrap());
    assert!(!r.next_frame(&mut f).unwrap(), "EOF stays EOF");
    assert_eq!(r.frames_damaged(), 0);
}

#[test]
fn a_reopened_reader_reads_the_new_stream_from_its_header() {
    let frames = frames();
    let rec = record(&frames);
    // The first stream breaks off mid-frame (a dropped connection).
    let cut = (rec.starts[1] + rec.ends[1]) / 2;
    let mut r = RecordingReader::open(Cursor::new(rec.bytes[..cut].to_vec())).unwrap();
    let mut f = empty();
    assert!(r.next_frame(&mut f).unwrap());
    assert!(r.next_frame(&mut f).is_err());
    // The same reader on a fresh stream: its header, then every frame.
    r.reopen(Cursor::new(rec.bytes.clone())).unwrap();
    assert_eq!(r.header(), &header());
    assert_eq!(r.offset(), rec.header_len as u64);
    for (i, want) in frames.iter().enumerate() {
        assert!(r.next_frame(&mut f).unwrap(), "frame {i}");
        assert_eq!(&f, want, "frame {i}");
    }
    assert!(!r.next_frame(&mut f).unwrap());
    assert_eq!(r.frames_read(), frames.len() as u64);
    assert_eq!(r.frames_damaged(), 0);
    // A stream that is not a recording is refused.
    assert!(r.reopen(Cursor::new(b"not a recording".to_vec())).is_err());
}

#[test]
fn header_only_recording_is_empty() {
    let rec = record(&[]);
    let (got, err) = read_all(&rec.bytes);
    assert!(got.is_empty());
    assert!(err.is_none());
}

#[test]
fn live_stream_is_header_then_encoded_frames() {
    let frames = frames();
    let rec = record(&frames);
    let mut live = encode_header(&header()).unwrap();
    for f in &frames {
        live.extend_from_slice(&wire(f));
    }
    assert_eq!(live, rec.bytes);
}

#[test]
fn encode_frame_into_small_buffer_is_an_error() {
    let big = &frames()[18];
    let mut buf = [0u8; 256];
    let e = encode_frame(big, &mut buf).unwrap_err();
    assert!(matches!(e.kind, CodecErrorKind::TooLong), "{e}");
}

#[test]
fn truncated_recording_reports_offset_and_frame() {
    let frames: Vec<Frame> = frames().into_iter().take(12).collect();
    let rec = record(&frames);
    let mut cuts: Vec<usize> = (0..rec.bytes.len()).step_by(53).collect();
    for &e in &rec.ends {
        cuts.extend([e - 1, e, e + 1]);
    }
    cuts.extend([rec.header_len - 1, rec.header_len, rec.header_len + 1]);
    for cut in cuts {
        let cut = cut.min(rec.bytes.len());
        let bytes = &rec.bytes[..cut];
        if cut < rec.header_len {
            let e = RecordingReader::open(bytes)
                .err()
                .expect("header cut must fail");
            assert!(
                matches!(e.kind, CodecErrorKind::Truncated),
                "cut {cut}: {e}"
            );
            assert_eq!(e.frame, None);
            assert!(e.to_string().starts_with("header: truncated"), "{e}");
            continue;
        }
        let complete = rec.ends.iter().filter(|&&e| e <= cut).count();
        let (got, err) = read_all(bytes);
        assert_eq!(got.as_slice(), &frames[..complete], "cut {cut}");
        let clean = cut == rec.header_len || rec.ends.contains(&cut);
        match err {
            None => assert!(clean, "cut {cut}: mid-frame cut read as clean EOF"),
            Some(e) => {
                assert!(!clean, "cut {cut}: {e}");
                assert!(
                    matches!(e.kind, CodecErrorKind::Truncated),
                    "cut {cut}: {e}"
                );
                assert_eq!(e.frame, Some(complete as u64));
                assert_eq!(e.offset, rec.starts[complete] as u64);
                let msg = e.to_string();
                assert!(
                    msg.starts_with(&format!(
                        "byte {}, frame {complete}: ",
                        rec.starts[complete]
                    )),
                    "{msg}"
                );
            }
        }
    }
}

/// Flips bits inside frame `k` of the recording and expects the frames
/// before it, then an error for frame `k` at its start, then frame `k + 1`.
fn check_flip(rec: &Rec, frames: &[Frame], k: usize, pos: usize, mask: u8) {
    let mut bytes = rec.bytes.clone();
    bytes[pos] ^= mask;
    let mut r = RecordingReader::open(bytes.as_slice()).unwrap();
    let mut f = empty();
    for want in &frames[..k] {
        assert!(r.next_frame(&mut f).unwrap());
        assert_eq!(&f, want);
    }
    let e = r
        .next_frame(&mut f)
        .expect_err("damaged frame read as good");
    assert!(
        matches!(
            e.kind,
            CodecErrorKind::BadCrc | CodecErrorKind::BadFraming | CodecErrorKind::Decode(_)
        ),
        "byte {pos} ^ {mask:#x}: {e}"
    );
    assert_eq!(e.frame, Some(k as u64), "{e}");
    assert_eq!(e.offset, rec.starts[k] as u64, "{e}");
    assert!(
        e.to_string()
            .starts_with(&format!("byte {}, frame {k}: ", rec.starts[k])),
        "{e}"
    );
    // Resync: the next call returns the following good frame.
    assert!(r.next_frame(&mut f).unwrap());
    assert_eq!(f, frames[k + 1]);
    assert_eq!(r.frames_read(), k as u64 + 2);
    assert_eq!(r.frames_damaged(), 1);
}

#[test]
fn bit_flip_reports_the_damaged_frame_then_resyncs() {
    let frames = frames();
    let rec = record(&frames);
    // A big frame, flipped in several places.
    let k = 9;
    let (s, e) = (rec.starts[k], rec.ends[k] - 1);
    for pos in [s, s + 1, s + 2, (s + e) / 2, e - 5, e - 1] {
        for mask in [0x01, 0x10, 0x80] {
            if rec.bytes[pos] ^ mask != 0 {
                check_flip(&rec, &frames, k, pos, mask);
            }
        }
    }
    // A small frame (no people, no scene), every byte and bit: a flip that
    // turns a byte into the delimiter would split the record, so skip those.
    let small: Vec<Frame> = (0..4)
        .map(|i| {
            let mut f = frames[i].clone();
            f.people.clear();
            f.semantics = Scene::Absent;
            f.depth = Scene::Absent;
            f
        })
        .collect();
    let rec = record(&small);
    for pos in rec.starts[1]..rec.ends[1] - 1 {
        for bit in 0..8 {
            let mask = 1u8 << bit;
            if rec.bytes[pos] ^ mask != 0 {
                check_flip(&rec, &small, 1, pos, mask);
            }
        }
    }
}

#[test]
fn file_replay_stops_at_first_error() {
    let frames = frames();
    let rec = record(&frames);
    let mut bytes = rec.bytes.clone();
    bytes[rec.starts[6] + 10] ^= 0x40;
    let (got, err) = read_all(&bytes);
    assert_eq!(got.as_slice(), &frames[..6]);
    let e = err.unwrap();
    assert_eq!(e.frame, Some(6));
}

#[test]
fn garbage_between_frames_is_one_error_then_resync() {
    let frames = frames();
    let rec = record(&frames);
    // Junk where frame 3 should start, ended by a delimiter (e.g. a feeder
    // that died mid-frame and restarted with a fresh 0x00).
    let at = rec.starts[3];
    let mut bytes = rec.bytes[..at].to_vec();
    bytes.extend_from_slice(&[7, 1, 2, 3, 250, 9, 9]);
    bytes.push(0);
    bytes.extend_from_slice(&rec.bytes[at..]);

    let mut r = RecordingReader::open(bytes.as_slice()).unwrap();
    let mut f = empty();
    for want in &frames[..3] {
        assert!(r.next_frame(&mut f).unwrap());
        assert_eq!(&f, want);
    }
    let e = r.next_frame(&mut f).unwrap_err();
    assert_eq!((e.offset, e.frame), (at as u64, Some(3)), "{e}");
    for want in &frames[3..] {
        assert!(r.next_frame(&mut f).unwrap());
        assert_eq!(&f, want);
    }
    assert!(!r.next_frame(&mut f).unwrap());
    assert_eq!(r.frames_read(), frames.len() as u64 + 1);
    assert_eq!(r.frames_damaged(), 1);
}

#[test]
fn empty_records_are_skipped() {
    // A lone 0x00 (a feeder's "start clean" marker) is not a frame.
    let frames = frames();
    let rec = record(&frames[..3]);
    let mut bytes = rec.bytes[..rec.ends[0]].to_vec();
    bytes.extend_from_slice(&[0, 0, 0]);
    bytes.extend_from_slice(&rec.bytes[rec.ends[0]..]);
    let (got, err) = read_all(&bytes);
    assert!(err.is_none());
    assert_eq!(got.as_slice(), &frames[..3]);
}

#[test]
fn over_long_record_is_too_long_then_resync() {
    let frames = frames();
    let rec = record(&frames[..4]);
    let at = rec.starts[2];
    let mut bytes = rec.bytes[..at].to_vec();
    bytes.extend(std::iter::repeat_n(0x5a, 3 * MAX_FRAME_BYTES));
    bytes.push(0);
    bytes.extend_from_slice(&rec.bytes[at..]);

    let mut r = RecordingReader::open(bytes.as_slice()).unwrap();
    let mut f = empty();
    for want in &frames[..2] {
        assert!(r.next_frame(&mut f).unwrap());
        assert_eq!(&f, want);
    }
    let e = r.next_frame(&mut f).unwrap_err();
    assert!(matches!(e.kind, CodecErrorKind::TooLong), "{e}");
    assert_eq!((e.offset, e.frame), (at as u64, Some(2)));
    assert!(e.to_string().contains("frame 2"), "{e}");
    assert!(r.next_frame(&mut f).unwrap());
    assert_eq!(f, frames[2]);
    assert!(r.next_frame(&mut f).unwrap());
    assert_eq!(f, frames[3]);
    assert!(!r.next_frame(&mut f).unwrap());

    // Junk without any delimiter up to EOF: one TooLong, then a clean end.
    let mut bytes = rec.bytes.clone();
    bytes.extend(std::iter::repeat_n(0x5a, 2 * MAX_FRAME_BYTES));
    let mut r = RecordingReader::open(bytes.as_slice()).unwrap();
    for _ in 0..4 {
        assert!(r.next_frame(&mut f).unwrap());
    }
    let e = r.next_frame(&mut f).unwrap_err();
    assert!(matches!(e.kind, CodecErrorKind::TooLong), "{e}");
    assert_eq!(e.frame, Some(4));
    assert!(!r.next_frame(&mut f).unwrap());
}

/// The same serde layout as `Frame`, with a std Vec so it can hold any number of people.
#[derive(Serialize)]
struct WideFrame {
    t_us: u64,
    pose: WearerPose,
    people: Vec<Person>,
    semantics: Scene,
    depth: Scene,
}

#[test]
fn more_people_than_capacity_is_a_clear_error() {
    let frames = frames();
    let rec = record(&frames[..3]);
    let wide = WideFrame {
        t_us: 5,
        pose: frames[0].pose,
        people: (0..MAX_PEOPLE as u32 + 1)
            .map(|i| person(i, 30.0))
            .collect(),
        semantics: Scene::Absent,
        depth: Scene::Absent,
    };
    let mut body = postcard::to_stdvec(&wide).unwrap();
    body.extend_from_slice(&crc32fast::hash(&body).to_le_bytes());
    let mut framed = cobs::encode_vec(&body);
    framed.push(0);

    let at = rec.starts[1];
    let mut bytes = rec.bytes[..at].to_vec();
    bytes.extend_from_slice(&framed);
    bytes.extend_from_slice(&rec.bytes[at..]);

    let mut r = RecordingReader::open(bytes.as_slice()).unwrap();
    let mut f = empty();
    assert!(r.next_frame(&mut f).unwrap());
    let e = r.next_frame(&mut f).unwrap_err();
    assert!(
        matches!(e.kind, CodecErrorKind::TooManyPeople { count: 6 }),
        "{e}"
    );
    assert_eq!((e.offset, e.frame), (at as u64, Some(1)));
    let msg = e.to_string();
    assert!(
        msg.contains("frame 1") && msg.contains("people: more than 5"),
        "{msg}"
    );
    // The stream goes on.
    assert!(r.next_frame(&mut f).unwrap());
    assert_eq!(f, frames[1]);
}

fn open_err(bytes: &[u8]) -> CodecError {
    RecordingReader::open(bytes)
        .err()
        .expect("open should fail")
}

#[test]
fn bad_magic() {
    let mut bytes = record(&frames()[..1]).bytes;
    bytes[0] = b'X';
    let e = open_err(&bytes);
    assert!(matches!(e.kind, CodecErrorKind::BadMagic));
    assert_eq!(e.to_string(), "header: bad magic (not an egonav recording)");
}

#[test]
fn bad_version() {
    let mut bytes = record(&frames()[..1]).bytes;
    bytes[8..10].copy_from_slice(&7u16.to_le_bytes());
    let e = open_err(&bytes);
    assert!(matches!(e.kind, CodecErrorKind::UnsupportedVersion(7)));
    let msg = e.to_string();
    assert!(
        msg.starts_with("header: unsupported format version 7"),
        "{msg}"
    );
}

#[test]
fn bad_header_crc() {
    let mut bytes = record(&frames()[..1]).bytes;
    bytes[20] ^= 0x04; // inside the postcard header
    let e = open_err(&bytes);
    assert!(matches!(e.kind, CodecErrorKind::BadCrc));
    assert_eq!(e.offset, 14);
    assert_eq!(e.to_string(), "header: CRC mismatch (header damaged)");
}

#[test]
fn absurd_header_length() {
    let mut bytes = record(&[]).bytes;
    bytes[10..14].copy_from_slice(&u32::MAX.to_le_bytes());
    let e = open_err(&bytes);
    assert!(matches!(e.kind, CodecErrorKind::TooLong), "{e}");
}

#[test]
fn header_for_other_frame_shapes_is_refused() {
    let mut h = header();
    h.keypoints = 17;
    let e = open_err(&encode_header(&h).unwrap());
    assert!(matches!(
        e.kind,
        CodecErrorKind::HeaderShape {
            field: "keypoints",
            got: 17
        }
    ));
    assert!(e.to_string().contains("keypoints is 17"), "{e}");
    let mut h = header();
    h.max_people = 9;
    let e = open_err(&encode_header(&h).unwrap());
    assert!(matches!(
        e.kind,
        CodecErrorKind::HeaderShape {
            field: "max_people",
            ..
        }
    ));
    let mut h = header();
    h.code_dim = MAX_CODE as u16 + 1;
    let e = open_err(&encode_header(&h).unwrap());
    assert!(matches!(
        e.kind,
        CodecErrorKind::HeaderShape {
            field: "code_dim",
            ..
        }
    ));
}

#[test]
fn empty_and_short_inputs() {
    for bytes in [&b""[..], &MAGIC[..5], &MAGIC[..]] {
        let e = open_err(bytes);
        assert!(matches!(e.kind, CodecErrorKind::Truncated), "{e}");
    }
}

/// A live source: a few bytes per read, and past the header "no data yet"
/// (WouldBlock, as from a socket read timeout) and EINTR errors in between.
struct Trickle<'a> {
    bytes: &'a [u8],
    pos: usize,
    calls: usize,
    faults_from: usize,
}

impl Read for Trickle<'_> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        self.calls += 1;
        if self.pos >= self.faults_from {
            match self.calls % 5 {
                0 => return Err(io::ErrorKind::WouldBlock.into()),
                1 => return Err(io::ErrorKind::Interrupted.into()),
                _ => {}
            }
        }
        let n = (self.calls % 7 + 1)
            .min(buf.len())
            .min(self.bytes.len() - self.pos);
        buf[..n].copy_from_slice(&self.bytes[self.pos..self.pos + n]);
        self.pos += n;
        Ok(n)
    }
}

#[test]
fn live_reader_survives_io_errors_mid_frame() {
    let frames = frames();
    let rec = record(&frames);
    let src = Trickle {
        bytes: &rec.bytes,
        pos: 0,
        calls: 0,
        faults_from: rec.header_len,
    };
    let mut r = RecordingReader::open(src).unwrap();
    let mut f = empty();
    let mut got = Vec::new();
    let mut would_block = 0;
    loop {
        match r.next_frame(&mut f) {
            Ok(true) => got.push(f.clone()),
            Ok(false) => break,
            Err(CodecError {
                kind: CodecErrorKind::Io(e),
                ..
            }) if e.kind() == io::ErrorKind::WouldBlock => would_block += 1,
            Err(e) => panic!("{e}"),
        }
    }
    assert!(would_block > 0);
    assert_eq!(got, frames);
    assert_eq!(r.frames_damaged(), 0);
}

#[test]
fn reader_and_writer_do_not_allocate_per_frame() {
    let frames = frames();
    let mut out = vec![0u8; 1 << 20];
    let used;
    {
        let mut w = RecordingWriter::new(Cursor::new(out.as_mut_slice()), &header()).unwrap();
        let before = allocs();
        for f in &frames {
            w.write_frame(f).unwrap();
        }
        assert_eq!(allocs() - before, 0, "writer allocated");
        used = w.offset() as usize;
    }
    let bytes = &out[..used];
    let mut r = RecordingReader::open(bytes).unwrap();
    let mut f = empty();
    let mut n = 0;
    let before = allocs();
    while r.next_frame(&mut f).unwrap() {
        n += 1;
    }
    assert_eq!(allocs() - before, 0, "reader allocated");
    assert_eq!(n, frames.len());

    // Damage, too, is reported without allocating.
    let mut damaged = bytes.to_vec();
    for i in (200..damaged.len()).step_by(997) {
        damaged[i] ^= 0x21;
    }
    let mut r = RecordingReader::open(damaged.as_slice()).unwrap();
    let mut errors = 0;
    let before = allocs();
    loop {
        match r.next_frame(&mut f) {
            Ok(true) => {}
            Ok(false) => break,
            Err(_) => errors += 1,
        }
    }
    assert_eq!(allocs() - before, 0, "reader allocated on damage");
    assert!(errors > 0);
}

// ---- properties ----

/// Any frame the format can carry: every float (NaN and infinities too),
/// every id and time, scenes up to their full capacity.
fn any_frame() -> impl Strategy<Value = Frame> {
    let value = prop_oneof![proptest::num::f32::ANY, -1000.0f32..1000.0].boxed();
    common::strategy::frame(&common::strategy::Space {
        orientation: proptest::array::uniform4(value.clone()).boxed(),
        value,
        track_ids: any::<u32>().boxed(),
        t_us: any::<u64>().boxed(),
        code_len: 0..MAX_CODE + 1,
        map_cells: 0..MAX_MAP_CELLS + 1,
        map_side_mod: 256,
    })
}

/// Reads everything, through every error, and checks the reader terminates.
fn drain(bytes: &[u8]) {
    let Ok(mut r) = RecordingReader::open(bytes) else {
        return;
    };
    let mut f = empty();
    for _ in 0..=bytes.len() + 1 {
        match r.next_frame(&mut f) {
            Ok(false) => return,
            Ok(true) => {}
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.starts_with("byte ") && !msg.contains('\n'), "{msg}");
            }
        }
    }
    panic!("reader did not reach the end of {} bytes", bytes.len());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn random_frames_round_trip(frames in proptest::collection::vec(any_frame(), 0..4)) {
        let rec = record(&frames);
        let mut r = RecordingReader::open(rec.bytes.as_slice()).unwrap();
        let mut f = empty();
        for (i, want) in frames.iter().enumerate() {
            prop_assert!(r.next_frame(&mut f).unwrap());
            // Byte-exact (NaN != NaN, so compare encodings, not values).
            prop_assert_eq!(wire(&f), &rec.bytes[rec.starts[i]..rec.ends[i]]);
            prop_assert_eq!(postcard::to_stdvec(&f).unwrap(), postcard::to_stdvec(want).unwrap());
        }
        prop_assert!(!r.next_frame(&mut f).unwrap());
    }

    #[test]
    fn random_bytes_never_panic(junk in proptest::collection::vec(any::<u8>(), 0..3000)) {
        // Raw junk (nearly always refused at the header) ...
        drain(&junk);
        // ... and junk after a valid header.
        let mut bytes = encode_header(&header()).unwrap();
        bytes.extend_from_slice(&junk);
        drain(&bytes);
    }

    #[test]
    fn damaged_recordings_never_panic(
        flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
        cut in any::<prop::sample::Index>(),
    ) {
        let frames: Vec<Frame> = frames().into_iter().take(6).collect();
        let mut bytes = record(&frames).bytes;
        for (i, v) in flips {
            let i = i.index(bytes.len());
            bytes[i] = v;
        }
        let cut = cut.index(bytes.len() + 1);
        drain(&bytes[..cut]);
    }
}
