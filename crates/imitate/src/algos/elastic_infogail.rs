//! Elastic-InfoGAIL: Elastic-InfoGAN (Ojha et al., NeurIPS 2020) carried to
//! imitation, as the Ess-InfoGAIL paper sets up its baseline (§4): InfoGAIL
//! with a *learnable* Gumbel-softmax `p(c)` (trained through the policy input,
//! as in Ess-InfoGAIL, [`super::prior`]) and a contrastive loss that makes the
//! skill posterior `Q^c` invariant to nuisance ([`super::contrastive`]). No
//! labels.
//!
//! Choices the sources leave open: noise σ = 0.05 (inputs are scaled to about
//! unit range), temperature 0.5 and weight 1.0 (Elastic-InfoGAN's defaults
//! for its contrastive term), λ1 = 0.1 as InfoGAIL's here.

use serde::{Deserialize, Serialize};

use super::config::{positive, weights, DiscConfig};
use super::contrastive::ContrastiveConfig;
use super::disc_step::DiscStep;
use super::method::{Method, Parts, RowHeads};
use super::prior::PriorLearning;
use super::{Algo, MethodConfig, RewardForm};
use crate::error::Result;
use crate::rl::SkillPrior;

/// The method's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ElasticInfoGailConfig {
    /// Discriminator-logit reward transform.
    pub reward: RewardForm,
    /// Weight of the env's own (mode-independent) training reward.
    pub task_reward_coef: f32,
    /// λ1 of `log Q^c(c|s,a)` in the reward.
    pub info_reward_coef: f32,
    /// Weight of `Q^c`'s cross-entropy on policy pairs with their code.
    pub qc_policy_coef: f32,
    /// Gumbel-softmax temperature τ.
    pub gumbel_tau: f32,
    /// Adam learning rate of the skill-distribution logits θ.
    pub prior_lr: f32,
    /// Train `p(c)` in the first PPO epoch only.
    pub prior_first_epoch_only: bool,
    /// The contrastive term.
    pub contrastive: ContrastiveConfig,
    /// Discriminator settings.
    pub disc: DiscConfig,
}

impl Default for ElasticInfoGailConfig {
    fn default() -> Self {
        ElasticInfoGailConfig {
            reward: RewardForm::NegLogOneMinusD,
            task_reward_coef: 0.005,
            info_reward_coef: 0.1,
            qc_policy_coef: 1.0,
            gumbel_tau: 0.1,
            prior_lr: 1e-2,
            prior_first_epoch_only: true,
            contrastive: ContrastiveConfig::default(),
            disc: DiscConfig::default(),
        }
    }
}

impl MethodConfig for ElasticInfoGailConfig {
    fn validate(&self) -> Result<()> {
        weights(&[
            ("task_reward_coef", self.task_reward_coef),
            ("info_reward_coef", self.info_reward_coef),
            ("qc_policy_coef", self.qc_policy_coef),
        ])?;
        positive("method.gumbel_tau", self.gumbel_tau as f64)?;
        positive("method.prior_lr", self.prior_lr as f64)?;
        self.contrastive.validate()?;
        self.disc.validate()
    }
    fn into_algo(self) -> Algo {
        Algo::Adversarial(Box::new(ElasticInfoGail { cfg: self }))
    }
}

/// Elastic-InfoGAIL on the shared loop.
pub struct ElasticInfoGail {
    cfg: ElasticInfoGailConfig,
}

impl Method for ElasticInfoGail {
    fn parts(&self) -> Parts {
        Parts {
            skill_prior: SkillPrior::Gumbel,
            gumbel_tau: self.cfg.gumbel_tau,
            qc_head: true,
            ..Parts::GAIL
        }
    }
    fn disc(&self) -> &DiscConfig {
        &self.cfg.disc
    }
    fn disc_losses(&mut self, s: &mut DiscStep) {
        s.gan(1.0);
        if self.cfg.qc_policy_coef > 0.0 {
            s.qc_posterior(self.cfg.qc_policy_coef);
        }
        s.contrastive(&self.cfg.contrastive);
        s.gradient_penalty();
    }
    fn reward(&self, h: &RowHeads) -> f32 {
        let c = &self.cfg;
        h.reward(c.reward, c.task_reward_coef, c.info_reward_coef, 0.0)
    }
    fn prior(&self, _it: usize) -> Option<PriorLearning> {
        Some(PriorLearning {
            lr: self.cfg.prior_lr,
            first_epoch_only: self.cfg.prior_first_epoch_only,
            rim_weight: None,
        })
    }
}
