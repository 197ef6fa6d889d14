//! Pure pieces of the adversarial objectives: the logit-to-reward transform,
//! the RIM loss with a label prior, the InfoNCE loss of Elastic-InfoGAIL and
//! the selector's exact adversarial term of Triple-GAIL. All are unit-tested
//! against hand computation or finite differences. (The Gumbel-softmax sample
//! and its gradient live with the latent space, in `rl::latent`.)

use serde::{Deserialize, Serialize};

use crate::nn::loss::{softmax, softplus};

/// How a discriminator logit `d` becomes a policy reward.
///
/// Sign convention: `D = σ(d)` is the discriminator's probability that
/// `(s, a)` came from the **expert**; it is trained with target 1 on expert
/// data and 0 on policy data, so every form below grows as the policy looks
/// more like the expert.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum RewardForm {
    /// `-log(max(1 - D, 1e-4))`: always positive (the authors' choice).
    #[default]
    NegLogOneMinusD,
    /// `log(max(D, 1e-4))`: always negative.
    LogD,
    /// `d = log D - log(1 - D)`: unbounded both ways (AIRL-style).
    Logit,
    /// `max(0, 1 − ¼(d − 1)²)`, in [0, 1] and 1 at the expert target `d = 1`
    /// (AMP's), for a discriminator trained with [`GanLoss::LeastSquares`]:
    /// unlike the logarithmic forms it does not grow without bound where `D`
    /// overshoots the expert side, so no single state pays for a whole gait.
    LeastSquares,
}

/// The discriminator's loss on its policy and expert rows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum GanLoss {
    /// Cross-entropy of `σ(d)` against 0 (policy) and 1 (expert): the paper's.
    #[default]
    Bce,
    /// Squared error of `d` against −1 (policy) and +1 (expert) (least-squares
    /// GAN, as AMP). Why: the cross-entropy's gradient vanishes once `D`
    /// separates the two sides, where a walker's reward then goes flat; the
    /// squared error keeps pulling every row towards its target.
    LeastSquares,
}

/// `log(1e-4)`: the floor of both logarithmic forms.
const LOG_FLOOR: f32 = -9.210_340_4;

impl RewardForm {
    /// The reward of one logit.
    pub fn reward(self, d: f32) -> f32 {
        match self {
            // -log(1 - σ(d)) = softplus(d)
            RewardForm::NegLogOneMinusD => softplus(d).min(-LOG_FLOOR),
            // log σ(d) = -softplus(-d)
            RewardForm::LogD => (-softplus(-d)).max(LOG_FLOOR),
            RewardForm::Logit => d,
            RewardForm::LeastSquares => (1.0 - 0.25 * (d - 1.0) * (d - 1.0)).max(0.0),
        }
    }
}

/// What a terminal state (a fall) is worth to the policy. The learned reward
/// has no sign: with InfoGAIL's `log Q^c` and Q^ε's error terms it is often
/// negative on policy rows, and then ending the episode at once is the
/// return-maximising policy — the "falls after 6 steps" of a walker whose
/// codes still classify well. DAC (Kostrikov et al., 2019) treats the end
/// as an absorbing state with a reward of its own.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Absorbing {
    /// The paper's (and PPO's) convention: nothing after a terminal step.
    #[default]
    Zero,
    /// An absorbing state whose reward, forever after, is the iteration's
    /// low quantile ([`ABSORBING_QUANTILE`]) of the policy rows' rewards: a
    /// fall is as bad as the least expert-like steps seen. Where that
    /// quantile is positive (a discriminator that no longer saturates), a
    /// fall is worth more than the zero of an ended episode, and a code
    /// whose steps earn less than the quantile learns to fall.
    Floor,
    /// [`Absorbing::Floor`] capped at zero: `r_abs = min(quantile, 0)`, so a
    /// fall is never worth more than under either convention above.
    FloorAtMostZero,
}

/// The quantile of the rollout's rewards an [`Absorbing::Floor`] state
/// earns (a low quantile, not the minimum: one row with `log Q^c` near its
/// floor would set the value of every fall).
pub const ABSORBING_QUANTILE: f64 = 0.01;

/// Adds the discounted value of the absorbing state, `γ·r_abs / (1 − γ)`,
/// to the reward of every terminal row (`rewards[r]` with `terminated[r]`),
/// `r_abs` the [`ABSORBING_QUANTILE`] of `rewards` before the change;
/// returns `r_abs` (0 for [`Absorbing::Zero`], which changes nothing).
pub fn add_absorbing_value(
    mode: Absorbing,
    rewards: &mut [f32],
    terminated: &[bool],
    gamma: f32,
) -> f32 {
    assert_eq!(rewards.len(), terminated.len(), "absorbing: rows");
    if mode == Absorbing::Zero || rewards.is_empty() {
        return 0.0;
    }
    let mut sorted = rewards.to_vec();
    sorted.sort_by(f32::total_cmp);
    let i = ((sorted.len() - 1) as f64 * ABSORBING_QUANTILE).round() as usize;
    let r_abs = match mode {
        Absorbing::FloorAtMostZero => sorted[i].min(0.0),
        _ => sorted[i],
    };
    let bonus = gamma * r_abs / (1.0 - gamma);
    for (r, _) in rewards.iter_mut().zip(terminated).filter(|(_, &t)| t) {
        *r += bonus;
    }
    r_abs
}

/// Weights of the RIM loss (eq. 8 of the paper, in the authors' split form).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RimWeights {
    /// Weight of the mean conditional entropy `E_i H(Q(·|s_i, a_i))` (cluster assumption).
    pub cond_entropy: f32,
    /// Weight of `Σ_k p̄_k log p̄_k` (negative marginal entropy: avoids degenerate clusters).
    pub marginal: f32,
    /// Weight of `-Σ_k p̄_k log p(c)_k` (cross-entropy to the approximate label prior).
    pub prior: f32,
}

impl RimWeights {
    /// No RIM term.
    pub const OFF: RimWeights = RimWeights {
        cond_entropy: 0.0,
        marginal: 0.0,
        prior: 0.0,
    };
    /// Whether any term has weight.
    pub fn is_on(&self) -> bool {
        self.cond_entropy != 0.0 || self.marginal != 0.0 || self.prior != 0.0
    }
    /// The weights scaled by `s`.
    pub fn scaled(&self, s: f32) -> RimWeights {
        RimWeights {
            cond_entropy: self.cond_entropy * s,
            marginal: self.marginal * s,
            prior: self.prior * s,
        }
    }
}

impl Default for RimWeights {
    fn default() -> Self {
        RimWeights {
            cond_entropy: 3.0,
            marginal: 0.05,
            prior: 0.5,
        }
    }
}

/// The three RIM terms, unweighted.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RimTerms {
    /// Mean conditional entropy.
    pub cond_entropy: f32,
    /// `Σ p̄ log p̄`.
    pub marginal: f32,
    /// `-Σ p̄ log p(c)`.
    pub prior: f32,
}

/// RIM loss on skill logits `z: [n, k]` of unlabeled expert data against the
/// (detached) prior `log_prior: [k]`; `p` is `softmax(z)` (the loop has it
/// already for its diagnostics). The marginal `p̄ = mean_i p_i`. Adds
/// `scale · ∂(weighted sum)/∂z` to `grad` and returns the raw terms.
pub fn rim_loss(
    z: &[f32],
    p: &[f32],
    k: usize,
    log_prior: &[f32],
    w: RimWeights,
    scale: f32,
    grad: &mut [f32],
) -> RimTerms {
    assert!(z.len().is_multiple_of(k) && grad.len() == z.len() && log_prior.len() == k);
    assert_eq!(p.len(), z.len(), "rim_loss: one probability per logit");
    let n = z.len() / k;
    let inv_n = 1.0 / n.max(1) as f32;
    let cond = crate::nn::loss::softmax_entropy(z, k, scale * w.cond_entropy, grad);
    let mut pbar = vec![0.0f32; k];
    for row in p.chunks_exact(k) {
        pbar.iter_mut().zip(row).for_each(|(a, b)| *a += b * inv_n);
    }
    let marginal: f32 = pbar.iter().map(|&q| q * q.max(1e-12).ln()).sum();
    let prior: f32 = -pbar
        .iter()
        .zip(log_prior)
        .map(|(q, lp)| q * lp)
        .sum::<f32>();
    // g_j = ∂L/∂p̄_j
    let g: Vec<f32> = (0..k)
        .map(|j| w.marginal * (pbar[j].max(1e-12).ln() + 1.0) - w.prior * log_prior[j])
        .collect();
    // ∂p̄_j/∂z_im = p_im (δ_jm - p_ij) / n  =>  ∂L/∂z_im = p_im (g_m - Σ_j p_ij g_j) / n
    for (row, gr) in p.chunks_exact(k).zip(grad.chunks_exact_mut(k)) {
        let dot: f32 = row.iter().zip(&g).map(|(a, b)| a * b).sum();
        for m in 0..k {
            gr[m] += scale * row[m] * (g[m] - dot) * inv_n;
        }
    }
    RimTerms {
        cond_entropy: cond,
        marginal,
        prior,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_floor_absorbing_state_makes_a_fall_worth_the_low_quantile_forever() {
        // 101 rewards -1.00, -0.99, …, 0.00 (shuffled order does not matter);
        // the 1% quantile is the second lowest, -0.99.
        let mut r: Vec<f32> = (0..=100).rev().map(|i| -(i as f32) / 100.0).collect();
        r.swap(0, 50);
        let mut term = vec![false; r.len()];
        term[3] = true;
        let before = r.clone();
        let abs = add_absorbing_value(Absorbing::Floor, &mut r, &term, 0.99);
        assert_eq!(abs, -0.99);
        let want = before[3] + 0.99 * -0.99 / (1.0 - 0.99);
        assert!((r[3] - want).abs() < 1e-3, "{} vs {want}", r[3]);
        for i in (0..r.len()).filter(|&i| i != 3) {
            assert_eq!(r[i], before[i], "row {i} is not terminal");
        }
        // Zero: the paper's convention, nothing changes.
        let mut z = before.clone();
        assert_eq!(
            add_absorbing_value(Absorbing::Zero, &mut z, &term, 0.99),
            0.0
        );
        assert_eq!(z, before);
        // Capped at zero: the same where the quantile is negative …
        let mut c = before.clone();
        let abs = add_absorbing_value(Absorbing::FloorAtMostZero, &mut c, &term, 0.99);
        assert_eq!(abs, -0.99);
        assert!((c[3] - want).abs() < 1e-3);
        // … and nothing where every reward is positive (Floor would make a fall
        // worth 0.99·1.01/(1 − 0.99) ≈ 100, more than most of these episodes).
        let pos: Vec<f32> = before.iter().map(|x| x + 2.0).collect();
        let (mut f, mut c) = (pos.clone(), pos.clone());
        assert!(add_absorbing_value(Absorbing::Floor, &mut f, &term, 0.99) > 1.0);
        assert!(f[3] > pos[3] + 99.0);
        assert_eq!(
            add_absorbing_value(Absorbing::FloorAtMostZero, &mut c, &term, 0.99),
            0.0
        );
        assert_eq!(c, pos);
    }
    use crate::nn::loss::tests::check;

    #[test]
    fn reward_forms_and_their_floors() {
        let ln2 = std::f32::consts::LN_2;
        assert!((RewardForm::NegLogOneMinusD.reward(0.0) - ln2).abs() < 1e-6);
        assert!((RewardForm::LogD.reward(0.0) + ln2).abs() < 1e-6);
        assert_eq!(RewardForm::Logit.reward(1.5), 1.5);
        assert!((RewardForm::NegLogOneMinusD.reward(50.0) - 9.2103).abs() < 1e-3);
        assert!((RewardForm::LogD.reward(-50.0) + 9.2103).abs() < 1e-3);
        // monotone: more expert-like, more reward
        for f in [
            RewardForm::NegLogOneMinusD,
            RewardForm::LogD,
            RewardForm::Logit,
            RewardForm::LeastSquares,
        ] {
            assert!(f.reward(1.0) > f.reward(-1.0));
        }
    }

    #[test]
    fn the_least_squares_reward_peaks_at_the_expert_target_and_floors_at_zero() {
        let r = |d| RewardForm::LeastSquares.reward(d);
        assert_eq!(r(1.0), 1.0);
        // the policy target −1 and anything beyond pay nothing
        assert_eq!(r(-1.0), 0.0);
        assert_eq!(r(-5.0), 0.0);
        assert!((r(0.0) - 0.75).abs() < 1e-6);
        // an overshoot past the expert side is paid less, not more
        assert!(r(2.0) < r(1.0) && (r(2.0) - 0.75).abs() < 1e-6);
    }

    #[test]
    fn rim_terms_by_hand_and_gradient() {
        // Two identical uniform rows over k=2: H = ln2, p̄ = (.5,.5), Σp̄ log p̄ = -ln2,
        // prior (0.25, 0.75): -Σ p̄ log p = -(0.5 ln .25 + 0.5 ln .75)
        let lp = [0.25f32.ln(), 0.75f32.ln()];
        let mut g = vec![0.0; 4];
        let t = rim_loss(
            &[0.0; 4],
            &[0.5; 4],
            2,
            &lp,
            RimWeights::default(),
            1.0,
            &mut g,
        );
        let ln2 = std::f32::consts::LN_2;
        assert!((t.cond_entropy - ln2).abs() < 1e-6);
        assert!((t.marginal + ln2).abs() < 1e-6);
        assert!((t.prior + 0.5 * (lp[0] + lp[1])).abs() < 1e-6);
        let w = RimWeights {
            cond_entropy: 0.7,
            marginal: 0.3,
            prior: 0.9,
        };
        let z = [0.3, -0.2, 1.0, 0.5, 0.0, -1.0];
        let lp3 = [0.2f32.ln(), 0.3f32.ln(), 0.5f32.ln()];
        check(&z, &|x, g| {
            let mut p = vec![0.0; x.len()];
            softmax(x, 3, &mut p);
            let t = rim_loss(x, &p, 3, &lp3, w, 1.0, g);
            w.cond_entropy * t.cond_entropy + w.marginal * t.marginal + w.prior * t.prior
        });
    }
}

/// InfoNCE between anchors `a: [n, k]` and their positives `p: [n, k]`
/// (rows are L2-normalised inside; similarity = cosine / `temp`): for each
/// anchor, its own positive against all other rows' positives as negatives.
/// Adds `scale · ∂loss/∂a` to `ga` and `scale · ∂loss/∂p` to `gp`.
pub fn info_nce(
    a: &[f32],
    p: &[f32],
    k: usize,
    temp: f32,
    scale: f32,
    ga: &mut [f32],
    gp: &mut [f32],
) -> f32 {
    let n = a.len() / k;
    assert!(p.len() == a.len() && ga.len() == a.len() && gp.len() == a.len() && n > 0);
    let unit = |x: &[f32]| -> (Vec<f32>, Vec<f32>) {
        let mut u = vec![0.0; x.len()];
        let mut norms = vec![0.0; n];
        for i in 0..n {
            let r = &x[i * k..(i + 1) * k];
            let nr = r.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-8);
            norms[i] = nr;
            u[i * k..(i + 1) * k]
                .iter_mut()
                .zip(r)
                .for_each(|(o, v)| *o = v / nr);
        }
        (u, norms)
    };
    let (ua, na) = unit(a);
    let (up, np) = unit(p);
    // S[i][j] = <ua_i, up_j> / temp  [n, n]; loss_i = -S_ii + logsumexp_j S_ij
    let mut sm = vec![0.0f32; n * n];
    crate::nn::linalg::matmul_nt(&mut sm, &ua, &up, n, k, n, false);
    let mut total = 0.0f64;
    for (i, row) in sm.chunks_exact_mut(n).enumerate() {
        row.iter_mut().for_each(|v| *v /= temp);
        let mx = row.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
        let z: f32 = row.iter().map(|v| (v - mx).exp()).sum();
        total += (mx + z.ln() - row[i]) as f64;
        // W = (softmax(S) - I) / (temp · n), the gradient w.r.t. <ua_i, up_j>
        for (j, v) in row.iter_mut().enumerate() {
            *v = ((*v - mx).exp() / z - if i == j { 1.0 } else { 0.0 }) / (temp * n as f32);
        }
    }
    // dua = W · up [n, k]; dup = Wᵀ · ua [n, k]
    let mut dua = vec![0.0f32; a.len()];
    let mut dup = vec![0.0f32; a.len()];
    crate::nn::linalg::matmul(&mut dua, &sm, &up, n, n, k, false);
    crate::nn::linalg::matmul_tn(&mut dup, &sm, &ua, n, n, k, false);
    // Through the normalisation: ∂u/∂x = (I - u uᵀ) / |x|
    let back = |u: &[f32], norms: &[f32], du: &[f32], g: &mut [f32]| {
        for (i, &norm) in norms.iter().enumerate().take(n) {
            let r = i * k..(i + 1) * k;
            let dot: f32 = u[r.clone()]
                .iter()
                .zip(&du[r.clone()])
                .map(|(x, y)| x * y)
                .sum();
            for m in r {
                g[m] += scale * (du[m] - dot * u[m]) / norm;
            }
        }
    };
    back(&ua, &na, &dua, ga);
    back(&up, &np, &dup, gp);
    (total / n as f64) as f32
}

#[cfg(test)]
mod info_nce_tests {
    use super::*;
    use crate::nn::loss::tests::check;

    #[test]
    fn info_nce_gradient_and_extremes() {
        let p = [0.3, -0.1, 0.8, 0.2, -0.5, 0.4, 0.1, 0.9, -0.3];
        check(&[0.2, 0.1, -0.4, 0.5, 0.3, 0.0, -0.2, 0.6, 0.1], &|a, g| {
            let mut gp = vec![0.0; 9];
            info_nce(a, &p, 3, 0.5, 1.0, g, &mut gp)
        });
        let a = [0.2, 0.1, -0.4, 0.5, 0.3, 0.0, -0.2, 0.6, 0.1];
        check(&p, &|pp, g| {
            let mut ga = vec![0.0; 9];
            info_nce(&a, pp, 3, 0.5, 1.0, &mut ga, g)
        });
        // Matching, well-separated pairs give a loss near 0; swapped pairs a large one.
        let e = [1.0, 0.0, 0.0, 1.0];
        let mut g = [0.0; 4];
        let mut g2 = [0.0; 4];
        assert!(info_nce(&e, &e, 2, 0.05, 1.0, &mut g, &mut g2) < 1e-6);
        assert!(info_nce(&e, &[0.0, 1.0, 1.0, 0.0], 2, 0.05, 1.0, &mut g, &mut g2) > 10.0);
    }
}

/// Triple-GAIL's adversarial loss of the selector `C(c|s,a)` on unlabeled
/// expert pairs, with the expectation over its label taken exactly instead of
/// by sampling: `scale · mean_i Σ_c C(c|x_i) · log(1 − D(x_i, c))`, where
/// `D = σ(d)` is the discriminator's "expert" probability. Minimising it moves
/// the selector's mass to the labels under which the discriminator finds the
/// pair expert-like. `sel: [n, k]` selector logits, `d: [n, k]` discriminator
/// logits of every pair under every label; adds `scale · ∂loss/∂sel` to `grad`.
pub fn selector_adversarial(sel: &[f32], d: &[f32], k: usize, scale: f32, grad: &mut [f32]) -> f32 {
    assert!(sel.len() == d.len() && grad.len() == sel.len() && k > 0);
    let n = sel.len() / k;
    let mut p = vec![0.0; sel.len()];
    softmax(sel, k, &mut p);
    let mut total = 0.0f64;
    for i in 0..n {
        let (pi, di) = (&p[i * k..(i + 1) * k], &d[i * k..(i + 1) * k]);
        // f_c = log(1 − σ(d_c)) = −softplus(d_c)
        let f: Vec<f32> = di.iter().map(|&z| -softplus(z)).collect();
        let mean: f32 = pi.iter().zip(&f).map(|(p, f)| p * f).sum();
        total += mean as f64;
        for c in 0..k {
            grad[i * k + c] += scale * pi[c] * (f[c] - mean) / n.max(1) as f32;
        }
    }
    scale * (total / n.max(1) as f64) as f32
}

#[cfg(test)]
mod selector_tests {
    use super::*;
    use crate::nn::loss::tests::check;

    #[test]
    fn selector_loss_gradient_and_direction() {
        let d = [2.0, -1.0, 0.5, -3.0, 1.0, 0.0];
        let sel = [0.3, -0.2, 0.1, 1.0, 0.0, -0.5];
        check(&sel, &|x, g| {
            g.fill(0.0);
            selector_adversarial(x, &d, 3, 0.7, g)
        });
        // Descending the loss puts mass on the label D finds most expert-like.
        let mut s = vec![0.0f32; 3];
        for _ in 0..200 {
            let mut g = vec![0.0; 3];
            selector_adversarial(&s, &d[..3], 3, 1.0, &mut g);
            s.iter_mut().zip(&g).for_each(|(s, g)| *s -= 5.0 * g);
        }
        assert!(s[0] > s[1] && s[0] > s[2], "{s:?}");
    }
}
