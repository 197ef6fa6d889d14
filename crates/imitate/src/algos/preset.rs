//! Named starting points of a run's settings, under the config file and the
//! flags: a run is the method's defaults, then its preset, then the file,
//! then `--set`. Every run's `config.toml` records the preset it started
//! from (`preset = "..."`).

use serde::{Deserialize, Serialize};
use toml::Value;

use crate::error::{Error, Result};

/// A named set of settings over the methods' defaults.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// The settings of the paper and the authors' code, exactly: what the
    /// paper's tables are measured with.
    #[default]
    Paper,
    /// The settings being chosen by measurement to make the imitators of
    /// every env reach their modes' behaviour at the paper's budget
    /// (docs/results/recommended.md). The same on every env; what differs
    /// between envs follows from the env itself.
    Recommended,
}

impl Preset {
    /// Every preset, for listings and errors.
    pub const ALL: [Preset; 2] = [Preset::Paper, Preset::Recommended];

    /// Its name in configs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Paper => "paper",
            Preset::Recommended => "recommended",
        }
    }

    /// The preset of a config value (`key` names it in errors).
    pub fn from_value(v: &Value, key: &str) -> Result<Preset> {
        let names = || Preset::ALL.map(Preset::name).join(", ");
        match v {
            Value::String(s) => Preset::ALL
                .into_iter()
                .find(|p| p.name() == s)
                .ok_or_else(|| {
                    Error::config(key, format!("unknown preset `{s}` (known: {})", names()))
                }),
            v => Err(Error::config(
                key,
                format!("{v}: must be one of {}", names()),
            )),
        }
    }

    /// The settings it puts over a method's defaults, as `(dotted key,
    /// value)`; a key the method does not have (GAIL has no skill prior) is
    /// left out for that method.
    pub fn settings(self) -> Vec<(&'static str, Value)> {
        match self {
            Preset::Paper => Vec::new(),
            Preset::Recommended => vec![
                // MuJoCo states mix angles, positions and velocities on scales
                // 100× apart; the demonstrations' statistics put them on one.
                ("obs_norm", Value::Boolean(true)),
                // A fall is never worth more than the worst expert-like step.
                ("absorbing", Value::String("floor-at-most-zero".into())),
                ("method.disc.gp_coef", Value::Float(20.0)),
                ("method.task_reward_coef", Value::Float(1.0)),
                ("method.encoder_code_weights", Value::Boolean(true)),
                ("method.encoder_code_weight_max", Value::Float(1.0)),
                ("method.gumbel_hard", Value::Boolean(false)),
                ("method.learnable_prior", Value::Boolean(false)),
            ],
        }
    }
}

impl std::fmt::Display for Preset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algos::{TrainConfig, METHODS};
    use crate::experiment::overrides::to_table;

    #[test]
    fn names_read_back_and_an_unknown_one_is_refused_with_the_known_ones() {
        for p in Preset::ALL {
            assert_eq!(
                Preset::from_value(&Value::String(p.name().into()), "preset").unwrap(),
                p
            );
        }
        let e = Preset::from_value(&Value::String("fast".into()), "preset")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("preset") && e.contains("fast") && e.contains("paper, recommended"),
            "{e}"
        );
        assert!(Preset::from_value(&Value::Integer(1), "preset").is_err());
    }

    #[test]
    fn every_setting_of_a_preset_is_a_key_of_some_method() {
        // a misspelt key would otherwise be skipped for every method
        let tables: Vec<_> = METHODS
            .iter()
            .map(|m| to_table(&TrainConfig::for_method(m.name).unwrap()).unwrap())
            .collect();
        for p in Preset::ALL {
            for (key, _) in p.settings() {
                assert!(
                    tables
                        .iter()
                        .any(|t| crate::experiment::overrides::has_key(t, key)),
                    "{p}: `{key}` is no method's key"
                );
            }
        }
    }
}
