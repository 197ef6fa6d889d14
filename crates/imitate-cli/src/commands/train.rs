//! `imitate train`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use imitate::algos::{Preset, TrainConfig, METHODS};
use imitate::data::{build::build_demo_set, DemoConfig, DemoSet};
use imitate::experiment::RunDir;

use crate::ui::Ui;

fn algo_help() -> String {
    let mut s = String::from("Method to train:\n");
    for m in METHODS {
        s.push_str(&format!("  {}: {}\n", m.name, m.about));
    }
    s
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Environment (see `imitate list`).
    #[arg(long)]
    pub env: Option<String>,
    /// Environment parameter KEY=VALUE (repeatable).
    #[arg(long = "env-param", value_name = "KEY=VALUE")]
    pub env_param: Vec<String>,
    #[arg(long, long_help = algo_help(), help = "Method (ess-infogail, gail, infogail, ...; see --help)")]
    pub algo: Option<String>,
    /// Demonstration file from `imitate demos` (default: build one with the env's
    /// scripted experts and keep it in the run directory as demos.npz).
    #[arg(long)]
    pub demos: Option<PathBuf>,
    /// The settings to start from, under the config file and the flags:
    /// `paper` (the default: the paper's protocol, exactly) or `recommended`
    /// (the settings being chosen by measurement to make locomotion imitators
    /// walk at the paper's budget; docs/results/recommended.md).
    #[arg(long, value_name = "NAME", value_parser = clap::builder::PossibleValuesParser::new(Preset::ALL.map(Preset::name)))]
    pub preset: Option<String>,
    /// Full config file (TOML, as written to RUN_DIR/config.toml); flags override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Config override KEY=VALUE (repeatable), e.g. `ppo.n_envs=32` or `method.info_reward_coef=0.2`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Env steps to train for (default 2,000,000, the paper's budget).
    #[arg(long)]
    pub env_steps: Option<usize>,
    /// Master seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run directory (default: runs/ALGO-ENV-sSEED).
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Replace the run files in an existing run directory.
    #[arg(long)]
    pub force: bool,
    /// Skip the behaviour classifier and all evaluation.
    #[arg(long)]
    pub no_eval: bool,
    /// Continue the interrupted run in RUN_DIR from its last resume point
    /// (`checkpoints/resume.safetensors`, written every `resume_every`
    /// iterations); the run ends as it would have without the interruption.
    #[arg(long, value_name = "RUN_DIR", conflicts_with_all = ["env", "env_param", "algo", "preset", "demos", "config", "set", "env_steps", "seed", "out", "force", "no_eval"])]
    pub resume: Option<PathBuf>,
}

/// Builds the run's config: the chosen method's defaults, then the file,
/// then the flags and `--set` assignments (a flag is an assignment of its key).
pub fn config(a: &Args) -> Result<TrainConfig> {
    use imitate::experiment::overrides::parse_assignment;
    use toml::Value;
    let file = match &a.config {
        Some(p) => {
            let s =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            Some(
                toml::from_str::<toml::Table>(&s)
                    .with_context(|| format!("parsing {}", p.display()))?,
            )
        }
        None => None,
    };
    let mut sets: Vec<(String, Value)> = Vec::new();
    if let Some(algo) = &a.algo {
        sets.push(("algo".into(), Value::String(algo.clone())));
    }
    if let Some(p) = &a.preset {
        sets.push(("preset".into(), Value::String(p.clone())));
    }
    if let Some(e) = &a.env {
        sets.push(("env".into(), Value::String(e.clone())));
    }
    for (k, v) in super::env_params(&a.env_param)? {
        let v = Value::try_from(v).with_context(|| format!("--env-param {k}"))?;
        sets.push((format!("env_params.{k}"), v));
    }
    if let Some(n) = a.env_steps {
        sets.push(("total_env_steps".into(), Value::Integer(n as i64)));
    }
    if let Some(s) = a.seed {
        sets.push(("seed".into(), Value::Integer(s as i64)));
    }
    for s in &a.set {
        sets.push(parse_assignment(s)?);
    }
    let what = a.config.as_ref().map_or("the flags".to_string(), |p| {
        format!("{} and the flags", p.display())
    });
    TrainConfig::build(file.as_ref(), &sets).with_context(|| format!("config from {what}"))
}

pub fn run(a: Args, ui: &Ui) -> Result<()> {
    if let Some(dir) = &a.resume {
        return resume(dir, ui);
    }
    let mut cfg = config(&a)?;
    let make = imitate::env::factory(&cfg.env, &cfg.env_params)?;
    let spec = make()?.spec().clone();
    // Record the env's full parameters so the run is reproducible from config.toml alone.
    if let serde_json::Value::Object(p) = &spec.params {
        cfg.env_params = p.clone();
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/{}-{}-s{}", cfg.algo, cfg.env, cfg.seed)));
    // Every input is read and checked before anything is written.
    imitate::experiment::ensure_free_dir(&out, a.force)?;
    let (demos, built) = match &a.demos {
        Some(p) => {
            let d = DemoSet::load_for(p, &spec)
                .with_context(|| format!("loading demonstrations {}", p.display()))?;
            // Where --resume finds them again, wherever it runs from.
            cfg.demos = Some(std::fs::canonicalize(p).unwrap_or_else(|_| p.clone()));
            (d, false)
        }
        None => {
            let mut env = make()?;
            let mut ex =
                imitate::rl::expert::demonstrator(&spec, None).context("no --demos given")?;
            let set = build_demo_set(
                env.as_mut(),
                ex.as_mut(),
                &DemoConfig::default(),
                &mut |_, _| {},
            )?;
            (set, true)
        }
    };
    let t = std::time::Instant::now();
    let (mut run, mut clf) = imitate::algos::start_run(&imitate::algos::NewRun {
        cfg: &cfg,
        spec: &spec,
        demos: &demos,
        keep_demos: built,
        evaluate: !a.no_eval,
        out: &out,
        force: a.force,
    })?;
    if let Some(c) = &clf {
        super::report_classifier(c, t.elapsed().as_secs_f64(), ui);
    }
    if built {
        ui.info(format!(
            "built demonstrations with the scripted experts: {}",
            out.join("demos.npz").display()
        ));
    }
    fit(&cfg, &*make, &demos, clf.as_mut(), &mut run, None, ui)
}

/// `--resume RUN_DIR`: the run's own config, demonstrations and classifier,
/// and its resume point.
fn resume(dir: &std::path::Path, ui: &Ui) -> Result<()> {
    let (mut run, cfg) = imitate::algos::open_resume(dir)?;
    let make = imitate::env::factory(&cfg.env, &cfg.env_params)?;
    let spec = make()?.spec().clone();
    let (demos, mut clf, store) = imitate::algos::resume_inputs(&run, &cfg, &spec)
        .with_context(|| format!("loading what {} continues from", dir.display()))?;
    fit(
        &cfg,
        &*make,
        &demos,
        clf.as_mut(),
        &mut run,
        Some(&store),
        ui,
    )
}

/// Trains (or continues) with a progress bar and reports the result.
fn fit(
    cfg: &TrainConfig,
    make: &dyn Fn() -> imitate::Result<Box<dyn imitate::env::Env>>,
    demos: &DemoSet,
    clf: Option<&mut imitate::metrics::BehaviourClassifier>,
    run: &mut RunDir,
    resume: Option<&imitate::nn::TensorStore>,
    ui: &Ui,
) -> Result<()> {
    let out = run.path().to_path_buf();
    let bc = matches!(imitate::algos::build(cfg)?, imitate::algos::Algo::Bc(_));
    let iters = match imitate::algos::build(cfg)? {
        imitate::algos::Algo::Bc(b) => b.epochs,
        imitate::algos::Algo::Adversarial(_) => cfg.iterations(),
    };
    if bc {
        ui.info(format!(
            "training {} on {} for {} epochs -> {}",
            cfg.algo,
            cfg.env,
            iters,
            out.display()
        ));
    } else {
        ui.info(format!(
            "training {} on {} for {} env steps ({} iterations of {}) -> {}",
            cfg.algo,
            cfg.env,
            iters * cfg.ppo.batch_size(),
            iters,
            cfg.ppo.batch_size(),
            out.display()
        ));
    }
    let pb = ui.bar(iters as u64, &cfg.algo);
    let (summary, _) = imitate::algos::train_from(
        cfg,
        make,
        demos,
        clf,
        Some(run),
        &mut |p| {
            let r = p.record;
            pb.set_position(r.iteration as u64 + 1);
            pb.set_message(format!(
                "D acc {:.2}/{:.2}",
                r.disc.acc_policy, r.disc.acc_expert
            ));
            if let Some(e) = &r.eval {
                ui.println(
                    &pb,
                    format!(
                        "[{:>7} steps] NMI {:.3}  ENT {:.3}  task reward {:.2}",
                        r.env_steps, e.nmi, e.ent, e.task_reward
                    ),
                );
            }
            ui.detail(format!(
            "it {} reward {:.3} D acc {:.2}/{:.2} qc_lab {:.2} prior_max {:.2} kl {:.4} lr {:.1e}",
            r.iteration, r.reward_mean, r.disc.acc_policy, r.disc.acc_expert, r.disc.qc_labeled_acc, r.prior_max, r.ppo.approx_kl, r.ppo.policy_lr
        ));
            Ok(())
        },
        resume,
    )?;
    pb.finish_and_clear();
    match &summary.eval {
        Some(e) => ui.info(format!(
            "done in {:.1}s ({:.0} env steps/s): NMI {:.3}  ENT {:.3}  task reward {:.2}  ({})",
            summary.wall_s,
            summary.env_steps_per_s,
            e.nmi,
            e.ent,
            e.task_reward,
            super::per_mode(e)
        )),
        None => ui.info(format!(
            "done in {:.1}s ({:.0} env steps/s)",
            summary.wall_s, summary.env_steps_per_s
        )),
    }
    ui.info(format!("run directory: {}", out.display()));
    Ok(())
}
