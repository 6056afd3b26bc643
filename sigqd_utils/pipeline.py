"""Run the paper's notebooks in order with papermill, then check the results against git.

    python -m sigqd_utils.pipeline --profile quick [--only 02_me_last] [--force]
                                   [--scheduler tcp://HOST:8786] [--status]

Each step is a notebook of ``notebooks/``, executed on the project's Jupyter
kernel with the parameters of ``params/<profile>.yaml``; the executed copy goes
to ``data/<profile>/executed/``. A step declares the ``sigqd_utils`` modules it
computes with and those it only draws with. Its stamp (``data/<profile>/runs/
steps/<step>.json``, git-ignored: a fresh clone recomputes everything) records
two hashes: of what its results depend on (notebook, parameters, compute modules,
environment.txt, the outputs of the steps it reads) and of its drawing modules.
A step is skipped when both are unchanged and its outputs are as it left them;
when only drawing code changed it reruns with ``reuse=True``, loading its results
instead of computing them. At the end every result file is compared with the
committed one (``verify``): "reproduced: N of N result files identical", or
which files differ and by how much.
"""

from __future__ import annotations

import argparse
import ast
import hashlib
import json
import os
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import yaml
from tqdm.auto import tqdm

from . import layout, verify
from .layout import figure, pair
from .parallel import SCHEDULER_ENV, scheduler_address
from .progress import PROGRESS_ENV
from .progress import read as read_progress
from .provenance import ROOT, file_hash, read_json, run_facts, write_json

NOTEBOOKS = ROOT / "notebooks"
PARAMS = ROOT / "params"
KERNEL = "sigqd"
SOURCE = ROOT / "sigqd_utils"
ENVIRONMENT = ROOT / "environment.txt"
REUSE = "reuse"  # the parameter a notebook declares when it can load instead of compute
PATHS = ("profile", "data_dir", "figures_dir")  # injected by the pipeline into every step
INLINE = "module://matplotlib_inline.backend_inline"  # saved figures are the same bytes as Agg's


@dataclass(frozen=True)
class Step:
    """A notebook, what it writes (relative to data_dir; ``figures/...`` for figures_dir),
    the modules it computes and draws with, and the steps whose outputs it reads."""

    name: str
    outputs: tuple[str, ...]
    computes: tuple[str, ...] = ()  # sigqd_utils modules (their imports follow)
    draws: tuple[str, ...] = ()  # modules that only make figures and tables
    reads: tuple[str, ...] = ()  # earlier steps whose outputs this one reads
    compares: tuple[str, ...] = ()  # files of params["compare_profile"] read when present


QD = ("02_me_last", "03_cvt_sig")
POPULATION_STEPS = (*QD, "04_rl_baselines")
STEPS = (
    Step("01_signature_demo", (layout.FIG1, *figure("fig1_signatures")),
         computes=("qd", "rollout", "signature", "layout"), draws=("plots",)),
    Step("02_me_last", (*pair("me_last"), *pair(layout.main_archive("me_last")),
                        layout.history("me_last"),
                        *figure("me_last_archive"), *figure("me_last_history")),
         computes=("qd",), draws=("plots", "table")),
    Step("03_cvt_sig", (*pair("cvt_sig"), *pair(layout.main_archive("cvt_sig")),
                        layout.history("cvt_sig"), layout.CENTROIDS,
                        *figure("cvt_sig_descriptors"), *figure("cvt_sig_history")),
         computes=("qd", "signature"), draws=("plots", "table")),
    Step("04_rl_baselines", (*pair(layout.RL), layout.rl_agents(), layout.rl_models(),
                             layout.rl_summary(), *figure("rl_all_training")),
         computes=("baselines", "parallel"), draws=("plots", "table")),
    Step("05_robustness", (*pair(layout.PROFILES),
                           *(f for k in ("me_last", "cvt_sig", "rl_all")
                             for f in (*figure(f"fig2_robustness_{k}"),
                                       *figure(f"robustness_contributors_{k}")))),
         computes=("robustness", "population", "layout"), draws=("plots",), reads=POPULATION_STEPS),
    Step("06_table1", (layout.TABLE1_CSV, layout.TABLE1_MD, f"{layout.FIGURES}/{layout.TABLE1_MD}"),
         computes=("table", "robustness", "layout"), reads=(*POPULATION_STEPS, "05_robustness"),
         compares=(layout.TABLE1_CSV,)),
    Step("07_seeds", (layout.SEEDS, *(f for name in ("table1", "claims", "robustness")
                                      for f in figure(f"seeds_{name}"))),
         computes=("study", "stats", "table", "parallel"), draws=("plots", "study_plots"),
         reads=(*POPULATION_STEPS, "05_robustness")),
    Step("08_protocols", (layout.PROTOCOLS, *figure("protocols")),
         computes=("protocols", "robustness", "qd", "table", "stats", "study"),
         draws=("plots",), reads=(*POPULATION_STEPS, "05_robustness", "07_seeds")),
)
STEP_NAMES = tuple(s.name for s in STEPS)


class PipelineError(Exception):
    """A message for the user; printed without a traceback."""


def profiles() -> list[str]:
    return sorted(p.stem for p in PARAMS.glob("*.yaml"))


def load_profile(profile: str) -> dict:
    path = PARAMS / f"{profile}.yaml"
    if not path.exists():
        raise PipelineError(f"unknown profile {profile!r}; valid profiles: "
                            f"{', '.join(profiles())} (files in params/)")
    try:
        with open(path) as f:
            cfg = yaml.safe_load(f) or {}
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(err, "problem", None) or str(err)
        raise PipelineError(f"{path}: {where}{problem} (not valid YAML)") from None
    if not isinstance(cfg, dict) or not all(isinstance(cfg.get(k, {}) or {}, dict)
                                            for k in ("common", "notebooks")):
        raise PipelineError(f"{path}: must be a mapping with 'common' and 'notebooks' "
                            f"mappings (see params/quick.yaml)")
    unknown = set(cfg.get("notebooks", {}) or {}) - set(STEP_NAMES)
    if unknown:
        raise PipelineError(f"{path}: unknown notebooks {sorted(unknown)}; "
                            f"valid: {', '.join(STEP_NAMES)}")
    return cfg


def notebook_parameters(step: str) -> dict:
    """The parameters a step's notebook declares in its parameters cell (papermill's view)."""
    import papermill as pm
    return pm.inspect_notebook(str(NOTEBOOKS / f"{step}.ipynb"))


def step_parameters(cfg: dict, step: str, profile: str, data_dir: Path,
                    figures_dir: Path) -> dict:
    """What papermill injects: the common settings the notebook declares, then the
    notebook's own (each must be declared), then the paths."""
    declared = notebook_parameters(step)
    own = (cfg.get("notebooks", {}) or {}).get(step, {}) or {}
    unknown = sorted(set(own) - set(declared))
    if unknown:
        raise PipelineError(f"params: notebooks.{step} sets {unknown}, which "
                            f"notebooks/{step}.ipynb does not declare (its parameters: "
                            f"{', '.join(k for k in declared if k not in PATHS)})")
    params = {k: v for k, v in (cfg.get("common", {}) or {}).items() if k in declared}
    params.update(own)
    params.update(profile=profile, data_dir=str(data_dir), figures_dir=str(figures_dir))
    return params


def output_path(out: str, data_dir: Path, figures_dir: Path) -> Path:
    return figures_dir / out[len("figures/"):] if out.startswith("figures/") else data_dir / out


def dirs_for(profile: str, cfg: dict) -> tuple[Path, Path]:
    data_dir = ROOT / "data" / profile
    figures_dir = ROOT / cfg.get("figures_dir", f"data/{profile}/figures")
    return data_dir, figures_dir


def _imports(tree: ast.AST, package: str | None) -> set[str]:
    """Names of sigqd_utils modules that ``tree`` imports (``package``: for relative ones)."""
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package if node.level else node.module
            base = f"{base}.{node.module}" if node.level and node.module else base
            names = [base or ""] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        found |= {n.split(".")[1] for n in names if n.startswith(f"{SOURCE.name}.")}
    return found


def notebook_imports(notebook: Path) -> set[str]:
    """The sigqd_utils modules a notebook imports itself."""
    cells = json.loads(notebook.read_text())["cells"]
    code = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")
    try:
        return _imports(ast.parse(code), None)
    except SyntaxError:  # IPython magics: be safe, depend on everything
        return {f.stem for f in SOURCE.glob("*.py")}


def closure(modules) -> list[Path]:
    """The files of ``modules`` and of every sigqd_utils module they import, transitively."""
    todo, seen = set(modules) | {"__init__"}, set()
    while todo:
        name = todo.pop()
        f = SOURCE / f"{name}.py"
        if name in seen or not f.exists():
            continue
        seen.add(name)
        todo |= _imports(ast.parse(f.read_text()), SOURCE.name)
    return sorted(SOURCE / f"{n}.py" for n in seen)


def draw_hash(step: Step) -> str:
    """Hash of the modules a step only draws with (those it does not also compute with)."""
    files = sorted(set(closure(step.draws)) - set(closure(step.computes)))
    return file_hash(*files) if files else ""


def input_hash(step: Step, params: dict, stamps_dir: Path) -> str:
    """Hash of what the step's results depend on: its notebook, the modules it computes
    with, the pinned environment, its parameters, the outputs of the steps it reads."""
    notebook = NOTEBOOKS / f"{step.name}.ipynb"
    h = hashlib.sha256()
    h.update(file_hash(notebook, *closure(step.computes), ENVIRONMENT).encode())
    # paths relative to the checkout: a fresh clone elsewhere has the same hashes
    where = {k: os.path.relpath(params[k], ROOT) for k in ("data_dir", "figures_dir")
             if k in params}
    given = {k: v for k, v in params.items() if k != REUSE}
    h.update(json.dumps({**given, **where}, sort_keys=True, default=str).encode())
    by_name = {s.name: s for s in STEPS}
    for upstream in step.reads:
        stamp = read_json(stamps_dir / f"{upstream}.json")
        if stamp is None:
            raise PipelineError(f"step {step.name} reads the outputs of {upstream}, which has "
                                f"not run for this profile: run it first (drop --only)")
        results = result_paths(by_name[upstream], Path(params["data_dir"]),
                               Path(params["figures_dir"]))
        if not all(p.exists() for p in results) or file_hash(*results) != stamp.get(
                "result_hash"):
            raise PipelineError(f"step {step.name} reads the outputs of {upstream}, which "
                                f"changed or went missing since {upstream} ran: rerun "
                                f"{upstream} first (drop --only, or --only {upstream})")
        h.update(stamp["result_hash"].encode())
    if params.get("reuse_profile"):  # this step copies its outputs from another profile
        other = params["reuse_profile"]
        stamp = read_json(ROOT / "data" / other / layout.step_record(step.name))
        if stamp is None:
            raise PipelineError(f"step {step.name} reuses the outputs of profile {other!r}, "
                                f"which has not run it here: run `make reproduce "
                                f"PROFILE={other}` first")
        h.update(stamp["output_hash"].encode())
    if params.get("compare_profile"):
        for name in step.compares:
            f = ROOT / "data" / params["compare_profile"] / name
            h.update((file_hash(f) if f.exists() else f"{name} absent").encode())
    return h.hexdigest()


def result_paths(step: Step, data_dir: Path, figures_dir: Path) -> list[Path]:
    """A step's outputs other than figures: what the steps that read it depend on, so a
    redrawn figure does not rerun its readers."""
    return [output_path(o, data_dir, figures_dir) for o in step.outputs
            if not o.startswith(f"{layout.FIGURES}/")]


def step_state(step: Step, cfg: dict, profile: str, data_dir: Path,
               figures_dir: Path) -> tuple[dict, list[Path], dict | None]:
    """A step's injected parameters, its output paths, and its stamp (None if never run)."""
    params = step_parameters(cfg, step.name, profile, data_dir, figures_dir)
    outputs = [output_path(o, data_dir, figures_dir) for o in step.outputs]
    return params, outputs, read_json(data_dir / layout.step_record(step.name))


def execute(step: Step, params: dict, executed: Path, cwd: Path, bar=None) -> None:
    """Run the step's notebook; its progress bars are shown on ``bar`` while it runs."""
    import papermill as pm
    from jupyter_client.kernelspec import KernelSpecManager, NoSuchKernel
    try:
        KernelSpecManager().get_kernel_spec(KERNEL)
    except NoSuchKernel:
        raise PipelineError(f"Jupyter kernel {KERNEL!r} is not installed: run `make venv` "
                            f"(it registers the kernel of .venv)") from None
    progress = executed.with_suffix(".progress")
    progress.unlink(missing_ok=True)
    backend = os.environ.get("MPLBACKEND")
    os.environ[PROGRESS_ENV] = str(progress)  # the kernel inherits it, and:
    os.environ["MPLBACKEND"] = INLINE  # figures shown in the executed notebook, as in Jupyter
    done = threading.Event()
    watcher = threading.Thread(target=_watch, args=(progress, bar, step.name, done), daemon=True)
    watcher.start()
    try:
        pm.execute_notebook(str(NOTEBOOKS / f"{step.name}.ipynb"), str(executed),
                            parameters=params, kernel_name=KERNEL, cwd=str(cwd),
                            progress_bar=False, log_output=False)
    except pm.PapermillExecutionError as err:
        raise PipelineError(
            f"step {step.name} failed: notebooks/{step.name}.ipynb, cell {err.exec_count} "
            f"raised {err.ename}: {err.evalue}\n  the executed copy with the traceback: "
            f"{executed}\n  outputs of earlier steps are untouched") from None
    finally:
        done.set()
        watcher.join()
        os.environ.pop(PROGRESS_ENV, None)
        if backend is None:
            os.environ.pop("MPLBACKEND", None)
        else:
            os.environ["MPLBACKEND"] = backend
        progress.unlink(missing_ok=True)


def _watch(progress: Path, bar, name: str, done: threading.Event, every: float = 1.0) -> None:
    """Show the step's latest progress line on the pipeline's bar until ``done``."""
    shown = ""
    while not done.wait(every):
        line = read_progress(progress)
        if bar is not None and line and line != shown:
            shown = line
            bar.set_postfix_str(f"{name}: {line}", refresh=True)


def undeclared_outputs(step: Step, since: float, data_dir: Path, figures_dir: Path) -> list[str]:
    """Files in the step's folders written since ``since`` that no step declares."""
    declared = [output_path(o, data_dir, figures_dir) for s in STEPS for o in s.outputs]
    skip = (data_dir / layout.RUNS, data_dir / layout.EXECUTED)
    found = []
    for folder in {data_dir, figures_dir}:
        for f in folder.rglob("*"):
            if (f.is_file() and f.stat().st_mtime >= since and not f.name.startswith(".")
                    and not any(f.is_relative_to(d) for d in skip)
                    and not any(f == d or f.is_relative_to(d) for d in declared)):
                found.append(str(f.relative_to(ROOT) if f.is_relative_to(ROOT) else f))
    return sorted(found)


def run(profile: str, only: str | None = None, force: bool = False,
        scheduler: str | None = None) -> list[dict]:
    """Run the steps of ``profile`` (or only one); ``scheduler``: a Dask address for 04."""
    cfg = load_profile(profile)
    os.environ.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))  # kernels inherit it
    if scheduler:  # the kernels inherit it; results do not depend on it, so not hashed
        os.environ[SCHEDULER_ENV] = scheduler_address(scheduler)
    if only is not None and only not in STEP_NAMES:
        raise PipelineError(f"unknown step {only!r}; valid steps: {', '.join(STEP_NAMES)}")
    data_dir, figures_dir = dirs_for(profile, cfg)
    stamps_dir, executed_dir = data_dir / layout.STEP_RECORDS, data_dir / layout.EXECUTED
    for d in (data_dir, figures_dir, stamps_dir, executed_dir):
        d.mkdir(parents=True, exist_ok=True)
    steps = [s for s in STEPS if only in (None, s.name)]
    report = []
    bar = tqdm(steps, desc=f"sigqd {profile}", unit="step", mininterval=1.0)
    for step in bar:
        bar.set_postfix_str(step.name)
        params, outputs, stamp = step_state(step, cfg, profile, data_dir, figures_dir)
        digest, drawn = input_hash(step, params, stamps_dir), draw_hash(step)
        state = "stale" if force else step_status(stamp, digest, drawn, outputs)
        if state == "current":
            tqdm.write(f"  {step.name:20s} unchanged, skipped (ran in {stamp['seconds']:.1f} s)")
            report.append(dict(step=step.name, skipped=True, seconds=stamp["seconds"]))
            continue
        reuse = state == "redraw" and REUSE in notebook_parameters(step.name)
        if reuse:
            params = dict(params, **{REUSE: True})
            tqdm.write(f"  {step.name:20s} only drawing code changed: redrawing from its "
                       f"saved results")
        t0, since = time.perf_counter(), time.time() - 1
        execute(step, params, executed_dir / f"{step.name}.ipynb", NOTEBOOKS, bar)
        seconds = time.perf_counter() - t0
        missing = [str(p) for p in outputs if not p.exists()]
        if missing:
            raise PipelineError(f"step {step.name} ran but did not write {missing}")
        extra = undeclared_outputs(step, since, data_dir, figures_dir)
        if extra:
            raise PipelineError(f"step {step.name} wrote files it does not declare: {extra}; "
                                f"add them to its Step in sigqd_utils/pipeline.py")
        write_json(stamps_dir / f"{step.name}.json",
                   dict(step=step.name, input_hash=digest, draw_hash=drawn,
                        output_hash=file_hash(*outputs),
                        result_hash=file_hash(*result_paths(step, data_dir, figures_dir)),
                        seconds=seconds, reused=reuse,
                        parameters=params, **run_facts()))
        tqdm.write(f"  {step.name:20s} done in {seconds:.1f} s" + " (redrawn)" * reuse)
        report.append(dict(step=step.name, skipped=False, seconds=seconds, reused=reuse))
    bar.close()
    return report


def step_status(stamp: dict | None, digest: str, drawn: str, outputs: list[Path]) -> str:
    """"current" (skip), "redraw" (only drawing code changed) or "stale" (compute)."""
    if not (stamp and stamp.get("input_hash") == digest and all(p.exists() for p in outputs)
            and file_hash(*outputs) == stamp.get("output_hash")):
        return "stale"
    return "current" if stamp.get("draw_hash") == drawn else "redraw"


def result_files(profile: str) -> list[Path]:
    """Every output file of the profile's steps (folders expanded)."""
    cfg = load_profile(profile)
    data_dir, figures_dir = dirs_for(profile, cfg)
    return verify.expand(output_path(o, data_dir, figures_dir) for s in STEPS for o in s.outputs)


def status(profile: str) -> list[dict]:
    """Per step of ``profile``: "current", "redraw", "stale" or "not run", its last wall time."""
    cfg = load_profile(profile)
    data_dir, figures_dir = dirs_for(profile, cfg)
    rows = []
    for step in STEPS:
        params, outputs, stamp = step_state(step, cfg, profile, data_dir, figures_dir)
        try:
            digest = input_hash(step, params, data_dir / layout.STEP_RECORDS)
        except PipelineError:
            digest = None  # an upstream step has not run
        state = "not run" if stamp is None else (
            step_status(stamp, digest, draw_hash(step), outputs) if digest else "stale")
        rows.append(dict(step=step.name, state=state,
                         seconds=stamp["seconds"] if stamp else None,
                         finished=stamp.get("finished") if stamp else None))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sigqd_utils.pipeline",
                                 description="Run the sigqd notebooks in order with papermill.")
    ap.add_argument("--profile", default="quick", help=f"one of {', '.join(profiles())}")
    ap.add_argument("--only", help=f"run one step: {', '.join(STEP_NAMES)}")
    ap.add_argument("--force", action="store_true", help="rerun even if inputs are unchanged")
    ap.add_argument("--status", action="store_true",
                    help="print each step's state (current, stale, not run) and wall time")
    ap.add_argument("--scheduler", help="train RL-All on the Dask cluster at this address "
                    f"(tcp://HOST:8786; default ${SCHEDULER_ENV}, else local processes)")
    args = ap.parse_args(argv)
    try:
        if args.status:
            for row in status(args.profile):
                secs = f"{row['seconds']:8.1f} s" if row["seconds"] is not None else ""
                print(f"{row['step']:20s} {row['state']:8s} {secs}  {row['finished'] or ''}")
            return 0
        t0 = time.perf_counter()
        run(args.profile, args.only, args.force, args.scheduler)
        print(f"profile {args.profile}: finished in {time.perf_counter() - t0:.1f} s")
        check = verify.check(result_files(args.profile))
        print(check.text())
        write_json(dirs_for(args.profile, load_profile(args.profile))[0] / layout.RUNS
                   / "verdict.json", dict(check.record(), **run_facts()))
    except (PipelineError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
