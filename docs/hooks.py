"""MkDocs hooks: the benchmark figures as ``results/``, and Sphinx roles in the API pages.

The figures stay where the benchmarks write them (``benchmarks/results/*.png``); pages link
them as ``../results/<name>.png`` (from a page one folder deep), which
``mkdocs build --strict`` checks like any other link.

The docstrings follow SB3's Sphinx style (``:func:`name```); mkdocstrings renders the role
as literal text before the code span, so the API pages drop it (``~a.b`` shows as ``b``,
as Sphinx does).
"""

from __future__ import annotations

import re
from pathlib import Path

from mkdocs.structure.files import File, Files

RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results"
#: a Sphinx cross-reference role rendered before its code span, e.g. ``:func:<code>f</code>``
SPHINX_ROLE = re.compile(
    r":(?:py:)?(?:func|mod|class|meth|data|attr|obj|exc|const):<code>(~?)([^<]*)</code>")


def on_files(files: Files, config) -> Files:  # noqa: ANN001  (MkDocs' hook signature)
    for png in sorted(RESULTS.glob("*.png")):
        files.append(File.generated(config, f"results/{png.name}", abs_src_path=str(png)))
    return files


def _code_span(match: re.Match) -> str:
    tilde, target = match.groups()
    return f"<code>{target.rsplit('.', 1)[-1] if tilde else target}</code>"


def on_page_content(html: str, page, config, files) -> str:  # noqa: ANN001  (MkDocs' hook)
    return SPHINX_ROLE.sub(_code_span, html)
