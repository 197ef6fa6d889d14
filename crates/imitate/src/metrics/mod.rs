//! The paper's evaluation: a behaviour classifier pre-trained on balanced
//! expert data, NMI and ENT of the code-by-mode count matrix, and the per-mode
//! task reward.

pub mod classifier;
pub mod cluster;
pub mod eval;
pub mod paper;

pub use classifier::{BehaviourClassifier, ClassifierConfig};
pub use cluster::{ent, ent_paper, nmi};
pub use eval::{
    evaluate, mode_returns, normalized, EvalConfig, EvalResult, EvalRollouts, MetricProtocol,
    References,
};
