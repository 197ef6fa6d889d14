//! Golden runs: every `--algo` trained with a tiny budget and a fixed seed on
//! the 2D task, plus Ess-InfoGAIL on `reacher6`, must reproduce the recorded
//! `metrics.csv` (every column but `wall_s`) and final weights bit for bit.
//!
//! Refactors of the training loop must not change what it computes; this test
//! is the proof. `IMITATE_BLESS=1 cargo test --release -p imitate-cli --test
//! golden` rewrites the recordings (only do that for a change that is meant to
//! alter the numbers, and say so in the commit).
//!
//! Bit-identity holds only on a machine whose matrix kernels sum in the same
//! order: the project's AVX2 + FMA kernels sum every element in index order
//! on any such CPU, but on a CPU without them the `gemm` crate does the work
//! and picks its blocking from the caches. The recordings carry a
//! fingerprint of the kernels (products of the loop's shapes); on a machine
//! with another fingerprint the runs are compared to a stated tolerance
//! instead, and the test says so.

mod common;
use common::imitate;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The paper's preset, so that each recording is the method as the paper
/// runs it; the recommended preset has cases of its own.
const TINY: &[&str] = &[
    "--preset",
    "paper",
    "--env-steps",
    "2880",
    "--seed",
    "3",
    "--set",
    "ppo.n_envs=16",
    "--set",
    "ppo.n_steps=60",
    "--set",
    "ppo.epochs=3",
    "--set",
    "eval.steps_per_code=120",
    "--set",
    "eval.repeats=1",
    "--set",
    "eval.every_env_steps=960",
    "--set",
    "classifier.epochs=1",
];

/// The discriminator's share of the tiny budget (adversarial methods only).
const DISC: &[&str] = &[
    "--set",
    "method.disc.updates=3",
    "--set",
    "method.disc.batch=64",
];

/// The RIM ramp of the Ess-InfoGAIL family starts at iteration 20 by default;
/// a 3-iteration run must reach it.
const RIM_EARLY: &[&str] = &[
    "--set",
    "method.rim_ramp_start=1",
    "--set",
    "method.rim_ramp_len=1",
];

fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

fn fnv(bytes: impl IntoIterator<Item = u8>) -> u64 {
    bytes.into_iter().fold(0xcbf29ce484222325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100000001b3)
    })
}

fn hash_f32(v: &[f32]) -> u64 {
    fnv(v.iter().flat_map(|x| x.to_bits().to_le_bytes()))
}

/// A hash of what the loop computes with, in its own shapes: the products
/// behind forward and backward passes of a discriminator (body 100-100 with
/// heads of width 1, 4 and 1), a policy and a value net (64-64), and the
/// transcendental functions. Equal fingerprints, equal sums: the `gemm` crate
/// picks kernels and blocking from the CPU (vector width, cache sizes), and a
/// width-1 head is a matrix-vector product whose reduction follows the
/// vector width.
fn fingerprint() -> String {
    use imitate::nn::{Activation, Mlp, MlpCache, MlpConfig};
    let mut rng = imitate::rng::seeded(11);
    let mut parts = Vec::new();
    let nets: [(&[usize], usize, usize); 8] = [
        (&[12, 100], 100, 3000),
        (&[8, 100], 100, 3000),
        (&[13, 64, 64], 2, 960),
        (&[100], 1, 3000),
        (&[100], 4, 3000),
        (&[15, 64, 64], 2, 5000),
        (&[15, 64, 64], 1, 5000),
        (&[12, 100, 100], 4, 960),
    ];
    for (sizes, out, rows) in nets {
        let (inp, hidden) = (sizes[0], &sizes[1..]);
        let net = Mlp::new(MlpConfig::new(inp, hidden, out, Activation::Tanh), &mut rng).unwrap();
        let x: Vec<f32> = (0..rows * inp)
            .map(|_| imitate::rng::normal(&mut rng))
            .collect();
        let dy: Vec<f32> = (0..rows * out)
            .map(|_| imitate::rng::normal(&mut rng))
            .collect();
        let mut cache = MlpCache::default();
        parts.push(hash_f32(net.forward(&x, rows, &mut cache)));
        let mut g = net.zero_grads();
        let mut dx = vec![0.0; x.len()];
        net.backward(&mut cache, &dy, &mut g, Some(&mut dx));
        parts.push(hash_f32(&g));
        parts.push(hash_f32(&dx));
    }
    let x: Vec<f32> = (0..4096).map(|_| imitate::rng::normal(&mut rng)).collect();
    let t: Vec<f32> = x
        .iter()
        .map(|v| v.tanh() + v.exp() + (v.abs() + 1.0).ln() + v.cos())
        .collect();
    parts.push(hash_f32(&t));
    format!("{:016x}", fnv(parts.iter().flat_map(|p| p.to_le_bytes())))
}

/// `metrics.csv` without the wall-time column, then one line per final tensor.
fn record(run: &Path) -> String {
    let csv = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let keep: Vec<usize> = (0..header.len())
        .filter(|&i| header[i] != "wall_s")
        .collect();
    let pick = |l: &str| -> String {
        let v: Vec<&str> = l.split(',').collect();
        keep.iter().map(|&i| v[i]).collect::<Vec<_>>().join(",")
    };
    let mut out = String::new();
    writeln!(
        out,
        "{}",
        keep.iter()
            .map(|&i| header[i])
            .collect::<Vec<_>>()
            .join(",")
    )
    .unwrap();
    for l in lines.filter(|l| !l.trim().is_empty()) {
        writeln!(out, "{}", pick(l)).unwrap();
    }
    let st = imitate::nn::TensorStore::load(&run.join("checkpoints/final.safetensors")).unwrap();
    for (name, (shape, v)) in &st.tensors {
        writeln!(out, "tensor {name} {shape:?} {:016x}", hash_f32(v)).unwrap();
    }
    out
}

/// Compares two recordings number by number within `tol` (relative, with an
/// absolute floor of the same size); tensor hashes are not compared.
fn close(want: &str, got: &str, tol: f64) -> Result<(), String> {
    let num_lines = |s: &str| -> Vec<String> {
        s.lines()
            .filter(|l| !l.starts_with("tensor "))
            .map(str::to_string)
            .collect()
    };
    let (w, g) = (num_lines(want), num_lines(got));
    if w.len() != g.len() || w.first() != g.first() {
        return Err(format!("different rows or columns:\n{want}\n---\n{got}"));
    }
    let header: Vec<&str> = w[0].split(',').collect();
    for (r, (lw, lg)) in w.iter().zip(&g).enumerate().skip(1) {
        for (c, (a, b)) in lw.split(',').zip(lg.split(',')).enumerate() {
            let (a, b): (f64, f64) = (a.parse().unwrap(), b.parse().unwrap());
            let ok = (a.is_nan() && b.is_nan()) || (a - b).abs() <= tol * (1.0 + a.abs());
            if !ok {
                return Err(format!(
                    "row {r} column {}: recorded {a}, now {b}",
                    header[c]
                ));
            }
        }
    }
    Ok(())
}

struct Case {
    name: &'static str,
    args: Vec<&'static str>,
}

fn cases() -> Vec<Case> {
    let algos = [
        "gail",
        "infogail",
        "ess-infogail",
        "ess-infogail-no-gs",
        "ess-infogail-no-rim",
        "cgail",
        "acgail",
        "intention-gan",
        "elastic-infogail",
        "triple-gail",
        "bc",
        "bc-unconditional",
    ];
    let mut v: Vec<Case> = algos
        .iter()
        .map(|&a| {
            let mut args = vec!["--algo", a, "--demos", "d.npz"];
            args.extend_from_slice(TINY);
            if a.starts_with("ess-infogail") && a != "ess-infogail-no-rim" {
                args.extend_from_slice(RIM_EARLY);
            }
            if a.starts_with("bc") {
                args.extend_from_slice(&["--set", "method.epochs=3"]);
            } else {
                args.extend_from_slice(DISC);
            }
            Case { name: a, args }
        })
        .collect();
    // Ess-InfoGAIL under a preset, on the demonstrations of `env_args`.
    let ess = |preset: &'static str, env_args: &[&'static str]| {
        let mut args = vec!["--algo", "ess-infogail", "--preset", preset];
        args.extend_from_slice(env_args);
        args.extend_from_slice(&TINY[2..]);
        args.extend_from_slice(DISC);
        args.extend_from_slice(RIM_EARLY);
        args
    };
    v.push(Case {
        name: "ess-infogail-recommended",
        args: ess("recommended", &["--demos", "d.npz"]),
    });
    if cfg!(feature = "mujoco") {
        let reacher = ["--demos", "r.npz", "--env", "reacher6"];
        v.push(Case {
            name: "reacher6-ess-infogail",
            args: ess("paper", &reacher),
        });
        v.push(Case {
            name: "reacher6-ess-infogail-recommended",
            args: ess("recommended", &reacher),
        });
    }
    v
}

#[test]
fn every_method_reproduces_its_recorded_run() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    common::small_demos(d);
    if cfg!(feature = "mujoco") {
        let experts = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experts/reacher6");
        let (ok, log) = imitate(
            d,
            &[
                "demos",
                "--env",
                "reacher6",
                "--per-mode",
                "500",
                "--label-fraction",
                "0.1",
                "--experts",
                experts.to_str().unwrap(),
                "--out",
                "r.npz",
                "-q",
            ],
        );
        assert!(ok, "{log}");
    }
    let bless = std::env::var_os("IMITATE_BLESS").is_some();
    let fp_path = golden_dir().join("fingerprint.txt");
    let fp = fingerprint();
    if bless {
        std::fs::create_dir_all(golden_dir()).unwrap();
        std::fs::write(&fp_path, format!("{fp}\n")).unwrap();
    }
    let recorded_fp = std::fs::read_to_string(&fp_path).unwrap();
    let exact = recorded_fp.trim() == fp;
    if !exact {
        eprintln!(
            "note: this machine's kernel fingerprint {fp} differs from the recording's {}; \
             comparing within 1e-3 instead of bit for bit",
            recorded_fp.trim()
        );
    }
    let mut failures = Vec::new();
    for case in cases() {
        let out = format!("run-{}", case.name);
        let mut args = vec!["train", "--out", out.as_str(), "-q"];
        args.extend_from_slice(&case.args);
        let (ok, log) = imitate(d, &args);
        assert!(ok, "{}: {log}", case.name);
        let got = record(&d.join(&out));
        let path = golden_dir().join(format!("{}.txt", case.name));
        if bless {
            std::fs::write(&path, &got).unwrap();
            continue;
        }
        let want = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("{}: {e} (record with IMITATE_BLESS=1)", path.display()));
        let verdict = if exact {
            if want == got {
                Ok(())
            } else {
                Err(format!(
                    "not bit-identical:\n--- recorded\n{want}--- now\n{got}"
                ))
            }
        } else {
            close(&want, &got, 1e-3)
        };
        if let Err(e) = verdict {
            failures.push(format!("{}: {e}", case.name));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}
