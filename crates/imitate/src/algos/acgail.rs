//! ACGAIL (Lin & Zhang, PRICAI 2018).
//!
//! An auxiliary classifier `C(c|s,a)` — the `Q^c` head on the shared
//! discriminator body — is trained by cross-entropy on the labeled expert pairs
//! *and* on policy pairs with their code (as in AC-GAN); the policy is rewarded
//! `-log(1 - D(s,a)) - λ_c H(c, C(c|s,a))`, i.e. `+ λ_c log C(c|s,a)`, with
//! λ_c = 0.1 (the same weight as InfoGAIL's λ1 here, for a like-for-like
//! comparison; the sources give none). Needs fully labeled demonstrations;
//! training codes follow the label frequencies.

use super::{gail, MethodConfig, SkillPrior};

/// ACGAIL's settings.
pub fn config() -> MethodConfig {
    MethodConfig {
        skill_prior: SkillPrior::Empirical,
        full_labels: true,
        qc_labeled_coef: 1.0,
        qc_policy_coef: 1.0,
        info_reward_coef: 0.1,
        ..gail::config()
    }
}
