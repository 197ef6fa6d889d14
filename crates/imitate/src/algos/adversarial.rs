//! The one adversarial training loop shared by every method (Algorithm 1):
//!
//! 1. roll out the policy with latent codes fixed per episode;
//! 2. `updates` gradient steps of the discriminator body and its heads on
//!    policy, expert and (if the method draws them) labeled batches, with the
//!    method's losses ([`super::Method::disc_losses`]);
//! 3. turn the heads' outputs on the rollout into rewards ([`super::Method::reward`]);
//! 4. one PPO update (GAE advantages, TD(λ) value targets); a learnable `p(c)`
//!    takes the surrogate's gradient through the policy input ([`super::prior`]).
//!
//! Evaluation, checkpoints and logging are the run wrapper's ([`super::run`]).

use std::time::Instant;

use super::bc::Cloning;
use super::disc_step::{draw_rows, gather_rows, DiscOpt, DiscStep, PenaltyNoise, PenaltyPass};
use super::discriminator::{Backward, SplitPass};
use super::expert_data::{pairs, ExpertData};
use super::learner::Learner;
use super::losses::add_absorbing_value;
use super::method::RowHeads;
use super::prior::PriorTrainer;
use super::record::{DiscStats, IterRecord, PhaseTimes};
use super::run::Trainer;
use super::TrainConfig;
use crate::data::DemoSet;
use crate::env::{EnvSpec, VecEnv};
use crate::error::ensure_finite;
use crate::error::Result;
use crate::metrics::classifier::argmax;
use crate::nn::loss::{log_softmax, softmax};
use crate::nn::TensorStore;
use crate::rl::{Rollout, SkillPrior};
use crate::rng::{child_seed, seeded, Rng};

/// The loop's state between iterations.
pub struct AdversarialTrainer {
    cfg: TrainConfig,
    learner: Learner,
    ex: ExpertData,
    opt: DiscOpt,
    prior: Option<PriorTrainer>,
    /// The cloning steps after each PPO update and their random stream
    /// (`TrainConfig::bc_steps`).
    cloning: Option<(Cloning, Rng)>,
    venv: VecEnv,
    ro: Rollout,
    rng: Rng,
    obs_dim: usize,
    act_dim: usize,
    threads: usize,
}

/// What the discriminator phase leaves for the rest of the iteration.
struct DiscPhase {
    stats: DiscStats,
    /// Mean over updates of `p̄ = mean softmax(Q^c)` on the expert rows (empty without `Q^c`).
    pbar: Vec<f32>,
}

impl AdversarialTrainer {
    /// Networks, optimisers, envs and expert rows for `cfg` on `demos`.
    pub fn new(
        cfg: &TrainConfig,
        make_env: &dyn Fn() -> Result<Box<dyn crate::env::Env>>,
        demos: &DemoSet,
        spec: &EnvSpec,
    ) -> Result<Self> {
        let mut rng = seeded(cfg.seed);
        let mut learner = Learner::new(cfg, spec.obs_dim, spec.act_dim, spec.num_modes, &mut rng)?;
        learner.ppo.threads = cfg.threads.max(1);
        if cfg.obs_norm {
            learner.set_obs_norm(demos)?;
        }
        let cloning = if cfg.bc_init_epochs > 0 || cfg.bc_steps > 0 {
            // Its own random stream: the training's stays as without it.
            let pseudo = cfg.bc_init_pseudo_labels.then_some(&cfg.classifier);
            let mut c =
                super::bc::adversarial_cloning(&learner, demos, cfg.bc_lr, cfg.bc_loss, pseudo)?;
            if cfg.bc_balanced {
                c = c.balanced();
            }
            let mut bc_rng = seeded(child_seed(cfg.seed, 3));
            super::bc::pretrain(&mut learner, &mut c, cfg.bc_init_epochs, &mut bc_rng)?;
            (cfg.bc_steps > 0).then_some((c, bc_rng))
        } else {
            None
        };
        let method = learner.method.as_ref().expect("an adversarial method");
        let parts = method.parts();
        let ex = ExpertData::new(demos, &parts, &cfg.algo, spec.num_modes)?;
        if parts.skill_prior == SkillPrior::Empirical {
            // p(c) = label frequencies, fixed.
            learner.latent.theta = ex
                .label_freqs(learner.latent.k)
                .iter()
                .map(|p| p.max(1e-6).ln())
                .collect();
        }
        let disc = learner
            .disc
            .as_ref()
            .expect("adversarial learners have one");
        let opt = DiscOpt::new(disc, method.disc());
        let prior = method
            .prior(0)
            .map(|p| PriorTrainer::new(p.lr, learner.latent.k));
        let envs = (0..cfg.ppo.n_envs)
            .map(|_| make_env())
            .collect::<Result<Vec<_>>>()?;
        let mut venv = VecEnv::new(envs, child_seed(cfg.seed, 1));
        venv.threads = cfg.env_threads.max(1);
        let ro = Rollout::new(
            cfg.ppo.n_envs,
            cfg.ppo.n_steps,
            spec.obs_dim,
            spec.act_dim,
            learner.latent.k + learner.latent.eps_dim,
        );
        Ok(AdversarialTrainer {
            cfg: cfg.clone(),
            learner,
            ex,
            opt,
            prior,
            cloning,
            venv,
            ro,
            rng,
            obs_dim: spec.obs_dim,
            act_dim: spec.act_dim,
            threads: cfg.threads.max(1),
        })
    }

    /// The discriminator / encoder phase of one iteration (Algorithm 1, lines 4-6).
    fn update_discriminator(&mut self, it: usize, pi_x: &[f32], codes: &[usize]) -> DiscPhase {
        let Learner {
            disc,
            latent,
            method,
            ..
        } = &mut self.learner;
        let disc = disc.as_mut().expect("adversarial learner");
        let method = method.as_mut().expect("adversarial learner");
        let (parts, cfg) = (method.parts(), method.disc().clone());
        let (ro, ex, rng) = (&self.ro, &self.ex, &mut self.rng);
        let w = disc.body.input_dim();
        let (rows, b, k) = (ro.len(), cfg.batch, latent.k);
        let e = disc.qe.as_ref().map_or(0, |m| m.output_dim());
        let labeled = parts.labeled_batch && !ex.lab_y.is_empty();
        let log_prior: Vec<f32> = latent.probs().iter().map(|p| p.max(1e-12).ln()).collect();
        // p(c)/q(c) per code when some episodes drew their code off p(c)
        // (encoder weights, if on, take their place).
        let code_weight = (latent.uniform_mix > 0.0).then(|| latent.off_prior_weights());
        // With encoder weights: the rollout's share of each code, q(j).
        let encoder_weights = parts.encoder_code_weights.filter(|_| disc.qc.is_some());
        let rollout_share = if encoder_weights.is_some() {
            crate::rl::latent::code_shares(codes, k)
        } else {
            Vec::new()
        };
        let mut stats = DiscStats::default();
        let mut pbar = vec![0.0f32; if disc.qc.is_some() { k } else { 0 }];
        let mut probs = vec![0.0f32; b * k];
        let mut grads = disc.zero_grads();
        let mut grads_q = disc.zero_grads();
        let (mut pass, mut aux) = (SplitPass::default(), SplitPass::default());
        let mut gp = PenaltyPass::default();
        let (mut x, mut aux_x) = (Vec::new(), Vec::new());
        let (mut idx_pi, mut idx_u, mut idx_l) = (Vec::new(), Vec::new(), Vec::new());
        for update in 0..cfg.updates {
            // x: [policy b | expert b | labeled b?, w]
            draw_rows(rows, b, rng, &mut idx_pi);
            draw_rows(ex.n_unl, b, rng, &mut idx_u);
            if labeled {
                draw_rows(ex.lab_y.len(), b, rng, &mut idx_l);
            } else {
                idx_l.clear();
            }
            let sources = [
                (pi_x, &idx_pi[..]),
                (&ex.unl[..], &idx_u[..]),
                (&ex.lab[..], &idx_l[..]),
            ];
            let n = idx_pi.len() + idx_u.len() + idx_l.len();
            x.resize(n * w, 0.0);
            gather_rows(&sources, w, self.threads, &mut x);
            pass.forward(disc, &x, n, self.threads);
            let step_codes: Vec<usize> = idx_pi.iter().map(|&r| codes[r]).collect();
            let mut dd = vec![0.0f32; n];
            let mut dqc = vec![0.0f32; if disc.qc.is_some() { n * k } else { 0 }];
            let mut dqe = vec![0.0f32; n * e];
            // The penalty's noise on a worker while this thread computes
            // Q^c's probabilities and diagnostics (see `PenaltyNoise`).
            let mut gp_noise = None;
            let draw_ahead = cfg.gp_coef > 0.0 && self.threads > 1;
            let (rng_now, sigma) = (&*rng, cfg.gp_sigma);
            let gp_noise_out = &mut gp_noise;
            crate::par::join(
                if draw_ahead { self.threads } else { 1 },
                move || {
                    if draw_ahead {
                        *gp_noise_out = Some(PenaltyNoise::draw(rng_now, sigma, b * w));
                    }
                },
                || {
                    if disc.qc.is_some() {
                        // Diagnostics of Q^c: accuracy on the policy's codes; p̄ on the expert rows.
                        let hits = pass.qc[..b * k]
                            .chunks_exact(k)
                            .zip(&step_codes)
                            .filter(|(z, &y)| argmax(z) == y)
                            .count();
                        stats.qc_policy_acc += hits as f32 / b as f32;
                        softmax(&pass.qc[b * k..2 * b * k], k, &mut probs);
                        for row in probs.chunks_exact(k) {
                            pbar.iter_mut()
                                .zip(row)
                                .for_each(|(a, p)| *a += p / (b * cfg.updates) as f32);
                        }
                    }
                },
            );
            let pi_weight: Vec<f32> = match (encoder_weights, &code_weight) {
                (Some(max), _) => {
                    // p̄ so far: the mean of Q^c's posteriors over this phase's expert batches.
                    let scale = cfg.updates as f32 / (update + 1) as f32;
                    let target: Vec<f32> = pbar.iter().map(|p| p * scale).collect();
                    let w = crate::rl::latent::share_ratio(&target, &rollout_share, max);
                    step_codes.iter().map(|&c| w[c]).collect()
                }
                (None, Some(w)) => step_codes.iter().map(|&c| w[c]).collect(),
                (None, None) => Vec::new(),
            };
            grads.zero();
            let mut step = DiscStep {
                disc,
                cfg: &cfg,
                pass: &pass,
                x: &x,
                b,
                w,
                k,
                idx_pi: &idx_pi,
                codes: &step_codes,
                pi_weight: &pi_weight,
                idx_l: &idx_l,
                ro,
                latent,
                log_prior: &log_prior,
                expert_probs: if disc.qc.is_some() { &probs } else { &[] },
                ex,
                it,
                threads: self.threads,
                rng,
                gp_noise,
                dd: &mut dd,
                dqc: &mut dqc,
                dqe: &mut dqe,
                grads: &mut grads,
                stats: &mut stats,
                aux: &mut aux,
                aux_x: &mut aux_x,
                gp: &mut gp,
            };
            method.disc_losses(&mut step);
            let per_head = self.opt.per_head();
            let main = Backward {
                pass: &mut pass,
                dd: Some(&dd),
                dqc: (disc.qc.is_some() && !per_head).then_some(dqc.as_slice()),
                dqe: disc.qe.is_some().then_some(dqe.as_slice()),
            };
            DiscStep::add_pass_grads(disc, &mut gp, &mut grads, main);
            if per_head {
                // Q^c's terms through the body once more, for the body's second Adam.
                grads_q.zero();
                pass.backward(disc, None, Some(&dqc), None, &mut grads_q);
                grads
                    .qc
                    .iter_mut()
                    .zip(&grads_q.qc)
                    .for_each(|(a, b)| *a += b);
                self.opt.step(disc, &cfg, &mut grads, Some(&grads_q.body));
            } else {
                self.opt.step(disc, &cfg, &mut grads, None);
            }
        }
        stats.average(cfg.updates);
        DiscPhase { stats, pbar }
    }

    /// Fills `ro.rewards` from the discriminator heads (Algorithm 1, the
    /// reward of line 7), then adds the absorbing state's value to terminal
    /// rows (`TrainConfig::absorbing`); returns the mean per-step reward
    /// before that.
    fn compute_rewards(&mut self, pi_x: &[f32], codes: &[usize]) -> f32 {
        let disc = self.learner.disc.as_ref().expect("adversarial learner");
        let method = self.learner.method.as_ref().expect("adversarial learner");
        let ro = &mut self.ro;
        let rows = ro.len();
        let mut pass = SplitPass::default();
        pass.forward(disc, pi_x, rows, self.threads);
        let (k, ld) = (self.learner.latent.k, ro.latent_dim);
        let e = disc.qe.as_ref().map_or(0, |m| m.output_dim());
        let mut lp = vec![0.0; k];
        for r in 0..rows {
            let z = &ro.latent[r * ld..(r + 1) * ld];
            let log_qc = if disc.qc.is_some() {
                log_softmax(&pass.qc[r * k..(r + 1) * k], k, &mut lp);
                lp[codes[r]]
            } else {
                0.0
            };
            let eps_error: f32 = (0..e).map(|j| (pass.qe[r * e + j] - z[k + j]).abs()).sum();
            ro.rewards[r] = method.reward(&RowHeads {
                d: pass.d[r],
                log_qc,
                eps_error,
                env_reward: ro.env_reward[r],
            });
        }
        let mean = ro.rewards.iter().sum::<f32>() / rows.max(1) as f32;
        add_absorbing_value(
            self.cfg.absorbing,
            &mut ro.rewards,
            &ro.terminated,
            self.cfg.ppo.gamma,
        );
        mean
    }
}

impl Trainer for AdversarialTrainer {
    fn iterations(&self) -> usize {
        self.cfg.iterations()
    }

    fn iterate(&mut self, it: usize) -> Result<(IterRecord, PhaseTimes)> {
        let t0 = Instant::now();
        let l = &mut self.learner;
        self.ro.collect(
            &mut self.venv,
            &mut l.ppo.policy,
            &mut l.latent,
            false,
            &mut self.rng,
        )?;
        let t1 = Instant::now();
        let ld = self.ro.latent_dim;
        let codes: Vec<usize> = (0..self.ro.len())
            .map(|r| l.latent.code_of(&self.ro.latent[r * ld..(r + 1) * ld]))
            .collect();
        let parts = l.method.as_ref().expect("adversarial learner").parts();
        let cond_k = if parts.conditional { l.latent.k } else { 0 };
        let pi_x = pairs(
            &self.ro.obs,
            &self.ro.actions,
            self.obs_dim,
            self.act_dim,
            Some((codes.as_slice(), cond_k)).filter(|_| cond_k > 0),
        );
        let phase = self.update_discriminator(it, &pi_x, &codes);
        let disc = self.learner.disc.as_ref().expect("adversarial learner");
        let stats: Vec<f32> = phase.stats.columns().iter().map(|c| c.1 as f32).collect();
        ensure_finite("discriminator", it, "a discriminator loss", &stats)?;
        for (name, m) in [
            ("discriminator body", Some(&disc.body)),
            ("D head", Some(&disc.d)),
            ("Q^c head", disc.qc.as_ref()),
            ("Q^ε head", disc.qe.as_ref()),
        ] {
            if let Some(m) = m {
                ensure_finite(
                    "discriminator",
                    it,
                    &format!("the {name}'s weights"),
                    &m.params,
                )?;
            }
        }
        let reward_mean = self.compute_rewards(&pi_x, &codes);
        self.ro.codes = codes;
        ensure_finite("reward", it, "a policy reward", &self.ro.rewards)?;
        let t2 = Instant::now();
        let l = &mut self.learner;
        let anneal = self.cfg.lr_anneal;
        if anneal.enabled() {
            let f = anneal.factor(it, self.cfg.iterations());
            l.ppo.scale_lr(f);
            if let Some((c, _)) = &mut self.cloning {
                c.set_lr(self.cfg.bc_lr * f);
            }
        }
        l.ppo.prepare(&mut self.ro);
        let learn = l.method.as_ref().expect("adversarial learner").prior(it);
        let ppo = match (learn, self.prior.as_mut()) {
            (Some(learn), Some(prior)) => prior.ppo_update(
                &mut l.ppo,
                &self.ro,
                &mut l.latent,
                self.obs_dim,
                &learn,
                &phase.pbar,
                &mut self.rng,
            ),
            _ => l.ppo.update(&self.ro, &mut self.rng, None),
        };
        let bc_mse = match &mut self.cloning {
            Some((c, rng)) => {
                let err = c.steps(&mut l.ppo.policy, &l.latent, self.cfg.bc_steps, rng);
                ensure_finite("bc_steps", it, "the regression loss", &[err])?;
                err
            }
            None => f32::NAN,
        };
        let t3 = Instant::now();
        let n = self.ro.len();
        let mut rec = IterRecord {
            iteration: it,
            env_steps: (it + 1) * n,
            reward_mean,
            rollout_eval_reward: self.ro.eval_reward.iter().sum::<f32>() / n as f32,
            disc: phase.stats,
            ppo,
            bc_mse,
            ..Default::default()
        };
        rec.set_prior(&l.latent.probs());
        let p = &rec.ppo;
        ensure_finite(
            "PPO",
            it,
            "a PPO loss",
            &[p.policy_loss, p.value_loss, p.approx_kl, p.grad_norm],
        )?;
        ensure_finite("PPO", it, "the policy's weights", &l.ppo.policy.net.params)?;
        ensure_finite("PPO", it, "the policy's log std", &l.ppo.policy.log_std)?;
        ensure_finite(
            "PPO",
            it,
            "the value network's weights",
            &l.ppo.value.params,
        )?;
        ensure_finite("PPO", it, "the skill logits θ of p(c)", &l.latent.theta)?;
        let times = PhaseTimes {
            rollout_s: (t1 - t0).as_secs_f64(),
            disc_s: (t2 - t1).as_secs_f64(),
            ppo_s: (t3 - t2).as_secs_f64(),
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
        self.opt.save_into(store);
        if let Some(p) = &self.prior {
            p.optimizer_ref().save_into(store, "opt.prior");
        }
        if let Some((c, rng)) = &self.cloning {
            c.save_into(store, "opt.bc");
            store.put_json("state.bc_rng", serde_json::json!(rng.state()));
        }
        self.learner.ppo.save_optimizers(store);
        if let Some(m) = &self.learner.method {
            m.save_optimizers(store);
        }
        store.put_json("state.rng", serde_json::json!(self.rng.state()));
        store.put_json("state.envs", self.venv.state()?);
        store.put_json("state.rollout", self.ro.state());
        Ok(())
    }

    fn load_state(&mut self, store: &TensorStore) -> Result<()> {
        self.opt.load_from(store)?;
        if let Some(p) = &mut self.prior {
            p.optimizer().load_from(store, "opt.prior")?;
        }
        if let Some((c, rng)) = &mut self.cloning {
            c.load_from(store, "opt.bc")?;
            *rng = store.get_rng("state.bc_rng")?;
        }
        self.learner.ppo.load_optimizers(store)?;
        if let Some(m) = &mut self.learner.method {
            m.load_optimizers(store)?;
        }
        self.rng = store.get_rng("state.rng")?;
        self.venv
            .set_state(&store.get_json::<serde_json::Value>("state.envs")?)?;
        self.ro
            .set_state(&store.get_json::<serde_json::Value>("state.rollout")?)
    }

    fn steps_per_iteration(&self) -> usize {
        self.ro.len()
    }
}
