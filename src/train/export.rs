//! burn parameters to the model file and back, under the names
//! `ModelSpec::tensor_shapes` gives them; burn's `[in][out]` linear weights
//! are `[out][in]` in the file. One walk over the model (`walk!`) names every
//! parameter for both directions, so export and import cannot drift apart.
//! Import is what fine-tuning (`train --init`) starts from.

use std::collections::BTreeMap;

use burn::module::Param;
use burn::nn::{LayerNorm, Linear};
use burn::tensor::backend::Backend;
use burn::tensor::{Tensor, TensorData};

use super::model::{Attn, Cxa};
use crate::model::{ModelFile, ModelSpec, Norm, Tensor as FileTensor};

fn values<B: Backend, const D: usize>(t: Tensor<B, D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .to_vec::<f32>()
        .unwrap_or_default()
}

/// What a walk shows each parameter to, by its name in the file: read for
/// export (the model as it is: cloning it would initialise burn's lazy
/// parameters afresh), written for import.
trait Read<B: Backend> {
    fn lin(&mut self, name: &str, l: &Linear<B>) -> Result<(), String>;
    fn ln(&mut self, name: &str, l: &LayerNorm<B>) -> Result<(), String>;
    fn pos(&mut self, name: &str, p: &Option<Param<Tensor<B, 2>>>) -> Result<(), String>;
    fn attn(&mut self, name: &str, a: &Attn<B>) -> Result<(), String> {
        self.lin(&format!("{name}.q"), &a.q)?;
        self.lin(&format!("{name}.k"), &a.k)?;
        self.lin(&format!("{name}.v"), &a.v)?;
        self.lin(&format!("{name}.o"), &a.o)
    }
}

trait Write<B: Backend> {
    fn lin(&mut self, name: &str, l: &mut Linear<B>) -> Result<(), String>;
    fn ln(&mut self, name: &str, l: &mut LayerNorm<B>) -> Result<(), String>;
    fn pos(&mut self, name: &str, p: &mut Option<Param<Tensor<B, 2>>>) -> Result<(), String>;
    fn attn(&mut self, name: &str, a: &mut Attn<B>) -> Result<(), String> {
        self.lin(&format!("{name}.q"), &mut a.q)?;
        self.lin(&format!("{name}.k"), &mut a.k)?;
        self.lin(&format!("{name}.v"), &mut a.v)?;
        self.lin(&format!("{name}.o"), &mut a.o)
    }
}

/// Every parameter of the model with its file name, written once and made
/// into a reading walk (export) and a writing one (import).
macro_rules! walk {
    ($walk:ident, $visit:ident $(, $mu:tt)?) => {
        fn $walk<B: Backend>(m: &$($mu)? Cxa<B>, spec: &ModelSpec, v: &mut impl $visit<B>) -> Result<(), String> {
            let mut names = vec!["y"];
            names.extend(spec.modalities.iter().map(|m| m.name()));
            for (s, st) in names.iter().zip(&$($mu)? m.streams) {
                v.lin(&format!("{s}.embed"), &$($mu)? st.embed)?;
                v.pos(&format!("{s}.pos"), &$($mu)? st.pos)?;
                for (i, l) in (&$($mu)? st.layers).into_iter().enumerate() {
                    let p = format!("{s}.l{i}");
                    v.ln(&format!("{p}.ln1"), &$($mu)? l.ln1)?;
                    v.attn(&format!("{p}.attn"), &$($mu)? l.attn)?;
                    v.ln(&format!("{p}.ln2"), &$($mu)? l.ln2)?;
                    v.lin(&format!("{p}.ff1"), &$($mu)? l.ff1)?;
                    v.lin(&format!("{p}.ff2"), &$($mu)? l.ff2)?;
                }
                v.ln(&format!("{s}.ln"), &$($mu)? st.ln)?;
            }
            for (md, blk) in spec.modalities.iter().zip(&$($mu)? m.fuse) {
                v.ln(&format!("fuse.{}.ln", md.name()), &$($mu)? blk.ln)?;
                v.attn(&format!("fuse.{}.attn", md.name()), &$($mu)? blk.attn)?;
            }
            if let Some(l) = &$($mu)? m.fuse_lin {
                v.lin("fuse.lin", l)?;
            }
            v.lin("dec.embed", &$($mu)? m.dec_embed)?;
            v.pos("dec.pos", &$($mu)? m.dec_pos)?;
            for (i, l) in (&$($mu)? m.dec).into_iter().enumerate() {
                let p = format!("dec.l{i}");
                v.ln(&format!("{p}.ln1"), &$($mu)? l.ln1)?;
                v.attn(&format!("{p}.self"), &$($mu)? l.self_attn)?;
                v.ln(&format!("{p}.ln2"), &$($mu)? l.ln2)?;
                v.attn(&format!("{p}.cross"), &$($mu)? l.cross)?;
                v.ln(&format!("{p}.ln3"), &$($mu)? l.ln3)?;
                v.lin(&format!("{p}.ff1"), &$($mu)? l.ff1)?;
                v.lin(&format!("{p}.ff2"), &$($mu)? l.ff2)?;
            }
            v.ln("dec.ln", &$($mu)? m.dec_ln)?;
            v.lin("dec.head", &$($mu)? m.head)
        }
    };
}

walk!(walk_read, Read);
walk!(walk_write, Write, mut);

/// Export: each parameter's values into the file's tensors.
struct Out(BTreeMap<String, FileTensor>);

impl<B: Backend> Read<B> for Out {
    fn lin(&mut self, name: &str, l: &Linear<B>) -> Result<(), String> {
        let w = l.weight.val();
        let [i, o] = w.dims();
        let data = values(w.transpose());
        self.0.insert(
            format!("{name}.w"),
            FileTensor::F32 {
                shape: vec![o as u32, i as u32],
                data,
            },
        );
        let b = l
            .bias
            .as_ref()
            .map(|b| values(b.val()))
            .unwrap_or_else(|| vec![0.0; o]);
        self.0.insert(
            format!("{name}.b"),
            FileTensor::F32 {
                shape: vec![o as u32],
                data: b,
            },
        );
        Ok(())
    }
    fn ln(&mut self, name: &str, l: &LayerNorm<B>) -> Result<(), String> {
        let g = values(l.gamma.val());
        let d = g.len();
        self.0.insert(
            format!("{name}.g"),
            FileTensor::F32 {
                shape: vec![d as u32],
                data: g,
            },
        );
        let b = l
            .beta
            .as_ref()
            .map(|b| values(b.val()))
            .unwrap_or_else(|| vec![0.0; d]);
        self.0.insert(
            format!("{name}.b"),
            FileTensor::F32 {
                shape: vec![d as u32],
                data: b,
            },
        );
        Ok(())
    }
    fn pos(&mut self, name: &str, p: &Option<Param<Tensor<B, 2>>>) -> Result<(), String> {
        if let Some(p) = p {
            let t = p.val();
            let [n, d] = t.dims();
            self.0.insert(
                name.to_string(),
                FileTensor::F32 {
                    shape: vec![n as u32, d as u32],
                    data: values(t),
                },
            );
        }
        Ok(())
    }
}

/// Import: each parameter set from the file's tensor of that name and shape.
struct In<'a, B: Backend> {
    file: &'a ModelFile,
    dev: burn::tensor::Device<B>,
}

impl<B: Backend> In<'_, B> {
    /// The file's f32 tensor `name`, which must have `shape`.
    fn get<const D: usize>(&self, name: &str, shape: [usize; D]) -> Result<Tensor<B, D>, String> {
        match self.file.tensors.get(name) {
            Some(FileTensor::F32 { shape: s, data }) if s.iter().map(|&v| v as usize).eq(shape) => {
                Ok(Tensor::from_data(
                    TensorData::new(data.clone(), shape),
                    &self.dev,
                ))
            }
            Some(FileTensor::F32 { shape: s, .. }) => Err(format!(
                "tensor `{name}` has shape {s:?}, the spec needs {shape:?}"
            )),
            Some(FileTensor::I8 { .. }) => Err(format!(
                "tensor `{name}` is int8; fine-tuning starts from the f32 file the trainer exported"
            )),
            None => Err(format!("no tensor `{name}`")),
        }
    }
}

impl<B: Backend> Write<B> for In<'_, B> {
    fn lin(&mut self, name: &str, l: &mut Linear<B>) -> Result<(), String> {
        let [i, o] = l.weight.val().dims();
        l.weight = Param::from_tensor(self.get(&format!("{name}.w"), [o, i])?.transpose());
        l.bias = Some(Param::from_tensor(self.get(&format!("{name}.b"), [o])?));
        Ok(())
    }
    fn ln(&mut self, name: &str, l: &mut LayerNorm<B>) -> Result<(), String> {
        let [d] = l.gamma.val().dims();
        l.gamma = Param::from_tensor(self.get(&format!("{name}.g"), [d])?);
        l.beta = Some(Param::from_tensor(self.get(&format!("{name}.b"), [d])?));
        Ok(())
    }
    fn pos(&mut self, name: &str, p: &mut Option<Param<Tensor<B, 2>>>) -> Result<(), String> {
        if let Some(p) = p {
            let [n, d] = p.val().dims();
            *p = Param::from_tensor(self.get(name, [n, d])?);
        }
        Ok(())
    }
}

/// The burn model of an f32 model file (its own spec), on `B`: the inverse of
/// [`export`]. A missing, misshapen or int8 tensor is an error naming it.
pub fn import<B: Backend>(
    file: &ModelFile,
    dev: &burn::tensor::Device<B>,
) -> Result<Cxa<B>, String> {
    let mut m = Cxa::<B>::new(&file.spec, dev);
    walk_write(
        &mut m,
        &file.spec,
        &mut In {
            file,
            dev: dev.clone(),
        },
    )?;
    Ok(m)
}

/// The model file of a trained model; validated before it is returned.
pub fn export<B: Backend>(
    m: &Cxa<B>,
    spec: &ModelSpec,
    norm_y: Norm,
    norm: Vec<Norm>,
    provenance: String,
) -> Result<ModelFile, String> {
    let mut out = Out(BTreeMap::new());
    walk_read(m, spec, &mut out)?;
    let file = ModelFile {
        spec: spec.clone(),
        norm_y,
        norm,
        tensors: out.0,
        provenance,
        scene: Vec::new(),
    };
    file.validate()?;
    Ok(file)
}
