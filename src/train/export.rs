//! burn parameters to the model file, under the names `ModelSpec::tensor_shapes`
//! gives them; burn's `[in][out]` linear weights are transposed to `[out][in]`.

use std::collections::BTreeMap;

use burn::module::Param;
use burn::nn::{LayerNorm, Linear};
use burn::tensor::Tensor;
use burn::tensor::backend::Backend;

use super::model::{Attn, Cxa};
use crate::model::{ModelFile, ModelSpec, Norm, Tensor as FileTensor};

fn values<B: Backend, const D: usize>(t: Tensor<B, D>) -> Vec<f32> {
    t.into_data().convert::<f32>().to_vec::<f32>().unwrap_or_default()
}

struct Out(BTreeMap<String, FileTensor>);

impl Out {
    fn lin<B: Backend>(&mut self, name: &str, l: &Linear<B>) {
        let w = l.weight.val();
        let [i, o] = w.dims();
        let data = values(w.transpose());
        self.0.insert(format!("{name}.w"), FileTensor::F32 { shape: vec![o as u32, i as u32], data });
        let b = l.bias.as_ref().map(|b| values(b.val())).unwrap_or_else(|| vec![0.0; o]);
        self.0.insert(format!("{name}.b"), FileTensor::F32 { shape: vec![o as u32], data: b });
    }
    fn ln<B: Backend>(&mut self, name: &str, l: &LayerNorm<B>) {
        let g = values(l.gamma.val());
        let d = g.len();
        self.0.insert(format!("{name}.g"), FileTensor::F32 { shape: vec![d as u32], data: g });
        let b = l.beta.as_ref().map(|b| values(b.val())).unwrap_or_else(|| vec![0.0; d]);
        self.0.insert(format!("{name}.b"), FileTensor::F32 { shape: vec![d as u32], data: b });
    }
    fn attn<B: Backend>(&mut self, name: &str, a: &Attn<B>) {
        self.lin(&format!("{name}.q"), &a.q);
        self.lin(&format!("{name}.k"), &a.k);
        self.lin(&format!("{name}.v"), &a.v);
        self.lin(&format!("{name}.o"), &a.o);
    }
    fn pos<B: Backend>(&mut self, name: &str, p: &Option<Param<Tensor<B, 2>>>) {
        if let Some(p) = p {
            let t = p.val();
            let [n, d] = t.dims();
            self.0.insert(name.to_string(), FileTensor::F32 { shape: vec![n as u32, d as u32], data: values(t) });
        }
    }
}

/// The model file of a trained model; validated before it is returned.
pub fn export<B: Backend>(m: &Cxa<B>, spec: &ModelSpec, norm_y: Norm, norm: Vec<Norm>, provenance: String) -> Result<ModelFile, String> {
    let mut out = Out(BTreeMap::new());
    let mut names = vec!["y"];
    names.extend(spec.modalities.iter().map(|m| m.name()));
    for (s, st) in names.iter().zip(&m.streams) {
        out.lin(&format!("{s}.embed"), &st.embed);
        out.pos(&format!("{s}.pos"), &st.pos);
        for (i, l) in st.layers.iter().enumerate() {
            let p = format!("{s}.l{i}");
            out.ln(&format!("{p}.ln1"), &l.ln1);
            out.attn(&format!("{p}.attn"), &l.attn);
            out.ln(&format!("{p}.ln2"), &l.ln2);
            out.lin(&format!("{p}.ff1"), &l.ff1);
            out.lin(&format!("{p}.ff2"), &l.ff2);
        }
        out.ln(&format!("{s}.ln"), &st.ln);
    }
    for (md, blk) in spec.modalities.iter().zip(&m.fuse) {
        out.ln(&format!("fuse.{}.ln", md.name()), &blk.ln);
        out.attn(&format!("fuse.{}.attn", md.name()), &blk.attn);
    }
    if let Some(l) = &m.fuse_lin {
        out.lin("fuse.lin", l);
    }
    out.lin("dec.embed", &m.dec_embed);
    out.pos("dec.pos", &m.dec_pos);
    for (i, l) in m.dec.iter().enumerate() {
        let p = format!("dec.l{i}");
        out.ln(&format!("{p}.ln1"), &l.ln1);
        out.attn(&format!("{p}.self"), &l.self_attn);
        out.ln(&format!("{p}.ln2"), &l.ln2);
        out.attn(&format!("{p}.cross"), &l.cross);
        out.ln(&format!("{p}.ln3"), &l.ln3);
        out.lin(&format!("{p}.ff1"), &l.ff1);
        out.lin(&format!("{p}.ff2"), &l.ff2);
    }
    out.ln("dec.ln", &m.dec_ln);
    out.lin("dec.head", &m.head);
    let file = ModelFile { spec: spec.clone(), norm_y, norm, tensors: out.0, provenance, scene: Vec::new() };
    file.validate()?;
    Ok(file)
}
