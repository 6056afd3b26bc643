"""The protocol sweep (issue 11) on a smoke-sized results folder: distances, resume, skip,
bad input. The sweep through papermill is in test_notebooks.py (test_08_protocols)."""

import numpy as np
import pytest

from sigqd_utils.analysis import protocols
from sigqd_utils.evaluation.robustness import Grid
from sigqd_utils.evaluation.table import PAPER, distance_to_paper


def test_the_paper_is_at_distance_zero():
    assert distance_to_paper(PAPER) == 0 and protocols.claims_distance(PAPER) == 0
    off = PAPER.copy()
    off.loc["RL-All", "number_of_solutions"] = 10  # fixed by design: not counted
    assert distance_to_paper(off) == 0
    off.loc["ME-Last", "robustness_score"] *= 2  # one of 13 numbers 100% off
    assert np.isclose(distance_to_paper(off), 1 / 13)
    assert protocols.claims_distance(off) > 0


@pytest.mark.parametrize("kwargs, match", [
    (dict(pole_length_mode="quarter"), "pole_length_mode must be one of"),
    (dict(rl_actions="greedy"), "rl_actions must be one of"),
    (dict(population="best"), "population must be one of"),
    (dict(training=(("generations", 10),)), "training switch must be one of"),
])
def test_bad_variants_are_one_clear_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        protocols.Variant(**kwargs)


def test_a_folder_without_populations_is_one_clear_error(tmp_path):
    with pytest.raises(ValueError, match="run steps 02-05 first"):
        protocols.Sweep(protocols.SweepSettings(), tmp_path)


def test_sweep_resumes_and_never_recomputes_a_finished_job(smoke_run, tmp_path):
    settings = protocols.SweepSettings(rollouts=2, grid=Grid(shape=(4, 5)),
                                       training=({"sig_time": "none"},))
    first = protocols.Sweep(settings, smoke_run, tmp_path, progress=False).run()
    jobs = sorted((tmp_path / "protocols").rglob("*.npz"))
    stamps = {p: p.stat().st_mtime_ns for p in jobs}
    assert len(first) >= 8 + 2 and jobs
    # a kill: one finished return-grid job lost; the rerun redoes exactly that one
    lost = next(p for p in jobs if "return_grids" in p.parts)
    lost.unlink()
    again = protocols.Sweep(settings, smoke_run, tmp_path, progress=False).run()
    assert lost.exists()
    assert {p: p.stat().st_mtime_ns for p in jobs if p != lost} == {
        p: t for p, t in stamps.items() if p != lost}
    assert again.equals(first)  # same jobs, same numbers
