//! Conditional GAIL (CGAIL; Merel et al., 2017).
//!
//! GAIL per condition: with every demonstration labeled by its mode `c`, the
//! discriminator sees the label, `max_D E_E[log D(s,a|c)] + E_π[log(1 - D(s,a|c))]`,
//! and the policy `π(a|s,c)` is rewarded `-log(1 - D(s,a|c))`. Expert rows
//! carry their label, policy rows the code they were generated with. The
//! losses and the reward are GAIL's ([`super::gail::Gail`]); the parts differ.
//!
//! Choices where the sources leave it open: the condition enters the
//! discriminator as a one-hot vector concatenated to `(s, a)` (the standard
//! conditional-GAN input), and training codes are drawn from the label
//! frequencies of the demonstrations, so each condition is imitated as often
//! as it was shown.

use serde::{Deserialize, Serialize};

use super::gail::{Gail, GailConfig};
use super::method::{Labels, Parts};
use super::{Algo, MethodConfig};
use crate::error::Result;
use crate::rl::SkillPrior;

/// CGAIL's settings are GAIL's.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct CgailConfig(pub GailConfig);

impl MethodConfig for CgailConfig {
    fn validate(&self) -> Result<()> {
        self.0.validate()
    }
    fn into_algo(self) -> Algo {
        Algo::Adversarial(Box::new(Gail {
            cfg: self.0,
            parts: Parts {
                skill_prior: SkillPrior::Empirical,
                conditional: true,
                labels: Labels::AllRows,
                ..Parts::GAIL
            },
        }))
    }
}
