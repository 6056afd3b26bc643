"""One run per profile at a time: an advisory lock on the profile's results folder.

``hold(folder)`` takes the lock of a profile's results folder (``layout.lock_folder``
says which folder a path belongs to) for as long as this process runs, or until
``release``. The lock is an ``fcntl.flock`` on
``<profile>/runs/lock``, which the kernel drops when its process ends, however it
ends: a lock left by a killed run is recovered by the next one, which says so. The
file also says who holds it (pid, command, since when), so a second run exits with
one line naming them. The pipeline holds the lock and tells the notebooks' kernels
(``SIGQD_LOCKED``), which then do not take it again; a notebook run by hand takes it
itself (``layout.folders``), as do the seed study and the protocol sweep.
"""

from __future__ import annotations

import fcntl
import json
import os
import sys
import time
from pathlib import Path

from sigqd_utils.plumbing.provenance import ROOT, RUNS

LOCKED_ENV = "SIGQD_LOCKED"  # profile folders a parent process holds (os.pathsep-separated)
_HELD: dict[Path, int] = {}  # profile folder -> the open lock file's descriptor


class LockedError(RuntimeError):
    """Another process is running this profile; the message names it."""


def _held_by_parent(profile: Path) -> bool:
    return str(profile) in os.environ.get(LOCKED_ENV, "").split(os.pathsep)


def hold(folder, what: str | None = None) -> Path | None:
    """Take the lock of ``folder``'s profile for this process (a no-op when this process or
    its parent holds it already). Returns the profile folder locked now, or None; raises
    LockedError naming the holder when another process has it."""
    profile = Path(folder).resolve()
    if profile in _HELD or _held_by_parent(profile):
        return None
    path = profile / RUNS / "lock"
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = _read(fd)
        os.close(fd)
        raise LockedError(
            f"{_name(profile)} is being run by process {holder.get('pid', '?')} "
            f"({holder.get('command', 'unknown command')}) since {holder.get('since', '?')}: "
            f"wait for it to finish, or stop it") from None
    before = _read(fd)
    if before.get("pid") and before.get("pid") != os.getpid():
        print(f"note: {_name(profile)}: the lock of process {before['pid']} "
              f"({before.get('command', '?')}, since {before.get('since', '?')}), which no "
              f"longer runs, was recovered", file=sys.stderr)
    record = dict(pid=os.getpid(), command=what or " ".join(
        [Path(sys.argv[0]).name, *sys.argv[1:]]) or "python",
        since=time.strftime("%Y-%m-%d %H:%M:%S"))
    os.ftruncate(fd, 0)
    os.pwrite(fd, (json.dumps(record) + "\n").encode(), 0)
    _HELD[profile] = fd
    return profile


def release(profile: Path | None) -> None:
    """Drop a lock ``hold`` took (None: nothing to drop)."""
    if profile is None or profile not in _HELD:
        return
    fd = _HELD.pop(profile)
    os.ftruncate(fd, 0)
    fcntl.flock(fd, fcntl.LOCK_UN)
    os.close(fd)


class holding:
    """``with holding(folder):`` the profile's lock for the block, and for the kernels
    and processes started inside it (``SIGQD_LOCKED``)."""

    def __init__(self, folder, what: str | None = None):
        self.folder, self.what = folder, what

    def __enter__(self):
        self.profile = hold(self.folder, self.what)
        self.saved = os.environ.get(LOCKED_ENV)
        held = Path(self.folder).resolve()
        os.environ[LOCKED_ENV] = os.pathsep.join(filter(None, [self.saved, str(held)]))
        return held

    def __exit__(self, *exc):
        if self.saved is None:
            os.environ.pop(LOCKED_ENV, None)
        else:
            os.environ[LOCKED_ENV] = self.saved
        release(self.profile)
        return False


def _read(fd: int) -> dict:
    try:
        return json.loads(os.pread(fd, 4096, 0).decode() or "{}")
    except (OSError, ValueError):
        return {}


def _name(profile: Path) -> str:
    try:
        return f"profile {profile.relative_to((ROOT / 'data').resolve())}"
    except ValueError:
        return str(profile)
