//! Running observation normalisation for PPO on tasks whose observations span
//! many scales (Humanoid's inertias, velocities and contact forces):
//! `clip((x − mean) / sqrt(var + 1e-8), ±clip)` with mean and variance
//! accumulated over every observation seen during training (Welford / Chan),
//! then frozen and stored with the policy.

use std::sync::{Arc, Mutex};

use serde::{Deserialize, Serialize};

use crate::env::{Env, StepResult};

/// Mean and variance of every observation dimension.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObsNormalizer {
    /// Observations accumulated.
    pub count: f64,
    /// Per-dimension mean.
    pub mean: Vec<f64>,
    /// Per-dimension (population) variance.
    pub var: Vec<f64>,
    /// Bound of the normalised value.
    pub clip: f32,
}

impl ObsNormalizer {
    /// No observations yet (identity until the first update).
    pub fn new(dim: usize, clip: f32) -> Self {
        ObsNormalizer {
            count: 0.0,
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            clip,
        }
    }

    /// Adds one observation.
    pub fn update(&mut self, x: &[f32]) {
        self.count += 1.0;
        let n = self.count;
        for ((m, v), &x) in self.mean.iter_mut().zip(&mut self.var).zip(x) {
            let x = f64::from(x);
            let d = x - *m;
            *m += d / n;
            // Population variance; the first observation sets it to 0.
            *v = if n == 1.0 {
                0.0
            } else {
                *v + (d * (x - *m) - *v) / n
            };
        }
    }

    /// Normalises `x` in place.
    pub fn apply(&self, x: &mut [f32]) {
        for ((x, m), v) in x.iter_mut().zip(&self.mean).zip(&self.var) {
            let z = (f64::from(*x) - m) / (v + 1e-8).sqrt();
            *x = (z as f32).clamp(-self.clip, self.clip);
        }
    }
}

/// An env whose observations are normalised by a shared [`ObsNormalizer`],
/// which it also updates while `learn` is set. Several envs may share one
/// normaliser; with a multi-threaded `VecEnv` the update order (and so the
/// statistics) would depend on scheduling, so expert training steps on one thread.
pub struct NormalizedEnv {
    inner: Box<dyn Env>,
    stats: Arc<Mutex<ObsNormalizer>>,
    learn: bool,
}

impl NormalizedEnv {
    /// Wraps `inner`.
    pub fn new(inner: Box<dyn Env>, stats: Arc<Mutex<ObsNormalizer>>, learn: bool) -> Self {
        NormalizedEnv {
            inner,
            stats,
            learn,
        }
    }

    fn filter(&self, obs: &mut [f32]) {
        let mut s = self.stats.lock().expect("normaliser lock");
        if self.learn {
            s.update(obs);
        }
        s.apply(obs);
    }
}

impl Env for NormalizedEnv {
    crate::env::forward_env_queries!();
    fn reset(&mut self, seed: u64, mode: Option<usize>, obs: &mut [f32]) -> usize {
        let m = self.inner.reset(seed, mode, obs);
        self.filter(obs);
        m
    }
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> StepResult {
        let r = self.inner.step(action, obs);
        self.filter(obs);
        r
    }
    /// The inner env's state; the shared statistics are saved by their owner.
    fn state(&self) -> Option<serde_json::Value> {
        self.inner.state()
    }
    fn set_state(&mut self, s: &serde_json::Value) -> crate::Result<()> {
        self.inner.set_state(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn running_moments_match_the_batch_moments() {
        let xs = [[1.0f32, -3.0], [2.0, 5.0], [4.0, 0.5], [-1.0, 2.0]];
        let mut n = ObsNormalizer::new(2, 10.0);
        xs.iter().for_each(|x| n.update(x));
        for d in 0..2 {
            let m = xs.iter().map(|x| f64::from(x[d])).sum::<f64>() / 4.0;
            let v = xs
                .iter()
                .map(|x| (f64::from(x[d]) - m).powi(2))
                .sum::<f64>()
                / 4.0;
            assert!((n.mean[d] - m).abs() < 1e-12 && (n.var[d] - v).abs() < 1e-12);
        }
        let mut x = [4.0f32, 1e6];
        n.apply(&mut x);
        assert!((f64::from(x[0]) - (4.0 - n.mean[0]) / n.var[0].sqrt()).abs() < 1e-5);
        assert_eq!(x[1], 10.0, "clipped");
    }
}
