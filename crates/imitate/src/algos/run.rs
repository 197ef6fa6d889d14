//! The run wrapper every trainer shares: it steps a [`Trainer`] and stacks
//! around it what a run needs — evaluation on its schedule, `metrics.csv`,
//! checkpoints, the summary and progress reports — so the adversarial loop
//! and behaviour cloning write the same files.

use std::time::Instant;

use super::adversarial::AdversarialTrainer;
use super::bc::BcTrainer;
use super::learner::Learner;
use super::record::{IterRecord, PhaseTimes, TrainSummary};
use super::{Algo, TrainConfig};
use crate::data::DemoSet;
use crate::env::Env;
use crate::error::Result;
use crate::experiment::RunDir;
use crate::metrics::{evaluate, BehaviourClassifier};
use crate::nn::TensorStore;
use crate::rng::child_seed;

/// A training procedure, one iteration at a time.
pub trait Trainer {
    /// Iterations of the run.
    fn iterations(&self) -> usize;
    /// Env steps per iteration (0: no env interaction).
    fn steps_per_iteration(&self) -> usize;
    /// One iteration: its record (without evaluation or wall time) and the
    /// time of its phases.
    fn iterate(&mut self, it: usize) -> Result<(IterRecord, PhaseTimes)>;
    /// The networks.
    fn learner(&mut self) -> &mut Learner;
    /// The networks, at the end.
    fn into_learner(self: Box<Self>) -> Learner;
    /// Adds what the next iteration depends on beyond the weights:
    /// optimiser moments, random states, env and rollout states.
    fn save_state(&self, store: &mut TensorStore) -> Result<()>;
    /// Restores what [`Trainer::save_state`] wrote.
    fn load_state(&mut self, store: &TensorStore) -> Result<()>;
}

/// What [`train`] reports after each iteration.
pub struct Progress<'a> {
    /// The iteration's record.
    pub record: &'a IterRecord,
    /// Total iterations of the run.
    pub iterations: usize,
}

/// Whether an evaluation is due after `env_steps` (the last iteration always).
fn eval_due(last: bool, every: usize, env_steps: usize, per_iteration: usize) -> bool {
    last || (every > 0 && env_steps / every > env_steps.saturating_sub(per_iteration) / every)
}

/// Errors unless `demos` were made for the env of `spec`, naming their file.
fn check_env(demos: &DemoSet, spec: &crate::env::EnvSpec) -> Result<()> {
    let path = demos.source.as_deref();
    demos.check_env(
        path.unwrap_or(std::path::Path::new("<demonstrations>")),
        spec,
    )
}

/// Checks, without training, that `demos` can serve `cfg` on the env of
/// `spec`: made for that env, with the rows and labels the method needs. Run
/// it before writing anything.
pub fn check_data(cfg: &TrainConfig, demos: &DemoSet, spec: &crate::env::EnvSpec) -> Result<()> {
    check_env(demos, spec)?;
    match super::build(cfg)? {
        Algo::Adversarial(m) => {
            super::expert_data::ExpertData::new(demos, &m.parts(), &cfg.algo, spec.num_modes)?;
        }
        Algo::Bc(bc) => {
            BcTrainer::rows(&bc, &cfg.algo, demos, spec.num_modes)?;
        }
    }
    Ok(())
}

/// Trains `cfg.algo` on `demos`. With a `classifier`, evaluates at the
/// configured interval and at the end; with a `run` directory, logs metrics
/// and writes checkpoints and the summary there. `progress` sees every
/// iteration's record after it is logged; an error from it stops the run
/// there (an interrupt from Python), which `--resume` can continue.
pub fn train(
    cfg: &TrainConfig,
    make_env: &dyn Fn() -> Result<Box<dyn Env>>,
    demos: &DemoSet,
    classifier: Option<&mut BehaviourClassifier>,
    run: Option<&mut RunDir>,
    progress: &mut dyn FnMut(&Progress) -> Result<()>,
) -> Result<(TrainSummary, Learner)> {
    train_from(cfg, make_env, demos, classifier, run, progress, None)
}

/// [`train`], continuing from a resume checkpoint (`checkpoints/resume` of
/// an interrupted run: weights, optimiser moments, random, env and rollout
/// states, counters). The continued run ends bit for bit as an uninterrupted
/// one would have; `metrics.csv` is cut back to the checkpoint's iterations.
pub fn train_from(
    cfg: &TrainConfig,
    make_env: &dyn Fn() -> Result<Box<dyn Env>>,
    demos: &DemoSet,
    mut classifier: Option<&mut BehaviourClassifier>,
    mut run: Option<&mut RunDir>,
    progress: &mut dyn FnMut(&Progress) -> Result<()>,
    resume: Option<&TensorStore>,
) -> Result<(TrainSummary, Learner)> {
    let start = Instant::now();
    cfg.validate()?;
    // This thread's products (and its parallel sections') for the run.
    let _precision = crate::nn::linalg::scoped_precision(cfg.matmul)?;
    let spec = make_env()?.spec().clone();
    // The trainers check the rows and labels they take, with the errors of
    // `check_data`; building the expert rows twice would only cost time.
    check_env(demos, &spec)?;
    let mut trainer: Box<dyn Trainer> = match super::build(cfg)? {
        Algo::Adversarial(_) => Box::new(AdversarialTrainer::new(cfg, make_env, demos, &spec)?),
        Algo::Bc(bc) => Box::new(BcTrainer::new(cfg, bc, demos, &spec)?),
    };
    let iterations = trainer.iterations();
    let per_it = trainer.steps_per_iteration();
    let (first, mut summary, wall0) = match resume {
        None => (
            0,
            TrainSummary::start(&cfg.algo, &spec.id, classifier.as_deref()),
            0.0,
        ),
        Some(st) => {
            let algo: String = st.get_json("resume.algo")?;
            if algo != cfg.algo {
                return Err(crate::Error::config(
                    "resume",
                    format!(
                        "the checkpoint is of `{algo}`, the run's config says `{}`",
                        cfg.algo
                    ),
                ));
            }
            trainer.learner().load(st)?;
            trainer.load_state(st)?;
            let done: usize = st.get_json("resume.iterations")?;
            if done >= iterations {
                return Err(crate::Error::config(
                    "resume",
                    "the checkpoint is past the run's last iteration",
                ));
            }
            if let Some(rd) = run.as_deref_mut() {
                rd.resume_metrics(done)?;
            }
            let summary: TrainSummary = st.get_json("resume.summary")?;
            let wall0 = summary.wall_s;
            (done, summary, wall0)
        }
    };
    for it in first..iterations {
        let (mut rec, times) = trainer.iterate(it)?;
        summary.rollout_s += times.rollout_s;
        summary.disc_s += times.disc_s;
        summary.ppo_s += times.ppo_s;
        let last = it + 1 == iterations;
        if let (Some(clf), true) = (
            classifier.as_deref_mut(),
            eval_due(last, cfg.eval.every_env_steps, rec.env_steps, per_it),
        ) {
            let te = Instant::now();
            let l = trainer.learner();
            let ecfg = if last {
                cfg.eval.last()
            } else {
                cfg.eval.clone()
            };
            rec.eval = Some(evaluate(
                make_env,
                &mut l.ppo.policy,
                &l.latent,
                clf,
                &ecfg,
                child_seed(cfg.seed, 2),
                None,
            )?);
            summary.eval_s += te.elapsed().as_secs_f64();
        }
        rec.wall_s = wall0 + start.elapsed().as_secs_f64();
        if rec.eval.is_some() {
            summary.eval = rec.eval.clone();
        }
        summary.env_steps = rec.env_steps;
        summary.iterations = it + 1;
        if let Some(rd) = run.as_deref_mut() {
            rd.log(&rec.row())?;
            if cfg.checkpoint_every > 0 && (it + 1) % cfg.checkpoint_every == 0 {
                trainer
                    .learner()
                    .to_store(cfg)?
                    .save(&rd.checkpoint(&format!("iter{:05}", it + 1)))?;
            }
            if cfg.resume_every > 0 && (it + 1) % cfg.resume_every == 0 && !last {
                let mut st = trainer.learner().to_store(cfg)?;
                trainer.save_state(&mut st)?;
                st.put_json("resume.algo", serde_json::json!(cfg.algo));
                st.put_json("resume.iterations", serde_json::json!(it + 1));
                summary.wall_s = rec.wall_s;
                st.put_json(
                    "resume.summary",
                    serde_json::to_value(&summary)
                        .map_err(|e| crate::Error::config("resume", e.to_string()))?,
                );
                st.save(&rd.checkpoint("resume"))?;
            }
        }
        progress(&Progress {
            record: &rec,
            iterations,
        })?;
    }
    summary.wall_s = wall0 + start.elapsed().as_secs_f64();
    summary.env_steps_per_s = summary.env_steps as f64 / summary.wall_s;
    let learner = trainer.into_learner();
    summary.prior = learner.latent.probs();
    if let Some((acc, per_mode)) = qc_expert_accuracy(&learner, demos) {
        summary.qc_expert_accuracy = Some(acc);
        summary.qc_accuracy_per_mode = Some(per_mode);
    }
    if let Some(rd) = run {
        learner.to_store(cfg)?.save(&rd.checkpoint("final"))?;
        rd.write_summary(&summary)?;
        // The run is complete: a stale resume point would only mislead.
        let r = rd.checkpoint("resume");
        if r.exists() {
            std::fs::remove_file(&r).map_err(|e| crate::Error::io(&r, e))?;
        }
    }
    Ok((summary, learner))
}

/// See [`TrainSummary::qc_expert_accuracy`]: `(balanced accuracy, accuracy
/// per mode)`.
pub fn qc_expert_accuracy(learner: &Learner, demos: &DemoSet) -> Option<(f64, Vec<Option<f64>>)> {
    use crate::data::Split;
    let disc = learner.disc.as_ref()?;
    let d = &demos.data;
    if disc.qc.is_none() || disc.body.input_dim() != d.obs_dim + d.act_dim {
        return None;
    }
    let rows: Vec<usize> = (0..d.len())
        .filter(|&i| d.split[i] != Split::Labeled as u8 && d.mode[i] >= 0)
        .filter(|&i| (d.mode[i] as usize) < demos.num_modes)
        .collect();
    if rows.is_empty() {
        return None;
    }
    let sel = d.select(&rows);
    // [n, obs + act]
    let x = super::expert_data::pairs(&sel.obs, &sel.actions, d.obs_dim, d.act_dim, None);
    let w = d.obs_dim + d.act_dim;
    let mut pass = super::discriminator::DiscPass::default();
    // Per mode: (hits, rows).
    let mut tally = vec![(0usize, 0usize); demos.num_modes];
    for (chunk, modes) in x.chunks(4096 * w).zip(sel.mode.chunks(4096)) {
        disc.forward(chunk, modes.len(), &mut pass);
        let k = pass.qc().len() / modes.len();
        for (logits, &m) in pass.qc().chunks_exact(k).zip(modes) {
            let t = &mut tally[m as usize];
            t.0 += (crate::metrics::classifier::argmax(logits) as i64 == m) as usize;
            t.1 += 1;
        }
    }
    let per_mode: Vec<Option<f64>> = tally
        .iter()
        .map(|&(h, n)| (n > 0).then(|| h as f64 / n as f64))
        .collect();
    let present: Vec<f64> = per_mode.iter().flatten().copied().collect();
    let balanced = present.iter().sum::<f64>() / present.len() as f64;
    Some((balanced, per_mode))
}

/// A new run's inputs; [`start_run`] checks them all before it writes anything.
pub struct NewRun<'a> {
    /// The full configuration (written to `config.toml`).
    pub cfg: &'a TrainConfig,
    /// The env the run trains on.
    pub spec: &'a crate::env::EnvSpec,
    /// The demonstrations.
    pub demos: &'a DemoSet,
    /// Copy the demonstrations into the run as `demos.npz` (they were built
    /// or handed over in memory, so no file outside the run holds them).
    pub keep_demos: bool,
    /// Train the behaviour classifier the evaluation needs.
    pub evaluate: bool,
    /// The run directory.
    pub out: &'a std::path::Path,
    /// Replace the files an earlier run wrote there.
    pub force: bool,
}

/// Everything a run starts from: its directory (with `config.toml`,
/// `env_spec.json`, the demonstrations if kept, the classifier) and the
/// classifier itself. The CLI and the Python module both start runs here, so
/// the same inputs give the same run.
pub fn start_run(n: &NewRun) -> Result<(RunDir, Option<BehaviourClassifier>)> {
    n.cfg.validate()?;
    crate::experiment::ensure_free_dir(n.out, n.force)?;
    check_data(n.cfg, n.demos, n.spec)?;
    let clf = match n.evaluate {
        true => Some(BehaviourClassifier::train(
            n.demos,
            &n.cfg.classifier,
            &mut |_, _| {},
        )?),
        false => None,
    };
    let run = RunDir::create(n.out, n.force)?;
    run.write_config(n.cfg)?;
    run.write_spec(n.spec)?;
    if n.keep_demos {
        n.demos.save(&n.out.join("demos.npz"), true)?;
    }
    if let Some(c) = &clf {
        c.save(&run.checkpoint("classifier"))?;
    }
    Ok((run, clf))
}

/// Opens the interrupted run in `dir` for continuing: its directory and
/// config, refusing a finished run and one without a resume point.
pub fn open_resume(dir: &std::path::Path) -> Result<(RunDir, TrainConfig)> {
    let run = RunDir::open(dir)?;
    let cfg = TrainConfig::from_run(&run)?;
    let stop = |msg: String| Err(crate::Error::config("resume", msg));
    if dir.join("summary.json").exists() {
        return stop(format!(
            "{} is a finished run (it has summary.json): nothing to resume",
            dir.display()
        ));
    }
    let point = run.checkpoint("resume");
    if !point.exists() {
        return stop(format!(
            "{} has no resume point ({}): the run was stopped before its first one (resume_every = {}); \
             start it again with `imitate train --force`",
            dir.display(),
            point.display(),
            cfg.resume_every
        ));
    }
    Ok((run, cfg))
}

/// What a run opened by [`open_resume`] continues from: its demonstrations
/// (checked against `spec`), its classifier, and its resume point.
pub fn resume_inputs(
    run: &RunDir,
    cfg: &TrainConfig,
    spec: &crate::env::EnvSpec,
) -> Result<(DemoSet, Option<BehaviourClassifier>, TensorStore)> {
    let demo_path = cfg
        .demos
        .clone()
        .unwrap_or_else(|| run.path().join("demos.npz"));
    let demos = DemoSet::load_for(&demo_path, spec)?;
    let clf_path = run.checkpoint("classifier");
    let clf = match clf_path.exists() {
        true => Some(BehaviourClassifier::load(&clf_path)?),
        false => None,
    };
    let point = TensorStore::load(&run.checkpoint("resume"))?;
    Ok((demos, clf, point))
}
