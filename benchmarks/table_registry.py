"""The generated tables of the docs and the README: what one is, and how a page's blocks
are rendered.

A generated block is everything between ``<!-- BEGIN name -->`` and ``<!-- END name -->``
(each on its own line). A study declares the tables it renders in a module-level
``TABLES`` list of :class:`TableSpec`, beside its renderers; ``benchmarks/tables.py`` finds
every study's list and renders or checks the pages, and a study that writes a tracked
result refreshes its own blocks with :func:`refresh_pages`. No study imports
``benchmarks/tables.py``, and it imports no study by name.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmarks.results_io import REPO_ROOT, RESULTS_DIR, load_json

__all__ = ["Renderer", "TableSpec", "block_names", "pages", "refresh_pages", "render_blocks",
           "tables_by_name"]

Renderer = Callable[[Mapping[str, Any]], str]

_NAME = re.compile(r"[\w.:-]+")

_BLOCK = re.compile(
    r"(?P<begin>^[ \t]*<!-- BEGIN (?P<name>[\w.:-]+) -->[ \t]*\n)(?P<body>.*?)"
    r"(?P<end>^[ \t]*<!-- END (?P=name) -->[ \t]*$)",
    re.DOTALL | re.MULTILINE,
)


@dataclass(frozen=True)
class TableSpec:
    """One generated table: ``<!-- BEGIN name -->`` blocks render ``renderer(data)``, where
    ``data`` is the results folder's ``json_name`` loaded.

    :param name: the block name (letters, digits, ``_ . : -``).
    :param json_name: the JSON file's name in the results folder (no folder).
    :param renderer: ``data -> markdown``.
    """

    name: str
    json_name: str
    renderer: Renderer

    def __post_init__(self) -> None:
        if not _NAME.fullmatch(self.name):
            raise ValueError(f"table name {self.name!r}: use letters, digits and _ . : - only")
        if Path(self.json_name).name != self.json_name or not self.json_name.endswith(".json"):
            raise ValueError(f"table {self.name!r}: json_name must be a bare '*.json' file name "
                             f"in the results folder, got {self.json_name!r}")
        if not callable(self.renderer):
            raise TypeError(f"table {self.name!r}: renderer must be callable, "
                            f"got {type(self.renderer).__name__}")


def tables_by_name(specs: Iterable[TableSpec]) -> dict[str, TableSpec]:
    """The tables keyed by block name; the same spec met twice counts once.

    :raises ValueError: two different tables share a name.
    """
    tables: dict[str, TableSpec] = {}
    for spec in specs:
        known = tables.setdefault(spec.name, spec)
        if known != spec:
            raise ValueError(f"two tables are named {spec.name!r}: {known} and {spec}")
    return tables


def render_blocks(
    text: str, results_dir: Path, tables: Mapping[str, TableSpec],
    warn: Callable[[str], None] = print,
) -> tuple[str, list[str]]:
    """Replace every block of ``text`` that names one of ``tables``.

    Blocks with other names are left as they are (a warning names them); a block whose JSON
    file is missing is left too, with a warning.

    :param text: the markdown document.
    :param results_dir: folder of the JSON files.
    :param tables: the known tables by name (:func:`tables_by_name`).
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
        if name not in tables:
            warn(f"unknown block {name!r} left as is (known: {sorted(tables)})")
            return m.group(0)
        spec = tables[name]
        data = load(spec.json_name)
        if data is None:
            warn(f"block {name!r}: {results_dir / spec.json_name} missing, left as is")
            return m.group(0)
        rendered.append(name)
        body = spec.renderer(data).strip("\n")
        return f"{m['begin']}{body}\n{m['end']}"

    return _BLOCK.sub(substitute, text), rendered


def block_names(text: str) -> list[str]:
    """The names of the generated blocks of ``text``, in order."""
    return [m["name"] for m in _BLOCK.finditer(text)]


def pages() -> list[Path]:
    """The markdown files whose blocks are generated: README.md and every docs page."""
    return [REPO_ROOT / "README.md", *sorted((REPO_ROOT / "docs").rglob("*.md"))]


def refresh_pages(specs: Iterable[TableSpec]) -> None:
    """Re-render the blocks of these tables on every page (a study calls it with its own
    ``TABLES`` after writing its tracked results JSON)."""
    tables = tables_by_name(specs)
    for path in pages():
        old = path.read_text()
        text, _ = render_blocks(old, RESULTS_DIR, tables, warn=lambda _: None)
        if text != old:
            path.write_text(text)
