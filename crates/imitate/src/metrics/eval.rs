//! Evaluation of a latent-conditioned policy, as in the paper: for each
//! one-hot code `c = e_j`, reset the env to mode `j`, act deterministically,
//! classify every `(s_{t+1}, a_t)` and fill row `j` of the count matrix; the
//! per-mode task reward is the mean episode return of the mode's own reward.
//! (`EvalConfig::action_noise` perturbs the deterministic actions the way the
//! demonstrations' experts act.)

use serde::{Deserialize, Serialize};

use super::classifier::{features, BehaviourClassifier};
use super::cluster::{ent, ent_paper, nmi};
use crate::env::{Env, VecEnv};
use crate::error::Result;
use crate::rl::action_noise::ActionNoiseEnv;
use crate::rl::LatentSpace;
use crate::rl::{GaussianPolicy, LatentSource, Rollout};
use crate::rng::{child_seed, seeded};

/// How NMI and ENT are computed from the evaluation's count matrices.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MetricProtocol {
    /// The paper's (the authors' evaluation): per repeat, NMI and ENT of that
    /// repeat's counts (ENT over all K rows and columns, with 1e-10 per
    /// cell: [`ent_paper`]), then both averaged over the repeats.
    #[default]
    Paper,
    /// Counts pooled over the repeats, one NMI; ENT the mean of the average
    /// row entropy and the average entropy of the *non-empty* columns
    /// ([`ent`]): the results published here before 2026-12-14 used it.
    Pooled,
}

/// How much to roll out per evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalConfig {
    /// Env steps per code and repeat (rounded up to whole episodes of the env's length).
    pub steps_per_code: usize,
    /// Independent repeats (the paper's 20); see `protocol` for how they combine.
    pub repeats: usize,
    /// Repeats of a training run's last evaluation (0, the default: `repeats`).
    /// Why: the final figure is the one reported, and on Humanoid 20 episodes
    /// per code cannot tell a code that stands in 90% of its episodes from
    /// one that stands in 70%; the evaluations along the way can stay cheap.
    pub final_repeats: usize,
    /// Evaluate every this many env steps during training (0: only at the end).
    pub every_env_steps: usize,
    /// Draw the shifting variable ε from U(-1, 1) per episode, as in training.
    /// Off (default): ε = 0, its mean, so that — like the actions — the
    /// evaluation is deterministic for each code.
    pub sample_eps: bool,
    /// How NMI and ENT are computed.
    pub protocol: MetricProtocol,
    /// Standard deviation of Gaussian noise added to every action after the
    /// policy, then clipped to ±1 ([`crate::rl::action_noise`]); 0 (default):
    /// none. Why: the experts at the normalised reward's top end act with the
    /// demonstrations' noise ([`crate::rl::expert::EXPERT_NOISE`]), so
    /// setting it to that measures the imitator as the experts are measured.
    /// The classifier still sees the policy's own actions.
    pub action_noise: f32,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            steps_per_code: 1000,
            repeats: 20,
            final_repeats: 0,
            every_env_steps: 200_000,
            sample_eps: false,
            protocol: MetricProtocol::Paper,
            action_noise: 0.0,
        }
    }
}

impl EvalConfig {
    /// The repeats of a run's last evaluation.
    pub fn last_repeats(&self) -> usize {
        if self.final_repeats > 0 {
            self.final_repeats
        } else {
            self.repeats
        }
    }

    /// This config with the repeats of a run's last evaluation.
    pub fn last(&self) -> EvalConfig {
        EvalConfig {
            repeats: self.last_repeats(),
            ..self.clone()
        }
    }

    /// Checks ranges: `steps_per_code` and `repeats` ≥ 1, `action_noise` ≥ 0.
    pub fn validate(&self) -> Result<()> {
        crate::error::at_least("eval.steps_per_code", self.steps_per_code, 1)?;
        crate::error::at_least("eval.repeats", self.repeats, 1)?;
        crate::error::non_negative("eval.action_noise", self.action_noise)
    }
}

/// What an evaluation measured.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EvalResult {
    /// Normalised mutual information between codes and classified modes.
    pub nmi: f64,
    /// Average entropy of the count matrix (lower is better).
    pub ent: f64,
    /// Mean over modes of the mean episode return of the mode's evaluation reward.
    pub task_reward: f64,
    /// Per-mode mean episode return (code j run in mode j).
    pub task_reward_per_mode: Vec<f64>,
    /// Per-mode mean length of the finished episodes: a code whose episodes
    /// end early (a fall) can still score well on NMI, so look at this too.
    #[serde(default)]
    pub episode_len_per_mode: Vec<f64>,
    /// Per-mode fraction of the finished episodes that ran to the env's time
    /// limit (`max_steps`) instead of ending in a terminal state (a fall).
    #[serde(default)]
    pub survival_per_mode: Vec<f64>,
    /// Per-mode mean goal distance at the end of the finished episodes
    /// (Reacher: fingertip to target, Pusher: object to goal; empty for envs
    /// without a goal). On Pusher a code can be classified as its goal's and
    /// keep part of the task reward while the object stays where it was;
    /// this shows it.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub goal_distance_per_mode: Vec<f64>,
    /// `counts[j][y]`: steps of code `j` classified as mode `y`.
    pub counts: Vec<Vec<f64>>,
}

/// The evaluation rollouts, for export.
///
/// Only the first repeat is kept (60 repeats of Humanoid would be about
/// 0.5 GB). [`EvalRollouts::save`] writes them as `.npz` (numpy's format): the
/// rows of every code, concatenated code by code, each code's rows time-major
/// (row `t·n_envs + i` is step `t` of env `i`). `n` rows in all:
///
/// | key | dtype | shape | meaning |
/// |---|---|---|---|
/// | `obs` | f32 | `[n, obs_dim]` | observation `s_t` |
/// | `next_obs` | f32 | `[n, obs_dim]` | `s_{t+1}` (the classifier's input with `a_t`) |
/// | `actions` | f32 | `[n, act_dim]` | action `a_t` |
/// | `latent` | f32 | `[n, K + eps_dim]` | the policy's code input `[c, ε]` |
/// | `position` | f32 | `[n, 2]` | the env's 2D position (for plots) |
/// | `eval_reward` | f32 | `[n]` | the mode's own task reward of the step |
/// | `code` | i64 | `[n]` | the one-hot code `j` the row was generated with |
/// | `mode` | i64 | `[n]` | the env's mode (the evaluation runs code `j` in mode `j`) |
/// | `predicted` | i64 | `[n]` | the behaviour classifier's label of the row |
/// | `done` | bool | `[n]` | the episode ended after this step |
/// | `n_envs` | i64 | `[1]` | envs per code |
/// | `env_id` | str | – | the env's registry name |
///
/// With one repeat, `counts[j][y]` of the evaluation is the number of rows
/// with `code = j` and `predicted = y` (with more, it sums every repeat's).
#[derive(Clone, Debug, Default)]
pub struct EvalRollouts {
    /// Per code: the rollout buffer (obs, actions, latent, eval rewards ...).
    pub per_code: Vec<Rollout>,
    /// Per code: the classified mode of every row.
    pub predicted: Vec<Vec<usize>>,
}

impl EvalRollouts {
    /// Writes the table above to `path` (callers decide about an existing file).
    pub fn save(&self, path: &std::path::Path, env_id: &str) -> Result<()> {
        use crate::data::npz::{write_npz, Array};
        let first = self.per_code.first();
        let (d, act, ld) = first.map_or((0, 0, 0), |r| (r.obs_dim, r.act_dim, r.latent_dim));
        let n: usize = self.per_code.iter().map(|r| r.len()).sum();
        let cat = |f: &dyn Fn(&Rollout) -> &Vec<f32>| {
            self.per_code
                .iter()
                .flat_map(|r| f(r).iter().cloned())
                .collect::<Vec<f32>>()
        };
        let mut m = std::collections::BTreeMap::new();
        m.insert("obs".into(), Array::f32(vec![n, d], cat(&|r| &r.obs)));
        m.insert(
            "next_obs".into(),
            Array::f32(vec![n, d], cat(&|r| &r.next_obs)),
        );
        m.insert(
            "actions".into(),
            Array::f32(vec![n, act], cat(&|r| &r.actions)),
        );
        m.insert(
            "latent".into(),
            Array::f32(vec![n, ld], cat(&|r| &r.latent)),
        );
        m.insert(
            "position".into(),
            Array::f32(vec![n, 2], cat(&|r| &r.positions)),
        );
        m.insert(
            "eval_reward".into(),
            Array::f32(vec![n], cat(&|r| &r.eval_reward)),
        );
        let code = (self.per_code.iter().enumerate())
            .flat_map(|(j, r)| std::iter::repeat_n(j as i64, r.len()))
            .collect();
        m.insert("code".into(), Array::i64(code));
        let mode = (self.per_code.iter())
            .flat_map(|r| r.modes.iter().map(|&x| x as i64))
            .collect();
        m.insert("mode".into(), Array::i64(mode));
        let predicted = self.predicted.iter().flatten().map(|&x| x as i64).collect();
        m.insert("predicted".into(), Array::i64(predicted));
        let done = (self.per_code.iter())
            .flat_map(|r| r.episode_end.iter().cloned())
            .collect();
        m.insert("done".into(), Array::bool(done));
        m.insert(
            "n_envs".into(),
            Array::i64(vec![first.map_or(0, |r| r.n_envs as i64)]),
        );
        m.insert("env_id".into(), Array::string(env_id));
        write_npz(path, &m)
    }
}

/// Evaluates `policy` with `latent` (its prior is replaced by fixed codes).
pub fn evaluate(
    make_env: &dyn Fn() -> Result<Box<dyn Env>>,
    policy: &mut GaussianPolicy,
    latent: &LatentSpace,
    classifier: &mut BehaviourClassifier,
    cfg: &EvalConfig,
    seed: u64,
    mut keep: Option<&mut EvalRollouts>,
) -> Result<EvalResult> {
    cfg.validate()?;
    let probe = make_env()?;
    let spec = probe.spec().clone();
    let k = spec.num_modes;
    let n_envs = cfg.steps_per_code.div_ceil(spec.max_steps).max(1);
    let mut counts = vec![vec![0.0; classifier.num_modes()]; k];
    let mut per_repeat = Vec::new();
    let mut returns = vec![Vec::new(); k];
    let mut lengths: Vec<Vec<f64>> = vec![Vec::new(); k];
    let mut goal: Vec<Vec<f64>> = vec![Vec::new(); k];
    for rep in 0..cfg.repeats.max(1) {
        let mut rep_counts = vec![vec![0.0; classifier.num_modes()]; k];
        for j in 0..k {
            let envs = (0..n_envs)
                .map(|_| -> Result<Box<dyn Env>> {
                    let e = make_env()?;
                    Ok(match cfg.action_noise > 0.0 {
                        true => Box::new(ActionNoiseEnv::new(e, cfg.action_noise)),
                        false => e,
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            let s = child_seed(seed, (rep * k + j) as u64);
            let mut venv = VecEnv::new(envs, s);
            venv.reset_modes.iter_mut().for_each(|m| *m = Some(j));
            let mut lat = latent.with_fixed_code(j.min(latent.k.max(1) - 1));
            lat.fixed_eps = if cfg.sample_eps { None } else { Some(0.0) };
            let mut rng = seeded(s);
            let mut ro = Rollout::new(
                n_envs,
                spec.max_steps,
                spec.obs_dim,
                spec.act_dim,
                lat.dim(),
            );
            ro.collect(&mut venv, policy, &mut lat, true, &mut rng)?;
            let x = features(&ro.next_obs, &ro.actions, spec.obs_dim, spec.act_dim);
            let pred = classifier.predict(&x);
            for &y in &pred {
                counts[j][y] += 1.0;
                rep_counts[j][y] += 1.0;
            }
            returns[j].extend(ro.episodes.iter().map(|e| e.eval_return as f64));
            lengths[j].extend(ro.episodes.iter().map(|e| e.len as f64));
            goal[j].extend((ro.episodes.iter()).filter_map(|e| {
                e.goal_distance
                    .is_finite()
                    .then_some(f64::from(e.goal_distance))
            }));
            if rep == 0 {
                if let Some(kp) = keep.as_deref_mut() {
                    kp.per_code.push(ro);
                    kp.predicted.push(pred);
                }
            }
        }
        per_repeat.push(rep_counts);
    }
    let mean_or_nan = |v: &Vec<f64>| {
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    let episode_len_per_mode: Vec<f64> = lengths.iter().map(mean_or_nan).collect();
    let survival_per_mode: Vec<f64> = (lengths.iter())
        .map(|l| full_length_share(l, spec.max_steps))
        .collect();
    let per_mode: Vec<f64> = returns.iter().map(mean_or_nan).collect();
    let goal_distance_per_mode = match goal.iter().all(Vec::is_empty) {
        true => Vec::new(),
        false => goal.iter().map(mean_or_nan).collect(),
    };
    let mean = |f: fn(&[Vec<f64>]) -> f64| {
        per_repeat.iter().map(|c| f(c)).sum::<f64>() / per_repeat.len() as f64
    };
    let (nmi_v, ent_v) = match cfg.protocol {
        MetricProtocol::Paper => (mean(nmi), mean(ent_paper)),
        MetricProtocol::Pooled => (nmi(&counts), ent(&counts)),
    };
    Ok(EvalResult {
        nmi: nmi_v,
        ent: ent_v,
        task_reward: per_mode.iter().sum::<f64>() / k as f64,
        task_reward_per_mode: per_mode,
        episode_len_per_mode,
        survival_per_mode,
        goal_distance_per_mode,
        counts,
    })
}

/// The share of episodes of lengths `lens` that ran to the time limit
/// `max_steps` (NaN without episodes). An episode ends earlier only in a
/// terminal state, so this is the share that did not fall.
pub fn full_length_share(lens: &[f64], max_steps: usize) -> f64 {
    if lens.is_empty() {
        return f64::NAN;
    }
    lens.iter().filter(|&&n| n >= max_steps as f64).count() as f64 / lens.len() as f64
}

/// Chooses an action: `(obs, mode, rng, action)`.
pub type ActFn<'a> = dyn FnMut(&dyn Env, &[f32], usize, &mut crate::rng::Rng, &mut [f32]) + 'a;

/// Per mode, the mean episode return of the mode's evaluation reward when
/// `act(obs, mode, rng, action)` chooses the actions (an expert, a random
/// policy), over `episodes` episodes per mode: the ends between which the
/// paper's Fig. 5 normalises the task reward.
pub fn mode_returns(
    env: &mut dyn Env,
    act: &mut ActFn,
    episodes: usize,
    seed: u64,
) -> Result<Vec<f64>> {
    let spec = env.spec().clone();
    let mut rng = seeded(seed);
    let (mut obs, mut a) = (vec![0.0; spec.obs_dim], vec![0.0; spec.act_dim]);
    let mut out = Vec::with_capacity(spec.num_modes);
    for mode in 0..spec.num_modes {
        let mut total = 0.0f64;
        for e in 0..episodes.max(1) {
            env.reset(
                child_seed(seed, (mode * episodes + e) as u64),
                Some(mode),
                &mut obs,
            );
            loop {
                act(env, &obs, mode, &mut rng, &mut a);
                let r = env.step(&a, &mut obs);
                if let Some(err) = env.take_error() {
                    return Err(err);
                }
                total += f64::from(r.eval_reward);
                if r.done() {
                    break;
                }
            }
        }
        out.push(total / episodes.max(1) as f64);
    }
    Ok(out)
}

/// `(r − random) / (expert − random)`: 0 is a random policy, 1 the experts.
pub fn normalized(r: f64, random: f64, expert: f64) -> f64 {
    (r - random) / (expert - random)
}

/// The two ends of the normalised task reward, per mode: the experts that
/// make the env's demonstrations (acting as they do there) and a uniform
/// random policy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct References {
    /// Per-mode mean episode return of the experts.
    pub expert: Vec<f64>,
    /// Per-mode mean episode return of a uniform random policy in [-1, 1].
    pub random: Vec<f64>,
    /// The experts' folder, or "scripted" (empty in files written before it
    /// was recorded).
    #[serde(default)]
    pub experts: String,
}

impl References {
    /// Rolls both out on `env`, `episodes` per mode; `experts`: their folder
    /// (default: the env's, see [`crate::rl::expert::demonstrator`]).
    pub fn measure(
        env: &mut dyn Env,
        experts: Option<&std::path::Path>,
        episodes: usize,
        seed: u64,
    ) -> Result<Self> {
        let spec = env.spec().clone();
        let mut ex = crate::rl::expert::demonstrator(&spec, experts)?;
        let source = ex
            .source()
            .map_or("scripted".into(), |d| d.display().to_string());
        let expert = mode_returns(
            env,
            &mut |e, o, m, r, a| ex.act(e, o, m, r, a),
            episodes,
            seed,
        )?;
        let random = mode_returns(
            env,
            &mut |_, _, _, r, a| {
                a.iter_mut()
                    .for_each(|x| *x = crate::rng::uniform(r, -1.0, 1.0))
            },
            episodes,
            seed,
        )?;
        Ok(References {
            expert,
            random,
            experts: source,
        })
    }

    /// Per-mode normalised task reward of per-mode returns `per_mode`.
    pub fn per_mode(&self, per_mode: &[f64]) -> Vec<f64> {
        (per_mode.iter().zip(self.random.iter().zip(&self.expert)))
            .map(|(&r, (&lo, &hi))| normalized(r, lo, hi))
            .collect()
    }

    /// Normalised task reward of the mean over modes (the evaluation's `task_reward`).
    pub fn mean(&self, task_reward: f64) -> f64 {
        let m = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        normalized(task_reward, m(&self.random), m(&self.expert))
    }
}

#[cfg(test)]
mod reference_tests {
    use super::*;

    #[test]
    fn full_length_share_counts_episodes_at_the_time_limit() {
        assert_eq!(full_length_share(&[1000.0, 999.0, 6.0, 1000.0], 1000), 0.5);
        assert_eq!(full_length_share(&[50.0; 3], 50), 1.0);
        assert_eq!(full_length_share(&[49.0], 50), 0.0);
        assert!(full_length_share(&[], 50).is_nan());
    }

    #[test]
    fn the_scripted_expert_beats_a_random_policy_on_every_mode() {
        let mut env = crate::env::make("trajectory2d", None).unwrap();
        let mut ex = crate::env::make_expert(env.spec()).unwrap();
        let expert = mode_returns(
            env.as_mut(),
            &mut |e, o, m, r, a| ex.act(e, o, m, r, a),
            3,
            1,
        )
        .unwrap();
        let random = mode_returns(
            env.as_mut(),
            &mut |_, _, _, r, a| {
                a.iter_mut()
                    .for_each(|x| *x = crate::rng::uniform(r, -1.0, 1.0))
            },
            3,
            1,
        )
        .unwrap();
        assert_eq!(expert.len(), 4);
        for (e, r) in expert.iter().zip(&random) {
            assert!(e > r, "expert {expert:?} random {random:?}");
            assert!((normalized(*e, *r, *e) - 1.0).abs() < 1e-12 && normalized(*r, *r, *e) == 0.0);
        }
    }
}
