//! Elastic-InfoGAIL's contrastive term: `Q^c` of an expert pair should match
//! `Q^c` of its copy with Gaussian noise (the positive) and differ from the
//! other pairs' copies (the negatives): InfoNCE on cosine similarities of the
//! `Q^c` logits ([`super::losses::info_nce`]).

use serde::{Deserialize, Serialize};

use super::config::{non_negative, positive};
use super::disc_step::{noisy_copy, DiscStep};
use super::discriminator::Backward;
use super::losses::info_nce;
use crate::error::Result;

/// Settings of the contrastive term (Elastic-InfoGAN's defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContrastiveConfig {
    /// Weight of the InfoNCE loss.
    pub coef: f32,
    /// Standard deviation of the noise that makes the copies (inputs are
    /// scaled to about unit range).
    pub sigma: f32,
    /// Temperature of the similarities.
    pub temp: f32,
}

impl Default for ContrastiveConfig {
    fn default() -> Self {
        ContrastiveConfig {
            coef: 1.0,
            sigma: 0.05,
            temp: 0.5,
        }
    }
}

impl ContrastiveConfig {
    /// Checks ranges.
    pub fn validate(&self) -> Result<()> {
        non_negative("method.contrastive.coef", self.coef)?;
        positive("method.contrastive.sigma", self.sigma as f64)?;
        positive("method.contrastive.temp", self.temp as f64)
    }
}

impl DiscStep<'_> {
    /// The InfoNCE term on the expert rows and their noisy copies: its
    /// gradient on the expert rows' `Q^c` logits goes to `dqc`, the copies'
    /// through their own pass to `grads`.
    pub fn contrastive(&mut self, c: &ContrastiveConfig) {
        let (b, w, k) = (self.b, self.w, self.k);
        if c.coef <= 0.0 {
            return;
        }
        noisy_copy(&self.x[b * w..2 * b * w], c.sigma, self.rng, self.aux_x);
        self.aux.forward(self.disc, self.aux_x, b, self.threads);
        let mut g_copy = vec![0.0; b * k];
        self.stats.contrastive += info_nce(
            &self.pass.qc[b * k..2 * b * k],
            &self.aux.qc,
            k,
            c.temp,
            c.coef,
            &mut self.dqc[b * k..2 * b * k],
            &mut g_copy,
        );
        let copies = Backward {
            pass: self.aux,
            dd: None,
            dqc: Some(&g_copy),
            dqe: None,
        };
        DiscStep::add_pass_grads(self.disc, self.gp, self.grads, copies);
    }
}
