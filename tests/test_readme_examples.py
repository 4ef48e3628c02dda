"""Every Python example of the README and of the docs pages runs as written (in a scratch
folder)."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").rglob("*.md"))]
EXAMPLES = [
    (path.relative_to(REPO).as_posix(), code)
    for path in PAGES
    for code in re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)
]


def test_the_pages_have_examples():
    pages = {page for page, _ in EXAMPLES}
    assert "README.md" in pages and len(EXAMPLES) >= 12
    assert {"docs/guide/tabularq.md", "docs/guide/faa.md", "docs/env/reference.md"} <= pages


@pytest.mark.parametrize("index", range(len(EXAMPLES)),
                         ids=[f"{page}-{i}" for i, (page, _) in enumerate(EXAMPLES)])
def test_example_runs(index, tmp_path):
    page, code = EXAMPLES[index]
    script = tmp_path / f"example_{index}.py"
    script.write_text(code)
    # examples that read results use repository-relative paths
    (tmp_path / "benchmarks").symlink_to(REPO / "benchmarks")
    env = {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"example {index} of {page} failed:\n{code}\n{proc.stderr}"
