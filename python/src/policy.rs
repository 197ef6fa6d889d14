//! A trained policy, loaded from a run directory, for acting from Python and
//! for handing its weights to PyTorch.

use std::path::PathBuf;

use imitate::algos::{Learner, TrainConfig};
use imitate::env::EnvSpec;
use imitate::experiment::RunDir;
use imitate::nn::TensorStore;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::{bytes_f32, bytes_i64, f32_bytes, py_err};

/// The policy of one checkpoint of a run.
#[pyclass(unsendable)]
pub struct PolicyCore {
    learner: Learner,
    spec: EnvSpec,
    cfg: TrainConfig,
}

#[pymethods]
impl PolicyCore {
    /// Loads checkpoint `checkpoint` (default `final`) of the run in `run_dir`.
    #[staticmethod]
    #[pyo3(signature = (run_dir, checkpoint="final"))]
    fn load(run_dir: PathBuf, checkpoint: &str) -> PyResult<Self> {
        let dir = RunDir::open(&run_dir).map_err(py_err)?;
        let (cfg, spec, learner) =
            imitate::algos::learner::load_run(&dir, checkpoint).map_err(py_err)?;
        Ok(PolicyCore { learner, spec, cfg })
    }

    /// Actions `[n, act_dim]` in [-1, 1] (float32 bytes) for observations
    /// `obs [n, obs_dim]` and codes `codes [n]` (int64; ignored by methods
    /// without codes); the latent ε, if any, is zero, as in the evaluation.
    #[pyo3(signature = (obs, codes, n, deterministic=true, seed=0))]
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: &[u8],
        codes: &[u8],
        n: usize,
        deterministic: bool,
        seed: u64,
    ) -> PyResult<Bound<'py, PyBytes>> {
        let (d, a) = (self.spec.obs_dim, self.spec.act_dim);
        let x = bytes_f32(obs, "obs", n * d)?;
        let c = bytes_i64(codes, "codes", n)?;
        let lat = &self.learner.latent;
        let (k, inp) = (lat.k, d + lat.k + lat.eps_dim);
        let mut input = vec![0.0f32; n * inp];
        for i in 0..n {
            input[i * inp..i * inp + d].copy_from_slice(&x[i * d..(i + 1) * d]);
            if k > 0 {
                let j = c[i];
                if j < 0 || j as usize >= k {
                    return Err(PyValueError::new_err(format!(
                        "code {j} outside 0..{k} (the run's codes)"
                    )));
                }
                input[i * inp + d + j as usize] = 1.0;
            }
        }
        let (mut u, mut act, mut logp) = (vec![0.0; n * a], vec![0.0; n * a], vec![0.0; n]);
        let mut rng = imitate::rng::seeded(seed);
        self.learner.ppo.policy.act(
            &input,
            n,
            deterministic,
            &mut rng,
            &mut u,
            &mut act,
            &mut logp,
        );
        Ok(PyBytes::new(py, &f32_bytes(&act)))
    }

    /// The policy's tensors: `name -> (float32 bytes, shape)`; weights are
    /// `[in, out]` (`policy.{l}.weight`), then `policy.{l}.bias`, `policy.log_std`.
    fn tensors<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let mut st = TensorStore::default();
        self.learner.ppo.policy.save_into(&mut st);
        let out = PyDict::new(py);
        for (name, (shape, v)) in &st.tensors {
            out.set_item(name, (PyBytes::new(py, &f32_bytes(v)), shape.clone()))?;
        }
        Ok(out)
    }

    /// What `to_torch` needs to rebuild the network (JSON): sizes, hidden
    /// widths, activation, squash, codes.
    fn info_json(&self) -> String {
        let p = &self.cfg.ppo.policy;
        let lat = &self.learner.latent;
        serde_json::json!({
            "algo": self.cfg.algo,
            "env": self.spec.id,
            "obs_dim": self.spec.obs_dim,
            "act_dim": self.spec.act_dim,
            "num_modes": self.spec.num_modes,
            "num_codes": lat.k,
            "eps_dim": lat.eps_dim,
            "hidden": p.hidden,
            "activation": p.activation,
            "squash": p.squash,
            "prior": lat.probs(),
            "input_norm_clip": imitate::nn::InputNorm::CLIP,
        })
        .to_string()
    }
}
