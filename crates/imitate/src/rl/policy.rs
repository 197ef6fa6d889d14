//! The stochastic policy: an MLP for the mean of a diagonal Gaussian with a
//! state-independent log-std, whose sample `u` is mapped into the action box.
//!
//! PPO only ever needs `log π(u)`, the density of the *pre-squash* sample: the
//! tanh Jacobian depends on `u` alone, so it cancels in the probability ratio.
//! That is why rollouts store `u`, not the action.

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::nn::dist::gaussian_log_prob;
use crate::nn::{Activation, Init, Mlp, MlpCache, MlpConfig, TensorStore};
use crate::rng::{normal, Rng};

/// How a Gaussian sample becomes an action in `[-1, 1]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Squash {
    /// `a = tanh(u)` (the authors' choice).
    #[default]
    Tanh,
    /// `a = clip(u, -1, 1)`.
    Clip,
}

impl Squash {
    /// Maps samples to actions.
    pub fn apply(self, u: &[f32], a: &mut [f32]) {
        match self {
            Squash::Tanh => a
                .iter_mut()
                .zip(u)
                .for_each(|(a, &u)| *a = crate::nn::fast_tanh(u)),
            Squash::Clip => a
                .iter_mut()
                .zip(u)
                .for_each(|(a, &u)| *a = u.clamp(-1.0, 1.0)),
        }
    }
}

/// Shape of the policy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PolicyConfig {
    /// Hidden widths of the mean network.
    pub hidden: Vec<usize>,
    /// Hidden non-linearity.
    pub activation: Activation,
    /// Initial log standard deviation of every action dimension.
    pub init_log_std: f32,
    /// Mapping of samples into the action box.
    pub squash: Squash,
}

impl PolicyConfig {
    /// Checks ranges: widths ≥ 1, a finite initial log std.
    pub fn validate(&self) -> Result<()> {
        crate::error::widths("ppo.policy.hidden", &self.hidden)?;
        if !self.init_log_std.is_finite() {
            return Err(crate::Error::config(
                "ppo.policy.init_log_std",
                format!("{}: must be finite", self.init_log_std),
            ));
        }
        Ok(())
    }
}

impl Default for PolicyConfig {
    fn default() -> Self {
        PolicyConfig {
            hidden: vec![64, 64],
            activation: Activation::Tanh,
            init_log_std: 0.0,
            squash: Squash::Tanh,
        }
    }
}

/// Diagonal-Gaussian policy over `input = [obs, latent]`.
#[derive(Clone, Debug)]
pub struct GaussianPolicy {
    /// Mean network `[input] -> [act_dim]`.
    pub net: Mlp,
    /// Log standard deviations `[act_dim]`.
    pub log_std: Vec<f32>,
    /// Action mapping.
    pub squash: Squash,
    cache: MlpCache,
}

impl GaussianPolicy {
    /// A fresh policy; the last layer starts small (gain 0.01) so early actions
    /// are near zero mean, as is standard for PPO.
    pub fn new(input: usize, act_dim: usize, cfg: &PolicyConfig, rng: &mut Rng) -> Result<Self> {
        let net = Mlp::new(
            MlpConfig::new(input, &cfg.hidden, act_dim, cfg.activation).with_init(
                Init::Orthogonal {
                    hidden_gain: std::f32::consts::SQRT_2,
                    output_gain: 0.01,
                },
            ),
            rng,
        )?;
        Ok(GaussianPolicy {
            net,
            log_std: vec![cfg.init_log_std; act_dim],
            squash: cfg.squash,
            cache: MlpCache::default(),
        })
    }

    /// Action width.
    pub fn act_dim(&self) -> usize {
        self.log_std.len()
    }

    /// Samples for `input: [b, in]`: writes `u [b, a]`, `action [b, a]` and
    /// `logp [b]`. With `deterministic` the mean is used (and `logp` is that of the mean).
    #[allow(clippy::too_many_arguments)]
    pub fn act(
        &mut self,
        input: &[f32],
        b: usize,
        deterministic: bool,
        rng: &mut Rng,
        u: &mut [f32],
        action: &mut [f32],
        logp: &mut [f32],
    ) {
        let a = self.act_dim();
        let mean = self.net.forward(input, b, &mut self.cache);
        for (row_u, row_m) in u.chunks_exact_mut(a).zip(mean.chunks_exact(a)) {
            for j in 0..a {
                row_u[j] = if deterministic {
                    row_m[j]
                } else {
                    row_m[j] + self.log_std[j].exp() * normal(rng)
                };
            }
        }
        gaussian_log_prob(mean, &self.log_std, u, logp);
        self.squash.apply(u, action);
    }

    /// Adds the policy's tensors (`policy.*`, `policy.log_std`) to `store`.
    pub fn save_into(&self, store: &mut TensorStore) {
        for (n, s, v) in self.net.tensors("policy") {
            store.insert(n, s, v);
        }
        store.insert("policy.log_std", vec![self.log_std.len()], &self.log_std);
    }

    /// Loads what [`GaussianPolicy::save_into`] wrote, checking shapes.
    pub fn load_from(&mut self, store: &TensorStore) -> Result<()> {
        self.net.load("policy", store)?;
        let ls = store.get("policy.log_std", &[self.log_std.len()])?;
        self.log_std.copy_from_slice(ls);
        Ok(())
    }
}
