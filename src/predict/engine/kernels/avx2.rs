//! AVX2 + FMA kernels (x86-64). Up to four tokens share each load of a weight
//! row; int8 uses the sign trick so `maddubs` can take signed inputs (with
//! values in [-127, 127] its i16 pair sums cannot saturate). With AVX-VNNI,
//! `vpdpbusd` takes the weight as `w + 128` (u8) and `128 · Σx` is taken off,
//! exact in i32 (as in the AVX-512 VNNI kernel).

use std::arch::x86_64::*;

use super::kernel_set;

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

#[target_feature(enable = "avx2,fma")]
unsafe fn gemm_f32_avx2(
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
            let mut acc = [_mm256_setzero_ps(); 4];
            let mut k = 0;
            while k < k_pad {
                let wv = unsafe { _mm256_loadu_ps(wr.add(k)) };
                for (j, a) in acc.iter_mut().enumerate().take(nt) {
                    let xv = unsafe { _mm256_loadu_ps(xp.add((t0 + j) * k_pad + k)) };
                    *a = _mm256_fmadd_ps(wv, xv, *a);
                }
                k += 8;
            }
            for (j, a) in acc.iter().enumerate().take(nt) {
                out[(t0 + j) * rows + o] = unsafe { hsum_ps(*a) };
            }
        }
        t0 += nt;
    }
}

#[target_feature(enable = "avx2")]
unsafe fn gemm_i8_avx2(
    w: &[i8],
    rows: usize,
    k_pad: usize,
    x: &[i8],
    tokens: usize,
    out: &mut [i32],
) {
    let wp = w.as_ptr();
    let xp = x.as_ptr();
    let ones = _mm256_set1_epi16(1);
    let mut t0 = 0;
    while t0 < tokens {
        let nt = (tokens - t0).min(4);
        for o in 0..rows {
            let wr = unsafe { wp.add(o * k_pad) };
            let mut acc = [_mm256_setzero_si256(); 4];
            let mut k = 0;
            while k < k_pad {
                let wv = unsafe { _mm256_loadu_si256(wr.add(k) as *const __m256i) };
                // |w| as unsigned, and x carrying w's sign: |w|·(sign(w)·x) = w·x.
                let aw = _mm256_sign_epi8(wv, wv);
                for (j, a) in acc.iter_mut().enumerate().take(nt) {
                    let xv = unsafe {
                        _mm256_loadu_si256(xp.add((t0 + j) * k_pad + k) as *const __m256i)
                    };
                    let sx = _mm256_sign_epi8(xv, wv);
                    let p16 = _mm256_maddubs_epi16(aw, sx);
                    *a = _mm256_add_epi32(*a, _mm256_madd_epi16(p16, ones));
                }
                k += 32;
            }
            for (j, a) in acc.iter().enumerate().take(nt) {
                out[(t0 + j) * rows + o] = unsafe { hsum_epi32(*a) };
            }
        }
        t0 += nt;
    }
}

#[target_feature(enable = "avx2,avxvnni")]
unsafe fn gemm_i8_avxvnni(
    w: &[i8],
    rows: usize,
    k_pad: usize,
    x: &[i8],
    tokens: usize,
    out: &mut [i32],
) {
    let wp = w.as_ptr();
    let xp = x.as_ptr();
    let flip = _mm256_set1_epi8(-128);
    let ones = _mm256_set1_epi8(1);
    let mut t0 = 0;
    while t0 < tokens {
        let nt = (tokens - t0).min(4);
        let mut corr = [0i32; 4];
        for (j, c) in corr.iter_mut().enumerate().take(nt) {
            let mut s = _mm256_setzero_si256();
            let mut k = 0;
            while k < k_pad {
                let xv =
                    unsafe { _mm256_loadu_si256(xp.add((t0 + j) * k_pad + k) as *const __m256i) };
                s = _mm256_dpbusd_avx_epi32(s, ones, xv);
                k += 32;
            }
            *c = 128 * unsafe { hsum_epi32(s) };
        }
        for o in 0..rows {
            let wr = unsafe { wp.add(o * k_pad) };
            let mut acc = [_mm256_setzero_si256(); 4];
            let mut k = 0;
            while k < k_pad {
                let wv = unsafe { _mm256_loadu_si256(wr.add(k) as *const __m256i) };
                let uw = _mm256_xor_si256(wv, flip);
                for (j, a) in acc.iter_mut().enumerate().take(nt) {
                    let xv = unsafe {
                        _mm256_loadu_si256(xp.add((t0 + j) * k_pad + k) as *const __m256i)
                    };
                    *a = _mm256_dpbusd_avx_epi32(*a, uw, xv);
                }
                k += 32;
            }
            for (j, a) in acc.iter().enumerate().take(nt) {
                out[(t0 + j) * rows + o] = unsafe { hsum_epi32(*a) } - corr[j];
            }
        }
        t0 += nt;
    }
}
