//! Environments with behaviour modes.
//!
//! Every task here has `K` behaviour modes (reach target k, circle k, run
//! forward/backward, ...). The mode is an argument of [`Env::reset`]; the
//! training reward never depends on it, while [`StepResult::eval_reward`] scores
//! the step *for the current mode*, which is what the paper's per-mode task
//! reward averages. [`Expert`]s produce the demonstrations.

#[cfg(feature = "mujoco")]
pub mod mujoco;
pub mod trajectory2d;
pub mod vec_env;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::rng::Rng;

pub use trajectory2d::{Trajectory2d, Trajectory2dConfig, Trajectory2dExpert, Variant};
pub use vec_env::VecEnv;

/// What a learner needs to know about an environment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvSpec {
    /// Registry name, e.g. `trajectory2d`.
    pub id: String,
    /// Observation width.
    pub obs_dim: usize,
    /// Action width; actions are expected in `[-1, 1]`.
    pub act_dim: usize,
    /// Number of behaviour modes `K`.
    pub num_modes: usize,
    /// Episode length at which `truncated` is set.
    pub max_steps: usize,
    /// The env's own parameters (JSON), stored in demonstration files so that a
    /// file made for other parameters is refused.
    pub params: serde_json::Value,
}

/// The outcome of one [`Env::step`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepResult {
    /// Training reward (mode-independent; often zero or a control cost).
    pub reward: f32,
    /// Evaluation reward of this step for the current mode.
    pub eval_reward: f32,
    /// The episode ended in a terminal state (no bootstrapping).
    pub terminated: bool,
    /// The episode was cut by the time limit (bootstrap from the last state).
    pub truncated: bool,
}

impl StepResult {
    /// Whether the episode is over for either reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// A single environment instance.
pub trait Env: Send {
    /// Sizes and identity.
    fn spec(&self) -> &EnvSpec;
    /// Starts an episode in `mode` (or a mode drawn from `seed` if `None`),
    /// writes the first observation into `obs` and returns the mode.
    fn reset(&mut self, seed: u64, mode: Option<usize>, obs: &mut [f32]) -> usize;
    /// Applies `action` and writes the next observation into `obs`.
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> StepResult;
    /// The mode of the running episode.
    fn mode(&self) -> usize;
    /// A 2-D point that summarises the state for plots (the agent's position,
    /// a fingertip, a torso), if the env has one.
    fn position(&self) -> Option<[f32; 2]> {
        None
    }
    /// Distance of the thing the current mode moves (a fingertip, an
    /// object) to the mode's goal, for envs that have goals.
    fn goal_distance(&self) -> Option<f64> {
        None
    }
    /// Seconds of simulated time per step, for envs with physical time
    /// (velocities in m/s are displacement / (steps · dt)).
    fn dt(&self) -> Option<f64> {
        None
    }
    /// The root's x displacement since the episode began (locomotion
    /// tasks), which their observation leaves out: the privileged input an
    /// expert may be given (`ExpertConfig::privileged_x_offset`), never an
    /// imitator's.
    fn x_offset(&self) -> Option<f64> {
        None
    }
    /// The running episode's full state, for a checkpoint from which a run
    /// continues bit for bit (`None`: this env cannot be checkpointed).
    fn state(&self) -> Option<serde_json::Value> {
        None
    }
    /// An error met by the last reset or step, taken once. The built-in envs
    /// never fail; an env backed by another language (a Python gymnasium
    /// env) can raise, and since a step has no error channel of its own it
    /// then returns a terminal result and leaves the error here for
    /// [`VecEnv`] to return.
    fn take_error(&mut self) -> Option<Error> {
        None
    }
    /// Restores a [`Env::state`].
    fn set_state(&mut self, _state: &serde_json::Value) -> Result<()> {
        Err(Error::Env {
            env: self.spec().id.clone(),
            why: "this env cannot restore a saved state".into(),
        })
    }
}

/// The [`Env`] methods a wrapper (a struct with an `inner: Box<dyn Env>`)
/// passes through unchanged: the spec, the running episode's queries and the
/// error channel, so no wrapper can forget one (a lost `take_error` would
/// hide a Python env's exception).
///
/// `forward_env_queries!(except_spec)`: all of them but the spec, for a
/// wrapper that changes it.
macro_rules! forward_env_queries {
    () => {
        fn spec(&self) -> &$crate::env::EnvSpec {
            self.inner.spec()
        }
        $crate::env::forward_env_queries!(except_spec);
    };
    (except_spec) => {
        fn mode(&self) -> usize {
            self.inner.mode()
        }
        fn position(&self) -> Option<[f32; 2]> {
            self.inner.position()
        }
        fn goal_distance(&self) -> Option<f64> {
            self.inner.goal_distance()
        }
        fn dt(&self) -> Option<f64> {
            self.inner.dt()
        }
        fn x_offset(&self) -> Option<f64> {
            self.inner.x_offset()
        }
        fn take_error(&mut self) -> Option<$crate::Error> {
            self.inner.take_error()
        }
    };
}
pub(crate) use forward_env_queries;

/// Reads a field of a saved env state, naming the env on failure.
pub fn state_field<T: serde::de::DeserializeOwned>(
    env: &str,
    state: &serde_json::Value,
    key: &str,
) -> Result<T> {
    serde_json::from_value(state.get(key).cloned().unwrap_or(serde_json::Value::Null)).map_err(
        |e| Error::Env {
            env: env.to_string(),
            why: format!("saved state field `{key}`: {e}"),
        },
    )
}

/// Builds identical fresh environments (one per parallel worker).
pub type EnvFactory = Box<dyn Fn() -> Result<Box<dyn Env>>>;

/// A per-mode demonstrator: acts from the observation and the mode it shows.
pub trait Expert: Send {
    /// Writes the expert's action for `obs` in `mode` into `action`. `env`
    /// is the env it acts in, after the step that gave `obs`: an expert
    /// trained with privileged inputs reads them there ([`Env::x_offset`]).
    fn act(&mut self, env: &dyn Env, obs: &[f32], mode: usize, rng: &mut Rng, action: &mut [f32]);

    /// The folder a trained expert was loaded from (None: scripted). The
    /// demonstrations it makes record it, so that an evaluation of an
    /// imitator normalises against the experts it imitated.
    fn source(&self) -> Option<&std::path::Path> {
        None
    }
}

/// The envs that need no native library.
pub const CORE_ENVS: &[&str] = &["trajectory2d", "trajectory2d-code"];

/// Every env the registry knows: the core ones and, with the `mujoco`
/// feature, `reacher6`, `pusher6`, `walker2d`, `humanoid`.
pub fn names() -> Vec<&'static str> {
    #[allow(unused_mut)]
    let mut v = CORE_ENVS.to_vec();
    #[cfg(feature = "mujoco")]
    v.extend_from_slice(mujoco::MUJOCO_ENVS);
    v
}

/// Builds an environment of the registry by name with its default
/// parameters; `params` (JSON, may be partial) overrides fields.
pub fn make(name: &str, params: Option<&serde_json::Value>) -> Result<Box<dyn Env>> {
    #[cfg(feature = "mujoco")]
    if mujoco::MUJOCO_ENVS.contains(&name) {
        return Ok(Box::new(mujoco::make(name, params)?));
    }
    match name {
        "trajectory2d" | "trajectory2d-code" => {
            let base = if name == "trajectory2d" {
                Trajectory2dConfig::default()
            } else {
                Trajectory2dConfig::code_variant()
            };
            Ok(Box::new(Trajectory2d::new(with_params(base, params)?)?))
        }
        other => Err(Error::UnknownEnv {
            name: other.to_string(),
            known: names().join(", "),
        }),
    }
}

/// A factory of identical envs for `name` with `params` (a JSON table, may be
/// empty). One env is built at once, so that a bad name or parameter fails
/// here, with its message.
pub fn factory(
    name: &str,
    params: &serde_json::Map<String, serde_json::Value>,
) -> Result<EnvFactory> {
    let p = (!params.is_empty()).then(|| serde_json::Value::Object(params.clone()));
    make(name, p.as_ref())?;
    let name = name.to_string();
    Ok(Box::new(move || make(&name, p.as_ref())))
}

/// The scripted expert of a core environment.
pub fn make_expert(spec: &EnvSpec) -> Result<Box<dyn Expert>> {
    match spec.id.as_str() {
        "trajectory2d" => {
            let cfg: Trajectory2dConfig = serde_json::from_value(spec.params.clone())
                .map_err(|e| Error::config("env.params", e.to_string()))?;
            Ok(Box::new(Trajectory2dExpert::new(cfg)))
        }
        other => Err(Error::UnknownEnv {
            name: other.to_string(),
            known: CORE_ENVS.join(", "),
        }),
    }
}

/// `base`, or `base` with the fields of `params` overlaid (see [`merge_json`]).
pub fn with_params<T: Serialize + serde::de::DeserializeOwned>(
    base: T,
    params: Option<&serde_json::Value>,
) -> Result<T> {
    match params {
        Some(p) => merge_json(&base, p),
        None => Ok(base),
    }
}

/// Env parameters that change only a reward (the shared training reward, or
/// the balance costs and speed cap an expert trains on), not the dynamics or the
/// observations: an expert or a demonstration file made without them serves
/// a run with them, and the other way round.
pub const REWARD_ONLY_PARAMS: &[&str] = &[
    "shared_reward",
    "balance_anchor",
    "balance_speed_cost",
    "speed_cap",
];

/// Whether env parameters `a` and `b` make the same dynamics and evaluation
/// (equal but for [`REWARD_ONLY_PARAMS`]).
pub fn same_dynamics(a: &serde_json::Value, b: &serde_json::Value) -> bool {
    let strip = |v: &serde_json::Value| {
        let mut v = v.clone();
        if let Some(o) = v.as_object_mut() {
            for k in REWARD_ONLY_PARAMS {
                o.remove(*k);
            }
        }
        v
    };
    strip(a) == strip(b)
}

/// Overlays the fields of `patch` on `base` (both as JSON objects), refusing
/// unknown fields so that a typo is an error rather than a silent default.
/// A key `base` does not serialise may still be a field (one left out at its
/// default); the config's `deny_unknown_fields` decides.
pub fn merge_json<T: Serialize + serde::de::DeserializeOwned>(
    base: &T,
    patch: &serde_json::Value,
) -> Result<T> {
    let mut v = serde_json::to_value(base).expect("config serialises");
    let mut absent = Vec::new();
    let known = match (v.as_object_mut(), patch.as_object()) {
        (Some(obj), Some(p)) => {
            let known = obj.keys().cloned().collect::<Vec<_>>().join(", ");
            for (k, val) in p {
                if !obj.contains_key(k) {
                    absent.push(k.clone());
                }
                obj.insert(k.clone(), val.clone());
            }
            known
        }
        _ => {
            return Err(Error::config(
                "env.params",
                "expected a table of parameters",
            ))
        }
    };
    serde_json::from_value(v).map_err(|e| {
        let msg = e.to_string();
        match absent
            .iter()
            .find(|k| msg.contains(&format!("unknown field `{k}`")))
        {
            Some(k) => {
                // serde names every field, those left out at their default too
                let fields = msg.split_once("expected ").map_or(known.clone(), |(_, r)| {
                    r.trim_start_matches("one of ").replace('`', "")
                });
                Error::config(k, format!("unknown parameter (known: {fields})"))
            }
            None => Error::config("env.params", msg),
        }
    })
}
