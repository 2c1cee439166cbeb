//! Matrix kernels of the engine: `y[t][o] = Σ_k W[o][k] · x[t][k]` for the few
//! tokens of one stream at once, so every weight row is read once per call.
//!
//! Weights are stored `[rows][k_pad]` with `k_pad` a multiple of `K_ALIGN`
//! (zero padded); activations `[tokens][k_pad]`. Each SIMD kernel has the
//! scalar version here as its reference and a property test against it. The
//! best kernel set is chosen once at start-up by runtime feature detection.

#[cfg(target_arch = "x86_64")]
pub mod avx2;
#[cfg(target_arch = "aarch64")]
pub mod neon;
pub mod scalar;

/// Padding of the reduction dimension (32 int8 = one AVX2 register).
pub const K_ALIGN: usize = 32;

/// Rounds `k` up to the kernel alignment.
pub const fn pad_k(k: usize) -> usize {
    k.div_ceil(K_ALIGN) * K_ALIGN
}

/// `out[t * rows + o] = Σ_k w[o * k_pad + k] · x[t * k_pad + k]` for `o` in `rows`.
pub type GemmF32 =
    fn(w: &[f32], rows: usize, k_pad: usize, x: &[f32], tokens: usize, out: &mut [f32]);
/// The same in int8 with i32 accumulation. Values must lie in [-127, 127].
pub type GemmI8 = fn(w: &[i8], rows: usize, k_pad: usize, x: &[i8], tokens: usize, out: &mut [i32]);

/// One consistent set of kernels.
#[derive(Clone, Copy)]
pub struct Kernels {
    pub name: &'static str,
    pub gemm_f32: GemmF32,
    pub gemm_i8: GemmI8,
}

pub const SCALAR: Kernels = Kernels {
    name: "scalar",
    gemm_f32: scalar::gemm_f32,
    gemm_i8: scalar::gemm_i8,
};

/// The fastest kernels this CPU supports (checked once, at start-up).
pub fn detect() -> Kernels {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            return avx2::KERNELS;
        }
    }
    #[cfg(target_arch = "aarch64")]
    {
        if std::arch::is_aarch64_feature_detected!("neon") {
            return neon::KERNELS;
        }
    }
    SCALAR
}

/// Every kernel set this CPU can run, scalar first (for tests and benches).
pub fn available() -> Vec<Kernels> {
    let mut v = vec![SCALAR];
    let best = detect();
    if best.name != SCALAR.name {
        v.push(best);
    }
    v
}

/// Checks the shapes every kernel relies on; the engine checks once at load,
/// so the kernels themselves only debug-assert.
pub fn shapes_ok(
    w_len: usize,
    rows: usize,
    k_pad: usize,
    x_len: usize,
    tokens: usize,
    out_len: usize,
) -> bool {
    k_pad.is_multiple_of(K_ALIGN)
        && w_len >= rows * k_pad
        && x_len >= tokens * k_pad
        && out_len >= tokens * rows
}
