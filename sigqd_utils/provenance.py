"""Atomic outputs and what made them: package versions, git revision, seeds."""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import subprocess
import tempfile
from importlib import metadata
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("numpy", "numba", "gymnasium", "ribs", "iisignature", "stable_baselines3",
            "sb3_contrib", "torch", "papermill")


def atomic_write(path, write) -> Path:
    """Call ``write(tmp_path)`` and rename the result onto ``path``: never half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path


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
