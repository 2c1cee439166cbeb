//! numpy inside a pickle: dtypes and the arrays and scalars they describe
//! (float, signed and unsigned integer and bool elements, either byte order,
//! C or Fortran order), decoded to f64 in C order; and `NdArray`, one numeric shape
//! from a numpy array or nested lists and tuples.

use super::pickle::{Py, R, kind_name};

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
pub(super) fn numpy_object(func: Py, args: Py, state: Option<Py>) -> R<Py> {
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
            let (shape, n) = shape_of(dims)?;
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
            let (shape, n) = shape_of(dims)?;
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

/// A numeric n-d array from a numpy array or nested lists/tuples of numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct NdArray {
    pub shape: Vec<usize>,
    pub data: Vec<f64>,
}

impl NdArray {
    pub(crate) fn from_py(p: &Py) -> Result<NdArray, String> {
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
    pub(super) fn shape_str(&self) -> String {
        let d: Vec<String> = self.shape.iter().map(|d| d.to_string()).collect();
        format!("({})", d.join(", "))
    }
}

/// An array's dimensions from the pickled shape tuple, and its element count.
fn shape_of(dims: &[Py]) -> R<(Vec<usize>, usize)> {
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
    Ok((shape, n))
}
