//! The recording file format, which is also the live wire format.
//!
//! One format for both, so a recorded walk replays through exactly the code a
//! live feeder exercises. Each frame is postcard + CRC32, COBS-framed and
//! ended by 0x00: damage stays inside one frame, and a live reader
//! resynchronises at the next 0x00. Reading and writing use buffers allocated
//! once, so the per-frame path does not allocate.
//!
//! Layout: `MAGIC`, u16 LE version, u32 LE header length, postcard `Header`,
//! u32 LE CRC32 of the header bytes, then frames until end of input.

use std::fmt;
use std::io::{self, Read, Write};

use postcard::ser_flavors::{Cobs, Flavor, Slice};
use serde::{Deserialize, Serialize};

use crate::frame::{Camera, Frame, KEYPOINTS, MAX_CODE, MAX_MAP_CELLS, MAX_PEOPLE};

pub const MAGIC: [u8; 8] = *b"EGONAVR\0";
pub const VERSION: u16 = 1;

/// Upper bound of one postcard-encoded `Frame` (varints at their longest).
pub const MAX_FRAME_POSTCARD: usize = {
    let pose = 3 * 4 + 4 * 4 + 1;
    let person = 5 + 2 * 4 + 4 * 4 + KEYPOINTS * 3 * 4;
    let code = 3 + MAX_CODE * 4;
    let map = 2 + 3 + MAX_MAP_CELLS;
    let scene = 1 + if code > map { code } else { map };
    10 + pose + 3 + MAX_PEOPLE * person + 2 * scene
};

/// Bytes one framed frame may take on the wire, delimiter included. The
/// largest possible frame is ~7 KB; the rest is slack so a future field does
/// not silently break old readers' bound.
pub const MAX_FRAME_BYTES: usize = 16 * 1024;

const _: () = assert!(cobs::max_encoding_length(MAX_FRAME_POSTCARD + 4) + 2 <= MAX_FRAME_BYTES);

/// A header longer than this is damage, not a header (it is only a few names).
pub(crate) const MAX_HEADER_BYTES: usize = 64 * 1024;

/// Bytes read from the source per `read` call.
const READ_BUF: usize = 8 * 1024;

/// The recording's header: what produced it and the shape of its frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub version: u16,
    pub camera: Camera,
    pub keypoints: u16,
    pub max_people: u16,
    pub code_dim: u16,
    pub source: String,
}

impl Header {
    /// A header for frames of this build's shape.
    pub fn new(camera: Camera, code_dim: u16, source: impl Into<String>) -> Self {
        Header {
            version: VERSION,
            camera,
            keypoints: KEYPOINTS as u16,
            max_people: MAX_PEOPLE as u16,
            code_dim,
            source: source.into(),
        }
    }
}

/// A recording or stream that cannot be read past a point.
#[derive(Debug)]
pub struct CodecError {
    /// Byte offset where the damage starts.
    pub offset: u64,
    /// Index of the frame being read (None while reading the header).
    pub frame: Option<u64>,
    pub kind: CodecErrorKind,
}

#[derive(Debug)]
pub enum CodecErrorKind {
    Io(std::io::Error),
    BadMagic,
    UnsupportedVersion(u16),
    Truncated,
    BadCrc,
    BadFraming,
    Decode(postcard::Error),
    TooLong,
    /// A frame lists more people than `MAX_PEOPLE` (the writer's build keeps more).
    TooManyPeople {
        count: u64,
    },
    /// A header field describing frames this build cannot hold
    /// (`keypoints` ≠ `KEYPOINTS`, `max_people` > `MAX_PEOPLE`, `code_dim` > `MAX_CODE`).
    HeaderShape {
        field: &'static str,
        got: u16,
    },
}

impl CodecError {
    fn header(offset: u64, kind: CodecErrorKind) -> Self {
        CodecError {
            offset,
            frame: None,
            kind,
        }
    }

    /// The same error placed at a stream position, for callers of
    /// `encode_frame` (which does not know where its output goes).
    pub(crate) fn at(mut self, offset: u64, frame: u64) -> Self {
        self.offset = offset;
        self.frame = Some(frame);
        self
    }
}

impl fmt::Display for CodecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let what = if self.frame.is_some() {
            "frame"
        } else {
            "header"
        };
        match self.frame {
            Some(i) => write!(f, "byte {}, frame {i}: ", self.offset)?,
            None => f.write_str("header: ")?,
        }
        match &self.kind {
            CodecErrorKind::Io(e) => write!(f, "I/O error: {e}"),
            CodecErrorKind::BadMagic => f.write_str("bad magic (not an egonav recording)"),
            CodecErrorKind::UnsupportedVersion(v) => write!(
                f,
                "unsupported format version {v} (this build reads version {VERSION})"
            ),
            CodecErrorKind::Truncated => write!(f, "truncated (input ends inside the {what})"),
            CodecErrorKind::BadCrc => write!(f, "CRC mismatch ({what} damaged)"),
            CodecErrorKind::BadFraming => write!(f, "bad framing ({what} damaged)"),
            CodecErrorKind::Decode(e) => write!(f, "cannot decode ({what} damaged): {e}"),
            CodecErrorKind::TooLong if self.frame.is_some() => write!(
                f,
                "no frame delimiter within {MAX_FRAME_BYTES} bytes (frame damaged)"
            ),
            CodecErrorKind::TooLong => write!(f, "longer than {MAX_HEADER_BYTES} bytes"),
            CodecErrorKind::TooManyPeople { count } => {
                write!(f, "people: more than {MAX_PEOPLE} ({count})")
            }
            CodecErrorKind::HeaderShape { field, got } => {
                let (rel, n) = match *field {
                    "keypoints" => ("", KEYPOINTS),
                    "max_people" => ("at most ", MAX_PEOPLE),
                    _ => ("at most ", MAX_CODE),
                };
                write!(f, "{field} is {got}, this build reads {rel}{n}")
            }
        }
    }
}

impl std::error::Error for CodecError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match &self.kind {
            CodecErrorKind::Io(e) => Some(e),
            CodecErrorKind::Decode(e) => Some(e),
            _ => None,
        }
    }
}

/// Postcard flavor that CRCs the bytes on their way into the COBS flavor, so
/// the CRC lands inside the COBS frame without a second buffer.
struct Crc32<F> {
    inner: F,
    hasher: crc32fast::Hasher,
}

impl<F: Flavor> Flavor for Crc32<F> {
    type Output = F::Output;

    fn try_push(&mut self, b: u8) -> postcard::Result<()> {
        self.hasher.update(&[b]);
        self.inner.try_push(b)
    }

    fn try_extend(&mut self, data: &[u8]) -> postcard::Result<()> {
        self.hasher.update(data);
        self.inner.try_extend(data)
    }

    fn finalize(mut self) -> postcard::Result<F::Output> {
        let crc = self.hasher.finalize();
        self.inner.try_extend(&crc.to_le_bytes())?;
        self.inner.finalize()
    }
}

/// Encodes one frame as it goes on the wire (COBS frame + 0x00) into `buf`;
/// returns the bytes used. `MAX_FRAME_BYTES` always suffices. An error has
/// offset and frame 0; see `CodecError::at`.
pub fn encode_frame(frame: &Frame, buf: &mut [u8]) -> Result<usize, CodecError> {
    let kind = |e: postcard::Error| match e {
        postcard::Error::SerializeBufferFull => CodecErrorKind::TooLong,
        e => CodecErrorKind::Decode(e),
    };
    let err = |e| CodecError {
        offset: 0,
        frame: Some(0),
        kind: kind(e),
    };
    let cobs = Cobs::try_new(Slice::new(buf)).map_err(err)?;
    let flavor = Crc32 {
        inner: cobs,
        hasher: crc32fast::Hasher::new(),
    };
    let out = postcard::serialize_with_flavor(frame, flavor).map_err(err)?;
    Ok(out.len())
}

/// The preamble of a recording or live stream: magic, version and header.
pub fn encode_header(header: &Header) -> Result<Vec<u8>, CodecError> {
    let body = postcard::to_stdvec(header)
        .map_err(|e| CodecError::header(0, CodecErrorKind::Decode(e)))?;
    if body.len() > MAX_HEADER_BYTES {
        return Err(CodecError::header(14, CodecErrorKind::TooLong));
    }
    let mut out = Vec::with_capacity(MAGIC.len() + 10 + body.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&(body.len() as u32).to_le_bytes());
    out.extend_from_slice(&body);
    out.extend_from_slice(&crc32fast::hash(&body).to_le_bytes());
    Ok(out)
}

/// Writes a recording, or a live stream (the same bytes) to a socket or port.
/// Each frame is one `write_all`, so an unbuffered socket sends one frame per
/// write; wrap a file in a `BufWriter`.
pub struct RecordingWriter<W: Write> {
    w: W,
    buf: Box<[u8]>,
    offset: u64,
    frames: u64,
}

impl<W: Write> RecordingWriter<W> {
    pub fn new(mut w: W, header: &Header) -> Result<Self, CodecError> {
        let pre = encode_header(header)?;
        w.write_all(&pre)
            .map_err(|e| CodecError::header(0, CodecErrorKind::Io(e)))?;
        Ok(RecordingWriter {
            w,
            buf: vec![0; MAX_FRAME_BYTES].into_boxed_slice(),
            offset: pre.len() as u64,
            frames: 0,
        })
    }

    pub fn write_frame(&mut self, frame: &Frame) -> Result<(), CodecError> {
        let (offset, index) = (self.offset, self.frames);
        let n = encode_frame(frame, &mut self.buf).map_err(|e| e.at(offset, index))?;
        self.w.write_all(&self.buf[..n]).map_err(|e| CodecError {
            offset,
            frame: Some(index),
            kind: CodecErrorKind::Io(e),
        })?;
        self.offset += n as u64;
        self.frames += 1;
        Ok(())
    }

    /// Flushes the underlying writer (a live stream after each frame, if buffered).
    pub fn flush(&mut self) -> Result<(), CodecError> {
        self.w.flush().map_err(|e| CodecError {
            offset: self.offset,
            frame: Some(self.frames),
            kind: CodecErrorKind::Io(e),
        })
    }

    pub fn frames_written(&self) -> u64 {
        self.frames
    }

    /// Bytes written so far, header included.
    pub fn offset(&self) -> u64 {
        self.offset
    }

    pub fn finish(mut self) -> Result<W, CodecError> {
        self.flush()?;
        Ok(self.w)
    }
}

/// `R` behind a fixed buffer, counting the absolute offset.
struct Input<R> {
    r: R,
    buf: Box<[u8]>,
    pos: usize,
    len: usize,
    /// Offset of `buf[pos]` in the stream.
    offset: u64,
}

impl<R: Read> Input<R> {
    /// Refills an exhausted buffer; Ok(0) at end of input.
    fn fill(&mut self) -> io::Result<usize> {
        debug_assert_eq!(self.pos, self.len);
        loop {
            match self.r.read(&mut self.buf) {
                Ok(n) => {
                    self.pos = 0;
                    self.len = n;
                    return Ok(n);
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e),
            }
        }
    }

    fn consume(&mut self, n: usize) {
        self.pos += n;
        self.offset += n as u64;
    }

    /// Fills `dst` completely, or says where the input ended.
    fn read_exact(&mut self, dst: &mut [u8]) -> Result<(), CodecError> {
        let start = self.offset;
        let mut done = 0;
        while done < dst.len() {
            if self.pos == self.len {
                match self.fill() {
                    Ok(0) => return Err(CodecError::header(start, CodecErrorKind::Truncated)),
                    Ok(_) => {}
                    Err(e) => return Err(CodecError::header(self.offset, CodecErrorKind::Io(e))),
                }
            }
            let n = (dst.len() - done).min(self.len - self.pos);
            dst[done..done + n].copy_from_slice(&self.buf[self.pos..self.pos + n]);
            done += n;
            self.consume(n);
        }
        Ok(())
    }
}

/// Reads a recording file or a live stream.
///
/// Frames are counted as records on the wire, damaged ones included, so
/// "frame 17" in an error is the 18th record of the file whatever happened
/// before it. After an error the reader continues with the next record.
pub struct RecordingReader<R: Read> {
    input: Input<R>,
    header: Header,
    /// COBS bytes of the record being assembled (kept across calls, so an
    /// I/O error such as a socket read timeout loses nothing).
    rec: Box<[u8]>,
    rec_len: usize,
    /// Offset where the record being assembled starts.
    rec_start: u64,
    /// Records consumed (= index of the record being assembled).
    index: u64,
    damaged: u64,
    /// Discarding the rest of an over-long record up to its delimiter.
    skipping: bool,
}

/// Reads and checks a recording's header from the start of `input`.
fn read_header<R: Read>(input: &mut Input<R>) -> Result<Header, CodecError> {
    let mut magic = [0u8; 8];
    input.read_exact(&mut magic)?;
    if magic != MAGIC {
        return Err(CodecError::header(0, CodecErrorKind::BadMagic));
    }
    let mut word = [0u8; 2];
    input.read_exact(&mut word)?;
    let version = u16::from_le_bytes(word);
    if version != VERSION {
        return Err(CodecError::header(
            8,
            CodecErrorKind::UnsupportedVersion(version),
        ));
    }
    let mut dword = [0u8; 4];
    input.read_exact(&mut dword)?;
    let len = u32::from_le_bytes(dword) as usize;
    if len > MAX_HEADER_BYTES {
        return Err(CodecError::header(10, CodecErrorKind::TooLong));
    }
    let body_at = input.offset;
    let mut body = vec![0; len];
    input.read_exact(&mut body)?;
    input.read_exact(&mut dword)?;
    if crc32fast::hash(&body) != u32::from_le_bytes(dword) {
        return Err(CodecError::header(body_at, CodecErrorKind::BadCrc));
    }
    let header = match postcard::take_from_bytes::<Header>(&body) {
        Ok((h, [])) => h,
        Ok(_) => return Err(CodecError::header(body_at, CodecErrorKind::BadFraming)),
        Err(e) => return Err(CodecError::header(body_at, CodecErrorKind::Decode(e))),
    };
    let shape = |field, got| {
        Err(CodecError::header(
            body_at,
            CodecErrorKind::HeaderShape { field, got },
        ))
    };
    if usize::from(header.keypoints) != KEYPOINTS {
        return shape("keypoints", header.keypoints);
    }
    if usize::from(header.max_people) > MAX_PEOPLE {
        return shape("max_people", header.max_people);
    }
    if usize::from(header.code_dim) > MAX_CODE {
        return shape("code_dim", header.code_dim);
    }
    Ok(header)
}

impl<R: Read> RecordingReader<R> {
    /// Reads and checks the header. `r` needs no `BufReader`: the reader
    /// buffers itself. Any I/O error here (including a socket read timeout)
    /// is returned; a live caller reconnects.
    pub fn open(r: R) -> Result<Self, CodecError> {
        let mut input = Input {
            r,
            buf: vec![0; READ_BUF].into_boxed_slice(),
            pos: 0,
            len: 0,
            offset: 0,
        };
        let header = read_header(&mut input)?;
        let rec_start = input.offset;
        Ok(RecordingReader {
            input,
            header,
            rec: vec![0; MAX_FRAME_BYTES].into_boxed_slice(),
            rec_len: 0,
            rec_start,
            index: 0,
            damaged: 0,
            skipping: false,
        })
    }

    /// The same reader on a new stream (a live source connected again):
    /// reads and checks its header, keeping this reader's buffers, so a
    /// reconnect does not grow the heap.
    pub fn reopen(&mut self, r: R) -> Result<(), CodecError> {
        self.input.r = r;
        self.input.pos = 0;
        self.input.len = 0;
        self.input.offset = 0;
        self.header = read_header(&mut self.input)?;
        self.rec_len = 0;
        self.rec_start = self.input.offset;
        self.index = 0;
        self.damaged = 0;
        self.skipping = false;
        Ok(())
    }

    pub fn header(&self) -> &Header {
        &self.header
    }

    /// Bytes consumed so far (the end of the last record read).
    pub fn offset(&self) -> u64 {
        self.input.offset
    }

    /// Records consumed so far, damaged ones included: the index the next frame will have.
    pub fn frames_read(&self) -> u64 {
        self.index
    }

    /// Records that came back as errors.
    pub fn frames_damaged(&self) -> u64 {
        self.damaged
    }

    /// Reads the next frame into `out`. Ok(false) at a clean end of input.
    ///
    /// On Err, `out` is unchanged and the next call goes on with the next record.
    pub fn next_frame(&mut self, out: &mut Frame) -> Result<bool, CodecError> {
        // A record's COBS bytes, delimiter excluded.
        const MAX_RECORD: usize = MAX_FRAME_BYTES - 1;
        loop {
            if self.input.pos == self.input.len {
                match self.input.fill() {
                    Ok(0) => return self.at_end(),
                    Ok(_) => {}
                    Err(e) => {
                        return Err(CodecError {
                            offset: self.input.offset,
                            frame: Some(self.index),
                            kind: CodecErrorKind::Io(e),
                        });
                    }
                }
            }
            let avail = &self.input.buf[self.input.pos..self.input.len];
            let delim = avail.iter().position(|&b| b == 0);
            let take = delim.unwrap_or(avail.len());
            let through = take + usize::from(delim.is_some());

            if self.skipping {
                self.input.consume(through);
                if delim.is_some() {
                    self.skipping = false;
                    self.rec_start = self.input.offset;
                }
                continue;
            }
            if self.rec_len + take > MAX_RECORD {
                let err = self.record_error(CodecErrorKind::TooLong);
                self.input.consume(through);
                self.skipping = delim.is_none();
                self.rec_start = self.input.offset;
                return Err(err);
            }
            self.rec[self.rec_len..self.rec_len + take].copy_from_slice(&avail[..take]);
            self.rec_len += take;
            self.input.consume(through);
            if delim.is_none() {
                continue;
            }
            let len = std::mem::take(&mut self.rec_len);
            if len == 0 {
                // An empty record: a feeder may send a lone 0x00 to end any
                // half-sent frame before its first real one.
                self.rec_start = self.input.offset;
                continue;
            }
            let result = decode_record(&mut self.rec[..len], out);
            let ret = match result {
                Ok(()) => Ok(true),
                Err(kind) => Err(self.record_error(kind)),
            };
            if ret.is_ok() {
                self.index += 1;
            }
            self.rec_start = self.input.offset;
            return ret;
        }
    }

    /// An error for the record being assembled; counts it as consumed.
    fn record_error(&mut self, kind: CodecErrorKind) -> CodecError {
        let err = CodecError {
            offset: self.rec_start,
            frame: Some(self.index),
            kind,
        };
        self.index += 1;
        self.damaged += 1;
        self.rec_len = 0;
        err
    }

    fn at_end(&mut self) -> Result<bool, CodecError> {
        if self.skipping {
            // The tail of an over-long record, already reported.
            self.skipping = false;
            return Ok(false);
        }
        if self.rec_len == 0 {
            return Ok(false);
        }
        let err = self.record_error(CodecErrorKind::Truncated);
        self.rec_start = self.input.offset;
        Err(err)
    }
}

/// Un-COBS, check the CRC and decode one record (in place, no allocation).
fn decode_record(rec: &mut [u8], out: &mut Frame) -> Result<(), CodecErrorKind> {
    let n = cobs::decode_in_place(rec).map_err(|_| CodecErrorKind::BadFraming)?;
    if n < 4 {
        return Err(CodecErrorKind::BadFraming);
    }
    let (body, crc) = rec[..n].split_at(n - 4);
    let crc = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
    if crc32fast::hash(body) != crc {
        return Err(CodecErrorKind::BadCrc);
    }
    // postcard would only say "custom serde error" for a list longer than the
    // heapless Vec; name the problem instead.
    if let Some(count) = people_count(body)
        && count > MAX_PEOPLE as u64
    {
        return Err(CodecErrorKind::TooManyPeople { count });
    }
    match postcard::take_from_bytes::<Frame>(body) {
        Ok((frame, [])) => {
            *out = frame;
            Ok(())
        }
        Ok(_) => Err(CodecErrorKind::BadFraming),
        Err(e) => Err(CodecErrorKind::Decode(e)),
    }
}

/// The length prefix of `people` in a postcard `Frame`: after the varint
/// `t_us`, 7 f32 of pose and the varint tracker state.
fn people_count(body: &[u8]) -> Option<u64> {
    let (_, rest) = varint(body)?;
    let rest = rest.get(7 * 4..)?;
    let (_, rest) = varint(rest)?;
    let (count, _) = varint(rest)?;
    Some(count)
}

/// A postcard (LEB128) unsigned varint of at most 10 bytes.
fn varint(bytes: &[u8]) -> Option<(u64, &[u8])> {
    let mut v = 0u64;
    for (i, &b) in bytes.iter().enumerate().take(10) {
        v |= u64::from(b & 0x7f) << (7 * i);
        if b & 0x80 == 0 {
            return Some((v, &bytes[i + 1..]));
        }
    }
    None
}
