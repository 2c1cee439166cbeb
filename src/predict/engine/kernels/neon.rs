//! NEON kernels (aarch64 baseline: no dotprod needed, so Cortex-A72 boards run
//! them). int8 widens with `vmull_s8` and accumulates pairs with `vpadalq_s16`.
//! Where the CPU has dotprod, `sdot` does four i8 products per i32 lane; its
//! intrinsic is unstable on Rust 1.95, so it is emitted with `asm!`.

use std::arch::aarch64::*;

use std::arch::asm;

use super::{kernel_set, row_kernel};

kernel_set! {
    pub KERNELS = "neon" if std::arch::is_aarch64_feature_detected!("neon");
    f32: gemm_f32_neon, i8: gemm_i8_neon
}

kernel_set! {
    /// NEON f32 with the `sdot` int8 dot product (Armv8.2 dotprod, e.g. Cortex-A55/A76).
    pub SDOT = "sdot" if std::arch::is_aarch64_feature_detected!("neon") && std::arch::is_aarch64_feature_detected!("dotprod");
    f32: gemm_f32_neon, i8: gemm_i8_sdot
}

row_kernel! {
    #[target_feature(enable = "neon")]
    fn gemm_f32_neon(w: &[f32], rows, k_pad, x, tokens, out: &mut [f32]) {
        setup: {}
        step: 4, zero: vdupq_n_f32(0.0),
        group: |t0, nt| {}
        row: |wr, k| wv = unsafe { vld1q_f32(wr.add(k)) };
        token: |xk, a| *a = vfmaq_f32(*a, wv, unsafe { vld1q_f32(xk) });
        reduce: |j, a| vaddvq_f32(*a)
    }
}

row_kernel! {
    #[target_feature(enable = "neon")]
    fn gemm_i8_neon(w: &[i8], rows, k_pad, x, tokens, out: &mut [i32]) {
        setup: {}
        step: 16, zero: vdupq_n_s32(0),
        group: |t0, nt| {}
        row: |wr, k| wv = unsafe { vld1q_s8(wr.add(k)) };
        token: |xk, a| {
            let xv = unsafe { vld1q_s8(xk) };
            let lo = vmull_s8(vget_low_s8(wv), vget_low_s8(xv));
            let hi = vmull_high_s8(wv, xv);
            *a = vpadalq_s16(*a, lo);
            *a = vpadalq_s16(*a, hi);
        };
        reduce: |j, a| vaddvq_s32(*a)
    }
}

row_kernel! {
    #[target_feature(enable = "neon,dotprod")]
    fn gemm_i8_sdot(w: &[i8], rows, k_pad, x, tokens, out: &mut [i32]) {
        setup: {}
        step: 16, zero: vdupq_n_s32(0),
        group: |t0, nt| {}
        row: |wr, k| wv = unsafe { vld1q_s8(wr.add(k)) };
        token: |xk, a| {
            let xv = unsafe { vld1q_s8(xk) };
            // SAFETY: register-only instruction; dotprod was checked at the entry point.
            unsafe {
                asm!(
                    "sdot {a:v}.4s, {w:v}.16b, {x:v}.16b",
                    a = inout(vreg) *a,
                    w = in(vreg) wv,
                    x = in(vreg) xv,
                    options(pure, nomem, nostack, preserves_flags)
                )
            };
        };
        reduce: |j, a| vaddvq_s32(*a)
    }
}
