//! With the `mujoco` feature the extension module must find
//! `libmujoco.so.3.17.0` when Python loads it: it records the clone's folder
//! (`MUJOCO_DYNAMIC_LINK_DIR`, set by `.cargo/config.toml`) as its run path,
//! as the CLI binary does.

fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    let dir = std::env::var("MUJOCO_DYNAMIC_LINK_DIR").ok();
    if let (Some(_), Some(d)) = (std::env::var_os("CARGO_FEATURE_MUJOCO"), dir) {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{d}");
    }
}
