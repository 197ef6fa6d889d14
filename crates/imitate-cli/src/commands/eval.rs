//! `imitate eval RUN_DIR`.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::Result;
use imitate::data::npz::{write_npz, Array};
use imitate::metrics::{evaluate, EvalRollouts};

use crate::ui::Ui;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// A run directory written by `imitate train`.
    pub run_dir: PathBuf,
    /// Checkpoint name in RUN_DIR/checkpoints (without .safetensors).
    #[arg(long, default_value = "final")]
    pub checkpoint: String,
    /// Repeats (default: the run's eval.repeats).
    #[arg(long)]
    pub repeats: Option<usize>,
    /// Seed of the evaluation rollouts.
    #[arg(long, default_value_t = 12345)]
    pub seed: u64,
    /// Where to export the evaluation rollouts (default RUN_DIR/eval_rollouts.npz).
    #[arg(long)]
    pub export: Option<PathBuf>,
    /// Overwrite existing eval.json / export files.
    #[arg(long)]
    pub force: bool,
}

pub fn run(a: Args, ui: &Ui) -> Result<()> {
    let super::LoadedRun {
        dir: rd,
        cfg,
        make,
        spec,
        mut learner,
        classifier: mut clf,
    } = super::load_run(&a.run_dir, &a.checkpoint)?;
    let export = a
        .export
        .clone()
        .unwrap_or_else(|| rd.path().join("eval_rollouts.npz"));
    let json = rd.path().join("eval.json");
    for p in [&export, &json] {
        if p.exists() && !a.force {
            anyhow::bail!(
                "{} already exists; pass --force to overwrite it",
                p.display()
            );
        }
    }
    let mut ecfg = cfg.eval.clone();
    if let Some(r) = a.repeats {
        ecfg.repeats = r;
    }
    let mut kept = EvalRollouts::default();
    let t = std::time::Instant::now();
    let res = evaluate(
        &*make,
        &mut learner.ppo.policy,
        &learner.latent,
        &mut clf,
        &ecfg,
        a.seed,
        Some(&mut kept),
    )?;
    std::fs::write(&json, serde_json::to_string_pretty(&res)?)?;
    // Export: rows of every code, concatenated.
    let (d, act, ld) = (
        spec.obs_dim,
        spec.act_dim,
        learner.latent.k + learner.latent.eps_dim,
    );
    let mut m = BTreeMap::new();
    let cat_f = |f: &dyn Fn(&imitate::rl::Rollout) -> &Vec<f32>| {
        kept.per_code
            .iter()
            .flat_map(|r| f(r).iter().cloned())
            .collect::<Vec<f32>>()
    };
    let n: usize = kept.per_code.iter().map(|r| r.len()).sum();
    m.insert("obs".into(), Array::f32(vec![n, d], cat_f(&|r| &r.obs)));
    m.insert(
        "next_obs".into(),
        Array::f32(vec![n, d], cat_f(&|r| &r.next_obs)),
    );
    m.insert(
        "actions".into(),
        Array::f32(vec![n, act], cat_f(&|r| &r.actions)),
    );
    m.insert(
        "latent".into(),
        Array::f32(vec![n, ld], cat_f(&|r| &r.latent)),
    );
    m.insert(
        "position".into(),
        Array::f32(vec![n, 2], cat_f(&|r| &r.positions)),
    );
    m.insert(
        "eval_reward".into(),
        Array::f32(vec![n], cat_f(&|r| &r.eval_reward)),
    );
    let code: Vec<i64> = kept
        .per_code
        .iter()
        .enumerate()
        .flat_map(|(j, r)| std::iter::repeat_n(j as i64, r.len()))
        .collect();
    m.insert("code".into(), Array::i64(code));
    m.insert(
        "mode".into(),
        Array::i64(
            kept.per_code
                .iter()
                .flat_map(|r| r.modes.iter().map(|&x| x as i64))
                .collect(),
        ),
    );
    m.insert(
        "predicted".into(),
        Array::i64(kept.predicted.iter().flatten().map(|&x| x as i64).collect()),
    );
    m.insert(
        "done".into(),
        Array::bool(
            kept.per_code
                .iter()
                .flat_map(|r| r.episode_end.iter().cloned())
                .collect(),
        ),
    );
    m.insert(
        "n_envs".into(),
        Array::i64(vec![kept.per_code.first().map_or(0, |r| r.n_envs as i64)]),
    );
    m.insert("env_id".into(), Array::string(spec.id.clone()));
    write_npz(&export, &m)?;
    ui.info(format!(
        "{}: NMI {:.3}  ENT {:.3}  task reward {:.2} (per mode {:?}) in {:.1}s",
        a.run_dir.display(),
        res.nmi,
        res.ent,
        res.task_reward,
        res.task_reward_per_mode
            .iter()
            .map(|x| (x * 100.0).round() / 100.0)
            .collect::<Vec<_>>(),
        t.elapsed().as_secs_f64()
    ));
    ui.info(format!(
        "count matrix (rows: code, cols: classified mode): {:?}",
        res.counts
    ));
    ui.info(format!(
        "wrote {} and {} (rows are time-major per code: row t*n_envs + i)",
        json.display(),
        export.display()
    ));
    Ok(())
}
