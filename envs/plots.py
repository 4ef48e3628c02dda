"""Plots of evaluation rollouts: pitch angle and elevator over time, several controllers."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .evaluation import Trajectories

__all__ = ["plot_rollouts"]


def plot_rollouts(
    trajs_by_controller: Mapping[str, Trajectories],
    path: str,
    title: str = "",
    max_ics: int = 5,
) -> str:
    """Plot theta / theta_des and the elevator over time for several controllers.

    :param trajs_by_controller: label -> trajectories (same set for all).
    :param path: PNG file to write.
    :param title: figure title.
    :param max_ics: at most this many evenly spaced initial conditions per controller.
    :return: ``path``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_theta, ax_de) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for c, (label, tr) in enumerate(trajs_by_controller.items()):
        idx = np.unique(np.linspace(0, tr.num_envs - 1, min(max_ics, tr.num_envs)).round())
        color = colors[c % len(colors)]
        for j, i in enumerate(idx.astype(int)):
            kw = {"label": label} if j == 0 else {}
            ax_theta.plot(tr.time_s[i], np.rad2deg(tr.theta_rad[i]), color=color, lw=1, **kw)
            ax_de.plot(tr.time_s[i], np.rad2deg(tr.delta_e_rad[i]), color=color, lw=1, **kw)
            if c == 0:
                ref_kw = {"label": "theta_des"} if j == 0 else {}
                ax_theta.plot(tr.time_s[i], np.rad2deg(tr.theta_des_rad[i]), "k--", lw=1, **ref_kw)
    ax_theta.set_ylabel("pitch angle (deg)")
    ax_de.set_ylabel("elevator (deg)")
    ax_de.set_xlabel("time (s)")
    for ax in (ax_theta, ax_de):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
