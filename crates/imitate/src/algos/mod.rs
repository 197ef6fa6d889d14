//! The adversarial imitation methods: one shared training loop
//! ([`trainer`]) and one small module per method that documents its objective
//! and returns its [`MethodConfig`].
//!
//! Every method here is a setting of the same components — a discriminator
//! body with `D`, `Q^c` and `Q^ε` heads, a latent space, and a reward built
//! from the heads — so the ablations are configurations, not copies.

pub mod acgail;
pub mod bc;
pub mod cgail;
pub mod discriminator;
pub mod elastic_infogail;
pub mod ess_infogail;
pub mod gail;
pub mod infogail;
pub mod intention_gan;
pub mod latent;
pub mod losses;
pub mod trainer;
pub mod triple_gail;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
pub use discriminator::{DiscShape, Discriminator};
pub use latent::{LatentSpace, SkillPrior};
pub use losses::{RewardForm, RimWeights};
pub use trainer::{train, TrainConfig, TrainSummary};

/// Discriminator / encoder training settings (the authors' defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DiscConfig {
    /// Body shape.
    pub shape: DiscShape,
    /// Gradient steps per iteration.
    pub updates: usize,
    /// Rows per step from each source (policy, unlabeled expert, labeled expert).
    pub batch: usize,
    /// Adam learning rate of the body, `D` and `Q^ε`.
    pub lr: f32,
    /// Adam learning rate of the `Q^c` head.
    pub qc_lr: f32,
    /// Adam weight decay of the `Q^c` head.
    pub qc_weight_decay: f32,
    /// Weight of the GAN term `mean(BCE_policy, BCE_expert)`.
    pub gan_coef: f32,
    /// Weight of the `Q^ε` L1 regression on policy data.
    pub eps_coef: f32,
    /// Weight of the gradient penalty `E‖∇_x D‖²` on expert data.
    pub gp_coef: f32,
    /// Step size σ of the penalty's finite-difference estimate (see the trainer docs).
    pub gp_sigma: f32,
    /// Weight of `‖w_D‖²`, the squared weights of the `D` head.
    pub logit_reg: f32,
    /// Weight of `‖W‖²` over all weight matrices of the discriminator.
    pub weight_reg: f32,
}

impl Default for DiscConfig {
    fn default() -> Self {
        DiscConfig {
            shape: DiscShape::default(),
            updates: 50,
            batch: 1000,
            lr: 5e-3,
            qc_lr: 1e-2,
            qc_weight_decay: 1e-3,
            gan_coef: 20.0,
            eps_coef: 1.0,
            gp_coef: 0.1,
            gp_sigma: 0.01,
            logit_reg: 0.25,
            weight_reg: 5e-4,
        }
    }
}

/// Which training procedure a method uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Trainer {
    /// The shared adversarial loop (`trainer::train`).
    #[default]
    Adversarial,
    /// Supervised behaviour cloning (`bc::train_bc`), no env interaction.
    BehaviourCloning,
}

/// Which components a method uses, with their weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MethodConfig {
    /// Distribution of the skill code `c`.
    pub skill_prior: SkillPrior,
    /// Width of the shifting variable ε (0: none).
    pub eps_dim: usize,
    /// Gumbel-softmax temperature τ.
    pub gumbel_tau: f32,
    /// Train `p(c)` through the policy input in the first PPO epoch only (the authors' choice).
    pub prior_first_epoch_only: bool,
    /// Also train `p(c)` on the RIM prior term `-Σ p̄ log p(c)`, i.e. pull it toward
    /// `Q^c`'s label estimate on the unlabeled data, as eq. 9 minimises L_RIM over
    /// `p(c)` (the paper). `false`: `p(c)` is detached in RIM (the authors' code).
    pub prior_from_rim: bool,
    /// Adam learning rate of the skill-distribution logits θ.
    pub prior_lr: f32,
    /// Discriminator-logit reward transform.
    pub reward: RewardForm,
    /// λ of `log Q^c(c|s,a)` in the reward (InfoGAIL's λ1; Ess-InfoGAIL's L_IS² term).
    pub info_reward_coef: f32,
    /// Weight of `-|Q^ε(s,a) - ε|` in the reward.
    pub eps_reward_coef: f32,
    /// Weight of the env's own (mode-independent) training reward.
    pub task_reward_coef: f32,
    /// Weight of the cross-entropy of `Q^c` on policy data with its code (InfoGAIL's posterior).
    pub qc_policy_coef: f32,
    /// Weight of the supervised cross-entropy of `Q^c` on labeled expert data (L_IS¹).
    pub qc_labeled_coef: f32,
    /// RIM on unlabeled expert data (all weights zero: off).
    pub rim: RimWeights,
    /// Iteration at which the RIM weights start ramping up from 0.
    pub rim_ramp_start: usize,
    /// Iterations over which they reach full weight.
    pub rim_ramp_len: usize,
    /// Use the ground-truth mode of every expert row as its label (methods
    /// trained on fully labeled demonstrations: CGAIL, ACGAIL).
    pub full_labels: bool,
    /// Condition the discriminator on the code: its input is `[s, a, one-hot c]`
    /// (expert rows carry their label, policy rows their code).
    pub conditional_disc: bool,
    /// λ_H: entropy bonus of the policy, added to `ppo.entropy_coef`.
    pub policy_entropy_coef: f32,
    /// Weight of the contrastive (InfoNCE) loss of `Q^c` on unlabeled expert
    /// pairs against their Gaussian-noise copies (0: off).
    pub contrastive_coef: f32,
    /// Standard deviation of the noise that makes the copies.
    pub contrastive_sigma: f32,
    /// Temperature of the InfoNCE similarities.
    pub contrastive_temp: f32,
    /// Triple-GAIL's selector `C(c|s,a)` and the ω mixing (off: other methods).
    pub selector: triple_gail::SelectorConfig,
    /// Discriminator settings.
    pub disc: DiscConfig,
    /// Training procedure.
    pub trainer: Trainer,
    /// Behaviour-cloning settings (used when `trainer` is behaviour cloning).
    pub bc: bc::BcConfig,
}

impl Default for MethodConfig {
    fn default() -> Self {
        ess_infogail::config()
    }
}

impl MethodConfig {
    /// Whether the method needs labeled demonstrations.
    pub fn uses_labels(&self) -> bool {
        self.qc_labeled_coef > 0.0 || self.full_labels || self.selector.enabled
    }
    /// Whether a `Q^c` head exists.
    pub fn has_qc(&self) -> bool {
        self.skill_prior != SkillPrior::None
            && (self.qc_policy_coef > 0.0
                || self.qc_labeled_coef > 0.0
                || self.rim.is_on()
                || self.info_reward_coef > 0.0
                || self.contrastive_coef > 0.0)
    }
    /// RIM weight multiplier at iteration `it` (linear ramp).
    pub fn rim_ramp(&self, it: usize) -> f32 {
        if it < self.rim_ramp_start {
            0.0
        } else if self.rim_ramp_len == 0 {
            1.0
        } else {
            ((it - self.rim_ramp_start) as f32 / self.rim_ramp_len as f32).min(1.0)
        }
    }
}

/// The methods `imitate train --algo` knows: `(name, one-line description)`.
pub const METHODS: &[(&str, &str)] = &[
    ("gail", "GAIL: discriminator reward only; the policy sees an uninformative code"),
    ("infogail", "InfoGAIL: uniform skill code, posterior Q(c|s,a) trained on policy data, reward + λ log Q"),
    ("ess-infogail", "Ess-InfoGAIL: semi-supervised Q^c, learnable Gumbel-softmax p(c), shifting ε, RIM with label prior"),
    ("ess-infogail-no-gs", "Ess-InfoGAIL\\GS ablation: fixed uniform p(c) instead of the learnable Gumbel-softmax"),
    ("ess-infogail-no-rim", "Ess-InfoGAIL\\RIM ablation: no RIM term on the unlabeled data"),
    ("cgail", "Conditional GAIL: policy and discriminator D(s,a|c) conditioned on the label; fully labeled demos"),
    ("acgail", "ACGAIL: auxiliary classifier C(c|s,a) on the discriminator body, reward - λ_c CE; fully labeled demos"),
    ("intention-gan", "Hausman et al.'s multi-modal GAIL: latent intention, reward log D + λ_I log p(i|s,a) + entropy"),
    ("elastic-infogail", "Elastic-InfoGAIL: learnable Gumbel-softmax p(c) plus a contrastive loss with Gaussian-noise copies; no labels"),
    ("triple-gail", "Triple-GAIL: D(s,a,c) and a selector C(c|s,a) that labels the unlabeled demos, ω-mixed fake triples"),
    ("bc", "Behaviour cloning per mode: supervised on the small labeled set, code = label"),
    ("bc-unconditional", "Behaviour cloning on all expert rows, no label (the code carries nothing)"),
];

/// The config of a method by name.
pub fn method(name: &str) -> Result<MethodConfig> {
    match name {
        "gail" => Ok(gail::config()),
        "infogail" => Ok(infogail::config()),
        "ess-infogail" => Ok(ess_infogail::config()),
        "ess-infogail-no-gs" => Ok(ess_infogail::config_no_gs()),
        "ess-infogail-no-rim" => Ok(ess_infogail::config_no_rim()),
        "cgail" => Ok(cgail::config()),
        "acgail" => Ok(acgail::config()),
        "intention-gan" => Ok(intention_gan::config()),
        "elastic-infogail" => Ok(elastic_infogail::config()),
        "triple-gail" => Ok(triple_gail::config()),
        "bc" => Ok(MethodConfig {
            trainer: Trainer::BehaviourCloning,
            ..gail::config()
        }),
        "bc-unconditional" => Ok(MethodConfig {
            trainer: Trainer::BehaviourCloning,
            bc: bc::BcConfig {
                per_mode: false,
                ..Default::default()
            },
            ..gail::config()
        }),
        other => Err(Error::config(
            "algo",
            format!(
                "unknown method `{other}` (known: {})",
                METHODS.iter().map(|m| m.0).collect::<Vec<_>>().join(", ")
            ),
        )),
    }
}
