"""The papermill runner: clear errors, stamps, skipping unchanged steps."""

import io
import json

import pytest

from sigqd_utils.plumbing import layout
from sigqd_utils.workflow import pipeline
from sigqd_utils.workflow.steps import CHECKOUT, STEPS, PipelineError, Project, Step


def test_unknown_profile_lists_valid_ones(capsys):
    assert pipeline.main(["--profile", "nope"]) == 2
    err = capsys.readouterr().err
    assert "unknown profile 'nope'" in err and "smoke" in err and "Traceback" not in err


def test_unknown_step_lists_valid_ones(capsys):
    assert pipeline.main(["--profile", "smoke", "--only", "07_x"]) == 2
    err = capsys.readouterr().err
    assert "unknown step '07_x'" in err and "01_signature_demo" in err


def test_return_grids_exist():
    assert {"smoke", "quick", "paper", "paper_fixed_horizon"} <= set(CHECKOUT.profiles())


def test_a_profile_runs_the_steps_it_lists():
    """Another environment's profile lists steps 02-07 and 10: those run (and are
    verified), the rest do not; --only a step it does not list is one clear error."""
    cfg = CHECKOUT.load_profile("acrobot")
    names = [s.name for s in CHECKOUT.profile_steps(cfg)]
    assert names == ["02_me_last", "03_cvt_sig", "04_rl_baselines", "05_robustness",
                     "06_table1", "07_seeds", "10_challenge"]
    assert cfg["common"]["env"] == "Acrobot-v1"
    files = {p.name for p in CHECKOUT.result_files("acrobot")}
    assert "table1.csv" in files and "fig1_signatures.npz" not in files
    assert "calibration.json" in files  # step 10's folder, expanded
    assert [s.name for s in CHECKOUT.profile_steps(CHECKOUT.load_profile("paper"))] == [
        s.name for s in STEPS]
    with pytest.raises(PipelineError, match="profile 'acrobot' does not run step "
                                            "'01_signature_demo'"):
        pipeline.Pipeline().run("acrobot", only="01_signature_demo")


def sandbox_pipeline(root, steps=STEPS[:1]) -> pipeline.Pipeline:
    """A pipeline over ``root`` (its notebooks/ and params/), with ``steps``."""
    return pipeline.Pipeline(Project(root=root, steps=tuple(steps)))


@pytest.fixture
def sandbox(tmp_path):
    """A copy of one notebook and a profile t under tmp_path, where its pipeline writes."""
    nb = tmp_path / "notebooks"
    nb.mkdir()
    (nb / "01_signature_demo.ipynb").write_bytes(CHECKOUT.notebook("01_signature_demo")
                                                 .read_bytes())
    params = tmp_path / "params"
    params.mkdir()
    (params / "t.yaml").write_text(
        "common: {seed: 0}\nnotebooks:\n  01_signature_demo: {generations: 2, rollouts: 2}\n")
    return tmp_path


def test_second_run_skips_and_force_reruns(sandbox, monkeypatch):
    import os
    for name in ("MPLBACKEND", "SIGQD_PROGRESS"):
        monkeypatch.delenv(name, raising=False)
    cache = os.environ["NUMBA_CACHE_DIR"]  # conftest's: the kernels compile nothing again
    pipe = sandbox_pipeline(sandbox)
    first = pipe.run("t")
    assert "MPLBACKEND" not in os.environ and "SIGQD_PROGRESS" not in os.environ  # restored
    assert os.environ["NUMBA_CACHE_DIR"] == cache
    assert not first[0]["skipped"]
    assert (sandbox / "data/t/runs/steps/01_signature_demo.json").exists()
    assert (sandbox / "data/t/executed/01_signature_demo.ipynb").exists()
    assert pipe.run("t")[0]["skipped"]
    assert not pipe.run("t", force=True)[0]["skipped"]
    (sandbox / "params/t.yaml").write_text(
        "common: {seed: 1}\nnotebooks:\n  01_signature_demo: {generations: 2, rollouts: 2}\n")
    assert pipe.status("t")[0]["state"] == "stale"  # parameters changed: the run's own test


def run_failing(sandbox, capsys, settings: str) -> str:
    """Run profile t with these 01_signature_demo settings; it must fail: its message."""
    (sandbox / "params/t.yaml").write_text(
        f"common: {{seed: 0}}\nnotebooks:\n  01_signature_demo: {settings}\n")
    assert pipeline.main(["--profile", "t"], sandbox_pipeline(sandbox)) == 2
    return capsys.readouterr().err


def test_failing_notebook_names_cell_and_error(sandbox, capsys):
    err = run_failing(sandbox, capsys, "{generations: 0}")
    assert "01_signature_demo" in err and "cell" in err and "ValueError" in err
    assert "generations" in err


def test_reusing_a_profile_that_has_not_run_is_a_clear_error(sandbox):
    step = Step("01_signature_demo", ())
    with pytest.raises(PipelineError, match="make reproduce PROFILE=other"):
        sandbox_pipeline(sandbox).input_hash(step, {"reuse_profile": "other"},
                                             sandbox / "stamps")


def test_compared_profile_table_enters_the_hash(sandbox):
    step = Step("01_signature_demo", (), compares=("table1.csv",))
    params, pipe = {"compare_profile": "other"}, sandbox_pipeline(sandbox)
    before = pipe.input_hash(step, params, sandbox / "stamps")
    (sandbox / "data/other").mkdir(parents=True)
    (sandbox / "data/other/table1.csv").write_text("population\n")
    assert pipe.input_hash(step, params, sandbox / "stamps") != before


def test_files_a_step_uses_enter_its_hash_as_they_are(sandbox):
    """Step.uses (step 10's own profile's results): no upstream stamp is needed, and the
    hash follows the files matching each pattern, added, edited or removed."""
    step = Step("01_signature_demo", (), uses=("seeds/seed_*/*_return_grids.npz",))
    data = sandbox / "data" / "t"
    params, pipe = {"data_dir": str(data)}, sandbox_pipeline(sandbox)
    before = pipe.input_hash(step, params, sandbox / "stamps")
    found = data / "seeds" / "seed_1" / "me_last_return_grids.npz"
    found.parent.mkdir(parents=True)
    found.write_bytes(b"a")
    added = pipe.input_hash(step, params, sandbox / "stamps")
    found.write_bytes(b"b")
    edited = pipe.input_hash(step, params, sandbox / "stamps")
    (data / "seeds" / "seed_1" / "other.npz").write_bytes(b"c")  # matches no pattern
    assert len({before, added, edited}) == 3
    assert pipe.input_hash(step, params, sandbox / "stamps") == edited
    found.unlink()
    assert pipe.input_hash(step, params, sandbox / "stamps") == before


def test_bad_scheduler_address_is_one_line(capsys):
    assert pipeline.main(["--profile", "smoke", "--scheduler", "nohost"]) == 2
    err = capsys.readouterr().err
    assert "tcp://HOST:8786" in err and "Traceback" not in err


def test_every_module_a_notebook_imports_is_declared():
    pipe = pipeline.Pipeline()
    for step in STEPS:
        names = (*step.computes, *step.draws)
        declared = {pipeline.modules.name_of(f) for f in pipeline.modules.closure(names)}
        used = pipeline.notebook_imports(CHECKOUT.notebook(step.name))
        assert used <= declared, (step.name, used - declared)
        assert pipe.closure(names)  # the stamps see some code


def test_a_step_computes_with_what_it_declares_not_with_drawing_code():
    pipe = pipeline.Pipeline()
    by_name = {s.name: {pipeline.modules.name_of(f) for f in pipe.closure(s.computes)}
               for s in STEPS}
    assert {"methods.baselines", "core.rollout", "engine.policy", "envs.cartpole",
            "engine.episode"} <= by_name["04_rl_baselines"]
    assert {"presentation.plots", "evaluation.table", "methods.qd"}.isdisjoint(
        by_name["04_rl_baselines"])
    assert "presentation.plots" not in by_name["02_me_last"]
    assert "evaluation.table" not in by_name["05_robustness"]
    assert {"evaluation.table", "evaluation.robustness", "core.population"} <= by_name["06_table1"]
    assert {"methods.qd", "core.signature", "core.rollout"} <= by_name["03_cvt_sig"]
    assert not any(m.startswith(("plumbing", "presentation", "workflow"))
                   for names in by_name.values() for m in names)


def edited_copy(tmp_path):
    """A copy of the package (to edit) and the checkout's notebooks (a copy, to edit)."""
    import shutil
    src = tmp_path / "sigqd_utils"
    shutil.copytree(pipeline.modules.SOURCE, src, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(CHECKOUT.notebooks, tmp_path / "notebooks")
    return src, pipeline.Pipeline(Project(root=tmp_path, source=src, params=CHECKOUT.params))


def hashes(pipe, stamps):
    return {s.name: (pipe.input_hash(Step(s.name, s.outputs, s.computes, s.draws),
                                     {"seed": 0}, stamps), pipe.draw_hash(s))
            for s in pipe.project.steps}


def append(path, text):
    path.write_text(path.read_text() + text)


def test_a_figure_only_change_redraws_without_recomputing(tmp_path):
    """Editing plots.py leaves every input hash as it was and changes the draw hash of the
    steps that draw with it; editing the method changes its steps' input hashes."""
    src, pipe = edited_copy(tmp_path)
    before = hashes(pipe, tmp_path)
    append(src / "presentation" / "plots.py", "\n# a figure change\n")
    after = hashes(pipe, tmp_path)
    assert all(after[n][0] == before[n][0] for n in before)
    assert after["04_rl_baselines"][1] != before["04_rl_baselines"][1]
    append(src / "methods" / "baselines.py", "\n# a change\n")
    assert hashes(pipe, tmp_path)["04_rl_baselines"][0] != before["04_rl_baselines"][0]


@pytest.mark.parametrize("module", ["plumbing/progress.py", "plumbing/provenance.py",
                                    "plumbing/layout.py", "plumbing/checks.py",
                                    "presentation/docs.py", "workflow/verify.py"])
def test_editing_plumbing_or_docs_code_stales_no_step(tmp_path, module):
    src, pipe = edited_copy(tmp_path)
    before = hashes(pipe, tmp_path)
    append(src / module, "\n# an edit\n")
    assert hashes(pipe, tmp_path) == before


def test_editing_a_markdown_cell_only_redraws(tmp_path):
    src, pipe = edited_copy(tmp_path)
    before = hashes(pipe, tmp_path)
    nb = tmp_path / "notebooks" / "04_rl_baselines.ipynb"
    cells = json.loads(nb.read_text())
    next(c for c in cells["cells"] if c["cell_type"] == "markdown")["source"].append("\nEdited.")
    nb.write_text(json.dumps(cells))
    after = hashes(pipe, tmp_path)
    assert all(after[n][0] == before[n][0] for n in before)
    assert [n for n in before if after[n][1] != before[n][1]] == ["04_rl_baselines"]


def test_editing_the_engine_stales_every_step_that_uses_it(tmp_path):
    src, pipe = edited_copy(tmp_path)
    before = hashes(pipe, tmp_path)
    append(src / "engine" / "episode.py", "\n# an edit\n")
    after = hashes(pipe, tmp_path)
    assert {n for n in before if after[n][0] != before[n][0]} == {s.name for s in STEPS}


def test_a_setting_the_notebook_does_not_declare_is_one_clear_error(sandbox, capsys):
    err = run_failing(sandbox, capsys, "{generatons: 2}")
    assert "['generatons']" in err and "does not declare" in err and "generations" in err


def test_a_step_that_writes_an_undeclared_file_is_an_error(sandbox):
    step = STEPS[0]
    pipe = sandbox_pipeline(sandbox, [Step(step.name, step.outputs[:1], step.computes,
                                           step.draws)])
    with pytest.raises(PipelineError, match="does not declare.*fig1_signatures.png"):
        pipe.run("t")


def test_status_reports_each_step(sandbox, capsys):
    pipe = sandbox_pipeline(sandbox)
    assert pipe.status("t")[0]["state"] == "not run"
    pipe.run("t")
    assert pipe.status("t")[0]["state"] == "current"
    assert pipeline.main(["--profile", "t", "--status"], pipe) == 0
    assert "01_signature_demo    current" in capsys.readouterr().out


def test_hashes_do_not_depend_on_where_the_checkout_is(tmp_path):
    step = Step("01_signature_demo", ())
    digests = []
    for where in ("a", "b"):
        root = tmp_path / where
        pipe = pipeline.Pipeline(Project(root=root, notebooks=CHECKOUT.notebooks))
        params = {"seed": 0, "data_dir": str(root / "data/p"), "figures_dir": str(root / "f")}
        digests.append(pipe.input_hash(step, params, root / "stamps"))
    assert digests[0] == digests[1]


def test_malformed_profile_names_file_line_and_problem(sandbox, capsys):
    (sandbox / "params/t.yaml").write_text("common: {seed: 0\nnotebooks: {}\n")
    assert pipeline.main(["--profile", "t"], sandbox_pipeline(sandbox)) == 2
    err = capsys.readouterr().err
    assert "t.yaml: line 2" in err and "not valid YAML" in err and "Traceback" not in err
    (sandbox / "params/t.yaml").write_text("- just\n- a list\n")
    assert pipeline.main(["--profile", "t"], sandbox_pipeline(sandbox)) == 2
    assert "must be a mapping" in capsys.readouterr().err


# profile t with a reader step after 01 (a profile runs the steps it lists)
READER_PROFILE = ("common: {seed: 0}\nnotebooks:\n  01_signature_demo: {generations: 2, "
                  "rollouts: 2}\n  02_reader: {}\n")


def test_only_a_step_whose_upstream_outputs_changed_says_so(sandbox):
    upstream = STEPS[0]
    reader = Step("02_reader", ("r.txt",), reads=(upstream.name,))
    (sandbox / "notebooks" / "02_reader.ipynb").write_bytes(
        (sandbox / "notebooks" / "01_signature_demo.ipynb").read_bytes())
    (sandbox / "params/t.yaml").write_text(READER_PROFILE)
    pipe = sandbox_pipeline(sandbox, (upstream, reader))
    pipe.run("t", only=upstream.name)
    cfg = pipe.project.load_profile("t")
    data_dir, figures_dir = pipe.project.dirs_for("t", cfg)
    params = pipe.step_parameters(cfg, reader.name, "t", data_dir, figures_dir)
    pipe.input_hash(reader, params, data_dir / layout.STEP_RECORDS)  # upstream as stamped: fine
    (data_dir / "fig1_signatures.npz").write_bytes(b"truncated")
    with pytest.raises(PipelineError, match="changed or went missing since "
                       "01_signature_demo ran: rerun 01_signature_demo first"):
        pipe.input_hash(reader, params, data_dir / layout.STEP_RECORDS)
    assert [r["state"] for r in pipe.status("t")] == ["stale", "not run"]


def test_readers_rerun_when_upstream_outputs_change_not_when_restored(sandbox):
    upstream = STEPS[0]
    reader = Step("02_reader", ("r.txt",), reads=(upstream.name,))
    cells = [{"cell_type": "code", "id": "p", "metadata": {"tags": ["parameters"]},
              "outputs": [], "execution_count": None, "source": "data_dir = '.'\n"},
             {"cell_type": "code", "id": "w", "metadata": {}, "outputs": [],
              "execution_count": None,
              "source": "from pathlib import Path\n(Path(data_dir) / 'r.txt').write_text('r')\n"}]
    (sandbox / "notebooks" / "02_reader.ipynb").write_text(json.dumps(
        {"cells": cells, "metadata": {"kernelspec": {"name": "sigqd", "display_name": "sigqd",
                                                     "language": "python"}},
         "nbformat": 4, "nbformat_minor": 5}))
    (sandbox / "params/t.yaml").write_text(READER_PROFILE)
    pipe = sandbox_pipeline(sandbox, (upstream, reader))
    assert [r["skipped"] for r in pipe.run("t")] == [False, False]
    assert [r["skipped"] for r in pipe.run("t")] == [True, True]
    # an edited output: its step reruns and writes the same bytes again, so its reader's
    # inputs are as stamped and it stays skipped
    (sandbox / "data/t/figures/fig1_signatures.png").write_bytes(b"edited")
    assert [r["skipped"] for r in pipe.run("t")] == [False, True]
    # other parameters upstream: other outputs, so the reader reruns too
    (sandbox / "params/t.yaml").write_text(READER_PROFILE.replace("generations: 2",
                                                                  "generations: 3"))
    assert [r["skipped"] for r in pipe.run("t")] == [False, False]


def test_a_notebook_bar_reports_its_line_to_the_watched_file(tmp_path, monkeypatch):
    from sigqd_utils.plumbing import progress
    path = tmp_path / "step.progress"
    monkeypatch.setenv(progress.PROGRESS_ENV, str(path))
    with progress.bar(total=4, desc="RL-All", mininterval=0) as bar:
        for _ in range(4):
            bar.update(1)
        bar.set_postfix_str("PPO seed 3: solved")
    line = progress.read(path)
    assert line.startswith("RL-All: 100%") and "4/4" in line
    monkeypatch.delenv(progress.PROGRESS_ENV)
    path.unlink()
    with progress.bar(total=1, mininterval=0) as bar:
        bar.update(1)
    assert not path.exists()  # a notebook run by hand writes no progress file


def test_a_bar_grows_when_work_is_found_on_the_way_the_widgets_too():
    from tqdm.notebook import tqdm as widget_bar

    from sigqd_utils.plumbing import progress
    with progress.bar(total=2, mininterval=0, file=io.StringIO()) as text:
        text.update(2)
        progress.grow(text, 3)
        assert (text.n, text.total) == (2, 5)
    widget = widget_bar(total=2, display=False)
    progress.grow(widget, 3)
    assert widget.total == widget.container.children[1].max == 5
    widget.close()


def test_the_pipeline_shows_the_latest_progress_line_while_a_step_runs(tmp_path):
    import threading
    import time

    from sigqd_utils.plumbing import progress
    path, shown, done = tmp_path / "step.progress", [], threading.Event()

    class Bar:
        def set_postfix_str(self, text, refresh=True):
            shown.append(text)
    watcher = threading.Thread(target=pipeline._watch, args=(path, Bar(), "04_rl", done, 0.05))
    watcher.start()
    path.write_text("RL-All:  25%| 12/48 [PPO seed 3: solved]\n")
    time.sleep(0.3)
    done.set()
    watcher.join()
    assert shown == ["04_rl: RL-All:  25%| 12/48 [PPO seed 3: solved]"]
    assert progress.read(tmp_path / "none") == ""


def test_status_after_edits_of_each_kind(tmp_path):
    """On a run of step 01: a plumbing or docs edit leaves it current, a drawing module or a
    Markdown cell makes it "redraw", an engine edit makes it stale."""
    import shutil
    src = tmp_path / "sigqd_utils"
    shutil.copytree(pipeline.modules.SOURCE, src, ignore=shutil.ignore_patterns("__pycache__"))
    (tmp_path / "notebooks").mkdir()
    nb = tmp_path / "notebooks" / "01_signature_demo.ipynb"
    nb.write_bytes(CHECKOUT.notebook("01_signature_demo").read_bytes())
    (tmp_path / "params").mkdir()
    (tmp_path / "params" / "t.yaml").write_text(
        "common: {seed: 0}\nnotebooks:\n  01_signature_demo: {generations: 2, rollouts: 2}\n")
    pipe = pipeline.Pipeline(Project(root=tmp_path, steps=STEPS[:1], source=src))
    pipe.run("t")

    def state():
        return pipe.status("t")[0]["state"]

    assert state() == "current"
    for module in ("plumbing/progress.py", "plumbing/provenance.py", "presentation/docs.py"):
        append(src / module, "\n# an edit\n")
        assert state() == "current", module
    cells = json.loads(nb.read_text())
    next(c for c in cells["cells"] if c["cell_type"] == "markdown")["source"].append("\nEdited.")
    nb.write_text(json.dumps(cells))
    assert state() == "redraw"
    pipe.run("t")  # redrawn from its saved results
    append(src / "presentation" / "plots.py", "\n# a figure change\n")
    assert state() == "redraw"
    append(src / "engine" / "episode.py", "\n# an engine change\n")
    assert state() == "stale"


def test_a_step_that_trains_verifies_where_it_has_not_run_here(sandbox, monkeypatch):
    """A notebook declaring ``verify_training`` gets True where this checkout has no stamp of
    it (a fresh clone: keep the committed pool, train it again beside), not on a rerun; the
    parameter leaves the input hash alone."""
    pipe = sandbox_pipeline(sandbox)
    declared = pipe.notebook_parameters
    monkeypatch.setattr(pipe, "notebook_parameters",
                        lambda step: {**declared(step), pipeline.VERIFY: {}})
    seen, execute = [], pipe.execute
    monkeypatch.setattr(pipe, "execute", lambda step, params, *a: (
        seen.append(params.get(pipeline.VERIFY)), execute(step, params, *a)))
    pipe.run("t")
    assert pipe.run("t")[0]["skipped"]  # the injected parameter does not stale the step
    pipe.run("t", force=True)
    assert seen == [True, None]
