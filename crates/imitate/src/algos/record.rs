//! What a run reports: one [`IterRecord`] per iteration (a row of
//! `metrics.csv`, columns defined once in [`IterRecord::row`]) and the
//! [`TrainSummary`] of the whole run (`summary.json`).

use serde::{Deserialize, Serialize};

use crate::metrics::{BehaviourClassifier, EvalResult};
use crate::rl::ppo::PpoStats;

/// Declares [`DiscStats`] once: its fields, their `disc/*` columns and their
/// averaging over the updates of an iteration.
macro_rules! disc_stats {
    ($($(#[$doc:meta])* $field:ident),* $(,)?) => {
        /// Discriminator diagnostics of one iteration (means over its updates);
        /// a method leaves at 0 what it does not compute.
        #[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
        pub struct DiscStats {
            $($(#[$doc])* pub $field: f32,)*
        }

        impl DiscStats {
            /// `(column, value)` pairs, in `metrics.csv` order.
            pub fn columns(&self) -> Vec<(&'static str, f64)> {
                vec![$((concat!("disc/", stringify!($field)), self.$field as f64)),*]
            }
            /// Sums over `updates` steps -> means.
            pub fn average(&mut self, updates: usize) {
                let u = updates.max(1) as f32;
                $(self.$field /= u;)*
            }
        }
    };
}

disc_stats! {
    /// `mean(BCE_policy, BCE_expert)`.
    gan_loss,
    /// Fraction of policy pairs with `D < 0.5`.
    acc_policy,
    /// Fraction of expert pairs with `D > 0.5`.
    acc_expert,
    /// Accuracy of `Q^c` (Triple-GAIL: of the selector) on the labeled batch.
    qc_labeled_acc,
    /// Accuracy of `Q^c` (Triple-GAIL: of the selector) on policy pairs w.r.t. their code.
    qc_policy_acc,
    /// L1 error of `Q^ε` on policy pairs.
    eps_l1,
    /// Mean conditional entropy of `Q^c` on unlabeled expert pairs.
    rim_cond_entropy,
    /// Gradient-penalty estimate.
    grad_penalty,
    /// InfoNCE loss of `Q^c` between expert pairs and their noisy copies.
    contrastive,
    /// Triple-GAIL: the selector's adversarial term `Σ_c C log(1 − D)`.
    selector_adversarial,
}

/// One iteration's record (also a row of `metrics.csv`). Behaviour cloning
/// fills `bc_mse` and leaves the adversarial fields at 0; an iteration of it
/// is an epoch over the training rows.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct IterRecord {
    /// Iteration index (from 0).
    pub iteration: usize,
    /// Env steps so far.
    pub env_steps: usize,
    /// Seconds since the start of training.
    pub wall_s: f64,
    /// Mean PPO reward per step.
    pub reward_mean: f32,
    /// Mean mode-specific evaluation reward per step of the training rollout.
    pub rollout_eval_reward: f32,
    /// Discriminator diagnostics.
    pub disc: DiscStats,
    /// PPO diagnostics.
    pub ppo: PpoStats,
    /// Entropy (nats) of `p(c)`.
    pub prior_entropy: f32,
    /// Largest probability of `p(c)`.
    pub prior_max: f32,
    /// Behaviour cloning: mean squared error of the epoch (NaN for other trainers).
    pub bc_mse: f32,
    /// Evaluation, when one ran this iteration.
    pub eval: Option<EvalResult>,
}

impl IterRecord {
    /// Columns for the metrics CSV (NaN where no evaluation ran).
    pub fn row(&self) -> Vec<(&'static str, f64)> {
        let e = self.eval.as_ref();
        let nan = f64::NAN;
        let p = &self.ppo;
        let mut row = vec![
            ("iteration", self.iteration as f64),
            ("env_steps", self.env_steps as f64),
            ("wall_s", self.wall_s),
            ("reward/mean", self.reward_mean as f64),
            ("rollout/eval_reward", self.rollout_eval_reward as f64),
        ];
        row.extend(self.disc.columns());
        row.extend([
            ("ppo/policy_loss", p.policy_loss as f64),
            ("ppo/value_loss", p.value_loss as f64),
            ("ppo/entropy", p.entropy as f64),
            ("ppo/approx_kl", p.approx_kl as f64),
            ("ppo/clip_frac", p.clip_frac as f64),
            ("ppo/explained_variance", p.explained_variance as f64),
            ("ppo/lr", p.policy_lr as f64),
            ("prior/entropy", self.prior_entropy as f64),
            ("prior/max", self.prior_max as f64),
            ("eval/nmi", e.map_or(nan, |e| e.nmi)),
            ("eval/ent", e.map_or(nan, |e| e.ent)),
            ("eval/task_reward", e.map_or(nan, |e| e.task_reward)),
            ("bc/mse", self.bc_mse as f64),
        ]);
        row
    }

    /// Sets the `p(c)` columns from the probabilities.
    pub fn set_prior(&mut self, probs: &[f32]) {
        self.prior_entropy = -probs
            .iter()
            .filter(|&&p| p > 0.0)
            .map(|p| p * p.ln())
            .sum::<f32>();
        self.prior_max = probs.iter().cloned().fold(0.0, f32::max);
    }
}

/// Seconds per phase of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PhaseTimes {
    /// Collecting rollouts.
    pub rollout_s: f64,
    /// Discriminator updates and rewards.
    pub disc_s: f64,
    /// PPO updates (behaviour cloning: its epochs).
    pub ppo_s: f64,
}

/// JSON writes NaN as `null`; read it back as NaN.
fn nan_f64<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// See [`nan_f64`].
fn nan_f32<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    Ok(Option::<f32>::deserialize(d)?.unwrap_or(f32::NAN))
}

/// The final record of a run (`summary.json`). Numbers that were not measured
/// (a run without evaluation) are NaN, written as `null`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrainSummary {
    /// Method.
    pub algo: String,
    /// Environment.
    pub env: String,
    /// Env steps trained.
    pub env_steps: usize,
    /// Iterations (behaviour cloning: epochs).
    pub iterations: usize,
    /// Wall-clock seconds of the training call (`algos::train`): its setup, every
    /// iteration and evaluation, up to the final checkpoint (not included); the
    /// behaviour classifier and the demonstrations are made before and not counted.
    #[serde(deserialize_with = "nan_f64")]
    pub wall_s: f64,
    /// `env_steps / wall_s`.
    #[serde(deserialize_with = "nan_f64")]
    pub env_steps_per_s: f64,
    /// Seconds spent collecting rollouts.
    #[serde(deserialize_with = "nan_f64")]
    pub rollout_s: f64,
    /// Seconds spent on discriminator updates and rewards.
    #[serde(deserialize_with = "nan_f64")]
    pub disc_s: f64,
    /// Seconds spent on PPO updates (behaviour cloning: on its epochs).
    #[serde(deserialize_with = "nan_f64")]
    pub ppo_s: f64,
    /// Seconds spent evaluating.
    #[serde(deserialize_with = "nan_f64")]
    pub eval_s: f64,
    /// Held-out accuracy of the behaviour classifier.
    #[serde(deserialize_with = "nan_f32")]
    pub classifier_accuracy: f32,
    /// NMI / ENT of the classifier on held-out *expert* data: the ceiling of the metrics.
    #[serde(deserialize_with = "nan_f64")]
    pub expert_nmi: f64,
    /// See `expert_nmi`.
    #[serde(deserialize_with = "nan_f64")]
    pub expert_ent: f64,
    /// Final `p(c)`.
    pub prior: Vec<f32>,
    /// Balanced accuracy of the final `Q^c` head on the expert pool without
    /// labels (the unlabeled and held-back splits: `per_mode` rows of every
    /// mode), against the true modes, code `j` taken as mode `j`: the mean of
    /// [`qc_accuracy_per_mode`](Self::qc_accuracy_per_mode) over the modes
    /// present, the paper's Fig. 6 measure. Balanced because the held-back
    /// split alone holds only what the imbalance removed (nothing of the
    /// largest mode) and the unlabeled split alone is dominated by it. The
    /// labeled rows are left out; the unlabeled ones reached `Q^c` without
    /// their modes only. `None` for methods without an unconditional `Q^c`.
    pub qc_expert_accuracy: Option<f64>,
    /// `Q^c`'s accuracy on each mode's rows of that pool (`null` for a mode
    /// without rows).
    pub qc_accuracy_per_mode: Option<Vec<Option<f64>>>,
    /// Final evaluation.
    pub eval: Option<EvalResult>,
}

impl TrainSummary {
    /// The summary's fixed part: who trained on what, and the classifier's own scores.
    pub fn start(algo: &str, env: &str, classifier: Option<&BehaviourClassifier>) -> Self {
        TrainSummary {
            algo: algo.to_string(),
            env: env.to_string(),
            classifier_accuracy: classifier.map_or(f32::NAN, |c| c.heldout_accuracy),
            expert_nmi: classifier.map_or(f64::NAN, |c| crate::metrics::nmi(&c.heldout_confusion)),
            expert_ent: classifier.map_or(f64::NAN, |c| crate::metrics::ent(&c.heldout_confusion)),
            ..Default::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_summary_with_unmeasured_figures_reads_back() {
        // NaN is written as `null` and a mode without expert rows has no Q^c
        // accuracy: both must read back, or a report could not parse the run.
        let s = TrainSummary {
            algo: "ess-infogail".into(),
            qc_expert_accuracy: Some(0.75),
            qc_accuracy_per_mode: Some(vec![Some(0.5), None, Some(1.0)]),
            wall_s: f64::NAN,
            ..Default::default()
        };
        let json = serde_json::to_string(&s).unwrap();
        assert!(json.contains("[0.5,null,1.0]"), "{json}");
        let back: TrainSummary = serde_json::from_str(&json).unwrap();
        assert_eq!(back.qc_accuracy_per_mode, s.qc_accuracy_per_mode);
        assert!(back.wall_s.is_nan());
    }
}
