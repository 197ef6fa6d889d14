//! The learnable skill distribution `p(c) = softmax(θ)` of Ess-InfoGAIL and
//! Elastic-InfoGAIL.
//!
//! The code `c` is a Gumbel-softmax sample of `p(c)` fed to the policy, so the
//! PPO surrogate has a gradient with respect to θ: back through the policy's
//! input (PPO's input-gradient hook) and through the sample
//! ([`gumbel_softmax_backward`]). Ess-InfoGAIL adds the gradient of the RIM
//! prior term `w·(-Σ p̄ log p(c))`, `w·(p(c) − p̄)`, which pulls `p(c)` toward
//! `Q^c`'s label estimate `p̄` on the unlabeled data (eq. 9 minimises L_RIM
//! over `p(c)` too).

use crate::nn::{Adam, AdamConfig};
use crate::rl::latent::gumbel_softmax_backward;
use crate::rl::ppo::{Ppo, PpoStats};
use crate::rl::{LatentSpace, Rollout};
use crate::rng::Rng;

/// How `p(c)` learns in one iteration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PriorLearning {
    /// Adam learning rate of θ.
    pub lr: f32,
    /// Take the surrogate's gradient in the first PPO epoch only (the authors' choice).
    pub first_epoch_only: bool,
    /// Weight `w` of the RIM prior term this iteration (`None`: not used).
    pub rim_weight: Option<f32>,
}

/// θ's optimiser.
pub struct PriorTrainer {
    opt: Adam,
}

impl PriorTrainer {
    /// An optimiser for `k` logits.
    pub fn new(lr: f32, k: usize) -> Self {
        PriorTrainer {
            opt: Adam::new(AdamConfig::lr(lr), k),
        }
    }

    /// The optimiser (its state is saved as `opt.prior` for resuming).
    pub fn optimizer(&mut self) -> &mut Adam {
        &mut self.opt
    }

    /// See [`PriorTrainer::optimizer`].
    pub fn optimizer_ref(&self) -> &Adam {
        &self.opt
    }

    /// One PPO update that also steps θ; `pbar: [K]` is `Q^c`'s mean label
    /// distribution on the unlabeled expert data this iteration (empty: none).
    #[allow(clippy::too_many_arguments)]
    pub fn ppo_update(
        &mut self,
        ppo: &mut Ppo,
        ro: &Rollout,
        latent: &mut LatentSpace,
        obs_dim: usize,
        learn: &PriorLearning,
        pbar: &[f32],
        rng: &mut Rng,
    ) -> PpoStats {
        let (k, tau, ld) = (latent.k, latent.tau, ro.latent_dim);
        let p = latent.probs();
        let inp = ro.input_dim();
        let mut dtheta = vec![0.0f32; k];
        let only_first = learn.first_epoch_only;
        // ∂L/∂input of each minibatch row -> its code's slice -> θ.
        let mut hook = |epoch: usize, idx: &[usize], dx: &[f32]| {
            if only_first && epoch > 0 {
                return;
            }
            for (j, &r) in idx.iter().enumerate() {
                if ro.off_prior[r] {
                    // A code of the uniform p(c) does not depend on θ.
                    continue;
                }
                let c = &ro.latent[r * ld..r * ld + k];
                let dc = &dx[j * inp + obs_dim..j * inp + obs_dim + k];
                gumbel_softmax_backward(c, &p, dc, tau, &mut dtheta);
            }
        };
        let stats = ppo.update(ro, rng, Some(&mut hook));
        if let (Some(w), false) = (learn.rim_weight, pbar.is_empty()) {
            // ∂/∂θ of w·(-Σ p̄ log softmax(θ)) = w·(p(c) - p̄)
            dtheta
                .iter_mut()
                .zip(p.iter().zip(pbar))
                .for_each(|(g, (p, q))| *g += w * (p - q));
        }
        self.opt.step(&mut latent.theta, &dtheta);
        stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rl::ppo::PpoConfig;
    use crate::rl::{LatentSource, SkillPrior};
    use crate::rng::{seeded, uniform};

    /// θ moves with the surrogate's gradient of the rows drawn from `p(c)`
    /// and not at all when every row's code came from the uniform mix.
    #[test]
    fn rows_drawn_off_the_prior_do_not_move_theta() {
        let (obs, act, k, n) = (3, 2, 3, 64);
        let mut rng = seeded(5);
        let mut latent = LatentSpace::new(SkillPrior::Gumbel, k, 0, 0.5);
        let mut ro = Rollout::new(n, 1, obs, act, k);
        for r in 0..n {
            let mut z = [0.0; 3];
            latent.sample(0, &mut rng, &mut z);
            ro.latent[r * k..(r + 1) * k].copy_from_slice(&z);
            let inp = &mut ro.inputs[r * (obs + k)..(r + 1) * (obs + k)];
            inp.iter_mut()
                .take(obs)
                .for_each(|x| *x = uniform(&mut rng, -1.0, 1.0));
            inp[obs..].copy_from_slice(&z);
            ro.u[r * act..(r + 1) * act]
                .iter_mut()
                .for_each(|x| *x = uniform(&mut rng, -1.0, 1.0));
            ro.advantages[r] = uniform(&mut rng, -1.0, 1.0);
            ro.logp[r] = -2.0;
        }
        let moved = |off: bool| {
            let mut ro = ro.clone();
            ro.off_prior.iter_mut().for_each(|f| *f = off);
            let mut rng = seeded(1);
            let mut ppo = Ppo::new(PpoConfig::default(), obs + k, act, &mut rng).unwrap();
            let mut lat = latent.clone();
            let learn = PriorLearning {
                lr: 0.1,
                first_epoch_only: true,
                rim_weight: None,
            };
            let mut tr = PriorTrainer::new(learn.lr, k);
            tr.ppo_update(&mut ppo, &ro, &mut lat, obs, &learn, &[], &mut rng);
            lat.theta.iter().map(|t| t.abs()).sum::<f32>()
        };
        assert!(
            moved(false) > 1e-3,
            "θ should learn from rows drawn from p(c)"
        );
        assert_eq!(moved(true), 0.0);
    }
}
