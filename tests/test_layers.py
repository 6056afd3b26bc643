"""The package's layers (docs/design.md): each module imports only from its own layer and
those below it, every import counted (module level, inside functions, relative or
absolute), and no import cycle anywhere."""

import subprocess
import sys

import pytest

from sigqd_utils.plumbing import modules

GRAPH = modules.graph()
RANK = {layer: i for i, layer in enumerate(modules.LAYERS)}
TOP = len(modules.LAYERS)  # the top-level modules (the public API, the command aliases)


def rank(name: str) -> int:
    return RANK.get(modules.layer_of(name), TOP)


def test_every_module_is_in_a_layer_or_is_an_entry_point():
    top = sorted(m for m in GRAPH if modules.layer_of(m) == "")
    assert top == ["", "__main__"]  # the package and `python -m sigqd_utils`


def test_no_module_imports_from_a_layer_above_its_own():
    upward = [f"{m} imports {dep}" for m, deps in GRAPH.items() for dep in deps
              if rank(dep) > rank(m)]
    assert not upward, "\n".join(upward)


def test_there_is_no_import_cycle():
    assert modules.cycle(GRAPH) is None, " -> ".join(modules.cycle(GRAPH))


def test_the_graph_sees_lazy_and_relative_imports(tmp_path):
    pkg = tmp_path / "sigqd_utils"
    (pkg / "core").mkdir(parents=True)
    (pkg / "plumbing").mkdir()
    for f in ("__init__.py", "core/__init__.py", "plumbing/__init__.py", "plumbing/a.py"):
        (pkg / f).write_text("")
    (pkg / "core" / "b.py").write_text(
        "def f():\n    from ..plumbing import a\n    from sigqd_utils.core import c\n")
    (pkg / "core" / "c.py").write_text("from . import b\n")
    graph = modules.graph(pkg)
    assert graph["core.b"] == {"plumbing.a", "core.c"} and graph["core.c"] == {"core.b"}
    assert modules.cycle(graph) in (["core.b", "core.c", "core.b"],
                                    ["core.c", "core.b", "core.c"])


def test_the_real_graph_holds_the_lazy_imports():
    assert "methods.baselines" in GRAPH["evaluation.robustness"]  # inside Protocol.actions
    assert "presentation.challenge" in GRAPH["workflow.cli"]


def test_a_cycle_or_an_upward_import_would_be_found():
    bad = dict(GRAPH, **{"plumbing.checks": {"workflow.pipeline"}})
    assert any(rank(d) > rank(m) for m, deps in bad.items() for d in deps)
    assert modules.cycle(bad) is not None


def test_the_public_api_imports_from_the_top_level():
    import sigqd_utils
    from sigqd_utils import (  # noqa: F401
        MLP,
        Grid,
        Physics,
        Population,
        evaluate,
        evaluate_population,
        load_return_grids,
        rollout,
        signature,
        summarize,
    )
    for name in sigqd_utils.__all__:
        assert getattr(sigqd_utils, name) is not None, name
    with pytest.raises(AttributeError):
        sigqd_utils.nothing_here  # noqa: B018


def test_the_names_before_the_rename_still_import_with_a_warning():
    import sigqd_utils
    for old, new in sigqd_utils.RENAMED.items():
        with pytest.warns(DeprecationWarning, match=f"sigqd_utils.{new}"):
            assert getattr(sigqd_utils, old) is getattr(sigqd_utils, new)


@pytest.mark.parametrize("argv", [["-m", "sigqd_utils", "--help"],
                                  ["-m", "sigqd_utils", "verify", "--help"],
                                  ["-m", "sigqd_utils", "robustness", "--help"]])
def test_the_command_and_its_python_m_forms(argv):
    out = subprocess.run([sys.executable, *argv], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "usage:" in out.stdout


def test_an_unknown_subcommand_is_one_clear_error():
    from sigqd_utils.workflow import cli
    assert cli.main(["reproduse"]) == 2
    assert cli.main([]) == 2
