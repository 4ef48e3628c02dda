"""Where results live and how they are written: JSON out (atomic) and in, repository-relative
paths, and the provenance a result records (which code path ran, the machine's load).

:func:`write_json` writes a result atomically and prints its path; :func:`jsonable` turns
numpy values, tuples, paths and schedules into JSON types (non-finite floats: ``None``).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from sb3_tabq.persistence import atomic_write_text
from sb3_tabq.policies import FAAConfig

REPO_ROOT = Path(__file__).resolve().parents[1]
RESULTS_DIR = REPO_ROOT / "benchmarks" / "results"


def jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, tuples, paths and schedule objects to JSON types (an
    ``FAAConfig`` to the dict of its fields, as a parameter file writes it).

    Non-finite floats become ``None`` (JSON has no NaN); unknown objects their ``repr``.
    """
    if isinstance(obj, FAAConfig):
        obj = obj.to_dict()
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(float(obj)) else None
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, Path):
        return str(obj)
    return repr(obj)


def write_json(path: str | Path, data: Mapping[str, Any]) -> Path:
    """Write ``data`` as JSON atomically (:func:`sb3_tabq.persistence.atomic_write_text`)
    and print the path.

    :param path: target file; parent folders are created.
    :param data: JSON-able mapping (passed through :func:`jsonable`).
    :return: the path.
    """
    path = Path(path)
    text = json.dumps(jsonable(data), indent=1, allow_nan=False) + "\n"
    atomic_write_text(path, text, file_mode=0o644)  # results are for everyone to read
    print(path)
    return path


def repo_relative(path: str | Path) -> str:
    """``path`` relative to the repository when it lies inside it, else as given (result
    files then name their companions portably)."""
    try:
        return str(Path(path).resolve().relative_to(REPO_ROOT))
    except ValueError:
        return str(path)


def load_json(path: str | Path) -> dict[str, Any]:
    """Read a result file."""
    with open(path) as fh:
        return json.load(fh)


def code_path() -> dict[str, Any]:
    """Which implementation produced a result: the compiled step (numba, its version) or the
    same source run as Python (``NUMBA_DISABLE_JIT=1``)."""
    import numba

    disabled = bool(numba.config.DISABLE_JIT)
    return {"step": "python (NUMBA_DISABLE_JIT=1)" if disabled else "compiled (numba)",
            "numba": numba.__version__}


def machine_load() -> dict[str, Any]:
    """Load averages (1, 5, 15 min) and CPU count, to read timings against."""
    try:
        load = list(os.getloadavg())
    except OSError:
        load = None
    return {"loadavg": load, "cpu_count": os.cpu_count(), "time": time.strftime("%H:%M:%S")}
