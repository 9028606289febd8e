"""A test process started with SIGHUP ignored (``nohup pytest``) still starts its children with
SIGHUP's default action (`children_start_with_default_signals`), and stays deaf to it itself."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

UNDER_NOHUP = textwrap.dedent("""
    import os, signal, subprocess, sys, time
    sys.path.insert(0, sys.argv[1])
    signal.signal(signal.SIGHUP, signal.SIG_IGN)          # as nohup starts us
    if sys.argv[2] == "reset":
        from helpers import children_start_with_default_signals
        children_start_with_default_signals()
    child = subprocess.Popen([sys.executable, "-c", "import time; print('up', flush=True); "
                              "time.sleep(30)"], stdout=subprocess.PIPE)
    child.stdout.readline()                               # running: its disposition is set
    child.send_signal(signal.SIGHUP)
    try:
        code = child.wait(timeout=10)
    except subprocess.TimeoutExpired:
        child.kill()
        code = "alive"
    os.kill(os.getpid(), signal.SIGHUP)                  # and this process stays up
    print(code, flush=True)
""")


def _run(mode: str) -> str:
    out = subprocess.run(
        [sys.executable, "-c", UNDER_NOHUP, str(Path(__file__).parent), mode],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_children_of_a_nohup_test_run_end_on_sighup():
    assert _run("reset") == str(-signal.SIGHUP)


def test_without_the_reset_the_child_inherits_the_ignored_sighup():
    """What the reset is for: an ignored SIGHUP survives exec, and the child lingers."""
    assert _run("inherit") == "alive"
