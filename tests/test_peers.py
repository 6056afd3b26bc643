"""benchmarks/peers.py: the contestants that run in the project's own environment (sigqd,
gymnasium's vector env, iisignature) on a tiny size, and the checks every row gets. The
JAX contestants run in .venv-peers only (``make peers``)."""

import importlib.util
import json
import math
import sys

import numpy as np
import pytest

from sigqd_utils.plumbing.provenance import ROOT

spec = importlib.util.spec_from_file_location("peers", ROOT / "benchmarks" / "peers.py")
peers = importlib.util.module_from_spec(spec)
sys.modules["peers"] = peers  # its dataclasses look their module up
spec.loader.exec_module(peers)


def test_engine_rows_check_against_the_committed_return_grids():
    clock, compile_clock, arrays, extra = peers.robustness_sigqd("test")
    assert extra["note"] == "mean returns equal the committed return grids"
    assert arrays["lengths"].shape == (2, 400, peers.paper().rollouts)
    assert extra["computed_steps"] == arrays["lengths"].sum() and clock.wall > 0


def test_gymnasium_vector_env_agrees_with_the_engine():
    """gymnasium's own CartPoleVectorEnv, its attributes per env, gives every episode the
    engine's length (an oracle of its own: numpy's vectorised cos and sin)."""
    *_, ours, _ = peers.robustness_sigqd("test")
    _, _, theirs, extra = peers.robustness_gymnasium("test")
    text = peers.agreement("robustness", extra, theirs, ours)
    assert text == "episode lengths: 8,000 of 8,000 equal"
    assert extra["computed_steps"] >= ours["lengths"].sum()


def test_envpools_starts_come_from_std_mt19937():
    """``envpool_starts`` draws with numpy's MT19937 under legacy seeding, which is C++'s
    std::mt19937: the standard fixes its 10,000th output from the default seed 5489."""
    bits = np.random.MT19937()
    bits._legacy_seeding(5489)
    assert int(bits.random_raw(10_000)[-1]) == 4_123_659_995
    starts = peers.envpool_starts(range(50))
    assert starts.shape == (50, 4) and (np.abs(starts) <= 0.05).all()
    assert np.array_equal(starts[7], peers.envpool_starts([7])[0])


def test_envpools_first_observations_are_its_reconstructed_starts():
    envpool = pytest.importorskip("envpool")  # in .venv-peers (make peers)
    envs = envpool.make("CartPole-v1", env_type="gymnasium", num_envs=5, env_seed=[3, 1, 4, 1, 5])
    obs, _ = envs.reset()
    assert np.array_equal(obs, peers.envpool_starts([3, 1, 4, 1, 5]).astype(np.float32))


def envpool_step(state, action):
    """EnvPool 1.2.5's CartPole-v1 step (``classic_control/cartpole.h``) in Python floats:
    gymnasium's but for two products grouped left to right, (m l) th' th' and (m c) c,
    where gymnasium squares first."""
    x, x_dot, theta, theta_dot = state
    force = 10.0 if action == 1 else -10.0
    c, s = math.cos(theta), math.sin(theta)
    temp = (force + 0.1 * 0.5 * theta_dot * theta_dot * s) / 1.1
    theta_acc = (9.8 * s - c * temp) / (0.5 * (4.0 / 3.0 - 0.1 * c * c / 1.1))
    x_acc = temp - 0.1 * 0.5 * theta_acc * c / 1.1
    return (x + 0.02 * x_dot, x_dot + 0.02 * x_acc, theta + 0.02 * theta_dot,
            theta_dot + 0.02 * theta_acc)


def test_envpools_cartpole_is_gymnasiums_but_for_two_products():
    """EnvPool's C++ CartPole-v1 from its starts, balanced by a PD controller for 500 steps:
    every observation is ``envpool_step``'s, bit for bit, and gymnasium's own step (its state
    set to the same start) parts from it in the last bits of some episodes."""
    envpool = pytest.importorskip("envpool")  # in .venv-peers (make peers)
    import gymnasium as gym
    n, horizon = 16, 500
    envs = envpool.make("CartPole-v1", env_type="gymnasium", num_envs=n,
                        env_seed=list(range(n)), max_episode_steps=horizon)
    obs, _ = envs.reset()
    states = [tuple(x) for x in peers.envpool_starts(range(n))]
    gyms = []
    for start in states:
        env = gym.make("CartPole-v1").unwrapped
        env.reset(seed=0)
        env.state = np.array(start)
        gyms.append(env)
    parted = np.zeros(n, dtype=bool)
    for _ in range(horizon - 1):
        act = ((obs[:, 2] + 0.5 * obs[:, 3]) > 0).astype(np.int32)
        obs, _, terminated, truncated, _ = envs.step(act)
        states = [envpool_step(st, int(a)) for st, a in zip(states, act)]
        assert np.array_equal(obs, np.array(states, dtype=np.float32))
        for k, env in enumerate(gyms):
            parted[k] |= not np.array_equal(env.step(int(act[k]))[0], obs[k])
    assert not (terminated | truncated).any() and parted.any()


def test_the_engine_runs_envpools_episodes():
    _, _, arrays, extra = peers.default_cell_sigqd("test")
    assert arrays["lengths"].shape == (2, 1, 4000)
    assert extra["computed_steps"] == arrays["lengths"].sum()
    assert peers.agreement("default_cell", {}, arrays, arrays) == "episode lengths: " \
        "8,000 of 8,000 equal"


def test_descriptor_kernel_is_iisignature():
    _, _, ours, _ = peers.work("descriptor", "sigqd", "test")
    _, _, reference, extra = peers.work("descriptor", "iisignature", "test")
    assert extra["paths"] == 90 and 2 <= extra["points"] <= 501
    text = peers.agreement("descriptor", extra, ours, reference)
    assert text.startswith("max |diff| 0.0e+00") and "100% of coefficients" in text


def test_qd_row_reports_the_archive():
    _, _, _, extra = peers.qd_sigqd("test")
    assert extra["generations"] == 3 and extra["qd_score"] > 0 and 0 < extra["coverage"] <= 1


def test_disagreement_is_counted_by_cell():
    ours = dict(lengths=np.full((1, 3, 2), 10))
    theirs = dict(lengths=ours["lengths"].copy())
    theirs["lengths"][0, 1, 0] = 9
    assert peers.agreement("robustness", {}, theirs, ours) == (
        "episode lengths: 5 of 6 equal (1 differ, in 1 of 3 cells)")


def test_unknown_task_is_one_error(capsys):
    with pytest.raises(SystemExit):
        peers.main(["--tasks", "robustness,speed"])
    assert "unknown task(s) speed" in capsys.readouterr().err


def test_committed_quick_results_have_every_column():
    result = json.loads((ROOT / "benchmarks" / "results" / "peers_quick.json").read_text())
    assert result["size"] == "quick" and result["machine"]["threads"] == peers.THREADS
    for row in result["rows"]:
        assert {"task", "contestant", "precision", "seconds", "agrees", "ours_seconds",
                "speedup_of_ours"} <= set(row), row
    assert {(r["task"], r["contestant"]) for r in result["rows"]} == {
        (t, c) for t, cs in peers.CONTESTANTS.items() for c in cs}
