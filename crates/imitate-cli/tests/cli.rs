//! The real binary in a temporary directory.

mod common;
use common::imitate;

/// The tiny budget of an adversarial run.
fn tiny() -> Vec<&'static str> {
    [common::TINY, common::DISC].concat()
}

#[test]
fn demos_train_eval_round_trip() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    let (ok, log) = imitate(d, &["demos", "--per-mode", "600", "--out", "d.npz"]);
    assert!(ok, "{log}");
    let set = imitate::data::DemoSet::load(&d.join("d.npz")).unwrap();
    assert_eq!(set.env_id, "trajectory2d");
    assert_eq!(set.counts(imitate::data::Split::Labeled), vec![6; 4]);
    // never overwrites without --force
    let (ok, log) = imitate(d, &["demos", "--per-mode", "600", "--out", "d.npz"]);
    assert!(!ok && log.contains("--force"), "{log}");

    let mut args = vec!["train", "--demos", "d.npz", "--out", "run", "-q"];
    args.extend_from_slice(&tiny());
    // The last evaluation over 2 repeats, the earlier ones over 1.
    args.extend_from_slice(&["--set", "eval.final_repeats=2"]);
    let (ok, log) = imitate(d, &args);
    assert!(ok, "{log}");
    for f in [
        "config.toml",
        "metrics.csv",
        "summary.json",
        "checkpoints/final.safetensors",
        "checkpoints/classifier.safetensors",
    ] {
        assert!(d.join("run").join(f).exists(), "missing {f}");
    }
    let (h, rows) = imitate::experiment::read_metrics(&d.join("run/metrics.csv")).unwrap();
    assert_eq!(rows.len(), 2);
    assert!(h.contains(&"eval/nmi".to_string()));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("run/summary.json")).unwrap())
            .unwrap();
    let nmi = summary["eval"]["nmi"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&nmi));

    let (ok, log) = imitate(d, &args);
    assert!(!ok && log.contains("already exists"), "{log}");

    // One repeat: the export (the first repeat's rows) then holds every
    // counted row.
    let (ok, log) = imitate(d, &["eval", "run", "--repeats", "1"]);
    assert!(ok, "{log}");
    let ex = imitate::data::npz::read_npz(&d.join("run/eval_rollouts.npz")).unwrap();
    for k in ["obs", "actions", "latent", "position", "code", "predicted"] {
        assert!(ex.contains_key(k), "export lacks {k}");
    }
    // The exported predictions reproduce the saved NMI: count (code, predicted)
    // pairs into the K×K matrix and recompute.
    let eval: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("run/eval.json")).unwrap()).unwrap();
    assert!(log.contains("NMI"), "{log}");
    let ints = |k: &str| match &ex[k].data {
        imitate::data::npz::ArrayData::I64(v) => v.clone(),
        _ => panic!("{k} is not i64"),
    };
    let (code, pred) = (ints("code"), ints("predicted"));
    assert_eq!(code.len(), pred.len());
    let mut counts = vec![vec![0.0f64; 4]; 4];
    for (&c, &p) in code.iter().zip(&pred) {
        counts[c as usize][p as usize] += 1.0;
    }
    // Episode lengths per mode sit beside the metrics (the 2D task never ends early).
    let lens: Vec<f64> = serde_json::from_value(eval["episode_len_per_mode"].clone()).unwrap();
    assert_eq!(lens.len(), 4);
    assert!(lens.iter().all(|&l| l > 0.0), "{lens:?}");
    let full: Vec<f64> = serde_json::from_value(eval["survival_per_mode"].clone()).unwrap();
    assert_eq!(
        full,
        vec![1.0; 4],
        "every 2D episode runs to its time limit"
    );
    let saved: Vec<Vec<f64>> = serde_json::from_value(eval["counts"].clone()).unwrap();
    assert_eq!(counts, saved);

    // The normalised task reward per mode: 0 a random policy, 1 the experts.
    let norm: Vec<f64> =
        serde_json::from_value(eval["normalized_task_reward_per_mode"].clone()).unwrap();
    let per: Vec<f64> = serde_json::from_value(eval["task_reward_per_mode"].clone()).unwrap();
    let (ex_r, rnd): (Vec<f64>, Vec<f64>) = (
        serde_json::from_value(eval["references"]["expert"].clone()).unwrap(),
        serde_json::from_value(eval["references"]["random"].clone()).unwrap(),
    );
    for j in 0..4 {
        assert!(ex_r[j] > rnd[j], "expert {ex_r:?} random {rnd:?}");
        assert!((norm[j] - (per[j] - rnd[j]) / (ex_r[j] - rnd[j])).abs() < 1e-9);
    }
    assert!(log.contains("normalised task reward per mode"), "{log}");
    let nmi = imitate::metrics::nmi(&counts);
    assert!(
        (nmi - eval["nmi"].as_f64().unwrap()).abs() < 1e-12,
        "{nmi} vs {}",
        eval["nmi"]
    );

    // Without --repeats, `eval` reruns the summary's protocol: its last
    // evaluation's 2 repeats of 120 steps for each of the 4 codes.
    let (ok, log) = imitate(d, &["eval", "run", "--force"]);
    assert!(ok, "{log}");
    let eval: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("run/eval.json")).unwrap()).unwrap();
    let total = |c: &serde_json::Value| -> f64 {
        let c: Vec<Vec<f64>> = serde_json::from_value(c.clone()).unwrap();
        c.iter().flatten().sum()
    };
    assert_eq!(total(&eval["counts"]), 960.0, "{eval}");
    assert_eq!(total(&summary["eval"]["counts"]), 960.0, "{summary}");

    let (ok, log) = imitate(d, &["plot", "run"]);
    assert!(ok, "{log}");
    for f in ["trajectories.png", "curves.png"] {
        let bytes = std::fs::read(d.join("run").join(f)).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{f} is not a PNG");
        assert!(bytes.len() > 10_000, "{f} looks empty");
    }
    let (ok, log) = imitate(d, &["plot", "run"]);
    assert!(!ok && log.contains("--force"), "{log}");
    // A run's config.toml is read as strictly as a --config file.
    let cfg = std::fs::read_to_string(d.join("run/config.toml")).unwrap();
    std::fs::write(d.join("run/config.toml"), format!("thread = 2\n{cfg}")).unwrap();
    let (ok, log) = imitate(d, &["eval", "run", "--force"]);
    assert!(
        !ok && log.contains("thread") && log.contains("config.toml"),
        "{log}"
    );
}

#[test]
fn bad_input_gives_clear_errors() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    let (ok, log) = imitate(d, &["demos", "--env", "nope"]);
    assert!(!ok && log.contains("unknown environment `nope`"), "{log}");
    let (ok, log) = imitate(d, &["train", "--demos", "missing.npz", "--out", "r"]);
    assert!(!ok && log.contains("missing.npz"), "{log}");
    // A failed start leaves no run directory behind that would need --force.
    assert!(!d.join("r").exists());
    let (ok, log) = imitate(d, &["train", "--algo", "nope", "--out", "r2"]);
    assert!(!ok && log.contains("unknown method"), "{log}");
    let (ok, log) = imitate(d, &["train", "--set", "ppo.nope=1", "--out", "r3"]);
    assert!(!ok && log.contains("unknown key `nope`"), "{log}");
    // The same strictness for a --config file, and nothing written on refusal.
    std::fs::write(
        d.join("c.toml"),
        "algo = \"gail\"\n[method]\nrim_ramp_len = 5\n",
    )
    .unwrap();
    let (ok, log) = imitate(d, &["train", "--config", "c.toml", "--out", "r5"]);
    assert!(
        !ok && log.contains("method.rim_ramp_len") && log.contains("c.toml"),
        "{log}"
    );
    assert!(!d.join("r5").exists());
    // A demo file made for other env parameters is refused.
    let (ok, _) = imitate(
        d,
        &[
            "demos",
            "--per-mode",
            "200",
            "--env-param",
            "num_modes=2",
            "--out",
            "two.npz",
        ],
    );
    assert!(ok);
    let (ok, log) = imitate(d, &["train", "--demos", "two.npz", "--out", "r4"]);
    assert!(!ok && log.contains("made for env"), "{log}");
}

/// MuJoCo end to end on a tiny budget: train one Reacher expert per mode
/// (two targets), build demonstrations from them, train on them.
#[test]
fn mujoco_experts_demos_and_training() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let env = ["--env", "reacher6", "--env-param", "num_modes=2"];
    // Mode 0 by PPO, mode 1 by SAC: both are stored as the same kind of policy.
    let ppo = [
        "--env-steps",
        "4096",
        "--set",
        "ppo.n_envs=4",
        "--set",
        "ppo.n_steps=256",
    ];
    let sac = [
        "--algo",
        "sac",
        "--env-steps",
        "1500",
        "--set",
        "sac.hidden=[32, 32]",
        "--set",
        "sac.start_steps=500",
        "--set",
        "sac.learning_starts=500",
    ];
    for (mode, how) in [("0", &ppo[..]), ("1", &sac[..])] {
        let mut args = vec!["expert", "--mode", mode];
        args.extend_from_slice(&env);
        args.extend_from_slice(how);
        let (ok, out) = imitate(d, &args);
        assert!(ok, "{out}");
        assert!(out.contains("final goal distance"), "{out}");
    }
    assert!(d.join("experts/reacher6/mode-1.safetensors").is_file());
    let rec = std::fs::read_to_string(d.join("experts/reacher6/mode-1.json")).unwrap();
    assert!(
        rec.contains(r#""algo": "sac""#) && rec.contains(r#""activation": "relu""#),
        "{rec}"
    );
    // A second training of a stored mode is refused without --force.
    let (ok, out) = imitate(
        d,
        &[
            "expert",
            "--mode",
            "0",
            "--env",
            "reacher6",
            "--env-param",
            "num_modes=2",
        ],
    );
    assert!(!ok && out.contains("--force"), "{out}");
    // Experts of other env parameters are refused by name.
    let (ok, out) = imitate(
        d,
        &["demos", "--env", "reacher6", "--env-param", "num_modes=3"],
    );
    assert!(!ok && out.contains("experts/reacher6"), "{out}");
    // Experts kept elsewhere: the demonstrations record their folder.
    std::fs::rename(d.join("experts/reacher6"), d.join("mine")).unwrap();
    let mut args = vec![
        "demos",
        "--per-mode",
        "500",
        "--label-fraction",
        "0.1",
        "--out",
        "r.npz",
        "--experts",
        "mine",
    ];
    args.extend_from_slice(&env);
    let (ok, out) = imitate(d, &args);
    assert!(ok, "{out}");
    // Per mode, how the demonstrated episodes went.
    assert!(
        out.contains("mode 1:") && out.contains("final goal distance"),
        "{out}"
    );
    let mut args = vec![
        "train",
        "--algo",
        "ess-infogail",
        "--demos",
        "r.npz",
        "--out",
        "run",
    ];
    args.extend_from_slice(&env);
    args.extend_from_slice(&tiny());
    let (ok, out) = imitate(d, &args);
    assert!(ok, "{out}");
    assert!(d.join("run/summary.json").is_file());
    // The evaluation's normalised task reward rolls out the experts the
    // demonstrations name (experts/reacher6 no longer exists).
    let (ok, out) = imitate(d, &["eval", "run", "--repeats", "1"]);
    assert!(ok && out.contains("r.npz (mine)"), "{out}");
    let eval: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("run/eval.json")).unwrap()).unwrap();
    assert_eq!(
        eval["normalized_task_reward_per_mode"]
            .as_array()
            .map(Vec::len),
        Some(2),
        "{eval}"
    );
}
