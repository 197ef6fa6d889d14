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

use super::{DiscConfig, MethodConfig, RewardForm, RimWeights, SkillPrior};

/// GAIL's settings.
pub fn config() -> MethodConfig {
    MethodConfig {
        skill_prior: SkillPrior::Uniform,
        eps_dim: 0,
        gumbel_tau: 0.1,
        prior_first_epoch_only: true,
        prior_from_rim: true,
        prior_lr: 1e-2,
        reward: RewardForm::NegLogOneMinusD,
        info_reward_coef: 0.0,
        eps_reward_coef: 0.0,
        task_reward_coef: 0.005,
        qc_policy_coef: 0.0,
        qc_labeled_coef: 0.0,
        rim: RimWeights::OFF,
        rim_ramp_start: 20,
        rim_ramp_len: 50,
        full_labels: false,
        conditional_disc: false,
        policy_entropy_coef: 0.0,
        contrastive_coef: 0.0,
        contrastive_sigma: 0.05,
        contrastive_temp: 0.5,
        selector: Default::default(),
        disc: DiscConfig::default(),
        trainer: super::Trainer::Adversarial,
        bc: Default::default(),
    }
}
