//! AVX-512 kernels (x86-64): 64-byte registers, four weight rows per pass so
//! each activation load serves four rows, a masked load for a 32-byte tail of
//! `k_pad`, and a software prefetch `PREFETCH` bytes ahead in the weights.
//!
//! int8 with VNNI: `vpdpbusd` multiplies u8 by i8, so the weight goes in as
//! `w + 128` (an xor of the sign bit) and `128 · Σx` per token is taken off
//! the sum; exact in i32. Without VNNI: |w| by x carrying w's sign through
//! `maddubs`, as in the AVX2 kernel (no i16 saturation in [-127, 127]).
//!
//! Every (row, token) has its own accumulator summed over k in order and
//! reduced the same way, so a row's result does not depend on which rows
//! share its pass: splitting the rows between cores changes no bit.

// Register blocks are indexed [row][token] on purpose: fixed-size arrays the
// compiler keeps in registers.
#![allow(clippy::needless_range_loop)]

use std::arch::x86_64::*;

use super::kernel_set;

kernel_set! {
    /// AVX-512F f32, AVX-512BW int8.
    pub KERNELS = "avx512" if std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("avx512bw");
    f32: gemm_f32_512, i8: gemm_i8_bw
}

kernel_set! {
    /// AVX-512F f32, AVX-512 VNNI int8.
    pub VNNI = "avx512vnni" if std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("avx512bw") && std::is_x86_feature_detected!("avx512vnni");
    f32: gemm_f32_512, i8: gemm_i8_vnni
}

/// Bytes ahead of the current weight load to prefetch (tuned on the bench's
/// Xeon: a few KB in flight per core keeps DRAM streaming at batch 1).
pub(crate) const PREFETCH: usize = 2048;
const NR: usize = 4;

/// Where a block is: the matrix's rows and padded width, its first token and row.
#[derive(Clone, Copy)]
struct At {
    rows: usize,
    k_pad: usize,
    t0: usize,
    o: usize,
}

/// Mask of the bytes of a 64-byte chunk at `k` inside `k_pad` (a multiple of 32).
#[inline(always)]
fn tail_mask(k: usize, k_pad: usize) -> u64 {
    if k + 64 <= k_pad {
        u64::MAX
    } else {
        u32::MAX as u64
    }
}

/// Calls `$f::<NR, NT>` for the token count (1..=4) at hand.
macro_rules! by_tokens {
    ($f:ident, $nr:expr, $nt:expr, $($a:expr),*) => {
        match $nt {
            1 => $f::<$nr, 1>($($a),*),
            2 => $f::<$nr, 2>($($a),*),
            3 => $f::<$nr, 3>($($a),*),
            _ => $f::<$nr, 4>($($a),*),
        }
    };
}

/// A kernel that walks rows in blocks of `NR` (then single rows) and tokens
/// in groups of 4, handing each block to `$blk`.
macro_rules! walk {
    ($(#[$m:meta])* fn $name:ident($t:ident => $o:ident) by $blk:ident) => {
        $(#[$m])*
        unsafe fn $name(w: &[$t], rows: usize, k_pad: usize, x: &[$t], tokens: usize, out: &mut [$o]) {
            let mut t0 = 0;
            while t0 < tokens {
                let nt = (tokens - t0).min(4);
                let mut o = 0;
                while o + NR <= rows {
                    unsafe { by_tokens!($blk, NR, nt, w, x, At { rows, k_pad, t0, o }, out) };
                    o += NR;
                }
                while o < rows {
                    unsafe { by_tokens!($blk, 1, nt, w, x, At { rows, k_pad, t0, o }, out) };
                    o += 1;
                }
                t0 += nt;
            }
        }
    };
}

walk! {
    #[target_feature(enable = "avx512f")]
    fn gemm_f32_512(f32 => f32) by block_f32
}

walk! {
    #[target_feature(enable = "avx512f,avx512bw")]
    fn gemm_i8_bw(i8 => i32) by block_bw
}

#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn block_f32<const R: usize, const T: usize>(w: &[f32], x: &[f32], at: At, out: &mut [f32]) {
    let At { rows, k_pad, t0, o } = at;
    let (wp, xp) = (w.as_ptr(), x.as_ptr());
    let mut acc = [[_mm512_setzero_ps(); T]; R];
    let mut k = 0;
    while k < k_pad {
        // k_pad is a multiple of 32 elements: 16-lane steps need no mask.
        let mut wv = [_mm512_setzero_ps(); R];
        for (r, v) in wv.iter_mut().enumerate() {
            let p = unsafe { wp.add((o + r) * k_pad + k) };
            _mm_prefetch::<_MM_HINT_T0>(p.wrapping_byte_add(PREFETCH) as *const i8);
            *v = unsafe { _mm512_loadu_ps(p) };
        }
        for j in 0..T {
            let xv = unsafe { _mm512_loadu_ps(xp.add((t0 + j) * k_pad + k)) };
            for r in 0..R {
                acc[r][j] = _mm512_fmadd_ps(wv[r], xv, acc[r][j]);
            }
        }
        k += 16;
    }
    for r in 0..R {
        for j in 0..T {
            out[(t0 + j) * rows + o + r] = _mm512_reduce_add_ps(acc[r][j]);
        }
    }
}

#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
unsafe fn gemm_i8_vnni(
    w: &[i8],
    rows: usize,
    k_pad: usize,
    x: &[i8],
    tokens: usize,
    out: &mut [i32],
) {
    let xp = x.as_ptr();
    let ones = _mm512_set1_epi8(1);
    let mut t0 = 0;
    while t0 < tokens {
        let nt = (tokens - t0).min(4);
        // 128 · Σx per token, once per call: what the w + 128 adds.
        let mut corr = [0i32; 4];
        for (j, c) in corr.iter_mut().enumerate().take(nt) {
            let mut s = _mm512_setzero_si512();
            let mut k = 0;
            while k < k_pad {
                let xv = unsafe {
                    _mm512_maskz_loadu_epi8(tail_mask(k, k_pad), xp.add((t0 + j) * k_pad + k))
                };
                s = _mm512_dpbusd_epi32(s, ones, xv);
                k += 64;
            }
            *c = 128 * _mm512_reduce_add_epi32(s);
        }
        let mut o = 0;
        while o + NR <= rows {
            unsafe {
                by_tokens!(
                    block_vnni,
                    NR,
                    nt,
                    w,
                    x,
                    At { rows, k_pad, t0, o },
                    &corr,
                    out
                )
            };
            o += NR;
        }
        while o < rows {
            unsafe {
                by_tokens!(
                    block_vnni,
                    1,
                    nt,
                    w,
                    x,
                    At { rows, k_pad, t0, o },
                    &corr,
                    out
                )
            };
            o += 1;
        }
        t0 += nt;
    }
}

#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
#[inline]
unsafe fn block_vnni<const R: usize, const T: usize>(
    w: &[i8],
    x: &[i8],
    at: At,
    corr: &[i32; 4],
    out: &mut [i32],
) {
    let At { rows, k_pad, t0, o } = at;
    let (wp, xp) = (w.as_ptr(), x.as_ptr());
    let flip = _mm512_set1_epi8(-128);
    let mut acc = [[_mm512_setzero_si512(); T]; R];
    let mut k = 0;
    while k < k_pad {
        let m = tail_mask(k, k_pad);
        let mut wv = [_mm512_setzero_si512(); R];
        for (r, v) in wv.iter_mut().enumerate() {
            let p = unsafe { wp.add((o + r) * k_pad + k) };
            _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(PREFETCH));
            // Masked-off bytes read as 0 (then 128 after the flip, times x = 0).
            *v = _mm512_xor_si512(unsafe { _mm512_maskz_loadu_epi8(m, p) }, flip);
        }
        for j in 0..T {
            let xv = unsafe { _mm512_maskz_loadu_epi8(m, xp.add((t0 + j) * k_pad + k)) };
            for r in 0..R {
                acc[r][j] = _mm512_dpbusd_epi32(acc[r][j], wv[r], xv);
            }
        }
        k += 64;
    }
    for j in 0..T {
        let at = (t0 + j) * rows + o;
        if R == 4 {
            // Four rows' sums at once, stored together (they are adjacent in `out`).
            let sums = reduce4([acc[0][j], acc[1][j], acc[2][j], acc[3][j]]);
            let v = _mm_sub_epi32(sums, _mm_set1_epi32(corr[j]));
            let dst = &mut out[at..at + 4];
            unsafe { _mm_storeu_si128(dst.as_mut_ptr() as *mut __m128i, v) };
        } else {
            for r in 0..R {
                out[at + r] = _mm512_reduce_add_epi32(acc[r][j]) - corr[j];
            }
        }
    }
}

/// The lane sums of four vectors, `[Σa0, Σa1, Σa2, Σa3]`, in 15 instructions
/// instead of four separate reductions (which cost as much as the loop over a
/// 512-wide row).
#[target_feature(enable = "avx512f")]
#[inline]
fn reduce4(a: [__m512i; 4]) -> __m128i {
    // Per 128-bit lane: [a0 halves, a1 halves, ...], then [Σa0, Σa1, Σa2, Σa3].
    let t0 = _mm512_add_epi32(
        _mm512_unpacklo_epi32(a[0], a[1]),
        _mm512_unpackhi_epi32(a[0], a[1]),
    );
    let t1 = _mm512_add_epi32(
        _mm512_unpacklo_epi32(a[2], a[3]),
        _mm512_unpackhi_epi32(a[2], a[3]),
    );
    let u = _mm512_add_epi32(_mm512_unpacklo_epi64(t0, t1), _mm512_unpackhi_epi64(t0, t1));
    let s = _mm256_add_epi32(_mm512_castsi512_si256(u), _mm512_extracti64x4_epi64::<1>(u));
    _mm_add_epi32(_mm256_castsi256_si128(s), _mm256_extracti128_si256::<1>(s))
}

#[target_feature(enable = "avx512f,avx512bw")]
#[inline]
unsafe fn block_bw<const R: usize, const T: usize>(w: &[i8], x: &[i8], at: At, out: &mut [i32]) {
    let At { rows, k_pad, t0, o } = at;
    let (wp, xp) = (w.as_ptr(), x.as_ptr());
    let ones = _mm512_set1_epi16(1);
    let zero = _mm512_setzero_si512();
    let mut acc = [[_mm512_setzero_si512(); T]; R];
    let mut k = 0;
    while k < k_pad {
        let m = tail_mask(k, k_pad);
        let mut aw = [zero; R];
        let mut neg = [0u64; R];
        for r in 0..R {
            let p = unsafe { wp.add((o + r) * k_pad + k) };
            _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(PREFETCH));
            let wv = unsafe { _mm512_maskz_loadu_epi8(m, p) };
            aw[r] = _mm512_abs_epi8(wv);
            neg[r] = _mm512_movepi8_mask(wv);
        }
        for j in 0..T {
            let xv = unsafe { _mm512_maskz_loadu_epi8(m, xp.add((t0 + j) * k_pad + k)) };
            for r in 0..R {
                // x with w's sign, so |w| · that = w · x.
                let sx = _mm512_mask_sub_epi8(xv, neg[r], zero, xv);
                let p16 = _mm512_maddubs_epi16(aw[r], sx);
                acc[r][j] = _mm512_add_epi32(acc[r][j], _mm512_madd_epi16(p16, ones));
            }
        }
        k += 64;
    }
    for r in 0..R {
        for j in 0..T {
            out[(t0 + j) * rows + o + r] = _mm512_reduce_add_epi32(acc[r][j]);
        }
    }
}
