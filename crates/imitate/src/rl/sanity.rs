//! PPO on an environment's own evaluation reward for one mode: the check that
//! the RL side works before any discriminator is involved (the "true reward"
//! switch of adversarial-imitation libraries).

use super::ppo::{Ppo, PpoConfig, PpoStats};
use super::rollout::{NoLatent, Rollout};
use crate::env::{Env, VecEnv};
use crate::error::Result;
use crate::nn::TensorStore;
use crate::rng::{child_seed, seeded};

/// Progress of one iteration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TaskRewardProgress {
    /// Iteration index.
    pub iteration: usize,
    /// Env steps so far.
    pub env_steps: usize,
    /// Mean per-step evaluation reward of this iteration's rollout.
    pub mean_eval_reward: f32,
    /// PPO diagnostics.
    pub ppo: PpoStats,
    /// SAC's last gradient step, when SAC trains.
    pub sac: Option<super::sac::SacStats>,
}

use serde::Serialize;

/// Resume points of [`train_on_task_reward`].
pub struct Resume<'a> {
    /// Iterations between resume points (0: none).
    pub every: usize,
    /// A resume point to continue from.
    pub from: Option<&'a TensorStore>,
    /// Without `from`: policy and value weights to start from instead of
    /// fresh ones (a warm start; optimisers and step count start anew).
    pub init: Option<&'a TensorStore>,
    /// Receives each resume point (weights, optimisers, random, env and
    /// rollout states, `resume.iterations`) after iteration `it`, to add the
    /// caller's own state and write it.
    pub write: &'a mut dyn FnMut(TensorStore, usize) -> Result<()>,
}

/// Trains a policy with PPO on the evaluation reward of `mode` (times
/// `reward_scale`), calling `on_iter` after every iteration; returns the learner.
pub fn train_on_task_reward(
    make_env: &dyn Fn() -> Result<Box<dyn Env>>,
    mode: usize,
    config: PpoConfig,
    iterations: usize,
    seed: u64,
    reward_scale: f32,
    on_iter: &mut dyn FnMut(&TaskRewardProgress),
) -> Result<Ppo> {
    train_on_task_reward_from(
        make_env,
        mode,
        config,
        iterations,
        seed,
        reward_scale,
        on_iter,
        None,
    )
}

/// [`train_on_task_reward`] with resume points, continuing from one if given:
/// the continued run ends bit for bit as an uninterrupted one.
#[allow(clippy::too_many_arguments)]
pub fn train_on_task_reward_from(
    make_env: &dyn Fn() -> Result<Box<dyn Env>>,
    mode: usize,
    config: PpoConfig,
    iterations: usize,
    seed: u64,
    reward_scale: f32,
    on_iter: &mut dyn FnMut(&TaskRewardProgress),
    mut resume: Option<Resume>,
) -> Result<Ppo> {
    let envs = (0..config.n_envs)
        .map(|_| make_env())
        .collect::<Result<Vec<_>>>()?;
    let spec = envs[0].spec().clone();
    if mode >= spec.num_modes {
        return Err(crate::Error::config(
            "mode",
            format!(
                "{mode} out of range: env `{}` has {} modes",
                spec.id, spec.num_modes
            ),
        ));
    }
    let mut venv = VecEnv::new(envs, child_seed(seed, 1));
    venv.reset_modes.iter_mut().for_each(|m| *m = Some(mode));
    let mut rng = seeded(seed);
    let mut ppo = Ppo::new(config.clone(), spec.obs_dim, spec.act_dim, &mut rng)?;
    let mut ro = Rollout::new(config.n_envs, config.n_steps, spec.obs_dim, spec.act_dim, 0);
    let mut first = 0;
    // Weights from the resume point, else from the warm start, if any.
    if let Some(st) = resume.as_ref().and_then(|r| r.from.or(r.init)) {
        ppo.load_from(st)?;
    }
    if let Some(st) = resume.as_ref().and_then(|r| r.from) {
        ppo.load_optimizers(st)?;
        rng = st.get_rng("state.rng")?;
        venv.set_state(&st.get_json::<serde_json::Value>("state.envs")?)?;
        ro.set_state(&st.get_json::<serde_json::Value>("state.rollout")?)?;
        first = st.get_json("resume.iterations")?;
        if first > iterations {
            return Err(crate::Error::config(
                "resume",
                format!(
                    "the resume point is after iteration {first} ({} env steps), the training ends at iteration {iterations} \
                     (a budget of the point's own steps ends the training there)",
                    first * config.batch_size()
                ),
            ));
        }
    }
    for it in first..iterations {
        ro.collect(&mut venv, &mut ppo.policy, &mut NoLatent, false, &mut rng)?;
        for (r, e) in ro.rewards.iter_mut().zip(&ro.eval_reward) {
            *r = e * reward_scale;
        }
        ppo.prepare(&mut ro);
        let stats = ppo.update(&ro, &mut rng, None);
        let mean = ro.eval_reward.iter().sum::<f32>() / ro.len() as f32;
        let finite = |what: &str, xs: &[f32]| crate::error::ensure_finite("PPO", it, what, xs);
        finite("the task reward", &ro.rewards)?;
        finite("the policy's weights", &ppo.policy.net.params)?;
        finite("the value network's weights", &ppo.value.params)?;
        on_iter(&TaskRewardProgress {
            iteration: it,
            env_steps: (it + 1) * ro.len(),
            mean_eval_reward: mean,
            ppo: stats,
            sac: None,
        });
        if let Some(r) = resume
            .as_mut()
            .filter(|r| r.every > 0 && (it + 1) % r.every == 0 && it + 1 < iterations)
        {
            let mut st = TensorStore::default();
            ppo.save_into(&mut st);
            ppo.save_optimizers(&mut st);
            st.put_json("state.rng", serde_json::json!(rng.state()));
            st.put_json("state.envs", venv.state()?);
            st.put_json("state.rollout", ro.state());
            st.put_json("resume.iterations", serde_json::json!(it + 1));
            (r.write)(st, it)?;
        }
    }
    Ok(ppo)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::make;

    #[test]
    fn ppo_learns_to_follow_a_circle() {
        let cfg = PpoConfig {
            n_envs: 16,
            n_steps: 60,
            epochs: 10,
            ..Default::default()
        };
        let mut curve = Vec::new();
        train_on_task_reward(
            &|| make("trajectory2d", None),
            1,
            cfg,
            40,
            0,
            1.0,
            &mut |p| curve.push(p.mean_eval_reward),
        )
        .unwrap();
        let first = curve[0];
        let last = curve[curve.len() - 3..].iter().sum::<f32>() / 3.0;
        eprintln!("mean eval reward: first {first}, last {last}");
        // A random walk scores about -0.33 here; the scripted expert about -0.02.
        assert!(
            last > -0.1 && last > first + 0.2,
            "first {first}, last {last}"
        );
    }
}
