"""The docs site builds with ``mkdocs build --strict`` (no broken link or image), every
generated table of the docs and the README is current, and the README stays a front door."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks import tables
from benchmarks.table_registry import TableSpec, tables_by_name

REPO = Path(__file__).resolve().parents[1]


def test_mkdocs_build_strict(tmp_path):
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert (tmp_path / "index.html").is_file()
    # the benchmark figures are published beside the pages that show them
    assert (tmp_path / "results" / "formulation.png").is_file()
    # site_url set: 404.html, served for a missing page at any depth, links its assets from
    # the site's root, not relatively (which would break one folder down)
    assert re.search(r"^site_url: https://", (REPO / "mkdocs.yml").read_text(), re.M)
    assert 'href="/assets/stylesheets/' in (tmp_path / "404.html").read_text()
    # the API reference is generated from the docstrings
    api = (tmp_path / "api" / "sb3_tabq" / "index.html").read_text()
    assert "sb3_tabq.tabular_q.TabularQ" in api and "duplicate_update" in api
    # the docstrings' Sphinx roles are not shown as literal text (docs/hooks.py)
    for page in (tmp_path / "api").glob("*/index.html"):
        assert not re.search(r":(func|mod|class|meth|data|attr):<code>", page.read_text()), page


def test_generated_tables_are_current(capsys):
    code = tables.main(["--check"])
    out = capsys.readouterr().out
    assert code == 0, f"stale generated blocks (run python benchmarks/tables.py):\n{out}"
    # every block of every page is one the renderer knows
    assert "unknown block" not in out and "missing" not in out


def test_every_study_table_is_found():
    """The tables a study declares reach the command without being listed there: the pid
    study's two modules, the reproduction's renderers and the tuning package's table (which
    ``benchmarks/tuning_study`` declares, since ``tuning`` may not know the benchmarks)."""
    found = tables.study_tables()
    assert {"pid", "pid-front", "reproduction-claims", "reproduction", "tuning",
            "env-throughput", "sac-default", "throughput"} <= set(found)
    assert found["pid-front"].json_name == "pid_front.json"


def test_a_table_spec_refuses_bad_names_and_duplicates():
    with pytest.raises(ValueError, match="letters, digits"):
        TableSpec("two words", "x.json", str)
    with pytest.raises(ValueError, match="bare"):
        TableSpec("x", "results/x.json", str)
    with pytest.raises(TypeError, match="callable"):
        TableSpec("x", "x.json", "not a function")
    same = TableSpec("x", "x.json", str)
    assert tables_by_name([same, TableSpec("x", "x.json", str)]) == {"x": same}
    with pytest.raises(ValueError, match="two tables are named 'x'"):
        tables_by_name([same, TableSpec("x", "y.json", str)])


def test_every_docs_page_is_in_the_nav():
    nav = (REPO / "mkdocs.yml").read_text()
    pages = {p.relative_to(REPO / "docs").as_posix() for p in (REPO / "docs").rglob("*.md")}
    listed = set(re.findall(r":\s*([\w/]+\.md)\s*$", nav, flags=re.M))
    assert pages == listed, (pages - listed, listed - pages)


def test_readme_is_a_front_door():
    text = (REPO / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    assert "make main" in text and "make test" in text
    # images resolve inside the repository
    for target in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text):
        assert not target.startswith("../") and (REPO / target).is_file(), target


def test_no_file_refers_to_private_notes():
    """Users of the repository have neither the project's private notes nor its tracker:
    no tracked text file may point at them."""
    files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True,
                           check=True).stdout.split()
    pattern = re.compile(r"\bSPEC\b|\.\./shared|[Ii]ssue [0-9]")
    bad = []
    for name in files:
        path = REPO / name
        if path.suffix in {".png", ".zip"} or not path.is_file():
            continue
        for i, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if pattern.search(line):
                bad.append(f"{name}:{i}: {line.strip()[:80]}")
    assert not bad, "\n".join(bad)


def _outside_generated_text(text: str) -> str:
    """A page without its generated blocks, code blocks and inline code."""
    text = re.sub(r"<!-- BEGIN (\S+) -->.*?<!-- END \1 -->", "", text, flags=re.S)
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    return re.sub(r"`[^`]*`", "", text)


def test_readme_headline_is_the_tracked_run():
    """The README's headline is the tracked reproduction run's, says which formulations that
    run trained, and says so when it did not train the default one; its prose types no
    result by hand (every measured number is in a generated block)."""
    from benchmarks.reproduction.reproduction_report import render_headline
    from benchmarks.results_io import load_json
    from experiments.formulations import DEFAULT_FORMULATION

    text = (REPO / "README.md").read_text()
    data = load_json(REPO / "benchmarks" / "results" / "reproduction.json")
    block = re.search(r"<!-- BEGIN reproduction-headline -->\n(.*?)<!-- END", text, re.S)[1]
    assert block.strip() == render_headline(data).strip()
    assert all(f"`{name}`" in block for name in data["training"])
    stale = "did not train the default formulation" in block
    assert stale == (DEFAULT_FORMULATION not in data["training"])
    numbers = set(re.findall(r"\d+(?:[.,]\d+)+|\d+ ?[%×]", _outside_generated_text(text)))
    # versions, the paper's arXiv number, the quick start's budget, an evaluation set's noise
    assert numbers <= {"2210.12317", "3.10", "3.11", "200,000", "16,000,000", "10 %"}, numbers


def test_every_readme_figure_sentence_names_its_set():
    """A figure of an evaluation set is introduced by a sentence that names that set."""
    from envs.evaluation import EVALUATION_SETS

    text = (REPO / "README.md").read_text()
    for alt, target in re.findall(r"!\[([^\]]*)\]\(([^)]+)\)", text):
        named = re.findall(r"\bset (\w+)", alt)
        assert named and set(named) <= set(EVALUATION_SETS), f"{target}: names no set: {alt}"
        after = text[text.index(target):][:600]
        assert all(f"`{s}`" in after for s in named), (target, named)


def test_every_result_figure_is_on_a_page():
    """A figure the benchmarks track is shown on the page that owns its study."""
    shown = " ".join(p.read_text() for p in (REPO / "docs").rglob("*.md"))
    missing = sorted(p.name for p in (REPO / "benchmarks" / "results").glob("*.png")
                     if f"results/{p.name})" not in shown)
    assert not missing, f"figures on no docs page: {missing}"
