//! `imitate report RUN_DIR...`: one markdown table from run summaries.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, Result};
use imitate::algos::TrainSummary;

use crate::ui::Ui;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Run directories (each with summary.json).
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// Write the table here (markdown) instead of stdout.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

fn mean_std(v: &[f64]) -> String {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    if v.len() < 2 {
        return format!("{m:.3}");
    }
    let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    format!("{m:.3} ± {sd:.3}")
}

pub fn run(a: Args, ui: &Ui) -> Result<()> {
    let mut by: BTreeMap<(String, String), Vec<TrainSummary>> = BTreeMap::new();
    for r in &a.runs {
        let p = r.join("summary.json");
        let s: TrainSummary = serde_json::from_str(
            &std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?,
        )
        .with_context(|| format!("parsing {}", p.display()))?;
        by.entry((s.env.clone(), s.algo.clone()))
            .or_default()
            .push(s);
    }
    let mut md = String::from(
        "| env | method | seeds | NMI ↑ | ENT ↓ | task reward ↑ | learned p(c) | env steps | wall s | env steps/s |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for ((env, algo), ss) in &by {
        let ev: Vec<_> = ss.iter().filter_map(|s| s.eval.as_ref()).collect();
        let col = |f: &dyn Fn(&imitate::metrics::EvalResult) -> f64| {
            mean_std(&ev.iter().map(|e| f(e)).collect::<Vec<_>>())
        };
        let prior = ss[0]
            .prior
            .iter()
            .map(|p| format!("{p:.2}"))
            .collect::<Vec<_>>()
            .join(", ");
        md.push_str(&format!(
            "| {env} | {algo} | {} | {} | {} | {} | [{prior}] | {} | {} | {} |\n",
            ss.len(),
            col(&|e| e.nmi),
            col(&|e| e.ent),
            col(&|e| e.task_reward),
            ss[0].env_steps,
            mean_std(&ss.iter().map(|s| s.wall_s).collect::<Vec<_>>()),
            mean_std(&ss.iter().map(|s| s.env_steps_per_s).collect::<Vec<_>>()),
        ));
    }
    if let Some(s) = by.values().next().and_then(|v| v.first()) {
        md.push_str(&format!(
            "\nBehaviour classifier held-out accuracy {:.3}; the classifier on held-out expert data scores NMI {:.3} / ENT {:.3}.\n",
            s.classifier_accuracy, s.expert_nmi, s.expert_ent
        ));
    }
    match &a.out {
        Some(p) => {
            std::fs::write(p, &md).with_context(|| format!("writing {}", p.display()))?;
            ui.info(format!("wrote {}", p.display()));
        }
        None => print!("{md}"),
    }
    Ok(())
}
