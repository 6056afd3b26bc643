"""The exact batched kernels, compiled by numba and cached (``cache=True``).

numba drops a cached kernel when the file defining it changes, not when a function it
inlines from another module does: an edit of ``policy.py`` would leave every
environment's kernel stale, silently. So the cache lives in a folder named by a hash of
the source of every module with kernels (``KERNEL_PACKAGES``): ``sigqd-<hash>`` inside
``NUMBA_CACHE_DIR``, or inside numba's user-wide cache folder when that is not set.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numba
from numba.misc.appdirs import AppDirs

PACKAGE = Path(__file__).resolve().parents[1]
KERNEL_PACKAGES = ("engine", "envs")  # sigqd_utils' subpackages that define numba kernels


def kernel_source_hash(package: Path = PACKAGE) -> str:
    """16 hex digits of the SHA-256 of the kernel modules' names and sources."""
    h = hashlib.sha256()
    for path in sorted(p for sub in KERNEL_PACKAGES for p in (package / sub).glob("*.py")):
        h.update(f"{path.parent.name}/{path.name}\0".encode() + path.read_bytes())
    return h.hexdigest()[:16]


_base = numba.config.CACHE_DIR or AppDirs(appname="numba", appauthor=False).user_cache_dir
numba.config.CACHE_DIR = str(Path(_base) / f"sigqd-{kernel_source_hash()}")
