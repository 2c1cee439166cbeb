//! The model file (`.egm`) the trainer exports and the runtime loads: defined
//! once here, used by both. Versioned, CRC-checked, and validated on load
//! against the architecture its spec describes, so the engine can trust it.
//! It must not import `predict`, `window`, `output`, `runtime` or `train` (the
//! trainer and the engine import it, never the other way).
//!
//! Layout: `MAGIC`, u16 LE version, u64 LE payload length, postcard payload
//! (`ModelFile`), u32 LE CRC32 of the payload. Linear weights are stored
//! `[out][in]` (PyTorch's layout; burn's `[in][out]` is transposed on export).
//!
//! Version 3 added the scene encoders as the payload's last field; a version 2
//! payload is the same bytes without it, so it is read as having none.
//! Version 4 added the int8 dense layer to the scene encoders
//! (`scene::Layer::DenseI8`, a new last variant): a version 3 payload reads
//! unchanged, and a build that reads only version 3 refuses a version 4 file
//! by its version, not halfway through decoding.
//! Version 5 added the goal stream (`Modality::Goal`, a new last variant),
//! on the same terms.

pub mod arch;
pub mod people;
pub mod random;
pub mod scene;

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use serde::{Deserialize, Serialize};

pub use arch::{Fusion, Modality, ModelSpec, Output, PosEncoding};
pub use scene::{MapKind, SceneEncoder};

pub const MAGIC: [u8; 8] = *b"EGONAVM\0";
pub const VERSION: u16 = 5;
/// Oldest version this build still reads (no scene encoders).
const VERSION_NO_SCENE: u16 = 2;
/// The largest model file read (the paper-size f32 model is about 440 MB).
pub(crate) const MAX_MODEL_BYTES: u64 = 1 << 30;

/// One named weight tensor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Tensor {
    /// Row-major f32 of the given shape.
    F32 { shape: Vec<u32>, data: Vec<f32> },
    /// A `[rows][cols]` matrix quantised symmetrically per row (output channel):
    /// `w[r][c] ≈ data[r][c] · scales[r]`, data in [-127, 127].
    I8 {
        rows: u32,
        cols: u32,
        data: Vec<i8>,
        scales: Vec<f32>,
    },
}

impl Tensor {
    pub(crate) fn shape(&self) -> Vec<u32> {
        match self {
            Tensor::F32 { shape, .. } => shape.clone(),
            Tensor::I8 { rows, cols, .. } => vec![*rows, *cols],
        }
    }
    pub(crate) fn bytes(&self) -> usize {
        match self {
            Tensor::F32 { data, .. } => data.len() * 4,
            Tensor::I8 { data, scales, .. } => data.len() + scales.len() * 4,
        }
    }
}

/// Feature-wise normalisation of one input, from training-set statistics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Norm {
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}

impl Norm {
    pub fn identity(dim: usize) -> Self {
        Norm {
            mean: vec![0.0; dim],
            std: vec![1.0; dim],
        }
    }
}

/// Everything the runtime needs to run a trained model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelFile {
    pub spec: ModelSpec,
    /// Normalisation of the wearer poses Y (7), also used to de-normalise outputs.
    pub norm_y: Norm,
    /// Normalisation of each modality in `spec.modalities`, same order.
    pub norm: Vec<Norm>,
    pub tensors: BTreeMap<String, Tensor>,
    /// What the model was trained on and how (free text for `models/README.md`).
    pub provenance: String,
    /// Encoders that turn a recording's semantic / depth maps into the codes
    /// of the S / D streams (at most one per map kind, only for streams the
    /// model has). Without one, that stream needs precomputed codes.
    pub scene: Vec<SceneEncoder>,
}

/// Symmetric int8 per row of a `[rows][cols]` matrix: values in [-127, 127]
/// and one scale per row (`w ≈ q · scale`; an all-zero row has scale 0).
pub(crate) fn quantize_rows(data: &[f32], rows: usize, cols: usize) -> (Vec<i8>, Vec<f32>) {
    let mut q = vec![0i8; rows * cols];
    let mut scales = vec![0f32; rows];
    for r in 0..rows {
        let row = &data[r * cols..(r + 1) * cols];
        let amax = row.iter().fold(0f32, |a, v| a.max(v.abs()));
        let s = if amax > 0.0 { amax / 127.0 } else { 0.0 };
        scales[r] = s;
        for c in 0..cols {
            q[r * cols + c] = quantize_value(row[c], s);
        }
    }
    (q, scales)
}

/// One value on a symmetric int8 grid of step `scale` (0 for a zero scale).
pub(crate) fn quantize_value(v: f32, scale: f32) -> i8 {
    if scale > 0.0 {
        (v / scale).round().clamp(-127.0, 127.0) as i8
    } else {
        0
    }
}

/// A model file that cannot be used: which file, and what is wrong.
#[derive(Debug)]
pub struct ModelError {
    pub file: String,
    pub msg: String,
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.file, self.msg)
    }
}

impl std::error::Error for ModelError {}

/// The container around a payload: magic, u16 LE version, u64 LE length,
/// the payload, its CRC32.
pub(crate) fn container(magic: [u8; 8], version: u16, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(payload.len() + 22);
    out.extend_from_slice(&magic);
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(payload);
    out.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
    out
}

/// A model file's bytes (a regular file of at most `MAX_MODEL_BYTES`) and
/// its name for errors.
pub(crate) fn read_file(path: &Path) -> Result<(Vec<u8>, String), ModelError> {
    let name = path.display().to_string();
    match crate::file::read_regular(path, MAX_MODEL_BYTES) {
        Ok(b) => Ok((b, name)),
        Err(e) => Err(ModelError {
            file: name,
            msg: format!("cannot read: {e}"),
        }),
    }
}

/// Writes encoded model bytes whole, then renames them into place.
pub(crate) fn write_file(path: &Path, bytes: Result<Vec<u8>, String>) -> Result<(), ModelError> {
    let file = path.display().to_string();
    let bytes = bytes.map_err(|msg| ModelError {
        file: file.clone(),
        msg,
    })?;
    crate::file::write_atomic(path, &bytes).map_err(|e| ModelError {
        file,
        msg: format!("cannot write: {e}"),
    })
}

/// The version and payload of a container, its magic, length and CRC checked.
pub(crate) fn open_container<'a>(
    bytes: &'a [u8],
    magic: [u8; 8],
    name: &str,
) -> Result<(u16, &'a [u8]), ModelError> {
    let err = |msg: String| ModelError {
        file: name.to_string(),
        msg,
    };
    if bytes.len() < 18 || bytes[..8] != magic {
        return Err(err("not an egonav model file (bad magic)".into()));
    }
    let version = u16::from_le_bytes([bytes[8], bytes[9]]);
    let len = u64::from_le_bytes(bytes[10..18].try_into().unwrap_or([0; 8]));
    let body = &bytes[18..];
    if (body.len() as u64) < len.saturating_add(4) {
        return Err(err(format!(
            "truncated: payload of {len} bytes announced, {} present",
            body.len().saturating_sub(4)
        )));
    }
    let len = len as usize;
    let payload = &body[..len];
    let crc = u32::from_le_bytes(body[len..len + 4].try_into().unwrap_or([0; 4]));
    if crc32fast::hash(payload) != crc {
        return Err(err("CRC mismatch (file damaged)".into()));
    }
    Ok((version, payload))
}

impl ModelFile {
    pub fn to_bytes(&self) -> Result<Vec<u8>, String> {
        let payload = postcard::to_stdvec(self).map_err(|e| e.to_string())?;
        Ok(container(MAGIC, VERSION, &payload))
    }

    /// Decodes and validates; `name` is used in errors.
    pub fn from_bytes(bytes: &[u8], name: &str) -> Result<ModelFile, ModelError> {
        let err = |msg: String| ModelError {
            file: name.to_string(),
            msg,
        };
        if bytes.len() >= 8 && bytes[..8] == people::MAGIC {
            return Err(err(
                "a people forecaster, not a wearer model (CXA-Transformer)".into(),
            ));
        }
        let (version, payload) = open_container(bytes, MAGIC, name)?;
        if !(VERSION_NO_SCENE..=VERSION).contains(&version) {
            return Err(err(format!(
                "model format version {version}, this build reads versions {VERSION_NO_SCENE} to {VERSION}"
            )));
        }
        let len = payload.len();
        let decoded = if version == VERSION_NO_SCENE {
            // The missing last field: an empty Vec is one zero length byte.
            let mut p = Vec::with_capacity(len + 1);
            p.extend_from_slice(payload);
            p.push(0);
            postcard::from_bytes::<ModelFile>(&p)
        } else {
            postcard::from_bytes(payload)
        };
        let m = decoded.map_err(|e| err(format!("cannot decode: {e}")))?;
        m.validate().map_err(err)?;
        Ok(m)
    }

    /// Reads a model file: a regular file of at most `MAX_MODEL_BYTES`.
    pub fn load(path: &Path) -> Result<ModelFile, ModelError> {
        let (bytes, name) = read_file(path)?;
        ModelFile::from_bytes(&bytes, &name)
    }

    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        write_file(path, self.to_bytes())
    }

    /// Every tensor the spec implies is present with its shape, finite, and nothing else is there.
    pub fn validate(&self) -> Result<(), String> {
        self.spec.validate()?;
        if self.norm_y.mean.len() != 7 || self.norm_y.std.len() != 7 {
            return Err("norm_y: must have 7 means and 7 stds".into());
        }
        if self.norm.len() != self.spec.modalities.len() {
            return Err(format!(
                "norm: {} entries for {} modalities",
                self.norm.len(),
                self.spec.modalities.len()
            ));
        }
        for (i, (n, m)) in self.norm.iter().zip(&self.spec.modalities).enumerate() {
            let d = m.dim(self.spec.code_dim as usize);
            if n.mean.len() != d || n.std.len() != d {
                return Err(format!(
                    "norm[{i}] ({}): must have {d} means and stds",
                    m.name()
                ));
            }
        }
        for n in std::iter::once(&self.norm_y).chain(&self.norm) {
            if n.mean.iter().chain(&n.std).any(|v| !v.is_finite())
                || n.std.iter().any(|&s| s <= 0.0)
            {
                return Err("normalisation: non-finite mean/std or std ≤ 0".into());
            }
        }
        let want = self.spec.tensor_shapes();
        for (name, shape) in &want {
            let t = self
                .tensors
                .get(name)
                .ok_or_else(|| format!("tensor `{name}` missing"))?;
            if &t.shape() != shape {
                return Err(format!(
                    "tensor `{name}`: shape {:?}, expected {:?}",
                    t.shape(),
                    shape
                ));
            }
            match t {
                Tensor::F32 { shape, data } => {
                    if data.len() != shape.iter().map(|&d| d as usize).product::<usize>() {
                        return Err(format!(
                            "tensor `{name}`: {} values for shape {shape:?}",
                            data.len()
                        ));
                    }
                    if data.iter().any(|v| !v.is_finite()) {
                        return Err(format!("tensor `{name}`: non-finite weight"));
                    }
                }
                Tensor::I8 {
                    rows,
                    cols,
                    data,
                    scales,
                } => {
                    if data.len() != (*rows as usize) * (*cols as usize)
                        || scales.len() != *rows as usize
                    {
                        return Err(format!(
                            "tensor `{name}`: int8 data or scales of the wrong length"
                        ));
                    }
                    if data.contains(&i8::MIN) {
                        return Err(format!(
                            "tensor `{name}`: int8 value -128 (must be in [-127, 127])"
                        ));
                    }
                    if scales.iter().any(|s| !s.is_finite() || *s < 0.0) {
                        return Err(format!("tensor `{name}`: bad quantisation scale"));
                    }
                }
            }
        }
        if let Some(extra) = self.tensors.keys().find(|k| !want.contains_key(*k)) {
            return Err(format!("tensor `{extra}` is not part of this architecture"));
        }
        for (i, enc) in self.scene.iter().enumerate() {
            enc.validate().map_err(|e| format!("scene[{i}]: {e}"))?;
            let kind = enc.kind();
            if !self.spec.modalities.iter().any(|m| m.map() == Some(kind)) {
                return Err(format!(
                    "scene[{i}]: a {} encoder, but the model has no {} stream",
                    kind.name(),
                    kind.name()
                ));
            }
            if enc.code_dim != self.spec.code_dim {
                return Err(format!(
                    "scene[{i}]: {} encoder gives {}-dim codes, the model reads {}",
                    kind.name(),
                    enc.code_dim,
                    self.spec.code_dim
                ));
            }
            if self.scene[..i].iter().any(|e| e.kind() == kind) {
                return Err(format!("scene[{i}]: a second {} encoder", kind.name()));
            }
        }
        Ok(())
    }

    /// The encoder for one map kind, if the file has it.
    pub fn encoder(&self, kind: MapKind) -> Option<&SceneEncoder> {
        self.scene.iter().find(|e| e.kind() == kind)
    }

    /// Bytes of weights as stored, the scene encoders' included.
    pub fn weight_bytes(&self) -> usize {
        self.tensors.values().map(Tensor::bytes).sum::<usize>()
            + self
                .scene
                .iter()
                .map(SceneEncoder::weight_bytes)
                .sum::<usize>()
    }

    /// Quantises the linear weight matrices to int8 per output channel (see
    /// `arch::is_quantised`) and the scene encoders' dense layers
    /// (`SceneEncoder::quantized`); biases, LayerNorm parameters, positional
    /// tables, input embeddings, the output head and the encoders'
    /// convolutions stay f32.
    pub fn quantized(&self) -> ModelFile {
        let mut m = self.clone();
        m.scene = m.scene.iter().map(SceneEncoder::quantized).collect();
        for (name, t) in m.tensors.iter_mut() {
            if !arch::is_quantised(name) {
                continue;
            }
            if let Tensor::F32 { shape, data } = t {
                let (rows, cols) = (shape[0] as usize, shape[1] as usize);
                let (q, scales) = quantize_rows(data, rows, cols);
                *t = Tensor::I8 {
                    rows: rows as u32,
                    cols: cols as u32,
                    data: q,
                    scales,
                };
            }
        }
        m
    }

    /// `egonav quantize`: reads `input`, writes its int8 twin to `output`
    /// (whole, then renamed, so the output must not be the input); one line
    /// saying what was done, or what went wrong.
    pub fn quantize_file(input: &Path, output: &Path) -> Result<String, String> {
        if input == output || crate::file::same_file(input, output) {
            return Err(format!(
                "{}: the output must not be the input (it is written whole, then renamed)",
                output.display()
            ));
        }
        let m = ModelFile::load(input).map_err(|e| e.to_string())?;
        let q = m.quantized();
        q.save(output).map_err(|e| e.to_string())?;
        Ok(format!(
            "{} ({:.2} MB of weights) -> {} ({:.2} MB, int8 per output channel)",
            input.display(),
            m.weight_bytes() as f64 / 1e6,
            output.display(),
            q.weight_bytes() as f64 / 1e6
        ))
    }
}
