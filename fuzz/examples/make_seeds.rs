//! Writes the fuzz seeds (fuzz/seeds/<target>/) from the shipped
//! recordings and configs and from tiny random model files, all small
//! (a few KB each). Run from anywhere:
//!
//! ```sh
//! cargo run --manifest-path fuzz/Cargo.toml --example make_seeds
//! ```
//!
//! Deterministic: running it again rewrites the same files.

use std::fs;
use std::path::{Path, PathBuf};

use egonav::frame::codec::{MAX_FRAME_BYTES, RecordingReader, encode_frame};
use egonav::frame::{Frame, Scene, TrackState, WearerPose};
use egonav::model::scene::{Input, NoReturn};
use egonav::model::{Fusion, Modality, ModelFile, ModelSpec, Output, PosEncoding, SceneEncoder};
use egonav_fuzz::frame_bodies;

/// The first `n` frames of a recording, made small: at most 2 people and
/// scene maps cut to 8 × 5 cells (the fuzzer runs faster on small inputs;
/// every field kind is still there). Returns the wire bytes.
fn small_frames(rec: &[u8], n: usize) -> Vec<u8> {
    let mut reader = RecordingReader::open(rec).unwrap();
    let mut frame = Frame::bare(
        0,
        WearerPose {
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
            state: TrackState::Lost,
        },
    );
    let mut out = Vec::new();
    let mut buf = vec![0u8; MAX_FRAME_BYTES];
    for _ in 0..n {
        if !reader.next_frame(&mut frame).unwrap() {
            break;
        }
        frame.people.truncate(2);
        for scene in [&mut frame.semantics, &mut frame.depth] {
            match scene {
                Scene::Map(m) => {
                    m.width = 8;
                    m.height = 5;
                    m.cells.truncate(40);
                }
                Scene::Code(c) => c.truncate(8),
                Scene::Absent => {}
            }
        }
        let len = encode_frame(&frame, &mut buf).unwrap();
        out.extend_from_slice(&buf[..len]);
    }
    out
}

/// Length of the recording preamble: magic, version, header length, header, CRC.
fn header_len(rec: &[u8]) -> usize {
    let n = u32::from_le_bytes(rec[10..14].try_into().unwrap()) as usize;
    14 + n + 4
}

/// The first `n` records (each with its 0x00) of a frame part.
fn first_records(frames: &[u8], n: usize) -> &[u8] {
    let mut end = 0;
    for _ in 0..n {
        match frames[end..].iter().position(|&b| b == 0) {
            Some(i) => end += i + 1,
            None => return &frames[..end],
        }
    }
    &frames[..end]
}

/// Frames a recording decodes to before its end or first error.
fn count_frames(rec: &[u8]) -> usize {
    let mut reader = RecordingReader::open(rec).unwrap();
    let mut frame = Frame::bare(
        0,
        WearerPose {
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
            state: TrackState::Lost,
        },
    );
    let mut n = 0;
    while let Ok(true) = reader.next_frame(&mut frame) {
        n += 1;
    }
    n
}

fn write(dir: &Path, name: &str, bytes: &[u8]) {
    fs::create_dir_all(dir).unwrap();
    fs::write(dir.join(name), bytes).unwrap();
    println!("{:>7} B  {}", bytes.len(), dir.join(name).display());
}

fn spec(fusion: Fusion, modalities: Vec<Modality>, pos: PosEncoding, code_dim: u32) -> ModelSpec {
    ModelSpec {
        d_model: 8,
        ff: 8,
        heads: 2,
        enc_layers: 1,
        dec_layers: 1,
        t_obs: 3,
        t_pred: 2,
        modalities,
        fusion,
        pos,
        code_dim,
        output: Output::CvResidual,
    }
}

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let seeds = root.join("fuzz/seeds");

    // recording and live_frames: prefixes of the shipped recordings.
    let mut recs: Vec<_> = fs::read_dir(root.join("sim-inputs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "egr"))
        .collect();
    recs.sort();
    for path in &recs {
        let stem = path.file_stem().unwrap().to_str().unwrap();
        let rec = fs::read(path).unwrap();
        let h = header_len(&rec);
        let frames = &rec[h..];
        let small = small_frames(&rec, 3);
        let dir = seeds.join("recording");
        write(&dir, &format!("{stem}-header.egr"), &rec[..h]);
        // One frame as recorded (maps 48 × 27, all its people).
        write(
            &dir,
            &format!("{stem}-1frame.egr"),
            &[&rec[..h], first_records(frames, 1)].concat(),
        );
        let three = [&rec[..h], &small[..]].concat();
        assert_eq!(count_frames(&three), 3, "{stem}: the small frames decode");
        let mut stream = Vec::new();
        egonav_fuzz::frame_stream(&frame_bodies(&small, 3), &mut stream);
        assert_eq!(count_frames(&stream), 3, "{stem}: the bodies seed rewraps");
        write(&dir, &format!("{stem}-3small.egr"), &three);
        // Cut inside the third frame: the truncated-frame path.
        write(&dir, &format!("{stem}-cut.egr"), &three[..three.len() - 40]);
        // Bodies for the CRC-fixing mode (input without the magic).
        write(
            &dir,
            &format!("{stem}-bodies.bin"),
            &frame_bodies(&small, 3),
        );
        write(&dir, &format!("{stem}-1body.bin"), &frame_bodies(frames, 1));

        let dir = seeds.join("live_frames");
        write(
            &dir,
            &format!("{stem}-1frame.bin"),
            first_records(frames, 1),
        );
        write(&dir, &format!("{stem}-3small.bin"), &small);
        // A bit flipped in the second frame: one resync, then frames again.
        let mut flipped = small.clone();
        let second = first_records(&small, 1).len() + 17;
        flipped[second] ^= 0x10;
        write(&dir, &format!("{stem}-flipped.bin"), &flipped);
        // Joined mid-stream: the tail of a frame, then whole frames.
        let one = first_records(&small, 1).len();
        write(&dir, &format!("{stem}-midstream.bin"), &small[one / 2..]);
    }

    // config: the shipped profiles, and the default with its optional parts on.
    let dir = seeds.join("config");
    let mut tomls: Vec<_> = fs::read_dir(root.join("firmware-config"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    tomls.sort();
    for path in &tomls {
        let text = fs::read_to_string(path).unwrap();
        write(
            &dir,
            path.file_name().unwrap().to_str().unwrap(),
            text.as_bytes(),
        );
    }
    let default = fs::read_to_string(root.join("firmware-config/default.toml")).unwrap();
    let full = default
        .replace("# [output.haptic.pwm]", "[output.haptic.pwm]")
        .replace("# root = ", "root = ")
        .replace("# chip = ", "chip = ")
        .replace("# channels = ", "channels = ")
        .replace("# period_ns = ", "period_ns = ")
        .replace("# command = ", "command = ")
        .replace("# args = ", "args = ");
    write(&dir, "default-full.toml", full.as_bytes());

    // model_file: tiny random models (d_model 8), f32 and int8, each as a
    // whole file (magic mode) and as version byte + payload (CRC-fixing mode).
    let dir = seeds.join("model_file");
    let semantics = SceneEncoder::random(Input::OneHot { classes: 5 }, 4, 3, &[2], 4, 7);
    let depth = SceneEncoder::random(
        Input::Depth {
            scale: 1.0,
            no_return: NoReturn::Channel,
        },
        4,
        3,
        &[2],
        4,
        8,
    );
    let models = [
        (
            "avg-y",
            spec(Fusion::AvgPool, vec![], PosEncoding::Sinusoidal, 0),
            vec![],
        ),
        (
            "max-cb",
            spec(
                Fusion::MaxPool,
                vec![Modality::Center, Modality::Box],
                PosEncoding::Learned,
                0,
            ),
            vec![],
        ),
        (
            "linear-c",
            spec(
                Fusion::Linear,
                vec![Modality::Center],
                PosEncoding::Sinusoidal,
                0,
            ),
            vec![],
        ),
        (
            "cxa-p",
            spec(
                Fusion::Cxa,
                vec![Modality::Pose],
                PosEncoding::Sinusoidal,
                0,
            ),
            vec![],
        ),
        (
            "cxa-sd",
            spec(
                Fusion::Cxa,
                vec![Modality::Semantics, Modality::Depth],
                PosEncoding::Sinusoidal,
                4,
            ),
            vec![semantics, depth],
        ),
    ];
    for (i, (name, spec, scene)) in models.into_iter().enumerate() {
        let mut m = ModelFile::random(&spec, 100 + i as u64);
        m.scene = scene;
        m.validate().unwrap();
        for (precision, model) in [("f32", m.clone()), ("int8", m.quantized())] {
            let bytes = model.to_bytes().unwrap();
            ModelFile::from_bytes(&bytes, name).expect("a seed model loads");
            write(&dir, &format!("{name}-{precision}.egm"), &bytes);
            let payload = &bytes[18..bytes.len() - 4];
            // Version byte 2 → format version 4 (see egonav_fuzz::model_file_bytes).
            let wrapped_seed = [&[2u8][..], payload].concat();
            let mut wrapped = Vec::new();
            egonav_fuzz::model_file_bytes(&wrapped_seed, &mut wrapped);
            assert_eq!(wrapped, bytes, "the payload seed wraps back to the file");
            write(&dir, &format!("{name}-{precision}.payload"), &wrapped_seed);
        }
    }
    // The shipped model's first 4 KB: its real spec and first tensors (truncated).
    let shipped = fs::read(root.join("models/cxa-int8.egm")).unwrap();
    write(&dir, "cxa-int8-prefix.egm", &shipped[..4096]);
}
