//! The paper's TISS pickle files into [`Sample`]s, so someone who has the real
//! dataset trains and evaluates on it unchanged. The files hold numpy arrays,
//! which no Rust pickle crate decodes (serde-pickle rejects numpy's
//! `_reconstruct` reduce), so this is a small pickle reader for the opcode
//! subset such files use; everything else is an error, never a panic. It
//! imports only `data`, `frame` and `predict`'s types.
//!
//! Structure (github Jianing-Qiu/TISS README): a dict sample id → {
//! `camera_wearer_traj`: 10 TUM rows `timestamp tx ty tz qx qy qz qw`,
//! `nearby_people`: {person index → {`center` (3, 2), `bbox` (3, 4),
//! `keypoints` (3, 26, 2|3)}}, `semantics_encoding` and `depth_encoding`
//! (3, k) }. Arrays may be numpy arrays, nested lists or tuples; trajectory
//! rows may also be TUM text lines.
//!
//! The reader is in two parts below this one: `pickle` (the opcode subset,
//! into `Py` values) and `numpy` (the arrays and dtypes inside); this file is
//! the TISS schema on top of them.
//!
//! Poses are kept in the files' units: monocular ORB-SLAM3 map units, which
//! the paper says have the right shape but not metric scale, so errors in
//! metres on TISS need a scale the files do not carry.

use std::path::Path;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

mod numpy;
mod pickle;

pub use numpy::NdArray;
use pickle::kind_name;
pub use pickle::{Py, unpickle};

use super::{Meta, Observation, Sample, SceneSeq, Split, T_OBS, T_PRED};
use crate::frame::{KEYPOINTS, MAX_CODE, MAX_PEOPLE};
use crate::predict::Pose7;

/// A TISS file problem: the file, the sample id when one is concerned, why.
#[derive(Debug, Clone, PartialEq)]
pub struct TissError {
    pub file: String,
    pub sample: Option<String>,
    pub msg: String,
}

impl std::fmt::Display for TissError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.sample {
            Some(s) => write!(f, "{}: sample {s}: {}", self.file, self.msg),
            None => write!(f, "{}: {}", self.file, self.msg),
        }
    }
}

impl std::error::Error for TissError {}

fn key_str(k: &Py) -> String {
    match k {
        Py::Str(s) => s.clone(),
        Py::Int(v) => v.to_string(),
        Py::Float(v) => v.to_string(),
        Py::Bytes(b) => String::from_utf8_lossy(b).into_owned(),
        Py::Tuple(v) => v.iter().map(key_str).collect::<Vec<_>>().join("/"),
        other => kind_name(other).to_string(),
    }
}

fn get<'a>(d: &'a [(Py, Py)], key: &str) -> Option<&'a Py> {
    d.iter()
        .find(|(k, _)| matches!(k, Py::Str(s) if s == key))
        .map(|(_, v)| v)
}

fn field<'a>(d: &'a [(Py, Py)], key: &str) -> Result<&'a Py, String> {
    get(d, key).ok_or_else(|| format!("missing key `{key}`"))
}

/// The wearer's TUM rows: a (10, 8) array, or 10 text lines.
fn trajectory(p: &Py) -> Result<Vec<[f64; 8]>, String> {
    let n = T_OBS + T_PRED;
    let lines: Option<Vec<&str>> = match p {
        Py::List(v) | Py::Tuple(v)
            if v.iter().all(|x| matches!(x, Py::Str(_))) && !v.is_empty() =>
        {
            Some(
                v.iter()
                    .map(|x| if let Py::Str(s) = x { s.as_str() } else { "" })
                    .collect(),
            )
        }
        Py::Str(s) => Some(s.lines().filter(|l| !l.trim().is_empty()).collect()),
        _ => None,
    };
    let rows: Vec<[f64; 8]> = if let Some(lines) = lines {
        lines
            .iter()
            .map(|l| {
                let v: Vec<f64> = l
                    .split_whitespace()
                    .map(|t| {
                        t.parse::<f64>()
                            .map_err(|_| format!("`{t}` is not a number"))
                    })
                    .collect::<Result<_, _>>()?;
                v.try_into()
                    .map_err(|v: Vec<f64>| format!("a TUM line has {} values, expected 8", v.len()))
            })
            .collect::<Result<_, String>>()?
    } else {
        let a = NdArray::from_py(p)?;
        if a.shape != [n, 8] {
            return Err(format!("expected shape ({n}, 8), found {}", a.shape_str()));
        }
        a.data
            .chunks(8)
            .map(|c| c.try_into().expect("8 values"))
            .collect()
    };
    if rows.len() != n {
        return Err(format!("expected {n} TUM rows, found {}", rows.len()));
    }
    if rows.iter().flatten().any(|v| !v.is_finite()) {
        return Err("non-finite value".into());
    }
    Ok(rows)
}

fn iso_of_tum(r: &[f64; 8]) -> Result<Isometry3<f64>, String> {
    let q = Quaternion::new(r[7], r[4], r[5], r[6]);
    if q.norm() < 1e-9 {
        return Err("zero quaternion".into());
    }
    Ok(Isometry3::from_parts(
        Translation3::new(r[1], r[2], r[3]),
        UnitQuaternion::from_quaternion(q),
    ))
}

/// `(t_obs, d)` rows of a person's field, accepting `(t_obs, d)` or a flat `(t_obs·d)`.
fn rows(p: &Py, d: usize, what: &str) -> Result<Vec<Vec<f64>>, String> {
    let a = NdArray::from_py(p).map_err(|e| format!("{what}: {e}"))?;
    let ok = a.data.len() == T_OBS * d
        && a.shape
            .first()
            .is_some_and(|s| *s == T_OBS || a.shape.len() == 1);
    if !ok {
        return Err(format!(
            "{what}: expected {T_OBS} × {d} values, found shape {}",
            a.shape_str()
        ));
    }
    if a.data.iter().any(|v| !v.is_finite()) {
        return Err(format!("{what}: non-finite value"));
    }
    Ok(a.data.chunks(d).map(|c| c.to_vec()).collect())
}

fn person(p: &Py) -> Result<Vec<Option<Observation>>, String> {
    let Py::Dict(d) = p else {
        return Err(format!("expected a dict, found {}", kind_name(p)));
    };
    let centers = rows(field(d, "center")?, 2, "center")?;
    let boxes = rows(field(d, "bbox")?, 4, "bbox")?;
    let kp = field(d, "keypoints")?;
    let a = NdArray::from_py(kp).map_err(|e| format!("keypoints: {e}"))?;
    // (3, 26, 2), (3, 26, 3) with confidences, or flat per tick (3, 52 | 78).
    let per = a.data.len() / T_OBS.max(1);
    let ch = if per == 2 * KEYPOINTS {
        2
    } else if per == 3 * KEYPOINTS {
        3
    } else {
        0
    };
    if ch == 0 || a.data.len() != T_OBS * per || a.shape.first() != Some(&T_OBS) {
        return Err(format!(
            "keypoints: expected ({T_OBS}, {KEYPOINTS}, 2 or 3), found shape {}",
            a.shape_str()
        ));
    }
    if a.data.iter().any(|v| !v.is_finite()) {
        return Err("keypoints: non-finite value".into());
    }
    Ok((0..T_OBS)
        .map(|i| {
            let c = &centers[i];
            let b = &boxes[i];
            let k = &a.data[i * per..(i + 1) * per];
            let keypoints: [[f32; 2]; KEYPOINTS] =
                core::array::from_fn(|j| [k[ch * j] as f32, k[ch * j + 1] as f32]);
            // A person not seen at a tick is all zeros (the model's padding).
            let seen = c.iter().chain(b).any(|v| *v != 0.0);
            seen.then(|| Observation {
                center: [c[0] as f32, c[1] as f32],
                bbox: [b[0] as f32, b[1] as f32, b[2] as f32, b[3] as f32],
                keypoints,
            })
        })
        .collect())
}

fn codes(p: &Py, what: &str) -> Result<Vec<Vec<f32>>, String> {
    let a = NdArray::from_py(p).map_err(|e| format!("{what}: {e}"))?;
    let k = a.data.len() / T_OBS;
    if a.shape.first() != Some(&T_OBS) || k == 0 || k * T_OBS != a.data.len() || k > MAX_CODE {
        return Err(format!(
            "{what}: expected ({T_OBS}, k ≤ {MAX_CODE}), found shape {}",
            a.shape_str()
        ));
    }
    if a.data.iter().any(|v| !v.is_finite()) {
        return Err(format!("{what}: non-finite value"));
    }
    Ok(a.data
        .chunks(k)
        .map(|c| c.iter().map(|v| *v as f32).collect())
        .collect())
}

/// One TISS entry into a [`Sample`] (the id only for `Meta`).
pub(crate) fn sample_of(
    id: &str,
    entry: &Py,
    split: Split,
    episode: u64,
) -> Result<Sample, String> {
    let Py::Dict(d) = entry else {
        return Err(format!("expected a dict, found {}", kind_name(entry)));
    };
    let traj = trajectory(field(d, "camera_wearer_traj")?)
        .map_err(|e| format!("camera_wearer_traj: {e}"))?;
    let isos = traj
        .iter()
        .map(iso_of_tum)
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| format!("camera_wearer_traj: {e}"))?;
    let inv = isos[0].inverse();
    let poses: Vec<Pose7> = isos
        .iter()
        .map(|p| {
            let r = (inv * p).cast::<f32>();
            let t = r.translation.vector;
            let q = r.rotation.quaternion();
            let s = if q.w < 0.0 { -1.0 } else { 1.0 };
            [t.x, t.y, t.z, s * q.i, s * q.j, s * q.k, s * q.w]
        })
        .collect();
    let steps: Vec<f64> = traj.windows(2).map(|w| w[1][0] - w[0][0]).collect();
    if steps.iter().any(|s| *s <= 0.0) {
        return Err("camera_wearer_traj: timestamps do not increase".into());
    }
    let dt = (traj[traj.len() - 1][0] - traj[0][0]) / (traj.len() - 1) as f64;
    let people = match field(d, "nearby_people")? {
        Py::Dict(ps) => {
            let mut v: Vec<(String, Vec<Option<Observation>>)> = ps
                .iter()
                .map(|(k, p)| {
                    let name = key_str(k);
                    person(p)
                        .map(|o| (name.clone(), o))
                        .map_err(|e| format!("nearby_people[{name}]: {e}"))
                })
                .collect::<Result<_, _>>()?;
            // Person indices in order (numeric when they are numbers); the
            // model takes 5 slots, so a sixth is dropped.
            v.sort_by(|a, b| match (a.0.parse::<i64>(), b.0.parse::<i64>()) {
                (Ok(x), Ok(y)) => x.cmp(&y),
                _ => a.0.cmp(&b.0),
            });
            v.into_iter()
                .take(MAX_PEOPLE)
                .map(|(_, obs)| super::Track { obs })
                .collect()
        }
        Py::List(ps) | Py::Tuple(ps) => ps
            .iter()
            .enumerate()
            .take(MAX_PEOPLE)
            .map(|(i, p)| {
                person(p)
                    .map(|obs| super::Track { obs })
                    .map_err(|e| format!("nearby_people[{i}]: {e}"))
            })
            .collect::<Result<_, _>>()?,
        other => {
            return Err(format!(
                "nearby_people: expected a dict, found {}",
                kind_name(other)
            ));
        }
    };
    let semantics = codes(field(d, "semantics_encoding")?, "semantics_encoding")?;
    let depth = codes(field(d, "depth_encoding")?, "depth_encoding")?;
    if semantics[0].len() != depth[0].len() {
        return Err(format!(
            "semantics_encoding has {} values per frame, depth_encoding {}",
            semantics[0].len(),
            depth[0].len()
        ));
    }
    Ok(Sample {
        meta: Meta {
            source: "tiss".into(),
            scene: "tiss".into(),
            episode,
            split,
            t0_us: (traj[T_OBS - 1][0] * 1e6).max(0.0) as u64,
            id: id.to_string(),
        },
        dt: dt as f32,
        t_obs: T_OBS as u8,
        poses,
        people,
        semantics: SceneSeq::Codes(semantics),
        depth: SceneSeq::Codes(depth),
        degraded_ticks: 0,
        truth: None,
        goal: None,
        later: None,
    })
}

/// All samples of a decoded TISS pickle, in the file's order; `name` is what
/// errors call the file. Every sample's code width must agree.
pub(crate) fn samples_of(name: &str, top: &Py, split: Split) -> Result<Vec<Sample>, TissError> {
    let e = |sample: Option<String>, msg: String| TissError {
        file: name.to_string(),
        sample,
        msg,
    };
    let Py::Dict(entries) = top else {
        return Err(e(
            None,
            format!("expected a dict of samples, found {}", kind_name(top)),
        ));
    };
    let mut out: Vec<Sample> = Vec::with_capacity(entries.len());
    for (i, (k, v)) in entries.iter().enumerate() {
        let id = key_str(k);
        let s = sample_of(&id, v, split, i as u64).map_err(|m| e(Some(id.clone()), m))?;
        let k_of = |s: &Sample| match &s.semantics {
            SceneSeq::Codes(c) => c[0].len(),
            _ => 0,
        };
        if let Some(first) = out.first()
            && k_of(first) != k_of(&s)
        {
            return Err(e(
                Some(id),
                format!(
                    "codes of {} values, earlier samples have {}",
                    k_of(&s),
                    k_of(first)
                ),
            ));
        }
        if let Err(m) = s.check(T_OBS, T_PRED, k_of(&s)) {
            return Err(e(Some(id), m));
        }
        out.push(s);
    }
    Ok(out)
}

/// Reads a TISS pickle file (train or test).
pub fn load(path: &Path, split: Split) -> Result<Vec<Sample>, TissError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| TissError {
        file: name.clone(),
        sample: None,
        msg: e.to_string(),
    })?;
    load_bytes(&name, &bytes, split)
}

pub fn load_bytes(name: &str, bytes: &[u8], split: Split) -> Result<Vec<Sample>, TissError> {
    let top = unpickle(bytes).map_err(|msg| TissError {
        file: name.to_string(),
        sample: None,
        msg: format!("not a readable pickle: {msg}"),
    })?;
    samples_of(name, &top, split)
}

/// The TISS pickles of a folder with their splits, by file name: the
/// release is one train and one test pickle (9,992 and 2,500 samples), so a
/// `*.pkl` / `*.pickle` file whose name contains `train` is training data and
/// one whose name contains `test` test data. A pickle whose name says
/// neither, or both, is an error naming it; other files are ignored.
pub(crate) fn split_files(dir: &Path) -> Result<Vec<(std::path::PathBuf, Split)>, String> {
    let rd = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut files: Vec<std::path::PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == "pkl" || x == "pickle"))
        .collect();
    files.sort();
    let mut out = Vec::with_capacity(files.len());
    for f in files {
        let name = f
            .file_name()
            .map(|n| n.to_string_lossy().to_lowercase())
            .unwrap_or_default();
        let split = match (name.contains("train"), name.contains("test")) {
            (true, false) => Split::Train,
            (false, true) => Split::Test,
            _ => {
                return Err(format!(
                    "{}: the name must contain `train` or `test` (which split it is), not {}",
                    f.display(),
                    if name.contains("train") {
                        "both"
                    } else {
                        "neither"
                    }
                ));
            }
        };
        out.push((f, split));
    }
    if out.is_empty() {
        return Err(format!(
            "{}: no TISS pickle (*.pkl, *.pickle)",
            dir.display()
        ));
    }
    Ok(out)
}

/// Converts TISS pickles (e.g. the train and test files) into a dataset
/// directory (`train.egd`, `test.egd`, manifest) the trainer reads like any
/// other; several files of one split go into its one file, in order. The
/// settings name the files by their names, not their paths.
pub fn convert(
    inputs: &[(std::path::PathBuf, Split)],
    dir: &Path,
) -> Result<Vec<(Split, u64)>, String> {
    use super::format::{DatasetWriter, FileHeader, Manifest, SplitEntry, VERSION};
    use super::{SceneForm, TICK_HZ};
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut entries = Vec::new();
    let mut code_dim = None;
    let mut settings = Vec::new();
    let file_name = |p: &std::path::PathBuf| {
        p.file_name().map_or_else(
            || p.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        )
    };
    for split in Split::ALL {
        let paths: Vec<&std::path::PathBuf> = inputs
            .iter()
            .filter(|(_, s)| *s == split)
            .map(|(p, _)| p)
            .collect();
        if paths.is_empty() {
            continue;
        }
        let mut samples = Vec::new();
        for path in &paths {
            let part = load(path, split).map_err(|e| e.to_string())?;
            let k = match part.first().map(|s| &s.semantics) {
                Some(SceneSeq::Codes(c)) => c[0].len(),
                _ => MAX_CODE,
            };
            if code_dim.is_some_and(|d| d != k) {
                return Err(format!(
                    "{}: codes of {k} values, other files have {}",
                    path.display(),
                    code_dim.unwrap_or(0)
                ));
            }
            code_dim = Some(k);
            samples.extend(part);
        }
        let k = code_dim.unwrap_or(MAX_CODE);
        let names: Vec<String> = paths.iter().map(|p| file_name(p)).collect();
        settings.push(format!("{} from {}", split.name(), names.join(", ")));
        let header = FileHeader {
            source: "tiss".into(),
            split,
            generator: "egonav-tiss 1".into(),
            seed: None,
            settings: format!("from {}", names.join(", ")),
            t_obs: T_OBS as u8,
            t_pred: T_PRED as u8,
            tick_hz: TICK_HZ,
            code_dim: k as u16,
            semantics: SceneForm::Codes,
            depth: SceneForm::Codes,
            people: true,
            truth: false,
            scenes: vec!["tiss".into()],
        };
        let file = format!("{}.egd", split.name());
        let mut w = DatasetWriter::create(&dir.join(&file), &header).map_err(|e| e.to_string())?;
        for s in &samples {
            w.write(s).map_err(|e| e.to_string())?;
        }
        let (_, footer) = w.finish().map_err(|e| e.to_string())?;
        entries.push(SplitEntry::new(
            split,
            file,
            footer.samples,
            footer.samples,
            &footer.per_scene,
        ));
    }
    let counts = entries.iter().map(|e| (e.split, e.samples)).collect();
    Manifest {
        format_version: VERSION,
        source: "tiss".into(),
        generator: "egonav-tiss 1".into(),
        seed: None,
        settings: settings.join("; "),
        t_obs: T_OBS as u8,
        t_pred: T_PRED as u8,
        tick_hz: TICK_HZ,
        code_dim: code_dim.unwrap_or(MAX_CODE) as u16,
        semantics: SceneForm::Codes,
        depth: SceneForm::Codes,
        people: true,
        truth: false,
        scenes: vec!["tiss".into()],
        splits: entries,
    }
    .save(dir)
    .map_err(|e| e.to_string())?;
    Ok(counts)
}
