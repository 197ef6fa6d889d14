//! `--set a.b.c=value` overrides on any serialisable config, so every field is
//! reachable from the command line without a flag per field.

use anyhow::{anyhow, bail, Context, Result};
use serde::{de::DeserializeOwned, Serialize};

/// Applies `key=value` assignments (value parsed as TOML, else taken as a
/// string) to `cfg`. Unknown keys are an error that lists the known ones.
pub fn apply<T: Serialize + DeserializeOwned>(cfg: &T, sets: &[String]) -> Result<T> {
    if sets.is_empty() {
        return Ok(toml::from_str(&toml::to_string(cfg)?)?);
    }
    let mut root = toml::Value::try_from(cfg)?;
    for s in sets {
        let (key, raw) = s
            .split_once('=')
            .ok_or_else(|| anyhow!("--set `{s}`: expected KEY=VALUE"))?;
        let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {raw}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(raw.to_string()));
        let mut node = &mut root;
        let parts: Vec<&str> = key.split('.').collect();
        for (i, part) in parts.iter().enumerate() {
            let table = node.as_table_mut().ok_or_else(|| {
                anyhow!("--set `{key}`: `{}` is not a table", parts[..i].join("."))
            })?;
            if i + 1 == parts.len() {
                if !table.contains_key(*part) && !key.starts_with("env_params.") {
                    bail!(
                        "--set `{key}`: unknown field `{part}` (known: {})",
                        table.keys().cloned().collect::<Vec<_>>().join(", ")
                    );
                }
                table.insert(part.to_string(), value.clone());
                break;
            }
            if !table.contains_key(*part) {
                if parts[0] == "env_params" {
                    table.insert(part.to_string(), toml::Value::Table(Default::default()));
                } else {
                    bail!(
                        "--set `{key}`: unknown field `{part}` (known: {})",
                        table.keys().cloned().collect::<Vec<_>>().join(", ")
                    );
                }
            }
            node = table.get_mut(*part).unwrap();
        }
    }
    let s = toml::to_string(&root)?;
    toml::from_str(&s).with_context(|| format!("applying --set {}", sets.join(" ")))
}
