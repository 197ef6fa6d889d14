//! `imitate sweep SPEC.toml`: every cell of a grid as a run directory, on local
//! processes. Resumable: a finished cell is skipped, an interrupted one
//! continues from its resume point (or starts over if it wrote none), a failed
//! one is retried and then reported with its error, never dropped.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use imitate::sweep::{Cell, SweepSpec};
use serde::Serialize;

use crate::ui::Ui;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The sweep specification (see `imitate::sweep` for the format).
    pub spec: PathBuf,
    /// Sweep directory (default: experiments/results/NAME).
    #[arg(long)]
    pub dir: Option<PathBuf>,
    /// Cells trained at once, each its own process (set `threads = 1` in the
    /// spec's `[set]` when this is the number of cores).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Further attempts of a failed cell before it is reported as failed.
    #[arg(long, default_value_t = 1)]
    pub retries: usize,
    /// Only the cells whose id (`ENV/VARIANT/METHOD/sSEED`) matches one of
    /// these glob patterns (repeatable), e.g. `--cells 'trajectory2d/*/s[0-2]'`.
    #[arg(long = "cells", value_name = "GLOB")]
    pub only: Vec<String>,
    /// Print the cells and what would be done with each, and stop.
    #[arg(long)]
    pub dry_run: bool,
    /// Where cells train: `local` processes, or tasks on a `ray` cluster.
    #[arg(long, value_enum, default_value_t = Engine::Local)]
    pub engine: Engine,
    /// The Ray cluster (`HOST:PORT` of its head, or `auto` on a cluster node).
    #[arg(long, required_if_eq("engine", "ray"))]
    pub address: Option<String>,
    /// The Python with the `ray` package that drives the Ray engine
    /// (default: $IMITATE_PYTHON, else python3).
    #[arg(long)]
    pub python: Option<PathBuf>,
}

/// Where a sweep's cells train.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Engine {
    /// Child processes of this one (`--jobs` at once).
    Local,
    /// One task per cell on a Ray cluster (`--address`): the binary, the MuJoCo
    /// library and the demonstrations travel to the workers, each run
    /// directory comes back; a cell that was interrupted starts over there.
    Ray,
}

/// One cell's state in `sweep.json`.
#[derive(Clone, Debug, Serialize)]
struct CellStatus {
    status: &'static str,
    attempts: usize,
    seconds: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<String>,
}

/// The arguments of `imitate train` for a cell (fresh or resumed).
fn train_args(c: &Cell) -> Vec<String> {
    if c.can_resume() {
        return vec![
            "train".into(),
            "--resume".into(),
            c.dir.display().to_string(),
            "-q".into(),
        ];
    }
    fresh_train_args(c)
}

/// The arguments of `imitate train` that start a cell from the beginning.
fn fresh_train_args(c: &Cell) -> Vec<String> {
    let mut a: Vec<String> = [
        "train",
        "--env",
        &c.env,
        "--algo",
        &c.algo,
        "--seed",
        &c.seed.to_string(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    a.extend(["--demos".into(), c.demos.display().to_string()]);
    a.extend([
        "--out".into(),
        c.dir.display().to_string(),
        "--force".into(),
        "-q".into(),
        "--no-progress".into(),
    ]);
    if let Some(n) = c.env_steps {
        a.extend(["--env-steps".into(), n.to_string()]);
    }
    for (k, v) in &c.env_params {
        a.extend(["--env-param".into(), format!("{k}={v}")]);
    }
    for (k, v) in &c.set {
        a.extend(["--set".into(), format!("{k}={v}")]);
    }
    a
}

/// The arguments of `imitate demos` for a cell's demonstration file.
fn demo_args(c: &Cell) -> Vec<String> {
    let mut a: Vec<String> = vec!["demos".into(), "--env".into(), c.env.clone()];
    for (k, v) in &c.env_params {
        a.extend(["--env-param".into(), format!("{k}={v}")]);
    }
    a.extend(c.demo_params.args());
    a.extend([
        "--out".into(),
        c.demos.display().to_string(),
        "-q".into(),
        "--no-progress".into(),
    ]);
    a
}

/// The last lines of a log, for a report.
fn tail(log: &Path) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    lines[lines.len().saturating_sub(4)..].join(" | ")
}

/// Runs `args` of this binary with its output in `log`; returns the child.
fn spawn(args: &[String], log: &Path) -> Result<Child> {
    if let Some(d) = log.parent() {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    let f = std::fs::File::create(log).with_context(|| format!("creating {}", log.display()))?;
    let exe = std::env::current_exe().context("locating the imitate binary")?;
    // The child holds the read end of a pipe whose write end lives in the
    // returned `Child`: it exits when this process dies (see `main`).
    Command::new(exe)
        .args(args)
        .env(crate::EXIT_WITH_PARENT, "1")
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(f)
        .spawn()
        .context("starting a cell")
}

/// Whether process `pid` is alive on this machine; `None` where that cannot
/// be told (no `/proc`).
fn process_alive(pid: u64) -> Option<bool> {
    Path::new("/proc/self")
        .exists()
        .then(|| Path::new("/proc").join(pid.to_string()).exists())
}

/// Writes `sweep.json`: this run's cells over the records already there, so
/// a run of a part (`--cells`) keeps the other cells' records, and a cell
/// found done keeps the attempts and seconds of the run that trained it.
/// A running cell records the sweep's process id, so that a later sweep can
/// mark it `interrupted` once that process is gone (a session that ended, a
/// kill) instead of leaving it `running` for ever.
fn write_status(dir: &Path, name: &str, status: &BTreeMap<String, CellStatus>) -> Result<()> {
    let path = dir.join("sweep.json");
    let mut cells: serde_json::Map<String, serde_json::Value> = std::fs::read_to_string(&path)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v.get("cells").and_then(|c| c.as_object()).cloned())
        .unwrap_or_default();
    // This run's own cells are overwritten below.
    for old in cells.values_mut() {
        let running = old.get("status").and_then(|v| v.as_str()) == Some("running");
        let pid = old.get("pid").and_then(|v| v.as_u64());
        if running && pid.is_some_and(|p| process_alive(p) == Some(false)) {
            old["status"] = "interrupted".into();
        }
    }
    for (id, s) in status {
        let was_done = cells
            .get(id)
            .is_some_and(|old| old.get("status").and_then(|v| v.as_str()) == Some("done"));
        if s.status == "done" && s.attempts == 0 && was_done {
            continue;
        }
        let mut v = serde_json::to_value(s)?;
        if s.status == "running" {
            v["pid"] = std::process::id().into();
        }
        cells.insert(id.clone(), v);
    }
    let v = serde_json::json!({ "sweep": name, "cells": cells });
    imitate::files::write_atomic(&path, serde_json::to_string_pretty(&v)?.as_bytes())?;
    Ok(())
}

pub fn run(a: Args, ui: &Ui) -> Result<()> {
    let spec = SweepSpec::load(&a.spec)?;
    anyhow::ensure!(a.jobs >= 1, "--jobs must be at least 1");
    let dir = a
        .dir
        .clone()
        .unwrap_or_else(|| PathBuf::from("experiments/results").join(&spec.name));
    let mut cells = spec.cells(&dir);
    super::select_cells(&mut cells, &a.only, &a.spec)?;
    if a.dry_run {
        for c in &cells {
            let what = if c.is_done() {
                "done"
            } else if c.can_resume() {
                "resume"
            } else {
                "train"
            };
            crate::ui::stdout(&format!("{what:<7}{}\n", c.id()))?;
        }
        return Ok(());
    }
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    imitate::files::write_atomic(
        &dir.join("spec.toml"),
        toml::to_string_pretty(&spec)?.as_bytes(),
    )?;
    let logs = dir.join("logs");
    let mut status: BTreeMap<String, CellStatus> = BTreeMap::new();

    // Demonstrations, once per file.
    let mut bad_demos: BTreeMap<PathBuf, String> = BTreeMap::new();
    let mut files: Vec<&Cell> = Vec::new();
    for c in &cells {
        if !c.is_done() && !c.demos.exists() && !files.iter().any(|f| f.demos == c.demos) {
            files.push(c);
        }
    }
    // `--jobs` files at once: each build is one process on one core.
    for batch in files.chunks(a.jobs) {
        let mut building = Vec::new();
        for c in batch {
            let log = logs.join(format!(
                "demos-{}.log",
                c.demos.file_stem().unwrap_or_default().to_string_lossy()
            ));
            ui.info(format!("building {} ({})", c.demos.display(), c.env));
            let mut child = spawn(&demo_args(c), &log)?;
            // `wait` would close the child's stdin first, which tells it we died.
            let pipe = child.stdin.take();
            building.push((c, log, child, pipe));
        }
        for (c, log, mut child, pipe) in building {
            let ok = child.wait()?.success();
            drop(pipe);
            if !ok {
                bad_demos.insert(c.demos.clone(), tail(&log));
            }
        }
    }

    let total = cells.len();
    let mut pending: Vec<(usize, usize)> = Vec::new(); // (cell, attempts so far)
    for (i, c) in cells.iter().enumerate() {
        let id = c.id();
        if c.is_done() {
            status.insert(
                id,
                CellStatus {
                    status: "done",
                    attempts: 0,
                    seconds: 0.0,
                    error: None,
                },
            );
        } else if let Some(e) = bad_demos.get(&c.demos) {
            status.insert(
                id,
                CellStatus {
                    status: "failed",
                    attempts: 0,
                    seconds: 0.0,
                    error: Some(format!("demonstrations: {e}")),
                },
            );
        } else {
            pending.push((i, 0));
        }
    }
    let skipped = status.values().filter(|s| s.status == "done").count();
    let how = match a.engine {
        Engine::Local => format!("{} jobs", a.jobs),
        Engine::Ray => "on Ray".to_string(),
    };
    ui.info(format!(
        "sweep {}: {}, {skipped} already done, {} to run, {how} -> {}",
        spec.name,
        super::count(total, "cell"),
        pending.len(),
        dir.display()
    ));
    write_status(&dir, &spec.name, &status)?;
    match a.engine {
        Engine::Local => run_local(&a, &spec.name, &dir, &cells, pending, &mut status, ui)?,
        Engine::Ray => run_ray(&a, &spec.name, &dir, &cells, pending, &mut status, ui)?,
    }
    let failed: Vec<String> = status
        .iter()
        .filter(|(_, s)| s.status == "failed")
        .map(|(id, s)| format!("{id}: {}", s.error.clone().unwrap_or_default()))
        .collect();
    if !failed.is_empty() {
        anyhow::bail!(
            "{} of {} failed (details in {}):\n{}",
            failed.len(),
            super::count(total, "cell"),
            dir.join("sweep.json").display(),
            failed.join("\n")
        );
    }
    ui.info(format!(
        "sweep {}: {} done in {}",
        spec.name,
        if total == 1 {
            "the cell".to_string()
        } else {
            format!("all {total} cells")
        },
        dir.display()
    ));
    Ok(())
}

/// Trains the pending cells as child processes, `--jobs` at once.
fn run_local(
    a: &Args,
    name: &str,
    dir: &Path,
    cells: &[Cell],
    mut pending: Vec<(usize, usize)>,
    status: &mut BTreeMap<String, CellStatus>,
    ui: &Ui,
) -> Result<()> {
    let logs = dir.join("logs");
    let log_of = |id: &str| logs.join(format!("{}.log", id.replace('/', "_")));
    pending.reverse(); // pop() takes them in grid order
    let mut running: Vec<(usize, usize, Child, Instant)> = Vec::new();
    let (start, mut last_report) = (Instant::now(), Instant::now());
    let mut durations: Vec<f64> = Vec::new();
    while !pending.is_empty() || !running.is_empty() {
        while running.len() < a.jobs {
            let Some((i, attempts)) = pending.pop() else {
                break;
            };
            let c = &cells[i];
            let child = match spawn(&train_args(c), &log_of(&c.id())) {
                Ok(child) => child,
                // Not starting is a failed attempt of this cell, not the end of the sweep.
                Err(e) if attempts < a.retries => {
                    ui.info(format!("{}: {e:#}; retrying", c.id()));
                    pending.push((i, attempts + 1));
                    std::thread::sleep(Duration::from_millis(500));
                    continue;
                }
                Err(e) => {
                    let error = Some(format!("{e:#}"));
                    let st = CellStatus {
                        status: "failed",
                        attempts: attempts + 1,
                        seconds: 0.0,
                        error,
                    };
                    status.insert(c.id(), st);
                    write_status(dir, name, status)?;
                    continue;
                }
            };
            status.insert(
                c.id(),
                CellStatus {
                    status: "running",
                    attempts: attempts + 1,
                    seconds: 0.0,
                    error: None,
                },
            );
            running.push((i, attempts + 1, child, Instant::now()));
            write_status(dir, name, status)?;
        }
        std::thread::sleep(Duration::from_millis(50));
        let mut k = 0;
        while k < running.len() {
            let Some(exit) = running[k].2.try_wait()? else {
                k += 1;
                continue;
            };
            let (i, attempts, _, t0) = running.swap_remove(k);
            let c = &cells[i];
            let secs = t0.elapsed().as_secs_f64();
            if exit.success() && c.is_done() {
                durations.push(secs);
                status.insert(
                    c.id(),
                    CellStatus {
                        status: "done",
                        attempts,
                        seconds: secs,
                        error: None,
                    },
                );
            } else if attempts <= a.retries {
                ui.info(format!(
                    "{} failed (attempt {attempts}): {}; retrying",
                    c.id(),
                    tail(&log_of(&c.id()))
                ));
                pending.push((i, attempts));
            } else {
                let e = tail(&log_of(&c.id()));
                ui.info(format!("{} failed after {attempts} attempts: {e}", c.id()));
                status.insert(
                    c.id(),
                    CellStatus {
                        status: "failed",
                        attempts,
                        seconds: secs,
                        error: Some(e),
                    },
                );
            }
            write_status(dir, name, status)?;
        }
        if last_report.elapsed() > Duration::from_secs(10)
            || (pending.is_empty() && running.is_empty())
        {
            last_report = Instant::now();
            let left = (running.len(), pending.len());
            let under_way: Vec<_> = (running.iter())
                .map(|r| cell_progress(&cells[r.0].dir))
                .collect();
            let eta = eta_seconds(&durations, &under_way, pending.len(), a.jobs);
            ui.info(progress_line(status, left, eta, start));
        }
    }
    Ok(())
}

/// How far a running cell is, from its run directory: `(env steps done,
/// env steps in all, seconds of training)`; `None` before its first iteration.
fn cell_progress(dir: &Path) -> Option<(f64, f64, f64)> {
    let config: toml::Table = std::fs::read_to_string(dir.join("config.toml"))
        .ok()?
        .parse()
        .ok()?;
    let total = config.get("total_env_steps")?.as_integer()? as f64;
    let metrics = std::fs::read_to_string(dir.join("metrics.csv")).ok()?;
    let mut lines = metrics.lines();
    let header: Vec<&str> = lines.next()?.split(',').collect();
    let last: Vec<&str> = lines.last()?.split(',').collect();
    let col = |name: &str| -> Option<f64> {
        let i = header.iter().position(|h| *h == name)?;
        last.get(i)?.parse().ok()
    };
    Some((col("env_steps")?, total, col("wall_s")?))
}

/// Seconds until a sweep ends with `parallel` cells at once: the finished
/// cells' mean `durations` for each pending cell, and for each running one
/// what its own pace leaves (`under_way`, from [`cell_progress`]). Before any
/// cell has finished, the running cells' paces stand in for the mean.
fn eta_seconds(
    durations: &[f64],
    under_way: &[Option<(f64, f64, f64)>],
    pending: usize,
    parallel: usize,
) -> Option<f64> {
    // (seconds left, seconds in all) of each running cell with a pace
    let paced: Vec<(f64, f64)> = (under_way.iter().flatten())
        .filter(|(done, _, secs)| *done > 0.0 && *secs > 0.0)
        .map(|&(done, total, secs)| {
            let per_step = secs / done;
            (((total - done) * per_step).max(0.0), total * per_step)
        })
        .collect();
    let mean = |v: &mut dyn Iterator<Item = f64>| {
        let (n, sum) = v.fold((0usize, 0.0), |(n, s), x| (n + 1, s + x));
        (n > 0).then(|| sum / n as f64)
    };
    let per_cell =
        mean(&mut durations.iter().copied()).or_else(|| mean(&mut paced.iter().map(|p| p.1)))?;
    let unpaced = under_way.len() - paced.len();
    let left: f64 = paced.iter().map(|p| p.0).sum::<f64>() + (unpaced + pending) as f64 * per_cell;
    Some(left / parallel.max(1) as f64)
}

/// `[time] done, running, failed, pending; ETA` of a sweep; `left` is
/// (running, pending).
fn progress_line(
    status: &BTreeMap<String, CellStatus>,
    left: (usize, usize),
    eta: Option<f64>,
    start: Instant,
) -> String {
    let count = |s: &str| status.values().filter(|c| c.status == s).count();
    let eta = eta.map_or("ETA unknown".to_string(), |s| format!("ETA {s:.0}s"));
    format!(
        "[{:.0}s] {} done, {} running, {} failed, {} pending; {eta}",
        start.elapsed().as_secs_f64(),
        count("done"),
        left.0,
        count("failed"),
        left.1
    )
}

/// One event line of the Ray driver.
#[derive(serde::Deserialize)]
struct RayEvent {
    id: String,
    event: String,
    attempt: usize,
    #[serde(default)]
    seconds: f64,
    #[serde(default)]
    error: Option<String>,
}

/// Trains the pending cells as tasks on a Ray cluster through the driver
/// compiled into this binary (`ray_driver.py`), which reports each cell's
/// start, end or failure as a JSON line.
fn run_ray(
    a: &Args,
    name: &str,
    dir: &Path,
    cells: &[Cell],
    pending: Vec<(usize, usize)>,
    status: &mut BTreeMap<String, CellStatus>,
    ui: &Ui,
) -> Result<()> {
    use std::io::BufRead;
    if pending.is_empty() {
        return Ok(());
    }
    let address = a
        .address
        .as_deref()
        .context("--engine ray needs --address")?;
    let driver = dir.join("ray_driver.py");
    imitate::files::write_atomic(&driver, include_str!("ray_driver.py").as_bytes())?;
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let list: Vec<serde_json::Value> = pending
        .iter()
        .map(|&(i, _)| {
            let c = &cells[i];
            serde_json::json!({
                "id": c.id(),
                "args": fresh_train_args(c),
                "dir": c.dir.display().to_string(),
                "demos": c.demos.display().to_string(),
                "demos_abs": abs(&c.demos).display().to_string(),
            })
        })
        .collect();
    let cells_file = dir.join("ray-cells.json");
    imitate::files::write_atomic(&cells_file, serde_json::to_string_pretty(&list)?.as_bytes())?;
    let python = a
        .python
        .clone()
        .or_else(|| std::env::var_os("IMITATE_PYTHON").map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from("python3"));
    let exe = std::env::current_exe().context("locating the imitate binary")?;
    let log = dir.join("logs").join("ray-driver.log");
    std::fs::create_dir_all(dir.join("logs"))?;
    let mut cmd = Command::new(&python);
    cmd.arg(&driver)
        .args(["--address", address, "--retries", &a.retries.to_string()])
        .arg("--binary")
        .arg(&exe)
        .arg("--cells")
        .arg(&cells_file)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(&log)?);
    if let Some(lib) = option_env!("MUJOCO_DYNAMIC_LINK_DIR") {
        cmd.arg("--lib-dir").arg(lib);
    }
    ui.info(format!(
        "Ray engine: {} cells to the cluster at {address} (driver: {} {})",
        list.len(),
        python.display(),
        driver.display()
    ));
    let mut child = cmd
        .spawn()
        .with_context(|| format!("starting the Ray driver with {}", python.display()))?;
    let out = child.stdout.take().context("the driver's output")?;
    let (start, mut durations) = (Instant::now(), Vec::new());
    let mut running = 0usize;
    let mut left = list.len();
    for line in std::io::BufReader::new(out).lines() {
        let line = line?;
        let Ok(e) = serde_json::from_str::<RayEvent>(&line) else {
            continue;
        };
        let (st, err) = match e.event.as_str() {
            "start" => {
                running += 1;
                ("running", None)
            }
            "retry" => {
                running -= 1;
                ui.info(format!(
                    "{} failed (attempt {}): {}; retrying",
                    e.id,
                    e.attempt,
                    e.error.clone().unwrap_or_default()
                ));
                ("running", e.error)
            }
            "done" => {
                (running, left) = (running - 1, left - 1);
                durations.push(e.seconds);
                ("done", None)
            }
            _ => {
                (running, left) = (running - 1, left - 1);
                ui.info(format!(
                    "{} failed after {} attempts: {}",
                    e.id,
                    e.attempt,
                    e.error.clone().unwrap_or_default()
                ));
                ("failed", e.error)
            }
        };
        status.insert(
            e.id.clone(),
            CellStatus {
                status: st,
                attempts: e.attempt,
                seconds: e.seconds,
                error: err.filter(|_| st == "failed"),
            },
        );
        write_status(dir, name, status)?;
        if st != "running" {
            let queued = left.saturating_sub(running);
            // the cells run on the cluster: no pace to read here
            let eta = eta_seconds(&durations, &[], running + queued, running.max(1));
            ui.info(progress_line(status, (running, queued), eta, start));
        }
    }
    let exit = child.wait()?;
    // A cell the driver never finished (it stopped, or the cluster went away) is failed, not dropped.
    let why = format!(
        "the Ray driver exited ({exit}) before this cell finished: {}",
        tail(&log)
    );
    for &(i, attempts) in &pending {
        let c = &cells[i];
        let unfinished = status.get(&c.id()).is_none_or(|s| s.status == "running");
        if unfinished {
            status.insert(
                c.id(),
                CellStatus {
                    status: "failed",
                    attempts,
                    seconds: 0.0,
                    error: Some(why.clone()),
                },
            );
        }
    }
    write_status(dir, name, status)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Before a cell finishes, the running cells' paces give the ETA; after,
    /// the finished cells' mean stands for each pending one.
    #[test]
    fn the_eta_follows_the_running_cells_pace() {
        assert_eq!(eta_seconds(&[], &[None, None], 3, 2), None);
        // one cell 1/4 through in 100 s (400 s in all), one not started
        let running = [Some((250.0, 1000.0, 100.0)), None];
        // 300 s left for it, 400 s for the other and for each of 2 pending, 2 at once
        assert_eq!(
            eta_seconds(&[], &running, 2, 2),
            Some((300.0 + 3.0 * 400.0) / 2.0)
        );
        assert_eq!(
            eta_seconds(&[200.0], &running, 2, 2),
            Some((300.0 + 3.0 * 200.0) / 2.0)
        );
        assert_eq!(eta_seconds(&[200.0], &[], 0, 2), Some(0.0));
    }

    /// A run directory's pace is read from its config and last metrics row.
    #[test]
    fn a_cells_progress_is_read_from_its_files() {
        let dir = std::env::temp_dir().join(format!("imitate-eta-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(cell_progress(&dir), None);
        std::fs::write(
            dir.join("config.toml"),
            "algo = \"gail\"\ntotal_env_steps = 2000\n",
        )
        .unwrap();
        std::fs::write(
            dir.join("metrics.csv"),
            "iteration,env_steps,wall_s,x\n1,500,2.5,0\n2,1000,5.0,\n",
        )
        .unwrap();
        assert_eq!(cell_progress(&dir), Some((1000.0, 2000.0, 5.0)));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
