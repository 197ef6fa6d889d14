//! MuJoCo environments for imitate: the paper's multi-goal Reacher (6 targets),
//! Pusher (6 goals), Walker2d and Humanoid (run forward / run backward /
//! balance), on the real MuJoCo 3.17.0 engine with gymnasium's v5 model files.
//!
//! - [`gym`]: the gymnasium v5 tasks step for step (checked against recorded
//!   gymnasium values to 1e-9).
//! - [`multigoal`]: the multi-mode tasks of the paper on top, implementing
//!   [`imitate::env::Env`].
//! - [`sim`]: one model shared by all envs and threads, one `MjData` per env.

pub mod gym;
pub mod multigoal;
pub mod sim;

pub use multigoal::{make, MultiGoalEnv, MUJOCO_ENVS};

/// Builds a MuJoCo env as a boxed [`imitate::env::Env`].
pub fn make_boxed(
    name: &str,
    params: Option<&serde_json::Value>,
) -> imitate::Result<Box<dyn imitate::env::Env>> {
    Ok(Box::new(make(name, params)?))
}
