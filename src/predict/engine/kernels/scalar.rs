//! Portable reference kernels: the definition every SIMD kernel is tested against.

pub(crate) fn gemm_f32(
    w: &[f32],
    rows: usize,
    k_pad: usize,
    x: &[f32],
    tokens: usize,
    out: &mut [f32],
) {
    gemm(w, rows, k_pad, x, tokens, out, |w, x| w * x);
}

pub(crate) fn gemm_i8(
    w: &[i8],
    rows: usize,
    k_pad: usize,
    x: &[i8],
    tokens: usize,
    out: &mut [i32],
) {
    gemm(w, rows, k_pad, x, tokens, out, |w, x| w as i32 * x as i32);
}

/// `out[t][o] = Σ_k mul(w[o][k], x[t][k])`, summed in k order from zero.
fn gemm<T: Copy, A: Copy + Default + std::ops::AddAssign>(
    w: &[T],
    rows: usize,
    k_pad: usize,
    x: &[T],
    tokens: usize,
    out: &mut [A],
    mul: impl Fn(T, T) -> A,
) {
    debug_assert!(super::shapes_ok(
        w.len(),
        rows,
        k_pad,
        x.len(),
        tokens,
        out.len()
    ));
    for t in 0..tokens {
        let xt = &x[t * k_pad..(t + 1) * k_pad];
        for o in 0..rows {
            let wr = &w[o * k_pad..(o + 1) * k_pad];
            let mut acc = A::default();
            for k in 0..k_pad {
                acc += mul(wr[k], xt[k]);
            }
            out[t * rows + o] = acc;
        }
    }
}
