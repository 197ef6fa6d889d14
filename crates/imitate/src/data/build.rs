//! Building the paper's demonstration data from per-mode experts.
//!
//! For each mode a balanced pool of `per_mode` expert steps is collected, plus
//! `label_fraction · per_mode` steps from separate episodes that form the
//! small balanced labeled set. The unlabeled training set keeps only the first
//! `imbalance_factors[k] · per_mode` steps of mode k's pool; the rest of the
//! pool is stored as held back (the evaluation classifier trains on it too).

use serde::{Deserialize, Serialize};

use super::demo::{DemoSet, Split, Transitions};
use crate::env::{Env, Expert};
use crate::error::{Error, Result};
use crate::rng::{child_seed, seeded};

/// How demonstrations are built.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DemoConfig {
    /// Expert steps collected per mode before the imbalance is applied.
    pub per_mode: usize,
    /// Ratio between the largest and the smallest mode of the unlabeled set.
    pub imbalance_ratio: f64,
    /// Labeled steps per mode as a fraction of `per_mode`.
    pub label_fraction: f64,
    /// Seed of the expert rollouts.
    pub seed: u64,
}

impl Default for DemoConfig {
    fn default() -> Self {
        DemoConfig {
            per_mode: 20_000,
            imbalance_ratio: 20.0,
            label_fraction: 0.01,
            seed: 0,
        }
    }
}

impl DemoConfig {
    fn validate(&self) -> Result<()> {
        if self.per_mode == 0 {
            return Err(Error::config("per_mode", "must be at least 1"));
        }
        if !(self.imbalance_ratio >= 1.0 && self.imbalance_ratio.is_finite()) {
            return Err(Error::config(
                "imbalance_ratio",
                "must be a finite number >= 1",
            ));
        }
        if !(0.0..=1.0).contains(&self.label_fraction) {
            return Err(Error::config("label_fraction", "must lie in [0, 1]"));
        }
        Ok(())
    }
}

/// Fraction of each mode kept in the unlabeled set.
///
/// The modes are split into `G = min(3, K)` consecutive groups as evenly as
/// possible, earlier groups taking the remainder (numpy's `array_split`), and
/// group `g` keeps `ratio^(-g/(G-1))`. For K = 4 and ratio 20 this is the
/// authors' `[1, 1, 0.224, 0.05]`; K = 6 gives `[1, 1, .224, .224, .05, .05]`.
pub fn imbalance_factors(k: usize, ratio: f64) -> Vec<f64> {
    let groups = k.clamp(1, 3);
    let (base, extra) = (k / groups, k % groups);
    let mut out = Vec::with_capacity(k);
    for g in 0..groups {
        let size = base + usize::from(g < extra);
        let f = if groups == 1 {
            1.0
        } else {
            ratio.powf(-(g as f64) / (groups - 1) as f64)
        };
        out.extend(std::iter::repeat_n(f, size));
    }
    out
}

/// One finished expert episode, as the demonstrations show it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExpertEpisode {
    /// Steps.
    pub len: usize,
    /// Ran to the time limit without a terminal state (no fall).
    pub survived: bool,
    /// x displacement per second (envs with a position and physical time).
    pub vx: Option<f64>,
    /// |x at the end − x at the start|.
    pub drift: Option<f64>,
    /// Final distance to the mode's goal (envs with goals).
    pub goal_distance: Option<f64>,
}

impl ExpertEpisode {
    /// Measures the episode that just ended in `env` after `steps` steps
    /// (`x0`: the x position at its start, `terminated`: ended by a terminal state).
    pub fn measure(env: &dyn Env, x0: Option<f64>, steps: usize, terminated: bool) -> Self {
        let dx = x0.zip(env.position()).map(|(x0, p)| f64::from(p[0]) - x0);
        let moving = dx.zip(env.dt());
        ExpertEpisode {
            len: steps,
            survived: !terminated && steps >= env.spec().max_steps,
            vx: moving.map(|(dx, dt)| dx / (steps as f64 * dt)),
            drift: moving.map(|(dx, _)| dx.abs()),
            goal_distance: env.goal_distance(),
        }
    }

    /// The x position where an episode starts (for [`ExpertEpisode::measure`]).
    pub fn start_x(env: &dyn Env) -> Option<f64> {
        env.position().map(|p| f64::from(p[0]))
    }
}

/// Mean of `f` over `eps`, if every episode has it.
pub fn mean_of(eps: &[ExpertEpisode], f: impl Fn(&ExpertEpisode) -> Option<f64>) -> Option<f64> {
    let v: Vec<f64> = eps.iter().filter_map(f).collect();
    (!v.is_empty() && v.len() == eps.len()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Per-mode summary of [`ExpertEpisode`]s (what `imitate demos` prints).
pub fn summarize_episodes(eps: &[ExpertEpisode]) -> serde_json::Value {
    let n = eps.len().max(1) as f64;
    serde_json::json!({
        "episodes": eps.len(),
        "survival": eps.iter().filter(|e| e.survived).count() as f64 / n,
        "mean_len": eps.iter().map(|e| e.len as f64).sum::<f64>() / n,
        "mean_vx": mean_of(eps, |e| e.vx),
        "mean_drift": mean_of(eps, |e| e.drift),
        "mean_goal_distance": mean_of(eps, |e| e.goal_distance),
    })
}

/// Runs `expert` in `mode` until exactly `rows` transitions are collected
/// (the last episode may be cut). Episode ids start at `first_episode`.
pub fn collect_expert(
    env: &mut dyn Env,
    expert: &mut dyn Expert,
    mode: usize,
    rows: usize,
    seed: u64,
    first_episode: i64,
) -> Transitions {
    collect_expert_logged(
        env,
        expert,
        mode,
        rows,
        seed,
        first_episode,
        &mut Vec::new(),
    )
}

/// [`collect_expert`], adding every episode that finished (not the one cut
/// by `rows`) to `log`.
pub fn collect_expert_logged(
    env: &mut dyn Env,
    expert: &mut dyn Expert,
    mode: usize,
    rows: usize,
    seed: u64,
    first_episode: i64,
    log: &mut Vec<ExpertEpisode>,
) -> Transitions {
    let spec = env.spec().clone();
    let mut out = Transitions::new(spec.obs_dim, spec.act_dim);
    let mut rng = seeded(seed);
    let mut obs = vec![0.0; spec.obs_dim];
    let mut next = vec![0.0; spec.obs_dim];
    let mut act = vec![0.0; spec.act_dim];
    let mut ep = first_episode;
    while out.len() < rows {
        env.reset(child_seed(seed, ep as u64), Some(mode), &mut obs);
        let x0 = ExpertEpisode::start_x(env);
        let mut steps = 0usize;
        loop {
            expert.act(env, &obs, mode, &mut rng, &mut act);
            act.iter_mut().for_each(|a| *a = a.clamp(-1.0, 1.0));
            let r = env.step(&act, &mut next);
            out.push(
                &obs,
                &act,
                &next,
                ep,
                r.done(),
                -1,
                mode as i64,
                Split::HeldBack,
            );
            std::mem::swap(&mut obs, &mut next);
            steps += 1;
            if r.done() {
                log.push(ExpertEpisode::measure(env, x0, steps, r.terminated));
            }
            if r.done() || out.len() >= rows {
                break;
            }
        }
        ep += 1;
    }
    out
}

/// Collects the full demonstration set with one expert per mode.
pub fn build_demo_set(
    env: &mut dyn Env,
    expert: &mut dyn Expert,
    cfg: &DemoConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<DemoSet> {
    cfg.validate()?;
    let spec = env.spec().clone();
    let k = spec.num_modes;
    let factors = imbalance_factors(k, cfg.imbalance_ratio);
    let n_labeled = (cfg.label_fraction * cfg.per_mode as f64).round() as usize;
    let mut data = Transitions::new(spec.obs_dim, spec.act_dim);
    let mut next_episode = 0i64;
    let mut kept = Vec::new();
    let mut episodes = Vec::new();
    for (mode, &factor) in factors.iter().enumerate() {
        let seed = child_seed(cfg.seed, mode as u64);
        let mut log = Vec::new();
        let mut pool = collect_expert_logged(
            env,
            expert,
            mode,
            cfg.per_mode,
            seed,
            next_episode,
            &mut log,
        );
        episodes.push(summarize_episodes(&log));
        next_episode = pool.episode.last().map_or(next_episode, |e| e + 1);
        let keep = ((factor * cfg.per_mode as f64).round() as usize).max(1);
        kept.push(keep);
        pool.split[..keep]
            .iter_mut()
            .for_each(|s| *s = Split::Unlabeled as u8);
        data.extend(&pool);
        if n_labeled > 0 {
            let mut lab = collect_expert(
                env,
                expert,
                mode,
                n_labeled,
                child_seed(seed, 0xABCD),
                next_episode,
            );
            next_episode = lab.episode.last().map_or(next_episode, |e| e + 1);
            lab.split.iter_mut().for_each(|s| *s = Split::Labeled as u8);
            lab.label.iter_mut().for_each(|l| *l = mode as i64);
            data.extend(&lab);
        }
        progress(mode + 1, k);
    }
    let info = serde_json::json!({
        "builder": "imitate demos",
        "config": cfg,
        "imbalance_factors": factors,
        "unlabeled_per_mode": kept,
        "labeled_per_mode": n_labeled,
        "expert_episodes_per_mode": episodes,
        "experts": expert.source().map(|d| d.display().to_string()),
    });
    Ok(DemoSet {
        env_id: spec.id.clone(),
        env_params: spec.params.clone(),
        num_modes: k,
        data,
        info,
        source: None,
    })
}

/// The paper's demonstration sizes: (expert steps per mode before the
/// imbalance, labeled fraction). Reacher and the 2D task follow the authors'
/// code (100,000 / 20,000 steps per mode); the label fractions are the
/// paper's defaults (section 4.2); the other sizes are ours (the code has
/// none): 50 episodes per mode of Walker2d, 20 of Humanoid (348-wide
/// observations), 500 of Pusher.
pub fn paper_demo_sizes(env: &str) -> (usize, f64) {
    match env {
        "reacher6" => (100_000, 0.005),
        "pusher6" => (50_000, 0.01),
        "walker2d" => (50_000, 0.01),
        "humanoid" => (20_000, 0.02),
        _ => (20_000, 0.01),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{make, make_expert};

    #[test]
    fn factors_match_the_authors_grouping() {
        let r = |v: Vec<f64>| {
            v.iter()
                .map(|x| (x * 1000.0).round() / 1000.0)
                .collect::<Vec<_>>()
        };
        assert_eq!(r(imbalance_factors(4, 20.0)), vec![1.0, 1.0, 0.224, 0.05]);
        assert_eq!(
            r(imbalance_factors(6, 20.0)),
            vec![1.0, 1.0, 0.224, 0.224, 0.05, 0.05]
        );
        assert_eq!(r(imbalance_factors(3, 20.0)), vec![1.0, 0.224, 0.05]);
        assert_eq!(r(imbalance_factors(2, 20.0)), vec![1.0, 0.05]);
        assert_eq!(imbalance_factors(1, 20.0), vec![1.0]);
    }

    #[test]
    fn demo_set_has_the_paper_split_and_round_trips() {
        let mut env = make("trajectory2d", None).unwrap();
        let mut ex = make_expert(env.spec()).unwrap();
        let cfg = DemoConfig {
            per_mode: 1000,
            ..Default::default()
        };
        let set = build_demo_set(env.as_mut(), ex.as_mut(), &cfg, &mut |_, _| {}).unwrap();
        assert_eq!(set.counts(Split::Unlabeled), vec![1000, 1000, 224, 50]);
        assert_eq!(set.counts(Split::Labeled), vec![10; 4]);
        let lab = set.data.of_split(Split::Labeled);
        assert!(lab.label.iter().zip(&lab.mode).all(|(l, m)| l == m));
        assert!(set
            .data
            .of_split(Split::Unlabeled)
            .label
            .iter()
            .all(|&l| l == -1));

        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.npz");
        set.save(&p, false).unwrap();
        let mut back = DemoSet::load_for(&p, env.spec()).unwrap();
        assert_eq!(back.source.as_deref(), Some(p.as_path()));
        back.source = None;
        assert_eq!(back, set);
        // never overwritten silently
        assert!(matches!(set.save(&p, false), Err(Error::Exists(_))));
        // a file for other env parameters is refused
        let other = make("trajectory2d-code", None).unwrap();
        let err = DemoSet::load_for(&p, other.spec()).unwrap_err();
        assert!(matches!(err, Error::EnvMismatch { .. }), "{err}");
    }

    #[test]
    fn missing_and_broken_files_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let err = DemoSet::load(&dir.path().join("nope.npz"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("nope.npz"), "{err}");
        let p = dir.path().join("bad.npz");
        let mut m = std::collections::BTreeMap::new();
        m.insert(
            "obs".to_string(),
            crate::data::npz::Array::f32(vec![1, 1], vec![f32::NAN]),
        );
        crate::data::npz::write_npz(&p, &m).unwrap();
        let err = DemoSet::load(&p).unwrap_err().to_string();
        assert!(err.contains("missing key"), "{err}");
    }

    #[test]
    fn non_finite_or_out_of_range_rows_are_refused() {
        let mut env = make("trajectory2d", None).unwrap();
        let mut ex = make_expert(env.spec()).unwrap();
        let cfg = DemoConfig {
            per_mode: 100,
            ..Default::default()
        };
        let good = build_demo_set(env.as_mut(), ex.as_mut(), &cfg, &mut |_, _| {}).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let mut bad = good.clone();
        bad.data.obs[3] = f32::NAN;
        let err = bad
            .save(&dir.path().join("nan.npz"), false)
            .unwrap_err()
            .to_string();
        assert!(err.contains("non-finite value in obs"), "{err}");
        let mut bad = good.clone();
        bad.data.label[0] = 7;
        let err = bad
            .save(&dir.path().join("label.npz"), false)
            .unwrap_err()
            .to_string();
        assert!(err.contains("label 7"), "{err}");
        assert!(!dir.path().join("nan.npz").exists());
    }
}
