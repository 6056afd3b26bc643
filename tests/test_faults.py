"""Faults: a disk that fills up mid-write (a small tmpfs: one clear line, no truncated result
left in place, an older result kept), corrupted checkpoints, arrays and JSON (named, and
refused or discarded, never used)."""

import contextlib
import os
import shutil
import subprocess

import numpy as np
import pytest

from sigqd_utils import Population
from sigqd_utils.methods import qd
from sigqd_utils.plumbing.provenance import DiskFullError, write_json, write_npz
from sigqd_utils.presentation import challenge


@pytest.fixture
def tiny_disk(tmp_path):
    """A 96 KiB tmpfs (root only: CI and this machine run as root)."""
    where = tmp_path / "tiny"
    where.mkdir()
    if os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip("mounting a tmpfs needs root")
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=96k", "tmpfs", str(where)],
                      capture_output=True).returncode:
        pytest.skip("this machine does not let the tests mount a tmpfs")
    yield where
    subprocess.run(["umount", str(where)], check=True)


def test_a_full_disk_is_one_clear_error_and_the_old_file_stays(tiny_disk):
    old = np.arange(10.0)
    write_npz(tiny_disk / "r.npz", a=old)
    with pytest.raises(DiskFullError, match=r"no space left on the device of .* while writing "
                                            r"r\.npz: nothing was replaced"):
        write_npz(tiny_disk / "r.npz", a=np.zeros(200_000))
    with np.load(tiny_disk / "r.npz") as z:
        assert np.array_equal(z["a"], old)  # the old result, intact
    assert sorted(p.name for p in tiny_disk.iterdir()) == ["r.npz"]  # no temporary left


def test_a_full_disk_under_the_cli_leaves_no_partial_set(tiny_disk, tmp_path, capsys):
    np.save(tmp_path / "agent.npy", np.random.default_rng(0).normal(0, 0.3, 386))
    (tiny_disk / "filler").write_bytes(bytes(60_000))  # room for the profile, not the figures
    code = challenge.main([str(tmp_path / "agent.npy"), "--grid", "4x4", "--rollouts", "1",
                           "--out", str(tiny_disk)])
    err = capsys.readouterr().err
    assert code == 2 and "no space left" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tiny_disk.iterdir()) == ["filler"]


def test_a_corrupt_checkpoint_is_named_and_refused(tmp_path):
    config = qd.QDConfig(kind="me_last", generations=4, checkpoint_every=2, seed=1)
    (tmp_path / "me_last_checkpoint.pkl").write_bytes(b"\x80\x05not a pickle")
    with pytest.raises(ValueError, match="checkpoint .*me_last_checkpoint.pkl is corrupt"):
        qd.run(config, tmp_path, progress=False)
    assert not (tmp_path / "me_last.npz").exists()


@pytest.mark.parametrize("damage", ["truncate", "garbage"])
def test_a_corrupt_population_is_named_and_refused(tmp_path, damage):
    pop = Population(np.zeros((2, 386)), ["tanh"] * 2, ["x"] * 2, [1.0, 2.0], np.zeros((2, 0)))
    pop.save(tmp_path / "p")
    npz = tmp_path / "p.npz"
    npz.write_bytes(npz.read_bytes()[:100] if damage == "truncate" else b"garbage")
    with pytest.raises(ValueError, match=r"population .*p is corrupt"):
        Population.load(tmp_path / "p")
    assert Population.saved(tmp_path / "p") is None  # a step's reuse: discarded, recomputed


def test_corrupt_return_grids_json_is_discarded_not_used(tmp_path):
    from sigqd_utils import Grid
    from sigqd_utils.evaluation.robustness import ReturnGridSettings, save_return_grids
    grid = Grid(shape=(2, 2))
    settings = ReturnGridSettings(grid)
    save_return_grids(tmp_path / "return_grids", {"x": np.zeros((1, 2, 2))}, grid,
                  settings.record() | {})
    assert settings.made(tmp_path / "return_grids")
    (tmp_path / "return_grids.json").write_text("{not json")
    assert not settings.made(tmp_path / "return_grids")  # recomputed by the step that reuses it
    write_json(tmp_path / "return_grids.json", {"seed": 1})
    assert not settings.made(tmp_path / "return_grids")


def test_a_dask_worker_killed_mid_study_reruns_its_job_with_the_same_result(tmp_path):
    """Two Dask workers, each running one of the seed study's two jobs; one worker is killed
    with SIGKILL as soon as a job has written its first checkpoint (so both are in flight):
    the scheduler reruns its job, and every file equals an undisturbed run's."""
    from distributed import LocalCluster

    from sigqd_utils.analysis import study
    settings = study.StudySettings(seed=0, me_last={"generations": 60, "checkpoint_every": 5},
                                   cvt_sig={"generations": 40, "checkpoint_every": 5,
                                            "cvt_samples": 1000},
                                   rollouts=2, grid_shape=(3, 4))
    study.run(settings, [1], tmp_path / "calm", tmp_path, progress=False)
    killed_dir = tmp_path / "killed"
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    try:
        kill_at, done_at = kill_one_worker_mid_study(cluster, killed_dir, settings, tmp_path)
    finally:
        # the nanny restarts the killed worker; under load its shutdown can outlast the 5 s
        # distributed gives a worker to exit, which is not what this test checks (below)
        with contextlib.suppress(TimeoutError):
            cluster.close()
    assert kill_at and kill_at[0] < done_at  # the worker died while the study ran
    calm = sorted((tmp_path / "calm").rglob("*.npz"))
    assert calm and [f.relative_to(tmp_path / "calm") for f in calm] == [
        f.relative_to(killed_dir) for f in sorted(killed_dir.rglob("*.npz"))]
    for a in calm:
        assert a.read_bytes() == (killed_dir / a.relative_to(tmp_path / "calm")).read_bytes()


def kill_one_worker_mid_study(cluster, killed_dir, settings, tmp_path):
    """The seed study on ``cluster``, one of its workers SIGKILLed once a checkpoint exists
    -> (the kill's times, the study's end time)."""
    import signal
    import threading
    import time

    from distributed import Client

    from sigqd_utils.analysis import study
    from sigqd_utils.plumbing import parallel
    with Client(cluster) as client:
        pid = list(client.run(os.getpid).values())[0]
        kill_at = []

        def kill_when_running():
            deadline = time.monotonic() + 120
            while not list(killed_dir.rglob("*_checkpoint.pkl")):
                if time.monotonic() > deadline:
                    return
                time.sleep(0.02)
            os.kill(pid, signal.SIGKILL)
            kill_at.append(time.monotonic())
        killer = threading.Thread(target=kill_when_running)
        killer.start()
        with parallel.executor(scheduler=cluster.scheduler_address) as pool:
            study.run(settings, [1], killed_dir, tmp_path, executor=pool, progress=False)
        done_at = time.monotonic()
        killer.join()
    return kill_at, done_at


KEEPS_A_WORKER_BUSY = """
import os, sys, time
from sigqd_utils.plumbing import parallel

def busy(path):
    with open(path, "w") as f:
        f.write(str(os.getpid()))
    time.sleep(600)

if __name__ == "__main__":
    with parallel.executor(workers=1) as pool:
        pool.submit(busy, sys.argv[1]).result()
"""


def test_a_killed_run_leaves_no_pool_worker_alive(tmp_path):
    """kill -9 of the process that made a pool (a run's kernel): its workers exit with it
    (``parallel.die_with_parent``), none is alive 10 s later."""
    import os
    import signal
    import subprocess
    import sys
    import time
    script, marker = tmp_path / "busy.py", tmp_path / "worker.pid"
    script.write_text(KEEPS_A_WORKER_BUSY)
    parent = subprocess.Popen([sys.executable, str(script), str(marker)])
    try:
        deadline = time.monotonic() + 120
        while not (marker.exists() and marker.read_text()) and time.monotonic() < deadline:
            time.sleep(0.2)
        worker = int(marker.read_text())
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and os.path.exists(f"/proc/{worker}"):
            time.sleep(0.2)
        alive = os.path.exists(f"/proc/{worker}") and "zombie" not in \
            open(f"/proc/{worker}/status").read().lower()
        assert not alive, f"pool worker {worker} outlived its killed parent"
    finally:
        parent.kill()
