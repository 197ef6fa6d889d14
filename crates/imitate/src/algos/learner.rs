//! The networks of a run, assembled from its config, and their checkpoints.

use super::discriminator::Discriminator;
use super::{Algo, TrainConfig};
use crate::error::{Error, Result};
use crate::nn::TensorStore;
use crate::rl::ppo::Ppo;
use crate::rl::{LatentSource, LatentSpace, SkillPrior};
use crate::rng::Rng;

/// Networks of a trained method.
pub struct Learner {
    /// Policy and value.
    pub ppo: Ppo,
    /// Discriminator and encoders (`None`: behaviour cloning).
    pub disc: Option<Discriminator>,
    /// Latent space (with the learned `p(c)`).
    pub latent: LatentSpace,
    /// The method (with networks of its own); `None`: behaviour cloning.
    pub method: Option<Box<dyn super::Method>>,
}

impl Learner {
    /// Fresh networks for `cfg` on an env with these sizes. The random
    /// stream is consumed in a fixed order: policy and value, discriminator,
    /// then the method's own networks.
    pub fn new(
        cfg: &TrainConfig,
        obs_dim: usize,
        act_dim: usize,
        num_modes: usize,
        rng: &mut Rng,
    ) -> Result<Self> {
        match super::build(cfg)? {
            Algo::Adversarial(mut method) => {
                let parts = method.parts();
                let mut latent = LatentSpace::new(
                    parts.skill_prior,
                    num_modes,
                    parts.eps_dim,
                    parts.gumbel_tau,
                );
                latent.uniform_mix = parts.uniform_mix;
                latent.straight_through = parts.gumbel_hard;
                let mut ppo_cfg = cfg.ppo.clone();
                ppo_cfg.entropy_coef += parts.entropy_bonus;
                let ppo = Ppo::new(ppo_cfg, obs_dim + latent.dim(), act_dim, rng)?;
                let qc = if parts.qc_head { num_modes } else { 0 };
                let cond = if parts.conditional { latent.k } else { 0 };
                let mut disc = Discriminator::new(
                    obs_dim + act_dim + cond,
                    qc,
                    parts.eps_dim,
                    &method.disc().shape,
                    rng,
                )?;
                let view = super::discriminator::input_view(None, obs_dim, act_dim, method.disc())?;
                disc.body.set_input_norm(view)?;
                method.build(obs_dim + act_dim, num_modes, rng)?;
                Ok(Learner {
                    ppo,
                    disc: Some(disc),
                    latent,
                    method: Some(method),
                })
            }
            Algo::Bc(_) => {
                let latent = LatentSpace::new(SkillPrior::Uniform, num_modes, 0, 0.1);
                let ppo = Ppo::new(cfg.ppo.clone(), obs_dim + latent.dim(), act_dim, rng)?;
                Ok(Learner {
                    ppo,
                    disc: None,
                    latent,
                    method: None,
                })
            }
        }
    }

    /// The standardisation of the observation columns of the policy's, the
    /// value's and the discriminator body's input (`TrainConfig::obs_norm`),
    /// from the training rows of `demos` (not the held-back split); the
    /// latent and action columns stay as they are.
    pub fn set_obs_norm(&mut self, demos: &crate::data::DemoSet) -> Result<()> {
        let t = &demos.data;
        let rows: Vec<f32> = (t.obs.chunks_exact(t.obs_dim.max(1)).zip(&t.split))
            .filter(|(_, &s)| s != crate::data::Split::HeldBack as u8)
            .flat_map(|(r, _)| r.iter().copied())
            .collect();
        // A std floor of 1e-3: a column the experts never move (a target's
        // coordinate in one mode) is centred, not divided by zero.
        let norm = crate::nn::InputNorm::fit(&rows, t.obs_dim, t.obs_dim, 1e-3)?;
        self.ppo.policy.net.set_input_norm(Some(norm.clone()))?;
        self.ppo.value.set_input_norm(Some(norm.clone()))?;
        if let (Some(d), Some(m)) = (&mut self.disc, &self.method) {
            let view =
                super::discriminator::input_view(Some(norm), t.obs_dim, t.act_dim, m.disc())?;
            d.body.set_input_norm(view)?;
        }
        Ok(())
    }

    /// All tensors in one store (`policy.*`, `value.*`, `disc.*`, `prior.theta`,
    /// and the method's own), with the algo and the config as metadata.
    pub fn to_store(&self, cfg: &TrainConfig) -> Result<TensorStore> {
        let mut st = TensorStore::default();
        self.ppo.save_into(&mut st);
        if let Some(d) = &self.disc {
            d.save_into(&mut st);
        }
        if let Some(m) = &self.method {
            m.save_into(&mut st);
        }
        if !self.latent.theta.is_empty() {
            st.insert(
                "prior.theta",
                vec![self.latent.theta.len()],
                &self.latent.theta,
            );
        }
        st.metadata.insert("algo".into(), cfg.algo.clone());
        let json =
            serde_json::to_string(cfg).map_err(|e| Error::config("config", e.to_string()))?;
        st.metadata.insert("config".into(), json);
        Ok(st)
    }

    /// Restores the tensors of [`Learner::to_store`].
    pub fn load(&mut self, st: &TensorStore) -> Result<()> {
        self.ppo.load_from(st)?;
        if let Some(d) = &mut self.disc {
            d.load_from(st)?;
        }
        if let Some(m) = &mut self.method {
            m.load_from(st)?;
        }
        if !self.latent.theta.is_empty() {
            let k = self.latent.theta.len();
            self.latent
                .theta
                .copy_from_slice(st.get("prior.theta", &[k])?);
        }
        Ok(())
    }
}

/// The config, env sizes and networks of checkpoint `checkpoint` of the run in
/// `dir`. The sizes come from the run's `env_spec.json` (a run on an env the
/// registry does not know, such as a Python env, loads too), or, for runs
/// written before that file, from the registry's env of the config.
pub fn load_run(
    dir: &crate::experiment::RunDir,
    checkpoint: &str,
) -> Result<(TrainConfig, crate::env::EnvSpec, Learner)> {
    let cfg = TrainConfig::from_run(dir)?;
    let spec = match dir.read_spec()? {
        Some(spec) => spec,
        None => crate::env::factory(&cfg.env, &cfg.env_params)?()?
            .spec()
            .clone(),
    };
    let ck = dir.checkpoint(checkpoint);
    let store = TensorStore::load(&ck)?;
    let mut learner = Learner::new(
        &cfg,
        spec.obs_dim,
        spec.act_dim,
        spec.num_modes,
        &mut crate::rng::seeded(0),
    )?;
    learner
        .load(&store)
        .map_err(|e| Error::format(&ck, format!("does not match the run's config: {e}")))?;
    Ok((cfg, spec, learner))
}
