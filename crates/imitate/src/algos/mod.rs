//! The imitation methods: one shared adversarial loop ([`adversarial`]), one
//! run wrapper for every trainer ([`run`]), and one small module per method.
//!
//! | module | what it holds |
//! |---|---|
//! | [`method`] | the [`Method`] trait: what a method supplies to the loop |
//! | [`disc_step`] | one discriminator update and the loss terms methods compose |
//! | [`adversarial`] | the loop: collect → discriminator → rewards → PPO |
//! | [`run`] | evaluation, `metrics.csv`, checkpoints, summary, around any trainer |
//! | [`config`], [`preset`], [`record`] | the run's config schema and its named starting points; its per-iteration record and summary |
//! | [`learner`], [`expert_data`] | networks and checkpoints; the expert rows of `D` |
//! | [`discriminator`], [`losses`], [`prior`], [`contrastive`] | shared parts |
//! | `gail` … `triple_gail`, [`bc`] | one module per method |
//!
//! To add a method: write a module with a config struct (serde, defaults, a
//! doc line per field) implementing [`MethodConfig`] and a type implementing
//! [`Method`], then add one line to [`METHODS`].

pub mod acgail;
pub mod adversarial;
pub mod bc;
pub mod cgail;
pub mod config;
pub mod contrastive;
pub mod disc_step;
pub mod discriminator;
pub mod elastic_infogail;
pub mod ess_infogail;
pub mod expert_data;
pub mod gail;
pub mod infogail;
pub mod intention_gan;
pub mod learner;
pub mod losses;
pub mod method;
pub mod preset;
pub mod prior;
pub mod record;
pub mod run;
pub mod triple_gail;

use serde::{de::DeserializeOwned, Serialize};
use toml::Table;

use crate::error::{Error, Result};
use crate::experiment::overrides::{from_table, to_table};
pub use config::{DiscConfig, TrainConfig};
pub use discriminator::{DiscShape, Discriminator};
pub use learner::Learner;
pub use losses::{Absorbing, GanLoss, RewardForm, RimWeights};
pub use method::Method;
pub use preset::Preset;
pub use record::{DiscStats, IterRecord, TrainSummary};
pub use run::{
    check_data, open_resume, resume_inputs, start_run, train, train_from, NewRun, Progress,
};

/// A method's settings (`[method]` of a run's config): a config struct that
/// checks its ranges and builds its method.
pub trait MethodConfig: Serialize + DeserializeOwned {
    /// Checks ranges; errors name the key (`method.…`).
    fn validate(&self) -> Result<()>;
    /// The method these settings describe.
    fn into_algo(self) -> Algo;
}

/// A built method: an adversarial one on the shared loop, or behaviour cloning.
pub enum Algo {
    /// A method on the adversarial loop.
    Adversarial(Box<dyn Method>),
    /// Behaviour cloning.
    Bc(bc::BcConfig),
}

/// One line of the method registry.
pub struct Entry {
    /// `--algo` name.
    pub name: &'static str,
    /// One-line description.
    pub about: &'static str,
    /// The method's default settings.
    pub defaults: fn() -> Table,
    /// Builds the method from a full settings table.
    pub build: fn(&Table) -> Result<Algo>,
}

fn defaults<C: MethodConfig>(c: C) -> Table {
    to_table(&c).expect("method configs serialise to TOML")
}

fn build_as<C: MethodConfig>(t: &Table) -> Result<Algo> {
    let c: C = from_table(t.clone(), "method")?;
    c.validate()?;
    Ok(c.into_algo())
}

/// The methods `imitate train --algo` knows.
pub const METHODS: &[Entry] = &[
    Entry { name: "gail", about: "GAIL: discriminator reward only; the policy sees an uninformative code", defaults: || defaults(gail::GailConfig::default()), build: build_as::<gail::GailConfig> },
    Entry { name: "infogail", about: "InfoGAIL: uniform skill code, posterior Q(c|s,a) trained on policy data, reward + λ log Q", defaults: || defaults(infogail::InfoGailConfig::default()), build: build_as::<infogail::InfoGailConfig> },
    Entry { name: "ess-infogail", about: "Ess-InfoGAIL: semi-supervised Q^c, learnable Gumbel-softmax p(c), shifting ε, RIM with label prior", defaults: || defaults(ess_infogail::EssInfoGailConfig::default()), build: build_as::<ess_infogail::EssInfoGailConfig> },
    Entry { name: "ess-infogail-no-gs", about: "Ess-InfoGAIL\\GS ablation: fixed uniform p(c) instead of the learnable Gumbel-softmax", defaults: || defaults(ess_infogail::config_no_gs()), build: build_as::<ess_infogail::EssInfoGailConfig> },
    Entry { name: "ess-infogail-no-rim", about: "Ess-InfoGAIL\\RIM ablation: no RIM term on the unlabeled data", defaults: || defaults(ess_infogail::config_no_rim()), build: build_as::<ess_infogail::EssInfoGailConfig> },
    Entry { name: "cgail", about: "Conditional GAIL: policy and discriminator D(s,a|c) conditioned on the label; fully labeled demos", defaults: || defaults(cgail::CgailConfig::default()), build: build_as::<cgail::CgailConfig> },
    Entry { name: "acgail", about: "ACGAIL: auxiliary classifier C(c|s,a) on the discriminator body, reward - λ_c CE; fully labeled demos", defaults: || defaults(acgail::AcgailConfig::default()), build: build_as::<acgail::AcgailConfig> },
    Entry { name: "intention-gan", about: "Hausman et al.'s multi-modal GAIL: latent intention, reward log D + λ_I log p(i|s,a) + entropy", defaults: || defaults(intention_gan::IntentionGanConfig::default()), build: build_as::<intention_gan::IntentionGanConfig> },
    Entry { name: "elastic-infogail", about: "Elastic-InfoGAIL: learnable Gumbel-softmax p(c) plus a contrastive loss with Gaussian-noise copies; no labels", defaults: || defaults(elastic_infogail::ElasticInfoGailConfig::default()), build: build_as::<elastic_infogail::ElasticInfoGailConfig> },
    Entry { name: "triple-gail", about: "Triple-GAIL: D(s,a,c) and a selector C(c|s,a) that labels the unlabeled demos, ω-mixed fake triples", defaults: || defaults(triple_gail::TripleGailConfig::default()), build: build_as::<triple_gail::TripleGailConfig> },
    Entry { name: "bc", about: "Behaviour cloning per mode: supervised on the small labeled set, code = label", defaults: || defaults(bc::BcConfig::default()), build: build_as::<bc::BcConfig> },
    Entry { name: "bc-unconditional", about: "Behaviour cloning on all expert rows, no label (the code carries nothing)", defaults: || defaults(bc::config_unconditional()), build: build_as::<bc::BcConfig> },
];

/// The registry line of a method.
pub fn entry(name: &str) -> Result<&'static Entry> {
    METHODS.iter().find(|m| m.name == name).ok_or_else(|| {
        Error::config(
            "algo",
            format!(
                "unknown method `{name}` (known: {})",
                METHODS
                    .iter()
                    .map(|m| m.name)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )
    })
}

/// The method of a config, built from its settings.
pub fn build(cfg: &TrainConfig) -> Result<Algo> {
    (entry(&cfg.algo)?.build)(&cfg.method)
}
