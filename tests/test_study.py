"""The seed study on tiny settings: jobs, resume, adding seeds, executors, failures, bad input."""

import numpy as np
import pytest

from sigqd_utils.analysis import study
from sigqd_utils.core.population import Population
from sigqd_utils.methods import qd
from sigqd_utils.plumbing import parallel
from sigqd_utils.plumbing.provenance import run_path

SETTINGS = study.StudySettings(seed=0, me_last={"generations": 6, "checkpoint_every": 2},
                               cvt_sig={"generations": 4, "checkpoint_every": 2,
                                        "cvt_samples": 1000},
                               rollouts=2, grid_shape=(3, 4))


def job_files(d, seed):
    return sorted(p for p in study.seed_dir(d, seed).iterdir() if p.suffix == ".npz")


def same_arrays(a, b):
    with np.load(a) as x, np.load(b) as y:
        assert x.files == y.files
        for k in x.files:
            assert np.array_equal(x[k], y[k]), (a.name, k)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    d = tmp_path_factory.mktemp("whole")
    ran = study.run(SETTINGS, [1], d, d, progress=False)
    assert sorted((r["seed"], r["kind"]) for r in ran) == [(1, "cvt_sig"), (1, "me_last")]
    return d


@pytest.mark.parametrize("seeds, message", [
    ([], "seeds is empty"),
    ("1,2", "must be a list of integers"),
    (3, "must be a list of integers"),
    ([1, -1], r"seeds\[1\] must be a non-negative integer"),
    ([1, 1.5], r"seeds\[1\] must be a non-negative integer"),
    ([True], r"seeds\[0\] must be a non-negative integer"),
    ([2, 1, 2], r"repeated: \[2\]"),
])
def test_bad_seed_lists(tmp_path, seeds, message):
    with pytest.raises(ValueError, match=message):
        study.run(SETTINGS, seeds, tmp_path, tmp_path, progress=False)
    assert not any(tmp_path.iterdir())  # nothing written


@pytest.mark.parametrize("kw, message", [
    (dict(me_last={"generations": 0}), "generations must be an integer >= 1"),
    (dict(cvt_sig={"sigmaa": 1}), r"unknown or reserved QD settings \['sigmaa'\]"),
    (dict(me_last={"seed": 3}), r"reserved QD settings \['seed'\]"),
    (dict(grid_shape=(0, 4)), "grid shape must be two integers >= 1"),
    (dict(seed=-1), "seed must be a non-negative integer"),
])
def test_bad_settings(kw, message):
    with pytest.raises(ValueError, match=message):
        study.StudySettings(**kw)


def test_missing_upstream_population_is_one_clear_error(tmp_path):
    with pytest.raises(ValueError, match="population file .*me_last.npz is missing"):
        study.run(SETTINGS, [0, 1], tmp_path / "seeds", tmp_path, progress=False)
    assert not (tmp_path / "seeds").exists()


def test_killed_study_resumes_and_new_seeds_compute_alone(tmp_path, uninterrupted):
    # a study killed during seed 1's ME-Last run: a checkpoint, no return grids
    config = SETTINGS.config("me_last", 1)
    qd.run(config, study.seed_dir(tmp_path, 1), name="me_last", progress=False, stop_after=3)
    assert not study.is_done(SETTINGS, tmp_path, 1, "me_last")
    ran = study.run(SETTINGS, [1], tmp_path, tmp_path, progress=False)
    assert len(ran) == 2
    for a, b in zip(job_files(uninterrupted, 1), job_files(tmp_path, 1)):
        same_arrays(a, b)  # the same files as an uninterrupted study
    stamp = {p: p.stat().st_mtime_ns for p in job_files(tmp_path, 1)}
    ran = study.run(SETTINGS, [1, 2], tmp_path, tmp_path, progress=False)
    assert sorted((r["seed"], r["kind"]) for r in ran) == [(2, "cvt_sig"), (2, "me_last")]
    assert {p: p.stat().st_mtime_ns for p in job_files(tmp_path, 1)} == stamp  # untouched
    assert study.run(SETTINGS, [2, 1], tmp_path, tmp_path, progress=False) == []
    # other settings are another job: it reruns
    other = study.StudySettings(**{**SETTINGS.__dict__, "rollouts": 3})
    assert not study.is_done(other, tmp_path, 1, "me_last")


def test_results_without_run_records_are_recomputed_to_the_same_bytes(tmp_path, uninterrupted):
    """A fresh clone has the committed results but not the git-ignored run records: the
    jobs run again and write the same files, so the pipeline can compare them with git."""
    import shutil
    shutil.copytree(study.seed_dir(uninterrupted, 1), study.seed_dir(tmp_path, 1),
                    ignore=shutil.ignore_patterns("runs"))
    before = {p.name: p.read_bytes() for p in study.seed_dir(tmp_path, 1).iterdir()
              if p.is_file()}
    assert not study.is_done(SETTINGS, tmp_path, 1, "me_last")
    assert len(study.run(SETTINGS, [1], tmp_path, tmp_path, progress=False)) == 2
    after = {p.name: p.read_bytes() for p in study.seed_dir(tmp_path, 1).iterdir()
             if p.is_file()}
    assert after == before and "seconds" not in after["me_last_return_grids.json"].decode()
    assert "wall_seconds" not in after["me_last.json"].decode()


def test_each_seed_builds_its_own_centroids(uninterrupted, tmp_path):
    study.run(SETTINGS, [2], tmp_path, tmp_path, progress=False)
    c1 = np.load(study.seed_dir(uninterrupted, 1) / "cvt_centroids.npy")
    c2 = np.load(study.seed_dir(tmp_path, 2) / "cvt_centroids.npy")
    assert c1.shape == c2.shape == (625, 155) and not np.array_equal(c1, c2)


def test_robustness_tasks_give_the_return_grids_of_one_whole_job(tmp_path, uninterrupted,
                                                               monkeypatch):
    monkeypatch.setattr(study, "AGENTS_PER_TASK", 2)  # several tasks per population
    for kind in study.KINDS:
        study.run_job(SETTINGS, kind, 1, tmp_path / "whole")  # one task of every agent
        assert len(Population.load(study.seed_dir(tmp_path / "whole", 1) / kind)) > 4
    study.run(SETTINGS, [1], tmp_path / "tasks", tmp_path, progress=False)
    for a, b, c in zip(job_files(tmp_path / "whole", 1), job_files(tmp_path / "tasks", 1),
                       job_files(uninterrupted, 1)):
        assert a.read_bytes() == b.read_bytes() == c.read_bytes(), a.name


def test_the_progress_bar_counts_tasks_and_names_the_jobs_saved(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(study, "AGENTS_PER_TASK", 2)
    study.run(SETTINGS, [1], tmp_path, tmp_path, progress=True)
    agents = [len(Population.load(study.seed_dir(tmp_path, 1) / k)) for k in study.KINDS]
    tasks = 2 + sum(-(-n // 2) for n in agents)  # two QD runs, their robustness tasks
    err = capsys.readouterr().err
    assert f"{tasks}/{tasks} [" in err and "2 of 2 jobs; seed 1 " in err


def test_a_killed_study_reuses_its_finished_qd_runs(tmp_path, uninterrupted, monkeypatch):
    study.run(SETTINGS, [1], tmp_path, tmp_path, progress=False)
    for kind in study.KINDS:  # killed during the robustness tasks: no return grids, no marker
        path = study.return_grids_path(tmp_path, 1, kind)
        for f in (path.with_suffix(".npz"), run_path(path.parent, path.name)):
            f.unlink()
    monkeypatch.setattr(qd, "run", None)  # evolving again would fail
    assert len(study.run(SETTINGS, [1], tmp_path, tmp_path, progress=False)) == 2
    for a, b in zip(job_files(uninterrupted, 1), job_files(tmp_path, 1)):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_local_processes_and_dask_give_identical_files(tmp_path, uninterrupted, monkeypatch):
    from distributed import LocalCluster
    monkeypatch.setattr(study, "AGENTS_PER_TASK", 3)  # tasks from both jobs share the pool
    with parallel.executor(workers=2) as pool:
        study.run(SETTINGS, [1], tmp_path / "local", tmp_path, executor=pool,
                  threads=study.local_threads(None, 2), progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        with parallel.executor(scheduler=cluster.scheduler_address) as pool:
            study.run(SETTINGS, [1], tmp_path / "dask", tmp_path, executor=pool,
                      progress=False)
    for where in ("local", "dask"):
        files = job_files(tmp_path / where, 1)
        assert len(files) == 4
        for a, b in zip(files, job_files(uninterrupted, 1)):
            assert a.read_bytes() == b.read_bytes(), (where, a.name)


def test_a_failed_job_is_reported_with_its_seed_and_traceback(tmp_path):
    bad = study.seed_dir(tmp_path, 5) / "cvt_centroids.npy"
    bad.parent.mkdir(parents=True)
    bad.write_bytes(b"not an array")
    with parallel.executor(workers=2) as pool:
        with pytest.raises(study.StudyError, match=r"(?s)1 of 2 .*seed 5 CVT-Sig: ValueError: "
                           r"centroid file .* is unreadable.*Traceback"):
            study.run(SETTINGS, [5], tmp_path, tmp_path, executor=pool, progress=False)
    assert study.is_done(SETTINGS, tmp_path, 5, "me_last")  # the other job finished
    bad.unlink()
    ran = study.run(SETTINGS, [5], tmp_path, tmp_path, progress=False)
    assert [(r["seed"], r["kind"]) for r in ran] == [(5, "cvt_sig")]


def test_seed_table_and_timings(uninterrupted):
    table, joints = study.seed_table(SETTINGS, [1], uninterrupted, uninterrupted)
    assert table["population"].tolist() == ["ME-Last", "CVT-Sig"]
    pop = Population.load(study.seed_dir(uninterrupted, 1) / "me_last")
    assert table.loc[0, "number_of_solutions"] == len(pop)
    assert joints["me_last"].shape == (1, 3, 4)
    t = study.timings(SETTINGS, [1], uninterrupted)
    assert len(t) == 2 and (t["evolution"] > 0).all() and (t["robustness"] > 0).all()
    with pytest.raises(ValueError, match="seed 7 of the study has no finished ME-Last job"):
        study.seed_table(SETTINGS, [7], uninterrupted, uninterrupted)
