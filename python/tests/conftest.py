import os
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "examples"))

# A budget of a few tiny iterations, as the CLI tests use (tests/common/mod.rs).
TINY = {
    "ppo.n_envs": 16,
    "ppo.n_steps": 60,
    "ppo.epochs": 2,
    "eval.steps_per_code": 120,
    "eval.repeats": 1,
    "classifier.epochs": 1,
    "method.disc.updates": 2,
    "method.disc.batch": 64,
}


@pytest.fixture(scope="session")
def point_mass_demos():
    """Imbalanced (3:1) demonstrations of the two goals, 5 labeled episodes per mode."""
    import imitate
    from envs import PointMass, collect, point_mass_expert

    o, a, n, s, m = collect(PointMass(), point_mass_expert, {0: 60, 1: 20}, seed=1)
    ep_mode = m[s]
    labels = np.full(ep_mode.shape, -1)
    for k in (0, 1):
        labels[np.flatnonzero(ep_mode == k)[:5]] = k
    return imitate.Demos.from_arrays(o, a, s, labels, modes=ep_mode, next_obs=n)


@pytest.fixture(scope="session")
def cli() -> Path:
    """The CLI binary of this checkout (built by the Rust half of the test command)."""
    p = Path(os.environ.get("IMITATE_BIN", HERE.parents[1] / "target" / "release" / "imitate"))
    if not p.exists():
        pytest.fail(f"{p} not found: run `cargo build --release -p imitate-cli` (or set IMITATE_BIN)")
    return p
