"""The explorer without a browser: what it computes against independent references (the
saved profiles, the engine, pyribs' grid, scikit-learn), and its widgets' behaviour when
cells and agents are chosen (clicks sent as matplotlib events). Committed quick results."""

import numpy as np
import pytest
from matplotlib.backend_bases import MouseEvent

from sigqd_utils.core.rollout import Physics, rollout
from sigqd_utils.envs import cartpole
from sigqd_utils.presentation import explore

pytest.importorskip("ipywidgets")


@pytest.fixture(scope="module")
def results():
    return explore.Results.load("quick")


@pytest.fixture(scope="module")
def ex():
    return explore.Explorer("quick")


def test_agents_at_a_cell_are_those_reaching_its_joint_maximum(results):
    fit = results.fits["cvt_sig"]
    for i, j in [(0, 0), (5, 7), (19, 19)]:
        got = results.agents_at("cvt_sig", i, j)
        assert set(got) == {k for k in range(len(fit)) if fit[k, i, j] == fit[:, i, j].max()}
        scores = fit.reshape(len(fit), -1).sum(axis=1)[got]
        assert (np.diff(scores) <= 0).all()  # best robustness score first


def test_the_rollout_shown_is_the_profiles_first_episode_at_that_cell(results):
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
    # the cell's episodes, averaged, are the saved profile there
    assert again.returns[0, 0].mean() == results.fits["me_last"][4, i, j]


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
    assert list(near) == list(np.argsort(d, kind="stable")[:explore.NEIGHBOURS])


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


def click(fig, ax, x, y):
    """A left click at data point (x, y) of ``ax``, as the canvas would send it."""
    fig.canvas.draw()
    px, py = ax.transData.transform((x, y))
    event = MouseEvent("button_press_event", fig.canvas, px, py, button=1)
    fig.canvas.callbacks.process("button_press_event", event)


def test_clicking_a_heat_map_cell_lists_its_agents_and_rolls_the_best_out(ex):
    r = ex.results
    g, length = r.physics(6, 3)
    click(ex.heat_fig, ex._heat_ax, length, g)
    assert ex.cell == (6, 3)
    agents = r.agents_at(ex.key, 6, 3)
    assert [v for _, v in ex.agent_list.options] == list(agents)
    assert ex.agent == (ex.key, agents[0]) and f"#{agents[0]}</b>" in ex.agent_label.value
    assert f"l = {length:g} m" in ex.agent_label.value and f"{len(agents)}</b>" in \
        ex.cell_label.value


def test_the_browser_tests_click_position_is_the_cell(ex):
    """``cell_position`` (what the browser tests click) lands in the cell it names."""
    fig = ex.heat_fig
    fig.canvas.draw()
    width, height = fig.canvas.get_width_height()
    for i, j in [(1, 1), (10, 3), (19, 0)]:
        fx, fy = explore.cell_position(ex.results.grid, i, j)
        l_, g_ = ex._heat_ax.transData.inverted().transform((fx * width, (1 - fy) * height))
        assert ex.results.cell(g_, l_) == (i, j)


def test_choosing_agents_from_the_list_and_the_descriptor_plots(ex):
    ex.select_population("cvt_sig")
    options = [v for _, v in ex.agent_list.options]
    if len(options) > 1:
        ex.agent_list.value = options[1]  # as the reader's choice in the list
        assert ex.agent == ("cvt_sig", options[1])
    xy = ex._pca_xy
    click(ex.pca_fig, ex._pca_ax, *xy[7])
    assert ex.agent == ("cvt_sig", 7)
    me = ex.results.populations["me_last"]
    click(ex.grid_fig, ex._grid_ax, *me.descriptors[3])
    key, k = ex.agent
    assert key == "me_last" and ex.key == "me_last"
    assert (ex.results.me_last_cells(me.descriptors[k]) ==
            ex.results.me_last_cells(me.descriptors[3])).all()
    assert ex.population_menu.value == "me_last"


def test_frames_and_generations_move_the_cursors(ex):
    ex.set_frame(5)
    assert "step 5" == ex._frame_text.get_text()
    assert ex._cursors[0].get_xdata()[0] == 5
    ex.set_generation(3)
    assert "at generation 3:" in ex.history_label.value


def test_your_own_agent_joins_as_a_population_of_one(ex, tmp_path):
    best = ex.results.populations["cvt_sig"].params[0]
    np.save(tmp_path / "mine.npy", best)
    key = ex.add_agent(tmp_path / "mine.npy")
    assert key == "own: mine" and ex.key == key and len(ex.results.populations[key]) == 1
    assert np.array_equal(ex.results.fits[key][0], ex.results.fits["cvt_sig"][0])
    assert "rank" in ex.own_label.value and "among CVT-Sig" in ex.own_label.value
    assert ex.add_agent(tmp_path / "missing.npy") is None
    assert "error:" in ex.own_label.value and "does not exist" in ex.own_label.value


def test_a_profile_without_results_is_one_clear_error(tmp_path):
    with pytest.raises(ValueError, match="has no results.*make reproduce PROFILE=nothing"):
        explore.Results.load("nothing", tmp_path)


def test_the_team_view_shows_the_greedy_team_and_its_share(ex):
    from sigqd_utils.analysis import teams
    r = ex.results
    ex.select_population("cvt_sig")
    order, scores = teams.greedy(r.fits[ex.key])
    first = ex.team_size.value  # opens at the smallest team with 90% of the joint robustness
    assert first == teams.needed(scores, scores[-1], 0.9)
    ex.team_size.value = 2
    members, joint = r.team(ex.key, 2)
    assert list(members) == list(order[:2])
    assert np.array_equal(joint, r.fits[ex.key][order[:2]].max(axis=0))
    assert ex.team_label.value.startswith("the greedy team of <b>2</b>")
    assert f"{joint.sum():,.0f}" in ex.team_label.value
    ex.select_population("me_last")
    assert list(ex.team_size.options) == list(range(1, len(r.team_order("me_last")) + 1))
