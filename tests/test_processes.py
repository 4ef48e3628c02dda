"""``sb3_tabq.processes.process_alive``: the test behind stale temp files and dead tuning
workers; and the grace period a stale trial is given."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time

import pytest

from sb3_tabq.processes import process_alive, process_start
from tuning.study import grace_period_s


def test_this_process_runs_and_a_reaped_one_does_not():
    assert process_alive(os.getpid())
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait(timeout=60)
    assert not process_alive(child.pid)


@pytest.mark.skipif(not os.path.exists(f"/proc/{os.getpid()}/stat"), reason="Linux /proc")
def test_a_zombie_and_a_reused_pid_are_not_the_process_recorded():
    me, start = os.getpid(), process_start(os.getpid())
    assert process_alive(me, start)
    assert not process_alive(me, str(int(start) + 1))  # same pid, another start: reused
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    try:
        deadline = time.monotonic() + 60
        while process_alive(child.pid) and time.monotonic() < deadline:
            time.sleep(0.05)  # exited but not reaped: a zombie
        assert not process_alive(child.pid)
        assert os.path.exists(f"/proc/{child.pid}")  # still in the process table
    finally:
        child.wait(timeout=60)


def test_the_grace_period_is_twice_the_heartbeat_unless_given():
    assert grace_period_s(5, None) == 10.0
    assert grace_period_s(5, 7) == 7.0
    assert grace_period_s(None, 7) == math.inf  # no heartbeat: only a dead local worker
