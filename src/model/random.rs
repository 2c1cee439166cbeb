//! Seeded random weights for a spec: benches and tests of the engine when no
//! trained model is at hand. Uniform Xavier-style init, LayerNorm at identity.

use std::collections::BTreeMap;

use super::{ModelFile, ModelSpec, Norm, Tensor};

/// splitmix64: tiny, seedable, good enough for weights.
pub struct SplitMix(pub u64);

impl SplitMix {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [-1, 1).
    pub fn unit(&mut self) -> f32 {
        ((self.next_u64() >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

impl ModelFile {
    pub fn random(spec: &ModelSpec, seed: u64) -> ModelFile {
        let mut rng = SplitMix(seed);
        let mut tensors = BTreeMap::new();
        for (name, shape) in spec.tensor_shapes() {
            let n: usize = shape.iter().map(|&d| d as usize).product();
            let data: Vec<f32> = if name.ends_with(".g") {
                vec![1.0; n]
            } else if name.ends_with(".w") {
                let bound = (6.0 / (shape[0] + shape[1]) as f32).sqrt();
                (0..n).map(|_| bound * rng.unit()).collect()
            } else if name.ends_with(".pos") {
                (0..n).map(|_| 0.02 * rng.unit()).collect()
            } else {
                (0..n).map(|_| 0.01 * rng.unit()).collect()
            };
            tensors.insert(name, Tensor::F32 { shape, data });
        }
        let norm = spec
            .modalities
            .iter()
            .map(|m| Norm::identity(m.dim(spec.code_dim as usize)))
            .collect();
        ModelFile {
            spec: spec.clone(),
            norm_y: Norm::identity(7),
            norm,
            tensors,
            provenance: format!("random weights, seed {seed} (not trained)"),
            scene: Vec::new(),
        }
    }
}
