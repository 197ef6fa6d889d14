//! `imitate task-ppo`: PPO on a mode's own evaluation reward.

use anyhow::Result;
use imitate::rl::ppo::PpoConfig;

use crate::ui::Ui;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub env: super::EnvArgs,
    /// Mode whose reward is optimised.
    #[arg(long, default_value_t = 0)]
    pub mode: usize,
    /// PPO iterations.
    #[arg(long, default_value_t = 50)]
    pub iterations: usize,
    /// PPO setting override KEY=VALUE (repeatable), e.g. `n_envs=16`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

pub fn run(a: Args, ui: &Ui) -> Result<()> {
    let cfg: PpoConfig = imitate::experiment::overrides::apply(&PpoConfig::default(), &a.set)?;
    cfg.validate()?;
    let make = imitate::env::factory(&a.env.env, &super::env_params(&a.env.env_param)?)?;
    let pb = ui.bar(a.iterations as u64, "ppo");
    let t = std::time::Instant::now();
    let mut last = 0.0;
    imitate::rl::sanity::train_on_task_reward(
        &*make,
        a.mode,
        cfg,
        a.iterations,
        a.seed,
        1.0,
        &mut |p| {
            pb.set_position(p.iteration as u64 + 1);
            pb.set_message(format!("eval reward/step {:.4}", p.mean_eval_reward));
            ui.detail(format!(
                "iter {} steps {} eval_reward/step {:.4} kl {:.4}",
                p.iteration, p.env_steps, p.mean_eval_reward, p.ppo.approx_kl
            ));
            last = p.mean_eval_reward;
        },
    )?;
    pb.finish_and_clear();
    ui.info(format!(
        "mode {}: mean eval reward per step {:.4} after {} iterations ({:.1}s)",
        a.mode,
        last,
        a.iterations,
        t.elapsed().as_secs_f64()
    ));
    Ok(())
}
