//! A pickle reader for the opcode subset research pickles of numpy arrays
//! use (containers, numbers, strings and bytes, the memo, globals, REDUCE
//! and BUILD); numpy's reduce calls are handed to `numpy`. Anything else is an
//! error, never a panic, and sharing is bounded so a hostile pickle cannot
//! blow up into an exponential tree.

use std::collections::BTreeMap;

use super::numpy::numpy_object;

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

pub(super) type R<T> = Result<T, String>;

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

pub(super) fn kind_name(p: &Py) -> &'static str {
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
