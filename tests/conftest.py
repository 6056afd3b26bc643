import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))

# hypothesis (tests/test_bad_input.py): the same examples on every run, so that CI is
# deterministic; HYPOTHESIS_PROFILE=explore searches with fresh random examples
import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

settings.register_profile("ci", derandomize=True)
settings.register_profile("explore", derandomize=False, max_examples=1000)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(scope="session")
def smoke_run():
    """The smoke profile run once by the pipeline into this checkout's data/smoke/ (skipped
    when current) -> its folder: test_notebooks checks each step's outputs, the site and the
    sweep build on them, so no test session runs the notebooks twice. With two test
    processes (``make test``) the second waits for the first's run, then finds it current."""
    import fcntl

    from sigqd_utils.plumbing import layout
    from sigqd_utils.workflow import pipeline
    (ROOT / "build").mkdir(exist_ok=True)
    with open(ROOT / "build" / "smoke_run.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        pipeline.Pipeline().run("smoke")
    return layout.profile_dir("smoke")
