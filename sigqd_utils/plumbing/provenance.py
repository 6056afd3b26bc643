"""Atomic outputs and what made them: package versions (results), run records (apart).

Results hold only what the code computes from its inputs and seeds, so the same
inputs give the same bytes. What differs from run to run (wall times, git
revision, host) goes to a run record, ``<results folder>/runs/<name>.json``,
which git ignores (``record_run``, ``read_run``); saved work is reused only where it
has one (``made_here``).
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import pickle
import platform
import subprocess
import tempfile
import time
from importlib import metadata
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]  # the checkout
RUNS = "runs"  # the run records' folder inside a results folder (git-ignored)
PACKAGES = ("numpy", "numba", "gymnasium", "ribs", "iisignature", "stable_baselines3",
            "sb3_contrib", "torch", "papermill")


def _file_mode() -> int:
    """The mode an ordinary new file gets: 0o666 less the umask (mkstemp would give 0o600)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


class DiskFullError(OSError):
    """The disk filled up while a result was written; nothing was replaced."""

    def __str__(self) -> str:
        return str(self.strerror)


def atomic_write(path, write) -> Path:
    """Call ``write(tmp_path)`` and rename the result onto ``path``: never half a file. A
    full disk is one DiskFullError naming the file (the old file, if any, is left as it
    was, and the temporary one removed)."""
    path = Path(path)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        os.close(fd)
        write(tmp)
        os.chmod(tmp, _file_mode())
        os.replace(tmp, path)
    except BaseException as err:
        if tmp is not None and os.path.exists(tmp):
            os.remove(tmp)
        if isinstance(err, OSError) and err.errno == errno.ENOSPC:
            raise DiskFullError(errno.ENOSPC, f"no space left on the device of {path.parent} "
                                f"while writing {path.name}: nothing was replaced; free some "
                                f"space and rerun") from None
        raise
    return path


def write_text(path, text: str) -> Path:
    return atomic_write(path, lambda tmp: Path(tmp).write_text(text))


def write_bytes(path, data: bytes) -> Path:
    return atomic_write(path, lambda tmp: Path(tmp).write_bytes(data))


def write_json(path, obj) -> Path:
    def write(tmp):
        with open(tmp, "w") as f:
            json.dump(obj, f, indent=2, sort_keys=True, default=_jsonable)
            f.write("\n")
    return atomic_write(path, write)


def write_npz(path, **arrays) -> Path:
    """Arrays to ``path`` (.npz), loadable with allow_pickle=False, atomically."""
    def write(tmp):
        with open(tmp, "wb") as f:
            np.savez(f, allow_pickle=False, **arrays)
    return atomic_write(path, write)


def write_npz_compressed(path, **arrays) -> Path:
    """As ``write_npz``, zlib-compressed (large, sparse arrays such as return grids)."""
    def write(tmp):
        with open(tmp, "wb") as f:
            np.savez_compressed(f, allow_pickle=False, **arrays)
    return atomic_write(path, write)


def write_npy(path, array) -> Path:
    """One array to ``path`` (.npy), atomically."""
    def write(tmp):
        with open(tmp, "wb") as f:
            np.save(f, array, allow_pickle=False)
    return atomic_write(path, write)


def write_pickle(path, obj) -> Path:
    def write(tmp):
        with open(tmp, "wb") as f:
            pickle.dump(obj, f, protocol=pickle.HIGHEST_PROTOCOL)
    return atomic_write(path, write)


def plain(obj):
    """``obj`` as JSON gives it back (tuples as lists), so records compare after a round trip."""
    return json.loads(json.dumps(obj, default=_jsonable))


def _jsonable(x):
    if hasattr(x, "tolist"):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def versions() -> dict:
    out = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def git_revision() -> str | None:
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                             text=True, timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain", "sigqd_utils"], cwd=ROOT,
                               capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    if rev.returncode:
        return None
    return rev.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")


def run_facts() -> dict:
    """What differs between two runs of the same inputs: revision, host, CPU, time."""
    return dict(git_revision=git_revision(), host=platform.node(), cpu=machine_kind(),
                python=platform.python_version(), finished=time.strftime("%Y-%m-%d %H:%M:%S"))


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_kind() -> str:
    """The CPU's model name with its family and model numbers, e.g. "AMD EPYC (family 25,
    model 17)": AMD names every EPYC generation alike (family 25 model 1 is a Zen 3, model 17
    a Zen 4; family 26 a Zen 5), and RL training parts between them (BENCHMARKS.md)."""
    info = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            info.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    return f"{cpu_model()} (family {info.get('cpu family', '?')}, model {info.get('model', '?')})"


def run_path(folder, name: str) -> Path:
    """Where the run record of result ``name`` in ``folder`` lives."""
    return Path(folder) / RUNS / f"{name}.json"


def record_run(folder, name: str, **facts) -> Path:
    """Write the run record of result ``name`` (wall times, ...) with ``run_facts()``."""
    return write_json(run_path(folder, name), dict(facts, **run_facts()))


def read_run(folder, name: str) -> dict | None:
    """The run record of result ``name`` in ``folder``, or None if this checkout never ran it."""
    return read_json(run_path(folder, name))


def made_here(folder, name: str) -> bool:
    """Whether this checkout made result ``name`` in ``folder`` (its run record is there).
    Saved work is reused only then: a fresh clone has no run records, so it computes every
    result again and the verdict compares them with the committed ones."""
    return run_path(folder, name).exists()


def read_json(path) -> dict | None:
    """A JSON file's content, or None if it is missing or unreadable."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError):
        return None


def file_hash(*paths) -> str:
    """sha256 over the bytes of files (sorted, for folders: every file inside)."""
    h = hashlib.sha256()
    files = []
    for p in map(Path, paths):
        files += sorted(q for q in p.rglob("*") if q.is_file()) if p.is_dir() else [p]
    for f in files:
        if f.suffix in (".pyc",) or "__pycache__" in f.parts:
            continue
        h.update(str(f.name).encode())
        h.update(f.read_bytes())
    return h.hexdigest()
