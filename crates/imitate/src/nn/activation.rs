//! Element-wise activations and their derivatives.
//!
//! `tanh` is the dominant element-wise cost of a tanh MLP at large batch, so it
//! uses a clamped rational approximation (odd degree-13 numerator, even degree-6
//! denominator, the classic minimax fit also used by Eigen and XLA). It has no
//! branches and no `exp`, so the loop vectorises; its error is below 1e-6.

use serde::{Deserialize, Serialize};

/// A layer's non-linearity.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// Hyperbolic tangent (fast rational form).
    #[default]
    Tanh,
    /// max(0, x).
    Relu,
    /// No non-linearity.
    Identity,
}

// The fit's coefficients (numerator A, denominator B) and the clamp beyond
// which it returns ±1 to f32 precision.
const A1: f32 = 4.893_524_6e-3;
const A3: f32 = 6.372_619_3e-4;
const A5: f32 = 1.485_722_4e-5;
const A7: f32 = 5.122_297e-8;
const A9: f32 = -8.604_672e-11;
const A11: f32 = 2.000_188e-13;
const A13: f32 = -2.760_768_5e-16;
const B0: f32 = 4.893_525e-3;
const B2: f32 = 2.268_434_6e-3;
const B4: f32 = 1.185_347_1e-4;
const B6: f32 = 1.198_258_4e-6;
const CLAMP: f32 = 7.905_311;

macro_rules! tanh_body {
    ($x:expr, $fma:expr) => {{
        let fma = $fma;
        let x: f32 = $x.clamp(-CLAMP, CLAMP);
        let x2 = x * x;
        let p = fma(x2, A13, A11);
        let p = fma(x2, p, A9);
        let p = fma(x2, p, A7);
        let p = fma(x2, p, A5);
        let p = fma(x2, p, A3);
        let p = fma(x2, p, A1);
        let p = x * p;
        let q = fma(x2, B6, B4);
        let q = fma(x2, q, B2);
        let q = fma(x2, q, B0);
        p / q
    }};
}

/// Scalar fast tanh; see the module docs for its accuracy.
#[inline(always)]
pub fn fast_tanh(x: f32) -> f32 {
    // Plain multiply-add: `f32::mul_add` without a target FMA unit is a slow
    // library call.
    tanh_body!(x, |a: f32, b: f32, c: f32| a * b + c)
}

/// Fast tanh over a slice, using the CPU's FMA and AVX2 units when present.
pub fn tanh_slice(xs: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
        // SAFETY: the features were just detected.
        unsafe { tanh_slice_fma(xs) };
        return;
    }
    xs.iter_mut().for_each(|x| *x = fast_tanh(*x));
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn tanh_slice_fma(xs: &mut [f32]) {
    let mut chunks = xs.chunks_exact_mut(8);
    for c in &mut chunks {
        let p = c.as_mut_ptr();
        simd::store(p, simd::tanh8(simd::load(p)));
    }
    chunks
        .into_remainder()
        .iter_mut()
        .for_each(|x| *x = tanh_body!(*x, |a: f32, b: f32, c: f32| a.mul_add(b, c)));
}

/// `out[i] = g[i] · (1 - y[i]²)` for `i < n`, 8 lanes at a time where the CPU
/// has AVX2 (the same operations lane for lane, so the same bits).
///
/// # Safety
/// `y`, `g` and `out` hold `n` elements; `out` may be `g`.
unsafe fn tanh_grad_raw(y: *const f32, g: *const f32, out: *mut f32, n: usize) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        return tanh_grad_avx2(y, g, out, n);
    }
    for i in 0..n {
        let y = *y.add(i);
        *out.add(i) = *g.add(i) * (1.0 - y * y);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn tanh_grad_avx2(y: *const f32, g: *const f32, out: *mut f32, n: usize) {
    let mut i = 0;
    while i + 8 <= n {
        simd::store(
            out.add(i),
            simd::tanh_grad8(simd::load(y.add(i)), simd::load(g.add(i))),
        );
        i += 8;
    }
    for i in i..n {
        let y = *y.add(i);
        *out.add(i) = *g.add(i) * (1.0 - y * y);
    }
}

/// Eight lanes at a time, for the slice loop and for the matrix kernels,
/// which apply an activation to a register tile before storing it. Lane for
/// lane the same operations as the scalar forms, so fused and unfused paths
/// agree bit for bit.
#[cfg(target_arch = "x86_64")]
pub(crate) mod simd {
    use std::arch::x86_64::*;

    #[inline(always)]
    pub unsafe fn load(p: *const f32) -> __m256 {
        _mm256_loadu_ps(p)
    }
    #[inline(always)]
    pub unsafe fn store(p: *mut f32, v: __m256) {
        _mm256_storeu_ps(p, v)
    }

    /// The fast tanh of the module docs on a register, in its intrinsics:
    /// the scalar form's operations in the same order. NaN stays NaN (the
    /// clamp passes it through: `min`/`max` return their second operand
    /// when one is NaN).
    macro_rules! tanh_lanes {
        ($x:expr, $set1:ident, $min:ident, $max:ident, $mul:ident, $fma:ident, $div:ident) => {{
            use super::{A1, A11, A13, A3, A5, A7, A9, B0, B2, B4, B6, CLAMP};
            let c = $set1;
            let x = $max(c(-CLAMP), $min(c(CLAMP), $x));
            let x2 = $mul(x, x);
            let mut p = $fma(x2, c(A13), c(A11));
            for a in [A9, A7, A5, A3, A1] {
                p = $fma(x2, p, c(a));
            }
            let p = $mul(x, p);
            let mut q = $fma(x2, c(B6), c(B4));
            for b in [B2, B0] {
                q = $fma(x2, q, c(b));
            }
            $div(p, q)
        }};
    }

    /// The fast tanh on 8 lanes.
    #[inline(always)]
    pub unsafe fn tanh8(x: __m256) -> __m256 {
        use std::arch::x86_64::{_mm256_div_ps as div, _mm256_fmadd_ps as fma};
        use std::arch::x86_64::{_mm256_max_ps as max, _mm256_min_ps as min};
        use std::arch::x86_64::{_mm256_mul_ps as mul, _mm256_set1_ps as set1};
        tanh_lanes!(x, set1, min, max, mul, fma, div)
    }

    /// `g · (1 - y²)`: tanh's backward from its output.
    #[inline(always)]
    pub unsafe fn tanh_grad8(y: __m256, g: __m256) -> __m256 {
        let one_minus = _mm256_sub_ps(_mm256_set1_ps(1.0), _mm256_mul_ps(y, y));
        _mm256_mul_ps(g, one_minus)
    }

    /// `max(x, 0)`, NaN to 0 like `f32::max`.
    #[inline(always)]
    pub unsafe fn relu8(x: __m256) -> __m256 {
        _mm256_max_ps(x, _mm256_setzero_ps())
    }

    /// `g` where `y > 0` (or `y` is NaN), else 0: ReLU's backward from its output.
    #[inline(always)]
    pub unsafe fn relu_grad8(y: __m256, g: __m256) -> __m256 {
        _mm256_and_ps(g, _mm256_cmp_ps::<_CMP_NLE_UQ>(y, _mm256_setzero_ps()))
    }

    /// The fast tanh on 16 lanes.
    #[inline(always)]
    pub unsafe fn tanh16(x: __m512) -> __m512 {
        use std::arch::x86_64::{_mm512_div_ps as div, _mm512_fmadd_ps as fma};
        use std::arch::x86_64::{_mm512_max_ps as max, _mm512_min_ps as min};
        use std::arch::x86_64::{_mm512_mul_ps as mul, _mm512_set1_ps as set1};
        tanh_lanes!(x, set1, min, max, mul, fma, div)
    }

    /// `p / q` by a 14-bit reciprocal and one Newton step (within an ulp or
    /// two of the division, at a fifth of its cost): for the bf16 products,
    /// where results already differ from the f32 kernels' bits.
    #[inline(always)]
    unsafe fn div_newton16(p: __m512, q: __m512) -> __m512 {
        let r = _mm512_rcp14_ps(q);
        let e = _mm512_fnmadd_ps(q, r, _mm512_set1_ps(1.0));
        _mm512_mul_ps(p, _mm512_fmadd_ps(r, e, r))
    }

    /// [`tanh16`] with [`div_newton16`] for the division.
    #[inline(always)]
    pub unsafe fn tanh16_newton(x: __m512) -> __m512 {
        use std::arch::x86_64::_mm512_set1_ps as set1;
        use std::arch::x86_64::{_mm512_fmadd_ps as fma, _mm512_max_ps as max};
        use std::arch::x86_64::{_mm512_min_ps as min, _mm512_mul_ps as mul};
        tanh_lanes!(x, set1, min, max, mul, fma, div_newton16)
    }

    /// [`tanh_grad8`] on 16 lanes.
    #[inline(always)]
    pub unsafe fn tanh_grad16(y: __m512, g: __m512) -> __m512 {
        let one_minus = _mm512_sub_ps(_mm512_set1_ps(1.0), _mm512_mul_ps(y, y));
        _mm512_mul_ps(g, one_minus)
    }

    /// [`relu8`] on 16 lanes.
    #[inline(always)]
    pub unsafe fn relu16(x: __m512) -> __m512 {
        _mm512_max_ps(x, _mm512_setzero_ps())
    }

    /// [`relu_grad8`] on 16 lanes.
    #[inline(always)]
    pub unsafe fn relu_grad16(y: __m512, g: __m512) -> __m512 {
        let keep = _mm512_cmp_ps_mask::<_CMP_NLE_UQ>(y, _mm512_setzero_ps());
        _mm512_maskz_mov_ps(keep, g)
    }
}

impl Activation {
    /// Applies the activation in place.
    pub fn forward(self, xs: &mut [f32]) {
        match self {
            Activation::Tanh => tanh_slice(xs),
            Activation::Relu => xs.iter_mut().for_each(|x| *x = x.max(0.0)),
            Activation::Identity => {}
        }
    }

    /// Turns `grad` (w.r.t. the activation's output `y`) into the gradient
    /// w.r.t. its input, in place. Uses the output only, so the forward pass
    /// need not keep pre-activations.
    pub fn backward(self, y: &[f32], grad: &mut [f32]) {
        match self {
            Activation::Tanh => {
                assert_eq!(y.len(), grad.len(), "tanh backward: shapes");
                let g = grad.as_mut_ptr();
                // SAFETY: three views of `y.len()` elements; each output element
                // is written after its own inputs are read.
                unsafe { tanh_grad_raw(y.as_ptr(), g, g, y.len()) }
            }
            Activation::Relu => grad.iter_mut().zip(y).for_each(|(g, &y)| {
                if y <= 0.0 {
                    *g = 0.0
                }
            }),
            Activation::Identity => {}
        }
    }

    /// `out = dy` turned into the gradient w.r.t. the activation's input:
    /// [`Activation::backward`] without first copying `dy` into `out`.
    pub fn backward_from(self, y: &[f32], dy: &[f32], out: &mut [f32]) {
        match self {
            Activation::Tanh => {
                assert!(
                    y.len() == dy.len() && y.len() == out.len(),
                    "tanh backward: shapes"
                );
                // SAFETY: as in `backward`, with `dy` and `out` apart.
                unsafe { tanh_grad_raw(y.as_ptr(), dy.as_ptr(), out.as_mut_ptr(), y.len()) }
            }
            _ => {
                out.copy_from_slice(dy);
                self.backward(y, out);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reciprocal-and-Newton division of the bf16 epilogue stays within
    /// 2e-7 of the exact division's result, and NaN stays NaN.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn newton_tanh_is_the_division_tanh_to_float_precision() {
        if !std::is_x86_feature_detected!("avx512f") {
            eprintln!("no AVX-512 here: nothing to check");
            return;
        }
        #[target_feature(enable = "avx512f")]
        unsafe fn both(x: &[f32; 16]) -> ([f32; 16], [f32; 16]) {
            use std::arch::x86_64::*;
            let v = _mm512_loadu_ps(x.as_ptr());
            let (mut a, mut b) = ([0.0; 16], [0.0; 16]);
            _mm512_storeu_ps(a.as_mut_ptr(), simd::tanh16(v));
            _mm512_storeu_ps(b.as_mut_ptr(), simd::tanh16_newton(v));
            (a, b)
        }
        let mut worst = 0.0f32;
        for i in 0..4000 {
            let x: [f32; 16] = std::array::from_fn(|j| (i * 16 + j) as f32 * 3e-4 - 10.0);
            // SAFETY: AVX-512F is present (checked above).
            let (a, b) = unsafe { both(&x) };
            for (a, b) in a.iter().zip(&b) {
                worst = worst.max((a - b).abs());
            }
        }
        assert!(worst < 2e-7, "largest difference {worst}");
        let mut x = [0.5f32; 16];
        x[3] = f32::NAN;
        // SAFETY: as above.
        let (_, b) = unsafe { both(&x) };
        assert!(b[3].is_nan() && b[2].is_finite());
    }

    #[test]
    fn fast_tanh_is_accurate_everywhere() {
        let mut worst = 0.0f64;
        for i in -200_000..=200_000 {
            let x = i as f32 * 1e-4;
            let err = (fast_tanh(x) as f64 - (x as f64).tanh()).abs();
            worst = worst.max(err);
        }
        assert!(worst < 1e-6, "max error {worst}");
        let mut xs: Vec<f32> = (-1000..1000).map(|i| i as f32 * 0.01).collect();
        let want: Vec<f32> = xs.iter().map(|&x| fast_tanh(x)).collect();
        tanh_slice(&mut xs);
        assert!(xs.iter().zip(&want).all(|(a, b)| (a - b).abs() < 1e-6));
        // The vector path (what the matrix kernels' epilogue uses) against the true tanh.
        let mut xs: Vec<f32> = (-200_000..=200_000).map(|i| i as f32 * 1e-4).collect();
        let exact: Vec<f64> = xs.iter().map(|&x| (x as f64).tanh()).collect();
        tanh_slice(&mut xs);
        let worst = xs
            .iter()
            .zip(&exact)
            .map(|(a, b)| (*a as f64 - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-6, "vector path max error {worst}");
        let mut nan = [f32::NAN; 9];
        tanh_slice(&mut nan);
        assert!(nan.iter().all(|v| v.is_nan()), "NaN must stay visible");
        assert_eq!(fast_tanh(1e6), fast_tanh(8.0));
        assert!(fast_tanh(-1e6) >= -1.0);
    }
}
