"""interrupt(): SIGINT first, SIGKILL only for a process that ignores it."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

from blindgrasp_bringup.processes import interrupt


def _python(code: str) -> subprocess.Popen:
    process = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert process.stdout is not None
    assert process.stdout.readline().strip() == "ready"  # its handlers are in place
    return process


def test_a_process_that_handles_sigint_ends_by_it():
    process = _python("import time\nprint('ready', flush=True)\ntry:\n    time.sleep(60)\nexcept KeyboardInterrupt:\n"
                      "    raise SystemExit(7)")  # fmt: skip
    assert interrupt(process) == 7


def test_a_process_that_ignores_sigint_is_killed_after_the_timeout():
    process = _python("import signal, time\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\nprint('ready', flush=True)\n"
                      "time.sleep(60)")  # fmt: skip
    started = time.monotonic()
    assert interrupt(process, timeout=0.5) == -signal.SIGKILL
    assert time.monotonic() - started < 30.0  # not the child's own 60 s


def test_an_ended_process_is_only_waited_for():
    process = subprocess.Popen([sys.executable, "-c", "raise SystemExit(3)"])
    process.wait()
    assert interrupt(process) == 3
