//! # imitate
//!
//! Multi-modal adversarial imitation learning: GAIL and its latent-code
//! relatives (InfoGAIL, Ess-InfoGAIL, ...) on a small, fast MLP engine.
//!
//! The modules follow the nouns of the Ess-InfoGAIL paper: [`env`] (tasks with
//! behaviour modes), [`data`] (demonstrations), [`nn`] (networks), [`rl`]
//! (PPO), and [`experiment`] (configs and run directories).

pub mod algos;
pub mod data;
pub mod env;
pub mod error;
pub mod experiment;
pub mod metrics;
pub mod nn;
pub mod par;
pub mod rl;
pub mod rng;

pub use error::{Error, Result};
