"""README table of the SAC baseline, rendered from its result JSON (no number typed by hand).

``sac_table_markdown(json_path)`` renders one row per evaluation set;
``update_readme_section(md_path, json_path)`` replaces the table between the markers
``<!-- sac-table:start (<json name>) -->`` and ``<!-- sac-table:end (<json name>) -->``.
``replot`` and ``plot_responses`` draw the PNGs beside the JSON.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from benchmarks.common import RESULTS_DIR
from benchmarks.sac.sac_scaling import EVAL_TASK_OVERRIDES

TABLE_METRICS = (
    ("rise_time_s", "rise (s)", "{:.2f}"),
    ("overshoot_pct", "overshoot (%)", "{:.1f}"),
    ("settling_time_s", "settling 2 % (s)", "{:.2f}"),
    ("steady_state_error_deg", "ss error (deg)", "{:.4f}"),
    ("iae_deg_s", "IAE (deg s)", "{:.3f}"),
    ("itae_deg_s2", "ITAE (deg s^2)", "{:.3f}"),
    ("control_effort_rad", "effort (rad)", "{:.3f}"),
    ("reversals_per_s", "reversals/s", "{:.1f}"),
    ("episode_reward", "episode reward", "{:,.0f}"),
)


def sac_table_markdown(source: str | Path | Mapping[str, Any] = RESULTS_DIR / "sac.json") -> str:
    """The README table of a SAC result: one row per evaluation set, means over ICs.

    A settling time that is undefined for some ICs shows as ``mean (k/n)``.

    :param source: the result JSON's path, or its loaded content.
    """
    data = source if isinstance(source, Mapping) else json.loads(Path(source).read_text())
    refs = data.get("reference_iae_deg_s", {})
    ref_labels = list(next(iter(refs.values()), {}))
    head = ["set", *[label for _, label, _ in TABLE_METRICS]]
    head += [f"IAE {label}" for label in ref_labels] + ["terminated"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, res in data["evaluation"].items():
        cells = [name]
        for key, _, fmt in TABLE_METRICS:
            agg = res["aggregate"].get(key, {})
            mean, k = agg.get("mean"), agg.get("n_finite", 0)
            cell = "n/a" if mean is None else fmt.format(mean)
            if mean is not None and k < res["n_envs"]:
                cell += f" ({k}/{res['n_envs']})"
            cells.append(cell)
        cells += [f"{refs.get(name, {}).get(label, float('nan')):.3f}" for label in ref_labels]
        cells.append(f"{res['n_terminated']}/{res['n_envs']}")
        lines.append("| " + " | ".join(cells) + " |")
    t = data["training"]
    lines.append("")
    lines.append(
        f"SAC trained with reward `{data['reward']}` for {t['env_steps']:,} env steps "
        f"({t['gradient_steps']:,} gradient steps) in {t['wall_time_s'] / 60:.1f} min "
        f"({t['env_steps_per_s']:.0f} env steps/s, torch {t['torch_threads']} CPU thread)."
    )
    return "\n".join(lines)


def replot(result: dict[str, Any], out_json: Path) -> Path:
    """(Re)draw the learning-curve PNG beside ``out_json``; store references in ``result``.

    ``result["reference_iae_deg_s"][set]`` holds the mean IAE of no control and of the
    tuned PID on the standard set of that name.
    """
    from benchmarks.sac.sac_callbacks import plot_learning_curve, reference_iae_deg_s

    png = Path(out_json).with_name(Path(out_json).stem + "_learning_curve.png")
    result["learning_curve_png"] = png.name
    names = list(dict.fromkeys(["nominal", *result["evaluation"]]))
    result["reference_iae_deg_s"] = {name: reference_iae_deg_s(name) for name in names}
    result.pop("reference_nominal_iae_deg_s", None)  # older key
    plot_learning_curve(
        result["training"]["learning_curve"],
        png,
        title=f"SAC, reward {result['reward']}",
        reference_iae=result["reference_iae_deg_s"]["nominal"],
    )
    return png


def plot_responses(
    controller: Any, out_json: Path, sets: tuple[Any, ...] = ("nominal", "tracking")
) -> list[str]:
    """SAC beside the tuned PID and no control on some sets: ``<stem>_response_<set>.png``.

    :param controller: the raw-observation SAC controller.
    :param out_json: the result JSON the PNGs go beside.
    :param sets: evaluation set names or sets.
    :return: the PNG file names.
    """
    from envs.evaluation import NoControl, get_evaluation_set, rollout
    from envs.pid import PIDController
    from envs.plots import plot_rollouts

    names = []
    for spec in sets:
        set_name = get_evaluation_set(spec).name
        trajs = {
            "SAC": rollout(controller, spec, EVAL_TASK_OVERRIDES),
            "tuned PID": rollout(PIDController.tuned(), spec),
            "no control": rollout(NoControl(), spec),
        }
        png = Path(out_json).with_name(f"{Path(out_json).stem}_response_{set_name}.png")
        plot_rollouts(trajs, str(png), title=f"{set_name}: SAC vs tuned PID", max_ics=3)
        names.append(png.name)
    return names
