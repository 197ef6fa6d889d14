//! Generalised advantage estimation (Schulman et al., 2015), a pure function.

/// GAE(λ) over a time-major `[T, N]` rollout.
///
/// For row `r = t·N + i`: `δ = r_t + γ·(1 - terminal)·V(s_{t+1}) - V(s_t)` and
/// `A_t = δ + γλ·(1 - end_t)·A_{t+1}`, with `A_T = 0` past the last row (so the
/// last step bootstraps from `next_values` alone). A time-limit end cuts the
/// recursion but still bootstraps from the final state's value; a terminal end
/// does neither. `returns = A + V` are the TD(λ) targets of the value function.
#[allow(clippy::too_many_arguments)]
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    next_values: &[f32],
    terminated: &[bool],
    episode_end: &[bool],
    n_envs: usize,
    gamma: f32,
    lambda: f32,
    advantages: &mut [f32],
    returns: &mut [f32],
) {
    let rows = rewards.len();
    assert!(
        n_envs > 0 && rows.is_multiple_of(n_envs),
        "gae: rows must be T·N"
    );
    for s in [values, next_values, advantages as &[f32], returns as &[f32]] {
        assert_eq!(s.len(), rows, "gae: every slice must have T·N rows");
    }
    assert!(terminated.len() == rows && episode_end.len() == rows);
    let steps = rows / n_envs;
    for i in 0..n_envs {
        let mut next_adv = 0.0f32;
        for t in (0..steps).rev() {
            let r = t * n_envs + i;
            let not_term = if terminated[r] { 0.0 } else { 1.0 };
            let not_end = if episode_end[r] { 0.0 } else { 1.0 };
            let delta = rewards[r] + gamma * not_term * next_values[r] - values[r];
            next_adv = delta + gamma * lambda * not_end * next_adv;
            advantages[r] = next_adv;
            returns[r] = next_adv + values[r];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lambda_one_gives_discounted_returns_minus_value() {
        // One env, 3 steps, terminal at the end, V = 0: A = discounted reward-to-go.
        let (r, v, nv) = ([1.0, 2.0, 3.0], [0.0; 3], [0.0; 3]);
        let (mut a, mut ret) = ([0.0; 3], [0.0; 3]);
        gae(
            &r,
            &v,
            &nv,
            &[false, false, true],
            &[false, false, true],
            1,
            0.5,
            1.0,
            &mut a,
            &mut ret,
        );
        // t2: 3; t1: 2 + 0.5·3 = 3.5; t0: 1 + 0.5·3.5 = 2.75
        assert_eq!(a, [2.75, 3.5, 3.0]);
        assert_eq!(ret, a);
    }

    #[test]
    fn lambda_zero_is_one_step_td() {
        let (r, v, nv) = ([1.0, 1.0], [0.5, 0.25], [0.25, 2.0]);
        let (mut a, mut ret) = ([0.0; 2], [0.0; 2]);
        gae(
            &r,
            &v,
            &nv,
            &[false; 2],
            &[false; 2],
            1,
            0.9,
            0.0,
            &mut a,
            &mut ret,
        );
        assert!((a[0] - (1.0 + 0.9 * 0.25 - 0.5)).abs() < 1e-6);
        assert!((a[1] - (1.0 + 0.9 * 2.0 - 0.25)).abs() < 1e-6);
        assert!((ret[1] - (1.0 + 0.9 * 2.0)).abs() < 1e-6);
    }

    #[test]
    fn truncation_bootstraps_but_termination_does_not_and_envs_are_independent() {
        // Two envs interleaved: env 0 truncates at t0, env 1 terminates at t0.
        let r = [0.0, 0.0, 1.0, 1.0];
        let v = [0.0; 4];
        let nv = [10.0, 10.0, 0.0, 0.0];
        let term = [false, true, false, false];
        let end = [true, true, false, false];
        let (mut a, mut ret) = ([0.0; 4], [0.0; 4]);
        gae(&r, &v, &nv, &term, &end, 2, 1.0, 1.0, &mut a, &mut ret);
        assert_eq!(a[0], 10.0); // bootstrapped from the final state, not from t1
        assert_eq!(a[1], 0.0); // terminal: no value after it
        assert_eq!(a[2], 1.0);
        assert_eq!(a[3], 1.0);
    }
}
