//! What a method supplies to the shared adversarial loop.
//!
//! The loop ([`super::adversarial`]) owns everything the methods share: the
//! policy and PPO, the discriminator body and its heads, the expert rows, the
//! latent codes, evaluation and checkpoints. A method is a type implementing
//! [`Method`]:
//!
//! - [`Method::parts`]: which parts of the shared model it uses (the skill
//!   prior, the `Q^c` / `Q^ε` heads, a code-conditioned discriminator, which
//!   labels it needs);
//! - [`Method::disc_losses`]: its discriminator/encoder losses for one update,
//!   composed from the terms of [`DiscStep`] (and its own);
//! - [`Method::reward`]: the policy's reward from the heads' outputs;
//! - optionally [`Method::prior`] (how a learnable `p(c)` learns), and
//!   [`Method::build`] / [`Method::save_into`] / [`Method::load_from`] for
//!   networks of its own (Triple-GAIL's selector).

use super::config::DiscConfig;
use super::disc_step::DiscStep;
use super::losses::RewardForm;
use super::prior::PriorLearning;
use crate::error::Result;
use crate::nn::TensorStore;
use crate::rl::SkillPrior;
use crate::rng::Rng;

/// Which expert labels a method reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Labels {
    /// None: the method never sees a label.
    None,
    /// The small labeled split (split 1).
    LabeledSplit,
    /// The ground-truth mode of every expert row (fully labeled baselines).
    AllRows,
}

/// The expert rows on the discriminator's "real" side.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RealSide {
    /// The unlabeled split (every method but Triple-GAIL).
    Unlabeled,
    /// The labeled set with its labels; the unlabeled split is kept for a
    /// selector to label (Triple-GAIL).
    Labeled,
}

/// The parts of the shared model a method uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Parts {
    /// How the skill code is drawn.
    pub skill_prior: SkillPrior,
    /// Gumbel-softmax temperature τ (read with [`SkillPrior::Gumbel`] only).
    pub gumbel_tau: f32,
    /// The policy sees the one-hot argmax of each Gumbel-softmax sample, and
    /// `p(c)` learns through the soft sample (straight-through; see
    /// [`crate::rl::LatentSpace::straight_through`]).
    pub gumbel_hard: bool,
    /// Width of the shifting variable ε and of the `Q^ε` head (0: none).
    pub eps_dim: usize,
    /// A `Q^c` head (K skill logits) on the discriminator body.
    pub qc_head: bool,
    /// The discriminator reads `[s, a, one-hot c]`.
    pub conditional: bool,
    /// The labels the method reads.
    pub labels: Labels,
    /// Every discriminator update also draws a batch of labeled expert rows.
    pub labeled_batch: bool,
    /// `D`'s real side.
    pub real_side: RealSide,
    /// λ_H, an entropy bonus of the policy added to `ppo.entropy_coef`.
    pub entropy_bonus: f32,
    /// Share of episodes whose code comes from the uniform `p(c)` instead of
    /// the learned one ([`crate::rl::LatentSpace::uniform_mix`]).
    pub uniform_mix: f32,
    /// `D` weighs policy rows by the encoder's estimate of the
    /// demonstrations' code shares over the rollout's, at most this (see
    /// [`super::ess_infogail::EssInfoGailConfig::encoder_code_weights`]).
    pub encoder_code_weights: Option<f32>,
}

impl Parts {
    /// GAIL's parts: a uniform, unrewarded one-hot code and the `D` head only.
    pub const GAIL: Parts = Parts {
        skill_prior: SkillPrior::Uniform,
        gumbel_tau: 0.1,
        gumbel_hard: false,
        eps_dim: 0,
        qc_head: false,
        conditional: false,
        labels: Labels::None,
        labeled_batch: false,
        real_side: RealSide::Unlabeled,
        entropy_bonus: 0.0,
        uniform_mix: 0.0,
        encoder_code_weights: None,
    };
}

/// The heads' outputs on one policy row, for its reward.
#[derive(Clone, Copy, Debug)]
pub struct RowHeads {
    /// `D`'s logit.
    pub d: f32,
    /// `log Q^c(c|s,a)` of the row's own code (0 without the head).
    pub log_qc: f32,
    /// `Σ_j |Q^ε(s,a)_j − ε_j|` (0 without the head).
    pub eps_error: f32,
    /// The env's own (mode-independent) training reward.
    pub env_reward: f32,
}

impl RowHeads {
    /// The reward every method here combines from:
    /// `form(D) + task·r_env + info·log Q^c(c|s,a) − eps·Σ|Q^ε(s,a) − ε|`,
    /// where a term of weight 0 is left out.
    pub fn reward(&self, form: RewardForm, task: f32, info: f32, eps: f32) -> f32 {
        let mut r = form.reward(self.d) + task * self.env_reward;
        if info > 0.0 {
            r += info * self.log_qc;
        }
        if eps > 0.0 {
            r -= eps * self.eps_error;
        }
        r
    }
}

/// A method on the shared adversarial loop.
pub trait Method: Send {
    /// The parts of the shared model it uses.
    fn parts(&self) -> Parts;
    /// Its discriminator settings.
    fn disc(&self) -> &DiscConfig;
    /// Builds networks of its own, after the shared ones and from the same
    /// random stream; `pair_dim = obs + act`, `k` skills.
    fn build(&mut self, _pair_dim: usize, _k: usize, _rng: &mut Rng) -> Result<()> {
        Ok(())
    }
    /// The losses of one discriminator update: add head gradients to `s.dd` /
    /// `s.dqc` / `s.dqe` and extra passes' parameter gradients to `s.grads`.
    fn disc_losses(&mut self, s: &mut DiscStep);
    /// The reward of one policy row.
    fn reward(&self, h: &RowHeads) -> f32;
    /// How a learnable `p(c)` learns at iteration `it` (`None`: it stays as initialised).
    fn prior(&self, _it: usize) -> Option<PriorLearning> {
        None
    }
    /// Adds its own tensors to a checkpoint.
    fn save_into(&self, _store: &mut TensorStore) {}
    /// Restores what [`Method::save_into`] wrote.
    fn load_from(&mut self, _store: &TensorStore) -> Result<()> {
        Ok(())
    }
    /// Adds the state of its own optimisers, for resuming.
    fn save_optimizers(&self, _store: &mut TensorStore) {}
    /// Restores what [`Method::save_optimizers`] wrote.
    fn load_optimizers(&mut self, _store: &TensorStore) -> Result<()> {
        Ok(())
    }
}
