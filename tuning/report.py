"""Study plots (PNG) and the README section rendered from ``benchmarks/results/tuning.json``."""

from __future__ import annotations

import functools
import logging
import pathlib
import warnings
from collections.abc import Mapping
from typing import Any

import optuna

__all__ = ["REFERENCE_POINTS_FILE", "load_reference_points", "render_markdown",
           "save_pareto_plot", "save_study_plots"]

#: (ITAE, effort) points of the PID front and the hand-made presets on some evaluation
#: sets, written by ``benchmarks/tuning_study/tuning_benchmark.py``
REFERENCE_POINTS_FILE = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / \
    "results" / "tuning_reference_points.json"



def save_study_plots(study: optuna.Study, out_dir: str | pathlib.Path,
                     prefix: str = "") -> dict[str, str]:
    """Optimisation history, intermediate values and (with >1 completed trial) parameter
    importances, via ``optuna.visualization.matplotlib``.

    :param study: the study
    :param out_dir: folder of the PNGs
    :param prefix: file-name prefix
    :return: ``{plot name: path}`` of the plots written
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.visualization import matplotlib as ovm

    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    complete = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    plots = {"history": ovm.plot_optimization_history,
             "intermediate": ovm.plot_intermediate_values}
    if len(study.directions) > 1:  # one history per objective; no intermediate values
        names = study.user_attrs.get("tuning_config", {}).get("objectives", ["itae", "effort"])
        plots = {f"history_{name}": functools.partial(
            ovm.plot_optimization_history, target=lambda t, i=i: t.values[i], target_name=name)
            for i, name in enumerate(names)}
    if len(complete) > 1:
        plots["importance"] = ovm.plot_param_importances
    written: dict[str, str] = {}
    for name, fn in plots.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # ExperimentalWarning of the matplotlib backend
            try:
                ax = fn(study)
            except (ValueError, RuntimeError) as exc:  # e.g. importances of constant params
                logging.getLogger(__name__).warning("plot %s skipped: %s", name, exc)
                continue
        fig = (ax.flat[0] if hasattr(ax, "flat") else ax).get_figure()
        fig.set_size_inches(8, 5)
        fig.tight_layout()
        path = out / f"{prefix}{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written[name] = str(path)
    return written


def load_reference_points(config: Any, path: str | pathlib.Path | None = None
                          ) -> dict[str, list[tuple[float, float]]]:
    """The reference points of :data:`REFERENCE_POINTS_FILE` measured on the study's
    evaluation sets and objectives: ``{label: [(itae, effort), ...]}`` in the order of the
    file's ``objectives`` (default ``itae, effort``; empty when the file is missing or was
    measured on other sets or objectives)."""
    path = pathlib.Path(path or REFERENCE_POINTS_FILE)
    if not path.is_file():
        return {}
    import json

    doc = json.loads(path.read_text())
    if list(doc.get("eval_sets", [])) != list(config.eval_sets):
        return {}
    if sorted(doc.get("objectives", ["itae", "effort"])) != sorted(config.objectives):
        return {}  # points in another objective space
    return {label: [tuple(pt) for pt in pts] for label, pts in doc["points"].items()}


def save_pareto_plot(study: optuna.Study, path: str | pathlib.Path, config: Any,
                     references: Mapping[str, Any] | None = None) -> str:
    """The Pareto front of a two-objective study (``plot_pareto_front``), with the
    ``references`` points (PID front, hand presets) drawn beside it.

    :param study: the study (objectives ``config.objectives``)
    :param path: PNG file
    :param config: the study's ``ObjectiveConfig``
    :param references: ``{label: [(itae, effort), ...]}``
    :return: the path written
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.visualization import matplotlib as ovm

    names = {"itae": "ITAE + penalty (deg s²)", "effort": "control effort Σ|ΔδE| (rad)",
             "itae_ratio": "ITAE / tuned PID's (geometric mean over sets)",
             "effort_ratio": "effort / tuned PID's (geometric mean over sets)"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ax = ovm.plot_pareto_front(study, target_names=[names[o] for o in config.objectives])
    itae_first = config.objectives[0] == "itae"
    markers = iter("sD^vP*X")
    for label, pts in (references or {}).items():
        pts = sorted(pts, key=lambda p: p[1])  # (itae, effort), along the effort
        xs = [p[0] if itae_first else p[1] for p in pts]
        ys = [p[1] if itae_first else p[0] for p in pts]
        ax.plot(xs, ys, marker=next(markers, "o"), linestyle="-" if len(pts) > 1 else "",
                label=label)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.legend(fontsize=7)
    ax.set_title(f"Pareto front on {', '.join(config.eval_sets)}", fontsize=9)
    fig = ax.get_figure()
    fig.set_size_inches(8, 5)
    fig.tight_layout()
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, int) or (isinstance(x, float) and x.is_integer() and abs(x) >= 1e3):
        return f"{int(x):,}"
    if isinstance(x, float):
        return f"{x:.{digits}g}" if abs(x) < 1e4 else f"{x:.3e}"
    return str(x)


def _robustness_notes(results: Mapping[str, Any]) -> list[str]:
    """One sentence per reported set that the score does not use: the tuned row's ITAE as a
    multiple of each preset row's (tuning on one set may not carry over to the others)."""
    cmp = results["comparison"]
    rows = cmp["rows"]
    tuned = next((r for k, r in rows.items() if k.startswith("tuned")), None)
    presets = {k: r for k, r in rows.items() if k.startswith("preset")}
    notes = []
    for name in cmp["eval_sets"]:
        if name in results["study"]["eval_sets"] or tuned is None or not presets:
            continue
        itae = tuned["parts_mean"][name]["itae_deg_s2"]
        ratios = ", ".join(
            f"{_fmt(itae / r['parts_mean'][name]['itae_deg_s2'], 2)}× that of "
            f"{k.removeprefix('preset: ')}" for k, r in presets.items())
        notes.append(f"On `{name}`, which the score does not use, the tuned parameters' ITAE "
                     f"is {ratios}.")
    return ["", *notes] if notes else []


def render_markdown(results: Mapping[str, Any]) -> str:
    """The README's tuning block from ``tuning.json`` (no hand-typed numbers); the README
    is refreshed with ``python benchmarks/tables.py``.

    :param results: the dict written by ``benchmarks/tuning_study/tuning_benchmark.py``
    """
    s = results["study"]
    cmp = results["comparison"]
    lines = [
        f"Study `{s['name']}`: {s['n_trials']} trials ({s['n_complete']} complete, "
        f"{s['n_pruned']} pruned, {s['n_failed']} failed) in {_fmt(s['wall_s'] / 60, 3)} min "
        f"wall time, sampler {s['sampler']}, pruner {s['pruner']}, groups "
        f"{', '.join(s['groups'])}; {_fmt(s['total_timesteps'])} env steps per trial "
        # files written before episode_steps was recorded trained the paper's 500-step episodes
        f"({_fmt(s['total_timesteps'] / s.get('episode_steps', 500))} episodes of "
        f"{s.get('episode_steps', 500)} steps) on "
        f"{s['n_envs']} envs. Score = {results['metric']} (lower is better).",
        "",
        f"Every trained row is retrained with the same budget on seeds "
        f"{', '.join(str(x) for x in cmp['seeds'])} (not the tuning seed {s['seed']}) and "
        f"scored on {', '.join(s['eval_sets'])}; the last columns give the mean ITAE and "
        f"control effort per set:",
        "",
        "| parameters | score (mean ± sd over seeds) | " + " | ".join(
            f"{k} ITAE (deg s²) / effort (rad)" for k in cmp["eval_sets"]) + " |",
        "|---|---|" + "---|" * len(cmp["eval_sets"]),
    ]
    for label, row in cmp["rows"].items():
        cells = [f"{_fmt(row['parts_mean'][k]['itae_deg_s2'])} / "
                 f"{_fmt(row['parts_mean'][k]['control_effort_rad'])}"
                 for k in cmp["eval_sets"]]
        spread = (f" ± {_fmt(row['score_std'], 2)}" if len(row["scores"]) > 1
                  else " (not trained)")
        lines.append(f"| {label} | {_fmt(row['score_mean'])}{spread} | "
                     + " | ".join(cells) + " |")
    lines += _robustness_notes(results)
    lines += [
        "",
        f"Best trial #{s['best_trial']} scored {_fmt(s['best_value'])} during the study "
        f"(tuning seed; the table's retrained figure is the fair one). Its parameters are in "
        f"`{results['best_params_file']}`; plots: "
        + ", ".join(f"`{p}`" for p in results.get("plots", {}).values()) + ".",
    ]
    return "\n".join(lines) + "\n"
