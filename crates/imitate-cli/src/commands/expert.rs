//! `imitate expert`: trains the demonstrator of one mode with PPO on the
//! mode's own reward and stores it where `imitate demos` looks for it.

use std::path::PathBuf;

use anyhow::Result;
use imitate::rl::expert::{train_expert, ExpertConfig};

use crate::ui::Ui;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub env: super::EnvArgs,
    /// Mode to demonstrate.
    #[arg(long)]
    pub mode: usize,
    /// Env steps of training (default: 500,000).
    #[arg(long)]
    pub env_steps: Option<usize>,
    /// The RL algorithm: `ppo` (16 envs, resumable) or `sac` (one env, the
    /// authors' choice; its settings are `--set sac.KEY=VALUE`).
    #[arg(long, value_parser = ["ppo", "sac"])]
    pub algo: Option<String>,
    /// Setting override KEY=VALUE (repeatable), e.g. `ppo.n_envs=32`, `reward_scale=0.1`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Output folder (default: experts/ENV); writes mode-K.safetensors and mode-K.json.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Overwrite this mode's existing expert.
    #[arg(long)]
    pub force: bool,
    /// Do not train: evaluate the stored expert of --mode, or the resume point of
    /// its training while one exists (20 episodes, deterministic and with the
    /// demonstration noise).
    #[arg(long)]
    pub eval_only: bool,
    /// Continue the interrupted training of --mode from its resume point
    /// (OUT/mode-K.resume.safetensors, written every `resume_every`
    /// iterations), with the settings and seed it started with.
    /// Only the settings that shape how it restarts may change then
    /// (`--set sac.refill_steps=N`, `--set sac.keep_replay=true`, `--threads`,
    /// `--set sac.matmul="f32"` to continue a bf16 training where the CPU lacks bf16),
    /// and the budget: `--env-steps N` continues the same training to N
    /// (N = the point's own steps ends it there, with the point's policy).
    #[arg(long, conflicts_with_all = ["seed", "force", "eval_only", "algo"])]
    pub resume: bool,
    /// Threads of a SAC gradient step (`sac.threads`). Results do not depend
    /// on it, so unlike the other settings it may change on --resume (e.g.
    /// 1 beside a sweep, 2 once the machine is free).
    #[arg(long)]
    pub threads: Option<usize>,
}

fn describe(goal: Option<f64>, pos: Option<[f64; 2]>) -> String {
    let dist = goal
        .map(|d| format!(", final goal distance {d:.4}"))
        .unwrap_or_default();
    let pos = pos
        .map(|p| format!(", final position ({:.2}, {:.2})", p[0], p[1]))
        .unwrap_or_default();
    dist + &pos
}

pub fn run(a: Args, ui: &Ui) -> Result<()> {
    let mut sets = a.set.clone();
    if let Some(algo) = &a.algo {
        sets.insert(0, format!("algo=\"{algo}\""));
    }
    let mut cfg: ExpertConfig =
        imitate::experiment::overrides::apply(&ExpertConfig::default(), &sets)?;
    if let Some(n) = a.env_steps {
        cfg.total_env_steps = n;
    }
    if let Some(t) = a.threads {
        cfg.sac.threads = t;
    }
    cfg.validate()?;
    let make = imitate::env::factory(&a.env.env, &super::env_params(&a.env.env_param)?)?;
    let dir = a
        .out
        .clone()
        .unwrap_or_else(|| imitate::rl::expert::default_expert_dir(&a.env.env));
    if a.eval_only {
        // Deterministic, and as the demonstrations act (with their noise).
        let what = ["deterministic", "with the demonstration noise"];
        let mut env = make()?;
        let (evals, which) = imitate::rl::expert::evaluate_latest(
            &dir,
            env.as_mut(),
            a.mode,
            20,
            a.seed,
            &[0.0, imitate::rl::expert::EXPERT_NOISE],
        )?;
        let which = match which {
            imitate::rl::expert::Evaluated::Finished => String::new(),
            imitate::rl::expert::Evaluated::ResumePoint { env_steps } => {
                format!(", resume point at {env_steps} env steps")
            }
        };
        for (what, ev) in what.iter().zip(evals) {
            ui.info(format!(
                "{} mode {} ({}{which}), {what}, 20 episodes: return {:.2} over {:.0} steps, {:.0}% reach the time limit{}{}",
                a.env.env,
                a.mode,
                dir.display(),
                ev.ret,
                ev.len,
                100.0 * ev.survival,
                ev.mean_vx
                    .zip(ev.x_drift)
                    .map(|(v, d)| format!(", mean v_x {v:.2} m/s, |x drift| {d:.2} m"))
                    .unwrap_or_default(),
                describe(ev.goal_distance, ev.position)
            ));
        }
        return Ok(());
    }
    let per_report = match cfg.algo {
        imitate::rl::expert::ExpertAlgo::Ppo => cfg.ppo.batch_size(),
        imitate::rl::expert::ExpertAlgo::Sac => 1000,
    };
    let iters = cfg.total_env_steps.div_ceil(per_report).max(1);
    let pb = ui.bar(iters as u64, "expert");
    let mut on_iter = |p: &imitate::rl::sanity::TaskRewardProgress| {
        pb.set_position(p.iteration as u64 + 1);
        pb.set_message(format!("reward/step {:.3}", p.mean_eval_reward));
        let diagnostics = match &p.sac {
            Some(s) => format!(
                "critic_loss {:.4} actor_loss {:.3} alpha {:.5} entropy {:.3}",
                s.critic_loss, s.actor_loss, s.alpha, s.entropy
            ),
            None => format!("kl {:.4}", p.ppo.approx_kl),
        };
        ui.detail(format!(
            "iter {} steps {} eval_reward/step {:.4} {diagnostics}",
            p.iteration, p.env_steps, p.mean_eval_reward
        ));
    };
    let rec = if a.resume {
        let mut changes = a.set.clone();
        changes.extend(a.threads.map(|t| format!("sac.threads={t}")));
        changes.extend(a.env_steps.map(|n| format!("total_env_steps={n}")));
        imitate::rl::expert::resume_expert(&*make, a.mode, &dir, &changes, &mut on_iter)?
    } else {
        train_expert(&*make, a.mode, &cfg, a.seed, &dir, a.force, &mut on_iter)?
    };
    let cfg = rec.config.clone();
    pb.finish_and_clear();
    ui.info(format!(
        "{} mode {}: return {:.2} over {:.0} steps{} (deterministic, {} episodes); trained {} steps in {:.1}s -> {}",
        a.env.env,
        a.mode,
        rec.eval_return,
        rec.eval_length,
        describe(rec.eval_final_goal_distance, rec.eval_final_position),
        cfg.eval_episodes,
        cfg.total_env_steps,
        rec.train_seconds,
        dir.display()
    ));
    Ok(())
}
