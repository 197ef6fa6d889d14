//! Adam and global gradient-norm clipping.

use serde::{Deserialize, Serialize};

/// Adam hyper-parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f32,
    /// First-moment decay.
    pub beta1: f32,
    /// Second-moment decay.
    pub beta2: f32,
    /// Denominator fuzz.
    pub eps: f32,
    /// L2 penalty added to the gradient (PyTorch `Adam(weight_decay=…)` semantics).
    pub weight_decay: f32,
}

impl Default for AdamConfig {
    fn default() -> Self {
        AdamConfig {
            lr: 3e-4,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
        }
    }
}

impl AdamConfig {
    /// Default Adam with learning rate `lr`.
    pub fn lr(lr: f32) -> Self {
        AdamConfig {
            lr,
            ..Default::default()
        }
    }
}

/// Adam state for one flat parameter vector.
#[derive(Clone, Debug)]
pub struct Adam {
    /// Hyper-parameters; `lr` may be changed between steps (KL-adaptive schedules do).
    pub config: AdamConfig,
    m: Vec<f32>,
    v: Vec<f32>,
    t: u32,
}

impl Adam {
    /// State for `n` parameters.
    pub fn new(config: AdamConfig, n: usize) -> Self {
        Adam {
            config,
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
        }
    }

    /// Adds the moments (`{prefix}.m`, `{prefix}.v`) and the step count and
    /// learning rate (metadata `{prefix}`) to a checkpoint.
    pub fn save_into(&self, store: &mut super::TensorStore, prefix: &str) {
        store.insert(format!("{prefix}.m"), vec![self.m.len()], &self.m);
        store.insert(format!("{prefix}.v"), vec![self.v.len()], &self.v);
        store.metadata.insert(
            prefix.to_string(),
            serde_json::json!({ "t": self.t, "lr": self.config.lr }).to_string(),
        );
    }

    /// Restores what [`Adam::save_into`] wrote (same parameter count).
    pub fn load_from(&mut self, store: &super::TensorStore, prefix: &str) -> crate::Result<()> {
        let n = self.m.len();
        self.m
            .copy_from_slice(store.get(&format!("{prefix}.m"), &[n])?);
        self.v
            .copy_from_slice(store.get(&format!("{prefix}.v"), &[n])?);
        // Points written before the floor existed hold subnormal moments.
        for x in self.m.iter_mut().chain(self.v.iter_mut()) {
            *x = flush(*x);
        }
        let bad = || crate::Error::config(prefix, "checkpoint lacks this optimiser's step count");
        let meta: serde_json::Value = store
            .metadata
            .get(prefix)
            .and_then(|s| serde_json::from_str(s).ok())
            .ok_or_else(bad)?;
        self.t = meta["t"]
            .as_u64()
            .and_then(|t| u32::try_from(t).ok())
            .ok_or_else(bad)?;
        self.config.lr = meta["lr"].as_f64().ok_or_else(bad)? as f32;
        Ok(())
    }

    /// One update of `params` with `grads` (same length as at construction).
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) {
        assert!(params.len() == self.m.len() && grads.len() == self.m.len());
        self.t += 1;
        let c = self.config;
        let bc1 = 1.0 - c.beta1.powi(self.t as i32);
        let bc2 = 1.0 - c.beta2.powi(self.t as i32);
        let step = c.lr / bc1;
        let inv_bc2_sqrt = 1.0 / bc2.sqrt();
        for (((p, &g), m), v) in params
            .iter_mut()
            .zip(grads)
            .zip(self.m.iter_mut())
            .zip(self.v.iter_mut())
        {
            let g = g + c.weight_decay * *p;
            *m = flush(c.beta1 * *m + (1.0 - c.beta1) * g);
            *v = flush(c.beta2 * *v + (1.0 - c.beta2) * g * g);
            *p -= step * *m / ((*v).sqrt() * inv_bc2_sqrt + c.eps);
        }
    }
}

/// Moments smaller than this are set to zero. A parameter whose gradient
/// stays zero (the weights of a ReLU unit that no longer fires) has moments
/// that decay geometrically into the subnormal range, and on x86 every
/// multiply of a subnormal takes a microcode assist of a hundred cycles or
/// more: with 3% of a Humanoid SAC's moments there, Adam took 29% of the
/// training's time. A moment this small moves its parameter by nothing
/// (`m / (√v + eps)` with `eps` ≥ 1e-8), and values at or above it are untouched.
pub const MOMENT_FLOOR: f32 = 1e-30;

/// `x`, or 0 where `|x|` < [`MOMENT_FLOOR`] (a compare and a mask: it vectorises).
#[inline(always)]
fn flush(x: f32) -> f32 {
    if x.abs() < MOMENT_FLOOR {
        0.0
    } else {
        x
    }
}

/// The L2 norm over several gradient slices taken together.
pub fn global_norm(grads: &[&[f32]]) -> f32 {
    grads
        .iter()
        .flat_map(|g| g.iter())
        .map(|&x| (x as f64) * (x as f64))
        .sum::<f64>()
        .sqrt() as f32
}

/// Rescales all slices together so their global norm is at most `max_norm`;
/// returns the norm before clipping.
pub fn clip_global_norm(grads: &mut [&mut [f32]], max_norm: f32) -> f32 {
    let norm = grads
        .iter()
        .flat_map(|g| g.iter())
        .map(|&x| (x as f64) * (x as f64))
        .sum::<f64>()
        .sqrt() as f32;
    if norm > max_norm && norm.is_finite() {
        let s = max_norm / (norm + 1e-6);
        grads
            .iter_mut()
            .for_each(|g| g.iter_mut().for_each(|x| *x *= s));
    }
    norm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adam_minimises_a_quadratic() {
        let mut p = vec![3.0f32, -2.0];
        let mut opt = Adam::new(AdamConfig::lr(0.1), 2);
        for _ in 0..500 {
            let g: Vec<f32> = p.iter().map(|x| 2.0 * x).collect();
            opt.step(&mut p, &g);
        }
        assert!(p.iter().all(|x| x.abs() < 1e-2), "{p:?}");
    }

    #[test]
    fn first_adam_step_has_size_lr() {
        // With bias correction the first step is lr·sign(g).
        let mut p = vec![1.0f32];
        let mut opt = Adam::new(AdamConfig::lr(0.01), 1);
        opt.step(&mut p, &[123.0]);
        assert!((p[0] - 0.99).abs() < 1e-6);
    }

    #[test]
    fn moments_of_a_silent_parameter_go_to_zero_not_subnormal() {
        // Parameter 0's gradient falls silent after 10 steps (a dead ReLU
        // unit); parameter 1 keeps learning. Without the floor 0's moments
        // would reach the subnormal range (m after ~700 silent steps, v
        // after ~55,000).
        let mut p = vec![0.5f32, 0.5];
        let mut opt = Adam::new(AdamConfig::lr(1e-3), 2);
        let mut reference = (0.5f32, 0.0f32, 0.0f32);
        let c = AdamConfig::lr(1e-3);
        for t in 1..=60_000 {
            let g0 = if t <= 10 { 1e-3 } else { 0.0 };
            let g = [g0, 2.0 * (p[1] - 0.25)];
            opt.step(&mut p, &g);
            // Parameter 1 follows the textbook update.
            let (ref mut q, ref mut m, ref mut v) = reference;
            let g1 = 2.0 * (*q - 0.25);
            *m = c.beta1 * *m + (1.0 - c.beta1) * g1;
            *v = c.beta2 * *v + (1.0 - c.beta2) * g1 * g1;
            let step = c.lr / (1.0 - c.beta1.powi(t));
            *q -= step * *m / ((*v).sqrt() / (1.0 - c.beta2.powi(t)).sqrt() + c.eps);
            assert!(opt
                .m
                .iter()
                .chain(&opt.v)
                .all(|x| x.is_normal() || *x == 0.0));
        }
        assert_eq!((opt.m[0], opt.v[0]), (0.0, 0.0));
        assert!(
            (p[1] - reference.0).abs() < 1e-6 && (p[1] - 0.25).abs() < 1e-3,
            "{p:?}"
        );
    }

    #[test]
    fn clipping_bounds_the_joint_norm() {
        let mut a = vec![3.0f32];
        let mut b = vec![4.0f32];
        let n = clip_global_norm(&mut [&mut a, &mut b], 1.0);
        assert!((n - 5.0).abs() < 1e-6);
        assert!((global_norm(&[&a, &b]) - 1.0).abs() < 1e-4);
        let n = clip_global_norm(&mut [&mut a, &mut b], 10.0);
        assert!(n < 1.01 && (a[0] - 0.6).abs() < 1e-3);
    }
}
