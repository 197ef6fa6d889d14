//! InfoGAIL (Li, Song & Ermon, 2017).
//!
//! Adds to GAIL a code `c ~ Uniform{1..K}` (one-hot, fixed per episode) and
//! the variational lower bound of `I(c; s, a)` (eq. 2): a posterior `Q(c|s,a)`
//! — here the `Q^c` head on the shared discriminator body — is trained by
//! cross-entropy on policy pairs with the code that produced them, and the
//! policy is rewarded `-log(1 - D) + λ1 log Q(c|s,a)` (eq. 3), λ1 = 0.1.
//! No labels are used.

use super::{gail, MethodConfig, SkillPrior};

/// InfoGAIL's settings.
pub fn config() -> MethodConfig {
    MethodConfig {
        skill_prior: SkillPrior::Uniform,
        info_reward_coef: 0.1,
        qc_policy_coef: 1.0,
        ..gail::config()
    }
}
