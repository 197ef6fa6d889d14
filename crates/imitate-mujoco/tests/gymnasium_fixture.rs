//! Replays gymnasium v5 episodes recorded by `scripts/record_gym_fixture.py`
//! (same initial state, same raw actions) and requires the same observations,
//! rewards, termination flags and velocities to within 1e-9.

use imitate_mujoco::gym::{GymEnv, Kind};
use serde_json::Value;

const FIXTURE: &str = include_str!("fixtures/gymnasium_v5.json");

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn replay(kind: Kind) -> usize {
    let rec: Value = serde_json::from_str(FIXTURE).unwrap();
    assert_eq!(rec["mujoco"], "3.17.0");
    let episodes = rec["tasks"][kind.gym_id()].as_array().unwrap();
    let mut checked = 0;
    for (e, ep) in episodes.iter().enumerate() {
        let mut env = GymEnv::new(kind).unwrap();
        env.set_state(&floats(&ep["qpos"]), &floats(&ep["qvel"]))
            .unwrap();
        let mut obs = vec![0.0; env.obs_dim()];
        let actions = ep["actions"].as_array().unwrap();
        for (t, a) in actions.iter().enumerate() {
            let step = env.step(&floats(a), &mut obs);
            let want = floats(&ep["obs"][t]);
            assert_eq!(want.len(), obs.len(), "{kind:?} obs width");
            for (i, (g, w)) in obs.iter().zip(&want).enumerate() {
                assert!(
                    (g - w).abs() <= 1e-9,
                    "{kind:?} episode {e} step {t} obs[{i}]: {g} vs gymnasium {w}"
                );
            }
            let r = ep["rewards"][t].as_f64().unwrap();
            assert!(
                (step.reward - r).abs() <= 1e-9,
                "{kind:?} {e}/{t} reward {} vs {r}",
                step.reward
            );
            let xv = ep["x_velocity"][t].as_f64().unwrap();
            assert!(
                (step.x_velocity - xv).abs() <= 1e-9,
                "{kind:?} {e}/{t} x velocity"
            );
            assert_eq!(
                step.terminated,
                ep["terminated"][t].as_bool().unwrap(),
                "{kind:?} {e}/{t}"
            );
            checked += 1;
        }
    }
    checked
}

#[test]
fn reacher_matches_gymnasium() {
    assert_eq!(replay(Kind::Reacher), 75);
}

#[test]
fn pusher_matches_gymnasium() {
    assert_eq!(replay(Kind::Pusher), 50);
}

#[test]
fn walker2d_matches_gymnasium() {
    assert_eq!(replay(Kind::Walker2d), 50);
}

#[test]
fn humanoid_matches_gymnasium() {
    assert_eq!(replay(Kind::Humanoid), 12);
}

#[test]
fn a_wrong_state_length_is_an_error() {
    let mut env = GymEnv::new(Kind::Reacher).unwrap();
    let err = env.set_state(&[0.0; 3], &[0.0; 4]).unwrap_err().to_string();
    assert!(
        err.contains("Reacher-v5") && err.contains("(4, 4)"),
        "{err}"
    );
}
