//! With the `mujoco` feature, lets this crate's tests, examples and benches
//! find `libmujoco.so.3.17.0` at run time without LD_LIBRARY_PATH (the folder
//! `.cargo/config.toml` names; `imitate-mujoco`'s build script fetches it).

fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_some() {
        if let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
            println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
        }
    }
}
