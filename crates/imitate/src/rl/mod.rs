//! Reinforcement learning: a Gaussian policy, the latent codes it is
//! conditioned on (fixed per episode), rollouts, and PPO with GAE.

pub mod action_noise;
pub mod expert;
pub mod latent;
pub mod normalize;
pub mod policy;
pub mod ppo;
pub mod privileged;
pub mod replay;
pub mod rollout;
pub mod sac;
pub mod sanity;

pub use latent::{LatentSpace, SkillPrior};
pub use policy::{GaussianPolicy, PolicyConfig, Squash};
pub use ppo::{Ppo, PpoConfig, PpoStats};
pub use rollout::{LatentSource, NoLatent, Rollout};
