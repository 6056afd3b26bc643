"""One run per profile at a time (plumbing.lock): a second run is refused with the holder's
pid and start, a lock left by a killed run is recovered, the pipeline's kernels inherit it."""

import os
import signal
import subprocess
import sys

import pytest

from sigqd_utils.plumbing import layout, lock
from sigqd_utils.workflow import pipeline
from sigqd_utils.workflow.steps import CHECKOUT, STEPS, Project

HOLDER = """
import sys, time
from sigqd_utils.plumbing import lock
lock.hold(sys.argv[1], "a long run")
print("held", flush=True)
time.sleep(120)
"""


@pytest.fixture
def holder(tmp_path):
    """A second process holding the lock of tmp_path/data/t."""
    folder = tmp_path / "data" / "t"
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(folder)],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    yield folder, proc
    proc.kill()
    proc.wait()


def sandbox(tmp_path) -> pipeline.Pipeline:
    (tmp_path / "notebooks").mkdir(exist_ok=True)
    (tmp_path / "notebooks" / "01_signature_demo.ipynb").write_bytes(
        CHECKOUT.notebook("01_signature_demo").read_bytes())
    (tmp_path / "params").mkdir(exist_ok=True)
    (tmp_path / "params" / "t.yaml").write_text(
        "common: {seed: 0}\nnotebooks:\n  01_signature_demo: {generations: 2, rollouts: 2}\n")
    return pipeline.Pipeline(Project(root=tmp_path, steps=STEPS[:1]))


def test_a_second_run_says_who_holds_the_profile_and_exits(tmp_path, holder, capsys):
    folder, proc = holder
    assert pipeline.main(["--profile", "t"], sandbox(tmp_path)) == 2
    err = capsys.readouterr().err
    assert f"is being run by process {proc.pid} (a long run) since 20" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not list(folder.rglob("*.ipynb"))  # nothing ran


def test_a_notebook_run_by_hand_into_a_held_profile_is_refused(holder):
    folder, proc = holder
    with pytest.raises(lock.LockedError, match=f"process {proc.pid}"):
        layout.folders("05_robustness", "t", data_dir=folder)


def test_a_lock_left_by_a_killed_run_is_recovered(tmp_path, holder, capsys):
    folder, proc = holder
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    report = sandbox(tmp_path).run("t")  # its kernel runs under the pipeline's lock
    assert not report[0]["skipped"]
    assert f"the lock of process {proc.pid} (a long run" in capsys.readouterr().err
    assert (folder / "runs" / "lock").read_text() == ""  # released at the end


def test_locks_are_per_profile_and_reentrant(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    held = lock.hold(a)
    try:
        assert lock.hold(a) is None  # this process holds it already
        with lock.holding(b) as where:
            assert where == b.resolve()
            assert str(b.resolve()) in os.environ[lock.LOCKED_ENV]
        assert lock.LOCKED_ENV not in os.environ or str(b) not in os.environ[lock.LOCKED_ENV]
    finally:
        lock.release(held)


def test_every_folder_of_a_profile_shares_its_lock():
    data = (layout.ROOT / "data").resolve()
    assert layout.lock_folder(layout.ROOT / "data/paper/seeds/seed_3") == data / "paper"
    assert layout.lock_folder(layout.ROOT / "data/paper/protocols") == data / "paper"
    assert layout.lock_folder(layout.ROOT / "data/scratch/05_robustness") == \
        data / "scratch" / "05_robustness"


def test_two_processes_racing_for_one_profile(tmp_path):
    """Two processes start at once: exactly one gets the lock."""
    script = ("import sys, time\nfrom sigqd_utils.plumbing import lock\n"
              "try:\n    lock.hold(sys.argv[1]); print('got'); time.sleep(3)\n"
              "except lock.LockedError: print('refused')\n")
    procs = [subprocess.Popen([sys.executable, "-c", script, str(tmp_path / "p")],
                              stdout=subprocess.PIPE, text=True) for _ in range(2)]
    outs = sorted(p.communicate(timeout=60)[0].strip() for p in procs)
    assert outs == ["got", "refused"]
