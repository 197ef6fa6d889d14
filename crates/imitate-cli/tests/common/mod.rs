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
