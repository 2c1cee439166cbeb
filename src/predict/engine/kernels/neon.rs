//! NEON kernels (aarch64 baseline: no dotprod needed, so Cortex-A72 boards run
//! them). int8 widens with `vmull_s8` and accumulates pairs with `vpadalq_s16`.

use std::arch::aarch64::*;

use super::Kernels;

pub const KERNELS: Kernels = Kernels { name: "neon", gemm_f32, gemm_i8 };

pub fn gemm_f32(w: &[f32], rows: usize, k_pad: usize, x: &[f32], tokens: usize, out: &mut [f32]) {
    assert!(super::shapes_ok(w.len(), rows, k_pad, x.len(), tokens, out.len()));
    // SAFETY: NEON is checked at start-up; shapes checked above.
    unsafe { gemm_f32_neon(w, rows, k_pad, x, tokens, out) }
}

pub fn gemm_i8(w: &[i8], rows: usize, k_pad: usize, x: &[i8], tokens: usize, out: &mut [i32]) {
    assert!(super::shapes_ok(w.len(), rows, k_pad, x.len(), tokens, out.len()));
    // SAFETY: as above.
    unsafe { gemm_i8_neon(w, rows, k_pad, x, tokens, out) }
}

#[target_feature(enable = "neon")]
unsafe fn gemm_f32_neon(w: &[f32], rows: usize, k_pad: usize, x: &[f32], tokens: usize, out: &mut [f32]) {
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
unsafe fn gemm_i8_neon(w: &[i8], rows: usize, k_pad: usize, x: &[i8], tokens: usize, out: &mut [i32]) {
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
