"""Records gymnasium v5 MuJoCo steps for the physics fixture test of imitate-mujoco.

Run once (the output is committed):
    python3 -m venv /tmp/gymvenv && /tmp/gymvenv/bin/pip install mujoco==3.17.0 "gymnasium[mujoco]==1.4.0" packaging
    /tmp/gymvenv/bin/python scripts/record_gym_fixture.py crates/imitate-mujoco/tests/fixtures/gymnasium_v5.json

For each task: a few episodes from gymnasium's own seeded reset state, with random actions drawn
up to 1.5x beyond the action bounds (MuJoCo clamps ctrl; the costs use the raw action). Per step it
stores the observation, reward, terminated flag and the x velocity (Walker2d, Humanoid).
"""
import json
import sys

import gymnasium as gym
import mujoco
import numpy as np

TASKS = {"Reacher-v5": (3, 25), "Pusher-v5": (2, 25), "Walker2d-v5": (2, 25), "Humanoid-v5": (1, 12)}


def main(out):
    assert mujoco.__version__ == "3.17.0", mujoco.__version__
    rng = np.random.default_rng(1234)
    record = {"mujoco": mujoco.__version__, "gymnasium": gym.__version__, "tasks": {}}
    for task, (episodes, steps) in TASKS.items():
        env = gym.make(task).unwrapped
        eps = []
        for e in range(episodes):
            env.reset(seed=100 + e)
            qpos, qvel = env.data.qpos.copy(), env.data.qvel.copy()
            high = env.action_space.high
            actions, obs, rewards, terminated, xvel = [], [], [], [], []
            for _ in range(steps):
                a = rng.uniform(-1.5 * high, 1.5 * high)
                o, r, term, _, info = env.step(a)
                actions.append(a.tolist())
                obs.append(o.tolist())
                rewards.append(float(r))
                terminated.append(bool(term))
                xvel.append(float(info.get("x_velocity", 0.0)))
            eps.append({"qpos": qpos.tolist(), "qvel": qvel.tolist(), "actions": actions, "obs": obs,
                        "rewards": rewards, "terminated": terminated, "x_velocity": xvel})
        record["tasks"][task] = eps
    with open(out, "w") as f:
        json.dump(record, f)


if __name__ == "__main__":
    main(sys.argv[1])
