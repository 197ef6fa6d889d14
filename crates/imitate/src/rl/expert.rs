//! Per-mode expert policies trained with PPO on a mode's own reward, stored on
//! disk and replayed as the demonstrators of an env without a scripted expert
//! (the MuJoCo tasks).
//!
//! Files: `DIR/mode-K.safetensors` (policy and value tensors) beside
//! `DIR/mode-K.json` ([`ExpertRecord`]: env spec, policy shape, the figures of
//! its final evaluation). Demonstrations act as the authors' do: the
//! deterministic action `tanh(mean)` plus `N(0, noise_std²)` noise, clipped.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use std::sync::{Arc, Mutex};

use super::normalize::{NormalizedEnv, ObsNormalizer};
use super::policy::{GaussianPolicy, PolicyConfig};
use super::ppo::{Ppo, PpoConfig};
use super::sanity::TaskRewardProgress;
use crate::data::build::{mean_of, ExpertEpisode};
use crate::env::{Env, EnvSpec, Expert};
use crate::error::{Error, Result};
use crate::nn::{MlpCache, TensorStore};
use crate::rng::{child_seed, normal, seeded, Rng};

/// The RL algorithm that trains an expert.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExpertAlgo {
    /// PPO on `n_envs` envs (resumable).
    #[default]
    Ppo,
    /// SAC on one env ([`super::sac`]), the authors' choice.
    Sac,
}

/// How to train one expert.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExpertConfig {
    /// Which algorithm trains it.
    pub algo: ExpertAlgo,
    /// SAC settings (with `algo = "sac"`).
    pub sac: super::sac::SacConfig,
    /// PPO settings (defaults: common MuJoCo PPO settings, not the
    /// imitation defaults: 16 envs × 256 steps, 10 epochs of 32 minibatches,
    /// lr 3e-4, no KL schedule).
    pub ppo: PpoConfig,
    /// Env steps of training.
    pub total_env_steps: usize,
    /// Episodes of the final deterministic evaluation.
    pub eval_episodes: usize,
    /// Multiplier of the reward PPO sees (value targets of locomotion returns
    /// are in the hundreds otherwise).
    pub reward_scale: f32,
    /// Normalise observations by running statistics (frozen and stored with
    /// the expert); needed where observation scales differ widely (Humanoid).
    pub normalize_obs: bool,
    /// Write the resume point `mode-K.resume.safetensors` every this many
    /// iterations (0: never); `imitate expert --resume` continues from it.
    pub resume_every: usize,
    /// Standard deviation of Gaussian noise added to every action while
    /// training, after the policy's own sampling, then clipped to ±1 (see
    /// [`super::action_noise`]): set it to the demonstrations' noise
    /// ([`EXPERT_NOISE`]) so the expert does not fall under it. 0: none.
    /// (With PPO on Walker2d forward it did not help: the README's expert
    /// section has the figures.)
    pub action_noise: f32,
    /// Start from the finished PPO expert of this mode in the same folder
    /// (its policy, value network and observation normaliser; not its
    /// optimiser state or step count) instead of fresh weights. Why: a
    /// curriculum. Pusher's far goals lie on the lines from the object
    /// through its middle goals, which PPO reaches from scratch and the far
    /// ones not.
    pub init_mode: Option<usize>,
    /// Give the expert `x − x₀`, the root's offset from where the episode
    /// began, as one more input beyond the env's observation (a privileged
    /// input, [`super::privileged`]; the demonstrations it makes record the
    /// env's own observation). Why: the locomotion observation leaves x
    /// out, so a balance expert cannot see the drift `balance_anchor` costs.
    pub privileged_x_offset: bool,
}

impl ExpertConfig {
    /// Checks ranges: PPO's, `total_env_steps` and `eval_episodes` ≥ 1, a positive reward scale.
    pub fn validate(&self) -> Result<()> {
        self.ppo.validate()?;
        if self.algo == ExpertAlgo::Sac {
            self.sac.validate()?;
            for (key, set) in [
                ("normalize_obs", self.normalize_obs),
                ("init_mode", self.init_mode.is_some()),
            ] {
                if set {
                    return Err(Error::config(
                        key,
                        "not implemented for SAC experts (train with algo = \"ppo\", or without it)",
                    ));
                }
            }
        }
        crate::error::at_least("total_env_steps", self.total_env_steps, 1)?;
        crate::error::at_least("eval_episodes", self.eval_episodes, 1)?;
        if !(0.0..=1.0).contains(&self.action_noise) {
            return Err(Error::config(
                "action_noise",
                format!("{} is not in [0, 1]", self.action_noise),
            ));
        }
        crate::error::positive("reward_scale", self.reward_scale as f64)
    }
}

impl Default for ExpertConfig {
    fn default() -> Self {
        ExpertConfig {
            algo: ExpertAlgo::Ppo,
            sac: super::sac::SacConfig::default(),
            ppo: PpoConfig {
                n_envs: 16,
                n_steps: 256,
                epochs: 10,
                minibatches: 32,
                surrogate_coef: 1.0,
                value_coef: 0.5,
                max_grad_norm: 0.5,
                policy_lr: 3e-4,
                value_lr: 3e-4,
                kl_schedule: super::ppo::KlSchedule {
                    enabled: false,
                    ..Default::default()
                },
                ..PpoConfig::default()
            },
            total_env_steps: 500_000,
            eval_episodes: 20,
            reward_scale: 1.0,
            normalize_obs: false,
            resume_every: 20,
            action_noise: 0.0,
            init_mode: None,
            privileged_x_offset: false,
        }
    }
}

/// How a stored expert's policy input is made from what the env shows:
/// the observation, its privileged inputs if it was trained with them, then
/// the frozen normaliser if it was trained with one.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ExpertInput {
    /// Append [`super::privileged::privileged_inputs`].
    pub privileged: bool,
    /// Normalise the whole input (privileged inputs included) by these statistics.
    pub norm: Option<ObsNormalizer>,
}

impl ExpertInput {
    /// The input of an expert trained with `config` and normaliser `norm`.
    pub fn of(config: &ExpertConfig, norm: Option<ObsNormalizer>) -> Self {
        ExpertInput {
            privileged: config.privileged_x_offset,
            norm,
        }
    }

    /// The policy's input width for an env observation of width `obs_dim`.
    pub fn width(&self, obs_dim: usize) -> usize {
        obs_dim
            + if self.privileged {
                super::privileged::PRIVILEGED_INPUTS
            } else {
                0
            }
    }

    /// `[obs, privileged inputs of env]`, normalised -> `out`.
    pub fn build(&self, env: &dyn Env, obs: &[f32], out: &mut Vec<f32>) {
        out.clear();
        out.extend_from_slice(obs);
        if self.privileged {
            out.extend_from_slice(&super::privileged::privileged_inputs(env));
        }
        if let Some(n) = &self.norm {
            n.apply(out);
        }
    }
}

/// What `mode-K.json` holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExpertRecord {
    /// The env the expert was trained on (id and parameters).
    pub env: EnvSpec,
    /// The mode it demonstrates.
    pub mode: usize,
    /// Policy shape, to rebuild it before loading the tensors.
    pub policy: PolicyConfig,
    /// The training settings.
    pub config: ExpertConfig,
    /// Seed of the training.
    pub seed: u64,
    /// Wall time of the training, seconds.
    pub train_seconds: f64,
    /// Deterministic evaluation: mean episode return of the mode's reward.
    pub eval_return: f64,
    /// Deterministic evaluation: mean episode length.
    pub eval_length: f64,
    /// Deterministic evaluation: mean final distance to the goal, where the env has one.
    pub eval_final_goal_distance: Option<f64>,
    /// Deterministic evaluation: mean final [`Env::position`] (Walker2d: torso
    /// x and height; Humanoid: x, y), where the env has one.
    #[serde(default)]
    pub eval_final_position: Option<[f64; 2]>,
    /// The frozen observation normaliser the policy expects, if it was trained with one.
    #[serde(default)]
    pub obs_norm: Option<ObsNormalizer>,
    /// Mean per-step evaluation reward of the last training iterations.
    pub train_eval_reward_per_step: f32,
}

/// What [`evaluate_policy`] measures (means over episodes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolicyEval {
    /// Return of the mode's evaluation reward.
    pub ret: f64,
    /// Episode length.
    pub len: f64,
    /// Final goal distance, where the env has goals.
    pub goal_distance: Option<f64>,
    /// Final position, where the env has one.
    pub position: Option<[f64; 2]>,
    /// Fraction of episodes that ran to the time limit (none ended by a fall).
    pub survival: f64,
    /// Mean over episodes of the x displacement per second (m/s), where the
    /// env has a position and physical time (locomotion: forward speed).
    pub mean_vx: Option<f64>,
    /// Mean over episodes of |x at the end − x at the start| (balance: drift).
    pub x_drift: Option<f64>,
}

/// Deterministic evaluation of a policy in `mode` (its inputs made by `input`).
pub fn evaluate_policy(
    env: &mut dyn Env,
    policy: &mut GaussianPolicy,
    input: &ExpertInput,
    mode: usize,
    episodes: usize,
    seed: u64,
) -> PolicyEval {
    evaluate_policy_noisy(env, policy, input, mode, episodes, seed, 0.0)
}

/// [`evaluate_policy`] acting as the demonstrations do when `noise > 0`:
/// `clip(tanh(mean) + N(0, noise²), ±1)`, the authors' expert noise
/// ([`EXPERT_NOISE`]), so that what the imitator will see is measured.
pub fn evaluate_policy_noisy(
    env: &mut dyn Env,
    policy: &mut GaussianPolicy,
    input: &ExpertInput,
    mode: usize,
    episodes: usize,
    seed: u64,
    noise: f32,
) -> PolicyEval {
    let spec = env.spec().clone();
    let mut obs = vec![0.0; spec.obs_dim];
    let mut next = vec![0.0; spec.obs_dim];
    let (mut u, mut a, mut lp) = (vec![0.0; spec.act_dim], vec![0.0; spec.act_dim], [0.0]);
    let mut x = Vec::with_capacity(input.width(spec.obs_dim));
    let mut rng = seeded(seed);
    let (mut ret, mut len) = (0.0, 0.0);
    let mut pos = Some([0.0f64; 2]);
    let mut measured = Vec::with_capacity(episodes);
    let mut cache = crate::nn::MlpCache::default();
    for e in 0..episodes {
        env.reset(child_seed(seed, e as u64), Some(mode), &mut obs);
        let x0 = ExpertEpisode::start_x(env);
        let mut steps = 0usize;
        let last = loop {
            input.build(env, &obs, &mut x);
            if noise > 0.0 {
                // [1, obs] -> [1, act], then the demonstrations' noise
                let mean = policy.net.forward(&x, 1, &mut cache);
                for (a, m) in a.iter_mut().zip(mean) {
                    *a = demo_noise(crate::nn::fast_tanh(*m), noise, &mut rng);
                }
            } else {
                policy.act(&x, 1, true, &mut rng, &mut u, &mut a, &mut lp);
            }
            let r = env.step(&a, &mut next);
            ret += f64::from(r.eval_reward);
            len += 1.0;
            steps += 1;
            std::mem::swap(&mut obs, &mut next);
            if r.done() {
                break r;
            }
        };
        measured.push(ExpertEpisode::measure(env, x0, steps, last.terminated));
        pos = match (pos, env.position()) {
            (Some(p), Some(q)) => Some([p[0] + f64::from(q[0]), p[1] + f64::from(q[1])]),
            _ => None,
        };
    }
    let n = episodes.max(1) as f64;
    PolicyEval {
        ret: ret / n,
        len: len / n,
        goal_distance: mean_of(&measured, |e| e.goal_distance),
        position: pos.map(|p| [p[0] / n, p[1] / n]),
        survival: measured.iter().filter(|e| e.survived).count() as f64 / n,
        mean_vx: mean_of(&measured, |e| e.vx),
        x_drift: mean_of(&measured, |e| e.drift),
    }
}

/// Trains the expert of `mode`, evaluates it and writes its two files into
/// `dir` (refusing to overwrite them unless `force`).
pub fn train_expert(
    make_env: &dyn Fn() -> Result<Box<dyn Env>>,
    mode: usize,
    config: &ExpertConfig,
    seed: u64,
    dir: &Path,
    force: bool,
    on_iter: &mut dyn FnMut(&TaskRewardProgress),
) -> Result<ExpertRecord> {
    let (weights, record) = expert_paths(dir, mode);
    for p in [&weights, &record] {
        if p.exists() && !force {
            return Err(Error::Exists(p.clone()));
        }
    }
    Training {
        make_env,
        mode,
        config,
        seed,
        dir,
        from: None,
    }
    .run(on_iter)
}

/// One expert training: what is trained, where it goes, and the resume
/// point it continues from, if any.
struct Training<'a> {
    make_env: &'a dyn Fn() -> Result<Box<dyn Env>>,
    mode: usize,
    config: &'a ExpertConfig,
    seed: u64,
    dir: &'a Path,
    from: Option<&'a TensorStore>,
}

impl Training<'_> {
    /// Trains (or continues) with the algorithm the config names.
    fn run(&self, on_iter: &mut dyn FnMut(&TaskRewardProgress)) -> Result<ExpertRecord> {
        match self.config.algo {
            ExpertAlgo::Ppo => train_ppo_expert(self, on_iter),
            ExpertAlgo::Sac => train_sac_expert(self, on_iter),
        }
    }

    /// An env to learn in: the task's, with the privileged inputs appended
    /// to its observation if the config asks for them.
    fn env(&self) -> Result<Box<dyn Env>> {
        let env = (self.make_env)()?;
        Ok(match self.config.privileged_x_offset {
            true => Box::new(super::privileged::PrivilegedEnv::new(env)?),
            false => env,
        })
    }

    /// Checks the settings, makes the folder, and gives the seconds trained
    /// before this run (from the resume point) and where the points go.
    fn start(&self) -> Result<(f64, PathBuf)> {
        let c = self.config;
        c.validate()?;
        if c.reward_scale.is_nan() || c.reward_scale <= 0.0 || c.eval_episodes == 0 {
            return Err(Error::config(
                "expert",
                "reward_scale must be positive and eval_episodes at least 1",
            ));
        }
        let seconds0 = match self.from {
            Some(st) => st.get_json("expert.train_seconds")?,
            None => 0.0,
        };
        std::fs::create_dir_all(self.dir).map_err(|e| Error::io(self.dir, e))?;
        Ok((seconds0, resume_path(self.dir, self.mode)))
    }

    /// Records a finished training: evaluates `policy` deterministically
    /// and writes the expert. `recent`: the mean per-step evaluation reward
    /// of each training report.
    fn finish(
        &self,
        train_seconds: f64,
        recent: &[f32],
        policy: &mut GaussianPolicy,
        policy_cfg: PolicyConfig,
        norm: Option<ObsNormalizer>,
        store: TensorStore,
    ) -> Result<ExpertRecord> {
        // The task's own env, the expert's input made as it will be where it acts.
        let mut eval_env = (self.make_env)()?;
        let c = self.config;
        let ev = evaluate_policy(
            eval_env.as_mut(),
            policy,
            &ExpertInput::of(c, norm.clone()),
            self.mode,
            c.eval_episodes,
            child_seed(self.seed, 77),
        );
        let tail = &recent[recent.len().saturating_sub(5)..];
        let rec = ExpertRecord {
            env: eval_env.spec().clone(),
            mode: self.mode,
            policy: policy_cfg,
            config: c.clone(),
            seed: self.seed,
            train_seconds,
            eval_return: ev.ret,
            eval_length: ev.len,
            eval_final_goal_distance: ev.goal_distance,
            eval_final_position: ev.position,
            obs_norm: norm,
            train_eval_reward_per_step: tail.iter().sum::<f32>() / tail.len().max(1) as f32,
        };
        write_expert(self.dir, store, &rec)?;
        // Trained: the resume point would only mislead.
        remove_if_there(&resume_path(self.dir, self.mode))?;
        Ok(rec)
    }

    /// What every resume point of an expert training carries besides the
    /// learner's state: the settings, the seed and the seconds trained so far.
    fn stamp(&self, st: &mut TensorStore, seconds: f64) {
        st.put_json(
            "expert.config",
            serde_json::to_value(self.config).expect("config serialises"),
        );
        st.put_json("expert.seed", serde_json::json!(self.seed));
        st.put_json("expert.train_seconds", serde_json::json!(seconds));
    }
}

/// [`train_expert`] with SAC: one env, stored as the actor's mean network;
/// small resume points (`sac.resume_every`), the replay buffer in a file of
/// its own only with `sac.keep_replay`, see [`super::sac::SacResume`].
fn train_sac_expert(
    run: &Training,
    on_iter: &mut dyn FnMut(&TaskRewardProgress),
) -> Result<ExpertRecord> {
    let t = Instant::now();
    let (seconds0, point) = run.start()?;
    let (config, mode) = (run.config, run.mode);
    let replay_file = replay_path(run.dir, mode);
    if run.from.is_none() {
        remove_if_there(&replay_file)?;
    }
    let mut write = |mut st: TensorStore| -> Result<()> {
        run.stamp(&mut st, seconds0 + t.elapsed().as_secs_f64());
        st.save(&point)
    };
    let mut env = noisy(run.env()?, config.action_noise);
    let max_steps = env.spec().max_steps.max(1) as f64;
    let mut recent = Vec::new();
    let sac = super::sac::train_sac(
        env.as_mut(),
        mode,
        &config.sac,
        config.total_env_steps,
        run.seed,
        config.reward_scale,
        &mut |p| {
            let per_step = (p.mean_return / max_steps) as f32;
            recent.push(per_step);
            on_iter(&TaskRewardProgress {
                iteration: p.env_steps.div_ceil(1000) - 1,
                env_steps: p.env_steps,
                mean_eval_reward: per_step,
                ppo: Default::default(),
                sac: Some(p.stats),
            });
        },
        Some(super::sac::SacResume {
            from: run.from,
            write: &mut write,
            replay_file: Some(&replay_file),
        }),
    )?;
    let train_seconds = seconds0 + t.elapsed().as_secs_f64();
    let (mut policy, policy_cfg) = sac.to_policy(&mut seeded(0))?;
    let mut store = TensorStore::default();
    policy.save_into(&mut store);
    let rec = run.finish(train_seconds, &recent, &mut policy, policy_cfg, None, store)?;
    remove_if_there(&replay_file)?;
    Ok(rec)
}

fn remove_if_there(path: &Path) -> Result<()> {
    if path.exists() {
        std::fs::remove_file(path).map_err(|e| Error::io(path, e))?;
    }
    Ok(())
}

/// `env` with [`ExpertConfig::action_noise`] on its actions, if any.
fn noisy(env: Box<dyn Env>, std: f32) -> Box<dyn Env> {
    if std > 0.0 {
        Box::new(super::action_noise::ActionNoiseEnv::new(env, std))
    } else {
        env
    }
}

/// Where the resume point of `mode`'s training lives: `DIR/mode-K.resume.safetensors`.
pub fn resume_path(dir: &Path, mode: usize) -> PathBuf {
    dir.join(format!("mode-{mode}.resume.safetensors"))
}

/// Where SAC keeps its replay buffer beside the resume point
/// (`sac.keep_replay`): `DIR/mode-K.replay.bin`, too large to commit.
pub fn replay_path(dir: &Path, mode: usize) -> PathBuf {
    dir.join(format!("mode-{mode}.replay.bin"))
}

/// The settings `--resume` may change: the threads (results do not depend
/// on them), how SAC gets its replay buffer back (refilled, or from its
/// file), and the budget: neither PPO nor SAC looks at it before the end,
/// so a longer one continues the same training (SAC's buffer holds
/// min(`sac.buffer`, budget) rows, so below `sac.buffer` it grows, and a
/// kept buffer file of the old size is refused). And SAC's product
/// precision, so that a training started with bf16 products continues on a
/// machine without them (at f32: the same weights, products rounded
/// differently from then on).
pub const RESUME_SETTINGS: [&str; 5] = [
    "sac.threads",
    "sac.matmul",
    "sac.refill_steps",
    "sac.keep_replay",
    "total_env_steps",
];

/// Continues the interrupted training of `mode`'s expert in `dir` from its
/// resume point, with the settings and seed it was started with but for
/// `changes` (`KEY=VALUE`, only keys of [`RESUME_SETTINGS`]); a PPO training
/// ends bit for bit as the uninterrupted one would have.
pub fn resume_expert(
    make_env: &dyn Fn() -> Result<Box<dyn Env>>,
    mode: usize,
    dir: &Path,
    changes: &[String],
    on_iter: &mut dyn FnMut(&TaskRewardProgress),
) -> Result<ExpertRecord> {
    for c in changes {
        let (key, _) = crate::experiment::overrides::parse_assignment(c)?;
        if !RESUME_SETTINGS.contains(&key.as_str()) {
            return Err(Error::config(
                "resume",
                format!(
                    "`{key}` cannot change on a resume (the training continues with the settings it started with); these can: {}",
                    RESUME_SETTINGS.join(", ")
                ),
            ));
        }
    }
    let p = resume_path(dir, mode);
    if !p.exists() {
        return Err(Error::config(
            "resume",
            format!(
                "{} does not exist: no interrupted training of mode {mode} to continue",
                p.display()
            ),
        ));
    }
    let st = TensorStore::load(&p)?;
    let stored: ExpertConfig = st.get_json("expert.config")?;
    let config = crate::experiment::overrides::apply(&stored, changes)?;
    let seed: u64 = st.get_json("expert.seed")?;
    Training {
        make_env,
        mode,
        config: &config,
        seed,
        dir,
        from: Some(&st),
    }
    .run(on_iter)
}

/// [`train_expert`] with PPO on parallel envs (observation normalisation
/// if the config asks), resume points every `resume_every` iterations.
fn train_ppo_expert(
    run: &Training,
    on_iter: &mut dyn FnMut(&TaskRewardProgress),
) -> Result<ExpertRecord> {
    let t = Instant::now();
    let (seconds0, point) = run.start()?;
    let config = run.config;
    let spec = run.env()?.spec().clone();
    let obs_dim = spec.obs_dim;
    let norm = config
        .normalize_obs
        .then(|| Arc::new(Mutex::new(ObsNormalizer::new(obs_dim, 10.0))));
    // A warm start only where the training begins (a resume has its own weights).
    let init = match (run.from, config.init_mode) {
        (None, Some(m)) => {
            let (st, saved) = warm_start(run.dir, &spec, m, config)?;
            if let (Some(n), Some(saved)) = (&norm, saved) {
                *n.lock().expect("normaliser lock") = saved;
            }
            Some(st)
        }
        _ => None,
    };
    let mut recent: Vec<f32> = match run.from {
        Some(st) => {
            if let Some(n) = &norm {
                let saved: ObsNormalizer = st.get_json("expert.obs_norm")?;
                if saved.mean.len() != obs_dim {
                    return Err(Error::config(
                        "resume",
                        "the saved normaliser is for another observation width",
                    ));
                }
                *n.lock().expect("normaliser lock") = saved;
            }
            st.get_json("expert.recent")?
        }
        None => Vec::new(),
    };
    let learning_env = || -> Result<Box<dyn Env>> {
        let env = noisy(run.env()?, config.action_noise);
        Ok(match &norm {
            Some(n) => Box::new(NormalizedEnv::new(env, n.clone(), true)),
            None => env,
        })
    };
    let iterations = config
        .total_env_steps
        .div_ceil(config.ppo.batch_size())
        .max(1);
    let recent_cell = std::cell::RefCell::new(std::mem::take(&mut recent));
    let mut write = |mut st: TensorStore, _it: usize| -> Result<()> {
        run.stamp(&mut st, seconds0 + t.elapsed().as_secs_f64());
        st.put_json("expert.recent", serde_json::json!(*recent_cell.borrow()));
        if let Some(n) = &norm {
            st.put_json(
                "expert.obs_norm",
                serde_json::to_value(&*n.lock().expect("normaliser lock")).expect("serialises"),
            );
        }
        st.save(&point)
    };
    let mut ppo = super::sanity::train_on_task_reward_from(
        &learning_env,
        run.mode,
        config.ppo.clone(),
        iterations,
        run.seed,
        config.reward_scale,
        &mut |p| {
            recent_cell.borrow_mut().push(p.mean_eval_reward);
            on_iter(p);
        },
        Some(super::sanity::Resume {
            every: config.resume_every,
            from: run.from,
            init: init.as_ref(),
            write: &mut write,
        }),
    )?;
    let recent = recent_cell.into_inner();
    let train_seconds = seconds0 + t.elapsed().as_secs_f64();
    let norm = norm.map(|n| n.lock().expect("normaliser lock").clone());
    let mut store = TensorStore::default();
    ppo.save_into(&mut store);
    run.finish(
        train_seconds,
        &recent,
        &mut ppo.policy,
        config.ppo.policy.clone(),
        norm,
        store,
    )
}

/// The record of `dir/mode-K.*` with the paths of its weights and record,
/// refused if it was made for another env, other parameters or another mode.
fn read_checked(
    dir: &Path,
    spec: &EnvSpec,
    mode: usize,
) -> Result<(ExpertRecord, PathBuf, PathBuf)> {
    let rec = read_record(dir, mode)?;
    let (weights, path) = expert_paths(dir, mode);
    if rec.env.id != spec.id
        || !crate::env::same_dynamics(&rec.env.params, &spec.params)
        || rec.mode != mode
    {
        return Err(Error::EnvMismatch {
            path,
            expected: format!("{} mode {mode} with params {}", spec.id, spec.params),
            found: format!(
                "{} mode {} with params {}",
                rec.env.id, rec.mode, rec.env.params
            ),
        });
    }
    Ok((rec, weights, path))
}

/// The weights and normaliser of the finished PPO expert `dir/mode-M.*` to
/// start a training of `config` from: refused if it was made for another
/// env or parameters, by SAC, or with normalisation where `config` has none
/// (or the other way round). Network shapes are checked as they load.
fn warm_start(
    dir: &Path,
    spec: &EnvSpec,
    mode: usize,
    config: &ExpertConfig,
) -> Result<(TensorStore, Option<ObsNormalizer>)> {
    let (rec, weights, path) = read_checked(dir, spec, mode)?;
    let refuse = |why: &str| {
        Err(Error::config(
            "init_mode",
            format!("{}: {why}", path.display()),
        ))
    };
    if rec.config.algo != ExpertAlgo::Ppo {
        return refuse("trained by SAC; a warm start takes a PPO expert");
    }
    if rec.config.privileged_x_offset != config.privileged_x_offset {
        return refuse("its privileged input (privileged_x_offset) differs from this training's");
    }
    if rec.obs_norm.is_some() != config.normalize_obs {
        return refuse(
            "its observation normalisation (normalize_obs) differs from this training's",
        );
    }
    Ok((TensorStore::load(&weights)?, rec.obs_norm))
}

/// Writes an expert's weights and record.
fn write_expert(dir: &Path, store: TensorStore, rec: &ExpertRecord) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let (weights, record) = expert_paths(dir, rec.mode);
    store.save(&weights)?;
    let json = serde_json::to_string_pretty(rec).expect("record serialises");
    crate::files::write_atomic(&record, json.as_bytes())
}

/// `(DIR/mode-K.safetensors, DIR/mode-K.json)`.
pub fn expert_paths(dir: &Path, mode: usize) -> (PathBuf, PathBuf) {
    (
        dir.join(format!("mode-{mode}.safetensors")),
        dir.join(format!("mode-{mode}.json")),
    )
}

/// Reads one expert's record.
pub fn read_record(dir: &Path, mode: usize) -> Result<ExpertRecord> {
    let (_, path) = expert_paths(dir, mode);
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::format(&path, e.to_string()))
}

/// Re-evaluates the stored expert of `mode` (deterministic, `episodes`
/// episodes), refusing an expert of another env.
/// `noise > 0`: acting with the demonstrations' noise (see [`evaluate_policy_noisy`]).
pub fn evaluate_stored(
    dir: &Path,
    env: &mut dyn Env,
    mode: usize,
    episodes: usize,
    seed: u64,
    noise: f32,
) -> Result<PolicyEval> {
    let spec = env.spec().clone();
    let (mut p, input) = load_policy(dir, &spec, mode)?;
    Ok(evaluate_policy_noisy(
        env, &mut p, &input, mode, episodes, seed, noise,
    ))
}

/// Which policy [`evaluate_latest`] looked at.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Evaluated {
    /// The finished expert, `DIR/mode-K.*`.
    Finished,
    /// The resume point of a training still under way, at this many env steps.
    ResumePoint { env_steps: u64 },
}

/// [`evaluate_stored`] on the policy in the resume point of `mode`'s training
/// while one exists, else on the finished expert: a training of hours can
/// then be looked at (survival, speed, drift) without stopping it. A point
/// is always newer than a finished expert beside it (finishing removes the
/// point; a point next to an expert belongs to a `--force` retraining).
/// One evaluation per entry of `noises` (see [`evaluate_policy_noisy`]), all
/// of the same policy: the point is read once, though the training goes on.
pub fn evaluate_latest(
    dir: &Path,
    env: &mut dyn Env,
    mode: usize,
    episodes: usize,
    seed: u64,
    noises: &[f32],
) -> Result<(Vec<PolicyEval>, Evaluated)> {
    let spec = env.spec().clone();
    let (mut p, input, which) = if resume_path(dir, mode).exists() {
        let (p, input, env_steps) = load_resume_policy(dir, &spec, mode)?;
        (p, input, Evaluated::ResumePoint { env_steps })
    } else {
        let (p, input) = load_policy(dir, &spec, mode)?;
        (p, input, Evaluated::Finished)
    };
    let evals = noises
        .iter()
        .map(|&noise| evaluate_policy_noisy(env, &mut p, &input, mode, episodes, seed, noise))
        .collect();
    Ok((evals, which))
}

/// The policy held by `mode`'s resume point (SAC: the actor's mean; PPO: the
/// policy and its normaliser) and the env steps made so far. The point does
/// not name its env: one of another shape is refused by the weights' shapes.
fn load_resume_policy(
    dir: &Path,
    spec: &EnvSpec,
    mode: usize,
) -> Result<(GaussianPolicy, ExpertInput, u64)> {
    let st = TensorStore::load(&resume_path(dir, mode))?;
    let config: ExpertConfig = st.get_json("expert.config")?;
    let mut rng = seeded(0);
    let width = ExpertInput::of(&config, None).width(spec.obs_dim);
    match config.algo {
        ExpertAlgo::Sac => {
            let mut sac = super::sac::Sac::new(width, spec.act_dim, config.sac.clone(), &mut rng)?;
            sac.load_from(&st)?;
            let (p, _) = sac.to_policy(&mut rng)?;
            Ok((
                p,
                ExpertInput::of(&config, None),
                st.get_json("sac.env_steps")?,
            ))
        }
        ExpertAlgo::Ppo => {
            let mut ppo = Ppo::new(config.ppo.clone(), width, spec.act_dim, &mut rng)?;
            ppo.load_from(&st)?;
            let norm = match config.normalize_obs {
                true => Some(st.get_json("expert.obs_norm")?),
                false => None,
            };
            let iterations: u64 = st.get_json("resume.iterations")?;
            Ok((
                ppo.policy,
                ExpertInput::of(&config, norm),
                iterations * config.ppo.batch_size() as u64,
            ))
        }
    }
}

/// Loads the policy of `DIR/mode-K.*`, checking that it was made for `spec`.
fn load_policy(dir: &Path, spec: &EnvSpec, mode: usize) -> Result<(GaussianPolicy, ExpertInput)> {
    let (rec, weights, path) = read_checked(dir, spec, mode)?;
    let input = ExpertInput::of(&rec.config, rec.obs_norm);
    let width = input.width(spec.obs_dim);
    let mut p = GaussianPolicy::new(width, spec.act_dim, &rec.policy, &mut seeded(0))?;
    p.load_from(&TensorStore::load(&weights)?)?;
    if let Some(n) = &input.norm {
        if n.mean.len() != width || n.var.len() != width {
            return Err(Error::format(
                &path,
                "observation normaliser of the wrong width",
            ));
        }
    }
    Ok((p, input))
}

/// The stored experts of every mode of an env, acting with exploration noise.
pub struct PolicyExpert {
    policies: Vec<(GaussianPolicy, ExpertInput)>,
    input: Vec<f32>,
    /// Standard deviation of the Gaussian noise added to `tanh(mean)`.
    pub noise_std: f32,
    cache: MlpCache,
    dir: std::path::PathBuf,
}

impl PolicyExpert {
    /// Loads `DIR/mode-K.*` for every mode of `spec`, refusing experts of
    /// another env, other parameters or other sizes.
    pub fn load(dir: &Path, spec: &EnvSpec, noise_std: f32) -> Result<PolicyExpert> {
        let policies = (0..spec.num_modes)
            .map(|mode| load_policy(dir, spec, mode))
            .collect::<Result<Vec<_>>>()?;
        Ok(PolicyExpert {
            policies,
            input: Vec::new(),
            noise_std,
            cache: MlpCache::default(),
            dir: dir.to_path_buf(),
        })
    }
}

impl Expert for PolicyExpert {
    fn act(&mut self, env: &dyn Env, obs: &[f32], mode: usize, rng: &mut Rng, action: &mut [f32]) {
        let (p, input) = &self.policies[mode];
        input.build(env, obs, &mut self.input);
        // [1, input] -> [1, act]
        let mean = p.net.forward(&self.input, 1, &mut self.cache);
        for (a, m) in action.iter_mut().zip(mean) {
            *a = demo_noise(crate::nn::fast_tanh(*m), self.noise_std, rng);
        }
    }

    fn source(&self) -> Option<&Path> {
        Some(&self.dir)
    }
}

/// `clip(a + std · z, ±1)` with `z` standard normal from `rng`: how a
/// demonstration perturbs an expert's action value, and how
/// [`super::action_noise`] perturbs one in training to match it.
pub fn demo_noise(a: f32, std: f32, rng: &mut Rng) -> f32 {
    (a + std * normal(rng)).clamp(-1.0, 1.0)
}

/// Standard deviation of the noise stored experts act with in demonstrations
/// (the authors': `tanh(mean) + N(0, 0.1²)`).
pub const EXPERT_NOISE: f32 = 0.1;

/// Where `imitate expert` puts an env's experts by default: `experts/ENV`.
pub fn default_expert_dir(env: &str) -> std::path::PathBuf {
    std::path::PathBuf::from(format!("experts/{env}"))
}

/// The demonstrator of an env: its scripted expert, or else the trained
/// per-mode experts stored in `dir` (default [`default_expert_dir`]), acting
/// with [`EXPERT_NOISE`].
pub fn demonstrator(spec: &EnvSpec, dir: Option<&Path>) -> Result<Box<dyn Expert>> {
    match crate::env::make_expert(spec) {
        Err(Error::UnknownEnv { .. }) => {}
        // A scripted expert exists (or its parameters are wrong: say so).
        r => return r,
    }
    let dir = dir
        .map(Path::to_path_buf)
        .unwrap_or_else(|| default_expert_dir(&spec.id));
    match PolicyExpert::load(&dir, spec, EXPERT_NOISE) {
        Ok(e) => Ok(Box::new(e)),
        Err(e) => Err(Error::Env {
            env: spec.id.clone(),
            why: format!(
                "no scripted expert, and its trained experts could not be loaded from {} \
                 (train them with `imitate expert --env {} --mode K` for every mode): {e}",
                dir.display(),
                spec.id
            ),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::make;

    /// PPO on 4 envs × 60 steps for 3 iterations, 2 evaluation episodes.
    fn tiny() -> ExpertConfig {
        let mut cfg = ExpertConfig::default();
        cfg.ppo.n_envs = 4;
        cfg.ppo.n_steps = 60;
        cfg.total_env_steps = 240 * 3;
        cfg.eval_episodes = 2;
        cfg
    }

    #[test]
    fn an_expert_round_trips_and_refuses_another_env() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = tiny();
        let spec = make("trajectory2d", None).unwrap().spec().clone();
        let mk = || make("trajectory2d", None);
        for m in 0..spec.num_modes {
            let rec = train_expert(&mk, m, &cfg, 1, dir.path(), false, &mut |_| {}).unwrap();
            assert_eq!(rec.mode, m);
            assert!(rec.eval_length == 60.0 && rec.eval_return.is_finite());
        }
        // A second training into the same folder is refused.
        let err = train_expert(&mk, 0, &cfg, 1, dir.path(), false, &mut |_| {}).unwrap_err();
        assert!(matches!(err, Error::Exists(_)), "{err}");
        // Loaded experts act; noise-free they reproduce the trained mean.
        let mut ex = PolicyExpert::load(dir.path(), &spec, 0.0).unwrap();
        let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
        let obs = [0.1; 10];
        let env = make("trajectory2d", None).unwrap();
        ex.act(env.as_ref(), &obs, 1, &mut seeded(0), &mut a);
        ex.act(env.as_ref(), &obs, 1, &mut seeded(9), &mut b);
        assert_eq!(a, b);
        // Other env parameters: refused.
        let other = make("trajectory2d", Some(&serde_json::json!({"max_steps": 61}))).unwrap();
        let err = PolicyExpert::load(dir.path(), other.spec(), 0.1)
            .err()
            .unwrap();
        assert!(err.to_string().contains("made for env"), "{err}");
    }

    /// `init_mode`: a training starts from another mode's finished expert
    /// (at a learning rate of 1e-12 it ends where that one is), and refuses a
    /// missing expert or a normalisation setting that differs.
    #[test]
    fn a_warm_start_begins_at_the_other_modes_expert() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = tiny();
        let mk = || make("trajectory2d", None);
        let quiet = &mut |_: &TaskRewardProgress| {};
        train_expert(&mk, 0, &cfg, 1, dir.path(), false, quiet).unwrap();
        let mut warm = cfg.clone();
        warm.init_mode = Some(0);
        warm.ppo.policy_lr = 1e-12;
        warm.ppo.value_lr = 1e-12;
        let rec = train_expert(&mk, 1, &warm, 2, dir.path(), false, quiet).unwrap();
        assert_eq!(rec.config.init_mode, Some(0));
        let (w0, w1) = (expert_paths(dir.path(), 0).0, expert_paths(dir.path(), 1).0);
        let (a, b) = (
            TensorStore::load(&w0).unwrap(),
            TensorStore::load(&w1).unwrap(),
        );
        let w = |st: &TensorStore| st.tensors["policy.0.weight"].1.clone();
        let most = w(&a)
            .iter()
            .zip(&w(&b))
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max);
        assert!(most < 1e-6, "moved {most} from mode 0's expert");
        // A mode without an expert, or another normalisation: refused.
        warm.init_mode = Some(3);
        let e = train_expert(&mk, 1, &warm, 2, dir.path(), true, quiet).unwrap_err();
        assert!(e.to_string().contains("mode-3"), "{e}");
        warm.init_mode = Some(0);
        warm.normalize_obs = true;
        let e = train_expert(&mk, 1, &warm, 2, dir.path(), true, quiet).unwrap_err();
        assert!(e.to_string().contains("normalize_obs"), "{e}");
    }

    #[test]
    fn eval_looks_at_a_retrainings_resume_point_before_the_finished_expert() {
        let (done, under_way) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let mut cfg = ExpertConfig::default();
        cfg.ppo.n_envs = 4;
        cfg.ppo.n_steps = 60;
        cfg.total_env_steps = 480;
        cfg.eval_episodes = 1;
        let mk = || make("trajectory2d", Some(&serde_json::json!({"num_modes": 1})));
        train_expert(&mk, 0, &cfg, 3, done.path(), false, &mut |_| {}).unwrap();
        let mut env = mk().unwrap();
        let (_, which) = evaluate_latest(done.path(), env.as_mut(), 0, 1, 7, &[0.0]).unwrap();
        assert_eq!(which, Evaluated::Finished);
        // A second training's first point, put beside the finished expert
        // as a `--force` retraining would leave it.
        cfg.resume_every = 1;
        let (from, to) = (
            resume_path(under_way.path(), 0),
            resume_path(done.path(), 0),
        );
        train_expert(&mk, 0, &cfg, 4, under_way.path(), false, &mut |_| {
            if from.exists() && !to.exists() {
                std::fs::copy(&from, &to).unwrap();
            }
        })
        .unwrap();
        let (_, which) = evaluate_latest(done.path(), env.as_mut(), 0, 1, 7, &[0.0]).unwrap();
        assert!(
            matches!(which, Evaluated::ResumePoint { env_steps } if env_steps % 240 == 0),
            "{which:?}"
        );
    }

    #[test]
    fn a_normalised_expert_stores_its_statistics_and_replays_them() {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = ExpertConfig::default();
        cfg.ppo.n_envs = 4;
        cfg.ppo.n_steps = 60;
        cfg.total_env_steps = 480;
        cfg.eval_episodes = 1;
        cfg.normalize_obs = true;
        let mk = || make("trajectory2d", Some(&serde_json::json!({"num_modes": 1})));
        let rec = train_expert(&mk, 0, &cfg, 3, dir.path(), false, &mut |_| {}).unwrap();
        let n = rec.obs_norm.clone().unwrap();
        // Every training observation counted (two iterations of 4 × 60 steps, plus resets).
        assert!(n.count >= 480.0, "{}", n.count);
        let back = read_record(dir.path(), 0).unwrap();
        assert_eq!(back.obs_norm, rec.obs_norm);
        let mut env = mk().unwrap();
        let ev = evaluate_stored(dir.path(), env.as_mut(), 0, 1, 77, 0.0).unwrap();
        assert_eq!(
            ev.ret, rec.eval_return,
            "same normalised inputs, same deterministic return"
        );
    }

    /// An expert trained with the privileged `x − x₀` records the task's
    /// own env (17 observations), takes 18 inputs (normalised together),
    /// replays its evaluation from the plain env, and makes demonstrations
    /// of the plain observation; a warm start without it is refused.
    #[cfg(feature = "mujoco")]
    #[test]
    fn a_privileged_expert_acts_in_the_plain_env() {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = ExpertConfig::default();
        cfg.ppo.n_envs = 2;
        cfg.ppo.n_steps = 50;
        cfg.ppo.minibatches = 4;
        cfg.total_env_steps = 200;
        cfg.eval_episodes = 1;
        cfg.normalize_obs = true;
        cfg.privileged_x_offset = true;
        let mk = || make("walker2d", None);
        let rec = train_expert(&mk, 2, &cfg, 3, dir.path(), false, &mut |_| {}).unwrap();
        assert_eq!(rec.env.obs_dim, 17);
        assert_eq!(rec.obs_norm.as_ref().unwrap().mean.len(), 18);
        let mut env = mk().unwrap();
        let ev = evaluate_stored(dir.path(), env.as_mut(), 2, 1, child_seed(3, 77), 0.0).unwrap();
        assert_eq!(
            ev.ret, rec.eval_return,
            "the same inputs, made where it acts"
        );
        let (_, input) = load_policy(dir.path(), env.spec(), 2).unwrap();
        assert!(input.privileged);
        // Demonstrations: the expert of mode 2 acting in the plain env.
        let spec = env.spec().clone();
        let mut ex = PolicyExpert {
            policies: vec![load_policy(dir.path(), &spec, 2).unwrap(); 3],
            input: Vec::new(),
            noise_std: 0.1,
            cache: MlpCache::default(),
            dir: dir.path().to_path_buf(),
        };
        let t = crate::data::build::collect_expert(env.as_mut(), &mut ex, 2, 30, 5, 0);
        assert_eq!((t.len(), t.obs_dim), (30, 17));
        // A warm start from a privileged expert into a plain training: refused.
        let mut plain = cfg.clone();
        plain.privileged_x_offset = false;
        plain.init_mode = Some(2);
        let err = train_expert(&mk, 0, &plain, 3, dir.path(), false, &mut |_| {}).unwrap_err();
        assert!(err.to_string().contains("privileged_x_offset"), "{err}");
    }
}
