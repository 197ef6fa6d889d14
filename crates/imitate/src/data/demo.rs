//! Transition sets and the demonstration file.
//!
//! # File format (`.npz`, `format_version` 1)
//! | key | dtype | shape | meaning |
//! |---|---|---|---|
//! | `obs` | f32 | `[N, obs_dim]` | state `s_t` |
//! | `actions` | f32 | `[N, act_dim]` | action `a_t` in `[-1, 1]` |
//! | `next_obs` | f32 | `[N, obs_dim]` | state `s_{t+1}` |
//! | `episode` | i64 | `[N]` | episode id (rows of one episode are consecutive) |
//! | `done` | bool | `[N]` | the episode ends after this row |
//! | `label` | i64 | `[N]` | mode label the learner may use, `-1` = unlabeled |
//! | `mode` | i64 | `[N]` | ground-truth mode (for the evaluation classifier only), `-1` = unknown |
//! | `split` | u8 | `[N]` | 0 unlabeled training set, 1 labeled set, 2 held back (balanced remainder, classifier only) |
//! | `env_id` | str | `()` | environment registry name |
//! | `env_params` | str | `()` | the environment's parameters as JSON |
//! | `info` | str | `()` | how the set was built (JSON; informational) |
//! | `num_modes` | i64 | `[1]` | number of behaviour modes `K` of the env |
//! | `format_version` | i64 | `[1]` | 1 |
//!
//! In Python: `d = numpy.load("demos.npz"); d["obs"][d["split"] == 0]`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::npz::{read_npz, write_npz, Array, ArrayData};
use crate::env::EnvSpec;
use crate::error::{check_finite, Error, Result};

/// Which part of a demonstration file a row belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Split {
    /// The (imbalanced) unlabeled training set.
    Unlabeled = 0,
    /// The small balanced labeled set.
    Labeled = 1,
    /// Expert data not shown to the learner; with the rest it forms the
    /// balanced set the evaluation classifier is trained on.
    HeldBack = 2,
}

/// Row-aligned transitions; every constructor checks the shapes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Transitions {
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// `[N, obs_dim]`
    pub obs: Vec<f32>,
    /// `[N, act_dim]`
    pub actions: Vec<f32>,
    /// `[N, obs_dim]`
    pub next_obs: Vec<f32>,
    /// `[N]`
    pub episode: Vec<i64>,
    /// `[N]`
    pub done: Vec<bool>,
    /// `[N]`, -1 = unlabeled
    pub label: Vec<i64>,
    /// `[N]`, -1 = unknown
    pub mode: Vec<i64>,
    /// `[N]`, see [`Split`]
    pub split: Vec<u8>,
}

impl Transitions {
    /// Empty set of the given widths.
    pub fn new(obs_dim: usize, act_dim: usize) -> Self {
        Transitions {
            obs_dim,
            act_dim,
            ..Default::default()
        }
    }
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.episode.len()
    }
    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Appends one row.
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        obs: &[f32],
        action: &[f32],
        next_obs: &[f32],
        episode: i64,
        done: bool,
        label: i64,
        mode: i64,
        split: Split,
    ) {
        assert!(
            obs.len() == self.obs_dim
                && next_obs.len() == self.obs_dim
                && action.len() == self.act_dim
        );
        self.obs.extend_from_slice(obs);
        self.actions.extend_from_slice(action);
        self.next_obs.extend_from_slice(next_obs);
        self.episode.push(episode);
        self.done.push(done);
        self.label.push(label);
        self.mode.push(mode);
        self.split.push(split as u8);
    }

    /// Appends all rows of `other` (same widths).
    pub fn extend(&mut self, other: &Transitions) {
        assert!(other.obs_dim == self.obs_dim && other.act_dim == self.act_dim);
        self.obs.extend_from_slice(&other.obs);
        self.actions.extend_from_slice(&other.actions);
        self.next_obs.extend_from_slice(&other.next_obs);
        self.episode.extend_from_slice(&other.episode);
        self.done.extend_from_slice(&other.done);
        self.label.extend_from_slice(&other.label);
        self.mode.extend_from_slice(&other.mode);
        self.split.extend_from_slice(&other.split);
    }

    /// The rows at `idx`, in that order.
    pub fn select(&self, idx: &[usize]) -> Transitions {
        let mut out = Transitions::new(self.obs_dim, self.act_dim);
        let (d, a) = (self.obs_dim, self.act_dim);
        for &i in idx {
            out.obs.extend_from_slice(&self.obs[i * d..(i + 1) * d]);
            out.actions
                .extend_from_slice(&self.actions[i * a..(i + 1) * a]);
            out.next_obs
                .extend_from_slice(&self.next_obs[i * d..(i + 1) * d]);
            out.episode.push(self.episode[i]);
            out.done.push(self.done[i]);
            out.label.push(self.label[i]);
            out.mode.push(self.mode[i]);
            out.split.push(self.split[i]);
        }
        out
    }

    /// Rows belonging to `split`.
    pub fn of_split(&self, split: Split) -> Transitions {
        let idx: Vec<usize> = (0..self.len())
            .filter(|&i| self.split[i] == split as u8)
            .collect();
        self.select(&idx)
    }

    /// Checks the invariants: row counts, finite values, labels and modes in
    /// `-1..num_modes`, known split codes.
    pub fn validate(&self, num_modes: usize) -> std::result::Result<(), String> {
        let n = self.len();
        let checks = [
            ("obs", self.obs.len(), n * self.obs_dim),
            ("actions", self.actions.len(), n * self.act_dim),
            ("next_obs", self.next_obs.len(), n * self.obs_dim),
            ("done", self.done.len(), n),
            ("label", self.label.len(), n),
            ("mode", self.mode.len(), n),
            ("split", self.split.len(), n),
        ];
        for (what, got, want) in checks {
            if got != want {
                return Err(format!("`{what}` has {got} values, expected {want}"));
            }
        }
        for (what, xs) in [
            ("obs", &self.obs),
            ("actions", &self.actions),
            ("next_obs", &self.next_obs),
        ] {
            check_finite(what, xs).map_err(|e| e.to_string())?;
        }
        let k = num_modes as i64;
        if let Some(l) = self.label.iter().find(|&&l| l < -1 || l >= k) {
            return Err(format!("label {l} outside -1..{k}"));
        }
        if let Some(m) = self.mode.iter().find(|&&m| m < -1 || m >= k) {
            return Err(format!("mode {m} outside -1..{k}"));
        }
        if let Some(s) = self.split.iter().find(|&&s| s > 2) {
            return Err(format!("unknown split code {s}"));
        }
        Ok(())
    }
}

/// A demonstration file in memory: transitions plus the env they came from.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoSet {
    /// Environment registry name.
    pub env_id: String,
    /// Environment parameters (JSON).
    pub env_params: serde_json::Value,
    /// Number of behaviour modes of the env.
    pub num_modes: usize,
    /// All rows.
    pub data: Transitions,
    /// How the set was built (JSON, informational).
    pub info: serde_json::Value,
    /// The file it was read from (`None`: built in memory); errors about the
    /// data name it.
    pub source: Option<PathBuf>,
}

impl DemoSet {
    /// The same env, info and source with no rows: a base for a subset.
    pub fn clone_meta(&self) -> DemoSet {
        DemoSet {
            env_id: self.env_id.clone(),
            env_params: self.env_params.clone(),
            num_modes: self.num_modes,
            data: Transitions::new(self.data.obs_dim, self.data.act_dim),
            info: self.info.clone(),
            source: self.source.clone(),
        }
    }
}

fn take(arrays: &mut BTreeMap<String, Array>, key: &str, path: &Path) -> Result<Array> {
    arrays.remove(key).ok_or_else(|| {
        Error::format(
            path,
            format!("missing key `{key}` (see the format table in imitate::data::demo)"),
        )
    })
}

fn f32s(a: Array, key: &str, width: usize, n: usize, path: &Path) -> Result<Vec<f32>> {
    let shape_ok = (width == 0 && a.shape == [n]) || a.shape == [n, width];
    match a.data {
        ArrayData::F32(v) if shape_ok => Ok(v),
        ArrayData::F32(_) => Err(Error::Shape {
            what: format!("{} key `{key}`", path.display()),
            expected: format!("[{n}, {width}]"),
            got: format!("{:?}", a.shape),
        }),
        _ => Err(Error::format(
            path,
            format!("`{key}` must be a float array"),
        )),
    }
}

fn i64s(a: Array, key: &str, n: usize, path: &Path) -> Result<Vec<i64>> {
    if a.shape != [n] {
        return Err(Error::Shape {
            what: format!("{} key `{key}`", path.display()),
            expected: format!("[{n}]"),
            got: format!("{:?}", a.shape),
        });
    }
    match a.data {
        ArrayData::I64(v) => Ok(v),
        ArrayData::U8(v) => Ok(v.into_iter().map(|x| x as i64).collect()),
        ArrayData::Bool(v) => Ok(v.into_iter().map(|x| x as i64).collect()),
        _ => Err(Error::format(
            path,
            format!("`{key}` must be an integer array"),
        )),
    }
}

fn string(a: Array, key: &str, path: &Path) -> Result<String> {
    match a.data {
        ArrayData::Str(s) => Ok(s),
        _ => Err(Error::format(path, format!("`{key}` must be a string"))),
    }
}

/// The `info` member: informational JSON, Null when absent or unreadable.
fn parse_info(a: Option<Array>, path: &Path) -> Result<serde_json::Value> {
    Ok(match a {
        Some(x) => {
            serde_json::from_str(&string(x, "info", path)?).unwrap_or(serde_json::Value::Null)
        }
        None => serde_json::Value::Null,
    })
}

impl DemoSet {
    /// How the file at `path` was built (its `info`; Null when it has none)
    /// without reading its rows.
    pub fn read_info(path: &Path) -> Result<serde_json::Value> {
        parse_info(super::npz::read_npz_member(path, "info")?, path)
    }

    /// Writes the file; refuses to replace an existing one unless `overwrite`.
    pub fn save(&self, path: &Path, overwrite: bool) -> Result<()> {
        if path.exists() && !overwrite {
            return Err(Error::Exists(path.to_path_buf()));
        }
        self.data
            .validate(self.num_modes)
            .map_err(|m| Error::format(path, m))?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let d = &self.data;
        let n = d.len();
        let mut m = BTreeMap::new();
        m.insert("obs".into(), Array::f32(vec![n, d.obs_dim], d.obs.clone()));
        m.insert(
            "actions".into(),
            Array::f32(vec![n, d.act_dim], d.actions.clone()),
        );
        m.insert(
            "next_obs".into(),
            Array::f32(vec![n, d.obs_dim], d.next_obs.clone()),
        );
        m.insert("episode".into(), Array::i64(d.episode.clone()));
        m.insert("done".into(), Array::bool(d.done.clone()));
        m.insert("label".into(), Array::i64(d.label.clone()));
        m.insert("mode".into(), Array::i64(d.mode.clone()));
        m.insert("split".into(), Array::u8(d.split.clone()));
        m.insert("env_id".into(), Array::string(self.env_id.clone()));
        m.insert(
            "env_params".into(),
            Array::string(self.env_params.to_string()),
        );
        m.insert("info".into(), Array::string(self.info.to_string()));
        m.insert("format_version".into(), Array::i64(vec![1]));
        m.insert("num_modes".into(), Array::i64(vec![self.num_modes as i64]));
        // Write to a temporary file first so a crash never leaves half a file.
        let tmp = path.with_extension("npz.partial");
        write_npz(&tmp, &m)?;
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
    }

    /// Reads and validates a file.
    pub fn load(path: &Path) -> Result<Self> {
        let mut a = read_npz(path)?;
        let version = i64s(
            take(&mut a, "format_version", path)?,
            "format_version",
            1,
            path,
        )?;
        if version != [1] {
            return Err(Error::format(
                path,
                format!("unsupported format_version {version:?} (this build reads 1)"),
            ));
        }
        let env_id = string(take(&mut a, "env_id", path)?, "env_id", path)?;
        let params_s = string(take(&mut a, "env_params", path)?, "env_params", path)?;
        let env_params = serde_json::from_str(&params_s)
            .map_err(|e| Error::format(path, format!("env_params is not JSON: {e}")))?;
        let info = parse_info(a.remove("info"), path)?;
        let num_modes = i64s(take(&mut a, "num_modes", path)?, "num_modes", 1, path)?[0];
        if num_modes < 1 {
            return Err(Error::format(path, "num_modes must be at least 1"));
        }
        let obs = take(&mut a, "obs", path)?;
        if obs.shape.len() != 2 {
            return Err(Error::Shape {
                what: format!("{} key `obs`", path.display()),
                expected: "[N, obs_dim]".into(),
                got: format!("{:?}", obs.shape),
            });
        }
        let (n, obs_dim) = (obs.shape[0], obs.shape[1]);
        let actions = take(&mut a, "actions", path)?;
        let act_dim = if actions.shape.len() == 2 {
            actions.shape[1]
        } else {
            0
        };
        let data = Transitions {
            obs_dim,
            act_dim,
            obs: f32s(obs, "obs", obs_dim, n, path)?,
            actions: f32s(actions, "actions", act_dim.max(1), n, path)?,
            next_obs: f32s(
                take(&mut a, "next_obs", path)?,
                "next_obs",
                obs_dim,
                n,
                path,
            )?,
            episode: i64s(take(&mut a, "episode", path)?, "episode", n, path)?,
            done: i64s(take(&mut a, "done", path)?, "done", n, path)?
                .into_iter()
                .map(|x| x != 0)
                .collect(),
            label: i64s(take(&mut a, "label", path)?, "label", n, path)?,
            mode: i64s(take(&mut a, "mode", path)?, "mode", n, path)?,
            split: i64s(take(&mut a, "split", path)?, "split", n, path)?
                .into_iter()
                .enumerate()
                .map(|(i, x)| match u8::try_from(x) {
                    Ok(v) if v <= 2 => Ok(v),
                    _ => Err(Error::format(
                        path,
                        format!(
                            "`split` of row {i} is {x}: must be 0 (unlabeled), 1 (labeled) or 2 (held back)"
                        ),
                    )),
                })
                .collect::<Result<Vec<u8>>>()?,
        };
        data.validate(num_modes as usize)
            .map_err(|m| Error::format(path, m))?;
        Ok(DemoSet {
            env_id,
            env_params,
            num_modes: num_modes as usize,
            data,
            info,
            source: Some(path.to_path_buf()),
        })
    }

    /// Loads a file and checks that it was made for the env described by `spec`
    /// (same id, same parameters, same sizes).
    pub fn load_for(path: &Path, spec: &EnvSpec) -> Result<Self> {
        let d = Self::load(path)?;
        d.check_env(path, spec)?;
        Ok(d)
    }

    /// How errors about this set name it: its file, or "demonstrations built in memory".
    pub fn source_name(&self) -> String {
        match &self.source {
            Some(p) => p.display().to_string(),
            None => "demonstrations built in memory".into(),
        }
    }

    /// A data error about this set.
    pub fn error(&self, msg: impl Into<String>) -> Error {
        Error::Data {
            source_name: self.source_name(),
            msg: msg.into(),
        }
    }

    /// Errors unless the set matches `spec`.
    pub fn check_env(&self, path: &Path, spec: &EnvSpec) -> Result<()> {
        if self.env_id != spec.id {
            return Err(Error::EnvMismatch {
                path: path.into(),
                expected: spec.id.clone(),
                found: self.env_id.clone(),
            });
        }
        if !crate::env::same_dynamics(&self.env_params, &spec.params) {
            return Err(Error::EnvMismatch {
                path: path.into(),
                expected: format!("{} with {}", spec.id, spec.params),
                found: format!("{} with {}", self.env_id, self.env_params),
            });
        }
        if self.data.obs_dim != spec.obs_dim
            || self.data.act_dim != spec.act_dim
            || self.num_modes != spec.num_modes
        {
            return Err(Error::Shape {
                what: format!("{}: obs/act/modes", path.display()),
                expected: format!("{}/{}/{}", spec.obs_dim, spec.act_dim, spec.num_modes),
                got: format!(
                    "{}/{}/{}",
                    self.data.obs_dim, self.data.act_dim, self.num_modes
                ),
            });
        }
        Ok(())
    }

    /// Rows per mode in `split` (by ground-truth mode; unknown modes not counted).
    pub fn counts(&self, split: Split) -> Vec<usize> {
        let mut c = vec![0; self.num_modes];
        for i in 0..self.data.len() {
            if self.data.split[i] == split as u8 && self.data.mode[i] >= 0 {
                c[self.data.mode[i] as usize] += 1;
            }
        }
        c
    }
}
