//! AVX2 + FMA kernels (x86-64). Up to four tokens share each load of a weight
//! row; int8 uses the sign trick so `maddubs` can take signed inputs (with
//! values in [-127, 127] its i16 pair sums cannot saturate). With AVX-VNNI,
//! `vpdpbusd` takes the weight as `w + 128` (u8) and `128 · Σx` is taken off,
//! exact in i32 (as in the AVX-512 VNNI kernel).

use std::arch::x86_64::*;

use super::{kernel_set, row_kernel};

kernel_set! {
    pub KERNELS = "avx2" if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma");
    f32: gemm_f32_avx2, i8: gemm_i8_avx2
}

kernel_set! {
    /// AVX2 f32 with the AVX-VNNI int8 dot product (Intel parts since Alder Lake).
    pub AVXVNNI = "avxvnni" if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") && std::is_x86_feature_detected!("avxvnni");
    f32: gemm_f32_avx2, i8: gemm_i8_avxvnni
}

#[target_feature(enable = "avx2,fma")]
unsafe fn hsum_ps(v: __m256) -> f32 {
    let lo = _mm256_castps256_ps128(v);
    let hi = _mm256_extractf128_ps(v, 1);
    let s = _mm_add_ps(lo, hi);
    let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
    let s = _mm_add_ss(s, _mm_shuffle_ps(s, s, 0b01));
    _mm_cvtss_f32(s)
}

#[target_feature(enable = "avx2")]
unsafe fn hsum_epi32(v: __m256i) -> i32 {
    let lo = _mm256_castsi256_si128(v);
    let hi = _mm256_extracti128_si256(v, 1);
    let s = _mm_add_epi32(lo, hi);
    let s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0b01_00_11_10));
    let s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0b10_11_00_01));
    _mm_cvtsi128_si32(s)
}

row_kernel! {
    #[target_feature(enable = "avx2,fma")]
    fn gemm_f32_avx2(w: &[f32], rows, k_pad, x, tokens, out: &mut [f32]) {
        setup: {}
        step: 8, zero: _mm256_setzero_ps(),
        group: |t0, nt| {}
        row: |wr, k| wv = unsafe { _mm256_loadu_ps(wr.add(k)) };
        token: |xk, a| *a = _mm256_fmadd_ps(wv, unsafe { _mm256_loadu_ps(xk) }, *a);
        reduce: |j, a| unsafe { hsum_ps(*a) }
    }
}

row_kernel! {
    #[target_feature(enable = "avx2")]
    fn gemm_i8_avx2(w: &[i8], rows, k_pad, x, tokens, out: &mut [i32]) {
        setup: { let ones = _mm256_set1_epi16(1); }
        step: 32, zero: _mm256_setzero_si256(),
        group: |t0, nt| {}
        // |w| as unsigned, and x carrying w's sign: |w|·(sign(w)·x) = w·x.
        row: |wr, k| (wv, aw) = {
            let wv = unsafe { _mm256_loadu_si256(wr.add(k) as *const __m256i) };
            (wv, _mm256_sign_epi8(wv, wv))
        };
        token: |xk, a| {
            let xv = unsafe { _mm256_loadu_si256(xk as *const __m256i) };
            let p16 = _mm256_maddubs_epi16(aw, _mm256_sign_epi8(xv, wv));
            *a = _mm256_add_epi32(*a, _mm256_madd_epi16(p16, ones));
        };
        reduce: |j, a| unsafe { hsum_epi32(*a) }
    }
}

row_kernel! {
    #[target_feature(enable = "avx2,avxvnni")]
    fn gemm_i8_avxvnni(w: &[i8], rows, k_pad, x, tokens, out: &mut [i32]) {
        setup: {
            let flip = _mm256_set1_epi8(-128);
            let ones = _mm256_set1_epi8(1);
        }
        step: 32, zero: _mm256_setzero_si256(),
        // 128 · Σx per token of the group: what the w + 128 adds.
        group: |t0, nt| {
            let corr = {
                let mut corr = [0i32; 4];
                for (j, c) in corr.iter_mut().enumerate().take(nt) {
                    let mut s = _mm256_setzero_si256();
                    let mut k = 0;
                    while k < k_pad {
                        let xk = unsafe { x.as_ptr().add((t0 + j) * k_pad + k) };
                        s = _mm256_dpbusd_avx_epi32(s, ones, unsafe { _mm256_loadu_si256(xk as *const __m256i) });
                        k += 32;
                    }
                    *c = 128 * unsafe { hsum_epi32(s) };
                }
                corr
            };
        }
        row: |wr, k| uw = _mm256_xor_si256(unsafe { _mm256_loadu_si256(wr.add(k) as *const __m256i) }, flip);
        token: |xk, a| *a = _mm256_dpbusd_avx_epi32(*a, uw, unsafe { _mm256_loadu_si256(xk as *const __m256i) });
        reduce: |j, a| unsafe { hsum_epi32(*a) } - corr[j]
    }
}
