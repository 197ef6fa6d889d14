//! Diagonal Gaussian with a state-independent log-std: the policy head.
//!
//! Sampling happens outside (see `rl::policy`); these pure functions give
//! log-densities and their gradients, which is all PPO needs.

const HALF_LN_TAU: f32 = 0.918_938_5; // 0.5·ln(2π)

/// `logp[b] = log N(x[b] | mean[b], exp(log_std)²)` for `mean, x: [batch, d]`.
pub fn gaussian_log_prob(mean: &[f32], log_std: &[f32], x: &[f32], logp: &mut [f32]) {
    let d = log_std.len();
    assert!(mean.len() == x.len() && mean.len() == logp.len() * d);
    let norm: f32 = log_std.iter().sum::<f32>() + d as f32 * HALF_LN_TAU;
    // 1/σ once, not once per row (an `exp` per row and dimension was a
    // visible share of a PPO epoch).
    let inv_std: Vec<f32> = log_std.iter().map(|l| (-l).exp()).collect();
    for ((m, x), lp) in mean.chunks_exact(d).zip(x.chunks_exact(d)).zip(logp) {
        let mut q = 0.0;
        for j in 0..d {
            let z = (x[j] - m[j]) * inv_std[j];
            q += z * z;
        }
        *lp = -0.5 * q - norm;
    }
}

/// Back-propagates `dlogp: [batch]` into `dmean: [batch, d]` (added) and
/// `dlog_std: [d]` (added).
pub fn gaussian_log_prob_backward(
    mean: &[f32],
    log_std: &[f32],
    x: &[f32],
    dlogp: &[f32],
    dmean: &mut [f32],
    dlog_std: &mut [f32],
) {
    let d = log_std.len();
    assert!(mean.len() == x.len() && dmean.len() == mean.len() && dlogp.len() * d == mean.len());
    let inv_vars: Vec<f32> = log_std.iter().map(|l| (-2.0 * l).exp()).collect();
    for (((m, x), &g), dm) in mean
        .chunks_exact(d)
        .zip(x.chunks_exact(d))
        .zip(dlogp)
        .zip(dmean.chunks_exact_mut(d))
    {
        for j in 0..d {
            let inv_var = inv_vars[j];
            let diff = x[j] - m[j];
            dm[j] += g * diff * inv_var;
            dlog_std[j] += g * (diff * diff * inv_var - 1.0);
        }
    }
}

/// Entropy of the Gaussian (independent of the mean); ∂/∂log_std_j = 1.
pub fn gaussian_entropy(log_std: &[f32]) -> f32 {
    log_std.iter().sum::<f32>() + log_std.len() as f32 * (0.5 + HALF_LN_TAU)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::loss::tests::check;

    #[test]
    fn log_prob_matches_closed_form() {
        let mut lp = [0.0];
        gaussian_log_prob(&[0.0], &[0.0], &[0.0], &mut lp);
        assert!((lp[0] + HALF_LN_TAU).abs() < 1e-6);
        gaussian_log_prob(&[1.0, 0.0], &[2f32.ln(), 0.0], &[3.0, 1.0], &mut lp);
        // dims: z=1 with sigma 2, z=1 with sigma 1
        let want = -0.5 * 1.0 - 2f32.ln() - HALF_LN_TAU - 0.5 - HALF_LN_TAU;
        assert!((lp[0] - want).abs() < 1e-5);
        assert!((gaussian_entropy(&[0.0]) - 1.418_938_5).abs() < 1e-6);
    }

    #[test]
    fn log_prob_gradients() {
        let x = [0.3, -0.2, 1.0, 0.5];
        let w = [0.7, -1.1];
        // f(mean, log_std) packed as [mean(4), log_std(2)]
        let f = |p: &[f32], g: &mut [f32]| -> f32 {
            let (mean, ls) = p.split_at(4);
            let mut lp = [0.0; 2];
            gaussian_log_prob(mean, ls, &x, &mut lp);
            let (gm, gl) = g.split_at_mut(4);
            gaussian_log_prob_backward(mean, ls, &x, &w, gm, gl);
            lp[0] * w[0] + lp[1] * w[1]
        };
        check(&[0.1, 0.0, 0.8, 0.2, -0.3, 0.4], &f);
    }
}
