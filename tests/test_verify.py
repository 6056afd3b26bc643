"""The verdict: result files against their committed versions, and how they differ."""

import json
import os
import subprocess

import numpy as np
import pytest

from sigqd_utils.plumbing import provenance
from sigqd_utils.workflow import verify


@pytest.fixture
def repo(tmp_path, monkeypatch):
    """A git repository with committed results: arrays, a table, JSON, a figure."""
    def git(*args):
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)
    git("init", "-q")
    git("config", "user.email", "t@t")
    git("config", "user.name", "t")
    (tmp_path / ".gitignore").write_text("ignored/\n")
    provenance.write_npz(tmp_path / "a.npz", grids=np.arange(6.0).reshape(2, 3))
    (tmp_path / "t.csv").write_text("population,score\nME-Last,1.5\nCVT-Sig,2\n")
    provenance.write_json(tmp_path / "m.json", {"seed": 0, "grid": {"shape": [20, 20]},
                                                "agents": [{"steps": 1}, {"steps": 2}]})
    (tmp_path / "f.png").write_bytes(b"png")
    git("add", "-A")
    git("commit", "-qm", "results")
    monkeypatch.setattr(verify, "ROOT", tmp_path)
    return tmp_path


def files(repo):
    return [repo / n for n in ("a.npz", "t.csv", "m.json", "f.png")]


def test_identical_files_are_reproduced(repo):
    check = verify.check(files(repo))
    assert check.reproduced
    assert check.text() == "reproduced: 4 of 4 result files identical to the committed ones"


def test_differences_are_described_per_kind_of_file(repo):
    provenance.write_npz(repo / "a.npz", grids=np.arange(6.0).reshape(2, 3) + [0, 0, 0.25])
    (repo / "t.csv").write_text("population,score\nME-Last,1.5\nCVT-Sig,3\n")
    provenance.write_json(repo / "m.json", {"seed": 0, "grid": {"shape": [20, 5]},
                                            "agents": [{"steps": 1}, {"steps": 3}]})
    (repo / "f.png").write_bytes(b"png2")
    check = verify.check(files(repo))
    assert not check.reproduced
    assert check.differ["a.npz"] == "grids: 2 of 6 entries differ, largest |difference| 0.25"
    assert check.differ["t.csv"] == "1 of 4 cells differ: row 1 score: 2.0 -> 3.0"
    assert check.differ["m.json"] == "2 keys differ: agents.1.steps: 2 -> 3; grid.shape.1: 20 -> 5"
    assert check.differ["f.png"] == "bytes differ (3 -> 4 bytes)"
    assert check.text().splitlines()[-1].startswith("not reproduced: 4 of 4 result files differ")


def test_new_missing_and_ignored_files(repo):
    (repo / "new.csv").write_text("x\n")
    (repo / "ignored").mkdir()
    (repo / "ignored" / "model.zip").write_bytes(b"zip")
    (repo / "f.png").unlink()
    check = verify.check([*files(repo), repo / "new.csv", repo / "ignored" / "model.zip"])
    assert check.new == ["new.csv"] and check.missing == ["f.png"]
    assert "ignored/model.zip" not in check.text() and not check.reproduced


def test_a_file_staged_but_not_committed_is_new(repo):
    (repo / "staged.csv").write_text("x\n")
    subprocess.run(["git", "add", "staged.csv"], cwd=repo, check=True)
    check = verify.check([*files(repo), repo / "staged.csv"])
    assert check.new == ["staged.csv"] and not check.error  # reported, not a traceback


def test_uncommitted_profile_and_no_git(repo, tmp_path_factory, monkeypatch):
    (repo / "ignored").mkdir()
    (repo / "ignored" / "x.npz").write_bytes(b"x")
    assert "nothing to compare with" in verify.check([repo / "ignored" / "x.npz"]).text()
    elsewhere = tmp_path_factory.mktemp("nogit")
    monkeypatch.setattr(verify, "ROOT", elsewhere)
    (elsewhere / "a.csv").write_text("a\n")
    assert verify.check([elsewhere / "a.csv"]).text().startswith("not verified: no git")


def test_outputs_keep_ordinary_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        path = provenance.write_json(tmp_path / "x.json", {"a": 1})
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644
    assert json.loads(path.read_text()) == {"a": 1}
