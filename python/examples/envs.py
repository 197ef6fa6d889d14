"""Two gymnasium envs written in Python only, with behaviour modes, as a user
would write them for imitate (used by the tests and the overhead benchmark).

The mode protocol: ``reset(options={"mode": k})`` starts an episode of mode
``k`` (drawn from the env's RNG without it) and ``info["mode"]`` reports it;
``info["eval_reward"]`` is the mode's task reward of the step.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np


class PointMass(gym.Env):
    """A point in the plane that should reach goal ``mode``: goal 0 at (+1, 0),
    goal 1 at (-1, 0). Observation: position and the step's share of the
    episode; action: a velocity in [-1, 1]^2 (times 0.05 per step)."""

    metadata = {"render_modes": []}
    goals = np.array([[1.0, 0.0], [-1.0, 0.0]], dtype=np.float32)
    num_modes = 2
    max_episode_steps = 40

    def __init__(self):
        self.observation_space = gym.spaces.Box(-5.0, 5.0, (3,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.pos = np.zeros(2, dtype=np.float32)
        self.t, self.mode = 0, 0

    def _obs(self):
        return np.array([*self.pos, self.t / self.max_episode_steps], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = options or {}
        self.mode = int(options.get("mode", self.np_random.integers(self.num_modes)))
        self.pos = self.np_random.normal(0.0, 0.02, 2).astype(np.float32)
        self.t = 0
        return self._obs(), {"mode": self.mode}

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)
        self.pos = np.clip(self.pos + 0.05 * a, -4.0, 4.0).astype(np.float32)
        self.t += 1
        dist = float(np.linalg.norm(self.pos - self.goals[self.mode]))
        info = {"mode": self.mode, "eval_reward": -dist}
        return self._obs(), 0.0, False, self.t >= self.max_episode_steps, info


def point_mass_expert(obs: np.ndarray, mode: int, rng: np.random.Generator) -> np.ndarray:
    """Heads for the mode's goal at full speed, slowing inside 0.05; a little noise."""
    d = PointMass.goals[mode] - obs[:2]
    n = np.linalg.norm(d)
    a = d / max(n, 1e-6) * min(1.0, n / 0.05)
    return np.clip(a + rng.normal(0.0, 0.1, 2), -1.0, 1.0).astype(np.float32)


class Trajectory2dPy(gym.Env):
    """A Python port of imitate's built-in ``trajectory2d`` (paper variant,
    default parameters): same observations, eval reward and episode length, so
    that the two measure the cost of stepping an env through Python."""

    metadata = {"render_modes": []}
    num_modes = 4
    max_episode_steps = 60
    history, step_len, scale, base_radius = 5, 0.1, 0.1, 5.0

    def __init__(self):
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (10,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.hist = [(0.0, 0.0)] * self.history
        self.pos, self.t, self.mode = (0.0, 0.0), 0, 0

    def circle(self, k):
        upper = (self.num_modes + 1) // 2
        side, j = (1.0, k) if k < upper else (-1.0, k - upper)
        r = self.base_radius * (j + 1)
        return (0.0, side * r), r

    def _obs(self):
        return np.array([v * self.scale for p in self.hist for v in p], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = options or {}
        self.mode = int(options.get("mode", self.np_random.integers(self.num_modes)))
        self.pos, self.t = (0.0, 0.0), 0
        self.hist = [(0.0, 0.0)] * self.history
        return self._obs(), {"mode": self.mode}

    def step(self, action):
        h = math.atan2(float(action[1]), float(action[0]))
        self.pos = (self.pos[0] + self.step_len * math.cos(h), self.pos[1] + self.step_len * math.sin(h))
        self.hist = self.hist[1:] + [self.pos]
        self.t += 1
        (cx, cy), r = self.circle(self.mode)
        er = -abs(math.hypot(self.pos[0] - cx, self.pos[1] - cy) - r)
        return self._obs(), 0.0, False, self.t >= self.max_episode_steps, {"mode": self.mode, "eval_reward": er}


def collect(env: gym.Env, expert, episodes_per_mode: dict[int, int], seed: int = 0):
    """Rolls the expert out: flat arrays (obs, actions, next_obs, episode_starts, modes)."""
    rng = np.random.default_rng(seed)
    obs, acts, nxt, starts, modes = [], [], [], [], []
    ep = 0
    for mode, count in episodes_per_mode.items():
        for _ in range(count):
            o, _ = env.reset(seed=seed * 100_003 + ep, options={"mode": mode})
            done, first = False, True
            while not done:
                a = expert(o, mode, rng)
                o2, _, term, trunc, _ = env.step(a)
                obs.append(o), acts.append(a), nxt.append(o2), starts.append(first), modes.append(mode)
                o, first, done = o2, False, term or trunc
            ep += 1
    return (np.array(obs), np.array(acts), np.array(nxt), np.array(starts), np.array(modes))
