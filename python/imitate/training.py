"""``imitate.train`` and the run it leaves on disk."""

from __future__ import annotations

import csv
import json
import os
import sys
import tomllib
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import _imitate
from .demos import Demos, _as_demos
from .envs import _Adapter, _factory_of, _picklable, _python_spec
from .policy import Policy

__all__ = ["train", "resume", "Run", "default_config", "methods"]


def methods() -> dict[str, str]:
    """The methods: name -> one-line description."""
    return dict(_imitate.method_names())


def default_config(algo: str = "ess-infogail", preset: str | None = None) -> dict:
    """The full default config of ``algo`` from ``preset`` (default: the
    paper's), as a run's config.toml holds it."""
    return tomllib.loads(_imitate.default_config(algo, preset))


class Run:
    """A run directory written by ``imitate train`` or :func:`train`."""

    def __init__(self, path: str | os.PathLike):
        self.dir = Path(path)
        if not (self.dir / "config.toml").exists():
            raise FileNotFoundError(f"{self.dir} is not a run directory (no config.toml)")

    @property
    def config(self) -> dict:
        return tomllib.loads((self.dir / "config.toml").read_text())

    @property
    def summary(self) -> dict:
        """summary.json: final evaluation, timings, the learned p(c)."""
        return json.loads((self.dir / "summary.json").read_text())

    @property
    def eval(self) -> dict | None:
        """The final evaluation (NMI, ENT, task reward and episode length per mode)."""
        return self.summary.get("eval")

    def metrics(self) -> dict[str, np.ndarray]:
        """metrics.csv as columns (one value per iteration)."""
        with open(self.dir / "metrics.csv", newline="") as f:
            rows = list(csv.reader(f))
        head, body = rows[0], rows[1:]
        return {h: np.array([float(r[i]) for r in body]) for i, h in enumerate(head)}

    def policy(self, checkpoint: str = "final") -> Policy:
        return Policy.load(self.dir, checkpoint)

    def __repr__(self) -> str:
        return f"Run({str(self.dir)!r})"


def _printer(out: Path) -> Callable[[dict], None]:
    """Progress as the CLI prints it: a line per evaluation."""

    def show(r: dict) -> None:
        if not np.isnan(r.get("eval/nmi", float("nan"))):
            print(f"[{int(r['env_steps']):>7} steps] NMI {r['eval/nmi']:.3f}  ENT {r['eval/ent']:.3f}  "
                  f"task reward {r['eval/task_reward']:.2f}", file=sys.stderr, flush=True)

    return show


def train(algo: str = "ess-infogail", env: Any = "trajectory2d", demos: Any = None, *,
          config: dict | None = None, preset: str | None = None,
          out: str | os.PathLike | None = None, seed: int | None = None,
          env_steps: int | None = None, force: bool = False, evaluate: bool | None = None,
          max_episode_steps: int | None = None,
          progress: bool | Callable[[dict], None] = True) -> Run:
    """Trains ``algo`` on ``env`` from ``demos`` and returns the run.

    - ``env``: a built-in id (``"trajectory2d"``, ``"reacher6"``, ...), or your own
      gymnasium env, vector env, or a callable returning a new env. The Rust loop
      steps a Python env through PyO3 and releases the GIL around its own compute.
    - ``demos``: a :class:`Demos`, a path to a ``.npz``, or None (built-in envs:
      built by the env's experts, as ``imitate train`` does without ``--demos``).
    - ``config``: overrides of the run's config, nested (``{"ppo": {"n_envs": 8}}``)
      or dotted (``{"ppo.n_envs": 8}``), checked as strictly as ``--set``.
    - ``preset``: the settings to start from, under ``config``: ``"paper"`` (the
      default: the paper's protocol exactly) or ``"recommended"``, as ``imitate
      train --preset``.
    - ``out``: the run directory (default ``runs/ALGO-ENV-sSEED``); an existing
      non-empty one only with ``force=True``.
    - ``evaluate``: train the behaviour classifier and evaluate NMI / ENT / task
      reward (default: when the demonstrations have ground-truth modes).
    - ``progress``: True prints a line per evaluation; a callable gets every
      iteration's metrics row (a dict); raising in it stops the run.
    """
    cfg = dict(config or {})
    if preset is not None:
        cfg["preset"] = preset
    if seed is not None:
        cfg["seed"] = int(seed)
    if env_steps is not None:
        cfg["total_env_steps"] = int(env_steps)
    builtin = isinstance(env, str)
    if demos is None:
        if not builtin:
            raise ValueError("demos: your own env needs your demonstrations (imitate.Demos)")
        d = Demos.build(env, **cfg.get("env_params", {}))
    else:
        d = _as_demos(demos)
    if evaluate is None:
        evaluate = bool((d.arrays()["mode"] >= 0).any())
    kwargs: dict[str, Any] = {}
    if builtin:
        kwargs["env_id"] = env
        env_name = env
    else:
        factory, n_envs = _factory_of(env)
        sample = factory()
        spec = _python_spec(sample, d.num_modes, max_episode_steps)
        sample.close()
        if n_envs is not None and "ppo.n_envs" not in cfg and "n_envs" not in cfg.get("ppo", {}):
            cfg["ppo.n_envs"] = n_envs
        # A Python env's state cannot be saved into a resume point (resuming
        # is the CLI's `imitate train --resume`, on built-in envs).
        if "resume_every" not in cfg:
            cfg["resume_every"] = 0
        max_steps = spec["max_steps"]
        kwargs["env_factory"] = lambda: _Adapter(factory(), max_steps)
        kwargs["env_spec_json"] = json.dumps(spec)
        env_name = spec["id"].replace(":", "-")
    if out is None:
        s = cfg.get("seed", 0)
        out = Path("runs") / f"{algo}-{env_name}-s{s}"
    show = _printer(Path(out)) if progress is True else (progress or None)
    _imitate.train(algo, json.dumps(cfg), d._data, os.fspath(out), force=force,
                   evaluate=evaluate, progress=show, **kwargs)
    return _finish(Run(out), progress)


def _finish(run: "Run", progress) -> "Run":
    if progress is True:
        s = run.summary
        e = s.get("eval")
        tail = (f": NMI {e['nmi']:.3f}  ENT {e['ent']:.3f}  task reward {e['task_reward']:.2f}"
                if e else "")
        print(f"done in {s['wall_s']:.1f}s ({s['env_steps_per_s']:.0f} env steps/s){tail}; "
              f"run directory: {run.dir}", file=sys.stderr, flush=True)
    return run


def resume(run_dir: str | os.PathLike, env: Any = None, *,
           progress: bool | Callable[[dict], None] = True) -> Run:
    """Continues an interrupted run from its last resume point, as
    ``imitate train --resume`` does; it ends as the uninterrupted run would.
    A run on your own env needs the env again (``env``: as for :func:`train`)."""
    kwargs: dict[str, Any] = {}
    if env is not None:
        if isinstance(env, str):
            raise ValueError("env: a built-in env comes from the run's config; pass your own env only")
        factory, _ = _factory_of(env)
        spec = json.loads((Path(run_dir) / "env_spec.json").read_text())
        max_steps = spec["max_steps"]
        kwargs["env_factory"] = lambda: _Adapter(factory(), max_steps)
    show = _printer(Path(run_dir)) if progress is True else (progress or None)
    _imitate.resume(os.fspath(run_dir), progress=show, **kwargs)
    return _finish(Run(run_dir), progress)
