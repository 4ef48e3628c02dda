"""What TabularQ's callbacks write to TensorBoard: the Q-table images of
``TableHeatmapCallback`` drawn on the physical bin edges (read back from the event file),
catch-all cells clipped on a symmetric-log axis, colours centred on zero, 1-D tables as
lines, labels and units from the caller; and the run's configuration as text and hparams."""

import glob
import io
import json
import math

import matplotlib.image as mpimg
import numpy as np
import pytest
from _tabq_envs import PointEnv
from matplotlib.collections import QuadMesh
from matplotlib.patches import StepPatch

from sb3_tabq import TabularQ
from sb3_tabq.callbacks import TableAxis, TableHeatmapCallback, display_edges

#: non-uniform edges: as cell indices the boundaries would sit at 1/3, 2/3 and 1/2
X_EDGES = [-1.0, 0.2, 0.6, 1.0]  # boundaries at 60 % and 80 % of the width
Y_EDGES = [-1.0, -0.5, 1.0]  # boundary 75 % of the height from the top
#: max_a Q per cell, distinct and away from zero (the colour map is white at zero)
VALUES = np.array([[-3.0, 2.0], [-1.0, 3.0], [1.0, -2.0]])


def _designed_model(tmp_path):
    model = TabularQ(env=PointEnv(obs_dim=2), obs_edges=[X_EDGES, Y_EDGES], n_action_levels=3,
                     learning_rate=0.0, epsilon=1.0, tensorboard_log=str(tmp_path), seed=0)
    model.policy.q_np[:] = VALUES.reshape(-1, 1)  # every action: the cell's value
    model.policy.visited_np[:] = True
    return model


def _runs(row: np.ndarray) -> list[int]:
    """Indices where the colour of a pixel row changes."""
    return [i + 1 for i in range(len(row) - 1) if np.abs(row[i + 1] - row[i]).max() > 0.05]


def test_the_tensorboard_image_is_drawn_on_the_bin_edges(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    model = _designed_model(tmp_path)
    model.learn(100, tb_log_name="run", callback=TableHeatmapCallback(
        log_freq=1_000, obs_axes=[TableAxis("x", "m"), TableAxis("y", "m")],
        value_axis=TableAxis("max_a Q", "return")))
    assert np.array_equal(model.policy.value_table(), VALUES)  # lr 0: the table as designed
    acc = EventAccumulator(glob.glob(str(tmp_path / "run_*"))[0], size_guidance={"images": 0})
    acc.Reload()
    png = acc.Images("tables/value")[-1].encoded_image_string
    img = mpimg.imread(io.BytesIO(png), format="png")[..., :3]
    coloured = img.max(axis=2) - img.min(axis=2) > 0.08  # white, grey and black text are not
    cols = np.flatnonzero(coloured.sum(axis=0) > 10)
    # the mesh is the first block of coloured columns (the colour bar is the second)
    c0 = cols[0]
    c1 = cols[np.flatnonzero(np.diff(cols) > 1)[0]] if np.any(np.diff(cols) > 1) else cols[-1]
    rows = np.flatnonzero(coloured[:, c0:c1 + 1].sum(axis=1) > (c1 - c0) // 2)
    r0, r1 = rows[0], rows[-1]
    width, height = c1 - c0 + 1, r1 - r0 + 1
    assert width > 150 and height > 150
    # along a row through the upper y cell, the x boundaries of the cells
    xs = [b / width for b in _runs(img[r0 + height // 4, c0:c1 + 1])]
    assert xs == pytest.approx([0.6, 0.8], abs=0.02), xs
    # down a column through the first x cell, the y boundary (y grows upwards)
    ys = [b / height for b in _runs(img[r0:r1 + 1, c0 + width // 4])]
    assert ys == pytest.approx([0.75], abs=0.02), ys
    assert "tables/policy" in acc.Tags()["images"]


def test_catch_all_cells_are_clipped_on_a_symlog_axis():
    geometric = 1e-4 * 2.0 ** np.arange(10)  # 0.1 mrad ... 51 mrad
    edges = np.concatenate([[-10.0], -geometric[::-1], [0.0], geometric, [10.0]])
    drawn, scale, reach = display_edges(edges)
    assert scale == "symlog" and reach == (-10.0, 10.0)
    # the catch-all cells are drawn twice as wide as their neighbours, the rest as they are
    assert drawn[-1] == pytest.approx(geometric[-1] + 2 * (geometric[-1] - geometric[-2]))
    assert drawn[0] == -drawn[-1] and np.array_equal(drawn[1:-1], edges[1:-1])
    uniform = np.linspace(-1.0, 1.0, 11)
    drawn, scale, _ = display_edges(uniform)
    assert scale == "linear" and np.array_equal(drawn, uniform)


def _chaka_like_model(obs_dim):
    geometric = 1e-4 * 2.0 ** np.arange(8)  # 0.1 ... 12.8 mrad: more than two decades
    edges = np.concatenate([[-10.0], -geometric[::-1], [0.0], geometric, [10.0]])
    model = TabularQ(env=PointEnv(obs_dim=obs_dim), obs_edges=[edges] * obs_dim,
                     n_action_levels=5, seed=0)
    rng = np.random.default_rng(0)
    model.policy.q_np[:] = rng.normal(size=model.policy.q_np.shape)
    model.policy.q_np[0] = -1e6  # an extreme catch-all cell must not wash out the colours
    model.policy.visited_np[:] = True
    return model


def test_the_images_label_units_and_centre_the_colours_on_zero():
    model = _chaka_like_model(2)
    deg = 180 / math.pi
    cb = TableHeatmapCallback(obs_axes=[TableAxis("err", "deg", deg), TableAxis("q", "deg/s", deg)],
                              action_axis=TableAxis("elevator", "deg", deg),
                              value_axis=TableAxis("max_a Q", "return"))
    cb.init_callback(model)
    figs = cb.figures()
    ax, bar_ax = figs["value"].axes
    assert ax.get_xscale() == "symlog" and ax.get_yscale() == "symlog"
    assert ax.get_xlabel().startswith("err (deg)") and "±573 deg" in ax.get_xlabel()
    assert ax.get_ylabel().startswith("q (deg/s)")
    assert bar_ax.get_ylabel() == "max_a Q (return)"
    mesh = next(c for c in ax.collections if isinstance(c, QuadMesh))
    norm = mesh.norm
    assert norm(0.0) == pytest.approx(0.5)  # white at zero
    assert norm.vmin > -10  # percentiles: the -1e6 cell is beyond the colour bar's end
    drawn = display_edges(model.policy.indexer.edges[0] * deg)[0]
    assert np.array_equal(ax.get_xlim(), [drawn[0], drawn[-1]])  # the clipped outer edges
    pax, pbar = figs["policy"].axes
    assert pbar.get_ylabel() == "elevator (deg)"
    policy_norm = next(c for c in pax.collections if isinstance(c, QuadMesh)).norm
    assert policy_norm(0.0) == pytest.approx(0.5)


def test_a_1d_table_is_a_line():
    model = _chaka_like_model(1)
    cb = TableHeatmapCallback(obs_axes=[TableAxis("err", "rad")])
    cb.init_callback(model)
    for fig in cb.figures().values():
        (ax,) = fig.axes  # no colour bar
        assert not any(isinstance(c, QuadMesh) for c in ax.collections)
        assert any(isinstance(p, StepPatch) for p in ax.patches)
        assert ax.get_xscale() == "symlog"


def test_bad_axes_are_refused():
    with pytest.raises(ValueError, match="scale must be a finite number > 0"):
        TableAxis("x", "m", 0.0)
    with pytest.raises(ValueError, match="label must be a non-empty string"):
        TableAxis("")
    with pytest.raises(ValueError, match="obs_axes\\[0\\] must be a TableAxis"):
        TableHeatmapCallback(obs_axes=[("x", "m")])
    model = _chaka_like_model(2)
    cb = TableHeatmapCallback(obs_axes=[TableAxis("x")])
    with pytest.raises(ValueError, match="obs_axes has 1 entries, the table has 2"):
        model.learn(10, callback=cb)


def test_the_run_configuration_reaches_tensorboard_as_text_and_hparams(tmp_path):
    import gymnasium as gym
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader
    from tensorboard.plugins.hparams import plugin_data_pb2

    from sb3_tabq.callbacks import RunConfigCallback

    config = {"formulation": "demo", "seed": 3, "task": {"dt_s": 0.1, "edges": [1, 2]},
              "schedule": None}
    model = TabularQ(env=gym.make("FrozenLake-v1", is_slippery=False),
                     tensorboard_log=str(tmp_path), seed=0)
    model.learn(500, tb_log_name="run", callback=RunConfigCallback(config))
    run = glob.glob(str(tmp_path / "run_*"))[0]
    acc = EventAccumulator(run, size_guidance={"tensors": 0})
    acc.Reload()
    text = acc.Tensors("config/text_summary")[0].tensor_proto.string_val[0].decode()
    assert json.loads(text) == config  # the whole configuration, as JSON
    hparams, metrics = {}, []
    for event in EventFileLoader(glob.glob(f"{run}/events*")[0]).Load():
        for value in event.summary.value:
            if value.metadata.plugin_data.plugin_name != "hparams":
                continue
            data = plugin_data_pb2.HParamsPluginData.FromString(
                value.metadata.plugin_data.content)
            if data.WhichOneof("data") == "session_start_info":
                hparams = {k: v.WhichOneof("kind") and getattr(v, v.WhichOneof("kind"))
                           for k, v in data.session_start_info.hparams.items()}
            if data.WhichOneof("data") == "experiment":
                metrics = [m.name.tag for m in data.experiment.metric_infos]
    assert hparams == {"formulation": "demo", "seed": 3.0, "task/dt_s": 0.1,
                       "task/edges": "[1, 2]", "schedule": "None"}
    assert metrics == ["rollout/ep_rew_mean"]
    with pytest.raises(ValueError, match="metrics must be a non-empty sequence"):
        RunConfigCallback(config, metrics=())


def test_discrete_actions_get_one_colour_each_whatever_the_table_holds():
    import gymnasium as gym
    from gymnasium import spaces

    class Grid(gym.Env):
        observation_space = spaces.MultiDiscrete([4, 3])
        action_space = spaces.Discrete(3)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            return np.array([0, 0]), {}

        def step(self, action):
            return np.array([1, 1]), 0.0, False, False, {}

    model = TabularQ(env=Grid(), seed=0)
    model.policy.q_np[:] = [0.0, 1.0, 0.0]  # action 1 everywhere: 0 and 2 are never greedy
    cb = TableHeatmapCallback()
    cb.init_callback(model)
    ax, bar = cb.figures()["policy"].axes
    assert list(bar.get_yticks()) == [0, 1, 2]
    mesh = next(c for c in ax.collections if isinstance(c, QuadMesh))
    assert mesh.norm.boundaries.tolist() == [-0.5, 0.5, 1.5, 2.5]
    assert ax.get_xlim() == (-0.5, 3.5) and ax.get_ylim() == (-0.5, 2.5)
