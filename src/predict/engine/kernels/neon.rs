//! NEON kernels (aarch64 baseline: no dotprod needed, so Cortex-A72 boards run
//! them). int8 widens with `vmull_s8` and accumulates pairs with `vpadalq_s16`.
//! Where the CPU has dotprod, `sdot` does four i8 products per i32 lane; its
//! intrinsic is unstable on Rust 1.95, so it is emitted with `asm!`.

use std::arch::aarch64::*;

use std::arch::asm;

use super::kernel_set;

kernel_set! {
    pub KERNELS = "neon" if std::arch::is_aarch64_feature_detected!("neon");
    f32: gemm_f32_neon, i8: gemm_i8_neon
}

kernel_set! {
    /// NEON f32 with the `sdot` int8 dot product (Armv8.2 dotprod, e.g. Cortex-A55/A76).
    pub SDOT = "sdot" if std::arch::is_aarch64_feature_detected!("neon") && std::arch::is_aarch64_feature_detected!("dotprod");
    f32: gemm_f32_neon, i8: gemm_i8_sdot
}

#[target_feature(enable = "neon")]
unsafe fn gemm_f32_neon(
    w: &[f32],
    rows: usize,
    k_pad: usize,
    x: &[f32],
    tokens: usize,
    out: &mut [f32],
) {
    let wp = w.as_ptr();
    let xp = x.as_ptr();
    let mut t0 = 0;
    while t0 < tokens {
        let nt = (tokens - t0).min(4);
        for o in 0..rows {
            let wr = unsafe { wp.add(o * k_pad) };
            let mut acc = [vdupq_n_f32(0.0); 4];
            let mut k = 0;
            while k < k_pad {
                let wv = unsafe { vld1q_f32(wr.add(k)) };
                for (j, a) in acc.iter_mut().enumerate().take(nt) {
                    let xv = unsafe { vld1q_f32(xp.add((t0 + j) * k_pad + k)) };
                    *a = vfmaq_f32(*a, wv, xv);
                }
                k += 4;
            }
            for (j, a) in acc.iter().enumerate().take(nt) {
                out[(t0 + j) * rows + o] = vaddvq_f32(*a);
            }
        }
        t0 += nt;
    }
}

#[target_feature(enable = "neon")]
unsafe fn gemm_i8_neon(
    w: &[i8],
    rows: usize,
    k_pad: usize,
    x: &[i8],
    tokens: usize,
    out: &mut [i32],
) {
    let wp = w.as_ptr();
    let xp = x.as_ptr();
    let mut t0 = 0;
    while t0 < tokens {
        let nt = (tokens - t0).min(4);
        for o in 0..rows {
            let wr = unsafe { wp.add(o * k_pad) };
            let mut acc = [vdupq_n_s32(0); 4];
            let mut k = 0;
            while k < k_pad {
                let wv = unsafe { vld1q_s8(wr.add(k)) };
                for (j, a) in acc.iter_mut().enumerate().take(nt) {
                    let xv = unsafe { vld1q_s8(xp.add((t0 + j) * k_pad + k)) };
                    let lo = vmull_s8(vget_low_s8(wv), vget_low_s8(xv));
                    let hi = vmull_high_s8(wv, xv);
                    *a = vpadalq_s16(*a, lo);
                    *a = vpadalq_s16(*a, hi);
                }
                k += 16;
            }
            for (j, a) in acc.iter().enumerate().take(nt) {
                out[(t0 + j) * rows + o] = vaddvq_s32(*a);
            }
        }
        t0 += nt;
    }
}

#[target_feature(enable = "neon,dotprod")]
unsafe fn gemm_i8_sdot(
    w: &[i8],
    rows: usize,
    k_pad: usize,
    x: &[i8],
    tokens: usize,
    out: &mut [i32],
) {
    let wp = w.as_ptr();
    let xp = x.as_ptr();
    let mut t0 = 0;
    while t0 < tokens {
        let nt = (tokens - t0).min(4);
        for o in 0..rows {
            let wr = unsafe { wp.add(o * k_pad) };
            let mut acc = [vdupq_n_s32(0); 4];
            let mut k = 0;
            while k < k_pad {
                let wv = unsafe { vld1q_s8(wr.add(k)) };
                for (j, a) in acc.iter_mut().enumerate().take(nt) {
                    let xv = unsafe { vld1q_s8(xp.add((t0 + j) * k_pad + k)) };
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
                }
                k += 16;
            }
            for (j, a) in acc.iter().enumerate().take(nt) {
                out[(t0 + j) * rows + o] = vaddvq_s32(*a);
            }
        }
        t0 += nt;
    }
}
