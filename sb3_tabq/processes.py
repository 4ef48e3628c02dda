"""Is a process still running: the one test behind removing the temp files of a killed save
(:mod:`sb3_tabq.persistence`) and failing the trials of a dead tuning worker
(:mod:`tuning.study`).

A signal 0 says whether the pid exists; on Linux ``/proc/<pid>/stat`` also tells a zombie
(killed, not yet reaped) and, by its start time, a reused pid from the process recorded.
"""

from __future__ import annotations

import os
import pathlib

__all__ = ["process_alive", "process_start"]


def _proc_stat(pid: int) -> list[str] | None:
    """Fields 3... of ``/proc/<pid>/stat`` (Linux), None where unknown."""
    try:
        stat = pathlib.Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()


def process_start(pid: int) -> str | None:
    """The start time of process ``pid`` (Linux: /proc field 22), None where unknown."""
    fields = _proc_stat(pid)
    return None if fields is None else fields[19]


def process_alive(pid: int, start: str | None = None) -> bool:
    """Whether process ``pid`` runs (a zombie does not).

    :param pid: the process id
    :param start: its :func:`process_start` when it was recorded (None: any process with
        that pid counts)
    """
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, owned by someone else
        return True
    fields = _proc_stat(pid)
    if fields is None:
        return True  # not Linux: the signal test is all there is
    if fields[0] in ("Z", "X"):  # killed, not yet reaped
        return False
    return start is None or fields[19] == start  # a reused pid is another process
