//! Proximal policy optimisation with GAE, a separate value network and an
//! optional KL-adaptive learning rate.
//!
//! [`Ppo::update`] takes a filled [`Rollout`] (rewards, values, advantages
//! set) and runs `epochs` passes of minibatch gradient steps. An optional hook
//! receives `∂(policy loss)/∂(policy input)` per minibatch: Ess-InfoGAIL uses it
//! to train its skill distribution `p(c)` through the policy's input.

pub mod gae;
pub mod loss;

use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use super::policy::{GaussianPolicy, PolicyConfig};
use super::rollout::Rollout;
use crate::error::{Error, Result};
use crate::nn::dist::{gaussian_entropy, gaussian_log_prob, gaussian_log_prob_backward};
use crate::nn::{clip_global_norm, Adam, AdamConfig, Init, Mlp, MlpCache, MlpConfig, TensorStore};
use crate::rng::Rng;
use loss::{clipped_surrogate, explained_variance, normalize, normalize_groups};

/// KL-adaptive learning-rate schedule: after each epoch, divide the learning
/// rates by `factor` if the approximate KL exceeds `2·target`, multiply by it
/// if below `target/2`, and keep them within `[min_lr, max_lr]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KlSchedule {
    /// Adapt the learning rate at all (off: fixed rates).
    pub enabled: bool,
    /// Desired approximate KL per epoch.
    pub target: f32,
    /// Multiplicative step of the learning rate.
    pub factor: f32,
    /// Lower bound of the learning rate.
    pub min_lr: f32,
    /// Upper bound of the learning rate.
    pub max_lr: f32,
}

impl Default for KlSchedule {
    fn default() -> Self {
        KlSchedule {
            enabled: true,
            target: 0.01,
            factor: 1.5,
            min_lr: 1e-5,
            max_lr: 1e-2,
        }
    }
}

/// Linear decay of the learning rates over the last part of a training run
/// (adversarial methods; `bc` keeps its rate). Why: with constant rates the
/// policy keeps moving until the last iteration, so a run's final
/// evaluation is one draw from a wandering policy (on Humanoid a run's mean
/// task reward differed by up to 625 between its last four evaluations).
/// Measured there, a decay over the second half narrowed that spread but did
/// not make the rare balance code stand more often (README, Humanoid).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LrAnneal {
    /// Fraction of the iterations after which the rates start to fall
    /// (1, the default: never; 0: from the first iteration).
    pub from: f32,
    /// The rates at the end of training, as a fraction of the set ones.
    pub to: f32,
}

impl Default for LrAnneal {
    fn default() -> Self {
        LrAnneal { from: 1.0, to: 0.0 }
    }
}

impl LrAnneal {
    /// Whether the rates ever change.
    pub fn enabled(&self) -> bool {
        self.from < 1.0
    }

    /// The factor on the set rates for the update of iteration `it` of
    /// `iterations` (0-based): 1 up to `from`, then linear to `to` at the
    /// end of the last iteration.
    pub fn factor(&self, it: usize, iterations: usize) -> f32 {
        let p = it as f32 / iterations.max(1) as f32;
        if !self.enabled() || p <= self.from {
            return 1.0;
        }
        1.0 - (1.0 - self.to) * (p - self.from) / (1.0 - self.from)
    }

    /// Checks ranges: both in [0, 1].
    pub fn validate(&self, field: &str) -> Result<()> {
        crate::error::within(&format!("{field}.from"), self.from as f64, 0.0, 1.0)?;
        crate::error::within(&format!("{field}.to"), self.to as f64, 0.0, 1.0)
    }
}

/// PPO hyper-parameters (defaults: the Ess-InfoGAIL authors' settings, except
/// the env count, which is ours: they use one env).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PpoConfig {
    /// Parallel environments.
    pub n_envs: usize,
    /// Steps per env per iteration (batch = `n_envs · n_steps`).
    pub n_steps: usize,
    /// Passes over the batch per iteration.
    pub epochs: usize,
    /// Minibatches per epoch (1 = full batch).
    pub minibatches: usize,
    /// Clip range of the probability ratio.
    pub clip: f32,
    /// Discount factor.
    pub gamma: f32,
    /// GAE λ.
    pub gae_lambda: f32,
    /// Weight of the clipped surrogate.
    pub surrogate_coef: f32,
    /// Weight of the value MSE.
    pub value_coef: f32,
    /// Weight of the entropy bonus.
    pub entropy_coef: f32,
    /// Global gradient-norm bound, applied to the policy and the value network separately.
    pub max_grad_norm: f32,
    /// Adam learning rate of the policy.
    pub policy_lr: f32,
    /// Adam learning rate of the value network.
    pub value_lr: f32,
    /// Normalise advantages over the batch.
    pub normalize_advantages: bool,
    /// With `normalize_advantages`: normalise within each skill code's rows
    /// ([`Rollout::codes`]) instead of over the whole batch. Why: with a
    /// learned, imbalanced `p(c)` a rare code's rows are a few percent of the
    /// batch, and the batch's statistics (set by the common codes) then
    /// scale its advantages, hence its share of the policy gradient.
    pub advantages_per_code: bool,
    /// KL-adaptive learning rate.
    pub kl_schedule: KlSchedule,
    /// Hidden widths of the value network.
    pub value_hidden: Vec<usize>,
    /// The policy network.
    pub policy: PolicyConfig,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            n_envs: 50,
            n_steps: 100,
            epochs: 20,
            minibatches: 1,
            clip: 0.2,
            gamma: 0.99,
            gae_lambda: 0.95,
            surrogate_coef: 4.0,
            value_coef: 5.0,
            entropy_coef: 0.0,
            max_grad_norm: 1.0,
            policy_lr: 3e-3,
            value_lr: 3e-3,
            normalize_advantages: true,
            advantages_per_code: false,
            kl_schedule: KlSchedule::default(),
            value_hidden: vec![64, 64],
            policy: PolicyConfig::default(),
        }
    }
}

impl PpoConfig {
    /// Checks ranges: counts ≥ 1, `minibatches` in `1..=n_envs·n_steps`, `clip`
    /// in (0, 1], `gamma` and `gae_lambda` in [0, 1], weights ≥ 0, rates and
    /// the gradient bound > 0.
    pub fn validate(&self) -> Result<()> {
        use crate::error::{at_least, non_negative, positive, widths, within};
        at_least("ppo.n_envs", self.n_envs, 1)?;
        at_least("ppo.n_steps", self.n_steps, 1)?;
        at_least("ppo.epochs", self.epochs, 1)?;
        at_least("ppo.minibatches", self.minibatches, 1)?;
        let rows = self.n_envs * self.n_steps;
        if self.minibatches > rows {
            return Err(Error::config(
                "ppo.minibatches",
                format!(
                    "{}: must be ≤ the rows of a batch (n_envs × n_steps = {rows})",
                    self.minibatches
                ),
            ));
        }
        positive("ppo.clip", self.clip as f64)?;
        within("ppo.clip", self.clip as f64, 0.0, 1.0)?;
        within("ppo.gamma", self.gamma as f64, 0.0, 1.0)?;
        within("ppo.gae_lambda", self.gae_lambda as f64, 0.0, 1.0)?;
        non_negative("ppo.surrogate_coef", self.surrogate_coef)?;
        non_negative("ppo.value_coef", self.value_coef)?;
        non_negative("ppo.entropy_coef", self.entropy_coef)?;
        positive("ppo.max_grad_norm", self.max_grad_norm as f64)?;
        positive("ppo.policy_lr", self.policy_lr as f64)?;
        positive("ppo.value_lr", self.value_lr as f64)?;
        widths("ppo.value_hidden", &self.value_hidden)?;
        let k = &self.kl_schedule;
        positive("ppo.kl_schedule.target", k.target as f64)?;
        within("ppo.kl_schedule.factor", k.factor as f64, 1.0, f64::MAX)?;
        positive("ppo.kl_schedule.min_lr", k.min_lr as f64)?;
        within(
            "ppo.kl_schedule.max_lr",
            k.max_lr as f64,
            k.min_lr as f64,
            f64::MAX,
        )?;
        self.policy.validate()
    }
    /// Rows per iteration.
    pub fn batch_size(&self) -> usize {
        self.n_envs * self.n_steps
    }
}

/// Diagnostics of one update, averaged over its minibatches.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct PpoStats {
    /// Clipped surrogate loss.
    pub policy_loss: f32,
    /// Value MSE.
    pub value_loss: f32,
    /// Policy entropy (nats, pre-squash Gaussian).
    pub entropy: f32,
    /// Approximate KL of the last epoch.
    pub approx_kl: f32,
    /// Fraction of clipped ratios.
    pub clip_frac: f32,
    /// Explained variance of the value function before the update.
    pub explained_variance: f32,
    /// Policy learning rate after the update.
    pub policy_lr: f32,
    /// Policy gradient norm before clipping.
    pub grad_norm: f32,
}

/// Hook that receives `(epoch, row indices of the minibatch, ∂loss/∂input [m, in])`.
pub type InputGradHook<'a> = &'a mut dyn FnMut(usize, &[usize], &[f32]);

/// A PPO learner: policy, value network and their optimisers.
pub struct Ppo {
    /// Hyper-parameters.
    pub config: PpoConfig,
    /// The policy.
    pub policy: GaussianPolicy,
    /// The value network `[input] -> [1]`.
    pub value: Mlp,
    pi_opt: Adam,
    std_opt: Adam,
    v_opt: Adam,
    pi_cache: MlpCache,
    v_cache: MlpCache,
    /// 2 or more: the value network trains on its own thread beside the policy.
    pub threads: usize,
}

impl Ppo {
    /// A learner for policy input width `input` and action width `act_dim`.
    pub fn new(config: PpoConfig, input: usize, act_dim: usize, rng: &mut Rng) -> Result<Self> {
        config.validate()?;
        let policy = GaussianPolicy::new(input, act_dim, &config.policy, rng)?;
        let value = Mlp::new(
            MlpConfig::new(input, &config.value_hidden, 1, config.policy.activation).with_init(
                Init::Orthogonal {
                    hidden_gain: std::f32::consts::SQRT_2,
                    output_gain: 1.0,
                },
            ),
            rng,
        )?;
        Ok(Ppo {
            pi_opt: Adam::new(AdamConfig::lr(config.policy_lr), policy.net.num_params()),
            std_opt: Adam::new(AdamConfig::lr(config.policy_lr), act_dim),
            v_opt: Adam::new(AdamConfig::lr(config.value_lr), value.num_params()),
            config,
            policy,
            value,
            pi_cache: MlpCache::default(),
            v_cache: MlpCache::default(),
            threads: 1,
        })
    }

    /// Computes values, GAE and returns on a rollout whose `rewards` are set.
    pub fn prepare(&mut self, ro: &mut Rollout) {
        ro.compute_values(&self.value, &mut self.v_cache);
        ro.compute_gae(self.config.gamma, self.config.gae_lambda);
    }

    /// Runs the PPO epochs on a prepared rollout.
    pub fn update(
        &mut self,
        ro: &Rollout,
        rng: &mut Rng,
        mut hook: Option<InputGradHook>,
    ) -> PpoStats {
        let c = self.config.clone();
        let rows = ro.len();
        let (inp, a) = (ro.input_dim(), ro.act_dim);
        let mut adv = ro.advantages.clone();
        if c.normalize_advantages {
            if c.advantages_per_code && ro.codes.len() == rows {
                normalize_groups(&mut adv, &ro.codes);
            } else {
                normalize(&mut adv);
            }
        }
        let mut stats = PpoStats {
            explained_variance: explained_variance(&ro.values, &ro.returns),
            ..Default::default()
        };
        let mut order: Vec<usize> = (0..rows).collect();
        let mb = rows.div_ceil(c.minibatches);
        let mut g_pi = self.policy.net.zero_grads();
        let mut g_std = vec![0.0; a];
        let mut g_v = self.value.zero_grads();
        let (mut x, mut u, mut lp_old, mut ad, mut ret) = (vec![], vec![], vec![], vec![], vec![]);
        let mut steps = 0usize;
        for epoch in 0..c.epochs {
            if c.minibatches > 1 {
                order.shuffle(rng);
            }
            let mut epoch_kl = 0.0;
            let mut n_mb = 0;
            for idx in order.chunks(mb) {
                let m = idx.len();
                // One full batch in rollout order: the rollout's own arrays.
                let (x, u, lp_old, ad, ret) = if c.minibatches == 1 {
                    (
                        &ro.inputs[..],
                        &ro.u[..],
                        &ro.logp[..],
                        &adv[..],
                        &ro.returns[..],
                    )
                } else {
                    gather(&ro.inputs, inp, idx, &mut x);
                    gather(&ro.u, a, idx, &mut u);
                    gather(&ro.logp, 1, idx, &mut lp_old);
                    gather(&adv, 1, idx, &mut ad);
                    gather(&ro.returns, 1, idx, &mut ret);
                    (&x[..], &u[..], &lp_old[..], &ad[..], &ret[..])
                };
                let (value, v_opt, v_cache) = (&mut self.value, &mut self.v_opt, &mut self.v_cache);
                let (xr, retr, gv) = (x, ret, &mut g_v);
                let mut vl = 0.0;
                let vl_out = &mut vl;
                let value_job = move || {
                    *vl_out = value_step(
                        value,
                        v_opt,
                        v_cache,
                        xr,
                        retr,
                        gv,
                        c.value_coef,
                        c.max_grad_norm,
                    )
                };
                let (policy, pi_cache) = (&mut self.policy, &mut self.pi_cache);
                let (pi_opt, std_opt) = (&mut self.pi_opt, &mut self.std_opt);
                let (g_pi, g_std, hook) = (&mut g_pi, &mut g_std, &mut hook);
                let mut out = None;
                let out_ref = &mut out;
                let policy_job = move || {
                    // Policy: [m, in] -> mean [m, a]
                    let mean = policy.net.forward(x, m, pi_cache).to_vec();
                    let mut lp_new = vec![0.0; m];
                    gaussian_log_prob(&mean, &policy.log_std, u, &mut lp_new);
                    let mut dlogp = vec![0.0; m];
                    let s = clipped_surrogate(
                        &lp_new,
                        lp_old,
                        ad,
                        c.clip,
                        c.surrogate_coef,
                        &mut dlogp,
                    );
                    let mut dmean = vec![0.0; m * a];
                    g_pi.fill(0.0);
                    g_std.fill(0.0);
                    gaussian_log_prob_backward(
                        &mean,
                        &policy.log_std,
                        u,
                        &dlogp,
                        &mut dmean,
                        g_std,
                    );
                    // entropy bonus: ∂H/∂log_std = 1
                    g_std.iter_mut().for_each(|g| *g -= c.entropy_coef);
                    let mut dx = if hook.is_some() {
                        vec![0.0; m * inp]
                    } else {
                        vec![]
                    };
                    let want_dx = hook.is_some();
                    policy
                        .net
                        .backward(pi_cache, &dmean, g_pi, want_dx.then_some(&mut dx[..]));
                    if let Some(h) = hook.as_mut() {
                        h(epoch, idx, &dx);
                    }
                    let gn = clip_global_norm(&mut [g_pi, g_std], c.max_grad_norm);
                    pi_opt.step(&mut policy.net.params, g_pi);
                    std_opt.step(&mut policy.log_std, g_std);
                    *out_ref = Some((s, gn));
                };
                // The value network trains beside the policy when there is a thread for it.
                // (The policy step stays on this thread: the input-gradient hook need not be Send.)
                crate::par::join(self.threads, value_job, policy_job);
                let (s, gn) = out.expect("the policy step ran");

                stats.policy_loss += s.loss;
                stats.value_loss += vl;
                stats.clip_frac += s.clip_frac;
                stats.grad_norm += gn;
                epoch_kl += s.approx_kl;
                n_mb += 1;
                steps += 1;
            }
            epoch_kl /= n_mb as f32;
            stats.approx_kl = epoch_kl;
            if let (true, k) = (c.kl_schedule.enabled, c.kl_schedule) {
                let lr = &mut self.pi_opt.config.lr;
                if epoch_kl > 2.0 * k.target {
                    *lr = (*lr / k.factor).max(k.min_lr);
                } else if epoch_kl < 0.5 * k.target {
                    *lr = (*lr * k.factor).min(k.max_lr);
                }
                let lr = *lr;
                self.std_opt.config.lr = lr;
                self.v_opt.config.lr = lr;
            }
        }
        let s = steps.max(1) as f32;
        stats.policy_loss /= s;
        stats.value_loss /= s;
        stats.clip_frac /= s;
        stats.grad_norm /= s;
        stats.entropy = gaussian_entropy(&self.policy.log_std);
        stats.policy_lr = self.pi_opt.config.lr;
        stats
    }

    /// Sets the policy's and the value's rates to `factor` × the config's
    /// ([`LrAnneal::factor`]); the KL schedule must be off, as it moves them itself.
    pub fn scale_lr(&mut self, factor: f32) {
        let lr = self.config.policy_lr * factor;
        self.pi_opt.config.lr = lr;
        self.std_opt.config.lr = lr;
        self.v_opt.config.lr = self.config.value_lr * factor;
    }

    /// The current policy learning rate (moved by the KL schedule).
    pub fn policy_lr(&self) -> f32 {
        self.pi_opt.config.lr
    }

    /// Adds policy and value tensors to `store`.
    pub fn save_into(&self, store: &mut TensorStore) {
        self.policy.save_into(store);
        for (n, s, v) in self.value.tensors("value") {
            store.insert(n, s, v);
        }
    }

    /// Loads what [`Ppo::save_into`] wrote.
    pub fn load_from(&mut self, store: &TensorStore) -> Result<()> {
        self.policy.load_from(store)?;
        self.value.load("value", store)
    }

    /// Adds the optimisers' state (moments, step counts, the learning rates
    /// the KL schedule moved) under `opt.ppo.*`, for resuming.
    pub fn save_optimizers(&self, store: &mut TensorStore) {
        self.pi_opt.save_into(store, "opt.ppo.policy");
        self.std_opt.save_into(store, "opt.ppo.log_std");
        self.v_opt.save_into(store, "opt.ppo.value");
    }

    /// Restores what [`Ppo::save_optimizers`] wrote.
    pub fn load_optimizers(&mut self, store: &TensorStore) -> Result<()> {
        self.pi_opt.load_from(store, "opt.ppo.policy")?;
        self.std_opt.load_from(store, "opt.ppo.log_std")?;
        self.v_opt.load_from(store, "opt.ppo.value")
    }
}

/// One value-network step on `x: [m, in]` toward `ret: [m]`; returns the MSE.
#[allow(clippy::too_many_arguments)]
fn value_step(
    value: &mut Mlp,
    opt: &mut Adam,
    cache: &mut MlpCache,
    x: &[f32],
    ret: &[f32],
    grads: &mut [f32],
    coef: f32,
    max_norm: f32,
) -> f32 {
    // [m, in] -> [m, 1]
    let v = value.forward(x, ret.len(), cache).to_vec();
    let mut dv = vec![0.0; v.len()];
    let loss = crate::nn::loss::mse(&v, ret, coef, &mut dv);
    grads.fill(0.0);
    value.backward(cache, &dv, grads, None);
    clip_global_norm(&mut [grads], max_norm);
    opt.step(&mut value.params, grads);
    loss
}

/// `out[j] = src[idx[j]]` for rows of width `w`.
pub fn gather<T: Copy>(src: &[T], w: usize, idx: &[usize], out: &mut Vec<T>) {
    out.clear();
    for &i in idx {
        out.extend_from_slice(&src[i * w..(i + 1) * w]);
    }
}

#[cfg(test)]
mod tests {
    use super::LrAnneal;

    #[test]
    fn anneal_holds_the_rate_then_falls_linearly_to_its_end_value() {
        let a = LrAnneal { from: 0.5, to: 0.2 };
        assert_eq!(a.factor(0, 10), 1.0);
        assert_eq!(a.factor(5, 10), 1.0);
        assert!((a.factor(7, 10) - (1.0 - 0.8 * 0.4)).abs() < 1e-6);
        // the end of the last iteration would be `to`
        assert!((a.factor(10, 10) - 0.2).abs() < 1e-6);
        let off = LrAnneal::default();
        assert!(!off.enabled());
        assert_eq!(off.factor(9, 10), 1.0);
        let all = LrAnneal { from: 0.0, to: 0.0 };
        assert_eq!(all.factor(0, 4), 1.0);
        assert_eq!(all.factor(2, 4), 0.5);
        assert!(LrAnneal { from: 1.5, to: 0.0 }
            .validate("lr_anneal")
            .is_err());
        let e = LrAnneal {
            from: 0.5,
            to: -1.0,
        }
        .validate("lr_anneal");
        assert!(e.unwrap_err().to_string().contains("lr_anneal.to"));
    }
}
