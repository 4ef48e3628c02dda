"""Every Python example of the README and of the docs pages runs as written (in a scratch
folder), and prints what it says it prints: an example that ends in a ``# Output:`` comment
block must print exactly those lines."""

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


def expected_output(code: str) -> list[str] | None:
    """The lines of an example's trailing ``# Output:`` block (None: it states none)."""
    lines = code.rstrip("\n").splitlines()
    if "# Output:" not in lines:
        return None
    block = lines[lines.index("# Output:") + 1:]
    assert block and all(line.startswith("# ") for line in block), block
    return [line[2:] for line in block]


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
    expected = expected_output(code)
    if expected is not None:
        assert proc.stdout.splitlines() == expected, (page, proc.stdout)


def test_the_readme_examples_state_their_output_and_budget():
    readme = [code for page, code in EXAMPLES if page == "README.md"]
    assert readme and all(expected_output(code) for code in readme)
    import envs
    from experiments.formulations import DEFAULT_FORMULATION, get_formulation

    default = get_formulation(DEFAULT_FORMULATION)
    steps = default.episodes * envs.make_task_config(**default.task_kwargs).episode_steps
    text = (REPO / "README.md").read_text()
    assert "toy budget" in text and f"{steps:,} that `make main` trains the default" in text
