"""The explorer without a browser: its widgets' behaviour when cells and agents are chosen
(clicks sent as matplotlib events; its data: ``tests/test_results.py``). Committed quick
results."""

import numpy as np
import pytest
from matplotlib.backend_bases import MouseEvent

from sigqd_utils.presentation import explore

pytest.importorskip("ipywidgets")


def click(fig, ax, x, y):
    """A left click at data point (x, y) of ``ax``, as the canvas would send it."""
    fig.canvas.draw()
    px, py = ax.transData.transform((x, y))
    event = MouseEvent("button_press_event", fig.canvas, px, py, button=1)
    fig.canvas.callbacks.process("button_press_event", event)


@pytest.fixture(scope="module")
def ex():
    return explore.Explorer("quick")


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
    assert np.array_equal(ex.results.return_grids[key][0], ex.results.return_grids["cvt_sig"][0])
    assert "rank" in ex.own_label.value and "among CVT-Sig" in ex.own_label.value
    assert ex.add_agent(tmp_path / "missing.npy") is None
    assert "error:" in ex.own_label.value and "does not exist" in ex.own_label.value


def test_the_team_view_shows_the_greedy_team_and_its_share(ex):
    from sigqd_utils.analysis import teams
    r = ex.results
    ex.select_population("cvt_sig")
    order, scores = teams.greedy(r.return_grids[ex.key])
    first = ex.team_size.value  # opens at the smallest team with 90% of the joint robustness
    assert first == teams.needed(scores, scores[-1], 0.9)
    ex.team_size.value = 2
    members, joint = r.team(ex.key, 2)
    assert list(members) == list(order[:2])
    assert np.array_equal(joint, r.return_grids[ex.key][order[:2]].max(axis=0))
    assert ex.team_label.value.startswith("the greedy team of <b>2</b>")
    assert f"{joint.sum():,.0f}" in ex.team_label.value
    ex.select_population("me_last")
    assert list(ex.team_size.options) == list(range(1, len(r.team_order("me_last")) + 1))
