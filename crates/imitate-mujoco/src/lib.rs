//! Real MuJoCo 3.17.0 for imitate: the gymnasium v5 Reacher, Pusher, Walker2d
//! and Humanoid physics, step for step (checked against recorded gymnasium
//! values to 1e-9), on one model shared by all envs and threads.
//!
//! - [`gym`]: the gymnasium v5 tasks.
//! - [`sim`]: one model per process, one `MjData` per env.
//!
//! The paper's multi-mode tasks on top of these (`reacher6`, `pusher6`,
//! `walker2d`, `humanoid`) are `imitate::env::mujoco`, behind the `mujoco`
//! feature of the `imitate` library. This crate's build script obtains the
//! native library.

pub mod error;
pub mod gym;
pub mod sim;

pub use error::{Error, Result};
