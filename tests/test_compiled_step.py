"""The compiled task step against its own source run as plain Python (``NUMBA_DISABLE_JIT=1``).

The physics is written once, per aircraft, and numba compiles it; with the compiler switched
off the same functions run in the Python interpreter. Both must give the same trajectories
(states, rewards, observations, terminations, truncations, resets, every info array) under
every task option (:data:`_task_trajectories.CONFIGS`), to 1e-12; libm and LLVM's math may
differ in the last bit, nothing more.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _task_trajectories import CONFIGS, KEYS, all_trajectories

STEPS = 1500
SCRIPT = Path(__file__).with_name("_task_trajectories.py")


@pytest.fixture(scope="module")
def interpreted(tmp_path_factory) -> dict[str, np.ndarray]:
    out = tmp_path_factory.mktemp("interpreted") / "trajectories.npz"
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    subprocess.run([sys.executable, str(SCRIPT), str(out), str(STEPS)], check=True, env=env,
                   cwd=Path(__file__).parent.parent, timeout=600)
    with np.load(out) as data:
        return dict(data)


@pytest.fixture(scope="module")
def compiled() -> dict[str, np.ndarray]:
    return all_trajectories(STEPS)


def test_the_interpreter_really_ran_the_python_source(interpreted, compiled):
    # libm and LLVM's sin/cos/atan2/pow differ in the last bit somewhere along 1,500 steps:
    # bit-identical everywhere would mean both sides ran the compiled code
    assert any(not np.array_equal(interpreted[k], compiled[k]) for k in compiled
               if compiled[k].dtype != bool)


@pytest.mark.parametrize("config", sorted(CONFIGS))
def test_compiled_step_equals_the_python_source(interpreted, compiled, config):
    episodes = 0
    for key in KEYS:
        a, b = interpreted[f"{config}/{key}"], compiled[f"{config}/{key}"]
        assert a.shape == b.shape, key
        if b.dtype == bool:
            np.testing.assert_array_equal(a, b, err_msg=key)
        else:
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=key)
    episodes = len(compiled[f"{config}/reset_obs"])
    assert episodes >= 3  # the first, the diverging one, and resets after done envs
    assert compiled[f"{config}/terminated"].any()  # the diverging episode terminated
