//! Multi-modal imitation with latent intentions (Hausman et al., NeurIPS 2017).
//!
//! A latent intention `i ~ p(i)` (uniform categorical, one-hot, fixed per
//! episode) conditions the policy; a posterior `p(i|s,a)` — the `Q^c` head —
//! is fitted on policy pairs. The generator's reward is
//! `log D(s,a) + λ_I log p(i|s,a)` plus an entropy bonus `λ_H H(π)`
//! (the `(λ_H - λ_I) H(π(a|s))` term of the slides' objective; `H(i)` is
//! constant and dropped). Unlike InfoGAIL's `-log(1 - D)`, the log-D reward
//! form is the paper's. No labels.
//!
//! Choices where the sources leave weights open: λ_I = 0.1 (as InfoGAIL's λ1
//! here) and λ_H = 1e-3.

use super::{infogail, MethodConfig, RewardForm};

/// The method's settings.
pub fn config() -> MethodConfig {
    MethodConfig {
        reward: RewardForm::LogD,
        policy_entropy_coef: 1e-3,
        ..infogail::config()
    }
}
