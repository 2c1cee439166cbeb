//! Portable reference kernels: the definition every SIMD kernel is tested against.

pub fn gemm_f32(w: &[f32], rows: usize, k_pad: usize, x: &[f32], tokens: usize, out: &mut [f32]) {
    debug_assert!(super::shapes_ok(w.len(), rows, k_pad, x.len(), tokens, out.len()));
    for t in 0..tokens {
        let xt = &x[t * k_pad..(t + 1) * k_pad];
        for o in 0..rows {
            let wr = &w[o * k_pad..(o + 1) * k_pad];
            let mut acc = 0.0f32;
            for k in 0..k_pad {
                acc += wr[k] * xt[k];
            }
            out[t * rows + o] = acc;
        }
    }
}

pub fn gemm_i8(w: &[i8], rows: usize, k_pad: usize, x: &[i8], tokens: usize, out: &mut [i32]) {
    debug_assert!(super::shapes_ok(w.len(), rows, k_pad, x.len(), tokens, out.len()));
    for t in 0..tokens {
        let xt = &x[t * k_pad..(t + 1) * k_pad];
        for o in 0..rows {
            let wr = &w[o * k_pad..(o + 1) * k_pad];
            let mut acc = 0i32;
            for k in 0..k_pad {
                acc += wr[k] as i32 * xt[k] as i32;
            }
            out[t * rows + o] = acc;
        }
    }
}
