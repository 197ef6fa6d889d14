//! Sweeps: a declarative grid of runs (envs × methods × variants × seeds)
//! and where each of its cells lives on disk.
//!
//! ```toml
//! name = "table1"
//! envs = ["trajectory2d", "reacher6"]
//! methods = ["gail", "infogail", "ess-infogail"]
//! seeds = [0, 1, 2]
//! preset = "recommended"      # the cells' starting settings (default: paper)
//!
//! [budget]                    # env steps per env (default: the run default, 2M)
//! reacher6 = 2000000
//!
//! [set]                       # config keys for every cell
//! "eval.repeats" = 20
//!
//! [per_method.ess-infogail]   # config keys for one method's cells (after `set`)
//! "method.gumbel_hard" = false
//!
//! [demos.reacher6]            # demonstration parameters per env
//! imbalance = 100.0
//! label_fraction = 0.005
//!
//! [[variant]]                 # optional: every variant multiplies the grid
//! name = "imb40"
//! demos = { imbalance = 40.0 }      # demonstration parameters (a new demo file)
//! set = { "method.rim_ramp_len" = 30 }
//! env_params = { num_modes = 6 }
//! ```
//!
//! A cell is the run directory `DIR/ENV/VARIANT/METHOD/sSEED`; the
//! demonstrations of an (env, demo parameters) pair are built once into
//! `DIR/demos/`. A cell is finished when its `summary.json` exists.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use toml::Value;

use crate::error::{Error, Result};

/// Demonstration parameters (those of `imitate demos`); unset: the env's paper defaults.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DemoParams {
    /// Expert steps per mode before the imbalance.
    pub per_mode: Option<usize>,
    /// Largest-to-smallest mode ratio of the unlabeled set.
    pub imbalance: Option<f64>,
    /// Labeled steps per mode, as a fraction of `per_mode`.
    pub label_fraction: Option<f64>,
    /// Folder of the env's trained experts (default `experts/ENV`).
    pub experts: Option<PathBuf>,
    /// Seed of the expert rollouts.
    pub seed: Option<u64>,
}

impl DemoParams {
    /// `self` with the fields `over` sets.
    fn overlay(&self, over: &DemoParams) -> DemoParams {
        DemoParams {
            per_mode: over.per_mode.or(self.per_mode),
            imbalance: over.imbalance.or(self.imbalance),
            label_fraction: over.label_fraction.or(self.label_fraction),
            experts: over.experts.clone().or_else(|| self.experts.clone()),
            seed: over.seed.or(self.seed),
        }
    }

    /// The arguments of `imitate demos` these parameters give.
    pub fn args(&self) -> Vec<String> {
        let mut a = Vec::new();
        let mut put = |k: &str, v: Option<String>| {
            if let Some(v) = v {
                a.push(k.to_string());
                a.push(v);
            }
        };
        put("--per-mode", self.per_mode.map(|v| v.to_string()));
        put("--imbalance", self.imbalance.map(|v| v.to_string()));
        put(
            "--label-fraction",
            self.label_fraction.map(|v| v.to_string()),
        );
        put(
            "--experts",
            self.experts.as_ref().map(|p| p.display().to_string()),
        );
        put("--seed", self.seed.map(|v| v.to_string()));
        a
    }
}

/// A named variant of every (env, method, seed).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Variant {
    /// Name (a folder of the sweep directory).
    pub name: String,
    /// Demonstration parameters over the env's.
    pub demos: DemoParams,
    /// Config keys over the sweep's `set`.
    pub set: BTreeMap<String, Value>,
    /// Env parameters.
    pub env_params: BTreeMap<String, Value>,
}

/// A sweep specification (`SPEC.toml`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SweepSpec {
    /// Name; the default directory is `experiments/results/NAME`.
    pub name: String,
    /// Env registry names.
    pub envs: Vec<String>,
    /// Methods (`--algo` names).
    pub methods: Vec<String>,
    /// Seeds.
    pub seeds: Vec<u64>,
    /// The settings every cell starts from, under `set` (none: the run
    /// default, [`crate::algos::Preset::default`]).
    pub preset: Option<crate::algos::Preset>,
    /// Env steps per env (default: the run default).
    pub budget: BTreeMap<String, usize>,
    /// Config keys for every cell (`"eval.repeats" = 20`).
    pub set: BTreeMap<String, Value>,
    /// Config keys per method, over `set` and under a variant's `set`. Why:
    /// a key one method has and another lacks (`method.gumbel_hard`) cannot
    /// go in `set`, which every method's config must take.
    pub per_method: BTreeMap<String, BTreeMap<String, Value>>,
    /// Demonstration parameters per env.
    pub demos: BTreeMap<String, DemoParams>,
    /// Variants (none: one unnamed variant, folder `base`).
    pub variant: Vec<Variant>,
}

/// One run of a sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    /// Env.
    pub env: String,
    /// Variant name.
    pub variant: String,
    /// Method.
    pub algo: String,
    /// Seed.
    pub seed: u64,
    /// Its run directory.
    pub dir: PathBuf,
    /// Its demonstration file (shared with every cell of the same demo parameters).
    pub demos: PathBuf,
    /// The parameters that make that file.
    pub demo_params: DemoParams,
    /// Env parameters.
    pub env_params: BTreeMap<String, Value>,
    /// Config assignments (`key`, TOML value), in order: the sweep's, the
    /// method's, then the variant's.
    pub set: Vec<(String, Value)>,
    /// Env steps, if the spec sets a budget for the env.
    pub env_steps: Option<usize>,
}

impl Cell {
    /// `ENV/VARIANT/METHOD/sSEED`.
    pub fn id(&self) -> String {
        format!("{}/{}/{}/s{}", self.env, self.variant, self.algo, self.seed)
    }
    /// Whether the id matches a glob pattern (`*` any run of characters,
    /// `?` one character, `[0-2]` one of a set or range), e.g.
    /// `trajectory2d/*/s[0-2]` or `*/ess-infogail/*`.
    pub fn matches(&self, pattern: &str) -> bool {
        glob(pattern.as_bytes(), self.id().as_bytes())
    }
    /// Finished: its summary exists.
    pub fn is_done(&self) -> bool {
        self.dir.join("summary.json").is_file()
    }
    /// Interrupted with a resume point to continue from.
    pub fn can_resume(&self) -> bool {
        !self.is_done() && self.dir.join("checkpoints/resume.safetensors").is_file()
    }
}

fn key_name(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

impl SweepSpec {
    /// Reads and checks a spec file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let spec: SweepSpec =
            toml::from_str(&text).map_err(|e| Error::format(path, e.message()))?;
        spec.validate()
            .map_err(|e| Error::format(path, e.to_string()))?;
        Ok(spec)
    }

    /// Names and counts that must be there; methods and envs that exist.
    pub fn validate(&self) -> Result<()> {
        if self.name.is_empty() || key_name(&self.name) != self.name {
            return Err(Error::config(
                "name",
                "a non-empty name of letters, digits, `-`, `_`, `.`",
            ));
        }
        for (what, n) in [
            ("envs", self.envs.len()),
            ("methods", self.methods.len()),
            ("seeds", self.seeds.len()),
        ] {
            if n == 0 {
                return Err(Error::config(what, "needs at least one entry"));
            }
        }
        for m in &self.methods {
            crate::algos::entry(m)?;
        }
        if let Some(m) = self.per_method.keys().find(|m| !self.methods.contains(m)) {
            return Err(Error::config(
                &format!("per_method.{m}"),
                format!(
                    "`{m}` is not one of the sweep's methods ({})",
                    self.methods.join(", ")
                ),
            ));
        }
        let known = crate::env::names();
        for e in self
            .envs
            .iter()
            .chain(self.budget.keys())
            .chain(self.demos.keys())
        {
            if !known.contains(&e.as_str()) {
                return Err(Error::UnknownEnv {
                    name: e.clone(),
                    known: known.join(", "),
                });
            }
        }
        self.check_configs()?;
        let mut names: Vec<&str> = self.variant.iter().map(|v| v.name.as_str()).collect();
        names.sort_unstable();
        if names.windows(2).any(|w| w[0] == w[1])
            || names.iter().any(|n| n.is_empty() || key_name(n) != *n)
        {
            return Err(Error::config(
                "variant.name",
                "variants need distinct names of letters, digits, `-`, `_`, `.`",
            ));
        }
        Ok(())
    }

    /// Every method's config, under each variant, takes the keys the spec
    /// gives it: a typo or a key of another method is refused at load, not
    /// after hours of the cells before it.
    fn check_configs(&self) -> Result<()> {
        for v in self.variants().iter() {
            for algo in &self.methods {
                let mut sets = vec![("algo".to_string(), Value::String(algo.clone()))];
                sets.extend(self.sets(algo, v));
                crate::algos::TrainConfig::build(None, &sets).map_err(|e| {
                    let cells = if self.variant.is_empty() {
                        format!("the cells of {algo}")
                    } else {
                        format!("the cells of {algo} in variant `{}`", v.name)
                    };
                    match e {
                        Error::Config { field, reason } => Error::Config {
                            field,
                            reason: format!("{reason} ({cells})"),
                        },
                        e => Error::config(&cells, e.to_string()),
                    }
                })?;
            }
        }
        Ok(())
    }

    /// The variants, or the one unnamed variant (folder `base`) of a spec without any.
    fn variants(&self) -> std::borrow::Cow<'_, [Variant]> {
        if self.variant.is_empty() {
            vec![Variant {
                name: "base".into(),
                ..Default::default()
            }]
            .into()
        } else {
            self.variant.as_slice().into()
        }
    }

    /// The config assignments of `algo`'s cells in variant `v`: the sweep's
    /// preset, its `set`, the method's, then the variant's.
    fn sets(&self, algo: &str, v: &Variant) -> Vec<(String, Value)> {
        let preset = self
            .preset
            .map(|p| ("preset".to_string(), Value::String(p.name().into())));
        preset
            .into_iter()
            .chain(
                self.set
                    .iter()
                    .chain(self.per_method.get(algo).into_iter().flatten())
                    .chain(&v.set)
                    .map(|(k, v)| (k.clone(), v.clone())),
            )
            .collect()
    }

    /// Every cell, in a stable order (env, variant, method, seed), under `dir`.
    pub fn cells(&self, dir: &Path) -> Vec<Cell> {
        let variants = self.variants();
        let mut out = Vec::new();
        for env in &self.envs {
            for v in variants.iter() {
                let demo_params = self
                    .demos
                    .get(env)
                    .cloned()
                    .unwrap_or_default()
                    .overlay(&v.demos);
                // One demo file per (env, env parameters, demo parameters).
                let tag = serde_json::to_string(&(&demo_params, &v.env_params)).unwrap_or_default();
                let hash = tag.bytes().fold(0xcbf29ce484222325u64, |h, b| {
                    (h ^ b as u64).wrapping_mul(0x100000001b3)
                });
                let demos = dir.join("demos").join(format!("{env}-{hash:016x}.npz"));
                for algo in &self.methods {
                    let set = self.sets(algo, v);
                    for &seed in &self.seeds {
                        out.push(Cell {
                            env: env.clone(),
                            variant: v.name.clone(),
                            algo: algo.clone(),
                            seed,
                            dir: dir
                                .join(env)
                                .join(&v.name)
                                .join(algo)
                                .join(format!("s{seed}")),
                            demos: demos.clone(),
                            demo_params: demo_params.clone(),
                            env_params: v.env_params.clone(),
                            set: set.clone(),
                            env_steps: self.budget.get(env).copied(),
                        });
                    }
                }
            }
        }
        out
    }
}

/// Glob matching of `text` against `pat` (`*`, `?`, `[...]` with ranges).
fn glob(pat: &[u8], text: &[u8]) -> bool {
    match pat.first() {
        None => text.is_empty(),
        Some(b'*') => (0..=text.len()).any(|i| glob(&pat[1..], &text[i..])),
        Some(b'?') => !text.is_empty() && glob(&pat[1..], &text[1..]),
        Some(b'[') => {
            let Some(end) = pat.iter().position(|&c| c == b']') else {
                return text.first() == Some(&b'[') && glob(&pat[1..], &text[1..]);
            };
            let set = &pat[1..end];
            let Some(&c) = text.first() else {
                return false;
            };
            let mut hit = false;
            let mut i = 0;
            while i < set.len() {
                if i + 2 < set.len() && set[i + 1] == b'-' {
                    hit |= set[i] <= c && c <= set[i + 2];
                    i += 3;
                } else {
                    hit |= set[i] == c;
                    i += 1;
                }
            }
            hit && glob(&pat[end + 1..], &text[1..])
        }
        Some(&p) => text.first() == Some(&p) && glob(&pat[1..], &text[1..]),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn glob_patterns_select_cells() {
        use super::glob;
        let m = |p: &str, t: &str| glob(p.as_bytes(), t.as_bytes());
        let id = "trajectory2d/base/ess-infogail/s1";
        assert!(m("*", id) && m(id, id) && m("trajectory2d/*", id));
        assert!(m("*/ess-infogail/*", id) && !m("*/gail/*", id));
        assert!(m("*/s[0-2]", id) && !m("*/s[2-9]", id) && m("*/s?", id));
        assert!(!m("*/s[0-2]", "trajectory2d/base/gail/s10"));
        assert!(m("*/s1?", "trajectory2d/base/gail/s10") && !m("reacher6*", id));
    }

    use super::*;

    /// A valid spec named `t` over the 2D task, with `body` after that.
    fn spec_2d(body: &str) -> SweepSpec {
        let text = format!("name = \"t\"\nenvs = [\"trajectory2d\"]\n{body}");
        let spec: SweepSpec = toml::from_str(&text).unwrap();
        spec.validate().unwrap();
        spec
    }

    #[test]
    fn a_grid_expands_to_cells_with_shared_demo_files() {
        let spec = spec_2d(
            r#"
            methods = ["gail", "ess-infogail"]
            seeds = [0, 1]
            [budget]
            trajectory2d = 5000
            [set]
            "eval.repeats" = 2
            [[variant]]
            name = "imb20"
            demos = { imbalance = 20.0 }
            [[variant]]
            name = "imb40"
            demos = { imbalance = 40.0 }
            set = { "ppo.epochs" = 3 }
            "#,
        );
        let cells = spec.cells(Path::new("/s"));
        assert_eq!(cells.len(), 8);
        assert_eq!(cells[0].id(), "trajectory2d/imb20/gail/s0");
        assert_eq!(cells[0].dir, Path::new("/s/trajectory2d/imb20/gail/s0"));
        // the same demo file within a variant, another one across variants
        assert_eq!(cells[0].demos, cells[3].demos);
        assert_ne!(cells[0].demos, cells[4].demos);
        assert_eq!(cells[4].set.len(), 2);
        assert_eq!(cells[0].env_steps, Some(5000));
        assert_eq!(cells[4].demo_params.args(), vec!["--imbalance", "40"]);
    }

    #[test]
    fn bad_specs_are_refused_naming_the_problem() {
        let bad = |t: &str| {
            let s: SweepSpec = toml::from_str(t).unwrap();
            s.validate().unwrap_err().to_string()
        };
        let ok = "name = \"t\"\nenvs = [\"trajectory2d\"]\nseeds = [0]\n";
        assert!(bad(&format!("{ok}methods = [\"gial\"]")).contains("gial"));
        assert!(bad(&format!("{ok}methods = []")).contains("methods"));
        assert!(
            bad("name = \"t\"\nenvs = [\"nope\"]\nseeds = [0]\nmethods = [\"gail\"]")
                .contains("nope")
        );
        assert!(toml::from_str::<SweepSpec>("nmae = 1").is_err());
        // a key of one method's config, set for all, is refused naming the method
        let gail = bad(&format!(
            "{ok}methods = [\"gail\", \"ess-infogail\"]\n[set]\n\"method.gumbel_hard\" = false"
        ));
        assert!(
            gail.contains("gumbel_hard") && gail.contains("(the cells of gail)"),
            "{gail}"
        );
        let typo = bad(&format!(
            "{ok}methods = [\"gail\"]\n[[variant]]\nname = \"v\"\nset = {{ \"ppo.epochz\" = 3 }}"
        ));
        assert!(
            typo.contains("epochz") && typo.contains("variant `v`"),
            "{typo}"
        );
        let other = bad(&format!(
            "{ok}methods = [\"gail\"]\n[per_method.infogail]\n\"ppo.epochs\" = 3"
        ));
        assert!(other.contains("per_method.infogail"), "{other}");
    }

    #[test]
    fn per_method_keys_reach_that_method_only_and_a_variant_overrides_them() {
        let spec = spec_2d(
            r#"
            methods = ["gail", "ess-infogail"]
            seeds = [0]
            [set]
            "ppo.epochs" = 4
            [per_method.ess-infogail]
            "method.gumbel_hard" = false
            "ppo.epochs" = 5
            [[variant]]
            name = "soft"
            [[variant]]
            name = "six"
            set = { "ppo.epochs" = 6 }
            "#,
        );
        let cells = spec.cells(Path::new("/s"));
        let keys = |c: &Cell| {
            c.set
                .iter()
                .map(|(k, v)| format!("{k}={v}"))
                .collect::<Vec<_>>()
        };
        assert_eq!(cells[0].id(), "trajectory2d/soft/gail/s0");
        assert_eq!(keys(&cells[0]), ["ppo.epochs=4"]);
        assert_eq!(
            keys(&cells[1]),
            ["ppo.epochs=4", "method.gumbel_hard=false", "ppo.epochs=5"]
        );
        assert_eq!(cells[3].id(), "trajectory2d/six/ess-infogail/s0");
        assert_eq!(
            keys(&cells[3]).last().map(String::as_str),
            Some("ppo.epochs=6")
        );
        // a variant's keys reach every method: one GAIL lacks is refused
        let mut st = spec.clone();
        st.variant[1]
            .set
            .insert("method.gumbel_hard".into(), Value::Boolean(true));
        let e = st.validate().unwrap_err().to_string();
        assert!(e.contains("gail in variant `six`"), "{e}");
    }
}
