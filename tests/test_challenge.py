"""Your own agent's robustness: SB3 zips of any MLP widths and flat vectors, the CLI's files
and ranking, one clear error for what the engine cannot run."""

import json

import numpy as np
import pytest
import torch.nn as nn

from sigqd_utils.engine.policy import MLP
from sigqd_utils.evaluation.robustness import Grid, profiles
from sigqd_utils.methods import baselines
from sigqd_utils.presentation import challenge


def saved(tmp_path, method="PPO", **policy_kwargs):
    model = baselines.algorithm(method)("MlpPolicy", "CartPole-v1", seed=0, device="cpu",
                                        policy_kwargs=policy_kwargs or None)
    path = tmp_path / f"{method.lower()}.zip"
    model.save(path)
    return path, model


@pytest.mark.parametrize("method, kwargs, hidden, activation", [
    ("PPO", dict(net_arch=[8, 4]), (8, 4), "tanh"),
    ("A2C", dict(net_arch=[16, 16], activation_fn=nn.ReLU), (16, 16), "relu"),
    ("ARS", dict(net_arch=[5]), (5,), "relu"),
])
def test_an_sb3_zip_of_any_widths_runs_on_the_engine(tmp_path, method, kwargs, hidden,
                                                     activation):
    path, model = saved(tmp_path, method, **kwargs)
    pop = challenge.load_agent(path)
    assert pop.hidden == hidden and pop.activation.tolist() == [activation]
    assert pop.meta["method"] == method
    obs = baselines.random_observations(2000)
    ours = MLP(hidden=hidden, activation=activation).act(pop.params, obs[None])[0]
    assert (ours == model.predict(obs, deterministic=True)[0]).mean() > 0.999


def test_the_cli_writes_profile_heat_map_and_score(tmp_path, capsys):
    path, _ = saved(tmp_path, "PPO", net_arch=[16, 16])
    out = tmp_path / "out"
    assert challenge.main([str(path), "--grid", "4x5", "--rollouts", "2", "--out",
                           str(out)]) == 0
    text = capsys.readouterr().out
    assert "robustness score" in text and "no ranking" in text  # the paper grid is 20x20
    with np.load(out / "ppo_profile.npz") as z:
        fit = z["profile"]
    pop = challenge.load_agent(path)
    again = profiles(MLP(), pop.params, Grid(shape=(4, 5)), rollouts=2, seed=0)[0]
    assert np.array_equal(fit, again)
    score = json.loads((out / "ppo_score.json").read_text())
    assert score["robustness_score"] == fit.sum() and score["hidden"] == [16, 16]
    assert (out / "ppo_robustness.png").stat().st_size > 5_000


def test_ranks_against_a_profile_with_the_same_settings(tmp_path):
    rng = np.random.default_rng(0)
    from sigqd_utils.evaluation.robustness import save_profiles
    grid = Grid(shape=(2, 2))
    save_profiles(tmp_path / "profiles", {"me_last": rng.uniform(0, 500, (3, 2, 2))}, grid,
                  dict(seed=0, episode="terminate", rollouts=10))
    scores = np.sort(np.load(tmp_path / "profiles.npz")["me_last"].sum(axis=(1, 2)))
    assert challenge.ranks(scores[1] + 1e-9, tmp_path, grid, 10, 0, "terminate") == {
        "ME-Last": (2, 3)}
    assert challenge.ranks(0.0, tmp_path, grid, 5, 0, "terminate") is None


def test_a_flat_vector_file(tmp_path):
    params = np.random.default_rng(1).normal(0, 0.3, MLP(hidden=(6,)).n_params)
    np.save(tmp_path / "agent.npy", params)
    pop = challenge.load_agent(tmp_path / "agent.npy", "relu", (6,))
    assert pop.params.shape == (1, params.size) and pop.hidden == (6,)


@pytest.mark.parametrize("make, message", [
    (lambda p: p.write_bytes(b"not a zip"), "not a model saved by stable-baselines3"),
    (lambda p: saved(p.parent, "PPO", net_arch=[])[0].rename(p), "the engine runs MLPs"),
])
def test_what_the_engine_cannot_run_is_one_clear_error(tmp_path, capsys, make, message):
    path = tmp_path / "bad.zip"
    make(path)
    assert challenge.main([str(path), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_a_bad_grid_and_a_wrong_vector_length(tmp_path, capsys):
    np.save(tmp_path / "agent.npy", np.zeros(MLP().n_params))
    assert challenge.main([str(tmp_path / "agent.npy"), "--grid", "20"]) == 2
    assert "--grid must look like 20x20" in capsys.readouterr().err
    np.save(tmp_path / "short.npy", np.zeros(10))
    assert challenge.main([str(tmp_path / "short.npy")]) == 2
    assert "params must have shape (P, 386)" in capsys.readouterr().err
