//! Strict settings trees: a config's defaults, overlaid by a file and by
//! `key.path=value` assignments, where every key must already exist.
//!
//! Configs are plain serde structs; overlaying them as TOML tables lets one
//! code path serve `--config` files, `--set` flags and a run directory's
//! `config.toml`, and lets each refusal name the full key and the keys that
//! exist beside it. Keys under a `*_params` table are free-form (an env's
//! parameters are checked by the env).

use serde::{de::DeserializeOwned, Serialize};
use toml::{Table, Value};

use crate::error::{Error, Result};

/// Parses `key=value`; the value is read as TOML (`3`, `1e-3`, `true`,
/// `[100, 100]`, `"x"`), and as a plain string if it is not TOML.
pub fn parse_assignment(s: &str) -> Result<(String, Value)> {
    let (key, raw) = s
        .split_once('=')
        .ok_or_else(|| Error::config(s, "expected KEY=VALUE"))?;
    let value = toml::from_str::<Table>(&format!("v = {raw}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| Value::String(raw.to_string()));
    Ok((key.trim().to_string(), value))
}

fn free_form(path: &str) -> bool {
    path.split('.').any(|p| p.ends_with("_params"))
}

fn unknown(path: &str, part: &str, table: &Table) -> Error {
    Error::config(
        path,
        format!(
            "unknown key `{part}` (known here: {})",
            table.keys().cloned().collect::<Vec<_>>().join(", ")
        ),
    )
}

/// Whether the dotted `key` names a value in `root`.
pub fn has_key(root: &Table, key: &str) -> bool {
    let mut node = root;
    let mut parts = key.split('.').peekable();
    while let Some(p) = parts.next() {
        match (node.get(p), parts.peek()) {
            (Some(_), None) => return true,
            (Some(Value::Table(t)), Some(_)) => node = t,
            _ => return false,
        }
    }
    false
}

/// Sets `key` (dotted path) in `root` to `value`; every part of the path must
/// exist, except below a free-form `*_params` table.
pub fn set(root: &mut Table, key: &str, value: Value) -> Result<()> {
    let parts: Vec<&str> = key.split('.').collect();
    let mut node = root;
    for (i, part) in parts.iter().enumerate() {
        let path = parts[..=i].join(".");
        let free = free_form(&parts[..i].join("."));
        if i + 1 == parts.len() {
            if !node.contains_key(*part) && !free {
                return Err(unknown(key, part, node));
            }
            node.insert(part.to_string(), value);
            return Ok(());
        }
        if !node.contains_key(*part) {
            if !free && !part.ends_with("_params") {
                return Err(unknown(key, part, node));
            }
            node.insert(part.to_string(), Value::Table(Table::new()));
        }
        node = match node.get_mut(*part) {
            Some(Value::Table(t)) => t,
            _ => return Err(Error::config(key, format!("`{path}` is not a table"))),
        };
    }
    Ok(())
}

/// Overlays `over` onto `base`, key by key; a key `base` lacks is an error
/// (naming its full path, `prefix` first) unless it lies below `*_params`.
pub fn merge(base: &mut Table, over: &Table, prefix: &str) -> Result<()> {
    for (k, v) in over {
        let path = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match (base.get_mut(k), v) {
            (Some(Value::Table(b)), Value::Table(o)) if !free_form(&path) => merge(b, o, &path)?,
            (Some(slot), _) => *slot = v.clone(),
            (None, _) if free_form(prefix) || k.ends_with("_params") => {
                base.insert(k.clone(), v.clone());
            }
            (None, _) => return Err(unknown(&path, k, base)),
        }
    }
    Ok(())
}

/// A serialisable config as a table.
pub fn to_table<T: Serialize>(cfg: &T) -> Result<Table> {
    Table::try_from(cfg).map_err(|e| Error::config("<config>", e.to_string()))
}

/// A table read back into a config; `what` names the source in errors.
pub fn from_table<T: DeserializeOwned>(t: Table, what: &str) -> Result<T> {
    Value::Table(t)
        .try_into()
        .map_err(|e: toml::de::Error| Error::config(what, e.message().to_string()))
}

/// `cfg` with `key=value` assignments applied strictly. A key the table
/// lacks may still be a field: an `Option` that is `None` is left out of
/// the serialised table. So it is tried, and refused with `set`'s error
/// (naming the keys that exist) if the config does not take it.
pub fn apply<T: Serialize + DeserializeOwned>(cfg: &T, sets: &[String]) -> Result<T> {
    let mut t = to_table(cfg)?;
    for s in sets {
        let (k, v) = parse_assignment(s)?;
        if let Err(unknown) = set(&mut t, &k, v.clone()) {
            let mut tried = t.clone();
            if !insert_leaf(&mut tried, &k, v) {
                return Err(unknown);
            }
            match from_table::<T>(tried.clone(), &k) {
                Ok(_) => t = tried,
                Err(e) if e.to_string().contains("unknown field") => return Err(unknown),
                // A field after all, given a value of the wrong type.
                Err(e) => return Err(e),
            }
        }
    }
    from_table(t, "--set")
}

/// Inserts `value` at dotted `key` whose parent tables all exist; false if one does not.
fn insert_leaf(root: &mut Table, key: &str, value: Value) -> bool {
    let (parents, leaf) = match key.rsplit_once('.') {
        Some((p, l)) => (p.split('.').collect::<Vec<_>>(), l),
        None => (vec![], key),
    };
    let mut node = root;
    for p in parents {
        node = match node.get_mut(p) {
            Some(Value::Table(t)) => t,
            _ => return false,
        };
    }
    node.insert(leaf.to_string(), value);
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An `Option` field that is `None` (absent from the table) can be set;
    /// an unknown key is still refused with the keys that exist.
    #[test]
    fn apply_sets_an_absent_option_and_refuses_unknown_keys() {
        #[derive(Serialize, serde::Deserialize, Default, Debug, PartialEq)]
        #[serde(default, deny_unknown_fields)]
        struct Inner {
            n: usize,
            maybe: Option<usize>,
        }
        #[derive(Serialize, serde::Deserialize, Default, Debug, PartialEq)]
        #[serde(default, deny_unknown_fields)]
        struct Outer {
            inner: Inner,
            top: Option<f32>,
        }
        let c = apply(
            &Outer::default(),
            &["inner.maybe=3".into(), "top=0.5".into(), "inner.n=2".into()],
        )
        .unwrap();
        assert_eq!(
            c.inner,
            Inner {
                n: 2,
                maybe: Some(3)
            }
        );
        assert_eq!(c.top, Some(0.5));
        let e = apply(&Outer::default(), &["inner.mayb=3".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown key `mayb`") && e.contains("n"), "{e}");
        let e = apply(&Outer::default(), &["inner.maybe=\"x\"".into()])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("inner.maybe") && !e.contains("unknown key"),
            "{e}"
        );
    }

    fn table(s: &str) -> Table {
        toml::from_str(s).unwrap()
    }

    #[test]
    fn unknown_keys_are_refused_with_their_path() {
        let mut base = table("a = 1\n[b]\nc = 2\n");
        let e = merge(&mut base, &table("[b]\nd = 3\n"), "")
            .unwrap_err()
            .to_string();
        assert!(e.contains("`b.d`") && e.contains("known here: c"), "{e}");
        let e = set(&mut base, "b.c.x", Value::Integer(1))
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a table"), "{e}");
        assert!(set(&mut base, "zz", Value::Integer(1)).is_err());
        set(&mut base, "b.c", Value::Integer(7)).unwrap();
        assert_eq!(base["b"]["c"].as_integer(), Some(7));
    }

    #[test]
    fn params_tables_are_free_form() {
        let mut base = table("env_params = {}\n");
        merge(&mut base, &table("[env_params]\nnum_modes = 6\n"), "").unwrap();
        set(&mut base, "env_params.max_steps", Value::Integer(50)).unwrap();
        assert_eq!(base["env_params"]["num_modes"].as_integer(), Some(6));
        assert_eq!(base["env_params"]["max_steps"].as_integer(), Some(50));
    }

    #[test]
    fn assignments_parse_as_toml_else_string() {
        assert_eq!(parse_assignment("a.b=3").unwrap().1, Value::Integer(3));
        assert_eq!(
            parse_assignment("x=[1, 2]")
                .unwrap()
                .1
                .as_array()
                .unwrap()
                .len(),
            2
        );
        assert_eq!(
            parse_assignment("env=reacher6").unwrap().1,
            Value::String("reacher6".into())
        );
        assert!(parse_assignment("novalue").is_err());
    }
}
