//! Envs across the language line, both ways: [`RustEnv`] lets Python step a
//! built-in env (the gymnasium wrapper in `imitate/envs.py` sits on it), and
//! [`PyEnv`] lets the Rust loop step a Python gymnasium env through the
//! adapter of `imitate/envs.py`, holding the GIL only for the call.

use std::sync::{Arc, Mutex};

use imitate::env::{Env, EnvSpec, StepResult};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use crate::{bytes_f32, f32_bytes, py_err};

/// A built-in env, stepped from Python with `bytes` of float32.
#[pyclass(unsendable)]
pub struct RustEnv {
    env: Box<dyn Env>,
    obs: Vec<f32>,
}

#[pymethods]
impl RustEnv {
    /// `name` from the registry; `params_json` overrides its parameters.
    #[new]
    #[pyo3(signature = (name, params_json=None))]
    fn new(name: &str, params_json: Option<&str>) -> PyResult<Self> {
        let params = params_json
            .map(serde_json::from_str::<serde_json::Value>)
            .transpose()
            .map_err(|e| PyValueError::new_err(format!("env params are not JSON: {e}")))?;
        let env = imitate::env::make(name, params.as_ref()).map_err(py_err)?;
        let obs = vec![0.0; env.spec().obs_dim];
        Ok(RustEnv { env, obs })
    }

    /// The env's spec as JSON (id, obs_dim, act_dim, num_modes, max_steps, params).
    fn spec_json(&self) -> String {
        serde_json::to_string(self.env.spec()).expect("a spec is JSON")
    }

    /// Starts an episode in `mode` (`None`: drawn from the seed); returns the
    /// observation and the mode.
    #[pyo3(signature = (seed, mode=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: u64,
        mode: Option<usize>,
    ) -> PyResult<(Bound<'py, PyBytes>, usize)> {
        let k = self.env.spec().num_modes;
        if let Some(m) = mode.filter(|&m| m >= k) {
            return Err(PyValueError::new_err(format!(
                "mode {m} outside 0..{k} of env `{}`",
                self.env.spec().id
            )));
        }
        let m = self.env.reset(seed, mode, &mut self.obs);
        Ok((PyBytes::new(py, &f32_bytes(&self.obs)), m))
    }

    /// Applies an action (float32 bytes, in [-1, 1]); returns the observation,
    /// the training reward, the mode's evaluation reward, terminated, truncated.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: &[u8],
    ) -> PyResult<(Bound<'py, PyBytes>, f32, f32, bool, bool)> {
        let a = bytes_f32(action, "action", self.env.spec().act_dim)?;
        if a.iter().any(|x| !x.is_finite()) {
            return Err(PyValueError::new_err(format!("action {a:?} is not finite")));
        }
        let r = self.env.step(&a, &mut self.obs);
        Ok((
            PyBytes::new(py, &f32_bytes(&self.obs)),
            r.reward,
            r.eval_reward,
            r.terminated,
            r.truncated,
        ))
    }

    /// The running episode's mode.
    fn mode(&self) -> usize {
        self.env.mode()
    }

    /// The env's 2-D summary point (agent, fingertip, torso), if it has one.
    fn position(&self) -> Option<(f32, f32)> {
        self.env.position().map(|[x, y]| (x, y))
    }

    /// Distance of what the mode moves to the mode's goal, if the env has goals.
    fn goal_distance(&self) -> Option<f64> {
        self.env.goal_distance()
    }
}

/// The first Python exception of a training call (from an env or a
/// callback): the call raises it, so the user sees their own traceback.
pub type ErrorSlot = Arc<Mutex<Option<PyErr>>>;

/// Keeps `e` in `slot` (the first one wins) and returns it as a library error.
pub fn stash(slot: &ErrorSlot, env: &str, e: PyErr) -> imitate::Error {
    let why = Python::attach(|py| {
        let tb = e
            .traceback(py)
            .and_then(|t| t.format().ok())
            .unwrap_or_default();
        format!("{e}\n{tb}")
    });
    let mut s = slot.lock().unwrap_or_else(|p| p.into_inner());
    if s.is_none() {
        *s = Some(e);
    }
    imitate::Error::Env {
        env: env.to_string(),
        why: format!("the Python env raised {why}"),
    }
}

/// A Python gymnasium env (through `imitate.envs._Adapter`) as a Rust [`Env`].
pub struct PyEnv {
    adapter: Py<PyAny>,
    spec: EnvSpec,
    mode: usize,
    slot: ErrorSlot,
    error: Option<imitate::Error>,
}

impl PyEnv {
    /// Builds one env with the Python factory (a callable returning an adapter).
    pub fn make(factory: &Py<PyAny>, spec: &EnvSpec, slot: &ErrorSlot) -> imitate::Result<Self> {
        let adapter =
            Python::attach(|py| factory.call0(py)).map_err(|e| stash(slot, &spec.id, e))?;
        Ok(PyEnv {
            adapter,
            spec: spec.clone(),
            mode: 0,
            slot: slot.clone(),
            error: None,
        })
    }

    fn fail(&mut self, e: PyErr) {
        if self.error.is_none() {
            self.error = Some(stash(&self.slot, &self.spec.id, e));
        }
    }

    /// Copies an observation the adapter returned, checking its size.
    fn read_obs(&self, b: &Bound<'_, PyBytes>, obs: &mut [f32]) -> PyResult<()> {
        let v = bytes_f32(b.as_bytes(), "observation", self.spec.obs_dim)?;
        obs.copy_from_slice(&v);
        Ok(())
    }
}

impl Env for PyEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64, mode: Option<usize>, obs: &mut [f32]) -> usize {
        let r = Python::attach(|py| -> PyResult<usize> {
            let out = self.adapter.bind(py).call_method1("reset", (seed, mode))?;
            let (b, m): (Bound<'_, PyBytes>, usize) = out.extract()?;
            self.read_obs(&b, obs)?;
            if m >= self.spec.num_modes {
                return Err(PyValueError::new_err(format!(
                    "reset reported mode {m}, outside 0..{}",
                    self.spec.num_modes
                )));
            }
            Ok(m)
        });
        match r {
            Ok(m) => self.mode = m,
            Err(e) => {
                obs.fill(0.0);
                self.fail(e);
            }
        }
        self.mode
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> StepResult {
        let r = Python::attach(|py| -> PyResult<StepResult> {
            py.check_signals()?;
            let a = PyBytes::new(py, &f32_bytes(action));
            let out = self.adapter.bind(py).call_method1("step", (a,))?;
            let (b, reward, eval_reward, terminated, truncated): (
                Bound<'_, PyBytes>,
                f32,
                f32,
                bool,
                bool,
            ) = out.extract()?;
            self.read_obs(&b, obs)?;
            Ok(StepResult {
                reward,
                eval_reward,
                terminated,
                truncated,
            })
        });
        r.unwrap_or_else(|e| {
            obs.fill(0.0);
            self.fail(e);
            StepResult {
                terminated: true,
                ..Default::default()
            }
        })
    }

    fn mode(&self) -> usize {
        self.mode
    }

    fn take_error(&mut self) -> Option<imitate::Error> {
        self.error.take()
    }

    /// The adapter's pickle of the env (its RNG included) and the mode;
    /// `None` where the env cannot be pickled.
    fn state(&self) -> Option<serde_json::Value> {
        let s = Python::attach(|py| -> PyResult<Option<String>> {
            self.adapter.bind(py).call_method0("state")?.extract()
        });
        match s {
            Ok(Some(s)) => Some(serde_json::json!({ "pickle": s, "mode": self.mode })),
            _ => None,
        }
    }

    fn set_state(&mut self, state: &serde_json::Value) -> imitate::Result<()> {
        let s: String = imitate::env::state_field(&self.spec.id, state, "pickle")?;
        self.mode = imitate::env::state_field(&self.spec.id, state, "mode")?;
        Python::attach(|py| {
            self.adapter
                .bind(py)
                .call_method1("set_state", (s,))
                .map(|_| ())
        })
        .map_err(|e| stash(&self.slot, &self.spec.id, e))
    }
}

impl Drop for PyEnv {
    fn drop(&mut self) {
        // Let the env free what it holds (a renderer, a simulator).
        Python::attach(|py| {
            let _ = self.adapter.bind(py).call_method0("close");
        });
    }
}
