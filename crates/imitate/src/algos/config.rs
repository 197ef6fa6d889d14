//! The configuration schema of a training run (`RUN_DIR/config.toml`) and the
//! discriminator settings every adversarial method shares.
//!
//! A run's config is read in one way whatever its source: the chosen method's
//! defaults, overlaid by its preset ([`super::preset`]), a file, then by
//! `key=value` assignments, each key
//! checked against the schema ([`crate::experiment::overrides`]). The method's
//! own table (`[method]`) holds exactly the fields of that method's config
//! struct, so `algo` decides what `[method]` may contain.

use serde::{Deserialize, Serialize};
use toml::{Table, Value};

use super::discriminator::DiscShape;
use super::preset::Preset;
use crate::error::{at_least, Error, Result};
use crate::experiment::overrides::{from_table, has_key, merge, set, to_table};
use crate::metrics::{ClassifierConfig, EvalConfig};
use crate::rl::ppo::PpoConfig;

/// Discriminator / encoder training settings (the authors' defaults), shared
/// by every adversarial method.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DiscConfig {
    /// Body shape.
    pub shape: DiscShape,
    /// Gradient steps per iteration.
    pub updates: usize,
    /// Rows per step from each source (policy, unlabeled expert, labeled expert).
    pub batch: usize,
    /// Adam learning rate of the body and the `D` (and `Q^ε`) heads.
    pub lr: f32,
    /// Adam learning rate of the `Q^c` head (methods that have one).
    pub qc_lr: f32,
    /// Adam weight decay of the `Q^c` head.
    pub qc_weight_decay: f32,
    /// The GAN term's loss (configs written before it existed read as `bce`).
    pub loss: super::losses::GanLoss,
    /// Weight of the GAN term `mean(loss_policy, loss_expert)`.
    pub gan_coef: f32,
    /// Weight of the gradient penalty `E‖∇_x D‖²` on expert data.
    pub gp_coef: f32,
    /// Step size σ of the penalty's finite-difference estimate (see `disc_step`).
    pub gp_sigma: f32,
    /// Weight of `‖w_D‖²`, the squared weights of the `D` head.
    pub logit_reg: f32,
    /// Weight of `‖W‖²` over all weight matrices of the discriminator.
    pub weight_reg: f32,
    /// Which Adam steps the shared body (see [`BodyOptimizers`]).
    pub body_optimizers: BodyOptimizers,
    /// The body (so `D`, `Q^c` and `Q^ε`) sees only the first this many
    /// observation columns, the others as zeros (0: all). Why: on Humanoid
    /// `D` tells every policy row from the experts' by the contact forces
    /// and inertias of its 348 columns, and its reward goes flat; the first
    /// 45 are the joint positions and velocities.
    pub obs_columns: usize,
    /// The body sees the actions (false: a state-only discriminator, which
    /// cannot tell a noisier policy from the experts by its actions alone).
    pub actions: bool,
}

/// How the shared body is optimised. The paper does not say; the authors'
/// code puts the body in two optimisers. Why both: issue 13 asks for the
/// better of the two as the default, measured (docs/paper-vs-code.md).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BodyOptimizers {
    /// One Adam (learning rate `lr`) on the summed gradient of every head's loss.
    #[default]
    Shared,
    /// As the authors' code: one Adam (`lr`) steps the body with the
    /// gradient of every term but `Q^c`'s, a second one (`qc_lr`,
    /// `qc_weight_decay`) with the gradient of `Q^c`'s terms on the main
    /// batch. Both gradients come from the same forward (the code runs the
    /// `Q^c` step first and then a new forward for `D`'s).
    PerHead,
}

impl Default for DiscConfig {
    fn default() -> Self {
        DiscConfig {
            shape: DiscShape::default(),
            updates: 50,
            batch: 1000,
            lr: 5e-3,
            qc_lr: 1e-2,
            qc_weight_decay: 1e-3,
            loss: Default::default(),
            gan_coef: 20.0,
            gp_coef: 0.1,
            gp_sigma: 0.01,
            logit_reg: 0.25,
            weight_reg: 5e-4,
            body_optimizers: BodyOptimizers::Shared,
            obs_columns: 0,
            actions: true,
        }
    }
}

pub(crate) use crate::error::{non_negative, positive};

/// Refuses any negative (or non-finite) weight of `method.NAME`.
pub(crate) fn weights(named: &[(&str, f32)]) -> Result<()> {
    named
        .iter()
        .try_for_each(|(n, v)| non_negative(&format!("method.{n}"), *v))
}

impl DiscConfig {
    /// Checks ranges (`prefix`: the table the settings sit in).
    pub fn validate(&self) -> Result<()> {
        let f = |n: &str| format!("method.disc.{n}");
        positive(&f("updates"), self.updates as f64)?;
        positive(&f("batch"), self.batch as f64)?;
        positive(&f("lr"), self.lr as f64)?;
        positive(&f("qc_lr"), self.qc_lr as f64)?;
        positive(&f("gp_sigma"), self.gp_sigma as f64)?;
        for (n, v) in [
            ("qc_weight_decay", self.qc_weight_decay),
            ("gan_coef", self.gan_coef),
            ("gp_coef", self.gp_coef),
            ("logit_reg", self.logit_reg),
            ("weight_reg", self.weight_reg),
        ] {
            non_negative(&f(n), v)?;
        }
        crate::error::widths(&f("shape.hidden"), &self.shape.hidden)
    }
}

/// Everything a training run needs; written to the run directory as `config.toml`.
///
/// Build one with [`TrainConfig::for_method`] or read one with
/// [`TrainConfig::from_toml`]; deserialising the struct directly would fill a
/// missing `[method]` with another method's defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// The settings the run started from, under the file and the flags
    /// ([`Preset`]). A run's `config.toml` written before presets existed
    /// reads as `paper`, what such a run trained with.
    pub preset: Preset,
    /// Method name (see [`super::METHODS`]); decides what `[method]` holds.
    pub algo: String,
    /// Environment registry name.
    pub env: String,
    /// Environment parameters (a table; empty = the env's defaults).
    pub env_params: serde_json::Map<String, serde_json::Value>,
    /// Env steps to train for (rounded up to whole PPO iterations).
    pub total_env_steps: usize,
    /// Master seed.
    pub seed: u64,
    /// Threads for stepping the envs (1: the main thread).
    pub env_threads: usize,
    /// Threads for the discriminator's batches and for PPO (the value network
    /// trains beside the policy). Results depend on this number (the order of
    /// sums changes) but not on scheduling.
    pub threads: usize,
    /// The number format of the networks' matrix products: `f32` (the same
    /// bits on every machine), or `bf16` (operands rounded to bfloat16, sums
    /// in f32, on Intel AMX tiles or AVX512-BF16 dot products; about 1.5×
    /// faster on AMX, refused where the CPU has neither; see
    /// [`crate::nn::linalg::Precision`]).
    /// (Configs written before it existed read as `f32`.)
    #[serde(default)]
    pub matmul: crate::nn::linalg::Precision,
    /// Save a checkpoint every this many iterations (0: only the final one).
    pub checkpoint_every: usize,
    /// Write the resume point `checkpoints/resume.safetensors` every this
    /// many iterations (0: never; `imitate train --resume` continues from it).
    pub resume_every: usize,
    /// The demonstration file (absent: built with the env's scripted experts
    /// into `RUN_DIR/demos.npz`); `--resume` reads it again.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub demos: Option<std::path::PathBuf>,
    /// Standardise the observation columns of the policy's, the value's and
    /// the discriminator's input with the demonstrations' fixed mean and std
    /// (saved with the weights). Why: MuJoCo states mix angles, positions and
    /// velocities on scales 100× apart; off keeps the paper's raw inputs.
    #[serde(default)]
    pub obs_norm: bool,
    /// What a terminal step (a fall) is worth to the policy, beyond its own
    /// reward (see [`super::losses::Absorbing`]; `zero`: the paper's).
    #[serde(default)]
    pub absorbing: super::losses::Absorbing,
    /// Epochs of behaviour cloning of the policy's mean on the expert rows
    /// before an adversarial training starts (0: none, the paper's); see
    /// [`super::bc::pretrain`].
    #[serde(default)]
    pub bc_init_epochs: usize,
    /// With `bc_init_epochs` or `bc_steps`: the unlabeled rows' codes are
    /// pseudo-labels from a classifier trained on the labeled rows (see
    /// [`super::bc::pseudo_labels`]) instead of random codes.
    #[serde(default)]
    pub bc_init_pseudo_labels: bool,
    /// Minibatch steps of the same cloning after every PPO update (0: none,
    /// the paper's). Why: after a head start the adversarial reward alone
    /// lets every code drift to the majority mode; a few supervised steps
    /// per iteration hold each code to its (pseudo-)labeled rows.
    #[serde(default)]
    pub bc_steps: usize,
    /// `bc_steps` draw every code's rows equally often (see
    /// [`super::bc::Cloning::balanced`]) instead of in the data's proportions.
    #[serde(default)]
    pub bc_balanced: bool,
    /// Adam learning rate of the cloning (`bc_init_epochs`, `bc_steps`).
    #[serde(default = "default_bc_lr")]
    pub bc_lr: f32,
    /// The space every behaviour cloning (`bc`, `bc_init_epochs`,
    /// `bc_steps`) takes its error in (see [`super::bc::BcLoss`]).
    #[serde(default)]
    pub bc_loss: super::bc::BcLoss,
    /// Linear decay of the learning rates of the policy (PPO's and
    /// `bc_steps`') and the value network over the last part of training
    /// (see [`crate::rl::ppo::LrAnneal`]; default: none, the paper's).
    #[serde(default)]
    pub lr_anneal: crate::rl::ppo::LrAnneal,
    /// The method's settings: the fields of its config struct (see its module).
    pub method: Table,
    /// PPO settings.
    pub ppo: PpoConfig,
    /// Evaluation settings.
    pub eval: EvalConfig,
    /// Behaviour-classifier settings.
    pub classifier: ClassifierConfig,
}

/// The cloning's rate when a config file predates `bc_lr`: `bc`'s.
fn default_bc_lr() -> f32 {
    super::bc::BcConfig::default().lr
}

impl Default for TrainConfig {
    /// Ess-InfoGAIL on the 2D task for the paper's 2M env steps, with the
    /// paper's settings.
    fn default() -> Self {
        Self::for_method("ess-infogail").expect("the default method is registered")
    }
}

/// Whether `t` reads as a config of method `algo`; a value of the wrong
/// type is reported under `key` (the `--set` that brought it in).
fn check_types(t: &Table, algo: &str, key: &str) -> Result<()> {
    from_table::<TrainConfig>(t.clone(), key)?;
    if let Some(Value::Table(m)) = t.get("method") {
        // Range errors name their own field and surface in `validate`; only
        // the method table's type errors would otherwise say just `method`.
        // A type error already in the file is reported before any flag (as
        // `method`), so that it is not blamed on the first `method.*` flag.
        if let Err(Error::Config { field, reason }) = (super::entry(algo)?.build)(m) {
            if field == "method" {
                return Err(Error::config(
                    if key == "config" { "method" } else { key },
                    reason,
                ));
            }
        }
    }
    Ok(())
}

/// Keys added after runs were first written, with the value a run trained
/// with when its `config.toml` (which lists every key of its day) lacks one.
/// Why: a run's file is overlaid onto today's defaults, so a default changed
/// later would otherwise change an old run when it is resumed or evaluated.
pub const ABSENT_IN_OLD_RUNS: &[(&str, bool)] = &[
    // soft Gumbel-softmax codes until straight-through codes became the default
    ("method.gumbel_hard", false),
];

/// Puts the [`ABSENT_IN_OLD_RUNS`] values into a run's table where its
/// method has the key and the file does not.
fn fill_absent_in_old_run(t: &mut Table) -> Result<()> {
    let algo = match t.get("algo") {
        Some(Value::String(s)) => s.clone(),
        _ => "ess-infogail".to_string(),
    };
    let defaults = to_table(&TrainConfig::for_method(&algo)?)?;
    for &(key, old) in ABSENT_IN_OLD_RUNS {
        if !has_key(&defaults, key) || has_key(t, key) {
            continue;
        }
        let parts: Vec<&str> = key.split('.').collect();
        let mut node = &mut *t;
        for p in &parts[..parts.len() - 1] {
            let slot = node
                .entry(p.to_string())
                .or_insert_with(|| Value::Table(Table::new()));
            match slot {
                Value::Table(n) => node = n,
                // not a table: `build` names the file's mistake
                _ => return Ok(()),
            }
        }
        node.insert(parts[parts.len() - 1].to_string(), Value::Boolean(old));
    }
    Ok(())
}

impl TrainConfig {
    /// The default config of a method by name: the paper's settings
    /// ([`Preset::Paper`]); [`TrainConfig::build`] starts from the preset it
    /// is given.
    pub fn for_method(algo: &str) -> Result<Self> {
        Ok(TrainConfig {
            preset: Preset::Paper,
            algo: algo.into(),
            env: "trajectory2d".into(),
            env_params: Default::default(),
            total_env_steps: 2_000_000,
            seed: 0,
            env_threads: 1,
            threads: 2,
            matmul: Default::default(),
            checkpoint_every: 0,
            resume_every: 10,
            demos: None,
            obs_norm: false,
            absorbing: Default::default(),
            bc_init_epochs: 0,
            bc_init_pseudo_labels: false,
            bc_steps: 0,
            bc_balanced: false,
            bc_lr: default_bc_lr(),
            bc_loss: Default::default(),
            lr_anneal: Default::default(),
            method: (super::entry(algo)?.defaults)(),
            ppo: PpoConfig::default(),
            eval: EvalConfig::default(),
            classifier: ClassifierConfig::default(),
        })
    }

    /// A config from an optional base table (a `--config` file, a run's
    /// `config.toml`) and `key=value` assignments, applied in that order onto
    /// the defaults of the method they name with its preset (`algo` and
    /// `preset` in an assignment win over the file's; no preset anywhere:
    /// [`Preset::default`]). Unknown keys and out-of-range values are refused.
    pub fn build(file: Option<&Table>, sets: &[(String, Value)]) -> Result<Self> {
        let mut over = file.cloned().unwrap_or_default();
        for (k, v) in sets.iter().filter(|(k, _)| k == "algo" || k == "preset") {
            over.insert(k.clone(), v.clone());
        }
        let algo = match over.get("algo") {
            None => "ess-infogail".to_string(),
            Some(Value::String(s)) => s.clone(),
            Some(v) => return Err(Error::config("algo", format!("{v}: must be a string"))),
        };
        let preset = match over.get("preset") {
            None => Preset::default(),
            Some(v) => Preset::from_value(v, "preset")?,
        };
        let mut t = to_table(&Self::for_method(&algo)?)?;
        t.insert("preset".into(), Value::String(preset.name().into()));
        for (k, v) in preset.settings() {
            if has_key(&t, k) {
                set(&mut t, k, v)?;
            }
        }
        // Optional keys have no default to overlay: they are taken as given.
        for k in ["demos"] {
            if let Some(v) = over.get(k) {
                t.insert(k.into(), v.clone());
            }
        }
        merge(&mut t, &over, "")?;
        let sets: Vec<_> = sets
            .iter()
            .filter(|(k, _)| k != "algo" && k != "preset")
            .collect();
        if !sets.is_empty() {
            // Checked before the flags so that a bad value of the file is not
            // reported under the name of the first flag.
            check_types(&t, &algo, "config")?;
        }
        for (k, v) in sets {
            set(&mut t, k, v.clone())?;
            // A value of the wrong type (`ppo.epochs=-1`) is refused naming
            // its key, not the whole config.
            check_types(&t, &algo, k)?;
        }
        let cfg: TrainConfig = from_table(t, "config")?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Reads a config from TOML text (`what` names the source in errors).
    pub fn from_toml(text: &str, what: &str) -> Result<Self> {
        let t: Table = toml::from_str(text).map_err(|e| Error::format(what, e.message()))?;
        Self::build(Some(&t), &[]).map_err(|e| Error::format(what, e.to_string()))
    }

    /// Reads a run directory's `config.toml`, as strictly as any other
    /// config; a key the file lacks because the run predates it reads as
    /// the value that run trained with ([`ABSENT_IN_OLD_RUNS`]).
    pub fn from_run(run: &crate::experiment::RunDir) -> Result<Self> {
        let (text, path) = run.config_text()?;
        let what = path.display().to_string();
        let mut t: Table = toml::from_str(&text).map_err(|e| Error::format(&what, e.message()))?;
        t.entry("preset")
            .or_insert_with(|| Value::String(Preset::Paper.name().into()));
        fill_absent_in_old_run(&mut t)?;
        Self::build(Some(&t), &[]).map_err(|e| Error::format(&what, e.to_string()))
    }

    /// Sets one dotted key (`"method.disc.batch"`, `"ppo.n_envs"`), strictly.
    pub fn set(&mut self, key: &str, value: impl Into<Value>) -> Result<()> {
        let mut t = to_table(self)?;
        set(&mut t, key, value.into())?;
        let cfg: TrainConfig = from_table(t, key)?;
        cfg.validate()?;
        *self = cfg;
        Ok(())
    }

    /// Checks every section, the method's settings included, and the
    /// settings that only make sense together. Not whether this CPU has
    /// `matmul`'s precision: a run refuses that when it starts, so a
    /// config or sweep spec asking for bf16 still loads, its f32 cells
    /// still train and its runs still evaluate on a machine without it.
    pub fn validate(&self) -> Result<()> {
        at_least("total_env_steps", self.total_env_steps, 1)?;
        at_least("threads", self.threads, 1)?;
        at_least("env_threads", self.env_threads, 1)?;
        positive("bc_lr", self.bc_lr as f64)?;
        self.ppo.validate()?;
        self.lr_anneal.validate("lr_anneal")?;
        if self.lr_anneal.enabled() && self.ppo.kl_schedule.enabled {
            return Err(Error::config(
                "lr_anneal.from",
                "the learning rates cannot both decay and follow the KL schedule: \
                 set ppo.kl_schedule.enabled = false",
            ));
        }
        self.eval.validate()?;
        self.classifier.validate()?;
        if let super::Algo::Adversarial(m) = super::build(self)? {
            // A policy minibatch larger than the rollout would only repeat rows.
            let rows = self.ppo.batch_size();
            if m.disc().batch > rows {
                return Err(Error::config(
                    "method.disc.batch",
                    format!(
                        "{}: must be ≤ the rollout's rows (ppo.n_envs × ppo.n_steps = {rows})",
                        m.disc().batch
                    ),
                ));
            }
        }
        Ok(())
    }

    /// PPO iterations the run will make.
    pub fn iterations(&self) -> usize {
        self.total_env_steps.div_ceil(self.ppo.batch_size()).max(1)
    }
}
