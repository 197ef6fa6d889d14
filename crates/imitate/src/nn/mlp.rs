//! A dense, batched multi-layer perceptron with hand-written backward pass.
//!
//! Parameters live in one flat `Vec<f32>` so that an optimiser, gradient
//! clipping and serialisation see a single slice. Layer `l` stores its weight
//! as `[fan_in, fan_out]` row-major followed by its bias `[fan_out]`, so that
//! `y = x · W + b` for a row-major batch `x: [batch, fan_in]`.
//!
//! The forward pass records each layer's output in an [`MlpCache`]; buffers only
//! grow, so after the first call at a given batch size no allocation happens.

use std::ops::Range;

use serde::{Deserialize, Serialize};

use super::activation::Activation;
use super::linalg::{add_col_sums, matmul_then, matmul_tn, transpose, Start, Then};
use crate::error::{check_len, Error, Result};
use crate::rng::{normal, uniform, Rng};

/// How the weights are initialised (biases start at zero).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Init {
    /// Orthogonal matrices scaled by a gain (the usual choice for PPO nets).
    Orthogonal {
        /// Gain of the hidden layers (sqrt(2) is standard for tanh/relu PPO nets).
        hidden_gain: f32,
        /// Gain of the last layer (0.01 for a policy mean, 1.0 for a value).
        output_gain: f32,
    },
    /// U(-1/sqrt(fan_in), 1/sqrt(fan_in)), PyTorch's `nn.Linear` default.
    Uniform,
}

impl Default for Init {
    fn default() -> Self {
        Init::Orthogonal {
            hidden_gain: std::f32::consts::SQRT_2,
            output_gain: 1.0,
        }
    }
}

/// Describes an MLP; building it with [`Mlp::new`] draws the weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MlpConfig {
    /// Widths from input to output, e.g. `[obs_dim, 64, 64, act_dim]`.
    pub sizes: Vec<usize>,
    /// Non-linearity after every hidden layer.
    pub hidden: Activation,
    /// Non-linearity after the last layer (usually identity).
    pub output: Activation,
    /// Weight initialisation.
    pub init: Init,
}

impl MlpConfig {
    /// Input -> hidden... -> output with identity output and default init.
    pub fn new(input: usize, hidden: &[usize], output: usize, act: Activation) -> Self {
        let mut sizes = vec![input];
        sizes.extend_from_slice(hidden);
        sizes.push(output);
        MlpConfig {
            sizes,
            hidden: act,
            output: Activation::Identity,
            init: Init::default(),
        }
    }
    /// The same config with another init.
    pub fn with_init(mut self, init: Init) -> Self {
        self.init = init;
        self
    }
    /// The same config with another output activation.
    pub fn with_output(mut self, act: Activation) -> Self {
        self.output = act;
        self
    }
}

#[derive(Clone, Copy, Debug)]
struct Layer {
    fan_in: usize,
    fan_out: usize,
    /// Offset of the weight `[fan_in, fan_out]` in `params`.
    w: usize,
    /// Offset of the bias `[fan_out]` in `params`.
    b: usize,
}

/// A multi-layer perceptron.
#[derive(Clone, Debug)]
pub struct Mlp {
    config: MlpConfig,
    layers: Vec<Layer>,
    /// All weights and biases, layer after layer.
    pub params: Vec<f32>,
    /// A fixed standardisation of the first input columns (not trained).
    input_norm: Option<InputNorm>,
}

/// A fixed standardisation `clamp((x − mean) · inv_std, ±CLIP)` of an MLP's
/// first `mean.len()` input columns, applied inside [`Mlp::forward`] and
/// saved with its weights. Why inside the network: every caller (rollouts,
/// evaluation, a Python user's inference) then feeds raw observations, and a
/// checkpoint cannot be used with the wrong statistics.
#[derive(Clone, Debug, PartialEq)]
pub struct InputNorm {
    /// `[m]` column means.
    pub mean: Vec<f32>,
    /// `[m]` reciprocal column standard deviations (≥ 0; 0: the column is
    /// ignored, the network sees a zero there and no gradient flows back).
    pub inv_std: Vec<f32>,
}

impl InputNorm {
    /// Standardised values are clipped to `±CLIP`, as running normalisers do:
    /// a state far outside the data cannot saturate the first layer.
    pub const CLIP: f32 = 10.0;

    /// The standardisation of `rows: [n, w]`'s first `m` columns: their mean
    /// and `1 / max(std, min_std)` (a constant column is centred, not blown up).
    pub fn fit(rows: &[f32], w: usize, m: usize, min_std: f32) -> Result<InputNorm> {
        assert!(m <= w && w > 0, "InputNorm::fit: {m} columns of {w}");
        let n = rows.len() / w;
        if n == 0 {
            return Err(Error::config("obs_norm", "no rows to take statistics from"));
        }
        let mut mean = vec![0.0f64; m];
        let mut sq = vec![0.0f64; m];
        for row in rows.chunks_exact(w) {
            for j in 0..m {
                let v = f64::from(row[j]);
                mean[j] += v;
                sq[j] += v * v;
            }
        }
        let nf = n as f64;
        let norm = InputNorm {
            mean: mean.iter().map(|s| (s / nf) as f32).collect(),
            inv_std: (mean.iter().zip(&sq))
                .map(|(s, q)| {
                    let var = (q / nf - (s / nf).powi(2)).max(0.0);
                    (1.0 / var.sqrt().max(f64::from(min_std))) as f32
                })
                .collect(),
        };
        norm.check()?;
        Ok(norm)
    }

    fn check(&self) -> Result<()> {
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        if self.mean.len() != self.inv_std.len()
            || !finite(&self.mean)
            || !finite(&self.inv_std)
            || self.inv_std.iter().any(|&s| s < 0.0)
        {
            return Err(Error::config(
                "obs_norm",
                "input statistics must be finite, of equal length, with inv_std ≥ 0 (NaN in the data?)",
            ));
        }
        Ok(())
    }

    /// Standardises the first columns of every row of `x: [n, w]` in place.
    fn apply(&self, x: &mut [f32], w: usize) {
        for row in x.chunks_exact_mut(w) {
            for ((v, m), s) in row.iter_mut().zip(&self.mean).zip(&self.inv_std) {
                *v = ((*v - m) * s).clamp(-Self::CLIP, Self::CLIP);
            }
        }
    }

    /// Chain rule through [`InputNorm::apply`]: `dx: [n, w]` w.r.t. the
    /// standardised input `z` becomes the gradient w.r.t. the raw input
    /// (`inv_std`, or 0 where `z` was clipped).
    /// `dx: [rows, cols.len()]`, the gradient w.r.t. the standardised inputs
    /// `cols` of `z: [rows, w]`, taken back to the raw ones.
    /// The standardisation covers the first `inv_std.len()` columns.
    fn backward(&self, z: &[f32], dx: &mut [f32], w: usize, cols: &Range<usize>) {
        let normed = cols.start..cols.end.min(self.inv_std.len());
        if normed.is_empty() {
            return;
        }
        let inv_std = &self.inv_std[normed.clone()];
        for (row, zr) in dx.chunks_exact_mut(cols.len()).zip(z.chunks_exact(w)) {
            for ((d, z), s) in row.iter_mut().zip(&zr[normed.clone()]).zip(inv_std) {
                *d = if z.abs() >= Self::CLIP { 0.0 } else { *d * s };
            }
        }
    }
}

/// Rows that go through all layers together. Why: a layer-by-layer pass over
/// a whole batch of thousands of rows writes each `[batch, width]`
/// intermediate out to L3 and reads it back for the next layer; a chunk's
/// intermediates for every layer stay in L2. 256 is also the linalg
/// kernels' reduction block, so a weight gradient summed chunk by chunk is
/// bit-identical to one summed over the whole batch at once.
const CHUNK: usize = 256;

/// Buffers a forward pass fills and its backward pass reads.
#[derive(Clone, Debug, Default)]
pub struct MlpCache {
    batch: usize,
    /// `acts[0]` = input `[batch, sizes[0]]`, `acts[l+1]` = output of layer `l`.
    acts: Vec<Vec<f32>>,
    /// `[batch, out]` an output gradient written in place ([`MlpCache::output_grad_mut`]).
    dy: Vec<f32>,
    /// `[CHUNK, width]` a chunk's gradient w.r.t. a layer's output, and the next one.
    delta: Vec<f32>,
    delta_next: Vec<f32>,
    /// `wt[l]: [fan_out, fan_in]` layer `l`'s weight transposed, for the input gradients.
    wt: Vec<Vec<f32>>,
    /// `[fan_out, fan_in]` a thin layer's weight gradient, transposed while
    /// the chunks add to it (see [`thin`]).
    gwt: Vec<f32>,
}

/// Whether layer `fan_in → fan_out` sums its weight gradient transposed.
/// Why: `dW = xᵀ·δ` with 1-2 output columns fills one or two lanes of each
/// register (a 64→2 policy head: 11 row tiles, 6 broadcasts and 6 FMAs per
/// row of the batch); `dWᵀ = δᵀ·x` puts the 64 inputs across the lanes
/// instead. Every element is still summed from its old value over the rows
/// in order, so the bits do not change.
fn thin(fan_in: usize, fan_out: usize) -> bool {
    fan_out <= 4 && fan_in >= 16
}

impl MlpCache {
    /// The batch size of the last forward pass.
    pub fn batch(&self) -> usize {
        self.batch
    }
    /// The output of the last forward pass, `[batch, out]`.
    pub fn output(&self) -> &[f32] {
        self.acts.last().map(|v| v.as_slice()).unwrap_or(&[])
    }
    /// `[batch, out]` room for the loss gradient w.r.t. the output of the
    /// last forward, for a caller that computes it in place (no copy of a
    /// `dy` buffer); then [`Mlp::backward_cached`].
    pub fn output_grad_mut(&mut self, out: usize) -> &mut [f32] {
        resize(&mut self.dy, self.batch * out);
        &mut self.dy
    }
}

fn resize(v: &mut Vec<f32>, n: usize) {
    if v.len() != n {
        v.resize(n, 0.0);
    }
}

/// Fills `w: [rows, cols]` with a scaled orthogonal matrix (Gram-Schmidt in f64
/// on the smaller side of a Gaussian matrix).
fn orthogonal(w: &mut [f32], rows: usize, cols: usize, gain: f32, rng: &mut Rng) {
    let (n, m) = (rows.min(cols), rows.max(cols));
    // n orthonormal vectors of length m.
    let mut q: Vec<Vec<f64>> = Vec::with_capacity(n);
    while q.len() < n {
        let mut v: Vec<f64> = (0..m).map(|_| normal(rng) as f64).collect();
        for u in &q {
            let d: f64 = v.iter().zip(u).map(|(a, b)| a * b).sum();
            v.iter_mut().zip(u).for_each(|(a, b)| *a -= d * b);
        }
        let norm = v.iter().map(|a| a * a).sum::<f64>().sqrt();
        if norm > 1e-6 {
            v.iter_mut().for_each(|a| *a /= norm);
            q.push(v);
        }
    }
    for r in 0..rows {
        for c in 0..cols {
            let x = if rows <= cols { q[r][c] } else { q[c][r] };
            w[r * cols + c] = gain * x as f32;
        }
    }
}

impl Mlp {
    /// Builds the network and initialises it from `rng`.
    pub fn new(config: MlpConfig, rng: &mut Rng) -> Result<Self> {
        if config.sizes.len() < 2 || config.sizes.contains(&0) {
            return Err(Error::config(
                "mlp.sizes",
                format!(
                    "need at least input and output widths, all > 0, got {:?}",
                    config.sizes
                ),
            ));
        }
        let mut layers = Vec::new();
        let mut off = 0;
        for win in config.sizes.windows(2) {
            let (fan_in, fan_out) = (win[0], win[1]);
            layers.push(Layer {
                fan_in,
                fan_out,
                w: off,
                b: off + fan_in * fan_out,
            });
            off += fan_in * fan_out + fan_out;
        }
        let mut params = vec![0.0; off];
        let last = layers.len() - 1;
        for (i, l) in layers.iter().enumerate() {
            let w = &mut params[l.w..l.w + l.fan_in * l.fan_out];
            match config.init {
                Init::Orthogonal {
                    hidden_gain,
                    output_gain,
                } => {
                    let gain = if i == last { output_gain } else { hidden_gain };
                    orthogonal(w, l.fan_in, l.fan_out, gain, rng);
                }
                Init::Uniform => {
                    let bound = 1.0 / (l.fan_in as f32).sqrt();
                    w.iter_mut().for_each(|x| *x = uniform(rng, -bound, bound));
                }
            }
        }
        Ok(Mlp {
            config,
            layers,
            params,
            input_norm: None,
        })
    }

    /// Sets (or with `None` removes) the fixed standardisation of the first
    /// input columns; refuses more columns than the input has.
    pub fn set_input_norm(&mut self, norm: Option<InputNorm>) -> Result<()> {
        if let Some(n) = &norm {
            n.check()?;
            if n.mean.len() > self.input_dim() {
                return Err(Error::Shape {
                    what: "input standardisation".into(),
                    expected: format!("at most {} columns", self.input_dim()),
                    got: format!("{}", n.mean.len()),
                });
            }
        }
        self.input_norm = norm;
        Ok(())
    }

    /// The fixed standardisation of the first input columns, if any.
    pub fn input_norm(&self) -> Option<&InputNorm> {
        self.input_norm.as_ref()
    }

    /// The config the network was built from.
    pub fn config(&self) -> &MlpConfig {
        &self.config
    }
    /// Width of the input.
    pub fn input_dim(&self) -> usize {
        self.config.sizes[0]
    }
    /// Width of the output.
    pub fn output_dim(&self) -> usize {
        *self.config.sizes.last().unwrap()
    }
    /// Number of scalar parameters.
    pub fn num_params(&self) -> usize {
        self.params.len()
    }
    /// A zeroed gradient buffer of the right size.
    pub fn zero_grads(&self) -> Vec<f32> {
        vec![0.0; self.params.len()]
    }
    /// Weight `[fan_in, fan_out]` of layer `l`.
    pub fn weight(&self, l: usize) -> &[f32] {
        let ly = self.layers[l];
        &self.params[ly.w..ly.w + ly.fan_in * ly.fan_out]
    }
    /// Range of layer `l`'s weight inside `params` (and inside a gradient buffer).
    pub fn weight_range(&self, l: usize) -> std::ops::Range<usize> {
        let ly = self.layers[l];
        ly.w..ly.w + ly.fan_in * ly.fan_out
    }
    /// Number of layers.
    pub fn num_layers(&self) -> usize {
        self.layers.len()
    }

    /// Forward pass on `x: [batch, in]`; returns `[batch, out]` (kept in `cache`).
    pub fn forward<'c>(&self, x: &[f32], batch: usize, cache: &'c mut MlpCache) -> &'c [f32] {
        assert_eq!(
            x.len(),
            batch * self.input_dim(),
            "mlp input: expected [batch={batch}, {}]",
            self.input_dim()
        );
        let n = self.layers.len();
        cache.batch = batch;
        if cache.acts.len() != n + 1 {
            cache.acts.resize_with(n + 1, Vec::new);
        }
        resize(&mut cache.acts[0], x.len());
        cache.acts[0].copy_from_slice(x);
        if let Some(norm) = &self.input_norm {
            norm.apply(&mut cache.acts[0], self.input_dim());
        }
        for (i, l) in self.layers.iter().enumerate() {
            resize(&mut cache.acts[i + 1], batch * l.fan_out);
        }
        for r0 in (0..batch).step_by(CHUNK) {
            let rows = CHUNK.min(batch - r0);
            for (i, l) in self.layers.iter().enumerate() {
                let (prev, rest) = cache.acts.split_at_mut(i + 1);
                let input = &prev[i][r0 * l.fan_in..(r0 + rows) * l.fan_in];
                let out = &mut rest[0][r0 * l.fan_out..(r0 + rows) * l.fan_out];
                let bias = &self.params[l.b..l.b + l.fan_out];
                let w = &self.params[l.w..l.w + l.fan_in * l.fan_out];
                let act = if i + 1 == n {
                    self.config.output
                } else {
                    self.config.hidden
                };
                // [rows, fan_out] = act(bias + x[rows, fan_in] · W[fan_in, fan_out])
                let (start, then) = (Start::Bias(bias), Then::Act(act));
                matmul_then(out, input, w, rows, l.fan_in, l.fan_out, start, then);
            }
        }
        &cache.acts[n]
    }

    /// Backward pass for the last forward on `cache`.
    ///
    /// `dy: [batch, out]` is the loss gradient w.r.t. the output. Parameter
    /// gradients are *added* to `grads` (so several losses can share one
    /// buffer); the input gradient `[batch, in]` is written to `dx` if given.
    pub fn backward(
        &self,
        cache: &mut MlpCache,
        dy: &[f32],
        grads: &mut [f32],
        dx: Option<&mut [f32]>,
    ) {
        assert_eq!(grads.len(), self.params.len(), "mlp backward: grads shape");
        let cols = 0..self.input_dim();
        self.backward_into(cache, Some(dy), Some(grads), dx.map(|d| (d, cols)));
    }

    /// [`Mlp::backward`] with the output gradient already written into
    /// [`MlpCache::output_grad_mut`].
    pub fn backward_cached(&self, cache: &mut MlpCache, grads: &mut [f32], dx: Option<&mut [f32]>) {
        assert_eq!(grads.len(), self.params.len(), "mlp backward: grads shape");
        assert_eq!(
            cache.dy.len(),
            cache.batch * self.output_dim(),
            "mlp backward: output gradient not written"
        );
        let cols = 0..self.input_dim();
        self.backward_into(cache, None, Some(grads), dx.map(|d| (d, cols)));
    }

    /// The input gradient `dx: [batch, in]` of the last forward on `cache`
    /// alone, skipping the parameter gradients (a critic differentiated with
    /// respect to its action input, as in SAC's actor step).
    pub fn backward_input(&self, cache: &mut MlpCache, dy: &[f32], dx: &mut [f32]) {
        let cols = 0..self.input_dim();
        self.backward_into(cache, Some(dy), None, Some((dx, cols)));
    }

    /// [`Mlp::backward_input`] for the inputs `cols` only, `dx: [batch,
    /// cols.len()]`, the same values. Why: SAC's actor needs a critic's
    /// gradient w.r.t. its 17 action inputs, not its 348 observation ones;
    /// the whole first-layer product and its weight transpose were 8% of
    /// a Humanoid SAC step's arithmetic and 6% of its time.
    pub fn backward_input_cols(
        &self,
        cache: &mut MlpCache,
        dy: &[f32],
        cols: Range<usize>,
        dx: &mut [f32],
    ) {
        assert!(
            cols.end <= self.input_dim(),
            "mlp backward: input columns {cols:?}"
        );
        self.backward_into(cache, Some(dy), None, Some((dx, cols)));
    }

    fn backward_into(
        &self,
        cache: &mut MlpCache,
        dy: Option<&[f32]>,
        mut grads: Option<&mut [f32]>,
        dx: Option<(&mut [f32], Range<usize>)>,
    ) {
        let batch = cache.batch;
        let n = self.layers.len();
        let MlpCache {
            acts,
            dy: dy_in_place,
            delta,
            delta_next,
            wt,
            gwt,
            ..
        } = cache;
        let out_dim = self.output_dim();
        let dy = dy.unwrap_or(dy_in_place);
        assert_eq!(dy.len(), batch * out_dim, "mlp backward: dy shape");
        let want_dx = dx.is_some();
        // The input columns whose gradient is wanted (all but for a caller
        // that asks for some).
        let (mut dx, cols) = match dx {
            Some((d, c)) => (Some(d), c),
            None => (None, 0..self.input_dim()),
        };
        let wc = cols.len();
        assert!(
            dx.as_ref().is_none_or(|d| d.len() >= batch * wc),
            "mlp backward: dx shape"
        );
        let widest = self.config.sizes.iter().copied().max().unwrap_or(0);
        resize(delta, CHUNK.min(batch) * widest);
        resize(delta_next, CHUNK.min(batch) * widest);
        wt.resize_with(n, Vec::new);
        for (i, l) in self.layers.iter().enumerate() {
            if i > 0 {
                let w = &self.params[l.w..l.w + l.fan_in * l.fan_out];
                transpose(w, l.fan_in, l.fan_out, &mut wt[i]);
            } else if want_dx {
                // The first layer's weight rows of the wanted inputs.
                let w = &self.params[l.w + cols.start * l.fan_out..l.w + cols.end * l.fan_out];
                transpose(w, wc, l.fan_out, &mut wt[i]);
            }
        }
        // Thin layers' gradients are summed transposed: start from the old values.
        let thin_layer = self.layers.iter().rposition(|l| thin(l.fan_in, l.fan_out));
        if let (Some(i), Some(grads)) = (thin_layer, grads.as_deref()) {
            let l = self.layers[i];
            transpose(
                &grads[l.w..l.w + l.fan_in * l.fan_out],
                l.fan_in,
                l.fan_out,
                gwt,
            );
        }
        for r0 in (0..batch).step_by(CHUNK) {
            let rows = CHUNK.min(batch - r0);
            let chunk = |w: usize| r0 * w..(r0 + rows) * w;
            // delta: [rows, out], then w.r.t. the last layer's pre-activation;
            // the hidden layers' derivatives are fused into the products below.
            let d = &mut delta[..rows * out_dim];
            let y = &acts[n][chunk(out_dim)];
            self.config.output.backward_from(y, &dy[chunk(out_dim)], d);
            for i in (0..n).rev() {
                let l = self.layers[i];
                let (fi, fo) = (l.fan_in, l.fan_out);
                let d = &delta[..rows * fo];
                let x = &acts[i][chunk(fi)];
                if let Some(grads) = grads.as_deref_mut() {
                    let (gw, gb) = grads[l.w..l.b + fo].split_at_mut(fi * fo);
                    if thin_layer == Some(i) {
                        // dWᵀ[fan_out, fan_in] += deltaᵀ · x
                        matmul_tn(gwt, d, x, rows, fo, fi, true);
                    } else {
                        // dW[fan_in, fan_out] += xᵀ · delta
                        matmul_tn(gw, x, d, rows, fi, fo, true);
                    }
                    add_col_sums(gb, d, rows, fo);
                }
                if i > 0 || want_dx {
                    // dX[rows, fan_in] = delta · Wᵀ, times the derivative of
                    // the activation that made X (none on the network's input).
                    let (then, n_in) = if i > 0 {
                        (Then::ActGrad(self.config.hidden, x), fi)
                    } else {
                        (Then::Store, wc)
                    };
                    let next = &mut delta_next[..rows * n_in];
                    matmul_then(next, d, &wt[i], rows, fo, n_in, Start::Zero, then);
                    std::mem::swap(delta, delta_next);
                }
            }
            if let Some(dx) = dx.as_deref_mut() {
                let w = self.input_dim();
                dx[chunk(wc)].copy_from_slice(&delta[..rows * wc]);
                if let Some(norm) = &self.input_norm {
                    norm.backward(&acts[0][chunk(w)], &mut dx[chunk(wc)], w, &cols);
                }
            }
        }
        if let (Some(i), Some(grads)) = (thin_layer, grads) {
            let l = self.layers[i];
            let gw = &mut grads[l.w..l.w + l.fan_in * l.fan_out];
            for (o, row) in gwt.chunks_exact(l.fan_in).enumerate() {
                for (p, &v) in row.iter().enumerate() {
                    gw[p * l.fan_out + o] = v;
                }
            }
        }
    }

    /// Named tensors for serialisation: `{prefix}.{l}.weight` `[in, out]`,
    /// `{prefix}.{l}.bias`, and with a standardisation `{prefix}.input_norm.mean`
    /// and `{prefix}.input_norm.inv_std` `[m]`.
    pub fn tensors(&self, prefix: &str) -> Vec<(String, Vec<usize>, &[f32])> {
        let mut out = Vec::new();
        if let Some(n) = &self.input_norm {
            out.push((
                format!("{prefix}.input_norm.mean"),
                vec![n.mean.len()],
                &n.mean[..],
            ));
            out.push((
                format!("{prefix}.input_norm.inv_std"),
                vec![n.inv_std.len()],
                &n.inv_std[..],
            ));
        }
        for (i, l) in self.layers.iter().enumerate() {
            out.push((
                format!("{prefix}.{i}.weight"),
                vec![l.fan_in, l.fan_out],
                &self.params[l.w..l.w + l.fan_in * l.fan_out],
            ));
            out.push((
                format!("{prefix}.{i}.bias"),
                vec![l.fan_out],
                &self.params[l.b..l.b + l.fan_out],
            ));
        }
        out
    }

    /// Loads the tensors written by [`Mlp::tensors`], checking every shape;
    /// the standardisation is the store's (none if it has none).
    pub fn load(&mut self, prefix: &str, store: &super::io::TensorStore) -> Result<()> {
        let norm = match store.tensors.get(&format!("{prefix}.input_norm.mean")) {
            None => None,
            Some((shape, mean)) => Some(InputNorm {
                mean: mean.clone(),
                inv_std: store
                    .get(&format!("{prefix}.input_norm.inv_std"), shape)?
                    .to_vec(),
            }),
        };
        self.set_input_norm(norm)?;
        for (i, l) in self.layers.clone().iter().enumerate() {
            let w = store.get(&format!("{prefix}.{i}.weight"), &[l.fan_in, l.fan_out])?;
            self.params[l.w..l.w + w.len()].copy_from_slice(w);
            let b = store.get(&format!("{prefix}.{i}.bias"), &[l.fan_out])?;
            check_len("bias", b.len(), l.fan_out)?;
            self.params[l.b..l.b + b.len()].copy_from_slice(b);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::seeded;

    #[test]
    fn input_gradient_alone_equals_the_full_backwards() {
        let mut rng = seeded(9);
        let mlp = Mlp::new(MlpConfig::new(5, &[7, 6], 3, Activation::Relu), &mut rng).unwrap();
        let x: Vec<f32> = (0..4 * 5).map(|i| (i as f32 * 0.37).sin()).collect();
        let dy: Vec<f32> = (0..4 * 3).map(|i| (i as f32 * 0.11).cos()).collect();
        let mut c = MlpCache::default();
        mlp.forward(&x, 4, &mut c);
        let (mut full, mut alone) = (vec![0.0; 20], vec![0.0; 20]);
        let mut g = mlp.zero_grads();
        mlp.backward(&mut c, &dy, &mut g, Some(&mut full));
        mlp.forward(&x, 4, &mut c);
        mlp.backward_input(&mut c, &dy, &mut alone);
        assert_eq!(full, alone);
        assert!(g.iter().any(|&v| v != 0.0));
    }

    /// Some input columns' gradients alone are those columns of the whole
    /// input gradient, bit for bit, with a standardisation over part of the
    /// inputs too, and in rows enough for several chunks.
    #[test]
    fn some_columns_of_the_input_gradient_equal_the_whole_ones() {
        let mut rng = seeded(4);
        let mut mlp =
            Mlp::new(MlpConfig::new(40, &[48, 36], 3, Activation::Relu), &mut rng).unwrap();
        let rows = 2 * CHUNK + 5;
        let x: Vec<f32> = (0..rows * 40).map(|i| (i as f32 * 0.37).sin()).collect();
        let dy: Vec<f32> = (0..rows * 3).map(|i| (i as f32 * 0.11).cos()).collect();
        for norm in [false, true] {
            if norm {
                let norm = InputNorm {
                    mean: vec![0.1; 30],
                    inv_std: (0..30).map(|i| 0.5 + 0.1 * i as f32).collect(),
                };
                mlp.set_input_norm(Some(norm)).unwrap();
            }
            let mut c = MlpCache::default();
            mlp.forward(&x, rows, &mut c);
            let mut whole = vec![0.0; rows * 40];
            mlp.backward_input(&mut c, &dy, &mut whole);
            for cols in [0..40, 23..40, 0..5, 28..33, 39..40] {
                let mut some = vec![0.0; rows * cols.len()];
                mlp.backward_input_cols(&mut c, &dy, cols.clone(), &mut some);
                let want: Vec<f32> = whole
                    .chunks_exact(40)
                    .flat_map(|r| r[cols.clone()].to_vec())
                    .collect();
                assert_eq!(some, want, "columns {cols:?}, norm {norm}");
            }
        }
    }

    #[test]
    fn a_batch_of_several_chunks_equals_its_rows_one_by_one() {
        let mut rng = seeded(4);
        let mlp = Mlp::new(MlpConfig::new(7, &[33, 20], 3, Activation::Tanh), &mut rng).unwrap();
        let b = 2 * CHUNK + 37;
        let x: Vec<f32> = (0..b * 7).map(|_| normal(&mut rng)).collect();
        let dy: Vec<f32> = (0..b * 3).map(|_| normal(&mut rng)).collect();
        let mut c = MlpCache::default();
        let y = mlp.forward(&x, b, &mut c).to_vec();
        let (mut g, mut dx) = (mlp.zero_grads(), vec![0.0; b * 7]);
        mlp.backward(&mut c, &dy, &mut g, Some(&mut dx));
        let (mut g1, mut c1) = (mlp.zero_grads(), MlpCache::default());
        for r in 0..b {
            let y1 = mlp.forward(&x[r * 7..(r + 1) * 7], 1, &mut c1);
            assert_eq!(y1, &y[r * 3..(r + 1) * 3], "row {r}");
            let mut dx1 = [0.0; 7];
            mlp.backward(&mut c1, &dy[r * 3..(r + 1) * 3], &mut g1, Some(&mut dx1));
            assert_eq!(dx1, dx[r * 7..(r + 1) * 7], "row {r}");
        }
        for (a, b) in g.iter().zip(&g1) {
            assert!((a - b).abs() < 1e-4 * (1.0 + a.abs()), "{a} vs {b}");
        }
    }

    /// Loss = sum(coef ⊙ y); compares analytic with central finite differences.
    fn grad_check(config: MlpConfig, h: f32) {
        grad_check_norm(config, h, None)
    }

    /// [`grad_check`] on a network with an input standardisation.
    fn grad_check_norm(config: MlpConfig, h: f32, norm: Option<InputNorm>) {
        let mut rng = seeded(3);
        let mut mlp = Mlp::new(config, &mut rng).unwrap();
        mlp.set_input_norm(norm).unwrap();
        // Move biases off zero so they matter.
        for p in mlp.params.iter_mut() {
            *p += 0.1 * normal(&mut rng);
        }
        let batch = 5;
        let x: Vec<f32> = (0..batch * mlp.input_dim())
            .map(|_| normal(&mut rng))
            .collect();
        let coef: Vec<f32> = (0..batch * mlp.output_dim())
            .map(|_| normal(&mut rng))
            .collect();
        let loss = |m: &Mlp, x: &[f32]| -> f64 {
            let mut c = MlpCache::default();
            let y = m.forward(x, batch, &mut c);
            y.iter()
                .zip(&coef)
                .map(|(a, b)| (*a as f64) * (*b as f64))
                .sum()
        };
        let mut cache = MlpCache::default();
        mlp.forward(&x, batch, &mut cache);
        let mut grads = mlp.zero_grads();
        let mut dx = vec![0.0; x.len()];
        mlp.backward(&mut cache, &coef, &mut grads, Some(&mut dx));
        let mut worst = 0.0f64;
        // By index: each step moves one parameter and runs the net with it.
        #[allow(clippy::needless_range_loop)]
        for i in 0..mlp.params.len() {
            let orig = mlp.params[i];
            mlp.params[i] = orig + h;
            let up = loss(&mlp, &x);
            mlp.params[i] = orig - h;
            let down = loss(&mlp, &x);
            mlp.params[i] = orig;
            let fd = (up - down) / (2.0 * h as f64);
            let err = (fd - grads[i] as f64).abs() / (1.0 + fd.abs());
            worst = worst.max(err);
        }
        let mut xp = x.clone();
        for i in 0..x.len() {
            xp[i] = x[i] + h;
            let up = loss(&mlp, &xp);
            xp[i] = x[i] - h;
            let down = loss(&mlp, &xp);
            xp[i] = x[i];
            let fd = (up - down) / (2.0 * h as f64);
            worst = worst.max((fd - dx[i] as f64).abs() / (1.0 + fd.abs()));
        }
        assert!(worst < 5e-3, "worst relative gradient error {worst}");
    }

    /// Three of four input columns standardised (inv_std 0.5..2): the input
    /// gradient carries the chain rule's factor.
    #[test]
    fn gradients_match_finite_differences_with_input_norm() {
        let norm = InputNorm {
            mean: vec![0.3, -0.5, 0.1],
            inv_std: vec![2.0, 0.5, 1.3],
        };
        grad_check_norm(
            MlpConfig::new(4, &[6, 5], 3, Activation::Tanh),
            1e-2,
            Some(norm),
        );
    }

    /// The standardisation is the same network on pre-standardised input,
    /// clips at ±CLIP (a clipped column passes no gradient), survives a
    /// save/load and is fitted from the data's columns.
    #[test]
    fn input_norm_standardises_clips_and_round_trips() {
        let mut rng = seeded(5);
        let cfg = MlpConfig::new(3, &[8], 2, Activation::Tanh);
        let plain = Mlp::new(cfg.clone(), &mut rng).unwrap();
        let mut normed = plain.clone();
        let norm = InputNorm {
            mean: vec![1.0, -2.0],
            inv_std: vec![0.5, 4.0],
        };
        normed.set_input_norm(Some(norm.clone())).unwrap();
        // Row 1's second column is 4·(3 + 2) = 20 standard deviations out: clipped.
        let x = [3.0, -1.5, 0.7, 0.0, 3.0, -0.2];
        let z = [1.0, 2.0, 0.7, -0.5, InputNorm::CLIP, -0.2];
        let (mut c1, mut c2) = (MlpCache::default(), MlpCache::default());
        assert_eq!(
            normed.forward(&x, 2, &mut c1),
            plain.forward(&z, 2, &mut c2)
        );
        let dy = [0.3, -1.0, 0.8, 0.5];
        let (mut dx, mut dz) = ([0.0; 6], [0.0; 6]);
        normed.backward_input(&mut c1, &dy, &mut dx);
        plain.backward_input(&mut c2, &dy, &mut dz);
        assert_eq!(dx[4], 0.0, "a clipped column passes no gradient");
        for (j, s) in [(0, 0.5), (1, 4.0), (2, 1.0), (3, 0.5), (5, 1.0)] {
            assert_eq!(dx[j], dz[j] * s, "column {j}");
        }
        let mut st = crate::nn::TensorStore::default();
        for (name, shape, v) in normed.tensors("net") {
            st.insert(name, shape, v);
        }
        let mut back = Mlp::new(cfg, &mut seeded(6)).unwrap();
        back.load("net", &st).unwrap();
        assert_eq!(back.input_norm(), Some(&norm));
        assert_eq!(back.params, normed.params);
        // Without the tensors a load removes it.
        let mut st2 = crate::nn::TensorStore::default();
        for (name, shape, v) in plain.tensors("net") {
            st2.insert(name, shape, v);
        }
        back.load("net", &st2).unwrap();
        assert_eq!(back.input_norm(), None);
        // Fit: column 0 mean 2, std 1; column 1 constant (std floored at 0.1).
        let rows = [1.0, 5.0, 9.0, 3.0, 5.0, 9.0];
        let f = InputNorm::fit(&rows, 3, 2, 0.1).unwrap();
        assert_eq!(f.mean, vec![2.0, 5.0]);
        assert_eq!(f.inv_std, vec![1.0, 10.0]);
        assert!(InputNorm::fit(&[f32::NAN, 1.0], 2, 1, 0.1).is_err());
        assert!(InputNorm::fit(&[], 2, 1, 0.1).is_err());
        assert!(plain
            .clone()
            .set_input_norm(Some(InputNorm {
                mean: vec![0.0; 4],
                inv_std: vec![1.0; 4]
            }))
            .is_err());
    }

    #[test]
    fn gradients_match_finite_differences_tanh() {
        grad_check(MlpConfig::new(4, &[6, 5], 3, Activation::Tanh), 1e-2);
    }

    #[test]
    fn gradients_match_finite_differences_thin_output() {
        // A 20 → 2 output layer sums its weight gradient transposed.
        assert!(thin(20, 2));
        grad_check(MlpConfig::new(4, &[20], 2, Activation::Tanh), 1e-2);
    }

    #[test]
    fn gradients_match_finite_differences_relu_with_output_act() {
        let cfg = MlpConfig::new(3, &[7], 2, Activation::Relu)
            .with_output(Activation::Tanh)
            .with_init(Init::Uniform);
        // A small step keeps the differences off the ReLU kinks.
        grad_check(cfg, 1e-3);
    }

    #[test]
    fn orthogonal_init_is_orthogonal() {
        let mut rng = seeded(1);
        let cfg = MlpConfig::new(8, &[], 5, Activation::Identity).with_init(Init::Orthogonal {
            hidden_gain: 1.0,
            output_gain: 2.0,
        });
        let m = Mlp::new(cfg, &mut rng).unwrap();
        let w = m.weight(0); // [8, 5]: columns orthonormal, scaled by 2
        for a in 0..5 {
            for b in 0..5 {
                let d: f32 = (0..8).map(|r| w[r * 5 + a] * w[r * 5 + b]).sum();
                let want = if a == b { 4.0 } else { 0.0 };
                assert!((d - want).abs() < 1e-4, "{a},{b}: {d}");
            }
        }
    }

    #[test]
    fn bad_sizes_are_an_error() {
        let mut rng = seeded(1);
        let cfg = MlpConfig {
            sizes: vec![3],
            hidden: Activation::Tanh,
            output: Activation::Identity,
            init: Init::Uniform,
        };
        assert!(Mlp::new(cfg, &mut rng).is_err());
    }
}
