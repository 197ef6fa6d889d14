//! Reinforcement learning: a Gaussian policy, rollouts with per-episode latent
//! codes, and PPO with GAE.

pub mod expert;
pub mod normalize;
pub mod policy;
pub mod ppo;
pub mod rollout;
pub mod sanity;

pub use policy::{GaussianPolicy, PolicyConfig, Squash};
pub use ppo::{Ppo, PpoConfig, PpoStats};
pub use rollout::{LatentSource, NoLatent, Rollout};
