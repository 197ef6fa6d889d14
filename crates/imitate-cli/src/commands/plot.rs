//! `imitate plot RUN_DIR`: the trajectories of every latent code beside the
//! experts' (the paper's Figure 1) and the training curves, as PNG files.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context, Result};
use imitate::env::Env;
use imitate::experiment::read_metrics;
use imitate::metrics::{evaluate, EvalConfig, EvalRollouts};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::ui::Ui;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// A run directory written by `imitate train`.
    pub run_dir: PathBuf,
    /// Checkpoint name in RUN_DIR/checkpoints.
    #[arg(long, default_value = "final")]
    pub checkpoint: String,
    /// Episodes drawn per latent code (with sampled ε) and per expert mode.
    #[arg(long, default_value_t = 5)]
    pub episodes: usize,
    /// Overwrite existing PNG files.
    #[arg(long)]
    pub force: bool,
}

const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

pub(crate) fn palette(i: usize) -> RGBColor {
    const C: [RGBColor; 8] = [
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(31, 119, 180),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(23, 190, 207),
    ];
    C[i % C.len()]
}

pub(crate) fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing failed: {e}")
}

/// Draws into a temporary `.png` beside `path` (plotters picks the format by
/// extension) and renames it into place: a kill never leaves half a picture.
pub(crate) fn draw_png(path: &Path, draw: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp-{}.png", std::process::id()));
    let r = draw(&tmp)
        .and_then(|_| std::fs::rename(&tmp, path).map_err(|e| anyhow!("{}: {e}", path.display())));
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r.with_context(|| format!("writing {}", path.display()))
}

/// Polylines `(code, points)` split at episode ends, from time-major rows
/// (positions after each step; the reset position is not in the rollout).
type Paths = Vec<(usize, Vec<(f64, f64)>)>;

fn paths_of(ro: &imitate::rl::Rollout, code: usize) -> Paths {
    let n = ro.n_envs;
    let mut out = Vec::new();
    for i in 0..n {
        let mut cur = Vec::new();
        for t in 0..ro.n_steps {
            let r = t * n + i;
            let (x, y) = (ro.positions[2 * r] as f64, ro.positions[2 * r + 1] as f64);
            if x.is_finite() && y.is_finite() {
                cur.push((x, y));
            }
            if ro.episode_end[r] {
                out.push((code, std::mem::take(&mut cur)));
            }
        }
        if cur.len() > 1 {
            out.push((code, cur));
        }
    }
    out
}

fn expert_paths(
    make: &dyn Fn() -> imitate::Result<Box<dyn Env>>,
    episodes: usize,
) -> Result<Option<Paths>> {
    let mut env = make()?;
    let Ok(mut ex) = imitate::rl::expert::demonstrator(env.spec(), None) else {
        return Ok(None);
    };
    let spec = env.spec().clone();
    if env.position().is_none() {
        return Ok(None);
    }
    let mut rng = imitate::rng::seeded(7);
    let (mut obs, mut act) = (vec![0.0; spec.obs_dim], vec![0.0; spec.act_dim]);
    let mut out = Vec::new();
    for k in 0..spec.num_modes {
        for e in 0..episodes {
            env.reset(e as u64, Some(k), &mut obs);
            let p0 = env.position().unwrap();
            let mut pts = vec![(p0[0] as f64, p0[1] as f64)];
            loop {
                ex.act(env.as_ref(), &obs, k, &mut rng, &mut act);
                let r = env.step(&act, &mut obs);
                let p = env.position().unwrap();
                pts.push((p[0] as f64, p[1] as f64));
                if r.done() {
                    break;
                }
            }
            out.push((k, pts));
        }
    }
    Ok(Some(out))
}

fn bounds(sets: &[&Paths]) -> ((f64, f64), (f64, f64)) {
    let pts = sets
        .iter()
        .flat_map(|s| s.iter().flat_map(|(_, p)| p.iter()));
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    let pad = 0.05 * (x1 - x0).max(y1 - y0).max(1e-3);
    ((x0 - pad, x1 + pad), (y0 - pad, y1 + pad))
}

fn draw_paths(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    title: &str,
    paths: &Paths,
    b: ((f64, f64), (f64, f64)),
    label: &str,
) -> Result<()> {
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(b.0 .0..b.0 .1, b.1 .0..b.1 .1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("x")
        .y_desc("y")
        .draw()
        .map_err(err)?;
    let mut seen = std::collections::BTreeSet::new();
    for (k, pts) in paths {
        let c = palette(*k);
        let s = chart
            .draw_series(LineSeries::new(pts.iter().cloned(), c.stroke_width(2)))
            .map_err(err)?;
        if seen.insert(*k) {
            s.label(format!("{label} {k}")).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(3))
            });
        }
    }
    // Upper left: empty for the 2D circles (they pass through the origin)
    // and for a walker's torso path (x against a height near 1); the default
    // middle right hides where a forward run ends.
    draw_legend(&mut chart, 15, SeriesLabelPosition::UpperLeft)?;
    Ok(())
}

pub(crate) type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The legend box both figures use.
pub(crate) fn draw_legend<'a>(
    chart: &mut Chart<'a, 'a>,
    font_size: u32,
    position: SeriesLabelPosition,
) -> Result<()> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", font_size))
        .draw()
        .map_err(err)?;
    Ok(())
}

fn curves(rd: &Path, out: &Path) -> Result<()> {
    let (h, rows) = read_metrics(&rd.join("metrics.csv"))?;
    let col = |name: &str| h.iter().position(|c| c == name);
    let steps = col("env_steps").ok_or_else(|| anyhow!("metrics.csv has no env_steps column"))?;
    let panels: [(&str, &[&str]); 4] = [
        ("evaluation (NMI ↑, ENT ↓)", &["eval/nmi", "eval/ent"]),
        (
            "discriminator accuracy",
            &["disc/acc_policy", "disc/acc_expert"],
        ),
        ("mean PPO reward per step", &["reward/mean"]),
        (
            "evaluation task reward (per episode, mean over modes)",
            &["eval/task_reward"],
        ),
    ];
    draw_png(out, |out| {
        let root = BitMapBackend::new(out, (1200, 800)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        for (area, (title, names)) in root.split_evenly((2, 2)).iter().zip(panels) {
            let series: Vec<(&str, Vec<(f64, f64)>)> = names
                .iter()
                .filter_map(|n| {
                    col(n).map(|c| {
                        (
                            *n,
                            rows.iter()
                                .map(|r| (r[steps], r[c]))
                                .filter(|p| p.1.is_finite())
                                .collect::<Vec<_>>(),
                        )
                    })
                })
                .filter(|(_, v)| !v.is_empty())
                .collect();
            let all: Vec<(f64, f64)> = series.iter().flat_map(|s| s.1.iter().cloned()).collect();
            if all.is_empty() {
                continue;
            }
            let (x1, y0, y1) = all.iter().fold((1.0f64, f64::MAX, f64::MIN), |a, p| {
                (a.0.max(p.0), a.1.min(p.1), a.2.max(p.1))
            });
            let pad = 0.05 * (y1 - y0).max(1e-3);
            let mut chart = ChartBuilder::on(area)
                .caption(title, ("sans-serif", 20))
                .margin(12)
                .x_label_area_size(35)
                .y_label_area_size(55)
                .build_cartesian_2d(0.0..x1, (y0 - pad)..(y1 + pad))
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc("env steps")
                .x_labels(6)
                .draw()
                .map_err(err)?;
            for (i, (name, pts)) in series.iter().enumerate() {
                let c = palette(i + 2);
                let s = chart
                    .draw_series(LineSeries::new(pts.iter().cloned(), c.stroke_width(2)))
                    .map_err(err)?;
                s.label(*name).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(3))
                });
                if pts.len() < 30 {
                    chart
                        .draw_series(pts.iter().map(|&p| Circle::new(p, 3, c.filled())))
                        .map_err(err)?;
                }
            }
            draw_legend(&mut chart, 14, SeriesLabelPosition::MiddleRight)?;
        }
        root.present().map_err(err)?;
        Ok(())
    })
}

/// Makes the bundled font the one every figure draws with.
pub(crate) fn register_font() -> Result<()> {
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
        .map_err(|_| anyhow!("bundled font is invalid"))
}

pub fn run(a: Args, ui: &Ui) -> Result<()> {
    register_font()?;
    let super::LoadedRun {
        dir: rd,
        cfg,
        make,
        spec,
        mut learner,
        classifier: mut clf,
    } = super::load_run(&a.run_dir, &a.checkpoint)?;
    let traj_png = rd.path().join("trajectories.png");
    let curves_png = rd.path().join("curves.png");
    imitate::experiment::ensure_free(&traj_png, a.force)?;
    imitate::experiment::ensure_free(&curves_png, a.force)?;
    let ecfg = EvalConfig {
        steps_per_code: a.episodes * spec.max_steps,
        repeats: 1,
        every_env_steps: 0,
        sample_eps: true,
        ..Default::default()
    };
    let mut kept = EvalRollouts::default();
    evaluate(
        &*make,
        &mut learner.ppo.policy,
        &learner.latent,
        &mut clf,
        &ecfg,
        1,
        Some(&mut kept),
    )?;
    let generated: Paths = kept
        .per_code
        .iter()
        .enumerate()
        .flat_map(|(j, ro)| paths_of(ro, j))
        .collect();
    if generated.iter().all(|(_, p)| p.len() <= 1) {
        ui.info(format!(
            "env `{}` reports no positions: skipping the trajectory plot",
            spec.id
        ));
    } else {
        let expert = expert_paths(&*make, a.episodes)?;
        let b = bounds(&[&generated, expert.as_ref().unwrap_or(&vec![])]);
        draw_png(&traj_png, |traj_png| {
            let root = BitMapBackend::new(traj_png, (1200, 600)).into_drawing_area();
            root.fill(&WHITE).map_err(err)?;
            let panels = root.split_evenly((1, 2));
            if let Some(ex) = &expert {
                draw_paths(&panels[0], "expert demonstrations (by mode)", ex, b, "mode")?;
            }
            draw_paths(
                &panels[1],
                &format!("{} (by latent code)", cfg.algo),
                &generated,
                b,
                "code",
            )?;
            root.present().map_err(err)?;
            Ok(())
        })?;
        ui.info(format!("wrote {}", traj_png.display()));
    }
    curves(rd.path(), &curves_png)?;
    ui.info(format!("wrote {}", curves_png.display()));
    Ok(())
}
