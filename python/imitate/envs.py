"""Environments: the built-in ones as gymnasium envs, and the adapter through
which imitate's Rust loop steps a user's own gymnasium env.

A user env takes part in multi-modal imitation through two optional hooks:
``reset(options={"mode": k})`` starts an episode of behaviour mode ``k`` (the
evaluation runs code ``j`` in mode ``j``), and ``info["eval_reward"]`` is the
mode's task reward of a step (default: the step's reward). The training
reward of the adversarial methods is the discriminator's; the env's own
reward is used only where a method's ``task_reward_coef`` says so.
"""

from __future__ import annotations

import base64
import copy
import json
import pickle
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from . import _imitate

__all__ = ["ImitateEnv", "make", "make_vec", "env_names"]


def env_names() -> list[str]:
    """The ids of the built-in envs."""
    return list(_imitate.env_names())


class ImitateEnv(gym.Env):
    """A built-in imitate env (``trajectory2d``, ``reacher6``, ...) as a gymnasium env.

    Actions are in ``[-1, 1]``. ``info["mode"]`` is the episode's behaviour
    mode and ``info["eval_reward"]`` the mode's task reward of the step.
    """

    metadata = {"render_modes": []}

    def __init__(self, env_id: str = "trajectory2d", mode: int | None = None,
                 params: dict | None = None):
        self._core = _imitate.RustEnv(env_id, json.dumps(params) if params else None)
        spec = json.loads(self._core.spec_json())
        self.env_id = env_id
        self.num_modes: int = spec["num_modes"]
        self.max_episode_steps: int = spec["max_steps"]
        self.params: dict = spec["params"]
        if mode is not None and not 0 <= mode < self.num_modes:
            raise ValueError(f"mode {mode} outside 0..{self.num_modes} of env `{env_id}`")
        self.mode = mode
        self._obs_dim, self._act_dim = spec["obs_dim"], spec["act_dim"]
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (self._obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self._act_dim,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        mode = (options or {}).get("mode", self.mode)
        core_seed = int(self.np_random.integers(0, 2**63 - 1))
        obs, m = self._core.reset(core_seed, None if mode is None else int(mode))
        return np.frombuffer(obs, dtype=np.float32).copy(), {"mode": m}

    def step(self, action):
        a = np.asarray(action, dtype=np.float32).reshape(self._act_dim)
        obs, r, er, term, trunc = self._core.step(a.tobytes())
        info = {"mode": self._core.mode(), "eval_reward": er}
        pos = self._core.position()
        if pos is not None:
            info["position"] = np.array(pos, dtype=np.float32)
        return np.frombuffer(obs, dtype=np.float32).copy(), float(r), term, trunc, info


def make(env_id: str = "trajectory2d", mode: int | None = None, **params) -> ImitateEnv:
    """A built-in env; ``mode`` fixes the behaviour mode of every episode
    (default: drawn at each reset); keyword arguments set env parameters
    (``make("trajectory2d", num_modes=6)``)."""
    return ImitateEnv(env_id, mode=mode, params=params or None)


def make_vec(env_id: str = "trajectory2d", num_envs: int = 8, mode: int | None = None,
             vectorization_mode: str = "sync", **params) -> gym.vector.VectorEnv:
    """``num_envs`` copies of a built-in env as a gymnasium vector env."""
    fns = [lambda: make(env_id, mode, **params) for _ in range(num_envs)]
    if vectorization_mode == "sync":
        return gym.vector.SyncVectorEnv(fns)
    if vectorization_mode == "async":
        return gym.vector.AsyncVectorEnv(fns)
    raise ValueError(f"vectorization_mode {vectorization_mode!r}: 'sync' or 'async'")


def _box(space, what: str) -> gym.spaces.Box:
    if not isinstance(space, gym.spaces.Box):
        raise TypeError(f"the env's {what} space is {space}; imitate needs a Box "
                        "(flatten Dict spaces with gymnasium.wrappers.FlattenObservation)")
    return space


class _Adapter:
    """One user env as the Rust loop sees it: bytes of float32 in and out."""

    def __init__(self, env: gym.Env, max_steps: int):
        self.env = env
        obs_space = _box(env.observation_space, "observation")
        act_space = _box(env.action_space, "action")
        if not (np.allclose(act_space.low, -1.0) and np.allclose(act_space.high, 1.0)):
            raise ValueError(
                f"the env's action space is [{act_space.low}, {act_space.high}]; imitate's "
                "policies act in [-1, 1]: wrap the env in gymnasium.wrappers.RescaleAction(env, -1, 1) "
                "and give the demonstrations' actions in those units")
        self.obs_dim = int(np.prod(obs_space.shape))
        self.act_shape = act_space.shape
        self.act_dtype = act_space.dtype
        self.max_steps = max_steps
        self.t = 0

    def _obs(self, obs) -> bytes:
        o = np.asarray(obs, dtype=np.float32).reshape(-1)
        if o.size != self.obs_dim:
            raise ValueError(f"the env returned an observation of {o.size} values, "
                             f"its observation space has {self.obs_dim}")
        return o.tobytes()

    def reset(self, seed: int, mode: int | None):
        options = None if mode is None else {"mode": int(mode)}
        obs, info = self.env.reset(seed=int(seed), options=options)
        self.t = 0
        m = info.get("mode", 0 if mode is None else mode)
        return self._obs(obs), int(m)

    def step(self, action: bytes):
        a = np.frombuffer(action, dtype=np.float32).reshape(self.act_shape).astype(self.act_dtype)
        obs, r, term, trunc, info = self.env.step(a)
        self.t += 1
        trunc = bool(trunc) or self.t >= self.max_steps
        er = info.get("eval_reward", r)
        return self._obs(obs), float(r), float(er), bool(term), trunc

    def state(self):
        """The env (its RNG included) pickled, for a resume point; None if it cannot be."""
        try:
            return base64.b64encode(pickle.dumps((self.env, self.t))).decode()
        except Exception:  # noqa: BLE001 - not picklable: the run writes no resume points
            return None

    def set_state(self, s: str):
        self.env, self.t = pickle.loads(base64.b64decode(s))

    def close(self):
        self.env.close()


def _factory_of(env: Any) -> tuple[Callable[[], gym.Env], int | None]:
    """A callable making fresh copies of the user's env, and the number of
    envs it implies (a vector env's ``num_envs``)."""
    if isinstance(env, gym.vector.VectorEnv):
        fns = getattr(env, "env_fns", None)
        if not fns:
            raise TypeError("a vector env without env_fns: pass a SyncVectorEnv, an "
                            "AsyncVectorEnv or a callable that returns a new env")
        return fns[0], env.num_envs
    if isinstance(env, gym.Env):
        try:
            template = copy.deepcopy(env)
        except Exception as e:  # noqa: BLE001 - any failure means the same advice
            raise TypeError(f"cannot copy the env ({e}); pass a callable that returns a "
                            "new env instead") from e
        return (lambda: copy.deepcopy(template)), None
    if callable(env):
        return env, None
    raise TypeError(f"env must be a built-in id, a gymnasium env, a vector env or a "
                    f"callable returning an env; got {type(env).__name__}")


def _picklable(env: gym.Env) -> bool:
    try:
        pickle.dumps(env)
        return True
    except Exception:  # noqa: BLE001 - any failure means the same
        return False


def _python_spec(sample: gym.Env, num_modes: int, max_steps: int | None) -> dict:
    """The EnvSpec of a user env (what the Rust side needs to size networks)."""
    obs_space = _box(sample.observation_space, "observation")
    act_space = _box(sample.action_space, "action")
    unwrapped = sample.unwrapped
    if max_steps is None and sample.spec is not None:
        max_steps = sample.spec.max_episode_steps
    if max_steps is None:
        max_steps = getattr(unwrapped, "max_episode_steps", None)
    if max_steps is None:
        raise ValueError("the env has no episode limit: pass max_episode_steps= "
                         "(or register it with max_episode_steps)")
    env_modes = getattr(unwrapped, "num_modes", None)
    if env_modes is not None and int(env_modes) != num_modes:
        raise ValueError(f"the env has num_modes = {env_modes}, the demonstrations {num_modes}")
    name = sample.spec.id if sample.spec is not None else type(unwrapped).__name__
    return {
        "id": f"python:{name}",
        "obs_dim": int(np.prod(obs_space.shape)),
        "act_dim": int(np.prod(act_space.shape)),
        "num_modes": int(num_modes),
        "max_steps": int(max_steps),
        "params": {},
    }
