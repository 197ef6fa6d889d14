"""Per-env-step overhead of training on a Python gymnasium env.

Trains the same method with the same config twice for the same env steps:
on the built-in Rust ``trajectory2d`` and on ``Trajectory2dPy``, its Python
port (examples/envs.py). The rollout phase differs only in where the env
steps, so (rollout_s_python - rollout_s_rust) / env_steps is what one env step
through Python costs on top of the Rust env.

    target/py-venv/bin/python python/bench/overhead.py [ENV_STEPS]
"""

import json
import platform
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

import imitate  # noqa: E402
from envs import Trajectory2dPy  # noqa: E402


def cpu() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def main():
    steps = int(sys.argv[1]) if len(sys.argv) > 1 else 96_000
    demos = imitate.Demos.build("trajectory2d")
    cfg = {}  # the defaults of `imitate train`
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, env in [("rust", "trajectory2d"), ("python", Trajectory2dPy)]:
            d = demos if name == "rust" else imitate.Demos.load(_unbound(demos, tmp))
            run = imitate.train("gail", env, d, config=cfg, env_steps=steps, seed=0,
                                out=Path(tmp) / name, evaluate=False, progress=False)
            s = run.summary
            out[name] = {"rollout_s": s["rollout_s"], "wall_s": s["wall_s"], "env_steps": s["env_steps"]}
    n = out["rust"]["env_steps"]
    per_step_us = (out["python"]["rollout_s"] - out["rust"]["rollout_s"]) / n * 1e6
    print(json.dumps({"cpu": cpu(), "env_steps": n, **out,
                      "python_env_overhead_us_per_step": round(per_step_us, 2)}, indent=2))


def _unbound(demos, tmp):
    """The same rows as a set not tied to the Rust env's id (the Python env has its own)."""
    a = demos.arrays()
    d = imitate.Demos.from_arrays(a["obs"], a["actions"], _starts(a["episode"]), a["label"],
                                  modes=a["mode"], next_obs=a["next_obs"], num_modes=demos.num_modes)
    p = Path(tmp) / "unbound.npz"
    d.save(p)
    return p


def _starts(episode):
    import numpy as np
    return np.r_[True, episode[1:] != episode[:-1]]


if __name__ == "__main__":
    main()
