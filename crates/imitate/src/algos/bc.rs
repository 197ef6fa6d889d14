//! Behaviour cloning: the cheap supervised reference.
//!
//! The policy's mean is regressed onto the expert's actions (by default in
//! the pre-squash space, `atanh(a)` for a tanh policy, so that the
//! deterministic policy reproduces the expert's action; with
//! [`BcLoss::Action`] after the tanh), with no environment interaction.
//! - `bc` (per mode): trained on the small labeled set, the code input is the
//!   one-hot label, so code `j` imitates mode `j`.
//! - `bc-unconditional`: trained on all unlabeled and labeled expert rows with
//!   a random one-hot code that carries no information, so the evaluation's
//!   codes all give the same behaviour.
//!
//! An iteration is one epoch over the training rows; the run wrapper
//! evaluates after the last.

use std::time::Instant;

use rand::seq::SliceRandom;
use rand::Rng as _;
use serde::{Deserialize, Serialize};

use super::config::positive;
use super::learner::Learner;
use super::record::{IterRecord, PhaseTimes};
use super::run::Trainer;
use super::{Algo, MethodConfig, TrainConfig};
use crate::data::{DemoSet, Split, Transitions};
use crate::env::EnvSpec;
use crate::error::ensure_finite;
use crate::error::Result;
use crate::nn::loss::{mse, squashed_mse};
use crate::nn::TensorStore;
use crate::nn::{Adam, AdamConfig, MlpCache};
use crate::rl::policy::Squash;
use crate::rl::LatentSource;
use crate::rng::{seeded, Rng};

/// Behaviour-cloning settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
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

/// The space behaviour cloning regresses the policy's mean in
/// (`TrainConfig::bc_loss`, for `bc` and for an adversarial training's cloning).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BcLoss {
    /// The mean against `atanh(a)` (the clipped expert action): the
    /// deterministic policy then reproduces the expert's action.
    #[default]
    PreSquash,
    /// `tanh(mean)` against `a` ([`crate::nn::loss::squashed_mse`]): an
    /// error is weighed by what it changes in the action, so actions at the
    /// box's edge do not dominate the fit. For a clipping policy the same
    /// as `pre-squash`.
    Action,
}

/// `bc-unconditional`'s settings.
pub fn config_unconditional() -> BcConfig {
    BcConfig {
        per_mode: false,
        ..Default::default()
    }
}

impl MethodConfig for BcConfig {
    fn validate(&self) -> Result<()> {
        positive("method.epochs", self.epochs as f64)?;
        positive("method.batch", self.batch as f64)?;
        positive("method.lr", self.lr as f64)
    }
    fn into_algo(self) -> Algo {
        Algo::Bc(self)
    }
}

/// Behaviour cloning as a [`Trainer`].
pub struct BcTrainer {
    cfg: BcConfig,
    learner: Learner,
    cloning: Cloning,
    rng: Rng,
}

/// Regression of a policy's mean onto expert actions, an epoch at a time:
/// `bc`'s training, and the head start of an adversarial one
/// ([`pretrain`]).
pub struct Cloning {
    rows: Transitions,
    /// `[n, act]` targets: in the pre-squash space of the policy, or with
    /// `squashed` the actions.
    target: Vec<f32>,
    /// The error is taken after the policy's tanh ([`BcLoss::Action`]).
    squashed: bool,
    /// A row's code is its label where it has one (else drawn at random).
    use_labels: bool,
    batch: usize,
    opt: Adam,
    cache: MlpCache,
    grads: Vec<f32>,
    order: Vec<usize>,
    /// Row indices per code (labels ≥ 0 one group each, unlabeled rows one
    /// more) when [`Cloning::steps`] draws codes equally; empty otherwise.
    groups: Vec<Vec<usize>>,
}

impl Cloning {
    /// Cloning of `rows` into `policy`, Adam at `lr` on minibatches of
    /// `batch`, the error taken in `loss`'s space.
    pub fn new(
        rows: Transitions,
        policy: &crate::rl::GaussianPolicy,
        use_labels: bool,
        batch: usize,
        lr: f32,
        loss: BcLoss,
    ) -> Self {
        let squashed = loss == BcLoss::Action && policy.squash == Squash::Tanh;
        let target = rows
            .actions
            .iter()
            .map(|&x| match policy.squash {
                Squash::Tanh if !squashed => x.clamp(-0.999, 0.999).atanh(),
                Squash::Tanh | Squash::Clip => x,
            })
            .collect();
        let net = &policy.net;
        Cloning {
            opt: Adam::new(AdamConfig::lr(lr), net.num_params()),
            grads: net.zero_grads(),
            order: (0..rows.len()).collect(),
            rows,
            target,
            squashed,
            use_labels,
            batch,
            cache: MlpCache::default(),
            groups: Vec::new(),
        }
    }

    /// [`Cloning::steps`] then draws a group (one per label, the unlabeled
    /// rows one more) uniformly, then a row of it. Why: with imbalanced
    /// demonstrations a rare mode's code otherwise gets 4% of the steps.
    pub fn balanced(mut self) -> Self {
        let mut by_label: std::collections::BTreeMap<i64, Vec<usize>> = Default::default();
        for (i, &y) in self.rows.label.iter().enumerate() {
            by_label.entry(y.max(-1)).or_default().push(i);
        }
        self.groups = by_label.into_values().collect();
        self
    }

    /// One pass over the rows in a fresh random order; the mean squared error.
    /// `latent`: the policy's latent space (one-hot code, ε at 0).
    pub fn epoch(
        &mut self,
        policy: &mut crate::rl::GaussianPolicy,
        latent: &crate::rl::LatentSpace,
        rng: &mut Rng,
    ) -> f32 {
        self.order.shuffle(rng);
        let order = std::mem::take(&mut self.order);
        let (mut total, mut n_mb) = (0.0, 0);
        for chunk in order.chunks(self.batch) {
            total += self.minibatch(policy, latent, chunk, rng);
            n_mb += 1;
        }
        self.order = order;
        total / n_mb.max(1) as f32
    }

    /// Sets the cloning's Adam rate (a [`crate::rl::ppo::LrAnneal`] moves it).
    pub fn set_lr(&mut self, lr: f32) {
        self.opt.config.lr = lr;
    }

    /// `n` minibatches of rows drawn uniformly (with replacement; per group
    /// with [`Cloning::balanced`]); their mean
    /// squared error. Why: during an adversarial training (`TrainConfig::bc_steps`)
    /// a few steps per iteration keep each code near its demonstrations.
    pub fn steps(
        &mut self,
        policy: &mut crate::rl::GaussianPolicy,
        latent: &crate::rl::LatentSpace,
        n: usize,
        rng: &mut Rng,
    ) -> f32 {
        let mut idx = Vec::with_capacity(self.batch);
        let mut total = 0.0;
        for _ in 0..n {
            self.draw(rng, &mut idx);
            total += self.minibatch(policy, latent, &idx, rng);
        }
        total / n.max(1) as f32
    }

    /// One minibatch's row indices into `idx` (see [`Cloning::steps`]).
    fn draw(&self, rng: &mut Rng, idx: &mut Vec<usize>) {
        if self.groups.is_empty() {
            return super::disc_step::draw_rows(self.rows.len(), self.batch, rng, idx);
        }
        idx.clear();
        idx.extend((0..self.batch).map(|_| {
            let g = &self.groups[rng.gen_range(0..self.groups.len())];
            g[rng.gen_range(0..g.len())]
        }));
    }

    /// One Adam step on the rows `idx`; their mean squared error.
    fn minibatch(
        &mut self,
        policy: &mut crate::rl::GaussianPolicy,
        latent: &crate::rl::LatentSpace,
        idx: &[usize],
        rng: &mut Rng,
    ) -> f32 {
        let (d, a, k) = (self.rows.obs_dim, self.rows.act_dim, latent.k);
        let ld = latent.dim();
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for &i in idx {
            x.extend_from_slice(&self.rows.obs[i * d..(i + 1) * d]);
            let label = self.rows.label[i];
            let code = if self.use_labels && label >= 0 {
                label as usize
            } else {
                rng.gen_range(0..k.max(1))
            };
            x.extend((0..ld).map(|j| if j < k && j == code { 1.0 } else { 0.0 }));
            y.extend_from_slice(&self.target[i * a..(i + 1) * a]);
        }
        // [m, obs + latent] -> mean [m, act]
        let mean = policy.net.forward(&x, idx.len(), &mut self.cache).to_vec();
        let mut dy = vec![0.0; mean.len()];
        let err = if self.squashed {
            squashed_mse(&mean, &y, 1.0, &mut dy)
        } else {
            mse(&mean, &y, 1.0, &mut dy)
        };
        self.grads.fill(0.0);
        policy
            .net
            .backward(&mut self.cache, &dy, &mut self.grads, None);
        self.opt.step(&mut policy.net.params, &self.grads);
        err
    }

    /// The Adam state under `prefix` (a resume point).
    pub fn save_into(&self, store: &mut TensorStore, prefix: &str) {
        self.opt.save_into(store, prefix);
    }

    /// The Adam state saved by [`Cloning::save_into`].
    pub fn load_from(&mut self, store: &TensorStore, prefix: &str) -> Result<()> {
        self.opt.load_from(store, prefix)
    }
}

/// The cloning of an adversarial training's head start and of its steps
/// during training: every expert row outside the held-back split, labeled
/// rows with their label as the code, the others with a random one, or
/// with `pseudo` the [`pseudo_labels`]; Adam at `lr`, the error in `loss`'s space.
pub fn adversarial_cloning(
    learner: &Learner,
    demos: &DemoSet,
    lr: f32,
    loss: BcLoss,
    pseudo: Option<&crate::metrics::ClassifierConfig>,
) -> Result<Cloning> {
    let idx: Vec<usize> = (0..demos.data.len())
        .filter(|&i| demos.data.split[i] != Split::HeldBack as u8)
        .collect();
    if idx.is_empty() {
        return Err(demos.error(
            "behaviour cloning (bc_init_epochs, bc_steps): no expert rows outside the held-back split",
        ));
    }
    let mut rows = demos.data.select(&idx);
    if let Some(c) = pseudo {
        let codes = pseudo_labels(demos, c)?;
        rows.label = idx.iter().map(|&i| codes[i]).collect();
    }
    let batch = BcConfig::default().batch;
    Ok(Cloning::new(
        rows,
        &learner.ppo.policy,
        true,
        batch,
        lr,
        loss,
    ))
}

/// `epochs` passes of `cloning` over `learner`'s policy mean before an
/// adversarial training (`TrainConfig::bc_init_epochs`). Why: a Humanoid
/// policy from scratch falls within ~20 steps and PPO needs millions of
/// steps to stand, while cloning alone stands for 150-200. Returns the last
/// epoch's error.
pub fn pretrain(
    learner: &mut Learner,
    cloning: &mut Cloning,
    epochs: usize,
    rng: &mut Rng,
) -> Result<f32> {
    let mut err = f32::NAN;
    for epoch in 0..epochs {
        err = cloning.epoch(&mut learner.ppo.policy, &learner.latent, rng);
        ensure_finite("bc_init", epoch, "the regression loss", &[err])?;
    }
    ensure_finite(
        "bc_init",
        epochs,
        "the policy's weights",
        &learner.ppo.policy.net.params,
    )?;
    Ok(err)
}

impl BcTrainer {
    /// The policy and the training rows for `cfg` on `demos`.
    pub fn new(cfg: &TrainConfig, bc: BcConfig, demos: &DemoSet, spec: &EnvSpec) -> Result<Self> {
        let rows = Self::rows(&bc, &cfg.algo, demos, spec.num_modes)?;
        let mut rng = seeded(cfg.seed);
        let mut learner = Learner::new(cfg, spec.obs_dim, spec.act_dim, spec.num_modes, &mut rng)?;
        if cfg.obs_norm {
            learner.set_obs_norm(demos)?;
        }
        let cloning = Cloning::new(
            rows,
            &learner.ppo.policy,
            bc.per_mode,
            bc.batch,
            bc.lr,
            cfg.bc_loss,
        );
        Ok(BcTrainer {
            cfg: bc,
            learner,
            cloning,
            rng,
        })
    }

    /// The training rows of `bc` in `demos`; a data error names the file
    /// when there are none or a per-mode row lacks its label.
    pub fn rows(
        bc: &BcConfig,
        algo: &str,
        demos: &DemoSet,
        num_modes: usize,
    ) -> Result<Transitions> {
        let rows = if bc.per_mode {
            demos.data.of_split(Split::Labeled)
        } else {
            let idx: Vec<usize> = (0..demos.data.len())
                .filter(|&i| demos.data.split[i] != Split::HeldBack as u8)
                .collect();
            demos.data.select(&idx)
        };
        if rows.is_empty() {
            return Err(demos.error(format!(
                "`{}` has no training rows ({})",
                algo,
                if bc.per_mode {
                    "per-mode cloning needs labeled rows, split 1"
                } else {
                    "no expert rows outside the held-back split"
                }
            )));
        }
        if bc.per_mode && rows.label.iter().any(|&y| y < 0 || y as usize >= num_modes) {
            return Err(demos.error(format!(
                "per-mode cloning needs a label in 0..{num_modes} on every labeled row (split 1)"
            )));
        }
        Ok(rows)
    }
}

impl Trainer for BcTrainer {
    fn iterations(&self) -> usize {
        self.cfg.epochs
    }

    fn steps_per_iteration(&self) -> usize {
        0
    }

    fn iterate(&mut self, epoch: usize) -> Result<(IterRecord, PhaseTimes)> {
        let t0 = Instant::now();
        let learner = &mut self.learner;
        let err = self
            .cloning
            .epoch(&mut learner.ppo.policy, &learner.latent, &mut self.rng);
        let mut rec = IterRecord {
            iteration: epoch,
            bc_mse: err,
            ..Default::default()
        };
        rec.set_prior(&self.learner.latent.probs());
        ensure_finite(
            "behaviour-cloning",
            epoch,
            "the regression loss",
            &[rec.bc_mse],
        )?;
        ensure_finite(
            "behaviour-cloning",
            epoch,
            "the policy's weights",
            &self.learner.ppo.policy.net.params,
        )?;
        let times = PhaseTimes {
            ppo_s: t0.elapsed().as_secs_f64(),
            ..Default::default()
        };
        Ok((rec, times))
    }

    fn learner(&mut self) -> &mut Learner {
        &mut self.learner
    }

    fn into_learner(self: Box<Self>) -> Learner {
        self.learner
    }

    fn save_state(&self, store: &mut TensorStore) -> Result<()> {
        self.cloning.save_into(store, "opt.bc");
        store.put_json("state.rng", serde_json::json!(self.rng.state()));
        // The shuffle of each epoch permutes the last one's order.
        store.put_json("state.order", serde_json::json!(self.cloning.order));
        Ok(())
    }

    fn load_state(&mut self, store: &TensorStore) -> Result<()> {
        self.cloning.load_from(store, "opt.bc")?;
        self.rng = store.get_rng("state.rng")?;
        let order: Vec<usize> = store.get_json("state.order")?;
        let mut sorted = order.clone();
        sorted.sort_unstable();
        if sorted != (0..self.cloning.rows.len()).collect::<Vec<_>>() {
            return Err(crate::Error::config(
                "resume",
                "the saved row order does not fit these demonstrations",
            ));
        }
        self.cloning.order = order;
        Ok(())
    }
}

/// A code for every row of `demos`: its label where it has one; elsewhere
/// the most frequent prediction over the row's episode (a demonstration
/// episode shows one mode) of a classifier trained on the labeled rows
/// alone, with their labels (never the ground-truth modes). Why: cloning
/// with random codes on the unlabeled rows gives every code the same
/// behaviour, and the labeled rows alone (2% on Humanoid) are too few to
/// clone from.
pub fn pseudo_labels(demos: &DemoSet, cfg: &crate::metrics::ClassifierConfig) -> Result<Vec<i64>> {
    let d = &demos.data;
    let labeled: Vec<usize> = (0..d.len())
        .filter(|&i| d.split[i] == Split::Labeled as u8 && d.label[i] >= 0)
        .collect();
    let mut sub = d.select(&labeled);
    sub.mode = sub.label.clone();
    let set = DemoSet {
        data: sub,
        ..demos.clone_meta()
    };
    let mut clf = crate::metrics::BehaviourClassifier::train(&set, cfg, &mut |_, _| {})
        .map_err(|e| demos.error(format!("bc_init_pseudo_labels: {e}")))?;
    let pred = clf.predict(&crate::metrics::classifier::features(
        &d.next_obs,
        &d.actions,
        d.obs_dim,
        d.act_dim,
    ));
    // Votes per episode: [episode id] -> counts per mode.
    let k = pred
        .iter()
        .map(|&p| p + 1)
        .max()
        .unwrap_or(0)
        .max(demos.num_modes);
    let mut votes: std::collections::HashMap<i64, Vec<f32>> = Default::default();
    for (i, &p) in pred.iter().enumerate() {
        votes.entry(d.episode[i]).or_insert_with(|| vec![0.0; k])[p] += 1.0;
    }
    // The winner once per episode: [episode id] -> code.
    let winner: std::collections::HashMap<i64, i64> = votes
        .into_iter()
        .map(|(ep, v)| (ep, crate::metrics::classifier::argmax(&v) as i64))
        .collect();
    Ok((0..d.len())
        .map(|i| {
            if d.label[i] >= 0 && d.split[i] == Split::Labeled as u8 {
                return d.label[i];
            }
            winner[&d.episode[i]]
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Split;

    /// Balanced steps draw a rare code's rows as often as a common one's.
    #[test]
    fn balanced_draws_give_every_code_an_equal_share() {
        let cfg = TrainConfig::default();
        let learner = Learner::new(&cfg, 2, 2, 2, &mut seeded(0)).unwrap();
        let mut rows = Transitions::new(2, 2);
        for i in 0..100 {
            let y = i64::from(i >= 90);
            rows.push(
                &[0.0; 2],
                &[0.0; 2],
                &[0.0; 2],
                0,
                false,
                y,
                y,
                Split::Unlabeled,
            );
        }
        let share_of_rare = |c: &Cloning| {
            let (mut rng, mut idx) = (seeded(1), Vec::new());
            let mut rare = 0;
            for _ in 0..20 {
                c.draw(&mut rng, &mut idx);
                rare += idx.iter().filter(|&&i| i >= 90).count();
            }
            rare as f64 / (20 * c.batch) as f64
        };
        let plain = Cloning::new(
            rows,
            &learner.ppo.policy,
            true,
            256,
            1e-3,
            BcLoss::default(),
        );
        let p = share_of_rare(&plain);
        assert!((p - 0.1).abs() < 0.03, "{p}");
        let b = share_of_rare(&plain.balanced());
        assert!((b - 0.5).abs() < 0.03, "{b}");
    }

    /// In the action space the cloning fits `tanh(mean)` to the actions,
    /// those at the box's edge included, and reports that error.
    #[test]
    fn action_space_cloning_fits_the_squashed_action() {
        let cfg = TrainConfig::default();
        let learner = Learner::new(&cfg, 1, 1, 1, &mut seeded(0)).unwrap();
        let mut policy = learner.ppo.policy.clone();
        let mut rows = Transitions::new(1, 1);
        for i in 0..64 {
            let x = i as f32 / 32.0 - 1.0;
            // half the actions at the edge, as a saturated expert's are
            let a = (2.0 * x).clamp(-1.0, 1.0);
            rows.push(&[x], &[a], &[x], 0, false, 0, 0, Split::Labeled);
        }
        let mut c = Cloning::new(rows, &policy, true, 16, 1e-2, BcLoss::Action);
        assert!(c.squashed && c.target.iter().all(|t| t.abs() <= 1.0));
        let mut rng = seeded(2);
        let first = c.epoch(&mut policy, &learner.latent, &mut rng);
        let mut last = first;
        for _ in 0..300 {
            last = c.epoch(&mut policy, &learner.latent, &mut rng);
        }
        assert!(last < 0.01 && last < first / 10.0, "{first} -> {last}");
    }
}
