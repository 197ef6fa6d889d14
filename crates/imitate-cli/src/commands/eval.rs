//! `imitate eval RUN_DIR`.

use std::path::PathBuf;

use anyhow::Result;
use imitate::experiment::ensure_free;
use imitate::metrics::{evaluate, EvalRollouts};

use crate::ui::Ui;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// A run directory written by `imitate train`.
    pub run_dir: PathBuf,
    /// Checkpoint name in RUN_DIR/checkpoints (without .safetensors).
    #[arg(long, default_value = "final")]
    pub checkpoint: String,
    /// Repeats (default: those of the run's last evaluation, the one its
    /// summary reports: eval.final_repeats, else eval.repeats).
    #[arg(long)]
    pub repeats: Option<usize>,
    /// Seed of the evaluation rollouts.
    #[arg(long, default_value_t = 12345)]
    pub seed: u64,
    /// Where to export the first repeat's evaluation rollouts (default
    /// RUN_DIR/eval_rollouts.npz).
    #[arg(long)]
    pub export: Option<PathBuf>,
    /// Add N(0, SIGMA²) to every action after the policy, clipped to ±1, as
    /// the experts act in the demonstrations (0.1); default: the run's
    /// eval.action_noise (0: the deterministic policy).
    #[arg(long, value_name = "SIGMA")]
    pub action_noise: Option<f32>,
    /// Folder of the experts that made the run's demonstrations, for the
    /// normalised task reward (default: the folder the run's demonstration
    /// file names, else experts/ENV).
    #[arg(long)]
    pub experts: Option<PathBuf>,
    /// Where to write the evaluation's figures (default RUN_DIR/eval.json).
    #[arg(long)]
    pub json: Option<PathBuf>,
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
    let json = a
        .json
        .clone()
        .unwrap_or_else(|| rd.path().join("eval.json"));
    for p in [&export, &json] {
        ensure_free(p, a.force)?;
    }
    // The protocol of the summary's evaluation, so a rerun is comparable.
    let mut ecfg = cfg.eval.last();
    if let Some(r) = a.repeats {
        ecfg.repeats = r;
    }
    if let Some(sigma) = a.action_noise {
        ecfg.action_noise = sigma;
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
    // The normalised task reward per mode: 0 a random policy, 1 the experts
    // of the demonstrations (both rolled out here).
    let mut out = serde_json::to_value(&res)?;
    let experts = a.experts.clone().or_else(|| demos_experts(&cfg, ui));
    let refs =
        imitate::metrics::References::measure(make()?.as_mut(), experts.as_deref(), 10, a.seed);
    let normalized = match refs {
        Ok(r) => {
            let n = r.per_mode(&res.task_reward_per_mode);
            out["normalized_task_reward_per_mode"] = serde_json::to_value(&n)?;
            out["references"] = serde_json::to_value(&r)?;
            format!("normalised task reward per mode {:?}", round2(&n))
        }
        Err(e) => format!("no normalised task reward: {e}"),
    };
    imitate::files::write_atomic(&json, serde_json::to_string_pretty(&out)?.as_bytes())?;
    kept.save(&export, &spec.id)?;
    let noise = match ecfg.action_noise > 0.0 {
        true => format!(" (actions + N(0, {}²))", ecfg.action_noise),
        false => String::new(),
    };
    ui.info(format!(
        "{}{noise}: NMI {:.3}  ENT {:.3}  task reward {:.2} ({}) in {:.1}s",
        a.run_dir.display(),
        res.nmi,
        res.ent,
        res.task_reward,
        super::per_mode(&res),
        t.elapsed().as_secs_f64()
    ));
    ui.info(normalized);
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

/// The experts folder the run's demonstration file records (files built
/// before it was recorded, or by scripted experts, name none).
fn demos_experts(cfg: &imitate::algos::TrainConfig, ui: &Ui) -> Option<PathBuf> {
    let demos = cfg.demos.as_ref()?;
    match imitate::data::DemoSet::read_info(demos) {
        Ok(info) => {
            let dir = info["experts"].as_str().map(PathBuf::from);
            if let Some(d) = &dir {
                ui.info(format!(
                    "normalising against the experts of {} ({})",
                    demos.display(),
                    d.display()
                ));
            }
            dir
        }
        Err(e) => {
            ui.info(format!(
                "cannot read which experts made the demonstrations: {e}"
            ));
            None
        }
    }
}

fn round2(v: &[f64]) -> Vec<f64> {
    v.iter().map(|x| (x * 100.0).round() / 100.0).collect()
}
