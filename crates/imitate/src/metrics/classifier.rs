//! The pre-trained behaviour classifier of the evaluation: an MLP that maps a
//! transition `(s_{t+1}, a_t)` to the expert mode that produced it, trained on
//! the balanced expert data with a held-out split.

use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use crate::data::DemoSet;
use crate::error::{Error, Result};
use crate::nn::loss::softmax_cross_entropy;
use crate::nn::{Activation, Adam, AdamConfig, Init, Mlp, MlpCache, MlpConfig, TensorStore};
use crate::rl::ppo::gather;
use crate::rng::seeded;

/// Training settings of the classifier.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClassifierConfig {
    /// Hidden widths.
    pub hidden: Vec<usize>,
    /// Adam learning rate.
    pub lr: f32,
    /// Minibatch size.
    pub batch: usize,
    /// Passes over the training split.
    pub epochs: usize,
    /// Fraction of the rows held out for the reported accuracy.
    pub holdout: f64,
    /// Seed of the split, init and minibatches.
    pub seed: u64,
}

impl ClassifierConfig {
    /// Checks ranges: widths, `batch` and `epochs` ≥ 1, `lr` > 0, `holdout`
    /// in (0, 1) so that both the training and the held-out split have rows.
    pub fn validate(&self) -> Result<()> {
        use crate::error::{at_least, positive, widths};
        widths("classifier.hidden", &self.hidden)?;
        positive("classifier.lr", self.lr as f64)?;
        at_least("classifier.batch", self.batch, 1)?;
        at_least("classifier.epochs", self.epochs, 1)?;
        if !(self.holdout > 0.0 && self.holdout < 1.0) {
            return Err(Error::config(
                "classifier.holdout",
                format!("{}: must lie strictly between 0 and 1", self.holdout),
            ));
        }
        Ok(())
    }
}

impl Default for ClassifierConfig {
    fn default() -> Self {
        ClassifierConfig {
            hidden: vec![100, 100],
            lr: 1e-3,
            batch: 256,
            epochs: 15,
            holdout: 0.2,
            seed: 0,
        }
    }
}

/// A trained classifier with its input normalisation.
#[derive(Clone, Debug)]
pub struct BehaviourClassifier {
    net: Mlp,
    mean: Vec<f32>,
    std: Vec<f32>,
    k: usize,
    /// Accuracy on the held-out rows (of the kept epoch).
    pub heldout_accuracy: f32,
    /// `confusion[true][predicted]` on the held-out expert rows: fed to
    /// NMI / ENT it gives the best score an imitator can get with this classifier.
    pub heldout_confusion: Vec<Vec<f64>>,
    cache: MlpCache,
}

/// `[n, obs + act]` features `(s_{t+1}, a_t)`.
pub fn features(next_obs: &[f32], actions: &[f32], obs_dim: usize, act_dim: usize) -> Vec<f32> {
    let n = next_obs.len() / obs_dim.max(1);
    let mut x = Vec::with_capacity(n * (obs_dim + act_dim));
    for i in 0..n {
        x.extend_from_slice(&next_obs[i * obs_dim..(i + 1) * obs_dim]);
        x.extend_from_slice(&actions[i * act_dim..(i + 1) * act_dim]);
    }
    x
}

impl BehaviourClassifier {
    /// Trains on every row of `demos` whose ground-truth mode is known; keeps the
    /// parameters of the epoch with the best held-out accuracy.
    pub fn train(
        demos: &DemoSet,
        cfg: &ClassifierConfig,
        progress: &mut dyn FnMut(usize, f32),
    ) -> Result<Self> {
        cfg.validate()?;
        let d = &demos.data;
        let rows: Vec<usize> = (0..d.len()).filter(|&i| d.mode[i] >= 0).collect();
        if rows.len() < 10 {
            return Err(Error::config(
                "classifier",
                "needs expert rows with known modes (the `mode` key)",
            ));
        }
        let w = d.obs_dim + d.act_dim;
        let x_all = features(&d.next_obs, &d.actions, d.obs_dim, d.act_dim);
        let mut rng = seeded(cfg.seed);
        let mut idx = rows.clone();
        idx.shuffle(&mut rng);
        let n_hold = ((idx.len() as f64 * cfg.holdout).round() as usize).clamp(1, idx.len() - 1);
        let (hold, train) = idx.split_at(n_hold);
        // normalisation from the training split
        let mut mean = vec![0.0f64; w];
        let mut sq = vec![0.0f64; w];
        for &i in train {
            for j in 0..w {
                let v = x_all[i * w + j] as f64;
                mean[j] += v;
                sq[j] += v * v;
            }
        }
        let n = train.len() as f64;
        let std: Vec<f32> = (0..w)
            .map(|j| {
                ((sq[j] / n - (mean[j] / n).powi(2))
                    .max(0.0)
                    .sqrt()
                    .max(1e-6)) as f32
            })
            .collect();
        let mean: Vec<f32> = mean.iter().map(|m| (m / n) as f32).collect();
        let k = demos.num_modes;
        let net = Mlp::new(
            MlpConfig::new(w, &cfg.hidden, k, Activation::Tanh).with_init(Init::Uniform),
            &mut rng,
        )?;
        let mut clf = BehaviourClassifier {
            net,
            mean,
            std,
            k,
            heldout_accuracy: 0.0,
            heldout_confusion: vec![],
            cache: MlpCache::default(),
        };
        let labels: Vec<usize> = d.mode.iter().map(|&m| m.max(0) as usize).collect();
        let mut opt = Adam::new(AdamConfig::lr(cfg.lr), clf.net.num_params());
        let mut order = train.to_vec();
        let (mut xb, mut yb) = (Vec::new(), Vec::new());
        let mut grads = clf.net.zero_grads();
        let mut best = (f32::NEG_INFINITY, clf.net.params.clone());
        let hold_x = clf.normalise(&gather_rows(&x_all, w, hold));
        let hold_y: Vec<usize> = hold.iter().map(|&i| labels[i]).collect();
        for epoch in 0..cfg.epochs {
            order.shuffle(&mut rng);
            for chunk in order.chunks(cfg.batch) {
                gather(&x_all, w, chunk, &mut xb);
                let xb = clf.normalise(&xb);
                yb.clear();
                yb.extend(chunk.iter().map(|&i| labels[i]));
                let logits = clf.net.forward(&xb, chunk.len(), &mut clf.cache).to_vec();
                let mut dz = vec![0.0; logits.len()];
                softmax_cross_entropy(&logits, &yb, k, 1.0, &mut dz);
                grads.fill(0.0);
                clf.net.backward(&mut clf.cache, &dz, &mut grads, None);
                opt.step(&mut clf.net.params, &grads);
            }
            let acc = clf.accuracy_normalised(&hold_x, &hold_y);
            progress(epoch + 1, acc);
            if acc > best.0 {
                best = (acc, clf.net.params.clone());
            }
        }
        clf.net.params = best.1;
        clf.heldout_accuracy = best.0;
        let logits = clf
            .net
            .forward(&hold_x, hold_y.len(), &mut clf.cache)
            .to_vec();
        let mut conf = vec![vec![0.0; k]; k];
        for (row, &t) in logits.chunks_exact(k).zip(&hold_y) {
            conf[t][argmax(row)] += 1.0;
        }
        clf.heldout_confusion = conf;
        Ok(clf)
    }

    fn normalise(&self, x: &[f32]) -> Vec<f32> {
        let w = self.mean.len();
        x.chunks_exact(w)
            .flat_map(|r| {
                r.iter()
                    .enumerate()
                    .map(|(j, v)| (v - self.mean[j]) / self.std[j])
            })
            .collect()
    }

    fn accuracy_normalised(&mut self, x: &[f32], y: &[usize]) -> f32 {
        let logits = self.net.forward(x, y.len(), &mut self.cache);
        let k = self.k;
        let hits = logits
            .chunks_exact(k)
            .zip(y)
            .filter(|(row, &t)| argmax(row) == t)
            .count();
        hits as f32 / y.len().max(1) as f32
    }

    /// Number of modes.
    pub fn num_modes(&self) -> usize {
        self.k
    }

    /// Predicted modes of `features: [n, obs + act]` (see [`features`]).
    pub fn predict(&mut self, features: &[f32]) -> Vec<usize> {
        let w = self.mean.len();
        let n = features.len() / w;
        let x = self.normalise(features);
        let logits = self.net.forward(&x, n, &mut self.cache);
        logits.chunks_exact(self.k).map(argmax).collect()
    }

    /// Saves to a safetensors file (`classifier.*`, with the normalisation).
    pub fn save(&self, path: &std::path::Path) -> Result<()> {
        let mut st = TensorStore::default();
        for (n, s, v) in self.net.tensors("classifier") {
            st.insert(n, s, v);
        }
        st.insert("classifier.input_mean", vec![self.mean.len()], &self.mean);
        st.insert("classifier.input_std", vec![self.std.len()], &self.std);
        st.metadata.insert(
            "mlp".into(),
            serde_json::to_string(self.net.config()).unwrap(),
        );
        st.metadata
            .insert("heldout_accuracy".into(), self.heldout_accuracy.to_string());
        st.save(path)
    }

    /// Loads what [`BehaviourClassifier::save`] wrote.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let st = TensorStore::load(path)?;
        let cfg: MlpConfig = serde_json::from_str(
            st.metadata
                .get("mlp")
                .ok_or_else(|| Error::format(path, "no `mlp` metadata"))?,
        )
        .map_err(|e| Error::format(path, e.to_string()))?;
        let mut net = Mlp::new(cfg, &mut seeded(0))?;
        net.load("classifier", &st)?;
        let w = net.input_dim();
        Ok(BehaviourClassifier {
            k: net.output_dim(),
            mean: st.get("classifier.input_mean", &[w])?.to_vec(),
            std: st.get("classifier.input_std", &[w])?.to_vec(),
            heldout_accuracy: st
                .metadata
                .get("heldout_accuracy")
                .and_then(|s| s.parse().ok())
                .unwrap_or(f32::NAN),
            heldout_confusion: st
                .metadata
                .get("heldout_confusion")
                .and_then(|s| serde_json::from_str(s).ok())
                .unwrap_or_default(),
            net,
            cache: MlpCache::default(),
        })
    }
}

fn gather_rows(x: &[f32], w: usize, idx: &[usize]) -> Vec<f32> {
    let mut out = Vec::new();
    gather(x, w, idx, &mut out);
    out
}

/// Index of the largest entry.
pub fn argmax(row: &[f32]) -> usize {
    (0..row.len())
        .max_by(|&a, &b| row[a].total_cmp(&row[b]))
        .unwrap_or(0)
}
