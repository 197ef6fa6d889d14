//! The four gymnasium v5 tasks, step for step: same model files, frame skip,
//! observation and reward (checked against recorded gymnasium values by the
//! fixture test, `tests/gymnasium_fixture.rs`).
//!
//! This layer knows nothing of modes; [`crate::multigoal`] builds the paper's
//! multi-goal tasks on top of it (other initial states, goals, rewards).

use std::sync::OnceLock;

use crate::{Error, Result};

use crate::sim::{shared, SharedModel, Sim};

/// Which gymnasium task.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// `Reacher-v5`: 2-DoF arm, `reacher.xml`, frame skip 2.
    Reacher,
    /// `Pusher-v5`: 7-DoF arm pushing a cylinder, `pusher_v5.xml`, frame skip 5.
    Pusher,
    /// `Walker2d-v5`: planar biped, `walker2d_v5.xml`, frame skip 4.
    Walker2d,
    /// `Humanoid-v5`: 17 actuators, `humanoid.xml`, frame skip 5.
    Humanoid,
}

static REACHER: OnceLock<std::result::Result<SharedModel, String>> = OnceLock::new();
static PUSHER: OnceLock<std::result::Result<SharedModel, String>> = OnceLock::new();
static WALKER: OnceLock<std::result::Result<SharedModel, String>> = OnceLock::new();
static HUMANOID: OnceLock<std::result::Result<SharedModel, String>> = OnceLock::new();

impl Kind {
    /// gymnasium's id of the task.
    pub fn gym_id(self) -> &'static str {
        match self {
            Kind::Reacher => "Reacher-v5",
            Kind::Pusher => "Pusher-v5",
            Kind::Walker2d => "Walker2d-v5",
            Kind::Humanoid => "Humanoid-v5",
        }
    }

    /// The compiled model, shared by the whole process.
    pub fn model(self) -> Result<SharedModel> {
        match self {
            Kind::Reacher => shared(
                &REACHER,
                "reacher.xml",
                include_str!("../assets/reacher.xml"),
            ),
            Kind::Pusher => shared(
                &PUSHER,
                "pusher_v5.xml",
                include_str!("../assets/pusher_v5.xml"),
            ),
            Kind::Walker2d => shared(
                &WALKER,
                "walker2d_v5.xml",
                include_str!("../assets/walker2d_v5.xml"),
            ),
            Kind::Humanoid => shared(
                &HUMANOID,
                "humanoid.xml",
                include_str!("../assets/humanoid.xml"),
            ),
        }
    }

    fn frame_skip(self) -> usize {
        match self {
            Kind::Reacher => 2,
            Kind::Pusher | Kind::Humanoid => 5,
            Kind::Walker2d => 4,
        }
    }
}

/// What a gymnasium step reports beside the observation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GymStep {
    /// gymnasium's reward.
    pub reward: f64,
    /// gymnasium's `terminated` (Walker2d and Humanoid when unhealthy).
    pub terminated: bool,
    /// Forward velocity of the torso (Walker2d) or mass centre (Humanoid); 0 otherwise.
    pub x_velocity: f64,
    /// The control cost `w·Σa²` (positive), of the unclipped action.
    pub ctrl_cost: f64,
    /// Reacher: fingertip–target distance; Pusher: object–goal distance.
    pub dist: f64,
    /// Pusher: object–fingertip distance.
    pub near: f64,
    /// Walker2d and Humanoid: whether the state is healthy.
    pub healthy: bool,
    /// Humanoid: contact cost (positive).
    pub contact_cost: f64,
}

/// A gymnasium v5 MuJoCo task.
pub struct GymEnv {
    /// Which task.
    pub kind: Kind,
    /// The simulation.
    pub sim: Sim,
    /// `qpos` of the model's default pose (gymnasium's `init_qpos`).
    pub init_qpos: Vec<f64>,
    /// gymnasium's `init_qvel` (zeros).
    pub init_qvel: Vec<f64>,
    /// Body indices the observation and reward use (task-specific order).
    bodies: Vec<usize>,
}

impl GymEnv {
    /// A task in the `mj_resetData` state at the default pose.
    pub fn new(kind: Kind) -> Result<GymEnv> {
        let sim = Sim::new(kind.model()?, kind.frame_skip());
        let names: &[&str] = match kind {
            Kind::Reacher => &["fingertip", "target"],
            Kind::Pusher => &["tips_arm", "object", "goal"],
            Kind::Walker2d | Kind::Humanoid => &[],
        };
        let bodies = names
            .iter()
            .map(|n| sim.body(n))
            .collect::<Result<Vec<_>>>()?;
        let init_qpos = sim.data.qpos().to_vec();
        let init_qvel = sim.data.qvel().to_vec();
        Ok(GymEnv {
            kind,
            sim,
            init_qpos,
            init_qvel,
            bodies,
        })
    }

    /// Observation width of the gymnasium task (10, 23, 17, 348).
    pub fn obs_dim(&self) -> usize {
        let m = self.sim.model().ffi();
        let (nq, nv, nbody) = (m.nq as usize, m.nv as usize, m.nbody as usize);
        match self.kind {
            Kind::Reacher => 10,
            Kind::Pusher => 23,
            Kind::Walker2d => nq + nv - 1,
            Kind::Humanoid => nq - 2 + nv + (nbody - 1) * (10 + 6 + 6) + (nv - 6),
        }
    }

    /// Action width.
    pub fn act_dim(&self) -> usize {
        self.sim.model().ffi().nu as usize
    }

    /// Sets the state (gymnasium's `set_state`), checking the lengths.
    pub fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<()> {
        let (nq, nv) = (self.init_qpos.len(), self.init_qvel.len());
        if qpos.len() != nq || qvel.len() != nv {
            return Err(Error::Shape {
                what: format!("{} state (qpos, qvel)", self.kind.gym_id()),
                expected: format!("({nq}, {nv})"),
                got: format!("({}, {})", qpos.len(), qvel.len()),
            });
        }
        self.sim.set_state(qpos, qvel);
        Ok(())
    }

    /// Position of the `i`-th task body (see `new`).
    pub fn body_pos(&self, i: usize) -> [f64; 3] {
        self.sim.xpos(self.bodies[i])
    }

    /// Horizontal mass centre of the whole model (gymnasium's Humanoid
    /// `mass_center`: mass-weighted `xipos`).
    pub fn mass_center_x(&self) -> f64 {
        let mass = self.sim.model().body_mass();
        let xipos = self.sim.data.xipos();
        let total: f64 = mass.iter().sum();
        mass.iter().zip(xipos).map(|(m, p)| m * p[0]).sum::<f64>() / total
    }

    /// One env step with the raw `action`; writes the gymnasium observation
    /// into `obs` (length [`Self::obs_dim`]).
    pub fn step(&mut self, action: &[f64], obs: &mut [f64]) -> GymStep {
        let sq: f64 = action.iter().map(|a| a * a).sum();
        let before = match self.kind {
            Kind::Walker2d => self.sim.data.qpos()[0],
            Kind::Humanoid => self.mass_center_x(),
            _ => 0.0,
        };
        self.sim.step(action);
        let mut out = GymStep::default();
        match self.kind {
            Kind::Reacher => {
                out.dist = norm3(sub(self.body_pos(0), self.body_pos(1)));
                out.ctrl_cost = sq;
                out.reward = -out.dist - out.ctrl_cost;
            }
            Kind::Pusher => {
                out.near = norm3(sub(self.body_pos(1), self.body_pos(0)));
                out.dist = norm3(sub(self.body_pos(1), self.body_pos(2)));
                out.ctrl_cost = 0.1 * sq;
                out.reward = -out.dist - out.ctrl_cost - 0.5 * out.near;
            }
            Kind::Walker2d => {
                out.x_velocity = (self.sim.data.qpos()[0] - before) / self.sim.dt();
                out.healthy = self.healthy();
                out.ctrl_cost = 1e-3 * sq;
                out.reward = out.x_velocity + f64::from(u8::from(out.healthy)) - out.ctrl_cost;
                out.terminated = !out.healthy;
            }
            Kind::Humanoid => {
                out.x_velocity = (self.mass_center_x() - before) / self.sim.dt();
                out.healthy = self.healthy();
                // gymnasium's Humanoid charges `data.ctrl`, which holds the raw action.
                out.ctrl_cost = 0.1 * sq;
                let c: f64 = self
                    .sim
                    .data
                    .cfrc_ext()
                    .iter()
                    .flat_map(|f| f.iter())
                    .map(|v| v * v)
                    .sum();
                out.contact_cost = (5e-7 * c).min(10.0);
                out.reward = 1.25 * out.x_velocity + 5.0 * f64::from(u8::from(out.healthy))
                    - out.ctrl_cost
                    - out.contact_cost;
                out.terminated = !out.healthy;
            }
        }
        self.observe(obs);
        out
    }

    /// Walker2d: torso height in (0.8, 2) and angle in (-1, 1); Humanoid:
    /// height in (1, 2); always true otherwise.
    pub fn healthy(&self) -> bool {
        let q = self.sim.data.qpos();
        match self.kind {
            Kind::Walker2d => q[1] > 0.8 && q[1] < 2.0 && q[2] > -1.0 && q[2] < 1.0,
            Kind::Humanoid => q[2] > 1.0 && q[2] < 2.0,
            _ => true,
        }
    }

    /// Writes the gymnasium observation of the current state into `obs`.
    pub fn observe(&self, obs: &mut [f64]) {
        let d = &self.sim.data;
        let (q, v) = (d.qpos(), d.qvel());
        let mut w = Writer { out: obs, at: 0 };
        match self.kind {
            Kind::Reacher => {
                w.put(q[..2].iter().map(|t| t.cos()));
                w.put(q[..2].iter().map(|t| t.sin()));
                w.put(q[2..].iter().copied());
                w.put(v[..2].iter().copied());
                w.put(sub(self.body_pos(0), self.body_pos(1))[..2].iter().copied());
            }
            Kind::Pusher => {
                w.put(q[..7].iter().copied());
                w.put(v[..7].iter().copied());
                for i in 0..3 {
                    w.put(self.body_pos(i).into_iter());
                }
            }
            Kind::Walker2d => {
                w.put(q[1..].iter().copied());
                w.put(v.iter().map(|x| x.clamp(-10.0, 10.0)));
            }
            Kind::Humanoid => {
                w.put(q[2..].iter().copied());
                w.put(v.iter().copied());
                w.put(d.cinert()[1..].iter().flat_map(|x| x.iter().copied()));
                w.put(d.cvel()[1..].iter().flat_map(|x| x.iter().copied()));
                w.put(d.qfrc_actuator()[6..].iter().copied());
                w.put(d.cfrc_ext()[1..].iter().flat_map(|x| x.iter().copied()));
            }
        }
        debug_assert_eq!(w.at, obs.len(), "observation width");
    }
}

/// Sequential writer into an observation buffer.
struct Writer<'a> {
    out: &'a mut [f64],
    at: usize,
}

impl Writer<'_> {
    fn put(&mut self, it: impl Iterator<Item = f64>) {
        for x in it {
            self.out[self.at] = x;
            self.at += 1;
        }
    }
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn norm3(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}
