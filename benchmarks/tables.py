"""Regenerate the generated tables of the docs and the README from ``benchmarks/results/*.json``.

A generated block is everything between ``<!-- BEGIN name -->`` and ``<!-- END name -->``
(each on its own line). For each block whose ``name`` is in :data:`TABLES`, the block is
replaced by the table that ``TABLES[name]`` renders from its JSON file, so no number in
the README is typed by hand. Blocks with other names are left as they are (a warning
names them); a block whose JSON file is missing is left too, with a warning.

Usage::

    python benchmarks/tables.py                     # rewrite README.md and docs/**/*.md
    python benchmarks/tables.py other.md            # any markdown file with blocks
    python benchmarks/tables.py --check             # exit 1 if a block is stale
    python benchmarks/tables.py --list              # the block names it knows

The test suite runs ``--check``, so a results JSON changed without re-rendering the pages
that show it fails the tests.

Add a table with :func:`register_table` (or an entry in :data:`TABLES`): a JSON file name
under the results folder and a function ``data -> markdown``.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from benchmarks.formulation.formulation_study import formulation_markdown
from benchmarks.pid.pid_front import front_markdown
from benchmarks.pid.tune_pid import pid_markdown
from benchmarks.quality_vs_cost.quality_vs_cost import headline_markdown, quality_markdown
from benchmarks.reproduction import reproduction_report as report
from benchmarks.results_io import REPO_ROOT, RESULTS_DIR, load_json
from benchmarks.sac.sac_report import sac_seeds_markdown, sac_table_markdown
from benchmarks.sac.sac_speed import speed_markdown as sac_speed_markdown
from benchmarks.throughput.throughput_report import throughput_markdown
from benchmarks.trim.trim_report import trim_markdown
from benchmarks.tuning_study.tuning_benchmark import scale_free_markdown
from benchmarks.tuning_study.tuning_benchmark import study_markdown as tuning_study_markdown
from experiments.formulations import DEFAULT_FORMULATION
from tuning.report import render_markdown as render_tuning_markdown

Renderer = Callable[[Mapping[str, Any]], str]

#: block name -> (JSON file name in the results folder, renderer)
TABLES: dict[str, tuple[str, Renderer]] = {
    **{name: ("reproduction.json", fn) for name, fn in report.RENDERERS.items()},
    "reproduction-sensitivity": ("reproduction_sensitivity.json", report.render_sensitivity),
}


def _env_throughput(data: Mapping[str, Any]) -> str:
    lines = ["| configuration | env-steps/s (median of runs) | target |", "|---|---:|---|"]
    for name, entry in data["results"].items():
        target = entry.get("target_env_steps_per_s")
        verdict = "" if target is None else (
            f"≥ {target:,} ({'pass' if entry['pass'] else '**fail**'})")
        lines.append(f"| {name} | {entry['env_steps_per_s']:,.0f} | {verdict} |")
    before, after = (data["load_average_1_5_15_min"][k][0] for k in ("before", "after"))
    lines += ["", f"Measured {data['date']} on {data['machine']['cpu_count']} CPUs, "
              f"{data['repeats']} runs each, 1-min load average {before:.1f} before and "
              f"{after:.1f} after (`python benchmarks/throughput/env_throughput.py`)."]
    return "\n".join(lines)


TABLES.update({
    "trim": ("trim.json", trim_markdown),
    "pid": ("pid.json", pid_markdown),
    "env-throughput": ("env_throughput.json", _env_throughput),
    "formulation": ("formulation.json", formulation_markdown),
    "pid-front": ("pid_front.json", front_markdown),
    "sac": ("sac.json", sac_table_markdown),
    "sac-tracking": ("sac_tracking.json", sac_table_markdown),
    "sac-tracking-gamma0995": ("sac_tracking_gamma0995.json", sac_table_markdown),
    "sac-default": (f"sac_{DEFAULT_FORMULATION}.json", sac_seeds_markdown),
    "sac-default-160k": (f"sac_{DEFAULT_FORMULATION}_160k.json", sac_seeds_markdown),
    "sac-speed": ("sac_speed.json", sac_speed_markdown),
    "quality-vs-cost": ("quality_vs_cost.json", quality_markdown),
    "quality-headline": ("quality_vs_cost.json", headline_markdown),
    "tuning": ("tuning.json", render_tuning_markdown),
    "tuning-study": ("tuning_study.json", tuning_study_markdown),
    "tuning-study-faa": ("tuning_study_faa.json", tuning_study_markdown),
    "tuning-scale-free": ("tuning_scale_free.json", scale_free_markdown),
    "throughput": ("throughput.json", throughput_markdown),
})

_BLOCK = re.compile(
    r"(?P<begin>^[ \t]*<!-- BEGIN (?P<name>[\w.:-]+) -->[ \t]*\n)(?P<body>.*?)"
    r"(?P<end>^[ \t]*<!-- END (?P=name) -->[ \t]*$)",
    re.DOTALL | re.MULTILINE,
)


def register_table(name: str, json_name: str, renderer: Renderer) -> None:
    """Make ``<!-- BEGIN name -->`` blocks render ``renderer(load(json_name))``."""
    TABLES[name] = (json_name, renderer)


def render_blocks(
    text: str, results_dir: Path, warn: Callable[[str], None] = print
) -> tuple[str, list[str]]:
    """Replace every known block of ``text``.

    :param text: the markdown document.
    :param results_dir: folder of the JSON files.
    :param warn: receives one line per block left unchanged.
    :return: ``(new text, names of the blocks rendered)``.
    """
    cache: dict[str, Mapping[str, Any] | None] = {}
    rendered: list[str] = []

    def load(json_name: str) -> Mapping[str, Any] | None:
        if json_name not in cache:
            path = results_dir / json_name
            cache[json_name] = load_json(path) if path.exists() else None
        return cache[json_name]

    def substitute(m: re.Match[str]) -> str:
        name = m["name"]
        if name not in TABLES:
            warn(f"unknown block {name!r} left as is (known: {sorted(TABLES)})")
            return m.group(0)
        json_name, renderer = TABLES[name]
        data = load(json_name)
        if data is None:
            warn(f"block {name!r}: {results_dir / json_name} missing, left as is")
            return m.group(0)
        rendered.append(name)
        body = renderer(data).strip("\n")
        return f"{m['begin']}{body}\n{m['end']}"

    return _BLOCK.sub(substitute, text), rendered


def pages() -> list[Path]:
    """The markdown files whose blocks are generated: README.md and every docs page."""
    return [REPO_ROOT / "README.md", *sorted((REPO_ROOT / "docs").rglob("*.md"))]


def refresh_pages() -> None:
    """Re-render every known block of every page (benchmarks call it after writing the
    tracked results JSON)."""
    for path in pages():
        old = path.read_text()
        text, _ = render_blocks(old, RESULTS_DIR, warn=lambda _: None)
        if text != old:
            path.write_text(text)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Regenerate the pages' tables from results JSON.")
    p.add_argument("files", nargs="*", type=Path, default=None,
                   help="markdown files (default: README.md and docs/**/*.md)")
    p.add_argument("--results-dir", type=Path, default=RESULTS_DIR)
    p.add_argument("--check", action="store_true", help="do not write; exit 1 if stale")
    p.add_argument("--list", action="store_true", help="print the known block names")
    args = p.parse_args(argv)
    if args.list:
        print("\n".join(sorted(TABLES)))
        return 0
    stale = False
    for path in args.files or pages():
        old = path.read_text()
        new, names = render_blocks(old, args.results_dir, warn=lambda s, p=path: print(f"{p}: {s}"))
        if new != old:
            stale = True
            if not args.check:
                path.write_text(new)
        state = "stale" if new != old and args.check else "updated" if new != old else "current"
        print(f"{path}: {state} ({', '.join(names) or 'no known blocks'})")
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
