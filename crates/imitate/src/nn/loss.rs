//! Losses as pure functions over row-major slices.
//!
//! Each returns the *mean* loss over its rows and **adds** `scale · ∂mean/∂input`
//! to `grad`, so a weighted sum of losses is built by calling several of them
//! on one gradient buffer with their coefficients as `scale`.

/// `log(1 + exp(x))` without overflow.
#[inline]
pub fn softplus(x: f32) -> f32 {
    softplus_from(x, (-x.abs()).exp())
}

/// The logistic function.
#[inline]
pub fn sigmoid(x: f32) -> f32 {
    sigmoid_from(x, (-x.abs()).exp())
}

/// `(softplus(x), sigmoid(x))` from one `exp(-|x|)`: BCE needs both per row.
#[inline]
pub fn softplus_and_sigmoid(x: f32) -> (f32, f32) {
    let e = (-x.abs()).exp();
    (softplus_from(x, e), sigmoid_from(x, e))
}

/// softplus given `e = exp(-|x|)`.
#[inline]
fn softplus_from(x: f32, e: f32) -> f32 {
    x.max(0.0) + e.ln_1p()
}

/// sigmoid given `e = exp(-|x|)` (`exp(-x)` for `x ≥ 0`, `exp(x)` below).
#[inline]
fn sigmoid_from(x: f32, e: f32) -> f32 {
    if x >= 0.0 {
        1.0 / (1.0 + e)
    } else {
        e / (1.0 + e)
    }
}

/// Binary cross-entropy on logits `z: [n]` against targets `t: [n]` in [0, 1].
pub fn bce_with_logits(z: &[f32], t: &[f32], scale: f32, grad: &mut [f32]) -> f32 {
    weighted_bce_with_logits(z, t, None, scale, grad)
}

/// [`bce_with_logits`] with a weight per row, `w: [n]` (`None`: all 1): the
/// mean of `w_i · BCE_i`, its gradient times `scale` added to `grad`.
pub fn weighted_bce_with_logits(
    z: &[f32],
    t: &[f32],
    w: Option<&[f32]>,
    scale: f32,
    grad: &mut [f32],
) -> f32 {
    assert!(z.len() == t.len() && grad.len() == z.len());
    if let Some(w) = w {
        assert_eq!(w.len(), z.len(), "bce: one weight per row");
    }
    let n = z.len().max(1) as f32;
    let mut total = 0.0f64;
    for (i, ((&z, &t), g)) in z.iter().zip(t).zip(grad.iter_mut()).enumerate() {
        let wi = w.map_or(1.0, |w| w[i]);
        let (softplus, sigmoid) = softplus_and_sigmoid(z);
        total += (wi * (softplus - z * t)) as f64;
        *g += scale * wi * (sigmoid - t) / n;
    }
    (total / n as f64) as f32
}

/// Row-wise softmax of `logits: [rows, k]` into `out`.
pub fn softmax(logits: &[f32], k: usize, out: &mut [f32]) {
    assert_eq!(logits.len(), out.len());
    for (row, o) in logits.chunks_exact(k).zip(out.chunks_exact_mut(k)) {
        let m = row.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
        let mut s = 0.0;
        for (x, y) in row.iter().zip(o.iter_mut()) {
            *y = (x - m).exp();
            s += *y;
        }
        o.iter_mut().for_each(|y| *y /= s);
    }
}

/// Row-wise log-softmax of `logits: [rows, k]` into `out`.
pub fn log_softmax(logits: &[f32], k: usize, out: &mut [f32]) {
    assert_eq!(logits.len(), out.len());
    for (row, o) in logits.chunks_exact(k).zip(out.chunks_exact_mut(k)) {
        let m = row.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
        let lse = m + row.iter().map(|x| (x - m).exp()).sum::<f32>().ln();
        o.iter_mut().zip(row).for_each(|(y, x)| *y = x - lse);
    }
}

/// Softmax cross-entropy of `logits: [rows, k]` against class indices `labels: [rows]`.
pub fn softmax_cross_entropy(
    logits: &[f32],
    labels: &[usize],
    k: usize,
    scale: f32,
    grad: &mut [f32],
) -> f32 {
    let rows = labels.len();
    assert!(logits.len() == rows * k && grad.len() == logits.len());
    let n = rows.max(1) as f32;
    let mut p = vec![0.0; k];
    let mut total = 0.0f64;
    for ((row, g), &y) in logits
        .chunks_exact(k)
        .zip(grad.chunks_exact_mut(k))
        .zip(labels)
    {
        assert!(y < k, "label {y} out of range for {k} classes");
        softmax(row, k, &mut p);
        total -= (p[y].max(1e-30) as f64).ln();
        for j in 0..k {
            let onehot = if j == y { 1.0 } else { 0.0 };
            g[j] += scale * (p[j] - onehot) / n;
        }
    }
    (total / n as f64) as f32
}

/// Mean entropy (nats) of the row-wise softmax of `logits: [rows, k]`.
pub fn softmax_entropy(logits: &[f32], k: usize, scale: f32, grad: &mut [f32]) -> f32 {
    assert!(logits.len().is_multiple_of(k) && grad.len() == logits.len());
    let rows = logits.len() / k;
    let n = rows.max(1) as f32;
    let (mut lp, mut p) = (vec![0.0; k], vec![0.0f32; k]);
    let mut total = 0.0f64;
    for (row, g) in logits.chunks_exact(k).zip(grad.chunks_exact_mut(k)) {
        log_softmax(row, k, &mut lp);
        p.iter_mut().zip(&lp).for_each(|(p, l)| *p = l.exp());
        let h: f32 = -p.iter().zip(&lp).map(|(p, l)| p * l).sum::<f32>();
        total += h as f64;
        // dH/dz_j = -p_j (log p_j + H)
        for j in 0..k {
            g[j] += scale * (-p[j] * (lp[j] + h)) / n;
        }
    }
    (total / n as f64) as f32
}

/// Mean absolute error.
pub fn l1(pred: &[f32], target: &[f32], scale: f32, grad: &mut [f32]) -> f32 {
    assert!(pred.len() == target.len() && grad.len() == pred.len());
    let n = pred.len().max(1) as f32;
    let mut total = 0.0f64;
    for ((&p, &t), g) in pred.iter().zip(target).zip(grad.iter_mut()) {
        let d = p - t;
        total += d.abs() as f64;
        *g += scale * d.signum() * if d == 0.0 { 0.0 } else { 1.0 } / n;
    }
    (total / n as f64) as f32
}

/// Mean squared error.
pub fn mse(pred: &[f32], target: &[f32], scale: f32, grad: &mut [f32]) -> f32 {
    weighted_mse(pred, target, None, scale, grad)
}

/// [`mse`] with a weight per row, `w: [n]` (`None`: all 1): the mean of
/// `w_i · (p_i − t_i)²`, its gradient times `scale` added to `grad`.
pub fn weighted_mse(
    pred: &[f32],
    target: &[f32],
    w: Option<&[f32]>,
    scale: f32,
    grad: &mut [f32],
) -> f32 {
    assert!(pred.len() == target.len() && grad.len() == pred.len());
    if let Some(w) = w {
        assert_eq!(w.len(), pred.len(), "mse: one weight per row");
    }
    let n = pred.len().max(1) as f32;
    let mut total = 0.0f64;
    for (i, ((&p, &t), g)) in pred.iter().zip(target).zip(grad.iter_mut()).enumerate() {
        let wi = w.map_or(1.0, |w| w[i]);
        let d = p - t;
        total += (wi * d * d) as f64;
        *g += scale * wi * 2.0 * d / n;
    }
    (total / n as f64) as f32
}

/// Mean squared error of `tanh(pre)` against `target`, with `scale` times its
/// gradient with respect to `pre` added to `grad`. Why: an expert whose
/// actions sit at the box's edge (a fifth of a Humanoid SAC expert's, after
/// the demonstration noise is clipped) gives pre-squash targets of
/// `atanh(±0.999) ≈ ±3.8` beside `±1.5` for the same state, and regressing
/// them in that space spends the fit on the saturated dimensions; in the
/// action space an error at the edge costs what it costs the action.
pub fn squashed_mse(pre: &[f32], target: &[f32], scale: f32, grad: &mut [f32]) -> f32 {
    assert!(pre.len() == target.len() && grad.len() == pre.len());
    let n = pre.len().max(1) as f32;
    let mut total = 0.0f64;
    for ((&p, &t), g) in pre.iter().zip(target).zip(grad.iter_mut()) {
        let y = p.tanh();
        let d = y - t;
        total += (d * d) as f64;
        *g += scale * 2.0 * d * (1.0 - y * y) / n;
    }
    (total / n as f64) as f32
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Central-difference check of `f(x, grad) -> loss` at `x`; `f` must add the
    /// gradient of exactly the value it returns.
    pub(crate) fn check(x: &[f32], f: &dyn Fn(&[f32], &mut [f32]) -> f32) {
        let mut g = vec![0.0; x.len()];
        f(x, &mut g);
        let h = 1e-3;
        let mut xp = x.to_vec();
        let mut scratch = vec![0.0; x.len()];
        for i in 0..x.len() {
            xp[i] = x[i] + h;
            let up = f(&xp, &mut scratch) as f64;
            xp[i] = x[i] - h;
            let down = f(&xp, &mut scratch) as f64;
            xp[i] = x[i];
            let fd = (up - down) / (2.0 * h as f64);
            assert!(
                (fd - g[i] as f64).abs() < 2e-3 * (1.0 + fd.abs()),
                "index {i}: finite difference {fd}, analytic {}",
                g[i]
            );
        }
    }

    /// The shared `exp(-|x|)` gives the bits of the textbook forms (each
    /// with its own exp, as these functions were written before).
    #[test]
    fn the_shared_exp_gives_the_bits_of_softplus_and_sigmoid() {
        let softplus_ref = |x: f32| x.max(0.0) + (-x.abs()).exp().ln_1p();
        let sigmoid_ref = |x: f32| {
            if x >= 0.0 {
                1.0 / (1.0 + (-x).exp())
            } else {
                let e = x.exp();
                e / (1.0 + e)
            }
        };
        let check = |v: f32| {
            let (sp, sg) = softplus_and_sigmoid(v);
            for (got, name) in [(sp, "pair softplus"), (softplus(v), "softplus")] {
                assert_eq!(got.to_bits(), softplus_ref(v).to_bits(), "{name}({v})");
            }
            for (got, name) in [(sg, "pair sigmoid"), (sigmoid(v), "sigmoid")] {
                assert_eq!(got.to_bits(), sigmoid_ref(v).to_bits(), "{name}({v})");
            }
        };
        let mut x = -40.0f32;
        while x < 40.0 {
            [x, -x, x * 1e-20].into_iter().for_each(check);
            x += 0.0137;
        }
        [0.0f32, -0.0, f32::MIN_POSITIVE, -f32::MAX, f32::MAX]
            .into_iter()
            .for_each(check);
    }

    #[test]
    fn bce_matches_hand_computed_and_gradient() {
        let mut g = vec![0.0; 2];
        // t=1, z=0 -> ln 2; t=0, z=2 -> softplus(2) = 2.126928
        let l = bce_with_logits(&[0.0, 2.0], &[1.0, 0.0], 1.0, &mut g);
        assert!((l - (std::f32::consts::LN_2 + 2.126_928) / 2.0).abs() < 1e-5);
        let t = [1.0, 0.0, 0.3, 1.0];
        check(&[0.3, -1.2, 2.0, -30.0], &|x, g| {
            0.7 * bce_with_logits(x, &t, 0.7, g)
        });
        // Weights: a row of weight 2 counts as two rows, one of weight 0 not at all.
        let w = [2.0, 0.0, 0.5, 1.0];
        check(&[0.3, -1.2, 2.0, -30.0], &|x, g| {
            0.7 * weighted_bce_with_logits(x, &t, Some(&w), 0.7, g)
        });
        let mut g = vec![0.0; 2];
        let l2 = weighted_bce_with_logits(&[0.0, 2.0], &[1.0, 0.0], Some(&[2.0, 0.0]), 1.0, &mut g);
        assert!((l2 - std::f32::consts::LN_2).abs() < 1e-6);
        assert_eq!(g[1], 0.0);
    }

    #[test]
    fn cross_entropy_and_entropy_gradients() {
        let labels = [2usize, 0];
        let x = [0.1, -0.5, 1.3, 2.0, 0.0, -1.0];
        // uniform logits: CE = ln k
        let mut g = vec![0.0; 3];
        let l = softmax_cross_entropy(&[0.0; 3], &[1], 3, 1.0, &mut g);
        assert!((l - 3f32.ln()).abs() < 1e-6);
        check(&x, &|x, g| {
            1.3 * softmax_cross_entropy(x, &labels, 3, 1.3, g)
        });
        let mut g = vec![0.0; 3];
        let h = softmax_entropy(&[5.0, 5.0, 5.0], 3, 1.0, &mut g);
        assert!((h - 3f32.ln()).abs() < 1e-6);
        check(&x, &|x, g| 0.5 * softmax_entropy(x, 3, 0.5, g));
    }

    #[test]
    fn regression_losses() {
        let t = [0.5, -1.0, 2.0];
        check(&[0.1, 0.2, 0.3], &|x, g| 2.0 * mse(x, &t, 2.0, g));
        check(&[0.1, 0.2, 0.3], &|x, g| 2.0 * l1(x, &t, 2.0, g));
        // Weights: a row of weight 2 counts as two rows, one of weight 0 not at all.
        let w = [2.0, 0.0, 0.5];
        check(&[0.1, 0.2, 0.3], &|x, g| {
            1.5 * weighted_mse(x, &t, Some(&w), 1.5, g)
        });
        let mut g = vec![0.0; 3];
        let l = weighted_mse(&[1.5, 7.0, 2.0], &t, Some(&w), 1.0, &mut g);
        assert!((l - 2.0 / 3.0).abs() < 1e-6 && g[1] == 0.0, "{l} {g:?}");
        let mut g = vec![0.0; 3];
        assert!((l1(&[0.0; 3], &t, 1.0, &mut g) - 3.5 / 3.0).abs() < 1e-6);
    }

    #[test]
    fn squashed_mse_is_the_action_space_error_and_its_gradient() {
        let t = [0.5, -1.0, 1.0];
        check(&[0.1, -2.0, 1.5], &|x, g| 2.0 * squashed_mse(x, &t, 2.0, g));
        // Far past the edge a saturated target costs almost nothing more.
        let mut g = vec![0.0; 1];
        let e = squashed_mse(&[6.0], &[1.0], 1.0, &mut g);
        assert!(e < 1e-8 && g[0].abs() < 1e-8, "{e} {g:?}");
        let e = squashed_mse(&[0.0], &[0.5], 1.0, &mut g);
        assert!((e - 0.25).abs() < 1e-7);
    }
}
