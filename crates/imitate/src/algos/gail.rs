//! GAIL (Ho & Ermon, 2016).
//!
//! Objective (eq. 1 of the Ess-InfoGAIL paper): the discriminator separates
//! expert from policy pairs, `max_D E_E[log D] + E_π[log(1 - D)]` (with `D` the
//! probability of "expert"), and the policy maximises the reward
//! `-log(1 - D(s, a))` with PPO.
//!
//! For the paper's evaluation every policy must take a code: GAIL's policy is
//! given a uniform one-hot code that nothing rewards it to use, so its NMI
//! measures how much the codes separate modes by accident.

use serde::{Deserialize, Serialize};

use super::config::{non_negative, DiscConfig};
use super::disc_step::DiscStep;
use super::method::{Method, Parts, RowHeads};
use super::{Algo, MethodConfig, RewardForm};
use crate::error::Result;

/// GAIL's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GailConfig {
    /// Discriminator-logit reward transform.
    pub reward: RewardForm,
    /// Weight of the env's own (mode-independent) training reward (the authors' small term).
    pub task_reward_coef: f32,
    /// Discriminator settings.
    pub disc: DiscConfig,
}

impl Default for GailConfig {
    fn default() -> Self {
        GailConfig {
            reward: RewardForm::NegLogOneMinusD,
            task_reward_coef: 0.005,
            disc: DiscConfig::default(),
        }
    }
}

impl MethodConfig for GailConfig {
    fn validate(&self) -> Result<()> {
        non_negative("method.task_reward_coef", self.task_reward_coef)?;
        self.disc.validate()
    }
    fn into_algo(self) -> Algo {
        Algo::Adversarial(Box::new(Gail {
            cfg: self,
            parts: Parts::GAIL,
        }))
    }
}

/// GAIL on the shared loop; with other `parts`, conditional GAIL.
pub struct Gail {
    pub(crate) cfg: GailConfig,
    pub(crate) parts: Parts,
}

impl Method for Gail {
    fn parts(&self) -> Parts {
        self.parts
    }
    fn disc(&self) -> &DiscConfig {
        &self.cfg.disc
    }
    fn disc_losses(&mut self, s: &mut DiscStep) {
        s.gan(1.0);
        s.gradient_penalty();
    }
    fn reward(&self, h: &RowHeads) -> f32 {
        h.reward(self.cfg.reward, self.cfg.task_reward_coef, 0.0, 0.0)
    }
}
