"""pytest's hooks and shared fixtures; what the tests share besides is the importable ``helpers`` package."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

import fmdp
from helpers import descendants

# A suite started in the background by a non-interactive shell (`nohup bash .ci/run &`) inherits
# SIGINT ignored, and so would every command a test starts: the Ctrl-C tests send SIGINT to those
# commands as a terminal would, so the suite takes SIGINT back (a handled signal is default again
# in an exec'd child).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def coffee():
    return fmdp.make("coffee_robot")


@pytest.fixture(scope="session")
def sysadmin3():
    return fmdp.make("sysadmin", n=3)


def pytest_sessionfinish(session, exitstatus):
    """No process a test started may outlive the test run: fail the session if one does."""
    if not Path("/proc").exists():
        return
    deadline = time.time() + 5
    left = descendants(os.getpid())
    while left and time.time() < deadline:
        time.sleep(0.2)
        left = descendants(os.getpid())
    if left:
        print("\nprocesses started by the tests are still running:\n" + "\n".join(f"  {pid}: {cmd}" for pid, cmd in left))
        session.exitstatus = 1
