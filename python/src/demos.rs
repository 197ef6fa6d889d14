//! Demonstration sets for Python: the project's `.npz` files, sets built by
//! the experts of a built-in env, and sets made from a user's arrays, all
//! through the checks of [`imitate::data::DemoSet`].

use std::path::PathBuf;

use imitate::data::{build::build_demo_set, DemoConfig, DemoSet, Transitions};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::{bytes_f32, bytes_i64, f32_bytes, py_err};

/// The env id of a set made from arrays before it meets an env: `train`
/// binds it to the env it trains on.
pub const UNBOUND: &str = "";

/// A validated demonstration set.
#[pyclass(frozen)]
pub struct DemoData {
    pub set: DemoSet,
}

fn i64_bytes(v: impl IntoIterator<Item = i64>) -> Vec<u8> {
    v.into_iter().flat_map(|x| x.to_ne_bytes()).collect()
}

#[pymethods]
impl DemoData {
    /// Reads and validates a `.npz` demonstration file.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        Ok(DemoData {
            set: DemoSet::load(&path).map_err(py_err)?,
        })
    }

    /// Builds a set with the experts of built-in env `env_id` (the scripted
    /// ones of the 2D task, the committed trained ones of the MuJoCo tasks):
    /// `per_mode` steps per mode, imbalanced by `imbalance_ratio`, a balanced
    /// labeled share `label_fraction`.
    #[staticmethod]
    #[pyo3(signature = (env_id, params_json=None, per_mode=None, imbalance_ratio=None, label_fraction=None, seed=None))]
    fn build(
        py: Python<'_>,
        env_id: &str,
        params_json: Option<&str>,
        per_mode: Option<usize>,
        imbalance_ratio: Option<f64>,
        label_fraction: Option<f64>,
        seed: Option<u64>,
    ) -> PyResult<Self> {
        let params = params_json
            .map(serde_json::from_str::<serde_json::Value>)
            .transpose()
            .map_err(|e| PyValueError::new_err(format!("env params are not JSON: {e}")))?;
        let d = DemoConfig::default();
        let cfg = DemoConfig {
            per_mode: per_mode.unwrap_or(d.per_mode),
            imbalance_ratio: imbalance_ratio.unwrap_or(d.imbalance_ratio),
            label_fraction: label_fraction.unwrap_or(d.label_fraction),
            seed: seed.unwrap_or(d.seed),
        };
        let env_id = env_id.to_string();
        let set = py
            .detach(move || -> imitate::Result<DemoSet> {
                let mut env = imitate::env::make(&env_id, params.as_ref())?;
                let spec = env.spec().clone();
                let mut ex = imitate::rl::expert::demonstrator(&spec, None)?;
                build_demo_set(env.as_mut(), ex.as_mut(), &cfg, &mut |_, _| {})
            })
            .map_err(py_err)?;
        Ok(DemoData { set })
    }

    /// A set from row arrays (float32 / int64 bytes), checked as a file is.
    #[staticmethod]
    #[allow(clippy::too_many_arguments)]
    fn from_rows(
        n: usize,
        obs_dim: usize,
        act_dim: usize,
        obs: &[u8],
        actions: &[u8],
        next_obs: &[u8],
        episode: &[u8],
        done: &[u8],
        label: &[u8],
        mode: &[u8],
        split: &[u8],
        num_modes: usize,
        info_json: &str,
    ) -> PyResult<Self> {
        if num_modes < 1 {
            return Err(PyValueError::new_err("num_modes must be at least 1"));
        }
        if done.len() != n || split.len() != n {
            return Err(PyValueError::new_err(format!(
                "done / split: expected {n} values, got {} / {}",
                done.len(),
                split.len()
            )));
        }
        let data = Transitions {
            obs_dim,
            act_dim,
            obs: bytes_f32(obs, "obs", n * obs_dim)?,
            actions: bytes_f32(actions, "actions", n * act_dim)?,
            next_obs: bytes_f32(next_obs, "next_obs", n * obs_dim)?,
            episode: bytes_i64(episode, "episode", n)?,
            done: done.iter().map(|&b| b != 0).collect(),
            label: bytes_i64(label, "label", n)?,
            mode: bytes_i64(mode, "mode", n)?,
            split: split.to_vec(),
        };
        let set = DemoSet {
            env_id: UNBOUND.into(),
            env_params: serde_json::json!({}),
            num_modes,
            data,
            info: serde_json::from_str(info_json).unwrap_or(serde_json::Value::Null),
            source: None,
        };
        set.data
            .validate(num_modes)
            .map_err(|m| py_err(set.error(m)))?;
        Ok(DemoData { set })
    }

    /// Writes the project's `.npz` (refusing to replace a file unless `overwrite`).
    #[pyo3(signature = (path, overwrite=false))]
    fn save(&self, path: PathBuf, overwrite: bool) -> PyResult<()> {
        self.set.save(&path, overwrite).map_err(py_err)
    }

    /// Every array: `name -> (bytes, shape, numpy dtype)`.
    fn arrays<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = &self.set.data;
        let n = d.len();
        let out = PyDict::new(py);
        let f = |v: &[f32], w: usize| (PyBytes::new(py, &f32_bytes(v)), vec![n, w], "float32");
        out.set_item("obs", f(&d.obs, d.obs_dim))?;
        out.set_item("actions", f(&d.actions, d.act_dim))?;
        out.set_item("next_obs", f(&d.next_obs, d.obs_dim))?;
        let i = |v: Vec<u8>| (PyBytes::new(py, &v), vec![n], "int64");
        out.set_item("episode", i(i64_bytes(d.episode.iter().copied())))?;
        out.set_item("label", i(i64_bytes(d.label.iter().copied())))?;
        out.set_item("mode", i(i64_bytes(d.mode.iter().copied())))?;
        let b: Vec<u8> = d.done.iter().map(|&x| x as u8).collect();
        out.set_item("done", (PyBytes::new(py, &b), vec![n], "bool"))?;
        out.set_item("split", (PyBytes::new(py, &d.split), vec![n], "uint8"))?;
        Ok(out)
    }

    /// The env the set was made for (`""`: not yet bound to one).
    #[getter]
    fn env_id(&self) -> &str {
        &self.set.env_id
    }
    /// The env's parameters as JSON.
    #[getter]
    fn env_params_json(&self) -> String {
        self.set.env_params.to_string()
    }
    /// Number of behaviour modes.
    #[getter]
    fn num_modes(&self) -> usize {
        self.set.num_modes
    }
    /// How the set was built (JSON).
    #[getter]
    fn info_json(&self) -> String {
        self.set.info.to_string()
    }
    /// The file it was read from, if any.
    #[getter]
    fn source(&self) -> Option<PathBuf> {
        self.set.source.clone()
    }
    fn __len__(&self) -> usize {
        self.set.data.len()
    }
}
