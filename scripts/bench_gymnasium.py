"""Steps/s of Python gymnasium v5 on the four MuJoCo tasks (one env, random actions, auto-reset),
the reference for `cargo bench -p imitate --features mujoco --bench mujoco_envs`.

    /tmp/gymvenv/bin/python scripts/bench_gymnasium.py   # venv as in record_gym_fixture.py
"""
import time

import gymnasium as gym
import numpy as np

for task in ["Reacher-v5", "Pusher-v5", "Walker2d-v5", "Humanoid-v5"]:
    env = gym.make(task)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = rng.uniform(env.action_space.low, env.action_space.high, size=(64,) + env.action_space.shape)
    best = 0.0
    for _ in range(3):
        n, t = 20000, time.perf_counter()
        for i in range(n):
            _, _, term, trunc, _ = env.step(acts[i % 64])
            if term or trunc:
                env.reset()
        best = max(best, n / (time.perf_counter() - t))
    print(f"{task}: {best:,.0f} steps/s (best of 3 x 20,000 steps)")
