//! Fuzzed readers: the `.npz`, safetensors and config readers get random
//! corruptions of valid files (truncations, bit flips, random bytes, spliced
//! garbage) and must answer each with a value or an error: never a panic,
//! never a hang. The case count and time are bounded; the seed is fixed, so
//! a failure replays.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use imitate::algos::TrainConfig;
use imitate::data::build::build_demo_set;
use imitate::data::{DemoConfig, DemoSet};
use imitate::nn::TensorStore;
use imitate::rng::{seeded, Rng};
use rand::Rng as _;

/// One corruption of `good`.
fn mutate(good: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut b = good.to_vec();
    match rng.gen_range(0..5) {
        0 => b.truncate(rng.gen_range(0..good.len())),
        1 => {
            for _ in 0..rng.gen_range(1..9) {
                let i = rng.gen_range(0..b.len());
                b[i] ^= 1 << rng.gen_range(0..8);
            }
        }
        2 => {
            let i = rng.gen_range(0..b.len());
            let n = rng.gen_range(1..64).min(b.len() - i);
            for x in &mut b[i..i + n] {
                *x = rng.gen();
            }
        }
        3 => b = (0..rng.gen_range(0..512)).map(|_| rng.gen()).collect(),
        _ => {
            // Header bytes are where lengths and shapes live.
            let n = b.len().min(256);
            for _ in 0..rng.gen_range(1..5) {
                let i = rng.gen_range(0..n);
                b[i] = rng.gen();
            }
        }
    }
    b
}

/// Runs `read` on every mutant within `budget`; fails on a panic or a case
/// that takes longer than 5 s. Returns the number of cases.
fn fuzz(name: &str, good: &[u8], budget: Duration, read: fn(&Path) -> bool) -> usize {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = seeded(name.len() as u64 * 7919);
    let t = Instant::now();
    let mut cases = 0;
    while t.elapsed() < budget && cases < 4000 {
        let bytes = mutate(good, &mut rng);
        let p = dir.path().join(format!("case{cases}"));
        std::fs::write(&p, &bytes).unwrap();
        let (tx, rx) = mpsc::channel();
        let q = p.clone();
        std::thread::spawn(move || {
            let r = catch_unwind(AssertUnwindSafe(|| read(&q)));
            let _ = tx.send(r.is_ok());
        });
        match rx.recv_timeout(Duration::from_secs(5)) {
            Ok(true) => {}
            Ok(false) => panic!(
                "{name}: the reader panicked on case {cases} (kept at {})",
                keep(&p)
            ),
            Err(_) => panic!(
                "{name}: the reader hung on case {cases} (kept at {})",
                keep(&p)
            ),
        }
        cases += 1;
    }
    eprintln!(
        "{name}: {cases} corrupted files in {:.2}s, no panic or hang",
        t.elapsed().as_secs_f64()
    );
    cases
}

/// Copies a failing case out of the temporary directory.
fn keep(p: &Path) -> String {
    let dst = std::env::temp_dir().join(format!(
        "imitate-fuzz-{}",
        p.file_name().unwrap().to_string_lossy()
    ));
    let _ = std::fs::copy(p, &dst);
    dst.display().to_string()
}

#[test]
fn corrupted_files_are_errors_never_panics_or_hangs() {
    let dir = tempfile::tempdir().unwrap();
    // A real demonstration file.
    let mut env =
        imitate::env::make("trajectory2d", Some(&serde_json::json!({"num_modes": 2}))).unwrap();
    let mut ex = imitate::env::make_expert(env.spec()).unwrap();
    let cfg = DemoConfig {
        per_mode: 200,
        label_fraction: 0.05,
        ..Default::default()
    };
    let set = build_demo_set(env.as_mut(), ex.as_mut(), &cfg, &mut |_, _| {}).unwrap();
    let npz = dir.path().join("d.npz");
    set.save(&npz, false).unwrap();
    // A real checkpoint.
    let tc = TrainConfig::for_method("ess-infogail").unwrap();
    let learner = imitate::algos::Learner::new(&tc, 10, 2, 2, &mut seeded(1)).unwrap();
    let st = dir.path().join("c.safetensors");
    learner.to_store(&tc).unwrap().save(&st).unwrap();
    let toml_text = toml::to_string(&tc).unwrap();

    let budget = Duration::from_secs(3);
    let mut total = 0;
    total += fuzz("npz", &std::fs::read(&npz).unwrap(), budget, |p| {
        DemoSet::load(p).is_ok()
    });
    total += fuzz("safetensors", &std::fs::read(&st).unwrap(), budget, |p| {
        TensorStore::load(p).is_ok()
    });
    total += fuzz("config", toml_text.as_bytes(), budget, |p| {
        let text = String::from_utf8_lossy(&std::fs::read(p).unwrap()).into_owned();
        TrainConfig::from_toml(&text, "fuzz").is_ok()
    });
    assert!(total >= 1500, "only {total} cases ran in the time budget");
}

#[test]
fn a_header_that_promises_a_huge_array_is_an_error_not_an_allocation() {
    use imitate::data::npz::Array;
    // A .npy whose header promises 2^40 × 2^40 floats (the product overflows)
    // and one of 2^62 floats, both with 8 bytes of data.
    for shape in ["(1099511627776, 1099511627776)", "(4611686018427387904,)"] {
        let header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}");
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend_from_slice(&(header.len() as u16).to_le_bytes());
        b.extend_from_slice(header.as_bytes());
        b.extend_from_slice(&[0u8; 8]);
        let e = Array::from_npy(&b, "x").unwrap_err();
        assert!(e.contains("too large") || e.contains("shorter"), "{e}");
    }
}
