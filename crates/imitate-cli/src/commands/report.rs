//! `imitate report RUN_DIR...`: one markdown table from run summaries.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, Result};
use imitate::algos::TrainSummary;
use imitate::metrics::EvalResult;
use imitate::sweep::Cell;

use crate::ui::Ui;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Run directories (each with summary.json).
    #[arg(required_unless_present_any = ["table1", "table2", "table3", "fig5", "fig6", "variants"])]
    pub runs: Vec<PathBuf>,
    /// Write the paper's Table 1 from a sweep directory (`imitate sweep
    /// experiments/table1.toml`): per env, every method's NMI and ENT beside
    /// the paper's, with the difference.
    #[arg(long, value_name = "SWEEP_DIR", conflicts_with = "runs")]
    pub table1: Option<PathBuf>,
    /// Write the paper's Table 2 (imbalance variants) from a sweep directory.
    #[arg(long, value_name = "SWEEP_DIR", conflicts_with_all = ["runs", "table1"])]
    pub table2: Option<PathBuf>,
    /// Write the paper's Table 3 (number-of-modes variants) from a sweep directory.
    #[arg(long, value_name = "SWEEP_DIR", conflicts_with_all = ["runs", "table1", "table2"])]
    pub table3: Option<PathBuf>,
    /// Draw the paper's Fig. 5 (normalised task reward during training, per
    /// method, on `--env`) from a sweep directory into `--out` (PNG).
    #[arg(long, value_name = "SWEEP_DIR", conflicts_with_all = ["runs", "table1"], requires = "out")]
    pub fig5: Option<PathBuf>,
    /// Draw the paper's Fig. 6 (Q^c accuracy against labeled fraction) from a
    /// sweep directory into `--out` (PNG); prints its table.
    #[arg(long, value_name = "SWEEP_DIR", conflicts_with_all = ["runs", "table1", "fig5"], requires = "out")]
    pub fig6: Option<PathBuf>,
    /// Every variant of a sweep beside the others, per env (no paper column),
    /// e.g. experiments/paper-vs-code.toml.
    #[arg(long, value_name = "SWEEP_DIR", conflicts_with_all = ["runs", "table1", "table2", "table3"])]
    pub variants: Option<PathBuf>,
    /// With `--variants`: only the cells whose id (`ENV/VARIANT/METHOD/sSEED`)
    /// matches one of these glob patterns (repeatable), as `imitate sweep
    /// --cells`; e.g. the variants of a sweep that a results page is about.
    #[arg(long = "cells", value_name = "GLOB", requires = "variants")]
    pub only: Vec<String>,
    /// The env of `--fig5` (default: the sweep's first).
    #[arg(long)]
    pub env: Option<String>,
    /// Write the table here (markdown) instead of stdout.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Overwrite an existing --out file.
    #[arg(long)]
    pub force: bool,
}

/// Mean and sample standard deviation (0 for a single value) over seeds.
pub(crate) fn moments(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let sd = if v.len() > 1 {
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    (m, sd)
}

fn mean_std(v: &[f64]) -> String {
    if v.is_empty() {
        return "–".into();
    }
    let (m, sd) = moments(v);
    if v.len() < 2 {
        return format!("{m:.3}");
    }
    format!("{m:.3} ± {sd:.3}")
}

/// Writes `md` to `--out` or stdout.
fn emit(a: &Args, md: &str, ui: &Ui) -> Result<()> {
    match &a.out {
        Some(p) => {
            imitate::files::write_atomic(p, md.as_bytes())?;
            ui.info(format!("wrote {}", p.display()));
        }
        None => crate::ui::stdout(md)?,
    }
    Ok(())
}

/// `ours ± sd | paper | Δ` cells of one metric; `ours ± sd` alone where
/// there is no paper column (`paper: None`).
fn beside(ours: &[f64], paper: Option<Option<f64>>) -> String {
    let (m, _) = moments(ours);
    let Some(paper) = paper else {
        return match ours.is_empty() {
            true => "–".into(),
            false => mean_std(ours),
        };
    };
    match (ours.is_empty(), paper) {
        (true, Some(p)) => format!("– | {p:.3} | –"),
        (true, None) => "– | – | –".into(),
        (false, Some(p)) => format!("{} | {p:.3} | {:+.3}", mean_std(ours), m - p),
        (false, None) => format!("{} | – | –", mean_std(ours)),
    }
}

/// The columns [`paper_row`] writes after NMI and ENT.
const ROW_TAIL: &str = "task reward | normalised | normalised per mode | episode length per mode | full-length episodes per mode";

/// `[m_0, m_1, …]`: per mode `j`, the mean of `rows[·][j]` over the rows
/// (seeds) that have it (an older summary may lack a per-mode field); `–`
/// without any.
fn mode_means(rows: &[Vec<f64>], digits: usize) -> String {
    let k = rows.iter().map(Vec::len).max().unwrap_or(0);
    if k == 0 {
        return "–".to_string();
    }
    let v: Vec<String> = (0..k)
        .map(|j| {
            let xs: Vec<f64> = rows.iter().filter_map(|r| r.get(j).copied()).collect();
            format!("{:.digits$}", moments(&xs).0)
        })
        .collect();
    format!("[{}]", v.join(", "))
}

/// The column [`paper_row`] adds after [`ROW_TAIL`] on envs with a goal.
const GOAL_TAIL: &str = "final goal distance per mode";

/// A markdown table's header: `lead` columns, then [`ROW_TAIL`] (and
/// [`GOAL_TAIL`] where `goal`), and the delimiter row with as many cells
/// (markdown needs them equal).
fn table_head(lead: &str, goal: bool) -> String {
    let tail = match goal {
        true => format!("{ROW_TAIL} | {GOAL_TAIL}"),
        false => ROW_TAIL.to_string(),
    };
    with_delimiter(&format!("| {lead} | {tail} |"))
}

/// A markdown header row `head` and the delimiter row with as many cells
/// (markdown needs them equal).
fn with_delimiter(head: &str) -> String {
    let n = head.matches('|').count() - 1;
    format!("{head}\n{}|\n", "|---".repeat(n))
}

/// The final evaluations of the finished ones of `cells`.
fn final_evals<'a>(cells: impl IntoIterator<Item = &'a Cell>) -> Result<Vec<EvalResult>> {
    let mut evs = Vec::new();
    for c in cells.into_iter().filter(|c| c.is_done()) {
        let p = c.dir.join("summary.json");
        let t = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        let s: TrainSummary =
            serde_json::from_str(&t).with_context(|| format!("parsing {}", p.display()))?;
        evs.extend(s.eval);
    }
    Ok(evs)
}

/// Whether any finished one of `cells` measured a final goal distance
/// (Reacher, Pusher): its table then gets the [`GOAL_TAIL`] column.
fn has_goal<'a>(cells: impl IntoIterator<Item = &'a Cell>) -> Result<bool> {
    Ok(final_evals(cells)?
        .iter()
        .any(|e| !e.goal_distance_per_mode.is_empty()))
}

/// A row's [`GOAL_TAIL`] cell (` [seed means per mode] |`); empty where the
/// table has no such column.
fn goal_cell<'a>(evs: impl IntoIterator<Item = &'a EvalResult>, goal: bool) -> String {
    if !goal {
        return String::new();
    }
    let d: Vec<Vec<f64>> = (evs.into_iter())
        .map(|e| e.goal_distance_per_mode.clone())
        .collect();
    format!(" {} |", mode_means(&d, 3))
}

/// One row of a paper table: `| label | seeds | NMI… | ENT… |` and the
/// [`ROW_TAIL`] columns (and [`GOAL_TAIL`] where `goal`) over the finished
/// ones of `cells`, beside the paper's `(NMI, ENT)` where it has them
/// (`None`: no paper columns). Per-mode columns are seed means: a mode whose
/// policy falls, or a Pusher code that leaves the object where it was, shows
/// in them.
fn paper_row(
    label: &str,
    cells: &[&Cell],
    paper: Option<(Option<f64>, Option<f64>)>,
    refs: Option<&imitate::metrics::References>,
    goal: bool,
) -> Result<String> {
    let evs = final_evals(cells.iter().copied())?;
    let col = |f: &dyn Fn(&EvalResult) -> f64| evs.iter().map(f).collect::<Vec<_>>();
    let per_mode = |f: &dyn Fn(&EvalResult) -> Vec<f64>, digits: usize| {
        mode_means(&evs.iter().map(f).collect::<Vec<_>>(), digits)
    };
    let lens = per_mode(&|e| e.episode_len_per_mode.clone(), 0);
    let full = per_mode(&|e| e.survival_per_mode.clone(), 2);
    let reward = match evs.is_empty() {
        true => "–".into(),
        false => mean_std(&col(&|e| e.task_reward)),
    };
    let (norm, norm_modes) = match (evs.is_empty(), refs) {
        (false, Some(r)) => (
            mean_std(&col(&|e| r.mean(e.task_reward))),
            per_mode(&|e| r.per_mode(&e.task_reward_per_mode), 2),
        ),
        _ => ("–".into(), "–".into()),
    };
    let dist = goal_cell(&evs, goal);
    Ok(format!(
        "| {label} | {}/{} | {} | {} | {reward} | {norm} | {norm_modes} | {lens} | {full} |{dist}\n",
        evs.len(),
        cells.len(),
        beside(&col(&|e| e.nmi), paper.map(|p| p.0)),
        beside(&col(&|e| e.ent), paper.map(|p| p.1)),
    ))
}

/// Table 2 or 3 from a sweep directory: one row per variant and method,
/// keyed by the variant's imbalance (Table 2) or number of modes (Table 3).
fn table23(a: &Args, dir: &std::path::Path, which: usize, ui: &Ui) -> Result<()> {
    use imitate::metrics::paper;
    let spec = imitate::sweep::SweepSpec::load(&dir.join("spec.toml"))
        .with_context(|| format!("{} is not a sweep directory", dir.display()))?;
    let cells = spec.cells(dir);
    let key = |c: &Cell| -> Option<f64> {
        match which {
            2 => c.demo_params.imbalance,
            _ => c
                .env_params
                .get("num_modes")
                .and_then(|v| v.as_integer())
                .map(|k| k as f64),
        }
    };
    let (title, what) = match which {
        2 => ("Table 2: degree of data imbalance (Reacher)", "imbalance"),
        _ => ("Table 3: number of behaviour modes (Reacher)", "modes"),
    };
    let goal = has_goal(&cells)?;
    let mut md = format!(
        "# {title}\n\nGenerated by `imitate report --table{which} {}` from the sweep `{}` ({} cells of which {} finished). \
         Ours: final evaluation, mean ± sample std over the finished seeds; paper: Fu et al. 2023, Table {which}; Δ = ours − paper.\n\n\
         {}",
        dir.display(),
        spec.name,
        cells.len(),
        cells.iter().filter(|c| c.is_done()).count(),
        table_head(
            &format!("{what} · method | seeds | NMI | paper | Δ | ENT | paper | Δ"),
            goal
        )
    );
    let mut keys: Vec<f64> = cells.iter().filter_map(key).collect();
    keys.sort_by(f64::total_cmp);
    keys.dedup();
    for k in keys {
        // Each row's env differs in Table 3 (K targets, their own experts):
        // the normalisation's ends are measured per row group.
        let refs = match cells.iter().find(|c| key(c) == Some(k) && c.is_done()) {
            Some(c) => {
                let cfg = imitate::algos::TrainConfig::from_run(
                    &imitate::experiment::RunDir::open(&c.dir)?,
                )?;
                references(c, &cfg, &format!("{what} {k}"), ui)?
            }
            None => None,
        };
        for m in &spec.methods {
            let of: Vec<&Cell> = cells
                .iter()
                .filter(|c| &c.algo == m && key(c) == Some(k))
                .collect();
            let ess = m == "ess-infogail";
            let pp = match which {
                2 => paper::TABLE2.iter().find(|r| r.0 == k).map(|r| {
                    let v = r.1;
                    if ess {
                        (Some(v[2]), Some(v[3]))
                    } else {
                        (Some(v[0]), Some(v[1]))
                    }
                }),
                _ => paper::TABLE3.iter().find(|r| r.0 as f64 == k).map(|r| {
                    let v = r.1;
                    if ess {
                        (Some(v[2]), None)
                    } else {
                        (Some(v[0]), Some(v[1]))
                    }
                }),
            };
            let known = matches!(m.as_str(), "infogail" | "ess-infogail");
            let pp = pp.filter(|_| known).unwrap_or((None, None));
            md.push_str(&paper_row(
                &format!("{k} · {m}"),
                &of,
                Some(pp),
                refs.as_ref(),
                goal,
            )?);
        }
    }
    emit(a, &md, ui)
}

/// The heading of one env's table: budget, demonstrations, metric protocol,
/// and the ends of the normalised task reward, rolled out now (10 episodes
/// per mode) from the first finished cell's config.
fn env_head(
    env: &str,
    done: &[&&Cell],
    ui: &Ui,
) -> Result<(String, Option<imitate::metrics::References>)> {
    let mut head = format!("\n## {env}\n\n");
    let mut refs = None;
    if let Some(c) = done.first() {
        let run = imitate::experiment::RunDir::open(&c.dir)?;
        let cfg = imitate::algos::TrainConfig::from_run(&run)?;
        let d = &c.demo_params;
        // A variant may set its own budget and last evaluation; name those
        // beside the first cell's.
        let repeats = cfg.eval.last_repeats();
        let (mut other, mut other_repeats) = (BTreeMap::new(), BTreeMap::new());
        for c in &done[1..] {
            let ci =
                imitate::algos::TrainConfig::from_run(&imitate::experiment::RunDir::open(&c.dir)?)?;
            if ci.total_env_steps != cfg.total_env_steps {
                other.insert(c.variant.as_str(), ci.total_env_steps);
            }
            if ci.eval.last_repeats() != repeats {
                other_repeats.insert(c.variant.as_str(), ci.eval.last_repeats());
            }
        }
        let beside = |m: &BTreeMap<&str, usize>, show: &dyn Fn(usize) -> String| -> String {
            m.iter()
                .map(|(v, &n)| format!(", variant {v}: {}", show(n)))
                .collect()
        };
        let others = beside(&other, &|n| n.to_string());
        let others_repeats = beside(&other_repeats, &|n| super::count(n, "repeat"));
        head.push_str(&format!(
            "{} env steps per run{others}; demonstrations: imbalance {}, labeled fraction {}; \
             metric protocol `{}`, the last evaluation over {} of {} steps per code{others_repeats}.\n\n",
            cfg.total_env_steps,
            d.imbalance.map_or("default".into(), |v| v.to_string()),
            d.label_fraction.map_or("default".into(), |v| v.to_string()),
            serde_json::to_value(cfg.eval.protocol)?
                .as_str()
                .unwrap_or("?"),
            super::count(repeats, "repeat"),
            cfg.eval.steps_per_code
        ));
        refs = references(c, &cfg, env, ui)?;
        if let Some(r) = &refs {
            head.push_str(&format!(
                "Normalised task reward: 0 is a uniform random policy (task reward {:.2}), 1 the experts of the demonstrations ({}: {:.2}).\n\n",
                r.random.iter().sum::<f64>() / r.random.len() as f64,
                r.experts,
                r.expert.iter().sum::<f64>() / r.expert.len() as f64
            ));
        }
    }
    Ok((head, refs))
}

/// The ends of the normalised task reward for a finished cell's env and
/// experts, rolled out now (10 episodes per mode); `None`, said, where they
/// cannot be measured (no experts).
fn references(
    c: &Cell,
    cfg: &imitate::algos::TrainConfig,
    what: &str,
    ui: &Ui,
) -> Result<Option<imitate::metrics::References>> {
    let mut e = imitate::env::factory(&cfg.env, &cfg.env_params)?()?;
    let experts = c.demo_params.experts.as_deref();
    Ok(
        match imitate::metrics::References::measure(e.as_mut(), experts, 10, 7) {
            Ok(r) => Some(r),
            Err(e) => {
                ui.info(format!("{what}: no normalised task reward ({e})"));
                None
            }
        },
    )
}

/// The ends of the normalised task reward per variant: `first` (the env
/// head's, from its first finished cell) unless the variant's demonstrations
/// came from another experts folder, whose experts are rolled out then; and,
/// for the heading, a line per variant whose demonstrations differ from the
/// first cell's.
fn variant_references<'a>(
    env: &str,
    names: &[&'a str],
    done: &[&&Cell],
    first: Option<imitate::metrics::References>,
    ui: &Ui,
) -> Result<(
    std::collections::BTreeMap<&'a str, Option<imitate::metrics::References>>,
    String,
)> {
    let experts_of = |c: &Cell| c.demo_params.experts.clone();
    let head_experts = done.first().map(|c| experts_of(c));
    let (mut out, mut notes) = (std::collections::BTreeMap::new(), String::new());
    for &v in names {
        let cell = done.iter().find(|c| c.variant == v);
        if let (Some(c), Some(h)) = (cell, done.first()) {
            if c.demo_params != h.demo_params {
                notes.push_str(&format!(
                    "Variant `{v}`'s demonstrations: `imitate demos {}`.\n\n",
                    c.demo_params.args().join(" ")
                ));
            }
        }
        let r = match cell {
            Some(c) if head_experts.as_ref() != Some(&experts_of(c)) => {
                let cfg = imitate::algos::TrainConfig::from_run(
                    &imitate::experiment::RunDir::open(&c.dir)?,
                )?;
                let r = references(c, &cfg, &format!("{env}, variant {v}"), ui)?;
                if let Some(r) = &r {
                    notes.push_str(&format!(
                        "Variant `{v}` is normalised against its own demonstrations' experts ({}: {:.2}).\n\n",
                        r.experts,
                        r.expert.iter().sum::<f64>() / r.expert.len() as f64
                    ));
                }
                r
            }
            _ => first.clone(),
        };
        out.insert(v, r);
    }
    Ok((out, notes))
}

/// Every variant of a sweep beside the others (no paper column): per env, a
/// row per variant and method, for comparisons the paper does not make
/// (experiments/paper-vs-code.toml).
fn variants(a: &Args, dir: &std::path::Path, ui: &Ui) -> Result<()> {
    let spec = imitate::sweep::SweepSpec::load(&dir.join("spec.toml"))
        .with_context(|| format!("{} is not a sweep directory", dir.display()))?;
    let mut cells = spec.cells(dir);
    super::select_cells(&mut cells, &a.only, dir)?;
    let mut command = format!("imitate report --variants {}", dir.display());
    for p in &a.only {
        command.push_str(&format!(" --cells '{p}'"));
    }
    let mut md = format!(
        "# Variants of the sweep `{}`\n\n\
         Generated by `{command}` ({} cells of which {} finished). \
         Final evaluation of each finished seed, mean ± sample std over seeds. \
         Episode length and task reward are per mode, seed means; \
         each env's second table has every finished seed on its own.\n",
        spec.name,
        cells.len(),
        cells.iter().filter(|c| c.is_done()).count()
    );
    let mut names: Vec<&str> = spec.variant.iter().map(|v| v.name.as_str()).collect();
    if names.is_empty() {
        names.push("base");
    }
    names.retain(|v| cells.iter().any(|c| c.variant == *v));
    for env in &spec.envs {
        let of_env: Vec<_> = cells.iter().filter(|c| &c.env == env).collect();
        if of_env.is_empty() {
            continue; // left out by --cells
        }
        let done: Vec<_> = of_env.iter().filter(|c| c.is_done()).collect();
        let (head, refs) = env_head(env, &done, ui)?;
        md.push_str(&head);
        let (var_refs, notes) = variant_references(env, &names, &done, refs, ui)?;
        md.push_str(&notes);
        let goal = has_goal(of_env.iter().copied())?;
        md.push_str(&table_head("variant · method | seeds | NMI | ENT", goal));
        for v in &names {
            for m in &spec.methods {
                let of: Vec<&Cell> = (of_env.iter().copied())
                    .filter(|c| &c.algo == m && c.variant == *v)
                    .collect();
                let label = format!("{v} · {m}");
                md.push_str(&paper_row(&label, &of, None, var_refs[v].as_ref(), goal)?);
            }
        }
        // Targets such as "every mode on at least 2 seeds" are read per seed.
        md.push_str(&format!("\n### {env}, per seed\n\n"));
        md.push_str(&table_head(
            "variant · method · seed | seeds | NMI | ENT",
            goal,
        ));
        for v in &names {
            for m in &spec.methods {
                let of = (done.iter()).map(|c| **c);
                for c in of.filter(|c| &c.algo == m && c.variant == *v) {
                    let label = format!("{v} · {m} · s{}", c.seed);
                    md.push_str(&paper_row(&label, &[c], None, var_refs[v].as_ref(), goal)?);
                }
            }
        }
    }
    emit(a, &md, ui)
}

/// Table 1 from a sweep directory: per env, every method's final NMI and ENT
/// (mean ± std over the finished seeds) beside the paper's.
fn table1(a: &Args, dir: &std::path::Path, ui: &Ui) -> Result<()> {
    use imitate::metrics::paper;
    let spec = imitate::sweep::SweepSpec::load(&dir.join("spec.toml"))
        .with_context(|| format!("{} is not a sweep directory", dir.display()))?;
    let cells: Vec<_> = spec
        .cells(dir)
        .into_iter()
        .filter(|c| c.variant == "base")
        .collect();
    let mut md = format!(
        "# Table 1: behaviour disentanglement (NMI ↑, ENT ↓)\n\n\
         Generated by `imitate report --table1 {}` from the sweep `{}` ({} cells of which {} finished). \
         Ours: the final evaluation of each finished seed, mean ± sample std over seeds; \
         paper: Fu et al. 2023, Table 1 (10 seeds × 50 episodes); Δ = ours − paper. \
         Episode length and task reward are per mode, seed means: a policy that falls shows there.\n",
        dir.display(),
        spec.name,
        cells.len(),
        cells.iter().filter(|c| c.is_done()).count()
    );
    let mut order: Vec<String> = paper::TABLE1.iter().map(|(m, _)| m.to_string()).collect();
    let others: Vec<String> = (spec.methods.iter())
        .filter(|m| !order.contains(m))
        .cloned()
        .collect();
    order.extend(others);
    for env in &spec.envs {
        let of_env: Vec<_> = cells.iter().filter(|c| &c.env == env).collect();
        let done: Vec<_> = of_env.iter().filter(|c| c.is_done()).collect();
        let (head, refs) = env_head(env, &done, ui)?;
        md.push_str(&head);
        let goal = has_goal(of_env.iter().copied())?;
        md.push_str(&table_head(
            "method | seeds | NMI | paper | Δ | ENT | paper | Δ",
            goal,
        ));
        for m in order.iter().filter(|m| spec.methods.contains(m)) {
            let of: Vec<&Cell> = of_env.iter().copied().filter(|c| &c.algo == m).collect();
            let pp = paper::table1(m, env).unzip();
            md.push_str(&paper_row(m, &of, Some(pp), refs.as_ref(), goal)?);
        }
    }
    emit(a, &md, ui)
}

pub fn run(a: Args, ui: &Ui) -> Result<()> {
    if let Some(p) = &a.out {
        imitate::experiment::ensure_free(p, a.force)?;
    }
    if let Some(dir) = &a.table1 {
        return table1(&a, dir, ui);
    }
    if let Some(dir) = &a.variants {
        return variants(&a, dir, ui);
    }
    if let Some(dir) = &a.table2 {
        return table23(&a, dir, 2, ui);
    }
    if let Some(dir) = &a.table3 {
        return table23(&a, dir, 3, ui);
    }
    let out = a.out.as_deref();
    if let (Some(dir), Some(out)) = (&a.fig5, out) {
        return super::figures::fig5(dir, a.env.as_deref(), out, ui);
    }
    if let (Some(dir), Some(out)) = (&a.fig6, out) {
        let md = out.with_extension("md");
        imitate::experiment::ensure_free(&md, a.force)?;
        return super::figures::fig6(dir, out, &md, ui);
    }
    let mut by: BTreeMap<(String, String), Vec<TrainSummary>> = BTreeMap::new();
    let mut skipped = Vec::new();
    for r in &a.runs {
        let p = r.join("summary.json");
        let read = std::fs::read_to_string(&p)
            .with_context(|| format!("reading {}", p.display()))
            .and_then(|t| {
                serde_json::from_str::<TrainSummary>(&t)
                    .with_context(|| format!("parsing {}", p.display()))
            });
        match read {
            Ok(s) => by
                .entry((s.env.clone(), s.algo.clone()))
                .or_default()
                .push(s),
            // One unreadable run (still training, or killed) must not stop the table.
            Err(e) => skipped.push(format!("{e:#}")),
        }
    }
    if by.is_empty() {
        anyhow::bail!("no readable run: {}", skipped.join("; "));
    }
    let mut md = format!(
        "Generated by `imitate report` from {} run directories. Metrics are those of the final \
         evaluation of each run (mean ± sample std over seeds); wall time is summary.json's `wall_s`: the training call with its evaluations, not the classifier or the demonstrations made before it.\n\n",
        a.runs.len()
    );
    let goal = (by.values().flatten())
        .filter_map(|s| s.eval.as_ref())
        .any(|e| !e.goal_distance_per_mode.is_empty());
    let goal_head = match goal {
        true => format!(" {GOAL_TAIL} (seed mean) |"),
        false => String::new(),
    };
    md.push_str(&with_delimiter(&format!(
        "| env | method | seeds | NMI ↑ | ENT ↓ | task reward ↑ | episode length per mode (seed mean) | full-length episodes per mode |{goal_head} p(c) at the end (seed mean) | env steps | wall s | env steps/s |"
    )));
    for ((env, algo), ss) in &by {
        let ev: Vec<_> = ss.iter().filter_map(|s| s.eval.as_ref()).collect();
        let col = |f: &dyn Fn(&imitate::metrics::EvalResult) -> f64| {
            mean_std(&ev.iter().map(|e| f(e)).collect::<Vec<_>>())
        };
        // p(c) averaged over seeds
        let k = ss[0].prior.len();
        let prior = (0..k)
            .map(|j| {
                format!(
                    "{:.2}",
                    ss.iter()
                        .map(|s| s.prior.get(j).copied().unwrap_or(f32::NAN))
                        .sum::<f32>()
                        / ss.len() as f32
                )
            })
            .collect::<Vec<_>>()
            .join(", ");
        // Per mode, averaged over seeds: a falling policy shows here.
        let lens = mode_means(
            &ev.iter()
                .map(|e| e.episode_len_per_mode.clone())
                .collect::<Vec<_>>(),
            0,
        );
        let full = mode_means(
            &ev.iter()
                .map(|e| e.survival_per_mode.clone())
                .collect::<Vec<_>>(),
            2,
        );
        let dist = goal_cell(ev.iter().copied(), goal);
        md.push_str(&format!(
            "| {env} | {algo} | {} | {} | {} | {} | {lens} | {full} |{dist} [{prior}] | {} | {} | {} |\n",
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
    if !skipped.is_empty() {
        md.push_str("\nSkipped (no readable summary.json):\n");
        for s in &skipped {
            md.push_str(&format!("- {s}\n"));
            ui.info(format!("skipped: {s}"));
        }
    }
    emit(&a, &md, ui)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A finished cell whose summary's final evaluation is `eval`.
    fn cell(dir: &std::path::Path, eval: EvalResult) -> Cell {
        std::fs::create_dir_all(dir).unwrap();
        let s = TrainSummary {
            eval: Some(eval),
            ..Default::default()
        };
        std::fs::write(dir.join("summary.json"), serde_json::to_string(&s).unwrap()).unwrap();
        Cell {
            env: "pusher6".into(),
            variant: "base".into(),
            algo: "gail".into(),
            seed: 0,
            dir: dir.to_path_buf(),
            demos: dir.join("demos.npz"),
            demo_params: Default::default(),
            env_params: Default::default(),
            set: Vec::new(),
            env_steps: None,
        }
    }

    #[test]
    fn the_final_goal_distance_gets_a_column_only_where_an_env_has_a_goal() {
        let t = tempfile::tempdir().unwrap();
        let with = |d: Vec<f64>| EvalResult {
            nmi: 0.5,
            goal_distance_per_mode: d,
            ..Default::default()
        };
        let a = cell(&t.path().join("a"), with(vec![0.1, 0.3]));
        let b = cell(&t.path().join("b"), with(vec![0.2, 0.5]));
        let cells = [&a, &b];
        assert!(has_goal(cells).unwrap());
        let head = table_head("method | seeds | NMI | ENT", true);
        let row = paper_row("gail", &cells, None, None, true).unwrap();
        // Seed means per mode, in the last column; as many cells as the header.
        assert!(row.trim_end().ends_with("| [0.150, 0.400] |"), "{row}");
        let pipes = |s: &str| s.lines().next().unwrap().matches('|').count();
        assert_eq!(pipes(&row), pipes(&head), "{head}{row}");
        // Without a goal (locomotion, the 2D task): no column.
        let c = cell(&t.path().join("c"), with(Vec::new()));
        assert!(!has_goal([&c]).unwrap());
        let row = paper_row("gail", &[&c], None, None, false).unwrap();
        assert_eq!(
            pipes(&row),
            pipes(&table_head("method | seeds | NMI | ENT", false))
        );
        assert!(!row.contains('['), "{row}");
    }
}
