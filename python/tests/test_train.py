import csv
import json
import subprocess

import numpy as np
import pytest

import imitate
from conftest import TINY
from envs import PointMass


def test_ess_infogail_separates_the_two_goals_of_a_python_env(tmp_path, point_mass_demos):
    cfg = {"ppo.n_envs": 16, "ppo.n_steps": 40, "method.disc.batch": 256,
           "eval.repeats": 2, "eval.steps_per_code": 400}
    run = imitate.train("ess-infogail", PointMass, point_mass_demos, config=cfg,
                        env_steps=25_600, seed=0, out=tmp_path / "run", progress=False)
    e = run.eval
    print("own env:", json.dumps(e))
    assert e["nmi"] > 0.8, e
    assert e["episode_len_per_mode"] == [40.0, 40.0]
    # Look at what the codes do: they must end at different goals.
    policy = run.policy()
    ends = []
    for code in (0, 1):
        env = PointMass()
        obs, _ = env.reset(seed=5, options={"mode": code})
        for _ in range(PointMass.max_episode_steps):
            obs, *_ = env.step(policy.act(obs, code))
        ends.append(obs[:2])
    goal = [int(np.argmin(np.linalg.norm(PointMass.goals - p, axis=1))) for p in ends]
    print("code ends:", ends, "nearest goals:", goal)
    assert sorted(goal) == [0, 1], ends
    assert all(np.linalg.norm(p - PointMass.goals[g]) < 0.5 for p, g in zip(ends, goal)), ends
    # The run directory is a full run: metrics, checkpoints, spec, demonstrations.
    m = run.metrics()
    assert len(m["iteration"]) == 40 and (tmp_path / "run" / "demos.npz").exists()
    assert json.loads((tmp_path / "run" / "env_spec.json").read_text())["id"] == "python:PointMass"


def _rows(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    # Wall time differs between any two runs; everything else must not.
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]


def test_the_2d_task_through_python_equals_the_cli_with_the_same_seed(tmp_path, cli):
    cfg = dict(TINY)
    run = imitate.train("ess-infogail", "trajectory2d", config=cfg, env_steps=1920, seed=7,
                        out=tmp_path / "py", progress=False)
    args = [str(cli), "train", "--algo", "ess-infogail", "--env-steps", "1920", "--seed", "7",
            "--out", str(tmp_path / "cli")]
    for k, v in cfg.items():
        args += ["--set", f"{k}={v}"]
    subprocess.run(args, check=True, capture_output=True)
    py_rows, cli_rows = _rows(run.dir / "metrics.csv"), _rows(tmp_path / "cli" / "metrics.csv")
    assert len(py_rows) == 2 and py_rows == cli_rows
    cli_eval = json.loads((tmp_path / "cli" / "summary.json").read_text())["eval"]
    assert run.eval == cli_eval
    assert (run.dir / "config.toml").read_text() == (tmp_path / "cli" / "config.toml").read_text()


def test_a_preset_is_the_clis_and_the_run_records_it(tmp_path, cli):
    run = imitate.train("ess-infogail", "trajectory2d", config=dict(TINY), preset="recommended",
                        env_steps=960, seed=2, out=tmp_path / "py", progress=False, evaluate=False)
    text = (run.dir / "config.toml").read_text()
    assert text.startswith('preset = "recommended"\n') and "obs_norm = true" in text
    args = [str(cli), "train", "--preset", "recommended", "--env-steps", "960", "--seed", "2",
            "--no-eval", "--out", str(tmp_path / "cli")]
    for k, v in TINY.items():
        args += ["--set", f"{k}={v}"]
    subprocess.run(args, check=True, capture_output=True)
    assert _rows(run.dir / "metrics.csv") == _rows(tmp_path / "cli" / "metrics.csv")


@pytest.mark.parametrize("obs_norm", [False, True])
def test_to_torch_gives_the_policys_outputs(tmp_path, obs_norm):
    torch = pytest.importorskip("torch", reason="torch is not installed (optional: pip install 'imitate[torch]')")
    run = imitate.train("infogail", "trajectory2d", config={**TINY, "obs_norm": obs_norm},
                        env_steps=960, out=tmp_path / "run", progress=False)
    assert ("policy.input_norm.mean" in run.policy().state_dict()) == obs_norm
    policy = run.policy()
    module = policy.to_torch()
    rng = np.random.default_rng(0)
    obs = rng.normal(0, 2, (64, policy.obs_dim)).astype(np.float32)
    codes = rng.integers(0, policy.num_codes, 64)
    ours = policy.act(obs, codes)
    with torch.no_grad():
        theirs = module(torch.from_numpy(obs), torch.from_numpy(codes)).numpy()
    diff = float(np.abs(ours - theirs).max())
    print("max |act - torch| =", diff)
    assert diff <= 1e-5 and np.abs(ours).max() > 1e-3


def test_policy_act_takes_one_row_or_a_batch_and_checks_codes(tmp_path):
    run = imitate.train("ess-infogail", "trajectory2d", config=TINY, env_steps=960,
                        out=tmp_path / "run", progress=False)
    p = imitate.Policy.load(run.dir)
    one = p.act(np.zeros(10), code=1)
    batch = p.act(np.zeros((3, 10)), code=[0, 1, 2])
    assert one.shape == (2,) and batch.shape == (3, 2) and np.allclose(batch[1], one)
    assert np.all(np.abs(batch) <= 1.0)
    with pytest.raises(ValueError, match="code 9 outside 0..4"):
        p.act(np.zeros(10), code=9)
    with pytest.raises(ValueError, match=r"obs: expected \[n, 10\]"):
        p.act(np.zeros(7))


class Exploding(PointMass):
    def step(self, action):
        if self.t == 5:
            raise RuntimeError("the simulator blew up")
        return super().step(action)


def test_an_exception_in_the_users_env_reaches_the_caller_as_raised(tmp_path, point_mass_demos):
    with pytest.raises(RuntimeError, match="the simulator blew up"):
        imitate.train("gail", Exploding, point_mass_demos, config=TINY, env_steps=1920,
                      out=tmp_path / "run", progress=False)
    # Nothing half-written claims to be a finished run.
    assert not (tmp_path / "run" / "summary.json").exists()


def test_a_progress_callback_sees_every_iteration_and_can_stop_the_run(tmp_path):
    seen = []

    def stop_at_two(row):
        seen.append(row["iteration"])
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        imitate.train("gail", "trajectory2d", config=TINY, env_steps=4800, out=tmp_path / "run",
                      progress=stop_at_two, evaluate=False)
    assert seen == [0.0, 1.0]
    assert not (tmp_path / "run" / "summary.json").exists()


def test_bad_config_and_existing_runs_are_refused_before_anything_is_written(tmp_path):
    with pytest.raises(imitate.ImitateError, match="ppo.n_envz"):
        imitate.train("gail", "trajectory2d", config={"ppo.n_envz": 4}, out=tmp_path / "a", progress=False)
    with pytest.raises(imitate.ImitateError, match="unknown method|algo"):
        imitate.train("gial", "trajectory2d", out=tmp_path / "b", progress=False)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    with pytest.raises(imitate.ImitateError, match="already exists"):
        imitate.train("gail", "trajectory2d", config=TINY, out=mine, progress=False)
    assert (mine / "notes.txt").read_text() == "keep me"
    with pytest.raises(ValueError, match="RescaleAction"):
        import gymnasium as gym
        imitate.train("gail", lambda: gym.wrappers.RescaleAction(PointMass(), np.float32(-2), np.float32(2)),
                      imitate.Demos.from_arrays(np.zeros((4, 3)), np.zeros((4, 2)),
                                                [1, 0, 1, 0], [0, 1]),
                      out=tmp_path / "c", progress=False)


def test_methods_and_default_configs_are_listed():
    m = imitate.methods()
    assert {"ess-infogail", "gail", "infogail", "triple-gail", "bc"} <= set(m)
    cfg = imitate.default_config("ess-infogail")
    assert cfg["algo"] == "ess-infogail" and cfg["total_env_steps"] == 2_000_000
    assert cfg["preset"] == "paper" and cfg["obs_norm"] is False
    rec = imitate.default_config("ess-infogail", preset="recommended")
    assert rec["preset"] == "recommended" and rec["obs_norm"] is True
    with pytest.raises(imitate.ImitateError, match="unknown preset"):
        imitate.default_config("gail", preset="fast")


def test_a_vector_env_gives_its_factory_and_its_width(tmp_path, point_mass_demos):
    import gymnasium as gym

    venv = gym.vector.SyncVectorEnv([PointMass for _ in range(4)])
    cfg = {k: v for k, v in TINY.items() if k != "ppo.n_envs"}
    run = imitate.train("gail", venv, point_mass_demos, config=cfg, env_steps=480,
                        out=tmp_path / "run", progress=False)
    assert run.config["ppo"]["n_envs"] == 4 and run.summary["env_steps"] == 480


def test_a_run_stopped_on_a_python_env_resumes_to_the_same_end(tmp_path, point_mass_demos):
    cfg = dict(TINY, **{"resume_every": 1, "ppo.n_steps": 40})
    full = imitate.train("ess-infogail", PointMass, point_mass_demos, config=cfg, env_steps=3200,
                         out=tmp_path / "full", progress=False)

    def stop_after_two(row):
        if row["iteration"] == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        imitate.train("ess-infogail", PointMass, point_mass_demos, config=cfg, env_steps=3200,
                      out=tmp_path / "cut", progress=stop_after_two)
    assert (tmp_path / "cut" / "checkpoints" / "resume.safetensors").exists()
    cut = imitate.resume(tmp_path / "cut", env=PointMass, progress=False)
    # The envs (their random generators included) came back from the pickles:
    # the continued run ends exactly as the uninterrupted one.
    assert _rows(cut.dir / "metrics.csv") == _rows(full.dir / "metrics.csv")
    assert cut.eval == full.eval
    with pytest.raises(imitate.ImitateError, match="finished run"):
        imitate.resume(tmp_path / "cut", env=PointMass, progress=False)


def test_a_built_in_run_resumes_through_python_too(tmp_path):
    cfg = dict(TINY, resume_every=1)

    def stop(row):
        if row["iteration"] == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        imitate.train("gail", "trajectory2d", config=cfg, env_steps=2880, out=tmp_path / "r",
                      progress=stop)
    run = imitate.resume(tmp_path / "r", progress=False)
    assert len(run.metrics()["iteration"]) == 3
