import numpy as np
import pytest

import imitate


def test_a_file_round_trips_through_numpy_and_back(tmp_path):
    d = imitate.Demos.build("trajectory2d", per_mode=600, label_fraction=0.05)
    assert d.env_id == "trajectory2d" and d.num_modes == 4
    p = tmp_path / "d.npz"
    d.save(p)
    with pytest.raises(imitate.ImitateError, match="already exists"):
        d.save(p)
    arrays = imitate.load_demos(p)
    for k in ("obs", "actions", "next_obs", "episode", "done", "label", "mode", "split"):
        assert np.array_equal(arrays[k], d.arrays()[k]), k
    assert arrays["obs"].shape == (len(d), 10) and arrays["obs"].dtype == np.float32
    # The file is the project's: numpy reads it too.
    raw = np.load(p)
    assert np.array_equal(raw["obs"], arrays["obs"]) and str(raw["env_id"]) == "trajectory2d"


def test_from_arrays_derives_next_obs_episodes_and_splits():
    obs = np.arange(12, dtype=np.float32).reshape(6, 2)
    act = np.zeros((6, 1), dtype=np.float32)
    starts = np.array([1, 0, 0, 1, 0, 0], dtype=bool)
    d = imitate.Demos.from_arrays(obs, act, starts, labels=[1, -1], modes=[1, 0])
    a = d.arrays()
    # Each episode's last row only gives the previous row's next observation.
    assert len(d) == 4 and d.num_modes == 2 and d.env_id is None
    assert np.array_equal(a["next_obs"], obs[[1, 2, 4, 5]])
    assert a["episode"].tolist() == [0, 0, 1, 1] and a["done"].tolist() == [False, True, False, True]
    assert a["label"].tolist() == [1, 1, -1, -1] and a["mode"].tolist() == [1, 1, 0, 0]
    assert a["split"].tolist() == [1, 1, 0, 0]


@pytest.mark.parametrize("change, message", [
    (lambda k: k.update(obs=np.full((6, 2), np.nan, np.float32)), "non-finite value in obs"),
    (lambda k: k.update(actions=np.zeros((5, 1))), "obs has 6 rows, actions 5"),
    (lambda k: k.update(episode_starts=np.zeros(6, bool)), r"episode_starts\[0\] must be True"),
    (lambda k: k.update(labels=[0, 0, 1, 0, 0, 0]), "labels changes inside episode 0"),
    (lambda k: k.update(labels=[0, 5]), "label 5 outside -1..2"),
    (lambda k: k.update(labels=None, modes=None), "num_modes: give the number"),
])
def test_from_arrays_refuses_bad_input_with_a_clear_message(change, message):
    kw = dict(obs=np.zeros((6, 2), np.float32), actions=np.zeros((6, 1), np.float32),
              episode_starts=np.array([1, 0, 0, 1, 0, 0], bool), labels=[0, 1])
    change(kw)
    labels = kw.pop("labels")
    with pytest.raises((ValueError, imitate.ImitateError), match=message):
        imitate.Demos.from_arrays(kw.pop("obs"), kw.pop("actions"), kw.pop("episode_starts"),
                                  labels, num_modes=None if labels is None else 2, **kw)


def test_a_file_of_another_env_is_refused_at_training(tmp_path):
    d = imitate.Demos.build("trajectory2d", per_mode=300, num_modes=2)
    with pytest.raises(imitate.ImitateError, match="made for env"):
        imitate.train("gail", "trajectory2d-code", d, out=tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def test_from_minari_reads_a_dataset_written_by_minaris_own_writer(tmp_path, monkeypatch):
    minari = pytest.importorskip("minari", reason="minari is not installed")
    from minari.data_collector import EpisodeBuffer
    from envs import PointMass, point_mass_expert

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    env, rng, buffers = PointMass(), np.random.default_rng(0), []
    for ep, mode in enumerate([0, 0, 1, 0, 1]):
        obs, _ = env.reset(seed=ep, options={"mode": mode})
        o, a, done = [obs], [], False
        while not done:
            a.append(point_mass_expert(o[-1], mode, rng))
            obs, _, term, trunc, _ = env.step(a[-1])
            o.append(obs)
            done = term or trunc
        t = len(a)
        buffers.append(EpisodeBuffer(
            id=ep, observations=np.array(o), actions=np.array(a), rewards=[0.0] * t,
            terminations=[False] * t, truncations=[False] * (t - 1) + [True],
            infos={"mode": np.full(t + 1, mode)}))
    ds = minari.create_dataset_from_buffers("test/pointmass-v0", buffers, env=env,
                                            algorithm_name="scripted")
    d = imitate.Demos.from_minari("test/pointmass-v0", labels=[0, -1, 1, -1, -1])
    a = d.arrays()
    assert len(d) == 5 * PointMass.max_episode_steps and d.num_modes == 2
    # Modes come from the recorded infos, labels from the argument.
    assert a["mode"][a["done"]].tolist() == [0, 0, 1, 0, 1]
    assert a["label"][a["done"]].tolist() == [0, -1, 1, -1, -1]
    ep0 = next(ds.iterate_episodes())
    assert np.allclose(a["obs"][:40], ep0.observations[:-1])
    assert np.allclose(a["next_obs"][:40], ep0.observations[1:])
