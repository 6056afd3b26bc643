"""Your own agent's robustness: SB3 zips of any MLP widths and flat vectors, the CLI's files
and ranking, one clear error for what the engine cannot run."""

import json

import numpy as np
import pytest
import torch.nn as nn

from sigqd_utils.engine.policy import MLP
from sigqd_utils.evaluation.robustness import Grid, Protocol, evaluate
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


def test_the_cli_writes_return_grid_heat_map_and_score(tmp_path, capsys):
    path, _ = saved(tmp_path, "PPO", net_arch=[16, 16])
    out = tmp_path / "out"
    assert challenge.main([str(path), "--grid", "4x5", "--rollouts", "2", "--out",
                           str(out)]) == 0
    text = capsys.readouterr().out
    assert "robustness score" in text and "no ranking" in text  # the paper grid is 20x20
    with np.load(out / "ppo_return_grid.npz") as z:
        grids = z["return_grid"]
    pop = challenge.load_agent(path)
    again = evaluate(MLP(), pop.params, Grid(shape=(4, 5)), rollouts=2, seed=0)[0]
    assert np.array_equal(grids, again)
    score = json.loads((out / "ppo_score.json").read_text())
    assert score["robustness_score"] == grids.sum() and score["hidden"] == [16, 16]
    assert (out / "ppo_robustness.png").stat().st_size > 5_000


def test_ranks_against_a_profile_with_the_same_settings(tmp_path):
    rng = np.random.default_rng(0)
    from sigqd_utils.evaluation.robustness import save_return_grids
    grid = Grid(shape=(2, 2))
    save_return_grids(tmp_path / "return_grids", {"me_last": rng.uniform(0, 500, (3, 2, 2))}, grid,
                  dict(seed=0, episode="terminate", rollouts=10, protocol=Protocol().record()))
    scores = np.sort(np.load(tmp_path / "return_grids.npz")["me_last"].sum(axis=(1, 2)))
    assert challenge.ranks(scores[1] + 1e-9, tmp_path, grid, 10, 0, "terminate") == {
        "ME-Last": (2, 3)}
    assert challenge.ranks(0.0, tmp_path, grid, 5, 0, "terminate") is None
    save_return_grids(tmp_path / "return_grids", {"me_last": rng.uniform(0, 500, (3, 2, 2))}, grid,
                  dict(seed=0, episode="terminate", rollouts=10,
                       protocol=Protocol("full").record()))
    assert challenge.ranks(0.0, tmp_path, grid, 10, 0, "terminate") is None  # other protocol


def test_a_flat_vector_file(tmp_path):
    params = np.random.default_rng(1).normal(0, 0.3, MLP(hidden=(6,)).n_params)
    np.save(tmp_path / "agent.npy", params)
    pop = challenge.load_agent(tmp_path / "agent.npy", "relu", (6,))
    assert pop.params.shape == (1, params.size) and pop.hidden == (6,)


def test_an_agent_of_another_environment_ranks_against_that_environments_profile(
        tmp_path, capsys):
    """``--against`` defaults to the environment's own profile (Pendulum-v1: pendulum),
    not CartPole's paper, whose grid could never match."""
    from sigqd_utils.envs import environment
    env = environment("Pendulum-v1")
    mlp = MLP(n_inputs=env.obs_dim, n_outputs=env.n_actions)
    params = np.random.default_rng(2).normal(0, 0.3, mlp.n_params)
    np.save(tmp_path / "swing.npy", params)
    assert challenge.main([str(tmp_path / "swing.npy"), "--env", env.id, "--out",
                           str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "agents of profile pendulum" in out and "no ranking" not in out


@pytest.mark.parametrize("make, message", [
    (lambda p: p.write_bytes(b"not a zip"), "not a model saved by stable-baselines3"),
    (lambda p: saved(p.parent, "PPO", net_arch=[])[0].rename(p), "the engine runs MLPs"),
    (lambda p: saved(p.parent, "PPO", net_arch=[8], activation_fn=nn.ELU)[0].rename(p),
     "the engine runs tanh or relu"),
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


# -- hostile files: nothing in them runs, nothing is written, one line each -------------------

MARKER = "sigqd_hostile_ran"


class Payload:
    """Unpickling this runs a shell command that leaves a marker file (SB3's load would)."""

    def __init__(self, folder):
        self.folder = str(folder)

    def __reduce__(self):
        import os
        return os.system, (f"touch {self.folder}/{MARKER}",)


def rezip(src, dst, replace=None, extra=None):
    """A copy of the zip ``src`` at ``dst``, members replaced ({name: bytes}) or added."""
    import zipfile
    with zipfile.ZipFile(src) as z, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as out:
        for info in z.infolist():
            out.writestr(info.filename, (replace or {}).get(info.filename, z.read(info)))
        for name, data in (extra or {}).items():
            out.writestr(name, data)
    return dst


def hostile_data(tmp_path, src):
    """The zip with a pickled payload in a ``:serialized:`` entry of ``data``."""
    import base64
    import pickle
    import zipfile
    data = json.loads(zipfile.ZipFile(src).read("data"))
    data["lr_schedule"][":serialized:"] = base64.b64encode(
        pickle.dumps(Payload(tmp_path))).decode()
    return rezip(src, tmp_path / "hostile_data.zip", {"data": json.dumps(data).encode()})


def hostile_weights(tmp_path, src):
    """The zip whose policy.pth unpickles a payload (full pickle, as torch.save writes)."""
    import io

    import torch
    buf = io.BytesIO()
    torch.save({"w": Payload(tmp_path)}, buf)
    return rezip(src, tmp_path / "hostile_weights.zip", {"policy.pth": buf.getvalue()})


def test_a_pickled_payload_in_data_never_runs_and_the_agent_loads(tmp_path):
    src, model = saved(tmp_path, "PPO", net_arch=[16, 16])
    bad = hostile_data(tmp_path, src)
    pop = challenge.load_agent(bad)  # the weights are fine: the agent loads
    assert not (tmp_path / MARKER).exists()
    assert np.array_equal(pop.params, challenge.load_agent(src).params)
    baselines.algorithm("PPO").load(bad, device="cpu")  # what SB3's own load does with it
    assert (tmp_path / MARKER).exists()


def test_a_pickled_payload_in_the_weights_never_runs(tmp_path, capsys):
    src, _ = saved(tmp_path, "A2C", net_arch=[16, 16])
    bad = hostile_weights(tmp_path, src)
    out = tmp_path / "out"
    assert challenge.main([str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert not (tmp_path / MARKER).exists()
    assert "policy.pth is not plain weights" in err and str(bad) in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()  # nothing written


def test_a_member_that_climbs_out_of_the_folder_is_refused(tmp_path, capsys):
    src, _ = saved(tmp_path, "PPO", net_arch=[16, 16])
    bad = rezip(src, tmp_path / "climb.zip", extra={"../../evil.sh": b"rm -rf /"})
    assert challenge.main([str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "points outside the archive" in err and "Traceback" not in err
    assert not (tmp_path.parent / "evil.sh").exists() and not (tmp_path / "out").exists()


def test_a_zip_bomb_is_refused_before_it_is_read(tmp_path, capsys):
    import resource
    src, _ = saved(tmp_path, "PPO", net_arch=[16, 16])
    bomb = rezip(src, tmp_path / "bomb.zip", {"policy.pth": bytes(512 << 20)})  # 512 MiB
    assert bomb.stat().st_size < 4 << 20  # deflated zeros
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    assert challenge.main([str(bomb), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "more than the 67,108,864 an MLP policy needs" in err and "Traceback" not in err
    grown = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before  # KiB
    assert grown < 200 << 10  # nowhere near the 512 MiB it would unpack to


def test_absurd_layer_sizes_are_refused(tmp_path, capsys):
    import io

    import torch
    src, _ = saved(tmp_path, "PPO", net_arch=[16, 16])
    state = {"mlp_extractor.policy_net.0.weight": torch.zeros(5000, 4),
             "mlp_extractor.policy_net.0.bias": torch.zeros(5000),
             "action_net.weight": torch.zeros(2, 5000), "action_net.bias": torch.zeros(2)}
    buf = io.BytesIO()
    torch.save(state, buf)
    wide = rezip(src, tmp_path / "wide.zip", {"policy.pth": buf.getvalue()})
    assert challenge.main([str(wide), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "wider than 4096: refused" in err and "Traceback" not in err


def test_a_truncated_zip_is_one_line(tmp_path, capsys):
    src, _ = saved(tmp_path, "TRPO", net_arch=[16, 16])
    cut = tmp_path / "cut.zip"
    cut.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    assert challenge.main([str(cut), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "is not a model saved by stable-baselines3" in err and str(cut) in err
    assert len(err.strip().splitlines()) == 1


def test_the_cli_writes_only_into_out(tmp_path, monkeypatch):
    src, _ = saved(tmp_path, "ARS", net_arch=[16, 16])
    work = tmp_path / "cwd"
    work.mkdir()
    monkeypatch.chdir(work)
    before = {p for p in tmp_path.rglob("*")}
    assert challenge.main([str(src), "--grid", "2x2", "--rollouts", "1", "--out",
                           str(tmp_path / "out")]) == 0
    new = {p for p in tmp_path.rglob("*")} - before
    assert new and all(p.is_relative_to(tmp_path / "out") for p in new)
