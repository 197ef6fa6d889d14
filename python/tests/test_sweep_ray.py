"""The sweep's Ray engine on a real local Ray cluster, against the local engine."""

import csv
import json
import os
import secrets
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import TINY

SPEC = """
name = "ray-tiny"
envs = ["trajectory2d"]
methods = ["gail", "ess-infogail"]
seeds = [0, 1]

[budget]
trajectory2d = 1920

[set]
threads = 1
{sets}

[demos.trajectory2d]
per_mode = 2000
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rows(path: Path):
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]


def test_a_sweep_on_a_local_ray_cluster_equals_the_local_engine(tmp_path, cli):
    try:
        import ray  # noqa: F401
    except ImportError:
        pytest.fail(f"Ray is not installed in {sys.executable}: python/run-tests.sh installs it "
                    "from python/requirements-test.txt; `pip install ray` there")
    ray_cli = Path(sys.executable).with_name("ray")
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.format(sets="\n".join(f'"{k}" = {v}' for k, v in TINY.items())))
    subprocess.run([cli, "sweep", spec, "--dir", tmp_path / "local", "--jobs", "2"],
                   check=True, capture_output=True)

    # A real cluster: a head with two CPUs; Ray's token authentication with a token of our own.
    env = dict(os.environ)
    token = tmp_path / "ray-token"
    token.write_text(secrets.token_hex(32))
    env["RAY_AUTH_TOKEN_PATH"] = str(token)
    port = _free_port()
    subprocess.run([ray_cli, "start", "--head", "--port", str(port), "--num-cpus", "2",
                    "--include-dashboard=false", "--disable-usage-stats"],
                   check=True, capture_output=True, env=env)
    try:
        r = subprocess.run([cli, "sweep", spec, "--dir", tmp_path / "ray", "--engine", "ray",
                            "--address", f"127.0.0.1:{port}", "--python", sys.executable],
                           capture_output=True, text=True, env=env)
    finally:
        subprocess.run([ray_cli, "stop", "--force"], capture_output=True, env=env)
    assert r.returncode == 0, r.stderr
    status = json.loads((tmp_path / "ray" / "sweep.json").read_text())["cells"]
    assert len(status) == 4 and all(s["status"] == "done" for s in status.values()), status
    for cell in status:
        a, b = tmp_path / "local" / cell, tmp_path / "ray" / cell
        # Same seeds, same metrics: every column of every iteration but wall time.
        assert _rows(a / "metrics.csv") == _rows(b / "metrics.csv"), cell
        ea = json.loads((a / "summary.json").read_text())["eval"]
        eb = json.loads((b / "summary.json").read_text())["eval"]
        assert ea == eb, cell
        # The run came back whole, naming the sweep's own demonstrations.
        cfg = (b / "config.toml").read_text()
        assert str((tmp_path / "ray" / "demos").resolve()) in cfg, cfg
        assert (b / "checkpoints" / "final.safetensors").exists()
    # Resumable: a second run of the sweep finds every cell done.
    r = subprocess.run([cli, "sweep", spec, "--dir", tmp_path / "ray", "--engine", "ray",
                        "--address", "127.0.0.1:1"], capture_output=True, text=True)
    assert r.returncode == 0 and "4 already done, 0 to run" in r.stderr, r.stderr


def test_the_ray_engine_says_what_is_missing(tmp_path, cli):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.format(sets="\n".join(f'"{k}" = {v}' for k, v in TINY.items())))
    r = subprocess.run([cli, "sweep", spec, "--dir", tmp_path / "s", "--engine", "ray"],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "--address" in r.stderr
    r = subprocess.run([cli, "sweep", spec, "--dir", tmp_path / "s", "--engine", "ray",
                        "--address", "127.0.0.1:1", "--python", "/nonexistent/python"],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "/nonexistent/python" in r.stderr, r.stderr
