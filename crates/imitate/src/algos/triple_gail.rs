//! Triple-GAIL (Fei et al., IJCAI 2020): policy `π(a|s,c)`, a discriminator
//! `D(s,a,c)` of state-action-label triples, and a selector `C(c|s,a)`, as
//! in Triple-GAN.
//!
//! Objective (the survey slides' Algorithm 1, in this crate's convention
//! where `D` is the probability of "expert"):
//!
//! - `D` maximises `E_E[log D(s,a,c)] + ω E_π[log(1 − D(s,a,c))] +
//!   (1 − ω) E_{(s,a)~E, c~C}[log(1 − D(s,a,c))]`: real triples are
//!   labeled expert pairs; fake ones are the policy's pairs with their code
//!   and unlabeled expert pairs with a label the selector picked.
//! - `C` minimises `(1 − ω) E_{(s,a)~E, c~C}[log(1 − D(s,a,c))] + λ_E R_E +
//!   λ_G R_G`, with `R_E` its cross-entropy on labeled expert pairs and `R_G`
//!   on the policy's pairs with their codes.
//! - The policy is rewarded `−log(1 − D(s,a,c))` (the slides' `−log D` of a
//!   "fake" probability) and gets the entropy bonus λ_H.
//!
//! Choices where the sources leave it open, and why:
//! - Semi-supervised, like the rest of this crate: the labeled set is the
//!   small labeled split, and the selector labels the unlabeled split. With
//!   `method.full_labels` every expert row is labeled (the original paper's
//!   setting).
//! - The selector's adversarial term needs a gradient through the label it
//!   picks. With K small the expectation over `c ~ C` is computed exactly,
//!   `Σ_c C(c|s,a) log(1 − D(s,a,c))` (K discriminator evaluations per pair),
//!   instead of Triple-GAN's score-function estimate: no variance, same
//!   expectation. `D`'s fake triples sample one label per pair.
//! - ω = 0.5 and λ_G = 0.1 are Triple-GAN's α and α_P; λ_E = 1. The selector
//!   is its own MLP (100, 100, tanh), since `D`'s body sees the label. Codes
//!   are drawn uniformly (the labeled set, `D`'s real side, is balanced).

use serde::{Deserialize, Serialize};

use super::config::{positive, weights, DiscConfig};
use super::disc_step::{sample_rows, DiscStep};
use super::discriminator::{Backward, SplitPass};
use super::expert_data::with_label;
use super::losses::selector_adversarial;
use super::method::{Labels, Method, Parts, RealSide, RowHeads};
use super::{Algo, MethodConfig, RewardForm};
use crate::error::Result;
use crate::nn::loss::{bce_with_logits, softmax_cross_entropy};
use crate::nn::{Activation, Adam, AdamConfig, Init, Mlp, MlpCache, MlpConfig, TensorStore};
use crate::rl::SkillPrior;
use crate::rng::{categorical, Rng};

/// The selector `C(c|s,a)` and its mixing weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SelectorConfig {
    /// ω: share of the policy's triples among `D`'s fake ones (the rest are selector-labeled).
    pub omega: f32,
    /// λ_E: weight of the selector's cross-entropy on labeled expert pairs.
    pub labeled_coef: f32,
    /// λ_G: weight of its cross-entropy on the policy's pairs with their codes.
    pub generated_coef: f32,
    /// Hidden widths of the selector network.
    pub hidden: Vec<usize>,
    /// Adam learning rate of the selector.
    pub lr: f32,
}

impl Default for SelectorConfig {
    fn default() -> Self {
        SelectorConfig {
            omega: 0.5,
            labeled_coef: 1.0,
            generated_coef: 0.1,
            hidden: vec![100, 100],
            lr: 1e-3,
        }
    }
}

/// Triple-GAIL's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TripleGailConfig {
    /// Discriminator-logit reward transform.
    pub reward: RewardForm,
    /// Weight of the env's own (mode-independent) training reward.
    pub task_reward_coef: f32,
    /// λ_H, the policy's entropy bonus.
    pub policy_entropy_coef: f32,
    /// Label every expert row by its ground-truth mode (the original paper's
    /// setting; default: the small labeled split, the rest for the selector).
    pub full_labels: bool,
    /// The selector.
    pub selector: SelectorConfig,
    /// Discriminator settings.
    pub disc: DiscConfig,
}

impl Default for TripleGailConfig {
    fn default() -> Self {
        TripleGailConfig {
            reward: RewardForm::NegLogOneMinusD,
            task_reward_coef: 0.005,
            policy_entropy_coef: 1e-3,
            full_labels: false,
            selector: SelectorConfig::default(),
            disc: DiscConfig::default(),
        }
    }
}

impl MethodConfig for TripleGailConfig {
    fn validate(&self) -> Result<()> {
        let s = &self.selector;
        weights(&[
            ("task_reward_coef", self.task_reward_coef),
            ("policy_entropy_coef", self.policy_entropy_coef),
            ("selector.labeled_coef", s.labeled_coef),
            ("selector.generated_coef", s.generated_coef),
        ])?;
        if !(0.0..=1.0).contains(&s.omega) {
            return Err(crate::Error::config(
                "method.selector.omega",
                format!("{}: must lie in [0, 1]", s.omega),
            ));
        }
        positive("method.selector.lr", s.lr as f64)?;
        if s.hidden.contains(&0) {
            return Err(crate::Error::config(
                "method.selector.hidden",
                "widths must be ≥ 1",
            ));
        }
        self.disc.validate()
    }
    fn into_algo(self) -> Algo {
        Algo::Adversarial(Box::new(TripleGail {
            cfg: self,
            selector: None,
        }))
    }
}

/// Triple-GAIL on the shared loop: the method owns its selector.
pub struct TripleGail {
    cfg: TripleGailConfig,
    selector: Option<Selector>,
}

impl Method for TripleGail {
    fn parts(&self) -> Parts {
        Parts {
            conditional: true,
            labels: if self.cfg.full_labels {
                Labels::AllRows
            } else {
                Labels::LabeledSplit
            },
            real_side: RealSide::Labeled,
            entropy_bonus: self.cfg.policy_entropy_coef,
            skill_prior: SkillPrior::Uniform,
            ..Parts::GAIL
        }
    }
    fn disc(&self) -> &DiscConfig {
        &self.cfg.disc
    }
    fn build(&mut self, pair_dim: usize, k: usize, rng: &mut Rng) -> Result<()> {
        self.selector = Some(Selector::new(pair_dim, k, &self.cfg.selector, rng)?);
        Ok(())
    }
    fn disc_losses(&mut self, s: &mut DiscStep) {
        s.gan(self.cfg.selector.omega);
        s.gradient_penalty();
        let sel = self.selector.as_mut().expect("built before training");
        s.stats.selector_adversarial += selector_phase(s, sel, &self.cfg);
    }
    fn reward(&self, h: &RowHeads) -> f32 {
        h.reward(self.cfg.reward, self.cfg.task_reward_coef, 0.0, 0.0)
    }
    fn save_into(&self, store: &mut TensorStore) {
        if let Some(sel) = &self.selector {
            for (n, sh, v) in sel.net.tensors("selector") {
                store.insert(n, sh, v);
            }
        }
    }
    fn load_from(&mut self, store: &TensorStore) -> Result<()> {
        match &mut self.selector {
            Some(sel) => sel.net.load("selector", store),
            None => Ok(()),
        }
    }
    fn save_optimizers(&self, store: &mut TensorStore) {
        if let Some(sel) = &self.selector {
            sel.opt.save_into(store, "opt.selector");
        }
    }
    fn load_optimizers(&mut self, store: &TensorStore) -> Result<()> {
        match &mut self.selector {
            Some(sel) => sel.opt.load_from(store, "opt.selector"),
            None => Ok(()),
        }
    }
}

/// Triple-GAIL's part of a discriminator step: `D`'s fake triples from the
/// selector (unlabeled expert pairs with a sampled label, weight `1 − ω`),
/// whose gradient goes into `s.grads`, and one selector step. Returns the
/// selector's adversarial term.
fn selector_phase(s: &mut DiscStep, sel: &mut Selector, cfg: &TripleGailConfig) -> f32 {
    let (b, k, disc, ex) = (s.b, s.k, s.disc, s.ex);
    let w = disc.body.input_dim() - k;
    let (mut u, mut lab, mut idx) = (Vec::new(), Vec::new(), Vec::new());
    sample_rows(
        &ex.sel_unl,
        w,
        ex.sel_unl.len() / w,
        b,
        s.rng,
        &mut u,
        &mut idx,
    );
    // D's fake side: (s, a, c ~ C(·|s,a)).
    let picked = pick_labels(sel, &u, b, k, s.rng);
    let mut pass = SplitPass::default();
    pass.forward(disc, &with_label(&u, w, &picked, k), b, s.threads);
    let mut dd = vec![0.0; b];
    let zeros = vec![0.0; b];
    bce_with_logits(
        &pass.d,
        &zeros,
        0.5 * cfg.disc.gan_coef * (1.0 - cfg.selector.omega),
        &mut dd,
    );
    let fake = Backward {
        pass: &mut pass,
        dd: Some(&dd),
        dqc: None,
        dqe: None,
    };
    DiscStep::add_pass_grads(disc, s.gp, s.grads, fake);
    // The selector: D's logit of every pair under every label, [b, K].
    let every: Vec<usize> = (0..b * k).map(|j| j % k).collect();
    let u_rep: Vec<f32> = u
        .chunks_exact(w)
        .flat_map(|r| (0..k).flat_map(move |_| r.iter().copied()))
        .collect();
    let mut all = SplitPass::default();
    all.forward(disc, &with_label(&u_rep, w, &every, k), b * k, s.threads);
    sample_rows(&ex.sel_lab, w, ex.lab_y.len(), b, s.rng, &mut lab, &mut idx);
    let lab_y: Vec<usize> = idx.iter().map(|&i| ex.lab_y[i]).collect();
    // Policy pairs without their code columns, labeled with the code.
    let pi: Vec<f32> = s.x[..b * (w + k)]
        .chunks_exact(w + k)
        .flat_map(|r| r[..w].iter().copied())
        .collect();
    let st = selector_step(
        sel,
        &cfg.selector,
        k,
        &u,
        &all.d,
        &lab,
        &lab_y,
        &pi,
        s.codes,
    );
    s.stats.qc_labeled_acc += st.labeled_acc;
    s.stats.qc_policy_acc += st.policy_acc;
    st.adversarial
}

/// The selector network with its optimiser.
pub struct Selector {
    /// `[obs + act] -> [K]` label logits.
    pub net: Mlp,
    opt: Adam,
    cache: MlpCache,
}

impl Selector {
    /// A fresh selector on `(s, a)` pairs of width `in_dim`.
    pub fn new(in_dim: usize, k: usize, cfg: &SelectorConfig, rng: &mut Rng) -> Result<Self> {
        let net = Mlp::new(
            MlpConfig::new(in_dim, &cfg.hidden, k, Activation::Tanh).with_init(Init::Orthogonal {
                hidden_gain: std::f32::consts::SQRT_2,
                output_gain: 0.01,
            }),
            rng,
        )?;
        let opt = Adam::new(AdamConfig::lr(cfg.lr), net.num_params());
        Ok(Selector {
            net,
            opt,
            cache: MlpCache::default(),
        })
    }

    /// `[n, K]` label logits of `x: [n, obs + act]`.
    pub fn logits(&mut self, x: &[f32], n: usize) -> Vec<f32> {
        self.net.forward(x, n, &mut self.cache).to_vec()
    }
}

/// What one selector step reports.
#[derive(Clone, Copy, Debug, Default)]
pub struct SelectorStep {
    /// Accuracy of the selector on the labeled batch.
    pub labeled_acc: f32,
    /// Accuracy of the selector on the policy batch (its code).
    pub policy_acc: f32,
    /// The adversarial term `Σ_c C log(1 − D)` (mean).
    pub adversarial: f32,
}

/// Samples the selector's labels for unlabeled expert pairs `u: [n, w]`
/// (one per pair, from `C(·|s,a)`), for `D`'s fake side.
pub fn pick_labels(sel: &mut Selector, u: &[f32], n: usize, k: usize, rng: &mut Rng) -> Vec<usize> {
    let z = sel.logits(u, n);
    let mut p = vec![0.0; z.len()];
    crate::nn::loss::softmax(&z, k, &mut p);
    p.chunks_exact(k).map(|row| categorical(rng, row)).collect()
}

/// One gradient step of the selector: exact adversarial term on unlabeled
/// pairs `u` given `d_all: [n_u, K]` (D's logit of each pair under each label),
/// cross-entropy on labeled pairs `(lab, lab_y)` and policy pairs `(pi, pi_y)`.
#[allow(clippy::too_many_arguments)]
pub fn selector_step(
    sel: &mut Selector,
    cfg: &SelectorConfig,
    k: usize,
    u: &[f32],
    d_all: &[f32],
    lab: &[f32],
    lab_y: &[usize],
    pi: &[f32],
    pi_y: &[usize],
) -> SelectorStep {
    let mut grads = sel.net.zero_grads();
    let mut out = SelectorStep::default();
    let acc = |z: &[f32], y: &[usize]| {
        z.chunks_exact(k)
            .zip(y)
            .filter(|(r, &y)| crate::metrics::classifier::argmax(r) == y)
            .count() as f32
            / y.len().max(1) as f32
    };
    // (pairs, labels or None for the adversarial term, weight)
    type Part<'a> = (&'a [f32], Option<&'a [usize]>, f32);
    let parts: [Part; 3] = [
        (u, None, 1.0 - cfg.omega),
        (lab, Some(lab_y), cfg.labeled_coef),
        (pi, Some(pi_y), cfg.generated_coef),
    ];
    for (part, (x, y, coef)) in parts.into_iter().enumerate() {
        let n = match y {
            Some(y) => y.len(),
            None => d_all.len() / k,
        };
        if n == 0 || coef == 0.0 {
            continue;
        }
        // [n, obs + act] -> [n, K]
        let z = sel.net.forward(x, n, &mut sel.cache).to_vec();
        let mut dz = vec![0.0; z.len()];
        match y {
            None => out.adversarial = selector_adversarial(&z, d_all, k, coef, &mut dz) / coef,
            Some(y) => {
                softmax_cross_entropy(&z, y, k, coef, &mut dz);
                if part == 1 {
                    out.labeled_acc = acc(&z, y);
                } else {
                    out.policy_acc = acc(&z, y);
                }
            }
        }
        sel.net.backward(&mut sel.cache, &dz, &mut grads, None);
    }
    crate::nn::clip_global_norm(&mut [&mut grads], 1.0);
    sel.opt.step(&mut sel.net.params, &grads);
    out
}
