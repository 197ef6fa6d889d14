//! Latent codes the policy is conditioned on: `[c (K), ε (eps_dim)]`.
//!
//! - `c`, the skill: absent, a one-hot sample of a fixed categorical, or a
//!   Gumbel-softmax sample of a *learnable* `p(c) = softmax(θ)` (Ess-InfoGAIL).
//! - `ε`, the shifting variable: `U(-1, 1)^eps_dim`.
//!
//! The authors' code parameterises `p(c) = softmax(exp(θ))`; we use the plain
//! `softmax(θ)`, which spans the same distributions with a simpler gradient.

use serde::{Deserialize, Serialize};

use crate::nn::loss::{log_softmax, softmax};
use crate::rl::LatentSource;
use crate::rng::{categorical, gumbel, uniform, Rng};

/// How the skill code `c` is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum SkillPrior {
    /// No skill code.
    None,
    /// One-hot sample of a fixed uniform categorical.
    #[default]
    Uniform,
    /// Soft Gumbel-softmax sample of a learnable categorical.
    Gumbel,
    /// One-hot sample of the label frequencies of the (fully labeled)
    /// demonstrations, fixed at the start of training.
    Empirical,
}

/// The latent space of a method and the state of its skill distribution.
#[derive(Clone, Debug)]
pub struct LatentSpace {
    /// Skill prior kind.
    pub prior: SkillPrior,
    /// Number of skills `K` (0 when `prior` is `None`).
    pub k: usize,
    /// Width of ε.
    pub eps_dim: usize,
    /// Logits θ of `p(c)`.
    pub theta: Vec<f32>,
    /// Gumbel-softmax temperature.
    pub tau: f32,
    /// When set, every episode gets this skill (one-hot): evaluation.
    pub fixed_code: Option<usize>,
    /// When set, every entry of ε takes this value: evaluation.
    pub fixed_eps: Option<f32>,
    /// With [`SkillPrior::Gumbel`], the share of episodes whose code is a
    /// Gumbel-softmax sample of the uniform `p(c)` instead of the learned one
    /// (0: none). Why: a learned `p(c)` that matches imbalanced
    /// demonstrations gives a rare skill a few hundred rollout rows per
    /// iteration, too few for PPO to learn it; the loop weights such rows in
    /// the discriminator (see [`LatentSpace::off_prior_weights`]) and keeps
    /// them out of `p(c)`'s gradient.
    pub uniform_mix: f32,
    /// With [`SkillPrior::Gumbel`], the policy's input holds the one-hot
    /// argmax of each episode's Gumbel-softmax sample while the rollout's
    /// latent rows keep the soft sample, through which `p(c)` learns
    /// (straight-through: the policy's gradient at the one-hot code is passed
    /// to θ as if it were the soft sample's).
    pub straight_through: bool,
}

impl LatentSpace {
    /// A latent space with a uniform initial `p(c)`.
    pub fn new(prior: SkillPrior, k: usize, eps_dim: usize, tau: f32) -> Self {
        let k = if prior == SkillPrior::None { 0 } else { k };
        LatentSpace {
            prior,
            k,
            eps_dim,
            theta: vec![0.0; k],
            tau,
            fixed_code: None,
            fixed_eps: None,
            uniform_mix: 0.0,
            straight_through: false,
        }
    }

    /// `w[j] = p(j) / q(j)` for the rollout's code distribution
    /// `q = (1 − m)·p + m/K` (`m` = [`LatentSpace::uniform_mix`]): weighting a
    /// policy row of code `j` by `w[j]` turns the discriminator's expectation
    /// over `q`'s episodes into one over `p`'s, the mixture the
    /// demonstrations are compared with. All ones when `m` = 0.
    pub fn off_prior_weights(&self) -> Vec<f32> {
        let (m, k) = (self.uniform_mix, self.k as f32);
        self.probs()
            .iter()
            .map(|&p| {
                let q = (1.0 - m) * p + m / k;
                if q > 0.0 {
                    p / q
                } else {
                    1.0
                }
            })
            .collect()
    }

    /// `p(c)`.
    pub fn probs(&self) -> Vec<f32> {
        let mut p = vec![0.0; self.k];
        if self.k > 0 {
            softmax(&self.theta, self.k, &mut p);
        }
        p
    }

    /// The skill index a latent row encodes (argmax of its `c` part).
    pub fn code_of(&self, latent_row: &[f32]) -> usize {
        let c = &latent_row[..self.k];
        (0..self.k)
            .max_by(|&a, &b| c[a].total_cmp(&c[b]))
            .unwrap_or(0)
    }

    /// A copy that gives every episode skill `j`.
    pub fn with_fixed_code(&self, j: usize) -> Self {
        LatentSpace {
            fixed_code: Some(j),
            ..self.clone()
        }
    }
}

impl LatentSource for LatentSpace {
    fn dim(&self) -> usize {
        self.k + self.eps_dim
    }

    fn sample(&mut self, _env: usize, rng: &mut Rng, out: &mut [f32]) -> bool {
        let (c, eps) = out.split_at_mut(self.k);
        let mut off_prior = false;
        if let Some(j) = self.fixed_code.filter(|_| self.k > 0) {
            c.fill(0.0);
            c[j] = 1.0;
        } else {
            match self.prior {
                SkillPrior::None => {}
                SkillPrior::Uniform | SkillPrior::Empirical => {
                    let j = categorical(rng, &self.probs());
                    c.fill(0.0);
                    c[j] = 1.0;
                }
                SkillPrior::Gumbel => {
                    // Drawn only when mixing, so that runs without it keep their bits.
                    off_prior = self.uniform_mix > 0.0 && uniform(rng, 0.0, 1.0) < self.uniform_mix;
                    let g: Vec<f32> = (0..self.k).map(|_| gumbel(rng)).collect();
                    if off_prior {
                        gumbel_softmax(&vec![0.0; self.k], &g, self.tau, c);
                    } else {
                        gumbel_softmax(&self.theta, &g, self.tau, c);
                    }
                }
            }
        }
        match self.fixed_eps {
            Some(v) => eps.fill(v),
            None => eps.iter_mut().for_each(|e| *e = uniform(rng, -1.0, 1.0)),
        }
        off_prior
    }

    fn policy_code(&self, latent: &[f32], out: &mut [f32]) {
        out.copy_from_slice(latent);
        if self.straight_through && self.prior == SkillPrior::Gumbel && self.k > 0 {
            let j = self.code_of(latent);
            out[..self.k].fill(0.0);
            out[j] = 1.0;
        }
    }
}

/// Gumbel-softmax sample (eq. 7): `c = softmax((log softmax(θ) + g) / τ)`.
pub fn gumbel_softmax(theta: &[f32], gumbel: &[f32], tau: f32, c: &mut [f32]) {
    let k = theta.len();
    let mut lp = vec![0.0; k];
    log_softmax(theta, k, &mut lp);
    let y: Vec<f32> = (0..k).map(|j| (lp[j] + gumbel[j]) / tau).collect();
    softmax(&y, k, c);
}

/// Adds `∂L/∂θ` given `dc = ∂L/∂c` for a sample `c` of [`gumbel_softmax`]
/// (which depends on θ only through `c` itself and `p = softmax(θ)`).
pub fn gumbel_softmax_backward(c: &[f32], p: &[f32], dc: &[f32], tau: f32, dtheta: &mut [f32]) {
    let k = c.len();
    let dot: f32 = c.iter().zip(dc).map(|(a, b)| a * b).sum();
    let v: Vec<f32> = (0..k).map(|j| c[j] * (dc[j] - dot)).collect();
    let sv: f32 = v.iter().sum();
    for m in 0..k {
        dtheta[m] += (v[m] - p[m] * sv) / tau;
    }
}

/// The share of each of `k` codes among `codes` (`[k]`, summing to 1; all
/// zero for no codes).
pub fn code_shares(codes: &[usize], k: usize) -> Vec<f32> {
    let mut n = vec![0usize; k];
    codes.iter().for_each(|&c| n[c] += 1);
    let total = codes.len().max(1) as f32;
    n.iter().map(|&c| c as f32 / total).collect()
}

/// Importance weights `w[j] = target[j] / share[j]` that turn an average
/// over rows whose codes have the shares `share` into one over `target`,
/// capped at `max` (a code the encoder believes common but the rollout
/// barely drew would otherwise carry a few rows at a huge weight; default
/// [`MAX_CODE_WEIGHT`]); 1 for a code with no rows.
pub fn share_ratio(target: &[f32], share: &[f32], max: f32) -> Vec<f32> {
    target
        .iter()
        .zip(share)
        .map(|(&t, &s)| if s > 0.0 { (t / s).min(max) } else { 1.0 })
        .collect()
}

/// The default cap of [`share_ratio`]'s weights.
pub const MAX_CODE_WEIGHT: f32 = 10.0;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::loss::tests::check;

    #[test]
    fn gumbel_softmax_gradient_matches_finite_differences() {
        let g = [0.3, -1.2, 0.5];
        let wc = [1.0, -2.0, 0.5];
        let tau = 0.7;
        check(&[0.1, 0.4, -0.3], &|theta, grad| {
            let mut c = [0.0; 3];
            gumbel_softmax(theta, &g, tau, &mut c);
            let mut p = [0.0; 3];
            softmax(theta, 3, &mut p);
            gumbel_softmax_backward(&c, &p, &wc, tau, grad);
            c.iter().zip(&wc).map(|(a, b)| a * b).sum()
        });
    }

    /// With `uniform_mix = m`, a share `m` of the codes is flagged and spread
    /// evenly over the skills whatever `p(c)`; the weights `p/q` bring the
    /// mixture's code frequencies back to `p(c)`; without mixing nothing is
    /// flagged.
    #[test]
    fn uniform_mix_flags_its_codes_and_the_weights_restore_the_prior() {
        let mut space = LatentSpace::new(SkillPrior::Gumbel, 3, 1, 0.1);
        space.theta = vec![3.0, 0.0, -1.0];
        let plain = space.clone();
        space.uniform_mix = 0.4;
        let (mut rng, n) = (crate::rng::seeded(9), 30_000);
        let (mut flagged, mut counts, mut flagged_counts) = (0usize, [0.0f64; 3], [0usize; 3]);
        let w = space.off_prior_weights();
        let mut out = [0.0; 4];
        for _ in 0..n {
            let off = space.sample(0, &mut rng, &mut out);
            let j = space.code_of(&out);
            counts[j] += w[j] as f64;
            if off {
                flagged += 1;
                flagged_counts[j] += 1;
            }
        }
        assert!((flagged as f64 / n as f64 - 0.4).abs() < 0.01, "{flagged}");
        for c in flagged_counts {
            assert!(
                (c as f64 / flagged as f64 - 1.0 / 3.0).abs() < 0.02,
                "{flagged_counts:?}"
            );
        }
        let p = space.probs();
        for j in 0..3 {
            assert!(
                (counts[j] / n as f64 - p[j] as f64).abs() < 0.01,
                "{counts:?} vs {p:?}"
            );
        }
        // No mixing: no flags and unit weights (that the draws keep their
        // bits is the golden run's test).
        let mut plain = plain;
        assert!(plain.off_prior_weights().iter().all(|&w| w == 1.0));
        assert!((0..100).all(|_| !plain.sample(0, &mut rng, &mut out)));
    }

    #[test]
    fn low_temperature_gumbel_samples_follow_the_prior() {
        let mut rng = crate::rng::seeded(4);
        let theta = [0.0f32, 1.0, 2.0];
        let mut counts = [0usize; 3];
        for _ in 0..20_000 {
            let g: Vec<f32> = (0..3).map(|_| crate::rng::gumbel(&mut rng)).collect();
            let mut c = [0.0; 3];
            gumbel_softmax(&theta, &g, 0.1, &mut c);
            let arg = (0..3).max_by(|&a, &b| c[a].total_cmp(&c[b])).unwrap();
            counts[arg] += 1;
        }
        let mut p = [0.0; 3];
        softmax(&theta, 3, &mut p);
        for j in 0..3 {
            assert!(
                (counts[j] as f32 / 20_000.0 - p[j]).abs() < 0.015,
                "{counts:?} vs {p:?}"
            );
        }
    }

    #[test]
    fn share_weights_turn_the_rollouts_mixture_into_the_target() {
        let codes = [0, 0, 0, 1, 2, 2, 0, 0];
        let share = code_shares(&codes, 4);
        assert_eq!(share, vec![5.0 / 8.0, 1.0 / 8.0, 2.0 / 8.0, 0.0]);
        let target = [0.5, 0.4, 0.1, 0.0];
        let w = share_ratio(&target, &share, MAX_CODE_WEIGHT);
        // Each code's rows, weighted, carry the target's share of the total.
        for j in 0..3 {
            assert!((share[j] * w[j] - target[j]).abs() < 1e-6, "{w:?}");
        }
        assert_eq!(w[3], 1.0, "a code without rows");
        // A code the target makes 50 times its share is capped.
        let w = share_ratio(&[0.5, 0.5], &[0.99, 0.01], MAX_CODE_WEIGHT);
        assert_eq!(w[1], MAX_CODE_WEIGHT);
        // Capped at 1, only the over-represented code moves.
        let w = share_ratio(&[0.5, 0.5], &[0.8, 0.2], 1.0);
        assert_eq!(w, vec![0.625, 1.0]);
    }
}
