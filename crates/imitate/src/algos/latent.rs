//! Latent codes the policy is conditioned on: `[c (K), ε (eps_dim)]`.
//!
//! - `c`, the skill: absent, a one-hot sample of a fixed categorical, or a
//!   Gumbel-softmax sample of a *learnable* `p(c) = softmax(θ)` (Ess-InfoGAIL).
//! - `ε`, the shifting variable: `U(-1, 1)^eps_dim`.
//!
//! The authors' code parameterises `p(c) = softmax(exp(θ))`; we use the plain
//! `softmax(θ)`, which spans the same distributions with a simpler gradient.

use serde::{Deserialize, Serialize};

use super::losses::gumbel_softmax;
use crate::nn::loss::softmax;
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
        }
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

    fn sample(&mut self, _env: usize, rng: &mut Rng, out: &mut [f32]) {
        let (c, eps) = out.split_at_mut(self.k);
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
                    let g: Vec<f32> = (0..self.k).map(|_| gumbel(rng)).collect();
                    gumbel_softmax(&self.theta, &g, self.tau, c);
                }
            }
        }
        match self.fixed_eps {
            Some(v) => eps.fill(v),
            None => eps.iter_mut().for_each(|e| *e = uniform(rng, -1.0, 1.0)),
        }
    }
}
