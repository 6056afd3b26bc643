"""pyproject.toml declares the direct dependencies once; environment.txt pins exactly their
closure: nothing missing, nothing unused, every pin installed at its version."""

import tomllib
from importlib import metadata

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from sigqd_utils.plumbing.provenance import ROOT

BUILD = {"setuptools"}  # pinned for iisignature's build step (--no-build-isolation)


def pins() -> dict:
    out = {}
    for line in (ROOT / "environment.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            req = Requirement(line)
            assert str(req.specifier).startswith("=="), f"not an exact pin: {line}"
            out[canonicalize_name(req.name)] = str(req.specifier)[2:]
    return out


def direct() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return [Requirement(r) for r in (*project["dependencies"],
                                     *project["optional-dependencies"]["dev"])]


def closure(requirements) -> set[str]:
    """Every distribution the requirements need, extras and markers as installed."""
    todo, done, names = list(requirements), set(), set()
    while todo:
        req = todo.pop()
        key = (canonicalize_name(req.name), tuple(sorted(req.extras)))
        if key in done:
            continue
        done.add(key)
        names.add(key[0])
        for r in map(Requirement, metadata.distribution(req.name).requires or []):
            if r.marker is None or any(r.marker.evaluate({"extra": e})
                                       for e in ("", *req.extras)):
                todo.append(r)
    return names


def test_every_direct_dependency_is_pinned():
    assert {canonicalize_name(r.name) for r in direct()} <= set(pins())


def test_no_pin_is_unused():
    unused = set(pins()) - closure(direct()) - BUILD
    assert not unused, f"pinned but nothing needs them: {sorted(unused)}"


def test_every_needed_package_is_pinned_and_installed_as_pinned():
    pinned = pins()
    assert closure(direct()) <= set(pinned)
    wrong = {n: (v, metadata.version(n)) for n, v in pinned.items()
             if metadata.version(n).split("+")[0] != v}
    assert not wrong, f"installed versions differ from environment.txt: {wrong}"


def test_the_package_is_installed_from_this_checkout():
    import sigqd_utils
    assert sigqd_utils.__file__.startswith(str(ROOT))
