//! One module per subcommand.

pub mod demos;
pub mod eval;
pub mod expert;
pub mod figures;
pub mod plot;
pub mod report;
pub mod sweep;
pub mod task_ppo;
pub mod train;

use anyhow::Result;

/// `--cells` of sweep and report: keeps the cells whose id matches one of the
/// glob patterns `only` (every cell when there is none); none left is an
/// error naming `of`, the sweep the cells came from.
pub fn select_cells(
    cells: &mut Vec<imitate::sweep::Cell>,
    only: &[String],
    of: &std::path::Path,
) -> Result<()> {
    if !only.is_empty() {
        cells.retain(|c| only.iter().any(|p| c.matches(p)));
        anyhow::ensure!(
            !cells.is_empty(),
            "no cell of {} matches --cells {}",
            of.display(),
            only.join(" ")
        );
    }
    Ok(())
}

/// `imitate list`.
pub fn list() -> Result<()> {
    let mut s = String::from("environments:\n");
    for n in imitate::env::names() {
        s.push_str(&format!("  {n}\n"));
    }
    s.push_str("methods (--algo):\n");
    for m in imitate::algos::METHODS {
        s.push_str(&format!("  {:<22} {}\n", m.name, m.about));
    }
    Ok(crate::ui::stdout(&s)?)
}

/// Trains the evaluation's behaviour classifier on `demos` and reports its
/// held-out accuracy and the NMI / ENT it gives the held-out expert data.
pub fn train_classifier(
    demos: &imitate::data::DemoSet,
    cfg: &imitate::metrics::ClassifierConfig,
    ui: &crate::ui::Ui,
) -> Result<imitate::metrics::BehaviourClassifier> {
    let t = std::time::Instant::now();
    let c = imitate::metrics::BehaviourClassifier::train(demos, cfg, &mut |_, _| {})?;
    report_classifier(&c, t.elapsed().as_secs_f64(), ui);
    Ok(c)
}

/// How well a behaviour classifier separates the held-out expert data.
pub fn report_classifier(c: &imitate::metrics::BehaviourClassifier, secs: f64, ui: &crate::ui::Ui) {
    ui.info(format!(
        "behaviour classifier: held-out accuracy {:.4}; on held-out expert data NMI {:.3} ENT {:.3} (the metrics' ceiling) ({:.1}s)",
        c.heldout_accuracy,
        imitate::metrics::nmi(&c.heldout_confusion),
        imitate::metrics::ent(&c.heldout_confusion),
        secs
    ));
}

/// "1 cell", "3 cells": `n` and `noun`, plural by an `s`.
pub fn count(n: usize, noun: &str) -> String {
    match n {
        1 => format!("1 {noun}"),
        n => format!("{n} {noun}s"),
    }
}

/// Per-mode task reward, episode length and share of full-length episodes of
/// an evaluation, rounded, for messages.
pub fn per_mode(e: &imitate::metrics::EvalResult) -> String {
    let r = |v: &[f64], d: f64| v.iter().map(|x| (x * d).round() / d).collect::<Vec<_>>();
    let goal = match e.goal_distance_per_mode.is_empty() {
        true => String::new(),
        false => format!(
            ", final goal distance {:?}",
            r(&e.goal_distance_per_mode, 1000.0)
        ),
    };
    format!(
        "per mode: task reward {:?}, episode length {:?}, full-length episodes {:?}{goal}",
        r(&e.task_reward_per_mode, 100.0),
        r(&e.episode_len_per_mode, 10.0),
        r(&e.survival_per_mode, 100.0)
    )
}

/// Parses `key=value` env parameters into a JSON table (values as JSON, else strings).
pub fn env_params(kv: &[String]) -> Result<serde_json::Map<String, serde_json::Value>> {
    let mut m = serde_json::Map::new();
    for s in kv {
        let (k, v) = s
            .split_once('=')
            .ok_or_else(|| anyhow::anyhow!("--env-param `{s}`: expected KEY=VALUE"))?;
        let val =
            serde_json::from_str(v).unwrap_or_else(|_| serde_json::Value::String(v.to_string()));
        m.insert(k.to_string(), val);
    }
    Ok(m)
}

/// A saved run, loaded back: its config, env factory, networks and classifier.
pub struct LoadedRun {
    pub dir: imitate::experiment::RunDir,
    pub cfg: imitate::algos::TrainConfig,
    pub make: imitate::env::EnvFactory,
    pub spec: imitate::env::EnvSpec,
    pub learner: imitate::algos::Learner,
    pub classifier: imitate::metrics::BehaviourClassifier,
}

/// Opens `run_dir` and restores checkpoint `checkpoint` and the run's classifier.
pub fn load_run(run_dir: &std::path::Path, checkpoint: &str) -> Result<LoadedRun> {
    use anyhow::Context;
    let dir = imitate::experiment::RunDir::open(run_dir)?;
    let (cfg, spec, learner) = imitate::algos::learner::load_run(&dir, checkpoint)
        .with_context(|| format!("loading checkpoint {checkpoint} of {}", run_dir.display()))?;
    let make = imitate::env::factory(&cfg.env, &cfg.env_params)?;
    let classifier = imitate::metrics::BehaviourClassifier::load(&dir.checkpoint("classifier"))
        .context("loading the run's behaviour classifier")?;
    Ok(LoadedRun {
        dir,
        cfg,
        make,
        spec,
        learner,
        classifier,
    })
}

/// The environment flags shared by several commands.
#[derive(clap::Args, Debug)]
pub struct EnvArgs {
    /// Environment (see `imitate list`).
    #[arg(long, default_value = "trajectory2d")]
    pub env: String,
    /// Environment parameter KEY=VALUE (repeatable), e.g. `num_modes=6`.
    #[arg(long = "env-param", value_name = "KEY=VALUE")]
    pub env_param: Vec<String>,
}
