//! Bad input and faults, as a new user meets them: every refusal is a clear
//! error (exit 1, never a panic's 101), given before anything is written, and
//! `--force` replaces only what a run wrote.

mod common;
use common::imitate;

use std::path::Path;
use std::process::{Command, Stdio};

use common::DISC;

/// The tiny budget, quiet.
fn tiny() -> Vec<&'static str> {
    [common::TINY, &["-q"]].concat()
}

/// Runs the binary and returns (exit code, output).
fn code(dir: &Path, args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_imitate"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ),
    )
}

fn demos(d: &Path) {
    common::small_demos(d);
}

#[test]
fn out_of_range_settings_are_refused_before_the_run_directory_exists() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    demos(d);
    // (setting, what the message must name)
    let cases = [
        ("ppo.n_envs=0", "ppo.n_envs"),
        ("ppo.n_steps=0", "ppo.n_steps"),
        ("method.disc.batch=0", "method.disc.batch"),
        ("method.disc.batch=5000", "rollout"),
        ("classifier.batch=0", "classifier.batch"),
        ("classifier.epochs=0", "classifier.epochs"),
        ("classifier.holdout=1.0", "classifier.holdout"),
        ("ppo.policy_lr=-1", "ppo.policy_lr"),
        ("ppo.gamma=2", "ppo.gamma"),
        ("ppo.minibatches=100000", "rows of a batch"),
        ("threads=0", "threads"),
        ("total_env_steps=0", "total_env_steps"),
        ("eval.repeats=0", "eval.repeats"),
        ("algo=foo", "unknown method `foo`"),
        // A value of the wrong type names its key, not the whole config.
        ("ppo.epochs=-1", "`ppo.epochs`"),
        ("obs_norm=3", "`obs_norm`"),
        ("method.disc.batch=-1", "`method.disc.batch`"),
        ("eval.protocol=foo", "`eval.protocol`"),
    ];
    for (i, (set, want)) in cases.iter().enumerate() {
        let out = format!("r{i}");
        let mut args = vec!["train", "--demos", "d.npz", "--out", &out];
        args.extend_from_slice(&tiny());
        args.extend_from_slice(DISC);
        args.extend_from_slice(&["--set", set]);
        let (c, log) = code(d, &args);
        assert_eq!(c, 1, "{set}: exit {c}: {log}");
        assert!(log.contains(want), "{set}: message lacks `{want}`: {log}");
        assert!(!d.join(&out).exists(), "{set}: left {out} behind");
    }
    // Experts get the same checks.
    let (c, log) = code(
        d,
        &[
            "expert",
            "--mode",
            "0",
            "--set",
            "ppo.n_envs=0",
            "--out",
            "ex",
        ],
    );
    assert!(c == 1 && log.contains("ppo.n_envs"), "exit {c}: {log}");
    // `eval --repeats 0` on a real run.
    let mut args = vec!["train", "--demos", "d.npz", "--out", "ok"];
    args.extend_from_slice(&tiny());
    args.extend_from_slice(DISC);
    assert!(imitate(d, &args).0);
    let (c, log) = code(d, &["eval", "ok", "--repeats", "0"]);
    assert!(c == 1 && log.contains("eval.repeats"), "exit {c}: {log}");
}

#[test]
fn the_method_a_setting_names_is_the_method_trained() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    demos(d);
    std::fs::write(d.join("c.toml"), "algo = \"gail\"\n").unwrap();
    let mut args = vec![
        "train",
        "--demos",
        "d.npz",
        "--config",
        "c.toml",
        "--out",
        "g",
        "--no-eval",
    ];
    args.extend_from_slice(&tiny());
    args.extend_from_slice(DISC);
    assert!(imitate(d, &args).0);
    let cfg = std::fs::read_to_string(d.join("g/config.toml")).unwrap();
    assert!(
        cfg.contains("algo = \"gail\"") && !cfg.contains("rim"),
        "{cfg}"
    );
    let mut args = vec![
        "train",
        "--demos",
        "d.npz",
        "--set",
        "algo=bc",
        "--set",
        "method.epochs=2",
        "--out",
        "b",
    ];
    args.extend_from_slice(&tiny());
    assert!(imitate(d, &args).0);
    let m = std::fs::read_to_string(d.join("b/metrics.csv")).unwrap();
    let rows: Vec<&str> = m.lines().collect();
    assert_eq!(rows.len(), 3, "two BC epochs: {m}");
    let header: Vec<&str> = rows[0].split(',').collect();
    let mse = header.iter().position(|h| *h == "bc/mse").unwrap();
    assert!(rows[1]
        .split(',')
        .nth(mse)
        .unwrap()
        .parse::<f64>()
        .unwrap()
        .is_finite());
    // A BC run is drawn and reported like any other.
    let (ok, log) = imitate(d, &["plot", "b"]);
    assert!(ok, "{log}");
    assert!(d.join("b/trajectories.png").is_file() && d.join("b/curves.png").is_file());
    let (ok, log) = imitate(d, &["report", "b"]);
    assert!(ok && log.contains("| bc |"), "{log}");
}

#[test]
fn force_replaces_only_what_a_run_wrote_and_reports_never_overwrite() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    demos(d);
    let mut args = vec!["train", "--demos", "d.npz", "--out", "r"];
    args.extend_from_slice(&tiny());
    args.extend_from_slice(DISC);
    assert!(imitate(d, &args).0);
    assert!(imitate(d, &["eval", "r"]).0);
    assert!(imitate(d, &["plot", "r"]).0);
    std::fs::write(d.join("r/checkpoints/mine.safetensors"), b"user data").unwrap();
    std::fs::write(d.join("r/notes.md"), b"user notes").unwrap();
    args.push("--force");
    args.push("--no-eval");
    assert!(imitate(d, &args).0);
    for gone in [
        "eval.json",
        "eval_rollouts.npz",
        "trajectories.png",
        "curves.png",
        "checkpoints/classifier.safetensors",
    ] {
        assert!(
            !d.join("r").join(gone).exists(),
            "{gone} of the old run survived --force"
        );
    }
    assert_eq!(
        std::fs::read(d.join("r/checkpoints/mine.safetensors")).unwrap(),
        b"user data"
    );
    assert_eq!(std::fs::read(d.join("r/notes.md")).unwrap(), b"user notes");
    // A --no-eval run is readable by report, and one unreadable run does not stop the table.
    std::fs::create_dir_all(d.join("broken")).unwrap();
    std::fs::write(d.join("broken/summary.json"), b"{ not json").unwrap();
    let (ok, log) = imitate(d, &["report", "r", "broken", "--out", "t.md"]);
    assert!(ok, "{log}");
    let table = std::fs::read_to_string(d.join("t.md")).unwrap();
    assert!(
        table.contains("| trajectory2d | ess-infogail | 1 |") && table.contains("broken"),
        "{table}"
    );
    let (c, log) = code(d, &["report", "r", "--out", "t.md"]);
    assert!(c == 1 && log.contains("--force"), "{log}");
    assert!(imitate(d, &["report", "r", "--out", "t.md", "--force"]).0);
}

#[test]
fn data_the_methods_cannot_use_is_refused_naming_the_file() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    demos(d);
    // Labels of the labeled split wiped (-1): per-mode BC refuses, as the adversarial methods do.
    let mut set = imitate::data::DemoSet::load(&d.join("d.npz")).unwrap();
    set.data.label.iter_mut().for_each(|l| *l = -1);
    set.source = None;
    set.save(&d.join("nolabels.npz"), false).unwrap();
    for algo in ["bc", "ess-infogail"] {
        let mut args = vec![
            "train",
            "--algo",
            algo,
            "--demos",
            "nolabels.npz",
            "--out",
            "x",
        ];
        args.extend_from_slice(&tiny());
        if algo != "bc" {
            args.extend_from_slice(DISC);
        }
        let (c, log) = code(d, &args);
        assert!(
            c == 1 && log.contains("nolabels.npz") && log.contains("label"),
            "{algo}: {log}"
        );
        assert!(!d.join("x").exists());
    }
    // A split code outside 0..=2 is refused, not read as another split.
    let mut a = imitate::data::npz::read_npz(&d.join("d.npz")).unwrap();
    let mut split: Vec<i64> = match &a["split"].data {
        imitate::data::npz::ArrayData::U8(v) => v.iter().map(|&x| x as i64).collect(),
        other => panic!("split is stored as {other:?}"),
    };
    split[0] = -1;
    a.insert("split".into(), imitate::data::npz::Array::i64(split));
    imitate::data::npz::write_npz(&d.join("badsplit.npz"), &a).unwrap();
    let mut args = vec!["train", "--demos", "badsplit.npz", "--out", "y"];
    args.extend_from_slice(&tiny());
    args.extend_from_slice(DISC);
    let (c, log) = code(d, &args);
    assert!(
        c == 1 && log.contains("split") && log.contains("-1"),
        "{log}"
    );
    // A checkpoint with NaN weights is refused, not evaluated to NMI 0.
    let mut args = vec!["train", "--demos", "d.npz", "--out", "n"];
    args.extend_from_slice(&tiny());
    args.extend_from_slice(DISC);
    assert!(imitate(d, &args).0);
    let p = d.join("n/checkpoints/final.safetensors");
    let mut st = imitate::nn::TensorStore::default();
    let good = imitate::nn::TensorStore::load(&p).unwrap();
    for (name, (shape, v)) in &good.tensors {
        let mut v = v.clone();
        if name == "policy.0.weight" {
            v[3] = f32::NAN;
        }
        st.insert(name.clone(), shape.clone(), &v);
    }
    st.metadata = good.metadata.clone();
    st.save(&p).unwrap();
    let (c, log) = code(d, &["eval", "n", "--force"]);
    assert!(
        c == 1 && log.contains("non-finite") && log.contains("policy.0.weight"),
        "{log}"
    );
}

#[test]
fn a_closed_stdout_is_not_a_panic() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_imitate"))
        .arg("list")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{:?}: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}
