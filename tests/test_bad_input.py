"""Bad input, searched for (hypothesis): whatever values a params file gives the settings the
notebooks build, whatever the own-agent CLI is given, whatever path the explorer's box gets,
the answer is a valid run or one line of error; never a traceback from deep inside, never a
partial file."""

import string

import numpy as np
import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from sigqd_utils import Grid, Protocol, QDConfig
from sigqd_utils.analysis.protocols import SweepSettings
from sigqd_utils.analysis.study import StudySettings
from sigqd_utils.methods.baselines import TrainConfig
from sigqd_utils.presentation import challenge
from sigqd_utils.workflow.steps import PipelineError, Project

# what a YAML value can be
VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=True)
    | st.text(string.printable, max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(
        st.text(string.ascii_lowercase, min_size=1, max_size=6), inner, max_size=3),
    max_leaves=6)
FAST = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])


def one_clear_error(make):
    """``make()`` gives a value or raises ValueError with a one-line message."""
    try:
        return make()
    except ValueError as err:
        assert str(err) and "\n" not in str(err), str(err)
        return None


@FAST
@given(st.dictionaries(st.sampled_from(sorted(QDConfig.__dataclass_fields__)), VALUES,
                       max_size=4))
def test_any_qd_settings(values):
    one_clear_error(lambda: QDConfig(**values))


@FAST
@given(st.dictionaries(st.sampled_from(["timestep_cap", "chunk_timesteps", "solve_episodes"]),
                       VALUES, max_size=3))
def test_any_training_settings(values):
    one_clear_error(lambda: TrainConfig(**values))


@FAST
@given(VALUES, VALUES, VALUES, VALUES, VALUES, VALUES)
def test_any_robustness_settings(gravity, pole_length, shape, mode, actions, steps):
    one_clear_error(lambda: Grid(gravity=gravity, pole_length=pole_length, shape=shape))
    one_clear_error(lambda: Protocol(mode, actions, steps))


# what notebooks 07 and 08 pass (every parameter their parameters cell declares)
ROBUSTNESS = st.fixed_dictionaries({}, optional={
    k: VALUES for k in ("rollouts", "grid_shape", "gravity_range", "pole_length_range")}) | VALUES


@FAST
@given(st.fixed_dictionaries({k: VALUES for k in ("seed", "episode", "objective", "me_last",
                                                   "cvt_sig", "training", "combine")}
                             | {"robustness": ROBUSTNESS}))
def test_any_seed_study_and_sweep_settings(params):
    one_clear_error(lambda: StudySettings.from_parameters(params))
    one_clear_error(lambda: SweepSettings.from_parameters(params))


@FAST
@given(st.text(max_size=60) | VALUES.map(yaml.safe_dump))
def test_any_params_file(tmp_path_factory, text):
    root = tmp_path_factory.mktemp("p")
    (root / "params").mkdir()
    (root / "params" / "x.yaml").write_text(text)
    try:
        cfg = Project(root=root).load_profile("x")
    except PipelineError as err:
        assert "\n" not in str(err) and "x.yaml" in str(err)
    else:
        assert isinstance(cfg, dict)


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(grid=st.text(string.digits + "xX ,-.", max_size=7) | st.sampled_from(["2x2", "1x3"]),
       rollouts=st.integers(-3, 3), episode=st.sampled_from(["terminate", "fixed_horizon",
                                                              "x", ""]),
       hidden=st.text(string.digits + ",", max_size=5), seed=st.integers(-2, 5))
@example(grid="2x2", rollouts=1, episode="terminate", hidden="16,16", seed=0)  # a valid run
@example(grid="2x2", rollouts=1, episode="terminate", hidden="16,", seed=0)  # wrong length
def test_any_cli_arguments(tmp_path_factory, capsys, grid, rollouts, episode, hidden, seed):
    work = tmp_path_factory.mktemp("cli")
    np.save(work / "agent.npy", np.random.default_rng(0).normal(0, 0.3, 386))
    g = [int(v) for v in grid.lower().split("x")] if grid.count("x") == 1 and all(
        v.strip().isdigit() for v in grid.lower().split("x")) else None
    if g and np.prod(g) > 16:
        return  # a valid but large grid: slow, and the small ones show the same code
    out = work / "out"
    # --opt=value: a value starting with "-" is then the option's, as a shell user writes it
    code = challenge.main([str(work / "agent.npy"), f"--grid={grid}", f"--rollouts={rollouts}",
                           f"--episode={episode}", f"--hidden={hidden}", f"--seed={seed}",
                           f"--out={out}"])
    err = capsys.readouterr().err
    assert code in (0, 2)
    if code == 2:
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
        assert not out.exists() or not any(out.iterdir())  # no partial file
    else:
        assert sorted(p.name for p in out.iterdir()) == [
            "agent_return_grid.npz", "agent_robustness.pdf", "agent_robustness.png",
            "agent_score.json"]


@settings(max_examples=40, deadline=None)
@given(st.text(max_size=30) | st.sampled_from(["", ".", "/", "/etc/passwd", "data/quick",
                                               "README.md", "x.zip", "../../x.npy"]))
def test_any_path_in_the_explorers_own_agent_box(path):
    from sigqd_utils.presentation.challenge import load_agent
    results = test_any_path_in_the_explorers_own_agent_box.results
    try:
        results.add_population(load_agent(path))
    except ValueError as err:
        assert str(err) and "\n" not in str(err)


def setup_module():
    from sigqd_utils.analysis.results import Results
    test_any_path_in_the_explorers_own_agent_box.results = Results.load("quick")
