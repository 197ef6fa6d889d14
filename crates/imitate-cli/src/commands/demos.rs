//! `imitate demos`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use imitate::data::{build::build_demo_set, DemoConfig, Split};

use crate::ui::Ui;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub env: super::EnvArgs,
    /// Expert steps per mode before the imbalance is applied (default: the
    /// env's, e.g. 20,000 for trajectory2d, 100,000 for reacher6).
    #[arg(long)]
    pub per_mode: Option<usize>,
    /// Largest-to-smallest mode ratio of the unlabeled set.
    #[arg(long, default_value_t = 20.0)]
    pub imbalance: f64,
    /// Labeled steps per mode, as a fraction of --per-mode (default: the
    /// paper's for the env: 1%; Reacher 0.5%; Humanoid 2%).
    #[arg(long)]
    pub label_fraction: Option<f64>,
    /// Folder of the trained experts of an env without a scripted expert
    /// (default: experts/ENV, where `imitate expert` writes them).
    #[arg(long)]
    pub experts: Option<PathBuf>,
    /// Seed of the expert rollouts.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output file (default: demos/ENV.npz).
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Overwrite an existing output file.
    #[arg(long)]
    pub force: bool,
    /// Also train the evaluation's behaviour classifier on the new file and
    /// report its held-out accuracy.
    #[arg(long)]
    pub classifier: bool,
}

pub fn run(a: Args, ui: &Ui) -> Result<()> {
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("demos/{}.npz", a.env.env)));
    imitate::experiment::ensure_free(&out, a.force)?;
    let params = super::env_params(&a.env.env_param)?;
    let make = imitate::env::factory(&a.env.env, &params)?;
    let mut env = make()?;
    let mut expert = imitate::rl::expert::demonstrator(env.spec(), a.experts.as_deref())?;
    let (per_mode, label_fraction) = imitate::data::build::paper_demo_sizes(&a.env.env);
    let cfg = DemoConfig {
        per_mode: a.per_mode.unwrap_or(per_mode),
        imbalance_ratio: a.imbalance,
        label_fraction: a.label_fraction.unwrap_or(label_fraction),
        seed: a.seed,
    };
    let k = env.spec().num_modes;
    let pb = ui.bar(k as u64, "experts");
    let t = std::time::Instant::now();
    let set = build_demo_set(env.as_mut(), expert.as_mut(), &cfg, &mut |done, _| {
        pb.set_position(done as u64)
    })?;
    pb.finish_and_clear();
    set.save(&out, a.force)
        .with_context(|| format!("writing {}", out.display()))?;
    ui.info(format!(
        "wrote {} in {:.2}s: {} rows; unlabeled per mode {:?}, labeled per mode {:?}, held back {:?}",
        out.display(),
        t.elapsed().as_secs_f64(),
        set.data.len(),
        set.counts(Split::Unlabeled),
        set.counts(Split::Labeled),
        set.counts(Split::HeldBack),
    ));
    // What the imitator will see: how the experts' demonstrated episodes went, per mode.
    if let Some(per_mode) = set.info["expert_episodes_per_mode"].as_array() {
        for (m, e) in per_mode.iter().enumerate() {
            let opt = |k: &str, unit: &str, label: &str| {
                e[k].as_f64()
                    .map(|v| format!(", {label} {v:.3}{unit}"))
                    .unwrap_or_default()
            };
            ui.info(format!(
                "mode {m}: {} finished episodes, {:.0}% reach the time limit, mean length {:.0}{}{}{}",
                e["episodes"],
                100.0 * e["survival"].as_f64().unwrap_or(f64::NAN),
                e["mean_len"].as_f64().unwrap_or(f64::NAN),
                opt("mean_vx", " m/s", "mean v_x"),
                opt("mean_drift", " m", "|x drift|"),
                opt("mean_goal_distance", "", "final goal distance"),
            ));
        }
    }
    if a.classifier {
        super::train_classifier(&set, &Default::default(), ui)?;
    }
    Ok(())
}
