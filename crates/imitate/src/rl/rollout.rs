//! On-policy rollouts with a latent code fixed per episode.
//!
//! Rows are laid out time-major: row `t·N + i` is step `t` of env `i`. The
//! policy sees `[obs, latent]`; the latent comes from a [`LatentSource`] each
//! time an episode starts, and stays fixed until it ends (Algorithm 1, line 2).

use super::policy::GaussianPolicy;
use crate::env::VecEnv;
use crate::nn::{Mlp, MlpCache};
use crate::rng::Rng;

/// Supplies the latent code of each new episode.
pub trait LatentSource {
    /// Width of the code (0 for none).
    fn dim(&self) -> usize;
    /// Writes the code of the episode env `env` is starting into `out: [dim]`;
    /// true when the code was drawn from another distribution than the one
    /// being learned (see [`crate::rl::LatentSpace::uniform_mix`]).
    fn sample(&mut self, env: usize, rng: &mut Rng, out: &mut [f32]) -> bool;
    /// What the policy (and value) input holds of a latent row `latent:
    /// [dim]`, into `out: [dim]`: the row itself unless the source says
    /// otherwise (straight-through codes).
    fn policy_code(&self, latent: &[f32], out: &mut [f32]) {
        out.copy_from_slice(latent);
    }
}

/// No latent code: a policy of the observation alone (experts, task PPO).
pub struct NoLatent;

impl LatentSource for NoLatent {
    fn dim(&self) -> usize {
        0
    }
    fn sample(&mut self, _: usize, _: &mut Rng, _: &mut [f32]) -> bool {
        false
    }
}

/// One finished episode, for logging.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeStats {
    /// Sum of the env's training reward.
    pub env_return: f32,
    /// Sum of the mode-specific evaluation reward.
    pub eval_return: f32,
    /// Length in steps.
    pub len: usize,
    /// The env's true mode.
    pub mode: usize,
    /// The env's goal distance at the episode's end (Reacher: fingertip to
    /// target, Pusher: object to goal); NaN for envs without a goal.
    pub goal_distance: f32,
}

/// A rollout buffer with everything PPO and a discriminator need.
#[derive(Clone, Debug, Default)]
pub struct Rollout {
    /// Number of parallel envs `N`.
    pub n_envs: usize,
    /// Steps per env `T`.
    pub n_steps: usize,
    /// Observation width.
    pub obs_dim: usize,
    /// Latent width.
    pub latent_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// `[T·N, obs_dim]`
    pub obs: Vec<f32>,
    /// `[T·N, obs_dim]`: the state after the step (the final state at an episode end).
    pub next_obs: Vec<f32>,
    /// `[T·N, obs_dim + latent_dim]`: policy input at each step.
    pub inputs: Vec<f32>,
    /// `[T·N, obs_dim + latent_dim]`: policy input of the next state, same latent.
    pub next_inputs: Vec<f32>,
    /// `[T·N, latent_dim]`
    pub latent: Vec<f32>,
    /// `[T·N, act_dim]`: Gaussian samples before squashing.
    pub u: Vec<f32>,
    /// `[T·N, act_dim]`: actions sent to the env.
    pub actions: Vec<f32>,
    /// `[T·N]`: `log π(u | input)` at collection time.
    pub logp: Vec<f32>,
    /// `[T·N]`: the env's training reward.
    pub env_reward: Vec<f32>,
    /// `[T·N]`: the mode-specific evaluation reward.
    pub eval_reward: Vec<f32>,
    /// `[T·N]`: the reward PPO optimises (set by the algorithm).
    pub rewards: Vec<f32>,
    /// `[T·N]`
    pub terminated: Vec<bool>,
    /// `[T·N]`: episode ended here (terminal or time limit).
    pub episode_end: Vec<bool>,
    /// `[T·N]`: the row's code was drawn off the learned skill distribution
    /// ([`LatentSource::sample`]).
    pub off_prior: Vec<bool>,
    /// `[T·N]`: the env's true mode.
    pub modes: Vec<usize>,
    /// `[T·N]`: each row's skill code, set by a trainer whose policy has
    /// codes (empty otherwise); read by [`crate::rl::PpoConfig::advantages_per_code`].
    pub codes: Vec<usize>,
    /// `[T·N, 2]`: the env's 2-D position after the step (NaN if it has none).
    pub positions: Vec<f32>,
    /// `[T·N]`: `V(input)`.
    pub values: Vec<f32>,
    /// `[T·N]`: `V(next input)`.
    pub next_values: Vec<f32>,
    /// `[T·N]`
    pub advantages: Vec<f32>,
    /// `[T·N]`: TD(λ) value targets.
    pub returns: Vec<f32>,
    /// Episodes that finished during the last collection.
    pub episodes: Vec<EpisodeStats>,
    cur_latent: Vec<f32>,
    cur_off_prior: Vec<bool>,
    running: Vec<(f32, f32, usize)>,
    started: bool,
    scratch_u: Vec<f32>,
    scratch_a: Vec<f32>,
    scratch_lp: Vec<f32>,
    scratch_in: Vec<f32>,
}

impl Rollout {
    /// A buffer for `n_envs × n_steps` steps.
    pub fn new(
        n_envs: usize,
        n_steps: usize,
        obs_dim: usize,
        act_dim: usize,
        latent_dim: usize,
    ) -> Self {
        let rows = n_envs * n_steps;
        let inp = obs_dim + latent_dim;
        Rollout {
            n_envs,
            n_steps,
            obs_dim,
            latent_dim,
            act_dim,
            obs: vec![0.0; rows * obs_dim],
            next_obs: vec![0.0; rows * obs_dim],
            inputs: vec![0.0; rows * inp],
            next_inputs: vec![0.0; rows * inp],
            latent: vec![0.0; rows * latent_dim],
            u: vec![0.0; rows * act_dim],
            actions: vec![0.0; rows * act_dim],
            logp: vec![0.0; rows],
            env_reward: vec![0.0; rows],
            eval_reward: vec![0.0; rows],
            rewards: vec![0.0; rows],
            terminated: vec![false; rows],
            episode_end: vec![false; rows],
            off_prior: vec![false; rows],
            modes: vec![0; rows],
            codes: Vec::new(),
            positions: vec![0.0; rows * 2],
            values: vec![0.0; rows],
            next_values: vec![0.0; rows],
            advantages: vec![0.0; rows],
            returns: vec![0.0; rows],
            episodes: Vec::new(),
            cur_latent: vec![0.0; n_envs * latent_dim],
            cur_off_prior: vec![false; n_envs],
            running: vec![(0.0, 0.0, 0); n_envs],
            started: false,
            scratch_u: vec![0.0; n_envs * act_dim],
            scratch_a: vec![0.0; n_envs * act_dim],
            scratch_lp: vec![0.0; n_envs],
            scratch_in: vec![0.0; n_envs * inp],
        }
    }

    /// Number of rows `T·N`.
    pub fn len(&self) -> usize {
        self.n_envs * self.n_steps
    }
    /// Whether the buffer has no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Width of the policy input.
    pub fn input_dim(&self) -> usize {
        self.obs_dim + self.latent_dim
    }

    /// The running episodes' codes and returns (what carries over between
    /// collections), for a checkpoint.
    pub fn state(&self) -> serde_json::Value {
        serde_json::json!({
            "cur_latent": self.cur_latent,
            "cur_off_prior": self.cur_off_prior,
            "running": self.running,
            "started": self.started,
        })
    }

    /// Restores a [`Rollout::state`].
    pub fn set_state(&mut self, s: &serde_json::Value) -> crate::Result<()> {
        let f = |k: &str| s.get(k).cloned().unwrap_or(serde_json::Value::Null);
        let bad = |e: serde_json::Error| crate::Error::config("rollout state", e.to_string());
        let cur: Vec<f32> = serde_json::from_value(f("cur_latent")).map_err(bad)?;
        let running: Vec<(f32, f32, usize)> = serde_json::from_value(f("running")).map_err(bad)?;
        if cur.len() != self.cur_latent.len() || running.len() != self.running.len() {
            return Err(crate::Error::config(
                "rollout state",
                "saved for another env count or latent width",
            ));
        }
        // Absent in resume points written before the field existed: no
        // code was drawn off the prior then.
        let off: Vec<bool> = match f("cur_off_prior") {
            serde_json::Value::Null => vec![false; self.cur_off_prior.len()],
            v => serde_json::from_value(v).map_err(bad)?,
        };
        if off.len() != self.cur_off_prior.len() {
            return Err(crate::Error::config(
                "rollout state",
                "saved for another env count",
            ));
        }
        self.cur_off_prior = off;
        self.started = serde_json::from_value(f("started")).map_err(bad)?;
        self.cur_latent = cur;
        self.running = running;
        Ok(())
    }

    /// Forgets the running episodes: the next collection resets every env.
    pub fn restart(&mut self) {
        self.started = false;
    }

    fn write_input(dst: &mut [f32], obs: &[f32], latent: &[f32], src: &dyn LatentSource) {
        let d = obs.len();
        dst[..d].copy_from_slice(obs);
        src.policy_code(latent, &mut dst[d..]);
    }

    /// Fills the buffer with `T` steps of every env. Episodes carry over
    /// between calls; the first call resets all envs.
    pub fn collect(
        &mut self,
        venv: &mut VecEnv,
        policy: &mut GaussianPolicy,
        latent: &mut dyn LatentSource,
        deterministic: bool,
        rng: &mut Rng,
    ) -> crate::Result<()> {
        let (n, d, ld, a) = (self.n_envs, self.obs_dim, self.latent_dim, self.act_dim);
        let inp = d + ld;
        assert_eq!(venv.len(), n, "rollout: env count");
        assert_eq!(venv.spec().obs_dim, d, "rollout: obs_dim");
        assert_eq!(latent.dim(), ld, "rollout: latent dim");
        if !self.started {
            venv.reset_all()?;
            for i in 0..n {
                self.cur_off_prior[i] =
                    latent.sample(i, rng, &mut self.cur_latent[i * ld..(i + 1) * ld]);
            }
            self.running.iter_mut().for_each(|r| *r = (0.0, 0.0, 0));
            self.started = true;
        }
        self.episodes.clear();
        for t in 0..self.n_steps {
            let base = t * n;
            for i in 0..n {
                let o = &venv.obs()[i * d..(i + 1) * d];
                let z = &self.cur_latent[i * ld..(i + 1) * ld];
                Self::write_input(&mut self.scratch_in[i * inp..(i + 1) * inp], o, z, latent);
                self.modes[base + i] = venv.env(i).mode();
            }
            self.obs[base * d..(base + n) * d].copy_from_slice(venv.obs());
            self.latent[base * ld..(base + n) * ld].copy_from_slice(&self.cur_latent);
            self.off_prior[base..base + n].copy_from_slice(&self.cur_off_prior);
            self.inputs[base * inp..(base + n) * inp].copy_from_slice(&self.scratch_in);
            policy.act(
                &self.scratch_in,
                n,
                deterministic,
                rng,
                &mut self.scratch_u,
                &mut self.scratch_a,
                &mut self.scratch_lp,
            );
            self.u[base * a..(base + n) * a].copy_from_slice(&self.scratch_u);
            self.actions[base * a..(base + n) * a].copy_from_slice(&self.scratch_a);
            self.logp[base..base + n].copy_from_slice(&self.scratch_lp);
            venv.step(&self.scratch_a)?;
            let goal = venv.final_goal_distances();
            for (i, r) in venv.results().iter().enumerate() {
                let row = base + i;
                self.env_reward[row] = r.reward;
                self.eval_reward[row] = r.eval_reward;
                self.terminated[row] = r.terminated;
                self.episode_end[row] = r.done();
                let run = &mut self.running[i];
                run.0 += r.reward;
                run.1 += r.eval_reward;
                run.2 += 1;
                if r.done() {
                    self.episodes.push(EpisodeStats {
                        env_return: run.0,
                        eval_return: run.1,
                        len: run.2,
                        mode: self.modes[row],
                        goal_distance: goal[i],
                    });
                    *run = (0.0, 0.0, 0);
                }
            }
            for (i, p) in venv.final_positions().iter().enumerate() {
                self.positions[(base + i) * 2..(base + i) * 2 + 2].copy_from_slice(p);
            }
            let fin = venv.final_obs();
            self.next_obs[base * d..(base + n) * d].copy_from_slice(fin);
            for i in 0..n {
                let row = base + i;
                let z = &self.cur_latent[i * ld..(i + 1) * ld];
                Self::write_input(
                    &mut self.next_inputs[row * inp..(row + 1) * inp],
                    &fin[i * d..(i + 1) * d],
                    z,
                    latent,
                );
                if self.episode_end[row] {
                    self.cur_off_prior[i] =
                        latent.sample(i, rng, &mut self.cur_latent[i * ld..(i + 1) * ld]);
                }
            }
        }
        Ok(())
    }

    /// Fills `values` and `next_values` with one batched pass of `value_net`.
    pub fn compute_values(&mut self, value_net: &Mlp, cache: &mut MlpCache) {
        let rows = self.len();
        let v = value_net.forward(&self.inputs, rows, cache);
        self.values.copy_from_slice(v);
        let v = value_net.forward(&self.next_inputs, rows, cache);
        self.next_values.copy_from_slice(v);
    }

    /// Fills `advantages` and `returns` from `rewards` and the values.
    pub fn compute_gae(&mut self, gamma: f32, lambda: f32) {
        super::ppo::gae::gae(
            &self.rewards,
            &self.values,
            &self.next_values,
            &self.terminated,
            &self.episode_end,
            self.n_envs,
            gamma,
            lambda,
            &mut self.advantages,
            &mut self.returns,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{Env, Trajectory2d, Trajectory2dConfig};
    use crate::rl::{LatentSpace, PolicyConfig, SkillPrior};
    use crate::rng::seeded;

    /// Straight-through codes: the policy's and the value's inputs hold the
    /// one-hot argmax of each episode's Gumbel-softmax sample, the latent
    /// rows the soft sample itself (what `p(c)`'s gradient needs); without
    /// the option both hold the soft sample.
    #[test]
    fn straight_through_codes_are_one_hot_in_the_inputs_only() {
        let (n, t, k) = (4, 30, 4);
        for hard in [false, true] {
            let envs = (0..n)
                .map(|_| {
                    Box::new(Trajectory2d::new(Trajectory2dConfig::default()).unwrap())
                        as Box<dyn Env>
                })
                .collect();
            let mut venv = VecEnv::new(envs, 3);
            let spec = venv.spec().clone();
            // τ = 1: soft samples far from one-hot.
            let mut latent = LatentSpace::new(SkillPrior::Gumbel, k, 1, 1.0);
            latent.straight_through = hard;
            let mut rng = seeded(2);
            let inp = spec.obs_dim + k + 1;
            let mut policy =
                GaussianPolicy::new(inp, spec.act_dim, &PolicyConfig::default(), &mut rng).unwrap();
            let mut ro = Rollout::new(n, t, spec.obs_dim, spec.act_dim, k + 1);
            ro.collect(&mut venv, &mut policy, &mut latent, false, &mut rng)
                .unwrap();
            let mut soft_rows = 0;
            for r in 0..n * t {
                let z = &ro.latent[r * (k + 1)..(r + 1) * (k + 1)];
                for x in [&ro.inputs, &ro.next_inputs] {
                    let seen = &x[r * inp + spec.obs_dim..(r + 1) * inp];
                    assert_eq!(seen[k], z[k], "ε is passed as it is");
                    if hard {
                        let j = latent.code_of(z);
                        assert!((0..k).all(|m| seen[m] == if m == j { 1.0 } else { 0.0 }));
                    } else {
                        assert_eq!(seen, z);
                    }
                }
                soft_rows += z[..k].iter().all(|&c| c < 0.99) as usize;
            }
            assert!(
                soft_rows > n * t / 2,
                "the latent rows keep the soft samples"
            );
        }
    }
}
