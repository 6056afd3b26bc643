"""benchmarks/peers.py: the contestants that run in the project's own environment (sigqd,
gymnasium's vector env, iisignature) on a tiny size, and the checks every row gets. The
JAX contestants run in .venv-peers only (``make peers``)."""

import importlib.util
import json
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
