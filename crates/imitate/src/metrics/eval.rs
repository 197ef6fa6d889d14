//! Evaluation of a latent-conditioned policy, as in the paper: for each
//! one-hot code `c = e_j`, reset the env to mode `j`, act deterministically,
//! classify every `(s_{t+1}, a_t)` and fill row `j` of the count matrix; the
//! per-mode task reward is the mean episode return of the mode's own reward.

use serde::{Deserialize, Serialize};

use super::classifier::{features, BehaviourClassifier};
use super::cluster::{ent, nmi};
use crate::algos::latent::LatentSpace;
use crate::env::{Env, VecEnv};
use crate::error::Result;
use crate::rl::{GaussianPolicy, LatentSource, Rollout};
use crate::rng::{child_seed, seeded};

/// How much to roll out per evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EvalConfig {
    /// Env steps per code and repeat (rounded up to whole episodes of the env's length).
    pub steps_per_code: usize,
    /// Independent repeats whose count matrices are summed.
    pub repeats: usize,
    /// Evaluate every this many env steps during training (0: only at the end).
    pub every_env_steps: usize,
    /// Draw the shifting variable ε from U(-1, 1) per episode, as in training.
    /// Off (default): ε = 0, its mean, so that — like the actions — the
    /// evaluation is deterministic for each code.
    pub sample_eps: bool,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            steps_per_code: 1000,
            repeats: 5,
            every_env_steps: 200_000,
            sample_eps: false,
        }
    }
}

/// What an evaluation measured.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EvalResult {
    /// Normalised mutual information between codes and classified modes.
    pub nmi: f64,
    /// Average entropy of the count matrix (lower is better).
    pub ent: f64,
    /// Mean over modes of the mean episode return of the mode's evaluation reward.
    pub task_reward: f64,
    /// Per-mode mean episode return (code j run in mode j).
    pub task_reward_per_mode: Vec<f64>,
    /// `counts[j][y]`: steps of code `j` classified as mode `y`.
    pub counts: Vec<Vec<f64>>,
}

/// The evaluation rollouts, for export.
#[derive(Clone, Debug, Default)]
pub struct EvalRollouts {
    /// Per code: the rollout buffer (obs, actions, latent, eval rewards ...).
    pub per_code: Vec<Rollout>,
    /// Per code: the classified mode of every row.
    pub predicted: Vec<Vec<usize>>,
}

/// Evaluates `policy` with `latent` (its prior is replaced by fixed codes).
pub fn evaluate(
    make_env: &dyn Fn() -> Result<Box<dyn Env>>,
    policy: &mut GaussianPolicy,
    latent: &LatentSpace,
    classifier: &mut BehaviourClassifier,
    cfg: &EvalConfig,
    seed: u64,
    mut keep: Option<&mut EvalRollouts>,
) -> Result<EvalResult> {
    let probe = make_env()?;
    let spec = probe.spec().clone();
    let k = spec.num_modes;
    let n_envs = cfg.steps_per_code.div_ceil(spec.max_steps).max(1);
    let mut counts = vec![vec![0.0; classifier.num_modes()]; k];
    let mut returns = vec![Vec::new(); k];
    for rep in 0..cfg.repeats.max(1) {
        for j in 0..k {
            let envs = (0..n_envs)
                .map(|_| make_env())
                .collect::<Result<Vec<_>>>()?;
            let s = child_seed(seed, (rep * k + j) as u64);
            let mut venv = VecEnv::new(envs, s);
            venv.reset_modes.iter_mut().for_each(|m| *m = Some(j));
            let mut lat = latent.with_fixed_code(j.min(latent.k.max(1) - 1));
            lat.fixed_eps = if cfg.sample_eps { None } else { Some(0.0) };
            let mut rng = seeded(s);
            let mut ro = Rollout::new(
                n_envs,
                spec.max_steps,
                spec.obs_dim,
                spec.act_dim,
                lat.dim(),
            );
            ro.collect(&mut venv, policy, &mut lat, true, &mut rng);
            let x = features(&ro.next_obs, &ro.actions, spec.obs_dim, spec.act_dim);
            let pred = classifier.predict(&x);
            for &y in &pred {
                counts[j][y] += 1.0;
            }
            returns[j].extend(ro.episodes.iter().map(|e| e.eval_return as f64));
            if rep == 0 {
                if let Some(kp) = keep.as_deref_mut() {
                    kp.per_code.push(ro);
                    kp.predicted.push(pred);
                }
            }
        }
    }
    let per_mode: Vec<f64> = returns
        .iter()
        .map(|r| {
            if r.is_empty() {
                f64::NAN
            } else {
                r.iter().sum::<f64>() / r.len() as f64
            }
        })
        .collect();
    Ok(EvalResult {
        nmi: nmi(&counts),
        ent: ent(&counts),
        task_reward: per_mode.iter().sum::<f64>() / k as f64,
        task_reward_per_mode: per_mode,
        counts,
    })
}
