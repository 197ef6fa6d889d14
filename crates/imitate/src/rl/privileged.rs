//! Privileged inputs: what an expert may see beyond the env's observation.
//!
//! A demonstrator only has to act well; it does not have to act from what
//! the imitator will see. The locomotion observation leaves out the root's
//! x (gymnasium's `exclude_current_positions_from_observation`), so a cost on
//! the balance mode's offset from its start (`balance_anchor`) is a cost on a
//! state the policy cannot observe, and a critic can only learn its
//! expectation. [`PrivilegedEnv`] appends `x − x₀` ([`Env::x_offset`]) to the
//! observation an expert trains on; [`privileged_inputs`] gives the same
//! inputs where a stored expert acts (evaluation, demonstrations), which
//! record the env's own observation.

use crate::env::{Env, EnvSpec, StepResult};
use crate::error::{Error, Result};

/// How many inputs an expert trained with privileged inputs has beyond
/// the env's observation.
pub const PRIVILEGED_INPUTS: usize = 1;

/// The privileged inputs of `env` now (today one: `x − x₀`). Their callers
/// come from a training that checked the env has them ([`PrivilegedEnv::new`]);
/// an env without one gives 0.
pub fn privileged_inputs(env: &dyn Env) -> [f32; PRIVILEGED_INPUTS] {
    [env.x_offset().unwrap_or(0.0) as f32]
}

/// An env whose observation is the inner one and then `x − x₀`.
pub struct PrivilegedEnv {
    inner: Box<dyn Env>,
    /// The inner spec, one observation wider.
    spec: EnvSpec,
    buf: Vec<f32>,
}

impl PrivilegedEnv {
    /// Wraps `inner`, refusing an env that has no root position to offer.
    pub fn new(inner: Box<dyn Env>) -> Result<Self> {
        if inner.x_offset().is_none() {
            return Err(Error::config(
                "privileged_x_offset",
                format!(
                    "env `{}` has no root x position to give the expert (only walker2d and humanoid do)",
                    inner.spec().id
                ),
            ));
        }
        let mut spec = inner.spec().clone();
        spec.obs_dim += PRIVILEGED_INPUTS;
        Ok(PrivilegedEnv {
            inner,
            spec,
            buf: Vec::new(),
        })
    }

    /// `[inner obs, privileged inputs]` into `obs`, the inner obs from `buf`.
    fn write(&self, obs: &mut [f32]) {
        let n = self.buf.len();
        obs[..n].copy_from_slice(&self.buf);
        obs[n..].copy_from_slice(&privileged_inputs(self.inner.as_ref()));
    }
}

impl Env for PrivilegedEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, seed: u64, mode: Option<usize>, obs: &mut [f32]) -> usize {
        self.buf.resize(self.inner.spec().obs_dim, 0.0);
        let m = self.inner.reset(seed, mode, &mut self.buf);
        self.write(obs);
        m
    }
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> StepResult {
        self.buf.resize(self.inner.spec().obs_dim, 0.0);
        let r = self.inner.step(action, &mut self.buf);
        self.write(obs);
        r
    }
    crate::env::forward_env_queries!(except_spec);
    fn state(&self) -> Option<serde_json::Value> {
        self.inner.state()
    }
    fn set_state(&mut self, s: &serde_json::Value) -> Result<()> {
        self.inner.set_state(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_env_without_a_root_position_is_refused() {
        let env = crate::env::make("trajectory2d", None).unwrap();
        let err = PrivilegedEnv::new(env).err().expect("refused");
        assert!(err.to_string().contains("trajectory2d"), "{err}");
    }

    /// The wrapped observation is the plain one and then `x − x₀`, step by
    /// step through a real Walker2d episode, and it starts at 0.
    #[cfg(feature = "mujoco")]
    #[test]
    fn the_observation_gains_the_offset_from_the_start() {
        let mut plain = crate::env::make("walker2d", None).unwrap();
        let mut wrapped = PrivilegedEnv::new(crate::env::make("walker2d", None).unwrap()).unwrap();
        let n = plain.spec().obs_dim;
        assert_eq!(wrapped.spec().obs_dim, n + PRIVILEGED_INPUTS);
        let (mut a, mut b) = (vec![0.0; n], vec![0.0; n + 1]);
        plain.reset(4, Some(2), &mut a);
        wrapped.reset(4, Some(2), &mut b);
        assert_eq!(&b[..n], &a[..]);
        assert_eq!(b[n], 0.0);
        let x0 = wrapped.position().unwrap()[0];
        let act = vec![0.5f32; plain.spec().act_dim];
        let mut moved = 0.0f32;
        for _ in 0..20 {
            let ra = plain.step(&act, &mut a);
            let rb = wrapped.step(&act, &mut b);
            assert_eq!(&b[..n], &a[..]);
            assert_eq!(ra.eval_reward, rb.eval_reward);
            let dx = wrapped.position().unwrap()[0] - x0;
            assert!((b[n] - dx).abs() < 1e-4, "{} vs {dx}", b[n]);
            moved = moved.max(dx.abs());
            if ra.done() {
                break;
            }
        }
        assert!(moved > 1e-3, "the walker moved: {moved}");
    }
}
