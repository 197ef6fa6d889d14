//! Named f32 tensors on disk in the `safetensors` format, so that weights open
//! from Python with `safetensors.numpy.load_file` (or any other reader).
//! Free-form string metadata (e.g. the config as JSON) rides in the header.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::error::{Error, Result};

/// A set of named tensors plus string metadata.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TensorStore {
    /// name -> (shape, row-major values)
    pub tensors: BTreeMap<String, (Vec<usize>, Vec<f32>)>,
    /// Header metadata (configs as JSON, format versions, ...).
    pub metadata: BTreeMap<String, String>,
}

impl TensorStore {
    /// Adds (or replaces) a tensor; `values.len()` must equal the shape's product.
    pub fn insert(&mut self, name: impl Into<String>, shape: Vec<usize>, values: &[f32]) {
        assert_eq!(shape.iter().product::<usize>(), values.len());
        self.tensors.insert(name.into(), (shape, values.to_vec()));
    }

    /// Puts a JSON value into the metadata (resume points keep their
    /// counters, random and env states there).
    pub fn put_json(&mut self, key: &str, v: serde_json::Value) {
        self.metadata.insert(key.to_string(), v.to_string());
    }

    /// Reads a JSON value of the metadata.
    pub fn get_json<T: serde::de::DeserializeOwned>(&self, key: &str) -> Result<T> {
        let text = self
            .metadata
            .get(key)
            .ok_or_else(|| Error::config("resume", format!("the checkpoint lacks `{key}`")))?;
        serde_json::from_str(text)
            .map_err(|e| Error::config("resume", format!("checkpoint field `{key}`: {e}")))
    }

    /// A random generator saved with [`TensorStore::put_json`] of its state.
    pub fn get_rng(&self, key: &str) -> Result<crate::rng::Rng> {
        crate::rng::Rng::from_state(self.get_json(key)?)
            .ok_or_else(|| Error::config("resume", format!("`{key}` is an all-zero random state")))
    }

    /// The values of `name`, which must have exactly `shape`.
    pub fn get(&self, name: &str, shape: &[usize]) -> Result<&[f32]> {
        let (s, v) = self.tensors.get(name).ok_or_else(|| Error::Shape {
            what: format!("checkpoint tensor `{name}`"),
            expected: format!("{shape:?}"),
            got: "no such tensor".into(),
        })?;
        if s != shape {
            return Err(Error::Shape {
                what: format!("checkpoint tensor `{name}`"),
                expected: format!("{shape:?}"),
                got: format!("{s:?}"),
            });
        }
        Ok(v)
    }

    /// Writes the store to `path` (overwrites: callers decide about existing files).
    pub fn save(&self, path: &Path) -> Result<()> {
        let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = self
            .tensors
            .iter()
            .map(|(k, (s, v))| {
                (
                    k.clone(),
                    s.clone(),
                    v.iter().flat_map(|x| x.to_le_bytes()).collect(),
                )
            })
            .collect();
        let views = bytes
            .iter()
            .map(|(k, s, b)| {
                TensorView::new(Dtype::F32, s.clone(), b)
                    .map(|v| (k.clone(), v))
                    .map_err(|e| Error::format(path, e.to_string()))
            })
            .collect::<Result<Vec<_>>>()?;
        let meta: HashMap<String, String> = self.metadata.clone().into_iter().collect();
        let buf = safetensors::serialize(views, &Some(meta))
            .map_err(|e| Error::format(path, e.to_string()))?;
        crate::files::write_atomic(path, &buf)
    }

    /// Reads a store written by [`TensorStore::save`] (f32 tensors only).
    pub fn load(path: &Path) -> Result<Self> {
        let buf = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let st = SafeTensors::deserialize(&buf)
            .map_err(|e| Error::format(path, format!("not a safetensors file: {e}")))?;
        let (_, header) = SafeTensors::read_metadata(&buf)
            .map_err(|e| Error::format(path, format!("bad safetensors header: {e}")))?;
        let mut out = TensorStore::default();
        if let Some(m) = header.metadata() {
            out.metadata = m.clone().into_iter().collect();
        }
        for (name, view) in st.tensors() {
            if view.dtype() != Dtype::F32 {
                return Err(Error::format(
                    path,
                    format!("tensor `{name}` is {:?}, expected F32", view.dtype()),
                ));
            }
            let vals: Vec<f32> = view
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            if let Some(i) = vals.iter().position(|v| !v.is_finite()) {
                return Err(Error::format(
                    path,
                    format!("tensor `{name}` holds a non-finite value ({}) at {i}: refusing weights a diverged run left", vals[i]),
                ));
            }
            out.tensors.insert(name, (view.shape().to_vec(), vals));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{Activation, Mlp, MlpConfig};

    #[test]
    fn mlp_round_trips_through_a_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("w.safetensors");
        let mut rng = crate::rng::seeded(0);
        let cfg = MlpConfig::new(3, &[4], 2, Activation::Tanh);
        let a = Mlp::new(cfg.clone(), &mut rng).unwrap();
        let mut store = TensorStore::default();
        for (n, s, v) in a.tensors("pi") {
            store.insert(n, s, v);
        }
        store.metadata.insert("config".into(), "{}".into());
        store.save(&path).unwrap();
        let back = TensorStore::load(&path).unwrap();
        assert_eq!(back, store);
        let mut b = Mlp::new(cfg, &mut crate::rng::seeded(9)).unwrap();
        assert_ne!(a.params, b.params);
        b.load("pi", &back).unwrap();
        assert_eq!(a.params, b.params);
        // A wrong shape is refused with a clear error.
        let wrong = Mlp::new(
            MlpConfig::new(3, &[5], 2, Activation::Tanh),
            &mut crate::rng::seeded(1),
        );
        let err = wrong.unwrap().load("pi", &back).unwrap_err().to_string();
        assert!(err.contains("pi.0.weight"), "{err}");
    }

    #[test]
    fn garbage_file_is_a_format_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.safetensors");
        std::fs::write(&path, b"not a tensor file").unwrap();
        assert!(matches!(
            TensorStore::load(&path),
            Err(Error::Format { .. })
        ));
    }
}
