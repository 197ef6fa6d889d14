//! The 2D trajectory task of the Ess-InfoGAIL paper (after InfoGAIL's).
//!
//! An agent starts at the origin and moves at constant speed in the plane.
//! Mode `k` is a circle through the origin: half of the modes circle
//! counter-clockwise above the x-axis, half clockwise below it, with radii
//! 5, 10, 15, ... (K = 4 gives the four circles of the paper's Figure 1:
//! centres (0,5), (0,10), (0,-5), (0,-10)). The evaluation reward of a step is
//! `-| |p - centre_k| - radius_k |`: zero exactly on the mode's circle. The
//! training reward is zero: the task has no mode-independent reward.
//!
//! Two variants share the modes and the reward:
//! - [`Variant::Paper`] (default), as the paper's text describes it: the action
//!   `a ∈ [-1,1]²` *is* the direction of motion (`atan2(a_y, a_x)`; a zero
//!   vector moves along +x), and the observation is the last five positions
//!   `p_{t-4..t}` (10 numbers, the start position repeated before step 4).
//! - [`Variant::Code`], as the authors' code has it: the action `a ∈ [-1,1]`
//!   turns the heading by `a·π/4`, and the observation is `[x, y, heading]`.
//!
//! Both scale observations by `obs_scale` (0.1, as the authors' code does).

use std::f64::consts::{FRAC_PI_4, PI};

use serde::{Deserialize, Serialize};

use super::{Env, EnvSpec, Expert, StepResult};
use crate::error::{Error, Result};
use crate::rng::{normal, seeded, Rng};
use rand::Rng as _;

/// Which formulation of the task (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Variant {
    /// Direction action, position-history observation (the paper's text).
    #[default]
    Paper,
    /// Heading-change action, `[x, y, heading]` observation (the authors' code).
    Code,
}

/// Parameters of the 2D trajectory task.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Trajectory2dConfig {
    /// Task formulation.
    pub variant: Variant,
    /// Number of circles (behaviour modes).
    pub num_modes: usize,
    /// Radius of the smallest circle; circle `j` of each side has radius `(j+1)·base_radius`.
    pub base_radius: f64,
    /// Distance travelled per step.
    pub step_len: f64,
    /// Episode length.
    pub max_steps: usize,
    /// Factor applied to every observation entry.
    pub obs_scale: f64,
    /// Positions in the paper variant's observation (t-4..t is 5).
    pub history: usize,
    /// Standard deviation (radians) of the scripted experts' direction noise.
    pub expert_noise: f64,
    /// Gain (radians per unit of radial error) with which the experts steer back to their circle.
    pub expert_gain: f64,
}

impl Default for Trajectory2dConfig {
    fn default() -> Self {
        Trajectory2dConfig {
            variant: Variant::Paper,
            num_modes: 4,
            base_radius: 5.0,
            step_len: 0.1,
            max_steps: 60,
            obs_scale: 0.1,
            history: 5,
            expert_noise: 0.1,
            expert_gain: 1.0,
        }
    }
}

impl Trajectory2dConfig {
    /// The authors' code formulation with its constants.
    pub fn code_variant() -> Self {
        Trajectory2dConfig {
            variant: Variant::Code,
            ..Default::default()
        }
    }

    fn validate(&self) -> Result<()> {
        if self.num_modes == 0 {
            return Err(Error::config("num_modes", "must be at least 1"));
        }
        if !(self.step_len > 0.0 && self.base_radius > 0.0 && self.obs_scale > 0.0) {
            return Err(Error::config(
                "step_len/base_radius/obs_scale",
                "must be positive",
            ));
        }
        if self.max_steps == 0 || self.history == 0 {
            return Err(Error::config("max_steps/history", "must be at least 1"));
        }
        Ok(())
    }

    /// `(centre, radius, +1 for counter-clockwise / -1 for clockwise)` of mode `k`.
    pub fn circle(&self, k: usize) -> ([f64; 2], f64, f64) {
        let upper = self.num_modes.div_ceil(2);
        let (side, j) = if k < upper {
            (1.0, k)
        } else {
            (-1.0, k - upper)
        };
        let r = self.base_radius * (j + 1) as f64;
        ([0.0, side * r], r, side)
    }

    fn obs_dim(&self) -> usize {
        match self.variant {
            Variant::Paper => 2 * self.history,
            Variant::Code => 3,
        }
    }
    fn act_dim(&self) -> usize {
        match self.variant {
            Variant::Paper => 2,
            Variant::Code => 1,
        }
    }
}

/// The evaluation reward of being at `p` in mode `k`.
pub fn circle_reward(cfg: &Trajectory2dConfig, k: usize, p: [f64; 2]) -> f64 {
    let (c, r, _) = cfg.circle(k);
    -((p[0] - c[0]).hypot(p[1] - c[1]) - r).abs()
}

/// The 2D trajectory environment.
#[derive(Clone, Debug)]
pub struct Trajectory2d {
    cfg: Trajectory2dConfig,
    spec: EnvSpec,
    pos: [f64; 2],
    heading: f64,
    /// Ring of past positions, oldest first.
    hist: Vec<[f64; 2]>,
    t: usize,
    mode: usize,
}

impl Trajectory2d {
    /// Builds the env, validating its parameters.
    pub fn new(cfg: Trajectory2dConfig) -> Result<Self> {
        cfg.validate()?;
        let spec = EnvSpec {
            id: "trajectory2d".into(),
            obs_dim: cfg.obs_dim(),
            act_dim: cfg.act_dim(),
            num_modes: cfg.num_modes,
            max_steps: cfg.max_steps,
            params: serde_json::to_value(&cfg).expect("config serialises"),
        };
        Ok(Trajectory2d {
            hist: vec![[0.0; 2]; cfg.history],
            cfg,
            spec,
            pos: [0.0; 2],
            heading: 0.0,
            t: 0,
            mode: 0,
        })
    }

    /// The parameters.
    pub fn config(&self) -> &Trajectory2dConfig {
        &self.cfg
    }

    fn write_obs(&self, obs: &mut [f32]) {
        let s = self.cfg.obs_scale;
        match self.cfg.variant {
            Variant::Paper => {
                for (o, p) in obs.chunks_exact_mut(2).zip(&self.hist) {
                    o[0] = (p[0] * s) as f32;
                    o[1] = (p[1] * s) as f32;
                }
            }
            Variant::Code => {
                obs[0] = (self.pos[0] * s) as f32;
                obs[1] = (self.pos[1] * s) as f32;
                obs[2] = (self.heading * s) as f32;
            }
        }
    }
}

impl Env for Trajectory2d {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64, mode: Option<usize>, obs: &mut [f32]) -> usize {
        self.mode = match mode {
            Some(m) => {
                assert!(m < self.cfg.num_modes, "mode {m} out of range");
                m
            }
            None => seeded(seed).gen_range(0..self.cfg.num_modes),
        };
        self.pos = [0.0; 2];
        self.heading = 0.0;
        self.hist.iter_mut().for_each(|p| *p = [0.0; 2]);
        self.t = 0;
        self.write_obs(obs);
        self.mode
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> StepResult {
        match self.cfg.variant {
            Variant::Paper => {
                let (ax, ay) = (action[0] as f64, action[1] as f64);
                // atan2(0, 0) = 0: a zero vector moves along +x.
                self.heading = ay.atan2(ax);
            }
            Variant::Code => {
                let a = (action[0] as f64).clamp(-1.0, 1.0);
                self.heading += a * FRAC_PI_4;
            }
        }
        self.pos[0] += self.cfg.step_len * self.heading.cos();
        self.pos[1] += self.cfg.step_len * self.heading.sin();
        self.hist.rotate_left(1);
        *self.hist.last_mut().unwrap() = self.pos;
        self.t += 1;
        self.write_obs(obs);
        StepResult {
            // No mode-independent task reward exists here; a mode-specific one
            // would leak the label to the learner.
            reward: 0.0,
            eval_reward: circle_reward(&self.cfg, self.mode, self.pos) as f32,
            terminated: false,
            truncated: self.t >= self.cfg.max_steps,
        }
    }

    fn mode(&self) -> usize {
        self.mode
    }

    fn position(&self) -> Option<[f32; 2]> {
        Some([self.pos[0] as f32, self.pos[1] as f32])
    }

    fn state(&self) -> Option<serde_json::Value> {
        Some(serde_json::json!({
            "pos": self.pos,
            "heading": self.heading,
            "hist": self.hist,
            "t": self.t,
            "mode": self.mode,
        }))
    }

    fn set_state(&mut self, s: &serde_json::Value) -> Result<()> {
        let hist: Vec<[f64; 2]> = super::state_field("trajectory2d", s, "hist")?;
        let mode: usize = super::state_field("trajectory2d", s, "mode")?;
        if hist.len() != self.hist.len() || mode >= self.cfg.num_modes {
            return Err(Error::Env {
                env: "trajectory2d".into(),
                why: "saved state does not fit this env's parameters".into(),
            });
        }
        self.pos = super::state_field("trajectory2d", s, "pos")?;
        self.heading = super::state_field("trajectory2d", s, "heading")?;
        self.t = super::state_field("trajectory2d", s, "t")?;
        self.hist = hist;
        self.mode = mode;
        Ok(())
    }
}

/// Stochastic scripted circle-follower: heads along the tangent of its circle
/// (plus half the turn of one step, so chords stay on the circle), steers back
/// in proportion to the radial error and adds Gaussian direction noise.
/// It reads only the observation, like a learned policy would.
#[derive(Clone, Debug)]
pub struct Trajectory2dExpert {
    cfg: Trajectory2dConfig,
}

impl Trajectory2dExpert {
    /// An expert for the env with these parameters.
    pub fn new(cfg: Trajectory2dConfig) -> Self {
        Trajectory2dExpert { cfg }
    }

    /// The noise-free direction the expert of mode `k` wants at `p`.
    pub fn desired_heading(&self, p: [f64; 2], k: usize) -> f64 {
        let (c, r, side) = self.cfg.circle(k);
        let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
        let phi = dy.atan2(dx);
        let err = dx.hypot(dy) - r;
        let tangent = phi + side * PI / 2.0;
        let half_turn = side * self.cfg.step_len / (2.0 * r);
        tangent + half_turn + side * (self.cfg.expert_gain * err).atan()
    }
}

fn wrap_angle(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

impl Expert for Trajectory2dExpert {
    fn act(&mut self, _env: &dyn Env, obs: &[f32], mode: usize, rng: &mut Rng, action: &mut [f32]) {
        let s = self.cfg.obs_scale;
        let noise = self.cfg.expert_noise * normal(rng) as f64;
        match self.cfg.variant {
            Variant::Paper => {
                let n = obs.len();
                let p = [obs[n - 2] as f64 / s, obs[n - 1] as f64 / s];
                let h = self.desired_heading(p, mode) + noise;
                action[0] = h.cos() as f32;
                action[1] = h.sin() as f32;
            }
            Variant::Code => {
                let p = [obs[0] as f64 / s, obs[1] as f64 / s];
                let heading = obs[2] as f64 / s;
                let turn = wrap_angle(self.desired_heading(p, mode) + noise - heading);
                action[0] = (turn / FRAC_PI_4).clamp(-1.0, 1.0) as f32;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run_expert(cfg: Trajectory2dConfig, mode: usize) -> (f64, [f32; 2]) {
        let mut env = Trajectory2d::new(cfg.clone()).unwrap();
        let mut ex = Trajectory2dExpert::new(cfg);
        let mut rng = seeded(5);
        let mut obs = vec![0.0; env.spec().obs_dim];
        let mut act = vec![0.0; env.spec().act_dim];
        env.reset(0, Some(mode), &mut obs);
        let mut total = 0.0;
        loop {
            ex.act(&env, &obs, mode, &mut rng, &mut act);
            let r = env.step(&act, &mut obs);
            total += r.eval_reward as f64;
            if r.done() {
                break;
            }
        }
        (total / env.spec().max_steps as f64, env.position().unwrap())
    }

    #[test]
    fn circles_match_the_paper() {
        let cfg = Trajectory2dConfig::default();
        let c: Vec<_> = (0..4).map(|k| cfg.circle(k)).collect();
        assert_eq!(c[0], ([0.0, 5.0], 5.0, 1.0));
        assert_eq!(c[1], ([0.0, 10.0], 10.0, 1.0));
        assert_eq!(c[2], ([0.0, -5.0], 5.0, -1.0));
        assert_eq!(c[3], ([0.0, -10.0], 10.0, -1.0));
        // every circle passes through the start
        for k in 0..4 {
            assert!(circle_reward(&cfg, k, [0.0, 0.0]).abs() < 1e-12);
        }
    }

    #[test]
    fn experts_stay_on_their_circle_and_modes_differ() {
        for cfg in [
            Trajectory2dConfig::default(),
            Trajectory2dConfig::code_variant(),
        ] {
            let ends: Vec<[f32; 2]> = (0..4)
                .map(|k| {
                    let (mean_r, end) = run_expert(cfg.clone(), k);
                    assert!(
                        mean_r > -0.05,
                        "{:?} mode {k}: mean reward {mean_r}",
                        cfg.variant
                    );
                    end
                })
                .collect();
            // upper modes end above the axis, lower below; radii differ in curvature
            assert!(ends[0][1] > 0.0 && ends[1][1] > 0.0 && ends[2][1] < 0.0 && ends[3][1] < 0.0);
            assert!(ends[0][1] > ends[1][1] + 0.1, "{ends:?}");
        }
    }

    #[test]
    fn paper_observation_is_position_history() {
        let mut env = Trajectory2d::new(Trajectory2dConfig::default()).unwrap();
        let mut obs = vec![0.0; 10];
        env.reset(1, Some(0), &mut obs);
        assert!(obs.iter().all(|&x| x == 0.0));
        env.step(&[1.0, 0.0], &mut obs);
        env.step(&[0.0, 1.0], &mut obs);
        // last two positions: (0.1, 0) and (0.1, 0.1), scaled by 0.1
        assert!((obs[6] - 0.01).abs() < 1e-7 && obs[7].abs() < 1e-7);
        assert!((obs[8] - 0.01).abs() < 1e-7 && (obs[9] - 0.01).abs() < 1e-7);
        assert!(obs[..6].iter().all(|&x| x == 0.0));
    }

    #[test]
    fn random_mode_comes_from_the_seed() {
        let mut env = Trajectory2d::new(Trajectory2dConfig::default()).unwrap();
        let mut obs = vec![0.0; 10];
        let a = env.reset(42, None, &mut obs);
        let b = env.reset(42, None, &mut obs);
        assert_eq!(a, b);
        let seen: std::collections::BTreeSet<_> =
            (0..64).map(|s| env.reset(s, None, &mut obs)).collect();
        assert_eq!(seen.len(), 4);
    }
}
