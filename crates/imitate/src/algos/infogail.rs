//! InfoGAIL (Li, Song & Ermon, 2017).
//!
//! Adds to GAIL a code `c ~ Uniform{1..K}` (one-hot, fixed per episode) and
//! the variational lower bound of `I(c; s, a)` (eq. 2): a posterior `Q(c|s,a)`
//! — here the `Q^c` head on the shared discriminator body — is trained by
//! cross-entropy on policy pairs with the code that produced them, and the
//! policy is rewarded `-log(1 - D) + λ1 log Q(c|s,a)` (eq. 3), λ1 = 0.1.
//! No labels are used.

use serde::{Deserialize, Serialize};

use super::config::{weights, DiscConfig};
use super::disc_step::DiscStep;
use super::method::{Method, Parts, RowHeads};
use super::{Algo, MethodConfig, RewardForm};
use crate::error::Result;

/// InfoGAIL's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InfoGailConfig {
    /// Discriminator-logit reward transform.
    pub reward: RewardForm,
    /// Weight of the env's own (mode-independent) training reward.
    pub task_reward_coef: f32,
    /// λ1 of `log Q(c|s,a)` in the reward.
    pub info_reward_coef: f32,
    /// Weight of the posterior's cross-entropy on policy pairs with their code.
    pub qc_policy_coef: f32,
    /// Discriminator settings.
    pub disc: DiscConfig,
}

impl Default for InfoGailConfig {
    fn default() -> Self {
        InfoGailConfig {
            reward: RewardForm::NegLogOneMinusD,
            task_reward_coef: 0.005,
            info_reward_coef: 0.1,
            qc_policy_coef: 1.0,
            disc: DiscConfig::default(),
        }
    }
}

impl InfoGailConfig {
    pub(crate) fn check(&self) -> Result<()> {
        weights(&[
            ("task_reward_coef", self.task_reward_coef),
            ("info_reward_coef", self.info_reward_coef),
            ("qc_policy_coef", self.qc_policy_coef),
        ])?;
        self.disc.validate()
    }
}

impl MethodConfig for InfoGailConfig {
    fn validate(&self) -> Result<()> {
        self.check()
    }
    fn into_algo(self) -> Algo {
        Algo::Adversarial(Box::new(InfoGail {
            cfg: self,
            parts: Parts {
                qc_head: true,
                ..Parts::GAIL
            },
        }))
    }
}

/// InfoGAIL on the shared loop; with an entropy bonus and the log-D reward,
/// Hausman et al.'s intention GAN.
pub struct InfoGail {
    pub(crate) cfg: InfoGailConfig,
    pub(crate) parts: Parts,
}

impl Method for InfoGail {
    fn parts(&self) -> Parts {
        self.parts
    }
    fn disc(&self) -> &DiscConfig {
        &self.cfg.disc
    }
    fn disc_losses(&mut self, s: &mut DiscStep) {
        s.gan(1.0);
        if self.cfg.qc_policy_coef > 0.0 {
            s.qc_posterior(self.cfg.qc_policy_coef);
        }
        s.gradient_penalty();
    }
    fn reward(&self, h: &RowHeads) -> f32 {
        let c = &self.cfg;
        h.reward(c.reward, c.task_reward_coef, c.info_reward_coef, 0.0)
    }
}
