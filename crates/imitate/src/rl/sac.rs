//! Soft actor-critic (Haarnoja et al. 2018, twin critics, automatic entropy
//! tuning), the authors' choice for training the per-mode experts.
//!
//! The actor is a trunk `[obs] -> [hidden]` with two linear heads, the mean
//! `μ` and the log standard deviation of a Gaussian whose sample is squashed
//! by tanh: `a = tanh(μ + σ ε)`. Trunk + mean head are exactly a
//! [`GaussianPolicy`] net (`[obs, hidden…, act]`, ReLU by default), which is how a SAC
//! expert is stored and replayed: demonstrations act with `tanh(μ)` plus the
//! authors' noise, as for PPO experts.
//!
//! The actor's gradient runs through the critics' *input*: `∂Q/∂a` comes from
//! the critic's backward pass ([`Mlp::backward`]'s `dx`), then through the
//! tanh squash and the reparameterised sample (see `Sac::actor_step`); a
//! test checks it against finite differences of the loss.

use serde::{Deserialize, Serialize};

use super::policy::{GaussianPolicy, PolicyConfig, Squash};
pub use super::replay::{Batch, Replay};
use crate::error::Result;
use crate::nn::{Activation, Adam, AdamConfig, Init, Mlp, MlpCache, MlpConfig};
use crate::rng::{normal, Rng};

/// log σ is kept in this range (as Stable-Baselines3 does).
const LOG_STD_MIN: f32 = -20.0;
const LOG_STD_MAX: f32 = 2.0;
/// Keeps `log(1 - tanh²)` finite at saturation.
const SQUASH_EPS: f32 = 1e-6;

/// SAC's settings (defaults: the authors' expert training, which are SB3's).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    /// Hidden widths of the actor's trunk and of each critic.
    pub hidden: Vec<usize>,
    /// Their non-linearity.
    pub activation: Activation,
    /// Adam learning rate of actor, critics and temperature.
    pub lr: f32,
    /// Transitions per gradient step.
    pub batch: usize,
    /// Discount.
    pub gamma: f32,
    /// Polyak rate of the target critics.
    pub tau: f32,
    /// Replay capacity (transitions).
    pub buffer: usize,
    /// Env steps with uniform random actions before the actor acts.
    pub start_steps: usize,
    /// Gradient steps begin after this many env steps.
    pub learning_starts: usize,
    /// Target entropy (`None`: `-act_dim`).
    pub target_entropy: Option<f32>,
    /// Initial temperature α.
    pub init_alpha: f32,
    /// Write a resume point every this many env steps (0: never).
    pub resume_every: usize,
    /// On a resume, env steps the actor collects into the empty replay
    /// buffer before gradient steps start again (at least `learning_starts`,
    /// at most `buffer`). A resumed training loses ground for a while
    /// either way, its buffer holding only the current policy's data:
    /// Humanoid balance resumed at 425k steps fell from 3.6 to 0.55 return
    /// per step within 10k gradient steps after a 10k refill, and from 4.4
    /// to 0.79 after a 100k one (back at 2.6 after 25k). Resumed at 800k it
    /// fell from 3.5 to 1.0 within the first 1-2k gradient steps, as the
    /// policy's entropy dropped from −14 to −20 (target −17): the critics
    /// fitted to one policy's actions alone are sharper around them. Tried
    /// and dropped: 5-20k critic-only steps first (with the actor's Adam
    /// moments following at learning rate 0), and Gaussian noise of 0.3 on
    /// the refill's actions; neither kept the return. `keep_replay` avoids
    /// the refill where the buffer's file is still there.
    pub refill_steps: usize,
    /// Also keep the replay buffer in a file beside the resume points
    /// (`mode-K.replay.bin`, not to be committed: 4 bytes per number, about
    /// 2.9 kB per Humanoid transition, 2.9 GB for a 1M buffer), so that a
    /// resume where the file is still there takes the buffer back instead of
    /// refilling it.
    pub keep_replay: bool,
    /// Threads of a gradient step: with 2 or more the twin critics (their
    /// targets, their steps, their passes for the actor) run side by side.
    /// Results do not depend on it.
    pub threads: usize,
    /// The products' number format: `f32`, or `bf16` on AMX tiles or
    /// AVX512-BF16 where the CPU has them (see [`crate::nn::linalg::Precision`]). Why offer it: an
    /// expert is judged by what it does, not by its bits, and on Humanoid
    /// nearly all of a SAC step is 256-wide products.
    pub matmul: crate::nn::linalg::Precision,
}

impl Default for SacConfig {
    fn default() -> Self {
        SacConfig {
            hidden: vec![256, 256],
            activation: Activation::Relu,
            lr: 3e-4,
            batch: 256,
            gamma: 0.99,
            tau: 5e-3,
            buffer: 1_000_000,
            start_steps: 10_000,
            learning_starts: 10_000,
            target_entropy: None,
            init_alpha: 1.0,
            resume_every: 50_000,
            refill_steps: 10_000,
            keep_replay: false,
            threads: 2,
            matmul: Default::default(),
        }
    }
}

impl SacConfig {
    /// Checks ranges (not whether this CPU has `matmul`'s precision: the
    /// training refuses that when it starts, so a bf16 expert's record and
    /// resume point still load on a machine without bf16).
    pub fn validate(&self) -> Result<()> {
        crate::error::widths("sac.hidden", &self.hidden)?;
        crate::error::positive("sac.lr", self.lr as f64)?;
        crate::error::at_least("sac.batch", self.batch, 1)?;
        crate::error::at_least("sac.threads", self.threads, 1)?;
        crate::error::within("sac.gamma", self.gamma as f64, 0.0, 1.0)?;
        crate::error::within("sac.tau", self.tau as f64, 0.0, 1.0)?;
        crate::error::at_least("sac.buffer", self.buffer, self.batch)?;
        crate::error::positive("sac.init_alpha", self.init_alpha as f64)
    }
}

/// One squashed-Gaussian sample of the actor for a batch, with what its
/// backward pass needs.
#[derive(Default)]
struct Sample {
    /// `[b, act]` standard normal noise.
    eps: Vec<f32>,
    /// `[b, act]` log σ after the clamp.
    log_std: Vec<f32>,
    /// `[b, act]` whether log σ was clamped (no gradient there).
    clamped: Vec<bool>,
    /// `[b, act]` `tanh(μ + σ ε)`.
    a: Vec<f32>,
    /// `[b]` log π(a|s), tanh correction included.
    logp: Vec<f32>,
}

impl Sample {
    /// Standard normal noise for `n` action values, unless `eps` holds them.
    fn draw_eps(&mut self, n: usize, rng: &mut Rng) {
        if self.eps.len() != n {
            self.eps = (0..n).map(|_| normal(rng)).collect();
        }
    }

    /// Two samples to fill, with the noise split at action value `at`.
    fn split(&self, at: usize) -> (Sample, Sample) {
        let (e0, e1) = self.eps.split_at(at);
        let with = |e: &[f32]| Sample {
            eps: e.to_vec(),
            ..Default::default()
        };
        (with(e0), with(e1))
    }

    /// The rows of `a`, then those of `b`.
    fn join(mut a: Sample, b: Sample) -> Sample {
        a.eps.extend(b.eps);
        a.log_std.extend(b.log_std);
        a.clamped.extend(b.clamped);
        a.a.extend(b.a);
        a.logp.extend(b.logp);
        a
    }
}

/// Rows of the first half of a batch of `b` split for two threads.
fn half(b: usize) -> usize {
    b - b / 2
}

/// What one gradient step measured.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct SacStats {
    /// Mean squared TD error of the first critic.
    pub critic_loss: f32,
    /// `E[α log π − min Q]`.
    pub actor_loss: f32,
    /// Temperature α.
    pub alpha: f32,
    /// `-E[log π]`.
    pub entropy: f32,
}

/// The actor, the twin critics with their targets, the temperature, and
/// their optimisers.
pub struct Sac {
    /// Settings.
    pub config: SacConfig,
    obs_dim: usize,
    act_dim: usize,
    /// `[obs] -> [hidden]`, the activation throughout.
    pub trunk: Mlp,
    /// `[hidden] -> [act]`: μ.
    pub mu: Mlp,
    /// `[hidden] -> [act]`: log σ (before the clamp).
    pub log_std: Mlp,
    /// `[obs + act] -> [1]`.
    pub q1: Mlp,
    /// `[obs + act] -> [1]`.
    pub q2: Mlp,
    q1_target: Mlp,
    q2_target: Mlp,
    /// log α.
    pub log_alpha: f32,
    opt: [Adam; 5],
    alpha_opt: Adam,
    /// Trunk, μ, log σ (the first half of the actor's own pass), Q1, Q2,
    /// Q1 target, Q2 target, trunk, μ, log σ for the actor's pass on the
    /// next states, trunk, μ, log σ of the second half.
    caches: [MlpCache; 13],
}

impl Sac {
    /// Fresh networks (critic targets equal to the critics).
    pub fn new(obs_dim: usize, act_dim: usize, config: SacConfig, rng: &mut Rng) -> Result<Self> {
        config.validate()?;
        let h = *config.hidden.last().expect("validated: at least one width");
        let act = config.activation;
        let relu = |input: usize, hidden: &[usize], out: usize| {
            MlpConfig::new(input, hidden, out, act).with_init(Init::Uniform)
        };
        let trunk_hidden = &config.hidden[..config.hidden.len() - 1];
        let trunk = Mlp::new(relu(obs_dim, trunk_hidden, h).with_output(act), rng)?;
        let mu = Mlp::new(relu(h, &[], act_dim), rng)?;
        let log_std = Mlp::new(relu(h, &[], act_dim), rng)?;
        let q1 = Mlp::new(relu(obs_dim + act_dim, &config.hidden, 1), rng)?;
        let q2 = Mlp::new(relu(obs_dim + act_dim, &config.hidden, 1), rng)?;
        let adam = |n: usize| Adam::new(AdamConfig::lr(config.lr), n);
        Ok(Sac {
            opt: [
                adam(trunk.num_params()),
                adam(mu.num_params()),
                adam(log_std.num_params()),
                adam(q1.num_params()),
                adam(q2.num_params()),
            ],
            alpha_opt: adam(1),
            q1_target: q1.clone(),
            q2_target: q2.clone(),
            log_alpha: config.init_alpha.ln(),
            trunk,
            mu,
            log_std,
            q1,
            q2,
            obs_dim,
            act_dim,
            config,
            caches: Default::default(),
        })
    }

    fn target_entropy(&self) -> f32 {
        self.config.target_entropy.unwrap_or(-(self.act_dim as f32))
    }

    /// Runs the actor on `obs: [b, obs]` and samples (ε drawn from `rng`, or
    /// given in `eps` when not empty); caches stay for [`Sac::actor_step`].
    fn sample(&mut self, obs: &[f32], b: usize, rng: &mut Rng, s: &mut Sample) {
        s.draw_eps(b * self.act_dim, rng);
        self.sample_halves(obs, b, s, None);
    }

    /// The actor's own pass on `obs: [b, obs]` in two row halves side by
    /// side (caches 0-2 and 10-12, kept for [`Sac::actor_grads`], whose
    /// backward runs the halves side by side too), and with `next`, a whole
    /// pass on other states beside them (caches 7-9). The noise is already
    /// in the samples. Why halves: the actor's backward is the one part of a
    /// step without a twin; split by rows, the second thread takes half. Its
    /// gradient is the halves' sum whatever the thread count.
    fn sample_halves(
        &mut self,
        obs: &[f32],
        b: usize,
        s: &mut Sample,
        next: Option<(&[f32], &mut Sample)>,
    ) {
        let (d, a) = (self.obs_dim, self.act_dim);
        let n0 = half(b);
        let (mut s0, mut s1) = s.split(n0 * a);
        let [c0t, c0m, c0s, _, _, _, _, nt, nm, ns, c1t, c1m, c1s] = &mut self.caches;
        let nets = [&self.trunk, &self.mu, &self.log_std];
        let (o0, o1) = obs.split_at(n0 * d);
        let (r0, r1) = (&mut s0, &mut s1);
        crate::par::scope(self.config.threads, |sc| {
            if let Some((next_obs, sn)) = next {
                sc.spawn(move || Self::actor_sample(nets, [nt, nm, ns], next_obs, b, sn));
            }
            sc.spawn(move || Self::actor_sample(nets, [c0t, c0m, c0s], o0, n0, r0));
            if b > n0 {
                sc.spawn(move || Self::actor_sample(nets, [c1t, c1m, c1s], o1, b - n0, r1));
            }
        });
        *s = Sample::join(s0, s1);
    }

    /// The actor's forward on `obs: [b, obs]` through `caches` (trunk, μ,
    /// log σ) and the sample for the noise already in `s.eps`.
    fn actor_sample(
        nets: [&Mlp; 3],
        caches: [&mut MlpCache; 3],
        obs: &[f32],
        b: usize,
        s: &mut Sample,
    ) {
        let [trunk, mu_net, ls_net] = nets;
        let a = mu_net.output_dim();
        let [ct, cm, cs] = caches;
        let h = trunk.forward(obs, b, ct);
        let mu = mu_net.forward(h, b, cm).to_vec();
        let ls = ls_net.forward(h, b, cs);
        s.log_std.clear();
        s.clamped.clear();
        s.a.clear();
        s.logp.clear();
        for i in 0..b {
            let mut lp = 0.0f32;
            for j in 0..a {
                let k = i * a + j;
                let l = ls[k].clamp(LOG_STD_MIN, LOG_STD_MAX);
                s.clamped.push(l != ls[k]);
                s.log_std.push(l);
                let e = s.eps[k];
                let act = (mu[k] + l.exp() * e).tanh();
                s.a.push(act);
                lp += -0.5 * e * e
                    - l
                    - 0.5 * (2.0 * std::f32::consts::PI).ln()
                    - (1.0 - act * act + SQUASH_EPS).ln();
            }
            s.logp.push(lp);
        }
    }

    /// Actions for `obs: [b, obs]`: `tanh(μ)` when `deterministic`, else a sample.
    pub fn act(
        &mut self,
        obs: &[f32],
        b: usize,
        deterministic: bool,
        rng: &mut Rng,
        out: &mut [f32],
    ) {
        if deterministic {
            let [ct, cm, ..] = &mut self.caches;
            let h = self.trunk.forward(obs, b, ct);
            let mu = self.mu.forward(h, b, cm);
            out.iter_mut().zip(mu).for_each(|(o, m)| *o = m.tanh());
        } else {
            let mut s = Sample::default();
            self.sample(obs, b, rng, &mut s);
            out.copy_from_slice(&s.a);
        }
    }

    /// `[b, obs + act]` critic inputs.
    fn pairs(&self, obs: &[f32], act: &[f32], b: usize) -> Vec<f32> {
        let (d, a) = (self.obs_dim, self.act_dim);
        let mut x = Vec::with_capacity(b * (d + a));
        for i in 0..b {
            x.extend_from_slice(&obs[i * d..(i + 1) * d]);
            x.extend_from_slice(&act[i * a..(i + 1) * a]);
        }
        x
    }

    /// One gradient step of the critics, the actor and the temperature, then
    /// the target update.
    pub fn update(&mut self, batch: &Batch, rng: &mut Rng) -> SacStats {
        let b = batch.rew.len();
        let alpha = self.log_alpha.exp();
        // Targets: y = r + γ (1 − terminal) (min Q'(s', a') − α log π(a'|s')), a' ~ π(s').
        // The actor's samples on s' (for the targets) and on s (for its own
        // step: the critics' step does not change it) side by side, their
        // noise drawn first in that order.
        let (mut s, mut s_now) = (Sample::default(), Sample::default());
        s.draw_eps(b * self.act_dim, rng);
        s_now.draw_eps(b * self.act_dim, rng);
        self.sample_halves(&batch.obs, b, &mut s_now, Some((&batch.next_obs, &mut s)));
        let x_next = self.pairs(&batch.next_obs, &s.a, b);
        let x = self.pairs(&batch.obs, &batch.act, b);
        let threads = self.config.threads;
        let [_, _, _, c1, c2, ct1, ct2, ..] = &mut self.caches;
        let (q1t, q2t) = (&self.q1_target, &self.q2_target);
        let (mut t1, mut t2) = (Vec::new(), Vec::new());
        let (t2_out, xn) = (&mut t2, &x_next);
        crate::par::join(
            threads,
            move || *t2_out = q2t.forward(xn, b, ct2).to_vec(),
            || t1 = q1t.forward(&x_next, b, ct1).to_vec(),
        );
        let y: Vec<f32> = (0..b)
            .map(|i| {
                let soft = t1[i].min(t2[i]) - alpha * s.logp[i];
                batch.rew[i] + self.config.gamma * (1.0 - batch.terminal[i]) * soft
            })
            .collect();
        // Critics: mean (Q_k(s, a) − y)².
        let [_, _, _, o1, o2] = &mut self.opt;
        let (q1, q2) = (&mut self.q1, &mut self.q2);
        let (xr, yr) = (&x, &y);
        let mut critic_loss = 0.0;
        let loss_out = &mut critic_loss;
        crate::par::join(
            threads,
            move || {
                critic_step(q2, o2, c2, xr, yr);
            },
            || *loss_out = critic_step(q1, o1, c1, &x, &y),
        );
        // Actor and temperature.
        let mut s = s_now;
        let actor_loss = self.actor_step(&batch.obs, b, &mut s, alpha);
        let mean_logp = s.logp.iter().sum::<f32>() / b as f32;
        let g_alpha = -(mean_logp + self.target_entropy());
        let mut la = [self.log_alpha];
        self.alpha_opt.step(&mut la, &[g_alpha]);
        self.log_alpha = la[0];
        // Polyak averaging of the targets.
        let tau = self.config.tau;
        let polyak = |t: &mut Mlp, p: &Mlp| {
            for (t, p) in t.params.iter_mut().zip(&p.params) {
                *t += tau * (p - *t);
            }
        };
        let (t1, t2) = (&mut self.q1_target, &mut self.q2_target);
        let (q1, q2) = (&self.q1, &self.q2);
        crate::par::join(threads, || polyak(t2, q2), || polyak(t1, q1));
        SacStats {
            critic_loss,
            actor_loss,
            alpha: self.log_alpha.exp(),
            entropy: -mean_logp,
        }
    }

    /// The actor's loss `E[α log π(a|s) − min(Q1, Q2)(s, a)]` for the sample
    /// `s` (the actor's caches hold its forward pass); with `apply`, its
    /// gradient is computed and an Adam step taken. Returns the loss.
    ///
    /// Per row and action dimension, with `u = μ + σ ε`, `a = tanh u`:
    /// `∂L/∂u = (α ∂log π/∂u + ∂L/∂a (1 − a²))`, where the tanh correction
    /// `−log(1 − a² + ε₀)` gives `∂log π/∂u = 2a(1 − a²)/(1 − a² + ε₀)` and
    /// `∂L/∂a = −∂Q_min/∂a / b` comes from the chosen critic's input gradient;
    /// then `∂L/∂μ = ∂L/∂u` and `∂L/∂log σ = ∂L/∂u · σ ε − α / b` (zero where clamped).
    fn actor_step(&mut self, obs: &[f32], b: usize, s: &mut Sample, alpha: f32) -> f32 {
        let (loss, g) = self.actor_grads(obs, b, s, alpha, true);
        if let Some([g_t, g_mu, g_ls]) = g {
            self.opt[0].step(&mut self.trunk.params, &g_t);
            self.opt[1].step(&mut self.mu.params, &g_mu);
            self.opt[2].step(&mut self.log_std.params, &g_ls);
        }
        loss
    }

    /// The actor's loss and (with `grads`) its gradients for trunk, μ head
    /// and log σ head; see [`Sac::actor_step`].
    fn actor_grads(
        &mut self,
        obs: &[f32],
        b: usize,
        s: &mut Sample,
        alpha: f32,
        grads: bool,
    ) -> (f32, Option<[Vec<f32>; 3]>) {
        let (d, a) = (self.obs_dim, self.act_dim);
        let x = self.pairs(obs, &s.a, b);
        let threads = self.config.threads;
        let [_, _, _, c1, c2, ..] = &mut self.caches;
        let (n1, n2) = (&self.q1, &self.q2);
        let (mut q1, mut q2) = (Vec::new(), Vec::new());
        let (q2_out, xr) = (&mut q2, &x);
        crate::par::join(
            threads,
            || *q2_out = n2.forward(xr, b, c2).to_vec(),
            || q1 = n1.forward(&x, b, c1).to_vec(),
        );
        let loss = (0..b)
            .map(|i| alpha * s.logp[i] - q1[i].min(q2[i]))
            .sum::<f32>()
            / b as f32;
        if !grads {
            return (loss, None);
        }
        // ∂L/∂a through whichever critic is the minimum of each row.
        let mut dq1 = vec![0.0; b];
        let mut dq2 = vec![0.0; b];
        for i in 0..b {
            match q1[i] <= q2[i] {
                true => dq1[i] = -1.0 / b as f32,
                false => dq2[i] = -1.0 / b as f32,
            }
        }
        // dx: [b, a], the gradients w.r.t. the critics' action inputs only.
        let mut dx = vec![0.0; b * a];
        let mut dx2 = vec![0.0; b * a];
        let (dx2_out, dq2r) = (&mut dx2, &dq2);
        crate::par::join(
            threads,
            move || n2.backward_input_cols(c2, dq2r, d..d + a, dx2_out),
            || n1.backward_input_cols(c1, &dq1, d..d + a, &mut dx),
        );
        let inv_b = 1.0 / b as f32;
        let mut dmu = vec![0.0; b * a];
        let mut dls = vec![0.0; b * a];
        for i in 0..b {
            for j in 0..a {
                let k = i * a + j;
                let act = s.a[k];
                let one = 1.0 - act * act;
                let dl_da = dx[k] + dx2[k];
                let dlogp_du = 2.0 * act * one / (one + SQUASH_EPS);
                let du = alpha * inv_b * dlogp_du + dl_da * one;
                dmu[k] = du;
                dls[k] = match s.clamped[k] {
                    true => 0.0,
                    false => du * s.log_std[k].exp() * s.eps[k] - alpha * inv_b,
                };
            }
        }
        // The backward of each half of the actor's pass, side by side; the
        // gradient is the first half's plus the second's.
        let n0 = half(b);
        let [c0t, c0m, c0s, _, _, _, _, _, _, _, c1t, c1m, c1s] = &mut self.caches;
        let nets = [&self.trunk, &self.mu, &self.log_std];
        let (dmu0, dmu1) = dmu.split_at(n0 * a);
        let (dls0, dls1) = dls.split_at(n0 * a);
        let mut g0 = None;
        let mut g1 = None;
        let g1_out = &mut g1;
        crate::par::join(
            self.config.threads,
            move || {
                if b > n0 {
                    *g1_out = Some(actor_backward(nets, [c1t, c1m, c1s], dmu1, dls1));
                }
            },
            || g0 = Some(actor_backward(nets, [c0t, c0m, c0s], dmu0, dls0)),
        );
        let mut g = g0.expect("the first half ran");
        if let Some(g1) = g1 {
            for (x, y) in g.iter_mut().zip(&g1) {
                x.iter_mut().zip(y).for_each(|(x, y)| *x += y);
            }
        }
        (loss, Some(g))
    }

    /// Every network, target, optimiser and the temperature into `st` (`sac.*`).
    pub fn save_into(&self, st: &mut crate::nn::TensorStore) {
        let nets = [
            ("trunk", &self.trunk),
            ("mu", &self.mu),
            ("log_std", &self.log_std),
            ("q1", &self.q1),
            ("q2", &self.q2),
            ("q1_target", &self.q1_target),
            ("q2_target", &self.q2_target),
        ];
        for (name, net) in nets {
            st.insert(format!("sac.{name}"), vec![net.params.len()], &net.params);
        }
        for (i, o) in self.opt.iter().enumerate() {
            o.save_into(st, &format!("sac.opt{i}"));
        }
        self.alpha_opt.save_into(st, "sac.alpha_opt");
        st.insert("sac.log_alpha", vec![1], &[self.log_alpha]);
    }

    /// Restores what [`Sac::save_into`] wrote (same shapes).
    pub fn load_from(&mut self, st: &crate::nn::TensorStore) -> Result<()> {
        let nets = [
            ("trunk", &mut self.trunk),
            ("mu", &mut self.mu),
            ("log_std", &mut self.log_std),
            ("q1", &mut self.q1),
            ("q2", &mut self.q2),
            ("q1_target", &mut self.q1_target),
            ("q2_target", &mut self.q2_target),
        ];
        for (name, net) in nets {
            let n = net.params.len();
            net.params
                .copy_from_slice(st.get(&format!("sac.{name}"), &[n])?);
        }
        for (i, o) in self.opt.iter_mut().enumerate() {
            o.load_from(st, &format!("sac.opt{i}"))?;
        }
        self.alpha_opt.load_from(st, "sac.alpha_opt")?;
        self.log_alpha = st.get("sac.log_alpha", &[1])?[0];
        Ok(())
    }

    /// Trunk and mean head as a [`GaussianPolicy`] (`tanh(mean)` is SAC's
    /// deterministic action), for storing and replaying the expert.
    pub fn to_policy(&self, rng: &mut Rng) -> Result<(GaussianPolicy, PolicyConfig)> {
        let cfg = PolicyConfig {
            hidden: self.config.hidden.clone(),
            activation: self.config.activation,
            init_log_std: 0.0,
            squash: Squash::Tanh,
        };
        let mut p = GaussianPolicy::new(self.obs_dim, self.act_dim, &cfg, rng)?;
        // Layer by layer, [w, b] each: the trunk's layers, then the mean head's.
        let n = self.trunk.params.len();
        p.net.params[..n].copy_from_slice(&self.trunk.params);
        p.net.params[n..].copy_from_slice(&self.mu.params);
        Ok((p, cfg))
    }
}

/// Trunk, μ and log σ gradients of one pass of the actor (its caches), from
/// the loss gradients w.r.t. μ and log σ, `[rows, act]` each.
fn actor_backward(
    nets: [&Mlp; 3],
    caches: [&mut MlpCache; 3],
    dmu: &[f32],
    dls: &[f32],
) -> [Vec<f32>; 3] {
    let [trunk, mu, log_std] = nets;
    let [ct, cm, cs] = caches;
    let rows = dmu.len() / mu.output_dim().max(1);
    let h_dim = mu.input_dim();
    let (mut dh, mut dh2) = (vec![0.0; rows * h_dim], vec![0.0; rows * h_dim]);
    let mut g_mu = mu.zero_grads();
    mu.backward(cm, dmu, &mut g_mu, Some(&mut dh));
    let mut g_ls = log_std.zero_grads();
    log_std.backward(cs, dls, &mut g_ls, Some(&mut dh2));
    dh.iter_mut().zip(&dh2).for_each(|(x, y)| *x += y);
    let mut g_t = trunk.zero_grads();
    trunk.backward(ct, &dh, &mut g_t, None);
    [g_t, g_mu, g_ls]
}

/// One critic's step toward the targets `y: [b]` on `x: [b, obs + act]`;
/// returns its loss, mean `(Q(s, a) − y)²`.
fn critic_step(net: &mut Mlp, opt: &mut Adam, cache: &mut MlpCache, x: &[f32], y: &[f32]) -> f32 {
    let b = y.len();
    let q = net.forward(x, b, cache);
    let dy: Vec<f32> = q
        .iter()
        .zip(y)
        .map(|(q, y)| 2.0 * (q - y) / b as f32)
        .collect();
    let loss = q.iter().zip(y).map(|(q, y)| (q - y).powi(2)).sum::<f32>() / b as f32;
    let mut g = net.zero_grads();
    net.backward(cache, &dy, &mut g, None);
    opt.step(&mut net.params, &g);
    loss
}

/// Where SAC training stands (every 1,000 env steps).
#[derive(Clone, Copy, Debug, Default)]
pub struct SacProgress {
    /// Env steps so far.
    pub env_steps: usize,
    /// Episodes finished.
    pub episodes: usize,
    /// Mean return (the mode's evaluation reward) of the last 10 episodes.
    pub mean_return: f64,
    /// The last gradient step.
    pub stats: SacStats,
}

/// Resume points of [`train_sac`]: small (networks, optimisers, random
/// state, counters; not the replay buffer), so they can be committed and a
/// training continued on another machine. A continued run first refills its
/// buffer with `refill_steps` steps of the current policy, then updates
/// again: it does not end bit for bit as the uninterrupted one would.
pub struct SacResume<'a> {
    /// A resume point to continue from.
    pub from: Option<&'a crate::nn::TensorStore>,
    /// Receives each resume point (after `sac.resume_every` env steps) to
    /// add the caller's own state and write it.
    pub write: &'a mut dyn FnMut(crate::nn::TensorStore) -> Result<()>,
    /// The replay buffer's file, used with `sac.keep_replay`.
    pub replay_file: Option<&'a std::path::Path>,
}

/// Trains SAC on `mode`'s evaluation reward (times `reward_scale`) for
/// `total_steps` env steps of one env, one gradient step per env step once
/// `learning_starts` steps are in the buffer.
#[allow(clippy::too_many_arguments)]
pub fn train_sac(
    env: &mut dyn crate::env::Env,
    mode: usize,
    cfg: &SacConfig,
    total_steps: usize,
    seed: u64,
    reward_scale: f32,
    on_progress: &mut dyn FnMut(&SacProgress),
    resume: Option<SacResume>,
) -> Result<Sac> {
    // Refused under its own key: `scoped_precision` would say `matmul`,
    // the training's key, not SAC's.
    cfg.matmul.check_key("sac.matmul")?;
    let _precision = crate::nn::linalg::scoped_precision(cfg.matmul)?;
    let spec = env.spec().clone();
    let (d, a) = (spec.obs_dim, spec.act_dim);
    let mut rng = crate::rng::seeded(seed);
    let mut sac = Sac::new(d, a, cfg.clone(), &mut rng)?;
    let mut replay = Replay::new(d, a, cfg.buffer.min(total_steps.max(cfg.batch)));
    let (mut obs, mut next, mut act) = (vec![0.0; d], vec![0.0; d], vec![0.0; a]);
    let mut batch = Batch::default();
    let mut returns: Vec<f64> = Vec::new();
    let (mut episode, mut ret) = (0u64, 0.0f64);
    let (mut first, mut refill_until) = (0usize, 0usize);
    let (from, mut write, replay_file) = match resume {
        Some(r) => (
            r.from,
            Some(r.write),
            r.replay_file.filter(|_| cfg.keep_replay),
        ),
        None => (None, None, None),
    };
    // Pushes already in the replay file.
    let mut synced = 0u64;
    if let Some(st) = from {
        sac.load_from(st)?;
        rng = st.get_rng("sac.rng")?;
        first = st.get_json("sac.env_steps")?;
        episode = st.get_json("sac.episodes")?;
        returns = st.get_json("sac.returns")?;
        if first > total_steps {
            return Err(crate::Error::config(
                "resume",
                format!(
                    "the resume point is at env step {first}, the training ends at {total_steps} \
                     (a budget of the point's own steps ends the training there)"
                ),
            ));
        }
        if first == total_steps {
            // Nothing left to train: the caller finishes with this policy,
            // and gets the point's own report (its last training episodes).
            on_progress(&progress(first, &returns, SacStats::default()));
            return Ok(sac);
        }
        let mark: Option<super::replay::ReplayMark> = st.get_json("sac.replay").ok();
        match (replay_file.filter(|p| p.exists()), mark) {
            (Some(path), Some(mark)) => {
                replay.read_back(path, mark)?;
                synced = mark.pushed;
            }
            _ => {
                let refill = cfg.refill_steps.min(cfg.buffer).max(cfg.learning_starts);
                refill_until = first + refill.max(cfg.batch);
            }
        }
    }
    env.reset(crate::rng::child_seed(seed, episode), Some(mode), &mut obs);
    let mut stats = SacStats::default();
    for t in first..total_steps {
        if t < cfg.start_steps {
            act.iter_mut()
                .for_each(|x| *x = crate::rng::uniform(&mut rng, -1.0, 1.0));
        } else {
            sac.act(&obs, 1, false, &mut rng, &mut act);
        }
        let r = env.step(&act, &mut next);
        if let Some(e) = env.take_error() {
            return Err(e);
        }
        crate::error::ensure_finite("SAC", t, "observation", &next)?;
        replay.push(
            &obs,
            &act,
            r.eval_reward * reward_scale,
            &next,
            r.terminated,
        );
        ret += f64::from(r.eval_reward);
        if r.done() {
            returns.push(ret);
            ret = 0.0;
            episode += 1;
            env.reset(crate::rng::child_seed(seed, episode), Some(mode), &mut obs);
        } else {
            std::mem::swap(&mut obs, &mut next);
        }
        if t + 1 >= cfg.learning_starts.max(refill_until) && replay.len() >= cfg.batch {
            replay.sample(cfg.batch, &mut rng, &mut batch);
            stats = sac.update(&batch, &mut rng);
            if !(stats.critic_loss.is_finite() && stats.actor_loss.is_finite()) {
                return Err(crate::Error::NonFinite(format!(
                    "SAC losses at env step {t}: critic {}, actor {}",
                    stats.critic_loss, stats.actor_loss
                )));
            }
        }
        if let Some(w) = write.as_deref_mut() {
            if cfg.resume_every > 0 && (t + 1) % cfg.resume_every == 0 && t + 1 < total_steps {
                let mut st = crate::nn::TensorStore::default();
                if let Some(path) = replay_file {
                    // The rows first: the point that counts on them comes after.
                    replay.write_since(path, synced)?;
                    synced = replay.mark().pushed;
                    st.put_json("sac.replay", serde_json::json!(replay.mark()));
                }
                sac.save_into(&mut st);
                st.put_json("sac.rng", serde_json::json!(rng.state()));
                st.put_json("sac.env_steps", serde_json::json!(t + 1));
                // The running episode is not kept: a continued run starts the next one.
                st.put_json("sac.episodes", serde_json::json!(episode + 1));
                let keep = &returns[returns.len().saturating_sub(100)..];
                st.put_json("sac.returns", serde_json::json!(keep));
                w(st)?;
            }
        }
        if (t + 1) % 1000 == 0 || t + 1 == total_steps {
            on_progress(&progress(t + 1, &returns, stats));
        }
    }
    Ok(sac)
}

/// The report after `env_steps` steps: the mean of the last ten finished episodes' returns.
fn progress(env_steps: usize, returns: &[f64], stats: SacStats) -> SacProgress {
    let tail = &returns[returns.len().saturating_sub(10)..];
    SacProgress {
        env_steps,
        episodes: returns.len(),
        mean_return: tail.iter().sum::<f64>() / tail.len().max(1) as f64,
        stats,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::seeded;

    fn small() -> SacConfig {
        SacConfig {
            hidden: vec![16, 16],
            batch: 8,
            buffer: 64,
            ..SacConfig::default()
        }
    }

    #[test]
    fn the_actor_gradient_matches_finite_differences_of_the_loss() {
        let mut rng = seeded(3);
        // Smooth networks: finite differences across ReLU kinks are not derivatives.
        let cfg = SacConfig {
            activation: Activation::Tanh,
            ..small()
        };
        let mut sac = Sac::new(3, 2, cfg, &mut rng).unwrap();
        let b = 8;
        let obs: Vec<f32> = (0..b * 3).map(|_| normal(&mut rng)).collect();
        let alpha = 0.3;
        let mut s = Sample::default();
        sac.sample(&obs, b, &mut rng, &mut s);
        let eps = s.eps.clone();
        let loss_at = |sac: &mut Sac| {
            let mut s = Sample {
                eps: eps.clone(),
                ..Default::default()
            };
            sac.sample(&obs, b, &mut seeded(0), &mut s);
            sac.actor_grads(&obs, b, &mut s, alpha, false).0 as f64
        };
        let mut s2 = Sample {
            eps: eps.clone(),
            ..Default::default()
        };
        sac.sample(&obs, b, &mut seeded(0), &mut s2);
        let [g_trunk, g_mu, g_ls] = sac.actor_grads(&obs, b, &mut s2, alpha, true).1.unwrap();
        let h = 2e-3f32;
        let mut worst = 0.0f64;
        for (which, g) in [(0, &g_trunk), (1, &g_mu), (2, &g_ls)] {
            for idx in (0..g.len()).step_by(7) {
                fn param(sac: &mut Sac, which: usize, idx: usize) -> &mut f32 {
                    match which {
                        0 => &mut sac.trunk.params[idx],
                        1 => &mut sac.mu.params[idx],
                        _ => &mut sac.log_std.params[idx],
                    }
                }
                let p0 = *param(&mut sac, which, idx);
                *param(&mut sac, which, idx) = p0 + h;
                let up = loss_at(&mut sac);
                *param(&mut sac, which, idx) = p0 - h;
                let down = loss_at(&mut sac);
                *param(&mut sac, which, idx) = p0;
                let fd = (up - down) / (2.0 * h as f64);
                let g = g[idx] as f64;
                // f32 losses: finite differences carry about 1e-4 of rounding.
                let err = (fd - g).abs() / (fd.abs() + g.abs() + 3e-3);
                worst = worst.max(err);
                assert!(
                    err < 0.02,
                    "net {which} param {idx}: analytic {g} vs fd {fd}"
                );
            }
        }
        eprintln!("worst relative error {worst:.2e}");
    }

    /// A point on a line that should go to x = 1: reward −|x − 1| per step, 20 steps.
    struct Line {
        spec: crate::env::EnvSpec,
        x: f32,
        t: usize,
    }

    impl Line {
        fn new() -> Self {
            let spec = crate::env::EnvSpec {
                id: "line".into(),
                obs_dim: 1,
                act_dim: 1,
                num_modes: 1,
                max_steps: 20,
                params: serde_json::json!({}),
            };
            Line { spec, x: 0.0, t: 0 }
        }
    }

    /// Small networks that learn [`Line`] in a few thousand steps.
    fn line_config() -> SacConfig {
        SacConfig {
            hidden: vec![32, 32],
            batch: 64,
            start_steps: 300,
            learning_starts: 300,
            refill_steps: 300,
            lr: 1e-3,
            ..SacConfig::default()
        }
    }

    /// Return of one deterministic episode of [`Line`].
    fn greedy_return(sac: &mut Sac, env: &mut Line) -> f32 {
        let mut obs = [0.0f32];
        crate::env::Env::reset(env, 0, None, &mut obs);
        let (mut ret, mut a) = (0.0, [0.0f32]);
        for _ in 0..20 {
            sac.act(&obs, 1, true, &mut seeded(0), &mut a);
            ret += crate::env::Env::step(env, &a, &mut obs).eval_reward;
        }
        ret
    }

    impl crate::env::Env for Line {
        fn spec(&self) -> &crate::env::EnvSpec {
            &self.spec
        }
        fn reset(&mut self, _seed: u64, _mode: Option<usize>, obs: &mut [f32]) -> usize {
            (self.x, self.t) = (0.0, 0);
            obs[0] = 0.0;
            0
        }
        fn step(&mut self, action: &[f32], obs: &mut [f32]) -> crate::env::StepResult {
            self.x += 0.2 * action[0].clamp(-1.0, 1.0);
            self.t += 1;
            obs[0] = self.x;
            crate::env::StepResult {
                reward: 0.0,
                eval_reward: -(self.x - 1.0).abs(),
                terminated: false,
                truncated: self.t >= 20,
            }
        }
        fn mode(&self) -> usize {
            0
        }
    }

    #[test]
    fn sac_learns_to_reach_the_goal_of_a_toy_task() {
        let mut env = Line::new();
        let cfg = line_config();
        let mut log = Vec::new();
        let mut on = |p: &SacProgress| log.push(p.mean_return);
        let mut sac = train_sac(&mut env, 0, &cfg, 3000, 1, 1.0, &mut on, None).unwrap();
        // Deterministic: the best return is −(0.8 + 0.6 + 0.4 + 0.2) = −2.0; random is about −15.
        let ret = greedy_return(&mut sac, &mut env);
        eprintln!("returns while training {log:?}; deterministic {ret}");
        assert!(ret > -4.0, "deterministic return {ret}; training {log:?}");
    }

    /// `sac.matmul = "bf16"` reaches the kernels (other bits than f32) and
    /// still learns the toy task; without AMX it is refused naming the key.
    #[test]
    fn sac_at_bf16_products_learns_the_toy_task_too() {
        use crate::nn::linalg::Precision;
        let mut env = Line::new();
        let cfg = SacConfig {
            matmul: Precision::Bf16,
            ..line_config()
        };
        if !Precision::Bf16.available() {
            let e = train_sac(&mut env, 0, &cfg, 600, 1, 1.0, &mut |_| {}, None)
                .err()
                .expect("bf16 refused without AMX")
                .to_string();
            assert!(e.contains("sac.matmul") && e.contains("AMX"), "{e}");
            return;
        }
        let params = |sac: &Sac| {
            let mut st = crate::nn::TensorStore::default();
            sac.save_into(&mut st);
            st.tensors
        };
        let f32_run = train_sac(&mut env, 0, &line_config(), 600, 1, 1.0, &mut |_| {}, None);
        let bf16_run = train_sac(&mut env, 0, &cfg, 600, 1, 1.0, &mut |_| {}, None);
        assert_ne!(params(&f32_run.unwrap()), params(&bf16_run.unwrap()));
        let mut sac = train_sac(&mut env, 0, &cfg, 3000, 1, 1.0, &mut |_| {}, None).unwrap();
        let ret = greedy_return(&mut sac, &mut env);
        assert!(ret > -4.0, "deterministic return at bf16 {ret}");
    }

    #[test]
    fn the_critics_side_by_side_give_the_same_bits() {
        let mut env = Line::new();
        let mut params = |threads: usize| {
            let cfg = SacConfig {
                threads,
                ..line_config()
            };
            let sac = train_sac(&mut env, 0, &cfg, 600, 1, 1.0, &mut |_| {}, None).unwrap();
            let mut st = crate::nn::TensorStore::default();
            sac.save_into(&mut st);
            st.tensors
        };
        let one = params(1);
        assert!(!one.is_empty());
        assert_eq!(one, params(2), "threads = 2 changed the bits");
    }

    /// The resume points a fresh training of `total` steps writes.
    fn resume_points(
        env: &mut Line,
        cfg: &SacConfig,
        total: usize,
        replay_file: Option<&std::path::Path>,
    ) -> Vec<crate::nn::TensorStore> {
        let mut points = Vec::new();
        let mut write = |st: crate::nn::TensorStore| {
            points.push(st);
            Ok(())
        };
        let resume = SacResume {
            from: None,
            write: &mut write,
            replay_file,
        };
        train_sac(env, 0, cfg, total, 1, 1.0, &mut |_| {}, Some(resume)).unwrap();
        points
    }

    #[test]
    fn a_training_continues_from_its_small_resume_point() {
        let mut env = Line::new();
        let cfg = SacConfig {
            resume_every: 1500,
            ..line_config()
        };
        let points = resume_points(&mut env, &cfg, 3000, None);
        assert_eq!(points.len(), 1, "one point, at 1500 of 3000 steps");
        let st = &points[0];
        assert_eq!(st.get_json::<usize>("sac.env_steps").unwrap(), 1500);
        // No replay buffer inside: the point stays small.
        let floats: usize = st.tensors.values().map(|(_, v)| v.len()).sum();
        assert!(floats < 30_000, "{floats} floats");
        let mut steps = Vec::new();
        let mut none = |_: crate::nn::TensorStore| Ok(());
        let resume = SacResume {
            from: Some(st),
            write: &mut none,
            replay_file: None,
        };
        let mut sac = train_sac(
            &mut env,
            0,
            &cfg,
            4000,
            1,
            1.0,
            &mut |p| steps.push(p.env_steps),
            Some(resume),
        )
        .unwrap();
        assert_eq!(steps.first(), Some(&2000));
        assert_eq!(steps.last(), Some(&4000));
        let ret = greedy_return(&mut sac, &mut env);
        assert!(ret > -4.0, "continued training returns {ret}");
        // A point past the end is refused.
        let mut none = |_: crate::nn::TensorStore| Ok(());
        let resume = SacResume {
            from: Some(st),
            write: &mut none,
            replay_file: None,
        };
        let err = train_sac(&mut env, 0, &cfg, 1000, 1, 1.0, &mut |_| {}, Some(resume))
            .err()
            .unwrap();
        assert!(
            err.to_string().contains("resume point is at env step 1500"),
            "{err}"
        );
        // A budget of the point's own steps trains nothing but still reports
        // the point's last episodes (the expert record's training figure).
        let mut none = |_: crate::nn::TensorStore| Ok(());
        let resume = SacResume {
            from: Some(st),
            write: &mut none,
            replay_file: None,
        };
        let mut reports = Vec::new();
        let on = &mut |p: &SacProgress| reports.push((p.env_steps, p.episodes, p.mean_return));
        train_sac(&mut env, 0, &cfg, 1500, 1, 1.0, on, Some(resume)).unwrap();
        let returns: Vec<f64> = st.get_json("sac.returns").unwrap();
        assert!(!returns.is_empty());
        assert_eq!(reports.len(), 1);
        let (steps, episodes, mean) = reports[0];
        assert_eq!((steps, episodes), (1500, returns.len()));
        let tail = &returns[returns.len().saturating_sub(10)..];
        assert_eq!(mean, tail.iter().sum::<f64>() / tail.len() as f64);
        assert!(mean != 0.0);
    }

    /// With `sac.keep_replay`, a resume takes the buffer back from its file
    /// and updates at once; without it, it refills first (here: past the
    /// end, so the continued run never updates).
    #[test]
    fn a_resume_with_the_kept_replay_buffer_updates_at_once() {
        let t = tempfile::tempdir().unwrap();
        let file = t.path().join("replay.bin");
        let mut env = Line::new();
        let cfg = SacConfig {
            resume_every: 1500,
            refill_steps: 5000,
            keep_replay: true,
            ..line_config()
        };
        let points = resume_points(&mut env, &cfg, 3000, Some(&file));
        let st = &points[0];
        let mark: super::super::replay::ReplayMark = st.get_json("sac.replay").unwrap();
        assert_eq!(mark.len, 1500);
        let actor = |sac: &Sac| {
            let mut out = crate::nn::TensorStore::default();
            sac.save_into(&mut out);
            out.tensors["sac.mu"].clone()
        };
        let mut continued = |keep: bool| {
            let cfg = SacConfig {
                keep_replay: keep,
                ..cfg.clone()
            };
            let mut none = |_: crate::nn::TensorStore| Ok(());
            let resume = SacResume {
                from: Some(st),
                write: &mut none,
                replay_file: Some(&file),
            };
            actor(&train_sac(&mut env, 0, &cfg, 3000, 1, 1.0, &mut |_| {}, Some(resume)).unwrap())
        };
        assert_eq!(
            continued(false),
            st.tensors["sac.mu"],
            "refilling: no update"
        );
        assert_ne!(
            continued(true),
            st.tensors["sac.mu"],
            "the buffer back: updates"
        );
    }

    #[test]
    fn the_stored_policy_acts_as_the_actors_mean() {
        let mut rng = seeded(5);
        let mut sac = Sac::new(4, 3, small(), &mut rng).unwrap();
        let obs: Vec<f32> = (0..2 * 4).map(|_| normal(&mut rng)).collect();
        let mut ours = vec![0.0; 6];
        sac.act(&obs, 2, true, &mut rng, &mut ours);
        let (mut p, _) = sac.to_policy(&mut rng).unwrap();
        let (mut u, mut a, mut lp) = (vec![0.0; 6], vec![0.0; 6], vec![0.0; 2]);
        p.act(&obs, 2, true, &mut rng, &mut u, &mut a, &mut lp);
        for (x, y) in ours.iter().zip(&a) {
            assert!((x - y).abs() < 1e-5, "{ours:?} vs {a:?}");
        }
    }
}
