"""Atomic saving: a model file is either the old one or the complete new one, never half."""

from __future__ import annotations

import os
import pathlib
import tempfile
from collections.abc import Callable
from typing import Any


def atomic_save(save_fn: Callable[..., None], path: Any, *args: Any) -> None:
    """Call ``save_fn(file, *args)`` on a temp file beside ``path``, then ``os.replace`` it.

    ``.zip`` is appended to a path without suffix, as SB3 does. A file object (not a path)
    is passed through unchanged.

    :param save_fn: SB3's ``BaseAlgorithm.save`` bound to the model
    :param path: target path, or a writable binary file object
    :param args: further arguments of ``save_fn`` (``exclude``, ``include``)
    """
    if not isinstance(path, (str, pathlib.Path)):
        save_fn(path, *args)
        return
    target = pathlib.Path(path)
    if target.suffix == "":
        target = target.with_suffix(".zip")
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            save_fn(fh, *args)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
