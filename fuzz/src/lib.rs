//! Helpers shared by the fuzz targets and `make_seeds`.
//!
//! Both egonav file formats put a CRC32 over their contents, so random
//! mutations of a valid file almost never get past the CRC check. Each of
//! the `recording` and `model_file` targets therefore reads its input two
//! ways, chosen by its first bytes:
//!
//! - input that starts with the format's magic (or is a prefix of it) goes
//!   to the reader exactly as it is (the CRC checks included);
//! - any other input is first wrapped into a well-formed file with correct
//!   CRCs (`frame_stream`, `model_file_bytes`), so the fuzzer reaches the
//!   decoders and the checks behind the CRC.

use std::io::{self, Read};
use std::path::Path;
use std::sync::OnceLock;

use egonav::config::Config;
use egonav::frame::codec::{Header, MAX_FRAME_BYTES, encode_header};
use egonav::frame::{Camera, MAX_CODE};

/// The runtime's default board profile (`firmware-config/default.toml`),
/// parsed once.
pub fn default_config() -> &'static Config {
    static CFG: OnceLock<Config> = OnceLock::new();
    CFG.get_or_init(|| {
        let text = include_str!("../../firmware-config/default.toml");
        Config::parse(text, Path::new("firmware-config/default.toml"))
            .expect("firmware-config/default.toml parses")
    })
}

/// The header of a live stream from this build's camera stack: default
/// camera, 648-float scene codes (what the shipped recordings carry).
pub fn live_header() -> &'static [u8] {
    static H: OnceLock<Vec<u8>> = OnceLock::new();
    H.get_or_init(|| {
        let h = Header::new(Camera::default(), MAX_CODE as u16, "fuzz live stream");
        encode_header(&h).expect("default header encodes")
    })
}

/// True if `data` should go to a reader as it is: it starts with `magic`,
/// or it is shorter than `magic` and a prefix of it (the truncated-header paths).
pub fn starts_with_magic(data: &[u8], magic: &[u8]) -> bool {
    if data.len() < magic.len() {
        magic.starts_with(data)
    } else {
        data.starts_with(magic)
    }
}

/// Wraps raw frame bodies into a recording: `live_header()`, then per body
/// its postcard bytes + CRC32, COBS-encoded, 0x00-ended.
///
/// `data` is a list of bodies, each a u16 LE length then that many bytes
/// (the last body takes what is left if it is shorter than announced).
/// Bodies are cut to what fits in one wire frame.
pub fn frame_stream(data: &[u8], out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(live_header());
    let mut rest = data;
    let mut plain = Vec::with_capacity(MAX_FRAME_BYTES);
    let mut enc = vec![0u8; cobs::max_encoding_length(MAX_FRAME_BYTES + 4)];
    while rest.len() >= 2 {
        let len = usize::from(u16::from_le_bytes([rest[0], rest[1]]));
        rest = &rest[2..];
        let n = len.min(rest.len()).min(MAX_FRAME_BYTES);
        let (body, tail) = rest.split_at(n);
        rest = tail;
        plain.clear();
        plain.extend_from_slice(body);
        plain.extend_from_slice(&crc32fast::hash(body).to_le_bytes());
        let m = cobs::encode(&plain, &mut enc);
        out.extend_from_slice(&enc[..m]);
        out.push(0);
    }
}

/// The inverse of `frame_stream` for a valid recording's frame part: each
/// record's body (COBS-decoded, CRC stripped) as u16 LE length + bytes.
/// Records that do not decode are skipped.
pub fn frame_bodies(frames: &[u8], max_bodies: usize) -> Vec<u8> {
    let mut out = Vec::new();
    for rec in frames
        .split(|&b| b == 0)
        .filter(|r| !r.is_empty())
        .take(max_bodies)
    {
        let Ok(plain) = cobs::decode_vec(rec) else {
            continue;
        };
        if plain.len() < 4 {
            continue;
        }
        let body = &plain[..plain.len() - 4];
        out.extend_from_slice(&(body.len() as u16).to_le_bytes());
        out.extend_from_slice(body);
    }
    out
}

/// Wraps a model payload into a model file with a correct length and CRC.
/// `data[0]` picks the format version (2, 3 or 4); the rest is the payload.
pub fn model_file_bytes(data: &[u8], out: &mut Vec<u8>) {
    out.clear();
    let (version, payload) = match data.split_first() {
        Some((&v, p)) => (2 + u16::from(v % 3), p),
        None => (egonav::model::VERSION, data),
    };
    out.extend_from_slice(&egonav::model::MAGIC);
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(payload);
    out.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
}

/// A reader that hands out `data` in pieces of 1..=max_chunk bytes (sizes
/// from a seeded generator), like a socket or a serial port does.
pub struct Chunked<'a> {
    data: &'a [u8],
    state: u64,
    max_chunk: usize,
}

impl<'a> Chunked<'a> {
    pub fn new(data: &'a [u8], seed: u64, max_chunk: usize) -> Self {
        Chunked {
            data,
            state: seed | 1,
            max_chunk: max_chunk.max(1),
        }
    }
}

impl Read for Chunked<'_> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        // xorshift64
        self.state ^= self.state << 13;
        self.state ^= self.state >> 7;
        self.state ^= self.state << 17;
        let want = 1 + (self.state as usize) % self.max_chunk;
        let n = want.min(buf.len()).min(self.data.len());
        buf[..n].copy_from_slice(&self.data[..n]);
        self.data = &self.data[n..];
        Ok(n)
    }
}
