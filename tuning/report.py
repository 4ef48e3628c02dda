"""Study plots (PNG) and the README section rendered from ``benchmarks/results/tuning.json``."""

from __future__ import annotations

import logging
import pathlib
import warnings
from collections.abc import Mapping
from typing import Any

import optuna

__all__ = ["render_markdown", "save_study_plots"]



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
