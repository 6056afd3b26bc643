"""The explorer's data (``analysis.results.Results``) against independent references: the
saved return grids, the engine, pyribs' grid, scikit-learn. No widgets needed. Committed quick
results."""

import numpy as np
import pytest

from sigqd_utils.analysis import results as explored
from sigqd_utils.core.rollout import Physics, rollout
from sigqd_utils.envs import cartpole


@pytest.fixture(scope="module")
def results():
    return explored.Results.load("quick")


def test_agents_at_a_cell_are_those_reaching_its_joint_maximum(results):
    grids = results.return_grids["cvt_sig"]
    for i, j in [(0, 0), (5, 7), (19, 19)]:
        got = results.agents_at("cvt_sig", i, j)
        assert set(got) == {k for k in range(len(grids)) if grids[k, i, j] == grids[:, i, j].max()}
        scores = grids.reshape(len(grids), -1).sum(axis=1)[got]
        assert (np.diff(scores) <= 0).all()  # best robustness score first


def test_the_rollout_shown_is_the_return_grids_first_episode_at_that_cell(results):
    pop = results.populations["me_last"]
    mlp = next(m for m, idx in pop.groups() if 4 in idx)
    i, j = 3, 2
    ep = results.episode("me_last", 4, (i, j))
    cells, index = results.grid.physics(), i * results.grid.shape[1] + j
    seeds = cartpole.episode_seeds(results.settings["seed"],
                                   (len(cells), results.settings["rollouts"]))[index]
    cell = Physics([cells.gravity[index]], [cells.pole_length[index]])
    again = rollout(mlp, pop.params[4:5], cell, rollouts=len(seeds), keep_paths=True,
                    initial_states=cartpole.initial_states(seeds)[None])
    assert ep["ret"] == again.returns[0, 0, 0]
    assert np.array_equal(ep["states"], again.paths[0, 0, 0, :ep["steps"] + 1])
    assert tuple(ep["values"].values()) == results.physics(i, j)
    # the cell's episodes, averaged, are the saved return grid there
    assert again.returns[0, 0].mean() == results.return_grids["me_last"][4, i, j]


def test_signatures_and_last_states_are_the_archives_descriptors(results):
    cvt, me = results.populations["cvt_sig"], results.populations["me_last"]
    assert np.array_equal(results.signature("cvt_sig", 2), cvt.descriptors[2])
    assert np.array_equal(results.last_state("me_last", 2), me.descriptors[2])
    # computed as CVT-Sig computes them for agents of other populations
    sig = results.signature("me_last", 0)
    assert sig.shape == cvt.descriptors.shape[1:] and np.isfinite(sig).all()
    # the recipe written out: the run's evaluations at the default physics, the run's seed
    from sigqd_utils.core.rollout import Physics, rollout
    from sigqd_utils.core.signature import signature
    config = results.configs["cvt_sig"]
    mlp, params = results.agent("me_last", 0)
    out = rollout(mlp, params[None], Physics.default(config.environment),
                  rollouts=config.evaluations, keep_paths=True, seed=config.seed,
                  episode=config.episode, max_steps=config.max_steps)
    assert np.array_equal(sig, signature(out.paths[:, 0], out.lengths[:, 0], config.depth,
                                         config.sig_time, config.sig_basepoint,
                                         config.environment).mean(axis=1)[0])
    last = config.environment.descriptor.of(out.paths[0, 0, :, -1]).mean(axis=0)
    assert np.array_equal(results.last_state("cvt_sig", 0), results.descriptor(
        "me_last", "cvt_sig", 0)) and results.last_state("cvt_sig", 0).shape == last.shape
    near = results.neighbours(cvt.descriptors[5], exclude=5)
    d = np.linalg.norm(cvt.descriptors - cvt.descriptors[5], axis=1)
    d[5] = np.inf
    assert list(near) == list(np.argsort(d, kind="stable")[:explored.NEIGHBOURS])


def test_me_last_grid_cells_are_pyribs_cells(results):
    from ribs.archives import GridArchive
    config = results.configs["me_last"]
    pop = results.populations["me_last"]
    archive = GridArchive(solution_dim=pop.params.shape[1], dims=config.grid_dims,
                          ranges=config.grid_ranges)
    ours = results.me_last_cells(pop.descriptors)
    theirs = np.array(np.unravel_index(archive.index_of(pop.descriptors), config.grid_dims)).T
    assert np.array_equal(ours, theirs)
    grid = results.me_last_grid(pop.objective)
    assert np.isfinite(grid).sum() == len(pop)


def test_pca_is_scikit_learns(results):
    from sklearn.decomposition import PCA
    xy, pca = results.projection()
    ref = PCA(n_components=2).fit(results.populations["cvt_sig"].descriptors)
    assert np.allclose(pca.explained_variance_ratio_, ref.explained_variance_ratio_)
    assert xy.shape == (len(results.populations["cvt_sig"]), 2)


def test_a_profile_without_results_is_one_clear_error(tmp_path):
    with pytest.raises(ValueError, match="has no results.*make reproduce PROFILE=nothing"):
        explored.Results.load("nothing", tmp_path)


def test_cvt_sig_fit_joins_where_step_10_ran_it(tmp_path):
    """A profile whose step 10 ran CVT-Sig-fit offers it beside the paper's populations,
    with its own run's return grids, history and settings; one without does not."""
    import shutil

    from sigqd_utils.plumbing import layout
    quick = layout.profile_dir("quick")
    without = explored.Results.load("quick")
    assert ("cvt_sig_fit" in without.populations) == (quick / layout.CVT_FIT).exists()
    folder = tmp_path / "quick"
    shutil.copytree(quick, folder, ignore=shutil.ignore_patterns("seeds", "protocols", "challenge",
                                                                  "stepping_stones", "teams",
                                                                  "randomised", "single_agents"))
    fitted = folder / layout.CVT_FIT / "seed_0"
    fitted.mkdir(parents=True, exist_ok=True)
    for name in ("cvt_sig.npz", "cvt_sig.json", "cvt_sig_history.csv"):
        shutil.copy(folder / name, fitted / name.replace("cvt_sig", "cvt_sig_fit"))
    with np.load(folder / "return_grids.npz") as z:
        np.savez(fitted / "cvt_sig_fit_return_grids.npz", return_grids=z["cvt_sig"])
    r = explored.Results.load("quick", folder)
    assert r.label("cvt_sig_fit") == "CVT-Sig-fit"
    assert np.array_equal(r.return_grids["cvt_sig_fit"], r.return_grids["cvt_sig"])
    assert len(r.populations["cvt_sig_fit"]) == len(r.populations["cvt_sig"])
    assert "cvt_sig_fit" in r.histories and r.configs["cvt_sig_fit"].kind == "cvt_sig"
