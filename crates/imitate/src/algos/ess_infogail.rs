//! Ess-InfoGAIL (Fu et al., NeurIPS 2023), Algorithm 1.
//!
//! Objective (eq. 9): `V_InfoGAIL - λ2 L_IS - λ3 L_RIM`, with
//! - a **semi-supervised** skill posterior `Q^c` (eq. 4-6): cross-entropy on
//!   the small labeled set teaches `Q^c` the label semantics (L_IS¹), and the
//!   policy is rewarded `λ log Q^c(c|s,a)` for producing pairs `Q^c` assigns to
//!   its code (L_IS², optimised w.r.t. π through the reward);
//! - a **shifting variable** `ε ~ U(-1,1)` with an L1-regression head `Q^ε`
//!   trained with the discriminator, rewarded `-0.1 |Q^ε(s,a) - ε|` (eq. 2);
//! - a **learnable skill distribution** `p(c)`: `c` is a soft Gumbel-softmax
//!   sample (eq. 7, τ = 0.1) and `p(c)` receives the PPO surrogate's gradient
//!   back through the policy input, aligning code frequencies with the
//!   imbalanced expert data;
//! - **RIM with an approximate label prior** (eq. 8) on unlabeled expert data:
//!   `3.0·E H(Q^c) + 0.05·Σ p̄ log p̄ + 0.5·(-Σ p̄ log p(c))`, ramped in
//!   linearly from iteration 20, `p(c)` detached.
//!
//! `Q^c` is trained on expert data only, as in the authors' code; set
//! `qc_policy_coef` to also fit it on policy data as InfoGAIL does.

use super::{gail, MethodConfig, RimWeights, SkillPrior};

/// The full method.
pub fn config() -> MethodConfig {
    MethodConfig {
        skill_prior: SkillPrior::Gumbel,
        eps_dim: 1,
        info_reward_coef: 0.1,
        eps_reward_coef: 0.1,
        qc_labeled_coef: 1.0,
        rim: RimWeights::default(),
        ..gail::config()
    }
}

/// Ess-InfoGAIL\GS: the skill code is a one-hot sample of a fixed uniform `p(c)`.
pub fn config_no_gs() -> MethodConfig {
    MethodConfig {
        skill_prior: SkillPrior::Uniform,
        ..config()
    }
}

/// Ess-InfoGAIL\RIM: no RIM term.
pub fn config_no_rim() -> MethodConfig {
    MethodConfig {
        rim: RimWeights::OFF,
        ..config()
    }
}
