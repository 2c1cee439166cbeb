//! Every SIMD kernel against the scalar reference: odd sizes, extreme values
//! (moved from tests/kernels.rs: the kernels are the engine's internals).

use crate::predict::engine::kernels::{self, K_ALIGN, SCALAR, pad_k};
use proptest::prelude::*;

fn padded_i8(vals: &[i8], rows: usize, k: usize) -> Vec<i8> {
    let kp = pad_k(k);
    let mut v = vec![0i8; rows * kp];
    for r in 0..rows {
        v[r * kp..r * kp + k].copy_from_slice(&vals[r * k..(r + 1) * k]);
    }
    v
}

fn padded_f32(vals: &[f32], rows: usize, k: usize) -> Vec<f32> {
    let kp = pad_k(k);
    let mut v = vec![0f32; rows * kp];
    for r in 0..rows {
        v[r * kp..r * kp + k].copy_from_slice(&vals[r * k..(r + 1) * k]);
    }
    v
}

fn i8_case() -> impl Strategy<Value = (usize, usize, usize, Vec<i8>, Vec<i8>)> {
    (1usize..70, 1usize..300, 1usize..10).prop_flat_map(|(rows, k, t)| {
        let val =
            prop_oneof![3 => -127i8..=127, 1 => Just(127i8), 1 => Just(-127i8), 1 => Just(0i8)];
        (
            Just(rows),
            Just(k),
            Just(t),
            prop::collection::vec(val.clone(), rows * k),
            prop::collection::vec(val, t * k),
        )
    })
}

fn f32_case() -> impl Strategy<Value = (usize, usize, usize, Vec<f32>, Vec<f32>)> {
    (1usize..70, 1usize..300, 1usize..10).prop_flat_map(|(rows, k, t)| {
        let val = prop_oneof![4 => -1.0f32..1.0, 1 => -1e3f32..1e3, 1 => Just(0.0f32), 1 => -1e-6f32..1e-6];
        (Just(rows), Just(k), Just(t), prop::collection::vec(val.clone(), rows * k), prop::collection::vec(val, t * k))
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn int8_kernels_equal_the_reference_exactly((rows, k, t, w, x) in i8_case()) {
        let kp = pad_k(k);
        let (w, x) = (padded_i8(&w, rows, k), padded_i8(&x, t, k));
        let mut want = vec![0i32; rows * t];
        (SCALAR.gemm_i8)(&w, rows, kp, &x, t, &mut want);
        for ks in kernels::available() {
            let mut got = vec![i32::MIN; rows * t];
            (ks.gemm_i8)(&w, rows, kp, &x, t, &mut got);
            prop_assert_eq!(&got, &want, "kernel {}", ks.name);
        }
    }

    #[test]
    fn f32_kernels_match_the_reference((rows, k, t, w, x) in f32_case()) {
        let kp = pad_k(k);
        let (w, x) = (padded_f32(&w, rows, k), padded_f32(&x, t, k));
        let mut want = vec![0f32; rows * t];
        (SCALAR.gemm_f32)(&w, rows, kp, &x, t, &mut want);
        for ks in kernels::available() {
            let mut got = vec![f32::NAN; rows * t];
            (ks.gemm_f32)(&w, rows, kp, &x, t, &mut got);
            for tt in 0..t {
                for o in 0..rows {
                    // Only the summation order differs: bound by the sum of |terms|.
                    let mag: f32 = (0..kp).map(|i| (w[o * kp + i] * x[tt * kp + i]).abs()).sum();
                    let (g, r) = (got[tt * rows + o], want[tt * rows + o]);
                    prop_assert!((g - r).abs() <= 1e-5 * mag + 1e-30, "kernel {} row {o} token {tt}: {g} vs {r}", ks.name);
                }
            }
        }
    }
}

#[test]
fn int8_extremes_over_a_long_row_do_not_saturate() {
    let k = 4096;
    let w = vec![-127i8; 3 * k];
    let x = vec![-127i8; 2 * k];
    for ks in kernels::available() {
        let mut out = vec![0i32; 6];
        (ks.gemm_i8)(&w, 3, k, &x, 2, &mut out);
        assert!(
            out.iter().all(|&v| v == 127 * 127 * k as i32),
            "kernel {}: {out:?}",
            ks.name
        );
    }
}

#[test]
fn detection_picks_the_best_kernel_the_cpu_has() {
    let best = kernels::detect();
    let names: Vec<&str> = kernels::available().iter().map(|k| k.name).collect();
    println!("kernel sets on this CPU: {names:?}");
    assert_eq!(names[0], "scalar");
    assert_eq!(names.last(), Some(&best.name));
    #[cfg(target_arch = "x86_64")]
    {
        use std::is_x86_feature_detected as has;
        let want = if has!("avx512f") && has!("avx512bw") && has!("avx512vnni") {
            "avx512vnni"
        } else if has!("avx512f") && has!("avx512bw") {
            "avx512"
        } else if has!("avx2") && has!("fma") && has!("avxvnni") {
            "avxvnni"
        } else if has!("avx2") && has!("fma") {
            "avx2"
        } else {
            "scalar"
        };
        assert_eq!(best.name, want, "available: {names:?}");
        // AVX2 stays available (and tested) on an AVX-512 machine.
        if has!("avx2") && has!("fma") {
            assert!(names.contains(&"avx2"), "{names:?}");
        }
    }
    #[cfg(target_arch = "aarch64")]
    {
        let dot = std::arch::is_aarch64_feature_detected!("dotprod");
        assert_eq!(best.name, if dot { "sdot" } else { "neon" });
        assert!(names.contains(&"neon"), "{names:?}");
    }
    assert_eq!(kernels::by_name(best.name).map(|k| k.name), Some(best.name));
    assert!(kernels::by_name("no such kernels").is_none());
    assert_eq!(pad_k(1), K_ALIGN);
    assert_eq!(pad_k(K_ALIGN), K_ALIGN);
}
