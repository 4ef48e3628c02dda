"""Regenerate the generated tables of the docs and the README from ``benchmarks/results/*.json``.

Every study declares the tables it renders (a module-level ``TABLES`` list of
:class:`benchmarks.table_registry.TableSpec` beside its renderers); this command finds them
by walking the study folders, so it names no study and no study imports it. For each block
``<!-- BEGIN name -->`` ... ``<!-- END name -->`` whose ``name`` is a known table, the block
is replaced by the table rendered from its JSON file, so no number in the README is typed by
hand. Blocks with other names are left as they are (a warning names them); a block whose
JSON file is missing is left too, with a warning.

Usage::

    python benchmarks/tables.py                     # rewrite README.md and docs/**/*.md
    python benchmarks/tables.py other.md            # any markdown file with blocks
    python benchmarks/tables.py --check             # exit 1 if a block is stale
    python benchmarks/tables.py --list              # the block names it knows

The test suite runs ``--check``, so a results JSON changed without re-rendering the pages
that show it fails the tests.

Add a table: append a ``TableSpec(name, json_name, renderer)`` to the ``TABLES`` list of the
study module that holds the renderer (start the list if the module has none).
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from pathlib import Path

import benchmarks
from benchmarks.results_io import RESULTS_DIR
from benchmarks.table_registry import TableSpec, pages, render_blocks, tables_by_name


def study_modules() -> list[str]:
    """Every module of every study folder (``benchmarks.<study>.<module>``), sorted."""
    return sorted(m.name for m in pkgutil.walk_packages(benchmarks.__path__, "benchmarks.")
                  if not m.ispkg and m.name.count(".") == 2)


def study_tables() -> dict[str, TableSpec]:
    """The tables the study folders declare, by block name.

    :raises ValueError: two studies declare different tables under one name.
    """
    specs: list[TableSpec] = []
    for name in study_modules():
        # discovery by name is this command's job: the studies are not listed anywhere
        specs += getattr(importlib.import_module(name), "TABLES", [])
    return tables_by_name(specs)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Regenerate the pages' tables from results JSON.")
    p.add_argument("files", nargs="*", type=Path, default=None,
                   help="markdown files (default: README.md and docs/**/*.md)")
    p.add_argument("--results-dir", type=Path, default=RESULTS_DIR)
    p.add_argument("--check", action="store_true", help="do not write; exit 1 if stale")
    p.add_argument("--list", action="store_true", help="print the known block names")
    args = p.parse_args(argv)
    tables = study_tables()
    if args.list:
        print("\n".join(sorted(tables)))
        return 0
    stale = False
    for path in args.files or pages():
        old = path.read_text()
        new, names = render_blocks(old, args.results_dir, tables,
                                   warn=lambda s, p=path: print(f"{p}: {s}"))
        if new != old:
            stale = True
            if not args.check:
                path.write_text(new)
        state = "stale" if new != old and args.check else "updated" if new != old else "current"
        print(f"{path}: {state} ({', '.join(names) or 'no known blocks'})")
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
