//! The one adversarial training loop shared by every method (Algorithm 1):
//!
//! 1. roll out the policy with latent codes fixed per episode;
//! 2. `updates` gradient steps of the discriminator body and its heads on
//!    policy, unlabeled-expert and labeled-expert batches;
//! 3. turn the heads' outputs on the rollout into rewards;
//! 4. one PPO update (GAE advantages, TD(λ) value targets); a learnable `p(c)`
//!    takes the surrogate's gradient through the policy input;
//! 5. every so often, evaluate NMI / ENT / task reward.
//!
//! The gradient penalty `E‖∇_x D‖²` needs second derivatives, which a
//! first-order engine does not have. It is estimated instead by random finite
//! differences: for `δ ~ N(0, σ²I)`, `E_δ[(D(x+δ) - D(x))²] / σ² → ‖∇_x D(x)‖²`
//! as σ → 0, and the estimate's parameter gradient needs only two ordinary
//! backward passes.
//!
//! The `Q^c` head has its own Adam (the authors' learning rate 1e-2 and weight
//! decay 1e-3); the shared body is stepped by the discriminator's optimiser
//! with the summed gradient of all heads' losses.

use std::time::Instant;

use rand::Rng as _;
use serde::{Deserialize, Serialize};

use super::discriminator::{DiscGrads, Discriminator, SplitPass};
use super::latent::{LatentSpace, SkillPrior};
use super::losses::{gumbel_softmax_backward, info_nce, rim_loss};
use super::triple_gail::{pick_labels, selector_step, Selector};
use super::MethodConfig;
use crate::data::{DemoSet, Split, Transitions};
use crate::env::{Env, VecEnv};
use crate::error::{Error, Result};
use crate::experiment::RunDir;
use crate::metrics::{evaluate, BehaviourClassifier, ClassifierConfig, EvalConfig, EvalResult};
use crate::nn::loss::{bce_with_logits, l1, log_softmax, softmax_cross_entropy};
use crate::nn::{Adam, AdamConfig, Mlp, TensorStore};
use crate::rl::ppo::{Ppo, PpoConfig, PpoStats};
use crate::rl::Rollout;
use crate::rng::{child_seed, normal, seeded, Rng};

/// Everything a training run needs; written to the run directory as `config.toml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrainConfig {
    /// Method name (see `algos::METHODS`).
    pub algo: String,
    /// Environment registry name.
    pub env: String,
    /// Environment parameters (a table; empty = the env's defaults).
    pub env_params: serde_json::Map<String, serde_json::Value>,
    /// Env steps to train for (rounded up to whole PPO iterations).
    pub total_env_steps: usize,
    /// Master seed.
    pub seed: u64,
    /// Threads for stepping the envs (1: the main thread).
    pub env_threads: usize,
    /// Threads for the discriminator's batches and for PPO (the value network
    /// trains beside the policy). Results depend on this number (the order of
    /// sums changes) but not on scheduling.
    pub threads: usize,
    /// Save a checkpoint every this many iterations (0: only the final one).
    pub checkpoint_every: usize,
    /// The method's components and weights.
    pub method: MethodConfig,
    /// PPO settings.
    pub ppo: PpoConfig,
    /// Evaluation settings.
    pub eval: EvalConfig,
    /// Behaviour-classifier settings.
    pub classifier: ClassifierConfig,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            algo: "ess-infogail".into(),
            env: "trajectory2d".into(),
            env_params: Default::default(),
            total_env_steps: 2_000_000,
            seed: 0,
            env_threads: 1,
            threads: 2,
            checkpoint_every: 0,
            method: MethodConfig::default(),
            ppo: PpoConfig::default(),
            eval: EvalConfig::default(),
            classifier: ClassifierConfig::default(),
        }
    }
}

impl TrainConfig {
    /// The default config of a method by name.
    pub fn for_method(algo: &str) -> Result<Self> {
        Ok(TrainConfig {
            algo: algo.into(),
            method: super::method(algo)?,
            ..Default::default()
        })
    }
    /// PPO iterations the run will make.
    pub fn iterations(&self) -> usize {
        self.total_env_steps.div_ceil(self.ppo.batch_size()).max(1)
    }
}

/// Discriminator diagnostics of one iteration (means over its updates).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct DiscStats {
    /// `mean(BCE_policy, BCE_expert)`.
    pub gan_loss: f32,
    /// Fraction of policy pairs with `D < 0.5`.
    pub acc_policy: f32,
    /// Fraction of expert pairs with `D > 0.5`.
    pub acc_expert: f32,
    /// Accuracy of `Q^c` (Triple-GAIL: of the selector) on the labeled batch.
    pub qc_labeled_acc: f32,
    /// Accuracy of `Q^c` (Triple-GAIL: of the selector) on policy pairs w.r.t. their code.
    pub qc_policy_acc: f32,
    /// Triple-GAIL: the selector's adversarial term `Σ_c C log(1 − D)`.
    pub selector_adversarial: f32,
    /// L1 error of `Q^ε` on policy pairs.
    pub eps_l1: f32,
    /// Mean conditional entropy of `Q^c` on unlabeled expert pairs.
    pub rim_cond_entropy: f32,
    /// Gradient-penalty estimate.
    pub grad_penalty: f32,
    /// InfoNCE loss of `Q^c` between expert pairs and their noisy copies.
    pub contrastive: f32,
}

/// Output of the discriminator phase.
struct DiscPhase {
    stats: DiscStats,
    /// Mean over updates of `p̄ = mean softmax(Q^c)` on unlabeled expert data (empty without `Q^c`).
    pbar: Vec<f32>,
}

/// One iteration's record (also a row of `metrics.csv`).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct IterRecord {
    /// Iteration index (from 0).
    pub iteration: usize,
    /// Env steps so far.
    pub env_steps: usize,
    /// Seconds since the start.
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
    /// Evaluation, when one ran this iteration.
    pub eval: Option<EvalResult>,
}

impl IterRecord {
    /// Columns for the metrics CSV (NaN where no evaluation ran).
    pub fn row(&self) -> Vec<(&'static str, f64)> {
        let e = self.eval.as_ref();
        let nan = f64::NAN;
        vec![
            ("iteration", self.iteration as f64),
            ("env_steps", self.env_steps as f64),
            ("wall_s", self.wall_s),
            ("reward/mean", self.reward_mean as f64),
            ("rollout/eval_reward", self.rollout_eval_reward as f64),
            ("disc/gan_loss", self.disc.gan_loss as f64),
            ("disc/acc_policy", self.disc.acc_policy as f64),
            ("disc/acc_expert", self.disc.acc_expert as f64),
            ("disc/qc_labeled_acc", self.disc.qc_labeled_acc as f64),
            ("disc/qc_policy_acc", self.disc.qc_policy_acc as f64),
            ("disc/eps_l1", self.disc.eps_l1 as f64),
            ("disc/rim_cond_entropy", self.disc.rim_cond_entropy as f64),
            ("disc/grad_penalty", self.disc.grad_penalty as f64),
            ("disc/contrastive", self.disc.contrastive as f64),
            (
                "disc/selector_adversarial",
                self.disc.selector_adversarial as f64,
            ),
            ("ppo/policy_loss", self.ppo.policy_loss as f64),
            ("ppo/value_loss", self.ppo.value_loss as f64),
            ("ppo/entropy", self.ppo.entropy as f64),
            ("ppo/approx_kl", self.ppo.approx_kl as f64),
            ("ppo/clip_frac", self.ppo.clip_frac as f64),
            ("ppo/explained_variance", self.ppo.explained_variance as f64),
            ("ppo/lr", self.ppo.policy_lr as f64),
            ("prior/entropy", self.prior_entropy as f64),
            ("prior/max", self.prior_max as f64),
            ("eval/nmi", e.map_or(nan, |e| e.nmi)),
            ("eval/ent", e.map_or(nan, |e| e.ent)),
            ("eval/task_reward", e.map_or(nan, |e| e.task_reward)),
        ]
    }
}

/// The final record of a run (`summary.json`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrainSummary {
    /// Method.
    pub algo: String,
    /// Environment.
    pub env: String,
    /// Env steps trained.
    pub env_steps: usize,
    /// PPO iterations.
    pub iterations: usize,
    /// Wall-clock seconds of the whole run, evaluation included.
    pub wall_s: f64,
    /// `env_steps / wall_s`.
    pub env_steps_per_s: f64,
    /// Seconds spent collecting rollouts.
    pub rollout_s: f64,
    /// Seconds spent on discriminator updates and rewards.
    pub disc_s: f64,
    /// Seconds spent on PPO updates.
    pub ppo_s: f64,
    /// Seconds spent evaluating.
    pub eval_s: f64,
    /// Held-out accuracy of the behaviour classifier.
    pub classifier_accuracy: f32,
    /// NMI / ENT of the classifier on held-out *expert* data: the ceiling of the metrics.
    pub expert_nmi: f64,
    /// See `expert_nmi`.
    pub expert_ent: f64,
    /// Final `p(c)`.
    pub prior: Vec<f32>,
    /// Final evaluation.
    pub eval: Option<EvalResult>,
}

impl TrainSummary {
    /// The summary's fixed part: who trained on what, and the classifier's own scores.
    pub fn start(cfg: &TrainConfig, env: &str, classifier: Option<&BehaviourClassifier>) -> Self {
        TrainSummary {
            algo: cfg.algo.clone(),
            env: env.to_string(),
            classifier_accuracy: classifier.map_or(f32::NAN, |c| c.heldout_accuracy),
            expert_nmi: classifier.map_or(f64::NAN, |c| crate::metrics::nmi(&c.heldout_confusion)),
            expert_ent: classifier.map_or(f64::NAN, |c| crate::metrics::ent(&c.heldout_confusion)),
            ..Default::default()
        }
    }
}

/// Networks of a trained method.
pub struct Learner {
    /// Policy and value.
    pub ppo: Ppo,
    /// Discriminator and encoders.
    pub disc: Discriminator,
    /// Latent space (with the learned `p(c)`).
    pub latent: LatentSpace,
    /// Triple-GAIL's selector `C(c|s,a)`.
    pub selector: Option<Selector>,
}

impl Learner {
    /// Fresh networks for `cfg` on an env with these sizes.
    pub fn new(
        cfg: &TrainConfig,
        obs_dim: usize,
        act_dim: usize,
        num_modes: usize,
        rng: &mut Rng,
    ) -> Result<Self> {
        let m = &cfg.method;
        let latent = LatentSpace::new(m.skill_prior, num_modes, m.eps_dim, m.gumbel_tau);
        let mut ppo_cfg = cfg.ppo.clone();
        ppo_cfg.entropy_coef += m.policy_entropy_coef;
        let ppo = Ppo::new(
            ppo_cfg,
            obs_dim + crate::rl::LatentSource::dim(&latent),
            act_dim,
            rng,
        )?;
        let qc = if m.has_qc() { num_modes } else { 0 };
        let cond = if m.conditional_disc { latent.k } else { 0 };
        let disc = Discriminator::new(obs_dim + act_dim + cond, qc, m.eps_dim, &m.disc.shape, rng)?;
        let selector = if m.selector.enabled {
            Some(Selector::new(
                obs_dim + act_dim,
                num_modes,
                &m.selector,
                rng,
            )?)
        } else {
            None
        };
        Ok(Learner {
            ppo,
            disc,
            latent,
            selector,
        })
    }

    /// All tensors in one store (`policy.*`, `value.*`, `disc.*`, `prior.theta`).
    pub fn to_store(&self, cfg: &TrainConfig) -> TensorStore {
        let mut st = TensorStore::default();
        self.ppo.save_into(&mut st);
        self.disc.save_into(&mut st);
        if let Some(sel) = &self.selector {
            for (n, sh, v) in sel.net.tensors("selector") {
                st.insert(n, sh, v);
            }
        }
        if !self.latent.theta.is_empty() {
            st.insert(
                "prior.theta",
                vec![self.latent.theta.len()],
                &self.latent.theta,
            );
        }
        st.metadata.insert("algo".into(), cfg.algo.clone());
        st.metadata
            .insert("config".into(), serde_json::to_string(cfg).unwrap());
        st
    }

    /// Restores the tensors of [`Learner::to_store`].
    pub fn load(&mut self, st: &TensorStore) -> Result<()> {
        self.ppo.load_from(st)?;
        self.disc.load_from(st)?;
        if let Some(sel) = &mut self.selector {
            sel.net.load("selector", st)?;
        }
        if !self.latent.theta.is_empty() {
            let k = self.latent.theta.len();
            self.latent
                .theta
                .copy_from_slice(st.get("prior.theta", &[k])?);
        }
        Ok(())
    }
}

/// `[n, obs + act]` rows `(s, a)`, or `[n, obs + act + k]` rows `(s, a, one-hot c)`
/// when `cond = Some((codes, k))`.
fn pairs(
    obs: &[f32],
    act: &[f32],
    d: usize,
    a: usize,
    cond: Option<(&[usize], usize)>,
) -> Vec<f32> {
    let n = obs.len() / d;
    let mut x = Vec::with_capacity(n * (d + a));
    for i in 0..n {
        x.extend_from_slice(&obs[i * d..(i + 1) * d]);
        x.extend_from_slice(&act[i * a..(i + 1) * a]);
    }
    match cond {
        Some((codes, k)) => with_label(&x, d + a, codes, k),
        None => x,
    }
}

/// One-hot labels appended to `(s, a)` rows: `[n, w] -> [n, w + k]`.
fn with_label(x: &[f32], w: usize, labels: &[usize], k: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(labels.len() * (w + k));
    for (row, &c) in x.chunks_exact(w).zip(labels) {
        out.extend_from_slice(row);
        out.extend((0..k).map(|j| if j == c { 1.0 } else { 0.0 }));
    }
    out
}

fn sample_rows(
    src: &[f32],
    w: usize,
    n_src: usize,
    b: usize,
    rng: &mut Rng,
    out: &mut Vec<f32>,
    idx: &mut Vec<usize>,
) {
    idx.clear();
    for _ in 0..b {
        let i = rng.gen_range(0..n_src);
        idx.push(i);
        out.extend_from_slice(&src[i * w..(i + 1) * w]);
    }
}

/// `out = src + N(0, sigma²)` element-wise.
fn noisy_copy(src: &[f32], sigma: f32, rng: &mut Rng, out: &mut Vec<f32>) {
    out.clear();
    out.extend(src.iter().map(|v| v + sigma * normal(rng)));
}

/// Optimisers of the discriminator parts.
struct DiscOpt {
    body: Adam,
    d: Adam,
    qc: Option<Adam>,
    qe: Option<Adam>,
}

impl DiscOpt {
    fn new(disc: &Discriminator, c: &super::DiscConfig) -> Self {
        let a = AdamConfig::lr(c.lr);
        let q = AdamConfig {
            lr: c.qc_lr,
            weight_decay: c.qc_weight_decay,
            ..Default::default()
        };
        DiscOpt {
            body: Adam::new(a, disc.body.num_params()),
            d: Adam::new(a, disc.d.num_params()),
            qc: disc.qc.as_ref().map(|m| Adam::new(q, m.num_params())),
            qe: disc.qe.as_ref().map(|m| Adam::new(a, m.num_params())),
        }
    }
    fn step(&mut self, disc: &mut Discriminator, g: &DiscGrads) {
        self.body.step(&mut disc.body.params, &g.body);
        self.d.step(&mut disc.d.params, &g.d);
        if let (Some(o), Some(m)) = (&mut self.qc, &mut disc.qc) {
            o.step(&mut m.params, &g.qc);
        }
        if let (Some(o), Some(m)) = (&mut self.qe, &mut disc.qe) {
            o.step(&mut m.params, &g.qe);
        }
    }
}

/// Adds `2·coef·W` to the gradient of every weight matrix of `m`.
fn l2_weights(m: &Mlp, coef: f32, g: &mut [f32]) {
    if coef == 0.0 {
        return;
    }
    for l in 0..m.num_layers() {
        let r = m.weight_range(l);
        g[r.clone()]
            .iter_mut()
            .zip(&m.params[r])
            .for_each(|(g, w)| *g += 2.0 * coef * w);
    }
}

/// Expert data prepared for the discriminator.
struct ExpertData {
    /// `[n_u, obs + act]` unlabeled pairs.
    unl: Vec<f32>,
    n_unl: usize,
    /// `[n_l, obs + act]` labeled pairs and their labels.
    lab: Vec<f32>,
    lab_y: Vec<usize>,
    /// Triple-GAIL: `[n_s, obs + act]` pairs the selector labels (the
    /// unlabeled split), and the labeled pairs without their one-hot label.
    sel_unl: Vec<f32>,
    sel_lab: Vec<f32>,
}

impl ExpertData {
    /// The unlabeled set for the discriminator and the labeled set for `Q^c`.
    /// With `full_labels` every expert row whose ground-truth mode is known
    /// is labeled; with `cond_k > 0` pairs carry their one-hot label.
    ///
    /// With a `selector` (Triple-GAIL) the discriminator's real side is the
    /// labeled set with its labels, and the unlabeled split goes to the selector.
    fn new(demos: &DemoSet, full_labels: bool, cond_k: usize, selector: bool) -> Result<Self> {
        let u = demos.data.of_split(Split::Unlabeled);
        let l = if full_labels {
            let idx: Vec<usize> = (0..demos.data.len())
                .filter(|&i| {
                    demos.data.split[i] != Split::HeldBack as u8 && demos.data.mode[i] >= 0
                })
                .collect();
            let mut l = demos.data.select(&idx);
            l.label = l.mode.clone();
            l
        } else {
            demos.data.of_split(Split::Labeled)
        };
        let y = |t: &Transitions, truth: bool| -> Option<Vec<usize>> {
            let v = if truth { &t.mode } else { &t.label };
            v.iter().map(|&m| usize::try_from(m).ok()).collect()
        };
        if selector {
            let lab_y = y(&l, false)
                .ok_or_else(|| Error::config("demos", "labeled rows must have labels"))?;
            let lab = pairs(
                &l.obs,
                &l.actions,
                l.obs_dim,
                l.act_dim,
                Some((&lab_y, cond_k)),
            );
            return Ok(ExpertData {
                unl: lab.clone(),
                n_unl: l.len(),
                lab,
                sel_unl: pairs(&u.obs, &u.actions, u.obs_dim, u.act_dim, None),
                sel_lab: pairs(&l.obs, &l.actions, l.obs_dim, l.act_dim, None),
                lab_y,
            });
        }
        let unl_codes = if cond_k > 0 {
            Some(y(&u, true).ok_or_else(|| {
                Error::config("demos", "a conditional discriminator needs the mode of every unlabeled row (`mode` key)")
            })?)
        } else {
            None
        };
        let lab_y =
            y(&l, false).ok_or_else(|| Error::config("demos", "labeled rows must have labels"))?;
        let (uc, lc) = (
            unl_codes.as_deref().map(|c| (c, cond_k)),
            Some((lab_y.as_slice(), cond_k)).filter(|_| cond_k > 0),
        );
        Ok(ExpertData {
            unl: pairs(&u.obs, &u.actions, u.obs_dim, u.act_dim, uc),
            n_unl: u.len(),
            lab: pairs(&l.obs, &l.actions, l.obs_dim, l.act_dim, lc),
            lab_y,
            sel_unl: Vec::new(),
            sel_lab: Vec::new(),
        })
    }

    /// Label frequencies of the expert data (for the empirical skill prior).
    fn label_freqs(&self, k: usize) -> Vec<f32> {
        let mut c = vec![0.0f32; k];
        self.lab_y.iter().for_each(|&y| c[y] += 1.0);
        let total: f32 = c.iter().sum::<f32>().max(1.0);
        c.iter().map(|x| x / total).collect()
    }
}

/// The discriminator / encoder phase of one iteration (Algorithm 1, lines 4-6).
#[allow(clippy::too_many_arguments)]
fn update_discriminator(
    disc: &mut Discriminator,
    opt: &mut DiscOpt,
    m: &MethodConfig,
    latent: &LatentSpace,
    ro: &Rollout,
    pi_x: &[f32],
    ex: &ExpertData,
    it: usize,
    threads: usize,
    mut selector: Option<&mut Selector>,
    rng: &mut Rng,
) -> DiscPhase {
    let c = &m.disc;
    let w = disc.body.input_dim();
    let rows = ro.len();
    let b = c.batch;
    let k = latent.k;
    let ld = ro.latent_dim;
    let use_lab = disc.qc.is_some() && m.qc_labeled_coef > 0.0 && !ex.lab_y.is_empty();
    let rim = Some(m.rim.scaled(m.rim_ramp(it))).filter(|r| disc.qc.is_some() && r.is_on());
    let log_prior: Vec<f32> = latent.probs().iter().map(|p| p.max(1e-12).ln()).collect();
    let mut stats = DiscStats::default();
    let mut pbar = vec![0.0f32; if disc.qc.is_some() { k } else { 0 }];
    let mut probs = vec![0.0f32; b * k];
    let mut grads = disc.zero_grads();
    let (mut pass, mut pass2, mut pass3) = (
        SplitPass::default(),
        SplitPass::default(),
        SplitPass::default(),
    );
    let (mut x, mut xp, mut xa) = (Vec::new(), Vec::new(), Vec::new());
    let (mut idx_pi, mut idx_u, mut idx_l) = (Vec::new(), Vec::new(), Vec::new());
    let zeros = vec![0.0f32; b];
    let ones = vec![1.0f32; b];
    for _ in 0..c.updates {
        // x: [policy b | unlabeled b | labeled b?, obs + act]
        x.clear();
        sample_rows(pi_x, w, rows, b, rng, &mut x, &mut idx_pi);
        sample_rows(&ex.unl, w, ex.n_unl, b, rng, &mut x, &mut idx_u);
        if use_lab {
            sample_rows(&ex.lab, w, ex.lab_y.len(), b, rng, &mut x, &mut idx_l);
        }
        let n = x.len() / w;
        pass.forward(disc, &x, n, threads);
        let d = pass.d.clone();
        let mut dd = vec![0.0f32; n];
        // Triple-GAIL: the policy's triples are a share ω of D's fake side.
        let omega = if selector.is_some() {
            m.selector.omega
        } else {
            1.0
        };
        let gl = bce_with_logits(&d[..b], &zeros, 0.5 * c.gan_coef * omega, &mut dd[..b])
            + bce_with_logits(&d[b..2 * b], &ones, 0.5 * c.gan_coef, &mut dd[b..2 * b]);
        stats.gan_loss += 0.5 * gl;
        stats.acc_policy += d[..b].iter().filter(|&&v| v < 0.0).count() as f32 / b as f32;
        stats.acc_expert += d[b..2 * b].iter().filter(|&&v| v > 0.0).count() as f32 / b as f32;

        // Q^ε: L1 regression of the policy's ε.
        let dqe = disc.qe.as_ref().map(|_| {
            let e = m.eps_dim;
            let qe = &pass.qe;
            let eps: Vec<f32> = idx_pi
                .iter()
                .flat_map(|&r| ro.latent[r * ld + k..r * ld + k + e].iter().cloned())
                .collect();
            let mut g = vec![0.0; n * e];
            stats.eps_l1 += l1(&qe[..b * e], &eps, c.eps_coef, &mut g[..b * e]);
            g
        });

        // Q^c: posterior on policy data, supervised on labeled data, RIM on unlabeled data.
        let dqc = disc.qc.as_ref().map(|_| {
            let qc = &pass.qc;
            let mut g = vec![0.0; n * k];
            let codes: Vec<usize> = idx_pi
                .iter()
                .map(|&r| latent.code_of(&ro.latent[r * ld..(r + 1) * ld]))
                .collect();
            let hits = qc[..b * k]
                .chunks_exact(k)
                .zip(&codes)
                .filter(|(z, &y)| crate::metrics::classifier::argmax(z) == y)
                .count();
            stats.qc_policy_acc += hits as f32 / b as f32;
            if m.qc_policy_coef > 0.0 {
                softmax_cross_entropy(&qc[..b * k], &codes, k, m.qc_policy_coef, &mut g[..b * k]);
            }
            if use_lab {
                let y: Vec<usize> = idx_l.iter().map(|&i| ex.lab_y[i]).collect();
                let z = &qc[2 * b * k..3 * b * k];
                softmax_cross_entropy(z, &y, k, m.qc_labeled_coef, &mut g[2 * b * k..3 * b * k]);
                let hits = z
                    .chunks_exact(k)
                    .zip(&y)
                    .filter(|(z, &y)| crate::metrics::classifier::argmax(z) == y)
                    .count();
                stats.qc_labeled_acc += hits as f32 / b as f32;
            }
            crate::nn::loss::softmax(&qc[b * k..2 * b * k], k, &mut probs);
            for row in probs.chunks_exact(k) {
                pbar.iter_mut()
                    .zip(row)
                    .for_each(|(a, p)| *a += p / (b * c.updates) as f32);
            }
            if let Some(r) = rim {
                let t = rim_loss(
                    &qc[b * k..2 * b * k],
                    k,
                    &log_prior,
                    r,
                    1.0,
                    &mut g[b * k..2 * b * k],
                );
                stats.rim_cond_entropy += t.cond_entropy;
            }
            g
        });

        // Contrastive term (Elastic-InfoGAIL): Q^c of an expert pair should match
        // Q^c of its noisy copy, and differ from the other pairs' copies.
        let mut dqc = dqc;
        let mut dq_aug = None;
        if let (true, Some(g)) = (m.contrastive_coef > 0.0, dqc.as_mut()) {
            noisy_copy(&x[b * w..2 * b * w], m.contrastive_sigma, rng, &mut xa);
            pass3.forward(disc, &xa, b, threads);
            let mut g3 = vec![0.0; b * k];
            stats.contrastive += info_nce(
                &pass.qc[b * k..2 * b * k],
                &pass3.qc,
                k,
                m.contrastive_temp,
                m.contrastive_coef,
                &mut g[b * k..2 * b * k],
                &mut g3,
            );
            dq_aug = Some(g3);
        }

        grads.zero();
        if let Some(g3) = &dq_aug {
            pass3.backward(disc, None, Some(g3), None, &mut grads);
        }
        // Gradient penalty on the expert rows, by finite differences along random δ.
        if c.gp_coef > 0.0 {
            noisy_copy(&x[b * w..2 * b * w], c.gp_sigma, rng, &mut xp);
            pass2.forward(disc, &xp, b, threads);
            let s2 = c.gp_sigma * c.gp_sigma;
            let mut dd2 = vec![0.0; b];
            let mut pen = 0.0;
            for i in 0..b {
                let diff = pass2.d[i] - d[b + i];
                pen += diff * diff / s2;
                let g = c.gp_coef * 2.0 * diff / (s2 * b as f32);
                dd2[i] = g;
                dd[b + i] -= g;
            }
            stats.grad_penalty += pen / b as f32;
            pass2.backward(disc, Some(&dd2), None, None, &mut grads);
        }
        if let Some(sel) = selector.as_deref_mut() {
            stats.selector_adversarial += selector_phase(
                disc,
                sel,
                m,
                ex,
                &x[..b * w],
                &idx_pi,
                ro,
                latent,
                threads,
                rng,
                &mut grads,
                &mut stats,
            );
        }
        pass.backward(disc, Some(&dd), dqc.as_deref(), dqe.as_deref(), &mut grads);
        l2_weights(&disc.body, c.weight_reg, &mut grads.body);
        l2_weights(&disc.d, c.weight_reg + c.logit_reg, &mut grads.d);
        if let Some(q) = &disc.qc {
            l2_weights(q, c.weight_reg, &mut grads.qc);
        }
        if let Some(q) = &disc.qe {
            l2_weights(q, c.weight_reg, &mut grads.qe);
        }
        opt.step(disc, &grads);
    }
    let u = c.updates.max(1) as f32;
    for v in [
        &mut stats.gan_loss,
        &mut stats.acc_policy,
        &mut stats.acc_expert,
        &mut stats.qc_labeled_acc,
        &mut stats.qc_policy_acc,
        &mut stats.eps_l1,
        &mut stats.rim_cond_entropy,
        &mut stats.grad_penalty,
        &mut stats.contrastive,
        &mut stats.selector_adversarial,
    ] {
        *v /= u;
    }
    DiscPhase { stats, pbar }
}

/// Triple-GAIL's part of a discriminator step: `D`'s fake triples from the
/// selector (unlabeled expert pairs with a sampled label, weight `1 − ω`),
/// whose gradient goes into `grads`, and one selector step. Returns the
/// selector's adversarial term.
#[allow(clippy::too_many_arguments)]
fn selector_phase(
    disc: &Discriminator,
    sel: &mut Selector,
    m: &MethodConfig,
    ex: &ExpertData,
    pi_x: &[f32],
    idx_pi: &[usize],
    ro: &Rollout,
    latent: &LatentSpace,
    threads: usize,
    rng: &mut Rng,
    grads: &mut DiscGrads,
    stats: &mut DiscStats,
) -> f32 {
    let (b, k) = (idx_pi.len(), latent.k);
    let w = disc.body.input_dim() - k;
    let (mut u, mut lab, mut idx) = (Vec::new(), Vec::new(), Vec::new());
    sample_rows(
        &ex.sel_unl,
        w,
        ex.sel_unl.len() / w,
        b,
        rng,
        &mut u,
        &mut idx,
    );
    // D's fake side: (s, a, c ~ C(·|s,a)).
    let picked = pick_labels(sel, &u, b, k, rng);
    let mut pass = SplitPass::default();
    pass.forward(disc, &with_label(&u, w, &picked, k), b, threads);
    let mut dd = vec![0.0; b];
    let zeros = vec![0.0; b];
    bce_with_logits(
        &pass.d,
        &zeros,
        0.5 * m.disc.gan_coef * (1.0 - m.selector.omega),
        &mut dd,
    );
    pass.backward(disc, Some(&dd), None, None, grads);
    // The selector: D's logit of every pair under every label, [b, K].
    let every: Vec<usize> = (0..b * k).map(|j| j % k).collect();
    let u_rep: Vec<f32> = u
        .chunks_exact(w)
        .flat_map(|r| (0..k).flat_map(move |_| r.iter().copied()))
        .collect();
    let mut all = SplitPass::default();
    all.forward(disc, &with_label(&u_rep, w, &every, k), b * k, threads);
    sample_rows(&ex.sel_lab, w, ex.lab_y.len(), b, rng, &mut lab, &mut idx);
    let lab_y: Vec<usize> = idx.iter().map(|&i| ex.lab_y[i]).collect();
    // Policy pairs without their code columns, labeled with the code.
    let pi: Vec<f32> = pi_x
        .chunks_exact(w + k)
        .flat_map(|r| r[..w].iter().copied())
        .collect();
    let ld = ro.latent_dim;
    let pi_y: Vec<usize> = idx_pi
        .iter()
        .map(|&r| latent.code_of(&ro.latent[r * ld..(r + 1) * ld]))
        .collect();
    let st = selector_step(sel, &m.selector, k, &u, &all.d, &lab, &lab_y, &pi, &pi_y);
    stats.qc_labeled_acc += st.labeled_acc;
    stats.qc_policy_acc += st.policy_acc;
    st.adversarial
}

/// Fills `ro.rewards` from the discriminator heads (Algorithm 1, the reward of line 7).
fn compute_rewards(
    disc: &Discriminator,
    m: &MethodConfig,
    latent: &LatentSpace,
    ro: &mut Rollout,
    pi_x: &[f32],
    threads: usize,
) {
    let rows = ro.len();
    let mut pass = SplitPass::default();
    pass.forward(disc, pi_x, rows, threads);
    let (k, e, ld) = (latent.k, m.eps_dim, ro.latent_dim);
    let mut lp = vec![0.0; k];
    for r in 0..rows {
        let mut rew = m.reward.reward(pass.d[r]) + m.task_reward_coef * ro.env_reward[r];
        let z = &ro.latent[r * ld..(r + 1) * ld];
        if m.info_reward_coef > 0.0 && disc.qc.is_some() {
            log_softmax(&pass.qc[r * k..(r + 1) * k], k, &mut lp);
            rew += m.info_reward_coef * lp[latent.code_of(z)];
        }
        if m.eps_reward_coef > 0.0 && disc.qe.is_some() {
            let err: f32 = (0..e).map(|j| (pass.qe[r * e + j] - z[k + j]).abs()).sum();
            rew -= m.eps_reward_coef * err;
        }
        ro.rewards[r] = rew;
    }
}

/// What [`train`] reports after each iteration.
pub struct Progress<'a> {
    /// The iteration's record.
    pub record: &'a IterRecord,
    /// Total iterations of the run.
    pub iterations: usize,
}

/// Trains `cfg.method` on `demos`. With a `classifier`, evaluates at the
/// configured interval and at the end; with a `run` directory, logs metrics
/// and writes checkpoints and the summary there.
pub fn train(
    cfg: &TrainConfig,
    make_env: &dyn Fn() -> Result<Box<dyn Env>>,
    demos: &DemoSet,
    mut classifier: Option<&mut BehaviourClassifier>,
    mut run: Option<&mut RunDir>,
    progress: &mut dyn FnMut(&Progress),
) -> Result<(TrainSummary, Learner)> {
    if cfg.method.trainer == super::Trainer::BehaviourCloning {
        return super::bc::train_bc(cfg, make_env, demos, classifier, run, progress);
    }
    let start = Instant::now();
    cfg.ppo.validate()?;
    let probe = make_env()?;
    let spec = probe.spec().clone();
    drop(probe);
    demos.check_env(std::path::Path::new("<demonstrations>"), &spec)?;
    let m = &cfg.method;
    if m.conditional_disc && !m.full_labels && !m.selector.enabled {
        return Err(Error::config(
            "method.conditional_disc",
            "needs method.full_labels (every expert row must carry its label)",
        ));
    }
    let cond_k = if m.conditional_disc {
        spec.num_modes
    } else {
        0
    };
    if m.selector.enabled && !m.conditional_disc {
        return Err(Error::config(
            "method.selector",
            "Triple-GAIL's selector needs method.conditional_disc",
        ));
    }
    let ex = ExpertData::new(demos, m.full_labels, cond_k, m.selector.enabled)?;
    if m.selector.enabled && (ex.lab_y.is_empty() || ex.sel_unl.is_empty()) {
        return Err(Error::config(
            "demos",
            format!(
                "method `{}` needs labeled (split 1) and unlabeled (split 0) expert rows",
                cfg.algo
            ),
        ));
    }
    if ex.n_unl == 0 {
        return Err(Error::config(
            "demos",
            "the demonstrations have no unlabeled expert rows (split 0)",
        ));
    }
    if m.uses_labels() && ex.lab_y.is_empty() {
        return Err(Error::config(
            "demos",
            format!(
                "method `{}` needs labeled demonstrations (split 1, or known modes for fully labeled methods), the file has none",
                cfg.algo
            ),
        ));
    }
    let mut rng = seeded(cfg.seed);
    let mut learner = Learner::new(cfg, spec.obs_dim, spec.act_dim, spec.num_modes, &mut rng)?;
    learner.ppo.threads = cfg.threads.max(1);
    if m.skill_prior == SkillPrior::Empirical {
        // p(c) = label frequencies, fixed.
        learner.latent.theta = ex
            .label_freqs(learner.latent.k)
            .iter()
            .map(|p| p.max(1e-6).ln())
            .collect();
    }
    let mut opt = DiscOpt::new(&learner.disc, &m.disc);
    let mut prior_opt = Adam::new(AdamConfig::lr(m.prior_lr), learner.latent.k);
    let envs = (0..cfg.ppo.n_envs)
        .map(|_| make_env())
        .collect::<Result<Vec<_>>>()?;
    let mut venv = VecEnv::new(envs, child_seed(cfg.seed, 1));
    venv.threads = cfg.env_threads.max(1);
    let ld = crate::rl::LatentSource::dim(&learner.latent);
    let mut ro = Rollout::new(
        cfg.ppo.n_envs,
        cfg.ppo.n_steps,
        spec.obs_dim,
        spec.act_dim,
        ld,
    );
    let iterations = cfg.iterations();
    let mut summary = TrainSummary::start(cfg, &spec.id, classifier.as_deref());
    let mut last_eval = None;
    for it in 0..iterations {
        let t0 = Instant::now();
        ro.collect(
            &mut venv,
            &mut learner.ppo.policy,
            &mut learner.latent,
            false,
            &mut rng,
        );
        let t1 = Instant::now();
        let codes: Vec<usize> = (0..ro.len())
            .map(|r| learner.latent.code_of(&ro.latent[r * ld..(r + 1) * ld]))
            .collect();
        let pi_x = pairs(
            &ro.obs,
            &ro.actions,
            spec.obs_dim,
            spec.act_dim,
            Some((codes.as_slice(), cond_k)).filter(|_| cond_k > 0),
        );
        let phase = update_discriminator(
            &mut learner.disc,
            &mut opt,
            m,
            &learner.latent,
            &ro,
            &pi_x,
            &ex,
            it,
            cfg.threads.max(1),
            learner.selector.as_mut(),
            &mut rng,
        );
        let dstats = phase.stats;
        compute_rewards(
            &learner.disc,
            m,
            &learner.latent,
            &mut ro,
            &pi_x,
            cfg.threads.max(1),
        );
        let t2 = Instant::now();
        learner.ppo.prepare(&mut ro);
        let ppo_stats = if m.skill_prior == SkillPrior::Gumbel {
            let (k, tau, od) = (learner.latent.k, learner.latent.tau, spec.obs_dim);
            let p = learner.latent.probs();
            let inp = ro.input_dim();
            let mut dtheta = vec![0.0f32; k];
            let only_first = m.prior_first_epoch_only;
            let ro_ref = &ro;
            let mut hook = |epoch: usize, idx: &[usize], dx: &[f32]| {
                if only_first && epoch > 0 {
                    return;
                }
                for (j, &r) in idx.iter().enumerate() {
                    let c = &ro_ref.latent[r * ld..r * ld + k];
                    let dc = &dx[j * inp + od..j * inp + od + k];
                    gumbel_softmax_backward(c, &p, dc, tau, &mut dtheta);
                }
            };
            let s = learner.ppo.update(ro_ref, &mut rng, Some(&mut hook));
            if m.prior_from_rim && m.rim.prior != 0.0 && !phase.pbar.is_empty() {
                // ∂/∂θ of w·(-Σ p̄ log softmax(θ)) = w·(p(c) - p̄)
                let w = m.rim.prior * m.rim_ramp(it);
                dtheta
                    .iter_mut()
                    .zip(p.iter().zip(&phase.pbar))
                    .for_each(|(g, (p, q))| *g += w * (p - q));
            }
            prior_opt.step(&mut learner.latent.theta, &dtheta);
            s
        } else {
            learner.ppo.update(&ro, &mut rng, None)
        };
        let t3 = Instant::now();
        summary.rollout_s += (t1 - t0).as_secs_f64();
        summary.disc_s += (t2 - t1).as_secs_f64();
        summary.ppo_s += (t3 - t2).as_secs_f64();
        let env_steps = (it + 1) * ro.len();
        let every = cfg.eval.every_env_steps;
        let due = it + 1 == iterations
            || (every > 0 && env_steps / every > (env_steps - ro.len()) / every);
        let eval = match (&mut classifier, due) {
            (Some(clf), true) => {
                let te = Instant::now();
                let r = evaluate(
                    make_env,
                    &mut learner.ppo.policy,
                    &learner.latent,
                    clf,
                    &cfg.eval,
                    child_seed(cfg.seed, 2),
                    None,
                )?;
                summary.eval_s += te.elapsed().as_secs_f64();
                Some(r)
            }
            _ => None,
        };
        let probs = learner.latent.probs();
        let rec = IterRecord {
            iteration: it,
            env_steps,
            wall_s: start.elapsed().as_secs_f64(),
            reward_mean: ro.rewards.iter().sum::<f32>() / ro.len() as f32,
            rollout_eval_reward: ro.eval_reward.iter().sum::<f32>() / ro.len() as f32,
            disc: dstats,
            ppo: ppo_stats,
            prior_entropy: -probs
                .iter()
                .filter(|&&p| p > 0.0)
                .map(|p| p * p.ln())
                .sum::<f32>(),
            prior_max: probs.iter().cloned().fold(0.0, f32::max),
            eval: eval.clone(),
        };
        if !rec.reward_mean.is_finite() {
            return Err(Error::NonFinite(format!(
                "PPO rewards at iteration {it} (lower the learning rates?)"
            )));
        }
        if let Some(rd) = run.as_deref_mut() {
            rd.log(&rec.row())?;
            if cfg.checkpoint_every > 0 && (it + 1) % cfg.checkpoint_every == 0 {
                learner
                    .to_store(cfg)
                    .save(&rd.checkpoint(&format!("iter{:05}", it + 1)))?;
            }
        }
        if eval.is_some() {
            last_eval = eval;
        }
        progress(&Progress {
            record: &rec,
            iterations,
        });
        summary.env_steps = env_steps;
        summary.iterations = it + 1;
    }
    summary.wall_s = start.elapsed().as_secs_f64();
    summary.env_steps_per_s = summary.env_steps as f64 / summary.wall_s;
    summary.prior = learner.latent.probs();
    summary.eval = last_eval;
    if let Some(rd) = run {
        learner.to_store(cfg).save(&rd.checkpoint("final"))?;
        rd.write_summary(&summary)?;
    }
    Ok((summary, learner))
}
