"""Run the paper's notebooks in order with papermill, then check the results against git.

    sigqd reproduce --profile quick [--only 02_me_last] [--force] [--status]
                    [--scheduler tcp://HOST:8786]       (python -m sigqd_utils.workflow.pipeline)

Each step (``steps.STEPS``) is a notebook of ``notebooks/``, executed on the project's
Jupyter kernel with the parameters of ``params/<profile>.yaml``; the executed copy goes
to ``data/<profile>/executed/``. Its stamp (``data/<profile>/runs/steps/<step>.json``,
git-ignored: a fresh clone recomputes everything) holds two hashes. The *input hash*
covers what computes its results: the notebook's code cells, the modules it computes
with and their imports (not the plumbing layer: file helpers, progress, provenance,
argument checks), environment.txt, its parameters and the outputs of the steps it
reads. The *draw hash* covers its drawing modules and its Markdown cells. A step is
skipped when both are unchanged and its outputs are as it left them; when only the draw
hash changed it reruns with ``reuse=True``, loading its results instead of computing
them. A step that trains with PyTorch (04) and has not run in this checkout gets
``verify_training=True``: it keeps a committed RL-All made with its settings for the steps
after it and trains the pool again beside it, as PyTorch's training depends on the CPU
kind (``analysis.retraining``). What the stamps leave out is guarded by the verdict: at the
end every result file is compared with the committed one (``verify``), "reproduced: N of N
result files identical" (and RL-All's training within tolerance where it was trained
again), or which files differ and by how much.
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
from contextlib import contextmanager
from pathlib import Path

from tqdm.auto import tqdm

from sigqd_utils.plumbing import layout, modules
from sigqd_utils.plumbing.lock import LockedError, holding
from sigqd_utils.plumbing.parallel import SCHEDULER_ENV, scheduler_address
from sigqd_utils.plumbing.progress import PROGRESS_ENV
from sigqd_utils.plumbing.progress import read as read_progress
from sigqd_utils.plumbing.provenance import file_hash, read_json, run_facts, write_json
from sigqd_utils.workflow import verify
from sigqd_utils.workflow.steps import (
    CHECKOUT,
    PipelineError,
    Project,
    Step,
    output_path,
    result_paths,
)

KERNEL = "sigqd"
REUSE = "reuse"  # the parameter a notebook declares when it can load instead of compute
# the parameter a step that trains with PyTorch declares (04): set where this checkout has not
# run the step, so that it keeps a committed pool and trains it again for the verdict
VERIFY = "verify_training"
PATHS = ("profile", "data_dir", "figures_dir")  # injected by the pipeline into every step
INLINE = "module://matplotlib_inline.backend_inline"  # saved figures are the same bytes as Agg's
UNHASHED = ("plumbing",)  # layers no stamp covers (the verdict guards them)


def cells(notebook: Path, kind: str) -> list[str]:
    """The sources of a notebook's ``kind`` ("code" or "markdown") cells."""
    nb = json.loads(Path(notebook).read_text())
    return ["".join(c["source"]) for c in nb["cells"] if c["cell_type"] == kind]


def cells_hash(notebook: Path, kind: str) -> hashlib._Hash:
    """A sha256 over a notebook's ``kind`` cells (their sources only: not outputs, ids or
    metadata)."""
    return hashlib.sha256(json.dumps(cells(notebook, kind)).encode())


def notebook_imports(notebook: Path, source: Path = modules.SOURCE) -> set[str]:
    """The package's modules a notebook imports itself."""
    try:
        return modules.imports_of(ast.parse("\n".join(cells(notebook, "code"))), None, source)
    except SyntaxError:  # IPython magics: be safe, depend on everything
        return set(modules.modules(source))


@contextmanager
def environment(**values):
    """Set environment variables (None: leave as is) for the kernels; restore them after."""
    saved = {k: os.environ.get(k) for k in values}
    os.environ.update({k: v for k, v in values.items() if v is not None})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class Pipeline:
    """The steps of one ``Project`` (the checkout unless a test gives a sandbox)."""

    def __init__(self, project: Project = CHECKOUT):
        self.project = project

    def closure(self, names) -> list[Path]:
        """The files of modules ``names`` and their imports, the plumbing left out."""
        return modules.closure(names, self.project.source, skip_layers=UNHASHED)

    def notebook_parameters(self, step: str) -> dict:
        """The parameters a step's notebook declares in its parameters cell (papermill's)."""
        import papermill as pm
        return pm.inspect_notebook(str(self.project.notebook(step)))

    def step_parameters(self, cfg: dict, step: str, profile: str, data_dir: Path,
                        figures_dir: Path) -> dict:
        """What papermill injects: the common settings the notebook declares, then the
        notebook's own (each must be declared), then the paths."""
        declared = self.notebook_parameters(step)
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

    def draw_hash(self, step: Step) -> str:
        """Hash of what only draws: the modules a step draws with (those it does not also
        compute with) and its notebook's Markdown cells."""
        files = sorted(set(self.closure(step.draws)) - set(self.closure(step.computes)))
        h = cells_hash(self.project.notebook(step.name), "markdown")
        h.update(file_hash(*files).encode() if files else b"")
        return h.hexdigest()

    def input_hash(self, step: Step, params: dict, stamps_dir: Path) -> str:
        """Hash of what the step's results depend on: its notebook's code cells, the
        modules it computes with, the pinned environment, its parameters, the outputs
        of the steps it reads."""
        root = self.project.root
        h = cells_hash(self.project.notebook(step.name), "code")
        h.update(file_hash(*self.closure(step.computes), self.project.environment).encode())
        # paths relative to the checkout: a fresh clone elsewhere has the same hashes
        where = {k: os.path.relpath(params[k], root) for k in ("data_dir", "figures_dir")
                 if k in params}
        given = {k: v for k, v in params.items() if k not in (REUSE, VERIFY)}
        h.update(json.dumps({**given, **where}, sort_keys=True, default=str).encode())
        for upstream in step.reads:
            stamp = read_json(stamps_dir / f"{upstream}.json")
            if stamp is None:
                raise PipelineError(f"step {step.name} reads the outputs of {upstream}, which "
                                    f"has not run for this profile: run it first (drop --only)")
            results = result_paths(self.project.step(upstream), Path(params["data_dir"]),
                                   Path(params["figures_dir"]))
            if not all(p.exists() for p in results) or file_hash(*results) != stamp.get(
                    "result_hash"):
                raise PipelineError(f"step {step.name} reads the outputs of {upstream}, which "
                                    f"changed or went missing since {upstream} ran: rerun "
                                    f"{upstream} first (drop --only, or --only {upstream})")
            h.update(stamp["result_hash"].encode())
        data_dir = Path(params.get("data_dir", root))
        for pattern in step.uses:  # read as they are (Step.uses)
            for f in sorted(data_dir.glob(pattern)):
                h.update(f"{f.relative_to(data_dir)} {file_hash(f)}".encode())
        if params.get("reuse_profile"):  # this step copies its outputs from another profile
            other = params["reuse_profile"]
            stamp = read_json(root / "data" / other / layout.step_record(step.name))
            if stamp is None:
                raise PipelineError(f"step {step.name} reuses the outputs of profile {other!r}, "
                                    f"which has not run it here: run `make reproduce "
                                    f"PROFILE={other}` first")
            h.update(stamp["output_hash"].encode())
        others = [params["compare_profile"]] if params.get("compare_profile") else []
        others += list((params.get("compare_profiles") or {}).values())  # step 11
        for other in others:
            for name in step.compares:
                f = root / "data" / other / name
                h.update((file_hash(f) if f.exists() else f"{other}/{name} absent").encode())
        return h.hexdigest()

    def step_state(self, step: Step, cfg: dict, profile: str, data_dir: Path,
                   figures_dir: Path) -> tuple[dict, list[Path], dict | None]:
        """A step's injected parameters, its output paths, and its stamp (None if never run)."""
        params = self.step_parameters(cfg, step.name, profile, data_dir, figures_dir)
        outputs = [output_path(o, data_dir, figures_dir) for o in step.outputs]
        return params, outputs, read_json(data_dir / layout.step_record(step.name))

    def execute(self, step: Step, params: dict, executed: Path, bar=None) -> None:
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
        done = threading.Event()
        watcher = threading.Thread(target=_watch, args=(progress, bar, step.name, done),
                                   daemon=True)
        watcher.start()
        # the kernel inherits both: its bars report to the file, its figures are shown in
        # the executed notebook, as in Jupyter
        with environment(**{PROGRESS_ENV: str(progress), "MPLBACKEND": INLINE}):
            try:
                pm.execute_notebook(str(self.project.notebook(step.name)), str(executed),
                                    parameters=params, kernel_name=KERNEL,
                                    cwd=str(self.project.notebooks), progress_bar=False,
                                    log_output=False)
            except pm.PapermillExecutionError as err:
                raise PipelineError(
                    f"step {step.name} failed: notebooks/{step.name}.ipynb, cell "
                    f"{err.exec_count} raised {err.ename}: {err.evalue}\n  the executed copy "
                    f"with the traceback: {executed}\n  outputs of earlier steps are "
                    f"untouched") from None
            finally:
                done.set()
                watcher.join()
                progress.unlink(missing_ok=True)

    def undeclared_outputs(self, since: float, data_dir: Path, figures_dir: Path) -> list[str]:
        """Files in the profile's folders written since ``since`` that no step declares."""
        declared = [output_path(o, data_dir, figures_dir)
                    for s in self.project.steps for o in (*s.outputs, *s.optional)]
        skip = (data_dir / layout.RUNS, data_dir / layout.EXECUTED)
        root, found = self.project.root, []
        for folder in {data_dir, figures_dir}:
            for f in folder.rglob("*"):
                if (f.is_file() and f.stat().st_mtime >= since and not f.name.startswith(".")
                        and not any(f.is_relative_to(d) for d in skip)
                        and not any(f == d or f.is_relative_to(d) for d in declared)):
                    found.append(str(f.relative_to(root) if f.is_relative_to(root) else f))
        return sorted(found)

    def run(self, profile: str, only: str | None = None, force: bool = False,
            scheduler: str | None = None) -> list[dict]:
        """Run the steps of ``profile`` (or only one); ``scheduler``: a Dask address for 04."""
        project = self.project
        cfg = project.load_profile(profile)
        if only is not None:
            project.step(only)  # one clear error for an unknown step
            if only not in [s.name for s in project.profile_steps(cfg)]:
                raise PipelineError(f"profile {profile!r} does not run step {only!r}; its "
                                    f"steps: {', '.join(cfg.get('notebooks') or {})}")
        data_dir, figures_dir = project.dirs_for(profile, cfg)
        stamps_dir, executed_dir = data_dir / layout.STEP_RECORDS, data_dir / layout.EXECUTED
        for d in (data_dir, figures_dir, stamps_dir, executed_dir):
            d.mkdir(parents=True, exist_ok=True)
        steps = [s for s in project.profile_steps(cfg) if only in (None, s.name)]
        report = []
        address = scheduler_address(scheduler) if scheduler else None  # bad input: no lock
        # one run per profile (its kernels inherit the lock); the kernels inherit these
        # too; results do not depend on the scheduler, so it is not hashed
        with holding(layout.lock_folder(data_dir), f"sigqd reproduce --profile {profile}"), \
                environment(NUMBA_CACHE_DIR=os.environ.get("NUMBA_CACHE_DIR",
                                                           str(project.root / ".numba_cache")),
                            **{SCHEDULER_ENV: address}):
            bar = tqdm(steps, desc=f"sigqd {profile}", unit="step", mininterval=1.0)
            for step in bar:
                bar.set_postfix_str(step.name)
                report.append(self._run_step(step, cfg, profile, data_dir, figures_dir,
                                             force, bar))
            bar.close()
        return report

    def _run_step(self, step: Step, cfg: dict, profile: str, data_dir: Path,
                  figures_dir: Path, force: bool, bar) -> dict:
        params, outputs, stamp = self.step_state(step, cfg, profile, data_dir, figures_dir)
        stamps_dir = data_dir / layout.STEP_RECORDS
        digest, drawn = self.input_hash(step, params, stamps_dir), self.draw_hash(step)
        state = "stale" if force else step_status(stamp, digest, drawn, outputs)
        if state == "current":
            tqdm.write(f"  {step.name:20s} unchanged, skipped (ran in {stamp['seconds']:.1f} s)")
            return dict(step=step.name, skipped=True, seconds=stamp["seconds"])
        reuse = state == "redraw" and REUSE in self.notebook_parameters(step.name)
        if reuse:
            params = dict(params, **{REUSE: True})
            tqdm.write(f"  {step.name:20s} only drawing code changed: redrawing from its "
                       f"saved results")
        if stamp is None and VERIFY in self.notebook_parameters(step.name):
            params = dict(params, **{VERIFY: True})
        t0, since = time.perf_counter(), time.time() - 1
        self.execute(step, params, data_dir / layout.EXECUTED / f"{step.name}.ipynb", bar)
        seconds = time.perf_counter() - t0
        missing = [str(p) for p in outputs if not p.exists()]
        if missing:
            raise PipelineError(f"step {step.name} ran but did not write {missing}")
        extra = self.undeclared_outputs(since, data_dir, figures_dir)
        if extra:
            raise PipelineError(f"step {step.name} wrote files it does not declare: {extra}; "
                                f"add them to its Step in sigqd_utils/workflow/steps.py")
        write_json(stamps_dir / f"{step.name}.json",
                   dict(step=step.name, input_hash=digest, draw_hash=drawn,
                        output_hash=file_hash(*outputs),
                        result_hash=file_hash(*result_paths(step, data_dir, figures_dir)),
                        seconds=seconds, reused=reuse, parameters=params, **run_facts()))
        tqdm.write(f"  {step.name:20s} done in {seconds:.1f} s" + " (redrawn)" * reuse)
        return dict(step=step.name, skipped=False, seconds=seconds, reused=reuse)

    def status(self, profile: str) -> list[dict]:
        """Per step: "current", "redraw", "stale" or "not run", and its last wall time."""
        cfg = self.project.load_profile(profile)
        data_dir, figures_dir = self.project.dirs_for(profile, cfg)
        rows = []
        for step in self.project.profile_steps(cfg):
            params, outputs, stamp = self.step_state(step, cfg, profile, data_dir, figures_dir)
            try:
                digest = self.input_hash(step, params, data_dir / layout.STEP_RECORDS)
            except PipelineError:
                digest = None  # an upstream step has not run
            state = "not run" if stamp is None else (
                step_status(stamp, digest, self.draw_hash(step), outputs) if digest
                else "stale")
            rows.append(dict(step=step.name, state=state,
                             seconds=stamp["seconds"] if stamp else None,
                             finished=stamp.get("finished") if stamp else None))
        return rows

    def verdict(self, profile: str) -> verify.Check:
        """Every result file of ``profile`` against git, recorded in ``runs/verdict.json``."""
        check = verify.check_profile(profile, self.project)
        data_dir = self.project.dirs_for(profile, self.project.load_profile(profile))[0]
        write_json(data_dir / layout.RUNS / "verdict.json", dict(check.record(), **run_facts()))
        return check


def _watch(progress: Path, bar, name: str, done: threading.Event, every: float = 1.0) -> None:
    """Show the step's latest progress line on the pipeline's bar until ``done``."""
    shown = ""
    while not done.wait(every):
        line = read_progress(progress)
        if bar is not None and line and line != shown:
            shown = line
            bar.set_postfix_str(f"{name}: {line}", refresh=True)


def step_status(stamp: dict | None, digest: str, drawn: str, outputs: list[Path]) -> str:
    """"current" (skip), "redraw" (only drawing code changed) or "stale" (compute)."""
    if not (stamp and stamp.get("input_hash") == digest and all(p.exists() for p in outputs)
            and file_hash(*outputs) == stamp.get("output_hash")):
        return "stale"
    return "current" if stamp.get("draw_hash") == drawn else "redraw"


def main(argv=None, pipeline: Pipeline | None = None) -> int:
    pipeline = pipeline or Pipeline()
    project = pipeline.project
    ap = argparse.ArgumentParser(prog="sigqd reproduce",
                                 description="Run the sigqd notebooks in order with papermill.")
    ap.add_argument("--profile", default="quick", help=f"one of {', '.join(project.profiles())}")
    ap.add_argument("--only", help=f"run one step: {', '.join(project.step_names)}")
    ap.add_argument("--force", action="store_true", help="rerun even if inputs are unchanged")
    ap.add_argument("--status", action="store_true",
                    help="print each step's state (current, redraw, stale, not run) and time")
    ap.add_argument("--scheduler", help="train RL-All on the Dask cluster at this address "
                    f"(tcp://HOST:8786; default ${SCHEDULER_ENV}, else local processes)")
    args = ap.parse_args(argv)
    try:
        if args.status:
            for row in pipeline.status(args.profile):
                secs = f"{row['seconds']:8.1f} s" if row["seconds"] is not None else ""
                print(f"{row['step']:20s} {row['state']:8s} {secs}  {row['finished'] or ''}")
            return 0
        t0 = time.perf_counter()
        pipeline.run(args.profile, args.only, args.force, args.scheduler)
        print(f"profile {args.profile}: finished in {time.perf_counter() - t0:.1f} s")
        print(pipeline.verdict(args.profile).text())
    except (PipelineError, ValueError, LockedError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
