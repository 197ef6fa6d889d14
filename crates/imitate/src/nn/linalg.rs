//! Row-major f32 matrix products on top of the `gemm` crate.
//!
//! Three layouts cover an MLP's forward and backward pass without ever
//! materialising a transpose: `A·B`, `Aᵀ·B` and `A·Bᵀ`. With `acc` the product
//! is added to `dst`, which is how parameter gradients accumulate.

use gemm::Parallelism;

#[inline]
#[allow(clippy::too_many_arguments)]
fn raw(
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [f32],
    acc: bool,
    lhs: &[f32],
    lhs_cs: isize,
    lhs_rs: isize,
    rhs: &[f32],
    rhs_cs: isize,
    rhs_rs: isize,
) {
    debug_assert!(dst.len() >= m * n);
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !acc {
            dst[..m * n].fill(0.0);
        }
        return;
    }
    // SAFETY: the callers below check that every slice covers the strided
    // region gemm reads or writes (m·k, k·n and m·n elements).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            acc,
            lhs.as_ptr(),
            lhs_cs,
            lhs_rs,
            rhs.as_ptr(),
            rhs_cs,
            rhs_rs,
            1.0,
            1.0,
            false,
            false,
            false,
            Parallelism::None,
        )
    }
}

/// `dst[m,n] (+)= a[m,k] · b[k,n]`.
pub fn matmul(dst: &mut [f32], a: &[f32], b: &[f32], m: usize, k: usize, n: usize, acc: bool) {
    assert!(a.len() >= m * k && b.len() >= k * n && dst.len() >= m * n);
    raw(m, n, k, dst, acc, a, 1, k as isize, b, 1, n as isize);
}

/// `dst[m,n] (+)= aᵀ · b` with `a` stored as `[k,m]` and `b` as `[k,n]`.
pub fn matmul_tn(dst: &mut [f32], a: &[f32], b: &[f32], k: usize, m: usize, n: usize, acc: bool) {
    assert!(a.len() >= k * m && b.len() >= k * n && dst.len() >= m * n);
    raw(m, n, k, dst, acc, a, m as isize, 1, b, 1, n as isize);
}

/// `dst[m,n] (+)= a · bᵀ` with `a` stored as `[m,k]` and `b` as `[n,k]`.
pub fn matmul_nt(dst: &mut [f32], a: &[f32], b: &[f32], m: usize, k: usize, n: usize, acc: bool) {
    assert!(a.len() >= m * k && b.len() >= n * k && dst.len() >= m * n);
    raw(m, n, k, dst, acc, a, 1, k as isize, b, k as isize, 1);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(a: &[f32], b: &[f32], m: usize, k: usize, n: usize) -> Vec<f32> {
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                c[i * n + j] = (0..k).map(|p| a[i * k + p] * b[p * n + j]).sum();
            }
        }
        c
    }
    fn transpose(a: &[f32], r: usize, c: usize) -> Vec<f32> {
        let mut t = vec![0.0; r * c];
        for i in 0..r {
            for j in 0..c {
                t[j * r + i] = a[i * c + j];
            }
        }
        t
    }

    #[test]
    fn three_layouts_match_naive_product() {
        let (m, k, n) = (7, 5, 3);
        let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.11).cos()).collect();
        let want = naive(&a, &b, m, k, n);
        let mut c = vec![0.0; m * n];
        matmul(&mut c, &a, &b, m, k, n, false);
        let close = |x: &[f32]| x.iter().zip(&want).all(|(p, q)| (p - q).abs() < 1e-5);
        assert!(close(&c));
        matmul_tn(&mut c, &transpose(&a, m, k), &b, k, m, n, false);
        assert!(close(&c));
        matmul_nt(&mut c, &a, &transpose(&b, k, n), m, k, n, false);
        assert!(close(&c));
        // Accumulation adds on top.
        matmul(&mut c, &a, &b, m, k, n, true);
        assert!(c.iter().zip(&want).all(|(p, q)| (p - 2.0 * q).abs() < 1e-5));
    }
}
