//! One module per subcommand.

pub mod demos;
pub mod eval;
pub mod plot;
pub mod report;
pub mod task_ppo;
pub mod train;

use anyhow::Result;

/// `imitate list`.
pub fn list() -> Result<()> {
    println!("environments:");
    for n in crate::envs::names() {
        println!("  {n}");
    }
    println!("methods (--algo):");
    for (n, d) in imitate::algos::METHODS {
        println!("  {n:<22} {d}");
    }
    Ok(())
}

/// Parses `key=value` env parameters into a JSON table (values as JSON, else strings).
pub fn env_params(kv: &[String]) -> Result<serde_json::Map<String, serde_json::Value>> {
    let mut m = serde_json::Map::new();
    for s in kv {
        let (k, v) = s
            .split_once('=')
            .ok_or_else(|| anyhow::anyhow!("--env-param `{s}`: expected KEY=VALUE"))?;
        let val =
            serde_json::from_str(v).unwrap_or_else(|_| serde_json::Value::String(v.to_string()));
        m.insert(k.to_string(), val);
    }
    Ok(m)
}
