//! Helpers shared by the binary's integration tests.

use std::path::Path;
use std::process::Command;

/// Runs the real `imitate` binary in `dir`: (success, stdout + stderr).
pub fn imitate(dir: &Path, args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_imitate"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    (
        out.status.success(),
        format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ),
    )
}

/// `imitate demos` of the 2D task into `DIR/d.npz`: 600 steps per mode, 5% labels.
#[allow(dead_code)]
pub fn small_demos(dir: &Path) {
    let (ok, log) = imitate(
        dir,
        &[
            "demos",
            "--per-mode",
            "600",
            "--label-fraction",
            "0.05",
            "--out",
            "d.npz",
            "-q",
        ],
    );
    assert!(ok, "{log}");
}

/// A training budget of two tiny iterations (2D task), evaluation included.
#[allow(dead_code)]
pub const TINY: &[&str] = &[
    "--env-steps",
    "1920",
    "--set",
    "ppo.n_envs=16",
    "--set",
    "ppo.n_steps=60",
    "--set",
    "ppo.epochs=2",
    "--set",
    "eval.steps_per_code=120",
    "--set",
    "eval.repeats=1",
    "--set",
    "classifier.epochs=1",
];

/// The discriminator's share of [`TINY`] (adversarial methods only).
#[allow(dead_code)]
pub const DISC: &[&str] = &[
    "--set",
    "method.disc.updates=2",
    "--set",
    "method.disc.batch=64",
];
