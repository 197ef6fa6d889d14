//! N environments stepped together, so the policy runs once per step on a
//! `[N, obs_dim]` batch. Finished episodes reset automatically; the final
//! observation of a finished episode is kept for bootstrapping.

use super::{Env, EnvSpec, StepResult};
use crate::error::Result;
use crate::rng::child_seed;

/// A batch of environments of one kind.
pub struct VecEnv {
    envs: Vec<Box<dyn Env>>,
    spec: EnvSpec,
    /// Current observations `[n, obs_dim]`.
    obs: Vec<f32>,
    /// Final observations of episodes that ended on the last step `[n, obs_dim]`
    /// (rows of envs that did not finish hold their current observation).
    final_obs: Vec<f32>,
    results: Vec<StepResult>,
    /// Position (see [`Env::position`]) after the last step, before any reset; NaN if none.
    final_pos: Vec<[f32; 2]>,
    /// Goal distance (see [`Env::goal_distance`]) after the last step, before any reset; NaN if none.
    final_goal: Vec<f32>,
    /// Mode forced at each env's next reset (`None`: drawn from the seed).
    pub reset_modes: Vec<Option<usize>>,
    seed: u64,
    episodes: Vec<u64>,
    /// Worker threads for stepping (1 = the calling thread only).
    pub threads: usize,
}

impl VecEnv {
    /// Wraps `envs` (all of one spec); nothing is reset until [`VecEnv::reset_all`].
    pub fn new(envs: Vec<Box<dyn Env>>, seed: u64) -> Self {
        assert!(!envs.is_empty(), "VecEnv needs at least one env");
        let spec = envs[0].spec().clone();
        let n = envs.len();
        VecEnv {
            obs: vec![0.0; n * spec.obs_dim],
            final_obs: vec![0.0; n * spec.obs_dim],
            results: vec![StepResult::default(); n],
            final_pos: vec![[f32::NAN; 2]; n],
            final_goal: vec![f32::NAN; n],
            reset_modes: vec![None; n],
            episodes: vec![0; n],
            envs,
            spec,
            seed,
            threads: 1,
        }
    }

    /// Number of envs.
    pub fn len(&self) -> usize {
        self.envs.len()
    }
    /// Always false (a VecEnv holds at least one env).
    pub fn is_empty(&self) -> bool {
        false
    }
    /// The shared spec.
    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    /// Current observations `[n, obs_dim]`.
    pub fn obs(&self) -> &[f32] {
        &self.obs
    }
    /// See the field doc.
    pub fn final_obs(&self) -> &[f32] {
        &self.final_obs
    }
    /// Positions after the last step, before auto-resets `[n]`.
    pub fn final_positions(&self) -> &[[f32; 2]] {
        &self.final_pos
    }
    /// The results of the last step `[n]` (what [`VecEnv::step`] returned).
    pub fn results(&self) -> &[StepResult] {
        &self.results
    }
    /// Goal distances after the last step, before auto-resets `[n]` (NaN
    /// for envs without a goal).
    pub fn final_goal_distances(&self) -> &[f32] {
        &self.final_goal
    }
    /// The env at `i` (for its mode or position).
    pub fn env(&self, i: usize) -> &dyn Env {
        self.envs[i].as_ref()
    }

    /// Every env's running episode, the current observations and the
    /// episode counters that seed the next resets (see [`Env::state`]).
    pub fn state(&self) -> crate::Result<serde_json::Value> {
        let envs = self
            .envs
            .iter()
            .map(|e| {
                e.state().ok_or_else(|| crate::Error::Env {
                    env: self.spec.id.clone(),
                    why: "this env cannot save its state, so the run cannot be checkpointed for resuming".into(),
                })
            })
            .collect::<crate::Result<Vec<_>>>()?;
        Ok(serde_json::json!({ "obs": self.obs, "episodes": self.episodes, "envs": envs }))
    }

    /// Restores a [`VecEnv::state`].
    pub fn set_state(&mut self, s: &serde_json::Value) -> crate::Result<()> {
        let id = self.spec.id.clone();
        let obs: Vec<f32> = super::state_field(&id, s, "obs")?;
        let episodes: Vec<u64> = super::state_field(&id, s, "episodes")?;
        let envs: Vec<serde_json::Value> = super::state_field(&id, s, "envs")?;
        if obs.len() != self.obs.len()
            || episodes.len() != self.envs.len()
            || envs.len() != self.envs.len()
        {
            return Err(crate::Error::Env {
                env: id,
                why: format!(
                    "saved state is for another number of envs (this run has {})",
                    self.envs.len()
                ),
            });
        }
        for (e, st) in self.envs.iter_mut().zip(&envs) {
            e.set_state(st)?;
        }
        self.obs = obs;
        self.episodes = episodes;
        Ok(())
    }

    fn next_seed(seed: u64, i: usize, episodes: &mut u64) -> u64 {
        *episodes += 1;
        child_seed(seed, ((i as u64) << 32) | *episodes)
    }

    /// Resets every env (with `reset_modes`).
    pub fn reset_all(&mut self) -> Result<()> {
        let d = self.spec.obs_dim;
        for (i, env) in self.envs.iter_mut().enumerate() {
            let s = Self::next_seed(self.seed, i, &mut self.episodes[i]);
            env.reset(s, self.reset_modes[i], &mut self.obs[i * d..(i + 1) * d]);
        }
        self.take_error()
    }

    /// The first error an env met (see [`Env::take_error`]).
    fn take_error(&mut self) -> Result<()> {
        match self.envs.iter_mut().find_map(|e| e.take_error()) {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// Steps every env with `actions: [n, act_dim]`; envs whose episode ended
    /// are reset (their last observation goes to `final_obs`).
    pub fn step(&mut self, actions: &[f32]) -> Result<&[StepResult]> {
        let (d, a) = (self.spec.obs_dim, self.spec.act_dim);
        assert_eq!(
            actions.len(),
            self.envs.len() * a,
            "actions: [n_envs, act_dim]"
        );
        let seed = self.seed;
        let chunk = self.envs.len().div_ceil(self.threads.max(1));
        let work = |base: usize,
                    envs: &mut [Box<dyn Env>],
                    obs: &mut [f32],
                    fin: &mut [f32],
                    fpos: &mut [[f32; 2]],
                    fgoal: &mut [f32],
                    res: &mut [StepResult],
                    eps: &mut [u64],
                    modes: &[Option<usize>]| {
            for j in 0..envs.len() {
                let o = &mut obs[j * d..(j + 1) * d];
                let r = envs[j].step(&actions[(base + j) * a..(base + j + 1) * a], o);
                fin[j * d..(j + 1) * d].copy_from_slice(o);
                fpos[j] = envs[j].position().unwrap_or([f32::NAN; 2]);
                fgoal[j] = envs[j].goal_distance().map_or(f32::NAN, |x| x as f32);
                if r.done() {
                    let s = Self::next_seed(seed, base + j, &mut eps[j]);
                    envs[j].reset(s, modes[j], o);
                }
                res[j] = r;
            }
        };
        if self.threads <= 1 {
            work(
                0,
                &mut self.envs,
                &mut self.obs,
                &mut self.final_obs,
                &mut self.final_pos,
                &mut self.final_goal,
                &mut self.results,
                &mut self.episodes,
                &self.reset_modes,
            );
        } else {
            crate::par::scope(self.threads, |s| {
                let parts = self
                    .envs
                    .chunks_mut(chunk)
                    .zip(self.obs.chunks_mut(chunk * d))
                    .zip(self.final_obs.chunks_mut(chunk * d))
                    .zip(self.final_pos.chunks_mut(chunk))
                    .zip(self.final_goal.chunks_mut(chunk))
                    .zip(self.results.chunks_mut(chunk))
                    .zip(self.episodes.chunks_mut(chunk))
                    .zip(self.reset_modes.chunks(chunk))
                    .enumerate();
                for (ci, (((((((e, o), f), fp), fg), r), ep), m)) in parts {
                    let work = &work;
                    s.spawn(move || work(ci * chunk, e, o, f, fp, fg, r, ep, m));
                }
            });
        }
        self.take_error()?;
        Ok(&self.results)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{Trajectory2d, Trajectory2dConfig};

    fn make(n: usize) -> VecEnv {
        let envs = (0..n)
            .map(|_| {
                Box::new(Trajectory2d::new(Trajectory2dConfig::default()).unwrap()) as Box<dyn Env>
            })
            .collect();
        VecEnv::new(envs, 7)
    }

    #[test]
    fn threads_give_the_same_result_and_episodes_reset() {
        let mut a = make(5);
        let mut b = make(5);
        b.threads = 2;
        a.reset_all().unwrap();
        b.reset_all().unwrap();
        let act: Vec<f32> = (0..10).map(|i| (i as f32 * 0.7).sin()).collect();
        let mut dones = 0;
        for _ in 0..60 {
            let ra = a.step(&act).unwrap().to_vec();
            let rb = b.step(&act).unwrap().to_vec();
            assert_eq!(ra, rb);
            assert_eq!(a.obs(), b.obs());
            dones += ra.iter().filter(|r| r.done()).count();
        }
        assert_eq!(dones, 5);
        // after the reset the observation is the start again, the final one is kept
        assert!(a.obs().iter().all(|&x| x == 0.0));
        assert!(a.final_obs().iter().any(|&x| x != 0.0));
    }

    /// The 2D task with a goal: its distance from the origin.
    struct FromOrigin(Trajectory2d);

    impl Env for FromOrigin {
        fn spec(&self) -> &EnvSpec {
            self.0.spec()
        }
        fn reset(&mut self, seed: u64, mode: Option<usize>, obs: &mut [f32]) -> usize {
            self.0.reset(seed, mode, obs)
        }
        fn step(&mut self, action: &[f32], obs: &mut [f32]) -> StepResult {
            self.0.step(action, obs)
        }
        fn mode(&self) -> usize {
            self.0.mode()
        }
        fn position(&self) -> Option<[f32; 2]> {
            self.0.position()
        }
        fn goal_distance(&self) -> Option<f64> {
            self.position().map(|p| f64::from(p[0].hypot(p[1])))
        }
    }

    /// A finished episode's goal distance is the env's before the reset (the
    /// rollout's episode records carry it); envs without a goal give NaN.
    #[test]
    fn the_final_goal_distance_is_taken_before_the_reset() {
        let envs = (0..3)
            .map(|_| {
                let e = Trajectory2d::new(Trajectory2dConfig::default()).unwrap();
                Box::new(FromOrigin(e)) as Box<dyn Env>
            })
            .collect();
        let mut v = VecEnv::new(envs, 7);
        v.reset_all().unwrap();
        let act = [0.3f32, -0.2, 0.1, 0.2, -0.3, 0.0];
        let mut ended = 0;
        for _ in 0..60 {
            let done: Vec<bool> = v.step(&act).unwrap().iter().map(|r| r.done()).collect();
            for (i, d) in done.into_iter().enumerate() {
                let p = v.final_positions()[i];
                assert_eq!(v.final_goal_distances()[i], p[0].hypot(p[1]));
                if d {
                    ended += 1;
                    // the reset put the agent back at the origin, the distance is the old one
                    assert!(
                        v.final_goal_distances()[i] > 0.5,
                        "{:?}",
                        v.final_goal_distances()
                    );
                    assert_eq!(v.env(i).goal_distance(), Some(0.0));
                }
            }
        }
        assert_eq!(ended, 3);
        let mut plain = make(2);
        plain.reset_all().unwrap();
        plain.step(&[0.0; 4]).unwrap();
        assert!(plain.final_goal_distances().iter().all(|x| x.is_nan()));
    }
}
