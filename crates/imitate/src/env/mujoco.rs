//! The paper's multi-mode MuJoCo tasks on the gymnasium v5 physics of
//! `imitate-mujoco` (the `mujoco` feature).
//!
//! | id | modes | obs | steps | training reward | evaluation reward of mode k |
//! |---|---|---|---|---|---|
//! | `reacher6` | 6 targets | 6 | 50 | `-Σa²` | `-‖tip − target_k‖ − Σa²` |
//! | `pusher6` | 6 goals | 20 | 100 | `-0.1Σa²` | gymnasium's Pusher reward with goal k |
//! | `walker2d` | forward, backward, balance | 17 | 1000 | `healthy − 1e-3Σa²`* | `g_k(v_x) + healthy − 1e-3Σa²` |
//! | `humanoid` | forward, backward, balance | 348 | 1000 | `5·healthy − costs`* | `1.25·g_k(v_x) + 5·healthy − costs` |
//!
//! with `g_0(v) = v` (run forward), `g_1(v) = −v` (run backward), `g_2(v) =
//! −|v|` (balance). The goal never enters the observation (Reacher drops the
//! target and the fingertip-target vector, Pusher the goal position), so the
//! mode is visible only in the behaviour. The training reward is the same for
//! every mode (it would otherwise leak the label); the mode's reward is
//! [`StepResult::eval_reward`], which experts are trained on.
//! (*) `shared_reward = "authors"` gives the authors' code's instead
//! ([`SharedReward::Authors`]).
//!
//! Actions are in `[-1, 1]` and scaled to the actuator range (Pusher ±2,
//! Humanoid ±0.4); the costs use the scaled action, as gymnasium does.

use std::f64::consts::PI;

use imitate_mujoco::gym::{GymEnv, GymStep, Kind};
use rand::Rng as _;
use serde::{Deserialize, Serialize};

use super::{with_params, Env, EnvSpec, StepResult};
use crate::error::{Error, Result};
use crate::rng::{seeded, Rng};

/// `U(-half, half)`, or 0 for a zero width.
fn uniform(rng: &mut Rng, half: f64) -> f64 {
    if half > 0.0 {
        rng.gen_range(-half..half)
    } else {
        0.0
    }
}

/// The env ids of this crate.
pub const MUJOCO_ENVS: &[&str] = &["reacher6", "pusher6", "walker2d", "humanoid"];

/// Multi-target Reacher.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReacherConfig {
    /// Targets, evenly spaced on a circle (angle `2πk/K`).
    pub num_modes: usize,
    /// Radius of the target circle. The paper's text says 1.5, which the
    /// 0.21-long arm cannot reach; the authors' code uses 0.15, as here.
    pub target_radius: f64,
    /// Episode length.
    pub max_steps: usize,
}

impl Default for ReacherConfig {
    fn default() -> Self {
        ReacherConfig {
            num_modes: 6,
            target_radius: 0.15,
            max_steps: 50,
        }
    }
}

impl ReacherConfig {
    /// Target `k` in the arena plane.
    pub fn target(&self, k: usize) -> [f64; 2] {
        let a = 2.0 * PI * k as f64 / self.num_modes as f64;
        [self.target_radius * a.cos(), self.target_radius * a.sin()]
    }
}

/// Multi-goal Pusher.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PusherConfig {
    /// Goal offsets `(slide-y joint, slide-x joint)`, one per mode, in the
    /// order of the model's joints (y first, as gymnasium writes
    /// `qpos[-2:]`). Defaults: the authors' six goals, i.e. world positions
    /// `(0.45 + b, −0.05 + a)` for each `[a, b]`.
    pub goals: Vec<[f64; 2]>,
    /// Fixed cylinder offset `(slide-y, slide-x)` (authors: `(0, −0.2)`).
    pub cylinder: [f64; 2],
    /// Episode length.
    pub max_steps: usize,
}

impl Default for PusherConfig {
    fn default() -> Self {
        PusherConfig {
            goals: vec![
                [0.0, 0.0],
                [0.0, -0.43],
                [0.0, -0.86],
                [0.2, 0.0],
                [0.2, -0.43],
                [0.2, -0.86],
            ],
            cylinder: [0.0, -0.2],
            max_steps: 100,
        }
    }
}

/// Walker2d or Humanoid with three locomotion modes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LocomotionConfig {
    /// Episode length.
    pub max_steps: usize,
    /// Half-width of the uniform noise on the initial `qpos`, `qvel`
    /// (gymnasium: 5e-3 Walker2d, 1e-2 Humanoid).
    pub reset_noise: f64,
    /// End the episode when the body falls (gymnasium's default).
    pub terminate_when_unhealthy: bool,
    /// The training reward every mode shares (left out of the recorded
    /// parameters at its default, so files written before it existed match).
    #[serde(default, skip_serializing_if = "SharedReward::is_default")]
    pub shared_reward: SharedReward,
    /// Balance mode only: its evaluation reward also pays `−balance_anchor·|x −
    /// x₀|` per step (x₀ the root's start position). For training a balance
    /// expert: the per-step `−|v_x|` is too weak to stop a slow creep (a
    /// Humanoid expert drifted 0.7 m at 0.04 m/s), the offset is not. It is a
    /// reward-only parameter (see [`super::REWARD_ONLY_PARAMS`]), 0 by default
    /// and then left out of the recorded parameters.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub balance_anchor: f64,
    /// Balance mode only: its evaluation reward also pays
    /// `−balance_speed_cost·min(|v_x|, 0.2)` per step. Why: unlike the anchor's
    /// offset, v_x is in the observation, so a policy without privileged
    /// inputs can act on the cost of a slow creep. The 0.2 m/s bound keeps a
    /// fall's speed from costing more than staying up pays: keep
    /// `0.2·balance_speed_cost` below the alive bonus (Humanoid 5, Walker2d 1).
    /// Reward-only, left out of the recorded parameters at 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub balance_speed_cost: f64,
    /// Forward and backward modes only: the speed term of their evaluation
    /// reward stops growing at `speed_cap` m/s (`g = min(±v_x, cap)`; 0, the
    /// default, is no cap). For training an expert that runs fast enough and
    /// does not fall: with the speed paid without bound, a Walker2d SAC expert
    /// ran at 3.4 m/s and fell in 20-30% of its episodes. Reward-only, left
    /// out of the recorded parameters at 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub speed_cap: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// The training reward a locomotion task gives every mode alike (what
/// `method.task_reward_coef` weighs in the imitation reward; the evaluation
/// reward stays the mode's own).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SharedReward {
    /// gymnasium's alive bonus minus its costs: `bonus·healthy − costs`
    /// (bonus 1 Walker2d, 5 Humanoid).
    #[default]
    Alive,
    /// The authors' code: `0.6·w·|v_x| + 0.3·h`, h = 1 while healthy and −100
    /// on the step that ends the episode in a fall (w = 1.25 Humanoid, 1
    /// Walker2d; no costs). It pays for moving either way, so it does not leak
    /// the mode, but it works against the balance mode.
    Authors,
}

impl SharedReward {
    fn is_default(&self) -> bool {
        *self == SharedReward::Alive
    }
}

impl LocomotionConfig {
    fn for_kind(kind: Kind) -> Self {
        LocomotionConfig {
            max_steps: 1000,
            reset_noise: if kind == Kind::Humanoid { 1e-2 } else { 5e-3 },
            terminate_when_unhealthy: true,
            shared_reward: SharedReward::Alive,
            balance_anchor: 0.0,
            balance_speed_cost: 0.0,
            speed_cap: 0.0,
        }
    }
}

/// The speed above which [`LocomotionConfig::balance_speed_cost`] stops growing (m/s).
const BALANCE_SPEED_BOUND: f64 = 0.2;

/// `(shared training reward, mode's evaluation reward)` of a locomotion step
/// of `kind` in mode `mode` (0 forward, 1 backward, 2 balance), `dx` the
/// root's offset from its start position.
fn locomotion_rewards(
    kind: Kind,
    c: &LocomotionConfig,
    mode: usize,
    s: &GymStep,
    dx: f64,
) -> (f64, f64) {
    let (w, bonus) = match kind {
        Kind::Humanoid => (1.25, 5.0),
        _ => (1.0, 1.0),
    };
    let base = bonus * f64::from(u8::from(s.healthy)) - s.ctrl_cost - s.contact_cost;
    let v = s.x_velocity;
    let cap = |speed: f64| {
        if c.speed_cap > 0.0 {
            speed.min(c.speed_cap)
        } else {
            speed
        }
    };
    let g = match mode {
        0 => cap(v),
        1 => cap(-v),
        _ => -v.abs(),
    };
    let balance_cost = if mode == 2 {
        c.balance_anchor * dx.abs() + c.balance_speed_cost * v.abs().min(BALANCE_SPEED_BOUND)
    } else {
        0.0
    };
    let shared = match c.shared_reward {
        SharedReward::Alive => base,
        SharedReward::Authors => {
            let h = if c.terminate_when_unhealthy && !s.healthy {
                -100.0
            } else {
                f64::from(u8::from(s.healthy))
            };
            0.6 * w * v.abs() + 0.3 * h
        }
    };
    (shared, base + w * g - balance_cost)
}

/// The task-specific part of a [`MultiGoalEnv`].
#[derive(Clone, Debug)]
enum Task {
    Reacher(ReacherConfig),
    Pusher(PusherConfig),
    Locomotion(LocomotionConfig),
}

/// A multi-mode MuJoCo task (see the module doc for the table).
pub struct MultiGoalEnv {
    task: Task,
    gym: GymEnv,
    spec: EnvSpec,
    /// Actuator range: policy actions in [-1, 1] are multiplied by it.
    ctrl_scale: f64,
    mode: usize,
    t: usize,
    /// Locomotion: the root's x at the episode's start.
    x_start: f64,
    ctrl: Vec<f64>,
    gym_obs: Vec<f64>,
    rng: Rng,
}

/// Builds the MuJoCo env `name` with optional parameter overrides (JSON).
pub fn make(name: &str, params: Option<&serde_json::Value>) -> Result<MultiGoalEnv> {
    let (kind, task) = match name {
        "reacher6" => (
            Kind::Reacher,
            Task::Reacher(with_params(ReacherConfig::default(), params)?),
        ),
        "pusher6" => (
            Kind::Pusher,
            Task::Pusher(with_params(PusherConfig::default(), params)?),
        ),
        "walker2d" => (
            Kind::Walker2d,
            Task::Locomotion(with_params(
                LocomotionConfig::for_kind(Kind::Walker2d),
                params,
            )?),
        ),
        "humanoid" => (
            Kind::Humanoid,
            Task::Locomotion(with_params(
                LocomotionConfig::for_kind(Kind::Humanoid),
                params,
            )?),
        ),
        other => {
            return Err(Error::UnknownEnv {
                name: other.into(),
                known: MUJOCO_ENVS.join(", "),
            })
        }
    };
    MultiGoalEnv::new(name, kind, task)
}

impl MultiGoalEnv {
    fn new(name: &str, kind: Kind, task: Task) -> Result<Self> {
        let gym = GymEnv::new(kind)?;
        let (num_modes, max_steps, params, obs_dim) = match &task {
            Task::Reacher(c) => {
                if c.num_modes < 1
                    || c.max_steps < 1
                    || c.target_radius.is_nan()
                    || c.target_radius <= 0.0
                {
                    return Err(Error::config(
                        "env.params",
                        "reacher6 needs num_modes ≥ 1, max_steps ≥ 1, target_radius > 0",
                    ));
                }
                (c.num_modes, c.max_steps, serde_json::to_value(c), 6)
            }
            Task::Pusher(c) => {
                if c.goals.is_empty() || c.max_steps < 1 {
                    return Err(Error::config(
                        "env.params",
                        "pusher6 needs at least one goal and max_steps ≥ 1",
                    ));
                }
                (c.goals.len(), c.max_steps, serde_json::to_value(c), 20)
            }
            Task::Locomotion(c) => {
                let bad = |x: f64| !x.is_finite() || x < 0.0;
                if c.max_steps < 1
                    || bad(c.reset_noise)
                    || bad(c.balance_anchor)
                    || bad(c.balance_speed_cost)
                    || bad(c.speed_cap)
                {
                    return Err(Error::config(
                        "env.params",
                        "max_steps ≥ 1 and reset_noise, balance_anchor, balance_speed_cost, speed_cap ≥ 0 required",
                    ));
                }
                (3, c.max_steps, serde_json::to_value(c), gym.obs_dim())
            }
        };
        let ctrl_scale = match kind {
            Kind::Pusher => 2.0,
            Kind::Humanoid => 0.4,
            _ => 1.0,
        };
        let spec = EnvSpec {
            id: name.to_string(),
            obs_dim,
            act_dim: gym.act_dim(),
            num_modes,
            max_steps,
            params: params.expect("config serialises"),
        };
        Ok(MultiGoalEnv {
            ctrl: vec![0.0; gym.act_dim()],
            gym_obs: vec![0.0; gym.obs_dim()],
            task,
            gym,
            spec,
            ctrl_scale,
            mode: 0,
            t: 0,
            x_start: 0.0,
            rng: seeded(0),
        })
    }

    /// The underlying gymnasium task (state, bodies).
    pub fn gym(&self) -> &GymEnv {
        &self.gym
    }

    /// Reacher: distance of the fingertip to the current mode's target; Pusher:
    /// distance of the object to the current goal; `None` for locomotion.
    fn goal_dist(&self) -> Option<f64> {
        let (p, g) = match &self.task {
            Task::Reacher(c) => (self.gym.body_pos(0), c.target(self.mode)),
            Task::Pusher(_) => (self.gym.body_pos(1), {
                let g = self.gym.body_pos(2);
                [g[0], g[1]]
            }),
            Task::Locomotion(_) => return None,
        };
        Some(((p[0] - g[0]).powi(2) + (p[1] - g[1]).powi(2)).sqrt())
    }

    fn write_obs(&self, obs: &mut [f32]) {
        let g = &self.gym_obs;
        match &self.task {
            // cos q0, cos q1, sin q0, sin q1, q̇0, q̇1 (target and tip-target vector dropped).
            Task::Reacher(_) => {
                for (o, i) in obs.iter_mut().zip([0, 1, 2, 3, 6, 7]) {
                    *o = g[i] as f32;
                }
            }
            // qpos[:7], qvel[:7], tip, object (goal position dropped).
            Task::Pusher(_) => {
                for (o, x) in obs.iter_mut().zip(&g[..20]) {
                    *o = *x as f32;
                }
            }
            Task::Locomotion(_) => {
                for (o, x) in obs.iter_mut().zip(g) {
                    *o = *x as f32;
                }
            }
        }
    }

    fn rewards(&self, s: &GymStep) -> (f64, f64) {
        match &self.task {
            // gymnasium's reward is the goal's; without the goal only the control cost is left.
            Task::Reacher(_) | Task::Pusher(_) => (-s.ctrl_cost, s.reward),
            Task::Locomotion(c) => {
                let dx = self.gym.sim.data.qpos()[0] - self.x_start;
                locomotion_rewards(self.gym.kind, c, self.mode, s, dx)
            }
        }
    }
}

impl Env for MultiGoalEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64, mode: Option<usize>, obs: &mut [f32]) -> usize {
        self.rng = seeded(seed);
        self.mode = match mode {
            Some(m) => {
                assert!(m < self.spec.num_modes, "mode {m} out of range");
                m
            }
            None => self.rng.gen_range(0..self.spec.num_modes),
        };
        self.t = 0;
        let mut qpos = self.gym.init_qpos.clone();
        let mut qvel = self.gym.init_qvel.clone();
        let (nq, nv) = (qpos.len(), qvel.len());
        let rng = &mut self.rng;
        match &self.task {
            Task::Reacher(c) => {
                qpos[0] = uniform(rng, PI);
                qpos[1] = uniform(rng, PI / 2.0);
                qpos[2..4].copy_from_slice(&c.target(self.mode));
                for v in &mut qvel[..2] {
                    *v = uniform(rng, 0.005);
                }
            }
            Task::Pusher(c) => {
                qpos[nq - 4..nq - 2].copy_from_slice(&c.cylinder);
                qpos[nq - 2..].copy_from_slice(&c.goals[self.mode]);
                for v in &mut qvel[..nv - 4] {
                    *v = uniform(rng, 0.005);
                }
            }
            Task::Locomotion(c) => {
                for q in qpos.iter_mut() {
                    *q += uniform(rng, c.reset_noise);
                }
                for v in qvel.iter_mut() {
                    *v += uniform(rng, c.reset_noise);
                }
            }
        }
        self.gym
            .set_state(&qpos, &qvel)
            .expect("state sizes come from the model");
        self.x_start = qpos[0];
        self.gym.observe(&mut self.gym_obs);
        self.write_obs(obs);
        self.mode
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> StepResult {
        for (c, a) in self.ctrl.iter_mut().zip(action) {
            *c = f64::from(*a) * self.ctrl_scale;
        }
        let s = self.gym.step(&self.ctrl, &mut self.gym_obs);
        self.t += 1;
        self.write_obs(obs);
        let (reward, eval) = self.rewards(&s);
        let terminated = match &self.task {
            Task::Locomotion(c) => c.terminate_when_unhealthy && s.terminated,
            _ => false,
        };
        StepResult {
            reward: reward as f32,
            eval_reward: eval as f32,
            terminated,
            truncated: !terminated && self.t >= self.spec.max_steps,
        }
    }

    fn mode(&self) -> usize {
        self.mode
    }

    fn goal_distance(&self) -> Option<f64> {
        self.goal_dist()
    }

    fn dt(&self) -> Option<f64> {
        Some(self.gym.sim.dt())
    }

    fn state(&self) -> Option<serde_json::Value> {
        let s = self.gym.sim.save_state();
        Some(serde_json::json!({
            "mode": self.mode,
            "t": self.t,
            "x_start": self.x_start,
            "rng": self.rng.state(),
            "time": s.time,
            "qpos": s.qpos,
            "qvel": s.qvel,
            "act": s.act,
            "qacc_warmstart": s.qacc_warmstart,
        }))
    }

    fn set_state(&mut self, s: &serde_json::Value) -> Result<()> {
        let id = self.spec.id.clone();
        let get = |k: &str| -> Result<Vec<f64>> { super::state_field(&id, s, k) };
        let mode: usize = super::state_field(&id, s, "mode")?;
        if mode >= self.spec.num_modes {
            return Err(Error::Env {
                env: id,
                why: format!("saved mode {mode} out of range"),
            });
        }
        let rng: [u64; 4] = super::state_field(&id, s, "rng")?;
        let sim = imitate_mujoco::sim::SimState {
            time: super::state_field(&id, s, "time")?,
            qpos: get("qpos")?,
            qvel: get("qvel")?,
            act: get("act")?,
            qacc_warmstart: get("qacc_warmstart")?,
        };
        self.gym.sim.load_state(&sim)?;
        self.rng = Rng::from_state(rng).ok_or_else(|| Error::Env {
            env: id.clone(),
            why: "saved random state is all zero".into(),
        })?;
        self.t = super::state_field(&id, s, "t")?;
        // States saved before the anchor existed lack it; only the anchor reads it.
        self.x_start = match s.get("x_start") {
            Some(_) => super::state_field(&id, s, "x_start")?,
            None => sim.qpos.first().copied().unwrap_or(0.0),
        };
        self.mode = mode;
        Ok(())
    }

    fn position(&self) -> Option<[f32; 2]> {
        let p = match &self.task {
            Task::Reacher(_) => self.gym.body_pos(0),
            Task::Pusher(_) => self.gym.body_pos(1),
            Task::Locomotion(_) => {
                let q = self.gym.sim.data.qpos();
                [q[0], q[1], 0.0]
            }
        };
        Some([p[0] as f32, p[1] as f32])
    }

    fn x_offset(&self) -> Option<f64> {
        match &self.task {
            Task::Locomotion(_) => Some(self.gym.sim.data.qpos()[0] - self.x_start),
            Task::Reacher(_) | Task::Pusher(_) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(v: f64, healthy: bool) -> GymStep {
        GymStep {
            x_velocity: v,
            healthy,
            terminated: !healthy,
            ctrl_cost: 0.25,
            contact_cost: 0.125,
            ..GymStep::default()
        }
    }

    /// The default shared reward is the alive bonus minus the costs; the
    /// authors' pays for speed either way and −100·0.3 for a fall; the
    /// evaluation reward is the mode's either way.
    #[test]
    fn shared_rewards_are_the_alive_bonus_or_the_authors() {
        let mut c = LocomotionConfig::for_kind(Kind::Humanoid);
        let (shared, eval) = locomotion_rewards(Kind::Humanoid, &c, 1, &step(-2.0, true), 0.0);
        assert_eq!(shared, 5.0 - 0.375);
        assert_eq!(eval, 5.0 - 0.375 + 1.25 * 2.0);
        c.shared_reward = SharedReward::Authors;
        let (shared, eval2) = locomotion_rewards(Kind::Humanoid, &c, 1, &step(-2.0, true), 0.0);
        assert_eq!(shared, 0.6 * 1.25 * 2.0 + 0.3);
        assert_eq!(eval2, eval);
        let (fall, _) = locomotion_rewards(Kind::Humanoid, &c, 2, &step(2.0, false), 0.0);
        assert_eq!(fall, 0.6 * 1.25 * 2.0 - 30.0);
        c.terminate_when_unhealthy = false;
        let (down, _) = locomotion_rewards(Kind::Humanoid, &c, 2, &step(2.0, false), 0.0);
        assert_eq!(down, 0.6 * 1.25 * 2.0);
        let w = LocomotionConfig {
            shared_reward: SharedReward::Authors,
            ..LocomotionConfig::for_kind(Kind::Walker2d)
        };
        let (shared, eval) = locomotion_rewards(Kind::Walker2d, &w, 0, &step(3.0, true), 0.0);
        assert_eq!(shared, 0.6 * 3.0 + 0.3);
        assert_eq!(eval, 1.0 - 0.375 + 3.0);
    }

    /// That `c` costs the balance mode's evaluation reward `paid` more than
    /// the plain Humanoid config does on a step at `v` with offset `dx`, and
    /// costs no other mode, nor the shared reward, anything.
    fn assert_balance_cost(c: &LocomotionConfig, v: f64, dx: f64, paid: f64) {
        let plain = LocomotionConfig::for_kind(Kind::Humanoid);
        for mode in 0..3 {
            let (s0, e0) = locomotion_rewards(Kind::Humanoid, &plain, mode, &step(v, true), dx);
            let (s1, e1) = locomotion_rewards(Kind::Humanoid, c, mode, &step(v, true), dx);
            assert_eq!(s1, s0);
            let cost = if mode == 2 { paid } else { 0.0 };
            assert!(
                (e0 - e1 - cost).abs() < 1e-12,
                "v {v} mode {mode}: {e0} {e1}"
            );
        }
    }

    /// A negative `key` is refused, and the default (0) is not recorded in
    /// `plain`'s parameters.
    fn assert_balance_param_checked(key: &str, plain: &LocomotionConfig) {
        let p = serde_json::json!({ key: -1.0 });
        assert!(make("humanoid", Some(&p)).is_err(), "{key}");
        let zero = serde_json::to_value(plain).unwrap();
        assert!(zero.get(key).is_none(), "{zero}");
    }

    /// The anchor costs the balance mode `anchor·|dx|` and no other mode
    /// anything; the shared reward never sees it.
    #[test]
    fn the_balance_anchor_costs_the_offset_in_the_balance_mode_only() {
        let plain = LocomotionConfig::for_kind(Kind::Humanoid);
        let c = LocomotionConfig {
            balance_anchor: 0.5,
            ..plain.clone()
        };
        assert_balance_cost(&c, 0.1, -0.4, 0.5 * 0.4);
        assert_balance_param_checked("balance_anchor", &plain);
    }

    /// The speed cost charges the balance mode `cost·min(|v_x|, 0.2)` either
    /// way and no other mode anything; it is not recorded at 0.
    #[test]
    fn the_balance_speed_cost_is_bounded_and_balance_only() {
        let plain = LocomotionConfig::for_kind(Kind::Humanoid);
        let c = LocomotionConfig {
            balance_speed_cost: 10.0,
            ..plain.clone()
        };
        for (v, paid) in [(0.05, 0.5), (-0.05, 0.5), (-3.0, 2.0)] {
            assert_balance_cost(&c, v, 1.0, paid);
        }
        assert_balance_param_checked("balance_speed_cost", &plain);
    }

    /// The cap bounds the forward and backward modes' speed term from above
    /// only (running the wrong way costs as before) and leaves the balance
    /// mode and the shared reward alone.
    #[test]
    fn the_speed_cap_bounds_the_running_modes_speed_term() {
        let plain = LocomotionConfig::for_kind(Kind::Walker2d);
        let c = LocomotionConfig {
            speed_cap: 2.0,
            ..plain.clone()
        };
        let r = |c: &LocomotionConfig, mode, v| {
            locomotion_rewards(Kind::Walker2d, c, mode, &step(v, true), 0.0)
        };
        // (mode, v_x, how much the cap takes away)
        for (mode, v, cut) in [
            (0, 3.0, 1.0),
            (0, 1.5, 0.0),
            (0, -3.0, 0.0),
            (1, -3.5, 1.5),
            (1, 3.0, 0.0),
            (2, 3.0, 0.0),
        ] {
            let ((s0, e0), (s1, e1)) = (r(&plain, mode, v), r(&c, mode, v));
            assert_eq!(s1, s0);
            assert!(
                (e0 - e1 - cut).abs() < 1e-12,
                "mode {mode} v {v}: {e0} {e1}"
            );
        }
        let p = serde_json::json!({ "speed_cap": -1.0 });
        assert!(make("walker2d", Some(&p)).is_err());
        let p = serde_json::json!({ "speed_cap": 2.5 });
        let capped = make("walker2d", Some(&p)).unwrap();
        let zero = serde_json::to_value(&plain).unwrap();
        assert!(zero.get("speed_cap").is_none(), "{zero}");
        assert!(super::super::same_dynamics(&capped.spec().params, &zero));
    }

    /// In a real episode the anchored balance reward falls behind the plain
    /// one by exactly `anchor·Σ|x_t − x_0|`, and experts and demonstrations of
    /// the plain env serve the anchored one.
    #[test]
    fn an_anchored_episode_pays_for_its_offset() {
        let p = serde_json::json!({ "balance_anchor": 2.0 });
        let mut a = make("walker2d", Some(&p)).unwrap();
        let mut b = make("walker2d", None).unwrap();
        assert!(super::super::same_dynamics(
            &a.spec().params,
            &b.spec().params
        ));
        let n = a.spec().obs_dim;
        let (mut oa, mut ob) = (vec![0.0; n], vec![0.0; n]);
        a.reset(3, Some(2), &mut oa);
        b.reset(3, Some(2), &mut ob);
        let x0 = a.gym().sim.data.qpos()[0];
        let act = vec![0.3f32; a.spec().act_dim];
        let (mut diff, mut offsets) = (0.0, 0.0);
        for _ in 0..30 {
            let ra = a.step(&act, &mut oa);
            let rb = b.step(&act, &mut ob);
            assert_eq!(oa, ob);
            assert_eq!(ra.reward, rb.reward);
            diff += f64::from(rb.eval_reward - ra.eval_reward);
            offsets += (a.gym().sim.data.qpos()[0] - x0).abs();
            if ra.terminated {
                break;
            }
        }
        assert!(offsets > 1e-3, "the body moved: {offsets}");
        assert!(
            (diff - 2.0 * offsets).abs() < 1e-3 * (1.0 + offsets),
            "{diff} vs {offsets}"
        );
    }

    /// The default is left out of the recorded parameters, so demonstration
    /// files and experts written before the key existed still match; a
    /// typo is refused naming the parameters there are.
    #[test]
    fn the_default_shared_reward_is_not_recorded() {
        let alive = serde_json::to_value(LocomotionConfig::for_kind(Kind::Walker2d)).unwrap();
        assert!(alive.get("shared_reward").is_none(), "{alive}");
        let p = serde_json::json!({ "shared_reward": "authors" });
        let c = with_params(LocomotionConfig::for_kind(Kind::Walker2d), Some(&p)).unwrap();
        assert_eq!(c.shared_reward, SharedReward::Authors);
        assert_eq!(
            serde_json::to_value(&c).unwrap()["shared_reward"],
            "authors"
        );
        let bad = serde_json::json!({ "shared_reward": "mine" });
        assert!(with_params(LocomotionConfig::for_kind(Kind::Walker2d), Some(&bad)).is_err());
        let typo = serde_json::json!({ "shared": "authors" });
        let e = (with_params(LocomotionConfig::for_kind(Kind::Walker2d), Some(&typo)))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`shared`") && e.contains("shared_reward") && e.contains("reset_noise"),
            "{e}"
        );
        let env = make("humanoid", Some(&p)).unwrap();
        assert_eq!(env.spec().params["shared_reward"], "authors");
        // The experts and demonstrations of the default serve it; other parameters do not.
        let default = make("humanoid", None).unwrap().spec().params.clone();
        assert!(super::super::same_dynamics(&default, &env.spec().params));
        let noise = serde_json::json!({ "reset_noise": 0.02 });
        let other = make("humanoid", Some(&noise))
            .unwrap()
            .spec()
            .params
            .clone();
        assert!(!super::super::same_dynamics(&default, &other));
    }
}
