"""The papermill runner: clear errors, stamps, skipping unchanged steps."""

import json

import pytest

from sigqd_utils import layout, pipeline


def test_unknown_profile_lists_valid_ones(capsys):
    assert pipeline.main(["--profile", "nope"]) == 2
    err = capsys.readouterr().err
    assert "unknown profile 'nope'" in err and "smoke" in err and "Traceback" not in err


def test_unknown_step_lists_valid_ones(capsys):
    assert pipeline.main(["--profile", "smoke", "--only", "07_x"]) == 2
    err = capsys.readouterr().err
    assert "unknown step '07_x'" in err and "01_signature_demo" in err


def test_profiles_exist():
    assert {"smoke", "quick", "paper", "paper_fixed_horizon"} <= set(pipeline.profiles())


@pytest.fixture
def sandbox(tmp_path, monkeypatch):
    """A pipeline over a copy of one notebook, writing under tmp_path."""
    nb = tmp_path / "notebooks"
    nb.mkdir()
    (nb / "01_signature_demo.ipynb").write_bytes(
        (pipeline.NOTEBOOKS / "01_signature_demo.ipynb").read_bytes())
    params = tmp_path / "params"
    params.mkdir()
    (params / "t.yaml").write_text(
        "common: {seed: 0}\nnotebooks:\n  01_signature_demo: {generations: 2, rollouts: 2}\n")
    monkeypatch.setattr(pipeline, "NOTEBOOKS", nb)
    monkeypatch.setattr(pipeline, "PARAMS", params)
    monkeypatch.setattr(pipeline, "ROOT", tmp_path)
    monkeypatch.setattr(pipeline, "STEPS", pipeline.STEPS[:1])
    monkeypatch.setattr(pipeline, "STEP_NAMES", pipeline.STEP_NAMES[:1])
    return tmp_path


def test_second_run_skips_and_force_reruns(sandbox):
    first = pipeline.run("t")
    assert not first[0]["skipped"]
    assert (sandbox / "data/t/runs/steps/01_signature_demo.json").exists()
    assert (sandbox / "data/t/executed/01_signature_demo.ipynb").exists()
    assert pipeline.run("t")[0]["skipped"]
    assert not pipeline.run("t", force=True)[0]["skipped"]
    (sandbox / "params/t.yaml").write_text(
        "common: {seed: 1}\nnotebooks:\n  01_signature_demo: {generations: 2, rollouts: 2}\n")
    assert not pipeline.run("t")[0]["skipped"]  # parameters changed


def run_failing(sandbox, capsys, settings: str) -> str:
    """Run profile t with these 01_signature_demo settings; it must fail: its message."""
    (sandbox / "params/t.yaml").write_text(
        f"common: {{seed: 0}}\nnotebooks:\n  01_signature_demo: {settings}\n")
    assert pipeline.main(["--profile", "t"]) == 2
    return capsys.readouterr().err


def test_failing_notebook_names_cell_and_error(sandbox, capsys):
    err = run_failing(sandbox, capsys, "{generations: 0}")
    assert "01_signature_demo" in err and "cell" in err and "ValueError" in err
    assert "generations" in err


def test_reusing_a_profile_that_has_not_run_is_a_clear_error(sandbox):
    step = pipeline.Step("01_signature_demo", ())
    with pytest.raises(pipeline.PipelineError, match="make reproduce PROFILE=other"):
        pipeline.input_hash(step, {"reuse_profile": "other"}, sandbox / "stamps")


def test_compared_profile_table_enters_the_hash(sandbox):
    step = pipeline.Step("01_signature_demo", (), compares=("table1.csv",))
    params = {"compare_profile": "other"}
    before = pipeline.input_hash(step, params, sandbox / "stamps")
    (sandbox / "data/other").mkdir(parents=True)
    (sandbox / "data/other/table1.csv").write_text("population\n")
    assert pipeline.input_hash(step, params, sandbox / "stamps") != before


def test_bad_scheduler_address_is_one_line(capsys):
    assert pipeline.main(["--profile", "smoke", "--scheduler", "nohost"]) == 2
    err = capsys.readouterr().err
    assert "tcp://HOST:8786" in err and "Traceback" not in err


def test_every_module_a_notebook_imports_is_declared():
    for step in pipeline.STEPS:
        declared = {f.stem for f in pipeline.closure((*step.computes, *step.draws))}
        used = pipeline.notebook_imports(pipeline.NOTEBOOKS / f"{step.name}.ipynb")
        assert used <= declared, (step.name, used - declared)


def test_a_step_computes_with_what_it_declares_not_with_drawing_code():
    by_name = {s.name: {f.stem for f in pipeline.closure(s.computes)} for s in pipeline.STEPS}
    assert {"baselines", "parallel", "rollout", "policy"} <= by_name["04_rl_baselines"]
    assert {"plots", "table", "qd"}.isdisjoint(by_name["04_rl_baselines"])
    assert "plots" not in by_name["02_me_last"] and "table" not in by_name["05_robustness"]
    assert {"table", "robustness", "population"} <= by_name["06_table1"]
    assert {"qd", "signature", "rollout"} <= by_name["03_cvt_sig"]
    assert all("pipeline" not in n for n in by_name.values())


def test_a_figure_only_change_redraws_without_recomputing(tmp_path, monkeypatch):
    """Editing plots.py leaves step 04's result hash as it was and changes its draw hash."""
    import shutil
    src = tmp_path / "sigqd_utils"
    shutil.copytree(pipeline.SOURCE, src, ignore=shutil.ignore_patterns("__pycache__"))
    step = {s.name: s for s in pipeline.STEPS}["04_rl_baselines"]
    params = {"seed": 0}
    monkeypatch.setattr(pipeline, "SOURCE", src)
    before = pipeline.input_hash(step, params, tmp_path), pipeline.draw_hash(step)
    (src / "plots.py").write_text((src / "plots.py").read_text() + "\n# a figure change\n")
    after = pipeline.input_hash(step, params, tmp_path), pipeline.draw_hash(step)
    assert after[0] == before[0] and after[1] != before[1]
    (src / "baselines.py").write_text((src / "baselines.py").read_text() + "\n# a change\n")
    assert pipeline.input_hash(step, params, tmp_path) != before[0]


def test_a_setting_the_notebook_does_not_declare_is_one_clear_error(sandbox, capsys):
    err = run_failing(sandbox, capsys, "{generatons: 2}")
    assert "['generatons']" in err and "does not declare" in err and "generations" in err


def test_a_step_that_writes_an_undeclared_file_is_an_error(sandbox, monkeypatch):
    step = pipeline.STEPS[0]
    monkeypatch.setattr(pipeline, "STEPS", (pipeline.Step(step.name, step.outputs[:1],
                                                          step.computes, step.draws),))
    with pytest.raises(pipeline.PipelineError, match="does not declare.*fig1_signatures.png"):
        pipeline.run("t")


def test_status_reports_each_step(sandbox, capsys):
    assert pipeline.status("t")[0]["state"] == "not run"
    pipeline.run("t")
    assert pipeline.status("t")[0]["state"] == "current"
    assert pipeline.main(["--profile", "t", "--status"]) == 0
    assert "01_signature_demo    current" in capsys.readouterr().out


def test_hashes_do_not_depend_on_where_the_checkout_is(tmp_path, monkeypatch):
    step = pipeline.Step("01_signature_demo", ())
    digests = []
    for where in ("a", "b"):
        root = tmp_path / where
        monkeypatch.setattr(pipeline, "ROOT", root)
        params = {"seed": 0, "data_dir": str(root / "data/p"), "figures_dir": str(root / "f")}
        digests.append(pipeline.input_hash(step, params, root / "stamps"))
    assert digests[0] == digests[1]


def test_malformed_profile_names_file_line_and_problem(sandbox, capsys):
    (sandbox / "params/t.yaml").write_text("common: {seed: 0\nnotebooks: {}\n")
    assert pipeline.main(["--profile", "t"]) == 2
    err = capsys.readouterr().err
    assert "t.yaml: line 2" in err and "not valid YAML" in err and "Traceback" not in err
    (sandbox / "params/t.yaml").write_text("- just\n- a list\n")
    assert pipeline.main(["--profile", "t"]) == 2
    assert "must be a mapping" in capsys.readouterr().err


def test_only_a_step_whose_upstream_outputs_changed_says_so(sandbox, monkeypatch):
    upstream = pipeline.STEPS[0]
    reader = pipeline.Step("02_reader", ("r.txt",), reads=(upstream.name,))
    (sandbox / "notebooks" / "02_reader.ipynb").write_bytes(
        (sandbox / "notebooks" / "01_signature_demo.ipynb").read_bytes())
    monkeypatch.setattr(pipeline, "STEPS", (upstream, reader))
    monkeypatch.setattr(pipeline, "STEP_NAMES", (upstream.name, reader.name))
    pipeline.run("t", only=upstream.name)
    cfg = pipeline.load_profile("t")
    data_dir, figures_dir = pipeline.dirs_for("t", cfg)
    params = pipeline.step_parameters(cfg, reader.name, "t", data_dir, figures_dir)
    pipeline.input_hash(reader, params, data_dir / layout.STEP_RECORDS)  # upstream as stamped: fine
    (data_dir / "fig1_signatures.npz").write_bytes(b"truncated")
    with pytest.raises(pipeline.PipelineError, match="changed or went missing since "
                       "01_signature_demo ran: rerun 01_signature_demo first"):
        pipeline.input_hash(reader, params, data_dir / layout.STEP_RECORDS)
    assert [r["state"] for r in pipeline.status("t")] == ["stale", "not run"]


def test_readers_rerun_when_upstream_outputs_change_not_when_restored(sandbox, monkeypatch):
    upstream = pipeline.STEPS[0]
    reader = pipeline.Step("02_reader", ("r.txt",), reads=(upstream.name,))
    cells = [{"cell_type": "code", "id": "p", "metadata": {"tags": ["parameters"]},
              "outputs": [], "execution_count": None, "source": "data_dir = '.'\n"},
             {"cell_type": "code", "id": "w", "metadata": {}, "outputs": [],
              "execution_count": None,
              "source": "from pathlib import Path\n(Path(data_dir) / 'r.txt').write_text('r')\n"}]
    (sandbox / "notebooks" / "02_reader.ipynb").write_text(json.dumps(
        {"cells": cells, "metadata": {"kernelspec": {"name": "sigqd", "display_name": "sigqd",
                                                     "language": "python"}},
         "nbformat": 4, "nbformat_minor": 5}))
    monkeypatch.setattr(pipeline, "STEPS", (upstream, reader))
    monkeypatch.setattr(pipeline, "STEP_NAMES", (upstream.name, reader.name))
    assert [r["skipped"] for r in pipeline.run("t")] == [False, False]
    assert [r["skipped"] for r in pipeline.run("t")] == [True, True]
    # an edited output: its step reruns and writes the same bytes again, so its reader's
    # inputs are as stamped and it stays skipped
    (sandbox / "data/t/figures/fig1_signatures.png").write_bytes(b"edited")
    assert [r["skipped"] for r in pipeline.run("t")] == [False, True]
    # other parameters upstream: other outputs, so the reader reruns too
    (sandbox / "params/t.yaml").write_text(
        "common: {seed: 0}\nnotebooks:\n  01_signature_demo: {generations: 3, rollouts: 2}\n")
    assert [r["skipped"] for r in pipeline.run("t")] == [False, False]


def test_a_notebook_bar_reports_its_line_to_the_watched_file(tmp_path, monkeypatch):
    from sigqd_utils import progress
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


def test_the_pipeline_shows_the_latest_progress_line_while_a_step_runs(tmp_path):
    import threading
    import time

    from sigqd_utils import progress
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
