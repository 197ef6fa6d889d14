//! Training an expert under the noise its demonstrations will carry.
//!
//! Demonstrations act with `clip(tanh(mean) + N(0, σ²), ±1)` (the authors'
//! expert noise). PPO explores with its own noise *before* the tanh, which
//! vanishes where the policy saturates, so a locomotion expert that never
//! falls deterministically can fall in most noisy demonstration episodes.
//! [`ActionNoiseEnv`] adds the demonstrations' noise *after* the policy, as
//! part of the env's dynamics, so the expert learns to stand on it.
//!
//! The noise of step `t` of an episode is drawn from a generator seeded by the
//! episode's reset seed and `t` alone, so a saved state is just `(seed, t)`
//! and a resumed training continues bit for bit.

use crate::env::{Env, StepResult};
use crate::error::Result;
use crate::rng::{child_seed, seeded};

/// An env whose actions get `N(0, std²)` noise added, then clipped to ±1.
pub struct ActionNoiseEnv {
    inner: Box<dyn Env>,
    std: f32,
    /// The running episode's reset seed.
    seed: u64,
    /// Steps taken in the running episode.
    t: u64,
    noisy: Vec<f32>,
}

impl ActionNoiseEnv {
    /// Wraps `inner`; `std` is the noise's standard deviation (in action units).
    pub fn new(inner: Box<dyn Env>, std: f32) -> Self {
        let n = inner.spec().act_dim;
        ActionNoiseEnv {
            inner,
            std,
            seed: 0,
            t: 0,
            noisy: vec![0.0; n],
        }
    }
}

/// `clip(a + std · z, ±1)` with `z` standard normal from `(seed, t)`.
fn perturb(action: &[f32], std: f32, seed: u64, t: u64, out: &mut [f32]) {
    let mut rng = seeded(child_seed(seed ^ 0x6E6F_6973_6521, t));
    for (o, &a) in out.iter_mut().zip(action) {
        *o = super::expert::demo_noise(a, std, &mut rng);
    }
}

impl Env for ActionNoiseEnv {
    crate::env::forward_env_queries!();
    fn reset(&mut self, seed: u64, mode: Option<usize>, obs: &mut [f32]) -> usize {
        self.seed = seed;
        self.t = 0;
        self.inner.reset(seed, mode, obs)
    }
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> StepResult {
        perturb(action, self.std, self.seed, self.t, &mut self.noisy);
        self.t += 1;
        self.inner.step(&self.noisy, obs)
    }
    fn state(&self) -> Option<serde_json::Value> {
        Some(serde_json::json!({
            "inner": self.inner.state()?,
            "noise_seed": self.seed,
            "noise_t": self.t,
        }))
    }
    fn set_state(&mut self, s: &serde_json::Value) -> Result<()> {
        let id = &self.inner.spec().id;
        self.seed = crate::env::state_field(id, s, "noise_seed")?;
        self.t = crate::env::state_field(id, s, "noise_t")?;
        let inner = s.get("inner").cloned().unwrap_or(serde_json::Value::Null);
        self.inner.set_state(&inner)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::make;

    fn rollout(env: &mut dyn Env, steps: usize) -> Vec<f32> {
        let spec = env.spec().clone();
        let mut obs = vec![0.0; spec.obs_dim];
        env.reset(3, Some(1), &mut obs);
        let act = vec![0.3; spec.act_dim];
        let mut out = Vec::new();
        for _ in 0..steps {
            env.step(&act, &mut obs);
            out.extend_from_slice(&obs);
        }
        out
    }

    #[test]
    fn noise_moves_the_state_and_zero_noise_does_not() {
        let clean = rollout(make("trajectory2d", None).unwrap().as_mut(), 20);
        let mut zero = ActionNoiseEnv::new(make("trajectory2d", None).unwrap(), 0.0);
        assert_eq!(rollout(&mut zero, 20), clean);
        let mut noisy = ActionNoiseEnv::new(make("trajectory2d", None).unwrap(), 0.1);
        let n = rollout(&mut noisy, 20);
        assert_ne!(n, clean);
        // Same seed, same noise.
        let mut again = ActionNoiseEnv::new(make("trajectory2d", None).unwrap(), 0.1);
        assert_eq!(rollout(&mut again, 20), n);
    }

    /// An env whose step failed (as a Python env's can).
    struct Failed(crate::env::EnvSpec, Option<crate::Error>);

    impl Env for Failed {
        fn spec(&self) -> &crate::env::EnvSpec {
            &self.0
        }
        fn reset(&mut self, _: u64, _: Option<usize>, _: &mut [f32]) -> usize {
            0
        }
        fn step(&mut self, _: &[f32], _: &mut [f32]) -> StepResult {
            StepResult::default()
        }
        fn mode(&self) -> usize {
            0
        }
        fn take_error(&mut self) -> Option<crate::Error> {
            self.1.take()
        }
    }

    #[test]
    fn wrappers_pass_the_inner_envs_error_on() {
        use super::super::normalize::{NormalizedEnv, ObsNormalizer};
        use std::sync::{Arc, Mutex};
        let failed = || {
            let spec = make("trajectory2d", None).unwrap().spec().clone();
            let why = "the step raised".to_string();
            let e = crate::Error::Env {
                env: spec.id.clone(),
                why,
            };
            Box::new(Failed(spec, Some(e)))
        };
        let stats = Arc::new(Mutex::new(ObsNormalizer::new(failed().0.obs_dim, 10.0)));
        let wrapped: [Box<dyn Env>; 2] = [
            Box::new(ActionNoiseEnv::new(failed(), 0.1)),
            Box::new(NormalizedEnv::new(failed(), stats, true)),
        ];
        for mut w in wrapped {
            assert!(w.take_error().is_some());
            assert!(w.take_error().is_none());
        }
    }

    #[test]
    fn noise_has_the_asked_spread_and_stays_in_the_action_box() {
        let a = [0.0f32, 0.95];
        let mut out = [0.0f32; 2];
        let (mut s, mut s2, mut max) = (0.0f64, 0.0f64, f32::MIN);
        let n = 20_000;
        for t in 0..n {
            perturb(&a, 0.1, 7, t, &mut out);
            s += f64::from(out[0]);
            s2 += f64::from(out[0]).powi(2);
            max = max.max(out[1]);
        }
        let mean = s / n as f64;
        let sd = (s2 / n as f64 - mean * mean).sqrt();
        assert!(
            mean.abs() < 0.005 && (sd - 0.1).abs() < 0.005,
            "{mean} {sd}"
        );
        assert_eq!(max, 1.0);
    }
}
