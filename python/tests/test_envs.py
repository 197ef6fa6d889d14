import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import imitate


@pytest.mark.parametrize("env_id", imitate.env_names())
def test_every_builtin_env_passes_the_gymnasium_checker(env_id):
    env = imitate.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unbounded Box, no render modes: expected
        check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs) and 0 <= info["mode"] < env.num_modes


def test_a_fixed_mode_and_the_mode_option_reach_the_env():
    env = imitate.make("trajectory2d", mode=2)
    assert all(env.reset(seed=s)[1]["mode"] == 2 for s in range(5))
    _, info = env.reset(seed=0, options={"mode": 1})
    assert info["mode"] == 1
    _, r, term, trunc, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
    assert info["mode"] == 1 and info["eval_reward"] <= 0.0 and not term and not trunc
    with pytest.raises(ValueError, match="mode 7 outside 0..4"):
        env.reset(options={"mode": 7})


def test_an_episode_ends_at_the_time_limit_and_seeds_repeat():
    env = imitate.make("trajectory2d")
    env.reset(seed=0)
    steps, done = 0, False
    while not done:
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        steps, done = steps + 1, term or trunc
    assert steps == env.max_episode_steps == 60
    a, _ = imitate.make("reacher6").reset(seed=11)
    b, _ = imitate.make("reacher6").reset(seed=11)
    c, _ = imitate.make("reacher6").reset(seed=12)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_vector_form_steps_every_copy():
    venv = imitate.make_vec("trajectory2d", num_envs=3)
    obs, info = venv.reset(seed=0)
    assert obs.shape == (3, 10)
    obs, r, term, trunc, info = venv.step(np.ones((3, 2), dtype=np.float32))
    assert obs.shape == (3, 10) and r.shape == (3,)
    venv.close()


def test_errors_from_rust_keep_their_messages():
    with pytest.raises(imitate.ImitateError, match=r"unknown environment `nope` \(known: trajectory2d"):
        imitate.make("nope")
    with pytest.raises(imitate.ImitateError, match="num_modes"):
        imitate.make("trajectory2d", num_modes=0)
    with pytest.raises(imitate.ImitateError, match="`colour`: unknown parameter"):
        imitate.make("trajectory2d", colour=3)
    env = imitate.make("trajectory2d")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not finite"):
        env.step(np.array([np.nan, 0.0], dtype=np.float32))


def test_the_python_port_of_the_2d_task_steps_like_the_rust_env():
    from envs import Trajectory2dPy

    rust, port = imitate.make("trajectory2d"), Trajectory2dPy()
    rng = np.random.default_rng(0)
    for mode in range(4):
        a, _ = rust.reset(seed=0, options={"mode": mode})
        b, _ = port.reset(seed=0, options={"mode": mode})
        assert np.allclose(a, b)
        for _ in range(60):
            act = rng.uniform(-1, 1, 2).astype(np.float32)
            a, _, _, ta, ia = rust.step(act)
            b, _, _, tb, ib = port.step(act)
            assert np.allclose(a, b, atol=1e-5) and ta == tb
            assert abs(ia["eval_reward"] - ib["eval_reward"]) < 1e-4
