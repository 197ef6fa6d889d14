//! Errors of the simulation layer (the library converts them into its own).

/// What can go wrong when compiling a model or setting a state.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A model failed to compile, or lacks a body it must have.
    #[error("MuJoCo model `{model}`: {why}")]
    Model { model: String, why: String },
    /// A state vector of the wrong length.
    #[error("shape mismatch in {what}: expected {expected}, got {got}")]
    Shape {
        what: String,
        expected: String,
        got: String,
    },
}

/// Shorthand of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;
