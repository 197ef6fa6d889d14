//! Obtains the MuJoCo 3.17.0 shared library from the Python package registry.
//!
//! `mujoco-rs` links `-lmujoco` from `$MUJOCO_DYNAMIC_LINK_DIR` (set in
//! `.cargo/config.toml`). The folder holds a committed linker script
//! `libmujoco.so` that names `libmujoco.so.3.17.0`; this script makes sure that
//! file is there before anything of this crate links, by taking it out of the
//! `mujoco==3.17.0` wheel (pip download, then Python's zipfile). Why this way:
//! the wheel is the one registry package that ships the library, and the
//! `mujoco-rs` auto-download goes to a site these machines cannot reach.

use std::path::{Path, PathBuf};
use std::process::Command;

const VERSION: &str = "3.17.0";
const LIB: &str = "libmujoco.so.3.17.0";
const SHA256: &str = "23496b023ee80fb61ab71167e94bc649f9941710fde96b18bb8204fb332523ad";

fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    println!("cargo::rerun-if-env-changed=IMITATE_PYTHON");
    let dir = match std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        Ok(d) => PathBuf::from(d),
        Err(_) => PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap()).join("native"),
    };
    let lib = dir.join(LIB);
    println!("cargo::rerun-if-changed={}", lib.display());
    if !lib.is_file() && dir.join("libmujoco.so").is_file() && is_linker_script(&dir) {
        if let Err(e) = fetch(&dir) {
            fail(&e);
        }
    }
    // The binaries and tests of this package find the library at run time
    // without LD_LIBRARY_PATH. (The CLI's build script does the same.)
    println!("cargo::rustc-link-arg=-Wl,-rpath,{}", dir.display());
}

/// Whether `dir/libmujoco.so` is our linker script (not a real library that
/// the user pointed us at, which needs no fetch).
fn is_linker_script(dir: &Path) -> bool {
    std::fs::read(dir.join("libmujoco.so"))
        .map(|b| b.starts_with(b"/*") || b.starts_with(b"INPUT"))
        .unwrap_or(false)
}

fn fetch(dir: &Path) -> Result<(), String> {
    let os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    let arch = std::env::var("CARGO_CFG_TARGET_ARCH").unwrap_or_default();
    if os != "linux" || arch != "x86_64" {
        return Err(format!(
            "the automatic fetch knows only linux x86_64 (target: {os} {arch})"
        ));
    }
    let python = std::env::var("IMITATE_PYTHON").unwrap_or_else(|_| "python3".into());
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap()).join("wheel");
    std::fs::create_dir_all(&out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let status = Command::new(&python)
        .args([
            "-m",
            "pip",
            "download",
            "--quiet",
            "--disable-pip-version-check",
        ])
        .arg(format!("mujoco=={VERSION}"))
        .args([
            "--no-deps",
            "--only-binary=:all:",
            "--python-version",
            "3.11",
        ])
        .args(["--platform", "manylinux_2_28_x86_64", "-d"])
        .arg(&out)
        .status()
        .map_err(|e| format!("cannot run `{python} -m pip`: {e}"))?;
    if !status.success() {
        return Err(format!(
            "`{python} -m pip download mujoco=={VERSION}` failed ({status})"
        ));
    }
    // Extract to a temporary name, check the digest, then rename: a parallel
    // build never sees a half-written library.
    let script = format!(
        r#"
import glob, hashlib, os, sys, zipfile
whl = glob.glob(os.path.join(sys.argv[1], "mujoco-{VERSION}-*.whl"))
if not whl: sys.exit("no mujoco-{VERSION} wheel in " + sys.argv[1])
z = zipfile.ZipFile(whl[0])
data = z.read("mujoco/{LIB}")
digest = hashlib.sha256(data).hexdigest()
if digest != "{SHA256}": sys.exit("sha256 of {LIB} is " + digest + ", expected {SHA256}")
for name in ("LICENSE", "LICENSES_THIRD_PARTY.md"):
    open(os.path.join(sys.argv[2], name), "wb").write(z.read("mujoco-{VERSION}.dist-info/licenses/" + name))
tmp = os.path.join(sys.argv[2], "{LIB}.part" + str(os.getpid()))
open(tmp, "wb").write(data)
os.replace(tmp, os.path.join(sys.argv[2], "{LIB}"))
"#
    );
    let status = Command::new(&python)
        .args(["-c", &script])
        .arg(&out)
        .arg(dir)
        .status()
        .map_err(|e| format!("cannot run {python}: {e}"))?;
    if !status.success() {
        return Err(format!("extracting {LIB} from the wheel failed ({status})"));
    }
    Ok(())
}

fn fail(why: &str) -> ! {
    panic!(
        "\n\nimitate-mujoco: could not obtain MuJoCo {VERSION}: {why}.\n\
         What to do: make `python3 -m pip download mujoco=={VERSION}` work (or set IMITATE_PYTHON \
         to a Python with pip), or put {LIB} into crates/imitate-mujoco/native/ by hand, or set \
         MUJOCO_DYNAMIC_LINK_DIR to a folder holding MuJoCo {VERSION}'s libmujoco.so.\n\
         Without MuJoCo, the core crate and the 2D task still build: \
         `cargo test -p imitate --release`, \
         `cargo run --release -p imitate-cli --no-default-features -- train`.\n"
    );
}
