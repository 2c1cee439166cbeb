//! The dataset file format: a header, then one framed record per sample, then
//! an end record with the counts. Written and read sample by sample, so a
//! TISS-sized set never has to fit in memory, and checked on every read so a
//! damaged file is an error naming the file and the record, never a panic or
//! a silently shorter dataset.
//!
//! ```text
//! file    = MAGIC(8) version(u16 LE) len(u32 LE) crc(u32 LE) header(postcard)  record* end
//! record  = tag(u8 = 1) len(u32 LE) crc32(u32 LE) sample(postcard)
//! end     = tag(u8 = 2) len(u32 LE) crc32(u32 LE) footer(postcard)   then end of file
//! ```
//!
//! A directory of split files has a `manifest.toml` ([`Manifest`]) naming
//! them with their counts; [`Manifest::open_split`] checks a file against it.

use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{Sample, SceneForm, Split};

pub(crate) const MAGIC: [u8; 8] = *b"EGONAVDS";
/// Version 2 added the samples' goals (`Sample::goal`, `Sample::later`).
pub(crate) const VERSION: u16 = 2;
/// Largest record accepted; a corrupted length must not become a huge allocation.
pub(crate) const MAX_RECORD: u32 = 16 << 20;
const TAG_SAMPLE: u8 = 1;
const TAG_END: u8 = 2;
pub(crate) const MANIFEST: &str = "manifest.toml";

/// What a dataset file holds; the same for every record in it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FileHeader {
    /// `synthetic`, `tiss`, `eth-ucy`, `recording`.
    pub source: String,
    pub split: Split,
    /// What made it, with its version (e.g. `egonav-sim-world 1`).
    pub generator: String,
    pub seed: Option<u64>,
    /// The generator's or converter's settings, enough to make the file again.
    pub settings: String,
    pub t_obs: u8,
    pub t_pred: u8,
    pub tick_hz: f32,
    pub code_dim: u16,
    pub semantics: SceneForm,
    pub depth: SceneForm,
    pub people: bool,
    pub truth: bool,
    pub scenes: Vec<String>,
}

/// The end record: how many samples the file holds, per scene.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Footer {
    pub samples: u64,
    pub per_scene: Vec<(String, u64)>,
}

#[derive(Debug)]
pub struct DataError {
    pub file: String,
    /// Index of the sample record (None: the header, the manifest, or the file as a whole).
    pub record: Option<u64>,
    pub offset: u64,
    pub kind: DataErrorKind,
}

#[derive(Debug)]
pub enum DataErrorKind {
    Io(io::Error),
    BadMagic,
    UnsupportedVersion(u16),
    /// The file ends inside a record or before the end record.
    Truncated,
    BadCrc,
    BadTag(u8),
    TooLong(u32),
    Decode(postcard::Error),
    /// A decoded record that does not fit the header (shape, numbers).
    Invalid(String),
    /// Bytes after the end record.
    TrailingData,
    /// The end record's count differs from the records read, or from the manifest.
    CountMismatch {
        expected: u64,
        found: u64,
    },
    Manifest(String),
}

impl std::fmt::Display for DataErrorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DataErrorKind::Io(e) => write!(f, "i/o error: {e}"),
            DataErrorKind::BadMagic => write!(f, "not an egonav dataset (bad magic)"),
            DataErrorKind::UnsupportedVersion(v) => {
                write!(f, "format version {v} (this build reads {VERSION})")
            }
            DataErrorKind::Truncated => write!(f, "truncated"),
            DataErrorKind::BadCrc => write!(f, "checksum mismatch (corrupted)"),
            DataErrorKind::BadTag(t) => write!(f, "unknown record tag {t}"),
            DataErrorKind::TooLong(n) => write!(f, "record length {n} exceeds {MAX_RECORD}"),
            DataErrorKind::Decode(e) => write!(f, "cannot decode: {e}"),
            DataErrorKind::Invalid(why) => write!(f, "invalid sample: {why}"),
            DataErrorKind::TrailingData => write!(f, "data after the end record"),
            DataErrorKind::CountMismatch { expected, found } => {
                write!(f, "expected {expected} samples, found {found}")
            }
            DataErrorKind::Manifest(why) => write!(f, "manifest: {why}"),
        }
    }
}

impl std::fmt::Display for DataError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.record {
            Some(r) => write!(
                f,
                "{}: record {r} (byte {}): {}",
                self.file, self.offset, self.kind
            ),
            None => write!(f, "{} (byte {}): {}", self.file, self.offset, self.kind),
        }
    }
}

impl std::error::Error for DataError {}

/// Streams samples into a dataset file.
pub struct DatasetWriter<W: Write> {
    w: W,
    name: String,
    header: FileHeader,
    offset: u64,
    footer: Footer,
    buf: Vec<u8>,
}

impl DatasetWriter<BufWriter<File>> {
    pub(crate) fn create(path: &Path, header: &FileHeader) -> Result<Self, DataError> {
        let name = path.display().to_string();
        let f = File::create(path).map_err(|e| DataError {
            file: name.clone(),
            record: None,
            offset: 0,
            kind: DataErrorKind::Io(e),
        })?;
        DatasetWriter::new(BufWriter::new(f), header, name)
    }
}

impl<W: Write> DatasetWriter<W> {
    /// `name` is what errors call the file.
    pub fn new(mut w: W, header: &FileHeader, name: impl Into<String>) -> Result<Self, DataError> {
        let name = name.into();
        let err = |kind| DataError {
            file: name.clone(),
            record: None,
            offset: 0,
            kind,
        };
        let body = postcard::to_stdvec(header).map_err(|e| err(DataErrorKind::Decode(e)))?;
        let mut head = Vec::with_capacity(18 + body.len());
        head.extend_from_slice(&MAGIC);
        head.extend_from_slice(&VERSION.to_le_bytes());
        head.extend_from_slice(&(body.len() as u32).to_le_bytes());
        head.extend_from_slice(&crc32fast::hash(&body).to_le_bytes());
        head.extend_from_slice(&body);
        w.write_all(&head).map_err(|e| err(DataErrorKind::Io(e)))?;
        Ok(DatasetWriter {
            w,
            name,
            header: header.clone(),
            offset: head.len() as u64,
            footer: Footer::default(),
            buf: Vec::new(),
        })
    }

    fn err(&self, kind: DataErrorKind) -> DataError {
        DataError {
            file: self.name.clone(),
            record: Some(self.footer.samples),
            offset: self.offset,
            kind,
        }
    }

    fn record(&mut self, tag: u8) -> Result<(), DataError> {
        if self.buf.len() > MAX_RECORD as usize {
            return Err(self.err(DataErrorKind::TooLong(self.buf.len() as u32)));
        }
        let mut frame = [0u8; 9];
        frame[0] = tag;
        frame[1..5].copy_from_slice(&(self.buf.len() as u32).to_le_bytes());
        frame[5..9].copy_from_slice(&crc32fast::hash(&self.buf).to_le_bytes());
        let r = self
            .w
            .write_all(&frame)
            .and_then(|_| self.w.write_all(&self.buf));
        r.map_err(|e| self.err(DataErrorKind::Io(e)))?;
        self.offset += 9 + self.buf.len() as u64;
        Ok(())
    }

    /// Appends a sample; it must fit the header's shape.
    pub fn write(&mut self, s: &Sample) -> Result<(), DataError> {
        let h = &self.header;
        s.check(h.t_obs as usize, h.t_pred as usize, h.code_dim as usize)
            .map_err(|why| self.err(DataErrorKind::Invalid(why)))?;
        if s.meta.split != h.split {
            return Err(self.err(DataErrorKind::Invalid(format!(
                "a {} sample in a {} file",
                s.meta.split.name(),
                h.split.name()
            ))));
        }
        self.buf.clear();
        self.buf = postcard::to_extend(s, std::mem::take(&mut self.buf))
            .map_err(|e| self.err(DataErrorKind::Decode(e)))?;
        self.record(TAG_SAMPLE)?;
        self.footer.samples += 1;
        match self
            .footer
            .per_scene
            .iter_mut()
            .find(|(n, _)| *n == s.meta.scene)
        {
            Some((_, c)) => *c += 1,
            None => self.footer.per_scene.push((s.meta.scene.clone(), 1)),
        }
        Ok(())
    }

    pub(crate) fn count(&self) -> u64 {
        self.footer.samples
    }

    /// Writes the end record and flushes; returns the writer and what was written.
    pub fn finish(mut self) -> Result<(W, Footer), DataError> {
        let footer = self.footer.clone();
        self.buf = postcard::to_stdvec(&footer).map_err(|e| self.err(DataErrorKind::Decode(e)))?;
        self.record(TAG_END)?;
        self.w.flush().map_err(|e| self.err(DataErrorKind::Io(e)))?;
        Ok((self.w, footer))
    }
}

/// Reads a dataset file sample by sample.
pub struct DatasetReader<R: Read> {
    r: R,
    name: String,
    header: FileHeader,
    offset: u64,
    index: u64,
    footer: Option<Footer>,
    /// Set after an error: the reader does not guess where the next record starts.
    failed: bool,
    buf: Vec<u8>,
}

impl DatasetReader<BufReader<File>> {
    pub fn open(path: &Path) -> Result<Self, DataError> {
        let name = path.display().to_string();
        let f = File::open(path).map_err(|e| DataError {
            file: name.clone(),
            record: None,
            offset: 0,
            kind: DataErrorKind::Io(e),
        })?;
        DatasetReader::new(BufReader::new(f), name)
    }
}

/// Reads exactly `buf.len()` bytes; Ok(false) if the input ended before the first byte.
fn read_full<R: Read>(r: &mut R, buf: &mut [u8]) -> Result<bool, DataErrorKind> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) if got == 0 => return Ok(false),
            Ok(0) => return Err(DataErrorKind::Truncated),
            Ok(n) => got += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(DataErrorKind::Io(e)),
        }
    }
    Ok(true)
}

impl<R: Read> DatasetReader<R> {
    pub fn new(mut r: R, name: impl Into<String>) -> Result<Self, DataError> {
        let name = name.into();
        let err = |offset, kind| DataError {
            file: name.clone(),
            record: None,
            offset,
            kind,
        };
        let mut head = [0u8; 18];
        match read_full(&mut r, &mut head) {
            Ok(true) => {}
            Ok(false) => return Err(err(0, DataErrorKind::Truncated)),
            Err(k) => return Err(err(0, k)),
        }
        if head[..8] != MAGIC {
            return Err(err(0, DataErrorKind::BadMagic));
        }
        let version = u16::from_le_bytes([head[8], head[9]]);
        if version != VERSION {
            return Err(err(8, DataErrorKind::UnsupportedVersion(version)));
        }
        let len = u32::from_le_bytes(head[10..14].try_into().expect("4 bytes"));
        let crc = u32::from_le_bytes(head[14..18].try_into().expect("4 bytes"));
        if len > MAX_RECORD {
            return Err(err(10, DataErrorKind::TooLong(len)));
        }
        let mut body = vec![0u8; len as usize];
        match read_full(&mut r, &mut body) {
            Ok(true) => {}
            Ok(false) if len == 0 => {}
            Ok(false) => return Err(err(18, DataErrorKind::Truncated)),
            Err(k) => return Err(err(18, k)),
        }
        if crc32fast::hash(&body) != crc {
            return Err(err(18, DataErrorKind::BadCrc));
        }
        let header: FileHeader =
            postcard::from_bytes(&body).map_err(|e| err(18, DataErrorKind::Decode(e)))?;
        Ok(DatasetReader {
            r,
            name,
            header,
            offset: 18 + len as u64,
            index: 0,
            footer: None,
            failed: false,
            buf: Vec::new(),
        })
    }

    pub fn header(&self) -> &FileHeader {
        &self.header
    }

    /// The end record, once the last sample has been read.
    pub fn footer(&self) -> Option<&Footer> {
        self.footer.as_ref()
    }

    pub(crate) fn name(&self) -> &str {
        &self.name
    }

    fn err(&mut self, offset: u64, kind: DataErrorKind) -> DataError {
        self.failed = true;
        DataError {
            file: self.name.clone(),
            record: Some(self.index),
            offset,
            kind,
        }
    }

    /// The next sample; Ok(None) after the end record (counts checked, no trailing bytes).
    pub fn next_sample(&mut self) -> Result<Option<Sample>, DataError> {
        if self.footer.is_some() || self.failed {
            return Ok(None);
        }
        let at = self.offset;
        let mut frame = [0u8; 9];
        match read_full(&mut self.r, &mut frame) {
            Ok(true) => {}
            Ok(false) => return Err(self.err(at, DataErrorKind::Truncated)),
            Err(k) => return Err(self.err(at, k)),
        }
        let tag = frame[0];
        let len = u32::from_le_bytes(frame[1..5].try_into().expect("4 bytes"));
        let crc = u32::from_le_bytes(frame[5..9].try_into().expect("4 bytes"));
        if tag != TAG_SAMPLE && tag != TAG_END {
            return Err(self.err(at, DataErrorKind::BadTag(tag)));
        }
        if len > MAX_RECORD {
            return Err(self.err(at + 1, DataErrorKind::TooLong(len)));
        }
        self.buf.resize(len as usize, 0);
        let mut body = std::mem::take(&mut self.buf);
        let read = read_full(&mut self.r, &mut body);
        self.buf = body;
        match read {
            Ok(true) => {}
            Ok(false) if len == 0 => {}
            Ok(false) => return Err(self.err(at, DataErrorKind::Truncated)),
            Err(k) => return Err(self.err(at, k)),
        }
        if crc32fast::hash(&self.buf) != crc {
            return Err(self.err(at, DataErrorKind::BadCrc));
        }
        self.offset = at + 9 + len as u64;
        if tag == TAG_END {
            let footer: Footer = match postcard::from_bytes(&self.buf) {
                Ok(f) => f,
                Err(e) => return Err(self.err(at, DataErrorKind::Decode(e))),
            };
            if footer.samples != self.index {
                let (expected, found) = (footer.samples, self.index);
                return Err(self.err(at, DataErrorKind::CountMismatch { expected, found }));
            }
            let mut one = [0u8; 1];
            match read_full(&mut self.r, &mut one) {
                Ok(false) => {}
                Ok(true) => return Err(self.err(self.offset, DataErrorKind::TrailingData)),
                Err(k) => return Err(self.err(self.offset, k)),
            }
            self.footer = Some(footer);
            return Ok(None);
        }
        let sample: Sample = match postcard::from_bytes(&self.buf) {
            Ok(s) => s,
            Err(e) => return Err(self.err(at, DataErrorKind::Decode(e))),
        };
        let h = &self.header;
        if let Err(why) = sample.check(h.t_obs as usize, h.t_pred as usize, h.code_dim as usize) {
            return Err(self.err(at, DataErrorKind::Invalid(why)));
        }
        self.index += 1;
        Ok(Some(sample))
    }
}

impl<R: Read> Iterator for DatasetReader<R> {
    type Item = Result<Sample, DataError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_sample().transpose()
    }
}

/// One split file in a manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SplitEntry {
    pub split: Split,
    pub file: String,
    pub samples: u64,
    pub(crate) episodes: u64,
    pub per_scene: Vec<SceneCount>,
}

impl SplitEntry {
    /// The entry of a written split file: its samples per scene as counted.
    pub(crate) fn new(
        split: Split,
        file: String,
        episodes: u64,
        samples: u64,
        per_scene: &[(String, u64)],
    ) -> Self {
        SplitEntry {
            split,
            file,
            samples,
            episodes,
            per_scene: per_scene
                .iter()
                .map(|(scene, samples)| SceneCount {
                    scene: scene.clone(),
                    samples: *samples,
                })
                .collect(),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneCount {
    pub scene: String,
    pub samples: u64,
}

/// `manifest.toml` of a dataset directory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub(crate) format_version: u16,
    pub source: String,
    pub generator: String,
    pub seed: Option<u64>,
    pub settings: String,
    pub t_obs: u8,
    pub t_pred: u8,
    pub tick_hz: f32,
    pub code_dim: u16,
    pub semantics: SceneForm,
    pub depth: SceneForm,
    pub people: bool,
    pub truth: bool,
    pub scenes: Vec<String>,
    pub splits: Vec<SplitEntry>,
}

impl Manifest {
    fn err(dir: &Path, why: String) -> DataError {
        DataError {
            file: dir.join(MANIFEST).display().to_string(),
            record: None,
            offset: 0,
            kind: DataErrorKind::Manifest(why),
        }
    }

    pub fn load(dir: &Path) -> Result<Manifest, DataError> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path).map_err(|e| DataError {
            file: path.display().to_string(),
            record: None,
            offset: 0,
            kind: DataErrorKind::Io(e),
        })?;
        let m: Manifest = toml::from_str(&text).map_err(|e| Manifest::err(dir, e.to_string()))?;
        if m.format_version != VERSION {
            return Err(Manifest::err(
                dir,
                format!(
                    "format version {} (this build reads {VERSION})",
                    m.format_version
                ),
            ));
        }
        Ok(m)
    }

    pub fn save(&self, dir: &Path) -> Result<(), DataError> {
        let text = toml::to_string(self).map_err(|e| Manifest::err(dir, e.to_string()))?;
        std::fs::write(dir.join(MANIFEST), text).map_err(|e| DataError {
            file: dir.join(MANIFEST).display().to_string(),
            record: None,
            offset: 0,
            kind: DataErrorKind::Io(e),
        })
    }

    pub fn split(&self, split: Split) -> Option<&SplitEntry> {
        self.splits.iter().find(|s| s.split == split)
    }

    /// Opens a split's file and checks its header against the manifest; the
    /// reader's end-record count is checked against the manifest by [`check_count`].
    pub fn open_split(
        &self,
        dir: &Path,
        split: Split,
    ) -> Result<(DatasetReader<BufReader<File>>, u64), DataError> {
        let e = self
            .split(split)
            .ok_or_else(|| Manifest::err(dir, format!("no {} split", split.name())))?;
        let path: PathBuf = dir.join(&e.file);
        let r = DatasetReader::open(&path)?;
        let h = r.header();
        let agree = h.source == self.source
            && h.split == split
            && h.t_obs == self.t_obs
            && h.t_pred == self.t_pred
            && h.code_dim == self.code_dim
            && h.semantics == self.semantics
            && h.depth == self.depth;
        if !agree {
            return Err(DataError {
                file: path.display().to_string(),
                record: None,
                offset: 0,
                kind: DataErrorKind::Manifest("file header disagrees with the manifest".into()),
            });
        }
        Ok((r, e.samples))
    }
}

/// After reading a split to its end: does its count match the manifest's?
pub fn check_count<R: Read>(r: &DatasetReader<R>, expected: u64) -> Result<(), DataError> {
    let found = r.footer().map_or(0, |f| f.samples);
    if found != expected {
        return Err(DataError {
            file: r.name().to_string(),
            record: None,
            offset: 0,
            kind: DataErrorKind::CountMismatch { expected, found },
        });
    }
    Ok(())
}
