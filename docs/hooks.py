"""MkDocs hook: serve the benchmark figures (``benchmarks/results/*.png``) as ``results/``.

The figures stay where the benchmarks write them; pages link them as
``../results/<name>.png`` (from a page one folder deep), which ``mkdocs build --strict``
checks like any other link.
"""

from __future__ import annotations

from pathlib import Path

from mkdocs.structure.files import File, Files

RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results"


def on_files(files: Files, config) -> Files:  # noqa: ANN001  (MkDocs' hook signature)
    for png in sorted(RESULTS.glob("*.png")):
        files.append(File.generated(config, f"results/{png.name}", abs_src_path=str(png)))
    return files
