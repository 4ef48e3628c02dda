"""Plots of evaluation rollouts, several controllers: single flights (pitch angle and
elevator over time), and a set's summary (median and spread over its initial conditions)."""

from __future__ import annotations

import warnings
from collections.abc import Mapping

import numpy as np

from .evaluation import Trajectories

__all__ = ["plot_rollouts", "plot_set_summary"]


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


def _band(values: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Median, minimum and maximum over the initial conditions (axis 0) of the valid
    samples; NaN where no aircraft is still flying."""
    v = np.where(valid, values, np.nan)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns after terminations
        return np.nanmedian(v, axis=0), np.nanmin(v, axis=0), np.nanmax(v, axis=0)


def plot_set_summary(
    trajs_by_controller: Mapping[str, Trajectories],
    path: str,
    title: str = "",
    colours: Mapping[str, str] | None = None,
    legend_notes: Mapping[str, str] | None = None,
) -> str:
    """Every controller on one evaluation set, one colour each: the median over the set's
    initial conditions as a line and their spread (minimum to maximum) as a band, in four
    panels: pitch angle with the reference, tracking error, pitch rate, and the elevator
    (the surface as a line and, where a servo makes them differ, the command dashed).

    :param trajs_by_controller: label -> trajectories (same set for all).
    :param path: PNG file to write.
    :param title: figure title.
    :param colours: label -> matplotlib colour (None, or a label missing: the default
        colour cycle in the order given).
    :param legend_notes: label -> text after the label in the legend (its metrics).
    :return: ``path``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, axes = plt.subplots(4, 1, figsize=(10, 10.5), sharex=True)
    ax_theta, ax_err, ax_q, ax_de = axes
    servo = False
    for c, (label, tr) in enumerate(trajs_by_controller.items()):
        colour = (colours or {}).get(label, cycle[c % len(cycle)])
        t = np.nanmedian(tr.time_s, axis=0)
        if c == 0:
            ax_theta.plot(t, _band(np.rad2deg(tr.theta_des_rad), tr.valid)[0], "k--", lw=1,
                          label="θ_des (median)")
        note = (legend_notes or {}).get(label)
        panels = ((ax_theta, tr.theta_rad), (ax_err, tr.error_rad), (ax_q, tr.q_radps),
                  (ax_de, tr.delta_e_rad))
        for ax, values in panels:
            mid, lo, hi = _band(np.rad2deg(values), tr.valid)
            ax.fill_between(t, lo, hi, color=colour, alpha=0.18, lw=0)
            ax.plot(t, mid, color=colour, lw=1.4,
                    label=(f"{label}: {note}" if note else label) if ax is ax_theta else None)
        command = np.rad2deg(tr.delta_e_command_rad)
        if np.nanmax(np.abs(command - np.rad2deg(tr.delta_e_rad)), initial=0.0) > 1e-6:
            servo = True
            ax_de.plot(t, _band(command, tr.valid)[0], color=colour, lw=0.8, ls="--", alpha=0.8)
    ax_err.axhline(0.0, color="k", lw=0.6)
    ax_theta.set_ylabel("pitch angle θ (deg)")
    ax_err.set_ylabel("error θ − θ_des (deg)")
    ax_q.set_ylabel("pitch rate q (deg/s)")
    ax_de.set_ylabel("elevator δE (deg)")
    ax_de.set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    if servo:  # the servo makes the surface lag the command: both are drawn
        ax_de.legend([Line2D([], [], color="k", lw=1.4), Line2D([], [], color="k", lw=0.8,
                                                                 ls="--")],
                     ["surface (median)", "command (median)"], loc="upper right", fontsize=8)
    handles, labels = ax_theta.get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.953), ncol=2,
               fontsize=8, frameon=False)
    fig.suptitle(f"{title}\nlines: median over the initial conditions; bands: their range",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.935))
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
