//! The environment registry of the binary: the core crate's tasks (and, once
//! the MuJoCo crate provides them, its tasks).

use anyhow::Result;
use imitate::env::{self, EnvSpec, Expert};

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
    env::make(name, p.as_ref())?;
    let name = name.to_string();
    Ok(Box::new(move || env::make(&name, p.as_ref())))
}

/// The scripted expert of an env, if it has one.
pub fn expert(spec: &EnvSpec) -> Result<Box<dyn Expert>> {
    Ok(env::make_expert(spec)?)
}

/// Every env name.
pub fn names() -> Vec<&'static str> {
    env::CORE_ENVS.to_vec()
}
