//! Multi-modal imitation with latent intentions (Hausman et al., NeurIPS 2017).
//!
//! A latent intention `i ~ p(i)` (uniform categorical, one-hot, fixed per
//! episode) conditions the policy; a posterior `p(i|s,a)` — the `Q^c` head —
//! is fitted on policy pairs. The generator's reward is
//! `log D(s,a) + λ_I log p(i|s,a)` plus an entropy bonus `λ_H H(π)`
//! (the `(λ_H - λ_I) H(π(a|s))` term of the slides' objective; `H(i)` is
//! constant and dropped). Unlike InfoGAIL's `-log(1 - D)`, the log-D reward
//! form is the paper's. No labels. The losses are InfoGAIL's
//! ([`super::infogail::InfoGail`]).
//!
//! Choices where the sources leave weights open: λ_I = 0.1 (as InfoGAIL's λ1
//! here) and λ_H = 1e-3.

use serde::{Deserialize, Serialize};

use super::config::{non_negative, DiscConfig};
use super::infogail::{InfoGail, InfoGailConfig};
use super::method::Parts;
use super::{Algo, MethodConfig, RewardForm};
use crate::error::Result;

/// The method's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IntentionGanConfig {
    /// Discriminator-logit reward transform (the paper: `log D`).
    pub reward: RewardForm,
    /// Weight of the env's own (mode-independent) training reward.
    pub task_reward_coef: f32,
    /// λ_I of `log p(i|s,a)` in the reward.
    pub info_reward_coef: f32,
    /// Weight of the posterior's cross-entropy on policy pairs with their intention.
    pub qc_policy_coef: f32,
    /// λ_H, the policy's entropy bonus.
    pub policy_entropy_coef: f32,
    /// Discriminator settings.
    pub disc: DiscConfig,
}

impl Default for IntentionGanConfig {
    fn default() -> Self {
        let i = InfoGailConfig::default();
        IntentionGanConfig {
            reward: RewardForm::LogD,
            task_reward_coef: i.task_reward_coef,
            info_reward_coef: i.info_reward_coef,
            qc_policy_coef: i.qc_policy_coef,
            policy_entropy_coef: 1e-3,
            disc: i.disc,
        }
    }
}

impl IntentionGanConfig {
    fn infogail(&self) -> InfoGailConfig {
        InfoGailConfig {
            reward: self.reward,
            task_reward_coef: self.task_reward_coef,
            info_reward_coef: self.info_reward_coef,
            qc_policy_coef: self.qc_policy_coef,
            disc: self.disc.clone(),
        }
    }
}

impl MethodConfig for IntentionGanConfig {
    fn validate(&self) -> Result<()> {
        non_negative("method.policy_entropy_coef", self.policy_entropy_coef)?;
        self.infogail().check()
    }
    fn into_algo(self) -> Algo {
        Algo::Adversarial(Box::new(InfoGail {
            cfg: self.infogail(),
            parts: Parts {
                qc_head: true,
                entropy_bonus: self.policy_entropy_coef,
                ..Parts::GAIL
            },
        }))
    }
}
