//! Run directories (everything a training run leaves on disk) and strict
//! settings trees ([`overrides`]).
//!
//! ```text
//! RUN_DIR/
//!   config.toml          the full configuration of the run
//!   env_spec.json        the env's id, sizes and parameters
//!   metrics.csv          one row per logged iteration (header = metric names)
//!   checkpoints/*.safetensors
//!   summary.json         final metrics and timings
//! ```

pub mod overrides;

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::{Error, Result};

/// Refuses to replace `path` unless `force`: the one "exists; pass --force" check.
pub fn ensure_free(path: &Path, force: bool) -> Result<()> {
    if path.exists() && !force {
        Err(Error::Exists(path.to_path_buf()))
    } else {
        Ok(())
    }
}

/// Refuses a non-empty directory `dir` unless `force`: a run never lands
/// among someone's files uninvited.
pub fn ensure_free_dir(dir: &Path, force: bool) -> Result<()> {
    let non_empty = dir.exists() && std::fs::read_dir(dir).map_or(true, |mut d| d.next().is_some());
    if non_empty && !force {
        Err(Error::Exists(dir.to_path_buf()))
    } else {
        Ok(())
    }
}

/// The files a run writes at its top level; `--force` replaces exactly these.
pub const RUN_FILES: &[&str] = &[
    "config.toml",
    "metrics.csv",
    "summary.json",
    "eval.json",
    "eval_rollouts.npz",
    "trajectories.png",
    "curves.png",
    "demos.npz",
    "env_spec.json",
];

/// Whether `name` in `checkpoints/` is one a run writes: `final`, `classifier`,
/// `iterNNNNN` or `resume` (`.safetensors`).
pub fn is_run_checkpoint(name: &str) -> bool {
    let Some(stem) = name.strip_suffix(".safetensors") else {
        return false;
    };
    matches!(stem, "final" | "classifier" | "resume")
        || stem
            .strip_prefix("iter")
            .is_some_and(|d| d.len() == 5 && d.bytes().all(|b| b.is_ascii_digit()))
}

/// An open run directory.
pub struct RunDir {
    root: PathBuf,
    metrics: Option<(File, Vec<String>)>,
}

impl RunDir {
    /// Creates `root`. An existing, non-empty directory is refused unless
    /// `overwrite`, in which case the files an earlier run wrote ([`RUN_FILES`],
    /// its checkpoints) are removed first; anything else stays.
    pub fn create(root: &Path, overwrite: bool) -> Result<Self> {
        if root.exists() {
            let non_empty = std::fs::read_dir(root)
                .map_err(|e| Error::io(root, e))?
                .next()
                .is_some();
            if non_empty && !overwrite {
                return Err(Error::Exists(root.to_path_buf()));
            }
            let remove = |p: PathBuf| -> Result<()> {
                if p.is_file() {
                    std::fs::remove_file(&p).map_err(|e| Error::io(&p, e))?;
                }
                Ok(())
            };
            for f in RUN_FILES {
                remove(root.join(f))?;
            }
            let ck = root.join("checkpoints");
            if ck.is_dir() {
                for e in std::fs::read_dir(&ck).map_err(|e| Error::io(&ck, e))? {
                    let e = e.map_err(|e| Error::io(&ck, e))?;
                    if is_run_checkpoint(&e.file_name().to_string_lossy()) {
                        remove(e.path())?;
                    }
                }
            }
        }
        std::fs::create_dir_all(root.join("checkpoints")).map_err(|e| Error::io(root, e))?;
        Ok(RunDir {
            root: root.to_path_buf(),
            metrics: None,
        })
    }

    /// Opens an existing run directory for reading.
    pub fn open(root: &Path) -> Result<Self> {
        if !root.join("config.toml").exists() {
            return Err(Error::format(root, "not a run directory (no config.toml)"));
        }
        Ok(RunDir {
            root: root.to_path_buf(),
            metrics: None,
        })
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.root
    }
    /// Path of a checkpoint file.
    pub fn checkpoint(&self, name: &str) -> PathBuf {
        self.root
            .join("checkpoints")
            .join(format!("{name}.safetensors"))
    }

    /// Writes `config.toml`.
    pub fn write_config<T: Serialize>(&self, config: &T) -> Result<()> {
        let p = self.root.join("config.toml");
        let s = toml::to_string_pretty(config).map_err(|e| Error::format(&p, e.to_string()))?;
        crate::files::write_atomic(&p, s.as_bytes())
    }

    /// Writes `env_spec.json`: the env's sizes, so that a run on an env the
    /// registry does not know (a Python env) can still be loaded.
    pub fn write_spec<T: Serialize>(&self, spec: &T) -> Result<()> {
        let p = self.root.join("env_spec.json");
        let s = serde_json::to_string_pretty(spec).map_err(|e| Error::format(&p, e.to_string()))?;
        crate::files::write_atomic(&p, s.as_bytes())
    }

    /// Reads `env_spec.json` (`None`: the run predates that file).
    pub fn read_spec<T: serde::de::DeserializeOwned>(&self) -> Result<Option<T>> {
        let p = self.root.join("env_spec.json");
        if !p.exists() {
            return Ok(None);
        }
        let s = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
        serde_json::from_str(&s)
            .map(Some)
            .map_err(|e| Error::format(&p, e.to_string()))
    }

    /// The text of `config.toml` and its path.
    pub fn config_text(&self) -> Result<(String, PathBuf)> {
        let p = self.root.join("config.toml");
        let s = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
        Ok((s, p))
    }

    /// Appends one metrics row; the first row fixes the columns. Each row is
    /// one write, so a kill leaves whole rows (and [`RunDir::resume_metrics`]
    /// cuts a file back to the rows a checkpoint covers).
    pub fn log(&mut self, row: &[(&str, f64)]) -> Result<()> {
        let p = self.root.join("metrics.csv");
        if self.metrics.is_none() {
            let mut f = File::create(&p).map_err(|e| Error::io(&p, e))?;
            let names: Vec<String> = row.iter().map(|(k, _)| k.to_string()).collect();
            f.write_all(format!("{}\n", names.join(",")).as_bytes())
                .map_err(|e| Error::io(&p, e))?;
            self.metrics = Some((f, names));
        }
        let (f, names) = self.metrics.as_mut().expect("opened above");
        if row.len() != names.len() || row.iter().zip(names.iter()).any(|((k, _), n)| k != n) {
            return Err(Error::format(
                &p,
                "metrics row has different columns from the header",
            ));
        }
        let line: Vec<String> = row.iter().map(|(_, v)| format!("{v}")).collect();
        f.write_all(format!("{}\n", line.join(",")).as_bytes())
            .map_err(|e| Error::io(&p, e))
    }

    /// Reopens `metrics.csv` for appending after its header and first `rows`
    /// rows, dropping whatever an interrupted run wrote after them.
    pub fn resume_metrics(&mut self, rows: usize) -> Result<()> {
        let p = self.root.join("metrics.csv");
        let text = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
        let mut lines = text.split_inclusive('\n').filter(|l| l.ends_with('\n'));
        let header = lines
            .next()
            .ok_or_else(|| Error::format(&p, "no header line"))?;
        let kept: Vec<&str> = lines.take(rows).collect();
        if kept.len() < rows {
            return Err(Error::format(
                &p,
                format!(
                    "has {} whole rows; the checkpoint covers {rows}",
                    kept.len()
                ),
            ));
        }
        let body = format!("{header}{}", kept.concat());
        crate::files::write_atomic(&p, body.as_bytes())?;
        let f = std::fs::OpenOptions::new()
            .append(true)
            .open(&p)
            .map_err(|e| Error::io(&p, e))?;
        let names = header.trim_end().split(',').map(str::to_string).collect();
        self.metrics = Some((f, names));
        Ok(())
    }

    /// Writes `summary.json`.
    pub fn write_summary<T: Serialize>(&self, summary: &T) -> Result<()> {
        let p = self.root.join("summary.json");
        let s =
            serde_json::to_string_pretty(summary).map_err(|e| Error::format(&p, e.to_string()))?;
        crate::files::write_atomic(&p, s.as_bytes())
    }
}

/// Reads a metrics CSV into `(header, rows)`.
pub fn read_metrics(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>)> {
    let s = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut lines = s.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            l.split(',')
                .map(|x| x.parse::<f64>().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    Ok((header, rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_dir_refuses_to_overwrite_and_logs_csv() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("run");
        let mut rd = RunDir::create(&root, false).unwrap();
        rd.write_config(&serde_json::json!({"a": 1})).unwrap();
        rd.log(&[("it", 0.0), ("x", 1.5)]).unwrap();
        rd.log(&[("it", 1.0), ("x", 2.5)]).unwrap();
        assert!(rd.log(&[("it", 2.0)]).is_err());
        drop(rd);
        let (h, rows) = read_metrics(&root.join("metrics.csv")).unwrap();
        assert_eq!(h, vec!["it", "x"]);
        assert_eq!(rows, vec![vec![0.0, 1.5], vec![1.0, 2.5]]);
        assert!(matches!(
            RunDir::create(&root, false),
            Err(Error::Exists(_))
        ));
        std::fs::write(root.join("notes.txt"), "mine").unwrap();
        RunDir::create(&root, true).unwrap();
        // a file the user put there survives --force
        assert!(root.join("notes.txt").exists());
        assert!(!root.join("metrics.csv").exists());
    }
}
