//! The paper's figures from a sweep directory (`imitate report --fig5 / --fig6`):
//! Fig. 5, the normalised task reward during training, and Fig. 6, the
//! accuracy of the encoder `Q^c` against the labeled fraction.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result};
use imitate::algos::TrainSummary;
use imitate::experiment::read_metrics;
use imitate::sweep::{Cell, SweepSpec};
use plotters::prelude::*;

use super::plot::{draw_legend, draw_png, err, palette, register_font};
use super::report::moments;
use crate::ui::Ui;

/// A y-axis tick label with the decimals of the tick step (about a tenth of
/// `span`, rounded up to 1, 2 or 5 times a power of ten, as the axis
/// picks it), and never "-0.0" (a float just below zero).
fn y_tick(y: f64, span: f64) -> String {
    let raw = span.max(1e-9) / 10.0;
    let p = 10f64.powf(raw.log10().floor());
    let step = p * [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .find(|&m| raw <= m * p * (1.0 + 1e-9))
        .unwrap_or(10.0);
    let decimals = (-(step.log10() + 1e-9).floor()).clamp(0.0, 6.0) as usize;
    let s = format!("{y:.decimals$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.bytes().all(|b| b == b'0' || b == b'.') => rest.to_string(),
        _ => s,
    }
}

/// A curve: `(x, mean, std, seeds)` points.
type Curve = Vec<(f64, f64, f64, usize)>;

fn cells_of(dir: &Path) -> Result<(SweepSpec, Vec<Cell>)> {
    let spec = SweepSpec::load(&dir.join("spec.toml"))
        .with_context(|| format!("{} is not a sweep directory", dir.display()))?;
    let cells = spec.cells(dir);
    Ok((spec, cells))
}

/// One line chart: curves with ±std bars, optional marked points `(x, y, label)`.
#[allow(clippy::too_many_arguments)]
fn chart(
    out: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    curves: &[(String, Curve)],
    marks: &[(f64, f64, String)],
    x_fmt: &dyn Fn(&f64) -> String,
    x_labels: usize,
) -> Result<()> {
    register_font()?;
    let pts = curves
        .iter()
        .flat_map(|(_, c)| c.iter().map(|p| (p.0, p.1 - p.2, p.1 + p.2)));
    let marks_pts = marks.iter().map(|m| (m.0, m.1, m.1));
    let (x0, x1, y0, y1) = pts
        .chain(marks_pts)
        .fold((f64::MAX, f64::MIN, f64::MAX, f64::MIN), |a, p| {
            (a.0.min(p.0), a.1.max(p.0), a.2.min(p.1), a.3.max(p.2))
        });
    anyhow::ensure!(
        x0 <= x1,
        "nothing to draw: no finished cell has the figure's data"
    );
    let (xp, yp) = (0.04 * (x1 - x0).max(1e-9), 0.08 * (y1 - y0).max(1e-3));
    draw_png(out, |out| {
        let root = BitMapBackend::new(out, (1000, 650)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let mut ch = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(16)
            .x_label_area_size(45)
            .y_label_area_size(65)
            .build_cartesian_2d((x0 - xp)..(x1 + xp), (y0 - yp)..(y1 + yp))
            .map_err(err)?;
        ch.configure_mesh()
            .x_desc(x_desc)
            .y_desc(y_desc)
            .x_label_formatter(x_fmt)
            .y_label_formatter(&|y| y_tick(*y, y1 - y0))
            .x_labels(x_labels)
            .label_style(("sans-serif", 15))
            .draw()
            .map_err(err)?;
        for (i, (name, c)) in curves.iter().enumerate() {
            let col = palette(i);
            ch.draw_series(LineSeries::new(
                c.iter().map(|p| (p.0, p.1)),
                col.stroke_width(2),
            ))
            .map_err(err)?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(3)));
            ch.draw_series(c.iter().map(|p| {
                PathElement::new(
                    vec![(p.0, p.1 - p.2), (p.0, p.1 + p.2)],
                    col.stroke_width(1),
                )
            }))
            .map_err(err)?;
            ch.draw_series(c.iter().map(|p| Circle::new((p.0, p.1), 3, col.filled())))
                .map_err(err)?;
        }
        for (x, y, label) in marks {
            let s = ch
                .draw_series(std::iter::once(TriangleMarker::new(
                    (*x, *y),
                    9,
                    BLACK.filled(),
                )))
                .map_err(err)?;
            s.label(label.as_str())
                .legend(|(x, y)| TriangleMarker::new((x + 9, y), 7, BLACK.filled()));
        }
        draw_legend(&mut ch, 15, SeriesLabelPosition::MiddleRight)?;
        root.present().map_err(err)?;
        Ok(())
    })
}

/// Fig. 5: per method, the evaluation's task reward during training on
/// `env`, normalised so that 0 is a uniform random policy and 1 the experts
/// the demonstrations came from (both rolled out here, 10 episodes per mode).
pub fn fig5(dir: &Path, env: Option<&str>, out: &Path, ui: &Ui) -> Result<()> {
    let (spec, cells) = cells_of(dir)?;
    let env = env
        .map(str::to_string)
        .or_else(|| spec.envs.first().cloned())
        .context("the sweep has no env")?;
    let done: Vec<&Cell> = cells
        .iter()
        .filter(|c| c.env == env && c.variant == "base" && c.is_done())
        .collect();
    let first = done
        .first()
        .with_context(|| format!("no finished cell of {env} in {}", dir.display()))?;
    let run = imitate::experiment::RunDir::open(&first.dir)?;
    let cfg = imitate::algos::TrainConfig::from_run(&run)?;
    let mut e = imitate::env::factory(&cfg.env, &cfg.env_params)?()?;
    let refs = imitate::metrics::References::measure(
        e.as_mut(),
        first.demo_params.experts.as_deref(),
        10,
        7,
    )?;
    ui.info(format!(
        "{env}: task reward per mode of the experts {:.2?}, of a random policy {:.2?}",
        refs.expert, refs.random
    ));
    let mut curves = Vec::new();
    for m in &spec.methods {
        let mut at: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
        for c in done.iter().filter(|c| &c.algo == m) {
            let (h, rows) = read_metrics(&c.dir.join("metrics.csv"))?;
            let col = |n: &str| {
                h.iter()
                    .position(|x| x == n)
                    .with_context(|| format!("{}: no {n} column", c.dir.display()))
            };
            let (s, r) = (col("env_steps")?, col("eval/task_reward")?);
            for row in rows.iter().filter(|row| row[r].is_finite()) {
                at.entry(row[s] as usize)
                    .or_default()
                    .push(refs.mean(row[r]));
            }
        }
        if at.is_empty() {
            continue;
        }
        let c: Curve = at
            .iter()
            .map(|(&s, v)| {
                let (m, sd) = moments(v);
                (s as f64, m, sd, v.len())
            })
            .collect();
        let seeds = c.iter().map(|p| p.3).max().unwrap_or(0);
        let plural = if seeds == 1 { "" } else { "s" };
        curves.push((format!("{m} ({seeds} seed{plural})"), c));
    }
    chart(
        out,
        &format!("Normalised task reward during training on {env} (0: random policy, 1: experts)"),
        "env steps",
        "normalised task reward (mean ± std over seeds)",
        &curves,
        &[],
        &|x| format!("{:.1}M", x / 1e6),
        10,
    )?;
    ui.info(format!("wrote {}", out.display()));
    Ok(())
}

/// Fig. 6: per method, the balanced accuracy of `Q^c` on the expert rows
/// without labels (`TrainSummary::qc_expert_accuracy`) against the labeled fraction of the sweep's variants; the
/// paper's one quoted figure (about 92% at 0.5% on Reacher) is marked. The
/// table of the figure's points goes to stdout and to `md`, which links the PNG.
pub fn fig6(dir: &Path, out: &Path, md: &Path, ui: &Ui) -> Result<()> {
    let (spec, cells) = cells_of(dir)?;
    let mut curves = Vec::new();
    // Beside Q^c's accuracy, what the policies do with it: the NMI of the
    // evaluation and its task reward (the mode's own reward per episode).
    let mut table = String::from(
        "| method | labeled fraction | seeds | Q^c accuracy | policy NMI | task reward |\n\
         |---|---|---|---|---|---|\n",
    );
    for m in &spec.methods {
        // Per labeled fraction: (fraction, [(Q^c accuracy, NMI, task reward)]).
        let mut at: BTreeMap<u64, (f64, Vec<[f64; 3]>)> = BTreeMap::new();
        for c in cells.iter().filter(|c| &c.algo == m && c.is_done()) {
            let Some(f) = c.demo_params.label_fraction else {
                continue;
            };
            let p = c.dir.join("summary.json");
            let s: TrainSummary = serde_json::from_str(&std::fs::read_to_string(&p)?)
                .with_context(|| format!("parsing {}", p.display()))?;
            if let Some(a) = s.qc_expert_accuracy {
                let (nmi, task) = s
                    .eval
                    .as_ref()
                    .map_or((f64::NAN, f64::NAN), |e| (e.nmi, e.task_reward));
                at.entry((f * 1e9) as u64)
                    .or_insert((f, Vec::new()))
                    .1
                    .push([a, nmi, task]);
            }
        }
        if at.is_empty() {
            continue;
        }
        let c: Curve = at
            .values()
            .map(|(f, v)| {
                let col = |j: usize| moments(&v.iter().map(|x| x[j]).collect::<Vec<_>>());
                let ((mu, sd), (nmi, nmi_sd), (task, task_sd)) = (col(0), col(1), col(2));
                table.push_str(&format!(
                    "| {m} | {}% | {} | {mu:.3} ± {sd:.3} | {nmi:.3} ± {nmi_sd:.3} | {task:.2} ± {task_sd:.2} |\n",
                    f * 100.0,
                    v.len()
                ));
                ((f * 100.0).log10(), mu, sd, v.len())
            })
            .collect();
        curves.push((m.clone(), c));
    }
    let marks = [(
        0.5f64.log10(),
        0.92,
        "paper (Reacher): about 92% at 0.5%".to_string(),
    )];
    chart(
        out,
        &format!(
            "Balanced accuracy of Q^c on the expert data without labels ({})",
            spec.name
        ),
        "labeled fraction of the demonstrations",
        "Q^c accuracy (mean ± std over seeds)",
        &curves,
        &marks,
        &|x| format!("{}%", (10f64.powf(*x) * 1000.0).round() / 1000.0),
        // On the log axis from 0.1% to 100%: one label per decade.
        4,
    )?;
    crate::ui::stdout(&table)?;
    let png = out
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let page = format!(
        "# Fig. 6: Q^c accuracy against the labeled fraction ({name})\n\n\
         Generated by `imitate report --fig6 {dir} --out {out}` from the sweep's finished \
         cells; do not edit. Q^c accuracy is each run's `qc_expert_accuracy`: the final \
         encoder's balanced accuracy on the expert rows without labels, code j read as \
         mode j; the policy's NMI and task reward are the run's final evaluation. The paper \
         quotes about 92% at 0.5% labels on Reacher.\n\n{table}\n![Fig. 6]({png})\n",
        name = spec.name,
        dir = dir.display(),
        out = out.display(),
    );
    imitate::files::write_atomic(md, page.as_bytes())
        .with_context(|| format!("writing {}", md.display()))?;
    ui.info(format!("wrote {} and {}", out.display(), md.display()));
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn y_ticks_have_no_negative_zero() {
        use super::y_tick;
        assert_eq!(y_tick(-1e-17, 1.4), "0.0");
        assert_eq!(y_tick(-0.2, 1.4), "-0.2");
        assert_eq!(y_tick(0.85, 0.4), "0.85");
        assert_eq!(y_tick(3.0, 40.0), "3");
        // a span just under 0.1 has ticks 0.01 apart
        assert_eq!(y_tick(0.08, 0.093), "0.08");
    }
}
