//! Behaviour cloning: the cheap supervised reference.
//!
//! The policy's mean is regressed onto the expert's actions (in the
//! pre-squash space, `atanh(a)` for a tanh policy, so that the deterministic
//! policy reproduces the expert's action), with no environment interaction.
//! - `bc` (per mode): trained on the small labeled set, the code input is the
//!   one-hot label, so code `j` imitates mode `j`.
//! - `bc-unconditional`: trained on all unlabeled and labeled expert rows with
//!   a random one-hot code that carries no information, so the evaluation's
//!   codes all give the same behaviour.

use rand::seq::SliceRandom;
use rand::Rng as _;
use serde::{Deserialize, Serialize};

use super::trainer::{Learner, Progress, TrainConfig, TrainSummary};
use crate::data::{DemoSet, Split};
use crate::env::Env;
use crate::error::{Error, Result};
use crate::experiment::RunDir;
use crate::metrics::{evaluate, BehaviourClassifier};
use crate::nn::{loss::mse, Adam, AdamConfig, MlpCache};
use crate::rl::policy::Squash;
use crate::rl::LatentSource;
use crate::rng::{child_seed, seeded};

/// Behaviour-cloning settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BcConfig {
    /// Condition on the label and train on the labeled set (false: all expert rows, no label).
    pub per_mode: bool,
    /// Passes over the training rows.
    pub epochs: usize,
    /// Minibatch size.
    pub batch: usize,
    /// Adam learning rate.
    pub lr: f32,
}

impl Default for BcConfig {
    fn default() -> Self {
        BcConfig {
            per_mode: true,
            epochs: 200,
            batch: 256,
            lr: 1e-3,
        }
    }
}

/// Trains the policy by behaviour cloning and evaluates it like the adversarial methods.
pub fn train_bc(
    cfg: &TrainConfig,
    make_env: &dyn Fn() -> Result<Box<dyn Env>>,
    demos: &DemoSet,
    mut classifier: Option<&mut BehaviourClassifier>,
    mut run: Option<&mut RunDir>,
    progress: &mut dyn FnMut(&Progress),
) -> Result<(TrainSummary, Learner)> {
    let start = std::time::Instant::now();
    let bc = &cfg.method.bc;
    if bc.epochs == 0 || bc.batch == 0 {
        return Err(Error::config(
            "method.bc",
            "epochs and batch must be at least 1",
        ));
    }
    let spec = make_env()?.spec().clone();
    demos.check_env(std::path::Path::new("<demonstrations>"), &spec)?;
    let mut rng = seeded(cfg.seed);
    let mut learner = Learner::new(cfg, spec.obs_dim, spec.act_dim, spec.num_modes, &mut rng)?;
    let rows = if bc.per_mode {
        demos.data.of_split(Split::Labeled)
    } else {
        let idx: Vec<usize> = (0..demos.data.len())
            .filter(|&i| demos.data.split[i] != Split::HeldBack as u8)
            .collect();
        demos.data.select(&idx)
    };
    if rows.is_empty() {
        return Err(Error::config(
            "demos",
            format!(
                "`{}` has no training rows (per_mode needs labeled rows)",
                cfg.algo
            ),
        ));
    }
    let (d, a, k) = (spec.obs_dim, spec.act_dim, learner.latent.k);
    let ld = learner.latent.dim();
    let inp = d + ld;
    // Targets in the pre-squash space of the policy.
    let target: Vec<f32> = rows
        .actions
        .iter()
        .map(|&x| match learner.ppo.policy.squash {
            Squash::Tanh => x.clamp(-0.999, 0.999).atanh(),
            Squash::Clip => x,
        })
        .collect();
    let mut opt = Adam::new(AdamConfig::lr(bc.lr), learner.ppo.policy.net.num_params());
    let mut cache = MlpCache::default();
    let mut grads = learner.ppo.policy.net.zero_grads();
    let mut order: Vec<usize> = (0..rows.len()).collect();
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for epoch in 0..bc.epochs {
        order.shuffle(&mut rng);
        let mut total = 0.0;
        let mut n_mb = 0;
        for chunk in order.chunks(bc.batch) {
            x.clear();
            y.clear();
            for &i in chunk {
                x.extend_from_slice(&rows.obs[i * d..(i + 1) * d]);
                let code = if bc.per_mode {
                    rows.label[i] as usize
                } else {
                    rng.gen_range(0..k.max(1))
                };
                x.extend((0..ld).map(|j| if j < k && j == code { 1.0 } else { 0.0 }));
                y.extend_from_slice(&target[i * a..(i + 1) * a]);
            }
            debug_assert_eq!(x.len(), chunk.len() * inp);
            // [m, obs + latent] -> mean [m, act]
            let mean = learner
                .ppo
                .policy
                .net
                .forward(&x, chunk.len(), &mut cache)
                .to_vec();
            let mut dy = vec![0.0; mean.len()];
            total += mse(&mean, &y, 1.0, &mut dy);
            n_mb += 1;
            grads.fill(0.0);
            learner
                .ppo
                .policy
                .net
                .backward(&mut cache, &dy, &mut grads, None);
            opt.step(&mut learner.ppo.policy.net.params, &grads);
        }
        let last = epoch + 1 == bc.epochs;
        let eval = match (&mut classifier, last) {
            (Some(c), true) => Some(evaluate(
                make_env,
                &mut learner.ppo.policy,
                &learner.latent,
                c,
                &cfg.eval,
                child_seed(cfg.seed, 2),
                None,
            )?),
            _ => None,
        };
        let rec = super::trainer::IterRecord {
            iteration: epoch,
            wall_s: start.elapsed().as_secs_f64(),
            eval,
            ..Default::default()
        };
        if let Some(rd) = run.as_deref_mut() {
            rd.log(&[
                ("epoch", epoch as f64),
                ("bc/mse", (total / n_mb as f32) as f64),
                ("wall_s", rec.wall_s),
            ])?;
        }
        progress(&Progress {
            record: &rec,
            iterations: bc.epochs,
        });
        if last {
            let mut summary = TrainSummary {
                iterations: bc.epochs,
                wall_s: start.elapsed().as_secs_f64(),
                prior: learner.latent.probs(),
                eval: rec.eval.clone(),
                ..TrainSummary::start(cfg, &spec.id, classifier.as_deref())
            };
            summary.ppo_s = summary.wall_s;
            if let Some(rd) = run.as_deref_mut() {
                learner.to_store(cfg).save(&rd.checkpoint("final"))?;
                rd.write_summary(&summary)?;
            }
            return Ok((summary, learner));
        }
    }
    unreachable!("bc.epochs is validated to be at least 1")
}
