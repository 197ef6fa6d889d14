//! Conditional GAIL (CGAIL; Merel et al., 2017).
//!
//! GAIL per condition: with every demonstration labeled by its mode `c`, the
//! discriminator sees the label, `max_D E_E[log D(s,a|c)] + E_π[log(1 - D(s,a|c))]`,
//! and the policy `π(a|s,c)` is rewarded `-log(1 - D(s,a|c))`. Expert rows
//! carry their label, policy rows the code they were generated with.
//!
//! Choices where the sources leave it open: the condition enters the
//! discriminator as a one-hot vector concatenated to `(s, a)` (the standard
//! conditional-GAN input), and training codes are drawn from the label
//! frequencies of the demonstrations, so each condition is imitated as often
//! as it was shown.

use super::{gail, MethodConfig, SkillPrior};

/// CGAIL's settings.
pub fn config() -> MethodConfig {
    MethodConfig {
        skill_prior: SkillPrior::Empirical,
        full_labels: true,
        conditional_disc: true,
        ..gail::config()
    }
}
