"""The wheel installs only this project's names: built from a copy of the checkout, its
top-level entries listed, and the env made from it in a process that cannot see the checkout."""

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
#: what the wheel may install at top level (besides its own ``.dist-info``)
OWN_NAMES = {"sb3_tabq", "sb3_tabq_envs"}
#: not part of a source tree to build from
NOT_SOURCE = (".git", ".venv", "runs", "site", "build", "*.egg-info", "__pycache__",
              ".pytest_cache", ".ruff_cache", "results")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel, built offline (the installed setuptools) from a copy of the checkout."""
    # pyproject.toml's build-system needs setuptools >= 77 (an SPDX licence expression)
    pytest.importorskip("setuptools", minversion="77")
    root = tmp_path_factory.mktemp("wheel")
    source = root / "source"
    shutil.copytree(REPO, source, ignore=shutil.ignore_patterns(*NOT_SOURCE))
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
         "--wheel-dir", str(root / "dist"), str(source)],
        capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    (found,) = (root / "dist").glob("sb3_tabq-*.whl")
    return found


def test_the_wheel_installs_only_names_this_project_owns(wheel):
    names = {n.split("/")[0] for n in zipfile.ZipFile(wheel).namelist()}
    dist_info = {n for n in names if n.endswith(".dist-info")}
    assert len(dist_info) == 1 and dist_info.pop().startswith("sb3_tabq-")
    assert names - {n for n in names if n.endswith(".dist-info")} == OWN_NAMES
    data = [n for n in zipfile.ZipFile(wheel).namelist() if n.endswith(".yml")]
    assert "sb3_tabq/hyperparams/tabq.yml" in data
    assert "sb3_tabq_envs/hyperparams/tabq.yml" in data


def test_the_installed_env_needs_no_generic_name(wheel, tmp_path):
    """Installed from the wheel, the env registers under its own name and never imports
    ``envs``; rl-zoo3's plugin finds its hyper-parameter file by that name."""
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index",
                    "--target", str(target), str(wheel)],
                   check=True, capture_output=True, timeout=300)
    script = (
        "import sys, gymnasium as gym, sb3_tabq, sb3_tabq_envs\n"
        "from sb3_tabq.zoo import hyperparams_files\n"
        "env = gym.make('ChakaPitch-v0')\n"
        "env.reset(seed=0)\n"
        "print(type(env.unwrapped).__module__)\n"
        "print(sb3_tabq_envs.__file__, sb3_tabq.__file__)\n"
        "print(hyperparams_files(['sb3_tabq_envs'])[-1])\n"
        "print('envs' in sys.modules)\n")
    env = {**os.environ, "PYTHONPATH": str(target), "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    module, files, hyperparams, envs_imported = proc.stdout.strip().splitlines()
    assert module == "sb3_tabq_envs.pitch_env"
    assert all(f.startswith(str(target)) for f in files.split())
    assert hyperparams == str(target / "sb3_tabq_envs" / "hyperparams" / "tabq.yml")
    assert envs_imported == "False"


def test_the_wheel_carries_the_version_and_the_licence(wheel):
    import sb3_tabq

    z = zipfile.ZipFile(wheel)
    (metadata,) = [n for n in z.namelist() if n.endswith(".dist-info/METADATA")]
    fields = dict(line.split(": ", 1) for line in z.read(metadata).decode().splitlines()
                  if ": " in line and not line.startswith(" "))
    assert fields["Version"] == sb3_tabq.__version__
    assert wheel.name.startswith(f"sb3_tabq-{sb3_tabq.__version__}-")
    assert fields["License-Expression"] == "MIT"
    (licence,) = [n for n in z.namelist() if n.endswith("dist-info/licenses/LICENSE")]
    assert z.read(licence).decode() == (REPO / "LICENSE").read_text()
    assert (REPO / "LICENSE").read_text().startswith("MIT License")


def test_the_citation_file_names_this_release():
    import yaml

    import sb3_tabq

    cff = yaml.safe_load((REPO / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["license"] == "MIT"
    assert str(cff["version"]) == sb3_tabq.__version__
    assert any("2210.12317" in str(ref.get("url", "")) for ref in cff["references"])
    changelog = (REPO / "docs" / "changelog.md").read_text()
    assert f"## {sb3_tabq.__version__}" in changelog
