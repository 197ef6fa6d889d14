//! `imitate`: multi-modal adversarial imitation learning from the command line.

mod commands;
mod ui;

use clap::{Parser, Subcommand};

/// Multi-modal adversarial imitation learning (GAIL, InfoGAIL, Ess-InfoGAIL, ...).
///
/// Typical use: `imitate demos --env trajectory2d`, then
/// `imitate train --env trajectory2d --algo ess-infogail --demos demos/trajectory2d.npz`,
/// then `imitate eval RUN_DIR` and `imitate plot RUN_DIR`. `imitate train` with no
/// arguments does all of it on the built-in 2D task.
#[derive(Parser, Debug)]
#[command(name = "imitate", version, propagate_version = true)]
pub struct Cli {
    /// Print less (errors only).
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    pub quiet: bool,
    /// Print more (per-iteration metrics).
    #[arg(short, long, global = true)]
    pub verbose: bool,
    /// Never draw progress bars (they are also hidden when stderr is not a terminal).
    #[arg(long, global = true)]
    pub no_progress: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Collect expert demonstrations and build the imbalanced unlabeled + small labeled set (.npz).
    Demos(commands::demos::Args),
    /// Train a method on demonstrations; writes a run directory.
    Train(commands::train::Args),
    /// Recompute the metrics of a saved run and export its evaluation rollouts (.npz).
    Eval(commands::eval::Args),
    /// Draw a run's trajectories per latent code (beside the experts') and its training curves (PNG).
    Plot(commands::plot::Args),
    /// Train PPO on one mode's true task reward (a check of the RL side alone).
    TaskPpo(commands::task_ppo::Args),
    /// Train the expert of one mode of an env (PPO or SAC on the mode's reward).
    Expert(commands::expert::Args),
    /// Summarise run directories into one markdown table (mean ± std over seeds).
    Report(commands::report::Args),
    /// Train every cell of a grid (envs × methods × variants × seeds) as a run directory; resumable.
    Sweep(commands::sweep::Args),
    /// List environments and methods.
    List,
}

/// Set by `imitate sweep` for its cells: exit when the sweep's end of the
/// stdin pipe closes, i.e. when the sweep process dies (even by SIGKILL), so
/// no orphaned cell keeps training beside a restarted sweep. What the cell
/// wrote stays consistent: every file is written atomically.
pub const EXIT_WITH_PARENT: &str = "IMITATE_EXIT_WITH_PARENT";

fn main() {
    if std::env::var_os(EXIT_WITH_PARENT).is_some() {
        std::thread::spawn(|| {
            use std::io::Read;
            let mut buf = [0u8; 64];
            loop {
                match std::io::stdin().read(&mut buf) {
                    Ok(0) | Err(_) => std::process::exit(143),
                    Ok(_) => {}
                }
            }
        });
    }
    let cli = Cli::parse();
    let ui = ui::Ui::new(cli.quiet, cli.verbose, cli.no_progress);
    let result = match cli.command {
        Command::Demos(a) => commands::demos::run(a, &ui),
        Command::Train(a) => commands::train::run(a, &ui),
        Command::Eval(a) => commands::eval::run(a, &ui),
        Command::TaskPpo(a) => commands::task_ppo::run(a, &ui),
        Command::Expert(a) => commands::expert::run(a, &ui),
        Command::Plot(a) => commands::plot::run(a, &ui),
        Command::Report(a) => commands::report::run(a, &ui),
        Command::Sweep(a) => commands::sweep::run(a, &ui),
        Command::List => commands::list(),
    };
    if let Err(e) = result {
        eprintln!("error: {e}");
        for cause in e.chain().skip(1) {
            eprintln!("  caused by: {cause}");
        }
        std::process::exit(1);
    }
}
