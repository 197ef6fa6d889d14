"""Demonstrations: the project's ``.npz`` files, numpy arrays and Minari datasets.

In a set, every row is a transition ``(obs, action, next_obs)`` of one
episode. An episode may carry a *label* (the behaviour mode the learner is
told; most are unlabeled, ``-1``) and a ground-truth *mode* (used only to
train the evaluation's behaviour classifier). Labeled episodes form the small
labeled set, the rest the unlabeled set, as in the paper.
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from . import _imitate

__all__ = ["Demos", "load_demos"]

_UNLABELED, _LABELED = 0, 1


def _per_row(values, name: str, n_rows: int, episode: np.ndarray, n_eps: int) -> np.ndarray:
    """``values`` given per row or per episode, as one int64 per row (-1 where absent)."""
    if values is None:
        return np.full(n_rows, -1, dtype=np.int64)
    v = np.asarray(values)
    if v.ndim != 1 or not np.issubdtype(v.dtype, np.integer):
        raise ValueError(f"{name}: a 1-D integer array per row ({n_rows}) or per episode "
                         f"({n_eps}); got shape {v.shape}, dtype {v.dtype}")
    if v.shape[0] == n_eps and n_eps != n_rows:
        return v.astype(np.int64)[episode]
    if v.shape[0] != n_rows:
        raise ValueError(f"{name}: {v.shape[0]} values, expected one per row ({n_rows}) "
                         f"or one per episode ({n_eps})")
    v = v.astype(np.int64)
    starts = np.r_[True, episode[1:] != episode[:-1]]
    first = v[starts][episode]
    bad = np.flatnonzero(first != v)
    if bad.size:
        raise ValueError(f"{name} changes inside episode {episode[bad[0]]} (row {bad[0]}): "
                         "an episode shows one behaviour mode")
    return v


class Demos:
    """A validated demonstration set (the checks are those of ``imitate demos`` /
    ``imitate train`` on a file)."""

    def __init__(self, data: "_imitate.DemoData"):
        self._data = data
        self._arrays: dict[str, np.ndarray] | None = None

    # -- constructors --------------------------------------------------------
    @classmethod
    def load(cls, path: str | os.PathLike) -> "Demos":
        """Reads a ``.npz`` written by ``imitate demos`` or :meth:`save`."""
        return cls(_imitate.DemoData.load(os.fspath(path)))

    @classmethod
    def build(cls, env_id: str = "trajectory2d", *, per_mode: int | None = None,
              imbalance_ratio: float | None = None, label_fraction: float | None = None,
              seed: int | None = None, **params) -> "Demos":
        """Demonstrations of a built-in env by its experts, as ``imitate demos`` builds them."""
        return cls(_imitate.DemoData.build(env_id, json.dumps(params) if params else None,
                                           per_mode, imbalance_ratio, label_fraction, seed))

    @classmethod
    def from_arrays(cls, obs, actions, episode_starts, labels=None, *, modes=None,
                    next_obs=None, num_modes: int | None = None) -> "Demos":
        """A set from flat arrays in the convention of gymnasium and Stable-Baselines3.

        - ``obs [N, obs_dim]``, ``actions [N, act_dim]`` (in ``[-1, 1]``),
          ``episode_starts [N]`` (True on the first row of each episode).
        - ``labels``: the mode the learner may see, per row or per episode,
          ``-1`` for unlabeled (default: all unlabeled).
        - ``modes``: ground-truth modes for the evaluation classifier, per row or
          per episode (default: the labels).
        - ``next_obs [N, obs_dim]``: the observation after each row. Without it
          the last row of every episode only gives the final observation of
          the row before (its action is not used).
        - ``num_modes``: the number of behaviour modes (default: counted from
          labels and modes).
        """
        obs = np.asarray(obs, dtype=np.float32)
        actions = np.asarray(actions, dtype=np.float32)
        if obs.ndim == 1:
            obs = obs[:, None]
        if actions.ndim == 1:
            actions = actions[:, None]
        if obs.ndim != 2 or actions.ndim != 2:
            raise ValueError(f"obs must be [N, obs_dim] and actions [N, act_dim]; got {obs.shape} and {actions.shape}")
        n = obs.shape[0]
        if actions.shape[0] != n:
            raise ValueError(f"obs has {n} rows, actions {actions.shape[0]}")
        starts = np.asarray(episode_starts).astype(bool).reshape(-1)
        if starts.shape[0] != n:
            raise ValueError(f"episode_starts has {starts.shape[0]} values, obs {n} rows")
        if n == 0:
            raise ValueError("no rows")
        if not starts[0]:
            raise ValueError("episode_starts[0] must be True (the first row starts an episode)")
        episode = np.cumsum(starts) - 1
        n_eps = int(episode[-1]) + 1
        lab = _per_row(labels, "labels", n, episode, n_eps)
        mod = _per_row(modes, "modes", n, episode, n_eps) if modes is not None else lab.copy()
        if next_obs is None:
            # Row t's next observation is row t+1's, inside an episode.
            last = np.r_[starts[1:], True]
            keep = ~last
            lengths = np.bincount(episode, minlength=n_eps)
            if (lengths < 2).any():
                e = int(np.flatnonzero(lengths < 2)[0])
                raise ValueError(f"episode {e} has one row: without next_obs an episode needs "
                                 "at least two (the last gives only the final observation)")
            nxt = np.roll(obs, -1, axis=0)[keep]
            obs, actions, episode, lab, mod = obs[keep], actions[keep], episode[keep], lab[keep], mod[keep]
            starts = starts[keep]
        else:
            nxt = np.asarray(next_obs, dtype=np.float32).reshape(obs.shape)
        rows = obs.shape[0]
        done = np.r_[episode[1:] != episode[:-1], True]
        if num_modes is None:
            top = max(int(lab.max(initial=-1)), int(mod.max(initial=-1)))
            if top < 0:
                raise ValueError("num_modes: give the number of behaviour modes (there are no "
                                 "labels or modes to count them from)")
            num_modes = top + 1
        split = np.where(lab >= 0, _LABELED, _UNLABELED).astype(np.uint8)
        info = {"source": "arrays", "episodes": n_eps}
        return cls(_imitate.DemoData.from_rows(
            rows, obs.shape[1], actions.shape[1],
            np.ascontiguousarray(obs).tobytes(), np.ascontiguousarray(actions).tobytes(),
            np.ascontiguousarray(nxt).tobytes(), episode.astype(np.int64).tobytes(),
            done.astype(np.uint8).tobytes(), lab.tobytes(), mod.tobytes(),
            split.tobytes(), int(num_modes), json.dumps(info)))

    @classmethod
    def from_minari(cls, dataset: Any, labels=None, *, modes=None, num_modes: int | None = None,
                    mode_key: str = "mode") -> "Demos":
        """A set from a Minari dataset (a ``MinariDataset`` or its id).

        ``labels`` / ``modes`` are per episode (``-1``: unknown); without
        ``modes``, an episode's ``infos[mode_key]`` (if recorded) gives its mode.
        Observations must be flat Box observations.
        """
        import minari  # optional dependency: pip install "imitate[minari]"

        if isinstance(dataset, str):
            dataset = minari.load_dataset(dataset)
        obs, act, nxt, starts, found = [], [], [], [], []
        for ep in dataset.iterate_episodes():
            o = ep.observations
            if isinstance(o, dict):
                raise TypeError("the dataset has Dict observations; imitate needs flat Box "
                                "observations (record with FlattenObservation)")
            o = np.asarray(o, dtype=np.float32).reshape(len(ep.actions) + 1, -1)
            a = np.asarray(ep.actions, dtype=np.float32).reshape(len(ep.actions), -1)
            if len(a) == 0:
                continue
            obs.append(o[:-1])
            nxt.append(o[1:])
            act.append(a)
            s = np.zeros(len(a), dtype=bool)
            s[0] = True
            starts.append(s)
            m = (ep.infos or {}).get(mode_key) if isinstance(ep.infos, dict) else None
            found.append(int(np.asarray(m).reshape(-1)[0]) if m is not None else -1)
        if not obs:
            raise ValueError("the dataset has no episodes with steps")
        if modes is None and any(m >= 0 for m in found):
            modes = np.array(found, dtype=np.int64)
        if modes is not None and labels is None:
            labels = np.full(len(obs), -1, dtype=np.int64)
        return cls.from_arrays(np.concatenate(obs), np.concatenate(act), np.concatenate(starts),
                               labels, modes=modes, next_obs=np.concatenate(nxt),
                               num_modes=num_modes)

    # -- access --------------------------------------------------------------
    def save(self, path: str | os.PathLike, overwrite: bool = False) -> None:
        """Writes the project's ``.npz`` (an existing file only with ``overwrite=True``)."""
        self._data.save(os.fspath(path), overwrite)

    def arrays(self) -> dict[str, np.ndarray]:
        """Every array of the set, by its key in the ``.npz`` format."""
        if self._arrays is None:
            self._arrays = {
                k: np.frombuffer(b, dtype=dt).reshape(shape).copy()
                for k, (b, shape, dt) in self._data.arrays().items()
            }
        return self._arrays

    def __getattr__(self, name: str):
        if name in ("obs", "actions", "next_obs", "episode", "done", "label", "mode", "split"):
            return self.arrays()[name]
        raise AttributeError(name)

    @property
    def num_modes(self) -> int:
        return self._data.num_modes

    @property
    def env_id(self) -> str | None:
        """The env the set was made for (None: made from arrays, not yet bound)."""
        return self._data.env_id or None

    @property
    def info(self) -> Any:
        return json.loads(self._data.info_json)

    def __len__(self) -> int:
        return len(self._data)

    def __repr__(self) -> str:
        split = self.arrays()["split"]
        return (f"Demos({len(self)} rows, env={self.env_id!r}, num_modes={self.num_modes}, "
                f"labeled rows={int((split == _LABELED).sum())})")


def load_demos(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """A ``.npz`` demonstration file, validated, as a dict of numpy arrays."""
    return Demos.load(path).arrays()


def _as_demos(demos: Any) -> Demos:
    if isinstance(demos, Demos):
        return demos
    if isinstance(demos, (str, os.PathLike)):
        return Demos.load(demos)
    raise TypeError(f"demos must be a Demos or a path to a .npz; got {type(demos).__name__}")

