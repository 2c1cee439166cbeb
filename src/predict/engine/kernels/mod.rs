//! Matrix kernels of the engine: `y[t][o] = Σ_k W[o][k] · x[t][k]` for the few
//! tokens of one stream at once, so every weight row is read once per call.
//! Pure arithmetic on slices: it must not import anything of the crate.
//!
//! Weights are stored `[rows][k_pad]` with `k_pad` a multiple of `K_ALIGN`
//! (zero padded); activations `[tokens][k_pad]`. Each SIMD kernel has the
//! scalar version here as its reference and a property test against it. The
//! best kernel set is chosen once at start-up by runtime feature detection,
//! and every set's safe entry point checks its features again (one cached
//! bit test), so no safe call can run an instruction the CPU lacks.

#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2;
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx512;
#[cfg(target_arch = "aarch64")]
pub(crate) mod neon;
pub(crate) mod scalar;

/// Padding of the reduction dimension (32 int8 = one AVX2 register).
pub(crate) const K_ALIGN: usize = 32;

/// Rounds `k` up to the kernel alignment.
pub const fn pad_k(k: usize) -> usize {
    k.div_ceil(K_ALIGN) * K_ALIGN
}

/// `out[t * rows + o] = Σ_k w[o * k_pad + k] · x[t * k_pad + k]` for `o` in `rows`.
pub(crate) type GemmF32 =
    fn(w: &[f32], rows: usize, k_pad: usize, x: &[f32], tokens: usize, out: &mut [f32]);
/// The same in int8 with i32 accumulation. Values must lie in [-127, 127].
pub(crate) type GemmI8 =
    fn(w: &[i8], rows: usize, k_pad: usize, x: &[i8], tokens: usize, out: &mut [i32]);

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

/// A kernel set from `#[target_feature]` bodies: safe entry points that check
/// the CPU has `$features` (cached by std) and the shapes, then call the body.
/// A body may rely on both, and must write every `out[t * rows + o]`.
macro_rules! kernel_set {
    ($(#[$m:meta])* $vis:vis $set:ident = $name:literal if $supported:expr;
     f32: $f:path, i8: $i:path) => {
        $(#[$m])*
        $vis const $set: $crate::predict::engine::kernels::Kernels = {
            fn gemm_f32(w: &[f32], rows: usize, k_pad: usize, x: &[f32], tokens: usize, out: &mut [f32]) {
                assert!($supported, concat!($name, " kernels on a CPU without them"));
                assert!($crate::predict::engine::kernels::shapes_ok(w.len(), rows, k_pad, x.len(), tokens, out.len()));
                // SAFETY: the CPU features and the shapes were checked just above.
                unsafe { $f(w, rows, k_pad, x, tokens, out) }
            }
            fn gemm_i8(w: &[i8], rows: usize, k_pad: usize, x: &[i8], tokens: usize, out: &mut [i32]) {
                assert!($supported, concat!($name, " kernels on a CPU without them"));
                assert!($crate::predict::engine::kernels::shapes_ok(w.len(), rows, k_pad, x.len(), tokens, out.len()));
                // SAFETY: as above.
                unsafe { $i(w, rows, k_pad, x, tokens, out) }
            }
            $crate::predict::engine::kernels::Kernels { name: $name, gemm_f32, gemm_i8 }
        };
    };
}
pub(crate) use kernel_set;

/// The loop the one-row-at-a-time kernels share (AVX2, AVX-VNNI, NEON, sdot),
/// written once: tokens in groups of up to four (`group` runs once per
/// group); for each weight row, each `step`-wide chunk is loaded once
/// (`row`) and multiplied into one accumulator per token of the group
/// (`token`, given the token's chunk `xk`), and each accumulator is reduced
/// into `out` at the row's end (`reduce`). The pieces are expanded inside the
/// kernel's own `#[target_feature]` function, so they inline as before.
macro_rules! row_kernel {
    (
        $(#[$m:meta])*
        fn $name:ident($w:ident: &[$t:ident], $rows:ident, $k_pad:ident, $x:ident, $tokens:ident, $out:ident: &mut [$o:ident]) {
            setup: { $($setup:stmt;)* }
            step: $step:expr, zero: $zero:expr,
            group: |$t0:ident, $nt:ident| { $($group:stmt;)* }
            row: |$wr:ident, $k:ident| $wv:pat = $load_w:expr;
            token: |$xk:ident, $a:ident| $fma:expr;
            reduce: |$j:ident, $acc:ident| $reduce:expr
        }
    ) => {
        $(#[$m])*
        unsafe fn $name($w: &[$t], $rows: usize, $k_pad: usize, $x: &[$t], $tokens: usize, $out: &mut [$o]) {
            $($setup)*
            let wp = $w.as_ptr();
            let xp = $x.as_ptr();
            let mut $t0 = 0;
            while $t0 < $tokens {
                let $nt = ($tokens - $t0).min(4);
                $($group)*
                for o in 0..$rows {
                    let $wr = unsafe { wp.add(o * $k_pad) };
                    let mut acc = [$zero; 4];
                    let mut $k = 0;
                    while $k < $k_pad {
                        let $wv = $load_w;
                        for (j, $a) in acc.iter_mut().enumerate().take($nt) {
                            let $xk = unsafe { xp.add(($t0 + j) * $k_pad + $k) };
                            $fma;
                        }
                        $k += $step;
                    }
                    for ($j, $acc) in acc.iter().enumerate().take($nt) {
                        $out[($t0 + $j) * $rows + o] = $reduce;
                    }
                }
                $t0 += $nt;
            }
        }
    };
}
#[cfg(any(target_arch = "x86_64", target_arch = "aarch64"))]
pub(crate) use row_kernel;

/// Every kernel set this CPU can run, scalar first and the fastest last
/// (for tests and benches; `detect` takes the last).
pub fn available() -> Vec<Kernels> {
    let mut v = vec![SCALAR];
    #[cfg(target_arch = "x86_64")]
    {
        use std::is_x86_feature_detected as has;
        if has!("avx2") && has!("fma") {
            v.push(avx2::KERNELS);
            if has!("avxvnni") {
                v.push(avx2::AVXVNNI);
            }
        }
        if has!("avx512f") && has!("avx512bw") {
            v.push(avx512::KERNELS);
            if has!("avx512vnni") {
                v.push(avx512::VNNI);
            }
        }
    }
    #[cfg(target_arch = "aarch64")]
    {
        if std::arch::is_aarch64_feature_detected!("neon") {
            v.push(neon::KERNELS);
            if std::arch::is_aarch64_feature_detected!("dotprod") {
                v.push(neon::SDOT);
            }
        }
    }
    v
}

/// The fastest kernels this CPU supports (detected once, then cached).
pub fn detect() -> Kernels {
    static BEST: std::sync::OnceLock<Kernels> = std::sync::OnceLock::new();
    *BEST.get_or_init(|| *available().last().unwrap_or(&SCALAR))
}

/// The set named `name` if this CPU can run it.
#[cfg(test)]
pub(crate) fn by_name(name: &str) -> Option<Kernels> {
    available().into_iter().find(|k| k.name == name)
}

/// Checks the shapes every kernel relies on; the engine checks once at load,
/// and the SIMD entry points again per call.
pub(crate) fn shapes_ok(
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

#[cfg(test)]
mod tests;
