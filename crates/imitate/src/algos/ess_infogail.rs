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
//!   imbalanced expert data ([`super::prior`]);
//! - **RIM with an approximate label prior** (eq. 8) on unlabeled expert data:
//!   `3.0·E H(Q^c) + 0.05·Σ p̄ log p̄ + 0.5·(-Σ p̄ log p(c))`, ramped in
//!   linearly from iteration 20. In `Q^c`'s loss `p(c)` is a constant; with
//!   `prior_from_rim` (default, the paper's eq. 9) `p(c)` also takes the prior
//!   term's gradient, `0.5·(p(c) − p̄)`; off, it learns from the PPO surrogate
//!   only (the authors' code).
//!
//! `Q^c` is trained on expert data only, as in the authors' code; set
//! `qc_policy_coef` to also fit it on policy data as InfoGAIL does.
//!
//! The ablations are settings: `learnable_prior = false` is Ess-InfoGAIL\GS
//! (a fixed uniform one-hot code), RIM weights of 0 are Ess-InfoGAIL\RIM.

use serde::{Deserialize, Serialize};

use super::config::{positive, weights, DiscConfig};
use super::disc_step::DiscStep;
use super::losses::RimWeights;
use super::method::{Labels, Method, Parts, RowHeads};
use super::prior::PriorLearning;
use super::{Algo, MethodConfig, RewardForm};
use crate::error::Result;
use crate::rl::SkillPrior;

/// Ess-InfoGAIL's settings (the authors' defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EssInfoGailConfig {
    /// Discriminator-logit reward transform.
    pub reward: RewardForm,
    /// Weight of the env's own (mode-independent) training reward.
    pub task_reward_coef: f32,
    /// Learnable Gumbel-softmax `p(c)` (false: fixed uniform one-hot codes, Ess-InfoGAIL\GS).
    pub learnable_prior: bool,
    /// Gumbel-softmax temperature τ.
    pub gumbel_tau: f32,
    /// Straight-through codes (the default): the policy gets the one-hot
    /// argmax of each Gumbel-softmax sample (the kind of code it is evaluated
    /// with) and `p(c)` learns through the soft sample. Off: the soft sample
    /// itself (the authors' code; the specs of the paper's tables pin it).
    /// Why: where only the code names the goal (Pusher), a policy trained on
    /// soft codes blends goals (docs/results-gumbel-hard.md).
    pub gumbel_hard: bool,
    /// Adam learning rate of the skill-distribution logits θ.
    pub prior_lr: f32,
    /// Train `p(c)` through the policy input in the first PPO epoch only (the authors' choice).
    pub prior_first_epoch_only: bool,
    /// Also train `p(c)` on the RIM prior term (the paper's eq. 9; see the module docs).
    pub prior_from_rim: bool,
    /// Share of rollout episodes whose code is drawn from the uniform `p(c)`
    /// instead of the learned one, in [0, 1) (0: the paper's). Their rows
    /// give rare skills more PPO data; the discriminator weights policy rows
    /// back to the learned mixture and `p(c)` learns from the others only
    /// ([`crate::rl::LatentSpace::uniform_mix`]).
    pub uniform_mix: f32,
    /// Weight each policy row of code `j` in `D`'s loss by `p̄(j) / q(j)`:
    /// `p̄` is `Q^c`'s mean posterior on the unlabeled expert rows (the
    /// estimated share of each mode in the demonstrations), `q` the share of
    /// code `j` in the rollout. Why: `D` compares the policy's mixture with
    /// the demonstrations'; where the learned `p(c)` gives a rare mode three
    /// times its share (Walker2d balance: 0.12 against 0.04), that mode's
    /// behaviour is over-represented on the policy side and `D` learns to
    /// call it fake. Off (the paper's): rows weigh 1, or `p/q` with `uniform_mix`.
    pub encoder_code_weights: bool,
    /// The largest of those weights (1: only codes the rollout
    /// over-represents are weighted down).
    pub encoder_code_weight_max: f32,
    /// Width of the shifting variable ε.
    pub eps_dim: usize,
    /// Weight of the `Q^ε` L1 regression on policy data.
    pub eps_coef: f32,
    /// Weight of `-|Q^ε(s,a) - ε|` in the reward.
    pub eps_reward_coef: f32,
    /// λ of `log Q^c(c|s,a)` in the reward (L_IS²).
    pub info_reward_coef: f32,
    /// Weight of the supervised cross-entropy of `Q^c` on labeled expert data (L_IS¹).
    pub qc_labeled_coef: f32,
    /// Weight of the cross-entropy of `Q^c` on policy data with its code (0: the authors').
    pub qc_policy_coef: f32,
    /// RIM on unlabeled expert data (all weights zero: off, Ess-InfoGAIL\RIM).
    pub rim: RimWeights,
    /// Iteration at which the RIM weights start ramping up from 0.
    pub rim_ramp_start: usize,
    /// Iterations over which they reach full weight.
    pub rim_ramp_len: usize,
    /// Discriminator settings.
    pub disc: DiscConfig,
}

impl Default for EssInfoGailConfig {
    fn default() -> Self {
        EssInfoGailConfig {
            reward: RewardForm::NegLogOneMinusD,
            task_reward_coef: 0.005,
            learnable_prior: true,
            gumbel_tau: 0.1,
            gumbel_hard: true,
            prior_lr: 1e-2,
            prior_first_epoch_only: true,
            prior_from_rim: true,
            uniform_mix: 0.0,
            encoder_code_weights: false,
            encoder_code_weight_max: crate::rl::latent::MAX_CODE_WEIGHT,
            eps_dim: 1,
            eps_coef: 1.0,
            eps_reward_coef: 0.1,
            info_reward_coef: 0.1,
            qc_labeled_coef: 1.0,
            qc_policy_coef: 0.0,
            rim: RimWeights::default(),
            rim_ramp_start: 20,
            rim_ramp_len: 50,
            disc: DiscConfig::default(),
        }
    }
}

/// Ess-InfoGAIL\GS: the skill code is a one-hot sample of a fixed uniform `p(c)`.
pub fn config_no_gs() -> EssInfoGailConfig {
    EssInfoGailConfig {
        learnable_prior: false,
        // fixed one-hot codes: nothing to pass straight through
        gumbel_hard: false,
        ..Default::default()
    }
}

/// Ess-InfoGAIL\RIM: no RIM term.
pub fn config_no_rim() -> EssInfoGailConfig {
    EssInfoGailConfig {
        rim: RimWeights::OFF,
        ..Default::default()
    }
}

impl EssInfoGailConfig {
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

impl MethodConfig for EssInfoGailConfig {
    fn validate(&self) -> Result<()> {
        positive("method.gumbel_tau", self.gumbel_tau as f64)?;
        positive("method.prior_lr", self.prior_lr as f64)?;
        if !(0.0..1.0).contains(&self.uniform_mix) {
            return Err(crate::error::Error::config(
                "method.uniform_mix",
                format!("{}: must be in [0, 1)", self.uniform_mix),
            ));
        }
        positive(
            "method.encoder_code_weight_max",
            self.encoder_code_weight_max as f64,
        )?;
        weights(&[
            ("task_reward_coef", self.task_reward_coef),
            ("eps_coef", self.eps_coef),
            ("eps_reward_coef", self.eps_reward_coef),
            ("info_reward_coef", self.info_reward_coef),
            ("qc_labeled_coef", self.qc_labeled_coef),
            ("qc_policy_coef", self.qc_policy_coef),
            ("rim.cond_entropy", self.rim.cond_entropy),
            ("rim.marginal", self.rim.marginal),
            ("rim.prior", self.rim.prior),
        ])?;
        self.disc.validate()
    }
    fn into_algo(self) -> Algo {
        Algo::Adversarial(Box::new(EssInfoGail { cfg: self }))
    }
}

/// Ess-InfoGAIL on the shared loop.
pub struct EssInfoGail {
    cfg: EssInfoGailConfig,
}

impl Method for EssInfoGail {
    fn parts(&self) -> Parts {
        let c = &self.cfg;
        Parts {
            skill_prior: if c.learnable_prior {
                SkillPrior::Gumbel
            } else {
                SkillPrior::Uniform
            },
            gumbel_tau: c.gumbel_tau,
            gumbel_hard: c.gumbel_hard,
            eps_dim: c.eps_dim,
            qc_head: true,
            labels: if c.qc_labeled_coef > 0.0 {
                Labels::LabeledSplit
            } else {
                Labels::None
            },
            labeled_batch: c.qc_labeled_coef > 0.0,
            uniform_mix: if c.learnable_prior {
                c.uniform_mix
            } else {
                0.0
            },
            encoder_code_weights: c.encoder_code_weights.then_some(c.encoder_code_weight_max),
            ..Parts::GAIL
        }
    }
    fn disc(&self) -> &DiscConfig {
        &self.cfg.disc
    }
    fn disc_losses(&mut self, s: &mut DiscStep) {
        let c = &self.cfg;
        s.gan(1.0);
        if c.eps_dim > 0 {
            s.eps_regression(c.eps_coef);
        }
        if c.qc_policy_coef > 0.0 {
            s.qc_posterior(c.qc_policy_coef);
        }
        if c.qc_labeled_coef > 0.0 {
            s.qc_supervised(c.qc_labeled_coef);
        }
        let rim = c.rim.scaled(c.rim_ramp(s.it));
        if rim.is_on() {
            s.rim(rim);
        }
        s.gradient_penalty();
    }
    fn reward(&self, h: &RowHeads) -> f32 {
        let c = &self.cfg;
        h.reward(
            c.reward,
            c.task_reward_coef,
            c.info_reward_coef,
            if c.eps_dim > 0 {
                c.eps_reward_coef
            } else {
                0.0
            },
        )
    }
    fn prior(&self, it: usize) -> Option<PriorLearning> {
        let c = &self.cfg;
        c.learnable_prior.then(|| PriorLearning {
            lr: c.prior_lr,
            first_epoch_only: c.prior_first_epoch_only,
            rim_weight: (c.prior_from_rim && c.rim.prior != 0.0)
                .then(|| c.rim.prior * c.rim_ramp(it)),
        })
    }
}
