//! Elastic-InfoGAIL: Elastic-InfoGAN (Ojha et al., NeurIPS 2020) carried to
//! imitation, as the Ess-InfoGAIL paper sets up its baseline (§4): InfoGAIL
//! with a *learnable* Gumbel-softmax `p(c)` (trained through the policy input,
//! as in Ess-InfoGAIL) and a contrastive loss that makes the skill posterior
//! `Q^c` invariant to nuisance: an unlabeled expert pair and its copy with
//! Gaussian noise are a positive pair, the other pairs' noisy copies are the
//! negatives (InfoNCE on cosine similarities of the `Q^c` logits). No labels.
//!
//! Choices the sources leave open: noise σ = 0.05 (inputs are scaled to about
//! unit range), temperature 0.5 and weight 1.0 (Elastic-InfoGAN's defaults
//! for its contrastive term), λ1 = 0.1 as InfoGAIL's here.

use super::{infogail, MethodConfig, SkillPrior};

/// The method's settings.
pub fn config() -> MethodConfig {
    MethodConfig {
        skill_prior: SkillPrior::Gumbel,
        contrastive_coef: 1.0,
        ..infogail::config()
    }
}
