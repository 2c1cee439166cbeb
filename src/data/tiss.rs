//! The paper's TISS pickle files into [`Sample`]s, so someone who has the real
//! dataset trains and evaluates on it unchanged. The files hold numpy arrays,
//! which no Rust pickle crate decodes (serde-pickle rejects numpy's
//! `_reconstruct` reduce), so this is a small pickle reader for the opcode
//! subset such files use; everything else is an error, never a panic.
//!
//! Structure (github Jianing-Qiu/TISS README): a dict sample id → {
//! `camera_wearer_traj`: 10 TUM rows `timestamp tx ty tz qx qy qz qw`,
//! `nearby_people`: {person index → {`center` (3, 2), `bbox` (3, 4),
//! `keypoints` (3, 26, 2|3)}}, `semantics_encoding` and `depth_encoding`
//! (3, k) }. Arrays may be numpy arrays, nested lists or tuples; trajectory
//! rows may also be TUM text lines.
//!
//! Poses are kept in the files' units: monocular ORB-SLAM3 map units, which
//! the paper says have the right shape but not metric scale, so errors in
//! metres on TISS need a scale the files do not carry.

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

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

/// A decoded Python value (the subset TISS-like pickles use).
#[derive(Clone, Debug, PartialEq)]
pub enum Py {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    Bytes(Vec<u8>),
    List(Vec<Py>),
    Tuple(Vec<Py>),
    Dict(Vec<(Py, Py)>),
    /// A numpy array as f64 values in C order.
    Array {
        shape: Vec<usize>,
        data: Vec<f64>,
    },
    /// A `module.name` reference.
    Global(String, String),
    /// A numpy dtype: kind and item size (`f`, 8), byte order `<`/`>`/`|`/`=`.
    Dtype {
        kind: char,
        size: usize,
        order: char,
    },
    /// An object this reader cannot interpret (kept so unrelated keys may hold one).
    Opaque(String),
}

/// Decoded nodes allowed per input byte. Without memo sharing a pickle
/// decodes to at most one node per byte; sharing (numpy's dtype, referenced by
/// every array) adds a few. The bound keeps a pickle that shares one list many
/// times over from blowing up into an exponential tree.
const NODES_PER_BYTE: usize = 8;
const MAX_DEPTH: usize = 200;

/// Objects on the unpickler's heap: containers are mutated in place after they
/// are memoised (APPENDS, SETITEMS, BUILD), so the stack and memo hold ids.
#[derive(Clone, Debug)]
enum Obj {
    Leaf(Py),
    List(Vec<usize>),
    Tuple(Vec<usize>),
    Dict(Vec<(usize, usize)>),
    /// `callable(*args)` not yet resolved (numpy's reconstruct, dtype, scalar).
    Reduce {
        func: usize,
        args: usize,
        state: Option<usize>,
    },
}

struct Unpickler<'a> {
    b: &'a [u8],
    at: usize,
    heap: Vec<Obj>,
    stack: Vec<usize>,
    marks: Vec<usize>,
    memo: BTreeMap<u64, usize>,
}

type R<T> = Result<T, String>;

impl<'a> Unpickler<'a> {
    fn take(&mut self, n: usize) -> R<&'a [u8]> {
        let end = self
            .at
            .checked_add(n)
            .filter(|e| *e <= self.b.len())
            .ok_or_else(|| format!("truncated at byte {}", self.at))?;
        let s = &self.b[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u8(&mut self) -> R<u8> {
        Ok(self.take(1)?[0])
    }
    fn u16(&mut self) -> R<u16> {
        Ok(u16::from_le_bytes(
            self.take(2)?.try_into().expect("2 bytes"),
        ))
    }
    fn u32(&mut self) -> R<u32> {
        Ok(u32::from_le_bytes(
            self.take(4)?.try_into().expect("4 bytes"),
        ))
    }
    fn u64(&mut self) -> R<u64> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
    fn line(&mut self) -> R<&'a str> {
        let rest = &self.b[self.at..];
        let n = rest
            .iter()
            .position(|c| *c == b'\n')
            .ok_or("unterminated text line")?;
        let s = std::str::from_utf8(&rest[..n]).map_err(|_| "non-UTF-8 text line")?;
        self.at += n + 1;
        Ok(s)
    }
    fn len(&mut self, n: u64) -> R<usize> {
        // Lengths beyond the input are damage; checked before any allocation.
        if n > (self.b.len() - self.at) as u64 {
            return Err(format!(
                "length {n} beyond the end of the file at byte {}",
                self.at
            ));
        }
        Ok(n as usize)
    }
    fn new_obj(&mut self, o: Obj) -> usize {
        self.heap.push(o);
        self.heap.len() - 1
    }
    fn push(&mut self, o: Obj) {
        let id = self.new_obj(o);
        self.stack.push(id);
    }
    fn leaf(&mut self, p: Py) {
        self.push(Obj::Leaf(p));
    }
    fn pop(&mut self) -> R<usize> {
        if self.marks.last().is_some_and(|m| *m >= self.stack.len()) {
            return Err("stack underflow past a mark".into());
        }
        self.stack
            .pop()
            .ok_or_else(|| "stack underflow".to_string())
    }
    fn top(&self) -> R<usize> {
        self.stack
            .last()
            .copied()
            .ok_or_else(|| "empty stack".to_string())
    }
    fn pop_mark(&mut self) -> R<Vec<usize>> {
        let m = self.marks.pop().ok_or("no mark")?;
        if m > self.stack.len() {
            return Err("mark beyond the stack".into());
        }
        Ok(self.stack.split_off(m))
    }
    fn memo_get(&mut self, k: u64) -> R<()> {
        let id = *self
            .memo
            .get(&k)
            .ok_or_else(|| format!("memo key {k} unset"))?;
        self.stack.push(id);
        Ok(())
    }
    fn memo_put(&mut self, k: u64) -> R<()> {
        let id = self.top()?;
        self.memo.insert(k, id);
        Ok(())
    }
    fn append(&mut self, list: usize, items: Vec<usize>) -> R<()> {
        match &mut self.heap[list] {
            Obj::List(v) => {
                v.extend(items);
                Ok(())
            }
            _ => Err("append to a non-list".into()),
        }
    }
    fn set_items(&mut self, dict: usize, items: Vec<usize>) -> R<()> {
        if !items.len().is_multiple_of(2) {
            return Err("odd number of dict items".into());
        }
        match &mut self.heap[dict] {
            Obj::Dict(v) => {
                v.extend(items.chunks(2).map(|c| (c[0], c[1])));
                Ok(())
            }
            _ => Err("setitem on a non-dict".into()),
        }
    }

    fn run(&mut self) -> R<usize> {
        loop {
            let op = self.u8()?;
            match op {
                0x80 => {
                    let v = self.u8()?;
                    if v > 5 {
                        return Err(format!("pickle protocol {v} (this reader knows 2-5)"));
                    }
                }
                0x95 => {
                    self.u64()?; // FRAME: a length hint only
                }
                b'.' => return self.pop(),
                b'(' => self.marks.push(self.stack.len()),
                b'}' => self.push(Obj::Dict(Vec::new())),
                b']' => self.push(Obj::List(Vec::new())),
                b')' => self.push(Obj::Tuple(Vec::new())),
                b'N' => self.leaf(Py::None),
                0x88 => self.leaf(Py::Bool(true)),
                0x89 => self.leaf(Py::Bool(false)),
                b'J' => {
                    let v = self.u32()? as i32;
                    self.leaf(Py::Int(v as i64))
                }
                b'K' => {
                    let v = self.u8()?;
                    self.leaf(Py::Int(v as i64))
                }
                b'M' => {
                    let v = self.u16()?;
                    self.leaf(Py::Int(v as i64))
                }
                0x8a | 0x8b => {
                    let n = if op == 0x8a {
                        self.u8()? as u64
                    } else {
                        self.u32()? as u64
                    };
                    let n = self.len(n)?;
                    let bytes = self.take(n)?;
                    if n > 8 {
                        return Err("integer wider than 64 bits".into());
                    }
                    let mut v: i64 = 0;
                    for (i, b) in bytes.iter().enumerate() {
                        v |= (*b as i64) << (8 * i);
                    }
                    if n > 0 && n < 8 && bytes[n - 1] & 0x80 != 0 {
                        v -= 1i64 << (8 * n);
                    }
                    self.leaf(Py::Int(v))
                }
                b'I' => {
                    let s = self.line()?;
                    let p = match s {
                        "01" => Py::Bool(true),
                        "00" => Py::Bool(false),
                        _ => Py::Int(s.trim().parse().map_err(|_| format!("bad INT `{s}`"))?),
                    };
                    self.leaf(p)
                }
                b'G' => {
                    let v = f64::from_be_bytes(self.take(8)?.try_into().expect("8 bytes"));
                    self.leaf(Py::Float(v))
                }
                b'F' => {
                    let s = self.line()?;
                    let v = s.trim().parse().map_err(|_| format!("bad FLOAT `{s}`"))?;
                    self.leaf(Py::Float(v))
                }
                0x8c | b'X' | 0x8d => {
                    let n = match op {
                        0x8c => self.u8()? as u64,
                        b'X' => self.u32()? as u64,
                        _ => self.u64()?,
                    };
                    let n = self.len(n)?;
                    let s = std::str::from_utf8(self.take(n)?).map_err(|_| "non-UTF-8 string")?;
                    self.leaf(Py::Str(s.to_string()))
                }
                // Python 2 str (BINSTRING, SHORT_BINSTRING): numpy's data bytes in old pickles.
                b'T' | b'U' | b'C' | b'B' | 0x8e | 0x96 => {
                    let n = match op {
                        b'U' | b'C' => self.u8()? as u64,
                        b'T' | b'B' => self.u32()? as u64,
                        _ => self.u64()?,
                    };
                    let n = self.len(n)?;
                    let v = self.take(n)?.to_vec();
                    self.leaf(Py::Bytes(v))
                }
                0x94 => {
                    let k = self.memo.len() as u64;
                    self.memo_put(k)?
                }
                b'q' => {
                    let k = self.u8()? as u64;
                    self.memo_put(k)?
                }
                b'r' => {
                    let k = self.u32()? as u64;
                    self.memo_put(k)?
                }
                b'h' => {
                    let k = self.u8()? as u64;
                    self.memo_get(k)?
                }
                b'j' => {
                    let k = self.u32()? as u64;
                    self.memo_get(k)?
                }
                b'a' => {
                    let v = self.pop()?;
                    let l = self.top()?;
                    self.append(l, vec![v])?
                }
                b'e' => {
                    let items = self.pop_mark()?;
                    let l = self.top()?;
                    self.append(l, items)?
                }
                b's' => {
                    let v = self.pop()?;
                    let k = self.pop()?;
                    let d = self.top()?;
                    self.set_items(d, vec![k, v])?
                }
                b'u' => {
                    let items = self.pop_mark()?;
                    let d = self.top()?;
                    self.set_items(d, items)?
                }
                b't' => {
                    let items = self.pop_mark()?;
                    self.push(Obj::Tuple(items))
                }
                b'l' => {
                    let items = self.pop_mark()?;
                    self.push(Obj::List(items))
                }
                b'd' => {
                    let items = self.pop_mark()?;
                    let d = self.new_obj(Obj::Dict(Vec::new()));
                    self.set_items(d, items)?;
                    self.stack.push(d)
                }
                0x85..=0x87 => {
                    let n = (op - 0x84) as usize;
                    let mut v = Vec::with_capacity(n);
                    for _ in 0..n {
                        v.push(self.pop()?);
                    }
                    v.reverse();
                    self.push(Obj::Tuple(v))
                }
                b'c' => {
                    let module = self.line()?.to_string();
                    let name = self.line()?.to_string();
                    self.leaf(Py::Global(module, name))
                }
                0x93 => {
                    let name = self.pop()?;
                    let module = self.pop()?;
                    match (&self.heap[module], &self.heap[name]) {
                        (Obj::Leaf(Py::Str(m)), Obj::Leaf(Py::Str(n))) => {
                            let g = Py::Global(m.clone(), n.clone());
                            self.leaf(g)
                        }
                        _ => return Err("STACK_GLOBAL needs two strings".into()),
                    }
                }
                b'R' | 0x81 => {
                    let args = self.pop()?;
                    let func = self.pop()?;
                    self.push(Obj::Reduce {
                        func,
                        args,
                        state: None,
                    })
                }
                b'b' => {
                    let st = self.pop()?;
                    let o = self.top()?;
                    // BUILD on a plain container: nothing numpy-like to do.
                    if let Obj::Reduce { state, .. } = &mut self.heap[o] {
                        *state = Some(st);
                    }
                }
                b'0' => {
                    self.pop()?;
                }
                b'2' => {
                    let t = self.top()?;
                    self.stack.push(t)
                }
                b'1' => {
                    self.pop_mark()?;
                }
                _ => {
                    return Err(format!(
                        "unsupported pickle opcode 0x{op:02x} at byte {}",
                        self.at - 1
                    ));
                }
            }
        }
    }

    fn resolve(&self, id: usize, depth: usize, budget: &mut usize) -> R<Py> {
        if depth > MAX_DEPTH {
            return Err("nesting too deep (or a reference cycle)".into());
        }
        if *budget == 0 {
            return Err("too many values".into());
        }
        *budget -= 1;
        let sub = |i: usize, b: &mut usize| self.resolve(i, depth + 1, b);
        Ok(match &self.heap[id] {
            Obj::Leaf(p) => p.clone(),
            Obj::List(v) => Py::List(v.iter().map(|i| sub(*i, budget)).collect::<R<_>>()?),
            Obj::Tuple(v) => Py::Tuple(v.iter().map(|i| sub(*i, budget)).collect::<R<_>>()?),
            Obj::Dict(v) => Py::Dict(
                v.iter()
                    .map(|(k, x)| Ok((sub(*k, budget)?, sub(*x, budget)?)))
                    .collect::<R<_>>()?,
            ),
            Obj::Reduce { func, args, state } => {
                let func = sub(*func, budget)?;
                let args = sub(*args, budget)?;
                let state = state.map(|s| sub(s, budget)).transpose()?;
                numpy_object(func, args, state)?
            }
        })
    }
}

fn is_numpy(module: &str) -> bool {
    module == "numpy" || module.starts_with("numpy.")
}

/// numpy's dtype from its reduce args (`'f8', False, True`) and state (`(3, '<', ...)`).
fn dtype_of(args: &Py, state: Option<&Py>) -> R<Py> {
    let Py::Tuple(a) = args else {
        return Err("dtype args are not a tuple".into());
    };
    let Some(Py::Str(code)) = a.first() else {
        return Err("dtype without a type code".into());
    };
    let (kind, size) = match code.as_str() {
        "f8" | "float64" => ('f', 8),
        "f4" | "float32" => ('f', 4),
        "f2" | "float16" => ('f', 2),
        "i8" | "int64" => ('i', 8),
        "i4" | "int32" => ('i', 4),
        "i2" | "int16" => ('i', 2),
        "i1" | "int8" => ('i', 1),
        "u8" | "uint64" => ('u', 8),
        "u4" | "uint32" => ('u', 4),
        "u2" | "uint16" => ('u', 2),
        "u1" | "uint8" => ('u', 1),
        "b1" | "bool" => ('b', 1),
        other => return Err(format!("unsupported numpy dtype `{other}`")),
    };
    let order = match state {
        Some(Py::Tuple(s)) => match s.get(1) {
            Some(Py::Str(o)) => o.chars().next().unwrap_or('<'),
            _ => '<',
        },
        _ => '<',
    };
    Ok(Py::Dtype { kind, size, order })
}

fn decode_elems(kind: char, size: usize, order: char, bytes: &[u8], n: usize) -> R<Vec<f64>> {
    if bytes.len() != n.checked_mul(size).ok_or("array too large")? {
        return Err(format!(
            "array data is {} bytes, expected {n} × {size}",
            bytes.len()
        ));
    }
    let big = order == '>';
    let mut out = Vec::with_capacity(n);
    for c in bytes.chunks_exact(size) {
        let mut b = [0u8; 8];
        if big {
            for (i, x) in c.iter().rev().enumerate() {
                b[i] = *x;
            }
        } else {
            b[..size].copy_from_slice(c);
        }
        let v = match (kind, size) {
            ('f', 8) => f64::from_le_bytes(b),
            ('f', 4) => f32::from_le_bytes(b[..4].try_into().expect("4")) as f64,
            ('f', 2) => f16_to_f64(u16::from_le_bytes(b[..2].try_into().expect("2"))),
            ('i', s) => {
                let v = i64::from_le_bytes(b);
                let shift = 64 - 8 * s as u32;
                ((v << shift) >> shift) as f64
            }
            ('u', _) | ('b', _) => u64::from_le_bytes(b) as f64,
            _ => return Err("unsupported element type".into()),
        };
        out.push(v);
    }
    Ok(out)
}

fn f16_to_f64(h: u16) -> f64 {
    let s = if h & 0x8000 != 0 { -1.0 } else { 1.0 };
    let e = ((h >> 10) & 0x1f) as i32;
    let m = (h & 0x3ff) as f64;
    match e {
        0 => s * m * 2f64.powi(-24),
        31 if m == 0.0 => s * f64::INFINITY,
        31 => f64::NAN,
        _ => s * (1.0 + m / 1024.0) * 2f64.powi(e - 15),
    }
}

/// Interprets `func(*args)` + state for the numpy objects an array pickle holds.
fn numpy_object(func: Py, args: Py, state: Option<Py>) -> R<Py> {
    let Py::Global(module, name) = &func else {
        return Ok(Py::Opaque("call of a non-global".into()));
    };
    // Protocol 2 writes bytes as `_codecs.encode(text, 'latin1')`.
    if module == "_codecs" && name == "encode" {
        return match &args {
            Py::Tuple(a) => match &a[..] {
                [Py::Str(t), Py::Str(enc)] if enc == "latin1" || enc == "latin-1" => t
                    .chars()
                    .map(|c| u8::try_from(c as u32).map_err(|_| "non-latin1 text".to_string()))
                    .collect::<R<Vec<u8>>>()
                    .map(Py::Bytes),
                [Py::Str(t), Py::Str(enc)] if enc == "utf-8" || enc == "utf8" => {
                    Ok(Py::Bytes(t.as_bytes().to_vec()))
                }
                _ => Ok(Py::Opaque("_codecs.encode".into())),
            },
            _ => Ok(Py::Opaque("_codecs.encode".into())),
        };
    }
    if !is_numpy(module) {
        return Ok(Py::Opaque(format!("{module}.{name}")));
    }
    match name.as_str() {
        "dtype" => dtype_of(&args, state.as_ref()),
        "_reconstruct" => {
            // ndarray.__setstate__((version, shape, dtype, is_fortran, data))
            let Some(Py::Tuple(st)) = state else {
                return Err("numpy array without state".into());
            };
            let st = if st.len() == 5 { &st[1..] } else { &st[..] };
            let [shape, dtype, fortran, data] = st else {
                return Err("numpy array state of unexpected length".into());
            };
            let Py::Tuple(dims) = shape else {
                return Err("numpy array shape is not a tuple".into());
            };
            let shape = dims
                .iter()
                .map(|d| match d {
                    Py::Int(v) if *v >= 0 => Ok(*v as usize),
                    _ => Err("bad numpy dimension".to_string()),
                })
                .collect::<R<Vec<usize>>>()?;
            let n = shape
                .iter()
                .try_fold(1usize, |a, d| a.checked_mul(*d))
                .ok_or("array too large")?;
            let Py::Dtype { kind, size, order } = dtype else {
                return Err("numpy array without a dtype".into());
            };
            let data = match data {
                Py::Bytes(b) => decode_elems(*kind, *size, *order, b, n)?,
                Py::Str(s) => decode_elems(*kind, *size, *order, s.as_bytes(), n)?,
                Py::List(_) => return Err("object arrays are not supported".into()),
                _ => return Err("numpy array data is not bytes".into()),
            };
            let data = if matches!(fortran, Py::Bool(true)) && shape.len() > 1 {
                fortran_to_c(&shape, &data)
            } else {
                data
            };
            Ok(Py::Array { shape, data })
        }
        // Protocol 5: _frombuffer(buffer, dtype, shape, order), buffer in band.
        "_frombuffer" => {
            let Py::Tuple(a) = &args else {
                return Err("numpy _frombuffer args are not a tuple".into());
            };
            let [
                Py::Bytes(b),
                Py::Dtype { kind, size, order },
                Py::Tuple(dims),
                ord,
            ] = &a[..]
            else {
                return Err("numpy _frombuffer args of unexpected form".into());
            };
            let shape = dims
                .iter()
                .map(|d| match d {
                    Py::Int(v) if *v >= 0 => Ok(*v as usize),
                    _ => Err("bad numpy dimension".to_string()),
                })
                .collect::<R<Vec<usize>>>()?;
            let n = shape
                .iter()
                .try_fold(1usize, |a, d| a.checked_mul(*d))
                .ok_or("array too large")?;
            let data = decode_elems(*kind, *size, *order, b, n)?;
            let data = if matches!(ord, Py::Str(o) if o == "F") && shape.len() > 1 {
                fortran_to_c(&shape, &data)
            } else {
                data
            };
            Ok(Py::Array { shape, data })
        }
        // numpy scalars: scalar(dtype, bytes).
        "scalar" => {
            let Py::Tuple(a) = &args else {
                return Err("numpy scalar args are not a tuple".into());
            };
            match (a.first(), a.get(1)) {
                (Some(Py::Dtype { kind, size, order }), Some(Py::Bytes(b))) => {
                    let v = decode_elems(*kind, *size, *order, b, 1)?;
                    Ok(Py::Float(v[0]))
                }
                _ => Err("bad numpy scalar".into()),
            }
        }
        other => Ok(Py::Opaque(format!("{module}.{other}"))),
    }
}

fn fortran_to_c(shape: &[usize], data: &[f64]) -> Vec<f64> {
    let n = data.len();
    let mut out = vec![0.0; n];
    let mut idx = vec![0usize; shape.len()];
    for (c, slot) in out.iter_mut().enumerate() {
        // Index of C-order element c, then its Fortran offset.
        let mut rem = c;
        for d in (0..shape.len()).rev() {
            idx[d] = rem % shape[d].max(1);
            rem /= shape[d].max(1);
        }
        let mut f = 0;
        let mut stride = 1;
        for d in 0..shape.len() {
            f += idx[d] * stride;
            stride *= shape[d];
        }
        *slot = data.get(f).copied().unwrap_or(0.0);
    }
    out
}

/// Decodes one pickle (the subset described in the module docs).
pub fn unpickle(bytes: &[u8]) -> Result<Py, String> {
    let mut u = Unpickler {
        b: bytes,
        at: 0,
        heap: Vec::new(),
        stack: Vec::new(),
        marks: Vec::new(),
        memo: BTreeMap::new(),
    };
    let top = u.run()?;
    let mut budget = bytes
        .len()
        .saturating_mul(NODES_PER_BYTE)
        .saturating_add(1024);
    u.resolve(top, 0, &mut budget)
}

/// A numeric n-d array from a numpy array or nested lists/tuples of numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct NdArray {
    pub shape: Vec<usize>,
    pub data: Vec<f64>,
}

impl NdArray {
    pub fn from_py(p: &Py) -> Result<NdArray, String> {
        match p {
            Py::Array { shape, data } => Ok(NdArray {
                shape: shape.clone(),
                data: data.clone(),
            }),
            Py::Int(v) => Ok(NdArray {
                shape: vec![],
                data: vec![*v as f64],
            }),
            Py::Float(v) => Ok(NdArray {
                shape: vec![],
                data: vec![*v],
            }),
            Py::List(items) | Py::Tuple(items) => {
                let parts = items
                    .iter()
                    .map(NdArray::from_py)
                    .collect::<Result<Vec<_>, _>>()?;
                let inner = parts.first().map_or(Vec::new(), |a| a.shape.clone());
                if parts.iter().any(|a| a.shape != inner) {
                    return Err("ragged nested list".into());
                }
                let mut shape = vec![items.len()];
                shape.extend(inner);
                Ok(NdArray {
                    shape,
                    data: parts.into_iter().flat_map(|a| a.data).collect(),
                })
            }
            other => Err(format!("expected numbers, found {}", kind_name(other))),
        }
    }
    fn shape_str(&self) -> String {
        let d: Vec<String> = self.shape.iter().map(|d| d.to_string()).collect();
        format!("({})", d.join(", "))
    }
}

fn kind_name(p: &Py) -> &'static str {
    match p {
        Py::None => "None",
        Py::Bool(_) => "a bool",
        Py::Int(_) => "an int",
        Py::Float(_) => "a float",
        Py::Str(_) => "a string",
        Py::Bytes(_) => "bytes",
        Py::List(_) => "a list",
        Py::Tuple(_) => "a tuple",
        Py::Dict(_) => "a dict",
        Py::Array { .. } => "an array",
        Py::Global(..) => "a global",
        Py::Dtype { .. } => "a dtype",
        Py::Opaque(_) => "an unsupported object",
    }
}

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
pub fn sample_of(id: &str, entry: &Py, split: Split, episode: u64) -> Result<Sample, String> {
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
    })
}

/// All samples of a decoded TISS pickle, in the file's order; `name` is what
/// errors call the file. Every sample's code width must agree.
pub fn samples_of(name: &str, top: &Py, split: Split) -> Result<Vec<Sample>, TissError> {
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
pub fn split_files(dir: &Path) -> Result<Vec<(std::path::PathBuf, Split)>, String> {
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
    use super::{Modality, TICK_HZ};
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
            semantics: Modality::Codes,
            depth: Modality::Codes,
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
        semantics: Modality::Codes,
        depth: Modality::Codes,
        people: true,
        truth: false,
        scenes: vec!["tiss".into()],
        splits: entries,
    }
    .save(dir)
    .map_err(|e| e.to_string())?;
    Ok(counts)
}
