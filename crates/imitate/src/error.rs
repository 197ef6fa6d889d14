//! The library's one error type. Every fallible public function returns [`Result`].

use std::path::PathBuf;

/// Everything that can go wrong in the library, with enough context to fix it.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A tensor or array did not have the shape the caller promised.
    #[error("shape mismatch in {what}: expected {expected}, got {got}")]
    Shape {
        what: String,
        expected: String,
        got: String,
    },
    /// A configuration value is out of its valid range.
    #[error("invalid config value `{field}`: {reason}")]
    Config { field: String, reason: String },
    /// An environment name that no registry knows.
    #[error("unknown environment `{name}` (known: {known})")]
    UnknownEnv { name: String, known: String },
    /// A NaN or infinity where only finite numbers make sense.
    #[error("non-finite value in {0}")]
    NonFinite(String),
    /// A file on disk could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A file was read but its content is not what the format promises.
    #[error("{}: {msg}", path.display())]
    Format { path: PathBuf, msg: String },
    /// A demonstration or checkpoint file made for another environment.
    #[error("{}: made for env `{found}`, but this run uses `{expected}`", path.display())]
    EnvMismatch {
        path: PathBuf,
        expected: String,
        found: String,
    },
    /// An environment could not be built or stepped (e.g. a MuJoCo model
    /// failed to compile).
    #[error("environment `{env}`: {why}")]
    Env { env: String, why: String },
    /// Data that cannot serve the run: e.g. too few labeled rows for a
    /// method that needs labels. `source` names the file (or says the set was
    /// built in memory).
    #[error("{source_name}: {msg}")]
    Data { source_name: String, msg: String },
    /// The caller stopped the run from its progress hook (an interrupt, an
    /// exception in a Python callback).
    #[error("run stopped by its caller: {0}")]
    Stopped(String),
    /// Refusing to destroy something the user wrote.
    #[error("{} already exists; pass --force to overwrite it", .0.display())]
    Exists(PathBuf),
}

#[cfg(feature = "mujoco")]
impl From<imitate_mujoco::Error> for Error {
    fn from(e: imitate_mujoco::Error) -> Self {
        match e {
            imitate_mujoco::Error::Model { model, why } => Error::Env { env: model, why },
            imitate_mujoco::Error::Shape {
                what,
                expected,
                got,
            } => Error::Shape {
                what,
                expected,
                got,
            },
        }
    }
}

/// Shorthand used throughout the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
    pub fn format(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        Error::Format {
            path: path.into(),
            msg: msg.into(),
        }
    }
    /// A config error for `field`.
    pub fn config(field: &str, reason: impl Into<String>) -> Self {
        Error::Config {
            field: field.to_string(),
            reason: reason.into(),
        }
    }
}

/// Stops a run at the first non-finite number in `xs`, naming where it came
/// from: the phase, the iteration and the quantity.
pub fn ensure_finite(phase: &str, it: usize, what: &str, xs: &[f32]) -> Result<()> {
    match xs.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(Error::NonFinite(format!(
            "{phase} phase of iteration {it}: {what} (entry {i} is {}); the last checkpoint \
             written stays as it was (lower the learning rates?)",
            xs[i]
        ))),
    }
}

/// Refuses a count below `min`.
pub fn at_least(field: &str, v: usize, min: usize) -> Result<()> {
    if v >= min {
        Ok(())
    } else {
        Err(Error::config(field, format!("{v}: must be ≥ {min}")))
    }
}

/// Refuses a weight that is negative or not finite.
pub fn non_negative(field: &str, v: f32) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(Error::config(field, format!("{v}: must be finite and ≥ 0")))
    }
}

/// Refuses a rate or scale that is not positive and finite.
pub fn positive(field: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::config(field, format!("{v}: must be finite and > 0")))
    }
}

/// Refuses `v` outside `[lo, hi]` (NaN included).
pub fn within(field: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
    if v >= lo && v <= hi {
        Ok(())
    } else {
        Err(Error::config(
            field,
            format!("{v}: must lie in [{lo}, {hi}]"),
        ))
    }
}

/// Refuses hidden widths of 0.
pub fn widths(field: &str, w: &[usize]) -> Result<()> {
    match w.iter().position(|&x| x == 0) {
        Some(i) => Err(Error::config(
            field,
            format!("{w:?}: width {i} is 0; widths must be ≥ 1"),
        )),
        None => Ok(()),
    }
}

/// Checks that `got == expected` elements, naming `what` on failure.
pub(crate) fn check_len(what: &str, got: usize, expected: usize) -> Result<()> {
    if got == expected {
        Ok(())
    } else {
        Err(Error::Shape {
            what: what.to_string(),
            expected: expected.to_string(),
            got: got.to_string(),
        })
    }
}

/// Checks that every value is finite, naming `what` on failure.
pub(crate) fn check_finite(what: &str, xs: &[f32]) -> Result<()> {
    if xs.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(Error::NonFinite(what.to_string()))
    }
}
