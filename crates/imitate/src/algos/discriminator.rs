//! The discriminator of Ess-InfoGAIL's Figure 2: a shared body `D_body(s, a)`
//! with up to three linear heads — the expert-vs-policy logit `D`, the skill
//! posterior `Q^c` (K logits) and the shifting-variable regressor `Q^ε`.
//! GAIL uses the `D` head only, InfoGAIL adds `Q^c`, Ess-InfoGAIL all three.

use serde::{Deserialize, Serialize};

use super::config::DiscConfig;
use crate::error::{Error, Result};
use crate::nn::linalg::{add_col_sums, matmul, matmul_start, matmul_tn, transpose, Start};
use crate::nn::{Activation, Init, InputNorm, Mlp, MlpCache, MlpConfig, TensorStore};
use crate::rng::Rng;

/// Shape of the discriminator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DiscShape {
    /// Hidden widths of the shared body.
    pub hidden: Vec<usize>,
    /// Body non-linearity.
    pub activation: Activation,
}

impl Default for DiscShape {
    fn default() -> Self {
        DiscShape {
            hidden: vec![100, 100],
            activation: Activation::Tanh,
        }
    }
}

/// Body plus heads.
#[derive(Clone, Debug)]
pub struct Discriminator {
    /// `[obs + act] -> [hidden]`, activated output.
    pub body: Mlp,
    /// `[hidden] -> [1]`: logit of "expert".
    pub d: Mlp,
    /// `[hidden] -> [K]`: skill logits.
    pub qc: Option<Mlp>,
    /// `[hidden] -> [eps_dim]`: shifting-variable estimate.
    pub qe: Option<Mlp>,
}

/// Caches of one forward pass (several passes can be alive at once).
///
/// The heads are linear maps of the same body output, so a pass runs them as
/// one product with their weights side by side, `[width, H]` with
/// `H = 1 + K + eps_dim`: one thin product instead of three, and the body's
/// output gradient comes out of one product straight into the body's cache.
#[derive(Clone, Debug, Default)]
pub struct DiscPass {
    body: MlpCache,
    /// `[width, H]` the heads' weights side by side, `[H]` their biases,
    /// `[H, width]` the weights transposed (for the backward).
    w: Vec<f32>,
    bias: Vec<f32>,
    wt: Vec<f32>,
    /// `[b, H]` the heads' outputs, then the loss gradient w.r.t. them.
    out: Vec<f32>,
    delta: Vec<f32>,
    /// `[H, width]` the heads' weight gradient, transposed.
    gwt: Vec<f32>,
    d: Vec<f32>,
    qc: Vec<f32>,
    qe: Vec<f32>,
}

impl DiscPass {
    /// `[b]` D logits of the last forward.
    pub fn d(&self) -> &[f32] {
        &self.d
    }
    /// `[b, K]` skill logits of the last forward (empty without the head).
    pub fn qc(&self) -> &[f32] {
        &self.qc
    }
    /// `[b, eps_dim]` ε estimates of the last forward (empty without the head).
    pub fn qe(&self) -> &[f32] {
        &self.qe
    }
}

/// Gradients for every part, laid out like the parameters.
#[derive(Clone, Debug)]
pub struct DiscGrads {
    /// Body.
    pub body: Vec<f32>,
    /// D head.
    pub d: Vec<f32>,
    /// Q^c head.
    pub qc: Vec<f32>,
    /// Q^ε head.
    pub qe: Vec<f32>,
}

impl DiscGrads {
    /// Adds `other` element-wise.
    pub fn add(&mut self, other: &DiscGrads) {
        for (a, b) in [
            (&mut self.body, &other.body),
            (&mut self.d, &other.d),
            (&mut self.qc, &other.qc),
            (&mut self.qe, &other.qe),
        ] {
            a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
        }
    }

    /// Sets everything to zero.
    pub fn zero(&mut self) {
        for g in [&mut self.body, &mut self.d, &mut self.qc, &mut self.qe] {
            g.fill(0.0);
        }
    }
}

/// `Some(g)` for a head that exists (its gradient buffer is not empty).
fn grads_if(g: &mut Vec<f32>) -> Option<&mut Vec<f32>> {
    (!g.is_empty()).then_some(g)
}

/// What the body sees of its `[obs_dim + act_dim (+ code)]` input under
/// `cfg.obs_columns` and `cfg.actions`: `norm` (the observations'
/// standardisation, if any) widened to the observation and action columns,
/// with `inv_std = 0` on every column the body must not see. `norm` itself
/// when the body sees everything (so a default run is unchanged).
pub fn input_view(
    norm: Option<InputNorm>,
    obs_dim: usize,
    act_dim: usize,
    cfg: &DiscConfig,
) -> Result<Option<InputNorm>> {
    if cfg.obs_columns > obs_dim {
        return Err(Error::config(
            "method.disc.obs_columns",
            format!(
                "{} is more than the env's {obs_dim} observation columns",
                cfg.obs_columns
            ),
        ));
    }
    if cfg.obs_columns == 0 && cfg.actions {
        return Ok(norm);
    }
    let seen_obs = if cfg.obs_columns == 0 {
        obs_dim
    } else {
        cfg.obs_columns
    };
    let (mut mean, mut inv_std) = match norm {
        Some(n) => (n.mean, n.inv_std),
        None => (vec![0.0; obs_dim], vec![1.0; obs_dim]),
    };
    // [obs_dim + act_dim]: observations as standardised, actions as they are.
    mean.resize(obs_dim + act_dim, 0.0);
    inv_std.resize(obs_dim, 1.0);
    inv_std.resize(obs_dim + act_dim, if cfg.actions { 1.0 } else { 0.0 });
    inv_std[seen_obs..obs_dim].iter_mut().for_each(|s| *s = 0.0);
    Ok(Some(InputNorm { mean, inv_std }))
}

fn head(input: usize, out: usize, rng: &mut Rng) -> Result<Mlp> {
    Mlp::new(
        MlpConfig::new(input, &[], out, Activation::Identity).with_init(Init::Uniform),
        rng,
    )
}

impl Discriminator {
    /// A discriminator on `in_dim = obs + act` inputs; `num_codes = 0` or
    /// `eps_dim = 0` leave the corresponding head out.
    pub fn new(
        in_dim: usize,
        num_codes: usize,
        eps_dim: usize,
        shape: &DiscShape,
        rng: &mut Rng,
    ) -> Result<Self> {
        let (width, hidden) = shape
            .hidden
            .split_last()
            .map(|(w, h)| (*w, h.to_vec()))
            .unwrap_or((in_dim, vec![]));
        let body = if shape.hidden.is_empty() {
            // No body: heads read the raw input through an identity "layer".
            Mlp::new(
                MlpConfig::new(in_dim, &[], in_dim, Activation::Identity).with_init(Init::Uniform),
                rng,
            )?
        } else {
            Mlp::new(
                MlpConfig::new(in_dim, &hidden, width, shape.activation)
                    .with_output(shape.activation)
                    .with_init(Init::Uniform),
                rng,
            )?
        };
        let width = body.output_dim();
        Ok(Discriminator {
            d: head(width, 1, rng)?,
            qc: if num_codes > 0 {
                Some(head(width, num_codes, rng)?)
            } else {
                None
            },
            qe: if eps_dim > 0 {
                Some(head(width, eps_dim, rng)?)
            } else {
                None
            },
            body,
        })
    }

    /// Zeroed gradient buffers.
    pub fn zero_grads(&self) -> DiscGrads {
        DiscGrads {
            body: self.body.zero_grads(),
            d: self.d.zero_grads(),
            qc: self.qc.as_ref().map_or(vec![], |m| m.zero_grads()),
            qe: self.qe.as_ref().map_or(vec![], |m| m.zero_grads()),
        }
    }

    /// The heads in column order of the fused product: `D`, `Q^c`, `Q^ε`.
    fn heads(&self) -> impl Iterator<Item = &Mlp> {
        [Some(&self.d), self.qc.as_ref(), self.qe.as_ref()]
            .into_iter()
            .flatten()
    }

    /// Forward on `x: [b, obs + act]`; outputs stay in `pass`.
    pub fn forward(&self, x: &[f32], b: usize, pass: &mut DiscPass) {
        let width = self.body.output_dim();
        let hn: usize = self.heads().map(|m| m.output_dim()).sum();
        let DiscPass {
            body,
            w,
            bias,
            wt,
            out,
            d,
            qc,
            qe,
            ..
        } = pass;
        w.resize(width * hn, 0.0);
        bias.resize(hn, 0.0);
        let mut c0 = 0;
        for m in self.heads() {
            // A head's params: weight [width, nh], then bias [nh].
            let nh = m.output_dim();
            let (hw, hb) = m.params.split_at(width * nh);
            for (p, row) in hw.chunks_exact(nh).enumerate() {
                w[p * hn + c0..p * hn + c0 + nh].copy_from_slice(row);
            }
            bias[c0..c0 + nh].copy_from_slice(hb);
            c0 += nh;
        }
        transpose(w, width, hn, wt);
        let h = self.body.forward(x, b, body);
        out.resize(b * hn, 0.0);
        // [b, H] = bias + h[b, width] · W[width, H]
        matmul_start(out, h, w, b, width, hn, Start::Bias(bias));
        let k = self.qc.as_ref().map_or(0, |m| m.output_dim());
        let e = self.qe.as_ref().map_or(0, |m| m.output_dim());
        d.clear();
        qc.clear();
        qe.clear();
        for row in out.chunks_exact(hn) {
            d.push(row[0]);
            qc.extend_from_slice(&row[1..1 + k]);
            qe.extend_from_slice(&row[1 + k..1 + k + e]);
        }
    }

    /// Backward of the last forward on `pass`, given loss gradients w.r.t. the
    /// head outputs (`None`: that head received no loss). Adds to `grads`.
    pub fn backward(
        &self,
        pass: &mut DiscPass,
        dd: Option<&[f32]>,
        dqc: Option<&[f32]>,
        dqe: Option<&[f32]>,
        grads: &mut DiscGrads,
    ) {
        let b = pass.body.batch();
        let width = self.body.output_dim();
        let hn: usize = self.heads().map(|m| m.output_dim()).sum();
        let k = self.qc.as_ref().map_or(0, |m| m.output_dim());
        let e = self.qe.as_ref().map_or(0, |m| m.output_dim());
        let dys = [(dd, 1, 0), (dqc, k, 1), (dqe, e, 1 + k)];
        if dys.iter().all(|(dy, ..)| dy.is_none()) {
            return;
        }
        let DiscPass {
            body,
            wt,
            delta,
            gwt,
            ..
        } = pass;
        // delta: [b, H], zero where a head received no loss.
        delta.clear();
        delta.resize(b * hn, 0.0);
        for &(dy, nh, c0) in &dys {
            if let Some(dy) = dy {
                assert_eq!(dy.len(), b * nh, "disc backward: head gradient shape");
                for (row, g) in delta.chunks_exact_mut(hn).zip(dy.chunks_exact(nh.max(1))) {
                    row[c0..c0 + nh].copy_from_slice(g);
                }
            }
        }
        // dWᵀ[H, width] = deltaᵀ · h
        gwt.resize(hn * width, 0.0);
        matmul_tn(gwt, delta, body.output(), b, hn, width, false);
        let parts = [
            Some(&mut grads.d),
            grads_if(&mut grads.qc),
            grads_if(&mut grads.qe),
        ];
        for (&(dy, nh, c0), g) in dys.iter().zip(parts) {
            let (Some(_), Some(g)) = (dy, g) else {
                continue;
            };
            let (gw, gb) = g.split_at_mut(width * nh);
            for (p, row) in gw.chunks_exact_mut(nh).enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v += gwt[(c0 + j) * width + p];
                }
            }
            add_col_sums(gb, &delta[c0..], b, hn);
        }
        // dh[b, width] = delta · Wᵀ, straight into the body's output gradient.
        matmul(body.output_grad_mut(width), delta, wt, b, hn, width, false);
        self.body.backward_cached(body, &mut grads.body, None);
    }

    /// Adds the tensors (`disc.body.*`, `disc.d.*`, `disc.qc.*`, `disc.qe.*`).
    pub fn save_into(&self, store: &mut TensorStore) {
        let mut put = |m: &Mlp, p: &str| {
            for (n, s, v) in m.tensors(p) {
                store.insert(n, s, v);
            }
        };
        put(&self.body, "disc.body");
        put(&self.d, "disc.d");
        if let Some(m) = &self.qc {
            put(m, "disc.qc");
        }
        if let Some(m) = &self.qe {
            put(m, "disc.qe");
        }
    }

    /// Loads what [`Discriminator::save_into`] wrote.
    pub fn load_from(&mut self, store: &TensorStore) -> Result<()> {
        self.body.load("disc.body", store)?;
        self.d.load("disc.d", store)?;
        if let Some(m) = &mut self.qc {
            m.load("disc.qc", store)?;
        }
        if let Some(m) = &mut self.qe {
            m.load("disc.qe", store)?;
        }
        Ok(())
    }
}

/// A forward pass split by rows over up to `threads` pool workers, with
/// the heads' outputs gathered in row order. The split is fixed by the row
/// count, so results do not depend on scheduling.
#[derive(Clone, Debug, Default)]
pub struct SplitPass {
    parts: Vec<DiscPass>,
    /// Row ranges of the parts.
    ranges: Vec<std::ops::Range<usize>>,
    grads: Vec<DiscGrads>,
    /// `[n]` D logits.
    pub d: Vec<f32>,
    /// `[n, K]` skill logits (empty without the head).
    pub qc: Vec<f32>,
    /// `[n, eps_dim]` ε estimates (empty without the head).
    pub qe: Vec<f32>,
}

impl SplitPass {
    /// Forward on `x: [n, in]`.
    pub fn forward(&mut self, disc: &Discriminator, x: &[f32], n: usize, threads: usize) {
        let w = disc.body.input_dim();
        let parts = threads.clamp(1, n.max(1));
        let chunk = n.div_ceil(parts);
        self.ranges = (0..n)
            .step_by(chunk.max(1))
            .map(|s| s..(s + chunk).min(n))
            .collect();
        self.parts.resize_with(self.ranges.len(), DiscPass::default);
        if self.ranges.len() <= 1 {
            disc.forward(x, n, &mut self.parts[0]);
        } else {
            crate::par::scope(self.ranges.len(), |sc| {
                for (p, r) in self.parts.iter_mut().zip(&self.ranges) {
                    let xs = &x[r.start * w..r.end * w];
                    let len = r.len();
                    sc.spawn(move || disc.forward(xs, len, p));
                }
            });
        }
        self.d.clear();
        self.qc.clear();
        self.qe.clear();
        for p in &self.parts {
            self.d.extend_from_slice(p.d());
            self.qc.extend_from_slice(p.qc());
            self.qe.extend_from_slice(p.qe());
        }
    }

    /// Backward of the last forward; gradients w.r.t. the gathered outputs, added to `grads`.
    pub fn backward(
        &mut self,
        disc: &Discriminator,
        dd: Option<&[f32]>,
        dqc: Option<&[f32]>,
        dqe: Option<&[f32]>,
        grads: &mut DiscGrads,
    ) {
        backward_all(
            disc,
            &mut [Backward {
                pass: self,
                dd,
                dqc,
                dqe,
            }],
            grads,
        );
    }
}

/// One pass's share of [`backward_all`]: the pass and the loss gradients
/// w.r.t. its gathered outputs (`None`: that head received no loss).
pub struct Backward<'a> {
    /// The pass, after its forward.
    pub pass: &'a mut SplitPass,
    /// `[n]` w.r.t. the `D` logits.
    pub dd: Option<&'a [f32]>,
    /// `[n, K]` w.r.t. the `Q^c` logits.
    pub dqc: Option<&'a [f32]>,
    /// `[n, eps_dim]` w.r.t. `Q^ε`.
    pub dqe: Option<&'a [f32]>,
}

/// The backward of several passes (an update's main batch and the gradient
/// penalty's perturbed rows) in one parallel section, their gradients added
/// to `grads` pass by pass in the order given, each pass's parts in row
/// order: the same sums, in the same order, as one [`SplitPass::backward`]
/// after the other. Why one section: each section costs a hand-over and a
/// wait for its slowest part; with the small pass's parts queued behind the
/// large ones, the thread that finishes first takes them.
pub fn backward_all(disc: &Discriminator, passes: &mut [Backward], grads: &mut DiscGrads) {
    // A one-part pass adds straight into `grads`, which orders it after
    // everything before it: those run one after the other.
    if passes.iter().any(|b| b.pass.parts.len() <= 1) {
        for b in passes.iter_mut() {
            let p = &mut b.pass;
            if p.parts.len() == 1 {
                disc.backward(&mut p.parts[0], b.dd, b.dqc, b.dqe, grads);
            } else if p.parts.len() > 1 {
                backward_all(disc, std::slice::from_mut(b), grads);
            }
        }
        return;
    }
    let k = disc.qc.as_ref().map_or(0, |m| m.output_dim());
    let e = disc.qe.as_ref().map_or(0, |m| m.output_dim());
    let threads = passes.iter().map(|b| b.pass.parts.len()).max().unwrap_or(1);
    for b in passes.iter_mut() {
        if b.pass.grads.len() != b.pass.parts.len() {
            b.pass.grads = vec![disc.zero_grads(); b.pass.parts.len()];
        }
    }
    // Largest parts first: whichever thread is free takes the small ones.
    let mut ordered: Vec<&mut Backward> = passes.iter_mut().collect();
    ordered.sort_by_key(|b| std::cmp::Reverse(b.pass.ranges.first().map_or(0, |r| r.len())));
    crate::par::scope(threads, |sc| {
        for b in ordered.iter_mut() {
            let (dd, dqc, dqe) = (b.dd, b.dqc, b.dqe);
            let p = &mut *b.pass;
            for ((part, r), g) in p.parts.iter_mut().zip(&p.ranges).zip(p.grads.iter_mut()) {
                let dd = dd.map(|v| &v[r.clone()]);
                let dqc = dqc.map(|v| &v[r.start * k..r.end * k]);
                let dqe = dqe.map(|v| &v[r.start * e..r.end * e]);
                sc.spawn(move || {
                    g.zero();
                    disc.backward(part, dd, dqc, dqe, g);
                });
            }
        }
    });
    for b in passes.iter() {
        for g in &b.pass.grads {
            grads.add(g);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{normal, seeded};

    /// The body's view: unchanged by default; with `obs_columns` and
    /// `actions = false` the hidden columns get `inv_std = 0`, so D's output
    /// does not move with them and no gradient reaches them; too many
    /// columns is an error naming the key.
    #[test]
    fn the_body_sees_only_the_columns_it_is_given() {
        let norm = InputNorm {
            mean: vec![1.0, 2.0, 3.0],
            inv_std: vec![0.5, 2.0, 4.0],
        };
        let all = DiscConfig::default();
        assert_eq!(
            input_view(Some(norm.clone()), 3, 2, &all).unwrap(),
            Some(norm.clone())
        );
        assert_eq!(input_view(None, 3, 2, &all).unwrap(), None);
        let two_obs = DiscConfig {
            obs_columns: 2,
            actions: false,
            ..Default::default()
        };
        let v = input_view(Some(norm), 3, 2, &two_obs).unwrap().unwrap();
        assert_eq!(v.mean, vec![1.0, 2.0, 3.0, 0.0, 0.0]);
        assert_eq!(v.inv_std, vec![0.5, 2.0, 0.0, 0.0, 0.0]);
        let obs_only = DiscConfig {
            obs_columns: 1,
            ..Default::default()
        };
        let v = input_view(None, 3, 2, &obs_only).unwrap().unwrap();
        assert_eq!(v.inv_std, vec![1.0, 0.0, 0.0, 1.0, 1.0]);
        let too_many = DiscConfig {
            obs_columns: 4,
            ..Default::default()
        };
        let e = input_view(None, 3, 2, &too_many).unwrap_err().to_string();
        assert!(e.contains("method.disc.obs_columns"), "{e}");

        // A discriminator on [3 obs + 2 act] that sees obs 0-1 only.
        let mut rng = seeded(4);
        let shape = DiscShape {
            hidden: vec![6],
            ..Default::default()
        };
        let mut disc = Discriminator::new(5, 2, 1, &shape, &mut rng).unwrap();
        disc.body
            .set_input_norm(input_view(None, 3, 2, &two_obs).unwrap())
            .unwrap();
        let x: Vec<f32> = (0..10).map(|_| normal(&mut rng)).collect();
        let mut y = x.clone();
        for row in y.chunks_exact_mut(5) {
            row[2..].iter_mut().for_each(|v| *v += 3.0);
        }
        let (mut p, mut q) = (DiscPass::default(), DiscPass::default());
        disc.forward(&x, 2, &mut p);
        disc.forward(&y, 2, &mut q);
        assert_eq!(p.d(), q.d());
        assert_eq!(p.qc(), q.qc());
        let mut dx = vec![0.0; 10];
        disc.body
            .backward_input(&mut p.body, &[1.0; 2 * 6], &mut dx);
        for row in dx.chunks_exact(5) {
            assert!(row[..2].iter().all(|g| *g != 0.0), "{row:?}");
            assert!(row[2..].iter().all(|g| *g == 0.0), "{row:?}");
        }
    }

    #[test]
    fn head_gradients_reach_the_body() {
        // loss = sum(w_d·D) + sum(w_q·Q^c) + sum(w_e·Q^ε); finite differences on body params.
        let mut rng = seeded(2);
        let mut disc = Discriminator::new(
            3,
            4,
            1,
            &DiscShape {
                hidden: vec![5, 6],
                ..Default::default()
            },
            &mut rng,
        )
        .unwrap();
        let b = 3;
        let x: Vec<f32> = (0..b * 3).map(|_| normal(&mut rng)).collect();
        let wd: Vec<f32> = (0..b).map(|_| normal(&mut rng)).collect();
        let wq: Vec<f32> = (0..b * 4).map(|_| normal(&mut rng)).collect();
        let we: Vec<f32> = (0..b).map(|_| normal(&mut rng)).collect();
        let loss = |d: &Discriminator| -> f64 {
            let mut p = DiscPass::default();
            d.forward(&x, b, &mut p);
            let dot =
                |a: &[f32], w: &[f32]| a.iter().zip(w).map(|(x, y)| (*x * *y) as f64).sum::<f64>();
            dot(p.d(), &wd) + dot(p.qc(), &wq) + dot(p.qe(), &we)
        };
        let mut pass = DiscPass::default();
        disc.forward(&x, b, &mut pass);
        let mut g = disc.zero_grads();
        disc.backward(&mut pass, Some(&wd), Some(&wq), Some(&we), &mut g);
        let h = 1e-2;
        for i in 0..disc.body.num_params() {
            let o = disc.body.params[i];
            disc.body.params[i] = o + h;
            let up = loss(&disc);
            disc.body.params[i] = o - h;
            let down = loss(&disc);
            disc.body.params[i] = o;
            let fd = (up - down) / (2.0 * h as f64);
            assert!(
                (fd - g.body[i] as f64).abs() < 5e-3 * (1.0 + fd.abs()),
                "param {i}: fd {fd} vs {}",
                g.body[i]
            );
        }
    }

    #[test]
    fn split_pass_matches_one_pass() {
        let mut rng = seeded(5);
        let shape = DiscShape {
            hidden: vec![8, 8],
            ..Default::default()
        };
        let disc = Discriminator::new(3, 4, 1, &shape, &mut rng).unwrap();
        let n = 7;
        let x: Vec<f32> = (0..n * 3).map(|_| normal(&mut rng)).collect();
        let dd: Vec<f32> = (0..n).map(|_| normal(&mut rng)).collect();
        let dq: Vec<f32> = (0..n * 4).map(|_| normal(&mut rng)).collect();
        let de: Vec<f32> = (0..n).map(|_| normal(&mut rng)).collect();
        let mut one = DiscPass::default();
        disc.forward(&x, n, &mut one);
        let mut g1 = disc.zero_grads();
        disc.backward(&mut one, Some(&dd), Some(&dq), Some(&de), &mut g1);
        let mut sp = SplitPass::default();
        sp.forward(&disc, &x, n, 2);
        assert_eq!(sp.d, one.d());
        assert_eq!(sp.qc, one.qc());
        let mut g2 = disc.zero_grads();
        sp.backward(&disc, Some(&dd), Some(&dq), Some(&de), &mut g2);
        for (a, b) in g1.body.iter().zip(&g2.body).chain(g1.qc.iter().zip(&g2.qc)) {
            assert!((a - b).abs() < 1e-5 * (1.0 + a.abs()), "{a} vs {b}");
        }
    }

    #[test]
    fn combined_backward_equals_one_pass_after_the_other() {
        let mut rng = seeded(9);
        let disc = Discriminator::new(3, 4, 1, &DiscShape::default(), &mut rng).unwrap();
        let data = |n: usize, rng: &mut Rng| -> Vec<f32> { (0..n).map(|_| normal(rng)).collect() };
        // A large pass with every head's gradient and a small one with D's only.
        let (n1, n2) = (40, 9);
        let (x1, x2) = (data(n1 * 3, &mut rng), data(n2 * 3, &mut rng));
        let (dd1, dq1, de1) = (
            data(n1, &mut rng),
            data(n1 * 4, &mut rng),
            data(n1, &mut rng),
        );
        let dd2 = data(n2, &mut rng);
        for threads in [1, 2, 3] {
            let (mut a1, mut a2) = (SplitPass::default(), SplitPass::default());
            a1.forward(&disc, &x1, n1, threads);
            a2.forward(&disc, &x2, n2, threads);
            let (mut b1, mut b2) = (a1.clone(), a2.clone());
            let mut want = disc.zero_grads();
            a2.backward(&disc, Some(&dd2), None, None, &mut want);
            a1.backward(&disc, Some(&dd1), Some(&dq1), Some(&de1), &mut want);
            let mut got = disc.zero_grads();
            let small = Backward {
                pass: &mut b2,
                dd: Some(&dd2),
                dqc: None,
                dqe: None,
            };
            let large = Backward {
                pass: &mut b1,
                dd: Some(&dd1),
                dqc: Some(&dq1),
                dqe: Some(&de1),
            };
            backward_all(&disc, &mut [small, large], &mut got);
            for (w, g) in [
                (&want.body, &got.body),
                (&want.d, &got.d),
                (&want.qc, &got.qc),
                (&want.qe, &got.qe),
            ] {
                assert_eq!(w, g, "threads = {threads}: not bit-identical");
            }
        }
    }
}
