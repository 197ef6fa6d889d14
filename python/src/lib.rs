//! `imitate._imitate`: the Rust half of the Python module.
//!
//! The split: Rust holds the envs, the demonstration files, the training loop
//! and the policies; the pure-Python package around it (`python/imitate/`)
//! speaks numpy and gymnasium. Arrays cross as `bytes` in native byte order
//! plus a shape, so this crate needs no numpy headers and one build serves
//! every Python ≥ 3.10 (abi3).

mod demos;
mod envs;
mod policy;
mod train;

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

create_exception!(
    _imitate,
    ImitateError,
    PyException,
    "An error of imitate's Rust core; the message is the one the CLI prints."
);

/// A library error as the Python exception of the same message.
pub(crate) fn py_err(e: imitate::Error) -> PyErr {
    ImitateError::new_err(e.to_string())
}

/// `f32`s as native-order bytes.
pub(crate) fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_ne_bytes()).collect()
}

/// Native-order bytes as `f32`s, checking the count.
pub(crate) fn bytes_f32(b: &[u8], what: &str, n: usize) -> PyResult<Vec<f32>> {
    if b.len() != n * 4 {
        return Err(pyo3::exceptions::PyValueError::new_err(format!(
            "{what}: expected {n} float32 values, got {} bytes",
            b.len()
        )));
    }
    Ok(b.chunks_exact(4)
        .map(|c| f32::from_ne_bytes([c[0], c[1], c[2], c[3]]))
        .collect())
}

/// Native-order bytes as `i64`s, checking the count.
pub(crate) fn bytes_i64(b: &[u8], what: &str, n: usize) -> PyResult<Vec<i64>> {
    if b.len() != n * 8 {
        return Err(pyo3::exceptions::PyValueError::new_err(format!(
            "{what}: expected {n} int64 values, got {} bytes",
            b.len()
        )));
    }
    Ok(b.chunks_exact(8)
        .map(|c| i64::from_ne_bytes(c.try_into().expect("8 bytes")))
        .collect())
}

/// The env ids of the registry.
#[pyfunction]
fn env_names() -> Vec<&'static str> {
    imitate::env::names()
}

/// The methods: `(name, one-line description)`.
#[pyfunction]
fn method_names() -> Vec<(&'static str, &'static str)> {
    imitate::algos::METHODS
        .iter()
        .map(|m| (m.name, m.about))
        .collect()
}

/// The full default config of `algo` from `preset` (none: the default one)
/// as TOML (what a run's config.toml holds).
#[pyfunction]
#[pyo3(signature = (algo, preset=None))]
fn default_config(algo: &str, preset: Option<&str>) -> PyResult<String> {
    let mut sets = vec![("algo".to_string(), toml::Value::String(algo.into()))];
    if let Some(p) = preset {
        sets.push(("preset".to_string(), toml::Value::String(p.into())));
    }
    let cfg = imitate::algos::TrainConfig::build(None, &sets).map_err(py_err)?;
    toml::to_string_pretty(&cfg).map_err(|e| ImitateError::new_err(e.to_string()))
}

#[pymodule]
fn _imitate(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("ImitateError", m.py().get_type::<ImitateError>())?;
    m.add_function(wrap_pyfunction!(env_names, m)?)?;
    m.add_function(wrap_pyfunction!(method_names, m)?)?;
    m.add_function(wrap_pyfunction!(default_config, m)?)?;
    m.add_function(wrap_pyfunction!(train::train, m)?)?;
    m.add_function(wrap_pyfunction!(train::resume, m)?)?;
    m.add_class::<envs::RustEnv>()?;
    m.add_class::<demos::DemoData>()?;
    m.add_class::<policy::PolicyCore>()?;
    Ok(())
}
