//! ACGAIL (Lin & Zhang, PRICAI 2018).
//!
//! An auxiliary classifier `C(c|s,a)` — the `Q^c` head on the shared
//! discriminator body — is trained by cross-entropy on the labeled expert pairs
//! *and* on policy pairs with their code (as in AC-GAN); the policy is rewarded
//! `-log(1 - D(s,a)) - λ_c H(c, C(c|s,a))`, i.e. `+ λ_c log C(c|s,a)`, with
//! λ_c = 0.1 (the same weight as InfoGAIL's λ1 here, for a like-for-like
//! comparison; the sources give none). Needs fully labeled demonstrations;
//! training codes follow the label frequencies.

use serde::{Deserialize, Serialize};

use super::config::{weights, DiscConfig};
use super::disc_step::DiscStep;
use super::method::{Labels, Method, Parts, RowHeads};
use super::{Algo, MethodConfig, RewardForm};
use crate::error::Result;
use crate::rl::SkillPrior;

/// ACGAIL's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AcgailConfig {
    /// Discriminator-logit reward transform.
    pub reward: RewardForm,
    /// Weight of the env's own (mode-independent) training reward.
    pub task_reward_coef: f32,
    /// λ_c of `log C(c|s,a)` in the reward.
    pub info_reward_coef: f32,
    /// Weight of the classifier's cross-entropy on policy pairs with their code.
    pub qc_policy_coef: f32,
    /// Weight of its cross-entropy on the labeled expert pairs.
    pub qc_labeled_coef: f32,
    /// Discriminator settings.
    pub disc: DiscConfig,
}

impl Default for AcgailConfig {
    fn default() -> Self {
        AcgailConfig {
            reward: RewardForm::NegLogOneMinusD,
            task_reward_coef: 0.005,
            info_reward_coef: 0.1,
            qc_policy_coef: 1.0,
            qc_labeled_coef: 1.0,
            disc: DiscConfig::default(),
        }
    }
}

impl MethodConfig for AcgailConfig {
    fn validate(&self) -> Result<()> {
        weights(&[
            ("task_reward_coef", self.task_reward_coef),
            ("info_reward_coef", self.info_reward_coef),
            ("qc_policy_coef", self.qc_policy_coef),
            ("qc_labeled_coef", self.qc_labeled_coef),
        ])?;
        self.disc.validate()
    }
    fn into_algo(self) -> Algo {
        Algo::Adversarial(Box::new(Acgail { cfg: self }))
    }
}

/// ACGAIL on the shared loop.
pub struct Acgail {
    cfg: AcgailConfig,
}

impl Method for Acgail {
    fn parts(&self) -> Parts {
        Parts {
            skill_prior: SkillPrior::Empirical,
            qc_head: true,
            labels: Labels::AllRows,
            labeled_batch: self.cfg.qc_labeled_coef > 0.0,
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
        if self.cfg.qc_labeled_coef > 0.0 {
            s.qc_supervised(self.cfg.qc_labeled_coef);
        }
        s.gradient_penalty();
    }
    fn reward(&self, h: &RowHeads) -> f32 {
        let c = &self.cfg;
        h.reward(c.reward, c.task_reward_coef, c.info_reward_coef, 0.0)
    }
}
