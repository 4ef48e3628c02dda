"""Saving and loading safely: atomic writes, no stale temp files, no foreign zips.

A model file is either the old one or the complete new one, never half: the zip is written
to a hidden temp file beside the target, ``.<name>.tmp-<pid>-<token>``, then renamed over it.
The temp file is created like any file ``open(path, "wb")`` creates (mode ``0o666`` less the
umask, the mode SB3's own ``save`` gives), and a process killed mid-save (``kill -9``) leaves
it behind: the next save to the same target removes the temp files of processes that no
longer run.

:func:`atomic_open`, :func:`atomic_write_text` and :func:`atomic_write_bytes` are the one
atomic write of the project: parameter files, result JSON, table caches and SAC models use
them too.
"""

from __future__ import annotations

import contextlib
import json
import os
import pathlib
import re
import secrets
import zipfile
from collections.abc import Callable, Iterator
from typing import IO, Any

from sb3_tabq.processes import process_alive

#: keys of a TabularQ zip's ``data`` that no SB3 algorithm's holds (any one suffices)
TABULAR_Q_KEYS = ("q_init", "duplicate_update", "n_bins")
#: an SB3 algorithm recognised by a key only its saved ``data`` holds (policy class in common)
_ALGORITHM_KEYS = (("clip_range", "PPO"), ("gae_lambda", "A2C"))


def _temp_pattern(target: pathlib.Path) -> re.Pattern[str]:
    return re.compile(rf"^\.{re.escape(target.name)}\.tmp-(\d+)-[0-9a-f]+$")


def remove_stale_temps(target: pathlib.Path) -> list[pathlib.Path]:
    """Remove the temp files of earlier saves to ``target`` whose process no longer runs.

    :param target: the model file the temp files were meant to become
    :return: the removed paths
    """
    pattern = _temp_pattern(target)
    removed = []
    for path in target.parent.iterdir():
        match = pattern.match(path.name)
        if match and not process_alive(int(match.group(1))):
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
                removed.append(path)
    return removed


def _temp_path(target: pathlib.Path) -> pathlib.Path:
    """A hidden temp file beside ``target``, named so :func:`remove_stale_temps` knows it."""
    return target.parent / f".{target.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}"


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "wb",
                file_mode: int | None = None) -> Iterator[IO[Any]]:
    """Open a temp file beside ``path`` for writing; when the block ends without an error
    it is flushed, synced and renamed over ``path`` (else it is removed and ``path`` is
    left as it was). Parent folders are created.

    :param path: the file to write
    :param mode: ``"wb"`` or ``"w"`` (text, UTF-8)
    :param file_mode: permission bits of the new file; None: ``0o666`` less the umask, as
        ``open()`` gives
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"mode must be 'wb' or 'w', got {mode!r}")
    target = pathlib.Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temp_path(target)
    try:
        # O_EXCL: never write into someone else's file; 0o666 & ~umask, as open() does
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        if file_mode is not None:
            os.fchmod(fd, file_mode)
        with os.fdopen(fd, mode, **({} if mode == "wb" else {"encoding": "utf-8"})) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)
        raise


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes,
                       file_mode: int | None = None) -> pathlib.Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_open`).

    :return: the path written
    """
    with atomic_open(path, "wb", file_mode) as fh:
        fh.write(data)
    return pathlib.Path(path)


def atomic_write_text(path: str | os.PathLike[str], text: str,
                      file_mode: int | None = None) -> pathlib.Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`atomic_open`).

    :return: the path written
    """
    with atomic_open(path, "w", file_mode) as fh:
        fh.write(text)
    return pathlib.Path(path)


def atomic_save(save_fn: Callable[..., None], path: Any, *args: Any) -> None:
    """Call ``save_fn(file, *args)`` on a temp file beside ``path``, then ``os.replace`` it.

    ``.zip`` is appended to a path without suffix, as SB3 does. A file object (not a path)
    is passed through unchanged. Stale temp files of ``path`` are removed first.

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
    remove_stale_temps(target)
    with atomic_open(target) as fh:
        save_fn(fh, *args)


def _saved_data(path: Any) -> dict[str, Any] | None:
    """The ``data`` JSON of an SB3 zip (``None`` if it cannot be read: SB3 then reports).

    :raises ValueError: naming the file when its ``data`` member is not JSON (SB3 would
        fail with a bare ``JSONDecodeError``)
    """
    raw = _read_data_member(path)
    if raw is None:
        return None
    try:
        return json.loads(raw)
    except ValueError as exc:  # JSONDecodeError and UnicodeDecodeError
        raise ValueError(f"{path}: its 'data' member is not JSON ({exc}): not a model zip SB3 "
                         f"saved, or a damaged one") from None


def _read_data_member(path: Any) -> bytes | None:
    """The bytes of the zip's ``data`` member, ``None`` if there is no such zip or member."""
    try:
        if isinstance(path, (str, pathlib.Path)):
            target = pathlib.Path(path)
            if not target.exists() and target.suffix == "":
                target = target.with_suffix(".zip")
            with zipfile.ZipFile(target) as archive:
                return archive.read("data")
        if hasattr(path, "seek") and hasattr(path, "tell"):
            start = path.tell()
            try:
                with zipfile.ZipFile(path) as archive:
                    return archive.read("data")
            finally:
                path.seek(start)
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    return None


def check_is_tabular_q_zip(path: Any) -> None:
    """Raise ``ValueError`` if ``path`` is an SB3 zip of another algorithm (DQN, PPO, ...).

    :param path: the zip (path or readable, seekable file object)
    """
    data = _saved_data(path)
    if data is None or any(key in data for key in TABULAR_Q_KEYS):
        return
    policy = data.get("policy_class", {})
    module = policy.get("__module__", "?") if isinstance(policy, dict) else "?"
    parts = module.split(".")
    algorithm = None
    if len(parts) >= 3 and parts[-1] == "policies" and parts[-2] != "common":
        algorithm = parts[-2].upper()  # stable_baselines3.dqn.policies -> DQN
    for key, name in _ALGORITHM_KEYS:
        if algorithm is None and key in data:
            algorithm = name
    found = f"a {algorithm} model" if algorithm else "the model of another algorithm"
    raise ValueError(
        f"{path} is not a TabularQ model: it is {found} (policy from {module}); "
        f"load it with that algorithm's load()"
    )
