//! `imitate.train`: a run started and trained exactly as `imitate train`
//! does it (the same [`imitate::algos::start_run`] and
//! [`imitate::algos::train_from`]), on a built-in env or on a Python env.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use imitate::algos::{start_run, train_from, NewRun, TrainConfig};
use imitate::env::{Env, EnvSpec};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::demos::{DemoData, UNBOUND};
use crate::envs::{stash, ErrorSlot, PyEnv};
use crate::py_err;

/// The run's config: `algo`'s defaults, overlaid by the nested tables of
/// `config` (as a config file would be), then by its dotted keys
/// (`"ppo.n_envs"`, as `--set` would be), then by `env`.
fn build_config(algo: &str, config_json: &str, env: Option<&str>) -> PyResult<TrainConfig> {
    let json: serde_json::Value = serde_json::from_str(config_json)
        .map_err(|e| PyValueError::new_err(format!("config is not JSON-like: {e}")))?;
    let serde_json::Value::Object(map) = json else {
        return Err(PyValueError::new_err("config must be a dict"));
    };
    let to_toml = |k: &str, v: serde_json::Value| {
        toml::Value::try_from(v).map_err(|e| {
            PyValueError::new_err(format!(
                "config key `{k}`: {e} (None is not a config value)"
            ))
        })
    };
    let mut file = toml::Table::new();
    let mut sets = vec![("algo".to_string(), toml::Value::String(algo.into()))];
    for (k, v) in map {
        let v = to_toml(&k, v)?;
        match k.contains('.') {
            true => sets.push((k, v)),
            false => {
                file.insert(k, v);
            }
        }
    }
    if let Some(e) = env {
        sets.push(("env".into(), toml::Value::String(e.into())));
    }
    TrainConfig::build(Some(&file), &sets).map_err(py_err)
}

/// Trains `algo` and returns the run's summary (JSON). The env is a
/// built-in `env_id`, or a Python env: `env_factory()` returns an adapter of
/// `imitate.envs` and `env_spec_json` describes it.
#[pyfunction]
#[pyo3(signature = (algo, config_json, demos, out, env_id=None, env_factory=None, env_spec_json=None, force=false, evaluate=true, progress=None))]
#[allow(clippy::too_many_arguments)]
pub fn train(
    py: Python<'_>,
    algo: &str,
    config_json: &str,
    demos: PyRef<'_, DemoData>,
    out: PathBuf,
    env_id: Option<String>,
    env_factory: Option<Py<PyAny>>,
    env_spec_json: Option<String>,
    force: bool,
    evaluate: bool,
    progress: Option<Py<PyAny>>,
) -> PyResult<String> {
    let slot: ErrorSlot = Arc::new(Mutex::new(None));
    let python_env = match (&env_id, env_factory, env_spec_json) {
        (Some(_), None, None) => None,
        (None, Some(f), Some(s)) => {
            let spec: EnvSpec = serde_json::from_str(&s)
                .map_err(|e| PyValueError::new_err(format!("env spec: {e}")))?;
            Some((f, spec))
        }
        _ => {
            return Err(PyValueError::new_err(
                "give either env_id or env_factory with env_spec_json",
            ))
        }
    };
    let env_name = python_env.as_ref().map(|(_, s)| s.id.clone()).or(env_id);
    let mut cfg = build_config(algo, config_json, env_name.as_deref())?;
    let mut set = demos.set.clone();
    drop(demos);
    let result = py.detach(|| -> imitate::Result<String> {
        let make: Box<dyn Fn() -> imitate::Result<Box<dyn Env>>> = match python_env {
            None => imitate::env::factory(&cfg.env, &cfg.env_params)?,
            Some((factory, spec)) => {
                let slot = slot.clone();
                Box::new(move || Ok(Box::new(PyEnv::make(&factory, &spec, &slot)?) as Box<dyn Env>))
            }
        };
        let spec = make()?.spec().clone();
        // Record the env's full parameters so the run is reproducible from config.toml alone.
        if let serde_json::Value::Object(p) = &spec.params {
            cfg.env_params = p.clone();
        }
        if set.env_id == UNBOUND {
            set.env_id = spec.id.clone();
            set.env_params = spec.params.clone();
        }
        let keep_demos = match &set.source {
            Some(p) => {
                cfg.demos = Some(std::fs::canonicalize(p).unwrap_or_else(|_| p.clone()));
                false
            }
            None => true,
        };
        let (mut run, mut clf) = start_run(&NewRun {
            cfg: &cfg,
            spec: &spec,
            demos: &set,
            keep_demos,
            evaluate,
            out: &out,
            force,
        })?;
        fit(
            &cfg,
            &*make,
            &set,
            clf.as_mut(),
            &mut run,
            &progress,
            &slot,
            &spec.id,
            None,
        )
    });
    raise(result, &slot)
}

/// Continues the interrupted run in `run_dir` from its resume point (as
/// `imitate train --resume` does); a run on a Python env needs its factory
/// again (`env_factory`, returning an adapter of `imitate.envs`).
#[pyfunction]
#[pyo3(signature = (run_dir, env_factory=None, progress=None))]
pub fn resume(
    py: Python<'_>,
    run_dir: PathBuf,
    env_factory: Option<Py<PyAny>>,
    progress: Option<Py<PyAny>>,
) -> PyResult<String> {
    let slot: ErrorSlot = Arc::new(Mutex::new(None));
    let result = py.detach(|| -> imitate::Result<String> {
        let (mut run, cfg) = imitate::algos::open_resume(&run_dir)?;
        let make: Box<dyn Fn() -> imitate::Result<Box<dyn Env>>> = match env_factory {
            None => imitate::env::factory(&cfg.env, &cfg.env_params)?,
            Some(factory) => {
                let spec: EnvSpec = run.read_spec()?.ok_or_else(|| {
                    imitate::Error::format(
                        run.path(),
                        "no env_spec.json: not a run of a Python env",
                    )
                })?;
                let slot = slot.clone();
                Box::new(move || Ok(Box::new(PyEnv::make(&factory, &spec, &slot)?) as Box<dyn Env>))
            }
        };
        let spec = make()?.spec().clone();
        let (demos, mut clf, point) = imitate::algos::resume_inputs(&run, &cfg, &spec)?;
        fit(
            &cfg,
            &*make,
            &demos,
            clf.as_mut(),
            &mut run,
            &progress,
            &slot,
            &spec.id,
            Some(&point),
        )
    });
    raise(result, &slot)
}

/// [`train_from`] with the Python progress hook: the callback gets every
/// iteration's metrics row; Ctrl-C and the callback's exceptions stop the run.
#[allow(clippy::too_many_arguments)]
fn fit(
    cfg: &TrainConfig,
    make: &dyn Fn() -> imitate::Result<Box<dyn Env>>,
    demos: &imitate::data::DemoSet,
    clf: Option<&mut imitate::metrics::BehaviourClassifier>,
    run: &mut imitate::experiment::RunDir,
    progress: &Option<Py<PyAny>>,
    slot: &ErrorSlot,
    env_id: &str,
    resume: Option<&imitate::nn::TensorStore>,
) -> imitate::Result<String> {
    let (summary, _) = train_from(
        cfg,
        make,
        demos,
        clf,
        Some(run),
        &mut |p| {
            Python::attach(|py| -> PyResult<()> {
                py.check_signals()?;
                if let Some(cb) = progress {
                    let d = PyDict::new(py);
                    for (k, v) in p.record.row() {
                        d.set_item(k, v)?;
                    }
                    d.set_item("iterations", p.iterations)?;
                    cb.call1(py, (d,))?;
                }
                Ok(())
            })
            .map_err(|e| {
                let msg = e.to_string();
                stash(slot, env_id, e);
                imitate::Error::Stopped(msg)
            })
        },
        resume,
    )?;
    serde_json::to_string(&summary).map_err(|e| imitate::Error::config("summary", e.to_string()))
}

/// The call's error as Python sees it: the user's own exception (an env's,
/// a callback's, Ctrl-C) as raised, else the library's message.
fn raise(result: imitate::Result<String>, slot: &ErrorSlot) -> PyResult<String> {
    result.map_err(|e| {
        let own = slot.lock().unwrap_or_else(|p| p.into_inner()).take();
        match own {
            Some(py_e) => py_e,
            None => py_err(e),
        }
    })
}
