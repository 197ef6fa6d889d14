//! PPO on an environment's own evaluation reward for one mode: the check that
//! the RL side works before any discriminator is involved (the "true reward"
//! switch of adversarial-imitation libraries).

use super::ppo::{Ppo, PpoConfig, PpoStats};
use super::rollout::{NoLatent, Rollout};
use crate::env::{Env, VecEnv};
use crate::error::Result;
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
}

use serde::Serialize;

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
    for it in 0..iterations {
        ro.collect(&mut venv, &mut ppo.policy, &mut NoLatent, false, &mut rng);
        for (r, e) in ro.rewards.iter_mut().zip(&ro.eval_reward) {
            *r = e * reward_scale;
        }
        ppo.prepare(&mut ro);
        let stats = ppo.update(&ro, &mut rng, None);
        let mean = ro.eval_reward.iter().sum::<f32>() / ro.len() as f32;
        on_iter(&TaskRewardProgress {
            iteration: it,
            env_steps: (it + 1) * ro.len(),
            mean_eval_reward: mean,
            ppo: stats,
        });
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
