//! Resume after `kill -9`: a real `imitate train` child is killed with SIGKILL
//! at pseudo-random moments (a bounded number of times), continued with
//! `imitate train --resume`, and must end exactly as an uninterrupted run:
//! every `metrics.csv` column but `wall_s`, and every final tensor, bit for bit.

mod common;
use common::imitate;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

const RUN: &[&str] = &[
    "--env-steps",
    "38400",
    "--seed",
    "5",
    "--set",
    "ppo.n_envs=16",
    "--set",
    "ppo.n_steps=60",
    "--set",
    "ppo.epochs=3",
    "--set",
    "method.disc.updates=4",
    "--set",
    "method.disc.batch=64",
    "--set",
    "eval.steps_per_code=120",
    "--set",
    "eval.repeats=1",
    "--set",
    "eval.every_env_steps=4800",
    "--set",
    "classifier.epochs=1",
    "--set",
    "resume_every=1",
    "--set",
    "method.rim_ramp_start=2",
    "--set",
    "method.rim_ramp_len=4",
    "-q",
];

/// `metrics.csv` without `wall_s`, and the final tensors' bits.
fn outcome(run: &Path) -> (Vec<String>, Vec<(String, Vec<u32>)>) {
    let csv = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let wall = header.iter().position(|h| *h == "wall_s").unwrap();
    let rows = lines
        .map(|l| {
            let mut v: Vec<&str> = l.split(',').collect();
            v.remove(wall);
            v.join(",")
        })
        .collect();
    let st = imitate::nn::TensorStore::load(&run.join("checkpoints/final.safetensors")).unwrap();
    let tensors = st
        .tensors
        .into_iter()
        .map(|(n, (_, v))| (n, v.iter().map(|x| x.to_bits()).collect()))
        .collect();
    (rows, tensors)
}

/// Starts `args` and kills it with SIGKILL after `after`; true if it was
/// still running (i.e. really interrupted).
fn kill_after(dir: &Path, args: &[&str], after: Duration) -> bool {
    let mut child = Command::new(env!("CARGO_BIN_EXE_imitate"))
        .args(args)
        .current_dir(dir)
        .spawn()
        .unwrap();
    let t = Instant::now();
    while t.elapsed() < after {
        if child.try_wait().unwrap().is_some() {
            return false;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    true
}

/// Trains uninterrupted and killed-and-resumed runs with `extra` arguments
/// after [`RUN`] on `demos` (arguments of `imitate demos`), and compares them.
fn kill_and_resume(demos: &[&str], extra: &[&str]) {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    let mut args = vec!["demos", "--out", "d.npz", "-q"];
    args.extend_from_slice(demos);
    let (ok, log) = imitate(d, &args);
    assert!(ok, "{log}");
    let mut full = vec!["train", "--demos", "d.npz", "--out", "full"];
    full.extend_from_slice(RUN);
    full.extend_from_slice(extra);
    let t0 = Instant::now();
    let (ok, log) = imitate(d, &full);
    assert!(ok, "{log}");
    let whole = t0.elapsed();
    let want = outcome(&d.join("full"));

    let mut fresh = vec!["train", "--demos", "d.npz", "--out", "cut", "--force"];
    fresh.extend_from_slice(RUN);
    fresh.extend_from_slice(extra);
    let resume = ["train", "--resume", "cut", "-q"];
    // Kill moments: a fixed pseudo-random sequence within the run's length.
    let mut x = 0x9e37_79b9_u64;
    let (mut interrupted, mut resumed) = (0, 0);
    let mut started = false;
    for _ in 0..5 {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let frac = 0.1 + 0.35 * ((x >> 33) as f64 / (1u64 << 31) as f64);
        let after = whole.mul_f64(frac);
        let can_resume = started && d.join("cut/checkpoints/resume.safetensors").exists();
        let args: &[&str] = if can_resume { &resume } else { &fresh };
        interrupted += kill_after(d, args, after) as usize;
        resumed += can_resume as usize;
        started = true;
        if d.join("cut/summary.json").exists() {
            break;
        }
    }
    // Finish: continue from the last resume point (or start over if none was written).
    if !d.join("cut/summary.json").exists() {
        let args: &[&str] = if d.join("cut/checkpoints/resume.safetensors").exists() {
            &resume
        } else {
            &fresh
        };
        resumed += (args == resume) as usize;
        let (ok, log) = imitate(d, args);
        assert!(ok, "{log}");
    }
    eprintln!(
        "{interrupted} kills of a running process, {resumed} resumes; uninterrupted run {whole:?}"
    );
    assert!(
        interrupted >= 2,
        "only {interrupted} kills hit a running process"
    );
    assert!(resumed >= 2, "only {resumed} resumes");
    let got = outcome(&d.join("cut"));
    assert_eq!(got.0.len(), want.0.len(), "metrics rows");
    for (i, (a, b)) in got.0.iter().zip(&want.0).enumerate() {
        assert_eq!(a, b, "metrics row {i} differs after {interrupted} kills");
    }
    assert_eq!(
        got.1, want.1,
        "final tensors differ after {interrupted} kills"
    );
    // A finished run has nothing to resume; the resume point is gone.
    assert!(!d.join("cut/checkpoints/resume.safetensors").exists());
    let (ok, log) = imitate(d, &resume);
    assert!(!ok && log.contains("finished"), "{log}");
}

#[test]
fn a_run_killed_at_random_points_resumes_to_the_same_end() {
    // With the cloning steps (`bc_steps`): their Adam and random stream are part of the resume point.
    kill_and_resume(
        &["--per-mode", "600", "--label-fraction", "0.05"],
        &["--set", "bc_steps=4", "--set", "bc_init_pseudo_labels=true"],
    );
}

/// The MuJoCo envs' state (positions, velocities, the solver's warm start,
/// the episode's random stream) survives a kill too.
#[test]
fn a_killed_mujoco_run_resumes_to_the_same_end() {
    if !cfg!(feature = "mujoco") {
        eprintln!("skipped: built without the mujoco feature");
        return;
    }
    let experts = concat!(env!("CARGO_MANIFEST_DIR"), "/../../experts/walker2d");
    kill_and_resume(
        &[
            "--env",
            "walker2d",
            "--per-mode",
            "1000",
            "--label-fraction",
            "0.1",
            "--experts",
            experts,
        ],
        &[
            "--env",
            "walker2d",
            "--set",
            "total_env_steps=15360",
            "--set",
            "ppo.n_envs=8",
            "--set",
            "ppo.n_steps=64",
        ],
    );
}

/// `imitate expert --resume`: the expert's PPO (with observation
/// normalisation) killed and continued ends with the same weights.
#[test]
fn a_killed_expert_training_resumes_to_the_same_expert() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    let args = |out: &'static str| -> Vec<&'static str> {
        vec![
            "expert",
            "--mode",
            "1",
            "--env-steps",
            "61440",
            "--out",
            out,
            "-q",
            "--set",
            "ppo.n_envs=8",
            "--set",
            "ppo.n_steps=64",
            "--set",
            "ppo.minibatches=4",
            "--set",
            "resume_every=1",
            "--set",
            "normalize_obs=true",
        ]
    };
    let t0 = Instant::now();
    let (ok, log) = imitate(d, &args("full"));
    assert!(ok, "{log}");
    let whole = t0.elapsed();
    let mut kills = 0;
    let mut looked = false;
    let point = d.join("cut/mode-1.resume.safetensors");
    let resume = vec!["expert", "--mode", "1", "--out", "cut", "--resume", "-q"];
    for frac in [0.3, 0.25, 0.3, 0.25, 0.3] {
        if d.join("cut/mode-1.safetensors").exists() {
            break;
        }
        let a = if point.exists() {
            resume.clone()
        } else {
            args("cut")
        };
        kills += kill_after(d, &a, whole.mul_f64(frac)) as usize;
        if !looked && point.exists() && !d.join("cut/mode-1.safetensors").exists() {
            let steps = looked_at_point(d, &["--mode", "1", "--out", "cut"]);
            // A budget that ends before the point: refused, naming it.
            let (ok, log) = imitate(d, &[&resume[..], &["--env-steps", "512"]].concat());
            assert!(
                !ok && log.contains("the resume point is after iteration"),
                "{log}"
            );
            assert!(steps > 0, "{steps}");
            looked = true;
        }
    }
    assert!(looked, "no resume point between the kills to evaluate");
    // Finish from the last resume point (or from scratch if none was written).
    if !d.join("cut/mode-1.safetensors").exists() {
        let a = if point.exists() {
            resume.clone()
        } else {
            args("cut")
        };
        let (ok, log) = imitate(d, &a);
        assert!(ok, "{log}");
    }
    eprintln!("expert: {kills} kills; uninterrupted {whole:?}");
    assert!(kills >= 2, "only {kills} kills hit a running process");
    let w = |p: &str| imitate::nn::TensorStore::load(&d.join(p)).unwrap().tensors;
    assert_eq!(w("cut/mode-1.safetensors"), w("full/mode-1.safetensors"));
    let rec = |p: &str| imitate::rl::expert::read_record(&d.join(p), 1).unwrap();
    assert_eq!(rec("cut").eval_return, rec("full").eval_return);
    assert_eq!(rec("cut").obs_norm, rec("full").obs_norm);
    assert!(!d.join("cut/mode-1.resume.safetensors").exists());
}

/// `imitate expert --eval-only` while a training is under way: it evaluates
/// the policy of the resume point (deterministic and with the demonstration
/// noise) and says so; returns the point's env steps.
fn looked_at_point(d: &Path, which: &[&str]) -> u64 {
    let mut args = vec!["expert", "--eval-only"];
    args.extend_from_slice(which);
    let (ok, log) = imitate(d, &args);
    assert!(ok, "{log}");
    let lines: Vec<&str> = log.lines().filter(|l| l.contains("20 episodes")).collect();
    assert_eq!(lines.len(), 2, "{log}");
    assert!(
        lines.iter().all(|l| l.contains("reach the time limit")),
        "{log}"
    );
    let at = log.split("resume point at ").nth(1).expect(&log);
    at.split(' ').next().unwrap().parse().expect(&log)
}

/// `imitate expert --algo sac --resume`: killed once its small resume point
/// exists (no replay buffer inside), SAC training continues to the end and
/// leaves an expert and no resume point.
#[test]
fn a_killed_sac_expert_training_continues_from_its_resume_point() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    let args = [
        "expert",
        "--mode",
        "2",
        "--algo",
        "sac",
        "--env-steps",
        "6000",
        "--out",
        "sac",
        "-q",
        "--set",
        "sac.hidden=[32, 32]",
        "--set",
        "sac.start_steps=300",
        "--set",
        "sac.learning_starts=300",
        "--set",
        "sac.resume_every=600",
        "--set",
        "sac.refill_steps=300",
    ];
    let point = d.join("sac/mode-2.resume.safetensors");
    let mut child = Command::new(env!("CARGO_BIN_EXE_imitate"))
        .args(args)
        .current_dir(d)
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !point.exists() && t0.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(point.exists(), "no resume point within 60 s");
    assert!(
        !d.join("sac/mode-2.safetensors").exists(),
        "finished before the kill"
    );
    let kb = std::fs::metadata(&point).unwrap().len() / 1024;
    assert!(kb < 200, "resume point of {kb} KiB");
    let steps = looked_at_point(d, &["--mode", "2", "--out", "sac"]);
    assert!(steps > 0 && steps.is_multiple_of(600), "{steps}");
    let resume = |extra: &[&str]| {
        let mut args = vec!["expert", "--mode", "2", "--out", "sac", "--resume", "-q"];
        args.extend_from_slice(extra);
        imitate(d, &args)
    };
    // A setting that changes what is learned cannot change on a resume.
    let (ok, log) = resume(&["--set", "sac.lr=0.1"]);
    assert!(
        !ok && log.contains("`sac.lr` cannot change on a resume"),
        "{log}"
    );
    // A budget of the point's own steps ends the training there (on a copy
    // of the folder): the expert is the point's policy, and no point stays.
    std::fs::create_dir_all(d.join("now")).unwrap();
    std::fs::copy(&point, d.join("now/mode-2.resume.safetensors")).unwrap();
    let at = steps.to_string();
    let args = ["expert", "--mode", "2", "--out", "now", "--resume", "-q"];
    let (ok, log) = imitate(d, &[&args[..], &["--env-steps", &at]].concat());
    assert!(ok, "{log}");
    let rec = imitate::rl::expert::read_record(&d.join("now"), 2).unwrap();
    assert_eq!(rec.config.total_env_steps as u64, steps);
    assert!(rec.eval_length > 0.0 && !d.join("now/mode-2.resume.safetensors").exists());
    // As if the training had started with bf16 products (on a CPU with
    // them): where this CPU lacks them it is refused naming the key, and
    // `sac.matmul="f32"` continues it either way.
    let mut st = imitate::nn::io::TensorStore::load(&point).unwrap();
    let mut stored: serde_json::Value = st.get_json("expert.config").unwrap();
    stored["sac"]["matmul"] = "bf16".into();
    st.put_json("expert.config", stored);
    st.save(&point).unwrap();
    if !imitate::nn::linalg::Precision::Bf16.available() {
        let (ok, log) = resume(&["--env-steps", "7000"]);
        assert!(
            !ok && log.contains("sac.matmul") && log.contains("\"bf16\" needs"),
            "{log}"
        );
        assert!(point.exists(), "the refusal removed the resume point");
    }
    // Resumed at f32, on one thread (it started on the default two: results
    // do not depend on it), with a longer refill of the lost replay buffer
    // and a longer budget.
    let (ok, log) = resume(&[
        "--threads",
        "1",
        "--set",
        "sac.matmul=\"f32\"",
        "--set",
        "sac.refill_steps=400",
        "--env-steps",
        "7000",
    ]);
    assert!(ok, "{log}");
    assert!(d.join("sac/mode-2.safetensors").exists() && !point.exists());
    let rec = imitate::rl::expert::read_record(&d.join("sac"), 2).unwrap();
    assert_eq!(rec.config.algo, imitate::rl::expert::ExpertAlgo::Sac);
    assert_eq!(rec.config.sac.threads, 1);
    assert_eq!(rec.config.sac.refill_steps, 400);
    assert_eq!(rec.config.sac.matmul, imitate::nn::linalg::Precision::F32);
    assert_eq!(rec.config.total_env_steps, 7000);
    assert!(rec.eval_length > 0.0 && rec.train_seconds > 0.0);
}
