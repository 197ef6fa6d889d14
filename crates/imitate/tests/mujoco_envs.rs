//! The multi-goal MuJoCo tasks (the `mujoco` feature): shapes, resets,
//! reachability of every Reacher target by a hand-written controller, distinct
//! locomotion rewards, parallel envs, and their place in the registry.
#![cfg(feature = "mujoco")]

use imitate::env::mujoco::{make, ReacherConfig, MUJOCO_ENVS};
use imitate::env::{Env, VecEnv};

fn make_boxed(name: &str, params: Option<&serde_json::Value>) -> imitate::Result<Box<dyn Env>> {
    imitate::env::make(name, params)
}

#[test]
fn the_registry_opens_every_mujoco_env_by_name() {
    for name in MUJOCO_ENVS {
        assert!(imitate::env::names().contains(name));
        let f = imitate::env::factory(name, &Default::default()).unwrap();
        assert_eq!(f().unwrap().spec().id, *name);
    }
    let e = imitate::env::make("walker3d", None)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("walker3d") && e.contains("humanoid"), "{e}");
}

#[test]
fn specs_have_the_documented_shapes() {
    let want = [
        ("reacher6", 6, 2, 6, 50),
        ("pusher6", 20, 7, 6, 100),
        ("walker2d", 17, 6, 3, 1000),
        ("humanoid", 348, 17, 3, 1000),
    ];
    for (name, obs, act, modes, steps) in want {
        let mut env = make(name, None).unwrap();
        let s = env.spec().clone();
        assert_eq!(
            (s.obs_dim, s.act_dim, s.num_modes, s.max_steps),
            (obs, act, modes, steps),
            "{name}"
        );
        let mut o = vec![f32::NAN; obs];
        assert_eq!(env.reset(3, Some(modes - 1), &mut o), modes - 1);
        assert!(o.iter().all(|x| x.is_finite()), "{name}: {o:?}");
        let r = env.step(&vec![0.5; act], &mut o);
        assert!(r.reward.is_finite() && r.eval_reward.is_finite(), "{name}");
    }
    assert_eq!(MUJOCO_ENVS.len(), 4);
}

#[test]
fn bad_names_and_parameters_are_errors() {
    let e = make("reacher7", None).err().unwrap().to_string();
    assert!(e.contains("reacher7") && e.contains("reacher6"), "{e}");
    let e = make("reacher6", Some(&serde_json::json!({"radius": 1})))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("radius") && e.contains("target_radius"), "{e}");
    assert!(make("reacher6", Some(&serde_json::json!({"num_modes": 0}))).is_err());
}

/// Inverse kinematics plus a PD controller reaches every target from random
/// initial angles: the targets are physically reachable and distinct.
#[test]
fn every_reacher_target_is_reachable() {
    let cfg = ReacherConfig::default();
    let (l1, l2) = (0.1, 0.11);
    for k in 0..cfg.num_modes {
        for seed in 0..3 {
            let mut env = make("reacher6", None).unwrap();
            let mut o = vec![0.0; 6];
            env.reset(seed, Some(k), &mut o);
            let [x, y] = cfg.target(k);
            let c1 = (x * x + y * y - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
            let q1: f64 = c1.acos();
            let q0 = y.atan2(x) - (l2 * q1.sin()).atan2(l1 + l2 * q1.cos());
            let mut rewards = 0.0;
            for _ in 0..50 {
                let q = env.gym().sim.data.qpos();
                let v = env.gym().sim.data.qvel();
                let wrap = |a: f64| {
                    (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
                        - std::f64::consts::PI
                };
                let a0 = (2.0 * wrap(q0 - q[0]) - 0.3 * v[0]).clamp(-1.0, 1.0);
                let a1 = (2.0 * wrap(q1 - q[1]) - 0.3 * v[1]).clamp(-1.0, 1.0);
                rewards += env.step(&[a0 as f32, a1 as f32], &mut o).eval_reward;
            }
            let d = env.goal_distance().unwrap();
            assert!(
                d < 0.01,
                "target {k} seed {seed}: final distance {d}, return {rewards}"
            );
            // Distinct: every other target is far.
            let tip = env.position().unwrap();
            for j in (0..cfg.num_modes).filter(|&j| j != k) {
                let t = cfg.target(j);
                let dj = ((tip[0] as f64 - t[0]).powi(2) + (tip[1] as f64 - t[1]).powi(2)).sqrt();
                assert!(dj > 0.1, "target {k} is close to target {j}");
            }
        }
    }
}

#[test]
fn locomotion_modes_score_the_same_motion_differently() {
    for name in ["walker2d", "humanoid"] {
        let mut sums = [0.0f32; 3];
        for (m, sum) in sums.iter_mut().enumerate() {
            let mut env = make(name, None).unwrap();
            let n = env.spec().act_dim;
            let mut o = vec![0.0; env.spec().obs_dim];
            env.reset(7, Some(m), &mut o);
            for t in 0..20 {
                let a: Vec<f32> = (0..n).map(|i| ((t * n + i) as f32 * 0.7).sin()).collect();
                *sum += env.step(&a, &mut o).eval_reward;
            }
        }
        // Same seed and actions: only the mode's velocity term differs; balance
        // is never better than both directed modes.
        assert!(sums[0] != sums[1], "{name}: {sums:?}");
        assert!(sums[2] <= sums[0].max(sums[1]) + 1e-4, "{name}: {sums:?}");
    }
}

#[test]
fn threads_give_the_same_rollout_as_one() {
    let run = |threads: usize| {
        let envs = (0..4)
            .map(|_| make_boxed("walker2d", None).unwrap())
            .collect();
        let mut v = VecEnv::new(envs, 11);
        v.threads = threads;
        v.reset_all().unwrap();
        let n = v.len() * v.spec().act_dim;
        let mut out = Vec::new();
        for t in 0..30 {
            let a: Vec<f32> = (0..n).map(|i| ((t * n + i) as f32).cos()).collect();
            v.step(&a).unwrap();
            out.extend_from_slice(v.obs());
        }
        out
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn policy_evaluation_reports_survival_speed_and_drift() {
    use imitate::rl::expert::evaluate_policy_noisy;
    use imitate::rl::{GaussianPolicy, PolicyConfig};
    let mut env = make_boxed("walker2d", None).unwrap();
    let spec = env.spec().clone();
    let mut p = GaussianPolicy::new(
        spec.obs_dim,
        spec.act_dim,
        &PolicyConfig::default(),
        &mut imitate::rng::seeded(3),
    )
    .unwrap();
    // An untrained policy with the demonstrations' noise falls quickly.
    let ev = evaluate_policy_noisy(env.as_mut(), &mut p, &Default::default(), 0, 5, 1, 0.1);
    assert!(ev.survival < 1.0 && ev.len < 1000.0, "{ev:?}");
    let (vx, drift) = (ev.mean_vx.unwrap(), ev.x_drift.unwrap());
    assert!(
        vx.is_finite() && drift.is_finite() && drift >= 0.0,
        "{ev:?}"
    );
    // The 2D task has no physical time: no speed, every episode to the time limit.
    let mut e2 = imitate::env::make("trajectory2d", None).unwrap();
    let s2 = e2.spec().clone();
    let mut p2 = GaussianPolicy::new(
        s2.obs_dim,
        s2.act_dim,
        &PolicyConfig::default(),
        &mut imitate::rng::seeded(3),
    )
    .unwrap();
    let ev2 = evaluate_policy_noisy(e2.as_mut(), &mut p2, &Default::default(), 0, 2, 1, 0.0);
    assert_eq!(ev2.survival, 1.0);
    assert!(ev2.mean_vx.is_none());
}
