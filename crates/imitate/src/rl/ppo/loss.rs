//! The clipped surrogate objective of PPO (Schulman et al., 2017), as a pure
//! function of log-probabilities.

/// What one evaluation of the surrogate reports.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SurrogateStats {
    /// `-mean(min(ρA, clip(ρ)A))` (before any coefficient).
    pub loss: f32,
    /// Fraction of rows where the clipped branch was active.
    pub clip_frac: f32,
    /// `mean((ρ - 1) - log ρ)`, an unbiased, non-negative KL(old‖new) estimate.
    pub approx_kl: f32,
}

/// Clipped surrogate loss; adds `scale · ∂loss/∂logp_new` to `dlogp`.
pub fn clipped_surrogate(
    logp_new: &[f32],
    logp_old: &[f32],
    adv: &[f32],
    clip: f32,
    scale: f32,
    dlogp: &mut [f32],
) -> SurrogateStats {
    let n = logp_new.len();
    assert!(logp_old.len() == n && adv.len() == n && dlogp.len() == n);
    let inv_n = 1.0 / n.max(1) as f32;
    let (mut loss, mut clipped, mut kl) = (0.0f64, 0usize, 0.0f64);
    for i in 0..n {
        let log_ratio = logp_new[i] - logp_old[i];
        let ratio = log_ratio.exp();
        let unclipped = ratio * adv[i];
        let clipped_obj = ratio.clamp(1.0 - clip, 1.0 + clip) * adv[i];
        if unclipped <= clipped_obj {
            loss -= unclipped as f64;
            // d(-ρA)/d logp = -ρA
            dlogp[i] += scale * -unclipped * inv_n;
        } else {
            loss -= clipped_obj as f64;
        }
        if (ratio - 1.0).abs() > clip {
            clipped += 1;
        }
        kl += ((ratio - 1.0) - log_ratio) as f64;
    }
    SurrogateStats {
        loss: (loss * inv_n as f64) as f32,
        clip_frac: clipped as f32 * inv_n,
        approx_kl: (kl * inv_n as f64) as f32,
    }
}

/// Shifts and scales `adv` to zero mean and unit standard deviation.
pub fn normalize(adv: &mut [f32]) {
    let n = adv.len().max(1) as f64;
    let mean = adv.iter().map(|&x| x as f64).sum::<f64>() / n;
    let var = adv.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / n;
    let inv = 1.0 / (var.sqrt() + 1e-8);
    adv.iter_mut()
        .for_each(|x| *x = ((*x as f64 - mean) * inv) as f32);
}

/// [`normalize`] within each group: the rows with `groups[i] == g` are
/// standardised by their own mean and std.
pub fn normalize_groups(adv: &mut [f32], groups: &[usize]) {
    assert_eq!(
        adv.len(),
        groups.len(),
        "normalize_groups: one group per row"
    );
    let n = groups.iter().max().map_or(0, |g| g + 1);
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (i, &g) in groups.iter().enumerate() {
        members[g].push(i);
    }
    for rows in members.iter().filter(|r| !r.is_empty()) {
        let mut v: Vec<f32> = rows.iter().map(|&i| adv[i]).collect();
        normalize(&mut v);
        for (&i, x) in rows.iter().zip(v) {
            adv[i] = x;
        }
    }
}

/// `1 - Var(returns - values) / Var(returns)`: 1 is a perfect value function.
pub fn explained_variance(values: &[f32], returns: &[f32]) -> f32 {
    let n = returns.len().max(1) as f64;
    let var = |xs: &mut dyn Iterator<Item = f64>| {
        let v: Vec<f64> = xs.collect();
        let m = v.iter().sum::<f64>() / n;
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n
    };
    let vr = var(&mut returns.iter().map(|&x| x as f64));
    let vd = var(&mut returns.iter().zip(values).map(|(&r, &v)| (r - v) as f64));
    if vr == 0.0 {
        f32::NAN
    } else {
        (1.0 - vd / vr) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::loss::tests::check;

    #[test]
    fn each_group_is_standardised_on_its_own() {
        // A common code with large advantages, a rare one with small ones.
        let groups = [0, 0, 1, 0, 0, 1, 0, 0];
        let adv0 = [10.0f32, -20.0, 0.1, 30.0, 5.0, -0.3, -12.0, 7.0];
        let mut a = adv0;
        normalize_groups(&mut a, &groups);
        for g in 0..2 {
            let v: Vec<f64> = (0..8)
                .filter(|&i| groups[i] == g)
                .map(|i| a[i] as f64)
                .collect();
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
            assert!(
                mean.abs() < 1e-6 && (var - 1.0).abs() < 1e-4,
                "group {g}: {mean} {var}"
            );
        }
        // The rare code's rows reach ±1, not the ±0.01 the batch's std gives them.
        assert!(a[2] > 0.99 && a[5] < -0.99);
        // One group is the batch's normalisation, bit for bit.
        let (mut one, mut all) = (adv0, adv0);
        normalize_groups(&mut one, &[3; 8]);
        normalize(&mut all);
        assert_eq!(one, all);
    }

    #[test]
    fn at_ratio_one_loss_is_minus_mean_advantage() {
        let mut g = [0.0; 2];
        let s = clipped_surrogate(&[-1.0, -2.0], &[-1.0, -2.0], &[1.0, 3.0], 0.2, 1.0, &mut g);
        assert!((s.loss + 2.0).abs() < 1e-6);
        assert_eq!(s.clip_frac, 0.0);
        assert!(s.approx_kl.abs() < 1e-7);
        assert_eq!(g, [-0.5, -1.5]);
    }

    #[test]
    fn clipped_rows_have_no_gradient() {
        // ratio e^0.5 > 1.2 with positive advantage: clipped, no gradient.
        let mut g = [0.0];
        let s = clipped_surrogate(&[0.5], &[0.0], &[1.0], 0.2, 1.0, &mut g);
        assert_eq!(g, [0.0]);
        assert_eq!(s.clip_frac, 1.0);
        assert!((s.loss + 1.2).abs() < 1e-6);
        // same ratio with negative advantage: pessimistic branch is unclipped.
        let s = clipped_surrogate(&[0.5], &[0.0], &[-1.0], 0.2, 1.0, &mut g);
        assert!((s.loss - 0.5f32.exp()).abs() < 1e-6);
        assert!(g[0] > 0.0);
    }

    #[test]
    fn surrogate_gradient_matches_finite_differences() {
        let old = [0.0, 0.1, -0.2];
        let adv = [1.0, -0.5, 2.0];
        check(&[0.05, 0.0, -0.1], &|x, g| {
            clipped_surrogate(x, &old, &adv, 0.2, 1.0, g).loss
        });
    }

    #[test]
    fn normalisation_and_explained_variance() {
        let mut a = [1.0, 2.0, 3.0, 4.0];
        normalize(&mut a);
        assert!(a.iter().sum::<f32>().abs() < 1e-6);
        assert!((a.iter().map(|x| x * x).sum::<f32>() / 4.0 - 1.0).abs() < 1e-5);
        assert!((explained_variance(&[1.0, 2.0], &[1.0, 2.0]) - 1.0).abs() < 1e-6);
        assert!(explained_variance(&[0.0, 0.0], &[1.0, 2.0]).abs() < 1e-6);
    }
}
