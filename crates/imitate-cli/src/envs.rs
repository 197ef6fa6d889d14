//! The environment registry of the binary: the core crate's tasks and, with
//! the default `mujoco` feature, the MuJoCo crate's.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use imitate::env::{self, Env, EnvSpec, Expert};
use imitate::rl::expert::PolicyExpert;

/// Standard deviation of the noise the stored experts act with (the authors':
/// `tanh(mean) + N(0, 0.1²)`).
pub const EXPERT_NOISE: f32 = 0.1;

fn make(name: &str, params: Option<&serde_json::Value>) -> imitate::Result<Box<dyn Env>> {
    #[cfg(feature = "mujoco")]
    if imitate_mujoco::MUJOCO_ENVS.contains(&name) {
        return imitate_mujoco::make_boxed(name, params);
    }
    match env::make(name, params) {
        Err(imitate::Error::UnknownEnv { name, .. }) => Err(imitate::Error::UnknownEnv {
            name,
            known: names().join(", "),
        }),
        r => r,
    }
}

/// A factory of identical envs for `name` with `params` (JSON table, may be empty).
pub fn factory(
    name: &str,
    params: &serde_json::Map<String, serde_json::Value>,
) -> Result<env::EnvFactory> {
    let p = if params.is_empty() {
        None
    } else {
        Some(serde_json::Value::Object(params.clone()))
    };
    // Build one now so that a bad name or parameter fails here, with its message.
    make(name, p.as_ref())?;
    let name = name.to_string();
    Ok(Box::new(move || make(&name, p.as_ref())))
}

/// Where `imitate expert` puts an env's experts by default.
pub fn default_expert_dir(env: &str) -> PathBuf {
    PathBuf::from(format!("experts/{env}"))
}

/// The demonstrator of an env: its scripted expert, or else the trained
/// per-mode experts stored in `dir` (default `experts/ENV`).
pub fn expert(spec: &EnvSpec, dir: Option<&Path>) -> Result<Box<dyn Expert>> {
    match env::make_expert(spec) {
        Err(imitate::Error::UnknownEnv { .. }) => {}
        // A scripted expert exists (or its parameters are wrong: say so).
        r => return Ok(r?),
    }
    let dir = dir
        .map(Path::to_path_buf)
        .unwrap_or_else(|| default_expert_dir(&spec.id));
    let e = PolicyExpert::load(&dir, spec, EXPERT_NOISE).with_context(|| {
        format!(
            "env `{}` has no scripted expert and its trained experts could not be loaded from {} \
             (train them with `imitate expert --env {} --mode K` for every mode)",
            spec.id,
            dir.display(),
            spec.id
        )
    })?;
    Ok(Box::new(e))
}

/// Every env name.
pub fn names() -> Vec<&'static str> {
    #[allow(unused_mut)]
    let mut v = env::CORE_ENVS.to_vec();
    #[cfg(feature = "mujoco")]
    v.extend_from_slice(imitate_mujoco::MUJOCO_ENVS);
    v
}
