//! # imitate
//!
//! Multi-modal adversarial imitation learning: GAIL and its latent-code
//! relatives (InfoGAIL, Ess-InfoGAIL, ...) on a small, fast MLP engine.
//!
//! The modules follow the nouns of the Ess-InfoGAIL paper: [`env`](mod@env) (tasks with
//! behaviour modes), [`data`] (demonstrations), [`nn`] (networks), [`rl`]
//! (latent codes, rollouts, PPO), [`algos`] (the methods, their shared loop and
//! the run's config schema), [`metrics`] (the paper's evaluation) and
//! [`experiment`] (run directories and strict settings trees) and [`sweep`]
//! (grids of runs).
//!
//! Layers import downwards only: `files`, `experiment` < `nn`, `env`, `data`
//! < `rl` < `metrics` < `algos` < `sweep`.

pub mod algos;
pub mod data;
pub mod env;
pub mod error;
pub mod experiment;
pub mod files;
pub mod metrics;
pub mod nn;
pub mod par;
pub mod rl;
pub mod rng;
pub mod sweep;

pub use error::{Error, Result};
