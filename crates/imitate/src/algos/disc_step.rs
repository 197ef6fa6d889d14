//! One discriminator update and the loss terms methods compose it from.
//!
//! The loop samples a batch `x = [policy b | expert b | labeled b?]`, runs the
//! shared body and heads on it ([`SplitPass`]), and hands a [`DiscStep`] to
//! the method, which adds the gradients of its terms with respect to the
//! heads' outputs (`dd`, `dqc`, `dqe`) and, for terms that need passes of
//! their own, parameter gradients to `grads`. The loop then backpropagates the
//! head gradients, adds the weight penalties and steps the optimisers.
//!
//! The gradient penalty `E‖∇_x D‖²` needs second derivatives, which a
//! first-order engine does not have. It is estimated instead by random finite
//! differences: for `δ ~ N(0, σ²I)`, `E_δ[(D(x+δ) - D(x))²] / σ² → ‖∇_x D(x)‖²`
//! as σ → 0, and the estimate's parameter gradient needs only two ordinary
//! backward passes.

use rand::Rng as _;

use super::config::{BodyOptimizers, DiscConfig};
use super::discriminator::{backward_all, Backward, DiscGrads, Discriminator, SplitPass};
use super::expert_data::ExpertData;
use super::losses::{rim_loss, GanLoss, RimWeights};
use super::record::DiscStats;
use crate::nn::loss::{
    bce_with_logits, l1, mse, softmax_cross_entropy, weighted_bce_with_logits, weighted_mse,
};
use crate::nn::{Adam, AdamConfig, Mlp};
use crate::rl::{LatentSpace, Rollout};
use crate::rng::{fill_normal, Rng};

/// The state of one discriminator update, and the terms a method can add.
pub struct DiscStep<'a> {
    /// The discriminator (stepped by the loop after the method's terms).
    pub disc: &'a Discriminator,
    /// Its settings.
    pub cfg: &'a DiscConfig,
    /// Outputs of the main pass on `x`.
    pub pass: &'a SplitPass,
    /// `[n, w]` the batch: `b` policy rows, `b` expert rows (`D`'s real
    /// side), then `b` labeled rows if the method draws them.
    pub x: &'a [f32],
    /// Rows per source.
    pub b: usize,
    /// Width of a discriminator input row.
    pub w: usize,
    /// Number of skills.
    pub k: usize,
    /// Rollout rows of the policy part.
    pub idx_pi: &'a [usize],
    /// Codes of the policy part, `[b]`.
    pub codes: &'a [usize],
    /// `[b]` weights of the policy rows in `D`'s loss (empty: all 1), when
    /// the rollout's codes came from another distribution than `p(c)`
    /// ([`crate::rl::LatentSpace::off_prior_weights`]).
    pub pi_weight: &'a [f32],
    /// Labeled-set rows of the labeled part (empty if not drawn).
    pub idx_l: &'a [usize],
    /// The iteration's rollout.
    pub ro: &'a Rollout,
    /// The latent space (with the current `p(c)`).
    pub latent: &'a LatentSpace,
    /// `log p(c)`, detached, `[K]`.
    pub log_prior: &'a [f32],
    /// `[b, K]` softmax of `Q^c` on the expert rows (empty without the head).
    pub expert_probs: &'a [f32],
    /// The expert rows.
    pub ex: &'a ExpertData,
    /// Iteration index.
    pub it: usize,
    /// Threads for extra passes.
    pub threads: usize,
    /// The run's random stream.
    pub rng: &'a mut Rng,
    /// The gradient penalty's noise drawn ahead ([`PenaltyNoise`]), or `None`.
    pub gp_noise: Option<PenaltyNoise>,
    /// `[n]` gradient w.r.t. `D`'s logits.
    pub dd: &'a mut [f32],
    /// `[n, K]` gradient w.r.t. `Q^c`'s logits (empty without the head).
    pub dqc: &'a mut [f32],
    /// `[n, eps_dim]` gradient w.r.t. `Q^ε` (empty without the head).
    pub dqe: &'a mut [f32],
    /// Parameter gradients of extra passes.
    pub grads: &'a mut DiscGrads,
    /// Diagnostics (sums over the updates).
    pub stats: &'a mut DiscStats,
    /// A pass for terms that run the discriminator on other inputs.
    pub aux: &'a mut SplitPass,
    /// Its input buffer.
    pub aux_x: &'a mut Vec<f32>,
    /// The gradient penalty's pass, whose backward the loop runs with the
    /// main batch's.
    pub gp: &'a mut PenaltyPass,
}

/// The gradient penalty's forward on the perturbed expert rows and the loss
/// gradient w.r.t. its `D` logits, kept for the loop's combined backward
/// ([`super::discriminator::backward_all`]).
#[derive(Default)]
pub struct PenaltyPass {
    /// The pass on the perturbed rows.
    pub pass: SplitPass,
    /// `[b]` gradient w.r.t. its `D` logits.
    pub dd: Vec<f32>,
    /// Set when this update's penalty is waiting for its backward.
    pub pending: bool,
    /// At bf16 products: the unperturbed rows' pass in f32 (see
    /// [`DiscStep::gradient_penalty`]).
    pub clean: SplitPass,
}

impl PenaltyPass {
    /// The pass's share of a combined backward.
    pub fn backward(&mut self) -> Backward<'_> {
        Backward {
            pass: &mut self.pass,
            dd: Some(&self.dd),
            dqc: None,
            dqe: None,
        }
    }
}

/// The gradient penalty's noise, drawn by a pool worker from a copy of the
/// run's stream while the loop's own thread works on the main pass (why: the
/// draws are a serial tenth of the penalty's cost). It is used only if the
/// stream is still where the copy was taken, i.e. no term drew before the
/// penalty: then these are exactly the numbers the penalty would draw.
pub struct PenaltyNoise {
    /// The stream when the copy was taken.
    pub rng_before: Rng,
    /// `[b, w]` `N(0, σ²)` draws.
    pub noise: Vec<f32>,
    /// The stream after drawing them.
    pub rng_after: Rng,
}

impl PenaltyNoise {
    /// The noise for `n` values at `sigma`, from a copy of `rng`.
    pub fn draw(rng: &Rng, sigma: f32, n: usize) -> PenaltyNoise {
        let mut rng_after = rng.clone();
        let mut noise = vec![0.0; n];
        fill_normal(&mut rng_after, sigma, &mut noise);
        PenaltyNoise {
            rng_before: rng.clone(),
            noise,
            rng_after,
        }
    }
}

impl DiscStep<'_> {
    /// Adds the parameter gradients of a term's own pass to `grads`, after a
    /// waiting gradient penalty's (in one section with it), so that the
    /// terms' gradients are summed in the order the method states them.
    pub fn add_pass_grads(
        disc: &Discriminator,
        gp: &mut PenaltyPass,
        grads: &mut DiscGrads,
        extra: Backward,
    ) {
        if std::mem::take(&mut gp.pending) {
            let penalty = gp.backward();
            backward_all(disc, &mut [penalty, extra], grads);
        } else {
            backward_all(disc, &mut [extra], grads);
        }
    }

    /// The GAN term: the loss of policy rows against the fake target
    /// (weighted by `policy_share`, Triple-GAIL's ω) and of expert rows
    /// against the real one; targets 0 / 1 of `σ(d)` for the cross-entropy,
    /// −1 / +1 of `d` for the squared error ([`GanLoss`]).
    pub fn gan(&mut self, policy_share: f32) {
        let (b, c) = (self.b, self.cfg);
        let d = &self.pass.d;
        let w = (!self.pi_weight.is_empty()).then_some(self.pi_weight);
        let (scale_pi, scale_ex) = (0.5 * c.gan_coef * policy_share, 0.5 * c.gan_coef);
        let (dd_pi, dd_ex) = self.dd[..2 * b].split_at_mut(b);
        let gl = match c.loss {
            GanLoss::Bce => {
                weighted_bce_with_logits(&d[..b], &vec![0.0; b], w, scale_pi, dd_pi)
                    + bce_with_logits(&d[b..2 * b], &vec![1.0; b], scale_ex, dd_ex)
            }
            GanLoss::LeastSquares => {
                weighted_mse(&d[..b], &vec![-1.0; b], w, scale_pi, dd_pi)
                    + mse(&d[b..2 * b], &vec![1.0; b], scale_ex, dd_ex)
            }
        };
        self.stats.gan_loss += 0.5 * gl;
        self.stats.acc_policy += d[..b].iter().filter(|&&v| v < 0.0).count() as f32 / b as f32;
        self.stats.acc_expert += d[b..2 * b].iter().filter(|&&v| v > 0.0).count() as f32 / b as f32;
    }

    /// `Q^ε`: L1 regression of the policy rows' shifting variable ε.
    pub fn eps_regression(&mut self, coef: f32) {
        let (b, k, ld) = (self.b, self.k, self.ro.latent_dim);
        let e = self.latent.eps_dim;
        let eps: Vec<f32> = self
            .idx_pi
            .iter()
            .flat_map(|&r| self.ro.latent[r * ld + k..r * ld + k + e].iter().cloned())
            .collect();
        self.stats.eps_l1 += l1(&self.pass.qe[..b * e], &eps, coef, &mut self.dqe[..b * e]);
    }

    /// `Q^c` as a posterior on policy rows: cross-entropy with their code (InfoGAIL).
    pub fn qc_posterior(&mut self, coef: f32) {
        let (b, k) = (self.b, self.k);
        softmax_cross_entropy(
            &self.pass.qc[..b * k],
            self.codes,
            k,
            coef,
            &mut self.dqc[..b * k],
        );
    }

    /// `Q^c` supervised on the labeled rows (L_IS¹; ACGAIL's auxiliary classifier).
    pub fn qc_supervised(&mut self, coef: f32) {
        let (b, k) = (self.b, self.k);
        let y: Vec<usize> = self.idx_l.iter().map(|&i| self.ex.lab_y[i]).collect();
        let z = &self.pass.qc[2 * b * k..3 * b * k];
        softmax_cross_entropy(z, &y, k, coef, &mut self.dqc[2 * b * k..3 * b * k]);
        let hits = z
            .chunks_exact(k)
            .zip(&y)
            .filter(|(z, &y)| crate::metrics::classifier::argmax(z) == y)
            .count();
        self.stats.qc_labeled_acc += hits as f32 / b as f32;
    }

    /// RIM with the label prior on the expert rows (eq. 8), weights `w`.
    pub fn rim(&mut self, w: RimWeights) {
        let (b, k) = (self.b, self.k);
        let t = rim_loss(
            &self.pass.qc[b * k..2 * b * k],
            self.expert_probs,
            k,
            self.log_prior,
            w,
            1.0,
            &mut self.dqc[b * k..2 * b * k],
        );
        self.stats.rim_cond_entropy += t.cond_entropy;
    }

    /// The gradient penalty on the expert rows, by finite differences along a
    /// random δ (see the module docs).
    pub fn gradient_penalty(&mut self) {
        let (b, w, c) = (self.b, self.w, self.cfg);
        if c.gp_coef <= 0.0 {
            return;
        }
        assert!(
            !self.gp.pending,
            "gradient_penalty: called twice in one update"
        );
        let src = &self.x[b * w..2 * b * w];
        match self.gp_noise.take() {
            Some(p) if p.rng_before == *self.rng && p.noise.len() == src.len() => {
                let PenaltyNoise {
                    noise, rng_after, ..
                } = p;
                *self.rng = rng_after;
                self.aux_x.clear();
                self.aux_x.extend(noise.iter().zip(src).map(|(n, v)| n + v));
            }
            _ => noisy_copy(src, c.gp_sigma, self.rng, self.aux_x),
        }
        if let Some(norm) = self.disc.body.input_norm() {
            // δ in standardised units: the penalty is on the gradient the
            // body sees, not on the raw one (inv_std up to 1e3 would make a
            // still column dominate it).
            let src = &self.x[b * w..2 * b * w];
            for (o, x) in self.aux_x.chunks_exact_mut(w).zip(src.chunks_exact(w)) {
                for ((o, x), &s) in o.iter_mut().zip(x).zip(&norm.inv_std) {
                    // An ignored column (inv_std 0) is not perturbed: D does not see it.
                    *o = if s > 0.0 { x + (*o - x) / s } else { *x };
                }
            }
        }
        let gp = &mut *self.gp;
        // Both sides of the difference in f32: at bf16 products the rounding
        // of the operands (a bf16 step is 0.008 at 1.0, σ is 0.01) would
        // drown `D(x+δ) - D(x)`.
        let bf16 = crate::nn::linalg::precision() != crate::nn::linalg::Precision::F32;
        let f32_products = crate::nn::linalg::scoped_precision(crate::nn::linalg::Precision::F32)
            .expect("f32 products run everywhere");
        gp.pass.forward(self.disc, self.aux_x, b, self.threads);
        let clean = if bf16 {
            gp.clean
                .forward(self.disc, &self.x[b * w..2 * b * w], b, self.threads);
            &gp.clean.d[..]
        } else {
            &self.pass.d[b..2 * b]
        };
        drop(f32_products);
        let s2 = c.gp_sigma * c.gp_sigma;
        gp.dd.clear();
        gp.dd.resize(b, 0.0);
        let mut pen = 0.0;
        for (i, g2) in gp.dd.iter_mut().enumerate() {
            let diff = gp.pass.d[i] - clean[i];
            pen += diff * diff / s2;
            *g2 = c.gp_coef * 2.0 * diff / (s2 * b as f32);
        }
        // The backward stays at the run's precision: the two sides' parameter
        // gradients share the same rounded weights (in f32 it cost a quarter
        // of the bf16 discriminator phase, with no change in what was learned).
        for (d, g) in self.dd[b..2 * b].iter_mut().zip(&gp.dd) {
            *d -= g;
        }
        self.stats.grad_penalty += pen / b as f32;
        gp.pending = true;
    }
}

/// Appends `b` rows drawn uniformly (with replacement) from `src: [n_src, w]`
/// to `out`; their indices go to `idx`.
pub fn sample_rows(
    src: &[f32],
    w: usize,
    n_src: usize,
    b: usize,
    rng: &mut Rng,
    out: &mut Vec<f32>,
    idx: &mut Vec<usize>,
) {
    draw_rows(n_src, b, rng, idx);
    let start = out.len();
    out.resize(start + b * w, 0.0);
    gather_rows(&[(src, idx)], w, 1, &mut out[start..]);
}

/// `b` row indices drawn uniformly (with replacement) from `0..n_src`.
pub fn draw_rows(n_src: usize, b: usize, rng: &mut Rng, idx: &mut Vec<usize>) {
    idx.clear();
    idx.extend((0..b).map(|_| rng.gen_range(0..n_src)));
}

/// `out: [Σ rows, w]` = the rows `idx` of each `(src: [_, w], idx)` in turn,
/// copied by up to `threads` threads. Why in parallel: the rows are scattered
/// over megabytes of demonstrations, so the copy waits on the cache misses of
/// thousands of rows per update, serial time the second core can halve.
pub fn gather_rows(parts: &[(&[f32], &[usize])], w: usize, threads: usize, out: &mut [f32]) {
    let rows: Vec<&[f32]> = parts
        .iter()
        .flat_map(|&(src, idx)| idx.iter().map(move |&i| &src[i * w..(i + 1) * w]))
        .collect();
    assert_eq!(out.len(), rows.len() * w, "gather_rows: output shape");
    let per = rows.len().div_ceil(threads.max(1)).max(1);
    crate::par::scope(threads, |sc| {
        for (o, r) in out.chunks_mut(per * w.max(1)).zip(rows.chunks(per)) {
            sc.spawn(move || {
                for (dst, src) in o.chunks_exact_mut(w.max(1)).zip(r) {
                    dst.copy_from_slice(src);
                }
            });
        }
    });
}

/// `out = src + N(0, sigma²)` element-wise.
pub fn noisy_copy(src: &[f32], sigma: f32, rng: &mut Rng, out: &mut Vec<f32>) {
    out.resize(src.len(), 0.0);
    fill_normal(rng, sigma, out);
    out.iter_mut().zip(src).for_each(|(o, v)| *o += v);
}

/// Optimisers of the discriminator parts: one Adam for the body, `D` and
/// `Q^ε`, and the `Q^c` head's own (the authors' learning rate 1e-2 and
/// weight decay 1e-3). The body takes the summed gradient of all heads' losses.
pub struct DiscOpt {
    body: Adam,
    /// The body's second Adam with [`BodyOptimizers::PerHead`].
    body_q: Option<Adam>,
    d: Adam,
    qc: Option<Adam>,
    qe: Option<Adam>,
}

impl DiscOpt {
    /// Fresh optimisers for `disc`.
    pub fn new(disc: &Discriminator, c: &DiscConfig) -> Self {
        let a = AdamConfig::lr(c.lr);
        let q = AdamConfig {
            lr: c.qc_lr,
            weight_decay: c.qc_weight_decay,
            ..Default::default()
        };
        DiscOpt {
            body: Adam::new(a, disc.body.num_params()),
            // Without a Q^c head there are no Q^c terms: one Adam.
            body_q: (c.body_optimizers == BodyOptimizers::PerHead && disc.qc.is_some())
                .then(|| Adam::new(q, disc.body.num_params())),
            d: Adam::new(a, disc.d.num_params()),
            qc: disc.qc.as_ref().map(|m| Adam::new(q, m.num_params())),
            qe: disc.qe.as_ref().map(|m| Adam::new(a, m.num_params())),
        }
    }

    /// Whether the body has a second Adam for `Q^c`'s terms
    /// ([`BodyOptimizers::PerHead`] on a discriminator with a `Q^c` head).
    pub fn per_head(&self) -> bool {
        self.body_q.is_some()
    }

    /// Adds every part's optimiser state under `opt.disc.*`.
    pub fn save_into(&self, store: &mut crate::nn::TensorStore) {
        self.body.save_into(store, "opt.disc.body");
        if let Some(o) = &self.body_q {
            o.save_into(store, "opt.disc.body_q");
        }
        self.d.save_into(store, "opt.disc.d");
        if let Some(o) = &self.qc {
            o.save_into(store, "opt.disc.qc");
        }
        if let Some(o) = &self.qe {
            o.save_into(store, "opt.disc.qe");
        }
    }

    /// Restores what [`DiscOpt::save_into`] wrote.
    pub fn load_from(&mut self, store: &crate::nn::TensorStore) -> crate::Result<()> {
        self.body.load_from(store, "opt.disc.body")?;
        if let Some(o) = &mut self.body_q {
            o.load_from(store, "opt.disc.body_q")?;
        }
        self.d.load_from(store, "opt.disc.d")?;
        if let Some(o) = &mut self.qc {
            o.load_from(store, "opt.disc.qc")?;
        }
        if let Some(o) = &mut self.qe {
            o.load_from(store, "opt.disc.qe")?;
        }
        Ok(())
    }

    /// The weight penalties of `c`, then one step of every part; `g_q`, the
    /// body's gradient from `Q^c`'s terms, for [`BodyOptimizers::PerHead`]
    /// (`g` then holds the body's gradient from every other term).
    pub fn step(
        &mut self,
        disc: &mut Discriminator,
        c: &DiscConfig,
        g: &mut DiscGrads,
        g_q: Option<&[f32]>,
    ) {
        l2_weights(&disc.body, c.weight_reg, &mut g.body);
        l2_weights(&disc.d, c.weight_reg + c.logit_reg, &mut g.d);
        if let Some(q) = &disc.qc {
            l2_weights(q, c.weight_reg, &mut g.qc);
        }
        if let Some(q) = &disc.qe {
            l2_weights(q, c.weight_reg, &mut g.qe);
        }
        self.body.step(&mut disc.body.params, &g.body);
        match (&mut self.body_q, g_q) {
            (Some(o), Some(gq)) => o.step(&mut disc.body.params, gq),
            (None, None) => {}
            _ => panic!("DiscOpt::step: a Q^c body gradient exactly with PerHead"),
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algos::discriminator::DiscShape;
    use crate::rng::seeded;

    /// The worker's copy draws what the stream would have drawn in turn, and
    /// leaves the stream's state the penalty continues from.
    #[test]
    fn noise_drawn_ahead_is_the_noise_drawn_in_turn() {
        let rng = seeded(5);
        let pre = PenaltyNoise::draw(&rng, 0.01, 37);
        let (mut in_turn, mut out) = (rng.clone(), Vec::new());
        noisy_copy(&[0.0; 37], 0.01, &mut in_turn, &mut out);
        assert_eq!(pre.noise, out);
        assert_eq!(pre.rng_after, in_turn);
        assert_eq!(pre.rng_before, rng);
    }

    /// The body moves by each Adam's first step (≈ its learning rate per
    /// parameter): `lr` for the gradient of D's terms; with `PerHead` also
    /// `qc_lr` for the gradient of Q^c's terms, in the second Adam.
    #[test]
    fn per_head_steps_the_body_in_a_second_adam() {
        let disc0 = Discriminator::new(3, 4, 1, &DiscShape::default(), &mut seeded(1)).unwrap();
        let moved = |opts: BodyOptimizers, g_d: f32, g_q: f32| -> f32 {
            let c = DiscConfig {
                body_optimizers: opts,
                weight_reg: 0.0,
                qc_weight_decay: 0.0,
                ..Default::default()
            };
            let mut disc = disc0.clone();
            let mut opt = DiscOpt::new(&disc, &c);
            let mut g = disc.zero_grads();
            g.body.fill(g_d);
            let gq = vec![g_q; g.body.len()];
            let per_head = opts == BodyOptimizers::PerHead;
            opt.step(&mut disc, &c, &mut g, per_head.then_some(&gq[..]));
            let n = disc.body.params.len() as f32;
            disc.body
                .params
                .iter()
                .zip(&disc0.body.params)
                .map(|(a, b)| (a - b).abs())
                .sum::<f32>()
                / n
        };
        let c = DiscConfig::default();
        let close = |a: f32, b: f32| (a - b).abs() < 1e-3 * b;
        assert!(close(moved(BodyOptimizers::Shared, 1.0, 0.0), c.lr));
        assert!(close(moved(BodyOptimizers::PerHead, 1.0, 0.0), c.lr));
        assert!(close(moved(BodyOptimizers::PerHead, 0.0, 1.0), c.qc_lr));
        assert!(close(
            moved(BodyOptimizers::PerHead, 1.0, 1.0),
            c.lr + c.qc_lr
        ));
        // Without a Q^c head (GAIL) there is one Adam, and a step needs no Q^c gradient.
        let c = DiscConfig {
            body_optimizers: BodyOptimizers::PerHead,
            ..Default::default()
        };
        let mut gail = Discriminator::new(3, 0, 0, &DiscShape::default(), &mut seeded(1)).unwrap();
        let mut opt = DiscOpt::new(&gail, &c);
        assert!(!opt.per_head());
        let mut g = gail.zero_grads();
        opt.step(&mut gail, &c, &mut g, None);
    }
}
